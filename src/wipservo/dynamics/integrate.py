"""Fixed-step RK4 for the WIP state vector (SPEC.md 2: inputs held over the step).

:func:`wip_deriv_scalar` and :func:`wip_rk4_scalar` are the one source: plain floats in,
a tuple out, no branches and no library calls (trigonometry by
:func:`wipservo.dynamics.trig.sincos`), so the same function is the Python plant step,
the compiled episode kernel's step and, inlined into a loop over robots, the SIMD batch
kernel's step. The array forms below call them.
"""

from __future__ import annotations

import math

import numpy as np

from .._jitable import jitable
from ..params.robot import P_G, P_L, P_MB, P_MW, P_R, P_W
from .state import N_STATE
from .trig import sincos
from .wip import generalized_forces, xi_accel_sc, xi_bias_sc, xi_solve_sc

__all__ = ["wip_deriv", "wip_rk4_step", "wip_rk4_inplace", "wip_deriv_scalar",
           "wip_rk4_scalar", "wip_rk4_dist_scalar", "wip_deriv_dist_scalar",
           "disturbance_forces", "slope_push_forces", "slope_gradient"]


@jitable(inline=True)
def wip_deriv_scalar(
    pa: np.ndarray, psi: float, rho: float, v: float, omega: float, rhodot: float,
    tau_l: float, tau_r: float,
) -> tuple[float, float, float, float, float, float, float, float, float]:
    """ds/dt of the 9-state WIP (``wipservo.dynamics.state``) from the states it uses."""
    sr, cr = sincos(rho)
    vdot, wdot, rhoddot = xi_accel_sc(pa, sr, cr, v, omega, rhodot, tau_l, tau_r)
    sp, cp = sincos(psi)
    inv_r, W = 1.0 / pa[P_R], pa[P_W]
    return (v * cp, v * sp, omega, rhodot, vdot, wdot, rhoddot,
            (v - 0.5 * W * omega) * inv_r, (v + 0.5 * W * omega) * inv_r)


@jitable
def wip_deriv(pa: np.ndarray, s: np.ndarray, tau_l: float, tau_r: float, out: np.ndarray) -> None:
    """Write ds/dt of the 9-state WIP (``wipservo.dynamics.state``) into ``out``."""
    d = wip_deriv_scalar(pa, s[2], s[3], s[4], s[5], s[6], tau_l, tau_r)
    for i in range(N_STATE):
        out[i] = d[i]


@jitable
def slope_gradient(slope: float, slope_heading: float) -> tuple[float, float]:
    """The ground's gradient in the world frame, ``tan(slope) (cos, sin)(slope_heading)``
    (computed once per run): a plane rising by ``slope`` [rad] towards the azimuth
    ``slope_heading`` [rad]. Along the heading ``psi`` its incline is then
    ``tan(gamma_e) = g_x cos(psi) + g_y sin(psi)`` (= ``tan(slope) cos(psi -
    slope_heading)``), from the ``sincos(psi)`` the derivative has already."""
    sh, ch = sincos(slope_heading)
    t = math.tan(slope)
    return t * ch, t * sh


@jitable(inline=True)
def slope_push_forces(pa: np.ndarray, s: float, c: float, sp: float, cp: float,
                      push_force: float, push_height: float, g_x: float, g_y: float
                      ) -> tuple[float, float]:
    """:func:`disturbance_forces` in the plant step's form: ``s, c = sin, cos(rho)`` and
    ``sp, cp = sin, cos(psi)`` given, the slope by its gradient (:func:`slope_gradient`),
    so the incline along the heading costs two products, no ``sincos`` or arctangent."""
    q_v = push_force
    q_rho = push_force * push_height * c
    if g_x != 0.0 or g_y != 0.0:
        te = g_x * cp + g_y * sp  # tan(gamma_e)
        cg = 1.0 / math.sqrt(1.0 + te * te)
        sg = te * cg
        g = pa[P_G]
        q_v -= (pa[P_MB] + 2.0 * pa[P_MW]) * g * sg
        q_rho += pa[P_MB] * g * pa[P_L] * ((cg - 1.0) * s - sg * c)
    return q_v, q_rho


@jitable
def disturbance_forces(pa: np.ndarray, rho: float, psi: float, push_force: float,
                       push_height: float, slope: float, slope_heading: float
                       ) -> tuple[float, float]:
    """Extra generalized forces (Q_v [N], Q_rho [N m]) of a push and a ground slope.

    A horizontal push ``push_force`` along the heading at ``push_height`` along the body
    above the axle does the virtual work of ``F`` at ``x + h sin(rho)``: ``Q_v = F``,
    ``Q_rho = F h cos(rho)``. A plane rising by ``slope`` towards the world azimuth
    ``slope_heading`` inclines the heading by ``gamma_e``, ``tan(gamma_e) = tan(slope)
    cos(psi - slope_heading)``; gravity then adds ``Q_v = -(M_b + 2 M_w) g sin(gamma_e)``
    and, with rho from the ground normal, ``Q_rho = M_b g L [(cos(gamma_e) - 1) sin(rho)
    - sin(gamma_e) cos(rho)]`` (a small-slope model: the camera still sees flat ground).
    """
    s, c = sincos(rho)
    sp, cp = sincos(psi)
    g_x, g_y = slope_gradient(slope, slope_heading)
    return slope_push_forces(pa, s, c, sp, cp, push_force, push_height, g_x, g_y)


