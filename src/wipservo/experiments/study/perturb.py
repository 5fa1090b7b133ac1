"""Perturbation keys, their distributions and the per-run draws (the package docstring)."""

from __future__ import annotations

import zlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ...dynamics.state import S_PSI, S_RHO, S_X, S_Y
from ...errors import InputError
from ...params._validate import check_real, check_unknown_keys
from ...params.declare import Param, declared
from ..assemble import LEGACY_KEYS
from ..schema import DECLARING, SCENARIO_TABLES
from .scoring import _INF


@dataclass(frozen=True)
class _Key:
    group: str
    kind: str  # "real", "int", "bool"
    low: float = -_INF
    high: float = _INF
    low_inclusive: bool = True
    high_inclusive: bool = True
    doc: str = ""
    param: Any = None  # the declaration that checks a value (a spread: its own)

    def __post_init__(self) -> None:
        if self.param is None:
            object.__setattr__(self, "param", Param(
                self.kind, None if self.low == -_INF else self.low,
                None if self.high == _INF else self.high, not self.low_inclusive,
                not self.high_inclusive, doc=self.doc, perturb=True))


#: The table of a perturbation key -> its group (what it applies to).
_GROUPS = {"noise": "vision", "camera": "vision", "camera.image": "vision",
           "landmark": "vision", "task": "task", "servo": "servo", "robot": "model",
           "sim": "sim", "plant": "physics", "sensors": "sensors", "actuators": "actuators",
           "disturbance": "disturbance", "mismatch": "mismatch", "start": "initial",
           "controller.lqr": "controller", "controller.pfl": "controller"}


def _key_of(table: str, p: Any) -> _Key:
    unit = f" [{p.unit}]" if p.unit else ""
    return _Key(_GROUPS[table], p.kind, -_INF if p.low is None else p.low,
                _INF if p.high is None else p.high, not p.low_open, not p.high_open,
                p.doc + unit, p)


def _perturbation_keys() -> dict[str, _Key]:
    """Every perturbable declared field as ``TABLE.KEY``, its legacy flat name, and the
    spreads (derived from the declarations: one range per parameter)."""
    keys = {f"{t}.{k}": _key_of(t, p) for t, cls in DECLARING.items()
            for k, p in declared(cls).items() if p.perturb}
    keys.update({old: keys[new] for old, new in LEGACY_KEYS.items()
                 if new in keys and not new.startswith(("mismatch.", "start."))})
    keys.update({
        "mass_rel_std": _Key("mismatch", "real", 0.0, 0.5, doc="relative std of body and "
                             "wheel masses (plant only)"),
        "inertia_rel_std": _Key("mismatch", "real", 0.0, 0.5, doc="relative std of the "
                                "body and wheel inertias (plant only)"),
        "com_height_rel_std": _Key("mismatch", "real", 0.0, 0.5, doc="relative std of the "
                                   "centre-of-mass height (plant only)"),
        "x0_std": _Key("initial", "real", 0.0, 100.0, doc="start x spread [m]"),
        "y0_std": _Key("initial", "real", 0.0, 100.0, doc="start y spread [m]"),
        "psi0_std": _Key("initial", "real", 0.0, 10.0, doc="start heading spread [rad]"),
        "rho0_std": _Key("initial", "real", 0.0, 1.0, doc="start pitch spread [rad]"),
    })
    return keys


#: Perturbation keys: group, type, allowed range and meaning.
PERTURBATIONS: dict[str, _Key] = _perturbation_keys()
#: ``TABLE.KEY`` -> the legacy flat name whose random stream it keeps.
_STREAM_OF = {new: old for old, new in LEGACY_KEYS.items()}


def _canonical(key: str) -> str:
    return LEGACY_KEYS.get(key, key)

_MISMATCH_FIELDS = {
    "mass_rel_std": ("body_mass", "wheel_mass"),
    "inertia_rel_std": ("inertia_roll", "inertia_pitch", "inertia_yaw", "wheel_inertia_axle",
                        "wheel_inertia_diameter"),
    "com_height_rel_std": ("com_height",),
}
_INITIAL = {"x0_std": ("x0_offset", S_X), "y0_std": ("y0_offset", S_Y),
            "psi0_std": ("psi0_offset", S_PSI), "rho0_std": ("rho0_offset", S_RHO)}
