"""The one schema of scenario and study values (types, ranges, synonyms, physics).

Every value of a scenario file, a study file and every ``--set`` flag passes through
:func:`check_tables` (types and ranges, before anything is built) and
:func:`check_physics` (derived quantities, the start pose, the recording memory) before
any run. Errors are ``ValueError`` with one line that names where the value came from
(the file and line, or the flag), the field, the value and what is allowed.

Ranges
------
Every real is finite; most have physical bounds (below) so that no overflow or zero
division is reachable from values that look valid: robot masses in (0, 1e7] kg, lengths
in [1e-4, 100] m, inertias in (0, 1e8] kg m^2, torque limits in (0, 1e7] N m; other
reals within +-1e9 unless stated by the field. A run may record at most
:data:`MAX_RECORD_BYTES` (2 GiB, or ``$WIPSERVO_MAX_RECORD_GIB``); raise
``sim.record_every`` or shorten the duration for longer runs.

The annulus start (``task.r0``) must lie in [servo.r_min, servo.r_max] unless
``task.allow_outside_annulus = true``.
"""

from __future__ import annotations

import math
import numbers
import os
import re
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from ..control.servo import ServoParams
from ..errors import InputError
from ..params import CameraParams, ImageParams, LandmarkParams, WIPParams
from ..params.declare import BIG, Param, declared
from ..params.world import (
    ActuatorParams,
    DisturbanceParams,
    MismatchParams,
    PlantParams,
    StartOffsets,
)
from ..sim.config import SimConfig
from ..sim.sensors import SensorNoise
from ..sim.visual import VisionNoise
from .controllers import LQROptions, PFLOptions
from .task import AnnulusTask

__all__ = ["Field", "TABLES", "check_tables", "check_table_value", "parse_set_value",
           "check_physics", "record_bytes", "MAX_RECORD_BYTES", "SYNONYMS", "toml_line",
           "merge_sets", "INT64_MAX", "SEED_MAX", "SUBTABLES", "split_key", "flatten_tables"]

INT64_MAX = 2**63 - 1
#: Seeds are full 64-bit (they seed a SeedSequence, never an int64 array).
SEED_MAX = 2**64 - 1
_BIG = BIG


def _max_record_bytes() -> int:
    raw = os.environ.get("WIPSERVO_MAX_RECORD_GIB")
    if raw is None:
        return MAX_RECORD_BYTES
    try:
        gib = float(raw)
    except ValueError:
        raise InputError(f"WIPSERVO_MAX_RECORD_GIB = {raw!r}: expected a number of GiB") from None
    return int(gib * 2**30)


#: Default largest recording of one run [bytes] (``$WIPSERVO_MAX_RECORD_GIB`` overrides).
MAX_RECORD_BYTES = 2 * 2**30


#: The type and range of one value: the declaration type of every parameter.
Field = Param


def _table(cls: Any, **extra: Param) -> dict[str, Param]:
    """A scenario table derived from a dataclass's declarations (plus its synonyms)."""
    return {**declared(cls), **extra}


def _r(low: float | None = -_BIG, high: float | None = _BIG, open_: bool = False) -> Field:
    return Field("real", low, high, open_)


_POS = _r(0.0, _BIG, True)
_NONNEG = _r(0.0, _BIG)
_MASS = _r(0.0, 1e7, True)
_LENGTH = _r(1e-4, 100.0)
_INERTIA = _r(0.0, 1e8, True)
_TIME = _r(0.0, 1e6, True)
_ANGLE = _r(-1e3, 1e3)

_ROBOT = _table(WIPParams, preset=Field("str", choices=("segway_rmp200", "pathak")))
_CAMERA = _table(CameraParams)
_LANDMARK = _table(LandmarkParams, facing_deg=_r(-1e5, 1e5))
_TASK = _table(AnnulusTask, theta0_deg=_r(-1e5, 1e5), beta0_deg=_r(-180.0, 180.0),
               allow_outside_annulus=Field("bool", None, None))
_SERVO = _table(ServoParams, beta_s_deg=_r(0.0, 90.0, True))
_NOISE = _table(VisionNoise)
_SIM = _table(SimConfig)
_CONTROLLER = {**declared(LQROptions), **declared(PFLOptions)}
_BALANCE_OPTIONS = {
    "friction": Field("bool"), "rho0": _r(-math.pi, math.pi), "duration": _TIME,
    "v_d": _r(-1e3, 1e3), "omega_d": _r(-1e3, 1e3), "dt": _r(0.0, 1.0, True),
    "control_dt": _r(0.0, 10.0, True), "ground_damping": _r(0.0, 1e6),
    "controller_friction": Field("bool"), "fall_limit": _r(0.0, math.pi, True),
    **{f"lqr_{k}": v for k, v in _CONTROLLER.items() if k in
       ("Q", "R", "Q_diag", "R_diag", "weights", "reference", "discrete")},
    **{f"pfl_{k}": v for k, v in _CONTROLLER.items() if k in
       ("K1", "K2", "k_rho", "rho_max", "k_omega", "mode", "variant")},
}
_PITCH_OPTIONS = {"rho": _r(-1.5, 1.5), "distance": _r(0.0, 1e3, True),
                  "landmark_size": _r(1e-4, 100.0), "method": _TASK["method"]}
