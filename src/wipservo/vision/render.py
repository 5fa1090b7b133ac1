"""Image formation of the landmark and the region-of-interest dot detector.

A grayscale 8-bit image of the five-dot landmark seen by the camera on the pitching
body (equations.md 5.1 geometry, pixel coordinates as in :mod:`wipservo.vision._kernels`:
h right, n down, from the principal point; continuous image coordinates put the top-left
corner of the top-left pixel at (0, 0), so pixel (row, col) has its centre at
(col + 0.5, row + 0.5) and h = col + 0.5 - cx).

Image formation, per pixel:

* the pixel's rays are traced back to the landmark plane (exact perspective: a disk of
  the plane images as an ellipse); the plate (a rectangle about the centre dot) reflects
  ``plate_e`` electrons, a dot ``dot_e``, the background ``background_e``. The dots are
  printed on the plate's front (the side its normal ``facing`` points to): from behind,
  the plate shows its blank back. A landmark of form ``"spheres"`` is instead five dark
  balls of radius ``dot_radius`` on a thin frame (no plate), seen from every side: a
  ray that passes within the radius of a ball's centre sees ``dot_e``, others the
  background;
* area coverage: a pixel whose centre lies within one pixel footprint of a disk's or
  the plate's outline (at any sub-instant of the exposure) is supersampled on an S x S
  grid (others take the centre's level);
* radial distortion (OpenCV's k1, k2 model, x_d = x_u (1 + k1 r^2 + k2 r^4)): each
  sample's distorted image position is undistorted by fixed-point iteration;
* motion blur: the mean over ``blur_samples`` sub-instants of the exposure, centred on
  the frame time, of the pose moved with the body's (v, omega, rho_dot); when
  ``blur_samples`` equals the supersampling S (the default, 4), a supersampled pixel
  takes each sub-pixel sample at one sub-instant (a Latin square of space and time: S^2
  evaluations, not S^2 times the sub-instants; it differs from the full S^2 x m sampling
  by 0.01-0.03 px in a dot's centroid), otherwise every sample at every sub-instant;
* then the sensor (:func:`wipservo.sim.imaging.sensor_dn`): photon shot noise
  (Gaussian approximation of the Poisson count, variance = mean electrons) and read
  noise [e-], gain [e-/DN], rounding to 8 bits and saturation at 255, its normal
  deviates from the camera's MRG32k3a stream in ``X``, so the interpreted and compiled
  modes draw the same numbers.

The detector (:func:`detect_blob`) thresholds at ``threshold`` DN, flood-fills the
8-connected dark component nearest the predicted dot centre, rejects a component that
touches the image border (cut) or the region's edge (merged with a neighbour, or larger
than predicted), and returns its intensity-weighted centroid (weights threshold - I),
undistorted. Everything here is a plain function of floats and arrays, registered with
numba by :mod:`wipservo.sim._jit` (the compiled loop runs this very source).
"""

from __future__ import annotations

import math

import numpy as np

from .._jitable import jitable
from ._kernels import project_point

__all__ = ["IM_CX", "IM_CY", "IM_W", "IM_H", "IM_K1", "IM_K2", "IM_EXPOSURE", "IM_PLATE_E",
           "IM_DOT_E", "IM_BG_E", "IM_READ_E", "IM_GAIN", "IM_SHOT", "IM_THRESH",
           "IM_DOT_R", "IM_PLATE_HW", "IM_PLATE_HH", "IM_MARGIN", "IM_MIN_AREA", "IM_SS",
           "IM_BLUR_N", "IM_FORM", "FORM_PLATE", "FORM_SPHERES", "N_IMG", "distort_point",
           "undistort_point", "pose_basis",
           "render_patch", "detect_blob", "blob_holds_other_dot", "predict_dot",
           "exposure_poses", "plane_dots"]

# indices into the packed image block (layout P_IMG)
(IM_CX, IM_CY, IM_W, IM_H, IM_K1, IM_K2, IM_EXPOSURE, IM_PLATE_E, IM_DOT_E, IM_BG_E,
 IM_READ_E, IM_GAIN, IM_SHOT, IM_THRESH, IM_DOT_R, IM_PLATE_HW, IM_PLATE_HH, IM_MARGIN,
 IM_MIN_AREA, IM_SS, IM_BLUR_N, IM_FORM) = range(22)
