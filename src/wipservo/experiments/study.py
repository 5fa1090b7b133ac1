"""Monte Carlo studies: N seeded runs of a scenario under a perturbation set (SPEC.md 7).

A study runs one scenario (``annulus``, ``balance`` or ``constant_velocity``) on one
plant ``n_runs`` times. Run ``i`` takes its randomness from the child ``i`` of
``numpy.random.SeedSequence(seed).spawn(n_runs)``: every sampled perturbation, every
mismatch factor and initial offset has its own stream below that child (keyed by its
name, so adding a perturbation does not change the values drawn for the others), and
the simulation's own seed (camera and sensor noise) is one more stream. The per-run
values are recorded exactly (``study.json``), so that :func:`replay_run` rebuilds any run
bit for bit.

Perturbations
-------------
A perturbation maps a key of :data:`PERTURBATIONS` to a value specification:

* a number or boolean: the same value in every run;
* ``[low, high]``: uniform on the interval (integers inclusive for integer keys);
* ``{dist = "uniform", low = .., high = ..}``, ``{dist = "normal", mean = .., std = ..}``
  (samples clipped into the key's allowed range, rounded for integer keys) or
  ``{dist = "choice", values = [..]}``.

The ``*_rel_std`` (parameter mismatch) and ``*0_std`` (initial spread) keys are spreads:
each run draws ``factor = 1 + std * N(0, 1)`` (clipped to [0.5, 1.5]) per affected
plant parameter, while the controllers keep the nominal model, and ``offset = std *
N(0, 1)`` per start coordinate. The concrete factors and offsets are recorded per run
(``<field>_factor``, ``<coordinate>_offset``).

Success is status ``done`` with the final angular position error within ``theta_tol``
(default 0.1 rad) for the annulus task, and ``completed`` (ran its duration without
falling or diverging) for the balance scenarios. The switched controller declares
``done`` from the range and the bearing alone, so a run whose theta estimate went wrong
(image triangulation, equations.md 5.2) can end ``done`` at the wrong place on the
circle r = r*; such a run's outcome is ``done_wrong_pose``. Each run has a ``status``
(the simulator's) and an ``outcome`` (``success`` or the reason it is not); both
breakdowns sum to ``n_runs``. The success rate comes with a Clopper-Pearson interval
(:func:`clopper_pearson`).
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import sys
import time
import zlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from .._atomic import atomic_path, save_figure, write_json
from ..dynamics.state import S_PSI, S_RHO, S_X, S_Y
from ..errors import InputError
from ..params._validate import check_int, check_real, check_unknown_keys
from ..params.declare import Param, declared
from ..sim import STATUSES, SimResult
from .assemble import LEGACY_KEYS, assemble, merge_tables, run_assembled, values_to_tables
from .claims import jsonable
from .schema import DECLARING, SCENARIO_TABLES

__all__ = ["STUDY_SCENARIOS", "PERTURBATIONS", "SUCCESS_STATUS", "StudySpec", "StudyResult",
           "clopper_pearson", "run_study", "run_one", "sample_run_values", "replay_run",
           "load_study", "load_study_file", "parse_perturbations", "state_metrics",
           "recorded_metrics", "state_row", "run_jobs", "runs_dataframe", "LoadedStudy",
           "EXPORTS"]

STUDY_SCENARIOS = ("annulus", "balance", "constant_velocity")
SUCCESS_STATUS = {"annulus": "done", "balance": "completed", "constant_velocity": "completed"}
_PLANTS = {"annulus": ("kinematic", "lqr", "pfl"), "balance": ("lqr", "pfl"),
           "constant_velocity": ("lqr", "pfl")}
_CTRL_TABLES = {"controller", "controller.lqr", "controller.pfl"}
_BASE_TABLES = {"annulus": {"robot", "camera", "camera.image", "landmark", "task", "servo",
                            "noise", "sim", "plant"} | _CTRL_TABLES,
                "balance": {"robot", "options", "plant"} | _CTRL_TABLES,
                "constant_velocity": {"robot", "options", "plant"} | _CTRL_TABLES}
ENGINES = ("python", "compiled", "auto")
_INF = math.inf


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
           "disturbance": "disturbance", "mismatch": "mismatch", "start": "initial"}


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
_ROW_METRICS = ("t_end", "completion_time", "max_abs_beta", "max_abs_rho", "rms_rho",
                "switches", "final_e_r", "final_e_theta", "annulus_violation_m",
                "min_dots_in_image", "fov_kept", "theta_est_max_err", "theta_est_rms_err",
                "v_meas_max_err", "v_meas_rms_err", "rho_meas_max_err", "rho_meas_rms_err")
WRONG_POSE = "done_wrong_pose"
THETA_TOL = 0.1
_STAT_METRICS = ("completion_time", "max_abs_beta", "max_abs_rho", "rms_rho", "t_end")


#: Format of study.json. 2: run seeds are full 64-bit and every run's noise comes from
#: the one-loop generator (MRG32k3a, wipservo.sim.rng), the same in every engine.
STUDY_FORMAT = "wipservo-study-2"
#: Table formats beside runs.csv (``--export``).
EXPORTS = ("parquet",)

# --------------------------------------------------------------------------- statistics
def clopper_pearson(successes: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Exact (Clopper-Pearson) confidence interval of a binomial proportion.

    Parameters
    ----------
    successes : int
        Number of successes k, ``0 <= k <= n``.
    n : int
        Number of trials, ``n >= 1``.
    confidence : float
        Two-sided confidence level in (0, 1).

    Returns
    -------
    (float, float)
        ``(lower, upper)``: ``Beta(a/2; k, n-k+1)`` and ``Beta(1-a/2; k+1, n-k)``
        quantiles (``a = 1 - confidence``), 0 and 1 at the ends.

    Examples
    --------
    >>> [round(x, 4) for x in clopper_pearson(5, 10)]
    [0.1871, 0.8129]
    """
    n = check_int("clopper_pearson", "n", n, low=1)
    k = check_int("clopper_pearson", "successes", successes, low=0)
    if k > n:
        raise ValueError(f"clopper_pearson.successes = {k}: out of range, allowed [0, {n}]")
    conf = check_real("clopper_pearson", "confidence", confidence, low=0.0, high=1.0,
                      high_inclusive=False)
    a = 1.0 - conf
    lo = 0.0 if k == 0 else float(stats.beta.ppf(a / 2, k, n - k + 1))
    hi = 1.0 if k == n else float(stats.beta.ppf(1 - a / 2, k + 1, n - k))
    return lo, hi


