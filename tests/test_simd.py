"""The branch-free sincos and the SIMD lockstep batch kernel."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wipservo import WIPParams
from wipservo.control.lqr import LQRController
from wipservo.control.pfl import PFLController
from wipservo.dynamics.trig import sincos
from wipservo.sim import SimConfig, VisualServoSource, WIPPlant, WIPState, simulate
from wipservo.sim._kernel import F_CONST_V, F_CONST_W
from wipservo.sim.compiled import pack_episode, run_batch_packed, simd_reason

P = WIPParams.segway_rmp200()


def _ulps(a: np.ndarray, ref: np.ndarray) -> np.ndarray:
    return np.abs(a - ref) / np.spacing(np.abs(ref))


@pytest.fixture(scope="module")
def nb_sincos():
    from numba import njit

    from wipservo.sim import _kernel  # noqa: F401 - registers sincos with numba

    @njit
    def run(x, s, c):
        for i in range(x.size):
            s[i], c[i] = sincos(x[i])

    def call(x):
        s, c = np.empty_like(x), np.empty_like(x)
        run(x, s, c)
        return s, c

    return call


def test_sincos_accuracy(nb_sincos):
    rng = np.random.default_rng(1)
    k = np.arange(-640, 641) * (math.pi / 2)
    near = np.concatenate([k, np.nextafter(k, np.inf), np.nextafter(k, -np.inf),
                           k + np.spacing(k) * rng.integers(-1000, 1000, k.size)])
    for x in (rng.uniform(-1e3, 1e3, 1_000_000), near[near != 0.0],
              rng.uniform(-math.pi / 4, math.pi / 4, 100_000), np.array([0.0, 1e-300])):
        s, c = nb_sincos(x)
        rs = np.array([math.sin(v) for v in x])
        rc = np.array([math.cos(v) for v in x])
        assert _ulps(s, rs).max() <= 1.0 and _ulps(c, rc).max() <= 1.0


def test_sincos_python_equals_compiled(nb_sincos):
    rng = np.random.default_rng(2)
    x = np.concatenate([rng.uniform(-1e3, 1e3, 20_000), rng.standard_normal(5000) * 1e-3,
                        np.arange(-50, 51) * (math.pi / 2)])
    s, c = nb_sincos(x)
    py = np.array([sincos(float(v)) for v in x])
    assert np.array_equal(py[:, 0].view(np.int64), s.view(np.int64))
    assert np.array_equal(py[:, 1].view(np.int64), c.view(np.int64))
    assert sincos(0.0) == (0.0, 1.0)
    assert all(math.isnan(v) for v in sincos(math.inf))


def _batch(ctrl, cfg, n, rng, ref=(0.5, 0.2)):
    ip, fp = pack_episode(WIPPlant(P), ctrl, ref, cfg)
    IP, FP = np.repeat(ip[None], n, 0), np.repeat(fp[None], n, 0)
    FP[:, F_CONST_V] = rng.uniform(-1.0, 1.0, n)   # per-lane constant command
    FP[:, F_CONST_W] = rng.uniform(-0.5, 0.5, n)
    S0 = np.zeros((n, 9))
    S0[:, 3] = rng.uniform(-0.1, 0.1, n)
    S0[:, 2] = rng.uniform(-3.0, 3.0, n)
    S0[:, 4] = rng.uniform(-0.5, 0.5, n)
    S0[0, 3] = 0.9                           # falls at once
    S0[1, 3] = 0.45                          # falls later (or not)
    return IP, FP, S0


@pytest.mark.parametrize("name, ctrl, cfg", [
    ("lqr", LQRController(P), SimConfig(duration=2.0)),
    ("pfl", PFLController(P), SimConfig(duration=2.0)),
    ("pfl-literal", PFLController(P, variant="paper_literal"),
     SimConfig(duration=1.0, control_dt=0.002, record_every=3)),
])
def test_simd_equals_episode_kernel(name, ctrl, cfg):
    rng = np.random.default_rng(3)
    IP, FP, S0 = _batch(ctrl, cfg, 70, rng)          # 70: one full block and a short one
    assert simd_reason(IP, FP) is None
    ep = run_batch_packed(IP, FP, S0, layout="episode")
    sd = run_batch_packed(IP, FP, S0, layout="simd")
    assert np.array_equal(ep.final_state, sd.final_state, equal_nan=True)
    for f in ("status_code", "t_end", "max_abs_rho", "rms_rho", "max_abs_tau", "n_steps"):
        assert np.array_equal(getattr(ep, f), getattr(sd, f), equal_nan=True), f
    assert ep.status[0] == "fell" and np.sum(ep.status == "completed") > 60


def test_simd_lane_equals_python_simulator():
    rng = np.random.default_rng(4)
    cfg = SimConfig(duration=0.3)
    for ctrl in (LQRController(P), PFLController(P)):
        IP, FP, S0 = _batch(ctrl, cfg, 5, rng)
        sd = run_batch_packed(IP, FP, S0, layout="simd")
        for i in (0, 2, 4):
            ref = (float(FP[i, F_CONST_V]), float(FP[i, F_CONST_W]))
            c = type(ctrl)(P)
            py = simulate(WIPPlant(P), c, WIPState.from_array(S0[i]), ref, cfg, engine="python")
            assert py.status == sd.status[i]
            assert np.array_equal(py.states[-1], sd.final_state[i])


def test_simd_rejects_what_it_cannot_run():
    from wipservo.control.servo import SwitchedServoController
    from wipservo.params import CameraParams
    from wipservo.params.landmark import LandmarkParams

    src = VisualServoSource(SwitchedServoController(), CameraParams.for_robot(P),
                            LandmarkParams(), P)
    ip, fp = pack_episode(WIPPlant(P), PFLController(P), src, SimConfig(duration=1.0))
    assert "constant" in simd_reason(ip[None], fp[None])
    with pytest.raises(ValueError, match="layout='simd'"):
        run_batch_packed(ip[None], fp[None], np.zeros((1, 9)), layout="simd")
    ip1, fp1 = pack_episode(WIPPlant(P), PFLController(P), (0.0, 0.0), SimConfig(duration=1.0))
    ip2, fp2 = pack_episode(WIPPlant(P.replace(body_mass=50.0)), PFLController(P),
                            (0.0, 0.0), SimConfig(duration=1.0))
    assert simd_reason(np.stack([ip1, ip2]), np.stack([fp1, fp2])) is not None