N_IMG = 22
#: Half-width of the band around an outline, in pixel footprints, inside which a pixel
#: is supersampled (an outline farther than the half diagonal, 0.71, cannot cross it).
_BAND = 1.0
#: ``G[IM_FORM]``: the landmark's physical form (``LandmarkParams.form``).
FORM_PLATE, FORM_SPHERES = 0.0, 1.0
_NAN = float("nan")


@jitable
def distort_point(xu: float, yu: float, k1: float, k2: float) -> tuple[float, float]:
    """Radial distortion of normalized coordinates: x_d = x_u (1 + k1 r^2 + k2 r^4)."""
    r2 = xu * xu + yu * yu
    f = 1.0 + k1 * r2 + k2 * r2 * r2
    return xu * f, yu * f


@jitable
def undistort_point(xd: float, yd: float, k1: float, k2: float) -> tuple[float, float]:
    """Inverse of :func:`distort_point` by fixed-point iteration (20 steps)."""
    if k1 == 0.0 and k2 == 0.0:
        return xd, yd
    xu, yu = xd, yd
    for _ in range(20):
        r2 = xu * xu + yu * yu
        f = 1.0 + k1 * r2 + k2 * r2 * r2
        xu, yu = xd / f, yd / f
    return xu, yu


@jitable
def pose_basis(x: float, y: float, psi: float, rho: float, axle_h: float, mount_h: float,
               lx: float, ly: float, lz: float, facing: float) -> tuple[float, ...]:
    """Coefficients of the ray -> landmark-plane map for one camera pose.

    For a ray with undistorted normalized coordinates (x_n, y_n), its world direction is
    d = x_n e_x + y_n e_y + e_z; the returned tuple holds, for d . normal, d . tangent and
    d_z, the three coefficients each (9 floats), then (O - C) . normal, (O - C) . tangent
    and (O - C)_z, with O the camera centre and C the landmark centre (12 floats).
    """
    cpsi, spsi = math.cos(psi), math.sin(psi)
    crho, srho = math.cos(rho), math.sin(rho)
    ox = x + mount_h * srho * cpsi - lx
    oy = y + mount_h * srho * spsi - ly
    oz = axle_h + mount_h * crho - lz
    nx, ny = math.cos(facing), math.sin(facing)
    tx, ty = -ny, nx
    # camera axes in the world (x_c right, y_c down, z_c optical axis)
    exx, exy, exz = spsi, -cpsi, 0.0
    eyx, eyy, eyz = -cpsi * srho, -spsi * srho, -crho
    ezx, ezy, ezz = cpsi * crho, spsi * crho, -srho
    return (exx * nx + exy * ny, eyx * nx + eyy * ny, ezx * nx + ezy * ny,
            exx * tx + exy * ty, eyx * tx + eyy * ty, ezx * tx + ezy * ty,
            exz, eyz, ezz,
            ox * nx + oy * ny, ox * tx + oy * ty, oz)


@jitable
def _sphere_miss(b: tuple[float, ...], xn: float, yn: float, du: float, dv: float
                 ) -> tuple[float, float]:
    """Distance [m] of the ball centre (0, du, dv) (landmark normal, tangent, up) from the
    ray (xn, yn) of pose ``b``, and the ray parameter s of the closest point (direction
    length |(xn, yn, 1)| per unit of s); ``inf`` when the ball is behind the camera."""
    dn = b[0] * xn + b[1] * yn + b[2]
    dt = b[3] * xn + b[4] * yn + b[5]
    dz = b[6] * xn + b[7] * yn + b[8]
    wn, wt, wz = -b[9], du - b[10], dv - b[11]
    dd = dn * dn + dt * dt + dz * dz
    s = (wn * dn + wt * dt + wz * dz) / dd
    if not s > 0.0:
        return math.inf, s
    ex, ey, ez = wn - s * dn, wt - s * dt, wz - s * dz
    return math.sqrt(ex * ex + ey * ey + ez * ez), s


