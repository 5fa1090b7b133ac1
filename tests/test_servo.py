"""The switched visual-servo controller and the annulus task (equations.md 6.3-6.5)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wipservo.control.servo import (
    DONE,
    FINAL,
    M_T_GOAL,
    N_MEM,
    ROT,
    SPIRAL,
    ServoMeasurement,
    ServoParams,
    SwitchedServoController,
    servo_law,
)
from wipservo.experiments.annulus import AnnulusTask, run_annulus
from wipservo.experiments.annulus_claims import (
    criterion_c9,
    criterion_c10,
    criterion_c11,
    criterion_c12,
    criterion_c13,
    path_deviation,
)
from wipservo.params import CameraParams, WIPParams
from wipservo.sim import SimConfig

P = WIPParams.segway_rmp200()
CAM = CameraParams.for_robot(P)
# The unicycle step is exact for held inputs, so the kinematic plant can step at the frame
# rate without integration error.
KIN_CFG = SimConfig(dt=0.02, control_dt=0.02, frame_dt=0.02)


def _frames_mode(res):
    return res.frames["mode"].astype(int)


def test_kinematic_guarantees_over_200_random_starts():
    """6.5: done, landmark in view in every frame with |beta| <= max(|beta0|, beta_s),
    r inside the annulus up to one frame of motion, legs within the bound, finite time."""
    rng = np.random.default_rng(2026)
    sp = ServoParams()
    tol_r = sp.v0 * KIN_CFG.frame_dt
    for _ in range(200):
        r0 = rng.uniform(sp.r_min, sp.r_max)
        th0 = rng.uniform(-math.pi, math.pi)
        task = AnnulusTask(r0=r0, theta0=th0, duration=400.0)
        res = run_annulus("kinematic", task=task, config=KIN_CFG)
        m = res.meta["metrics"]
        assert res.status == "done", (r0, th0, res.message)
        assert np.all(res.frames["n_visible"] == 5)
        assert m["max_abs_beta"] <= sp.beta_s + 1e-3 < CAM.half_fov_h
        assert sp.r_min - tol_r <= m["r_min"] and m["r_max"] <= sp.r_max + tol_r
        assert m["spiral_legs"] <= sp.max_legs(th0 - math.pi / 2)
        assert math.isfinite(m["completion_time"])


@pytest.mark.parametrize("r0", [1.5, 3.0, 4.5])
def test_start_on_a_guard_does_not_chatter(r0):
    """Starting with the bearing already on its target and r on a boundary: at most one
    switch per dwell window."""
    sp = ServoParams(dwell=0.1)
    th0 = -math.pi / 4
    d = 1.0 if r0 > 0.5 * (sp.r_min + sp.r_max) else -1.0
    beta_t = d * 1.0 * sp.beta_s       # sigma = +1 for theta0 - theta* < 0
    task = AnnulusTask(r0=r0, theta0=th0, beta0=beta_t, servo=sp)
    res = run_annulus("kinematic", task=task, config=KIN_CFG)
    assert res.status == "done"
    mode = _frames_mode(res)
    t_sw = res.frames["t"][1:][np.diff(mode) != 0]
    assert len(t_sw) >= 3
    assert np.min(np.diff(t_sw)) >= sp.dwell - 1e-9


def test_servo_law_modes_and_signs():
    sp = ServoParams()
    g, m = sp.gains(), np.zeros(N_MEM)
    # theta error negative -> travel CCW (sigma = +1); r above mid -> forward spiral
    v, w = servo_law(g, m, 0.0, 0.0, 4.0, -1.0, 0.0, 0.0)
    assert int(m[0]) == ROT and v == 0.0
    assert m[1] == pytest.approx(sp.beta_s)
    assert w == pytest.approx(-sp.k_beta * sp.beta_s)   # rotate so that beta grows
    v, w = servo_law(g, m, 0.02, sp.beta_s, 4.0, -1.0, 0.0, 0.0)
    assert int(m[0]) == SPIRAL and v == sp.v0
    v, w = servo_law(g, m, 0.04, sp.beta_s, 4.0, 0.001, 0.4, 0.0)      # theta reached
    assert int(m[0]) == ROT and m[1] == 0.0
    servo_law(g, m, 0.06, 0.0, 4.0, 0.001, 0.0, 0.0)
    assert int(m[0]) == FINAL
    v, w = servo_law(g, m, 0.08, 0.0, 4.0, 0.001, 0.0, 0.0)
    assert v == pytest.approx(min(sp.k_r * (4.0 - sp.r_star), sp.v0))
    servo_law(g, m, 0.1, 0.0, sp.r_star + 0.001, 0.0, 0.0, 0.0)
    assert int(m[0]) == FINAL      # in the tolerances, but not yet at rest for settle_time
    n = round(sp.settle_time / 0.02)
    for k in range(1, n):
        servo_law(g, m, 0.1 + 0.02 * k, 0.0, sp.r_star + 0.001, 0.0, 0.0, 0.0)
        assert int(m[0]) == FINAL
    servo_law(g, m, 0.1 + 0.02 * n, 0.0, sp.r_star + 0.001, 0.0, 0.0, 0.0)
    assert int(m[0]) == DONE


def _final(sp):
    g, m = sp.gains(), np.zeros(N_MEM)
    servo_law(g, m, 0.0, 0.0, sp.r_star, 0.0, 0.0, 0.0)   # |theta| <= eps_theta: FINAL next
    servo_law(g, m, 0.02, 0.0, sp.r_star + 0.5, 0.0, 0.0, 0.0)
    assert int(m[0]) == FINAL
    return g, m


@pytest.mark.parametrize("v, w", [(0.05, 0.0), (0.0, 0.05), (-0.02, 0.0), (0.0, -0.03)])
def test_done_needs_rest(v, w):
    """In the goal tolerances while still moving (mean measured |v| >= v_rest or |omega|
    >= omega_rest over the settle window): never DONE, however long."""
    sp = ServoParams()
    g, m = _final(sp)
    for k in range(200):
        servo_law(g, m, 0.04 + 0.02 * k, 0.0, sp.r_star + 0.001, 0.0, v, w)
        assert int(m[0]) == FINAL
    assert m[M_T_GOAL] == pytest.approx(0.04)   # the paper's instant is kept
    # rest resets the settle timer: settle_time after the robot stopped, not before
    t0 = 0.04 + 0.02 * 200
    k = 0
    while int(m[0]) != DONE:
        servo_law(g, m, t0 + 0.02 * k, 0.0, sp.r_star + 0.001, 0.0, 0.0, 0.0)
        k += 1
    # a window that held moving frames ends moving: the next one, all at rest, ends DONE
    assert sp.settle_time - 1e-9 <= 0.02 * (k - 1) <= 2 * sp.settle_time + 0.02 + 1e-9


def test_leaving_the_tolerance_restarts_the_settle_time():
    sp = ServoParams()
    g, m = _final(sp)
    servo_law(g, m, 1.0, 0.0, sp.r_star, 0.0, 0.0, 0.0)
    servo_law(g, m, 1.3, 0.0, sp.r_star + 2 * sp.eps_r, 0.0, 0.0, 0.0)   # out of range
    servo_law(g, m, 1.4, 0.0, sp.r_star, 0.0, 0.0, 0.0)
    servo_law(g, m, 1.6, 0.0, sp.r_star, 0.0, 0.0, 0.0)
    assert int(m[0]) == FINAL              # 0.2 s at rest since re-entering, not 0.6
    servo_law(g, m, 1.9, 0.0, sp.r_star, 0.0, 0.0, 0.0)
    assert int(m[0]) == DONE


@pytest.mark.parametrize("final", ["A", "B"])
def test_final_on_the_wrong_side_replans_in_both_variants(final):
    """Converged in r and beta with theta_tilde outside eps_theta_done: a re-plan, never
    DONE (FINAL B used to have its own done test)."""
    from wipservo.control.servo import final_b_update

    sp = ServoParams(final=final)
    g, m = _final(sp)
    for k in range(60):
        v, w = servo_law(g, m, 0.04 + 0.02 * k, 0.0, sp.r_star, 0.3, 0.0, 0.0)
        if final == "B" and int(m[0]) == FINAL:
            v, w = final_b_update(g, m, 0.0, 0.1, 0.0)
        assert int(m[0]) != DONE
    assert int(m[0]) in (ROT, SPIRAL)


def test_predictive_rot_hands_over_only_at_rest():
    """Predictive guard: ROT at its target bearing but the measured speed above v_stop
    stays in ROT (a looser stop test fails here)."""
    sp = ServoParams(guard="predictive", stop_time=1.0, stop_pad=0.05, yaw_lag=0.0)
    g, m = sp.gains(), np.zeros(N_MEM)
    servo_law(g, m, 0.0, 0.0, 4.0, -1.0, 0.0, 0.0)
    beta_t = m[1]
    for k in range(1, 30):
        servo_law(g, m, 0.02 * k, beta_t, 4.0, -1.0, 1.5 * sp.v_stop, 0.0)
        assert int(m[0]) == ROT
    servo_law(g, m, 0.7, beta_t, 4.0, -1.0, 0.5 * sp.v_stop, 0.0)
    assert int(m[0]) == SPIRAL


def test_one_controller_object_drives_all_three_plants():
    servo = SwitchedServoController()
    outcomes = {}
    for plant in ("kinematic", "lqr", "pfl"):
        res = run_annulus(plant, servo=servo)
        m = res.meta["metrics"]
        outcomes[plant] = (res.status, m["centre_dot_kept"], m["min_dots_in_image"])
    # the paper's switching rules: the PFL's annulus overshoot (r down to 0.99 m) takes
    # 2 of the 5 dots out of the image, while the centre dot stays in
    assert outcomes == {"kinematic": ("done", True, 5), "lqr": ("done", True, 5),
                        "pfl": ("done", True, 3)}


def test_wip_runs_approach_the_kinematic_run_as_v0_shrinks():
    devs = []
    for v0 in (0.4, 0.2, 0.1):
        task = AnnulusTask(servo=ServoParams(v0=v0), duration=60.0 * 0.4 / v0 + 60.0)
        kin = run_annulus("kinematic", task=task, config=KIN_CFG)
        wip = run_annulus("pfl", task=task)
        assert kin.status == wip.status == "done"
        devs.append(path_deviation(wip, kin))
    assert devs[0] > devs[1] > devs[2]


def test_final_variant_b_reaches_the_goal():
    res = run_annulus("kinematic", task=AnnulusTask(servo=ServoParams(final="B")),
                      config=KIN_CFG)
    m = res.meta["metrics"]
    assert res.status == "done"
    assert abs(m["final_e_r"]) < 0.011 and abs(m["final_e_theta"]) < 0.01


def test_lost_landmark_status_keeps_the_record():
    # a camera too narrow for the spiral bearing: rejected up front
    narrow = CAM.replace(focal_px=2000.0)
    with pytest.raises(ValueError, match="beta_s"):
        run_annulus("kinematic", camera=narrow)
    # a start with the landmark outside the image ends at once, with its record
    res = run_annulus("kinematic", task=AnnulusTask(beta0=1.0), config=KIN_CFG)
    assert res.status == "lost_landmark" and "out of view" in res.message
    assert len(res.t) >= 1


def test_theta_from_triangulation_matches_truth_without_noise():
    res = run_annulus("kinematic", config=KIN_CFG)
    assert res.meta["metrics"]["max_theta_estimate_error"] < 1e-9


def test_measurement_protocol_user_controller():
    """A user's servo controller plugs in through the same protocol."""

    class Spin:
        def reset(self):
            self.calls = 0

        def __call__(self, meas: ServoMeasurement):
            from wipservo.control.servo import ServoOutput
            self.calls += 1
            assert meas.visible.shape == (5,) and meas.r > 0
            return ServoOutput(0.0, 0.0, "DONE" if self.calls > 3 else "ROT", {})

    res = run_annulus("kinematic", servo=Spin(), config=KIN_CFG)
    # it claims DONE at the start: the end rule judges the true state, 1.5 m off the goal
    assert res.status == "off_goal" and res.t_end == pytest.approx(3 * 0.02)
    assert "|e_r| = 1.5 m > 0.02" in res.message


