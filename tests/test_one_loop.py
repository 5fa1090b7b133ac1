"""One closed loop, two execution modes: every component, the generator, batch lanes,
rates, latency, the compile cache and the environments' episode rules."""

from __future__ import annotations

import math
import subprocess
import sys
import textwrap
from fractions import Fraction

import numpy as np
import pytest

pytest.importorskip("numba")

from numba import njit  # noqa: E402

from test_compiled import ANNULUS_START, assert_same  # noqa: E402
from wipservo import WIPParams  # noqa: E402
from wipservo.control.lqr import LQRController  # noqa: E402
from wipservo.control.pfl import PFLController  # noqa: E402
from wipservo.control.servo import ServoParams, SwitchedServoController  # noqa: E402
from wipservo.experiments.annulus import goal_image  # noqa: E402
from wipservo.params import CameraParams  # noqa: E402
from wipservo.params.landmark import LandmarkParams  # noqa: E402
from wipservo.sim import (  # noqa: E402
    ActuatedWIPPlant,
    MotorLag,
    NoisySensors,
    Push,
    SensorNoise,
    SimConfig,
    UnicyclePlant,
    VisionNoise,
    VisualServoSource,
    WIPPlant,
    WIPState,
    simulate,
)
from wipservo.sim.compiled import run_batch, run_compiled  # noqa: E402
from wipservo.sim.rng import (  # noqa: E402
    M1,
    M2,
    N_RNG,
    mod_exact,
    mrg32k3a_next,
    rng_normal,
    seed_state,
)

P = WIPParams.segway_rmp200()
TRUE = P.replace(body_mass=P.body_mass * 1.1)  # the plant is not the controller's model
ALL_SENSORS = SensorNoise(pitch_std=0.002, gyro_std=0.01, gyro_bias=0.004,
                          pitch_from_gyro=True, tilt_filter_tau=0.5,
                          encoder_counts_per_rev=4096, rates_from_encoders=True,
                          odometry_std=0.05)
ALL_VISION = VisionNoise(pixel_std=0.5, range_std=0.02, pitch_std=0.003, dropout=0.02,
                         latency_frames=1)


def realistic_plant(params: WIPParams = TRUE) -> ActuatedWIPPlant:
    return ActuatedWIPPlant(params, motor=MotorLag(tau=0.02, torque_limit=60.0),
                            pushes=[Push(t=0.5, force=40.0, duration=0.2),
                                    Push(t=1.3, force=-30.0, duration=0.1, height=0.3)],
                            slope=0.03, slope_heading=0.4)


def modes(plant, controller, reference, config, state0, sensors=None):
    kw = {} if sensors is None else {"sensors": sensors}
    py = simulate(plant, controller, state0, reference, config, engine="python", **kw)
    cc = simulate(plant, controller, state0, reference, config, engine="compiled", **kw)
    assert py.meta.pop("engine") == "python" and cc.meta.pop("engine") == "compiled"
    return py, cc


def _source(noise: VisionNoise = ALL_VISION, **kw) -> VisualServoSource:
    return VisualServoSource(SwitchedServoController(), CameraParams.for_robot(P),
                             LandmarkParams(), P, noise=noise, **kw)


# ----------------------------------------------------------------------------- bits
@pytest.mark.parametrize("ctrl", [LQRController(P), LQRController(P, reference="velocity"),
                                  LQRController(P, discrete=True), PFLController(P),
                                  PFLController(P, mode="zero_input")], ids=repr)
@pytest.mark.parametrize("ref", [(0.0, 0.0), (0.5, 0.3)], ids=["balance", "velocity"])
def test_fully_realistic_balance_is_bitwise_equal_in_both_modes(ctrl, ref):
    cfg = SimConfig(duration=3.0, seed=11, record_every=2)
    sens = NoisySensors.for_robot(P, ALL_SENSORS)
    py, cc = modes(realistic_plant(), ctrl, ref, cfg, WIPState(rho=0.05), sens)
    assert_same(py, cc)
    ideal = simulate(WIPPlant(TRUE), ctrl, WIPState(rho=0.05), ref, cfg, engine="compiled")
    # every component acts: the realistic run is not the ideal one
    assert np.max(np.abs(py.states[:len(ideal.t), 3] - ideal.states[:len(py.t), 3])) > 1e-3