_FEATURE_OPTIONS = {"rho0": _r(-1.5, 1.5), "distance": _r(0.0, 1e3, True),
                    "method": _TASK["method"], "duration": _TIME,
                    "landmark_size": _r(1e-4, 100.0), "lqr_Q": Field("matrix"),
                    "lqr_R": Field("matrix"), "dt": _r(0.0, 1.0, True)}
_STUDY = {"n_runs": Field("int", 1, 10**7), "seed": Field("int", 0, SEED_MAX),
          "jobs": Field("int", 1, 4096),
          "engine": Field("str", choices=("auto", "compiled", "python")),
          "worst": Field("int", 0, 10**7), "theta_tol": _r(0.0, math.pi),
          "perturbations": Field("table")}

#: ``[plant]``: the physics, and (legacy spellings, read as ``[disturbance]``) the
#: slope and push keys.
_PLANT = _table(PlantParams, controller=Field("str", None, None, choices=(
    "kinematic", "lqr", "pfl", "both")),
    **{k: declared(DisturbanceParams)[k] for k in (
        "slope", "slope_heading", "push_force", "push_time", "push_duration",
        "push_direction")})
_IMAGE = _table(ImageParams)
#: The tables of the real robot and its world (:mod:`wipservo.params.world`); every
#: field is a study perturbation ``TABLE.KEY``.
WORLD_TABLES = {"sensors": SensorNoise, "actuators": ActuatorParams,
                "disturbance": DisturbanceParams, "mismatch": MismatchParams,
                "start": StartOffsets}
#: Table -> the dataclass that declares it.
DECLARING = {"robot": WIPParams, "camera": CameraParams, "camera.image": ImageParams,
             "landmark": LandmarkParams, "task": AnnulusTask, "servo": ServoParams,
             "noise": VisionNoise, "sim": SimConfig, "plant": PlantParams,
             "controller.lqr": LQROptions, "controller.pfl": PFLOptions, **WORLD_TABLES}

#: Table name -> key -> :class:`Field` (``options`` depends on the scenario).
TABLES: dict[str, dict[str, Field]] = {
    "robot": _ROBOT, "camera": _CAMERA, "landmark": _LANDMARK, "task": _TASK,
    "servo": _SERVO, "noise": _NOISE, "sim": _SIM, "controller": _CONTROLLER,
    "options": {**_BALANCE_OPTIONS, **_PITCH_OPTIONS, **_FEATURE_OPTIONS}, "study": _STUDY,
    "plant": _PLANT, "camera.image": _IMAGE,
    **{t: _table(c) for t, c in WORLD_TABLES.items()},
    "controller.lqr": _table(LQROptions), "controller.pfl": _table(PFLOptions),
}
#: Sub-tables (``[camera.image]`` in TOML, ``camera.image.KEY`` in flags): kept flat
#: under their dotted name (:func:`flatten_tables`).
SUBTABLES = ("camera.image", "controller.lqr", "controller.pfl")
_OPTIONS = {"balance": _BALANCE_OPTIONS, "constant_velocity": _BALANCE_OPTIONS,
            "pitch_correction": _PITCH_OPTIONS, "feature_errors": _FEATURE_OPTIONS}
#: Tables each scenario takes (``study`` only in study files).
SCENARIO_TABLES = {
    "annulus": ("robot", "camera", "camera.image", "landmark", "task", "servo", "noise", "sim",
                "controller", "controller.lqr", "controller.pfl", "plant", *WORLD_TABLES),
    "balance": ("robot", "options", "controller", "controller.lqr", "controller.pfl", "plant",
                *WORLD_TABLES),
    "constant_velocity": ("robot", "options", "controller", "controller.lqr",
                          "controller.pfl", "plant", *WORLD_TABLES),
    "pitch_correction": ("options",), "feature_errors": ("options",),
}
#: (table, key) pairs that name the same value; at most one may be given.
SYNONYMS = {("landmark", "facing"): "facing_deg", ("task", "theta0"): "theta0_deg",
            ("task", "beta0"): "beta0_deg", ("servo", "beta_s"): "beta_s_deg"}


