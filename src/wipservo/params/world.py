"""What the real robot and its world add to the model: the ``[actuators]``,
``[disturbance]``, ``[mismatch]``, ``[start]`` and ``[plant]`` tables.

Every field is declared once (:mod:`wipservo.params.declare`); a scenario file, ``--set
TABLE.KEY=...``, a study's ``--perturb TABLE.KEY=...`` and Python reach it under the same
name. All are off (the paper's ideal model) by default.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from ..errors import InputError
from .declare import check_keys, declared, param, validate

__all__ = ["ActuatorParams", "DisturbanceParams", "MismatchParams", "StartOffsets",
           "PlantParams", "MISMATCH_FIELDS"]


class _Table:
    """``from_dict`` / ``to_dict`` / ``replace`` of a declared table."""

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Any:
        """Build from a dict; unknown keys raise naming them."""
        check_keys(cls.__name__, data, declared(cls))
        return cls(**data)

    def to_dict(self) -> dict[str, Any]:
        """The fields as a dict."""
        return dataclasses.asdict(self)  # type: ignore[call-overload]

    def replace(self, **changes: Any) -> Any:
        """A validated copy with some fields changed."""
        check_keys(type(self).__name__, changes, declared(self))
        return dataclasses.replace(self, **changes)  # type: ignore[type-var]

    @property
    def is_default(self) -> bool:
        """True when every field is at its default (the ideal model)."""
        return self == type(self)()


@dataclass(frozen=True)
class ActuatorParams(_Table):
    """The wheel motors as the plant has them (``[actuators]``)."""

    motor_tau: float = param(0.0, "first-order motor time constant (0: no lag; the "
                             "analytic plant only)", "s", low=0.0, high=10.0, perturb=True)
    torque_limit: float | None = param(None, "the plant's torque limit on each wheel "
                                       "(unset: the robot's; the controller keeps the "
                                       "robot's)", "N m", kind="real", low=0.0, high=1e7,
                                       low_open=True, optional=True, perturb=True)

    def __post_init__(self) -> None:
        validate(self)


@dataclass(frozen=True)
class DisturbanceParams(_Table):
    """One push on the body and the ground's incline (``[disturbance]``)."""

    push_force: float = param(0.0, "push on the body along push_direction (0: none)", "N",
                              low=-1e5, high=1e5, perturb=True)
    push_time: float = param(1.0, "push start", "s", low=0.0, high=1e6, perturb=True)
    push_duration: float = param(0.1, "push length (impulse = force x duration)", "s",
                                 low=0.0, high=1e3, low_open=True, perturb=True)
    push_height: float | None = param(None, "push point above the axle along the body "
                                      "(unset: com_height)", "m", kind="real", low=0.0,
                                      high=100.0, optional=True, perturb=True)
    push_direction: str = param("heading", "heading, or lateral (MuJoCo only: rolls the "
                                "body)", choices=("heading", "lateral"))
    slope: float = param(0.0, "ground incline rising towards slope_heading", "rad",
                         low=-0.5, high=0.5, high_open=True, perturb=True)
    slope_heading: float = param(0.0, "azimuth of the uphill direction", "rad", low=-1e3,
                                 high=1e3, perturb=True)

    def __post_init__(self) -> None:
        validate(self)


#: Mismatch factor -> the WIPParams field it scales.
MISMATCH_FIELDS = {f"{f}_factor": f for f in (
    "body_mass", "wheel_mass", "com_height", "inertia_roll", "inertia_pitch", "inertia_yaw",
    "wheel_inertia_axle", "wheel_inertia_diameter")}


def _factor(name: str) -> Any:
    return param(1.0, f"the plant's {name} over the model's (the controller keeps the "
                 "model)", "", low=0.5, high=1.5, perturb=True)


