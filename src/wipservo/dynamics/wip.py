"""Nonlinear WIP dynamics (equations.md 1.4-1.7).

The hot functions take the flat parameter array ``pa`` of
:meth:`wipservo.params.WIPParams.as_array` and plain floats, use only IEEE arithmetic
and the branch-free :func:`wipservo.dynamics.trig.sincos` (no library calls) and return
tuples, so that the performance layer can compile exactly these functions with numba
(also inlined into a loop over robots, which LLVM vectorizes). Signs follow
equations.md 0: rho > 0 leans forward, omega is CCW, wheel angles are measured from the
non-pitching frame b.
"""

from __future__ import annotations

import numpy as np

from .._jitable import jitable
from ..params.robot import (
    P_BETA,
    P_BG,
    P_BM,
    P_G,
    P_IA,
    P_IP,
    P_IPSI0,
    P_L,
    P_MB,
    P_MX,
    P_R,
    P_W,
    WIPParams,
)
from .trig import sincos

__all__ = [
    "wheel_rates", "body_rates", "generalized_forces", "xi_accel", "xi_mass_matrix",
    "xi_bias", "yaw_inertia", "energy", "applied_power", "dissipated_power", "torque_free_row",
    "eom_q", "xi_jacobian", "xi_bias_sc", "xi_accel_sc", "xi_solve_sc", "torque_free_row_sc",
]


def wheel_rates(pa: np.ndarray, v: float, omega: float) -> tuple[float, float]:
    """Wheel rates (dtheta_lw, dtheta_rw) [rad/s] from (v, omega) (no slip, equations.md 0)."""
    R, W = pa[P_R], pa[P_W]
    return (v - 0.5 * W * omega) / R, (v + 0.5 * W * omega) / R


def body_rates(pa: np.ndarray, dth_l: float, dth_r: float) -> tuple[float, float]:
    """(v, omega) from the wheel rates: v = R(l+r)/2, omega = R(r-l)/W (paper (5), CCW (6))."""
    R, W = pa[P_R], pa[P_W]
    return 0.5 * R * (dth_l + dth_r), R * (dth_r - dth_l) / W


@jitable
def generalized_forces(
    pa: np.ndarray, v: float, omega: float, rhodot: float, tau_l: float, tau_r: float
) -> tuple[float, float, float]:
    """Input and friction forces Q_xi u plus damping on the xi equations (1.4, 1.7).

    Returns the generalized forces on (v, omega, rho). The motor torque and motor damping
    act between wheel and body (reaction on the pitch row); ground damping acts between
    wheel and ground (no reaction on the body).
    """
    R, W, beta, bg, bm = pa[P_R], pa[P_W], pa[P_BETA], pa[P_BG], pa[P_BM]
    # times 1/R rather than / R: 1/R depends on the parameters only, so a loop over
    # robots hoists it and the per-robot work has no division here
    inv_r = 1.0 / R
    dl = (v - 0.5 * W * omega) * inv_r
    dr = (v + 0.5 * W * omega) * inv_r
    # motor: beta tau minus viscous friction on the motor angle phi = theta - rho
    ml = beta * tau_l - bm * (dl - rhodot)
    mr = beta * tau_r - bm * (dr - rhodot)
    gl = -bg * dl
    gr = -bg * dr
    f_v = (ml + mr + gl + gr) * inv_r
    f_w = 0.5 * W * (mr + gr - ml - gl) * inv_r
    f_rho = -(ml + mr)
    return f_v, f_w, f_rho


@jitable
def xi_bias(
    pa: np.ndarray, rho: float, v: float, omega: float, rhodot: float
) -> tuple[float, float, float]:
    """C_xi + G_xi of equations.md 1.4 (Coriolis, centrifugal and gravity), no damping."""
    s, c = sincos(rho)
    return xi_bias_sc(pa, s, c, v, omega, rhodot)


