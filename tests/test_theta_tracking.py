"""Image-based theta_tilde: triangulation candidates, the frame-to-frame tracker, and the
annulus task under pixel noise (design: ThetaTracking, [RECONSTRUCTED])."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wipservo import WIPParams
from wipservo.control.pfl import PFLController
from wipservo.control.servo import SwitchedServoController
from wipservo.experiments.annulus import run_annulus
from wipservo.experiments.study import run_one, run_study
from wipservo.params import CameraParams
from wipservo.params.landmark import LandmarkParams
from wipservo.sim import (
    SimConfig,
    ThetaTracking,
    VisionNoise,
    VisualServoSource,
    WIPPlant,
    WIPState,
    simulate,
)
from wipservo.vision import (
    estimate_theta_candidates,
    estimate_theta_error,
    track_theta_error,
    triangulate_theta_candidates,
    triangulate_theta_error,
    wrap_angle,
)

B = 0.3
NOISE = {"pixel_std": 0.5, "latency_frames": 1}


def _bearings(r: float, theta_err: float, psi_off: float = 0.0) -> tuple[float, float, float]:
    """Bearings of centre, + and - column for a level camera on the axle (landmark facing
    +y at the origin; robot at polar angle theta = theta_err + pi/2, heading psi)."""
    th = theta_err + math.pi / 2
    x, y = r * math.cos(th), r * math.sin(th)
    psi = th + math.pi + psi_off
    out = []
    for px in (0.0, -B / 2, B / 2):  # t_L = (-1, 0): + column at x = -b/2
        dx, dy = px - x, -y
        f = math.cos(psi) * dx + math.sin(psi) * dy
        left = -math.sin(psi) * dx + math.cos(psi) * dy
        out.append(math.atan2(left, f))
    return out[0], out[1], out[2]


@pytest.mark.parametrize("r", [1.5, 2.5, 4.0])
@pytest.mark.parametrize("deg", [-170, -135, -90, -60, -30, -10, 10, 45, 100, 150])
def test_candidates_contain_exact_root_and_keep_old_api(r, deg):
    th = math.radians(deg)
    bc, bp, bm = _bearings(r, th, psi_off=0.2)
    th1, res1, th2, res2, q = triangulate_theta_candidates(bc, bp, bm, r, B, 0.0)
    assert th1 == triangulate_theta_error(bc, bp, bm, r, B, 0.0)  # bit for bit
    assert abs(wrap_angle(th1 - th)) < 1e-9 and abs(res1) < 1e-9
    assert 0.0 <= q <= 1.0
    if math.isfinite(th2):  # the other root: (nearly) the mirror -theta, worse residual
        assert abs(res2) >= abs(res1)
        assert abs(wrap_angle(th2 + th)) < 0.6
    assert estimate_theta_candidates(bc, bp, bm, r, B) == pytest.approx(
        (th1, res1, th2, res2, q), nan_ok=True)
    assert estimate_theta_error(bc, bp, bm, r, B) == th1


def test_quality_is_one_edge_on_and_small_face_on():
    assert triangulate_theta_candidates(*_bearings(3.0, -math.pi / 2), 3.0, B, 0.0)[4] == \
        pytest.approx(1.0, abs=1e-6)
    assert triangulate_theta_candidates(*_bearings(3.0, 0.05), 3.0, B, 0.0)[4] < 0.1


def test_candidates_validation():
    with pytest.raises(ValueError, match="r"):
        estimate_theta_candidates(0.0, 0.01, -0.01, -1.0)


def test_tracker_noise_free_model_is_plain_triangulation_and_dead_reckons():
    st = (math.nan, math.nan, 0.0, 0.0, 0.0, math.nan)
    *st, out = track_theta_error(*st, 0.0, 0.0, 0.1, 3.0, B, -1.0, 0.0, 1.2, 1e-3,
                                 0.0, 0.01, 0.4, 3.0, 6.9, 100.0)
    assert out == -1.0 and st[3] == 2.0  # locked at once
    *st, out = track_theta_error(*st, 0.02, 0.0, 0.1, 3.0, B, -0.9, 0.0, 0.9, 1e-3,
                                 0.0, 0.01, 0.4, 3.0, 6.9, 100.0)
    assert out == -0.9
    # no measurement: prediction theta_dot = v sin(beta) / r over the frame period
    *st, out = track_theta_error(*st, 0.04, 0.4, 0.3, 2.0, B, math.nan, math.nan, math.nan,
                                 math.nan, 0.0, 0.01, 0.4, 3.0, 6.9, 100.0)
    assert out == pytest.approx(-0.9 + 0.4 * math.sin(0.3) / 2.0 * 0.02, abs=1e-15)


def test_tracker_resolves_the_mirror_before_reporting():
    rng = np.random.default_rng(1)
    r, th = 4.0, math.radians(-135.0)
    sig = 0.5 / 600.0
    st = (math.nan, math.nan, 0.0, 0.0, 0.0, math.nan)
    outs = []
    wrong_first = 0
    for k in range(60):
        bc, bp, bm = (b + sig * rng.standard_normal() for b in _bearings(r, th))
        cand = triangulate_theta_candidates(bc, bp, bm, r, B, 0.0)
        wrong_first += abs(wrap_angle(cand[0] - th)) > 1.0
        *st, out = track_theta_error(*st, 0.02 * k, 0.0, bc, r, B, *cand[:4], sig, 0.01,
                                     0.4, 3.0, 6.9, 100.0)
        outs.append(out)
    assert wrong_first > 5  # the plain root choice flips under 0.5 px noise
    locked = [o for o in outs if math.isfinite(o)]
    assert locked and all(abs(wrap_angle(o - th)) < 0.05 for o in locked)


def test_tracking_options_validated():
    with pytest.raises(ValueError, match="min_quality"):
        ThetaTracking(min_quality=2.0)
    with pytest.raises(ValueError, match="nope"):
        ThetaTracking.from_dict({"nope": 1})
    assert ThetaTracking.from_dict(ThetaTracking().to_dict()) == ThetaTracking()


@pytest.mark.parametrize("plant, t_goal, t_done", [("kinematic", 58.96, 59.46),
                                                   ("lqr", 60.42, 60.92), ("pfl", 56.44, 68.18)])
def test_noise_free_annulus_unchanged(plant, t_goal, t_done):
    """The paper's instants (first inside the goal tolerances) as before the measurement
    path; done is at rest there, settle_time (0.5 s) after the robot stopped."""
    res = run_annulus(plant, engine="auto")
    assert res.status == "done"
    assert res.meta["metrics"]["goal_time"] == pytest.approx(t_goal, abs=1e-9)
    assert res.t_end == pytest.approx(t_done, abs=1e-9)
    assert abs(res.meta["metrics"]["final_e_theta"]) < 0.03


@pytest.mark.parametrize("tracking", [ThetaTracking(pixel_std=0.5),
                                      ThetaTracking(enabled=False)],
                         ids=["kalman_path", "disabled"])
def test_compiled_tracker_bitwise(tracking):
    """The Kalman path (estimator assuming 0.5 px, noise-free camera: no random numbers)
    and the disabled tracker are bit-identical in the compiled kernel."""
    pytest.importorskip("numba")
    from wipservo.sim.compiled import run_compiled

    p = WIPParams.segway_rmp200()
    src = VisualServoSource(SwitchedServoController(), CameraParams.for_robot(p),
                            LandmarkParams(), p, theta_tracking=tracking)
    s0 = WIPState(x=4 * math.cos(-math.pi / 4), y=4 * math.sin(-math.pi / 4),
                  psi=-math.pi / 4 + math.pi)
    cfg = SimConfig(duration=70.0)
    py = simulate(WIPPlant(p), PFLController(p), s0, src, cfg)
    cc = run_compiled(WIPPlant(p), PFLController(p), src, cfg, s0)
    cc.meta.pop("engine")
    assert py.status == cc.status == "done"
    for name in ("t", "states", "u_cmd", "u", "ref"):
        assert np.array_equal(getattr(py, name), getattr(cc, name), equal_nan=True), name
    assert list(py.frames) == list(cc.frames)
    for key in py.frames:
        assert np.array_equal(py.frames[key], cc.frames[key], equal_nan=True), key


@pytest.mark.parametrize("plant", ["pfl", "kinematic"])
def test_noisy_annulus_study_succeeds(plant):
    study = run_study("annulus", plant, n_runs=12, seed=3, perturbations=NOISE,
                      engine="auto", figure=False)
    assert study.successes >= 0.9 * study.n_runs, study.outcomes
    for row in study.runs:
        assert row["status"] == "done" and abs(row["final_e_theta"]) <= 0.1


@pytest.mark.parametrize("engine", ["auto", "python"])
def test_noisy_estimate_never_jumps(engine):
    for seed in range(2 if engine == "python" else 4):
        res = run_one("annulus", "pfl", NOISE, seed=seed, engine=engine)
        assert res.status == "done"
        th, tt = res.frames["theta_err"], res.frames["theta_err_true"]
        ok = np.isfinite(th)
        assert ok.sum() > 1000 and np.all(ok[np.argmax(ok):])  # nan only while acquiring
        assert np.max(np.abs(np.diff(th[ok]))) < 0.2
        assert np.max(np.abs(wrap_angle_arr(th[ok] - tt[ok]))) < 0.1


def wrap_angle_arr(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def test_disabled_tracker_reproduces_the_failure():
    """Without tracking the plain root choice flips under 0.5 px noise (the defect)."""
    pytest.importorskip("numba")
    from wipservo.sim.compiled import run_compiled

    p = WIPParams.segway_rmp200()
    src = VisualServoSource(SwitchedServoController(), CameraParams.for_robot(p),
                            LandmarkParams(), p, noise=VisionNoise(**NOISE),
                            theta_tracking=ThetaTracking(enabled=False))
    s0 = WIPState(x=4 * math.cos(-math.pi / 4), y=4 * math.sin(-math.pi / 4),
                  psi=-math.pi / 4 + math.pi)
    res = run_compiled(WIPPlant(p), PFLController(p), src, SimConfig(duration=150.0), s0)
    th, tt = res.frames["theta_err"], res.frames["theta_err_true"]
    ok = np.isfinite(th)
    assert np.max(np.abs(wrap_angle_arr(th[ok] - tt[ok]))) > 1.0
