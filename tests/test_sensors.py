"""Sensor and actuator models: ideal limits, quantization, gyro drift, motor lag, pushes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wipservo.control.pfl import PFLController
from wipservo.dynamics.state import S_RHO, S_THL, S_THR, S_V
from wipservo.dynamics.wip import energy
from wipservo.params import WIPParams
from wipservo.sim import (
    ActuatedWIPPlant,
    IdealSensors,
    MotorLag,
    NoisySensors,
    Push,
    SensorNoise,
    SimConfig,
    Simulator,
    WIPPlant,
    WIPState,
)
from wipservo.sim.sensors import quantize_angle

P = WIPParams()
CFG = SimConfig(duration=2.0, seed=7)


def _run(plant, sensors=None, cfg=CFG, ref=(0.5, 0.3), rho0=0.05):
    sim = Simulator(plant, PFLController(P), ref, cfg, sensors=sensors)
    return sim.run(WIPState(rho=rho0))


def _same(a, b):
    return (np.array_equal(a.states, b.states) and np.array_equal(a.u, b.u)
            and np.array_equal(a.u_cmd, b.u_cmd) and a.status == b.status)


# ----------------------------------------------------------------------------- sensors
def test_zero_noise_sensors_equal_ideal_bit_for_bit():
    ideal = _run(WIPPlant(P), IdealSensors())
    assert _same(_run(WIPPlant(P), NoisySensors()), ideal)
    explicit = NoisySensors(SensorNoise(pitch_std=0.0, gyro_std=0.0, gyro_bias=0.0,
                                        encoder_counts_per_rev=0, odometry_std=0.0))
    assert _same(_run(WIPPlant(P), explicit), ideal)


def test_noisy_sensors_are_seeded_and_change_the_run():
    a = _run(WIPPlant(P), NoisySensors(gyro_std=0.01, odometry_std=0.05))
    b = _run(WIPPlant(P), NoisySensors(gyro_std=0.01, odometry_std=0.05))
    c = _run(WIPPlant(P), NoisySensors(gyro_std=0.01, odometry_std=0.05),
             cfg=CFG.replace(seed=8))
    ideal = _run(WIPPlant(P))
    assert _same(a, b)
    assert not np.array_equal(a.states, c.states)
    assert not np.array_equal(a.states, ideal.states)


def test_encoder_quantization_error_at_most_half_a_count():
    counts = 1024
    q = 2 * math.pi / counts
    sens = NoisySensors(encoder_counts_per_rev=counts)
    sens.reset(np.random.default_rng(0))
    rng = np.random.default_rng(1)
    errs = []
    for k, th in enumerate(rng.uniform(-50, 50, size=(2000, 2))):
        s = np.zeros(9)
        s[S_THL], s[S_THR] = th
        m = sens.measure(k * 1e-3, s)
        for i in (S_THL, S_THR):
            n = m[i] / q
            assert abs(n - round(n)) < 1e-6  # on the count grid
            errs.append(abs(m[i] - s[i]))
    assert max(errs) <= q / 2 + 1e-12
    assert max(errs) > 0.45 * q  # the bound is attained, not vacuous
    assert quantize_angle(0.49 * q, counts) == 0.0
    assert quantize_angle(0.51 * q, counts) == pytest.approx(q)


def test_gyro_bias_makes_the_integrated_pitch_drift_at_the_bias_rate():
    bias, h = 0.02, 1e-3
    sens = NoisySensors(gyro_bias=bias, pitch_from_gyro=True)
    sens.reset(np.random.default_rng(0))
    s = np.zeros(9)
    s[S_RHO] = 0.1  # held still: the truth is constant
    est = [sens.measure(k * h, s)[S_RHO] for k in range(3001)]
    drift = np.array(est) - 0.1
    t = np.arange(3001) * h
    np.testing.assert_allclose(drift, bias * t, atol=1e-12)
    # a complementary filter bounds the drift near bias * tau
    sens = NoisySensors(gyro_bias=bias, pitch_from_gyro=True, tilt_filter_tau=0.5)
    sens.reset(np.random.default_rng(0))
    est = [sens.measure(k * h, s)[S_RHO] for k in range(20001)]
    assert est[-1] - 0.1 == pytest.approx(bias * 0.5, rel=0.01)


def test_gyro_integration_tracks_a_moving_pitch_without_bias():
    sens = NoisySensors(pitch_from_gyro=True)
    sens.reset(np.random.default_rng(0))
    h, w = 1e-3, 2.0
    errs = []
    for k in range(2000):
        t = k * h
        s = np.zeros(9)
        s[S_RHO], s[6] = 0.1 * math.sin(w * t), 0.1 * w * math.cos(w * t)
        errs.append(sens.measure(t, s)[S_RHO] - s[S_RHO])
    assert max(map(abs, errs)) < 1e-6  # trapezoid rule, O(h^2)


def test_rates_from_encoder_differences():
    R, W = P.wheel_radius, P.track_width
    sens = NoisySensors.for_robot(P, rates_from_encoders=True)
    sens.reset(np.random.default_rng(0))
    v, h = 0.7, 1e-3
    for k in range(5):
        s = np.zeros(9)
        s[S_V] = v
        s[S_THL] = s[S_THR] = v / R * k * h
        m = sens.measure(k * h, s)
        assert m[S_V] == pytest.approx(v, rel=1e-9)
    assert R == sens.R and W == sens.W


def test_sensor_noise_validation_names_the_field():
    with pytest.raises(ValueError, match="gyro_std"):
        SensorNoise(gyro_std=-1.0)
    with pytest.raises(ValueError, match="encoder_counts_per_rev"):
        SensorNoise(encoder_counts_per_rev=1.5)
    with pytest.raises(ValueError, match="pitch_from_gyro"):
        SensorNoise(pitch_from_gyro="yes")
    with pytest.raises(ValueError, match="bogus"):
        SensorNoise.from_dict({"bogus": 1})


def test_sensor_noise_uses_a_child_stream_of_the_run_generator():
    rng = np.random.default_rng(5)
    sens = NoisySensors(gyro_std=0.1, pitch_std=0.1, odometry_std=0.1)
    sens.reset(rng)
    for k in range(10):
        sens.measure(k * 1e-3, np.zeros(9))
    # the parent stream (the camera's) is untouched by the sensors
    assert rng.random() == np.random.default_rng(5).random()


# ----------------------------------------------------------------------------- actuators
def test_zero_lag_plant_is_the_plain_plant_bit_for_bit():
    assert _same(_run(ActuatedWIPPlant(P, motor=MotorLag(0.0))), _run(WIPPlant(P)))


def test_motor_lag_to_zero_approaches_the_unlagged_plant():
    base = _run(WIPPlant(P))
    diffs = []
    for tau in (3e-2, 1e-2, 1e-3, 1e-4, 1e-5):
        res = _run(ActuatedWIPPlant(P, motor=MotorLag(tau)))
        assert res.status == "completed"
        diffs.append(float(np.max(np.abs(res.states - base.states))))
    assert all(a > b for a, b in zip(diffs, diffs[1:], strict=False)), diffs
    assert diffs[-1] < 1e-3 * diffs[0]


def test_motor_lag_first_order_response():
    tau, dt = 0.05, 1e-3
    plant = ActuatedWIPPlant(P, motor=MotorLag(tau))
    s = np.zeros(9)
    for _ in range(50):  # one time constant
        plant.step(s, np.array([10.0, 10.0]), dt)
    np.testing.assert_allclose(plant.applied, 10.0 * (1 - math.exp(-1.0)), rtol=1e-12)
    plant.reset()
    assert plant.t == 0.0 and not plant.applied.any()


def test_extra_torque_limit_clips_the_command():
    plant = ActuatedWIPPlant(P, motor=MotorLag(0.0, torque_limit=20.0))
    np.testing.assert_array_equal(plant.saturate(np.array([50.0, -30.0])), [20.0, -20.0])
    with pytest.raises(ValueError, match="tau"):
        MotorLag(tau=-1.0)


def test_push_delivers_its_impulse_and_its_work():
    plant = ActuatedWIPPlant(P, pushes=[Push(t=0.0105, force=80.0, duration=0.1)])
    pa = P.as_array()
    s = np.zeros(9)
    dt, work = 1e-3, 0.0
    e0 = energy(pa, s[3], s[4], s[5], s[6])
    for k in range(200):
        s0 = s.copy()
        f = plant.pushes[0].mean_force(k * dt, dt)
        plant.step(s, np.zeros(2), dt)
        pw0 = f * (s0[4] + P.com_height * math.cos(s0[3]) * s0[6])
        pw1 = f * (s[4] + P.com_height * math.cos(s[3]) * s[6])
        work += 0.5 * dt * (pw0 + pw1)
    gained = energy(pa, s[3], s[4], s[5], s[6]) - e0
    assert gained == pytest.approx(work, rel=1e-3)
    total = sum(plant.pushes[0].mean_force(k * dt, dt) * dt for k in range(200))
    assert total == pytest.approx(8.0, rel=1e-12)  # impulse F * duration, split over steps
    assert s[S_RHO] > 0.0  # pushed forward at the CoM: leans forward


@pytest.mark.parametrize("heading,psi0", [(0.0, 0.0), (0.7, 0.2), (2.0, -0.5), (-2.9, 3.0)])
def test_slope_conserves_the_inclined_potential_energy(heading, psi0):
    """Driving straight along psi on a plane rising by ``slope`` towards ``heading``, the
    robot climbs the incline gamma_e, tan(gamma_e) = tan(slope) cos(psi - heading) (the
    closed form, written here with math.cos of the difference), so the flat energy plus
    the potential along the path d = x cos(psi) + y sin(psi) is conserved."""
    slope = 0.1
    plant = ActuatedWIPPlant(P, slope=slope, slope_heading=heading)
    pa = P.as_array()
    m_tot = P.body_mass + 2 * P.wheel_mass
    g = math.atan(math.tan(slope) * math.cos(psi0 - heading))

    def e(s):
        rho = s[3]
        d = s[0] * math.cos(psi0) + s[1] * math.sin(psi0)
        flat = energy(pa, rho, s[4], s[5], s[6]) - P.body_mass * P.gravity * P.com_height * \
            math.cos(rho)
        return flat + P.gravity * (m_tot * math.sin(g) * d + P.body_mass * (
            math.sin(g) * P.com_height * math.sin(rho) + math.cos(g) * P.com_height
            * math.cos(rho)))

    s = np.zeros(9)
    s[2], s[3], s[4] = psi0, 0.05, 0.3
    flat, flat_plant = s.copy(), ActuatedWIPPlant(P)
    e0 = e(s)
    for _ in range(300):
        plant.step(s, np.zeros(2), 1e-3)
        flat_plant.step(flat, np.zeros(2), 1e-3)
    assert abs(e(s) - e0) < 1e-6 * max(1.0, abs(e0))
    assert (s[4] < flat[4]) == (g > 0)  # uphill slower than on flat ground, downhill faster


def test_pfl_rides_out_a_push_and_balances_on_a_slope():
    push = ActuatedWIPPlant(P, pushes=[Push(t=0.5, force=300.0, duration=0.1)])
    res = _run(push, cfg=SimConfig(duration=4.0), ref=(0.0, 0.0), rho0=0.0)
    assert res.status == "completed"
    assert float(np.max(np.abs(res["rho"]))) > 0.02
    slope = ActuatedWIPPlant(P, slope=0.05)
    res = _run(slope, cfg=SimConfig(duration=4.0), ref=(0.0, 0.0), rho0=0.0)
    assert res.status == "completed"
