"""A record for the paper's checkable claims (equations.md 7) and criterion helpers.

Each claim is reported as the dict of SPEC.md 6::

    {"id": "C1", "claim": "...", "criterion": "...", "measured": {...},
     "status": "reproduced" | "partial" | "not_reproduced", "parameters": {...}}

A status is always computed from a fixed, stated criterion, never typed in. The helpers
below turn boolean checks into a status in the few patterns the claims use, and make
measured values JSON-able.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import InputError

__all__ = [
    "STATUSES", "REPRODUCED", "PARTIAL", "NOT_REPRODUCED", "Claim", "status_all_any",
    "status_primary_fallback", "status_count", "jsonable", "claims_table_markdown",
    "validate_claim_dict",
]

REPRODUCED = "reproduced"
PARTIAL = "partial"
NOT_REPRODUCED = "not_reproduced"
STATUSES = (REPRODUCED, PARTIAL, NOT_REPRODUCED)
_KEYS = ("id", "claim", "criterion", "measured", "status", "parameters")


@dataclass
class Claim:
    """One checked claim.

    Attributes
    ----------
    id : str
        Claim id, e.g. ``"C1"``.
    claim : str
        What the paper says (short paraphrase).
    criterion : str
        The fixed rule that maps the measured values to the status, in words.
    measured : dict
        Measured numbers (JSON-able after :func:`jsonable`).
    status : str
        One of :data:`STATUSES`.
    parameters : dict
        What the runs used (controller gains, friction, scenario).
    """

    id: str
    claim: str
    criterion: str
    measured: dict[str, Any]
    status: str
    parameters: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.status not in STATUSES:
            raise InputError(f"Claim.status = {self.status!r}: allowed {', '.join(STATUSES)}")

    def to_dict(self) -> dict[str, Any]:
        """The SPEC.md 6 record, JSON-able."""
        return {"id": self.id, "claim": self.claim, "criterion": self.criterion,
                "measured": jsonable(self.measured), "status": self.status,
                "parameters": jsonable(self.parameters)}


def status_all_any(checks: Sequence[bool]) -> str:
    """``reproduced`` if all checks hold, ``partial`` if some do, else ``not_reproduced``."""
    checks = [bool(c) for c in checks]
    if not checks:
        raise InputError("checks: at least one check is needed")
    if all(checks):
        return REPRODUCED
    return PARTIAL if any(checks) else NOT_REPRODUCED


def status_primary_fallback(primary: bool, fallback: bool | Iterable[bool]) -> str:
    """``reproduced`` if the primary (default-configuration) check holds; ``partial`` if
    only a fallback (a sensitivity configuration) does; else ``not_reproduced``."""
    if primary:
        return REPRODUCED
    fb = fallback if isinstance(fallback, bool) else any(bool(f) for f in fallback)
    return PARTIAL if fb else NOT_REPRODUCED


def status_count(n_true: int, n_total: int) -> str:
    """Like :func:`status_all_any` from a count of passed checks."""
    if n_total <= 0:
        raise InputError(f"n_total = {n_total}: must be positive")
    if n_true >= n_total:
        return REPRODUCED
    return PARTIAL if n_true > 0 else NOT_REPRODUCED


def jsonable(x: Any) -> Any:
    """Convert numpy scalars/arrays, tuples and non-finite floats to JSON-safe values.

    NaN and infinities become ``None`` (strict JSON has no such numbers).
    """
    if isinstance(x, Mapping):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        f = float(x)
        return f if math.isfinite(f) else None
    if x is None or isinstance(x, str):
        return x
    return str(x)


def validate_claim_dict(d: Mapping[str, Any]) -> None:
    """Raise ``ValueError`` unless ``d`` has the SPEC.md 6 keys and a valid status."""
    missing = [k for k in _KEYS if k not in d]
    if missing:
        raise InputError(f"claim record: missing key(s) {', '.join(missing)}")
    if d["status"] not in STATUSES:
        raise InputError(f"claim {d.get('id')!r}: status = {d['status']!r}, allowed "
                         f"{', '.join(STATUSES)}")
    if not isinstance(d["measured"], Mapping) or not isinstance(d["parameters"], Mapping):
        raise InputError(f"claim {d.get('id')!r}: measured and parameters must be dicts")


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, Mapping):
        return "{" + ", ".join(f"{k}: {_fmt(x)}" for k, x in v.items()) + "}"
    return str(v)


def claims_table_markdown(claims: Iterable[Mapping[str, Any] | Claim],
                          keys: Mapping[str, Sequence[str]] | None = None) -> str:
    """A Markdown table id | claim | status | measured (headline values).

    ``keys`` optionally selects, per claim id, which measured entries to show.
    """
    lines = ["| id | claim | status | measured |", "|---|---|---|---|"]
    for c in claims:
        d = c.to_dict() if isinstance(c, Claim) else dict(c)
        meas = d["measured"]
        sel = (keys or {}).get(d["id"])
        items = [(k, meas[k]) for k in sel if k in meas] if sel else list(meas.items())
        shown = "; ".join(f"{k} = {_fmt(v)}" for k, v in items if not isinstance(v, Mapping))
        lines.append(f"| {d['id']} | {d['claim']} | {d['status']} | {shown} |")
    return "\n".join(lines)
