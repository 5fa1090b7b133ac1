"""Fixed-step RK4 for the WIP state vector (SPEC.md 2: inputs held over the step)."""

from __future__ import annotations

import math

import numpy as np

from ..params.robot import P_R, P_W
from .state import N_STATE
from .wip import xi_accel

__all__ = ["wip_deriv", "wip_rk4_step", "wip_rk4_inplace"]


def wip_deriv(pa: np.ndarray, s: np.ndarray, tau_l: float, tau_r: float, out: np.ndarray) -> None:
    """Write ds/dt of the 9-state WIP (``wipservo.dynamics.state``) into ``out``."""
    psi, rho, v, omega, rhodot = s[2], s[3], s[4], s[5], s[6]
    vdot, wdot, rhoddot = xi_accel(pa, rho, v, omega, rhodot, tau_l, tau_r)
    R, W = pa[P_R], pa[P_W]
    out[0] = v * math.cos(psi)
    out[1] = v * math.sin(psi)
    out[2] = omega
    out[3] = rhodot
    out[4] = vdot
    out[5] = wdot
    out[6] = rhoddot
    out[7] = (v - 0.5 * W * omega) / R
    out[8] = (v + 0.5 * W * omega) / R


def wip_rk4_inplace(
    pa: np.ndarray, s: np.ndarray, tau_l: float, tau_r: float, dt: float, work: np.ndarray
) -> None:
    """Advance ``s`` in place by one classical RK4 step of ``dt`` with torques held.

    ``work`` is scratch space of shape (5, 9), so the hot loop allocates nothing.
    """
    k1, k2, k3, k4, tmp = work[0], work[1], work[2], work[3], work[4]
    wip_deriv(pa, s, tau_l, tau_r, k1)
    for i in range(N_STATE):
        tmp[i] = s[i] + 0.5 * dt * k1[i]
    wip_deriv(pa, tmp, tau_l, tau_r, k2)
    for i in range(N_STATE):
        tmp[i] = s[i] + 0.5 * dt * k2[i]
    wip_deriv(pa, tmp, tau_l, tau_r, k3)
    for i in range(N_STATE):
        tmp[i] = s[i] + dt * k3[i]
    wip_deriv(pa, tmp, tau_l, tau_r, k4)
    for i in range(N_STATE):
        s[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


def wip_rk4_step(
    pa: np.ndarray, s: np.ndarray, tau_l: float, tau_r: float, dt: float
) -> np.ndarray:
    """Return the state after one RK4 step of ``dt`` (a copy; ``s`` is unchanged)."""
    out = np.array(s, dtype=float)
    wip_rk4_inplace(pa, out, tau_l, tau_r, dt, np.empty((5, N_STATE)))
    return out
