"""LQR balance-and-velocity controller on the linearized WIP (equations.md 4).

The design solves the continuous algebraic Riccati equation on the paper's eq. (4)
model (:func:`wipservo.dynamics.linearize`), or, as an option, the discrete one on its
zero-order-hold discretization at the controller period. The control law is

    u = [tau_rw, tau_lw] = -K (X - X_ref),
    X = [theta_rw, dtheta_rw, theta_lw, dtheta_lw, rho, drho]

followed by saturation at ``torque_limit``. The reference X_ref comes from (v_d, omega_d)
through one of the variants of equations.md 4.2:

``"integrated"`` (A, default)
    wheel-angle references integrated from the commanded wheel rates; zero steady-state
    velocity error for constant commands, also under (modelled or not) friction.
``"velocity"`` (B)
    wheel-angle references equal to the measured angles (no position error).
``"literal"`` (C)
    the paper's (7)/(9) literally, theta_rw,ref = -theta_lw and theta_lw,ref = -theta_rw,
    which regulates the forward displacement to zero.

The per-step law is the pure function :func:`lqr_law` on floats and a gain array, so a
performance pass can compile it with numba; :class:`LQRController` is a thin stateful
wrapper that holds the integrated references.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from .._jitable import jitable
from ..dynamics.linear import linearize
from ..dynamics.state import S_OMEGA, S_RHO, S_RHODOT, S_THL, S_THR, S_V
from ..errors import InputError
from ..params._validate import check_real
from ..params.robot import P_R, P_W, WIPParams
from .base import ControlOutput

__all__ = [
    "Q_DEFAULT", "R_DEFAULT", "Q_MILD", "R_MILD", "REFERENCE_VARIANTS", "lqr_gains",
    "zoh_discretize", "lqr_law", "lqr_reference_rates", "LQRController",
]

#: Bryson's-rule weights of equations.md 4.3 (state order of eq. (4)).
Q_DEFAULT = np.diag([1.0, 1.0, 1.0, 1.0, 400.0, 4.0])
R_DEFAULT = np.diag([1.0 / 400.0, 1.0 / 400.0])
#: The "mild/typical" alternative of equations.md 4.3.
Q_MILD = np.eye(6)
R_MILD = np.eye(2)

#: Reference variants of equations.md 4.2: (A), (B), (C).
REFERENCE_VARIANTS = ("integrated", "velocity", "literal")

_REF_INTEGRATED, _REF_VELOCITY, _REF_LITERAL = 0, 1, 2


# --------------------------------------------------------------------------- design
def _as_matrix(name: str, M: object, shape: tuple[int, int]) -> np.ndarray:
    try:
        arr = np.array(M, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"lqr_gains: {name} is not a real matrix ({exc})") from None
    if arr.ndim == 0 and shape == (1, 1):
        arr = arr.reshape(1, 1)
    if arr.shape != shape:
        raise InputError(f"lqr_gains: {name} has shape {arr.shape}, expected {shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"lqr_gains: {name} contains non-finite entries")
    return arr


def _check_weight(name: str, M: np.ndarray, *, definite: bool) -> None:
    scale = max(1.0, float(np.max(np.abs(M))))
    asym = float(np.max(np.abs(M - M.T)))
    if asym > 1e-10 * scale:
        raise InputError(
            f"lqr_gains: {name} must be symmetric (max |{name} - {name}^T| = {asym:.3g})"
        )
    lam_min = float(np.min(np.linalg.eigvalsh(0.5 * (M + M.T))))
    if definite and lam_min <= 1e-12 * scale:
        raise InputError(
            f"lqr_gains: {name} must be positive definite (smallest eigenvalue {lam_min:.3g})"
        )
    if not definite and lam_min < -1e-10 * scale:
        raise InputError(
            f"lqr_gains: {name} must be positive semidefinite (smallest eigenvalue "
            f"{lam_min:.3g})"
        )


def _check_stabilizable(A: np.ndarray, B: np.ndarray, discrete: bool) -> None:
    """PBH test: every non-decaying mode of A must be controllable through B."""
    n = A.shape[0]
    scale = max(1.0, float(np.linalg.norm(A)), float(np.linalg.norm(B)))
    for lam in np.linalg.eigvals(A):
        unstable = abs(lam) >= 1.0 - 1e-12 if discrete else lam.real >= -1e-12
        if not unstable:
            continue
        M = np.hstack([A - lam * np.eye(n), B])
        sv = np.linalg.svd(M, compute_uv=False)
        if sv[-1] <= 1e-9 * scale:
            raise InputError(
                f"lqr_gains: (A, B) is not stabilizable: the mode lambda = {lam:.6g} of A is "
                "not controllable through B"
            )


def zoh_discretize(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretization (Ad, Bd) = (e^{A dt}, int_0^dt e^{A s} ds B).

    Computed with one matrix exponential of the augmented matrix [[A, B], [0, 0]] dt.
    """
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A
    M[:n, n:] = B
    E = sla.expm(M * dt)
    return E[:n, :n], E[:n, n:]


