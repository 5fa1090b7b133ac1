"""Pinhole camera parameters (equations.md 5.1)."""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ._validate import check_real, check_unknown_keys
from .declare import param, validate

__all__ = ["CameraParams"]


@dataclass(frozen=True)
class CameraParams:
    """A pinhole camera fixed to the pitching body.

    Image coordinates (h, n) are pixels from the principal point, h to the right and n
    down (equations.md 0). The optical axis is the body axis x_b' (horizontal at rho = 0).

    The ``[camera]`` table, declared once below.
    """

    focal_px: float = param(600.0, "focal length lambda in pixels", "px", low=0.0, high=1e6,
                            low_open=True, perturb=True)
    width_px: int = param(800, "image width", "px", low=1, high=100_000)
    height_px: int = param(600, "image height", "px", low=1, high=100_000)
    cx: float | None = param(None, "principal point from the left edge (unset: the image "
                             "centre); inside the image", "px", kind="real", low=0.0,
                             high=100_000.0, optional=True, perturb=True)
    cy: float | None = param(None, "principal point from the top edge (unset: the image "
                             "centre); inside the image", "px", kind="real", low=0.0,
                             high=100_000.0, optional=True, perturb=True)
    mount_height: float = param(0.45, "camera centre above the axle along the body axis "
                                "(default 3/4 of the robot's body_height)", "m", low=0.0,
                                high=100.0, low_open=True, perturb=True)

    def __post_init__(self) -> None:
        validate(self)
        set_ = object.__setattr__
        cx = self.width_px / 2.0 if self.cx is None else self.cx
        cy = self.height_px / 2.0 if self.cy is None else self.cy
        set_(self, "cx", check_real("CameraParams", "cx", cx, low=0.0, high=float(self.width_px),
                                    low_inclusive=True))
        set_(self, "cy", check_real("CameraParams", "cy", cy, low=0.0,
                                    high=float(self.height_px), low_inclusive=True))

    @classmethod
    def for_robot(cls, robot: Any, fraction: float = 0.75, **kwargs: Any) -> CameraParams:
        """Camera mounted ``fraction`` of the way up ``robot.body_height`` [PAPER: 3/4]."""
        fraction = check_real("CameraParams", "fraction", fraction, low=0.0, high=1.0)
        return cls(mount_height=fraction * robot.body_height, **kwargs)

    def replace(self, **changes: Any) -> CameraParams:
        """Return a validated copy with some fields changed."""
        check_unknown_keys("CameraParams", changes, set(_FIELDS))
        # a centred principal point stays centred when the image size changes
        if "width_px" in changes and "cx" not in changes and self.cx == self.width_px / 2.0:
            changes["cx"] = None
        if "height_px" in changes and "cy" not in changes and self.cy == self.height_px / 2.0:
            changes["cy"] = None
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """The fields as a plain dict."""
        return {f: getattr(self, f) for f in _FIELDS}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> CameraParams:
        """Build from a dict; unknown keys raise ``ValueError`` naming them."""
        check_unknown_keys("CameraParams", data, set(_FIELDS))
        return cls(**data)

    @classmethod
    def from_toml(cls, path: str | Path, table: str | None = "camera") -> CameraParams:
        """Load from a TOML file (by default its ``[camera]`` table)."""
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
        if table is not None:
            data = data.get(table, {})
        return cls.from_dict(data)

    # derived fields of view -------------------------------------------------------
    @property
    def half_fov_left(self) -> float:
        """Half field of view to the left of the optical axis [rad]."""
        return math.atan(self.cx / self.focal_px)

    @property
    def half_fov_right(self) -> float:
        """Half field of view to the right of the optical axis [rad]."""
        return math.atan((self.width_px - self.cx) / self.focal_px)

    @property
    def half_fov_h(self) -> float:
        """Horizontal half field of view phi_h [rad] (the narrower side)."""
        return min(self.half_fov_left, self.half_fov_right)

    @property
    def half_fov_v(self) -> float:
        """Vertical half field of view phi_v [rad] (the narrower side)."""
        return min(math.atan(self.cy / self.focal_px),
                   math.atan((self.height_px - self.cy) / self.focal_px))

    @property
    def h_limits(self) -> tuple[float, float]:
        """Allowed h range (min, max) in pixels from the principal point."""
        return (-self.cx, self.width_px - self.cx)

    @property
    def n_limits(self) -> tuple[float, float]:
        """Allowed n range (min, max) in pixels from the principal point."""
        return (-self.cy, self.height_px - self.cy)


_FIELDS = tuple(f.name for f in dataclasses.fields(CameraParams))
