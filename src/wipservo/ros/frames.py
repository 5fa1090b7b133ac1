"""ROS conventions of the robot: frame names, quaternions, time stamps (pure functions).

Frames (REP 103 / REP 105: x forward, y left, z up; right-handed):

* ``odom``: the simulator's world frame (fixed; the landmark's frame);
* ``base_footprint``: on the ground under the axle midpoint, yawed by psi (not pitching);
* ``base_link``: at the axle midpoint (height R above ``base_footprint``), the body
  pitched by rho about its y axis (rho > 0 leans the body forward: a positive rotation
  about +y tilts the z axis towards +x);
* ``camera_optical_frame``: the camera on the body, h_c up the body axis from the axle,
  optical convention (x right, y down, z along the optical axis), as
  :mod:`wipservo.vision.camera` defines it.

Time: a record's time t [s] is stamped ``EPOCH_NS + round(t * 1e9)`` nanoseconds, with the
fixed epoch 2000-01-01T00:00:00Z (a stamp of zero means "latest" to tf, so the run does not
start at the Unix epoch).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["EPOCH_NS", "ODOM", "BASE_FOOTPRINT", "BASE_LINK", "CAMERA_OPTICAL",
           "WHEEL_JOINTS", "stamp_ns", "ros_time", "quat_yaw_pitch", "quat_yaw",
           "quat_pitch", "body_rates", "wheel_rates", "OPTICAL_IN_BASE"]

#: 2000-01-01T00:00:00Z in nanoseconds since the Unix epoch: the stamp of t = 0.
EPOCH_NS = 946_684_800 * 1_000_000_000
ODOM, BASE_FOOTPRINT, BASE_LINK = "odom", "base_footprint", "base_link"
CAMERA_OPTICAL = "camera_optical_frame"
WHEEL_JOINTS = ("left_wheel_joint", "right_wheel_joint")
#: Rotation base_link -> camera_optical_frame (x, y, z, w): the optical axes x_c = -y_b,
#: y_c = -z_b, z_c = x_b as columns.
OPTICAL_IN_BASE = (-0.5, 0.5, -0.5, 0.5)


def stamp_ns(t: np.ndarray | float) -> np.ndarray:
    """ROS time stamps [ns since the Unix epoch] of run times ``t`` [s] (int64)."""
    return EPOCH_NS + np.rint(np.asarray(t, dtype=float) * 1e9).astype(np.int64)


def ros_time(ns: int) -> dict[str, int]:
    """``builtin_interfaces/Time`` of a stamp in nanoseconds."""
    ns = int(ns)
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def quat_yaw(psi: float) -> tuple[float, float, float, float]:
    """Quaternion (x, y, z, w) of a rotation by ``psi`` [rad] about z."""
    return 0.0, 0.0, math.sin(0.5 * psi), math.cos(0.5 * psi)


def quat_pitch(rho: float) -> tuple[float, float, float, float]:
    """Quaternion (x, y, z, w) of a rotation by ``rho`` [rad] about y."""
    return 0.0, math.sin(0.5 * rho), 0.0, math.cos(0.5 * rho)


def quat_yaw_pitch(psi: float, rho: float) -> tuple[float, float, float, float]:
    """Quaternion (x, y, z, w) of Rz(psi) Ry(rho): the body's orientation in ``odom``."""
    sz, cz = math.sin(0.5 * psi), math.cos(0.5 * psi)
    sy, cy = math.sin(0.5 * rho), math.cos(0.5 * rho)
    return -sz * sy, cz * sy, sz * cy, cz * cy


def body_rates(rho: float, omega: float, rhodot: float) -> tuple[float, float, float]:
    """Angular velocity of the pitched body in ``base_link`` axes [rad/s].

    The body turns at psi' = omega about the world z and at rho' about its own y, so in
    its own axes omega_b = Ry(rho)^T (0, 0, omega) + (0, rho', 0)
    = (-omega sin(rho), rho', omega cos(rho)): what a gyro on the body measures.
    """
    return -omega * math.sin(rho), rhodot, omega * math.cos(rho)


def wheel_rates(v: np.ndarray, omega: np.ndarray, R: float, W: float
                ) -> tuple[np.ndarray, np.ndarray]:
    """Wheel angular velocities (left, right) [rad/s] of forward speed ``v`` [m/s] and yaw
    rate ``omega`` [rad/s], no slip: (v -+ omega W / 2) / R."""
    v, omega = np.asarray(v, dtype=float), np.asarray(omega, dtype=float)
    return (v - 0.5 * W * omega) / R, (v + 0.5 * W * omega) / R
