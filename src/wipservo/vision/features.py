"""Feature sets and image measurements for the servo controllers (equations.md 5.2, 5.5).

* bearing of a feature, beta = -atan(h/lambda) (CCW positive; use pitch-corrected h);
* horizontal-only features and the h-only IBVS law [v, omega] = -k L_h^+ (h - h*);
* planar triangulation of theta_tilde = theta - theta* from three bearings and the range;
* :func:`features_over_trajectory`, raw and corrected features along a state trajectory.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import InputError
from ..params._validate import check_real
from ..params.landmark import LandmarkParams
from . import _kernels
from ._checks import as_float_array, check_depth, check_focal
from .camera import project_points
from .correction import PITCH_METHODS, pitch_correct
from .landmark import CENTRE, DOT_LABELS, MINUS_COLUMN, PLUS_COLUMN, landmark_points

__all__ = [
    "bearing",
    "depth_from_range",
    "horizontal_features",
    "h_only_interaction_matrix",
    "h_only_ibvs",
    "estimate_theta_error",
    "estimate_theta_candidates",
    "theta_error_from_features",
    "FeatureTrack",
    "features_over_trajectory",
]


def bearing(h: Any, focal_px: float) -> np.ndarray:
    """Bearing of a feature, beta = -atan(h/lambda) [rad], CCW positive (5.2).

    Parameters
    ----------
    h : float or array_like
        Horizontal pixel coordinate (pitch-corrected for a level bearing) [px].
    focal_px : float
        Focal length lambda [px] (> 0).
    """
    lam = check_focal("bearing", focal_px)
    return -np.arctan(as_float_array("bearing", "h", h) / lam)


def depth_from_range(r: Any, beta: Any) -> np.ndarray:
    """Depth of the landmark centre along a level optical axis, Z = r cos(beta) [m].

    Exact when the camera centre is above the axle (rho = 0); with pitch the camera sits
    ``mount_height * sin(rho)`` ahead of the axle, which this ignores.
    """
    return as_float_array("depth_from_range", "r", r) * np.cos(
        as_float_array("depth_from_range", "beta", beta))


def horizontal_features(h: Any, indices: tuple[int, ...] = (PLUS_COLUMN[0], MINUS_COLUMN[0])
                        ) -> np.ndarray:
    """The horizontal-only feature vector: h of the chosen dots (5.5).

    Parameters
    ----------
    h : array_like, shape (..., 5)
        h of the landmark dots (raw or corrected) in :data:`DOT_LABELS` order.
    indices : tuple of int
        Which dots; the default uses one dot of each column (``top_plus``, ``top_minus``),
        which have distinct h whenever the landmark is seen.

    Returns
    -------
    numpy.ndarray, shape (..., len(indices))
    """
    h = as_float_array("horizontal_features", "h", h)
    return h[..., list(indices)]


def h_only_interaction_matrix(h: Any, Z: Any, focal_px: float) -> np.ndarray:
    """Rows [h_i/Z_i, (lambda^2 + h_i^2)/lambda] of L_h for [v, omega] (5.5).

    Parameters
    ----------
    h, Z : array_like, shape (..., k)
        Horizontal coordinates [px] and depths [m] of k features; broadcast.
    focal_px : float
        Focal length [px] (> 0).

    Returns
    -------
    numpy.ndarray, shape (..., k, 2)
    """
    lam = check_focal("h_only_interaction_matrix", focal_px)
    Z = check_depth("h_only_interaction_matrix", Z)
    h = as_float_array("h_only_interaction_matrix", "h", h)
    h, Z = np.broadcast_arrays(h, Z)
    return np.stack([h / Z, (lam * lam + h * h) / lam], axis=-1)


def h_only_ibvs(h: Any, h_star: Any, Z: Any, focal_px: float, gain: float = 1.0
                ) -> np.ndarray:
    """The h-only IBVS law [v, omega] = -k L_h^{-1} (h - h*) (5.5).

    With two features L_h is square and inverted; with more, its pseudo-inverse is used.
    In closed loop (kinematic, at rho = 0) this gives h_dot = -k (h - h*).

    Parameters
    ----------
    h, h_star : array_like, shape (..., k), k >= 2
        Current and goal horizontal coordinates [px].
    Z : array_like, shape (..., k)
        Depths of the features [m] (> 0).
    focal_px : float
        Focal length [px] (> 0).
    gain : float
        k [1/s] (> 0).

    Returns
    -------
    numpy.ndarray, shape (..., 2)
        [v, omega].

    Raises
    ------
    ValueError
        If L_h is singular (e.g. equal h of the two features); the message names ``h``.
    """
    k = check_real("h_only_ibvs", "gain", gain, low=0.0)
    L = h_only_interaction_matrix(h, Z, focal_px)
    if L.shape[-2] < 2:
        raise InputError(f"h_only_ibvs.h: need at least 2 features, got {L.shape[-2]}")
    e = as_float_array("h_only_ibvs", "h", h) - as_float_array("h_only_ibvs", "h_star", h_star)
    e = np.broadcast_to(e, L.shape[:-1])
    if L.shape[-2] == 2:
        det = L[..., 0, 0] * L[..., 1, 1] - L[..., 0, 1] * L[..., 1, 0]
        scale = np.abs(L[..., 0, 0] * L[..., 1, 1]) + np.abs(L[..., 0, 1] * L[..., 1, 0])
        if np.any(~(np.abs(det) > 1e-12 * scale)):
            raise InputError("h_only_ibvs.h: L_h is singular (features with equal h, or "
                             "h1 h2 = lambda^2); choose two dots with distinct h")
        return -k * np.linalg.solve(L, e[..., None])[..., 0]
    return -k * (np.linalg.pinv(L) @ e[..., None])[..., 0]


def estimate_theta_error(
    beta_c: float,
    beta_plus: float,
    beta_minus: float,
    r: float,
    size: float = 0.3,
    camera_forward_offset: float = 0.0,
) -> float:
    """Angular position error theta_tilde = theta - theta* by planar triangulation (5.2).

    Parameters
    ----------
    beta_c, beta_plus, beta_minus : float
        Level (pitch-corrected) bearings [rad, CCW] of the landmark centre, of the dot
        column at +(b/2) t_L (``top_plus``/``bottom_plus``) and of the column at -(b/2) t_L.
    r : float
        Range from the axle midpoint to the landmark centre [m] (> 0).
    size : float
        Landmark side b [m] (> 0).
    camera_forward_offset : float
        Horizontal offset of the camera centre ahead of the axle,
        ``mount_height * sin(rho)`` [m]; 0 (the default) is exact at rho = 0.

    Returns
    -------
    float
        theta_tilde in [-pi, pi]; ``nan`` if the bearings admit no consistent geometry.
        The landmark may be seen from either side (a transparent target).
    """
    r = check_real("estimate_theta_error", "r", r, low=0.0)
    size = check_real("estimate_theta_error", "size", size, low=0.0)
    off = check_real("estimate_theta_error", "camera_forward_offset", camera_forward_offset)
    return _kernels.triangulate_theta_error(float(beta_c), float(beta_plus), float(beta_minus),
                                            r, size, off)


def estimate_theta_candidates(
    beta_c: float,
    beta_plus: float,
    beta_minus: float,
    r: float,
    size: float = 0.3,
    camera_forward_offset: float = 0.0,
) -> tuple[float, float, float, float, float]:
    """Both triangulation roots of theta_tilde and the root's conditioning (5.2).

    The validated wrapper of :func:`wipservo.vision._kernels.triangulate_theta_candidates`
    (parameters as :func:`estimate_theta_error`).

    Returns
    -------
    (theta_1, res_1, theta_2, res_2, quality) : tuple of float
        ``theta_1`` is :func:`estimate_theta_error`'s value (the root whose opposite
        column matches ``beta_minus``), ``theta_2`` the other root (close to the mirror
        -theta_1; ``nan`` if there is none), ``res_*`` their opposite-column bearing
        residuals [rad] and ``quality`` in [0, 1] the conditioning of the root (1 edge-on,
        0 where the ray to the ``+`` column is tangent, near face-on).
    """
    r = check_real("estimate_theta_candidates", "r", r, low=0.0)
    size = check_real("estimate_theta_candidates", "size", size, low=0.0)
    off = check_real("estimate_theta_candidates", "camera_forward_offset",
                     camera_forward_offset)
    return _kernels.triangulate_theta_candidates(float(beta_c), float(beta_plus),
                                                 float(beta_minus), r, size, off)


def theta_error_from_features(
    h_corrected: Any,
    r: float,
    focal_px: float,
    size: float = 0.3,
    camera_forward_offset: float = 0.0,
) -> float:
    """theta_tilde from the five pitch-corrected h of the landmark dots and the range.

    Uses the centre dot and the mean h of each dot column (top and bottom of a column have
    equal corrected h); see :func:`estimate_theta_error`.

    Parameters
    ----------
    h_corrected : array_like, shape (5,)
        Pitch-corrected h in :data:`DOT_LABELS` order [px].
    r, focal_px, size, camera_forward_offset
        As in :func:`estimate_theta_error`; ``focal_px`` > 0.
    """
    lam = check_focal("theta_error_from_features", focal_px)
    h = as_float_array("theta_error_from_features", "h_corrected", h_corrected)
    if h.shape != (len(DOT_LABELS),):
        raise InputError(f"theta_error_from_features.h_corrected: expected shape (5,), "
                         f"got {h.shape}")
    hp = 0.5 * (h[PLUS_COLUMN[0]] + h[PLUS_COLUMN[1]])
    hm = 0.5 * (h[MINUS_COLUMN[0]] + h[MINUS_COLUMN[1]])
    return estimate_theta_error(
        _kernels.bearing_point(float(h[CENTRE]), lam), _kernels.bearing_point(float(hp), lam),
        _kernels.bearing_point(float(hm), lam), r, size, camera_forward_offset)


@dataclass(frozen=True)
class FeatureTrack:
    """Landmark features along a state trajectory (output of :func:`features_over_trajectory`).

    Attributes
    ----------
    h, n : numpy.ndarray, shape (T, 5)
        Raw features in the pitched camera [px] (``nan`` behind the camera).
    h_corrected, n_corrected : numpy.ndarray, shape (T, 5)
        Pitch-corrected features [px].
    visible : numpy.ndarray of bool, shape (T, 5)
        Visibility of the raw features (image-border rule of :mod:`wipservo.vision.camera`).
    depth : numpy.ndarray, shape (T, 5)
        Depth along the pitched optical axis [m].
    range_m : numpy.ndarray, shape (T,)
        Range from the axle to the landmark centre [m].
    method : str
        The pitch-correction method used.
    labels : tuple of str
        Dot labels (:data:`DOT_LABELS`).
    """

    h: np.ndarray
    n: np.ndarray
    h_corrected: np.ndarray
    n_corrected: np.ndarray
    visible: np.ndarray
    depth: np.ndarray
    range_m: np.ndarray
    method: str
    labels: tuple[str, ...] = DOT_LABELS


def features_over_trajectory(
    states: Any,
    camera: Any,
    landmark: LandmarkParams | None,
    robot_params: Any,
    method: str = "exact",
    rho_measured: Any = None,
) -> FeatureTrack:
    """Raw and pitch-corrected landmark features for every state of a trajectory.

    Parameters
    ----------
    states : array_like, shape (T, 9) or (9,)
        Robot states s = [x, y, psi, rho, v, omega, rho_dot, theta_lw, theta_rw].
    camera : CameraParams
    landmark : LandmarkParams or None
        ``None`` uses ``LandmarkParams()`` (at camera height).
    robot_params : WIPParams
    method : {"exact", "first_order"}
        Pitch-correction method (:func:`wipservo.vision.pitch_correct`).
    rho_measured : array_like, shape (T,), optional
        Pitch used for the correction (e.g. a noisy sensor); default the true rho.

    Returns
    -------
    FeatureTrack
        Arrays with a leading time axis of length T (T = 1 for a single state).
    """
    if method not in PITCH_METHODS:
        raise InputError(f"features_over_trajectory.method = {method!r}: expected one of "
                         f"{', '.join(PITCH_METHODS)}")
    s = np.atleast_2d(as_float_array("features_over_trajectory", "states", states))
    if s.ndim != 2 or s.shape[1] < 4:
        raise InputError(f"features_over_trajectory.states: expected shape (T, 9), "
                         f"got {s.shape}")
    lm = LandmarkParams() if landmark is None else landmark
    pts = landmark_points(lm, camera, robot_params)
    proj = project_points(pts, s, camera, robot_params)
    rho = s[:, 3] if rho_measured is None else np.broadcast_to(
        as_float_array("features_over_trajectory", "rho_measured", rho_measured), s.shape[:1])
    hc, nc = pitch_correct(proj.h, proj.n, rho[:, None], camera.focal_px, method=method)
    rng = np.hypot(s[:, 0] - lm.position_xy[0], s[:, 1] - lm.position_xy[1])
    return FeatureTrack(h=proj.h, n=proj.n, h_corrected=hc, n_corrected=nc,
                        visible=proj.visible, depth=proj.depth, range_m=rng, method=method)
