"""The environments' former module (kept for imports and registrations that name it):
:mod:`wipservo.envs.balance` and :mod:`wipservo.envs.servo` hold them now."""

from __future__ import annotations

from .balance import BALANCE_OBS_HIGH, BALANCE_OBS_NAMES, WIPBalanceEnv, state_from_observation
from .servo import WIPServoEnv, servo_obs_names

__all__ = ["WIPBalanceEnv", "WIPServoEnv", "BALANCE_OBS_NAMES", "BALANCE_OBS_HIGH",
           "servo_obs_names", "state_from_observation"]
