"""A balance controller written once, run interpreted and compiled: the same bits.

A numba-jitted function ``(t, measured_state, v_d, omega_d) -> (tau_l, tau_r)`` is a
balance controller that the compiled engine calls inside its loop (and the interpreted
engine calls as plain Python, so it can be stepped through in a debugger). Here a PD law
with a velocity loop balances a realistic robot (10 % heavier than its model, a 20 ms
motor lag, a push at t = 1 s, a noisy gyro with a bias integrated into the pitch
estimate, quantized encoders) while following v_d = 0.3 m/s. Both engines give the same
trajectory bit for bit, noise included, and the compiled one is much faster.

Usage::

    python examples/06_jitted_controller.py [OUTPUT_DIR]    # default ./example_output
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from numba import njit

from wipservo import WIPParams
from wipservo.dynamics.state import WIPState
from wipservo.sim import (
    ActuatedWIPPlant,
    MotorLag,
    NoisySensors,
    Push,
    SensorNoise,
    SimConfig,
    simulate,
)


@njit
def pd_balance(t, s, v_d, omega_d):
    """PD on the pitch, a velocity loop and a yaw-rate loop (N m); s is the measured
    state [x, y, psi, rho, v, omega, rhodot, theta_lw, theta_rw]."""
    tau = 600.0 * s[3] + 100.0 * s[6] + 60.0 * (s[4] - v_d)
    turn = 20.0 * (omega_d - s[5])
    return 0.5 * tau - 0.5 * turn, 0.5 * tau + 0.5 * turn


def main(out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    model = WIPParams.segway_rmp200()
    plant = ActuatedWIPPlant(model.replace(body_mass=1.1 * model.body_mass),
                             motor=MotorLag(tau=0.02), pushes=[Push(t=1.0, force=60.0)])
    sensors = NoisySensors.for_robot(model, SensorNoise(gyro_std=0.01, gyro_bias=0.002,
                                                        pitch_from_gyro=True,
                                                        tilt_filter_tau=1.0,
                                                        encoder_counts_per_rev=4096))
    cfg = SimConfig(duration=6.0, seed=42)
    runs = {}
    # the first compiled call loads (or, once per installation, compiles) the kernel
    simulate(plant, pd_balance, WIPState(rho=0.05), (0.3, 0.0), cfg.replace(duration=0.01),
             sensors=sensors, engine="compiled")
    for engine in ("compiled", "python"):
        t0 = time.perf_counter()
        runs[engine] = simulate(plant, pd_balance, WIPState(rho=0.05), (0.3, 0.0), cfg,
                                sensors=sensors, engine=engine)
        print(f"{engine:>8}: {runs[engine].status}, {time.perf_counter() - t0:.3f} s wall")
    a, b = runs["compiled"], runs["python"]
    same = np.array_equal(a.states, b.states) and np.array_equal(a.u, b.u)
    print(f"same bits in both modes: {same}; final v = {a['v'][-1]:.3f} m/s, "
          f"max |rho| = {np.abs(a['rho']).max():.3f} rad")
    fig = Figure(figsize=(7, 4))
    FigureCanvasAgg(fig)
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    ax1.plot(a.t, a["rho"], label="rho (true)")
    ax1.set_ylabel("rho [rad]")
    ax2.plot(a.t, a["v"], label="v")
    ax2.axhline(0.3, ls="--", c="k", lw=0.8, label="v_d")
    ax2.set_ylabel("v [m/s]")
    ax2.set_xlabel("t [s]")
    for ax in (ax1, ax2):
        ax.axvline(1.0, c="grey", lw=0.6)
        ax.legend(loc="upper right")
    ax1.set_title("jitted PD controller, realistic robot (push at t = 1 s)")
    fig.tight_layout()
    fig.savefig(out / "jitted_controller.png", dpi=100)
    print(f"wrote {out / 'jitted_controller.png'}")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", nargs="?", default="example_output", type=Path)
    main(ap.parse_args().out)
