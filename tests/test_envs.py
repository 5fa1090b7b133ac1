"""Gymnasium environments: API conformance, determinism, physics sanity, limits."""

from __future__ import annotations

import subprocess
import sys
import warnings

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env  # noqa: E402

import wipservo.envs as wenv  # noqa: E402
from wipservo.control import LQRController, PFLController  # noqa: E402
from wipservo.experiments.annulus import AnnulusTask  # noqa: E402
from wipservo.sim import SimResult  # noqa: E402


def _check(env_id: str, **kwargs) -> list[str]:
    env = gym.make(env_id, **kwargs)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    env.close()
    return [str(w.message) for w in caught]


def _episode(env, policy, seed=None, options=None):
    obs, info = env.reset(seed=seed, options=options)
    observations, rewards = [obs], []
    while True:
        obs, r, term, trunc, info = env.step(policy(obs, info))
        observations.append(obs)
        rewards.append(r)
        if term or trunc:
            return np.array(observations), np.array(rewards), term, trunc, info


def _controller_policy(ctrl):
    def policy(obs, info):
        s, v_d, w_d = wenv.state_from_observation(obs)
        return np.array(ctrl(info["t"], s, v_d, w_d)[:2], dtype=np.float32)
    return policy


def _zero(obs, info):
    return np.zeros(2, dtype=np.float32)


# --------------------------------------------------------------------------- registration
def test_ids_registered_and_make():
    for env_id in wenv.ENV_IDS:
        assert env_id in gym.registry
    env = gym.make("wipservo/WIPBalance-v0")
    assert isinstance(env.unwrapped, wenv.WIPBalanceEnv)
    env.close()


def test_missing_gymnasium_gives_clear_error():
    code = ("import sys; sys.modules['gymnasium'] = None\n"
            "try:\n    import wipservo.envs\nexcept ImportError as e:\n    print(e)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert "pip install 'wipservo[gym]'" in out


# --------------------------------------------------------------------------- checker
def test_check_env_balance():
    msgs = _check("wipservo/WIPBalance-v0", render_mode="rgb_array")
    # the only remark: torques in N m are not a normalized action space (by design)
    assert all("normalized" in m for m in msgs), msgs


def test_check_env_balance_normalized_float64_no_warnings():
    assert _check("wipservo/WIPBalance-v0", normalized_actions=True,
                  obs_dtype=np.float64) == []


def test_check_env_servo():
    assert _check("wipservo/WIPServo-v0", plant="kinematic", render_mode="rgb_array") == []


# --------------------------------------------------------------------------- balance env
def test_balance_spaces_documented():
    env = wenv.WIPBalanceEnv()
    lim = env.params.torque_limit
    assert env.action_space.shape == (2,)
    np.testing.assert_allclose(env.action_space.high, [lim, lim])
    assert env.observation_space.shape == (len(wenv.BALANCE_OBS_NAMES),)
    assert env.observation_space.dtype == np.float32
    assert wenv.BALANCE_OBS_NAMES == ("rho", "rhodot", "v", "omega", "v_err", "omega_err")


def test_balance_same_seed_identical_trajectories():
    env = wenv.WIPBalanceEnv(max_episode_steps=60, command="random")

    def run(seed):
        env.action_space.seed(seed)
        return _episode(env, lambda o, i: env.action_space.sample() * 0.2, seed=seed)

    a, b, c = run(3), run(3), run(4)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    assert a[0][0, 0] != c[0][0, 0]       # another seed: another initial pitch
    assert abs(a[0][0, 0]) <= env.rho0_max


@pytest.mark.parametrize("make_ctrl", [
    lambda p: PFLController(p),
    lambda p: LQRController(p, reference="velocity", dt=0.01),
], ids=["pfl", "lqr"])
def test_balance_controller_policy_stays_up_zero_action_falls(make_ctrl):
    env = wenv.WIPBalanceEnv(max_episode_steps=400)
    policy = _controller_policy(make_ctrl(env.params))
    obs, rew, term, trunc, info = _episode(env, policy, options={"rho0": 0.1})
    assert not term and trunc and len(rew) == 400
    assert np.max(np.abs(obs[:, 0])) < 0.11
    assert abs(obs[-1, 0]) < 0.01 and abs(obs[-1, 2]) < 0.05   # settled upright at rest
    assert np.all(rew > 0.0) and np.mean(rew) > 0.95            # alive bonus dominates
    res = env.result()
    assert isinstance(res, SimResult) and res.t_end == pytest.approx(4.0, abs=0.011)

    obs, rew, term, trunc, info = _episode(env, _zero, options={"rho0": 0.1})
    assert term and not trunc and info["status"] == "fell"
    assert len(rew) < 100 and abs(obs[-1, 0]) >= env.config.fall_limit - 1e-6
    assert env.result().status == "fell"
    assert rew[-1] < 0                     # no alive bonus on the terminal step


def test_balance_velocity_command_tracked():
    env = wenv.WIPBalanceEnv(max_episode_steps=600, rho0_max=0.0, command=(0.5, 0.3))
    policy = _controller_policy(PFLController(env.params))
    obs, rew, term, trunc, info = _episode(env, policy)
    assert trunc and info["v_d"] == 0.5 and info["omega_d"] == 0.3
    assert abs(obs[-1, 4]) < 0.05 and abs(obs[-1, 5]) < 0.05   # v_err, omega_err


def test_balance_action_clipping_and_normalization():
    env = wenv.WIPBalanceEnv()
    lim = env.params.torque_limit
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([1e6, -1e6]))
    np.testing.assert_array_equal(info["tau"], [lim, -lim])
    res = env.result()
    assert np.max(np.abs(res.u)) <= lim
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([np.nan, 0.0]))
    with pytest.raises(ValueError, match="action"):
        env.step(np.zeros(3))
    envn = wenv.WIPBalanceEnv(normalized_actions=True)
    envn.reset(seed=0)
    _, _, _, _, info = envn.step(np.array([0.5, -2.0]))
    np.testing.assert_allclose(info["tau"], [0.5 * lim, -lim])


