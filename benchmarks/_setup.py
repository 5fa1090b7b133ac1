"""What the benchmarks share: the robot, the two starts, the best-of timer, the annulus
task's parts and an unrecorded kernel call."""

from __future__ import annotations

import math
import time
from typing import Any

from wipservo import WIPParams
from wipservo.control.servo import SwitchedServoController
from wipservo.params import CameraParams
from wipservo.params.landmark import LandmarkParams
from wipservo.sim import VisualServoSource, WIPPlant, WIPState

__all__ = ["P", "S_BAL", "S_ANN", "_best", "_annulus", "_kernel_call"]

P = WIPParams.segway_rmp200()
S_BAL = WIPState(rho=0.05)
S_ANN = WIPState(x=4 * math.cos(-math.pi / 4), y=4 * math.sin(-math.pi / 4),
                 psi=-math.pi / 4 + math.pi)


def _best(fn: Any, repeat: int) -> float:
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def _annulus(ctrl: Any, plant: Any = None, noise: Any = None,
             lost_timeout: float = 0.0) -> tuple[Any, Any, Any]:
    src = VisualServoSource(SwitchedServoController(), CameraParams.for_robot(P),
                            LandmarkParams(), P, noise=noise, lost_timeout=lost_timeout)
    return plant or WIPPlant(P), ctrl, src


def _kernel_call(ep: Any, s0: WIPState, seed: int = 0) -> Any:
    """One unrecorded episode through the serial batch kernel, without the wrapper."""
    from wipservo.sim import _jit
    from wipservo.sim.episode import init_state

    X0 = init_state(ep.P, ep.I, s0.to_array(), seed)

    def call() -> None:
        _jit.run_batch_serial(ep.P[None], ep.I[None], X0[None].copy())

    return call