@dataclass(frozen=True)
class MismatchParams(_Table):
    """The plant's parameters against the model the controllers use (``[mismatch]``):
    each factor scales one ``[robot]`` field in the plant only; the plant's com_height
    stays below 0.95 body_height."""

    body_mass_factor: float = _factor("body mass")
    wheel_mass_factor: float = _factor("wheel mass")
    com_height_factor: float = _factor("centre-of-mass height")
    inertia_roll_factor: float = _factor("roll inertia")
    inertia_pitch_factor: float = _factor("pitch inertia")
    inertia_yaw_factor: float = _factor("yaw inertia")
    wheel_inertia_axle_factor: float = _factor("wheel axle inertia")
    wheel_inertia_diameter_factor: float = _factor("wheel diameter inertia")

    def __post_init__(self) -> None:
        validate(self)

    def apply(self, nominal: Any) -> Any:
        """The plant's :class:`~wipservo.params.WIPParams` from the model's."""
        changes = {f: getattr(nominal, f) * getattr(self, k)
                   for k, f in MISMATCH_FIELDS.items() if getattr(self, k) != 1.0}
        if "com_height" in changes:
            changes["com_height"] = min(changes["com_height"], 0.95 * nominal.body_height)
        return nominal.replace(**changes) if changes else nominal


@dataclass(frozen=True)
class StartOffsets(_Table):
    """Offsets added to the scenario's start state (``[start]``)."""

    x0_offset: float = param(0.0, "start x offset", "m", low=-100.0, high=100.0,
                             perturb=True)
    y0_offset: float = param(0.0, "start y offset", "m", low=-100.0, high=100.0,
                             perturb=True)
    psi0_offset: float = param(0.0, "start heading offset", "rad", low=-10.0, high=10.0,
                               perturb=True)
    rho0_offset: float = param(0.0, "start pitch offset", "rad", low=-1.0, high=1.0,
                               perturb=True)
    rhodot0_offset: float = param(0.0, "start pitch-rate offset", "rad/s", low=-100.0,
                                  high=100.0, perturb=True)

    def __post_init__(self) -> None:
        validate(self)


@dataclass(frozen=True)
class PlantParams(_Table):
    """Which physics a run has (``[plant]``; :mod:`wipservo.experiments.physics`)."""

    model: str = param("analytic", "analytic (the model the controllers were derived "
                       "on) or mujoco", choices=("analytic", "mujoco"))
    friction: float | None = param(None, "sliding friction coefficient (unset: inf on "
                                   "the analytic plant, which checks the friction its "
                                   "wheels need against it, 1 on mujoco)", "", kind="real",
                                   low=0.0, high=100.0, low_open=True, inf_ok=True,
                                   optional=True, perturb=True)
    torsional_friction: float = param(0.0, "mujoco: torsional friction", "m", low=0.0,
                                      high=10.0, perturb=True)
    rolling_friction: float = param(0.0, "mujoco: rolling friction", "m", low=0.0,
                                    high=10.0, perturb=True)
    bump_height: float = param(0.0, "mujoco: random bumps, peak to peak", "m", low=0.0,
                               high=1.0, perturb=True)
    bump_spacing: float = param(0.3, "mujoco: the bumps' correlation length", "m",
                                low=0.01, high=100.0, perturb=True)
    bump_seed: int = param(0, "mujoco: seed of the bump field", "", low=0, high=2**32 - 1)
    integrator: str = param("RK4", "mujoco: integrator", choices=(
        "RK4", "implicitfast", "implicit", "Euler"))
    substeps: int = param(2, "mujoco: MuJoCo steps per plant step", "", low=1, high=1000)
    wheel_width: float = param(2e-4, "mujoco: width of the wheels' contact line", "m",
                               low=0.0, high=1.0, low_open=True)

    def __post_init__(self) -> None:
        validate(self)


def check_combination(plant: PlantParams, actuators: ActuatorParams,
                      disturbance: DisturbanceParams) -> None:
    """What each plant model can model (a key it cannot raises naming it)."""
    if plant.model == "mujoco" and actuators.motor_tau != 0.0:
        raise InputError(f"actuators.motor_tau = {actuators.motor_tau!r}: motor lag is not "
                         "modelled by plant.model = 'mujoco'; allowed 0")
    if (plant.model == "analytic" and disturbance.push_direction == "lateral"
            and disturbance.push_force != 0.0):
        raise InputError("disturbance.push_direction = 'lateral': not modelled by "
                         "plant.model = 'analytic'; allowed with plant.model = 'mujoco'")