def test_balance_reward_formula():
    env = wenv.WIPBalanceEnv(command=(0.2, -0.1))
    env.reset(options={"rho0": 0.05})
    tau = np.array([3.0, -1.0])
    obs, r, term, trunc, info = env.step(tau)
    o = obs.astype(float)
    cost = o[0] ** 2 + 0.1 * o[4] ** 2 + 0.1 * o[5] ** 2 + 1e-4 * float(tau @ tau)
    assert r == pytest.approx(1.0 - cost, rel=1e-6)
    assert o[4] == pytest.approx(0.2 - o[2], abs=1e-6)


def test_balance_options_and_command_changes():
    env = wenv.WIPBalanceEnv(command="random", command_range=(0.4, 0.2))
    for seed in range(5):
        _, info = env.reset(seed=seed)
        assert abs(info["v_d"]) <= 0.4 and abs(info["omega_d"]) <= 0.2
    s0 = np.zeros(9)
    s0[3], s0[4] = 0.02, 0.3
    obs, info = env.reset(options={"state": s0, "command": (0.1, 0.0)})
    assert obs[0] == pytest.approx(0.02) and obs[2] == pytest.approx(0.3)
    assert info["v_d"] == 0.1
    env.set_command(0.7, 0.0)
    obs, *_ = env.step(np.zeros(2))
    assert obs[4] == pytest.approx(0.7 - obs[2], abs=1e-6)
    with pytest.raises(ValueError, match="unknown keys"):
        env.reset(options={"rho": 0.1})
    with pytest.raises(ValueError):
        wenv.WIPBalanceEnv(command="fast")
    with pytest.raises(ValueError):
        wenv.WIPBalanceEnv(action_dt=0.0105)      # not a multiple of dt


def test_balance_obs_in_space_through_a_fall():
    env = wenv.WIPBalanceEnv(max_episode_steps=300)
    obs, *_ = _episode(env, lambda o, i: np.array([-100.0, -100.0], np.float32), seed=0)
    assert all(env.observation_space.contains(o) for o in obs)


def test_state_from_observation_roundtrip():
    obs = np.array([0.1, -0.2, 0.3, 0.4, 0.05, -0.1])
    s, v_d, w_d = wenv.state_from_observation(obs)
    assert s[3] == 0.1 and s[6] == -0.2 and s[4] == 0.3 and s[5] == 0.4
    assert v_d == pytest.approx(0.35) and w_d == pytest.approx(0.3)
    with pytest.raises(ValueError):
        wenv.state_from_observation(np.zeros(5))


