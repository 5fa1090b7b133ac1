"""The camera frame of the visual loop split where a real robot splits it.

:func:`wipservo.sim.stages.measure_frame` and :func:`~wipservo.sim.stages.camera_frame`
run a frame in one process. Over the bridge the robot runs the camera (the sensor:
projection of the landmark from the true pose, pixel noise, dropout, the range sensor and
the pitch estimate at exposure) and the servo node the rest (pitch correction, bearing,
theta estimate and its tracker, latency ring, lost-landmark rule, switched servo). The two
halves call the loop's own stage functions (:func:`~wipservo.sim.stages.camera_capture`
on the robot; :func:`~wipservo.sim.stages.estimate_frame` and
:func:`~wipservo.sim.stages.servo_frame` on the host), so the bridged run draws the same
random numbers and computes the same bits (``tests/test_robot_bridge.py`` checks it end
to end against the in-process run).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..control.servo import M_MODE, MODE_NAMES
from ..sim import layout as lay
from ..sim import stages as st

__all__ = ["Capture", "capture", "HostFrame", "host_frame"]

_NAN = math.nan


@dataclass(frozen=True)
class Capture:
    """What the robot's camera gives for one frame.

    Attributes
    ----------
    pitch : float
        Pitch estimate at exposure [rad] (the IMU estimate, plus the configured
        ``noise.pitch_std``).
    range : float
        Measured range to the landmark centre [m].
    h, n : tuple of float
        Image coordinates of each dot [px] (``nan`` for a dot the rendered camera's
        detector did not find).
    visible : tuple of int
        1 where the dot is seen (in the image, found, not dropped out).
    """

    pitch: float
    range: float
    h: tuple[float, ...]
    n: tuple[float, ...]
    visible: tuple[int, ...]


def capture(P: np.ndarray, I: np.ndarray, X: np.ndarray, t: float,
            camera_hook) -> Capture:  # noqa: ANN001 - a Python callable or None
    """The robot's half of :func:`~wipservo.sim.stages.measure_frame`: the camera
    (:func:`~wipservo.sim.stages.camera_capture`, the same function the loop runs).

    Writes the robot's frame fields (raw dots, the loss diagnosis, the true values beside
    the measured ones in ``X_FMEAS``; the estimates there are ``nan``: the servo node
    makes them) and the frame statistics.
    """
    rho_meas, r, r_true, nvis, n_in = st.camera_capture(P, I, X, t, camera_hook)
    x, y, psi, rho = X[lay.X_S_X], X[lay.X_S_Y], X[lay.X_S_PSI], X[lay.X_S_RHO]
    lx, ly = P[lay.P_LX], P[lay.P_LY]
    for i in range(lay.N_DOTS):
        X[lay.X_FHC + i] = _NAN
        X[lay.X_FNC + i] = _NAN
    theta_true = st.vision_wrap_angle(math.atan2(y - ly, x - lx) - P[lay.P_FACING])
    beta_true = st.vision_wrap_angle(math.atan2(y - ly, x - lx) + math.pi - psi)
    X[lay.X_FMEAS_BETA], X[lay.X_FMEAS_BETA_TRUE] = _NAN, beta_true
    X[lay.X_FMEAS_R], X[lay.X_FMEAS_R_TRUE] = r, r_true
    X[lay.X_FMEAS_THETA_ERR], X[lay.X_FMEAS_THETA_ERR_TRUE] = _NAN, theta_true
    X[lay.X_FMEAS_N_VISIBLE] = float(nvis)
    X[lay.X_FMEAS_RHO_MEAS], X[lay.X_FMEAS_RHO_TRUE] = rho_meas, rho
    X[lay.X_FMEAS_V_MEAS], X[lay.X_FMEAS_V_TRUE] = X[lay.X_MEAS_V], X[lay.X_S_V]
    X[lay.X_FMEAS_OMEGA_MEAS], X[lay.X_FMEAS_OMEGA_TRUE] = X[lay.X_MEAS_OMEGA], X[lay.X_S_OMEGA]
    ab = abs(beta_true)
    if not ab <= X[lay.X_FSTAT_MAX_ABS_BETA_TRUE]:
        X[lay.X_FSTAT_MAX_ABS_BETA_TRUE] = ab
    if not r_true >= X[lay.X_FSTAT_MIN_R_TRUE]:
        X[lay.X_FSTAT_MIN_R_TRUE] = r_true
    if not r_true <= X[lay.X_FSTAT_MAX_R_TRUE]:
        X[lay.X_FSTAT_MAX_R_TRUE] = r_true
    if not float(n_in) >= X[lay.X_FSTAT_MIN_DOTS_IN_IMAGE]:
        X[lay.X_FSTAT_MIN_DOTS_IN_IMAGE] = float(n_in)
    n = lay.N_DOTS
    return Capture(float(rho_meas), float(r),
                   tuple(float(v) for v in X[lay.X_FH:lay.X_FH + n]),
                   tuple(float(v) for v in X[lay.X_FN:lay.X_FN + n]),
                   tuple(int(v) for v in X[lay.X_FVIS:lay.X_FVIS + n]))


@dataclass(frozen=True)
class HostFrame:
    """The servo node's answer to one frame.

    Attributes
    ----------
    v_d, omega_d : float
        The command [m/s, rad/s].
    verdict : str
        ``running`` (the servo ran), ``acquire`` (turning toward the landmark while
        theta is unknown), ``rest`` (no command: landmark centre missing or the latency
        ring filling), ``done`` (the servo declared DONE; the robot judges it on its true
        state) or ``lost_landmark``.
    mode : str
        The switched controller's mode after the frame (``""`` before it ran).
    """

    v_d: float
    omega_d: float
    verdict: str
    mode: str


def host_frame(P: np.ndarray, I: np.ndarray, X: np.ndarray, t: float, cap: Capture,
               v_meas: float, omega_meas: float) -> HostFrame:
    """The servo node's half: estimation and servo on its own memory ``X``
    (:func:`~wipservo.sim.stages.estimate_frame` and
    :func:`~wipservo.sim.stages.servo_frame`, the same functions the loop runs).

    ``X`` is the servo node's episode state (``init_state`` of the same packed run); only
    its frame, tracker, visual-memory, latency-ring and servo fields are used, never the
    plant state. ``v_meas``, ``omega_meas``: the robot's odometry at the frame.
    """
    nvis = 0
    for i in range(lay.N_DOTS):
        vis = cap.visible[i] != 0
        nvis += int(vis)
        X[lay.X_FVIS + i] = 1.0 if vis else 0.0
        X[lay.X_FH + i] = cap.h[i]
        X[lay.X_FN + i] = cap.n[i]
    beta, theta, centre = st.estimate_frame(P, I, X, t, cap.pitch, cap.range, v_meas, _NAN)
    X[lay.X_FMEAS_BETA], X[lay.X_FMEAS_R] = beta, cap.range
    X[lay.X_FMEAS_THETA_ERR], X[lay.X_FMEAS_N_VISIBLE] = theta, float(nvis)
    X[lay.X_FMEAS_RHO_MEAS] = cap.pitch
    X[lay.X_FMEAS_V_MEAS], X[lay.X_FMEAS_OMEGA_MEAS] = v_meas, omega_meas
    kind = st.servo_frame(P, I, X, t, bool(centre), None)
    verdict = _VERDICTS.get(int(kind), "running")
    return HostFrame(float(X[lay.X_REF_V]), float(X[lay.X_REF_OMEGA]), verdict, _mode(X))


#: :func:`~wipservo.sim.stages.servo_frame`'s status -> the servo node's verdict.
_VERDICTS = {lay.ST_LOST: "lost_landmark", lay.ST_DONE: "done", lay.ST_RUNNING: "running",
             -3: "acquire", -2: "rest"}


def _mode(X: np.ndarray) -> str:
    return MODE_NAMES[int(X[lay.X_SERVO + M_MODE])] if X[lay.X_SERVO_RAN] != 0.0 else ""