def split_key(key: str) -> tuple[str, str]:
    """``TABLE.KEY`` -> (table, key); the table may be a sub-table (``camera.image.model``
    -> ``("camera.image", "model")``)."""
    table, _, name = key.rpartition(".")
    return table, name


def flatten_tables(data: Mapping[str, Any]) -> dict[str, Any]:
    """The tables of a TOML document with each sub-table of :data:`SUBTABLES` under its
    dotted name (``data["camera"]["image"]`` -> ``out["camera.image"]``); other values as
    they are (a value where a table belongs is left for :func:`check_tables` to name)."""
    out = dict(data)
    for sub in SUBTABLES:
        parent, _, child = sub.partition(".")
        t = out.get(parent)
        if isinstance(t, dict) and child in t:
            t = dict(t)
            out[sub] = t.pop(child)
            if t:
                out[parent] = t
            else:  # a file with [camera.image] only: no empty [camera] to name wrongly
                del out[parent]
    return out


def _fields(table: str, scenario: str | None) -> dict[str, Field]:
    if table == "options" and scenario in _OPTIONS:
        return _OPTIONS[scenario]
    return TABLES[table]


def toml_line(path: str | Path, table: str, key: str | None = None) -> int | None:
    """Line (1-based) of ``key`` in ``[table]`` of a TOML file (or of the table), if found."""
    try:
        lines = Path(path).read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError):
        return None
    current = ""
    header = re.compile(r"^\s*\[+\s*([^\]]+?)\s*\]+")
    for i, line in enumerate(lines, 1):
        m = header.match(line)
        if m:
            current = m.group(1)
            if key is None and current == table:
                return i
            continue
        k = re.match(r"^\s*([A-Za-z0-9_.\-\"']+)\s*=", line)
        if not k:
            continue
        name = k.group(1).strip("\"'")
        if key is not None and ((current == table and name == key)
                                or (current == "" and name == f"{table}.{key}")):
            return i
        if key is None and current == "" and name == table:
            return i
    return None


def _where(source: str, table: str, key: str | None = None) -> str:
    """``file:line: `` or ``--set `` prefix of a message."""
    if source in ("--set", "<flags>"):
        return "--set " if source == "--set" else ""
    line = toml_line(source, table, key)
    return f"{source}:{line}: " if line else f"{source}: "


def _is_real(v: Any) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, bool)


def check_table_value(table: str, key: str, value: Any, f: Field, where: str = "") -> Any:
    """Check one value against its declaration; return it (reals as float).

    Raises
    ------
    InputError
        One line: ``where``, ``table.key = value (type)``, what the field allows.
    """
    return f.check(f"{table}.{key}", value, where)


def check_tables(tables: Mapping[str, Any], *, source: str = "<flags>",
                 scenario: str | None = None, allowed_tables: tuple[str, ...] | None = None
                 ) -> None:
    """Type- and range-check every table of a scenario or study.

    Parameters
    ----------
    tables : mapping
        Table name -> key -> value (as read from TOML).
    source : str
        A file path (messages then name it and the line), ``"--set"`` or ``"<flags>"``.
    scenario : str, optional
        The scenario, which decides the ``options`` keys and the tables that apply.
    allowed_tables : tuple of str, optional
        Tables allowed here (default: those of ``scenario``, else all).

    Raises
    ------
    ValueError
        For the first bad table, key or value (one line, see module docstring).
    """
    if allowed_tables is None:
        allowed_tables = (SCENARIO_TABLES[scenario] if scenario in SCENARIO_TABLES
                          else tuple(TABLES))
    for table, values in tables.items():
        w = _where(source, table)
        if table not in allowed_tables:
            what = f"the {scenario} scenario" if scenario else "a scenario"
            raise InputError(f"{w}[{table}]: not a table of {what}; allowed tables: "
                             f"{', '.join(allowed_tables)}")
        fields = _fields(table, scenario)
        if not isinstance(values, dict):
            raise InputError(f"{w}{table} = {values!r} ({type(values).__name__}): expected "
                             f"a table [{table}] with keys {', '.join(sorted(fields))}")
        for key, value in values.items():
            wk = _where(source, table, key)
            if key not in fields:
                if f"{table}.{key}" in SUBTABLES:
                    raise InputError(f"{wk}{table}.{key} = {value!r}: a table "
                                     f"[{table}.{key}] belongs here; set its keys as "
                                     f"{table}.{key}.KEY")
                if table == "robot" and key in ("mass", "M_b"):
                    hint = " (body_mass?)"
                else:
                    hint = ""
                raise InputError(f"{wk}{table}.{key}: unknown key{hint}; allowed: "
                                 f"{', '.join(sorted(fields))}")
            check_table_value(table, key, value, fields[key], wk)
        for (t, a), b in SYNONYMS.items():
            if t == table and a in values and b in values:
                raise InputError(f"{w}{table}.{a} = {values[a]!r} and {table}.{b} = "
                                 f"{values[b]!r}: the same value given twice; give one")