@pytest.mark.parametrize(("field", "value"), [("beta_s", 2.0), ("r_star", 9.0), ("v0", -1.0),
                                              ("final", "C"), ("r_max", 1.0)])
def test_servo_params_validation_names_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        ServoParams(**{field: value})


# ---------------------------------------------------------------- claim criteria both ways
def test_criterion_c9_both_ways():
    good = {"status": "done", "rotations": 6, "spiral_legs": 5, "final_e_r": -0.009,
            "final_e_theta": 0.001}
    assert criterion_c9(good, max_legs=6, eps_r=0.01) == "reproduced"
    assert criterion_c9({**good, "status": "timeout"}, 6, 0.01) == "not_reproduced"
    assert criterion_c9({**good, "spiral_legs": 9}, 6, 0.01) == "not_reproduced"
    assert criterion_c9({**good, "final_e_theta": 0.2}, 6, 0.01) == "not_reproduced"


def test_criterion_c10_both_ways():
    assert criterion_c10(0.1, 0.5, True) == "reproduced"
    assert criterion_c10(0.4, 0.5, True) == "partial"
    assert criterion_c10(0.4, 0.1, True) == "not_reproduced"
    assert criterion_c10(0.1, 0.5, False) == "not_reproduced"


def test_criterion_c11_both_ways():
    assert criterion_c11(1.9, []) == "reproduced"
    assert criterion_c11(1.4, []) == "partial"
    assert criterion_c11(1.02, [None, 1.8]) == "partial"
    assert criterion_c11(1.02, [1.1, None]) == "not_reproduced"
    assert criterion_c11(None, []) == "not_reproduced"