@jitable(inline=True)
def wip_deriv_dist_scalar(
    pa: np.ndarray, psi: float, rho: float, v: float, omega: float, rhodot: float,
    tau_l: float, tau_r: float, push_force: float, push_height: float, g_x: float,
    g_y: float,
) -> tuple[float, float, float, float, float, float, float, float, float]:
    """:func:`wip_deriv_scalar` plus the accelerations of :func:`disturbance_forces`
    (the slope given by its gradient ``g_x, g_y``, :func:`slope_gradient`).

    With no push and no slope this is :func:`wip_deriv_scalar` bit for bit.
    """
    if push_force == 0.0 and g_x == 0.0 and g_y == 0.0:
        return wip_deriv_scalar(pa, psi, rho, v, omega, rhodot, tau_l, tau_r)
    sr, cr = sincos(rho)
    sp, cp = sincos(psi)
    q_v, q_rho = slope_push_forces(pa, sr, cr, sp, cp, push_force, push_height, g_x, g_y)
    # the disturbances join the right-hand side before the one solve
    f_v, f_w, f_rho = generalized_forces(pa, v, omega, rhodot, tau_l, tau_r)
    c_v, c_w, c_rho = xi_bias_sc(pa, sr, cr, v, omega, rhodot)
    vdot, wdot, rhoddot = xi_solve_sc(pa, sr, cr, f_v - c_v + q_v, f_w - c_w,
                                      f_rho - c_rho + q_rho)
    inv_r, W = 1.0 / pa[P_R], pa[P_W]
    return (v * cp, v * sp, omega, rhodot, vdot, wdot, rhoddot,
            (v - 0.5 * W * omega) * inv_r, (v + 0.5 * W * omega) * inv_r)


@jitable(inline=True)
def wip_rk4_dist_scalar(
    pa: np.ndarray, x: float, y: float, psi: float, rho: float, v: float, omega: float,
    rhodot: float, th_l: float, th_r: float, tau_l: float, tau_r: float, dt: float,
    push_force: float, push_height: float, g_x: float, g_y: float,
) -> tuple[float, float, float, float, float, float, float, float, float]:
    """One classical RK4 step of ``dt`` with torques and disturbances held; the new state
    (the slope given by its gradient, see :func:`wip_deriv_dist_scalar`).

    The plant's one RK4: :func:`wip_rk4_scalar` is this with the disturbances off.
    """
    h = 0.5 * dt
    f, hp, gx, gy = push_force, push_height, g_x, g_y
    a0, a1, a2, a3, a4, a5, a6, a7, a8 = wip_deriv_dist_scalar(
        pa, psi, rho, v, omega, rhodot, tau_l, tau_r, f, hp, gx, gy)
    b0, b1, b2, b3, b4, b5, b6, b7, b8 = wip_deriv_dist_scalar(
        pa, psi + h * a2, rho + h * a3, v + h * a4, omega + h * a5, rhodot + h * a6,
        tau_l, tau_r, f, hp, gx, gy)
    c0, c1, c2, c3, c4, c5, c6, c7, c8 = wip_deriv_dist_scalar(
        pa, psi + h * b2, rho + h * b3, v + h * b4, omega + h * b5, rhodot + h * b6,
        tau_l, tau_r, f, hp, gx, gy)
    d0, d1, d2, d3, d4, d5, d6, d7, d8 = wip_deriv_dist_scalar(
        pa, psi + dt * c2, rho + dt * c3, v + dt * c4, omega + dt * c5, rhodot + dt * c6,
        tau_l, tau_r, f, hp, gx, gy)
    g = dt / 6.0
    return (x + g * (a0 + 2.0 * b0 + 2.0 * c0 + d0),
            y + g * (a1 + 2.0 * b1 + 2.0 * c1 + d1),
            psi + g * (a2 + 2.0 * b2 + 2.0 * c2 + d2),
            rho + g * (a3 + 2.0 * b3 + 2.0 * c3 + d3),
            v + g * (a4 + 2.0 * b4 + 2.0 * c4 + d4),
            omega + g * (a5 + 2.0 * b5 + 2.0 * c5 + d5),
            rhodot + g * (a6 + 2.0 * b6 + 2.0 * c6 + d6),
            th_l + g * (a7 + 2.0 * b7 + 2.0 * c7 + d7),
            th_r + g * (a8 + 2.0 * b8 + 2.0 * c8 + d8))


@jitable(inline=True)
def wip_rk4_scalar(
    pa: np.ndarray, x: float, y: float, psi: float, rho: float, v: float, omega: float,
    rhodot: float, th_l: float, th_r: float, tau_l: float, tau_r: float, dt: float,
) -> tuple[float, float, float, float, float, float, float, float, float]:
    """One classical RK4 step of ``dt`` with torques held; the new 9-state as a tuple."""
    return wip_rk4_dist_scalar(pa, x, y, psi, rho, v, omega, rhodot, th_l, th_r, tau_l,
                               tau_r, dt, 0.0, 0.0, 0.0, 0.0)


@jitable
def wip_rk4_inplace(
    pa: np.ndarray, s: np.ndarray, tau_l: float, tau_r: float, dt: float, work: np.ndarray
) -> None:
    """Advance ``s`` in place by one classical RK4 step of ``dt`` with torques held.

    ``work`` is kept for the callers' signature (scratch space of shape (5, 9)); the step
    itself (:func:`wip_rk4_scalar`) needs none.
    """
    n = wip_rk4_scalar(pa, s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7], s[8],
                       tau_l, tau_r, dt)
    for i in range(N_STATE):
        s[i] = n[i]


def wip_rk4_step(
    pa: np.ndarray, s: np.ndarray, tau_l: float, tau_r: float, dt: float
) -> np.ndarray:
    """Return the state after one RK4 step of ``dt`` (a copy; ``s`` is unchanged)."""
    out = np.array(s, dtype=float)
    wip_rk4_inplace(pa, out, tau_l, tau_r, dt, np.empty((5, N_STATE)))
    return out