@jitable
def _level(b: tuple[float, ...], xn: float, yn: float, G: np.ndarray, dots: np.ndarray
           ) -> float:
    """Electrons of the scene point seen along the ray (xn, yn) for the pose ``b``."""
    if G[IM_FORM] == FORM_SPHERES:
        for i in range(dots.shape[0]):
            miss, _s = _sphere_miss(b, xn, yn, dots[i, 0], dots[i, 1])
            if miss <= G[IM_DOT_R]:
                return G[IM_DOT_E]
        return G[IM_BG_E]
    dn = b[0] * xn + b[1] * yn + b[2]
    if dn == 0.0:
        return G[IM_BG_E]
    s = -b[9] / dn
    if not s > 0.0:
        return G[IM_BG_E]
    u = b[10] + s * (b[3] * xn + b[4] * yn + b[5])
    v = b[11] + s * (b[6] * xn + b[7] * yn + b[8])
    if abs(u) > G[IM_PLATE_HW] or abs(v) > G[IM_PLATE_HH]:
        return G[IM_BG_E]
    if not b[9] > 0.0:  # the camera behind the plate: its blank back
        return G[IM_PLATE_E]
    r2 = G[IM_DOT_R] * G[IM_DOT_R]
    for i in range(dots.shape[0]):
        du, dv = u - dots[i, 0], v - dots[i, 1]
        if du * du + dv * dv <= r2:
            return G[IM_DOT_E]
    return G[IM_PLATE_E]


@jitable
def _mixed(b: tuple[float, ...], xn: float, yn: float, G: np.ndarray, dots: np.ndarray,
           lam: float) -> bool:
    """True when the pixel at (xn, yn) may straddle an outline (needs supersampling)."""
    if G[IM_FORM] == FORM_SPHERES:
        d2 = xn * xn + yn * yn + 1.0
        for i in range(dots.shape[0]):
            miss, s = _sphere_miss(b, xn, yn, dots[i, 0], dots[i, 1])
            fp = _ball_footprint(s, d2, lam, G)
            if abs(miss - G[IM_DOT_R]) < fp:
                return True
        return False
    dn = b[0] * xn + b[1] * yn + b[2]
    if dn == 0.0:
        return True
    s = -b[9] / dn
    if not s > 0.0:
        return False
    d2 = xn * xn + yn * yn + 1.0
    # plane extent of one pixel (grazing rays stretch it by |d| / |d . n|), with margin
    fp = _BAND * s * d2 / (lam * abs(dn)) * (1.0 + 4.0 * (abs(G[IM_K1]) + abs(G[IM_K2])))
    u = b[10] + s * (b[3] * xn + b[4] * yn + b[5])
    v = b[11] + s * (b[6] * xn + b[7] * yn + b[8])
    if abs(abs(u) - G[IM_PLATE_HW]) < fp or abs(abs(v) - G[IM_PLATE_HH]) < fp:
        return True
    if not b[9] > 0.0:
        return False  # the blank back
    R = G[IM_DOT_R]
    for i in range(dots.shape[0]):
        d = math.sqrt((u - dots[i, 0]) ** 2 + (v - dots[i, 1]) ** 2)
        if abs(d - R) < fp:
            return True
    return False