def test_criterion_c12_and_c13_both_ways():
    assert criterion_c12({"a": True, "b": True}) == "reproduced"
    assert criterion_c12({"a": True, "b": False}) == "partial"
    assert criterion_c12({"a": False, "b": False}) == "not_reproduced"
    assert criterion_c13({"kinematic": True, "lqr": True, "pfl": True}) == "reproduced"
    assert criterion_c13({"kinematic": True, "lqr": False, "pfl": True}) == "partial"
    assert criterion_c13({"kinematic": False, "lqr": False}) == "not_reproduced"


def test_radius_margin_keeps_the_pfl_inside_the_annulus():
    """The optional stopping-distance margin of 6.6: without it the PFL-balanced WIP
    overshoots the annulus by ~0.5 m; with a 0.5 m margin it stays within 5 cm of it."""
    sp = ServoParams()
    plain = run_annulus("pfl").meta["metrics"]
    assert plain["r_min"] < sp.r_min - 0.3 and plain["r_max"] > sp.r_max + 0.3
    margin = run_annulus("pfl", task=AnnulusTask(servo=sp.replace(radius_margin=0.5)))
    m = margin.meta["metrics"]
    assert margin.status == "done"
    assert sp.r_min - 0.05 <= m["r_min"] and m["r_max"] <= sp.r_max + 0.05
    with pytest.raises(ValueError, match="radius_margin"):
        ServoParams(radius_margin=1.5)


def test_rest_is_judged_on_the_window_mean_not_each_frame():
    """Wheel-rate noise of +-3 omega_rest around zero on every frame: the mean over the
    settle window is at rest, DONE follows (a per-frame test would never end)."""
    sp = ServoParams()
    g, m = _final(sp)
    k = 0
    while int(m[0]) != DONE and k < 200:
        w = 3 * sp.omega_rest * (1 if k % 2 else -1)
        servo_law(g, m, 0.04 + 0.02 * k, 0.0, sp.r_star, 0.0, 0.0, w)
        k += 1
    assert int(m[0]) == DONE and k < 60
