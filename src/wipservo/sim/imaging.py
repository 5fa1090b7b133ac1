"""The rendered camera inside the loop: sensor noise, the ROI measurement, full frames.

The branch ``I[I_CAMERA_MODEL] == CAMERA_RENDERED`` of
:func:`wipservo.sim.stages.measure_frame` calls :func:`render_detect_roi`: for each dot
it renders only a region of interest around the dot's predicted image (the renderer of
:mod:`wipservo.vision.render`), applies the sensor (:func:`sensor_dn`) and detects the
blob there (:func:`wipservo.vision.render.detect_blob`); the labelled centroids and
validity flags go to ``X_FH``, ``X_FN``, ``X_FVIS`` and the rest of the stage (pitch
correction, bearing, triangulation, tracker) runs unchanged. The region's label is the
dot it was rendered for (the correspondence a tracking detector gets from its
prediction). Overlapping regions of close dots are rendered (and their noise drawn)
once per region. :func:`render_frame` renders the whole image (the OpenCV detector's
input, the animation's camera panel). All of it is plain Python that numba compiles
(:mod:`wipservo.sim._jit`), so both modes give the same bits.
"""

from __future__ import annotations

import math

import numpy as np

from .._jitable import jitable
from ..vision.render import (
    IM_CX,
    IM_CY,
    IM_DOT_R,
    IM_EXPOSURE,
    IM_GAIN,
    IM_H,
    IM_K1,
    IM_K2,
    IM_MARGIN,
    IM_MIN_AREA,
    IM_READ_E,
    IM_SHOT,
    IM_THRESH,
    IM_W,
    N_IMG,
    blob_holds_other_dot,
    detect_blob,
    exposure_poses,
    predict_dot,
    render_patch,
    undistort_point,
)
from .layout import (
    N_DOTS,
    P_AXLE,
    P_FACING,
    P_IMG,
    P_IMG_DOTS,
    P_LAM,
    P_MOUNT,
    P_PTS,
    X_FH,
    X_FN,
    X_FVIS,
    X_RNG_CAM,
    X_S,
)
from .rng import rng_normal

__all__ = ["sensor_dn", "roi_window", "roi_windows", "roi_detect_image",
           "render_detect_roi", "render_frame", "predicted_dots",
           "DETECT_CODES"]

_NAN = math.nan
#: Detector result codes (:func:`roi_window`, :func:`~wipservo.vision.render.detect_blob`).
DETECT_CODES = ("found", "no dark pixel", "cut by the image border", "merged / too large",
                "too small", "behind the camera", "outside the image")


@jitable
def sensor_dn(out: np.ndarray, G: np.ndarray, X: np.ndarray, rng_off: int) -> None:
    """Electrons -> 8-bit DN in place: shot noise, read noise, gain, rounding, saturation.

    Shot noise (Gaussian approximation of the Poisson count: variance = mean electrons)
    and read noise (variance ``read_noise**2``) are independent Gaussians, so their sum
    is one Gaussian of variance mean + read_noise**2: one normal deviate per pixel, in
    row-major order, from the stream at ``X[rng_off:]``.
    """
    gain, read_e = G[IM_GAIN], G[IM_READ_E]
    shot = G[IM_SHOT] != 0.0
    var_read = read_e * read_e
    for i in range(out.shape[0]):
        for j in range(out.shape[1]):
            e = out[i, j]
            var = var_read + (e if shot and e > 0.0 else 0.0)
            if var > 0.0:
                e += math.sqrt(var) * rng_normal(X, rng_off)
            dn = math.floor(e / gain + 0.5)
            out[i, j] = 0.0 if dn < 0.0 else (255.0 if dn > 255.0 else dn)


