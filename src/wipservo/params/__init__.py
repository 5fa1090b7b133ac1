"""Validated, frozen parameter dataclasses (robot, camera) with presets and TOML loading."""

from .camera import CameraParams
from .robot import N_PARAMS, PARAM_FIELDS, WIPParams

__all__ = ["CameraParams", "WIPParams", "PARAM_FIELDS", "N_PARAMS"]
