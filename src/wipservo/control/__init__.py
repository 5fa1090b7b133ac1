"""Balance/velocity controllers (LQR, PFL) and servo controllers."""

from .base import BalanceController, ControlOutput, saturate

__all__ = ["BalanceController", "ControlOutput", "saturate"]