@jitable
def roi_window(G: np.ndarray, px: float, py: float, pz: float, s: np.ndarray,
               axle_h: float, mount_h: float, lam: float
               ) -> tuple[int, int, int, int, float, float, int]:
    """The region of interest of one dot: rows i0:i1, columns j0:j1, prediction, code.

    The region spans the dot's predicted outline (radius lambda R / Z, widened by 30 %)
    at the start, middle and end of the exposure, plus ``margin`` pixels, clipped to the
    image; ``s`` is the plant state (pose at the frame time, and its rates). The
    prediction (pc, pr) is the mid-exposure centre in continuous image coordinates. Code
    0, or 5 (behind the camera), 6 (outside the image), 3 (too close: over 400 px).
    """
    x, y, psi, rho = s[0], s[1], s[2], s[3]
    v, w, rd = s[4], s[5], s[6]
    half_e = 0.5 * G[IM_EXPOSURE]
    c_lo = r_lo = math.inf
    c_hi = r_hi = -math.inf
    pc = pr = _NAN
    for k in range(3):
        tau = (k - 1) * half_e
        col, row, zc = predict_dot(G, px, py, pz, x + v * math.cos(psi) * tau,
                                   y + v * math.sin(psi) * tau, psi + w * tau, rho + rd * tau,
                                   axle_h, mount_h, lam)
        if not zc > 0.0:
            return 0, 0, 0, 0, _NAN, _NAN, 5
        rad = 1.3 * lam * G[IM_DOT_R] / zc + G[IM_MARGIN]
        c_lo, c_hi = min(c_lo, col - rad), max(c_hi, col + rad)
        r_lo, r_hi = min(r_lo, row - rad), max(r_hi, row + rad)
        if k == 1:
            pc, pr = col, row
    W, H = int(G[IM_W]), int(G[IM_H])
    if not (c_hi > 0.0 and r_hi > 0.0 and c_lo < W and r_lo < H):
        return 0, 0, 0, 0, pc, pr, 6
    j0, j1 = max(0, int(math.floor(c_lo))), min(W, int(math.ceil(c_hi)))
    i0, i1 = max(0, int(math.floor(r_lo))), min(H, int(math.ceil(r_hi)))
    if j1 - j0 > 400 or i1 - i0 > 400:  # closer than the detector is meant for
        return 0, 0, 0, 0, pc, pr, 3
    return i0, i1, j0, j1, pc, pr, 0


@jitable
def _detect_blob_hn(G: np.ndarray, img: np.ndarray, i0: int, j0: int, pc: float, pr: float,
                    lam: float) -> tuple[float, float, int, float, float, float]:
    """(h, n, code) of the region's blob and its distorted centroid (col, row) and area."""
    work = np.empty(img.shape[0] * img.shape[1], dtype=np.int64)
    col, row, area, code = detect_blob(img, i0, j0, int(G[IM_W]), int(G[IM_H]), pc, pr,
                                       G[IM_THRESH], G[IM_MIN_AREA], work)
    if code != 0:
        return _NAN, _NAN, code, col, row, area
    xu, yu = undistort_point((col - G[IM_CX]) / lam, (row - G[IM_CY]) / lam, G[IM_K1],
                             G[IM_K2])
    return lam * xu, lam * yu, 0, col, row, area


@jitable
def roi_windows(P: np.ndarray, X: np.ndarray) -> np.ndarray:
    """Every dot's :func:`roi_window` at the state in ``X``: rows (i0, i1, j0, j1, pc, pr,
    code), shape (5, 7)."""
    G = P[P_IMG:P_IMG + N_IMG]
    s = X[X_S:X_S + 9]
    win = np.empty((N_DOTS, 7))
    for i in range(N_DOTS):
        o = P_PTS + 3 * i
        i0, i1, j0, j1, pc, pr, code = roi_window(G, P[o], P[o + 1], P[o + 2], s, P[P_AXLE],
                                                  P[P_MOUNT], P[P_LAM])
        win[i, 0], win[i, 1], win[i, 2], win[i, 3] = i0, i1, j0, j1
        win[i, 4], win[i, 5], win[i, 6] = pc, pr, code
    return win


@jitable
def _merged(win: np.ndarray, i: int, col: float, row: float, area: float) -> bool:
    """:func:`~wipservo.vision.render.blob_holds_other_dot` with the windows' predictions
    (nan behind the camera)."""
    return blob_holds_other_dot(win[:, 4], win[:, 5], i, col, row, area)


@jitable
def _detect_in_window(G: np.ndarray, img: np.ndarray, win: np.ndarray, i: int,
                      lam: float) -> tuple[float, float, int]:
    """Dot ``i``'s blob in its region ``img`` (rows/cols from ``win[i]``): (h, n, code);
    a blob that holds another dot's prediction is rejected as merged (code 3)."""
    i0, j0 = int(win[i, 0]), int(win[i, 2])
    h, n, code, col, row, area = _detect_blob_hn(G, img, i0, j0, win[i, 4], win[i, 5], lam)
    if code == 0 and _merged(win, i, col, row, area):
        return _NAN, _NAN, 3
    return h, n, code


@jitable
def roi_detect_image(P: np.ndarray, X: np.ndarray, img: np.ndarray, out: np.ndarray) -> None:
    """The ROI detector on a whole image ``img``: (h, n, code) of each dot into ``out``.

    The same windows and detection as the loop's :func:`render_detect_roi`, on given
    pixels (the agreement check with the OpenCV detector on the same images).
    """
    G = P[P_IMG:P_IMG + N_IMG]
    win = roi_windows(P, X)
    for i in range(N_DOTS):
        code = int(win[i, 6])
        if code != 0:
            out[i, 0] = out[i, 1] = _NAN
            out[i, 2] = code
            continue
        i0, i1, j0, j1 = int(win[i, 0]), int(win[i, 1]), int(win[i, 2]), int(win[i, 3])
        h, n, c = _detect_in_window(G, img[i0:i1, j0:j1], win, i, P[P_LAM])
        out[i, 0], out[i, 1], out[i, 2] = h, n, c