@jitable
def render_patch(G: np.ndarray, dots: np.ndarray, poses: np.ndarray, lam: float,
                 out: np.ndarray, r0: int, c0: int) -> None:
    """Mean electrons of the pixels ``out[i, j]`` = image pixel (r0 + i, c0 + j).

    The sensor's noise and quantization are applied afterwards
    (:func:`wipservo.sim.imaging.sensor_dn`).

    Parameters
    ----------
    G : ndarray
        The image block (``IM_*`` indices).
    dots : ndarray, shape (5, 2)
        Dot centres in plane coordinates (tangent, up) about the centre dot [m].
    poses : ndarray, shape (m, 12)
        :func:`pose_basis` of each sub-instant of the exposure.
    lam : float
        Focal length [px].
    out : ndarray, shape (rows, cols)
        Written with the mean electrons over the pixel's area and the exposure.
    r0, c0 : int
        Image row and column of ``out[0, 0]``.
    """
    cx, cy = G[IM_CX], G[IM_CY]
    k1, k2 = G[IM_K1], G[IM_K2]
    ss = int(G[IM_SS])
    m = poses.shape[0]
    inv_ss = 1.0 / ss
    balls = G[IM_FORM] == FORM_SPHERES
    ref = m // 2
    sweep = _ball_sweeps(poses, dots, ref) if balls else np.zeros(0)
    for i in range(out.shape[0]):
        for j in range(out.shape[1]):
            xc, yc = undistort_point((c0 + j + 0.5 - cx) / lam, (r0 + i + 0.5 - cy) / lam,
                                     k1, k2)
            if balls:
                lev = _far_level(_pose(poses, ref), xc, yc, G, dots, lam, sweep)
                if lev >= 0.0:  # no ball outline near this pixel at any sub-instant
                    out[i, j] = lev
                    continue
            mixed = False
            if ss > 1:
                for p in range(m):
                    if _mixed(_pose(poses, p), xc, yc, G, dots, lam):
                        mixed = True
                        break
            acc = 0.0
            if not mixed:
                for p in range(m):
                    acc += _level(_pose(poses, p), xc, yc, G, dots)
                out[i, j] = acc / m
                continue
            latin = m == ss  # else every sub-instant at every sub-pixel sample
            for a in range(ss):
                for q in range(ss):
                    xs, ys = undistort_point(
                        (c0 + j + (q + 0.5) * inv_ss - cx) / lam,
                        (r0 + i + (a + 0.5) * inv_ss - cy) / lam, k1, k2)
                    if latin:
                        # space-time samples: each sub-pixel sample at one sub-instant,
                        # a Latin square (every row and column of the grid sees every
                        # sub-instant once): S^2 evaluations instead of S^2 m
                        acc += m * _level(_pose(poses, (a + q) % m), xs, ys, G, dots)
                    else:
                        for p in range(m):
                            acc += _level(_pose(poses, p), xs, ys, G, dots)
            out[i, j] = acc * inv_ss * inv_ss / m


@jitable
def _ball_footprint(s: float, d2: float, lam: float, G: np.ndarray) -> float:
    """Half-width [m] of the supersampling band about a ball's outline for the ray
    parameter ``s`` and |(x_n, y_n, 1)|^2 = ``d2``: one pixel spans about s d2 / lambda
    metres at the ball; an outline within its half diagonal (0.71) may cross it (the
    margin covers the distortion)."""
    return _BAND * s * d2 / lam * (1.0 + 4.0 * (abs(G[IM_K1]) + abs(G[IM_K2])))


@jitable
def _ball_sweeps(poses: np.ndarray, dots: np.ndarray, ref: int) -> np.ndarray:
    """Per ball, the largest distance [m] its centre moves in the camera frame between
    sub-instant ``ref`` and any other of the exposure (a bound on how far the ray of a
    fixed pixel passes it differently)."""
    out = np.zeros(dots.shape[0])
    for k in range(dots.shape[0]):
        vr = _ball_in_camera(_pose(poses, ref), dots[k, 0], dots[k, 1])
        for p in range(poses.shape[0]):
            v = _ball_in_camera(_pose(poses, p), dots[k, 0], dots[k, 1])
            d = math.sqrt((v[0] - vr[0]) ** 2 + (v[1] - vr[1]) ** 2 + (v[2] - vr[2]) ** 2)
            out[k] = max(out[k], d)
    return out


@jitable
def _ball_in_camera(b: tuple[float, ...], du: float, dv: float
                    ) -> tuple[float, float, float]:
    """The ball centre (0, du, dv) (landmark normal, tangent, up) in the camera frame of
    pose ``b`` (x right, y down, z optical axis) [m]: the transpose of the pose's
    rotation applied to the centre's offset from the camera."""
    w0, w1, w2 = -b[9], du - b[10], dv - b[11]
    return (b[0] * w0 + b[3] * w1 + b[6] * w2, b[1] * w0 + b[4] * w1 + b[7] * w2,
            b[2] * w0 + b[5] * w1 + b[8] * w2)


