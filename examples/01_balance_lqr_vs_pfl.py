"""Balance the WIP from a 0.1 rad forward lean with the LQR and with the PFL controller.

Both controllers run the nonlinear plant (RK4, 1 ms) at 1 kHz with zero velocity
command; the script prints the RMS pitch and the peak torque of each and saves the
pitch comparison plot and the two runs (.npz).

Usage::

    python examples/01_balance_lqr_vs_pfl.py [OUTPUT_DIR]    # default ./example_output
"""

from __future__ import annotations

import argparse
from pathlib import Path

from wipservo import WIPParams
from wipservo.control import LQRController, PFLController
from wipservo.dynamics.state import WIPState
from wipservo.sim import SimConfig, WIPPlant, simulate
from wipservo.viz.time_series import plot_rho_comparison, save_figure


def main(out: Path) -> None:
    """Run both controllers and write ``balance_rho.png`` and the runs to ``out``."""
    robot = WIPParams.segway_rmp200()
    config = SimConfig(dt=1e-3, control_dt=1e-3, duration=10.0)
    start = WIPState(rho=0.1)  # leaning forward 0.1 rad, at rest
    controllers = {"lqr": LQRController(robot), "pfl": PFLController(robot)}
    results = {}
    for name, ctrl in controllers.items():
        res = simulate(WIPPlant(robot), ctrl, start, reference=(0.0, 0.0), config=config)
        s = res.summary()
        print(f"{name.upper():4s} status {res.status:9s} RMS pitch {s['rms_rho']:.4f} rad  "
              f"max |rho| {s['max_abs_rho']:.4f} rad  max |tau| {s['max_abs_tau']:.1f} N m")
        res.save(out / f"balance_{name}.npz")
        results[name] = res
    fig = plot_rho_comparison(results, "Balancing from \u03c1\u2080 = 0.1 rad (v_d = 0)")
    print("wrote", save_figure(fig, out / "balance_rho.png"))


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", nargs="?", default="example_output", type=Path,
                        help="output folder (default: ./example_output)")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    main(args.out)
