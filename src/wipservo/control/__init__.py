"""Balance/velocity controllers (LQR, PFL) and the switched visual-servo controller.

Balance controllers map (time, measured state, v_d, omega_d) to wheel torques
(:class:`BalanceController`); servo controllers map image measurements to (v_d, omega_d)
and a mode (:class:`SwitchedServoController`).
"""

from .base import BalanceController, ControlOutput, saturate
from .lqr import (
    Q_DEFAULT,
    Q_MILD,
    R_DEFAULT,
    R_MILD,
    LQRController,
    lqr_gains,
    lqr_law,
    zoh_discretize,
)
from .pfl import PFLController, check_pfl_gains, pfl_law, pfl_outer_loop, pfl_steady_state
from .servo import (
    MODE_NAMES,
    ServoMeasurement,
    ServoOutput,
    ServoParams,
    SwitchedServoController,
    servo_law,
)

__all__ = [
    "BalanceController", "ControlOutput", "saturate",
    "LQRController", "lqr_gains", "lqr_law", "zoh_discretize", "Q_DEFAULT", "R_DEFAULT",
    "Q_MILD", "R_MILD",
    "PFLController", "pfl_law", "pfl_outer_loop", "check_pfl_gains", "pfl_steady_state",
    "ServoParams", "SwitchedServoController", "ServoMeasurement", "ServoOutput", "servo_law",
    "MODE_NAMES",
]