@jitable
def _far_level(b: tuple[float, ...], xn: float, yn: float, G: np.ndarray, dots: np.ndarray,
               lam: float, sweep: np.ndarray) -> float:
    """The pixel's level when every ball's outline stays clear of it over the whole
    exposure, else -1 (render it in full).

    The ray of the pixel passes ball k at ``miss`` from its centre at sub-instant ``b``;
    at any other sub-instant the centre has moved by at most ``sweep[k]`` (the distance to
    a fixed line is 1-Lipschitz), so when |miss - R| exceeds the supersampling band plus
    the sweep, no sub-instant sees an outline within the pixel and all of them see the
    same inside / outside: the mean over the exposure is that one level, exactly."""
    d2 = xn * xn + yn * yn + 1.0
    R = G[IM_DOT_R]
    inside = False
    for k in range(dots.shape[0]):
        miss, s = _sphere_miss(b, xn, yn, dots[k, 0], dots[k, 1])
        if not s > 0.0:
            return -1.0
        fp = 1.1 * _ball_footprint(s, d2, lam, G)
        if abs(miss - R) <= fp + sweep[k]:
            return -1.0
        if miss < R:
            inside = True
    return G[IM_DOT_E] if inside else G[IM_BG_E]


@jitable
def _pose(poses: np.ndarray, p: int) -> tuple[float, ...]:
    """Row ``p`` of the exposure's pose table as a tuple (:func:`pose_basis`)."""
    return (poses[p, 0], poses[p, 1], poses[p, 2], poses[p, 3], poses[p, 4], poses[p, 5],
            poses[p, 6], poses[p, 7], poses[p, 8], poses[p, 9], poses[p, 10], poses[p, 11])


@jitable
def detect_blob(img: np.ndarray, r0: int, c0: int, width: int, height: int,
                pred_col: float, pred_row: float, thresh: float, min_area: float,
                work: np.ndarray) -> tuple[float, float, float, int]:
    """The dark blob of ``img`` (image rows r0.., columns c0..) nearest a predicted centre.

    Parameters
    ----------
    img : ndarray, shape (rows, cols)
        The region's pixel values (DN).
    r0, c0 : int
        Image row and column of ``img[0, 0]``.
    width, height : int
        Image size (a component touching the image border is cut: rejected).
    pred_col, pred_row : float
        Predicted centre in continuous image coordinates.
    thresh : float
        Pixels below ``thresh`` are dark; their weight is ``thresh - value``.
    min_area : float
        Fewer pixels: rejected.
    work : ndarray of int64, size >= rows * cols
        Scratch (visited marks and the fill stack).

    Returns
    -------
    (col, row, area, code) : tuple
        Intensity-weighted centroid in continuous image coordinates (``nan`` unless code
        is 0), pixel count, and a code: 0 found, 1 no dark pixel, 2 cut by the image
        border, 3 touches the region's edge (merged / too large), 4 too small.
    """
    rows, cols = img.shape[0], img.shape[1]
    n = rows * cols
    best = -1
    bd = math.inf
    for i in range(rows):
        for j in range(cols):
            if img[i, j] < thresh:
                d = (c0 + j + 0.5 - pred_col) ** 2 + (r0 + i + 0.5 - pred_row) ** 2
                if d < bd:
                    bd, best = d, i * cols + j
    if best < 0:
        return _NAN, _NAN, 0.0, 1
    for k in range(n):
        work[k] = 0
    # the stack lives after the marks when the scratch is large enough, else in place
    stack = np.empty(n, dtype=np.int64)
    top = 0
    stack[top] = best
    top += 1
    work[best] = 1
    sw = swx = swy = 0.0
    area = 0
    cut = False
    edge = False
    while top > 0:
        top -= 1
        k = stack[top]
        i, j = k // cols, k % cols
        w = thresh - img[i, j]
        sw += w
        swx += w * (c0 + j + 0.5)
        swy += w * (r0 + i + 0.5)
        area += 1
        gi, gj = r0 + i, c0 + j
        if gi == 0 or gj == 0 or gi == height - 1 or gj == width - 1:
            cut = True
        if i == 0 or j == 0 or i == rows - 1 or j == cols - 1:
            edge = True
        for di in range(-1, 2):
            for dj in range(-1, 2):
                ii, jj = i + di, j + dj
                if 0 <= ii < rows and 0 <= jj < cols:
                    kk = ii * cols + jj
                    if work[kk] == 0 and img[ii, jj] < thresh:
                        work[kk] = 1
                        stack[top] = kk
                        top += 1
    if cut:
        return _NAN, _NAN, float(area), 2
    if edge:
        return _NAN, _NAN, float(area), 3
    if area < min_area:
        return _NAN, _NAN, float(area), 4
    return swx / sw, swy / sw, float(area), 0


