"""The one assembly of a run: its tables and seed -> the plant, controllers, sensors and
start state (docs/design.md, "One assembly").

``wipservo run``, a study's run, a sweep's point, ``reproduce`` and the Python API all
build a scenario run here, so the same tables and seed give the same bits whichever
entry point starts them. The tables are those of a scenario file (after ``--set``); a
study's or sweep's drawn values are merged into them first (:func:`values_to_tables`),
under the same ``TABLE.KEY`` names.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from ..dynamics.state import WIPState
from ..errors import InputError
from ..params import WIPParams
from ..params.world import (
    MISMATCH_FIELDS,
    ActuatorParams,
    DisturbanceParams,
    PlantParams,
    StartOffsets,
    check_combination,
)
from ..sim import SimConfig, SimResult, UnicyclePlant, simulate
from ..sim.actuators import ActuatedWIPPlant
from ..sim.sensors import NoisySensors, SensorNoise
from .claims import jsonable
from .schema import SCENARIO_TABLES, WORLD_TABLES, split_key

__all__ = ["assemble", "run_assembled", "values_to_tables", "merge_tables", "LEGACY_KEYS",
           "ASSEMBLED_SCENARIOS", "SCENARIO_PLANTS", "world_objects", "make_world_plant",
           "sensors_of"]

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
}
#: ``[plant]`` keys of earlier versions that belong to ``[disturbance]``.
_PLANT_DISTURBANCE = ("slope", "slope_heading", "push_force", "push_time", "push_duration",
                      "push_direction")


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


def world_objects(tables: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """The ``[sensors]``, ``[actuators]``, ``[disturbance]``, ``[mismatch]``, ``[start]``
    and ``[plant]`` tables as their validated objects (``[plant]``'s legacy slope and
    push keys read as ``[disturbance]``)."""
    plant_t = {k: v for k, v in tables.get("plant", {}).items() if k != "controller"}
    dist_t = dict(tables.get("disturbance", {}))
    for k in _PLANT_DISTURBANCE:
        if k in plant_t:
            v = plant_t.pop(k)
            if k in dist_t:
                raise InputError(f"plant.{k} = {v!r} and disturbance.{k} = {dist_t[k]!r}: "
                                 f"the same value given twice; give disturbance.{k}")
            dist_t[k] = v
    objs = {"plant": PlantParams.from_dict(plant_t),
            "disturbance": DisturbanceParams.from_dict(dist_t)}
    for t, cls in WORLD_TABLES.items():
        if t != "disturbance":
            objs[t] = cls.from_dict(dict(tables.get(t, {})))
    check_combination(objs["plant"], objs["actuators"], objs["disturbance"])
    return objs


def _physics_table(w: Mapping[str, Any]) -> dict[str, Any]:
    """The ``[plant]`` table as :func:`~wipservo.experiments.physics.make_plant` reads it
    (only the keys that differ from the defaults; a lateral push goes with it)."""
    p: PlantParams = w["plant"]
    default = PlantParams()
    t = {k: v for k, v in p.to_dict().items() if v != getattr(default, k)}
    d: DisturbanceParams = w["disturbance"]
    if d.push_direction == "lateral" and d.push_force != 0.0:
        t.update(push_force=d.push_force, push_time=d.push_time,
                 push_duration=d.push_duration, push_direction="lateral")
    return t


def make_world_plant(nominal: WIPParams, w: Mapping[str, Any], *, landmark: Any = None,
                     camera: Any = None) -> Any:
    """The plant of a run: the model's parameters through ``[mismatch]`` and
    ``[actuators]``, the physics of ``[plant]``, the pushes and slope of
    ``[disturbance]``."""
    from .physics import make_plant

    p = w["mismatch"].apply(nominal)
    act: ActuatorParams = w["actuators"]
    if act.torque_limit is not None:
        p = p.replace(torque_limit=act.torque_limit)
    d: DisturbanceParams = w["disturbance"]
    return make_plant(p, _physics_table(w), pushes=d.pushes(), slope=d.slope,
                      slope_heading=d.slope_heading, motor_tau=act.motor_tau,
                      landmark=landmark, camera=camera)


def sensors_of(nominal: WIPParams, w: Mapping[str, Any]) -> NoisySensors | None:
    noise: SensorNoise = w["sensors"]
    return None if noise.is_ideal else NoisySensors.for_robot(nominal, noise)


def _check_kinematic(w: Mapping[str, Any]) -> None:
    """The unicycle has no balance loop: only the start's x, y and heading apply."""
    for t in ("sensors", "actuators", "disturbance", "mismatch"):
        obj = w[t]
        if obj != type(obj)():
            bad = next(k for k, v in obj.to_dict().items() if v != getattr(type(obj)(), k))
            raise InputError(f"{t}.{bad} = {getattr(obj, bad)!r}: does not apply to the "
                             "kinematic plant (no balance loop)")
    s: StartOffsets = w["start"]
    for k in ("rho0_offset", "rhodot0_offset"):
        if getattr(s, k) != 0.0:
            raise InputError(f"start.{k} = {getattr(s, k)!r}: does not apply to the "
                             "kinematic plant (no pitch)")
    if w["plant"].model != "analytic":
        raise InputError(f"plant.model = {w['plant'].model!r}: the kinematic plant has no "
                         "physics; allowed with plant lqr or pfl")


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
    from ..sim import VisualServoSource
    from .annulus import default_servo, start_state, with_guard_model
    from .controllers import make_controller
    from .scenarios import ScenarioSpec, build_annulus

    b = build_annulus(ScenarioSpec("annulus", plant, tables), plant)
    robot, camera, task = b["robot"], b["camera"], b["task"]
    if task.servo.beta_s >= camera.half_fov_h:
        raise InputError(f"servo.beta_s = {task.servo.beta_s:.4f} rad: must be below the "
                         f"camera's half field of view {camera.half_fov_h:.4f} rad")
    config = b["config"].replace(duration=task.duration,
                                 **({} if seed is None else {"seed": seed}))
    task = with_guard_model(task, plant, robot, b["controller_options"], config)
    ctrl = make_controller(plant, robot, b["controller_options"], config.control_dt)
    source = VisualServoSource(default_servo(task, camera, robot), camera, task.landmark,
                               robot, **task.source_options())
    if plant == "kinematic":
        _check_kinematic(w)
        plant_obj: Any = UnicyclePlant(robot.wheel_radius, robot.track_width)
        sensors = None
    else:
        plant_obj = make_world_plant(robot, w)
        sensors = sensors_of(robot, w)
    state0 = w["start"].apply(start_state(task).to_array())
    meta = {"scenario": "annulus", "plant_kind": plant, "task": task.to_dict(),
            "camera": camera.to_dict(), "robot": robot.to_dict(),
            "controller_options": jsonable(b["controller_options"])}
    return {"scenario": "annulus", "plant": plant_obj, "controller": ctrl,
            "reference": source, "config": config, "sensors": sensors, "state0": state0,
            "meta": meta, "task": task, "camera": camera, "plant_kind": plant}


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
    state0 = w["start"].apply(WIPState(rho=float(o["rho0"])).to_array())
    meta = {"scenario": scenario, "controller": repr(ctrl),
            "options": jsonable({k: v for k, v in o.items() if k != "params"})}
    return {"scenario": scenario, "plant": plant_obj, "controller": ctrl,
            "reference": (o["v_d"], o["omega_d"]), "config": config, "sensors": sensors,
            "state0": state0, "meta": meta, "options": o, "plant_kind": plant}


