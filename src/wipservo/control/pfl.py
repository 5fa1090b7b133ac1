"""Partial-feedback-linearization balance-and-velocity controller (equations.md 3.2, 3.3).

The corrected controller of equations.md 3.2, in the quasi-velocities xi = [v, omega, rho_dot]:

1. pitch acceleration implied by a commanded forward acceleration u_v (torque-free row 1.6)
   rho''(u_v) = -(h21 u_v + c_u + g_u) / h22;
2. reduced actuated dynamics (paper (18));
3. balance term (corrected sign of the paper's (22)), regulating rho to a desired lean rho_d
   x''_bal = -(c_u + g_u - h22 (K1 rho' + K2 (rho - rho_d))) / h21,   u_v = a + x''_bal;
4. torques from the inverse of the input map (forward and yaw rows), then saturation.

Absent saturation and model error the closed loop is exactly

    rho'' = -K1 rho' - K2 (rho - rho_d) - (h21/h22) a,    omega' = alpha.

The outer loops (equations.md 3.3) use the stable lean-angle form
rho_d = sat(k_rho (v_d - v), +-rho_max), a = 0, and alpha = k_omega (omega_d - omega).
The "zero_input" mode sets a = alpha = rho_d = 0 (the paper's Fig. 2 experiment).

Friction (equations.md 1.7) in the model parameters is cancelled: its generalized forces
enter the forward and yaw rows and ground friction enters the torque-free row (c_u).

The per-step law is the pure function :func:`pfl_law` on floats and the flat parameter
array, so a performance pass can compile it with numba; :class:`PFLController` is a thin
wrapper.
"""

from __future__ import annotations

import math

import numpy as np

from .._jitable import jitable
from ..dynamics.state import S_OMEGA, S_RHO, S_RHODOT, S_V
from ..dynamics.trig import sincos
from ..dynamics.wip import generalized_forces, torque_free_row_sc, xi_bias_sc
from ..errors import InputError
from ..params._validate import check_real
from ..params.robot import P_BETA, P_IA, P_IP, P_IPSI0, P_L, P_MB, P_MX, P_R, P_W, WIPParams
from .base import ControlOutput

__all__ = [
    "PFL_MODES", "PFL_VARIANTS", "H21_MIN_FRACTION", "pfl_law", "pfl_outer_loop",
    "pfl_equivalent_kv", "pfl_stability_margins", "check_pfl_gains", "pfl_steady_state",
    "PFLController",
]

PFL_MODES = ("velocity", "zero_input")
PFL_VARIANTS = ("exact", "paper_literal")

#: Guard: |h21| and |h22| are kept at least this fraction of their upright values.
H21_MIN_FRACTION = 1e-3


@jitable
def _pfl_terms(
    pa: np.ndarray, rho: float, v: float, omega: float, rhodot: float, literal: bool
) -> tuple[float, float, float]:
    """(h21, h22, c_u + g_u) of the torque-free row used by the controller.

    ``literal`` gives the paper's heuristic row: H21 = M_b L cos rho, H22 = I_p and the
    pitch row's Coriolis and gravity terms (with the motor torque dropped).
    """
    s, c = sincos(rho)
    return _pfl_terms_sc(pa, s, c, v, omega, rhodot, literal)


@jitable
def _pfl_terms_sc(
    pa: np.ndarray, s: float, c: float, v: float, omega: float, rhodot: float, literal: bool
) -> tuple[float, float, float]:
    """:func:`_pfl_terms` given (s, c) = sincos(rho)."""
    if literal:
        c_rho = xi_bias_sc(pa, s, c, v, omega, rhodot)[2]
        return pa[P_MB] * pa[P_L] * c, pa[P_IP], c_rho
    h21, h22, c_u, g_u = torque_free_row_sc(pa, s, c, v, omega, rhodot)
    return h21, h22, c_u + g_u


