"""The simulator: statuses, multi-rate zero-order hold, records and storage."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wipservo import WIPParams
from wipservo.dynamics import wip_rk4_step
from wipservo.sim import (
    SimConfig,
    SimResult,
    Simulator,
    UnicyclePlant,
    WIPPlant,
    WIPState,
    simulate,
)

P = WIPParams.segway_rmp200()


def pd_balance(t, s, v_d, omega_d):
    """A plain PD balance law (not the project's controllers): enough to keep upright."""
    tau = 300.0 * s[3] + 60.0 * s[6] + 5.0 * s[4]
    return tau, tau, {"tau_sum": 2 * tau}


def test_zero_torque_run_falls_and_keeps_record():
    res = simulate(WIPPlant(P), lambda t, s, v, w: (0.0, 0.0), WIPState(rho=0.05),
                   config=SimConfig(duration=10.0))
    assert res.status == "fell"
    assert "rho" in res.message and "t =" in res.message
    assert 0.3 < res.t_end < 10.0            # falls well before the end
    assert abs(res["rho"][-1]) > 0.6          # the record reaches the fall
    assert len(res.t) == res.states.shape[0] == res.u.shape[0]


def test_plant_steps_equal_independent_rk4_loop():
    """The simulator with held torques equals a hand loop of the RK4 step."""
    cfg = SimConfig(duration=0.5, control_dt=0.005)
    res = simulate(WIPPlant(P), pd_balance, WIPState(rho=0.1, v=0.2), config=cfg)
    s = WIPState(rho=0.1, v=0.2).to_array()
    pa = P.as_array()
    for k in range(cfg.n_steps):
        if k % cfg.control_every == 0:
            tau = pd_balance(0, s, 0, 0)[0]
        s = wip_rk4_step(pa, s, tau, tau, cfg.dt)
    np.testing.assert_array_equal(res.states[-1], s)


def test_controller_runs_at_its_rate_with_zero_order_hold():
    calls = []

    def ctrl(t, s, v, w):
        calls.append(t)
        return pd_balance(t, s, v, w)

    cfg = SimConfig(duration=1.0, control_dt=0.01)
    res = simulate(WIPPlant(P), ctrl, WIPState(rho=0.02), config=cfg)
    assert len(calls) == 100
    np.testing.assert_allclose(np.diff(calls), 0.01, atol=1e-12)
    # torques constant within each control period
    u = res.u[:1000, 0].reshape(100, 10)
    assert np.all(u == u[:, :1])


def test_torque_saturation_applied_and_commanded_recorded():
    res = simulate(WIPPlant(P), lambda t, s, v, w: (500.0, -500.0), WIPState(),
                   config=SimConfig(duration=0.05))
    assert np.all(res.u_cmd[:, 0] == 500.0)
    assert np.all(np.abs(res.u) <= P.torque_limit)
    assert res.u[0, 0] == P.torque_limit and res.u[0, 1] == -P.torque_limit


def test_nonfinite_controller_output_is_diverged_with_time_and_field():
    def bad(t, s, v, w):
        return (math.nan if t >= 0.25 else 0.0), 0.0

    res = simulate(WIPPlant(P), bad, WIPState(), config=SimConfig(duration=1.0))
    assert res.status == "diverged"
    assert "tau_l" in res.message and "0.25" in res.message
    assert res.t_end == pytest.approx(0.25)
    assert np.all(np.isfinite(res.states))


def test_nonfinite_state_is_diverged_naming_the_state_field():
    res = simulate(WIPPlant(P.replace(torque_limit=1e308)),
                   lambda t, s, v, w: (1e308 if t > 0.1 else 0.0, 0.0), WIPState(),
                   config=SimConfig(duration=1.0, fall_limit=3.0))
    assert res.status == "diverged"
    assert "non-finite" in res.message and "t =" in res.message
    assert any(name in res.message for name in ("v", "omega", "rho", "x", "theta"))
    assert np.all(np.isfinite(res.states))


def test_steppable_interface_matches_run():
    cfg = SimConfig(duration=0.3)
    sim = Simulator(WIPPlant(P), pd_balance, config=cfg)
    sim.reset(WIPState(rho=0.05))
    n = 0
    while sim.step() is None:
        n += 1
    stepped = sim.result()
    ran = Simulator(WIPPlant(P), pd_balance, config=cfg).run(WIPState(rho=0.05))
    assert n + 1 == cfg.n_steps
    np.testing.assert_array_equal(stepped.states, ran.states)
    assert stepped.status == ran.status == "completed"


def test_unicycle_plant_circle_radius():
    res = simulate(UnicyclePlant(), None, WIPState(), reference=(0.5, 1.0),
                   config=SimConfig(duration=2 * math.pi))
    xy = res.states[:, :2]
    centre = np.array([0.0, 0.5])           # CCW turn: centre to the left
    np.testing.assert_allclose(np.linalg.norm(xy - centre, axis=1), 0.5, atol=1e-12)


def test_function_reference_and_record_decimation():
    cfg = SimConfig(duration=1.0, record_every=10, frame_dt=0.1)
    res = simulate(UnicyclePlant(), None, WIPState(), reference=lambda t: (t, 0.0), config=cfg)
    assert len(res.t) == 101
    # the reference is evaluated at frame times and held in between
    np.testing.assert_allclose(res.ref[:-1, 0], np.floor(res.t[:-1] / 0.1 + 1e-9) * 0.1)


def test_npz_round_trip_is_lossless(tmp_path):
    res = simulate(WIPPlant(P), pd_balance, WIPState(rho=0.1), config=SimConfig(duration=0.2),
                   meta={"scenario": "test", "nested": {"a": [1, 2]}})
    back = SimResult.load(res.save(tmp_path / "r.npz"))
    for name in ("t", "states", "u_cmd", "u", "ref"):
        np.testing.assert_array_equal(getattr(back, name), getattr(res, name))
    np.testing.assert_array_equal(back.info["tau_sum"], res.info["tau_sum"])
    assert back.status == res.status and back.message == res.message
    assert back.meta["nested"] == {"a": [1, 2]} and back.meta["robot"] == P.to_dict()
    csv = res.to_csv(tmp_path / "r.csv")
    data = np.loadtxt(csv, delimiter=",", skiprows=1)
    np.testing.assert_array_equal(data[:, 4], res["rho"])


@pytest.mark.parametrize(("field", "value"), [("dt", 0.0), ("dt", math.nan), ("duration", -1.0),
                                              ("control_dt", 0.0005), ("record_every", 0),
                                              ("frame_dt", "fast"), ("seed", -3)])
def test_bad_config_names_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        SimConfig(**{field: value})


def test_wip_needs_a_controller_and_finite_start():
    with pytest.raises(ValueError, match="controller"):
        Simulator(WIPPlant(P))
    with pytest.raises(ValueError, match="state0"):
        Simulator(WIPPlant(P), pd_balance).run(np.full(9, np.nan))