@pytest.mark.parametrize("plant_kind", ["kinematic", "lqr", "pfl"])
def test_fully_realistic_annulus_is_bitwise_equal_in_both_modes(plant_kind):
    cfg = SimConfig(duration=12.0, seed=5)
    if plant_kind == "kinematic":
        plant, ctrl, sens = UnicyclePlant(P.wheel_radius, P.track_width), None, None
    else:
        plant = realistic_plant()
        ctrl = LQRController(P) if plant_kind == "lqr" else PFLController(P)
        sens = NoisySensors.for_robot(P, ALL_SENSORS)
    py, cc = modes(plant, ctrl, _source(), cfg, ANNULUS_START, sens)
    assert_same(py, cc)
    assert np.isfinite(py.frames["h0"]).any() and py.frames["n_visible"].min() < 5


def test_final_variant_b_both_modes():
    cam = CameraParams.for_robot(P)
    params = ServoParams(final="B")
    from wipservo.experiments.annulus import AnnulusTask

    task = AnnulusTask()
    h_goal, z_goal = goal_image(task, cam, P)
    servo = SwitchedServoController(params, h_goal=h_goal[[1, 2]], goal_depths=z_goal[[1, 2]],
                                    focal_px=cam.focal_px)
    src = VisualServoSource(servo, cam, LandmarkParams(), P)
    py, cc = modes(UnicyclePlant(P.wheel_radius, P.track_width), None, src,
                   SimConfig(duration=120.0), ANNULUS_START)
    assert py.status == "done"
    assert_same(py, cc)


@njit
def jitted_pd(t, s, v_d, omega_d):
    tau = 300.0 * s[3] + 60.0 * s[6] + 5.0 * (s[4] - v_d)
    return tau - 2.0 * omega_d, tau + 2.0 * omega_d


def test_jitted_user_controller_runs_both_ways():
    cfg = SimConfig(duration=3.0, seed=2)
    sens = NoisySensors.for_robot(P, ALL_SENSORS)
    py, cc = modes(realistic_plant(), jitted_pd, (0.2, 0.1), cfg, WIPState(rho=0.05), sens)
    assert py.status == "completed"
    assert_same(py, cc)


def test_python_controller_is_a_named_interpreted_component():
    def pd(t, s, v_d, omega_d):
        return 300 * s[3] + 60 * s[6], 300 * s[3] + 60 * s[6], {"gain": 300.0}

    res = simulate(WIPPlant(P), pd, WIPState(rho=0.05), config=SimConfig(duration=0.5))
    assert res.meta["engine"] == "python" and np.all(res.info["gain"][1:] == 300.0)
    from wipservo.sim.pack import NotCompilableError

    with pytest.raises(NotCompilableError, match="controller: function"):
        simulate(WIPPlant(P), pd, engine="compiled")


# ----------------------------------------------------------------------------- generator
def _mrg32k3a_integer(state: list[int], n: int) -> list[float]:
    """An independent MRG32k3a in exact integer arithmetic (L'Ecuyer 1999, eq. (1))."""
    s1, s2 = list(state[:3]), list(state[3:])
    m1, m2 = 4294967087, 4294944443
    out = []
    for _ in range(n):
        p1 = (1403580 * s1[1] - 810728 * s1[0]) % m1
        p2 = (527612 * s2[2] - 1370589 * s2[0]) % m2
        s1 = [s1[1], s1[2], p1]
        s2 = [s2[1], s2[2], p2]
        z = (p1 - p2) % m1
        out.append((z if z > 0 else m1) / (m1 + 1))
    return out


def test_generator_known_answers():
    X = np.full(6, 12345.0)
    got = [mrg32k3a_next(X, 0) for _ in range(5)]
    # the first outputs published with L'Ecuyer's RngStreams for the seed 12345 x 6
    assert got == [0.12701112204657714, 0.3185275653967945, 0.3091860155832701,
                   0.8258468629271136, 0.2216299157820229]


def test_generator_matches_exact_integer_recurrence():
    rng = np.random.default_rng(1)
    for _ in range(5):
        st = [int(rng.integers(1, M1)) for _ in range(3)] + [int(rng.integers(1, M2))
                                                              for _ in range(3)]
        X = np.array(st, dtype=float)
        ours = [mrg32k3a_next(X, 0) for _ in range(2000)]
        ref = _mrg32k3a_integer(st, 2000)
        np.testing.assert_allclose(ours, ref, rtol=0, atol=2 ** -52)


