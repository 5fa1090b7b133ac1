"""The real robot's world as objects: the ``[sensors]``, ``[actuators]``,
``[disturbance]``, ``[mismatch]``, ``[start]`` and ``[plant]`` tables
(:mod:`wipservo.params.world`) turned into the run's plant and sensors. Used by the one
assembly (:mod:`wipservo.experiments.assemble`) and by the object-level runners
(:func:`~wipservo.experiments.annulus.run_annulus`, the balance scenarios).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from ..dynamics.state import S_PSI, S_RHO, S_RHODOT, S_X, S_Y
from ..errors import InputError
from ..params import WIPParams
from ..params.world import (
    ActuatorParams,
    DisturbanceParams,
    PlantParams,
    StartOffsets,
    check_combination,
)
from ..sim.sensors import NoisySensors, SensorNoise
from .schema import WORLD_TABLES

__all__ = ["world_objects", "make_world_plant", "sensors_of", "check_kinematic",
           "default_world", "pushes_of", "start_of"]


def pushes_of(d: DisturbanceParams) -> tuple[Any, ...]:
    """The pushes along the heading of ``[disturbance]``
    (:class:`~wipservo.sim.actuators.Push`)."""
    from ..sim.actuators import Push

    if d.push_force == 0.0 or d.push_direction != "heading":
        return ()
    return (Push(t=d.push_time, force=d.push_force, duration=d.push_duration,
                 height=d.push_height),)


def start_of(offsets: StartOffsets, s0: Any) -> np.ndarray:
    """The start state array ``s0`` with the ``[start]`` offsets added."""
    s = np.array(s0, dtype=float)
    for name, idx in (("x0_offset", S_X), ("y0_offset", S_Y), ("psi0_offset", S_PSI),
                      ("rho0_offset", S_RHO), ("rhodot0_offset", S_RHODOT)):
        v = getattr(offsets, name)
        if v != 0.0:
            s[idx] += v
    return s


def default_world() -> dict[str, Any]:
    """The ideal world (every table at its defaults)."""
    return world_objects({})


#: ``[plant]`` keys of earlier versions that belong to ``[disturbance]``.
_PLANT_DISTURBANCE = ("slope", "slope_heading", "push_force", "push_time", "push_duration",
                      "push_direction")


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
    return make_plant(p, _physics_table(w), pushes=pushes_of(d), slope=d.slope,
                      slope_heading=d.slope_heading, motor_tau=act.motor_tau,
                      landmark=landmark, camera=camera)


def sensors_of(nominal: WIPParams, w: Mapping[str, Any]) -> NoisySensors | None:
    noise: SensorNoise = w["sensors"]
    return None if noise.is_ideal else NoisySensors.for_robot(nominal, noise)


def check_kinematic(w: Mapping[str, Any]) -> None:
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
