"""The environments on the compiled tick: the same bits as the interpreted tick and as the
Simulator driving the same loop; the native vector environments lane for lane equal to
gymnasium's SyncVectorEnv of the single environment (its vector contract)."""

from __future__ import annotations

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

from gymnasium.vector import AutoresetMode, SyncVectorEnv  # noqa: E402

import wipservo.envs as wenv  # noqa: E402
from wipservo.sim import ConstantReference, SensorNoise, SimConfig, Simulator, WIPPlant  # noqa: E402

NOISE = SensorNoise(gyro_std=0.02, gyro_bias=0.01, pitch_std=0.003, pitch_from_gyro=True,
                    tilt_filter_tau=0.5, encoder_counts_per_rev=2048, odometry_std=0.03)


def _actions(n, seed, scale):
    return np.random.default_rng(seed).uniform(-scale, scale, size=(n, 2))


def _run(env, actions, seed):
    obs, _ = env.reset(seed=seed)
    out, rew = [obs], []
    for a in actions:
        obs, r, term, trunc, _ = env.step(a)
        out.append(obs)
        rew.append(r)
        if term or trunc:
            break
    return np.array(out), np.array(rew), env.result()


# --------------------------------------------------------------------------- one env
def test_balance_compiled_equals_interpreted_noisy_sensors():
    acts = _actions(120, 1, 8.0)
    runs = [_run(wenv.WIPBalanceEnv(sensors=NOISE, command="random", engine=e,
                                    obs_dtype=np.float64), acts, 5)
            for e in ("python", "compiled")]
    (oa, ra, res_a), (ob, rb, res_b) = runs
    np.testing.assert_array_equal(oa, ob)
    np.testing.assert_array_equal(ra, rb)
    np.testing.assert_array_equal(res_a.states, res_b.states)
    np.testing.assert_array_equal(res_a.measured, res_b.measured)
    assert res_a.meta["engine"] == "python" and res_b.meta["engine"] == "compiled"


@pytest.mark.parametrize("engine", ["python", "compiled"])
def test_balance_observation_is_what_a_controller_in_the_loop_measures(engine):
    """The Simulator runs the same loop with a Python controller that replays the
    agent's torques: the measured state it is handed at each control instant is the
    environment's observation, and the plant states agree bit for bit."""
    acts = _actions(80, 2, 6.0)
    env = wenv.WIPBalanceEnv(sensors=NOISE, command=(0.2, -0.1), obs_dtype=np.float64,
                             engine=engine)
    obs, rew, res = _run(env, acts, 9)
    rng = gym.utils.seeding.np_random(9)[0]   # the env's draws at reset(seed=9)
    rho0 = rng.uniform(-env.rho0_max, env.rho0_max)
    run_seed = int(rng.integers(0, 2**31 - 1))
    seen = []

    def replay(t, meas, v_d, w_d):
        seen.append(np.array(meas))
        a = np.clip(acts[len(seen) - 1], -env.torque_limit, env.torque_limit)
        return float(a[0]), float(a[1])

    cfg = SimConfig(dt=1e-3, control_dt=0.01, frame_dt=0.01, duration=env.config.duration,
                    fall_limit=env.config.fall_limit, record_every=1, seed=run_seed)
    sim = Simulator(WIPPlant(env.params), replay, ConstantReference(0.2, -0.1), cfg,
                    sensors=env.sensors)
    s0 = np.zeros(9)
    s0[3] = rho0
    sim.reset(s0)
    for _ in range(10 * len(rew)):
        if sim.step() is not None:
            break
    ref = sim.result()
    n = len(res.states) - 1  # the env's record ends with its truncation row
    assert n >= 10 * len(rew) - 10
    np.testing.assert_array_equal(res.states[:n], ref.states[:n])
    meas = np.array(seen)
    m = len(meas)
    assert m >= len(rew) - 1
    np.testing.assert_array_equal(obs[:m, 0], meas[:, 3])
    np.testing.assert_array_equal(obs[:m, 1], meas[:, 6])
    np.testing.assert_array_equal(obs[:m, 2], meas[:, 4])
    np.testing.assert_array_equal(obs[:m, 3], meas[:, 5])
    np.testing.assert_array_equal(obs[:m, 4], 0.2 - meas[:, 4])
    # the noisy measurement is not the true state
    assert np.max(np.abs(meas[:, 6] - ref.states[::10][:m, 6])) > 1e-3


def test_balance_true_state_option():
    acts = _actions(30, 3, 4.0)
    meas, _, _ = _run(wenv.WIPBalanceEnv(sensors=NOISE, obs_dtype=np.float64), acts, 1)
    env = wenv.WIPBalanceEnv(sensors=NOISE, obs_dtype=np.float64, observe_true_state=True)
    true, _, res = _run(env, acts, 1)
    ref = res.states[10::10, 3]   # the plant's pitch at the action instants
    np.testing.assert_array_equal(true[1:1 + len(ref), 0], ref)
    assert true[-1, 0] == env.state[3]
    assert np.max(np.abs(meas[:, 1] - true[:, 1])) > 1e-3   # the gyro's noise and bias


