"""Wheel-ground contact forces of the rigid WIP model: when its assumptions stop holding.

The analytic plant (:mod:`wipservo.dynamics.wip`) assumes that both wheels stay on the
ground and roll without slipping. The ground must then supply, at each wheel's contact
point, a normal force ``N_i`` and a friction force ``(f_i^x, f_i^y)``; the model holds only
while every ``N_i >= 0`` (else the wheel lifts) and ``|f_i| <= mu N_i`` (else it slips).
This module computes those forces from the state, the wheel torques and the
quasi-velocity derivative ``xi_dot = (v', omega', rho'')`` by Newton-Euler on the rigid
model (derivation: docs/contact.md, equations C1-C7, repeated in :func:`contact_forces`).

The hot functions take the flat parameter array ``pa`` of
:meth:`wipservo.params.WIPParams.as_array` and plain floats and return tuples (no
allocation, no library calls: ``sqrt`` only), so that numba compiles them unchanged, as
the functions of :mod:`wipservo.dynamics.wip`. Signs follow equations.md 0: heading frame
e1 forward, e2 left (the axle, +W/2 is the left wheel), e3 up; rho > 0 leans forward,
omega > 0 turns left (CCW).

Assumptions: flat level ground, no push on the body (a push or a slope changes the forces
the ground supplies; the slope and push options of the plant are not included).
"""

from __future__ import annotations

import math

import numpy as np

from .._jitable import jitable
from ..params.robot import (
    P_BETA,
    P_BG,
    P_BM,
    P_G,
    P_IRHO,
    P_IX,
    P_IZ,
    P_JW,
    P_L,
    P_MB,
    P_MW,
    P_R,
    P_W,
)
from .trig import sincos

__all__ = ["contact_forces", "normal_forces", "friction_ratios", "contact_check",
           "xi_dot_exact", "contact_forces_state", "CONTACT_OK", "CONTACT_LIFT_LEFT",
           "CONTACT_LIFT_RIGHT", "CONTACT_SLIP_LEFT", "CONTACT_SLIP_RIGHT"]

#: codes of :func:`contact_check`
CONTACT_OK, CONTACT_LIFT_LEFT, CONTACT_LIFT_RIGHT, CONTACT_SLIP_LEFT, CONTACT_SLIP_RIGHT = (
    0, 1, 2, 3, 4)


@jitable(inline=True)
def _normal_forces(pa: np.ndarray, rho: float, v: float, omega: float, rhodot: float,
                   omegadot: float, rhoddot: float) -> tuple[float, float, float, float]:
    """(N_l, N_r, N_l + N_r, F_y) [N] of :func:`contact_forces` (C1-C4): all the
    wheel-lift check needs."""
    mb, mw, L, R, W = pa[P_MB], pa[P_MW], pa[P_L], pa[P_R], pa[P_W]
    jw, g = pa[P_JW], pa[P_G]
    s, c = sincos(rho)
    # (C1)
    a2 = v * omega + 2.0 * L * c * rhodot * omega + L * s * omegadot
    a3 = -L * (s * rhoddot + c * rhodot * rhodot)
    # (C2), (C3)
    n_sum = (mb + 2.0 * mw) * g + mb * a3
    f_y = mb * a2 + 2.0 * mw * v * omega
    # (C4)
    moment = ((pa[P_IZ] - pa[P_IX]) * ((c * c - s * s) * rhodot * omega + s * c * omegadot)
              - pa[P_IRHO] * rhodot * omega - mb * L * c * a2 - 2.0 * jw * v * omega / R
              - R * f_y)
    n_diff = 2.0 * moment / W
    return 0.5 * (n_sum + n_diff), 0.5 * (n_sum - n_diff), n_sum, f_y


