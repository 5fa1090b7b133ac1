"""Policy loops in the Gymnasium environments (``pip install "wipservo[gym]"``).

1. ``wipservo/WIPBalance-v0``: the action is the pair of wheel torques. A hand-written
   PD policy on the observation balances the robot for the whole episode; the zero
   policy falls (the episode terminates).
2. ``wipservo/WIPServo-v0``: the action is the velocity command (v_d, omega_d); the
   built-in PFL controller balances. The paper's switched controller, available as
   ``env.unwrapped.expert_policy()``, drives to the goal.

Saves the balance episode's pitch plot, a rendered frame and a GIF of the servo episode.

Usage::

    python examples/05_gym_env.py [OUTPUT_DIR]    # default ./example_output
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from PIL import Image

import wipservo.envs  # noqa: F401  (registers the environments)
from wipservo.viz.animate import animate_run


def pd_policy(obs: np.ndarray) -> np.ndarray:
    """Torques from obs = [rho, rhodot, v, omega, v_d - v, omega_d - omega]."""
    rho, rhodot, _, _, v_err, w_err = obs
    tau_sum = 600.0 * rho + 100.0 * rhodot - 60.0 * v_err
    tau_diff = 20.0 * w_err
    return np.array([0.5 * (tau_sum - tau_diff), 0.5 * (tau_sum + tau_diff)],
                    dtype=np.float32)


def run_episode(env: gym.Env, policy: Callable[[np.ndarray], np.ndarray], seed: int
                ) -> tuple[float, int, dict[str, Any]]:
    """One episode; returns (return, steps, last info)."""
    obs, info = env.reset(seed=seed)
    total, steps = 0.0, 0
    while True:
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        total += float(reward)
        steps += 1
        if terminated or truncated:
            return total, steps, {**info, "terminated": terminated}


def main(out: Path) -> None:
    """Run the episodes and write the files."""
    env = gym.make("wipservo/WIPBalance-v0", render_mode="rgb_array", command=(0.3, 0.2))
    for name, policy in (("PD", pd_policy), ("zero", lambda obs: np.zeros(2, np.float32))):
        ret, steps, info = run_episode(env, policy, seed=0)
        print(f"balance, {name:4s} policy: {steps:3d} steps, return {ret:8.2f}, "
              f"terminated {info['terminated']} (status {info['status']})")
    ret, steps, info = run_episode(env, pd_policy, seed=1)
    Image.fromarray(env.render()).save(out / "gym_balance_frame.png")
    res = env.unwrapped.result()  # the episode as a SimResult
    fig = Figure(figsize=(7, 3), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    ax.plot(res.t, res["rho"], label="\u03c1 [rad]")
    ax.plot(res.t, res["v"], label="v [m/s]")
    ax.set_xlabel("t [s]")
    ax.legend()
    fig.savefig(out / "gym_balance_episode.png", dpi=110)
    env.close()

    senv = gym.make("wipservo/WIPServo-v0", plant="pfl", max_episode_steps=3500)
    obs, info = senv.reset(seed=0)
    expert = senv.unwrapped.expert_policy()
    total, steps = 0.0, 0
    while True:
        obs, reward, terminated, truncated, info = senv.step(expert(obs, info))
        total += float(reward)
        steps += 1
        if terminated or truncated:
            break
    print(f"servo, expert policy: {steps} steps ({info['t']:.1f} s), status {info['status']}, "
          f"return {total:.1f}, final e_r {info['e_r']:+.3f} m, e_theta {info['e_theta']:+.3f}")
    print("wrote", animate_run(senv.unwrapped.result(), out / "gym_servo.gif", fps=6))
    senv.close()


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", nargs="?", default="example_output", type=Path,
                        help="output folder (default: ./example_output)")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    main(args.out)
