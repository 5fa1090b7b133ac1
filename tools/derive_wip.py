"""Derive the WIP equations of motion with sympy and check ``wipservo.dynamics`` against them.

Development tool for equations.md 1.3-1.5 (and its Appendix A). The model is derived the
correct way for a nonholonomic system:

1. the unconstrained kinetic energy T of chassis and wheels is written in the full
   coordinates q_f = [x, y, psi, rho, theta_lw, theta_rw] (including the lateral velocity
   that the constraint forbids), and the Euler-Lagrange terms M(q_f) q_f'' + c(q_f, q_f') +
   dV/dq_f are formed;
2. they are projected onto the admissible velocities q_f' = S(q_f) nu, nu = [theta_lw',
   theta_rw', rho'] (rolling without slip), which removes the constraint forces:

       H = S^T M S,   C = S^T (M S' nu + c),   G = S^T dV/dq_f.

The "naive" shortcut (substitute v(nu), omega(nu) into T first and apply Lagrange to the
three remaining coordinates) is derived too, to show that it misses exactly the terms
-M_b L omega^2 sin(rho) (forward) and +M_b L v omega sin(rho) (yaw) of equations.md 1.3.

Run ``python tools/derive_wip.py`` to print the model and the numerical checks against
``wipservo.dynamics.eom_q``; ``tests/test_derivation.py`` runs the same checks.
"""

from __future__ import annotations

import functools
import sys
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import sympy as sp

__all__ = [
    "QModel", "derive_q_model", "derive_naive_q_model", "naive_missing_terms",
    "check_against_eom_q", "random_q_states", "main",
]

# symbols ------------------------------------------------------------------------------
PARAM_SYMBOLS = sp.symbols("M_b M_w L R W I_x I_rho I_z J_w K_w g", positive=True)
# the WIPParams field each symbol stands for (same order)
PARAM_FIELDS = (
    "body_mass", "wheel_mass", "com_height", "wheel_radius", "track_width", "inertia_roll",
    "inertia_pitch", "inertia_yaw", "wheel_inertia_axle", "wheel_inertia_diameter", "gravity",
)
Q_SYMBOLS = sp.symbols("theta_lw theta_rw rho", real=True)
QD_SYMBOLS = sp.symbols("dtheta_lw dtheta_rw drho", real=True)


@dataclass(frozen=True)
class QModel:
    """H(q) q'' + C(q, q') + G(q) = Q u in q = [theta_lw, theta_rw, rho] (frictionless).

    Attributes
    ----------
    H, C, G : sympy.Matrix
        Mass matrix (3x3), Coriolis/centrifugal vector (3x1), gravity vector (3x1), in the
        symbols ``PARAM_SYMBOLS``, ``Q_SYMBOLS`` and ``QD_SYMBOLS``.
    numeric : callable
        ``numeric(params, q, qdot) -> (H, C, G)`` as float arrays, ``params`` being a
        ``WIPParams`` (or anything with its field names).
    """

    H: sp.Matrix
    C: sp.Matrix
    G: sp.Matrix
    numeric: Callable[..., tuple[np.ndarray, np.ndarray, np.ndarray]]


def _param_values(p: object) -> list[float]:
    return [float(getattr(p, f)) for f in PARAM_FIELDS]


def _lambdify_model(H: sp.Matrix, C: sp.Matrix, G: sp.Matrix) -> Callable[..., tuple]:
    args = (PARAM_SYMBOLS, Q_SYMBOLS, QD_SYMBOLS)
    fH = sp.lambdify(args, H, modules="numpy", cse=True)
    fC = sp.lambdify(args, C, modules="numpy", cse=True)
    fG = sp.lambdify(args, G, modules="numpy", cse=True)

    def numeric(p: object, q: np.ndarray, qdot: np.ndarray) -> tuple:
        pv = _param_values(p)
        q = [float(a) for a in q]
        qdot = [float(a) for a in qdot]
        return (np.array(fH(pv, q, qdot), dtype=float),
                np.array(fC(pv, q, qdot), dtype=float).ravel(),
                np.array(fG(pv, q, qdot), dtype=float).ravel())

    return numeric