@jitable
def blob_holds_other_dot(pred_col: np.ndarray, pred_row: np.ndarray, i: int, col: float,
                         row: float, area: float) -> bool:
    """True when a dot other than ``i`` is predicted (continuous image coordinates, nan:
    no prediction) inside the blob found for dot ``i``: within its equivalent radius
    sqrt(area / pi) + 1 px of its centroid. Two dots imaged as one (merged, e.g. balls
    partly hidden behind each other near the edge-on view): the blob is rejected. The
    one rule of both detectors (ROI and OpenCV) inside the loop."""
    rad = math.sqrt(area / math.pi) + 1.0
    for k in range(pred_col.shape[0]):
        if k != i and pred_col[k] == pred_col[k] and pred_row[k] == pred_row[k]:
            if (pred_col[k] - col) ** 2 + (pred_row[k] - row) ** 2 < rad * rad:
                return True
    return False


@jitable
def predict_dot(G: np.ndarray, px: float, py: float, pz: float, x: float, y: float,
                psi: float, rho: float, axle_h: float, mount_h: float, lam: float
                ) -> tuple[float, float, float]:
    """Distorted continuous image position (col, row) of a world point and its depth."""
    h, n, zc = project_point(px, py, pz, x, y, psi, rho, axle_h, mount_h, lam)
    if not zc > 0.0:
        return _NAN, _NAN, zc
    xd, yd = distort_point(h / lam, n / lam, G[IM_K1], G[IM_K2])
    return G[IM_CX] + lam * xd, G[IM_CY] + lam * yd, zc


@jitable
def exposure_poses(G: np.ndarray, s: np.ndarray, axle_h: float, mount_h: float,
                   lx: float, ly: float, lz: float, facing: float) -> np.ndarray:
    """:func:`pose_basis` at the ``blur_samples`` sub-instants of the exposure, (m, 12)."""
    m = int(G[IM_BLUR_N])
    if G[IM_EXPOSURE] == 0.0 or m < 1:
        m = 1
    out = np.empty((m, 12))
    x, y, psi, rho = s[0], s[1], s[2], s[3]
    v, w, rd = s[4], s[5], s[6]
    for p in range(m):
        tau = ((p + 0.5) / m - 0.5) * G[IM_EXPOSURE]
        b = pose_basis(x + v * math.cos(psi) * tau, y + v * math.sin(psi) * tau,
                       psi + w * tau, rho + rd * tau, axle_h, mount_h, lx, ly, lz, facing)
        for q in range(12):
            out[p, q] = b[q]
    return out


@jitable
def plane_dots(pts: np.ndarray, facing: float) -> np.ndarray:
    """Dot centres (5, 2) in plane coordinates (tangent, up) about the centre dot."""
    tx, ty = -math.sin(facing), math.cos(facing)
    out = np.empty((pts.shape[0], 2))
    for i in range(pts.shape[0]):
        dx, dy, dz = pts[i, 0] - pts[0, 0], pts[i, 1] - pts[0, 1], pts[i, 2] - pts[0, 2]
        out[i, 0] = dx * tx + dy * ty
        out[i, 1] = dz
    return out