def parse_set_value(table: str, key: str, raw: str) -> Any:
    """The value of ``--set table.key=raw``: TOML, except that a string field takes a
    bare word (``--set task.theta_source=true`` is the word ``"true"``)."""
    f = TABLES.get(table, {}).get(key)
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        return raw  # a bare word
    if f is not None and f.kind == "str" and not isinstance(value, str):
        return raw
    return value


def merge_sets(tables: dict[str, dict[str, Any]], sets: Mapping[str, Mapping[str, Any]]
               ) -> None:
    """Apply ``--set`` values over ``tables`` in place; a flag replaces the file's synonym
    (``--set servo.beta_s=...`` over a file's ``beta_s_deg``)."""
    for table, values in sets.items():
        cur = tables.get(table)
        if not isinstance(cur, dict):
            cur = {}
            tables[table] = cur
        for key, value in values.items():
            for (t, a), b in SYNONYMS.items():
                if t == table and key in (a, b):
                    cur.pop(b if key == a else a, None)
            cur[key] = value


def record_bytes(duration: float, dt: float, record_every: int = 1,
                 frame_dt: float | None = None, columns: int = 32) -> float:
    """Estimated memory of a run's record [bytes]: per-step rows of ``columns`` float64
    (state, inputs, references, diagnostics) plus per-frame rows of 64 float64."""
    steps = duration / (dt * record_every)
    frames = duration / frame_dt if frame_dt else 0.0
    return 8.0 * (columns * steps + 64 * frames)


def _check_memory(where: str, duration: float, dt: float, record_every: int = 1,
                  frame_dt: float | None = None) -> None:
    limit = _max_record_bytes()
    need = record_bytes(duration, dt, record_every, frame_dt)
    if need > limit:
        raise InputError(
            f"{where}duration = {duration:g} s at dt = {dt:g} s: the record would need "
            f"about {need / 2**30:.3g} GiB, above the limit of {limit / 2**30:.3g} GiB; "
            "allowed: a shorter duration, a larger sim.record_every, or "
            "WIPSERVO_MAX_RECORD_GIB")


def check_robot(where: str, robot: Any) -> None:
    """The derived quantities of a ``WIPParams`` are finite (no overflow, no zero division)."""
    try:
        derived = robot.derived()
    except (OverflowError, ZeroDivisionError, ValueError) as exc:
        raise InputError(f"{where}robot: the derived quantities cannot be computed ({exc}); "
                         "allowed: physically consistent masses, lengths and inertias"
                         ) from None
    bad = [k for k, v in derived.items() if not math.isfinite(float(v))]
    if bad:
        raise InputError(f"{where}robot: derived {', '.join(bad)} not finite; allowed: "
                         "physically consistent masses, lengths and inertias")


def check_physics(scenario: str, tables: Mapping[str, Mapping[str, Any]],
                  built: Mapping[str, Any] | None = None, source: str = "") -> None:
    """Checks across fields, before any run (module docstring).

    Parameters
    ----------
    scenario : str
    tables : mapping
        The scenario's tables (already through :func:`check_tables`).
    built : mapping, optional
        For the annulus, the objects of :func:`~wipservo.experiments.scenarios.
        build_annulus` (``robot``, ``task``, ``config``).
    source : str
        Where the values came from (for the message).
    """
    where = f"{source}: " if source and source not in ("<flags>", "--set") else ""
    if scenario == "annulus" and built is not None:
        robot, task, config = built["robot"], built["task"], built["config"]
        check_robot(where, robot)
        allow = bool(tables.get("task", {}).get("allow_outside_annulus", False))
        s = task.servo
        if not allow and not (s.r_min <= task.r0 <= s.r_max):
            raise InputError(f"{where}task.r0 = {task.r0:g}: the start lies outside the "
                             f"annulus; allowed [{s.r_min:g}, {s.r_max:g}] (servo.r_min, "
                             "servo.r_max), or set task.allow_outside_annulus = true")
        _check_memory(f"{where}task.", task.duration, config.dt, config.record_every,
                      config.frame_dt)
    elif scenario in ("balance", "constant_velocity", "feature_errors"):
        o = tables.get("options", {})
        default = {"balance": 10.0, "constant_velocity": 15.0, "feature_errors": 10.0}
        _check_memory(f"{where}options.", float(o.get("duration", default[scenario])),
                      float(o.get("dt", 1e-3)))