_FACTOR_CLIP = (0.5, 1.5)


# --------------------------------------------------------------------------- perturbations
@dataclass(frozen=True)
class _Dist:
    key: str
    kind: str  # fixed | uniform | normal | choice
    args: tuple[Any, ...]

    def sample(self, rng_factory: Callable[[], np.random.Generator]) -> Any:
        spec = PERTURBATIONS[self.key]
        if self.kind == "fixed":
            return self.args[0]
        rng = rng_factory()
        if self.kind == "choice":
            return self.args[int(rng.integers(len(self.args)))]
        if self.kind == "uniform":
            lo, hi = self.args
            if spec.kind == "int":
                return int(rng.integers(int(lo), int(hi) + 1))
            return float(rng.uniform(lo, hi))
        mean, std = self.args
        x = float(mean + std * rng.standard_normal())
        x = min(max(x, spec.low), spec.high)
        if spec.kind == "int":
            return int(round(x))
        if not spec.low_inclusive and x <= spec.low:
            x = float(np.nextafter(spec.low, _INF))
        if not spec.high_inclusive and x >= spec.high:
            x = float(np.nextafter(spec.high, -_INF))
        return x

    def describe(self) -> Any:
        if self.kind == "fixed":
            return self.args[0]
        if self.kind == "choice":
            return {"dist": "choice", "values": list(self.args)}
        if self.kind == "uniform":
            return {"dist": "uniform", "low": self.args[0], "high": self.args[1]}
        return {"dist": "normal", "mean": self.args[0], "std": self.args[1]}


def _check_value(key: str, value: Any) -> Any:
    """One perturbation value, checked by its declaration (the field's own range)."""
    return PERTURBATIONS[key].param.check(f"perturbations.{key}", value)


def _parse_one(key: str, spec: Any) -> _Dist:
    kind = PERTURBATIONS[key].kind
    if isinstance(spec, Mapping):
        spec = dict(spec)
        dist = spec.pop("dist", None)
        allowed = {"uniform": {"low", "high"}, "normal": {"mean", "std"},
                   "choice": {"values"}}
        if dist not in allowed:
            raise InputError(f"perturbations.{key}.dist = {dist!r}: allowed "
                             f"{', '.join(allowed)}")
        check_unknown_keys(f"perturbations.{key}", spec, allowed[dist])
        missing = sorted(allowed[dist] - set(spec))
        if missing:
            raise InputError(f"perturbations.{key}: {dist} needs {', '.join(missing)}")
        if dist == "choice":
            vals = spec["values"]
            if not isinstance(vals, (list, tuple)) or not vals:
                raise InputError(f"perturbations.{key}.values = {vals!r}: expected a "
                                 "non-empty list")
            return _Dist(key, "choice", tuple(_check_value(key, v) for v in vals))
        if kind == "bool":
            raise InputError(f"perturbations.{key}: a boolean takes a value or a choice, "
                             f"not {dist}")
        if dist == "uniform":
            return _uniform(key, spec["low"], spec["high"])
        mean = check_real(f"perturbations.{key}", "mean", spec["mean"])
        std = check_real(f"perturbations.{key}", "std", spec["std"], low=0.0,
                         low_inclusive=True)
        return _Dist(key, "normal", (mean, std))
    if isinstance(spec, (list, tuple)):
        if len(spec) != 2 or kind == "bool":
            raise InputError(f"perturbations.{key} = {list(spec)!r}: expected [low, high] "
                             "(uniform) or a table {dist = ...}")
        return _uniform(key, spec[0], spec[1])
    return _Dist(key, "fixed", (_check_value(key, spec),))


def _uniform(key: str, low: Any, high: Any) -> _Dist:
    lo, hi = _check_value(key, low), _check_value(key, high)
    if hi < lo:
        raise InputError(f"perturbations.{key}: low = {lo!r} exceeds high = {hi!r}")
    return _Dist(key, "uniform", (lo, hi))