@jitable(inline=True)
def pfl_law(
    pa: np.ndarray,
    rho: float, v: float, omega: float, rhodot: float,
    a: float, alpha: float, rho_d: float,
    K1: float, K2: float, literal: bool, tau_max: float,
) -> tuple[float, float, float, float, float, float, float]:
    """One evaluation of the PFL torque law (equations.md 3.2, steps 1-4).

    Parameters
    ----------
    pa : ndarray
        Flat model parameters (``WIPParams.as_array()``).
    rho, v, omega, rhodot : float
        Measured pitch [rad], forward speed [m/s], yaw rate [rad/s], pitch rate [rad/s].
    a, alpha : float
        Commanded forward acceleration on top of the balance term [m/s^2] and yaw
        acceleration [rad/s^2].
    rho_d : float
        Desired lean [rad] of the balance term.
    K1, K2 : float
        Pitch gains [1/s], [1/s^2].
    literal : bool
        Use the paper's heuristic torque-free row instead of the exact one (1.6).
    tau_max : float
        Torque limit per wheel [N m].

    Returns
    -------
    tau_l, tau_r : float
        Saturated left and right torques [N m].
    raw_l, raw_r : float
        Unsaturated torques.
    h21, h22 : float
        Torque-free-row coefficients used (after the guard).
    guard : float
        1.0 when |h21| or |h22| fell below ``H21_MIN_FRACTION`` of its upright value and
        was clamped (the torques stay finite), else 0.0.
    """
    mbl = pa[P_MB] * pa[P_L]
    R, W, beta = pa[P_R], pa[P_W], pa[P_BETA]
    s, c = sincos(rho)
    h21, h22, cg = _pfl_terms_sc(pa, s, c, v, omega, rhodot, literal)
    guard = 0.0
    if literal:
        h21_0, h22_0 = mbl, pa[P_IP]
    else:
        h21_0, h22_0 = mbl + R * pa[P_MX], pa[P_IP] + mbl * R
    h21_min = H21_MIN_FRACTION * h21_0
    h22_min = H21_MIN_FRACTION * h22_0
    if not abs(h21) >= h21_min:  # also catches NaN
        h21 = h21_min if h21 >= 0.0 else -h21_min
        guard = 1.0
    if not abs(h22) >= h22_min:
        h22 = h22_min if h22 >= 0.0 else -h22_min
        guard = 1.0
    # step 3: balance term and commanded forward acceleration
    x_bal = -(cg - h22 * (K1 * rhodot + K2 * (rho - rho_d))) / h21
    u_v = a + x_bal
    # step 1: pitch acceleration this implies through the torque-free row
    rho_dd = -(h21 * u_v + cg) / h22
    # step 4: torques from the forward and yaw rows, friction (model's) cancelled
    c_v, c_w, _c_rho = xi_bias_sc(pa, s, c, v, omega, rhodot)
    f_v0, f_w0, _f_rho0 = generalized_forces(pa, v, omega, rhodot, 0.0, 0.0)
    m12 = mbl * c
    f_tau = R / beta * (pa[P_MX] * u_v + m12 * rho_dd + c_v - f_v0)
    i_psi = pa[P_IPSI0] + pa[P_IA] * s * s  # yaw_inertia(pa, rho)
    d_tau = 2.0 * R / (beta * W) * (i_psi * alpha + c_w - f_w0)
    raw_l = 0.5 * (f_tau - d_tau)
    raw_r = 0.5 * (f_tau + d_tau)
    if not (math.isfinite(raw_l) and math.isfinite(raw_r)):
        raw_l, raw_r, guard = 0.0, 0.0, 1.0
    tau_l = min(max(raw_l, -tau_max), tau_max)
    tau_r = min(max(raw_r, -tau_max), tau_max)
    return tau_l, tau_r, raw_l, raw_r, h21, h22, guard


@jitable(inline=True)
def pfl_outer_loop(
    v: float, omega: float, v_d: float, omega_d: float,
    k_rho: float, rho_max: float, k_omega: float, zero_input: bool,
) -> tuple[float, float, float]:
    """Outer loops of equations.md 3.3: (a, alpha, rho_d).

    Velocity mode: a = 0, rho_d = sat(k_rho (v_d - v), +-rho_max) (lean forward to go
    faster) and alpha = k_omega (omega_d - omega). Zero-input mode: all three are 0.
    """
    if zero_input:
        return 0.0, 0.0, 0.0
    rho_d = k_rho * (v_d - v)
    rho_d = min(max(rho_d, -rho_max), rho_max)
    return 0.0, k_omega * (omega_d - omega), rho_d


def _upright_h(p: WIPParams) -> tuple[float, float]:
    mbl = p.body_mass * p.com_height
    return mbl + p.wheel_radius * p.m_x, p.I_p + mbl * p.wheel_radius


def pfl_equivalent_kv(p: WIPParams, K2: float, k_rho: float) -> float:
    """Equivalent velocity gain k_v = h22(0) K2 k_rho / h21(0) of equations.md 3.3 [1/s]."""
    h21_0, h22_0 = _upright_h(p)
    return h22_0 * K2 * k_rho / h21_0