def _describe(x: Sequence[float]) -> dict[str, Any]:
    arr = np.asarray([v for v in x if v is not None and math.isfinite(v)], dtype=float)
    if len(arr) == 0:
        return {"n": 0}
    return {"n": int(len(arr)), "mean": float(np.mean(arr)), "std": float(np.std(arr)),
            "min": float(np.min(arr)), "median": float(np.median(arr)),
            "p95": float(np.percentile(arr, 95)), "max": float(np.max(arr))}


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
            raise ValueError(f"perturbations.{key}.dist = {dist!r}: allowed "
                             f"{', '.join(allowed)}")
        check_unknown_keys(f"perturbations.{key}", spec, allowed[dist])
        missing = sorted(allowed[dist] - set(spec))
        if missing:
            raise ValueError(f"perturbations.{key}: {dist} needs {', '.join(missing)}")
        if dist == "choice":
            vals = spec["values"]
            if not isinstance(vals, (list, tuple)) or not vals:
                raise ValueError(f"perturbations.{key}.values = {vals!r}: expected a "
                                 "non-empty list")
            return _Dist(key, "choice", tuple(_check_value(key, v) for v in vals))
        if kind == "bool":
            raise ValueError(f"perturbations.{key}: a boolean takes a value or a choice, "
                             f"not {dist}")
        if dist == "uniform":
            return _uniform(key, spec["low"], spec["high"])
        mean = check_real(f"perturbations.{key}", "mean", spec["mean"])
        std = check_real(f"perturbations.{key}", "std", spec["std"], low=0.0,
                         low_inclusive=True)
        return _Dist(key, "normal", (mean, std))
    if isinstance(spec, (list, tuple)):
        if len(spec) != 2 or kind == "bool":
            raise ValueError(f"perturbations.{key} = {list(spec)!r}: expected [low, high] "
                             "(uniform) or a table {dist = ...}")
        return _uniform(key, spec[0], spec[1])
    return _Dist(key, "fixed", (_check_value(key, spec),))


