"""Pitch correction of image features (equations.md 5.4).

Two methods, both mapping features (h, n) seen by the camera pitched by rho to the
features a level camera at the **same centre** would see:

* ``"exact"`` (default): de-rotation by R_x(-rho). With x = h/lambda, y = n/lambda::

      h' = lambda x / (cos rho - y sin rho)
      n' = lambda (y cos rho + sin rho) / (cos rho - y sin rho)

  A ray that falls behind the level camera (cos rho - y sin rho <= 0, only for extreme
  pitch) gives ``nan``.
* ``"first_order"``: the paper's eq. (28), h' = h + (h n/lambda) rho,
  n' = n + ((lambda^2 + n^2)/lambda) rho; it differs from the exact map by O(rho^2).

What neither removes is the camera *translation* due to pitch (forward h_c sin rho, down
h_c (1 - cos rho)).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import InputError
from ._checks import as_float_array, check_focal

__all__ = ["pitch_correct", "PITCH_METHODS"]

PITCH_METHODS: tuple[str, ...] = ("exact", "first_order")


def pitch_correct(
    h: Any, n: Any, rho: Any, focal_px: float, method: str = "exact"
) -> tuple[np.ndarray, np.ndarray]:
    """Remove the effect of the camera pitch rho from image features.

    Parameters
    ----------
    h, n : float or array_like
        Pixel coordinates from the principal point in the pitched camera [px]; ``nan``
        entries stay ``nan``.
    rho : float or array_like
        Pitch (measured or estimated) [rad], forward > 0; broadcast with h and n.
    focal_px : float
        Focal length lambda [px] (> 0).
    method : {"exact", "first_order"}
        Exact de-rotation or the paper's eq. (28).

    Returns
    -------
    h_corr, n_corr : numpy.ndarray
        Corrected coordinates, broadcast shape of h, n, rho.

    Raises
    ------
    ValueError
        Naming ``focal_px`` if it is not finite and positive, or ``method`` if unknown.
    """
    lam = check_focal("pitch_correct", focal_px)
    if method not in PITCH_METHODS:
        raise InputError(
            f"pitch_correct.method = {method!r}: expected one of {', '.join(PITCH_METHODS)}")
    h = as_float_array("pitch_correct", "h", h)
    n = as_float_array("pitch_correct", "n", n)
    rho = as_float_array("pitch_correct", "rho", rho)
    h, n, rho = np.broadcast_arrays(h, n, rho)
    if method == "first_order":
        return h + h * n / lam * rho, n + (lam * lam + n * n) / lam * rho
    x = h / lam
    y = n / lam
    c, s = np.cos(rho), np.sin(rho)
    den = c - y * s
    with np.errstate(invalid="ignore"):
        ok = den > 0.0
    safe = np.where(ok, den, 1.0)
    return (np.where(ok, lam * x / safe, np.nan),
            np.where(ok, lam * (y * c + s) / safe, np.nan))
