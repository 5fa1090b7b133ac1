"""Shared validation for the parameter dataclasses.

Every check raises ``ValueError`` whose message names the field, the value and the
allowed range, so that a CLI user sees one line that says what to fix.
"""

from __future__ import annotations

import math
import numbers
from typing import Any

from ..errors import InputError

__all__ = ["check_real", "check_int", "check_unknown_keys", "check_positive_or_inf"]


def check_real(
    owner: str,
    name: str,
    value: Any,
    *,
    low: float | None = None,
    high: float | None = None,
    low_inclusive: bool = False,
    high_inclusive: bool = True,
) -> float:
    """Return ``value`` as a float after checking that it is a finite real in range.

    Parameters
    ----------
    owner : str
        Class or section name used in the message (e.g. ``"WIPParams"``).
    name : str
        Field name.
    value : Any
        Candidate value. ``bool`` and strings are rejected even though ``bool`` is an int.
    low, high : float, optional
        Bounds; ``None`` means unbounded.
    low_inclusive, high_inclusive : bool
        Whether the bounds themselves are allowed.

    Raises
    ------
    ValueError
        If the value is not a finite real number inside the range.
    """
    rng = _range_text(low, high, low_inclusive, high_inclusive)
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise InputError(
            f"{owner}.{name} = {value!r} ({type(value).__name__}): "
            f"expected a finite real number {rng}"
        )
    x = float(value)
    if not math.isfinite(x):
        raise InputError(f"{owner}.{name} = {value!r}: expected a finite real number {rng}")
    bad_low = low is not None and (x < low or (x == low and not low_inclusive))
    bad_high = high is not None and (x > high or (x == high and not high_inclusive))
    if bad_low or bad_high:
        raise InputError(f"{owner}.{name} = {value!r}: out of range, allowed {rng}")
    return x


def check_int(owner: str, name: str, value: Any, *, low: int = 1) -> int:
    """Return ``value`` as an int after checking that it is an integer ``>= low``.

    Floats with an integral value (``800.0``) are rejected: sizes are counts.
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise InputError(
            f"{owner}.{name} = {value!r} ({type(value).__name__}): expected an integer >= {low}"
        )
    if int(value) < low:
        raise InputError(f"{owner}.{name} = {value!r}: out of range, allowed integer >= {low}")
    return int(value)


def check_unknown_keys(owner: str, given: dict[str, Any], allowed: set[str]) -> None:
    """Raise ``ValueError`` naming every key of ``given`` that is not in ``allowed``."""
    unknown = sorted(set(given) - allowed)
    if unknown:
        raise InputError(
            f"{owner}: unknown key(s) {', '.join(map(repr, unknown))}; "
            f"allowed: {', '.join(sorted(allowed))}"
        )


def _range_text(low: float | None, high: float | None, lo_inc: bool, hi_inc: bool) -> str:
    if low is None and high is None:
        return "(any value)"
    if high is None:
        return f"{'>=' if lo_inc else '>'} {low:g}"
    if low is None:
        return f"{'<=' if hi_inc else '<'} {high:g}"
    return f"in {'[' if lo_inc else '('}{low:g}, {high:g}{']' if hi_inc else ')'}"


def check_positive_or_inf(owner: str, name: str, value: Any) -> float:
    """A real > 0 where ``inf`` means "unbounded" (e.g. a friction coefficient whose
    infinite value switches a check off)."""
    if isinstance(value, (int, float)) and not isinstance(value, bool) and value == math.inf:
        return math.inf
    return check_real(owner, name, value, low=0.0)