def _uniform(key: str, low: Any, high: Any) -> _Dist:
    lo, hi = _check_value(key, low), _check_value(key, high)
    if hi < lo:
        raise ValueError(f"perturbations.{key}: low = {lo!r} exceeds high = {hi!r}")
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
        if table is not None and table not in SCENARIO_TABLES[scenario]:
            raise InputError(f"perturbations.{k}: [{table}] is not a table of the "
                             f"{scenario} scenario")
        if plant == "kinematic" and g in ("sensors", "actuators", "disturbance", "mismatch",
                                          "physics") or (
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


# --------------------------------------------------------------------------- one run
def _build(scenario: str, plant: str, base: Mapping[str, Any], values: Mapping[str, Any],
           sim_seed: int) -> dict[str, Any]:
    """The components of one run: the base tables with the run's values merged, through
    the one assembly (:func:`wipservo.experiments.assemble.assemble`)."""
    return assemble(scenario, plant, merge_tables(base, values_to_tables(values)), sim_seed)


def run_one(scenario: str, plant: str, values: Mapping[str, Any] | None = None,
            seed: int = 0, *, base: Mapping[str, Any] | None = None,
            engine: str = "auto") -> SimResult:
    """One run of a study with concrete perturbation values.

    Parameters
    ----------
    scenario : {"annulus", "balance", "constant_velocity"}
    plant : str
        ``kinematic``, ``lqr`` or ``pfl`` for the annulus; ``lqr`` or ``pfl`` otherwise.
    values : mapping, optional
        Concrete values as :func:`sample_run_values` returns them.
    seed : int
        Simulation seed (``SimConfig.seed``).
    base : mapping, optional
        Scenario tables as in a scenario TOML file (``robot``, ``task``, ``sim``, ...).
    engine : {"auto", "compiled", "python"}
        Execution mode (:func:`wipservo.sim.simulate`); the same bits in each.

    Returns
    -------
    SimResult
        With ``meta["metrics"]`` and ``meta["study_values"]``
        (:func:`~wipservo.experiments.assemble.run_assembled`).
    """
    if engine not in ENGINES:
        raise InputError(f"engine = {engine!r}: allowed {', '.join(ENGINES)}")
    values = dict(values or {})
    return run_assembled(_build(scenario, plant, base or {}, values, seed), engine, values)


def _outcome(scenario: str, status: str, metrics: Mapping[str, Any], theta_tol: float) -> str:
    if status != SUCCESS_STATUS[scenario]:
        return status
    if scenario == "annulus":
        e = metrics.get("final_e_theta")
        if e is None or not abs(e) <= theta_tol:
            return WRONG_POSE
    return "success"


def _row_head(scenario: str, index: int, sim_seed: int, status: str, message: str,
              metrics: Mapping[str, Any], values: Mapping[str, Any], theta_tol: float,
              engine: str) -> dict[str, Any]:
    outcome = _outcome(scenario, status, metrics, theta_tol)
    row: dict[str, Any] = {"index": index, "seed": sim_seed, "status": status,
                           "outcome": outcome, "success": outcome == "success"}
    for k in _ROW_METRICS:
        row[k] = metrics.get(k)
    row["engine"] = engine
    row["message"] = message
    row["values"] = dict(values)
    return jsonable(row)


def state_metrics(scenario: str, X: np.ndarray, status: str, r_star: float | None = None,
                  annulus: tuple[float, float] | None = None) -> dict[str, Any]:
    """The row metrics of one run from its final episode state ``X`` alone.

    The batch records nothing, so a study row comes from the running statistics of the
    episode state (:mod:`wipservo.sim.layout`: ``max_abs_rho``, ``sum_rho2``,
    ``frame_statistics``, the last frame's measurement, the servo's switch count), the
    same in the interpreted and the compiled loop. :func:`recorded_metrics` computes the
    same numbers from a recorded run (the check of ``replay_checks`` and the tests).

    Parameters
    ----------
    scenario : str
    X : ndarray
        Final episode state.
    status : str
        The run's end status.
    r_star, annulus : float and (float, float), optional
        The annulus task's goal range and [r_min, r_max] (annulus only).
    """
    from ..control.servo import M_SWITCHES
    from ..sim import layout as lay

    nrec = X[lay.X_NREC]
    t_end = float(X[lay.X_LAST_T]) if nrec > 0 else 0.0
    m: dict[str, Any] = {"t_end": t_end}
    if scenario != "annulus":
        if nrec > 0:
            m["max_abs_rho"] = float(X[lay.X_MAX_RHO])
            m["rms_rho"] = float(math.sqrt(X[lay.X_SUM_RHO2] / nrec))
        m["completion_time"] = None
        return m
    m["completion_time"] = t_end if status == "done" else None
    if X[lay.X_NFR] == 0 or not math.isfinite(X[lay.X_FSTAT + 1]):
        return m
    f, fs = lay.X_FMEAS, lay.X_FSTAT
    m["switches"] = (max(0, int(X[lay.X_SERVO + M_SWITCHES]))
                     if X[lay.X_SERVO_RAN] != 0.0 else 0)
    m["max_abs_beta"] = float(X[fs])
    m["min_dots_in_image"] = int(X[fs + 3])
    m["fov_kept"] = bool(m["min_dots_in_image"] >= 5)
    assert annulus is not None and r_star is not None
    m["annulus_violation_m"] = float(max(0.0, annulus[0] - float(X[fs + 1]),
                                         float(X[fs + 2]) - annulus[1]))
    m["max_abs_rho"] = float(X[lay.X_MAX_RHO])
    m["rms_rho"] = float(math.sqrt(X[lay.X_SUM_RHO2] / nrec))
    m["final_e_r"] = float(X[f + 3] - r_star)
    m["final_e_theta"] = float(X[f + 5])
    e = lay.X_ESTAT
    m["theta_est_max_err"] = float(X[e + 1]) if X[e] > 0 else None
    m["theta_est_rms_err"] = float(math.sqrt(X[e + 2] / X[e])) if X[e] > 0 else None
    m["v_meas_max_err"] = float(X[e + 4])
    m["v_meas_rms_err"] = float(math.sqrt(X[e + 5] / X[e + 3]))
    m["rho_meas_max_err"] = float(X[e + 6])
    m["rho_meas_rms_err"] = float(math.sqrt(X[e + 7] / X[e + 3]))
    return m


def recorded_metrics(scenario: str, res: SimResult) -> dict[str, Any]:
    """The row metrics of :func:`state_metrics` from a recorded run (an independent check).

    Everything but ``rms_rho`` is taken from ``res.meta["metrics"]`` (the recorded
    metrics of :func:`run_one`); ``rms_rho`` is the root of the sequential sum of rho^2
    over the records, the sum the episode state keeps.
    """
    m = dict(res.meta.get("metrics", {}))
    rho = res["rho"]
    out = {k: m.get(k) for k in _ROW_METRICS}
    out["t_end"] = res.t_end
    if len(rho):
        out["rms_rho"] = float(math.sqrt(float(np.cumsum(rho * rho)[-1]) / len(rho)))
        out["max_abs_rho"] = float(np.max(np.abs(rho)))
    if scenario == "annulus" and out.get("switches") is None and len(res.frames["t"]):
        out["switches"] = 0
    return out


def state_row(scenario: str, job: Mapping[str, Any], status: str, message: str,
              X: np.ndarray, b: Mapping[str, Any], theta_tol: float,
              engine: str) -> dict[str, Any]:
    """The table row of one run from its final episode state (:func:`state_metrics`)."""
    if scenario == "annulus":
        sp = b["task"].servo
        m = state_metrics(scenario, X, status, sp.r_star, (sp.r_min, sp.r_max))
    else:
        m = state_metrics(scenario, X, status)
    return _row_head(scenario, int(job["index"]), int(job["seed"]), status, message, m,
                     job["values"], theta_tol, engine)


def _row(scenario: str, index: int, sim_seed: int, res: SimResult,
         values: Mapping[str, Any], theta_tol: float = THETA_TOL) -> dict[str, Any]:
    """The table row of a recorded run (:func:`recorded_metrics`); equals its state row."""
    return _row_head(scenario, index, sim_seed, res.status, res.message,
                     recorded_metrics(scenario, res), values, theta_tol,
                     res.meta.get("engine", "python"))


# --------------------------------------------------------------------------- results
@dataclass
class StudyResult:
    """Outcome of a study.

    Attributes
    ----------
    scenario, plant : str
    n_runs, seed : int
    perturbations : dict
        The perturbation specification as given (normalised).
    base : dict
        Scenario tables the runs started from.
    engine : str
    runs : list of dict
        Per-run rows: ``index``, ``seed`` (simulation seed), ``status``, ``outcome``,
        ``success``, ``t_end``, ``completion_time``, ``max_abs_beta``, ``max_abs_rho``,
        ``rms_rho``, ``switches``, ``final_e_r``, ``final_e_theta``, ``engine``,
        ``message`` and ``values`` (the concrete perturbation values of the run); on the
        MuJoCo plant also ``max_slip_m_s``, ``slipped``, ``max_abs_roll_rad``, ``tipped``
        (:func:`wipservo.experiments.physics.plant_row`).
    worst : list of int
        Indices of the worst runs (failures first, then the longest completions or the
        largest max |rho|).
    files : dict
        Paths written by :meth:`save` (and the worst-run ``.npz`` files).
    wall_time_s : float
    """

    scenario: str
    plant: str
    n_runs: int
    seed: int
    perturbations: dict[str, Any]
    base: dict[str, Any]
    engine: str
    runs: list[dict[str, Any]]
    worst: list[int] = field(default_factory=list)
    files: dict[str, Any] = field(default_factory=dict)
    wall_time_s: float = 0.0
    replay_checks: dict[str, bool] = field(default_factory=dict)
    theta_tol: float = THETA_TOL

    @property
    def successes(self) -> int:
        """Number of successful runs."""
        return sum(1 for r in self.runs if r["success"])

    @property
    def success_rate(self) -> float:
        """Fraction of successful runs."""
        return self.successes / self.n_runs

    @property
    def ci(self) -> tuple[float, float]:
        """Clopper-Pearson 95 % interval of the success rate."""
        return clopper_pearson(self.successes, self.n_runs)

    @property
    def breakdown(self) -> dict[str, int]:
        """Run count per end status (every status listed; sums to ``n_runs``)."""
        out = {s: 0 for s in STATUSES}
        for r in self.runs:
            out[r["status"]] = out.get(r["status"], 0) + 1
        return out

    @property
    def outcomes(self) -> dict[str, int]:
        """Run count per outcome (``success``, ``done_wrong_pose`` or a failure status)."""
        out: dict[str, int] = {}
        for r in self.runs:
            out[r["outcome"]] = out.get(r["outcome"], 0) + 1
        return dict(sorted(out.items(), key=lambda kv: (kv[0] != "success", kv[0])))

    @property
    def failures(self) -> dict[str, int]:
        """Counts of the outcomes other than success (the failure breakdown)."""
        return {k: v for k, v in self.outcomes.items() if k != "success"}

    def statistics(self) -> dict[str, dict[str, Any]]:
        """Summary statistics (n, mean, std, min, median, p95, max) of the run metrics.

        ``completion_time`` is over the successful runs only.
        """
        out = {}
        for k in _STAT_METRICS:
            rows = [r for r in self.runs if r["success"]] if k == "completion_time" else self.runs
            out[k] = _describe([r.get(k) for r in rows])
        return out

    def to_dataframe(self) -> Any:
        """The runs as a :class:`pandas.DataFrame` (one row per run, typed columns).

        Columns: ``index`` (int64), ``seed`` (uint64), ``status`` and ``outcome``
        (category), ``success`` (bool), the float metrics (float64, NaN where a run has
        none), ``switches`` and ``min_dots_in_image`` (nullable Int64), ``fov_kept``
        (nullable boolean), on the MuJoCo plant ``max_slip_m_s``, ``max_abs_roll_rad``
        (float64) and ``slipped``, ``tipped`` (nullable boolean; absent when no run is on
        MuJoCo), ``engine`` and ``message`` (string) and one column per sampled value.
        Needs the ``data`` extra (``pip install 'wipservo[data]'``).
        """
        return runs_dataframe(self.runs)

    def table(self) -> list[dict[str, Any]]:
        """Flat per-run rows (values as columns), as written to ``runs.csv``."""
        out = []
        for r in self.runs:
            flat = {k: v for k, v in r.items() if k != "values"}
            flat.update(r["values"])
            out.append(flat)
        return out

    def summary(self) -> dict[str, Any]:
        """JSON-able summary without the per-run rows."""
        lo, hi = self.ci
        return jsonable({
            "scenario": self.scenario, "plant": self.plant, "n_runs": self.n_runs,
            "seed": self.seed, "engine": self.engine, "perturbations": self.perturbations,
            "success_status": SUCCESS_STATUS[self.scenario],
            "theta_tol": self.theta_tol if self.scenario == "annulus" else None,
            "successes": self.successes,
            "success_rate": self.success_rate,
            "ci95": {"method": "clopper-pearson", "low": lo, "high": hi},
            "breakdown": self.breakdown, "outcomes": self.outcomes,
            "failures": self.failures,
            "statistics": self.statistics(), "worst": self.worst,
            "replay_checks": self.replay_checks, "files": self.files,
            "wall_time_s": self.wall_time_s,
        })

    def to_dict(self) -> dict[str, Any]:
        """Everything, JSON-able (the content of ``study.json``)."""
        d = self.summary()
        d["format"] = STUDY_FORMAT
        d["base"] = jsonable(self.base)
        d["runs"] = jsonable(self.runs)
        return d

    def save(self, out_dir: str | Path, figure: bool = True,
             export: Sequence[str] = ()) -> dict[str, str]:
        """Write ``study.json``, ``runs.csv``, (``figure``) ``study.png`` and the
        ``export`` formats (``"parquet"``: ``runs.parquet``) to ``out_dir``, atomically."""
        d = Path(out_dir)
        d.mkdir(parents=True, exist_ok=True)
        self.files["runs_csv"] = "runs.csv"
        _write_csv(d / "runs.csv", self.table())
        if "parquet" in export:
            write_parquet(self.to_dataframe(), d / "runs.parquet")
            self.files["runs_parquet"] = "runs.parquet"
        if figure:
            plot_study(self, d / "study.png")
            self.files["figure"] = "study.png"
        self.files["study_json"] = "study.json"
        write_json(d / "study.json", self.to_dict())
        return dict(self.files)

    def _criterion(self) -> str:
        ok = SUCCESS_STATUS[self.scenario]
        return f"{ok}, |e_theta| <= {self.theta_tol:g} rad" if self.scenario == "annulus" else ok

    def text(self) -> str:
        """A few human-readable lines."""
        lo, hi = self.ci
        pert = ", ".join(f"{k}={_short(v)}" for k, v in self.perturbations.items()) or "none"
        lines = [f"study {self.scenario} [{self.plant}]: {self.n_runs} runs, seed "
                 f"{self.seed}, perturbations: {pert}",
                 f"  success ({self._criterion()}) {self.successes}/{self.n_runs}"
                 f" = {100 * self.success_rate:.1f} %  (Clopper-Pearson 95 %: "
                 f"{100 * lo:.1f} - {100 * hi:.1f} %)"]
        fails = self.failures
        lines.append("  failures: " + (", ".join(f"{k} {v}" for k, v in fails.items())
                                       if fails else "none"))
        for k, s in self.statistics().items():
            if s.get("n"):
                lines.append(f"  {k:<16s} median {s['median']:.4g}  mean {s['mean']:.4g}  "
                             f"min {s['min']:.4g}  p95 {s['p95']:.4g}  max {s['max']:.4g}"
                             f"  (n = {s['n']})")
        if self.worst:
            by = {r["index"]: r for r in self.runs}
            lines.append("  worst runs: " + ", ".join(f"{i} ({by[i]['outcome']})"
                                                      for i in self.worst))
        lines.append(f"  wall time {self.wall_time_s:.1f} s")
        return "\n".join(lines)


_INT_METRICS = ("switches", "min_dots_in_image")


def runs_dataframe(runs: Sequence[Mapping[str, Any]]) -> Any:
    """Typed :class:`pandas.DataFrame` of run rows (:meth:`StudyResult.to_dataframe`)."""
    from .._optional import require

    pd = require("pandas", "the run table as a DataFrame (to_dataframe, --export parquet)")
    n = len(runs)
    cols: dict[str, Any] = {
        "index": pd.array([int(r["index"]) for r in runs], dtype="int64"),
        "seed": np.array([int(r["seed"]) for r in runs], dtype=np.uint64),
        "status": pd.Categorical([r["status"] for r in runs], categories=list(STATUSES)),
        "outcome": pd.Categorical([r["outcome"] for r in runs]),
        "success": np.array([bool(r["success"]) for r in runs], dtype=bool),
    }
    for k in _ROW_METRICS:
        vals = [r.get(k) for r in runs]
        if k in _INT_METRICS:
            cols[k] = pd.array(vals, dtype="Int64")
        elif k == "fov_kept":
            cols[k] = pd.array(vals, dtype="boolean")
        else:
            cols[k] = np.array([np.nan if v is None else float(v) for v in vals])
    from .physics import ROW_BOOL_COLUMNS, ROW_COLUMNS, ROW_TEXT_COLUMNS

    for k in ROW_COLUMNS:  # MuJoCo runs only; NaN / NA in the rows of analytic runs
        if any(k in r for r in runs):
            vals = [r.get(k) for r in runs]
            cols[k] = (pd.array(vals, dtype="boolean") if k in ROW_BOOL_COLUMNS else
                       pd.array(vals, dtype="string") if k in ROW_TEXT_COLUMNS else
                       np.array([np.nan if v is None else float(v) for v in vals]))
    cols["engine"] = pd.array([r.get("engine") for r in runs], dtype="string")
    cols["message"] = pd.array([r.get("message") for r in runs], dtype="string")
    keys = sorted({k for r in runs for k in r.get("values", {})})
    for k in keys:
        vals = [r.get("values", {}).get(k) for r in runs]
        if all(isinstance(v, bool) for v in vals):
            cols[k] = np.array(vals, dtype=bool)
        elif all(isinstance(v, int) and not isinstance(v, bool) for v in vals):
            cols[k] = pd.array(vals, dtype="int64")
        elif all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals):
            cols[k] = np.array(vals, dtype=float)
        else:
            cols[k] = pd.array(vals, dtype="object")
    df = pd.DataFrame(cols, index=pd.RangeIndex(n))
    return df