def run_assembled(b: Mapping[str, Any], engine: str | None = None,
                  values: Mapping[str, Any] | None = None) -> SimResult:
    """Run assembled components; the result carries ``meta["metrics"]`` (annulus:
    :func:`~wipservo.experiments.annulus.annulus_metrics`; balance:
    :func:`~wipservo.experiments.balance.scenario_metrics`), ``meta["physics"]`` and,
    for a study's run, ``meta["study_values"]``."""
    from ._engine import default_engine
    from .physics import describe_plant

    engine = engine or default_engine()
    meta = dict(b["meta"])
    if values is not None:
        meta["study_values"] = jsonable(dict(values))
    if isinstance(b["plant"], ActuatedWIPPlant):
        meta["actuators"] = b["plant"].describe()
    kwargs: dict[str, Any] = {"meta": meta}
    if b["sensors"] is not None:
        meta["sensors"] = b["sensors"].noise.to_dict()
        kwargs["sensors"] = b["sensors"]
    res = simulate(b["plant"], b["controller"], b["state0"], b["reference"], b["config"],
                   engine=engine, **kwargs)
    res.meta.setdefault("engine", "python")
    res.plant_kind = b["plant_kind"]  # type: ignore[attr-defined]
    if b["scenario"] == "annulus":
        from .annulus import annulus_metrics

        res.meta["metrics"] = jsonable(annulus_metrics(res, b["task"], b["camera"]))
    else:
        from .balance import scenario_metrics

        o = b["options"]
        try:
            m = scenario_metrics(res, v_d=o["v_d"], omega_d=o["omega_d"], rho0=o["rho0"])
        except (ValueError, IndexError):  # a run too short for the windows
            m = {"max_abs_rho": float(np.max(np.abs(res["rho"]))) if len(res.t) else None}
        m = dict(m)
        m["rms_rho"] = m.get("rho_rms_all")
        m["completion_time"] = None  # a fixed-duration scenario has no completion time
        res.meta["metrics"] = jsonable(m)
    res.meta["physics"] = describe_plant(b["plant"])
    return res
