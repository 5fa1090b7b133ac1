"""One declaration of every parameter (docs/design.md, "One declaration per parameter").

Each field of a parameter dataclass is declared once with :func:`param`: its default,
type, unit, bounds, meaning and whether a study may perturb it. Everything else is
derived from that declaration:

- the dataclass's validation (:func:`validate`, called by ``__post_init__``);
- the scenario-file tables and ``--set`` keys (:mod:`wipservo.experiments.schema`);
- the study's and sweep's perturbation keys (``TABLE.KEY`` of every perturbable field);
- ``wipservo params`` and the generated parameter reference (docs/parameters.md).

Bounds are inclusive unless ``low_open`` / ``high_open``; every real is finite unless
``inf_ok`` (``+inf`` then switches a check off, e.g. an unlimited friction coefficient).
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from ..errors import InputError

__all__ = ["Param", "param", "declared", "validate", "check_keys", "field_docs"]

#: The bound of a real with no physical bound: no overflow or zero division is reachable
#: from values that look valid.
BIG = 1e9

_KIND_WORDS = {"real": "a finite number", "int": "an integer",
               "reals": "a list of finite numbers", "matrix": "a list of lists of numbers",
               "pair": "a list of two numbers"}


@dataclass(frozen=True)
class Param:
    """Type, range and meaning of one value.

    Parameters
    ----------
    kind : {"real", "int", "bool", "str", "reals", "matrix", "pair", "table"}
        ``reals`` is a list of reals, ``matrix`` a list of equal-length lists of reals,
        ``pair`` a list of two reals.
    low, high : float, optional
        Bounds (inclusive unless ``low_open`` / ``high_open``); ``None``: unbounded.
    choices : tuple of str, optional
        The words a ``str`` field allows.
    unit : str
        SI unit (``""`` for a pure number or a word).
    doc : str
        Meaning, one sentence (the parameter reference and ``wipservo params`` show it).
    perturb : bool
        Whether a study or sweep may perturb it (as ``TABLE.KEY``).
    inf_ok : bool
        ``+inf`` is allowed (it switches a check off).
    optional : bool
        ``None`` is allowed (the doc says what it means).
    """

    kind: str = "real"
    low: float | None = -BIG
    high: float | None = BIG
    low_open: bool = False
    high_open: bool = False
    choices: tuple[str, ...] | None = None
    unit: str = ""
    doc: str = ""
    perturb: bool = False
    inf_ok: bool = False
    optional: bool = False

    def allowed(self) -> str:
        """What the field allows, in words."""
        if self.kind == "table":
            return "a table"
        if self.kind == "bool":
            return "true or false"
        if self.kind == "str":
            return ("one of " + ", ".join(self.choices)) if self.choices else "a word"
        rng = ""
        if self.low is not None or self.high is not None:
            lo = "-inf" if self.low is None else f"{self.low:g}"
            hi = "inf" if self.high is None else f"{self.high:g}"
            rng = (f" in {'(' if self.low_open else '['}{lo}, {hi}"
                   f"{')' if self.high_open else ']'}")
        what = _KIND_WORDS[self.kind] + rng
        if self.inf_ok:
            what += " or inf"
        return what

    def _in_range(self, x: float) -> bool:
        lo, hi = self.low, self.high
        return not ((lo is not None and (x < lo or (self.low_open and x == lo)))
                    or (hi is not None and (x > hi or (self.high_open and x == hi))))

    def check(self, name: str, value: Any, where: str = "") -> Any:
        """Check one value; return it (reals as float, lists of reals as floats).

        Raises
        ------
        InputError
            One line: ``where``, ``name = value (type)``, what the field allows.
        """

        def bad(why: str = "") -> InputError:
            shown = repr(value) if not isinstance(value, dict) else "a table"
            return InputError(f"{where}{name} = {shown} ({type(value).__name__}): "
                              f"{why}expected {self.allowed()}")

        if value is None and self.optional:
            return None
        if self.kind == "table":
            if not isinstance(value, dict):
                raise bad()
            return value
        if isinstance(value, dict):
            raise bad("a table where a value belongs; ")
        if self.kind == "bool":
            if not isinstance(value, (bool, _np_bool())):
                raise bad()
            return bool(value)
        if self.kind == "str":
            if not isinstance(value, str) or (self.choices and value not in self.choices):
                raise bad()
            return value
        if self.kind in ("real", "int"):
            if isinstance(value, (list, tuple)):
                raise bad("a list where a number belongs; ")
            if self.kind == "int":
                if isinstance(value, (bool, _np_bool())) or not isinstance(value,
                                                                        numbers.Integral):
                    raise bad()
                if not self._in_range(int(value)):
                    raise bad("out of range; ")
                return int(value)
            if not _is_real(value):
                raise bad()
            x = float(value)
            if x == math.inf and self.inf_ok:
                return x
            if not math.isfinite(x):
                raise bad()
            if not self._in_range(x):
                raise bad("out of range; ")
            return x
        # lists (a numpy array from Python counts as its nested list)
        if hasattr(value, "tolist") and not isinstance(value, (list, tuple)):
            value = value.tolist()
        if not isinstance(value, (list, tuple)):
            raise bad()
        rows = list(value) if self.kind == "matrix" else [value]
        if self.kind == "matrix" and (not rows or not all(isinstance(r, (list, tuple))
                                                          for r in rows)
                                      or len({len(r) for r in rows}) != 1):
            raise bad()
        for row in rows:
            if not row or not all(_is_real(x) and math.isfinite(float(x)) for x in row):
                raise bad()
            if not all(self._in_range(float(x)) for x in row):
                raise bad("out of range; ")
        if self.kind == "pair" and len(value) != 2:
            raise bad()
        return value


def _np_bool() -> type:
    import numpy as np

    return np.bool_


def _is_real(v: Any) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, (bool, _np_bool()))


def _infer_kind(default: Any) -> str:
    if isinstance(default, bool):
        return "bool"
    if isinstance(default, int):
        return "int"
    if isinstance(default, str):
        return "str"
    if isinstance(default, tuple):
        return "pair" if len(default) == 2 else "reals"
    return "real"


def param(default: Any, doc: str, unit: str = "", *, kind: str | None = None,
          **bounds: Any) -> Any:
    """Declare one field of a parameter dataclass (its default, meaning, unit and range).

    Parameters
    ----------
    default : object
        The default value (its type decides the kind unless ``kind`` is given).
    doc : str
        Meaning, one sentence.
    unit : str
        SI unit.
    kind : str, optional
        :class:`Param` kind (default: from the default's type).
    **bounds
        Any other :class:`Param` field (``low``, ``high``, ``low_open``, ``high_open``,
        ``choices``, ``perturb``, ``inf_ok``, ``optional``).

    Returns
    -------
    dataclasses.Field
        The field, with its :class:`Param` under ``metadata["param"]``.
    """
    k = kind or _infer_kind(default)
    if k in ("str", "bool"):
        bounds.setdefault("low", None)
        bounds.setdefault("high", None)
    p = Param(kind=k, unit=unit, doc=doc, **bounds)
    return dataclasses.field(default=default, metadata={"param": p})


def declared(cls: Any) -> dict[str, Param]:
    """The declared fields of a parameter dataclass (or instance): name -> :class:`Param`."""
    return {f.name: f.metadata["param"] for f in dataclasses.fields(cls)
            if "param" in f.metadata}


def validate(obj: Any, owner: str | None = None) -> None:
    """Check every declared field of a frozen dataclass instance and store it coerced
    (reals as float); the first bad one raises :class:`~wipservo.errors.InputError`
    naming ``Owner.field``, the value and what is allowed."""
    owner = owner or type(obj).__name__
    for name, p in declared(obj).items():
        value = p.check(f"{owner}.{name}", getattr(obj, name))
        if p.kind in ("reals", "pair") and value is not None:
            value = tuple(float(x) for x in value)
        object.__setattr__(obj, name, value)


def check_keys(owner: str, given: Mapping[str, Any], allowed: set[str] | Mapping[str, Any]
               ) -> None:
    """Unknown keys raise :class:`~wipservo.errors.InputError` naming each one."""
    unknown = sorted(set(given) - set(allowed))
    if unknown:
        raise InputError(f"{owner}: unknown key(s) {', '.join(map(repr, unknown))}; "
                         f"allowed: {', '.join(sorted(allowed))}")


def field_docs(cls: Any) -> str:
    """A numpydoc ``Parameters`` section generated from the declarations."""
    lines = ["Parameters", "----------"]
    for name, p in declared(cls).items():
        unit = f" [{p.unit}]" if p.unit else ""
        lines += [f"{name} : {p.kind}", f"    {p.doc}{unit} Allowed: {p.allowed()}."]
    return "\n".join(lines)
