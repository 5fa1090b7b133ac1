"""The protocols of the closed loop's pluggable parts: reference sources and sensors.

Built-in implementations have a compiled form (:mod:`wipservo.sim.pack`); any other
object that follows these protocols runs in the interpreted mode.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np

__all__ = ["ReferenceUpdate", "ReferenceSource", "ConstantReference", "FunctionReference",
           "IdealSensors"]


class ReferenceUpdate(NamedTuple):
    """What a reference source returns at a frame.

    ``status`` ends the run when not ``None`` (e.g. ``"done"``, ``"lost_landmark"``).
    """

    v_d: float
    omega_d: float
    status: str | None = None
    message: str = ""
    info: dict[str, float] | None = None


@runtime_checkable
class ReferenceSource(Protocol):
    """Produces (v_d, omega_d) at the camera frame rate from the *measured* state.

    ``update`` gets the sensors' output (the balance controller's measured state, as
    :class:`~wipservo.sim.NoisySensors` or the user's sensor model give it), never the
    plant's true state. The visual-servo loop (camera, features, servo controller) is one
    such source; it owns the camera as its sensor. ``has_goal = True`` makes a run that ends by time
    ``timeout`` instead of ``completed``.
    """

    has_goal: bool

    def reset(self, rng: np.random.Generator) -> None:
        """Prepare for a new run."""

    def update(self, t: float, state: np.ndarray) -> ReferenceUpdate:
        """Command for the frame at time ``t``."""


class ConstantReference:
    """A fixed velocity command (v_d [m/s], omega_d [rad/s])."""

    has_goal = False

    def __init__(self, v_d: float = 0.0, omega_d: float = 0.0) -> None:
        self.v_d, self.omega_d = float(v_d), float(omega_d)

    def reset(self, rng: np.random.Generator) -> None:
        """Nothing to reset."""

    def update(self, t: float, state: np.ndarray) -> ReferenceUpdate:
        """The constant command."""
        return ReferenceUpdate(self.v_d, self.omega_d)


class FunctionReference(ConstantReference):
    """A command given as a function of time ``fn(t) -> (v_d, omega_d)`` (at frames)."""

    def __init__(self, fn: Callable[[float], tuple[float, float]]) -> None:
        super().__init__()
        self.fn = fn

    def update(self, t: float, state: np.ndarray) -> ReferenceUpdate:
        v, w = self.fn(t)
        return ReferenceUpdate(float(v), float(w))


class IdealSensors:
    """Measured state = true state (the noise models plug in here)."""

    def reset(self, rng: np.random.Generator) -> None:
        """Nothing to reset."""

    def measure(self, t: float, state: np.ndarray) -> np.ndarray:
        """A copy of the true state."""
        return state.copy()
