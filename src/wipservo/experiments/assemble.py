"""The one assembly of a run: its tables and seed -> the plant, controllers, sensors and
start state (docs/design.md, "One assembly").

``wipservo run``, a study's run, a sweep's point, ``reproduce`` and the Python API all
build a scenario run here, so the same tables and seed give the same bits whichever
entry point starts them. The tables are those of a scenario file (after ``--set``); a
study's or sweep's drawn values are merged into them first (:func:`values_to_tables`),
under the same ``TABLE.KEY`` names.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from ..control.servo import ServoParams
from ..dynamics.state import WIPState
from ..errors import InputError
from ..params import CameraParams, ImageParams, LandmarkParams, WIPParams
from ..params._validate import check_unknown_keys
from ..params.world import (
    MISMATCH_FIELDS,
)
from ..sim import SimConfig
from ..sim.visual import VisionNoise
from .claims import jsonable
from .controllers import controller_options
from .run_parts import run_assembled
from .schema import SCENARIO_TABLES, check_physics, split_key
from .task import AnnulusTask
from .world import make_world_plant, sensors_of, start_of, world_objects

__all__ = ["assemble", "build_annulus", "ScenarioSpec", "run_assembled", "values_to_tables",
           "merge_tables", "LEGACY_KEYS", "ASSEMBLED_SCENARIOS", "SCENARIO_PLANTS"]

ASSEMBLED_SCENARIOS = ("annulus", "balance", "constant_velocity")
SCENARIO_PLANTS = {"annulus": ("kinematic", "lqr", "pfl"), "balance": ("lqr", "pfl"),
                   "constant_velocity": ("lqr", "pfl")}

#: The flat perturbation names of earlier versions -> ``TABLE.KEY`` (still accepted).
LEGACY_KEYS = {
    "pixel_std": "noise.pixel_std", "range_std": "noise.range_std",
    "camera_pitch_std": "noise.pitch_std", "dropout": "noise.dropout",
    "latency_frames": "noise.latency_frames",
    "imu_pitch_std": "sensors.pitch_std", "gyro_std": "sensors.gyro_std",
    "gyro_bias": "sensors.gyro_bias", "pitch_from_gyro": "sensors.pitch_from_gyro",
    "tilt_filter_tau": "sensors.tilt_filter_tau",
    "encoder_counts_per_rev": "sensors.encoder_counts_per_rev",
    "rates_from_encoders": "sensors.rates_from_encoders",
    "odometry_std": "sensors.odometry_std", "pitch_bias": "sensors.pitch_bias",
    "odometry_bias_l": "sensors.odometry_bias_l", "odometry_bias_r": "sensors.odometry_bias_r",
    "torque_limit": "actuators.torque_limit", "motor_tau": "actuators.motor_tau",
    "push_force": "disturbance.push_force", "push_time": "disturbance.push_time",
    "push_duration": "disturbance.push_duration", "push_height": "disturbance.push_height",
    "slope": "disturbance.slope", "slope_heading": "disturbance.slope_heading",
    **{k: f"mismatch.{k}" for k in MISMATCH_FIELDS},
    **{k: f"start.{k}" for k in ("x0_offset", "y0_offset", "psi0_offset", "rho0_offset",
                                 "rhodot0_offset")},
    "start.rhodot0": "start.rhodot0_offset",  # the sweep axis of earlier versions
}
def merge_tables(tables: Mapping[str, Mapping[str, Any]],
                 over: Mapping[str, Mapping[str, Any]]) -> dict[str, dict[str, Any]]:
    """``tables`` with ``over``'s values set over them (copies; neither is changed)."""
    out = {k: dict(v) for k, v in tables.items()}
    for t, vals in over.items():
        out.setdefault(t, {}).update(vals)
    return out