@jitable
def contact_forces(
    pa: np.ndarray, rho: float, v: float, omega: float, rhodot: float,
    tau_l: float, tau_r: float, vdot: float, omegadot: float, rhoddot: float,
) -> tuple[float, float, float, float, float, float]:
    """Ground forces each wheel needs to stay on the ground and roll without slip.

    Newton-Euler on the rigid model (body, two wheels) in the heading frame (e1 forward,
    e2 left, e3 up), s = sin rho, c = cos rho, theta_i' = (v -+ W omega / 2) / R the
    wheels' spin rates (left -, right +), theta_i'' likewise from (v', omega'):

    (C1) body CoM acceleration (CoM at L (s e1 + c e3) from the axle midpoint A)::

        a_1 = v' + L c rho'' - L s (rho'^2 + omega^2)
        a_2 = v omega + 2 L c rho' omega + L s omega'
        a_3 = -L (s rho'' + c rho'^2)

    (C2) vertical force balance: ``N_l + N_r = (M_b + 2 M_w) g + M_b a_3``.

    (C3) lateral force balance (the wheel centres accelerate by v omega e2 on average):
    ``F_y = f_l^y + f_r^y = M_b a_2 + 2 M_w v omega``.

    (C4) roll (e1) moment balance about A, sum over bodies of dH_G/dt + r_G/A x m a_G;
    the ground forces act at +-W/2 e2 - R e3, the wheels' spin momenta J_w theta_i' e2
    turn with the heading (gyroscopic moment -J_w theta_i' omega e1), the body's momentum
    has the roll component (I_z - I_x) s c omega::

        (W/2)(N_l - N_r) + R F_y = (I_z - I_x)[(c^2 - s^2) rho' omega + s c omega']
                                   - I_rho rho' omega - M_b L c a_2 - 2 J_w v omega / R

    (C5) each wheel's spin (e2) balance about its centre, the motor torque
    m_i = beta tau_i - b_m (theta_i' - rho') and the ground damping -b_g theta_i'
    acting on the wheel: ``f_i^x = (m_i - b_g theta_i' - J_w theta_i'') / R``.

    (C6) the rigid model fixes only the sum F_y of the lateral forces (both act along
    the same line); it is split in proportion to the normal forces,
    ``f_i^y = F_y N_i / (N_l + N_r)`` (equal lateral friction demand on both wheels).

    Parameters
    ----------
    pa : ndarray
        Flat parameter array (``WIPParams.as_array()``).
    rho, v, omega, rhodot : float
        Pitch [rad], forward speed [m/s], yaw rate [rad/s], pitch rate [rad/s].
    tau_l, tau_r : float
        Wheel motor commands as applied to the plant over the step (after saturation and
        motor lag) [N m when motor_gain = 1].
    vdot, omegadot, rhoddot : float
        The quasi-velocity derivative xi_dot [m/s^2, rad/s^2, rad/s^2] (the dynamics'
        exact one, :func:`xi_dot_exact`, or a finite difference over the plant step).

    Returns
    -------
    n_l, n_r, fx_l, fx_r, fy_l, fy_r : float
        Normal forces (up > 0) and the longitudinal (forward > 0) and lateral (left > 0)
        friction forces the ground applies to the left and right wheel [N].
    """
    n_l, n_r, n_sum, f_y = _normal_forces(pa, rho, v, omega, rhodot, omegadot, rhoddot)
    R, W, jw = pa[P_R], pa[P_W], pa[P_JW]
    # (C5)
    inv_r = 1.0 / R
    dl = (v - 0.5 * W * omega) * inv_r
    dr = (v + 0.5 * W * omega) * inv_r
    ddl = (vdot - 0.5 * W * omegadot) * inv_r
    ddr = (vdot + 0.5 * W * omegadot) * inv_r
    beta, bm, bg = pa[P_BETA], pa[P_BM], pa[P_BG]
    fx_l = (beta * tau_l - bm * (dl - rhodot) - bg * dl - jw * ddl) * inv_r
    fx_r = (beta * tau_r - bm * (dr - rhodot) - bg * dr - jw * ddr) * inv_r
    # (C6)
    share = 0.5 if n_sum == 0.0 else n_l / n_sum
    fy_l = f_y * share
    fy_r = f_y - fy_l
    return n_l, n_r, fx_l, fx_r, fy_l, fy_r


def normal_forces(
    pa: np.ndarray, rho: float, v: float, omega: float, rhodot: float,
    vdot: float, omegadot: float, rhoddot: float,
) -> tuple[float, float]:
    """(N_l, N_r) [N] of :func:`contact_forces` (equations C1, C2, C4; no torques needed)."""
    n_l, n_r, _, _, _, _ = contact_forces(pa, rho, v, omega, rhodot, 0.0, 0.0, vdot,
                                          omegadot, rhoddot)
    return n_l, n_r


