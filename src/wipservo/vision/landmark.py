"""The five-dot landmark of equations.md 5.1, the range sensor and the true pose errors.

Dot order and labels (:data:`DOT_LABELS`): index 0 is the centre; the corners are at
centre +- (b/2) t_L +- (b/2) z, where t_L = [-sin(facing), cos(facing), 0] is the plane
tangent. Seen from the front (from the side the normal points to), +t_L is to the
viewer's **right**, so the "plus" column appears at larger h:

====  ================  =====================
idx   label             offset (t_L, z)
====  ================  =====================
0     ``centre``        (0, 0)
1     ``top_plus``      (+b/2, +b/2)
2     ``top_minus``     (-b/2, +b/2)
3     ``bottom_minus``  (-b/2, -b/2)
4     ``bottom_plus``   (+b/2, -b/2)
====  ================  =====================
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..errors import InputError
from ..params._validate import check_real
from ..params.landmark import LandmarkParams
from ._checks import as_float_array

__all__ = [
    "DOT_LABELS",
    "CENTRE",
    "PLUS_COLUMN",
    "MINUS_COLUMN",
    "landmark_dots",
    "landmark_points",
    "range_to_landmark",
    "true_polar_pose",
]

DOT_LABELS: tuple[str, ...] = ("centre", "top_plus", "top_minus", "bottom_minus", "bottom_plus")
CENTRE = 0
PLUS_COLUMN: tuple[int, int] = (1, 4)
MINUS_COLUMN: tuple[int, int] = (2, 3)
_OFFSETS = ((0.0, 0.0), (0.5, 0.5), (-0.5, 0.5), (-0.5, -0.5), (0.5, -0.5))


def landmark_dots(centre_xyz: Any, facing: float, size: float) -> np.ndarray:
    """World coordinates of the five dots of a landmark.

    Parameters
    ----------
    centre_xyz : array_like, shape (3,)
        World position of the centre dot [m].
    facing : float
        Direction of the plane normal theta* [rad, CCW from world x].
    size : float
        Side b of the square [m] (> 0).

    Returns
    -------
    numpy.ndarray, shape (5, 3)
        Dots in the order of :data:`DOT_LABELS`.
    """
    c = as_float_array("landmark_dots", "centre_xyz", centre_xyz)
    if c.shape != (3,):
        raise InputError(f"landmark_dots.centre_xyz: expected shape (3,), got {c.shape}")
    facing = check_real("landmark_dots", "facing", facing)
    size = check_real("landmark_dots", "size", size, low=0.0)
    t = np.array([-math.sin(facing), math.cos(facing), 0.0])
    z = np.array([0.0, 0.0, 1.0])
    return np.array([c + size * (a * t + b * z) for a, b in _OFFSETS])


def landmark_points(
    landmark: LandmarkParams | None = None, camera: Any = None, robot: Any = None
) -> np.ndarray:
    """The five dots of ``landmark`` in world coordinates, shape (5, 3).

    Parameters
    ----------
    landmark : LandmarkParams, optional
        Defaults to ``LandmarkParams()`` (at the origin, facing +y, b = 0.3 m).
    camera, robot : CameraParams, WIPParams, optional
        Needed when ``landmark.height`` is ``None``: the centre is then put at the camera
        height at rho = 0, ``robot.wheel_radius + camera.mount_height``.
    """
    lm = LandmarkParams() if landmark is None else landmark
    height = lm.resolved_height(camera, robot)
    return landmark_dots((lm.position_xy[0], lm.position_xy[1], height), lm.facing, lm.size)


def range_to_landmark(x: Any, y: Any, landmark: LandmarkParams | None = None) -> np.ndarray:
    """Range measurement r: horizontal distance from the axle midpoint to the landmark centre.

    Parameters
    ----------
    x, y : float or array_like
        Axle-midpoint position(s) [m]; broadcast.
    landmark : LandmarkParams, optional
        Defaults to ``LandmarkParams()``.

    Returns
    -------
    numpy.ndarray
        r [m] (0-d for scalar input).
    """
    lm = LandmarkParams() if landmark is None else landmark
    x = as_float_array("range_to_landmark", "x", x)
    y = as_float_array("range_to_landmark", "y", y)
    return np.hypot(x - lm.position_xy[0], y - lm.position_xy[1])


def true_polar_pose(
    x: Any, y: Any, psi: Any, landmark: LandmarkParams | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ground-truth polar pose about the landmark (equations.md 6.2).

    Returns
    -------
    r : numpy.ndarray
        Range [m].
    theta_error : numpy.ndarray
        theta_tilde = wrap(theta - theta*) in [-pi, pi), theta the polar angle of the axle
        about the landmark centre and theta* = ``landmark.facing``.
    beta : numpy.ndarray
        Bearing of the landmark centre from the axle, CCW from the heading,
        wrap(theta + pi - psi).
    """
    lm = LandmarkParams() if landmark is None else landmark
    dx = as_float_array("true_polar_pose", "x", x) - lm.position_xy[0]
    dy = as_float_array("true_polar_pose", "y", y) - lm.position_xy[1]
    psi = as_float_array("true_polar_pose", "psi", psi)
    theta = np.arctan2(dy, dx)
    r = np.hypot(dx, dy)
    wrap = lambda a: (a + np.pi) % (2.0 * np.pi) - np.pi  # noqa: E731
    return r, wrap(theta - lm.facing), wrap(theta + np.pi - psi)
