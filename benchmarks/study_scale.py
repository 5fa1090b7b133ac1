"""Study throughput by scheduler: noisy annulus studies, serial / processes / Dask.

Usage::

    python benchmarks/study_scale.py --runs 1000 --jobs 2
    python benchmarks/study_scale.py --runs 10000 --jobs 2 --schedulers processes,dask

Prints one row per scheduler (runs, wall s, runs/s) and checks that every scheduler gave
the same rows as the first one. The perturbations are those of benchmarks/run.py (f):
gyro noise and bias, motor lag, pixel noise, one frame of latency, mass mismatch. Each
study writes its store to a temporary folder (the durable path a user takes).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time

PERTURB = {"gyro_std": 0.01, "gyro_bias": 0.005, "motor_tau": 0.02, "pixel_std": 0.5,
           "latency_frames": 1, "mass_rel_std": 0.1}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=1000)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--schedulers", default="serial,processes,dask")
    ap.add_argument("--json", dest="json_out", help="Write the rows as JSON here.")
    a = ap.parse_args()
    from wipservo.experiments.study import run_study
    from wipservo.sim.compiled import warmup

    warmup()  # kernels compiled/loaded before timing
    rows, ref = [], None
    for sched in a.schedulers.split(","):
        kw = {"n_jobs": 1} if sched == "serial" else {"n_jobs": a.jobs, "scheduler": sched}
        with tempfile.TemporaryDirectory() as d:
            t0 = time.perf_counter()
            st = run_study("annulus", "pfl", a.runs, seed=0, perturbations=PERTURB,
                           out_dir=d, n_worst=0, figure=False, **kw)
            wall = time.perf_counter() - t0
        same = ref is None or st.runs == ref
        ref = ref or st.runs
        row = {"scheduler": sched, "jobs": kw["n_jobs"], "runs": a.runs, "wall_s": wall,
               "runs_per_s": a.runs / wall, "success_rate": st.success_rate,
               "identical": same}
        rows.append(row)
        print(f"{sched:<10s} jobs {kw['n_jobs']}  {a.runs} runs  {wall:7.1f} s  "
              f"{a.runs / wall:7.1f} runs/s  success {st.success_rate:.3f}  "
              f"identical {same}", flush=True)
    if a.json_out:
        with open(a.json_out, "w") as fh:
            json.dump(rows, fh, indent=2)


if __name__ == "__main__":
    main()
