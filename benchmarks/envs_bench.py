"""(i) The Gymnasium environments, side by side in one process: gymnasium's CartPole-v1
(the reference of an environment step), ``WIPBalance-v0`` and ``WIPServo-v0`` on the
interpreted and on the compiled tick, and the native vector environments on the compiled
batch (all cores). Every row is per environment step, resets included. The action is
constant: zero torques on a robot that starts exactly upright (``rho0_max=0``: it stays
there, the episodes run to their truncation, so the rows time the step, not a fall), and
a constant velocity command for the servo.

Run alone: ``python benchmarks/envs_bench.py [--quick]``; ``benchmarks/run.py`` includes
these rows.
"""

from __future__ import annotations

import argparse
import os
import time
from typing import Any

import numpy as np


def _per_step(env: Any, n: int, act: Any) -> float:
    env.reset(seed=0)
    t0 = time.perf_counter()
    for _ in range(n):
        _, _, term, trunc, _ = env.step(act)
        if term or trunc:
            env.reset()
    return (time.perf_counter() - t0) / n


def _best(fn: Any, repeat: int) -> float:
    return min(fn() for _ in range(repeat))


def _vec_per_step(venv: Any, n_steps: int, act: np.ndarray) -> float:
    venv.reset(seed=0)
    venv.step(act)
    t0 = time.perf_counter()
    for _ in range(n_steps):
        venv.step(act)
    return (time.perf_counter() - t0) / (n_steps * venv.num_envs)


def bench_envs(rows: list[dict[str, Any]], quick: bool, row: Any) -> dict[str, Any]:
    """Append the (i) rows with ``row(rows, name, seconds, steps, **extra)``."""
    try:
        import gymnasium as gym

        import wipservo.envs as wenv
    except ImportError:
        print("  (i) gymnasium not installed: pip install wipservo[gym]")
        return {}
    rep = 2 if quick else 3
    scale = 1 if quick else 4
    cp = gym.make("CartPole-v1").unwrapped
    t_cp = _best(lambda: _per_step(cp, 20000 * scale, 0), rep)
    row(rows, "(i) gymnasium CartPole-v1 step", t_cp, 1.0, group="i", vs_cartpole=1.0)
    zero = np.zeros(2, np.float32)
    cmd = np.array([0.3, 0.1], np.float32)
    out: dict[str, Any] = {"cartpole_us": 1e6 * t_cp}
    for name, make, act, n in (
            ("WIPBalance-v0", lambda e: wenv.WIPBalanceEnv(engine=e, rho0_max=0.0), zero,
             2000),
            ("WIPServo-v0", lambda e: wenv.WIPServoEnv("pfl", engine=e), cmd, 200)):
        times = {}
        for eng, k in (("python", n // 4), ("compiled", n * 10)):
            env = make(eng)
            env.reset(seed=0)
            env.step(act)  # load the kernels
            times[eng] = _best(lambda env=env, k=k, act=act: _per_step(env, k * scale, act),
                               rep)
            row(rows, f"(i) {name} step, {'interpreted' if eng == 'python' else eng} tick",
                times[eng], 1.0, group="i", vs_cartpole=times[eng] / t_cp)
        rows[-1]["speedup_vs_interpreted"] = times["python"] / times["compiled"]
        out[f"{name}_us"] = {k: 1e6 * v for k, v in times.items()}
    nthread = os.cpu_count() or 1
    for name, make, act, n_env, n in (
            ("WIPBalanceVectorEnv", lambda n: wenv.WIPBalanceVectorEnv(n, rho0_max=0.0), zero,
             256, 400),
            ("WIPServoVectorEnv", wenv.WIPServoVectorEnv, cmd, 64, 100)):
        venv = make(n_env)
        acts = np.tile(act, (n_env, 1))
        t = _best(lambda venv=venv, acts=acts, n=n: _vec_per_step(venv, n * scale // 2 + 1,
                                                                  acts), rep)
        row(rows, f"(i) {name}, {n_env} envs, {nthread} threads (per env step)", t, 1.0,
            group="i", vs_cartpole=t / t_cp, env_steps_per_s=1.0 / t, threads=nthread)
        out[f"{name}_steps_per_s"] = 1.0 / t
    return out


def main() -> int:
    import sys

    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from _rows import row as _row

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    rows: list[dict[str, Any]] = []
    bench_envs(rows, args.quick, _row)
    for r in rows:
        print(f"  {r['name']:<62s} {r['ns_per_step'] / 1e3:9.2f} us/step "
              f"{r['vs_cartpole']:8.2f}x CartPole"
              + (f"  {r['speedup_vs_interpreted']:.0f}x the interpreted"
                 if "speedup_vs_interpreted" in r else ""))
    print("load average", os.getloadavg())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
