"""LQR design and controller (equations.md 4): Riccati residuals, python-control, bad
input, balance sign, recovery, tracking and the torque limit on the nonlinear plant."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest

from wipservo.control.lqr import (
    Q_DEFAULT,
    Q_MILD,
    R_DEFAULT,
    R_MILD,
    LQRController,
    lqr_gains,
    lqr_law,
    zoh_discretize,
)
from wipservo.dynamics import linearize
from wipservo.params import WIPParams
from wipservo.sim import SimConfig, Simulator, WIPPlant, WIPState

P = WIPParams()


def _care_residual(A, B, Q, R, X):
    res = A.T @ X + X @ A - X @ B @ np.linalg.solve(R, B.T @ X) + Q
    scale = max(np.linalg.norm(A.T @ X), np.linalg.norm(Q), 1.0)
    return np.linalg.norm(res) / scale


@pytest.mark.parametrize("weights", [(Q_DEFAULT, R_DEFAULT), (Q_MILD, R_MILD)])
def test_care_residual_and_python_control(weights):
    Q, R = weights
    A, B = linearize(P)
    K, X, eigs = lqr_gains(A, B, Q, R)
    assert _care_residual(A, B, Q, R, X) < 1e-9
    Kc, Xc, Ec = control.lqr(A, B, Q, R)
    np.testing.assert_allclose(K, np.asarray(Kc), rtol=1e-8, atol=1e-8 * np.abs(K).max())
    np.testing.assert_allclose(X, np.asarray(Xc), rtol=1e-8, atol=1e-8 * np.abs(X).max())
    assert np.all(eigs.real < 0.0)
    assert np.all(np.linalg.eigvals(A - B @ K).real < 0.0)


def test_default_gains_match_equations_md():
    K, _, eigs = lqr_gains(*linearize(P), Q_DEFAULT, R_DEFAULT)
    np.testing.assert_allclose(K[0], [0, -7.32, -20, -28.44, -517.7, -104.3], atol=0.06)
    np.testing.assert_allclose(sorted(eigs.real), [-37.3, -17.4, -7.87, -1.06, -1.06, -1.00],
                               rtol=5e-3)


def test_double_integrator_closed_form():
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    B = np.array([[0.0], [1.0]])
    K, X, eigs = lqr_gains(A, B, np.eye(2), np.array([[1.0]]))
    np.testing.assert_allclose(K, [[1.0, math.sqrt(3.0)]], rtol=1e-12)
    np.testing.assert_allclose(X, [[math.sqrt(3.0), 1.0], [1.0, math.sqrt(3.0)]], rtol=1e-12)
    assert np.all(eigs.real < 0)


def test_discrete_design():
    A, B = linearize(P)
    dt = 1e-3
    K, X, eigs = lqr_gains(A, B, Q_DEFAULT, R_DEFAULT, discrete_dt=dt)
    Ad, Bd = zoh_discretize(A, B, dt)
    # DARE residual
    S = R_DEFAULT + Bd.T @ X @ Bd
    res = Ad.T @ X @ Ad - X - Ad.T @ X @ Bd @ np.linalg.solve(S, Bd.T @ X @ Ad) + Q_DEFAULT
    assert np.linalg.norm(res) / np.linalg.norm(X) < 1e-9
    assert np.all(np.abs(eigs) < 1.0)
    Kd, _, _ = control.dlqr(Ad, Bd, Q_DEFAULT, R_DEFAULT)
    np.testing.assert_allclose(K, np.asarray(Kd), rtol=1e-7, atol=1e-7 * np.abs(K).max())
    # ZOH against the series e^{A dt} for this A (A^3 = 0 on the wheel rows is not exact;
    # compare with a fine Riemann sum instead)
    n = 2000
    s = (np.arange(n) + 0.5) * dt / n
    Bd_num = sum(np.real(_expm(A * si)) for si in s) @ B * (dt / n)
    np.testing.assert_allclose(Bd, Bd_num, rtol=1e-6, atol=1e-12)
    # per-sample weights: the sampled gain approaches the continuous one
    Kc, _, _ = lqr_gains(A, B, Q_DEFAULT, R_DEFAULT)
    assert np.abs(K - Kc).max() / np.abs(Kc).max() < 0.05


def _expm(M):
    import scipy.linalg

    return scipy.linalg.expm(M)


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"Q": np.triu(np.ones((6, 6)))}, "Q must be symmetric"),
        ({"Q": np.diag([1, 1, 1, 1, -400.0, 4])}, "Q must be positive semidefinite"),
        ({"R": np.diag([1.0, 0.0])}, "R must be positive definite"),
        ({"R": np.diag([1.0, -1.0])}, "R must be positive definite"),
        ({"R": np.array([[1.0, 0.5], [0.0, 1.0]])}, "R must be symmetric"),
        ({"Q": np.eye(5)}, "Q has shape"),
        ({"R": np.full((2, 2), np.nan)}, "R contains non-finite"),
    ],
)
def test_bad_weights(kwargs, name):
    A, B = linearize(P)
    args = {"Q": Q_DEFAULT, "R": R_DEFAULT}
    args.update(kwargs)
    with pytest.raises(ValueError, match=name):
        lqr_gains(A, B, args["Q"], args["R"])


def test_not_stabilizable():
    A, B = linearize(P)
    B0 = B.copy()
    B0[5, :] = 0.0  # the pitch can no longer be driven: the unstable mode is lost
    B0[1, :] = B0[3, :] = 0.0
    with pytest.raises(ValueError, match=r"\(A, B\) is not stabilizable"):
        lqr_gains(A, B0, Q_DEFAULT, R_DEFAULT)
    with pytest.raises(ValueError, match=r"\(A, B\) is not stabilizable"):
        lqr_gains(np.array([[1.0, 0.0], [0.0, -1.0]]), np.array([[0.0], [1.0]]),
                  np.eye(2), np.eye(1))


def test_no_stabilizing_solution_is_rejected():
    # an unweighted mode on the imaginary axis (Q = 0, A = 0): X = 0, K = 0, pole at 0
    with pytest.raises(ValueError, match="lqr_gains"):
        lqr_gains(np.zeros((1, 1)), np.ones((1, 1)), np.zeros((1, 1)), np.eye(1))
    with pytest.raises(ValueError, match="discrete_dt"):
        lqr_gains(*linearize(P), Q_DEFAULT, R_DEFAULT, discrete_dt=-1.0)


def test_controller_options_validated():
    with pytest.raises(ValueError, match="reference"):
        LQRController(P, reference="positional")
    with pytest.raises(ValueError, match="dt"):
        LQRController(P, discrete=True, dt=0.0)
    with pytest.raises(ValueError, match="Q must be symmetric"):
        LQRController(P, Q=np.triu(np.ones((6, 6))))


def test_input_order_and_law():
    K = np.arange(12.0).reshape(2, 6)
    tl, tr, rl, rr = lqr_law(K, 1, 2, 3, 4, 5, 6, 0, 0, 0, 0, 1e9)
    x = np.array([1, 2, 3, 4, 5, 6.0])
    assert (tr, tl) == pytest.approx(tuple(-K @ x))
    assert (rl, rr) == (tl, tr)
    tl, tr, rl, rr = lqr_law(K, 1, 2, 3, 4, 5, 6, 0, 0, 0, 0, 10.0)
    assert (tl, tr) == (-10.0, -10.0) and rl < -10


def test_balance_sign_forward_lean_gives_forward_torque():
    s = WIPState(rho=0.05).to_array()
    for ref in ("integrated", "velocity", "literal"):
        c = LQRController(P, reference=ref)
        out = c(0.0, s, 0.0, 0.0)
        assert out.tau_l + out.tau_r > 0.0
        assert out.tau_l == pytest.approx(out.tau_r)


def _run(ctrl, rho0=0.0, v_d=0.0, omega_d=0.0, duration=3.0, params=P):
    cfg = SimConfig(duration=duration)
    return Simulator(WIPPlant(params), ctrl, (v_d, omega_d), cfg).run(WIPState(rho=rho0))


@pytest.mark.parametrize("rho0", [0.05, -0.05, 0.1, -0.1, 0.2, -0.2])
def test_recovery(rho0):
    res = _run(LQRController(P), rho0=rho0, duration=3.5)
    assert res.status == "completed"
    w = res.t >= 3.0
    assert np.max(np.abs(res["rho"][w])) < 0.01
    lim = P.torque_limit
    assert np.all(np.abs(res.u) <= lim + 1e-12)
    assert np.all(np.abs(res.u_cmd) <= lim + 1e-12)  # the controller saturates itself


def test_tracking_integrated_reference():
    res = _run(LQRController(P), v_d=0.5, omega_d=1.0, duration=10.0)
    assert res.status == "completed"
    w = res.t >= 8.0
    assert np.mean(res["omega"][w]) == pytest.approx(1.0, rel=0.02)
    # (A) without friction: zero steady-state velocity error
    assert np.max(np.abs(res["v"][w] - 0.5)) < 1e-3
    assert np.max(np.abs(res["omega"][w] - 1.0)) < 1e-3
    assert np.all(np.abs(res.u_cmd) <= P.torque_limit)
    assert set(res.info) >= {"saturated", "theta_r_ref", "theta_l_ref"}


def test_tracking_with_friction_integrated_and_velocity_only():
    pf = P.replace(ground_damping=2.0)
    res = _run(LQRController(pf), v_d=0.5, omega_d=1.0, duration=10.0, params=pf)
    w = res.t >= 8.0
    assert np.mean(res["v"][w]) == pytest.approx(0.5, abs=1e-3)
    res_b = _run(LQRController(pf, reference="velocity"), v_d=0.5, omega_d=1.0,
                 duration=10.0, params=pf)
    # (B): friction leaves a steady velocity error (documented in equations.md 4.2)
    assert 0.02 < 0.5 - np.mean(res_b["v"][w]) < 0.2


def test_literal_reference_stops_translating():
    res = _run(LQRController(P, reference="literal"), v_d=0.5, omega_d=1.0, duration=6.0)
    w = res.t >= 5.0
    assert abs(np.mean(res["v"][w])) < 0.02
    assert np.mean(res["omega"][w]) == pytest.approx(1.0, rel=0.02)


def test_reset_reanchors_reference():
    c = LQRController(P)
    s = WIPState(theta_lw=3.0, theta_rw=3.0).to_array()
    out = c(0.0, s, 0.0, 0.0)
    assert out.info["theta_r_ref"] == 3.0 and out.tau_l == pytest.approx(0.0)
    c(0.001, s, 0.5, 0.0)
    out = c(0.002, s, 0.5, 0.0)
    assert out.info["theta_r_ref"] == pytest.approx(3.0 + 0.5 / P.wheel_radius * 0.001)
    c.reset()
    out = c(5.0, WIPState().to_array(), 0.0, 0.0)
    assert out.info["theta_r_ref"] == 0.0