@pytest.mark.parametrize("m", [M1, M2])
def test_exact_remainder_next_to_every_multiple(m):
    """The generator's remainder (a product by 1/m instead of a division) against
    Python's integer ``%`` where the quotient estimate can be one off: q within a few
    units of a multiple of m, over the range of the recurrence's products (|q| < 2^53)."""
    rng = np.random.default_rng(7)
    ks = [0, 1, 2, *rng.integers(3, 2 ** 53 // int(m) - 1, 3000).tolist()]
    for k in ks:
        for sign in (1, -1):
            for d in range(-3, 4):
                q = sign * (int(k) * int(m)) + d
                assert mod_exact(float(q), m, 1.0 / m) == float(q % int(m)), (q, m)


def test_normals_moments_and_independent_streams():
    n = 20000
    X = seed_state(3, 2)
    a = np.array([rng_normal(X, 0) for _ in range(n)])
    b = np.array([rng_normal(X, N_RNG) for _ in range(n)])
    for z in (a, b):
        assert abs(z.mean()) < 4 / math.sqrt(n)
        assert abs(z.var() - 1.0) < 4 * math.sqrt(2 / n)
    Y = seed_state(4, 1)
    c = np.array([rng_normal(Y, 0) for _ in range(n)])
    # streams independent, and consecutive deviates (a Box-Muller pair) uncorrelated
    for u, v in ((a, b), (a, c), (a[:-1], a[1:]), (a[::2], a[1::2])):
        assert abs(np.corrcoef(u, v)[0, 1]) < 4 / math.sqrt(len(u))
    # the normal law itself: Kolmogorov-Smirnov against the standard normal CDF
    from scipy.stats import kstest

    assert kstest(a, "norm").pvalue > 1e-3


def test_full_64_bit_seeds_are_not_truncated():
    assert not np.array_equal(seed_state(5), seed_state(5 + 2 ** 64))
    assert not np.array_equal(seed_state(2 ** 63 + 1), seed_state(1))
    assert np.array_equal(seed_state(2 ** 100), seed_state(2 ** 100))


def test_same_seed_same_bits_across_processes():
    code = textwrap.dedent("""
        from wipservo import WIPParams
        from wipservo.control.pfl import PFLController
        from wipservo.params import CameraParams
        from wipservo.params.landmark import LandmarkParams
        from wipservo.control.servo import SwitchedServoController
        from wipservo.sim import SimConfig, VisionNoise, VisualServoSource, WIPPlant, simulate
        import math
        from wipservo.sim import WIPState
        ANNULUS_START = WIPState(x=4 * math.cos(-math.pi / 4), y=4 * math.sin(-math.pi / 4),
                                 psi=-math.pi / 4 + math.pi)
        p = WIPParams.segway_rmp200()
        src = VisualServoSource(SwitchedServoController(), CameraParams.for_robot(p),
                                LandmarkParams(), p, noise=VisionNoise(pixel_std=1.0))
        r = simulate(WIPPlant(p), PFLController(p), ANNULUS_START, src,
                     SimConfig(duration=3.0, seed=2**64 - 9), engine="python")
        print(repr(r.states[-1].tolist()))
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=str(__import__("pathlib").Path(__file__).parents[1]))
    src = _source(VisionNoise(pixel_std=1.0))
    here = simulate(WIPPlant(P), PFLController(P), ANNULUS_START, src,
                    SimConfig(duration=3.0, seed=2 ** 64 - 9), engine="compiled")
    assert eval(out.stdout.strip()) == here.states[-1].tolist()  # noqa: S307 - our repr


# ----------------------------------------------------------------------------- batch
def test_batch_lanes_equal_single_noisy_runs():
    cfg = SimConfig(duration=6.0)
    sens = NoisySensors.for_robot(P, ALL_SENSORS)
    seeds = [3, 2 ** 63 + 7, 3, 12]
    batch = run_batch(realistic_plant(), PFLController(P), _source(), cfg,
                      [ANNULUS_START] * 4, seeds=seeds, sensors=sens)
    serial = run_batch(realistic_plant(), PFLController(P), _source(), cfg,
                       [ANNULUS_START] * 4, seeds=seeds, sensors=sens, parallel=False)
    assert np.array_equal(batch.episode_state, serial.episode_state, equal_nan=True)
    for i, seed in enumerate(seeds):
        one = run_compiled(realistic_plant(), PFLController(P), _source(),
                           cfg.replace(seed=seed), ANNULUS_START, sensors=sens)
        assert batch.status[i] == one.status and batch.message[i] == one.message
        assert np.array_equal(batch.final_state[i], one.states[-1])
        assert batch.max_abs_rho[i] == one.summary()["max_abs_rho"]
    py = simulate(realistic_plant(), PFLController(P), ANNULUS_START, _source(),
                  cfg.replace(seed=seeds[1]), sensors=sens, engine="python")
    assert np.array_equal(batch.final_state[1], py.states[-1])
    assert np.array_equal(batch.final_state[0], batch.final_state[2])
    assert not np.array_equal(batch.final_state[0], batch.final_state[3])


# ----------------------------------------------------------------------------- rates
def test_latency_means_what_it_says(engine):
    """The servo's input at frame j is the measurement of frame j - k (absolute check)."""
    for k in (0, 1, 3):
        src = _source(VisionNoise(pixel_std=0.3, latency_frames=k), theta_source="true")
        res = simulate(UnicyclePlant(P.wheel_radius, P.track_width), None, ANNULUS_START, src,
                       SimConfig(duration=4.0, seed=1), engine=engine)
        fr = res.frames
        used = np.flatnonzero(np.isfinite(fr["t_used"]))
        assert len(used) > 50 and used[0] == k
        for j in used:
            assert fr["t_used"][j] == fr["t"][j - k]
            assert fr["beta_used"][j] == fr["beta"][j - k]
        assert np.all(fr["beta"][1:] != fr["beta"][:-1])  # the robot moves: beta changes


def test_thirty_hertz_camera_frame_instants(engine):
    cfg = SimConfig(dt=1e-3, frame_dt=1 / 30, duration=2.0)
    res = simulate(UnicyclePlant(P.wheel_radius, P.track_width), None, ANNULUS_START,
                   _source(VisionNoise()), cfg, engine=engine)
    t = res.frames["t"]
    # frame j: the first plant step k with k dt >= j / 30 (exact rational arithmetic)
    expected = [math.ceil(Fraction(j, 30) / Fraction(1, 1000)) * 1e-3 for j in range(len(t))]
    assert len(t) == 60 and np.array_equal(t, expected)
    assert np.diff(t).min() == pytest.approx(0.033) and np.diff(t).max() == pytest.approx(0.034)


def test_non_integer_control_period(engine):
    cfg = SimConfig(dt=1e-3, control_dt=2.5e-3, duration=1.0)
    res = simulate(WIPPlant(P), PFLController(P), WIPState(rho=0.05), (0.0, 0.0), cfg,
                   engine=engine)
    changes = res.t[1:][np.any(res.u_cmd[1:] != res.u_cmd[:-1], axis=1)]
    steps = np.rint(changes / 1e-3).astype(int)
    assert set(np.diff(steps)) == {2, 3} and res.status == "completed"


# ----------------------------------------------------------------------------- cache
def test_corrupted_cache_is_rebuilt_with_a_warning(tmp_path):
    (tmp_path / "tinykernel.py").write_text(
        "from numba import njit\n@njit(cache=True)\ndef f(x):\n    return x + 1.0\n")
    script = (f"import sys, warnings; sys.path.insert(0, {str(tmp_path)!r})\n"
              "from wipservo.sim._jit import call_kernel\nimport tinykernel\n"
              "print(call_kernel(tinykernel.f, 1.0))\n")
    env = {**__import__("os").environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}

    def run():
        return subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                              env=env, check=False)

    first = run()
    assert first.returncode == 0 and first.stdout.strip() == "2.0"
    files = sorted((tmp_path / "cache").rglob("tinykernel.f-*"))
    assert files, "numba wrote no cache"
    for f in files:
        f.write_bytes(b"\x80\x04garbage")
    second = run()
    assert second.returncode == 0 and second.stdout.strip() == "2.0", second.stderr
    assert "cache" in second.stderr and "rebuilding" in second.stderr
    third = run()
    assert third.returncode == 0 and "rebuilding" not in third.stderr


# ----------------------------------------------------------------------------- envs
def test_servo_env_truncation_and_before_reset():
    gym = pytest.importorskip("gymnasium")
    import wipservo.envs as wenv

    assert gym.spec("wipservo/WIPServo-v0").max_episode_steps == 4000
    assert gym.spec("wipservo/WIPBalance-v0").max_episode_steps == 500
    env = wenv.WIPServoEnv(plant="kinematic", max_episode_steps=7, randomize_start=False)
    with pytest.raises(RuntimeError, match="before reset"):
        env.step(np.zeros(2))
    env.reset(seed=0)
    for i in range(7):
        _, _, term, trunc, info = env.step(np.zeros(2))
        assert not term and trunc == (i == 6)
    res = env.result()
    assert res.status == "timeout" and res.t_end == pytest.approx(7 * env.action_dt)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([math.nan, 0.0]))


def test_balance_env_terminates_on_fall_and_rejects_nan():
    pytest.importorskip("gymnasium")
    import wipservo.envs as wenv

    env = wenv.WIPBalanceEnv(rho0_max=0.0)
    with pytest.raises(RuntimeError, match="before reset"):
        env.step(np.zeros(2))
    env.reset(seed=1)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([0.0, math.inf]))
    for _ in range(200):
        _, _, term, trunc, info = env.step(np.array([80.0, 80.0]))
        if term:
            break
    # 80 N m on both wheels: the body pitches back hard enough that the rigid model's wheels
    # would leave the ground before it falls (the plant says so instead of going on)
    assert term and not trunc and info["status"] in ("fell", "wheel_lift"), info