def parse_perturbations(perturbations: Mapping[str, Any] | None) -> dict[str, _Dist]:
    """Validate a perturbation mapping (module docstring); unknown keys raise ``ValueError``."""
    p = dict(perturbations or {})
    check_unknown_keys("perturbations", p, set(PERTURBATIONS))
    seen: dict[str, str] = {}
    for k in sorted(p):
        c = _canonical(k)
        if c in seen:
            raise InputError(f"perturbations.{k} and perturbations.{seen[c]}: the same "
                             f"parameter ({c}) given twice; give {c}")
        seen[c] = k
    return {k: _parse_one(k, p[k]) for k in sorted(p)}


def _check_applicable(scenario: str, plant: str, keys: Sequence[str]) -> None:
    for k in keys:
        c = _canonical(k)
        g = PERTURBATIONS[k].group
        table = c.rpartition(".")[0] if "." in c else None
        if g == "vision" and scenario != "annulus":
            raise InputError(f"perturbations.{k}: camera perturbations apply to the annulus "
                             f"scenario only, not {scenario!r}")
        own = {"lqr": "controller.lqr", "pfl": "controller.pfl"}.get(plant)
        if g == "controller" and own is not None and table != own:
            raise InputError(f"perturbations.{k}: the {plant} plant has no such controller "
                             f"option (its table is [{own}])")
        if table is not None and table not in SCENARIO_TABLES[scenario]:
            raise InputError(f"perturbations.{k}: [{table}] is not a table of the "
                             f"{scenario} scenario")
        if plant == "kinematic" and g in ("sensors", "actuators", "disturbance", "mismatch",
                                          "physics", "controller") or (
                plant == "kinematic" and k in ("rho0_std", "start.rho0_offset",
                                               "start.rhodot0_offset")):
            raise InputError(f"perturbations.{k}: does not apply to the kinematic plant "
                             "(no balance loop)")


def _stream(child: np.random.SeedSequence, name: str) -> np.random.SeedSequence:
    """The named sub-stream of run ``child`` (independent of the other names)."""
    return np.random.SeedSequence(child.entropy,
                                  spawn_key=tuple(child.spawn_key) + (zlib.crc32(name.encode()),))


def sample_run_values(dists: Mapping[str, _Dist], child: np.random.SeedSequence
                      ) -> tuple[dict[str, Any], int]:
    """Concrete perturbation values and the simulation seed of one run.

    Parameters
    ----------
    dists : mapping
        Parsed perturbations (:func:`parse_perturbations`).
    child : numpy.random.SeedSequence
        The run's seed sequence (a child of ``SeedSequence(seed)``).

    Returns
    -------
    values : dict
        Sampled values by key, plus ``<field>_factor`` for mismatch spreads and
        ``<coordinate>_offset`` for initial spreads.
    sim_seed : int
        Seed of the run's simulator generator (``SimConfig.seed``).
    """
    values: dict[str, Any] = {}
    for key, d in dists.items():
        name = _STREAM_OF.get(_canonical(key), key)  # one stream whichever spelling
        values[key] = d.sample(lambda k=name: np.random.default_rng(_stream(child, k)))
    for key, fields in _MISMATCH_FIELDS.items():
        if key in values:
            std = values[key]
            for f in fields:
                z = np.random.default_rng(_stream(child, f"mismatch:{f}")).standard_normal()
                values[f"{f}_factor"] = float(min(max(1.0 + std * z, _FACTOR_CLIP[0]),
                                                  _FACTOR_CLIP[1]))
    for key, (name, _) in _INITIAL.items():
        if key in values:
            z = np.random.default_rng(_stream(child, f"initial:{name}")).standard_normal()
            values[name] = float(values[key] * z)
    # a full 64-bit run seed: it seeds the run's generator streams through a
    # SeedSequence in both execution modes (wipservo.sim.rng.seed_state)
    sim_seed = int(_stream(child, "simulation").generate_state(1, np.uint64)[0])
    return values, sim_seed