def _kinetic_energy_full(t: sp.Symbol, qf: list[sp.Expr]) -> tuple[sp.Expr, sp.Expr]:
    """Unconstrained T and V of chassis + wheels in the full coordinates (Appendix A)."""
    Mb, Mw, L, R, W, Ix, Ir, Iz, Jw, Kw, g = PARAM_SYMBOLS
    x, y, psi, rho, thl, thr = qf
    ex = sp.Matrix([sp.cos(psi), sp.sin(psi), 0])
    ey = sp.Matrix([-sp.sin(psi), sp.cos(psi), 0])
    ez = sp.Matrix([0, 0, 1])
    p_axle = sp.Matrix([x, y, 0]) + R * ez
    p_body = p_axle + L * (sp.sin(rho) * ex + sp.cos(rho) * ez)
    v_body = p_body.diff(t)
    psid, rhod = psi.diff(t), rho.diff(t)
    # body angular velocity psi' z + rho' y_b in the tilted body axes
    w_body = sp.Matrix([-sp.sin(rho) * psid, rhod, sp.cos(rho) * psid])
    T = (Mb * v_body.dot(v_body) + Ix * w_body[0] ** 2 + Ir * w_body[1] ** 2
         + Iz * w_body[2] ** 2) / 2
    for side, th in ((+1, thl), (-1, thr)):  # left wheel at +W/2 y_b
        p_w = p_axle + side * W / 2 * ey
        v_w = p_w.diff(t)
        # wheel angular velocity theta' y_b + psi' z: J_w about y_b, K_w about z (diameter)
        T += (Mw * v_w.dot(v_w) + Jw * th.diff(t) ** 2 + Kw * psid ** 2) / 2
    V = Mb * g * L * sp.cos(rho)
    return T, V


@functools.lru_cache(maxsize=1)
def derive_q_model() -> QModel:
    """Derive H, C, G by projecting the full-coordinate Lagrange equations (equations.md 1.3).

    Returns
    -------
    QModel
        The simplified symbolic terms and a numeric evaluator.
    """
    Mb, Mw, L, R, W, Ix, Ir, Iz, Jw, Kw, g = PARAM_SYMBOLS
    t = sp.Symbol("t", real=True)
    names = ["x", "y", "psi", "rho", "thl", "thr"]
    qf = [sp.Function(n, real=True)(t) for n in names]
    T, V = _kinetic_energy_full(t, qf)

    # replace q(t), q'(t) by plain symbols to take partial derivatives
    qs = sp.symbols("x y psi rho thl thr", real=True)
    qds = sp.symbols("xd yd psid rhod thld thrd", real=True)
    to_sym = {qi.diff(t): s for qi, s in zip(qf, qds, strict=True)}
    to_sym.update({qi: s for qi, s in zip(qf, qs, strict=True)})
    Ts = T.subs(to_sym)
    Vs = V.subs(to_sym)
    qsv, qdv = sp.Matrix(qs), sp.Matrix(qds)

    # Euler-Lagrange: d/dt dT/dq' - dT/dq = M q'' + c, with c = (d(dT/dq')/dq) q' - dT/dq
    p_mom = sp.Matrix([Ts]).jacobian(qdv).T
    M = p_mom.jacobian(qdv)
    c = p_mom.jacobian(qsv) * qdv - sp.Matrix([Ts]).jacobian(qsv).T
    dV = sp.Matrix([Vs]).jacobian(qsv).T

    # admissible velocities q_f' = S(q_f) nu, nu = [thl', thr', rho']
    psi = qs[2]
    S = sp.Matrix([
        [R / 2 * sp.cos(psi), R / 2 * sp.cos(psi), 0],
        [R / 2 * sp.sin(psi), R / 2 * sp.sin(psi), 0],
        [-R / W, R / W, 0],
        [0, 0, 1],
        [1, 0, 0],
        [0, 1, 0],
    ])
    nu = sp.Matrix(QD_SYMBOLS)
    qd_of_nu = dict(zip(qds, S * nu, strict=True))
    # S depends on psi only: S' = dS/dpsi * psi'
    S_dot = S.diff(psi) * (S * nu)[2]
    H = (S.T * M * S).subs(qd_of_nu)
    C = (S.T * (M * S_dot * nu + c)).subs(qd_of_nu)
    G = (S.T * dV).subs(qd_of_nu)

    to_q = {qs[3]: Q_SYMBOLS[2], qs[4]: Q_SYMBOLS[0], qs[5]: Q_SYMBOLS[1]}
    H = sp.simplify(H.subs(to_q))
    C = sp.simplify(C.subs(to_q))
    G = sp.simplify(G.subs(to_q))
    # the projected model cannot depend on the world pose
    assert not (H.free_symbols | C.free_symbols | G.free_symbols) & {qs[0], qs[1], qs[2]}
    return QModel(H=H, C=C, G=G, numeric=_lambdify_model(H, C, G))


