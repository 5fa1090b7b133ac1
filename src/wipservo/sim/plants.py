"""Plants the simulator can drive: the nonlinear WIP and the kinematic unicycle.

Both use the same 9-entry state layout (``wipservo.dynamics.state``) so that the camera,
the servo controller and the plots treat them alike; the unicycle keeps rho = 0.
"""

from __future__ import annotations

import math

import numpy as np

from ..dynamics.integrate import wip_rk4_inplace
from ..dynamics.kinematics import unicycle_step
from ..dynamics.state import N_STATE, S_OMEGA, S_PSI, S_RHO, S_THL, S_THR, S_V, S_X, S_Y
from ..params import WIPParams
from ..params._validate import check_positive_or_inf

__all__ = ["WIPPlant", "UnicyclePlant"]


class WIPPlant:
    """The nonlinear WIP (equations.md 1.4), integrated with RK4, inputs [tau_l, tau_r].

    Torques are saturated to ``params.torque_limit`` before they reach the plant.
    The model holds while both wheels stay on the ground and roll without slip: the loop
    computes each wheel's normal force and the friction its no-slip constraint needs
    (:mod:`wipservo.dynamics.contact`) every step and ends the run ``wheel_lift`` or
    (with a finite ``friction`` coefficient) ``wheel_slip`` when that no longer holds.
    ``friction = inf`` (default) checks the lift only.
    """

    name = "wip"
    input_names = ("tau_l", "tau_r")
    needs_controller = True

    def __init__(self, params: WIPParams, friction: float = math.inf) -> None:
        self.params = params
        self.pa = params.as_array()
        self.limit = params.torque_limit
        self.friction = check_positive_or_inf("WIPPlant", "friction", friction)
        self._work = np.empty((5, N_STATE))

    def saturate(self, u: np.ndarray) -> np.ndarray:
        """Clip the torques to the motor limit."""
        return np.clip(u, -self.limit, self.limit)

    def step(self, s: np.ndarray, u: np.ndarray, dt: float) -> None:
        """Advance ``s`` in place by ``dt`` with the applied input ``u`` held."""
        wip_rk4_inplace(self.pa, s, float(u[0]), float(u[1]), dt, self._work)

    def fell(self, s: np.ndarray, fall_limit: float) -> bool:
        """True when the body is past the fall limit."""
        return abs(s[S_RHO]) > fall_limit


class UnicyclePlant:
    """Kinematic unicycle driven directly by [v, omega] (no pitch, no dynamics).

    ``wheel_radius`` and ``track_width`` only set the recorded wheel angles.
    """

    name = "kinematic"
    input_names = ("v", "omega")
    needs_controller = False

    def __init__(self, wheel_radius: float = 0.24, track_width: float = 0.545,
                 v_limit: float = np.inf, omega_limit: float = np.inf) -> None:
        self.R, self.W = wheel_radius, track_width
        self.v_limit, self.omega_limit = v_limit, omega_limit

    def saturate(self, u: np.ndarray) -> np.ndarray:
        """Clip the velocity command to the unicycle's limits."""
        return np.array([np.clip(u[0], -self.v_limit, self.v_limit),
                         np.clip(u[1], -self.omega_limit, self.omega_limit)])

    def step(self, s: np.ndarray, u: np.ndarray, dt: float) -> None:
        """Exact arc step with (v, omega) held over ``dt``."""
        v, w = float(u[0]), float(u[1])
        s[S_X], s[S_Y], s[S_PSI] = unicycle_step(s[S_X], s[S_Y], s[S_PSI], v, w, dt)
        s[S_V], s[S_OMEGA] = v, w
        s[S_THL] += (v - 0.5 * self.W * w) / self.R * dt
        s[S_THR] += (v + 0.5 * self.W * w) / self.R * dt

    def fell(self, s: np.ndarray, fall_limit: float) -> bool:
        """A unicycle never falls."""
        return False
