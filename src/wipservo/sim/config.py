"""Simulation rates and limits (SPEC.md 2 and 4)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from ..errors import InputError
from ..params._validate import check_unknown_keys
from ..params.declare import param, validate

__all__ = ["SimConfig"]


@dataclass(frozen=True)
class SimConfig:
    """Rates and stop rules of a closed-loop run: the ``[sim]`` table, declared once
    below. Neither period needs to be a multiple of ``dt`` (a 30 Hz camera on a 1 ms
    plant): event j of a period T is taken at the first plant step at or after ``j T``
    (a due instant within 1e-9 relative of a step counts as that step), and held until
    the next."""

    dt: float = param(1e-3, "plant integration step (fixed-step RK4)", "s", low=0.0,
                      high=1.0, low_open=True)
    control_dt: float = param(1e-3, "balance-controller period, at least dt (zero-order "
                              "hold)", "s", low=0.0, high=10.0, low_open=True)
    frame_dt: float = param(0.02, "camera / servo-controller period, at least dt", "s",
                            low=0.0, high=10.0, low_open=True)
    duration: float = param(10.0, "run length (a run may end earlier: a failure or done)",
                            "s", low=0.0, high=1e6, low_open=True)
    fall_limit: float = param(0.6, "|rho| beyond which the run ends with status fell",
                              "rad", low=0.0, high=math.pi, low_open=True)
    record_every: int = param(1, "keep every k-th plant step in the result", "steps",
                              low=1, high=10**9)
    seed: int = param(0, "seed of the run's generator streams (sensors, camera noise; a "
                      "full 64-bit seed, through a SeedSequence)", low=0, high=2**64 - 1)

    def __post_init__(self) -> None:
        validate(self)
        for name in ("control_dt", "frame_dt"):
            ratio = getattr(self, name) / self.dt
            if ratio < 1.0 - 1e-9:
                raise InputError(
                    f"SimConfig.{name} = {getattr(self, name)!r}: must be at least dt = "
                    f"{self.dt!r} (one update per plant step at most)"
                )

    @staticmethod
    def _ratio(period: float, dt: float) -> float:
        ratio = period / dt
        r = round(ratio)
        return float(r) if abs(ratio - r) <= 1e-9 * max(1.0, ratio) else ratio

    @property
    def control_ratio(self) -> float:
        """Control period in plant steps (an exact integer when it is one)."""
        return self._ratio(self.control_dt, self.dt)

    @property
    def frame_ratio(self) -> float:
        """Frame period in plant steps (an exact integer when it is one)."""
        return self._ratio(self.frame_dt, self.dt)

    @property
    def control_every(self) -> int:
        """Plant steps per controller update (rounded when not an integer)."""
        return max(1, int(round(self.control_dt / self.dt)))

    @property
    def frame_every(self) -> int:
        """Plant steps per camera frame (rounded when not an integer)."""
        return max(1, int(round(self.frame_dt / self.dt)))

    @property
    def n_steps(self) -> int:
        """Plant steps in ``duration``."""
        return int(round(self.duration / self.dt))

    def replace(self, **changes: Any) -> SimConfig:
        """A validated copy with some fields changed."""
        check_unknown_keys("SimConfig", changes, {f.name for f in dataclasses.fields(self)})
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """The fields as a dict."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> SimConfig:
        """Build from a dict; unknown keys raise ``ValueError`` naming them."""
        check_unknown_keys("SimConfig", data, {f.name for f in dataclasses.fields(cls)})
        return cls(**data)