@jitable
def render_detect_roi(P: np.ndarray, X: np.ndarray) -> None:
    """The ROI camera of one frame: each dot's detection into ``X_FH``/``X_FN``/``X_FVIS``.

    An undetected dot gets ``nan`` coordinates and visibility 0.
    """
    G = P[P_IMG:P_IMG + N_IMG]
    dots = P[P_IMG_DOTS:P_IMG_DOTS + 2 * N_DOTS].reshape((N_DOTS, 2))
    s = X[X_S:X_S + 9]
    lam = P[P_LAM]
    poses = exposure_poses(G, s, P[P_AXLE], P[P_MOUNT], P[P_PTS], P[P_PTS + 1],
                           P[P_PTS + 2], P[P_FACING])
    # every dot's window first: a region renders only the dots whose windows meet it
    # (each window holds its dot's whole image over the exposure), not all five
    win = roi_windows(P, X)
    near = np.empty((N_DOTS, 2))
    for i in range(N_DOTS):
        h = n = _NAN
        code = int(win[i, 6])
        if code == 0:
            i0, i1, j0, j1 = int(win[i, 0]), int(win[i, 1]), int(win[i, 2]), int(win[i, 3])
            m = 0
            for k in range(N_DOTS):
                # a dot behind the camera or off the image cannot reach this region; one
                # too close for a window (code 3) may cover it
                if win[k, 6] == 3.0 or (win[k, 6] == 0.0 and (
                        win[k, 0] < i1 and win[k, 1] > i0 and win[k, 2] < j1
                        and win[k, 3] > j0)):
                    near[m, 0], near[m, 1] = dots[k, 0], dots[k, 1]
                    m += 1
            patch = np.empty((i1 - i0, j1 - j0))
            render_patch(G, near[:m], poses, lam, patch, i0, j0)
            sensor_dn(patch, G, X, X_RNG_CAM)
            h, n, code = _detect_in_window(G, patch, win, i, lam)
        X[X_FH + i] = h
        X[X_FN + i] = n
        X[X_FVIS + i] = 1.0 if code == 0 else 0.0


@jitable
def roi_camera(P: np.ndarray, I: np.ndarray, X: np.ndarray, t: float) -> None:
    """The rendered camera with the ROI detector as the tick's camera hook.

    The tick's kernels run without numba's reference-counting runtime, and the renderer
    allocates its patches; so the compiled mode calls this function jitted on its own
    (:data:`wipservo.sim._jit.roi_camera_jit`, a first-class function argument of the
    kernel), the interpreted mode as plain Python: the same source in both.
    """
    render_detect_roi(P, X)


@jitable
def render_frame(P: np.ndarray, X: np.ndarray, img: np.ndarray, noise: bool) -> None:
    """The whole image (height, width) of the frame at the state in ``X`` into ``img``.

    With ``noise`` the sensor is applied (8-bit DN, draws from the camera stream),
    else ``img`` holds the mean DN (electrons / gain, not rounded).
    """
    G = P[P_IMG:P_IMG + N_IMG]
    dots = P[P_IMG_DOTS:P_IMG_DOTS + 2 * N_DOTS].reshape((N_DOTS, 2))
    s = X[X_S:X_S + 9]
    poses = exposure_poses(G, s, P[P_AXLE], P[P_MOUNT], P[P_PTS], P[P_PTS + 1],
                           P[P_PTS + 2], P[P_FACING])
    render_patch(G, dots, poses, P[P_LAM], img, 0, 0)
    if noise:
        sensor_dn(img, G, X, X_RNG_CAM)
    else:
        for i in range(img.shape[0]):
            for j in range(img.shape[1]):
                img[i, j] = img[i, j] / G[IM_GAIN]


def predicted_dots(P: np.ndarray, X: np.ndarray) -> np.ndarray:
    """The dots' predicted (distorted, continuous) image positions (5, 2) at the state in
    ``X`` (nan behind the camera): the correspondence of the full-image detectors inside
    the loop, as the ROI detector's regions."""
    G = P[P_IMG:P_IMG + N_IMG]
    s = X[X_S:X_S + 9]
    out = np.full((N_DOTS, 2), _NAN)
    for i in range(N_DOTS):
        o = P_PTS + 3 * i
        col, row, zc = predict_dot(G, P[o], P[o + 1], P[o + 2], s[0], s[1], s[2], s[3],
                                   P[P_AXLE], P[P_MOUNT], P[P_LAM])
        if zc > 0.0:
            out[i, 0], out[i, 1] = col, row
    return out
