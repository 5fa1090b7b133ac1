"""PFL controller (equations.md 3.2, 3.3): exact closed-loop identities at random states,
friction cancellation, the h21 guard, gain validation, balance sign, recovery, tracking
and the torque limit."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wipservo.control.pfl import (
    PFLController,
    check_pfl_gains,
    pfl_equivalent_kv,
    pfl_law,
    pfl_outer_loop,
    pfl_stability_margins,
    pfl_steady_state,
)
from wipservo.dynamics import torque_free_row, xi_accel
from wipservo.params import WIPParams
from wipservo.sim import SimConfig, Simulator, WIPPlant, WIPState

P = WIPParams()
HUGE = 1e12


@pytest.mark.parametrize("params", [
    WIPParams(torque_limit=HUGE),
    WIPParams(torque_limit=HUGE, ground_damping=2.0, motor_damping=0.5),
    WIPParams.pathak().replace(torque_limit=HUGE, ground_damping=1.0),
], ids=["frictionless", "friction", "pathak"])
def test_closed_loop_identities_random_states(params):
    pa = params.as_array()
    rng = np.random.default_rng(12345)
    K1, K2 = 10.0, 25.0
    for _ in range(200):
        rho = rng.uniform(-1.2, 1.2)  # h21 > 0.3 h21(0) here: away from the singularity
        v, omega, rhodot = rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-3, 3)
        a, alpha, rho_d = rng.uniform(-2, 2), rng.uniform(-5, 5), rng.uniform(-0.3, 0.3)
        tl, tr, rl, rr, h21, h22, guard = pfl_law(pa, rho, v, omega, rhodot, a, alpha, rho_d,
                                                  K1, K2, False, HUGE)
        assert guard == 0.0 and (tl, tr) == (rl, rr)
        vdot, wdot, rhodd = xi_accel(pa, rho, v, omega, rhodot, tl, tr)
        h21_t, h22_t, c_u, g_u = torque_free_row(pa, rho, v, omega, rhodot)
        assert (h21, h22) == (h21_t, h22_t)
        target = -K1 * rhodot - K2 * (rho - rho_d) - h21 / h22 * a
        assert rhodd == pytest.approx(target, abs=1e-9 * max(1.0, abs(target)))
        assert wdot == pytest.approx(alpha, abs=1e-9 * max(1.0, abs(alpha)))
        # and the forward channel: v' = a + x''_bal
        x_bal = -(c_u + g_u - h22 * (K1 * rhodot + K2 * (rho - rho_d))) / h21
        assert vdot == pytest.approx(a + x_bal, abs=1e-9 * max(1.0, abs(a + x_bal)))


def test_paper_literal_is_not_exact_but_finite():
    pa = WIPParams(torque_limit=HUGE).as_array()
    tl, tr, *_ = pfl_law(pa, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 10.0, 25.0, True, HUGE)
    rhodd = xi_accel(pa, 0.1, 0.0, 0.0, 0.0, tl, tr)[2]
    assert math.isfinite(rhodd)
    assert abs(rhodd - (-25.0 * 0.1)) > 0.1  # the heuristic row does not linearize exactly


@pytest.mark.parametrize("literal, rho", [
    (True, math.pi / 2),
    (False, math.acos(-P.wheel_radius * P.m_x / (P.body_mass * P.com_height))),
])
def test_h21_guard(literal, rho):
    pa = P.as_array()
    tl, tr, rl, rr, h21, h22, guard = pfl_law(pa, rho, 0.3, 0.2, 0.1, 0.0, 0.0, 0.0,
                                              10.0, 25.0, literal, P.torque_limit)
    assert guard == 1.0
    assert all(math.isfinite(x) for x in (tl, tr, rl, rr, h21, h22))
    assert abs(tl) <= P.torque_limit and abs(tr) <= P.torque_limit
    c = PFLController(P, variant="paper_literal" if literal else "exact")
    out = c(0.0, WIPState(rho=rho, v=0.3).to_array(), 0.0, 0.0)
    assert out.info["h21_guard"] == 1.0
    assert math.isfinite(out.tau_l) and math.isfinite(out.tau_r)


def test_equivalent_kv_and_margins():
    assert pfl_equivalent_kv(P, 25.0, 0.114) == pytest.approx(1.0, abs=0.01)
    assert pfl_equivalent_kv(P, 25.0, 0.34) == pytest.approx(3.0, abs=0.03)
    m = pfl_stability_margins(P, 10.0, 25.0, 0.114)
    assert m["gravity_term"] == pytest.approx(14.39, abs=0.01)
    assert m["routh_margin"] > 0
    # the linearized (e, rho, rho') loop is stable exactly when the margin is positive
    for k_rho in (0.05, 0.114, 0.34, 0.5, 0.6, 0.8):
        kv = pfl_equivalent_kv(P, 25.0, k_rho)
        roots = np.roots([1.0, 10.0 - kv, 25.0, kv * m["gravity_term"]])
        stable = bool(np.all(roots.real < 0))
        mm = pfl_stability_margins(P, 10.0, 25.0, k_rho)
        assert stable == (mm["routh_margin"] > 0 and kv < 10.0)


@pytest.mark.parametrize("kwargs, name", [
    ({"K1": 0.0}, "K1"), ({"K1": -1.0}, "K1"), ({"K2": 0.0}, "K2"), ({"K2": float("nan")}, "K2"),
    ({"k_rho": 0.0}, "k_rho"), ({"k_rho": 0.9}, "k_rho"),  # Routh violated (k_v ~ 7.9)
    ({"k_rho": 1.5}, "k_rho"),  # k_v > K1
    ({"K1": 1.5, "k_rho": 0.114}, "k_rho"),  # (K1 - k_v) K2 < k_v g-term
    ({"rho_max": 0.0}, "rho_max"), ({"rho_max": 2.0}, "rho_max"), ({"k_omega": -1.0}, "k_omega"),
    ({"mode": "fast"}, "mode"), ({"variant": "naive"}, "variant"),
])
def test_bad_gains(kwargs, name):
    with pytest.raises(ValueError, match=name):
        PFLController(P, **kwargs)


def test_check_pfl_gains_message_names_bound():
    with pytest.raises(ValueError, match=r"PFLController\.k_rho = 0\.9.*k_v"):
        check_pfl_gains(P, 10.0, 25.0, 0.9)
    assert check_pfl_gains(P, 10.0, 25.0, 0.34) == (10.0, 25.0, 0.34)


def test_outer_loop():
    assert pfl_outer_loop(0.0, 0.0, 0.5, 1.0, 0.114, 0.3, 3.0, True) == (0.0, 0.0, 0.0)
    a, alpha, rho_d = pfl_outer_loop(0.1, 0.5, 0.5, 1.0, 0.114, 0.3, 3.0, False)
    assert a == 0.0 and alpha == pytest.approx(1.5) and rho_d == pytest.approx(0.114 * 0.4)
    assert pfl_outer_loop(0.0, 0.0, 50.0, 0.0, 0.114, 0.3, 3.0, False)[2] == 0.3
    assert pfl_outer_loop(0.0, 0.0, -50.0, 0.0, 0.114, 0.3, 3.0, False)[2] == -0.3


@pytest.mark.parametrize("mode", ["velocity", "zero_input"])
@pytest.mark.parametrize("variant", ["exact", "paper_literal"])
def test_balance_sign_forward_lean_gives_forward_torque(mode, variant):
    c = PFLController(P, mode=mode, variant=variant)
    out = c(0.0, WIPState(rho=0.05).to_array(), 0.0, 0.0)
    assert out.tau_l + out.tau_r > 0.0
    assert out.tau_l == pytest.approx(out.tau_r)


def _run(ctrl, rho0=0.0, v_d=0.0, omega_d=0.0, duration=3.0, params=P):
    cfg = SimConfig(duration=duration)
    return Simulator(WIPPlant(params), ctrl, (v_d, omega_d), cfg).run(WIPState(rho=rho0))


@pytest.mark.parametrize("mode", ["velocity", "zero_input"])
@pytest.mark.parametrize("rho0", [0.05, -0.05, 0.1, -0.1, 0.2, -0.2])
def test_recovery(rho0, mode):
    res = _run(PFLController(P, mode=mode), rho0=rho0, duration=3.5)
    assert res.status == "completed"
    w = res.t >= 3.0
    assert np.max(np.abs(res["rho"][w])) < 0.01
    assert np.all(np.abs(res.u) <= P.torque_limit)
    assert np.all(np.abs(res.u_cmd) <= P.torque_limit)  # the controller saturates itself
    assert np.all(res.info["h21_guard"][np.isfinite(res.info["h21_guard"])] == 0.0)


def test_zero_input_matches_closed_form():
    """Fig. 2 PFL: rho(t) = rho0 (1 + 5 t) e^{-5 t} (double pole at -5), no undershoot."""
    exact = {}
    for dt in (1e-3, 1e-4):
        cfg = SimConfig(dt=dt, control_dt=dt, duration=1.0)
        res = Simulator(WIPPlant(P), PFLController(P, mode="zero_input"), (0.0, 0.0),
                        cfg).run(WIPState(rho=0.1))
        t = res.t
        exact[dt] = np.max(np.abs(res["rho"] - 0.1 * (1 + 5 * t) * np.exp(-5 * t)))
        assert np.min(res["rho"]) >= 0.0
    # the only error is the zero-order hold of the 1 kHz controller: first order in dt
    assert exact[1e-3] < 3e-4
    assert exact[1e-4] < 0.15 * exact[1e-3]


def test_tracking_frictionless():
    res = _run(PFLController(P), v_d=0.5, omega_d=1.0, duration=12.0)
    assert res.status == "completed"
    w = res.t >= 10.0
    assert np.mean(res["omega"][w]) == pytest.approx(1.0, rel=0.02)
    assert np.max(np.abs(res["omega"][w] - 1.0)) < 1e-6
    assert np.max(np.abs(res["v"][w] - 0.5)) < 1e-3  # no steady-state error without friction
    assert np.all(np.abs(res.u_cmd) <= P.torque_limit)
    assert set(res.info) >= {"rho_d", "h21", "h22", "h21_guard", "saturated", "alpha"}


def test_tracking_friction_documented_error():
    pf = P.replace(ground_damping=2.0)
    res = _run(PFLController(pf), v_d=0.5, omega_d=1.0, duration=15.0, params=pf)
    w = res.t >= 13.0
    v_ss, rho_ss = pfl_steady_state(pf, 0.114, 0.5, 1.0)
    assert 0.3 < v_ss < 0.35 and rho_ss > 0.02
    assert np.mean(res["v"][w]) == pytest.approx(v_ss, abs=1e-3)
    assert np.mean(res["rho"][w]) == pytest.approx(rho_ss, abs=1e-4)
    assert np.mean(res["omega"][w]) == pytest.approx(1.0, rel=0.02)
    assert pfl_steady_state(P, 0.114, 0.5, 1.0) == (0.5, 0.0)
