"""Train stable-baselines3 PPO to balance the robot, on the native vector environment.

``WIPBalanceVectorEnv`` steps 64 lanes of the compiled closed loop in one call; the
agent sets the wheel torques (normalized to [-1, 1]) from the *measured* pitch, pitch rate
and velocities. Training runs in rounds; after each round the deterministic policy is
evaluated on 32 fresh episodes (initial pitch up to 0.1 rad, 5 s each), and training stops
once every one of them stays up for the whole episode and ends within 0.05 rad of upright.

Needs ``pip install "wipservo[rl]"`` (stable-baselines3 and PyTorch).

Usage::

    python examples/08_ppo_balance.py [OUTPUT_DIR] [--max-steps N] [--seed S]

``WIPSERVO_EXAMPLE_SMOKE=1`` (the example test) runs one short round only. Writes
``ppo_balance.json`` (steps, wall time, evaluation) and ``ppo_balance.png`` (the pitch of
the evaluation episodes).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np
import torch
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

from wipservo.envs import WIPBalanceVectorEnv
from wipservo.envs.sb3 import SB3VecEnv

N_ENVS = 64
N_EVAL = 32
ROUND = 32_768  # environment steps per training round


def evaluate(model: PPO, norm: VecNormalize, seed: int) -> dict[str, object]:
    """Deterministic episodes on fresh lanes: how many stay up, and their pitch."""
    venv = WIPBalanceVectorEnv(N_EVAL, normalized_actions=True, autoreset_mode="SameStep")
    obs, _ = venv.reset(seed=seed)
    alive = np.ones(N_EVAL, dtype=bool)
    rho = [obs[:, 0].astype(float)]
    for _ in range(venv._env.max_episode_steps):  # noqa: SLF001 - the episode length
        act, _ = model.predict(norm.normalize_obs(obs), deterministic=True)
        obs, _, term, trunc, info = venv.step(act)
        now = obs[:, 0].astype(float)
        for i in np.flatnonzero(term | trunc):  # the lane's last observation
            now[i] = float(info["final_obs"][i][0])
        rho.append(np.where(alive, now, np.nan))
        alive &= ~term
    final = np.abs(rho[-1])
    ok = alive & (np.nan_to_num(final, nan=1.0) < 0.05)
    return {"up": int(alive.sum()), "settled": int(ok.sum()), "n": N_EVAL,
            "max_final_abs_rho": float(np.nanmax(final)) if alive.any() else None,
            "rho": np.array(rho)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", nargs="?", default="example_output")
    ap.add_argument("--max-steps", type=int, default=2_000_000,
                    help="give up after this many environment steps")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    smoke = os.environ.get("WIPSERVO_EXAMPLE_SMOKE") == "1"
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(max(1, (os.cpu_count() or 1) // 2))

    base = SB3VecEnv(WIPBalanceVectorEnv(N_ENVS, normalized_actions=True,
                                         autoreset_mode="SameStep"))
    base.seed(args.seed)
    # observations scaled by their running statistics (the reward as it is)
    venv = VecNormalize(VecMonitor(base), norm_obs=True, norm_reward=False)
    n_steps = 64
    # a small initial exploration noise (std 0.37 of the torque limit): with std 1 the
    # random torques throw the robot over before anything is learned
    model = PPO("MlpPolicy", venv, n_steps=n_steps, batch_size=n_steps * N_ENVS // 4,
                n_epochs=10, gamma=0.99, gae_lambda=0.95, learning_rate=3e-4, ent_coef=0.0,
                clip_range=0.2, policy_kwargs={"log_std_init": -1.0}, seed=args.seed,
                verbose=0, device="cpu")
    round_steps = n_steps * N_ENVS if smoke else ROUND
    t0 = time.perf_counter()
    trained, ev = 0, evaluate(model, venv, 10_000)
    while trained < args.max_steps:
        model.learn(total_timesteps=round_steps, reset_num_timesteps=False)
        trained = int(model.num_timesteps)
        ev = evaluate(model, venv, 10_000 + trained)
        wall = time.perf_counter() - t0
        lens = [e["l"] for e in model.ep_info_buffer]
        print(f"{trained:>9,d} steps  {wall:7.1f} s  training episodes "
              f"{np.mean(lens) if lens else 0:5.0f} steps  up {ev['up']}/{ev['n']}  "
              f"settled {ev['settled']}/{ev['n']}", flush=True)
        if smoke or ev["settled"] == ev["n"]:
            break
    wall = time.perf_counter() - t0
    balanced = ev["settled"] == ev["n"]
    summary = {"balanced": balanced, "env_steps": trained, "wall_s": round(wall, 1),
               "n_envs": N_ENVS, "eval": {k: v for k, v in ev.items() if k != "rho"},
               "smoke": smoke, "torch_threads": torch.get_num_threads()}
    (out / "ppo_balance.json").write_text(json.dumps(summary, indent=2) + "\n")

    fig = Figure(figsize=(6, 3.2))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    rho = ev["rho"]
    t = np.arange(len(rho)) * 0.01
    ax.plot(t, rho, lw=0.8)
    ax.set(xlabel="t [s]", ylabel="measured pitch rho [rad]",
           title=f"PPO after {trained:,d} steps ({wall:.0f} s): "
                 f"{ev['settled']}/{ev['n']} balanced")
    fig.tight_layout()
    fig.savefig(out / "ppo_balance.png", dpi=100)
    print(("balanced" if balanced else "not balanced yet") +
          f" after {trained:,d} environment steps in {wall:.1f} s; wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
