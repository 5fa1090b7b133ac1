"""Does a labelled detection look like the landmark? (issue 18 item 6)

:func:`~wipservo.vision.detect.label_dots` labels any five dark blobs that sit roughly
where a centre and four corners could be; tick-label digits on a plot or three balls and
two stray blobs pass it. :func:`landmark_fit` accepts a detection only when the blobs fit
the landmark (a centre dot and the four corners of a square of side ``b = size``, dots of
radius ``r = dot_radius``) under a pinhole's perspective, every test with its tolerance:

* **shape** (``FILL``): each blob is a filled ellipse, its pixel count over
  ``pi r_h r_v`` (radii from its pixels' second moments, 2 sqrt(var)) in [0.7, 1.3]; strokes and
  rings (digits) fill far less, or are far from elliptic;
* **size** (``SPREAD``): the five vertical radii within a factor 1.6 of each other;
* **size against the range they imply** (``RANGE``): a column of top and bottom dot at
  depth Z spans ``lambda b / Z`` rows, its dots' vertical radius is ``lambda r / Z``, so
  ``r_v / height * b / r`` is 1; accepted in [0.6, 1.6] (the centre dot against the mean
  of the two columns);
* **area against the range** (``AREA``): each blob's pixel count between 0.45 ``pi r_e^2 a``
  and 1.8 ``pi (r_e + 1 px)^2 a``, r_e = ``lambda r / Z`` the radius the range implies
  (the pixel and the blur add about a pixel) and a the plate's foreshortening (the
  columns' spacing over their height, at most 1; 1 for spheres);
* **square under perspective**: the four corners form a convex quadrilateral, in order
  top+, top-, bottom-, bottom+; each column is upright (its top and bottom dots within
  0.2 of its height + 1 px horizontally) and the two heights within a factor 2 of each
  other (``COLUMNS``); the diagonals of the projected square meet at the projected
  centre (perspective keeps lines and their intersections), so the centre dot lies within
  0.06 of the mean diagonal + 1 px of their intersection (``CENTRE``).

Geometry uses the undistorted features (h, n); the blobs' sizes use their pixels.
With three or four labelled dots that pass the tests that apply to them the view is
``"partial"`` (not found); otherwise ``"none"``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["landmark_fit", "FILL", "SPREAD", "RANGE", "AREA", "COLUMNS", "CENTRE_TOL",
           "FIT_STATUSES"]

FILL = (0.7, 1.3)
SPREAD = 1.6
RANGE = (0.6, 1.6)
AREA = (0.45, 1.8)
#: (horizontal offset over height, + px; largest height ratio)
COLUMNS = (0.2, 1.0, 2.0)
#: (fraction of the mean diagonal, + px)
CENTRE_TOL = (0.06, 1.0)
FIT_STATUSES = ("found", "partial", "none")
_NAMES = ("centre", "top_plus", "top_minus", "bottom_minus", "bottom_plus")
_COLS = {"plus": (1, 4), "minus": (2, 3)}


def _cross(o: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    return float((a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]))


def _intersect(p1: np.ndarray, p2: np.ndarray, q1: np.ndarray, q2: np.ndarray
               ) -> np.ndarray | None:
    d1, d2 = p2 - p1, q2 - q1
    den = d1[0] * d2[1] - d1[1] * d2[0]
    if abs(den) < 1e-12:
        return None
    t = ((q1[0] - p1[0]) * d2[1] - (q1[1] - p1[1]) * d2[0]) / den
    return p1 + t * d1


def landmark_fit(det: dict[str, Any], landmark: Any) -> tuple[str, str]:
    """(status, reason) of a :func:`~wipservo.vision.detect.detect_dots` result.

    ``status`` is ``"found"`` (five dots that pass every test of the module docstring),
    ``"partial"`` (three or four labelled dots that pass the tests that apply) or
    ``"none"``; ``reason`` says in one line why it is not ``"found"`` ("" when found).
    """
    valid = np.asarray(det["valid"], dtype=bool)
    hn = np.stack([np.asarray(det["h"], float), np.asarray(det["n"], float)], axis=1)
    cr = np.asarray(det["cols_rows"], dtype=float)
    blobs = {}
    for b in det["blobs"]:
        blobs[(b.col, b.row)] = b
    dots = {i: blobs.get((float(cr[i, 0]), float(cr[i, 1]))) for i in range(5) if valid[i]}
    if any(b is None for b in dots.values()):  # labels from elsewhere: no shape to judge
        return "none", "the labelled dots are not among the blobs"
    k = len(dots)
    if k < 3 or not valid[0]:
        what = "the centre" if valid[0] else "not the centre"
        return "none", f"{k} labelled dot{'s' * (k != 1)} ({what}); the landmark needs 5"
    # shape
    for i, b in dots.items():
        rh, rv = b.shape_rh, b.shape_rv
        fill = b.area / (math.pi * rh * rv) if rh > 0 and rv > 0 else 0.0
        if not FILL[0] <= fill <= FILL[1]:
            return "none", (f"the {_NAMES[i]} blob is not a filled disc (area over the "
                            f"ellipse of its moments {fill:.2f}, allowed {FILL[0]}-{FILL[1]})")
    rv = {i: b.shape_rv for i, b in dots.items()}
    if max(rv.values()) > SPREAD * min(rv.values()):
        return "none", (f"blob sizes differ by {max(rv.values()) / min(rv.values()):.2f}x "
                        f"(vertical radii {min(rv.values()):.1f}-{max(rv.values()):.1f} px; "
                        f"allowed {SPREAD}x)")
    # columns: height, uprightness
    heights = {}
    for name, (top, bot) in _COLS.items():
        if top in dots and bot in dots:
            dh, dn = hn[bot] - hn[top]
            if dn <= 0.0:
                return "none", f"the {name} column's bottom dot is above its top dot"
            if abs(dh) > COLUMNS[0] * dn + COLUMNS[1]:
                return "none", (f"the {name} column leans {abs(dh):.1f} px over its height "
                                f"{dn:.1f} px (allowed {COLUMNS[0]} of it + {COLUMNS[1]} px)")
            heights[name] = float(dn)
    if not heights:
        return "none", "no complete dot column (top and bottom) to give the range"
    if len(heights) == 2 and max(heights.values()) > COLUMNS[2] * min(heights.values()):
        return "none", (f"the columns' heights differ by "
                        f"{max(heights.values()) / min(heights.values()):.2f}x (allowed "
                        f"{COLUMNS[2]}x)")
    mean_h = sum(heights.values()) / len(heights)
    ratio = landmark.dot_radius / landmark.size
    spheres = getattr(landmark, "form", "plate") == "spheres"
    fore = 1.0
    if not spheres and len(heights) == 2:
        sep = 0.5 * (abs(hn[1, 0] - hn[2, 0]) + abs(hn[4, 0] - hn[3, 0]))
        fore = min(1.0, sep / mean_h)
    for i, b in dots.items():
        col_h = next((heights[n] for n, c in _COLS.items() if i in c and n in heights), mean_h)
        expect = ratio * col_h
        q = b.shape_rv / expect
        if not RANGE[0] <= q <= RANGE[1]:
            return "none", (f"the {_NAMES[i]} blob's radius {b.shape_rv:.1f} px does not fit "
                            f"the range its column implies ({expect:.1f} px expected; "
                            f"allowed {RANGE[0]}-{RANGE[1]}x)")
        lo = AREA[0] * math.pi * expect * expect * fore
        hi = AREA[1] * math.pi * (expect + 1.0) ** 2 * fore
        if not lo <= b.area <= hi:
            return "none", (f"the {_NAMES[i]} blob's area {b.area} px does not fit the range "
                            f"(allowed {lo:.0f}-{hi:.0f} px)")
    if k < 5:
        miss = ", ".join(_NAMES[i] for i in range(5) if not valid[i])
        return "partial", f"only {k} of the 5 dots (missing: {miss})"
    # the square under perspective
    c = [hn[i] for i in (1, 2, 3, 4)]
    signs = [_cross(c[j], c[(j + 1) % 4], c[(j + 2) % 4]) for j in range(4)]
    if not (all(s > 0 for s in signs) or all(s < 0 for s in signs)):
        return "none", "the four corner dots do not form a convex quadrilateral"
    x = _intersect(hn[1], hn[3], hn[2], hn[4])
    diag = 0.5 * (np.hypot(*(hn[3] - hn[1])) + np.hypot(*(hn[4] - hn[2])))
    tol = CENTRE_TOL[0] * diag + CENTRE_TOL[1]
    off = math.inf if x is None else float(np.hypot(*(hn[0] - x)))
    if off > tol:
        return "none", (f"the centre dot is {off:.1f} px from the diagonals' intersection "
                        f"(allowed {tol:.1f} px)")
    return "found", ""