def test_external_plant_runs_as_an_interpreted_hook():
    """A plant without a packer (here a WIPPlant subclass) is stepped through its own
    ``step``; with the same physics it gives the compiled built-in plant's bits."""

    class MyPlant(WIPPlant):
        pass

    cfg = SimConfig(duration=2.0, seed=4)
    sens = NoisySensors.for_robot(P, ALL_SENSORS)
    ext = simulate(MyPlant(P), PFLController(P), WIPState(rho=0.1), (0.3, 0.0), cfg,
                   sensors=sens)
    assert ext.meta["engine"] == "python"
    ref = simulate(WIPPlant(P), PFLController(P), WIPState(rho=0.1), (0.3, 0.0), cfg,
                   sensors=sens, engine="compiled")
    ref.meta.pop("engine")
    ext.meta.pop("engine")
    assert_same(ext, ref)
    from wipservo.sim.pack import NotCompilableError

    with pytest.raises(NotCompilableError, match="plant: MyPlant"):
        simulate(MyPlant(P), PFLController(P), engine="compiled")


# ----------------------------------------------------------------------------- messages
def test_lost_landmark_message_names_the_bound_crossed(engine):
    """Facing away: the centre dot is behind the camera. A 2 m/s spiral: the LQR robot
    pitches so far that the centre leaves through the image's vertical edge while it is
    falling; the PFL robot turns it out through the horizontal edge (beta > half FOV)."""
    away = WIPState(x=3.0, y=-3.0, psi=-math.pi / 4)
    res = simulate(WIPPlant(P), LQRController(P), away, _source(VisionNoise()),
                   SimConfig(duration=5.0), engine=engine)
    assert res.status == "lost_landmark"
    assert "behind the camera" in res.message and "0 of 5 dots" in res.message
    from wipservo.experiments.annulus import AnnulusTask, default_servo

    task = AnnulusTask()
    task = task.replace(servo=task.servo.replace(v0=2.0))
    cam = CameraParams.for_robot(P)
    src = VisualServoSource(default_servo(task, cam, P), cam, task.landmark, P,
                            **task.source_options())
    res = simulate(WIPPlant(P), LQRController(P), ANNULUS_START, src,
                   SimConfig(duration=30.0), engine=engine)
    n_last = res.frames["n0"][-1]
    assert res.status == "lost_landmark" and abs(n_last) > cam.n_limits[1]
    assert "vertical edge" in res.message and f"n = {n_last:.1f} px" in res.message
    assert "falling" in res.message and "beta" not in res.message
    src = VisualServoSource(default_servo(task, cam, P), cam, task.landmark, P,
                            **task.source_options())
    res = simulate(WIPPlant(P), PFLController(P), ANNULUS_START, src,
                   SimConfig(duration=30.0), engine=engine)
    beta = res.frames["beta_true"][-1]
    assert res.status == "lost_landmark" and abs(beta) > cam.half_fov_h
    assert "horizontal edge" in res.message and f"beta = {beta:.3f} rad" in res.message
