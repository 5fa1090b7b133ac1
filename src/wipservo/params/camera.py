"""Pinhole camera parameters (equations.md 5.1)."""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ._validate import check_int, check_real, check_unknown_keys

__all__ = ["CameraParams"]


@dataclass(frozen=True)
class CameraParams:
    """A pinhole camera fixed to the pitching body.

    Image coordinates (h, n) are pixels from the principal point, h to the right and n
    down (equations.md 0). The optical axis is the body axis x_b' (horizontal at rho = 0).

    Parameters
    ----------
    focal_px : float
        Focal length lambda in pixels (> 0).
    width_px, height_px : int
        Image size in pixels (integers >= 1).
    cx, cy : float or None
        Principal point in pixel coordinates from the top-left corner; ``None`` puts it at
        the image centre. Must lie inside the image.
    mount_height : float
        Distance of the camera centre from the axle along the body axis [m] (> 0). The
        default 0.45 m is 3/4 of the default 0.6 m body; :meth:`for_robot` sets 3/4 of any
        robot's ``body_height``.
    """

    focal_px: float = 600.0
    width_px: int = 800
    height_px: int = 600
    cx: float | None = None
    cy: float | None = None
    mount_height: float = 0.45

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "focal_px", check_real("CameraParams", "focal_px", self.focal_px, low=0.0))
        set_(self, "width_px", check_int("CameraParams", "width_px", self.width_px))
        set_(self, "height_px", check_int("CameraParams", "height_px", self.height_px))
        cx = self.width_px / 2.0 if self.cx is None else self.cx
        cy = self.height_px / 2.0 if self.cy is None else self.cy
        set_(self, "cx", check_real("CameraParams", "cx", cx, low=0.0, high=float(self.width_px),
                                    low_inclusive=True))
        set_(self, "cy", check_real("CameraParams", "cy", cy, low=0.0,
                                    high=float(self.height_px), low_inclusive=True))
        set_(self, "mount_height",
             check_real("CameraParams", "mount_height", self.mount_height, low=0.0))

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
