"""The multi-rate closed-loop simulator, plants and run records (SPEC.md 2, 4)."""

from ..dynamics.state import STATE_NAMES, WIPState
from .actuators import ActuatedWIPPlant, MotorLag, Push
from .config import SimConfig
from .plants import UnicyclePlant, WIPPlant
from .protocols import (
    ConstantReference,
    FunctionReference,
    IdealSensors,
    ReferenceSource,
    ReferenceUpdate,
)
from .result import FAILURE_STATUSES, STATUSES, SimResult
from .sensors import NoisySensors, SensorNoise
from .simulator import ENGINES, Simulator, simulate
from .visual import (
    FEATURE_METHODS,
    GoalTolerance,
    ThetaTracking,
    VisionNoise,
    VisualServoSource,
)

__all__ = ["SimConfig", "Simulator", "simulate", "SimResult", "WIPPlant", "UnicyclePlant",
           "ConstantReference", "ReferenceSource", "ReferenceUpdate", "IdealSensors",
           "WIPState", "STATE_NAMES", "STATUSES", "FAILURE_STATUSES", "VisualServoSource",
           "VisionNoise", "ThetaTracking", "GoalTolerance", "FEATURE_METHODS", "NoisySensors",
           "SensorNoise",
           "ActuatedWIPPlant", "MotorLag", "Push", "FunctionReference", "ENGINES"]
