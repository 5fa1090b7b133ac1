"""Validated, frozen parameter dataclasses (robot, camera, landmark) with presets and TOML."""

from .camera import CameraParams
from .image import ImageParams
from .landmark import LandmarkParams
from .robot import N_PARAMS, PARAM_FIELDS, WIPParams

__all__ = ["CameraParams", "ImageParams", "LandmarkParams", "WIPParams", "PARAM_FIELDS", "N_PARAMS"]
