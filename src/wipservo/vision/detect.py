"""The reference dot detector on an image, built on OpenCV (``opencv-python-headless``).

Threshold (given, or Otsu's), 8-connected components (``cv2.connectedComponentsWithStats``),
rejection of components that touch the image border (cut) or are too small, the
intensity-weighted subpixel centroid of each (weights threshold - I, the same as the ROI
detector of :mod:`wipservo.vision.render`), correspondence to the five labelled dots
from their layout (:func:`label_dots`), and undistortion with the known intrinsics
(``cv2.undistortPointsIter``). Coordinates are continuous image coordinates (pixel
(row, col) has its centre at (col + 0.5, row + 0.5)); the returned (h, n) are from the
principal point, undistorted, as the loop's features.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .render import blob_holds_other_dot

__all__ = ["Blob", "find_blobs", "label_dots", "label_by_prediction", "undistort",
           "detect_dots"]


@dataclass(frozen=True)
class Blob:
    """One dark component: centroid (continuous coordinates), pixel count, vertical
    radius estimate 2 sqrt(var_row) [px] (intensity-weighted variance plus a pixel's
    1/12), whether it touches the image border, and the shape's vertical and horizontal
    radii 2 sqrt(var) of its pixels, unweighted [px] (a filled disc of radius r: r)."""

    col: float
    row: float
    area: int
    r_vert: float
    cut: bool
    shape_rv: float = math.nan
    shape_rh: float = math.nan


def _cv2() -> Any:
    """The ``cv2`` module, or :class:`~wipservo._optional.MissingDependencyError`."""
    from .._optional import require

    return require("cv2", "the OpenCV detector (wipservo detect, camera.image.detector = "
                   "'opencv')")


def find_blobs(img: np.ndarray, threshold: float | None = None, min_area: float = 3.0
               ) -> tuple[list[Blob], float]:
    """Dark components of an 8-bit (or float DN) grayscale image; (blobs, threshold).

    Components touching the border are kept with ``cut=True`` (rejected by
    :func:`label_dots`); those under ``min_area`` pixels are dropped.
    """
    cv2 = _cv2()
    a = np.asarray(img, dtype=float)
    if threshold is None:
        u8 = np.clip(np.rint(a), 0, 255).astype(np.uint8)
        t, _ = cv2.threshold(u8, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
        threshold = float(t) + 0.5
    mask = (a < threshold).astype(np.uint8)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    H, W = a.shape
    out = []
    for k in range(1, n):
        area = int(stats[k, cv2.CC_STAT_AREA])
        if area < min_area:
            continue
        x0, y0 = stats[k, cv2.CC_STAT_LEFT], stats[k, cv2.CC_STAT_TOP]
        w, h = stats[k, cv2.CC_STAT_WIDTH], stats[k, cv2.CC_STAT_HEIGHT]
        sub = labels[y0:y0 + h, x0:x0 + w] == k
        rr, cc = np.nonzero(sub)
        wt = threshold - a[y0 + rr, x0 + cc]
        sw = wt.sum()
        col = float((wt * (x0 + cc + 0.5)).sum() / sw)
        row = float((wt * (y0 + rr + 0.5)).sum() / sw)
        var_r = float((wt * (y0 + rr + 0.5 - row) ** 2).sum() / sw)
        cut = bool(x0 == 0 or y0 == 0 or x0 + w == W or y0 + h == H)
        bv, bh = float(np.var(rr)) + 1.0 / 12.0, float(np.var(cc)) + 1.0 / 12.0
        out.append(Blob(col, row, area, 2.0 * math.sqrt(var_r + 1.0 / 12.0), cut,
                        2.0 * math.sqrt(bv), 2.0 * math.sqrt(bh)))
    return out, float(threshold)


def label_dots(blobs: list[Blob], width: int, height: int, size: float, dot_radius: float
               ) -> tuple[np.ndarray, np.ndarray]:
    """Correspond blobs to the five labelled dots from the layout (centre + square).

    Each uncut blob is tried as the centre; the rows of the square are +-d from it
    vertically, d = (b/2) / R times the blob's vertical radius (pitch and yaw leave the
    vertical scale nearly unchanged; yaw only narrows the columns). Corners are matched by
    the signs of their offsets (+t_L, the ``plus`` column, at larger h). A hypothesis
    scores its matched dots minus the corners it predicts well inside the image but
    finds no blob for; the best wins. Returns (cols_rows (5, 2), valid (5,)).
    """
    good = [b for b in blobs if not b.cut]
    pos = np.full((5, 2), np.nan)
    valid = np.zeros(5, dtype=bool)
    if not good:
        return pos, valid
    ratio = 0.5 * size / dot_radius
    best = None
    signs = {1: (1, -1), 2: (-1, -1), 3: (-1, 1), 4: (1, 1)}  # (h sign, n sign)
    for j, c in enumerate(good):
        d = ratio * c.r_vert
        assign: dict[int, int] = {}
        for k, b in enumerate(good):
            if k == j:
                continue
            dv, dh = b.row - c.row, b.col - c.col
            if 0.7 * d <= abs(dv) <= 1.3 * d and 0.05 * d <= abs(dh) <= 1.4 * d and \
                    0.5 * c.r_vert <= b.r_vert <= 2.0 * c.r_vert:
                lab = [i for i, (sh, sn) in signs.items()
                       if sh == np.sign(dh) and sn == np.sign(dv)][0]
                if lab not in assign or abs(abs(dv) - d) < abs(
                        abs(good[assign[lab]].row - c.row) - d):
                    assign[lab] = k
        # half column spacing: measured if any corner matched, else the vertical one
        a = np.mean([abs(good[k].col - c.col) for k in assign.values()]) if assign else d
        miss = 0
        for lab, (sh, sn) in signs.items():
            if lab in assign:
                continue
            pc, pr = c.col + sh * a, c.row + sn * d
            m = 2.0 * c.r_vert + 2.0
            if m < pc < width - m and m < pr < height - m:
                miss += 1
        score = 1 + len(assign) - miss
        if best is None or score > best[0]:
            best = (score, j, assign)
    _, j, assign = best
    pos[0] = good[j].col, good[j].row
    valid[0] = True
    for lab, k in assign.items():
        pos[lab] = good[k].col, good[k].row
        valid[lab] = True
    return pos, valid


def label_by_prediction(blobs: list[Blob], predicted: np.ndarray
                        ) -> tuple[np.ndarray, np.ndarray]:
    """Correspond blobs to the five dots by their predicted image positions (a tracking
    detector's correspondence, as the loop's ROI detector: robust to a view from behind,
    where the layout is mirrored).

    Each dot with a finite prediction (cols_rows, shape (5, 2)) takes the nearest uncut
    blob within the gate, 0.45 times the distance to the nearest other predicted dot
    (at least 2 px); a blob nearest to two dots, or holding another dot's prediction
    within its equivalent radius sqrt(area / pi) + 1 px (merged), is rejected, as by
    the ROI detector. Returns
    (cols_rows (5, 2), valid (5,)).
    """
    pred = np.asarray(predicted, dtype=float).reshape(5, 2)
    pos = np.full((5, 2), np.nan)
    valid = np.zeros(5, dtype=bool)
    good = [b for b in blobs if not b.cut]
    if not good:
        return pos, valid
    bc = np.array([[b.col, b.row] for b in good])
    owner: dict[int, list[int]] = {}
    for i in range(5):
        if not np.all(np.isfinite(pred[i])):
            continue
        others = [np.hypot(*(pred[i] - pred[k])) for k in range(5)
                  if k != i and np.all(np.isfinite(pred[k]))]
        gate = max(2.0, 0.45 * min(others)) if others else 20.0
        d = np.hypot(bc[:, 0] - pred[i, 0], bc[:, 1] - pred[i, 1])
        k = int(np.argmin(d))
        if d[k] <= gate:
            owner.setdefault(k, []).append(i)
    for k, dots in owner.items():
        if len(dots) != 1:
            continue
        # another dot predicted inside this blob: two dots imaged as one (merged)
        if blob_holds_other_dot(np.ascontiguousarray(pred[:, 0]),
                                np.ascontiguousarray(pred[:, 1]), dots[0], bc[k, 0],
                                bc[k, 1], float(good[k].area)):
            continue
        pos[dots[0]] = bc[k]
        valid[dots[0]] = True
    return pos, valid


def undistort(cols_rows: np.ndarray, camera: Any, k1: float = 0.0, k2: float = 0.0
              ) -> np.ndarray:
    """Continuous image coordinates -> undistorted (h, n) from the principal point."""
    cv2 = _cv2()
    p = np.asarray(cols_rows, dtype=float).reshape(-1, 1, 2)
    if k1 == 0.0 and k2 == 0.0:
        out = p.reshape(-1, 2) - [camera.cx, camera.cy]
        return out
    K = np.array([[camera.focal_px, 0, camera.cx], [0, camera.focal_px, camera.cy], [0, 0, 1]])
    dist = np.array([k1, k2, 0.0, 0.0])
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-14)
    ok = np.isfinite(p[:, 0, 0])
    out = np.full((p.shape[0], 2), np.nan)
    if ok.any():
        u = _undistort_iter(cv2, p[ok], K, dist, crit).reshape(-1, 2)
        out[ok] = u * camera.focal_px
    return out


def detect_dots(img: np.ndarray, camera: Any, landmark: Any, k1: float = 0.0,
                k2: float = 0.0, threshold: float | None = None, min_area: float = 3.0,
                predicted: np.ndarray | None = None) -> dict[str, Any]:
    """The labelled dots of an image: h, n (5,), valid (5,), blobs, threshold.

    Labels come from the layout (:func:`label_dots`, a single image), or, with
    ``predicted`` (the dots' predicted continuous image positions (5, 2), e.g. from the
    robot's state inside the loop), from the prediction (:func:`label_by_prediction`).
    """
    blobs, t = find_blobs(img, threshold, min_area)
    if predicted is not None:
        pos, valid = label_by_prediction(blobs, predicted)
    else:
        pos, valid = label_dots(blobs, img.shape[1], img.shape[0], landmark.size,
                                landmark.dot_radius)
    hn = undistort(pos, camera, k1, k2)
    return {"h": hn[:, 0], "n": hn[:, 1], "valid": valid, "cols_rows": pos, "blobs": blobs,
            "threshold": t}


def _undistort_iter(cv2: Any, p: np.ndarray, K: np.ndarray, dist: np.ndarray,
                    crit: tuple[int, int, float]) -> np.ndarray:
    """``cv2.undistortPointsIter`` (OpenCV 4) or ``undistortPoints`` with criteria (5)."""
    fn = getattr(cv2, "undistortPointsIter", None)
    if fn is not None:
        return fn(p, K, dist, None, None, crit)
    return cv2.undistortPoints(p, K, dist, R=None, P=None, criteria=crit)
