"""The ``[plant]`` table: which physics the scenarios run on (analytic model or MuJoCo).

::

    [plant]
    model = "mujoco"          # "analytic" (default: the model the controllers were
                              # derived on) | "mujoco" (wipservo.plants.mujoco)
    controller = "pfl"        # the scenario file's plant word (lqr | pfl | kinematic |
                              # both), when [plant] is a table
    friction = 1.0            # sliding friction coefficient (mujoco: default 1; the
                              # analytic plant checks the friction its wheels need against
                              # it: default inf, the wheel-lift check only)
    torsional_friction = 0.0  # mujoco: torsional friction [m]
    rolling_friction = 0.0    # mujoco: rolling friction [m]
    slope = 0.0               # both: ground slope [rad] rising towards slope_heading
    slope_heading = 0.0
    bump_height = 0.0         # mujoco: random bumps, peak to peak [m]
    bump_spacing = 0.3        # mujoco: their correlation length [m]
    bump_seed = 0
    push_force = 0.0          # both: one push [N] at push_time for push_duration
    push_time = 1.0
    push_duration = 0.1
    push_direction = "heading"  # "heading" | "lateral" (mujoco only: rolls the body)
    integrator = "RK4"        # mujoco: RK4 | implicitfast | implicit | Euler
    substeps = 2              # mujoco: MuJoCo steps per plant step
    wheel_width = 0.0002      # mujoco: width of the wheels' contact line [m]

A table without ``model = "mujoco"`` builds the analytic plant (``WIPPlant``, or
``ActuatedWIPPlant`` with a slope or a push); a key that only MuJoCo models (friction,
bumps, a lateral push, ...) on the analytic plant is an error naming it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from ..errors import InputError
from ..params import WIPParams

__all__ = ["PLANT_MODELS", "MUJOCO_ONLY", "ROW_COLUMNS", "ROW_BOOL_COLUMNS",
           "ROW_TEXT_COLUMNS", "plant_model", "make_plant",
           "describe_plant", "plant_row"]

PLANT_MODELS = ("analytic", "mujoco")
#: keys of ``[plant]`` that only the MuJoCo plant models
MUJOCO_ONLY = ("torsional_friction", "rolling_friction", "bump_height",
               "bump_spacing", "bump_seed", "integrator", "substeps", "wheel_width")


def plant_model(table: Mapping[str, Any] | None) -> str:
    """``"analytic"`` or ``"mujoco"`` from a ``[plant]`` table (``None``: analytic)."""
    model = (table or {}).get("model", "analytic")
    if model not in PLANT_MODELS:
        raise InputError(f"plant.model = {model!r}: allowed {', '.join(PLANT_MODELS)}")
    return str(model)


def make_plant(robot: WIPParams, table: Mapping[str, Any] | None = None, *,
               pushes: tuple[Any, ...] = (), slope: float | None = None,
               slope_heading: float | None = None, motor_tau: float = 0.0,
               landmark: Any = None, camera: Any = None) -> Any:
    """The plant of a ``[plant]`` table (module docstring) for ``robot``.

    Parameters
    ----------
    robot : WIPParams
    table : mapping, optional
        The ``[plant]`` table (checked by :mod:`wipservo.experiments.schema`).
    pushes : tuple of Push
        Extra pushes along the heading (e.g. from a study's perturbations).
    slope, slope_heading : float, optional
        Override the table's slope (a study's perturbations).
    motor_tau : float
        Motor lag [s] (analytic plant only; MuJoCo has none: a nonzero value raises).
    landmark, camera : optional
        MuJoCo only: add the landmark plate and the body camera (for rendering).
    """
    from ..sim import WIPPlant
    from ..sim.actuators import ActuatedWIPPlant, MotorLag, Push

    t = dict(table or {})
    model = plant_model(t)
    sl = float(t.get("slope", 0.0)) if slope is None else float(slope)
    sh = float(t.get("slope_heading", 0.0)) if slope_heading is None else float(slope_heading)
    direction = t.get("push_direction", "heading")
    if direction not in ("heading", "lateral"):
        raise InputError(f"plant.push_direction = {direction!r}: allowed heading, lateral")
    all_pushes = list(pushes)
    lateral = []
    if float(t.get("push_force", 0.0)) != 0.0:
        pu = Push(t=float(t.get("push_time", 1.0)), force=float(t["push_force"]),
                  duration=float(t.get("push_duration", 0.1)))
        (lateral if direction == "lateral" else all_pushes).append(pu)
    if model == "analytic":
        only = [k for k in MUJOCO_ONLY if k in t]
        if direction == "lateral":
            only.append("push_direction")
        if only:
            raise InputError(f"plant.{only[0]} = {t.get(only[0])!r}: not modelled by "
                             "plant.model = 'analytic'; allowed with plant.model = 'mujoco'")
        # the analytic plant checks the friction its no-slip constraint needs against
        # plant.friction (default inf: the wheel-lift check only)
        mu = float(t.get("friction", math.inf))
        if not all_pushes and sl == 0.0 and motor_tau == 0.0:
            return WIPPlant(robot, friction=mu)
        return ActuatedWIPPlant(robot, motor=MotorLag(tau=motor_tau), pushes=all_pushes,
                                slope=sl, slope_heading=sh, friction=mu)
    if motor_tau != 0.0:
        raise InputError(f"motor_tau = {motor_tau!r}: motor lag is not modelled by "
                         "plant.model = 'mujoco'; allowed 0")
    from ..plants.mujoco import GroundSpec, LateralPush, MuJoCoPlant

    ground = GroundSpec(friction=float(t.get("friction", 1.0)),
                        torsional=float(t.get("torsional_friction", 0.0)),
                        rolling=float(t.get("rolling_friction", 0.0)), slope=sl,
                        slope_heading=sh, bump_height=float(t.get("bump_height", 0.0)),
                        bump_spacing=float(t.get("bump_spacing", 0.3)),
                        bump_seed=int(t.get("bump_seed", 0)))
    lat = [LateralPush(p.t, p.force, p.duration, p.height) for p in lateral]
    return MuJoCoPlant(robot, ground=ground, pushes=all_pushes, lateral_pushes=lat,
                       integrator=str(t.get("integrator", "RK4")),
                       substeps=int(t.get("substeps", 2)),
                       wheel_width=float(t.get("wheel_width", 2e-4)), landmark=landmark,
                       camera=camera)


#: Columns a study or sweep row gets from a MuJoCo plant (:func:`plant_row`).
ROW_COLUMNS = ("max_slip_m_s", "slipped", "max_abs_roll_rad", "tipped", "lifted",
               "lift_time_s", "lift_wheel", "max_lift_m")
#: Of those, the boolean and the text columns (the others are floats; None: not lifted).
ROW_BOOL_COLUMNS = ("slipped", "tipped", "lifted")
ROW_TEXT_COLUMNS = ("lift_wheel",)


def plant_row(plant: Any) -> dict[str, Any]:
    """The MuJoCo diagnostics of a finished run as row columns (:data:`ROW_COLUMNS`):
    the largest slip speed of a loaded wheel in contact [m/s], whether it passed the slip
    flag's tolerance, the largest |roll| [rad], whether the body tipped over sideways
    (which ends the run as ``fell``), whether a wheel lifted off the ground, the first
    instant [s] and which wheel (``"left"``/``"right"``, None when none lifted), and the
    largest clearance of a lifted wheel [m] (a lifted wheel is not counted as slip;
    :class:`wipservo.plants.mujoco.MuJoCoPlant`). Empty for the analytic plants, which
    have no contact to slip and no roll: their rows leave the columns out (blank in
    ``runs.csv``, NaN / NA in the DataFrame when the table mixes both)."""
    if getattr(plant, "name", "") != "mujoco":
        return {}
    d = describe_plant(plant)
    return {k: d[k] for k in ROW_COLUMNS}


def describe_plant(plant: Any) -> dict[str, Any]:
    """What a run's summary says about its plant (model, and MuJoCo's slip)."""
    if getattr(plant, "name", "") == "mujoco":
        g = plant.ground
        return {"model": "mujoco", "friction": g.friction, "slope": g.slope,
                "bump_height": g.bump_height, "integrator": plant.integrator,
                "substeps": plant.substeps, "wheel_width": plant.wheel_width,
                "max_slip_m_s": float(plant.max_slip),
                "slipped": bool(plant.slipped), "max_abs_roll_rad": float(plant.max_roll),
                "tipped": bool(plant.tipped), "lifted": bool(plant.lifted),
                "lift_time_s": (None if plant.lift_time is None else float(plant.lift_time)),
                "lift_wheel": plant.lift_wheel, "max_lift_m": float(plant.max_lift)}
    return {"model": "analytic"}