@jitable
def friction_ratios(n_l: float, n_r: float, fx_l: float, fx_r: float, fy_l: float,
                    fy_r: float) -> tuple[float, float]:
    """(C7) The friction coefficient each wheel needs, sqrt(f_x^2 + f_y^2) / N (inf when
    N <= 0: no friction holds a wheel that does not press on the ground)."""
    big = math.inf
    q_l = math.sqrt(fx_l * fx_l + fy_l * fy_l) / n_l if n_l > 0.0 else big
    q_r = math.sqrt(fx_r * fx_r + fy_r * fy_r) / n_r if n_r > 0.0 else big
    return q_l, q_r


@jitable
def contact_check(
    pa: np.ndarray, rho: float, v: float, omega: float, rhodot: float,
    tau_l: float, tau_r: float, vdot: float, omegadot: float, rhoddot: float,
    mu: float,
) -> tuple[int, float, float, float, float]:
    """Whether the rigid model still holds: (code, N_l, N_r, ratio_l, ratio_r).

    ``code`` is :data:`CONTACT_OK`, :data:`CONTACT_LIFT_LEFT` / ``_RIGHT`` (that wheel's
    N < 0: it would lift; the left one is reported first) or :data:`CONTACT_SLIP_LEFT` /
    ``_RIGHT`` (its friction ratio exceeds ``mu``). ``mu <= 0`` or ``inf`` checks lift
    only (no slip check); the friction ratios are then NaN while both wheels press on
    the ground (the normal forces alone decide, and the friction part is not computed).
    """
    if not 0.0 < mu < math.inf:  # the lift check alone: the normal forces suffice
        n_l, n_r, _, _ = _normal_forces(pa, rho, v, omega, rhodot, omegadot, rhoddot)
        if n_l >= 0.0 and n_r >= 0.0:
            return CONTACT_OK, n_l, n_r, math.nan, math.nan
    n_l, n_r, fx_l, fx_r, fy_l, fy_r = contact_forces(pa, rho, v, omega, rhodot, tau_l,
                                                      tau_r, vdot, omegadot, rhoddot)
    q_l, q_r = friction_ratios(n_l, n_r, fx_l, fx_r, fy_l, fy_r)
    code = CONTACT_OK
    if n_l < 0.0:
        code = CONTACT_LIFT_LEFT
    elif n_r < 0.0:
        code = CONTACT_LIFT_RIGHT
    elif 0.0 < mu < math.inf:
        if q_l > mu:
            code = CONTACT_SLIP_LEFT
        elif q_r > mu:
            code = CONTACT_SLIP_RIGHT
    return code, n_l, n_r, q_l, q_r


# --------------------------------------------------------------------------- Python helpers
def xi_dot_exact(pa: np.ndarray, s: np.ndarray, tau_l: float, tau_r: float
                 ) -> tuple[float, float, float]:
    """xi_dot = (v', omega', rho'') of the analytic dynamics (:func:`wip.xi_accel`) at
    the 9-state ``s`` with the wheel commands held (flat ground, no push)."""
    from .wip import xi_accel

    return xi_accel(pa, float(s[3]), float(s[4]), float(s[5]), float(s[6]), float(tau_l),
                    float(tau_r))


def contact_forces_state(pa: np.ndarray, s: np.ndarray, tau_l: float, tau_r: float,
                         xi_dot: tuple[float, float, float] | None = None) -> dict[str, float]:
    """:func:`contact_forces` and the friction ratios at a 9-state, as a dict.

    ``xi_dot`` defaults to the analytic dynamics' (:func:`xi_dot_exact`). Keys ``n_l``,
    ``n_r``, ``fx_l``, ``fx_r``, ``fy_l``, ``fy_r`` [N], ``ratio_l``, ``ratio_r`` [-].
    """
    xd = xi_dot_exact(pa, s, tau_l, tau_r) if xi_dot is None else xi_dot
    f = contact_forces(pa, float(s[3]), float(s[4]), float(s[5]), float(s[6]), float(tau_l),
                       float(tau_r), float(xd[0]), float(xd[1]), float(xd[2]))
    q = friction_ratios(*f)
    keys = ("n_l", "n_r", "fx_l", "fx_r", "fy_l", "fy_r")
    return {**dict(zip(keys, f, strict=True)), "ratio_l": q[0], "ratio_r": q[1]}