def values_to_tables(values: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    """A run's drawn values (``TABLE.KEY``, or a legacy flat name) as tables; the study's
    spread keys themselves (``mass_rel_std``, ``x0_std``, ...) set nothing (their drawn
    factors and offsets do)."""
    out: dict[str, dict[str, Any]] = {}
    for k, v in values.items():
        key = LEGACY_KEYS.get(k, k)
        if "." not in key:
            continue  # a spread (its factors / offsets are their own values)
        t, name = split_key(key)
        out.setdefault(t, {})[name] = v
    return out


@dataclass
class ScenarioSpec:
    """A parsed scenario: its name, plant and override tables (validated when run)."""

    scenario: str
    plant: str | None = None
    tables: dict[str, dict[str, Any]] = field(default_factory=dict)
    source: str = "<flags>"


def _angle_fields(d: dict[str, Any], owner: str, names: tuple[str, ...]) -> dict[str, Any]:
    """Accept ``<name>_deg`` for the given angle fields."""
    d = dict(d)
    for n in names:
        if f"{n}_deg" in d:
            if n in d:
                raise InputError(f"{owner}: give {n} or {n}_deg, not both")
            d[n] = math.radians(float(d.pop(f"{n}_deg")))
    return d


def build_annulus(spec: ScenarioSpec, plant: str | None = None) -> dict[str, Any]:
    """Keyword arguments of :func:`run_annulus` (robot, camera, task, config, controller
    options of ``plant``, default the spec's) from a scenario's tables, validated."""
    t = spec.tables
    robot = WIPParams.from_dict(t.get("robot", {})) if "robot" in t else WIPParams()
    cam_d = dict(t.get("camera", {}))
    if "mount_height" not in cam_d:
        cam_d["mount_height"] = 0.75 * robot.body_height
    camera = CameraParams.from_dict(cam_d)
    lm = LandmarkParams.from_dict(_angle_fields(t.get("landmark", {}), "landmark", ("facing",)))
    task_d = _angle_fields(t.get("task", {}), "task", ("theta0", "beta0"))
    task_d.pop("allow_outside_annulus", None)  # checked by schema.check_physics
    check_unknown_keys("task", task_d, {"r0", "theta0", "beta0", "duration", "method",
                                        "theta_source", "lost_timeout", "theta_tracking",
                                        "goal_tol_r", "goal_tol_theta", "goal_tol_beta",
                                        "rest_tol_v", "rest_tol_omega"})
    servo = ServoParams.from_dict(t.get("servo", {}))
    noise = VisionNoise.from_dict(t.get("noise", {}))
    image = ImageParams.from_dict(t.get("camera.image", {}))
    task = AnnulusTask(landmark=lm, servo=servo, noise=noise, image=image, **task_d)
    sim_d = dict(t.get("sim", {}))
    if "duration" in sim_d:
        raise InputError("sim.duration: set the annulus time limit as task.duration")
    config = SimConfig.from_dict(sim_d)
    out = {"robot": robot, "camera": camera, "task": task, "config": config,
           "controller_options": controller_options(t, plant or spec.plant or "pfl")}
    check_physics("annulus", t, out, spec.source)
    return out


def assemble(scenario: str, plant: str, tables: Mapping[str, Mapping[str, Any]],
             seed: int | None = None) -> dict[str, Any]:
    """The components of one run (validates everything; runs nothing).

    Parameters
    ----------
    scenario : {"annulus", "balance", "constant_velocity"}
    plant : str
        ``kinematic``, ``lqr`` or ``pfl`` (annulus), ``lqr`` or ``pfl`` (balance).
    tables : mapping
        The scenario's tables (``[robot]``, ``[task]``, ``[sensors]``, ...), values merged.
    seed : int, optional
        The run's seed (``SimConfig.seed``; default: ``sim.seed`` of the tables, else 0).

    Returns
    -------
    dict
        ``plant``, ``controller``, ``reference``, ``config``, ``sensors``, ``state0``,
        ``meta``, and ``task``/``camera`` (annulus) or ``options`` (balance).
    """
    if scenario not in ASSEMBLED_SCENARIOS:
        raise InputError(f"scenario = {scenario!r}: allowed {', '.join(ASSEMBLED_SCENARIOS)}")
    if plant not in SCENARIO_PLANTS[scenario]:
        raise InputError(f"plant = {plant!r}: allowed {', '.join(SCENARIO_PLANTS[scenario])} "
                         f"for {scenario}")
    tables = {k: dict(v) for k, v in tables.items()}
    extra = set(tables) - set(SCENARIO_TABLES[scenario]) - {"study"}
    if extra:
        raise InputError(f"{scenario}: tables {sorted(extra)} do not apply (allowed "
                         f"{', '.join(sorted(SCENARIO_TABLES[scenario]))})")
    w = world_objects(tables)
    if scenario == "annulus":
        return _assemble_annulus(plant, tables, w, seed)
    return _assemble_balance(scenario, plant, tables, w, seed)


def _assemble_annulus(plant: str, tables: dict[str, dict[str, Any]], w: dict[str, Any],
                      seed: int | None) -> dict[str, Any]:
    from .annulus import annulus_parts
    b = build_annulus(ScenarioSpec("annulus", plant, tables), plant)
    config = b["config"] if seed is None else b["config"].replace(seed=seed)
    return annulus_parts(plant, b["robot"], b["camera"], b["task"], config,
                         b["controller_options"], w)


def _assemble_balance(scenario: str, plant: str, tables: dict[str, dict[str, Any]],
                      w: dict[str, Any], seed: int | None) -> dict[str, Any]:
    from . import balance
    from .controllers import controller_tables

    opts = dict(tables.get("options", {}))
    lqr_opts, pfl_opts = controller_tables(tables)  # as ``wipservo run``
    opts.update({f"lqr_{k}": v for k, v in lqr_opts.items()})
    opts.update({f"pfl_{k}": v for k, v in pfl_opts.items()})
    friction = bool(opts.pop("friction", False))
    if "robot" in tables:
        opts["params"] = WIPParams.from_dict(tables["robot"])
    o = balance.scenario_options(scenario, friction, opts)
    nominal_plant, ctrl_p = balance.scenario_params(o)
    ctrl = balance.make_controller(plant, ctrl_p, o)
    config = SimConfig(dt=o["dt"], control_dt=o["control_dt"], duration=o["duration"],
                       fall_limit=o["fall_limit"], seed=0 if seed is None else seed)
    plant_obj = make_world_plant(nominal_plant, w)
    sensors = sensors_of(ctrl_p, w)
    state0 = start_of(w["start"], WIPState(rho=float(o["rho0"])).to_array())
    meta = {"scenario": scenario, "controller": repr(ctrl),
            "options": jsonable({k: v for k, v in o.items() if k != "params"})}
    return {"scenario": scenario, "plant": plant_obj, "controller": ctrl,
            "reference": (o["v_d"], o["omega_d"]), "config": config, "sensors": sensors,
            "state0": state0, "meta": meta, "options": o, "plant_kind": plant}
