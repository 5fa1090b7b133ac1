"""Input checks shared by the vision functions; messages name the field and the value."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import InputError
from ..params._validate import check_real

__all__ = ["check_focal", "check_depth", "as_float_array"]


def check_focal(owner: str, focal_px: Any) -> float:
    """Return ``focal_px`` as a float, raising ``ValueError`` naming ``focal_px`` unless > 0."""
    if getattr(focal_px, "ndim", None) == 0 and hasattr(focal_px, "item"):
        focal_px = focal_px.item()
    return check_real(owner, "focal_px", focal_px, low=0.0)


def check_depth(owner: str, Z: Any) -> np.ndarray:
    """Return ``Z`` as a float array, raising ``ValueError`` naming ``Z`` unless all finite > 0."""
    try:
        arr = np.asarray(Z, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{owner}.Z = {Z!r}: expected finite depth(s) > 0 [m]") from exc
    bad = ~(np.isfinite(arr) & (arr > 0.0))
    if np.any(bad):
        first = arr[bad].flat[0] if arr.ndim else float(arr)
        where = ("" if arr.ndim == 0
                 else f" (first bad entry at index {np.argwhere(bad)[0].tolist()})")
        raise InputError(
            f"{owner}.Z = {first!r}{where}: expected finite depth(s) > 0 along the optical "
            "axis [m]"
        )
    return arr


def as_float_array(owner: str, name: str, value: Any) -> np.ndarray:
    """``np.asarray(value, float)`` with a ``ValueError`` naming the field on failure."""
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{owner}.{name} = {value!r}: expected real number(s)") from exc
