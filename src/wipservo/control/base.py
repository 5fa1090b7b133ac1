"""Controller protocols shared by the built-in and user controllers (SPEC.md 2).

A *balance controller* maps (time, measured robot state, v_d, omega_d) to wheel torques;
a *servo controller* maps image measurements to (v_d, omega_d) and a mode. The simulator
calls each at its own rate and holds the output (zero-order hold) in between.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np

from .._jitable import jitable

__all__ = ["ControlOutput", "BalanceController", "saturate"]


class ControlOutput(NamedTuple):
    """Output of a balance controller.

    Attributes
    ----------
    tau_l, tau_r : float
        Commanded left/right wheel torques [N m] (before the plant's saturation).
    info : dict
        Diagnostics (floats) the simulator records by name, e.g. ``{"rho_d": 0.02}``.
    """

    tau_l: float
    tau_r: float
    info: dict[str, float]


@runtime_checkable
class BalanceController(Protocol):
    """Contract of a balance-and-velocity controller.

    ``state`` is the measured 9-vector of :mod:`wipservo.dynamics.state`
    ``[x, y, psi, rho, v, omega, rhodot, theta_lw, theta_rw]``.
    """

    def reset(self) -> None:
        """Clear internal state (integrators, references) before a run."""

    def __call__(self, t: float, state: np.ndarray, v_d: float, omega_d: float) -> ControlOutput:
        """Wheel torques for the measured state and the velocity command."""


@jitable
def saturate(x: float, limit: float) -> float:
    """Clip ``x`` to [-limit, limit]."""
    return limit if x > limit else (-limit if x < -limit else x)
