"""Named scenarios and TOML scenario files (SPEC.md 3: ``wipservo run``).

A scenario file names a scenario and a plant and may override any parameter set::

    scenario = "annulus"          # balance | constant_velocity | pitch_correction |
    plant = "pfl"                 # feature_errors | annulus;  plant: kinematic | lqr | pfl
    [robot]                       # WIPParams fields, or preset = "pathak"
    [camera]                      # CameraParams fields
    [landmark]                    # LandmarkParams fields (facing_deg accepted)
    [task]                        # annulus: r0, theta0_deg, beta0_deg, duration, method,
                                  #          theta_source, lost_timeout, theta_tracking
    [servo]                       # ServoParams fields (beta_s_deg accepted)
    [noise]                       # VisionNoise fields
    [sim]                         # SimConfig fields
    [controller]                  # balance-controller options
    [options]                     # balance/constant_velocity/feature_errors options

Unknown tables and keys are errors that name them.
"""

from __future__ import annotations

import re
import tomllib
from pathlib import Path
from typing import Any

from .._atomic import ensure_writable_dir, save_figure, write_json
from ..errors import InputError, InputFileError
from ..params import WIPParams
from .annulus import PLANTS
from .assemble import ScenarioSpec, build_annulus
from .claims import jsonable
from .controllers import controller_tables
from .schema import (
    SCENARIO_TABLES,
    WORLD_TABLES,
    check_physics,
    check_robot,
    check_tables,
    flatten_tables,
    toml_line,
)

__all__ = ["SCENARIO_NAMES", "ScenarioSpec", "load_scenario", "run_scenario", "read_toml",
           "build_annulus", "scenario_tables"]

SCENARIO_NAMES = ("balance", "constant_velocity", "pitch_correction", "feature_errors",
                  "annulus")
_BALANCE_PLANTS = ("lqr", "pfl", "both")


def read_toml(path: Path, what: str) -> dict[str, Any]:
    """Read a TOML file; a missing file, bad TOML or bad UTF-8 gives a one-line error
    naming the file and the line."""
    path = Path(path)
    if not path.is_file():
        raise InputFileError(f"{what} {str(path)!r} not found"
                                + (" (it is a folder)" if path.is_dir() else ""))
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise InputError(f"{what} {str(path)!r}: cannot read ({exc.strerror})") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw[:exc.start].count(b"\n") + 1
        raise InputError(f"{path}:{line}: not UTF-8 text (byte {raw[exc.start]:#04x}); "
                         "allowed: a UTF-8 TOML file") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        msg = str(exc)
        m = re.search(r"\(at line (\d+), column (\d+)\)", msg)
        if m:
            msg = msg[:m.start()].strip()
            raise InputError(f"{path}:{m.group(1)}: invalid TOML: {msg} (column "
                             f"{m.group(2)})") from None
        raise InputError(f"{path}: invalid TOML: {msg}") from None


def check_document(path: Path, data: dict[str, Any], names: tuple[str, ...],
                   extra_tables: tuple[str, ...] = ()) -> str:
    """Check the top level of a scenario or study file; return its scenario name."""
    if "scenario" not in data:
        raise InputError(f"{path}: missing key 'scenario' (one of {', '.join(names)})")
    name = data["scenario"]
    if not isinstance(name, str) or name not in names:
        raise InputError(f"{path}:{toml_line(path, 'scenario') or 1}: scenario = {name!r}: "
                         f"allowed {', '.join(names)}")
    for key in ("plant", "description"):
        if key == "plant" and isinstance(data.get(key), dict):
            continue  # a [plant] table (model, controller, ...): checked with the tables
        if key in data and not isinstance(data[key], str):
            raise InputError(f"{path}:{toml_line(path, key) or 1}: {key} = {data[key]!r} "
                             f"({type(data[key]).__name__}): expected a word")
    tables = {k: v for k, v in flatten_tables(data).items()
              if k not in ("scenario", "description") and (k != "plant" or isinstance(v, dict))}
    check_tables(tables, source=str(path), scenario=name,
                 allowed_tables=SCENARIO_TABLES[name] + extra_tables)
    return name


def load_scenario(path: str | Path) -> ScenarioSpec:
    """Parse a scenario TOML file; unknown tables raise ``ValueError`` naming them."""
    path = Path(path)
    data = read_toml(path, "scenario file")
    # a study file is a scenario file plus [study] (wipservo study); a single run ignores it
    name = check_document(path, data, SCENARIO_NAMES, ("study",))
    tables = scenario_tables(data)
    plant = data.get("plant")
    if isinstance(plant, dict):
        plant = plant.get("controller")
    return ScenarioSpec(name, plant, tables, str(path))


