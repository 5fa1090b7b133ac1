r"""Interaction matrices (image Jacobians) for xi = [v, omega, rho_dot] (equations.md 5.3).

Derivation of the full form [DERIVED]. On the pitching body the camera centre is
c = p_axle + h_c z_b' and the camera axes are x_c = -y_b, y_c = -z_b', z_c = x_b'. The robot
velocity xi = [v, omega, rho_dot] gives the camera, in world coordinates,

* linear velocity  c_dot = v x_b + omega z x (h_c sin(rho) x_b) + h_c rho_dot x_b'
  = v x_b + omega h_c sin(rho) y_b + h_c rho_dot x_b',
* angular velocity w = omega z + rho_dot y_b.

Expressed in the camera frame (V = R_cw c_dot, W = R_cw w):

    V_x = -h_c sin(rho) omega,   V_y = -sin(rho) v,   V_z = cos(rho) v + h_c rho_dot,
    W_x = -rho_dot,              W_y = -cos(rho) omega, W_z = -sin(rho) omega.

(The pitch-induced translation h_c rho_dot is along the optical axis at every rho.) Pushing
this twist through the standard 6-DOF point interaction matrix in pixels (static point,
moving camera; depth Z along the optical axis),

    h_dot = -lambda V_x/Z + h V_z/Z + (h n/lambda) W_x - ((lambda^2+h^2)/lambda) W_y + n W_z
    n_dot = -lambda V_y/Z + n V_z/Z + ((lambda^2+n^2)/lambda) W_x - (h n/lambda) W_y - h W_z,

gives the columns

    v:       [ h cos(rho)/Z ;  (n cos(rho) + lambda sin(rho))/Z ]
    omega:   [ ((lambda^2+h^2)/lambda) cos(rho) - n sin(rho) + lambda h_c sin(rho)/Z ;
               (h n/lambda) cos(rho) + h sin(rho) ]
    rho_dot: [ -h n/lambda + h h_c/Z ;  -(lambda^2+n^2)/lambda + n h_c/Z ].

At rho = 0 and h_c = 0 this is the paper's eq. (26) with its v column's sign corrected
(+h/Z, +n/Z): :func:`interaction_matrix`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..params._validate import check_real
from ._checks import as_float_array, check_depth, check_focal

__all__ = [
    "interaction_matrix",
    "interaction_matrix_full",
    "interaction_matrix_6dof",
    "camera_twist_matrix",
]


def interaction_matrix(h: Any, n: Any, Z: Any, focal_px: float) -> np.ndarray:
    """The paper's interaction matrix, eq. (26), with the v column's sign corrected.

    For a camera centre on the pitch and yaw axes at rho = 0 (equations.md 5.3)::

        [h_dot]   [ h/Z  (lambda^2+h^2)/lambda   -h n/lambda            ] [v      ]
        [n_dot] = [ n/Z  h n/lambda              -(lambda^2+n^2)/lambda ] [omega  ]
                                                                          [rho_dot]

    Parameters
    ----------
    h, n : float or array_like
        Pixel coordinates from the principal point (h right, n down) [px].
    Z : float or array_like
        Depth of the point along the optical axis [m] (finite, > 0).
    focal_px : float
        Focal length lambda [px] (> 0).

    Returns
    -------
    numpy.ndarray, shape (..., 2, 3)
        ``...`` is the broadcast shape of h, n and Z.

    Raises
    ------
    ValueError
        Naming ``focal_px`` or ``Z`` when they are not finite and positive.
    """
    lam = check_focal("interaction_matrix", focal_px)
    Z = check_depth("interaction_matrix", Z)
    h = as_float_array("interaction_matrix", "h", h)
    n = as_float_array("interaction_matrix", "n", n)
    h, n, Z = np.broadcast_arrays(h, n, Z)
    L = np.empty(h.shape + (2, 3))
    L[..., 0, 0] = h / Z
    L[..., 0, 1] = (lam * lam + h * h) / lam
    L[..., 0, 2] = -h * n / lam
    L[..., 1, 0] = n / Z
    L[..., 1, 1] = h * n / lam
    L[..., 1, 2] = -(lam * lam + n * n) / lam
    return L


def interaction_matrix_full(
    h: Any, n: Any, Z: Any, focal_px: float, rho: Any = 0.0, mount_height: float = 0.0
) -> np.ndarray:
    """Exact interaction matrix for xi = [v, omega, rho_dot] on the pitching body.

    Includes the camera offset h_c along the body axis and the pitched camera
    (equations.md 5.3 (a), (b)); exact at any rho. See the module docstring for the
    derivation and the closed-form columns.

    Parameters
    ----------
    h, n : float or array_like
        Pixel coordinates in the (pitched) camera [px].
    Z : float or array_like
        Depth along the optical axis [m] (finite, > 0).
    focal_px : float
        Focal length lambda [px] (> 0).
    rho : float or array_like
        Pitch angle [rad] (forward > 0); broadcast with h, n, Z.
    mount_height : float
        Camera distance from the axle along the body axis h_c [m] (>= 0).

    Returns
    -------
    numpy.ndarray, shape (..., 2, 3)
    """
    lam = check_focal("interaction_matrix_full", focal_px)
    Z = check_depth("interaction_matrix_full", Z)
    hc = check_real("interaction_matrix_full", "mount_height", mount_height, low=0.0,
                    low_inclusive=True)
    h = as_float_array("interaction_matrix_full", "h", h)
    n = as_float_array("interaction_matrix_full", "n", n)
    rho = as_float_array("interaction_matrix_full", "rho", rho)
    h, n, Z, rho = np.broadcast_arrays(h, n, Z, rho)
    c, s = np.cos(rho), np.sin(rho)
    L = np.empty(h.shape + (2, 3))
    L[..., 0, 0] = h * c / Z
    L[..., 1, 0] = (n * c + lam * s) / Z
    L[..., 0, 1] = (lam * lam + h * h) / lam * c - n * s + lam * hc * s / Z
    L[..., 1, 1] = h * n / lam * c + h * s
    L[..., 0, 2] = -h * n / lam + h * hc / Z
    L[..., 1, 2] = -(lam * lam + n * n) / lam + n * hc / Z
    return L


def interaction_matrix_6dof(h: Any, n: Any, Z: Any, focal_px: float) -> np.ndarray:
    """Standard point interaction matrix in pixels for the camera twist [V_x, V_y, V_z,
    W_x, W_y, W_z] (camera frame, static point), shape (..., 2, 6)."""
    lam = check_focal("interaction_matrix_6dof", focal_px)
    Z = check_depth("interaction_matrix_6dof", Z)
    h = as_float_array("interaction_matrix_6dof", "h", h)
    n = as_float_array("interaction_matrix_6dof", "n", n)
    h, n, Z = np.broadcast_arrays(h, n, Z)
    L = np.zeros(h.shape + (2, 6))
    L[..., 0, 0] = -lam / Z
    L[..., 0, 2] = h / Z
    L[..., 0, 3] = h * n / lam
    L[..., 0, 4] = -(lam * lam + h * h) / lam
    L[..., 0, 5] = n
    L[..., 1, 1] = -lam / Z
    L[..., 1, 2] = n / Z
    L[..., 1, 3] = (lam * lam + n * n) / lam
    L[..., 1, 4] = -h * n / lam
    L[..., 1, 5] = -h
    return L


def camera_twist_matrix(rho: Any = 0.0, mount_height: float = 0.0) -> np.ndarray:
    """Map xi = [v, omega, rho_dot] to the camera twist [V; W] in camera coordinates.

    Returns
    -------
    numpy.ndarray, shape (..., 6, 3)
        So that ``interaction_matrix_6dof(...) @ camera_twist_matrix(rho, h_c)`` equals
        :func:`interaction_matrix_full`.
    """
    hc = check_real("camera_twist_matrix", "mount_height", mount_height, low=0.0,
                    low_inclusive=True)
    rho = as_float_array("camera_twist_matrix", "rho", rho)
    c, s = np.cos(rho), np.sin(rho)
    T = np.zeros(rho.shape + (6, 3))
    T[..., 0, 1] = -hc * s
    T[..., 1, 0] = -s
    T[..., 2, 0] = c
    T[..., 2, 2] = hc
    T[..., 3, 2] = -1.0
    T[..., 4, 1] = -c
    T[..., 5, 1] = -s
    return T