def lqr_gains(
    A: np.ndarray,
    B: np.ndarray,
    Q: np.ndarray,
    R: np.ndarray,
    discrete_dt: float | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Infinite-horizon LQR gain for u = -K x.

    Parameters
    ----------
    A : ndarray, shape (n, n)
        Continuous-time system matrix.
    B : ndarray, shape (n, m)
        Continuous-time input matrix.
    Q : ndarray, shape (n, n)
        State weight, symmetric positive semidefinite.
    R : ndarray, shape (m, m)
        Input weight, symmetric positive definite.
    discrete_dt : float, optional
        If given, design for a sampled controller of this period: discretize (A, B) with a
        zero-order hold (:func:`zoh_discretize`) and solve the discrete Riccati equation
        (the weights are used as given, per sample).

    Returns
    -------
    K : ndarray, shape (m, n)
        Gain, u = -K x.
    X : ndarray, shape (n, n)
        Stabilizing Riccati solution (CARE, or DARE when ``discrete_dt`` is given).
    eigs : ndarray, shape (n,)
        Closed-loop eigenvalues: of A - B K (continuous, all with negative real part) or of
        Ad - Bd K (discrete, all inside the unit circle).

    Raises
    ------
    ValueError
        On wrong shapes or non-finite entries, a non-symmetric or indefinite ``Q``, an ``R``
        that is not positive definite, a non-stabilizable ``(A, B)``, a bad ``discrete_dt``,
        or when the Riccati solver finds no stabilizing solution (e.g. ``(Q, A)`` not
        detectable).
    """
    A = np.array(A, dtype=float)
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise InputError(f"lqr_gains: A has shape {A.shape}, expected a square matrix")
    n = A.shape[0]
    A = _as_matrix("A", A, (n, n))
    B = np.array(B, dtype=float)
    if B.ndim == 1:
        B = B.reshape(n, 1) if B.shape[0] == n else B
    if B.ndim != 2 or B.shape[0] != n:
        raise InputError(f"lqr_gains: B has shape {B.shape}, expected ({n}, m)")
    m = B.shape[1]
    B = _as_matrix("B", B, (n, m))
    Q = _as_matrix("Q", Q, (n, n))
    R = _as_matrix("R", R, (m, m))
    _check_weight("Q", Q, definite=False)
    _check_weight("R", R, definite=True)
    if discrete_dt is not None:
        dt = check_real("lqr_gains", "discrete_dt", discrete_dt, low=0.0)
        Ad, Bd = zoh_discretize(A, B, dt)
        _check_stabilizable(Ad, Bd, discrete=True)
    else:
        _check_stabilizable(A, B, discrete=False)
    try:
        if discrete_dt is None:
            X = sla.solve_continuous_are(A, B, Q, R)
            K = np.linalg.solve(R, B.T @ X)
            eigs = np.linalg.eigvals(A - B @ K)
            ok = bool(np.all(eigs.real < 0.0))
        else:
            X = sla.solve_discrete_are(Ad, Bd, Q, R)
            K = np.linalg.solve(R + Bd.T @ X @ Bd, Bd.T @ X @ Ad)
            eigs = np.linalg.eigvals(Ad - Bd @ K)
            ok = bool(np.all(np.abs(eigs) < 1.0))
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise InputError(
            f"lqr_gains: no stabilizing Riccati solution for (A, B, Q, R): {exc}"
        ) from None
    if not ok or not np.all(np.isfinite(K)):
        raise InputError(
            "lqr_gains: the Riccati solution is not stabilizing; check that (Q, A) is "
            "detectable (Q must weight every unstable mode)"
        )
    X = 0.5 * (X + X.T)
    return K, X, eigs


# --------------------------------------------------------------------------- per-step law
@jitable
def lqr_reference_rates(pa: np.ndarray, v_d: float, omega_d: float) -> tuple[float, float]:
    """Commanded wheel rates (dtheta_rw,d, dtheta_lw,d) of equations.md 4.2 (CCW omega)."""
    R, W = pa[P_R], pa[P_W]
    return (v_d + 0.5 * omega_d * W) / R, (v_d - 0.5 * omega_d * W) / R


@jitable(inline=True)
def lqr_law(
    K: np.ndarray,
    th_r: float, dth_r: float, th_l: float, dth_l: float, rho: float, rhodot: float,
    th_r_ref: float, dth_r_ref: float, th_l_ref: float, dth_l_ref: float,
    tau_max: float,
) -> tuple[float, float, float, float]:
    """One evaluation of u = -K (X - X_ref) with saturation.

    Parameters
    ----------
    K : ndarray, shape (2, 6), or a tuple of two 6-tuples
        Gain for the eq. (4) state order, rows [tau_rw, tau_lw].
    th_r, dth_r, th_l, dth_l, rho, rhodot : float
        Measured state X.
    th_r_ref, dth_r_ref, th_l_ref, dth_l_ref : float
        Reference wheel angles and rates (the reference pitch and pitch rate are 0).
    tau_max : float
        Torque limit per wheel [N m].

    Returns
    -------
    tau_l, tau_r : float
        Saturated left and right torques (note: the output order is left, right).
    raw_l, raw_r : float
        The unsaturated torques.
    """
    e0 = th_r - th_r_ref
    e1 = dth_r - dth_r_ref
    e2 = th_l - th_l_ref
    e3 = dth_l - dth_l_ref
    # K[r][c] (not K[r, c]): the law also takes K as a tuple of two 6-tuples, which
    # the SIMD batch kernel passes so that a loop over robots hoists the gains
    k0, k1 = K[0], K[1]
    raw_r = -(k0[0] * e0 + k0[1] * e1 + k0[2] * e2 + k0[3] * e3
              + k0[4] * rho + k0[5] * rhodot)
    raw_l = -(k1[0] * e0 + k1[1] * e1 + k1[2] * e2 + k1[3] * e3
              + k1[4] * rho + k1[5] * rhodot)
    tau_r = min(max(raw_r, -tau_max), tau_max)
    tau_l = min(max(raw_l, -tau_max), tau_max)
    return tau_l, tau_r, raw_l, raw_r


# --------------------------------------------------------------------------- controller
class LQRController:
    """LQR balance-and-velocity controller (implements ``BalanceController``).

    Parameters
    ----------
    params : WIPParams
        Model used for the design (its damping terms enter the linearization).
    Q, R : array_like, optional
        Weights; default :data:`Q_DEFAULT`, :data:`R_DEFAULT` (equations.md 4.3).
    reference : {"integrated", "velocity", "literal"}
        Reference variant (A), (B) or (C) of equations.md 4.2.
    discrete : bool
        Design with the DARE on the zero-order-hold model at period ``dt`` instead of the
        CARE.
    dt : float
        Controller period [s], used by the discrete design and as the integration step of
        the references before the first measured time difference is available.

    Notes
    -----
    ``info`` reports ``saturated`` (1.0 when either wheel torque was clipped),
    ``theta_r_ref``, ``theta_l_ref`` (wheel-angle references), ``tau_sum_raw`` (the
    unsaturated torque sum) and ``rho_d`` (always 0: the LQR regulates rho to zero).
    """

    def __init__(
        self,
        params: WIPParams,
        Q: np.ndarray | None = None,
        R: np.ndarray | None = None,
        reference: str = "integrated",
        discrete: bool = False,
        dt: float = 1e-3,
    ) -> None:
        if not isinstance(params, WIPParams):
            raise InputError(f"LQRController.params: expected WIPParams, got {type(params)}")
        if reference not in REFERENCE_VARIANTS:
            raise InputError(
                f"LQRController.reference = {reference!r}: allowed "
                f"{', '.join(REFERENCE_VARIANTS)}"
            )
        self.dt = check_real("LQRController", "dt", dt, low=0.0)
        self.params = params
        self.reference = reference
        self.discrete = bool(discrete)
        self.Q = np.array(Q_DEFAULT if Q is None else Q, dtype=float)
        self.R = np.array(R_DEFAULT if R is None else R, dtype=float)
        self.A, self.B = linearize(params)
        self.K, self.X, self.eigs = lqr_gains(
            self.A, self.B, self.Q, self.R, discrete_dt=self.dt if self.discrete else None
        )
        self._pa = params.as_array()
        self._tau_max = float(params.torque_limit)
        self._ref_code = REFERENCE_VARIANTS.index(reference)
        self.reset()

    def reset(self) -> None:
        """Forget the integrated references (re-anchored at the next call)."""
        self._t_prev: float | None = None
        self._th_r_ref = 0.0
        self._th_l_ref = 0.0
        self._dth_r_prev = 0.0
        self._dth_l_prev = 0.0

    def __call__(self, t: float, state: np.ndarray, v_d: float, omega_d: float) -> ControlOutput:
        """Torques for the measured 9-state and the command (v_d [m/s], omega_d [rad/s])."""
        pa = self._pa
        R, W = pa[P_R], pa[P_W]
        v, omega = state[S_V], state[S_OMEGA]
        th_l, th_r = state[S_THL], state[S_THR]
        dth_r = (v + 0.5 * W * omega) / R
        dth_l = (v - 0.5 * W * omega) / R
        dth_r_ref, dth_l_ref = lqr_reference_rates(pa, v_d, omega_d)
        code = self._ref_code
        if code == _REF_INTEGRATED:
            if self._t_prev is None:
                self._th_r_ref, self._th_l_ref = th_r, th_l
            else:
                h = t - self._t_prev
                # the command held over the last period (zero-order hold)
                self._th_r_ref += self._dth_r_prev * h
                self._th_l_ref += self._dth_l_prev * h
            th_r_ref, th_l_ref = self._th_r_ref, self._th_l_ref
        elif code == _REF_VELOCITY:
            th_r_ref, th_l_ref = th_r, th_l
        else:  # literal (7)/(9)
            th_r_ref, th_l_ref = -th_l, -th_r
        self._t_prev = t
        self._dth_r_prev, self._dth_l_prev = dth_r_ref, dth_l_ref
        tau_l, tau_r, raw_l, raw_r = lqr_law(
            self.K, th_r, dth_r, th_l, dth_l, state[S_RHO], state[S_RHODOT],
            th_r_ref, dth_r_ref, th_l_ref, dth_l_ref, self._tau_max,
        )
        sat = 1.0 if (tau_l != raw_l or tau_r != raw_r) else 0.0
        info = {
            "rho_d": 0.0, "saturated": sat, "theta_r_ref": th_r_ref, "theta_l_ref": th_l_ref,
            "tau_sum_raw": raw_l + raw_r,
        }
        return ControlOutput(tau_l, tau_r, info)

    @property
    def closed_loop_poles(self) -> np.ndarray:
        """Closed-loop eigenvalues of the design (s-plane, or z-plane when discrete)."""
        return self.eigs

    def __repr__(self) -> str:
        slow = float(np.max(self.eigs.real)) if not self.discrete else float(
            np.max(np.abs(self.eigs)))
        return (f"LQRController(reference={self.reference!r}, discrete={self.discrete}, "
                f"K_rho={self.K[0, 4]:.4g}, slowest={slow:.4g})")
