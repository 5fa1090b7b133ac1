"""Planar no-slip kinematics and the kinematic unicycle (equations.md 0, 6.2)."""

from __future__ import annotations

import math

from .._jitable import jitable

__all__ = ["planar_rates", "unicycle_step", "wrap_angle"]


def planar_rates(psi: float, v: float, omega: float) -> tuple[float, float, float]:
    """World-pose rates (x', y', psi') = (v cos psi, v sin psi, omega); zero lateral slip."""
    return v * math.cos(psi), v * math.sin(psi), omega


@jitable
def unicycle_step(
    x: float, y: float, psi: float, v: float, omega: float, dt: float
) -> tuple[float, float, float]:
    """Exact step of the kinematic unicycle for inputs held over ``dt``.

    With omega != 0 the path is a circular arc of radius v/omega; the exact solution
    avoids integration error in the kinematic reference runs.
    """
    if abs(omega * dt) < 1e-9:
        # second-order series of the arc, exact to rounding for tiny turns
        psi_m = psi + 0.5 * omega * dt
        return x + v * dt * math.cos(psi_m), y + v * dt * math.sin(psi_m), psi + omega * dt
    psi1 = psi + omega * dt
    k = v / omega
    return x + k * (math.sin(psi1) - math.sin(psi)), y - k * (math.cos(psi1) - math.cos(psi)), psi1


@jitable
def wrap_angle(a: float) -> float:
    """Wrap an angle to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi
