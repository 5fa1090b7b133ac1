"""Write your own balance controller and compare it with the built-in LQR.

A balance controller is any object with ``reset()`` and
``__call__(t, state, v_d, omega_d) -> (tau_l, tau_r[, info])`` (the protocol
``wipservo.control.BalanceController``); ``state`` is the measured 9-vector
``[x, y, psi, rho, v, omega, rhodot, theta_lw, theta_rw]``. Here a PD law on the pitch
with a velocity and a yaw-rate loop balances the robot from rho0 = 0.1 rad and then
follows a step in v_d to 0.5 m/s at t = 2 s.

Usage::

    python examples/02_custom_controller.py [OUTPUT_DIR]    # default ./example_output
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from wipservo import WIPParams
from wipservo.control import ControlOutput, LQRController
from wipservo.dynamics.state import S_OMEGA, S_RHO, S_RHODOT, S_V, WIPState
from wipservo.sim import SimConfig, WIPPlant, simulate


class PDBalance:
    """PD on the pitch plus velocity and yaw-rate feedback (gains per robot, in N m).

    tau_l + tau_r = k_p rho + k_d rhodot + k_v (v - v_d)  (lean forward -> drive forward;
    too fast -> drive forward harder, which tips the body back and slows it), and
    tau_r - tau_l = k_w (omega_d - omega).
    """

    def __init__(self, k_p: float = 600.0, k_d: float = 100.0, k_v: float = 60.0,
                 k_w: float = 20.0) -> None:
        self.k_p, self.k_d, self.k_v, self.k_w = k_p, k_d, k_v, k_w

    def reset(self) -> None:
        """Stateless."""

    def __call__(self, t: float, state: np.ndarray, v_d: float, omega_d: float
                 ) -> ControlOutput:
        """Wheel torques (the plant saturates them at its torque limit)."""
        tau_sum = (self.k_p * state[S_RHO] + self.k_d * state[S_RHODOT]
                   + self.k_v * (state[S_V] - v_d))
        tau_diff = self.k_w * (omega_d - state[S_OMEGA])
        return ControlOutput(0.5 * (tau_sum - tau_diff), 0.5 * (tau_sum + tau_diff),
                             {"tau_sum": tau_sum})


def command(t: float) -> tuple[float, float]:
    """v_d steps to 0.5 m/s at t = 2 s; no turning."""
    return (0.5 if t >= 2.0 else 0.0), 0.0


def main(out: Path) -> None:
    """Simulate both controllers; write ``custom_controller.png``."""
    robot = WIPParams.segway_rmp200()
    config = SimConfig(duration=10.0)
    runs = {"PD (user)": PDBalance(), "LQR": LQRController(robot)}
    fig = Figure(figsize=(8, 5), layout="constrained")
    FigureCanvasAgg(fig)
    ax_rho, ax_v = fig.subplots(2, 1, sharex=True)
    for name, ctrl in runs.items():
        res = simulate(WIPPlant(robot), ctrl, WIPState(rho=0.1), reference=command,
                       config=config)
        s = res.summary()
        late = res.t >= 6.0
        v_err = float(np.sqrt(np.mean((res["v"][late] - 0.5) ** 2)))
        print(f"{name:10s} status {res.status:9s} RMS pitch {s['rms_rho']:.4f} rad  "
              f"RMS v error (t >= 6 s) {v_err:.4f} m/s  max |tau| {s['max_abs_tau']:.1f} N m")
        ax_rho.plot(res.t, res["rho"], label=name)
        ax_v.plot(res.t, res["v"], label=name)
    ax_v.plot(res.t, [command(t)[0] for t in res.t], "k:", label="v_d")
    ax_rho.set_ylabel("pitch \u03c1 [rad]")
    ax_v.set_ylabel("v [m/s]")
    ax_v.set_xlabel("t [s]")
    ax_rho.legend()
    ax_v.legend()
    path = out / "custom_controller.png"
    fig.savefig(path, dpi=110)
    print("wrote", path)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", nargs="?", default="example_output", type=Path,
                        help="output folder (default: ./example_output)")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    main(args.out)