@functools.lru_cache(maxsize=1)
def derive_naive_q_model() -> QModel:
    """The WRONG shortcut: substitute v(nu), omega(nu) into T, then Lagrange in q.

    Only here to show which terms it drops (equations.md 1.3, warning).
    """
    Mb, Mw, L, R, W, Ix, Ir, Iz, Jw, Kw, g = PARAM_SYMBOLS
    t = sp.Symbol("t", real=True)
    thl, thr, rho = (sp.Function(n, real=True)(t) for n in ("thl", "thr", "rho"))
    v = R * (thl.diff(t) + thr.diff(t)) / 2
    w = R * (thr.diff(t) - thl.diff(t)) / W
    psi = sp.Function("psi", real=True)(t)
    x = sp.Function("x", real=True)(t)
    y = sp.Function("y", real=True)(t)
    T, V = _kinetic_energy_full(t, [x, y, psi, rho, thl, thr])
    T = T.subs({x.diff(t): v * sp.cos(psi), y.diff(t): v * sp.sin(psi)})
    T = T.subs({psi.diff(t): w})
    T = sp.simplify(T)
    assert psi not in T.free_symbols and not T.has(psi)

    q = [thl, thr, rho]
    qd = [qi.diff(t) for qi in q]
    qdd = [qi.diff(t, 2) for qi in q]
    eqs = [sp.diff(T.diff(qdi), t) - T.diff(qi) + V.diff(qi) for qi, qdi in zip(q, qd, strict=True)]
    eqs = sp.Matrix(eqs)
    H = eqs.jacobian(qdd)
    rest = eqs - H * sp.Matrix(qdd)
    G = sp.Matrix([V.diff(qi) for qi in q])
    C = rest - G
    rep = dict(zip(qd, QD_SYMBOLS, strict=True))
    rep.update(dict(zip(q, (Q_SYMBOLS[0], Q_SYMBOLS[1], Q_SYMBOLS[2]), strict=True)))
    # substitute derivatives first (they contain the functions)
    H = sp.simplify(H.subs(rep))
    C = sp.simplify(C.subs(rep))
    G = sp.simplify(G.subs(rep))
    return QModel(H=H, C=C, G=G, numeric=_lambdify_model(H, C, G))


def naive_missing_terms() -> dict[str, sp.Expr]:
    """What the naive model drops, in q-form and mapped back to the xi-form rows.

    Returns
    -------
    dict
        ``"q"``: C_true - C_naive (3x1) in q-coordinates; ``"xi"``: J^-T (C_true - C_naive),
        the forward, yaw and pitch rows; ``"H"``: H_true - H_naive (must be zero);
        ``"q_expected"`` and ``"xi_expected"``: the terms as equations.md 1.3 prints them;
        ``"q_residual"``, ``"xi_residual"``: difference to the printed terms (zero).
    """
    Mb, Mw, L, R, W, Ix, Ir, Iz, Jw, Kw, g = PARAM_SYMBOLS
    dl, dr, drho = QD_SYMBOLS
    rho = Q_SYMBOLS[2]
    true, naive = derive_q_model(), derive_naive_q_model()
    dC = sp.simplify(true.C - naive.C)
    dH = sp.simplify(true.H - naive.H)
    J = sp.Matrix([[R / 2, R / 2, 0], [-R / W, R / W, 0], [0, 0, 1]])
    dxi = sp.simplify(J.T.inv() * dC)
    v = R * (dl + dr) / 2
    w = R * (dr - dl) / W
    xi_expected = sp.Matrix([-Mb * L * w ** 2 * sp.sin(rho), Mb * L * v * w * sp.sin(rho), 0])
    q_expected = sp.Matrix([
        Mb * L * R ** 3 * dr * (dl - dr) * sp.sin(rho) / W ** 2,
        Mb * L * R ** 3 * dl * (dr - dl) * sp.sin(rho) / W ** 2,
        0,
    ])
    return {
        "q": dC, "xi": dxi, "H": dH, "q_expected": q_expected, "xi_expected": xi_expected,
        "q_residual": sp.simplify(dC - q_expected), "xi_residual": sp.simplify(dxi - xi_expected),
    }