@jitable
def xi_bias_sc(
    pa: np.ndarray, s: float, c: float, v: float, omega: float, rhodot: float
) -> tuple[float, float, float]:
    """:func:`xi_bias` given (s, c) = sincos(rho) (one reduction shared by the callers)."""
    mbl = pa[P_MB] * pa[P_L]
    ia = pa[P_IA]
    c_v = -mbl * s * (rhodot * rhodot + omega * omega)
    c_w = omega * s * (2.0 * ia * c * rhodot + mbl * v)
    c_rho = -ia * s * c * omega * omega - mbl * pa[P_G] * s
    return c_v, c_w, c_rho


@jitable
def yaw_inertia(pa: np.ndarray, rho: float) -> float:
    """I_psi(rho) = I_psi0 + I_a sin^2 rho [kg m^2] (equations.md 1.2)."""
    s = sincos(rho)[0]
    return pa[P_IPSI0] + pa[P_IA] * s * s


@jitable
def xi_accel(
    pa: np.ndarray, rho: float, v: float, omega: float, rhodot: float,
    tau_l: float, tau_r: float,
) -> tuple[float, float, float]:
    """Accelerations (dv/dt, domega/dt, d2rho/dt2) of the xi-form (equations.md 1.4, 1.7).

    Solves H_xi(rho) xi_dot = Q_xi u - C_xi - G_xi with the analytic inverse of its block
    structure: a 2x2 (v, rho) block and the decoupled yaw row.

    Parameters
    ----------
    pa : ndarray
        Flat parameter array (``WIPParams.as_array()``).
    rho, v, omega, rhodot : float
        Pitch [rad], forward speed [m/s], yaw rate [rad/s], pitch rate [rad/s].
    tau_l, tau_r : float
        Left and right wheel motor commands [N m when motor_gain = 1].
    """
    s, c = sincos(rho)
    return xi_accel_sc(pa, s, c, v, omega, rhodot, tau_l, tau_r)


@jitable
def xi_accel_sc(
    pa: np.ndarray, s: float, c: float, v: float, omega: float, rhodot: float,
    tau_l: float, tau_r: float,
) -> tuple[float, float, float]:
    """:func:`xi_accel` given (s, c) = sincos(rho)."""
    f_v, f_w, f_rho = generalized_forces(pa, v, omega, rhodot, tau_l, tau_r)
    c_v, c_w, c_rho = xi_bias_sc(pa, s, c, v, omega, rhodot)
    return xi_solve_sc(pa, s, c, f_v - c_v, f_w - c_w, f_rho - c_rho)


@jitable(inline=True)
def xi_solve_sc(pa: np.ndarray, s: float, c: float, r1: float, r2: float, r3: float
                ) -> tuple[float, float, float]:
    """xi_dot = H_xi(rho)^-1 (r1, r2, r3) (equations.md 1.4; the right-hand side
    ``Q_xi u - C_xi - G_xi`` plus any external generalized forces), (s, c) = sincos(rho):
    the (v, rho) block with one division, the yaw row with another."""
    m12 = pa[P_MB] * pa[P_L] * c
    mx, ip = pa[P_MX], pa[P_IP]
    inv_det = 1.0 / (mx * ip - m12 * m12)  # one division for the 2x2 block
    vdot = (ip * r1 - m12 * r3) * inv_det
    rhoddot = (mx * r3 - m12 * r1) * inv_det
    wdot = r2 / (pa[P_IPSI0] + pa[P_IA] * s * s)  # yaw_inertia(pa, rho)
    return vdot, wdot, rhoddot


def xi_mass_matrix(pa: np.ndarray, rho: float) -> np.ndarray:
    """H_xi(rho) of equations.md 1.4 as a (3, 3) array."""
    m12 = pa[P_MB] * pa[P_L] * sincos(rho)[1]
    return np.array([[pa[P_MX], 0.0, m12], [0.0, yaw_inertia(pa, rho), 0.0],
                     [m12, 0.0, pa[P_IP]]])


def energy(pa: np.ndarray, rho: float, v: float, omega: float, rhodot: float) -> float:
    """Total mechanical energy T + V [J], V = M_b g L cos rho (equations.md 1.3)."""
    c = sincos(rho)[1]
    m12 = pa[P_MB] * pa[P_L] * c
    t = 0.5 * (pa[P_MX] * v * v + yaw_inertia(pa, rho) * omega * omega
               + pa[P_IP] * rhodot * rhodot) + m12 * v * rhodot
    return t + pa[P_MB] * pa[P_G] * pa[P_L] * c