def pfl_stability_margins(p: WIPParams, K1: float, K2: float, k_rho: float) -> dict[str, float]:
    """The Routh quantities of the linearized (e, rho, rho') loop (equations.md 3.3).

    Returns k_v, the upper bound K1 on k_v, and the margin
    (K1 - k_v) K2 - k_v M_b g L / h22(0) (stable iff k_v in (0, K1) and margin > 0).
    """
    _, h22_0 = _upright_h(p)
    kv = pfl_equivalent_kv(p, K2, k_rho)
    grav = p.body_mass * p.gravity * p.com_height / h22_0
    return {"k_v": kv, "k_v_max": K1, "routh_margin": (K1 - kv) * K2 - kv * grav,
            "gravity_term": grav}


def check_pfl_gains(
    p: WIPParams, K1: float, K2: float, k_rho: float, owner: str = "PFLController"
) -> tuple[float, float, float]:
    """Validate the PFL gains against the stability bounds of equations.md 3.3.

    Requires K1 > 0, K2 > 0, k_rho > 0 and, for k_v = h22(0) K2 k_rho / h21(0),
    0 < k_v < K1 and (K1 - k_v) K2 > k_v M_b g L / h22(0).

    Raises
    ------
    ValueError
        Naming the offending parameter, its value and the bound.
    """
    K1 = check_real(owner, "K1", K1, low=0.0)
    K2 = check_real(owner, "K2", K2, low=0.0)
    k_rho = check_real(owner, "k_rho", k_rho, low=0.0)
    m = pfl_stability_margins(p, K1, K2, k_rho)
    kv = m["k_v"]
    if kv >= K1:
        h21_0, h22_0 = _upright_h(p)
        raise InputError(
            f"{owner}.k_rho = {k_rho!r}: equivalent k_v = {kv:.4g} must be < K1 = {K1:g} "
            f"(k_rho < {K1 * h21_0 / (h22_0 * K2):.4g}, equations.md 3.3)"
        )
    if m["routh_margin"] <= 0.0:
        # largest k_v with (K1 - k_v) K2 > k_v g_term  ->  k_v < K1 K2 / (K2 + g_term)
        kv_max = K1 * K2 / (K2 + m["gravity_term"])
        h21_0, h22_0 = _upright_h(p)
        raise InputError(
            f"{owner}.k_rho = {k_rho!r}: unstable outer loop, equivalent k_v = {kv:.4g} "
            f"violates (K1 - k_v) K2 > k_v M_b g L / h22(0) (needs k_v < {kv_max:.4g}, "
            f"i.e. k_rho < {kv_max * h21_0 / (h22_0 * K2):.4g}, with K1 = {K1:g}, K2 = {K2:g})"
        )
    return K1, K2, k_rho


def pfl_steady_state(p: WIPParams, k_rho: float, v_d: float, omega_d: float = 0.0,
                     rho_max: float = 0.3) -> tuple[float, float]:
    """Steady state (v_ss, rho_ss) of the velocity-mode PFL for a constant command.

    With the model equal to the plant the closed loop is exact, so at a steady state
    rho = rho_d = sat(k_rho (v_d - v)), omega = omega_d, and the torque-free row (1.6)
    gives c_u + g_u = 0:

        2 b_g v / R = sin(rho) (M_b L R omega^2 + I_a cos(rho) omega^2 + M_b g L).

    Without ground friction rho_ss = 0 and v_ss = v_d (no steady-state error); with it the
    P outer loop leaves the error v_d - v_ss = rho_ss / k_rho (the documented steady-state
    error of equations.md 3.3). Solved by bisection on v in [0, v_d] (v_d >= 0 assumed
    by symmetry).
    """
    sgn = 1.0 if v_d >= 0.0 else -1.0
    vd = abs(v_d)
    mbl = p.body_mass * p.com_height
    R, bg, w2 = p.wheel_radius, p.ground_damping, omega_d * omega_d

    def resid(v: float) -> float:
        rho = min(max(k_rho * (vd - v), -rho_max), rho_max)
        return (math.sin(rho) * (mbl * R * w2 + p.I_a * math.cos(rho) * w2
                                 + mbl * p.gravity) - 2.0 * bg * v / R)

    lo, hi = 0.0, vd  # resid(lo) >= 0 >= resid(hi)
    if vd == 0.0 or bg == 0.0:
        return sgn * vd, 0.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if resid(mid) > 0.0:
            lo = mid
        else:
            hi = mid
    v = 0.5 * (lo + hi)
    return sgn * v, sgn * min(max(k_rho * (vd - v), -rho_max), rho_max)


