"""WIP dynamics: quasi-velocity form (1.4), paper coordinates (1.5), torque-free row (1.6),
linearization (1.8), and the planar/unicycle kinematics."""

from .integrate import wip_deriv, wip_rk4_inplace, wip_rk4_step
from .kinematics import planar_rates, unicycle_step, wrap_angle
from .linear import LINEAR_INPUT_NAMES, LINEAR_STATE_NAMES, linearize, linearize_ss
from .state import N_STATE, STATE_NAMES, WIPState
from .wip import (
    applied_power,
    body_rates,
    dissipated_power,
    energy,
    eom_q,
    generalized_forces,
    torque_free_row,
    wheel_rates,
    xi_accel,
    xi_bias,
    xi_jacobian,
    xi_mass_matrix,
    yaw_inertia,
)

__all__ = [
    "applied_power", "body_rates", "dissipated_power", "energy", "eom_q", "generalized_forces",
    "torque_free_row", "wheel_rates", "xi_accel", "xi_bias", "xi_jacobian", "xi_mass_matrix",
    "yaw_inertia", "linearize", "linearize_ss", "LINEAR_STATE_NAMES", "LINEAR_INPUT_NAMES",
    "planar_rates",
    "unicycle_step", "wrap_angle", "WIPState", "STATE_NAMES", "N_STATE", "wip_deriv",
    "wip_rk4_step",
    "wip_rk4_inplace",
]