def test_servo_compiled_equals_interpreted():
    from wipservo.experiments.annulus import AnnulusTask
    from wipservo.sim import VisionNoise

    task = AnnulusTask(noise=VisionNoise(pixel_std=0.5, range_std=0.02))
    acts = np.column_stack([np.full(40, 0.3), np.linspace(-0.3, 0.3, 40)])
    (oa, ra, res_a), (ob, rb, res_b) = [
        _run(wenv.WIPServoEnv("pfl", task=task, engine=e), acts, 4)
        for e in ("python", "compiled")]
    np.testing.assert_array_equal(oa, ob)
    np.testing.assert_array_equal(ra, rb)
    np.testing.assert_array_equal(res_a.states, res_b.states)


def test_engine_argument_checked():
    with pytest.raises(ValueError, match="engine"):
        wenv.WIPBalanceEnv(engine="fast")


# --------------------------------------------------------------------------- vector
def _compare_with_sync(make_vec, make_one, n, steps, scale, mode, seed=3):
    ours = make_vec(n, mode)
    ref = SyncVectorEnv([make_one for _ in range(n)], autoreset_mode=mode)
    assert ours.metadata["autoreset_mode"] == mode
    assert ours.single_observation_space == ref.single_observation_space
    assert ours.action_space.shape == ref.action_space.shape
    oa, _ = ours.reset(seed=seed)
    ob, _ = ref.reset(seed=seed)
    np.testing.assert_array_equal(oa, ob)
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(steps):
        act = rng.uniform(-scale, scale, size=(n, 2)).astype(np.float32)
        a = ours.step(act)
        b = ref.step(act)
        for x, y in zip(a[:4], b[:4], strict=True):
            np.testing.assert_array_equal(x, y)
        assert ours.observation_space.contains(a[0])
        if mode == AutoresetMode.SAME_STEP and (a[2] | a[3]).any():
            for i in np.flatnonzero(a[2] | a[3]):
                np.testing.assert_array_equal(a[4]["final_obs"][i], b[4]["final_obs"][i])
            np.testing.assert_array_equal(a[4]["_final_obs"], b[4]["_final_obs"])
        ends += int((a[2] | a[3]).sum())
    assert ends > 0   # the comparison went through autoresets


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_balance_vector_equals_sync_vector_env(mode):
    kw = {"max_episode_steps": 25, "command": "random", "sensors": NOISE}
    _compare_with_sync(lambda n, m: wenv.WIPBalanceVectorEnv(n, autoreset_mode=m, **kw),
                       lambda: wenv.WIPBalanceEnv(**kw), 6, 70, 60.0, mode)


def test_servo_vector_equals_sync_vector_env():
    kw = {"max_episode_steps": 15}
    _compare_with_sync(lambda n, m: wenv.WIPServoVectorEnv(n, autoreset_mode=m, **kw),
                       lambda: wenv.WIPServoEnv("pfl", **kw), 3, 35, 1.0,
                       AutoresetMode.NEXT_STEP)


def test_vector_make_vec_reset_mask_and_errors():
    venv = gym.make_vec("wipservo/WIPBalance-v0", num_envs=4,
                        vectorization_mode="vector_entry_point")
    assert isinstance(venv.unwrapped, wenv.WIPBalanceVectorEnv)
    assert venv.unwrapped.spec.max_episode_steps == 500
    with pytest.raises(RuntimeError, match="reset"):
        venv.step(np.zeros((4, 2), np.float32))
    obs, info = venv.reset(seed=0)
    assert obs.shape == (4, 6) and obs.dtype == np.float32 and info == {}
    venv.step(np.full((4, 2), 5.0, np.float32))
    before = venv.unwrapped.states
    mask = np.array([True, False, False, True])
    obs2, _ = venv.reset(options={"reset_mask": mask})
    after = venv.unwrapped.states
    np.testing.assert_array_equal(before[~mask], after[~mask])
    assert np.all(after[mask][:, 4] == 0.0) and np.all(before[mask][:, 4] != 0.0)
    with pytest.raises(ValueError, match="actions"):
        venv.step(np.zeros((3, 2)))
    with pytest.raises(ValueError, match="finite"):
        venv.step(np.full((4, 2), np.nan))
    with pytest.raises(ValueError, match="num_envs"):
        wenv.WIPBalanceVectorEnv(0)
    with pytest.raises(ValueError, match="autoreset_mode"):
        wenv.WIPBalanceVectorEnv(2, autoreset_mode=AutoresetMode.DISABLED)


def test_sb3_adapter_steps_and_resets():
    pytest.importorskip("stable_baselines3")
    from wipservo.envs.sb3 import SB3VecEnv

    with pytest.raises(ValueError, match="SameStep"):
        SB3VecEnv(wenv.WIPBalanceVectorEnv(2))
    venv = SB3VecEnv(wenv.WIPBalanceVectorEnv(3, max_episode_steps=4,
                                             autoreset_mode="SameStep"))
    venv.seed(1)
    obs = venv.reset()
    assert obs.shape == (3, 6)
    for _ in range(4):
        venv.step_async(np.zeros((3, 2)))
        obs, rew, dones, infos = venv.step_wait()
    assert dones.all() and all(i["TimeLimit.truncated"] for i in infos)
    assert all(i["terminal_observation"].shape == (6,) for i in infos)
    assert rew.dtype == np.float32
