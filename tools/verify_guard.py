"""Verify the servo guards over the property-test starts (issue 10).

Usage: ``python tools/verify_guard.py [N] [--out FILE]`` (default N = 2000). For the LQR
and PFL plants and both guards ("paper", "predictive") it runs every start of
``tests/test_servo_properties.random_starts`` (compiled engine, recorded) and reports the
largest annulus violation, the fewest landmark dots in the image, the statuses, and the
predictive/paper task-time ratios (median and worst), as JSON.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from test_servo_properties import random_starts  # noqa: E402
from wipservo.experiments.annulus import AnnulusTask, run_annulus  # noqa: E402


def main(argv: list[str]) -> int:
    """Entry point."""
    n = int(argv[0]) if argv and not argv[0].startswith("--") else 2000
    out = Path(argv[argv.index("--out") + 1]) if "--out" in argv else None
    base = AnnulusTask()
    r0, th0, b0, near = random_starts(base, n)
    report: dict[str, object] = {"n_starts": n, "n_near_opposite": int(near.sum())}
    for plant in ("lqr", "pfl"):
        times = {}
        for guard in ("paper", "predictive"):
            task = base.replace(servo=base.servo.replace(guard=guard))
            t0 = time.perf_counter()
            rows = [run_annulus(plant, task=task.replace(r0=a, theta0=b, beta0=c),
                                engine="compiled").meta["metrics"]
                    for a, b, c in zip(r0, th0, b0, strict=True)]
            viol = np.array([m["annulus_violation_m"] for m in rows])
            dots = np.array([m["min_dots_in_image"] for m in rows])
            status = [m["status"] for m in rows]
            times[guard] = np.array([m["t_end"] for m in rows])
            report[f"{plant}/{guard}"] = {
                "done": sum(s == "done" for s in status), "statuses": sorted(set(status)),
                "max_annulus_violation_m": float(viol.max()),
                "starts_outside_5cm": int(np.sum(viol > 0.05)),
                "min_dots_in_image": int(dots.min()),
                "starts_losing_a_dot": int(np.sum(dots < 5)),
                "max_abs_final_e_theta": float(max(abs(m["final_e_theta"]) for m in rows)),
                "median_time_s": float(np.median(times[guard])),
                "wall_s": round(time.perf_counter() - t0, 1)}
            print(plant, guard, report[f"{plant}/{guard}"], flush=True)
        ratio = times["predictive"] / times["paper"]
        report[f"{plant}/time_ratio_predictive_to_paper"] = {
            "median": float(np.median(ratio)), "worst": float(ratio.max()),
            "best": float(ratio.min())}
        print(plant, report[f"{plant}/time_ratio_predictive_to_paper"], flush=True)
    text = json.dumps(report, indent=2)
    if out:
        out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