def write_parquet(df: Any, path: str | Path) -> Path:
    """Write a DataFrame to ``path`` as Parquet (pyarrow), atomically."""
    from .._optional import require

    require("pyarrow", "export = 'parquet'")
    path = Path(path)
    with atomic_path(path) as tmp:
        df.to_parquet(tmp, engine="pyarrow", index=False)
    return path


def _short(v: Any) -> str:
    return json.dumps(v, separators=(",", ":")) if isinstance(v, (dict, list)) else str(v)


def _write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    from .physics import ROW_COLUMNS

    phys = [k for k in ROW_COLUMNS if any(k in r for r in rows)]  # MuJoCo runs only
    first = ["index", "seed", "status", "outcome", "success", *_ROW_METRICS, *phys, "engine"]
    extra = sorted({k for r in rows for k in r} - set(first) - {"message"})
    cols = first + extra + ["message"]
    with atomic_path(path) as tmp, open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols)
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in cols})


def plot_study(study: StudyResult, path: str | Path) -> Path:
    """Bar chart of the run outcomes and histogram of a run metric (Agg, no pyplot)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10, 4))
    FigureCanvasAgg(fig)
    ax1, ax2 = fig.subplots(1, 2)
    oc = {"success": 0, **study.outcomes}
    ax1.bar(list(oc), list(oc.values()),
            color=["tab:green" if k == "success" else "tab:red" for k in oc])
    ax1.set_ylabel("runs")
    ax1.tick_params(axis="x", labelsize=8)
    lo, hi = study.ci
    ax1.set_title(f"{study.successes}/{study.n_runs} success (95 % CI "
                  f"{100 * lo:.0f}-{100 * hi:.0f} %)")
    metric = "completion_time" if study.scenario == "annulus" else "max_abs_rho"
    groups = {"success": [r[metric] for r in study.runs
                          if r["success"] and r.get(metric) is not None],
              "not success": [r[metric] for r in study.runs
                        if not r["success"] and r.get(metric) is not None]}
    groups = {k: v for k, v in groups.items() if v}
    if groups:
        ax2.hist(list(groups.values()), bins=min(30, max(5, study.n_runs // 3)),
                 color=["tab:blue", "tab:orange"][:len(groups)] if "success" in groups
                 else ["tab:orange"], label=list(groups), stacked=True)
        ax2.legend(fontsize=8)
    ax2.set_xlabel({"completion_time": "completion time [s]",
                    "max_abs_rho": "max |rho| [rad]"}[metric])
    ax2.set_ylabel("runs")
    ax2.set_title(f"{study.scenario} [{study.plant}], seed {study.seed}")
    fig.tight_layout()
    path = Path(path)
    return save_figure(fig, path, dpi=110)


def _worst(scenario: str, runs: list[dict[str, Any]], k: int) -> list[int]:
    metric = "completion_time" if scenario == "annulus" else "max_abs_rho"

    def key(r: dict[str, Any]) -> tuple[int, float, int]:
        v = r.get(metric)
        return (1 if r["success"] else 0, -(v if v is not None else _INF), r["index"])

    return [r["index"] for r in sorted(runs, key=key)[:k]]


# --------------------------------------------------------------------------- the study
def _finish_rows(store: Any, rows: dict[int, dict[str, Any]], chunk: list[dict[str, Any]],
                 bar: Any) -> None:
    if store is not None:
        store.add(chunk)  # one transaction per finished chunk
    for r in chunk:
        rows[r["index"]] = r
    bar.update(len(chunk))


def run_jobs(ctx: Mapping[str, Any], jobs: Sequence[Mapping[str, Any]], *, store: Any = None,
             scheduler: str = "processes", n_jobs: int = 1, address: str | None = None,
             chunk_size: int | None = None, progress: bool = False,
             desc: str = "runs") -> list[dict[str, Any]]:
    """Run the jobs not yet in ``store`` in chunks; every row (committed ones included).

    Parameters
    ----------
    ctx : mapping
        ``scenario``, ``plant``, ``base``, ``engine``, ``theta_tol``.
    jobs : sequence of mapping
        ``index``, ``seed``, ``values`` (and ``base`` for a sweep point).
    store : RunStore, optional
        Where finished chunks are committed; its runs are not run again (resume).
    scheduler, n_jobs, address, chunk_size
        :func:`wipservo.experiments.execute.execute`; none of them changes a row.
    progress : bool
        A tqdm bar on stderr, updated as chunks finish.
    """
    from tqdm import tqdm

    from .execute import chunked, default_chunk_size, execute

    rows: dict[int, dict[str, Any]] = {}
    if store is not None:
        rows = {r["index"]: r for r in store.rows()}
    todo = [j for j in jobs if j["index"] not in rows]
    size = chunk_size or default_chunk_size(len(todo), n_jobs)
    with tqdm(total=len(jobs), initial=len(rows), desc=desc, unit="run",
              disable=not progress, file=sys.stderr) as bar:
        for chunk in execute(ctx, chunked(todo, size), scheduler=scheduler, n_jobs=n_jobs,
                             address=address):
            _finish_rows(store, rows, chunk, bar)
    return [rows[j["index"]] for j in jobs]


def _study_spec(scenario: str, plant: str, n_runs: int, seed: int, dists: Mapping[str, Any],
                base: Mapping[str, Any], engine: str, theta_tol: float) -> dict[str, Any]:
    return {"format": STUDY_FORMAT, "scenario": scenario, "plant": plant, "n_runs": n_runs,
            "seed": str(seed), "perturbations": {k: d.describe() for k, d in dists.items()},
            "base": jsonable(base), "engine": engine, "theta_tol": theta_tol}


def run_study(scenario: str = "annulus", plant: str = "pfl", n_runs: int = 20,
              seed: int = 0, perturbations: Mapping[str, Any] | None = None, *,
              base: Mapping[str, Any] | None = None, out_dir: str | Path | None = None,
              n_worst: int = 3, n_jobs: int = 1, engine: str = "auto",
              theta_tol: float = THETA_TOL, progress: bool = False,
              figure: bool = True, resume: bool = False, overwrite: bool = False,
              scheduler: str = "processes", address: str | None = None,
              chunk_size: int | None = None, export: Sequence[str] = ()) -> StudyResult:
    """Run ``n_runs`` seeded runs of a scenario under perturbations.

    Parameters
    ----------
    scenario : {"annulus", "balance", "constant_velocity"}
    plant : str
        ``kinematic``, ``lqr`` or ``pfl`` (annulus); ``lqr`` or ``pfl`` (balance).
    n_runs : int
        Number of runs (>= 1).
    seed : int
        Study seed; run ``i`` uses ``SeedSequence(seed).spawn(n_runs)[i]``.
    perturbations : mapping, optional
        Key -> value specification (module docstring, :data:`PERTURBATIONS`).
    base : mapping, optional
        Scenario tables (as in a scenario TOML file) the runs start from.
    out_dir : path, optional
        The run store ``runs.sqlite`` (written as chunks finish,
        :mod:`wipservo.experiments.store`), then ``study.json``, ``runs.csv``,
        ``study.png`` and the worst runs (``run_<index>.npz``) rendered from it. A
        non-empty folder needs ``resume`` or ``overwrite``.
    n_worst : int
        How many worst runs to save (re-run in this process, checked against their rows).
    n_jobs : int
        Local workers (1: in this process). Results do not depend on it.
    engine : {"auto", "compiled", "python"}
        Execution mode of every run (``auto``: the compiled batch where every component
        compiles, which all built-in ones do). The modes give the same bits.
    theta_tol : float
        Annulus success needs ``|final e_theta| <= theta_tol`` [rad] besides ``done``.
    progress : bool
        Show a tqdm progress bar on stderr.
    figure : bool
        Write ``study.png`` with the outputs.
    resume : bool
        Continue the study whose store is in ``out_dir`` (same spec, else ``ValueError``);
        the result equals an uninterrupted run's.
    overwrite : bool
        Replace a previous study's files in ``out_dir``.
    scheduler : {"processes", "dask"}
        Where chunks run (:mod:`wipservo.experiments.execute`).
    address : str, optional
        ``tcp://HOST:PORT`` of an existing Dask scheduler.
    chunk_size : int, optional
        Runs per chunk (default: about four chunks per worker, at most 64).
    export : sequence of str
        Extra table formats beside CSV: ``"parquet"`` (``runs.parquet``, pyarrow).

    Returns
    -------
    StudyResult
    """
    from .execute import SCHEDULERS

    t0 = time.perf_counter()
    n_runs = check_int("study", "n_runs", n_runs, low=1)
    if n_runs > 10**7:  # before the seeds are spawned (issue 23)
        raise ValueError(f"study.n_runs = {n_runs}: more than the cap of 10000000 runs")
    seed = check_int("study", "seed", seed, low=0)
    if seed > 2**64 - 1:
        raise ValueError(f"study.seed = {seed}: out of range, allowed integer in [0, 2^64 - 1]")
    n_worst = check_int("study", "n_worst", n_worst, low=0)
    n_jobs = check_int("study", "n_jobs", n_jobs, low=1)
    if chunk_size is not None:
        chunk_size = check_int("study", "chunk_size", chunk_size, low=1)
    theta_tol = check_real("study", "theta_tol", theta_tol, low=0.0, high=math.pi)
    if engine not in ENGINES:
        raise ValueError(f"engine = {engine!r}: allowed {', '.join(ENGINES)}")
    if scheduler not in SCHEDULERS:
        raise ValueError(f"scheduler = {scheduler!r}: allowed {', '.join(SCHEDULERS)}")
    for e in export:
        if e not in EXPORTS:
            raise ValueError(f"export = {e!r}: allowed {', '.join(EXPORTS)}")
    from .schema import check_physics, check_tables

    if scenario in STUDY_SCENARIOS:
        check_tables(base or {}, scenario=scenario,
                     allowed_tables=tuple(sorted(_BASE_TABLES[scenario])))
        if scenario != "annulus":
            check_physics(scenario, base or {})
    base = {k: dict(v) for k, v in (base or {}).items()}
    dists = parse_perturbations(perturbations)
    _check_applicable(scenario, plant, list(dists))
    model = base.get("camera.image", {}).get("model", "points")
    if scenario == "annulus" and model != "points" and "pixel_std" in dists:
        raise ValueError(f"perturbations.pixel_std: does not apply to camera.image.model = "
                         f"{model!r} (its pixel noise is in the image: camera.image."
                         "read_noise, plate_flux, exposure; the estimator's assumption is "
                         "camera.image.centroid_std)")
    children = np.random.SeedSequence(seed).spawn(n_runs)
    jobs = []
    for i, child in enumerate(children):
        values, sim_seed = sample_run_values(dists, child)
        jobs.append({"index": i, "seed": sim_seed, "values": values})
    _build(scenario, plant, base, jobs[0]["values"], jobs[0]["seed"])  # bad input: fail fast
    ctx = {"scenario": scenario, "plant": plant, "base": base, "engine": engine,
           "theta_tol": theta_tol}
    store = None
    if out_dir is not None:
        from .execute import check_address
        from .store import STORE_NAME, RunStore, clear_worst_runs, finish_out_dir, prepare_out_dir

        check_address(scheduler, address)  # a handshake, before anything is written
        d = prepare_out_dir(out_dir, resume=resume, overwrite=overwrite)
        store = RunStore(d / STORE_NAME, _study_spec(scenario, plant, n_runs, seed, dists,
                                                      base, engine, theta_tol),
                         kind="study", seed=seed)
        store.expected = n_runs
        clear_worst_runs(d)
    try:
        runs = run_jobs(ctx, jobs, store=store, scheduler=scheduler, n_jobs=n_jobs,
                        address=address, chunk_size=chunk_size, progress=progress,
                        desc=f"study {scenario} [{plant}]")
    finally:
        if store is not None:
            store.close()
    study = StudyResult(scenario=scenario, plant=plant, n_runs=n_runs, seed=seed,
                        perturbations={k: d.describe() for k, d in dists.items()},
                        base=base, engine=engine, runs=runs,
                        worst=_worst(scenario, runs, n_worst), theta_tol=theta_tol)
    if out_dir is not None:
        d = Path(out_dir)
        saved = []
        for idx in study.worst:
            res = run_one(scenario, plant, jobs[idx]["values"], jobs[idx]["seed"], base=base,
                          engine=runs[idx]["engine"])
            row = _row(scenario, idx, jobs[idx]["seed"], res, jobs[idx]["values"], theta_tol)
            study.replay_checks[str(idx)] = bool(row == runs[idx])
            name = f"run_{idx:04d}.npz"
            res.save(d / name)
            saved.append(name)
        study.files["worst_runs"] = saved
        study.files["store"] = "runs.sqlite"
        study.wall_time_s = time.perf_counter() - t0
        study.save(d, figure=figure, export=export)
        finish_out_dir(d, [*study.files.values(), *saved])  # manifest; unlock
    study.wall_time_s = time.perf_counter() - t0
    return study


# --------------------------------------------------------------------------- files
class LoadedStudy(dict):
    """The content of a ``study.json`` (a dict) with :meth:`to_dataframe`."""

    def to_dataframe(self) -> Any:
        """The runs as a typed :class:`pandas.DataFrame` (:meth:`StudyResult.to_dataframe`)."""
        return runs_dataframe(self["runs"])


def load_study(study_dir: str | Path) -> LoadedStudy:
    """The content of ``study_dir/study.json`` (a dict with ``to_dataframe()``)."""
    p = Path(study_dir) / "study.json"
    if not p.is_file():
        raise FileNotFoundError(f"{str(p)!r} not found (not a study folder)")
    data = json.loads(p.read_text())
    fmt = data.get("format")
    if fmt == "wipservo-study-1":
        raise ValueError(f"{p}: a study of format 1 (wipservo before the one-loop engine, "
                         "whose noise came from another generator): its runs cannot be "
                         f"replayed by this version; re-run the study (format {STUDY_FORMAT})")
    if fmt != STUDY_FORMAT:
        raise ValueError(f"{p}: not a wipservo study file (format {fmt!r})")
    return LoadedStudy(data)


def replay_run(study_dir: str | Path, index: int, engine: str | None = None) -> SimResult:
    """Re-run run ``index`` of a saved study bit for bit from its recorded values.

    Parameters
    ----------
    study_dir : path
        A folder written by :func:`run_study` (``study.json``).
    index : int
        Run index (0-based, the ``index`` column of ``runs.csv``).
    engine : str, optional
        Override the engine the run used (then the result may differ).
    """
    data = load_study(study_dir)
    rows = {r["index"]: r for r in data["runs"]}
    if index not in rows:
        raise ValueError(f"index = {index!r}: out of range, allowed 0 .. {len(rows) - 1}")
    row = rows[index]
    return run_one(data["scenario"], data["plant"], row["values"], row["seed"],
                   base=data["base"], engine=engine or row.get("engine", "python"))


@dataclass
class StudySpec:
    """A study read from a TOML file (:func:`load_study_file`)."""

    scenario: str
    plant: str | None = None
    tables: dict[str, dict[str, Any]] = field(default_factory=dict)
    n_runs: int | None = None
    seed: int | None = None
    perturbations: dict[str, Any] = field(default_factory=dict)
    n_jobs: int | None = None
    engine: str | None = None
    n_worst: int | None = None
    theta_tol: float | None = None
    source: str = "<flags>"

    def replace(self, **changes: Any) -> StudySpec:
        """A copy with some fields changed."""
        return dataclasses.replace(self, **changes)


_STUDY_KEYS = {"n_runs", "seed", "perturbations", "jobs", "engine", "worst", "theta_tol"}


def load_study_file(path: str | Path) -> StudySpec:
    """Parse a scenario TOML file with a ``[study]`` table.

    ``[study]`` holds ``n_runs``, ``seed``, ``jobs``, ``engine``, ``worst``, ``theta_tol`` and a
    ``[study.perturbations]`` table; the other tables are the scenario's (as for
    ``wipservo run``). Unknown keys raise ``ValueError`` naming them.
    """
    from .scenarios import check_document, read_toml, scenario_tables

    path = Path(path)
    data = read_toml(path, "study file")
    check_document(path, data, STUDY_SCENARIOS, ("study",))  # the one schema
    st = dict(data.get("study", {}))
    check_unknown_keys(f"{path} [study]", st, _STUDY_KEYS)
    pert = st.get("perturbations", {})
    tables = scenario_tables(data)
    plant = data.get("plant")
    if isinstance(plant, dict):  # a [plant] table: its controller word
        plant = plant.get("controller")
    return StudySpec(scenario=str(data["scenario"]), plant=plant, tables=tables,
                     n_runs=st.get("n_runs"), seed=st.get("seed"), perturbations=dict(pert),
                     n_jobs=st.get("jobs"), engine=st.get("engine"), n_worst=st.get("worst"),
                     theta_tol=st.get("theta_tol"), source=str(path))
