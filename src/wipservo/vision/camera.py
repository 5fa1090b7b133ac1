"""Camera pose on the pitching body and projection of world points (equations.md 5.1).

The camera both rotates and translates with the pitch: its centre is
p_cam = p_axle + h_c (sin(rho) x_b + cos(rho) z) with p_axle = (x, y, R), and its axes are
x_c = -y_b (h right), y_c = -z_b' (n down), z_c = x_b' (optical axis), where
x_b' = cos(rho) x_b - sin(rho) z and z_b' = sin(rho) x_b + cos(rho) z.

Image-border rule (the field-of-view check used everywhere in wipservo): a point is
**visible** iff its depth along the optical axis Z_c > 0 **and**
h_min <= h <= h_max **and** n_min <= n <= n_max, with closed bounds, where
(h_min, h_max) = ``CameraParams.h_limits`` = (-cx, width_px - cx) and
(n_min, n_max) = ``CameraParams.n_limits`` = (-cy, height_px - cy). Points with Z_c <= 0
are never projected: their h and n are ``nan`` and they are not visible. Points in front of
the camera but outside the image keep their (finite) h and n with ``visible = False``.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from ..errors import InputError
from ..params._validate import check_real
from ._checks import as_float_array, check_focal

__all__ = ["Projection", "camera_pose", "project_world_points", "project_points", "visible_mask"]


class Projection(NamedTuple):
    """Result of a projection; all arrays have the broadcast shape of points and poses.

    Attributes
    ----------
    h, n : numpy.ndarray
        Pixel coordinates from the principal point (h right, n down); ``nan`` where the
        point is behind the camera (depth <= 0).
    depth : numpy.ndarray
        Z_c, depth along the optical axis [m] (may be <= 0 for points behind the camera).
    visible : numpy.ndarray of bool
        The image-border rule of the module docstring.
    """

    h: np.ndarray
    n: np.ndarray
    depth: np.ndarray
    visible: np.ndarray


def camera_pose(
    x: Any, y: Any, psi: Any, rho: Any, axle_height: float, mount_height: float
) -> tuple[np.ndarray, np.ndarray]:
    """Rotation world -> camera and camera centre for robot pose(s).

    Parameters
    ----------
    x, y, psi, rho : float or array_like
        Axle-midpoint position [m], yaw [rad, CCW] and pitch [rad, forward > 0]; broadcast
        against each other.
    axle_height : float
        Height of the axle above the ground (the wheel radius R) [m].
    mount_height : float
        Camera distance from the axle along the body axis h_c [m] (>= 0; 0 puts the camera
        centre on the pitch axis, useful for checking the paper's interaction matrix).

    Returns
    -------
    R_cw : numpy.ndarray, shape (..., 3, 3)
        Rotation taking world vectors to camera coordinates: P_c = R_cw (P - centre). Its
        rows are x_c, y_c, z_c in world coordinates.
    centre : numpy.ndarray, shape (..., 3)
        Camera centre in world coordinates [m].
    """
    axle_height = check_real("camera_pose", "axle_height", axle_height)
    mount_height = check_real("camera_pose", "mount_height", mount_height, low=0.0,
                              low_inclusive=True)
    x, y, psi, rho = np.broadcast_arrays(*(as_float_array("camera_pose", k, v) for k, v in
                                           (("x", x), ("y", y), ("psi", psi), ("rho", rho))))
    cpsi, spsi = np.cos(psi), np.sin(psi)
    crho, srho = np.cos(rho), np.sin(rho)
    zero = np.zeros_like(cpsi)
    xc = np.stack([spsi, -cpsi, zero], axis=-1)
    yc = np.stack([-srho * cpsi, -srho * spsi, -crho], axis=-1)
    zc = np.stack([crho * cpsi, crho * spsi, -srho], axis=-1)
    R_cw = np.stack([xc, yc, zc], axis=-2)
    centre = np.stack([x + mount_height * srho * cpsi, y + mount_height * srho * spsi,
                       axle_height + mount_height * crho], axis=-1)
    return R_cw, centre


def visible_mask(
    h: Any, n: Any, depth: Any, h_limits: tuple[float, float], n_limits: tuple[float, float]
) -> np.ndarray:
    """The image-border rule: Z_c > 0 and h, n inside the closed limits (nan -> False)."""
    h = np.asarray(h, dtype=float)
    n = np.asarray(n, dtype=float)
    depth = np.asarray(depth, dtype=float)
    with np.errstate(invalid="ignore"):
        return ((depth > 0.0) & (h >= h_limits[0]) & (h <= h_limits[1])
                & (n >= n_limits[0]) & (n <= n_limits[1]))


def project_world_points(
    points: Any,
    x: Any,
    y: Any,
    psi: Any,
    rho: Any,
    *,
    focal_px: float,
    axle_height: float,
    mount_height: float,
    h_limits: tuple[float, float] = (-math.inf, math.inf),
    n_limits: tuple[float, float] = (-math.inf, math.inf),
) -> Projection:
    """Project world points through the camera on the pitching body (vectorized).

    Parameters
    ----------
    points : array_like, shape (..., 3)
        World points [m].
    x, y, psi, rho : float or array_like
        Robot pose(s); broadcast against ``points.shape[:-1]``.
    focal_px : float
        Focal length lambda [px] (> 0).
    axle_height : float
        Axle height (wheel radius) [m].
    mount_height : float
        Camera offset h_c along the body axis [m] (>= 0).
    h_limits, n_limits : tuple of float
        Image borders in pixels from the principal point (default: unbounded); use
        ``CameraParams.h_limits`` / ``n_limits``.

    Returns
    -------
    Projection
        (h, n, depth, visible). See the module docstring for the border rule.

    Raises
    ------
    ValueError
        If ``focal_px`` is not a finite positive number (the message names ``focal_px``),
        ``points`` has no trailing axis of length 3, or ``mount_height < 0``.
    """
    focal_px = check_focal("project_world_points", focal_px)
    axle_height = check_real("project_world_points", "axle_height", axle_height)
    mount_height = check_real("project_world_points", "mount_height", mount_height, low=0.0,
                              low_inclusive=True)
    P = as_float_array("project_world_points", "points", points)
    if P.ndim < 1 or P.shape[-1] != 3:
        raise InputError(
            f"project_world_points.points: expected shape (..., 3), got {P.shape}")
    x, y, psi, rho = (as_float_array("project_world_points", k, v) for k, v in
                      (("x", x), ("y", y), ("psi", psi), ("rho", rho)))
    cpsi, spsi = np.cos(psi), np.sin(psi)
    crho, srho = np.cos(rho), np.sin(rho)
    dx = P[..., 0] - (x + mount_height * srho * cpsi)
    dy = P[..., 1] - (y + mount_height * srho * spsi)
    dz = P[..., 2] - (axle_height + mount_height * crho)
    f = cpsi * dx + spsi * dy
    left = -spsi * dx + cpsi * dy
    xc = -left
    yc = -(srho * f + crho * dz)
    zc = crho * f - srho * dz
    front = zc > 0.0
    safe = np.where(front, zc, 1.0)
    h = np.where(front, focal_px * xc / safe, np.nan)
    n = np.where(front, focal_px * yc / safe, np.nan)
    vis = visible_mask(h, n, zc, h_limits, n_limits)
    return Projection(h, n, zc, vis)


def project_points(points: Any, state: Any, camera: Any, robot: Any) -> Projection:
    """Project world points for robot state(s) with the given camera and robot parameters.

    Parameters
    ----------
    points : array_like, shape (P, 3) or (..., 3)
        World points [m] (e.g. :func:`wipservo.vision.landmark_points`).
    state : array_like, shape (9,) or (T, 9)
        Robot state(s) s = [x, y, psi, rho, v, omega, rhodot, theta_lw, theta_rw].
    camera : CameraParams
        Intrinsics, image limits and ``mount_height``.
    robot : WIPParams
        Its ``wheel_radius`` is the axle height.

    Returns
    -------
    Projection
        Arrays of shape ``state.shape[:-1] + points.shape[:-1]``.
    """
    s = as_float_array("project_points", "state", state)
    if s.ndim < 1 or s.shape[-1] < 4:
        raise InputError(f"project_points.state: expected shape (..., 9), got {s.shape}")
    P = as_float_array("project_points", "points", points)
    extra = (None,) * (P.ndim - 1)
    idx = (Ellipsis,) + extra
    x, y, psi, rho = (s[..., k][idx] for k in range(4))
    return project_world_points(
        P, x, y, psi, rho, focal_px=camera.focal_px, axle_height=robot.wheel_radius,
        mount_height=camera.mount_height, h_limits=camera.h_limits, n_limits=camera.n_limits,
    )
