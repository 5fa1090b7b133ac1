"""The compiled engine equals the Python closed loop (numba kernel, batch, caching)."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("numba")

from wipservo import WIPParams  # noqa: E402
from wipservo.control.lqr import LQRController  # noqa: E402
from wipservo.control.pfl import PFLController  # noqa: E402
from wipservo.control.servo import SwitchedServoController  # noqa: E402
from wipservo.params import CameraParams  # noqa: E402
from wipservo.params.landmark import LandmarkParams  # noqa: E402
from wipservo.sim import (  # noqa: E402
    SimConfig,
    UnicyclePlant,
    VisionNoise,
    VisualServoSource,
    WIPPlant,
    WIPState,
    simulate,
)
from wipservo.sim.compiled import (  # noqa: E402
    NotCompilableError,
    compile_reason,
    pack_episode,
    run_batch,
    run_batch_packed,
    run_compiled,
)

P = WIPParams.segway_rmp200()
ANNULUS_START = WIPState(x=4 * math.cos(-math.pi / 4), y=4 * math.sin(-math.pi / 4),
                         psi=-math.pi / 4 + math.pi)


def _annulus_source(p: WIPParams = P, **kw) -> VisualServoSource:
    return VisualServoSource(SwitchedServoController(), CameraParams.for_robot(p),
                             LandmarkParams(), p, **kw)


def assert_same(a, b, tol: float = 0.0) -> None:
    """Same status, message, records, diagnostics and frames (bitwise when tol = 0)."""
    assert a.status == b.status
    assert a.message == b.message
    assert a.input_names == b.input_names
    assert a.t.shape == b.t.shape
    for name in ("t", "states", "u_cmd", "u", "ref"):
        x, y = getattr(a, name), getattr(b, name)
        if tol == 0.0:
            assert np.array_equal(x, y, equal_nan=True), name
        else:
            np.testing.assert_allclose(x, y, rtol=0, atol=tol, err_msg=name)
    for kind in ("info", "frames"):
        da, db = getattr(a, kind), getattr(b, kind)
        assert list(da) == list(db), kind
        for key in da:
            np.testing.assert_allclose(da[key], db[key], rtol=0, atol=tol, err_msg=key)


def both(plant, controller, reference, config, state0, **kw):
    py = simulate(plant, controller, state0, reference, config, **kw)
    cc = run_compiled(plant, controller, reference, config, state0, **kw)
    assert cc.meta.pop("engine") == "compiled"
    return py, cc


@pytest.mark.parametrize("ctrl", [
    LQRController(P), LQRController(P, reference="velocity"),
    LQRController(P, reference="literal"), LQRController(P, discrete=True),
    PFLController(P), PFLController(P, mode="zero_input"),
    PFLController(P, variant="paper_literal"),
], ids=repr)
def test_balance_and_velocity_bitwise(ctrl):
    cfg = SimConfig(duration=4.0, control_dt=2e-3, record_every=3)
    py, cc = both(WIPPlant(P), ctrl, (0.4, 0.3), cfg, WIPState(rho=0.08, v=-0.2))
    assert py.status == "completed"
    assert_same(py, cc)


def test_fall_and_saturation_and_model_mismatch_bitwise():
    weak = P.replace(torque_limit=15.0)
    ctrl = PFLController(P.replace(body_mass=90.0, ground_damping=0.1))
    py, cc = both(WIPPlant(weak), ctrl, (1.0, 0.0), SimConfig(duration=5.0),
                  WIPState(rho=0.3))
    assert py.status == "fell" and "fall_limit" in py.message
    assert_same(py, cc)


def test_diverged_controller_message_matches():
    ctrl = LQRController(P)
    ctrl.K = ctrl.K * np.inf  # non-finite torque on the first call
    with np.errstate(invalid="ignore"):
        py, cc = both(WIPPlant(P), ctrl, (0.0, 0.0), SimConfig(duration=1.0),
                      WIPState(rho=0.1))
    assert py.status == "diverged" and "non-finite" in py.message
    assert_same(py, cc)


def test_unicycle_constant_velocity_bitwise():
    plant = UnicyclePlant(v_limit=0.3, omega_limit=0.5)
    py, cc = both(plant, None, (0.5, 0.7), SimConfig(duration=3.0), WIPState(psi=0.2))
    assert py.status == "completed"
    assert_same(py, cc)


@pytest.mark.parametrize("plant, ctrl, t_done", [
    (UnicyclePlant(), None, 59.46),      # at rest at the goal (the paper's instant: 58.96)
    (WIPPlant(P), LQRController(P), 60.92),   # (60.42)
    (WIPPlant(P), PFLController(P), 68.18),   # (56.44: still at 0.24 m/s there)
], ids=["kinematic", "lqr", "pfl"])
def test_annulus_visual_servo_bitwise(plant, ctrl, t_done):
    py, cc = both(plant, ctrl, _annulus_source(), SimConfig(duration=150), ANNULUS_START)
    assert py.status == cc.status == "done"
    assert cc.t_end == pytest.approx(t_done, abs=1e-9)
    assert_same(py, cc)


@pytest.mark.parametrize("kw", [
    {"method": "first_order"}, {"method": "raw", "theta_source": "true"},
    {"noise": VisionNoise(latency_frames=2)},
], ids=["first_order", "raw_true_theta", "latency"])
def test_visual_servo_variants_bitwise(kw):
    cfg = SimConfig(duration=12.0)
    py, cc = both(WIPPlant(P), PFLController(P), _annulus_source(**kw), cfg, ANNULUS_START)
    assert_same(py, cc)


def test_lost_landmark_matches():
    away = WIPState(x=3.0, y=-3.0, psi=-math.pi / 4)  # facing away from the landmark
    py, cc = both(WIPPlant(P), LQRController(P), _annulus_source(), SimConfig(duration=5.0),
                  away)
    assert py.status == "lost_landmark"
    assert_same(py, cc)


def test_noise_same_seed_same_bits_and_batch_lane():
    src = _annulus_source(noise=VisionNoise(pixel_std=1.0, range_std=0.02, pitch_std=0.005,
                                            dropout=0.05))
    cfg = SimConfig(duration=8.0, seed=7)
    a = run_compiled(WIPPlant(P), PFLController(P), src, cfg, ANNULUS_START)
    b = run_compiled(WIPPlant(P), PFLController(P), src, cfg, ANNULUS_START)
    assert_same(a, b)
    c = run_compiled(WIPPlant(P), PFLController(P), src, cfg.replace(seed=8), ANNULUS_START)
    assert not np.array_equal(a.frames["h0"], c.frames["h0"], equal_nan=True)
    batch = run_batch(WIPPlant(P), PFLController(P), src, cfg, [ANNULUS_START] * 3,
                      seeds=[8, 7, 7])
    for i in (1, 2):
        assert batch.status[i] == a.status
        assert np.array_equal(batch.final_state[i], a.states[-1])
    assert np.array_equal(batch.final_state[0], c.states[-1])


def test_batch_lanes_equal_single_runs():
    rng = np.random.default_rng(3)
    n = 12
    S0 = np.zeros((n, 9))
    S0[:, 3] = rng.uniform(-0.5, 0.5, n)
    S0[:, 4] = rng.uniform(-0.5, 0.5, n)
    ctrls = [PFLController(P, k_rho=0.05 + 0.01 * i) if i % 2 else
             LQRController(P.replace(body_mass=70.0 + i)) for i in range(n)]
    plants = [WIPPlant(P.replace(torque_limit=10.0 + 8 * i)) for i in range(n)]
    cfg = SimConfig(duration=3.0, record_every=2)
    batch = run_batch(plants, ctrls, (0.3, -0.2), cfg, S0)
    serial = run_batch(plants, ctrls, (0.3, -0.2), cfg, S0, parallel=False)
    assert np.array_equal(batch.final_state, serial.final_state, equal_nan=True)
    assert len(set(batch.status)) > 1  # some fall, some complete
    for i in range(n):
        res = simulate(plants[i], ctrls[i], S0[i], (0.3, -0.2), cfg)
        s = res.summary()
        assert batch.status[i] == res.status
        assert batch.t_end[i] == res.t_end
        assert np.array_equal(batch.final_state[i], res.states[-1])
        assert batch.max_abs_rho[i] == s["max_abs_rho"]
        assert batch.max_abs_tau[i] == s["max_abs_tau"]
        assert batch.rms_rho[i] == pytest.approx(s["rms_rho"], rel=1e-12)


def test_batch_annulus_lanes():
    plants = [UnicyclePlant(), WIPPlant(P), WIPPlant(P)]
    ctrls = [None, LQRController(P), PFLController(P)]
    refs = [_annulus_source() for _ in range(3)]
    batch = run_batch(plants, ctrls, refs, SimConfig(duration=150),
                      [ANNULUS_START] * 3)
    assert list(batch.status) == ["done"] * 3
    np.testing.assert_allclose(batch.t_end, [59.46, 60.92, 68.18], atol=1e-9)
    assert list(batch.servo_mode) == ["DONE"] * 3
    assert batch.counts() == {"done": 3}


def test_packed_rows_can_be_edited():
    ep = pack_episode(WIPPlant(P), PFLController(P), (0.5, 0.0), SimConfig(duration=2.0))
    from dataclasses import replace

    from wipservo.sim import layout as lay

    back = replace(ep, P=ep.P.copy())
    back.P[lay.P_CONST_V] = -0.5
    out = run_batch_packed([ep, back], np.zeros((2, 9)), [0, 0])
    assert out.final_state[0, 4] > 0.2 > -0.2 > out.final_state[1, 4]


def test_unsupported_components_are_named():
    def user_ctrl(t, s, v, w):
        return 0.0, 0.0

    reason = compile_reason(WIPPlant(P), user_ctrl, (0.0, 0.0))
    assert reason is not None and "controller" in reason
    with pytest.raises(NotCompilableError, match="controller"):
        run_compiled(WIPPlant(P), user_ctrl)
    res = simulate(WIPPlant(P), user_ctrl, WIPState(rho=0.05), engine="auto",
                   config=SimConfig(duration=0.5))
    assert res.meta["engine"] == "python"
    with pytest.raises(ValueError, match="engine"):
        simulate(WIPPlant(P), user_ctrl, engine="fast")


def test_simulate_engine_compiled():
    res = simulate(WIPPlant(P), PFLController(P), WIPState(rho=0.05), (0.2, 0.0),
                   SimConfig(duration=1.0), engine="compiled")
    assert res.status == "completed" and res.meta["engine"] == "compiled"


def test_python_functions_stay_plain_python():
    """Registering for numba does not change what the Python path calls."""
    import wipservo.sim._jit as jit
    from wipservo.sim import episode, stages

    fns = jit.jitable_functions()
    assert any(f is episode.tick for f in fns) and any(f is stages.sense for f in fns)
    assert type(episode.tick).__name__ == "function"
    assert all(type(f).__name__ == "function" for f in fns)


def test_cpython_hypot_port():
    from wipservo.sim._jit import cpython_hypot as py_hypot

    rng = np.random.default_rng(0)
    xs = rng.uniform(-10, 10, (2000, 2)) * 10.0 ** rng.integers(-300, 300, (2000, 1))
    for a, b in xs:
        assert py_hypot(a, b) == math.hypot(a, b)
    for a, b in ((0.0, 0.0), (3.0, 4.0), (5e-324, 1e-310), (math.inf, math.nan)):
        assert py_hypot(a, b) == math.hypot(a, b)
    assert math.isnan(py_hypot(math.nan, 1.0))


@pytest.mark.parametrize("state0, overflow", [
    # the plant's trigonometry is the branch-free trig.sincos (no math.sin): an infinite
    # argument gives NaN on both engines instead of raising, so this is plain divergence
    (WIPState(rho=0.1, omega=1e200, v=1e200), False),
    (WIPState(rho=0.1, x=1.7e308, v=1e308), False),    # plain overflow of x to inf
])
def test_diverged_plant_status_and_message(state0, overflow):
    with np.errstate(all="ignore"):
        py, cc = both(WIPPlant(P), LQRController(P), (0.0, 0.0), SimConfig(duration=1.0),
                      state0)
    assert py.status == "diverged"
    assert ("overflow in the plant step" in py.message) == overflow
    assert_same(py, cc)
