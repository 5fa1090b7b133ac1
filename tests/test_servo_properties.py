"""Property tests of the switched servo over hundreds of seeded starts (issue 10).

Every ``done`` must be at the goal, checked on the *true* final plant state (not on the
controller's own measurements): |r - r*|, |theta - theta*| and |beta| within the stated
DONE tolerances. The starts put extra density within 1 deg of the point opposite the goal,
where theta_tilde crosses +-pi. The compiled batch engine runs them (a run stops at DONE).
``python tools/verify_guard.py 2000`` runs the same start generator on 2,000 starts per
plant (minutes; its result is ``benchmarks/verify_guard_2000.json``); here 500 keep CI
short and still put more than a quarter of them near the crossing.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from wipservo.control.servo import (
    DONE,
    FINAL,
    G_EPS_TH_DONE,
    M_INIT,
    M_MODE,
    M_SIGMA,
    N_MEM,
    ROT,
    SPIRAL,
    ServoParams,
    servo_law,
)
from wipservo.experiments.annulus import AnnulusTask, default_servo, start_state
from wipservo.experiments.controllers import make_controller
from wipservo.params import CameraParams, WIPParams
from wipservo.sim import SimConfig, UnicyclePlant, VisualServoSource, WIPPlant
from wipservo.sim.compiled import pack_episode, run_batch_packed

P = WIPParams.segway_rmp200()
CAM = CameraParams.for_robot(P)
N_STARTS = 500


def random_starts(task: AnnulusTask, n: int, seed: int = 10) -> tuple[np.ndarray, ...]:
    """r0 uniform in the annulus; theta0 uniform on the circle, 30 % of them within 1 deg
    of the point opposite the goal; beta0 uniform in [-beta_s, beta_s]."""
    rng = np.random.default_rng(seed)
    sp = task.servo
    r0 = rng.uniform(sp.r_min, sp.r_max, n)
    near = rng.random(n) < 0.3
    opposite = task.landmark.facing + math.pi
    th0 = np.where(near, opposite + np.radians(rng.uniform(-1.0, 1.0, n)),
                   rng.uniform(-math.pi, math.pi, n))
    b0 = rng.uniform(-sp.beta_s, sp.beta_s, n)
    return r0, th0, b0, near


def goal_errors(task: AnnulusTask, states: np.ndarray) -> tuple[np.ndarray, ...]:
    """True e_r, e_theta, e_beta of plant states (x, y, psi in columns 0-2)."""
    lx, ly = task.landmark.position_xy
    ang = np.arctan2(states[:, 1] - ly, states[:, 0] - lx)
    e_r = np.hypot(states[:, 0] - lx, states[:, 1] - ly) - task.servo.r_star
    e_th = (ang - task.landmark.facing + np.pi) % (2 * np.pi) - np.pi
    e_b = (ang + np.pi - states[:, 2] + np.pi) % (2 * np.pi) - np.pi
    return e_r, e_th, e_b


def run_starts(plant: str, task: AnnulusTask, r0: np.ndarray, th0: np.ndarray,
               b0: np.ndarray):
    """All starts of one plant in one compiled batch."""
    from wipservo.experiments.annulus import with_guard_model

    cfg = SimConfig().replace(duration=task.duration)
    task = with_guard_model(task, plant, P, None, cfg)
    ctrl = make_controller(plant, P, None, cfg.control_dt)
    src = VisualServoSource(default_servo(task, CAM, P), CAM, task.landmark, P,
                            **task.source_options())
    pl = UnicyclePlant(P.wheel_radius, P.track_width) if plant == "kinematic" else WIPPlant(P)
    ep = pack_episode(pl, ctrl, src, cfg)
    s0 = np.array([start_state(task.replace(r0=a, theta0=b, beta0=c)).to_array()
                   for a, b, c in zip(r0, th0, b0, strict=True)])
    n = len(r0)
    return run_batch_packed([ep] * n, s0, [cfg.seed] * n)


@pytest.mark.slow
@pytest.mark.parametrize("guard", ["paper", "predictive"])
@pytest.mark.parametrize("plant", ["kinematic", "lqr", "pfl"])
def test_every_done_is_at_the_goal_and_at_rest(plant, guard):
    """Judged on the true final state, independently of the loop's own end rule: every
    done within the servo's goal tolerances (plus the estimation error, < 5e-3 rad for the
    noise-free triangulation) and at rest (the task's rest bounds on the true speed)."""
    base = AnnulusTask()
    task = base.replace(servo=base.servo.replace(guard=guard))
    sp = task.servo
    r0, th0, b0, near = random_starts(task, N_STARTS)
    batch = run_starts(plant, task, r0, th0, b0)
    done = batch.status == "done"
    e_r, e_th, e_b = goal_errors(task, batch.final_state)
    v, w = batch.final_state[:, 4], batch.final_state[:, 5]
    assert np.all(np.abs(e_r[done]) < sp.eps_r + 1e-3)
    assert np.all(np.abs(e_b[done]) < sp.eps_beta + 1e-3)
    false_done = done & (np.abs(e_th) >= sp.eps_theta_done + 5e-3)
    assert not false_done.any(), [(r0[i], math.degrees(th0[i]), math.degrees(b0[i]), e_th[i])
                                  for i in np.flatnonzero(false_done)[:5]]
    # at rest as the task declares it (the servo's own test is the mean measured speed
    # over its settle window, v_rest 0.01 m/s: the LQR ends with |v| up to 0.013 m/s)
    moving = done & ((np.abs(v) > task.rest_tol_v) | (np.abs(w) > task.rest_tol_omega))
    assert not moving.any(), [(v[i], w[i]) for i in np.flatnonzero(moving)[:5]]
    # the starts near the point opposite the goal are there and (noise-free) all succeed
    assert near.sum() > 0.25 * N_STARTS
    assert done.all(), batch.counts()


def test_opposite_start_is_not_a_false_done():
    """The issue's reproduction: theta0 = -90 deg, LQR and PFL ended 'done' at e_theta = pi."""
    task = AnnulusTask(theta0=-math.pi / 2)
    for plant in ("lqr", "pfl"):
        batch = run_starts(plant, task, np.array([task.r0]), np.array([task.theta0]),
                           np.array([0.0]))
        e_r, e_th, _ = goal_errors(task, batch.final_state)
        assert batch.status[0] == "done"
        assert abs(e_th[0]) < task.servo.eps_theta_done + 5e-3
        assert batch.t_end[0] > 50.0  # it went round, it did not stop after 8-16 s


def _law(g, m, t, beta, r, th, v=0.0):
    return servo_law(g, m, t, beta, r, th, v, 0.0)


def test_progress_guard_ignores_a_crossing_of_pi():
    """SPIRAL with sigma = +1 (theta_tilde just above -pi): a step back across -pi makes the
    wrapped theta_tilde ~ +pi, which the paper's sigma * theta_tilde >= 0 read as reached."""
    g = ServoParams().gains()
    m = np.zeros(N_MEM)
    th = -math.pi + 1e-3
    _law(g, m, 0.0, 0.0, 4.0, th)
    assert m[M_SIGMA] == 1.0 and m[M_MODE] == ROT
    beta_t = m[1]
    _law(g, m, 0.02, beta_t, 4.0, th)
    assert m[M_MODE] == SPIRAL
    _law(g, m, 0.04, beta_t, 4.0, math.pi - 1e-3, -0.01)  # crossed -pi backwards
    assert m[M_MODE] == SPIRAL
    _law(g, m, 0.06, beta_t, 4.0, -math.pi + 2e-3)
    assert m[M_MODE] == SPIRAL


def test_done_needs_theta_and_a_converged_final_off_theta_replans():
    g = ServoParams().gains()
    m = np.zeros(N_MEM)
    _law(g, m, 0.0, 0.0, 2.5, 0.0)  # |theta| <= eps_theta: ROT(0), its guard holds -> FINAL
    assert m[M_MODE] == FINAL
    for k in range(1, 27):                   # at rest in the tolerances for settle_time
        assert m[M_MODE] == FINAL
        _law(g, m, 0.02 * k, 0.0, 2.5, 0.0)
    assert m[M_MODE] == DONE
    m = np.zeros(N_MEM)
    _law(g, m, 0.0, 0.0, 2.5, 0.0)
    assert m[M_MODE] == FINAL
    off = g[G_EPS_TH_DONE] * 1.5              # r and beta converged, theta not
    _law(g, m, 0.02, 0.0, 2.5, off)
    assert m[M_MODE] == ROT and m[M_INIT] == 1.0 and m[M_SIGMA] == -1.0
    assert m[1] != 0.0                        # heading for a spiral, not for FINAL


@pytest.mark.parametrize("dwell", [0.0, 0.5])
def test_dwell_blocks_a_guard_at_the_servo_law_level(dwell):
    """ROT's guard is true from the first frame; with a dwell the switch waits for it."""
    g = ServoParams(dwell=dwell).gains()
    m = np.zeros(N_MEM)
    th = -1.0
    _law(g, m, 0.0, 0.0, 4.0, th)
    beta_t = m[1]
    assert m[M_MODE] == ROT and beta_t != 0.0
    _law(g, m, 0.02, beta_t, 4.0, th)
    if dwell == 0.0:
        assert m[M_MODE] == SPIRAL
    else:
        assert m[M_MODE] == ROT
        _law(g, m, dwell - 0.02, beta_t, 4.0, th)
        assert m[M_MODE] == ROT
        _law(g, m, dwell, beta_t, 4.0, th)
        assert m[M_MODE] == SPIRAL


@pytest.mark.slow
@pytest.mark.parametrize("plant", ["lqr", "pfl"])
def test_predictive_guard_keeps_the_annulus_and_all_dots(plant):
    """The predictive guard on the balancing robot: r within [r_min - 0.05, r_max + 0.05]
    and all 5 dots inside the image (counted from the raw image coordinates) in every
    frame, every run done at the goal. A sample of the property starts (the full 2,000:
    ``python tools/verify_guard.py``); the paper's guard on the same starts breaks them."""
    from wipservo.experiments.annulus import run_annulus

    base = AnnulusTask()
    task = base.replace(servo=base.servo.replace(guard="predictive"))
    r0, th0, b0, _ = random_starts(task, 60, seed=11)
    worst_paper = 0.0
    for a, b, c in zip(r0, th0, b0, strict=True):
        m = run_annulus(plant, task=task.replace(r0=a, theta0=b, beta0=c)).meta["metrics"]
        assert m["status"] == "done", (a, b, c, m["message"])
        assert m["annulus_violation_m"] <= 0.05, (a, b, c)
        assert m["min_dots_in_image"] == 5 and m["fov_kept"], (a, b, c)
        assert abs(m["final_e_theta"]) < task.servo.eps_theta_done + 5e-3
    for a, b, c in zip(r0[:5], th0[:5], b0[:5], strict=True):
        m = run_annulus(plant, task=base.replace(r0=a, theta0=b, beta0=c)).meta["metrics"]
        worst_paper = max(worst_paper, m["annulus_violation_m"])
    assert worst_paper > 0.1  # the test can fail: the paper's rules leave the annulus


def test_guard_model_and_defaults():
    from wipservo.experiments.annulus import guard_model

    assert ServoParams().guard == "paper"
    with pytest.raises(ValueError, match="guard"):
        ServoParams(guard="clever")
    cfg = SimConfig()
    assert guard_model("kinematic", P, None, cfg, 0.4)["stop_time"] == 0.0
    lqr, pfl = (guard_model(k, P, None, cfg, 0.4) for k in ("lqr", "pfl"))
    # both stop after the command; the PFL's velocity loop (k_v = 1) lags far more
    assert 0.0 < lqr["stop_distance"] < pfl["stop_distance"]
    assert lqr["yaw_lag"] < pfl["yaw_lag"]
    # the PFL's yaw loop is first order with k_omega = 3 1/s: lag 1/3 s (equations.md 3.3)
    assert pfl["yaw_lag"] == pytest.approx(1.0 / 3.0, rel=0.1)
    assert lqr["inverse_response"] > 0.0  # the WIP rolls back first to start forward


@pytest.mark.slow
@pytest.mark.parametrize("plant", ["kinematic", "lqr", "pfl"])
def test_no_start_with_the_centre_in_view_waits_forever(plant):
    """|beta0| in [0.40, 0.585] rad (the centre dot in the image, a corner column possibly
    outside it: the tracker cannot lock) and theta0 over the whole circle: ACQUIRE turns
    toward the landmark, no run times out (before, 14-16 of 40 such starts per plant
    waited at rest until the 150 s timeout)."""
    task = AnnulusTask()
    rng = np.random.default_rng(18)
    n = 240
    r0 = rng.uniform(task.servo.r_min, task.servo.r_max, n)
    th0 = rng.uniform(-math.pi, math.pi, n)
    b0 = rng.choice([-1.0, 1.0], n) * rng.uniform(0.40, 0.585, n)
    batch = run_starts(plant, task, r0, th0, b0)
    assert not np.any(batch.status == "timeout"), [
        (r0[i], th0[i], b0[i], batch.message[i]) for i in
        np.flatnonzero(batch.status == "timeout")[:5]]
    assert np.all(batch.status == "done"), batch.counts()