class PFLController:
    """PFL balance-and-velocity controller (implements ``BalanceController``).

    Parameters
    ----------
    params : WIPParams
        Model used by the controller (its friction is cancelled).
    K1, K2 : float
        Pitch gains [1/s], [1/s^2]; default 10, 25 (poles -5, -5).
    k_rho : float
        Lean per unit velocity error [rad s/m]; 0.114 is k_v = 1, 0.34 is k_v = 3.
    rho_max : float
        Saturation of the desired lean [rad], in (0, pi/2).
    k_omega : float
        Yaw-rate gain [1/s], > 0.
    mode : {"velocity", "zero_input"}
        Track (v_d, omega_d), or apply a = alpha = 0 (the paper's Fig. 2).
    variant : {"exact", "paper_literal"}
        The exact torque-free row of equations.md 1.6 or the paper's heuristic one
        (H21 = M_b L cos rho, H22 = I_p), a sensitivity option.

    Raises
    ------
    ValueError
        When a gain is outside the stability bounds of equations.md 3.3 (the message names
        it), or on an unknown mode or variant.

    Notes
    -----
    ``info`` reports ``rho_d`` (desired lean), ``alpha`` (yaw acceleration command),
    ``h21`` and ``h22`` (torque-free-row coefficients used), ``h21_guard`` (1.0 when the
    near-singular guard was active), ``saturated`` (1.0 when a torque was clipped) and
    ``tau_sum_raw``.
    """

    def __init__(
        self,
        params: WIPParams,
        K1: float = 10.0,
        K2: float = 25.0,
        k_rho: float = 0.114,
        rho_max: float = 0.3,
        k_omega: float = 3.0,
        mode: str = "velocity",
        variant: str = "exact",
    ) -> None:
        if not isinstance(params, WIPParams):
            raise InputError(f"PFLController.params: expected WIPParams, got {type(params)}")
        if mode not in PFL_MODES:
            raise InputError(f"PFLController.mode = {mode!r}: allowed {', '.join(PFL_MODES)}")
        if variant not in PFL_VARIANTS:
            raise InputError(
                f"PFLController.variant = {variant!r}: allowed {', '.join(PFL_VARIANTS)}"
            )
        self.K1, self.K2, self.k_rho = check_pfl_gains(params, K1, K2, k_rho)
        self.rho_max = check_real("PFLController", "rho_max", rho_max, low=0.0,
                                  high=0.5 * math.pi, high_inclusive=False)
        self.k_omega = check_real("PFLController", "k_omega", k_omega, low=0.0)
        self.params = params
        self.mode = mode
        self.variant = variant
        self.k_v = pfl_equivalent_kv(params, self.K2, self.k_rho)
        self._pa = params.as_array()
        self._tau_max = float(params.torque_limit)
        self._zero = mode == "zero_input"
        self._literal = variant == "paper_literal"

    def reset(self) -> None:
        """Stateless; nothing to clear."""

    def __call__(self, t: float, state: np.ndarray, v_d: float, omega_d: float) -> ControlOutput:
        """Torques for the measured 9-state and the command (v_d [m/s], omega_d [rad/s])."""
        v, omega = state[S_V], state[S_OMEGA]
        a, alpha, rho_d = pfl_outer_loop(v, omega, v_d, omega_d, self.k_rho, self.rho_max,
                                         self.k_omega, self._zero)
        tau_l, tau_r, raw_l, raw_r, h21, h22, guard = pfl_law(
            self._pa, state[S_RHO], v, omega, state[S_RHODOT], a, alpha, rho_d,
            self.K1, self.K2, self._literal, self._tau_max,
        )
        sat = 1.0 if (tau_l != raw_l or tau_r != raw_r) else 0.0
        info = {"rho_d": rho_d, "alpha": alpha, "h21": h21, "h22": h22, "h21_guard": guard,
                "saturated": sat, "tau_sum_raw": raw_l + raw_r}
        return ControlOutput(tau_l, tau_r, info)

    def __repr__(self) -> str:
        return (f"PFLController(K1={self.K1:g}, K2={self.K2:g}, k_rho={self.k_rho:g} "
                f"(k_v={self.k_v:.3g}), mode={self.mode!r}, variant={self.variant!r})")