def applied_power(
    pa: np.ndarray, v: float, omega: float, rhodot: float, tau_l: float, tau_r: float
) -> float:
    """Power delivered by the motors, beta tau_i times the motor rate (theta_i - rho)' [W]."""
    dl, dr = wheel_rates(pa, v, omega)
    return pa[P_BETA] * (tau_l * (dl - rhodot) + tau_r * (dr - rhodot))


def dissipated_power(pa: np.ndarray, v: float, omega: float, rhodot: float) -> float:
    """Power lost to motor and ground viscous friction (>= 0) [W]."""
    dl, dr = wheel_rates(pa, v, omega)
    bm, bg = pa[P_BM], pa[P_BG]
    return bm * ((dl - rhodot) ** 2 + (dr - rhodot) ** 2) + bg * (dl * dl + dr * dr)


@jitable
def torque_free_row(
    pa: np.ndarray, rho: float, v: float, omega: float, rhodot: float
) -> tuple[float, float, float, float]:
    """The unactuated equation h21 v' + h22 rho'' + c_u + g_u = 0 (equations.md 1.6).

    Pitch row plus R times the forward row: angular momentum about the contact line.
    Motor torque and motor damping cancel; ground damping stays in ``c_u``.

    Returns
    -------
    h21, h22, c_u, g_u : float
    """
    s, c = sincos(rho)
    return torque_free_row_sc(pa, s, c, v, omega, rhodot)


@jitable
def torque_free_row_sc(
    pa: np.ndarray, s: float, c: float, v: float, omega: float, rhodot: float
) -> tuple[float, float, float, float]:
    """:func:`torque_free_row` given (s, c) = sincos(rho)."""
    mbl = pa[P_MB] * pa[P_L]
    R, ia = pa[P_R], pa[P_IA]
    h21 = mbl * c + R * pa[P_MX]
    h22 = pa[P_IP] + mbl * R * c
    c_u = -mbl * R * s * (rhodot * rhodot + omega * omega) - ia * s * c * omega * omega
    c_u += 2.0 * pa[P_BG] * v / R
    g_u = -mbl * pa[P_G] * s
    return h21, h22, c_u, g_u


def xi_jacobian(p: WIPParams) -> np.ndarray:
    """Constant J with xi = J qdot, q = [theta_lw, theta_rw, rho] (equations.md 1.5)."""
    R, W = p.wheel_radius, p.track_width
    return np.array([[R / 2, R / 2, 0.0], [-R / W, R / W, 0.0], [0.0, 0.0, 1.0]])


def eom_q(
    p: WIPParams, q: np.ndarray, qdot: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The paper's eq. (2) terms H(q), C(qdot, q), G(q), Q at q = [theta_lw, theta_rw, rho].

    ``H q'' + C + G = Q u`` with u = [tau_lw, tau_rw] (equations.md 1.5, signs of
    section 0: G3 = -M_b g L sin rho and Q = beta [[1, 0], [0, 1], [-1, -1]]). C holds the
    Coriolis/centrifugal terms and the optional damping of 1.7 (the paper: "C contains
    damping terms").
    """
    pa = p.as_array()
    J = xi_jacobian(p)
    rho = float(q[2])
    v, omega, rhodot = J @ np.asarray(qdot, dtype=float)
    H = J.T @ xi_mass_matrix(pa, rho) @ J
    c_v, c_w, c_rho = xi_bias(pa, rho, v, omega, rhodot)
    grav = -pa[P_MB] * pa[P_G] * pa[P_L] * sincos(rho)[0]
    # damping = generalized forces at zero input, moved to the left-hand side
    d_v, d_w, d_rho = generalized_forces(pa, v, omega, rhodot, 0.0, 0.0)
    C = J.T @ np.array([c_v - d_v, c_w - d_w, c_rho - grav - d_rho])
    G = np.array([0.0, 0.0, grav])
    Q = p.motor_gain * np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, -1.0]])
    return H, C, G, Q
