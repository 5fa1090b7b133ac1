"""The loop's estimators and controllers read the sensors only (issue 18, item 1).

Each sensor reports its truth plus a known offset (the sensor models' biases); every
downstream input must move by exactly that offset: the servo's speed and yaw rate, the
theta tracker's speed, the pitch of the camera's correction and the balance controller's
pitch. The inputs are captured by spies on the stage functions in the interpreted mode;
the compiled mode must give the same bits on the same biased run.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from wipservo.experiments.annulus import AnnulusTask, default_servo, start_state
from wipservo.experiments.controllers import make_controller
from wipservo.params import CameraParams, WIPParams
from wipservo.sim import (
    NoisySensors,
    SensorNoise,
    SimConfig,
    Simulator,
    UnicyclePlant,
    VisualServoSource,
    WIPPlant,
    stages,
)
from wipservo.sim import layout as lay
from wipservo.sim.compiled import run_compiled

P = WIPParams.segway_rmp200()
CAM = CameraParams.for_robot(P)
R, W = P.wheel_radius, P.track_width
# offsets exactly representable, large against rounding, small for the loop
B_L, B_R, B_PITCH = 0.0625, -0.125, 0.015625
DV = R * (B_L + B_R) / 2.0
DW = R * (B_R - B_L) / W


def _close(a: float, b: float, scale: float = 1.0) -> bool:
    return abs(a - b) <= 1e-12 * max(1.0, abs(scale))


def _pieces(plant: str, duration: float = 4.0):
    task = AnnulusTask(duration=duration)
    cfg = SimConfig(duration=duration)
    ctrl = make_controller(plant, P, None, cfg.control_dt)
    src = VisualServoSource(default_servo(task, CAM, P), CAM, task.landmark, P,
                            **task.source_options())
    pl = UnicyclePlant(R, W) if plant == "kinematic" else WIPPlant(P)
    sens = NoisySensors.for_robot(P, SensorNoise(odometry_bias_l=B_L, odometry_bias_r=B_R,
                                                 pitch_bias=B_PITCH))
    return pl, ctrl, src, cfg, sens, start_state(task)


@pytest.mark.parametrize("plant", ["kinematic", "pfl"])
def test_every_input_moves_by_the_sensor_offset(plant, monkeypatch):
    pl, ctrl, src, cfg, sens, s0 = _pieces(plant)
    sim = Simulator(pl, ctrl, src, cfg, sensors=sens)
    seen = {"servo": [], "tracker": [], "correction": []}

    real_servo, real_track = stages.servo_law, stages.track_theta_error
    real_corr = stages.pitch_correct_exact_point

    def spy_servo(g, m, t, beta, r, th, v, w):
        X = sim._X
        seen["servo"].append((v, X[lay.X_S + 4], w, X[lay.X_S + 5]))
        return real_servo(g, m, t, beta, r, th, v, w)

    def spy_track(*args):
        X = sim._X
        seen["tracker"].append((args[7], X[lay.X_S + 4]))
        return real_track(*args)

    def spy_corr(h, n, rho, lam):
        seen["correction"].append((rho, sim._X[lay.X_S + 3]))
        return real_corr(h, n, rho, lam)

    monkeypatch.setattr(stages, "servo_law", spy_servo)
    monkeypatch.setattr(stages, "track_theta_error", spy_track)
    monkeypatch.setattr(stages, "pitch_correct_exact_point", spy_corr)
    res = sim.run(s0)
    assert len(seen["servo"]) > 50 and len(seen["correction"]) > 50
    for v, v_true, w, w_true in seen["servo"]:
        assert _close(v - v_true, DV) and _close(w - w_true, DW)
    for v, v_true in seen["tracker"]:
        assert _close(v - v_true, DV)
    # the unicycle has no pitch sensor model of its own: its inclinometer reads 0 + bias
    for rho, rho_true in seen["correction"]:
        assert _close(rho - rho_true, B_PITCH)
    # the balance controller's pitch: the record keeps it beside the truth
    meas, true = res["rho_meas"][:-1], res["rho"][:-1]  # the last row: after the step
    assert np.all(np.abs((meas - true) - B_PITCH) <= 1e-12)
    assert np.all(np.abs((res["v_meas"] - res["v"])[:-1] - DV) <= 1e-12)
    assert np.all(np.abs((res["omega_meas"] - res["omega"])[:-1] - DW) <= 1e-12)
    # the frames keep each estimate beside its truth too
    fr = res.frames
    assert np.all(np.abs((fr["v_meas"] - fr["v_true"]) - DV) <= 1e-12)
    assert np.all(np.abs((fr["rho_meas"] - fr["rho_true"]) - B_PITCH) <= 1e-12)


@pytest.mark.parametrize("plant", ["kinematic", "lqr", "pfl"])
def test_biased_run_same_bits_in_both_modes(plant):
    pl, ctrl, src, cfg, sens, s0 = _pieces(plant, duration=3.0)
    a = Simulator(pl, ctrl, src, cfg, sensors=sens).run(s0)
    pl, ctrl, src, cfg, sens, s0 = _pieces(plant, duration=3.0)
    b = run_compiled(pl, ctrl, src, cfg, s0, sensors=sens)
    assert a.status == b.status
    for name in ("states", "u", "ref", "measured"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    for k in a.frames:
        np.testing.assert_array_equal(a.frames[k], b.frames[k])


def test_biased_odometry_changes_the_servo_not_the_truth():
    """A speed bias seen by the servo changes the trajectory (the servo acts on it): the
    loop is not reading the plant's speed behind the sensor's back."""
    pl, ctrl, src, cfg, _sens, s0 = _pieces("pfl", duration=8.0)
    ideal = run_compiled(pl, ctrl, src, cfg, s0)
    pl, ctrl, src, cfg, sens, s0 = _pieces("pfl", duration=8.0)
    biased = run_compiled(pl, ctrl, src, cfg, s0, sensors=sens)
    assert not np.array_equal(ideal.states, biased.states)
    # ... and with ideal sensors the measured state is the true one, bit for bit
    np.testing.assert_array_equal(ideal.measured[:-1], ideal.states[:-1])


def test_user_reference_source_gets_the_measured_state():
    seen = []

    class Source:
        has_goal = False

        def reset(self, rng):
            pass

        def update(self, t, state):
            from wipservo.sim import ReferenceUpdate

            seen.append(np.array(state))
            return ReferenceUpdate(0.1, 0.0)

    sens = NoisySensors.for_robot(P, SensorNoise(pitch_bias=B_PITCH))
    sim = Simulator(WIPPlant(P), make_controller("pfl", P, None, 1e-3), Source(),
                    SimConfig(duration=0.1), sensors=sens)
    res = sim.run()
    assert len(seen) >= 5
    # the first frame at t = 0: the measured pitch is the bias, the truth is 0
    assert seen[0][3] == B_PITCH and res["rho"][0] == 0.0


def test_unicycle_wheel_angles_closed_form():
    """The unicycle's wheel angles against the closed form (a sign error in either
    wheel's update fails): theta_l = (v - W omega / 2) t / R, theta_r = (v + W omega / 2)
    t / R."""
    v, w, T = 0.3, 0.4, 2.0
    res = Simulator(UnicyclePlant(R, W), None, (v, w), SimConfig(duration=T)).run()
    t = res.t
    np.testing.assert_allclose(res["theta_lw"], (v - 0.5 * W * w) * t / R, atol=1e-12)
    np.testing.assert_allclose(res["theta_rw"], (v + 0.5 * W * w) * t / R, atol=1e-12)


def test_motor_lag_each_wheel_closed_form():
    """First-order lag per wheel: tau(k dt) = u (1 - exp(-k dt / tau_m)), each wheel with
    its own command (a sign or index error in either wheel fails)."""
    from wipservo.sim import ActuatedWIPPlant, MotorLag

    tau_m = 0.02
    plant = ActuatedWIPPlant(P, motor=MotorLag(tau=tau_m))

    def ctrl(t, s, v_d, w_d):
        return 3.0, -5.0

    sim = Simulator(plant, ctrl, (0.0, 0.0), SimConfig(duration=0.05))
    sim.reset()
    for k in range(1, 30):
        sim.step()
        X = sim._X
        a = math.exp(-k * 1e-3 / tau_m)
        assert abs(X[lay.X_APPLIED] - 3.0 * (1 - a)) < 1e-12
        assert abs(X[lay.X_APPLIED + 1] - (-5.0) * (1 - a)) < 1e-12


# --------------------------------------------------------------------------- model limits
def _torques(tl, tr):
    def ctrl(t, s, v_d, w_d):
        return tl, tr
    return ctrl


def test_a_lifting_wheel_ends_the_run():
    """-15/+15 N m from 1 m/s: the rigid model's inner (left) wheel load crosses zero near
    0.45 s (MuJoCo lifts that wheel there: tests/test_mujoco_contact.py); the analytic
    plant now ends the run there, naming the wheel and the instant, instead of going on."""
    from wipservo.dynamics.contact import contact_forces_state

    res = Simulator(WIPPlant(P), _torques(-15.0, 15.0), (0.0, 0.0),
                    SimConfig(duration=2.0)).run(np.array([0, 0, 0, 0, 1.0, 0, 0, 0, 0]))
    assert res.status == "wheel_lift", res.message
    assert "left wheel would lift at t = 0.44" in res.message
    assert 0.40 < res.t_end < 0.50
    # independently: the normal force of the recorded state just before is still >= 0
    s = res.states[-2]
    assert contact_forces_state(P.as_array(), s, -15.0, 15.0)["n_l"] > -50.0


def test_a_slipping_wheel_ends_the_run_only_with_a_friction_coefficient():
    """8 N m on both wheels from rest needs mu ~ 0.061: with plant friction 0.05 the run
    ends wheel_slip; with 0.08 (or the default inf: lift check only) it goes on."""
    cfg = SimConfig(duration=0.2)
    low = Simulator(WIPPlant(P, friction=0.05), _torques(8.0, 8.0), (0.0, 0.0), cfg).run()
    assert low.status == "wheel_slip" and "needs a friction coefficient of 0.06" in low.message
    assert low.t_end < 0.01  # at once
    for plant in (WIPPlant(P, friction=0.08), WIPPlant(P)):
        res = Simulator(plant, _torques(8.0, 8.0), (0.0, 0.0), cfg).run()
        assert res.status != "wheel_slip", res.message


def test_lost_landmark_timer_restarts_when_the_centre_returns():
    """lost_timeout = 0.5 s: out of view at 0 s, back at 0.2 s, out again from 0.4 s: at
    0.7 s it has been out 0.3 s (not lost); at 0.9 s 0.5 s (lost). A timer that is not
    reset when the centre reappears would count from 0 s and end the run at 0.7 s."""
    from wipservo.sim.episode import init_state
    from wipservo.sim.pack import build_episode

    task = AnnulusTask(lost_timeout=0.5)
    src = VisualServoSource(default_servo(task, CAM, P), CAM, task.landmark, P,
                            **task.source_options())
    ep = build_episode(UnicyclePlant(R, W), None, src, SimConfig())
    s0 = start_state(task).to_array()
    X = init_state(ep.P, ep.I, s0, 0)

    def frame(t, in_view):
        X[lay.X_S + 2] = s0[2] if in_view else s0[2] + math.pi  # face the landmark or away
        stages.sense(ep.P, ep.I, X, t)
        return stages.camera_frame(ep.P, ep.I, X, t, None, None)

    assert frame(0.0, False) != lay.ST_LOST
    assert frame(0.2, True) != lay.ST_LOST
    assert frame(0.4, False) != lay.ST_LOST
    assert frame(0.7, False) != lay.ST_LOST
    assert frame(0.9, False) == lay.ST_LOST