def test_render_rgb_array_and_none():
    env = wenv.WIPBalanceEnv(render_mode="rgb_array")
    env.reset(seed=0)
    img = env.render()
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3
    env.step(np.zeros(2))
    assert not np.array_equal(img, env.render())
    env.close()
    env.close()
    with pytest.warns(UserWarning, match="render_mode"):
        assert wenv.WIPBalanceEnv().render() is None
    with pytest.raises(ValueError):
        wenv.WIPBalanceEnv(render_mode="human")


# --------------------------------------------------------------------------- servo env
def test_servo_spaces():
    env = wenv.WIPServoEnv("kinematic")
    assert env.observation_space.shape == (len(wenv.servo_obs_names()),) == (16,)
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    assert np.all(obs[10:15] == 1.0)                  # all dots visible at the start
    assert obs[15] == pytest.approx(info["e_r"] + env.task.servo.r_star, abs=1e-4)


def test_servo_expert_reaches_goal_kinematic():
    env = wenv.WIPServoEnv("kinematic", randomize_start=False)
    obs, info = env.reset(seed=0)
    policy = env.expert_policy()
    _, rew, term, trunc, info = _episode(env, lambda o, i: policy(o, i), seed=0)
    assert term and info["status"] == "done"
    assert abs(info["e_r"]) < 0.05 and abs(info["e_theta"]) < 0.05
    assert rew[-1] > 50                               # goal bonus
    res = env.result()
    assert res.status == "done" and "task" in res.meta
    # the same paper scenario through run_annulus takes about the same time (~59 s)
    assert 45.0 < info["t"] < 75.0


def test_servo_expert_reaches_goal_pfl_random_start():
    env = wenv.WIPServoEnv("pfl")
    obs, info = env.reset(seed=5)
    policy = env.expert_policy()
    _, rew, term, trunc, info = _episode(env, lambda o, i: policy(o, i))
    assert term and info["status"] == "done"
    # done means stopped at the goal: the true speed there (it used to end driving through)
    assert abs(env.state[4]) < env.rest_tolerance[0] and abs(env.state[5]) < 0.04


def test_servo_lost_landmark_terminates_with_penalty():
    env = wenv.WIPServoEnv("kinematic", randomize_start=False)
    env.reset(seed=0)
    _, rew, term, trunc, info = _episode(env, lambda o, i: np.array([0.0, 1.0], np.float32))
    assert term and info["status"] == "lost_landmark"
    assert rew[-1] <= -100.0 + 1e-9


def test_servo_seeded_random_starts():
    env = wenv.WIPServoEnv("kinematic")
    a, _ = env.reset(seed=1)
    b, _ = env.reset(seed=1)
    c, _ = env.reset(seed=2)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    task = AnnulusTask(r0=3.0)
    obs, info = env.reset(options={"task": task})
    assert info["e_r"] == pytest.approx(3.0 - task.servo.r_star, abs=1e-9)


def test_servo_action_clipped():
    env = wenv.WIPServoEnv("kinematic", v_max=0.3, omega_max=0.2)
    env.reset(seed=0)
    env.step(np.array([5.0, -5.0]))
    env.step(np.array([5.0, -5.0]))
    res = env.result()
    assert np.max(np.abs(res.ref[:, 0])) <= 0.3 and np.max(np.abs(res.ref[:, 1])) <= 0.2
    assert res["v"][-1] == pytest.approx(0.3)


def test_servo_camera_noise_follows_seed():
    from wipservo.sim import VisionNoise

    task = AnnulusTask(noise=VisionNoise(pixel_std=1.0))
    env = wenv.WIPServoEnv("kinematic", task=task, randomize_start=False)

    def run(seed):
        obs, _ = env.reset(seed=seed)
        out = [obs]
        for _ in range(5):
            out.append(env.step(np.array([0.1, 0.0]))[0])
        return np.array(out)

    a, b, c = run(7), run(7), run(8)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a[:, :5], c[:, :5])


def test_truncated_episode_result_is_closed():
    from wipservo.envs import WIPBalanceEnv

    env = WIPBalanceEnv(max_episode_steps=5)
    env.reset(seed=1, options={"rho0": 0.0})
    truncated = False
    while not truncated:
        _, _, terminated, truncated, _ = env.step(np.zeros(2))
        assert not terminated
    res = env.result()
    assert res.status == "completed" and "truncated" in res.message
    assert res.t_end == pytest.approx(5 * env.action_dt)
