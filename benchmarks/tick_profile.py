"""Where the compiled loop's time per step goes, and its floor (issue 20's loop target).

Run ``python benchmarks/tick_profile.py [--json out.json]``. In one process, ns per 1 ms
step of the same robot (``WIPParams.segway_rmp200()``), best of 7:

1. **plant floor**: the RK4 step alone (four evaluations of the nonlinear WIP model, the
   package's own ``wip_rk4_scalar``), torques from a fixed linear feedback on pitch, in a
   bare numba loop: the least any loop with this integrator can cost;
2. **plant + LQR law**: the same with the package's ``lqr_law`` on the true state (a loop
   with no sensors, no records, no layout);
3. **the tick, balance LQR**: the episode kernel (``run_batch_serial`` of one lane) on the
   balance task: sensors (read every tick), the end rules, the contact check, the state
   layout;
4. **the tick, annulus task LQR and PFL**: (3) plus the camera and the switched servo at
   50 Hz.

The differences are the profile: (2) - (1) the control law, (3) - (2) what the loop adds
to a hand-written controller loop, (4) - (3) the camera and servo.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _rows import row  # noqa: E402
from _setup import S_ANN, S_BAL, P, _annulus, _best, _kernel_call  # noqa: E402

from wipservo._atomic import write_json  # noqa: E402
from wipservo.control.lqr import LQRController, lqr_law  # noqa: E402
from wipservo.control.pfl import PFLController  # noqa: E402
from wipservo.dynamics.integrate import wip_rk4_scalar  # noqa: E402
from wipservo.params.robot import P_R, P_W  # noqa: E402
from wipservo.sim import SimConfig, WIPPlant  # noqa: E402
from wipservo.sim import _jit as _registers_jitables  # noqa: E402, F401
from wipservo.sim.compiled import pack_episode, run_compiled  # noqa: E402

N_STEPS = 100_000


@njit(cache=False)
def _plant_floor(pa: np.ndarray, s0: np.ndarray, n: int, dt: float) -> float:
    x, y, psi, rho, v, om, rd, tl, tr = (s0[0], s0[1], s0[2], s0[3], s0[4], s0[5],
                                         s0[6], s0[7], s0[8])
    for _ in range(n):
        tau = 60.0 * rho + 10.0 * rd  # pushes the wheels under the body
        x, y, psi, rho, v, om, rd, tl, tr = wip_rk4_scalar(
            pa, x, y, psi, rho, v, om, rd, tl, tr, tau, tau, dt)
    return x + rho


@njit(cache=False)
def _plant_lqr(pa: np.ndarray, K: np.ndarray, s0: np.ndarray, n: int, dt: float,
               tau_max: float) -> float:
    x, y, psi, rho, v, om, rd, tl, tr = (s0[0], s0[1], s0[2], s0[3], s0[4], s0[5],
                                         s0[6], s0[7], s0[8])
    R, W = pa[P_R], pa[P_W]
    for _ in range(n):
        dtr = (v + 0.5 * W * om) / R
        dtl = (v - 0.5 * W * om) / R
        tau_l, tau_r, _, _ = lqr_law(K, tr, dtr, tl, dtl, rho, rd, 0.0, 0.0, 0.0, 0.0,
                                     tau_max)
        x, y, psi, rho, v, om, rd, tl, tr = wip_rk4_scalar(
            pa, x, y, psi, rho, v, om, rd, tl, tr, tau_l, tau_r, dt)
    return x + rho


def profile(repeat: int = 7) -> list[dict[str, Any]]:
    """The rows of the module docstring, measured side by side."""
    rows: list[dict[str, Any]] = []
    pa = P.as_array()
    s0 = S_BAL.to_array()
    lqr = LQRController(P)
    K = np.ascontiguousarray(lqr.K)
    tau_max = float(P.torque_limit) if math.isfinite(P.torque_limit) else 1e300
    _plant_floor(pa, s0, 10, 1e-3)
    _plant_lqr(pa, K, s0, 10, 1e-3, tau_max)
    sec = _best(lambda: _plant_floor(pa, s0, N_STEPS, 1e-3), repeat)
    row(rows, "(j) plant floor: RK4 of the WIP model, fixed feedback", sec, N_STEPS,
        group="j")
    sec = _best(lambda: _plant_lqr(pa, K, s0, N_STEPS, 1e-3, tau_max), repeat)
    row(rows, "(j) RK4 + lqr_law on the true state, bare loop", sec, N_STEPS, group="j")
    ep = pack_episode(WIPPlant(P), LQRController(P), (0.5, 0.2), SimConfig(duration=10.0))
    sec = _best(_kernel_call(ep, S_BAL), repeat)
    row(rows, "(j) the tick, balance LQR (episode kernel)", sec, 1e4, group="j")
    for name, ctrl in (("LQR", LQRController(P)), ("PFL", PFLController(P))):
        plant, c, src = _annulus(ctrl)
        ep = pack_episode(plant, c, src, SimConfig(duration=150))
        call = _kernel_call(ep, S_ANN)
        res = run_compiled(plant, c, src, SimConfig(duration=150), S_ANN)
        sec = _best(call, repeat)
        row(rows, f"(j) the tick, annulus task {name} (camera + servo)", sec,
            round(res.t_end / 1e-3), group="j", status=res.status)
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", help="write the rows to this file")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    rows = profile()
    if args.json:
        write_json(args.json, {"rows": rows}, indent=1)
    print(f"  ({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