def scenario_tables(data: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """The parameter tables of a checked scenario, study or sweep document (sub-tables
    such as ``[camera.image]`` under their dotted name; not ``[study]``)."""
    return {k: v for k, v in flatten_tables(data).items()
            if isinstance(v, dict) and k != "study"}


def physics_table(tables: dict[str, dict[str, Any]]) -> dict[str, Any] | None:
    """The ``[plant]`` table without its ``controller`` word (``None`` when empty)."""
    t = {k: v for k, v in tables.get("plant", {}).items() if k != "controller"}
    return t or None


def run_scenario(spec: ScenarioSpec, *, plant: str | None = None,
                 out_dir: str | Path | None = None) -> dict[str, Any]:
    """Run a scenario and return its JSON-able summary (key ``status`` always present).

    ``plant`` overrides the file's plant. With ``out_dir``, figures, the time series
    (``.npz``) and ``summary.json`` are written there.
    """
    name = spec.scenario
    if name not in SCENARIO_NAMES:
        raise InputError(f"scenario = {name!r}: allowed {', '.join(SCENARIO_NAMES)}")
    t = spec.tables
    plant = plant or spec.plant or t.get("plant", {}).get("controller")
    check_tables(t, source=spec.source, scenario=name)
    if name != "annulus":
        check_physics(name, t, source=spec.source)
        if "robot" in t:
            check_robot("", WIPParams.from_dict(t["robot"]))
    out = Path(out_dir) if out_dir is not None else None
    if out is not None:
        ensure_writable_dir(out, "out_dir")
    if name == "annulus":
        plant = plant or "pfl"
        if plant not in PLANTS:
            raise InputError(f"plant = {plant!r}: allowed {', '.join(PLANTS)} for annulus")
        extra = set(t) - set(SCENARIO_TABLES["annulus"])
        if extra:
            raise InputError(f"annulus scenario: tables {sorted(extra)} do not apply")
        from .assemble import assemble, run_assembled

        # the one assembly: the same tables and seed give a study's or a sweep's bits
        res = run_assembled(assemble("annulus", plant, t))
        summary = {"scenario": name, "plant": plant, "status": res.status,
                   "message": res.message, "metrics": res.meta["metrics"],
                   "physics": res.meta["physics"],
                   "engine": res.meta.get("engine", "python")}  # which tick ran it
        if out is not None:
            from ..viz.annulus_plots import plot_annulus_run

            fig = plot_annulus_run(res)
            save_figure(fig, out / f"annulus_{plant}.png", dpi=120)
            res.save(out / f"annulus_{plant}.npz")
            summary["files"] = [f"annulus_{plant}.png", f"annulus_{plant}.npz"]
    elif name in ("balance", "constant_velocity"):
        from . import balance

        plant = plant or "both"
        if plant not in _BALANCE_PLANTS:
            raise InputError(f"plant = {plant!r}: allowed {', '.join(_BALANCE_PLANTS)} for {name}")
        extra = set(t) - set(SCENARIO_TABLES[name])
        if extra:
            raise InputError(f"{name} scenario: tables {sorted(extra)} do not apply")
        opts = dict(t.get("options", {}))
        world = {k: v for k, v in t.items() if k in WORLD_TABLES or k == "plant"}
        if world:
            opts["world"] = world
        lqr_opts, pfl_opts = controller_tables(t)
        opts.update({f"lqr_{k}": v for k, v in lqr_opts.items()})
        opts.update({f"pfl_{k}": v for k, v in pfl_opts.items()})
        friction = bool(opts.pop("friction", False))
        if "robot" in t:
            opts["params"] = WIPParams.from_dict(t["robot"])
        fn = balance.run_balance if name == "balance" else balance.run_constant_velocity
        summary = fn(plant, out_dir=out, friction=friction, **opts)
    else:
        from . import vision_scenarios as vs

        if plant not in (None, "lqr"):
            raise InputError(f"plant = {plant!r}: {name} uses the LQR-balanced robot only")
        extra = set(t) - {"options"}
        if extra:
            raise InputError(f"{name} scenario: tables {sorted(extra)} do not apply")
        fn = vs.run_pitch_correction if name == "pitch_correction" else vs.run_feature_errors
        summary = fn(out_dir=out, **t.get("options", {}))
        summary.setdefault("status", "completed")
    summary = jsonable(summary)
    if out is not None:
        write_json(out / "summary.json", summary)
    return summary
