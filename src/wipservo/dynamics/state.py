"""The simulation state vector of the WIP and its named view.

s = [x, y, psi, rho, v, omega, rhodot, theta_lw, theta_rw] (equations.md 1.4): world
position of the axle midpoint [m], yaw [rad, CCW], pitch [rad, forward > 0], forward
speed [m/s], yaw rate [rad/s], pitch rate [rad/s], wheel angles [rad] measured from the
non-pitching body frame.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ..errors import InputError

__all__ = ["WIPState", "STATE_NAMES", "N_STATE",
           "S_X", "S_Y", "S_PSI", "S_RHO", "S_V", "S_OMEGA", "S_RHODOT", "S_THL", "S_THR"]

S_X, S_Y, S_PSI, S_RHO, S_V, S_OMEGA, S_RHODOT, S_THL, S_THR = range(9)
N_STATE = 9
STATE_NAMES = ("x", "y", "psi", "rho", "v", "omega", "rhodot", "theta_lw", "theta_rw")


@dataclass(frozen=True)
class WIPState:
    """Named WIP state in SI units (see the module docstring for the meaning)."""

    x: float = 0.0
    y: float = 0.0
    psi: float = 0.0
    rho: float = 0.0
    v: float = 0.0
    omega: float = 0.0
    rhodot: float = 0.0
    theta_lw: float = 0.0
    theta_rw: float = 0.0

    def to_array(self) -> np.ndarray:
        """The state as a float64 vector in ``STATE_NAMES`` order."""
        return np.array([getattr(self, n) for n in STATE_NAMES], dtype=float)

    @classmethod
    def from_array(cls, s: np.ndarray) -> WIPState:
        """Build from a vector in ``STATE_NAMES`` order."""
        s = np.asarray(s, dtype=float)
        if s.shape != (N_STATE,):
            raise InputError(f"state: expected shape ({N_STATE},), got {s.shape}")
        return cls(*map(float, s))

    def to_dict(self) -> dict[str, float]:
        """The fields as a dict."""
        return asdict(self)
