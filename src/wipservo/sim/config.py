"""Simulation rates and limits (SPEC.md 2 and 4)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from ..params._validate import check_int, check_real, check_unknown_keys

__all__ = ["SimConfig"]


@dataclass(frozen=True)
class SimConfig:
    """Rates and stop rules of a closed-loop run.

    Parameters
    ----------
    dt : float
        Plant integration step (fixed-step RK4) [s].
    control_dt : float
        Balance-controller period [s], at least ``dt`` (zero-order hold).
    frame_dt : float
        Camera / servo-controller period [s], at least ``dt``. Neither period needs to
        be a multiple of ``dt`` (a 30 Hz camera on a 1 ms plant): event j of a period T
        is taken at the first plant step at or after ``j T`` (a due instant within 1e-9
        relative of a step counts as that step), and held until the next.
    duration : float
        Run length [s] (a run may end earlier with a failure or ``done``).
    fall_limit : float
        |rho| beyond which the run ends with status ``fell`` [rad].
    record_every : int
        Keep every k-th plant step in the result (1 keeps all).
    seed : int
        Seed of the run's ``numpy.random.Generator`` (sensors, perturbations).
    """

    dt: float = 1e-3
    control_dt: float = 1e-3
    frame_dt: float = 0.02
    duration: float = 10.0
    fall_limit: float = 0.6
    record_every: int = 1
    seed: int = 0

    def __post_init__(self) -> None:
        o = "SimConfig"
        set_ = object.__setattr__
        set_(self, "dt", check_real(o, "dt", self.dt, low=0.0, high=1.0))
        set_(self, "control_dt", check_real(o, "control_dt", self.control_dt, low=0.0, high=10.0))
        set_(self, "frame_dt", check_real(o, "frame_dt", self.frame_dt, low=0.0, high=10.0))
        set_(self, "duration", check_real(o, "duration", self.duration, low=0.0, high=1e6))
        set_(self, "fall_limit", check_real(o, "fall_limit", self.fall_limit, low=0.0,
                                            high=3.2))
        set_(self, "record_every", check_int(o, "record_every", self.record_every))
        set_(self, "seed", check_int(o, "seed", self.seed, low=0))
        for name in ("control_dt", "frame_dt"):
            ratio = getattr(self, name) / self.dt
            if ratio < 1.0 - 1e-9:
                raise ValueError(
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
