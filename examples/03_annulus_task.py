"""The paper's visual-servo task: reach the goal pose in front of a landmark while the
landmark stays in view and the robot stays inside the annulus.

The same switched servo controller drives the kinematic unicycle and the PFL-balanced
WIP; the script prints the completion times and saves the overlay figure (top views,
e_r and e_theta) and a GIF of the WIP run.

Usage::

    python examples/03_annulus_task.py [OUTPUT_DIR]    # default ./example_output
"""

from __future__ import annotations

import argparse
from pathlib import Path

from wipservo.experiments.annulus import AnnulusTask, run_annulus
from wipservo.viz.animate import animate_run
from wipservo.viz.annulus_plots import plot_annulus_overlay


def main(out: Path) -> None:
    """Run both plants; write ``annulus_overlay.png`` and ``annulus_pfl.gif``."""
    task = AnnulusTask()  # start 4 m away at -45 deg, goal 2.5 m in front of the landmark
    results = {}
    for plant in ("kinematic", "pfl"):
        res = run_annulus(plant, task=task)
        m = res.meta["metrics"]
        done = m["completion_time"]
        print(f"{plant:9s} status {res.status:6s} completion "
              f"{'-' if done is None else f'{done:.2f} s'}  switches {m['switches']}  "
              f"r in [{m['r_min']:.2f}, {m['r_max']:.2f}] m  max |beta| "
              f"{m['max_abs_beta']:.3f} rad (half FOV {m['half_fov_h']:.3f})")
        results[plant] = res
    fig = plot_annulus_overlay(results)
    fig.savefig(out / "annulus_overlay.png", dpi=110)
    print("wrote", out / "annulus_overlay.png")
    print("wrote", animate_run(results["pfl"], out / "annulus_pfl.gif", fps=8))


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", nargs="?", default="example_output", type=Path,
                        help="output folder (default: ./example_output)")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    main(args.out)