def random_q_states(n: int, seed: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """``n`` random (q, qdot) pairs: wheel angles in +-10 rad, rho in +-1.4, rates +-5."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        q = np.array([rng.uniform(-10, 10), rng.uniform(-10, 10), rng.uniform(-1.4, 1.4)])
        out.append((q, rng.uniform(-5.0, 5.0, 3)))
    return out


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    """Norm-wise relative difference max|a - b| / max(max|b|, 1e-300)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return float(np.max(np.abs(a - b)) / max(float(np.max(np.abs(b))), 1e-300))


def check_against_eom_q(
    n: int = 50, seed: int = 0, presets: tuple[str, ...] = ("segway_rmp200", "pathak")
) -> dict[str, dict[str, float]]:
    """Compare ``wipservo.dynamics.eom_q`` (frictionless) with the derived H, C, G.

    Also checks Q: eom_q's Q must equal [[1, 0], [0, 1], [-1, -1]] * beta, the generalized
    force of tau_i on wheel i with the reaction on the body, from the virtual work
    tau_l (dtheta_lw - drho) + tau_r (dtheta_rw - drho).

    Returns
    -------
    dict
        Per preset, the largest relative error of H, C, G, Q over the random states. For C
        the error is relative to the scale of C's Coriolis terms at that state.
    """
    from wipservo import WIPParams
    from wipservo.dynamics import eom_q

    model = derive_q_model()
    # generalized input matrix from the motors' power tau_i (theta_i' - rho'):
    # Q[k, i] = d^2 power / (d qdot_k d tau_i)
    tl, tr = sp.symbols("tau_l tau_r")
    dl, dr, drho = QD_SYMBOLS
    power = tl * (dl - drho) + tr * (dr - drho)
    Q_ref = np.array(sp.Matrix([power]).jacobian(sp.Matrix(QD_SYMBOLS)).T
                     .jacobian(sp.Matrix([tl, tr])), dtype=float)
    out: dict[str, dict[str, float]] = {}
    for name in presets:
        p = WIPParams.preset(name).replace(ground_damping=0.0, motor_damping=0.0)
        errs = {"H": 0.0, "C": 0.0, "G": 0.0, "Q": 0.0}
        for q, qd in random_q_states(n, seed):
            H, C, G, Q = eom_q(p, q, qd)
            Hs, Cs, Gs = model.numeric(p, q, qd)
            errs["H"] = max(errs["H"], _rel(H, Hs))
            errs["C"] = max(errs["C"], _rel(C, Cs))
            errs["G"] = max(errs["G"], _rel(G, Gs))
            errs["Q"] = max(errs["Q"], _rel(Q, p.motor_gain * Q_ref))
        out[name] = errs
    return out


def check_naive_numeric(n: int = 20, seed: int = 1) -> float:
    """Numerically: C_true - C_naive equals the printed warning terms.

    Returns the largest of max|C_true - C_naive - printed| / max(|C_true|, |printed|).
    """
    from wipservo import WIPParams

    terms = naive_missing_terms()
    f = sp.lambdify((PARAM_SYMBOLS, Q_SYMBOLS, QD_SYMBOLS), terms["q_expected"], "numpy")
    true, naive = derive_q_model(), derive_naive_q_model()
    worst = 0.0
    for name in ("segway_rmp200", "pathak"):
        p = WIPParams.preset(name)
        for q, qd in random_q_states(n, seed):
            _, Ct, _ = true.numeric(p, q, qd)
            _, Cn, _ = naive.numeric(p, q, qd)
            exp = np.array(f(_param_values(p), list(q), list(qd)), dtype=float).ravel()
            # relative to the size of C itself: C_true - C_naive is a difference of two
            # computed vectors, so its rounding error scales with |C|
            scale = max(float(np.max(np.abs(Ct))), float(np.max(np.abs(exp))))
            worst = max(worst, float(np.max(np.abs(Ct - Cn - exp))) / scale)
    return worst


def main() -> int:
    """Print the derived model and the checks; return 0 when every check passes."""
    tol = 1e-12
    model = derive_q_model()
    sp.init_printing(use_unicode=True)
    print("Derived by projecting the full-coordinate Lagrange equations (equations.md 1.3):\n")
    for name, mat in (("H", model.H), ("C", model.C), ("G", model.G)):
        for i in range(mat.shape[0]):
            for j in range(mat.shape[1]):
                if mat.shape[1] == 1:
                    print(f"{name}[{i + 1}] = {mat[i, j]}")
                elif j >= i:
                    print(f"{name}[{i + 1}{j + 1}] = {mat[i, j]}")
        print()

    ok = True
    terms = naive_missing_terms()
    print("Naive substitution of v, omega into T (WRONG) differs by:")
    print(f"  H_true - H_naive = {terms['H'].T}")
    print(f"  xi rows (forward, yaw, pitch): {list(terms['xi'])}")
    print(f"  q rows: {list(terms['q'])}")
    for key in ("H", "q_residual", "xi_residual"):
        zero = all(sp.simplify(e) == 0 for e in terms[key])
        print(f"  {key} is zero: {zero}")
        ok &= zero
    worst_naive = check_naive_numeric()
    print(f"  numeric C_true - C_naive vs printed terms: max rel err {worst_naive:.2e}")
    ok &= worst_naive < tol

    print("\nwipservo.dynamics.eom_q (frictionless) vs derived, 50 random states:")
    for preset, errs in check_against_eom_q().items():
        txt = ", ".join(f"{k} {v:.2e}" for k, v in errs.items())
        passed = all(v < tol for v in errs.values())
        ok &= passed
        print(f"  {preset:14s} max rel err: {txt}  {'OK' if passed else 'FAIL'}")
    print("\nALL CHECKS PASSED" if ok else "\nSOME CHECK FAILED")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
