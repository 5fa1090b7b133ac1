"""Landmark parameters: the five-dot planar target of equations.md 5.1."""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError
from ._validate import check_unknown_keys
from .declare import param, validate

__all__ = ["LandmarkParams", "LANDMARK_FORMS"]


#: Physical forms of the landmark (:attr:`LandmarkParams.form`).
LANDMARK_FORMS = ("plate", "spheres")


@dataclass(frozen=True)
class LandmarkParams:
    """A planar landmark of five labelled dots (centre + corners of a square).

    The dots lie in a vertical plane through the landmark centre. The plane normal points
    horizontally in the direction ``facing`` (the goal direction theta*, CCW from world x);
    the plane tangent is t_L = [-sin(facing), cos(facing), 0] (equations.md 5.1).

    ``form = "plate"``: dots printed on the front of a white plate (seen edge-on, the
    dots vanish; from behind, its blank back); ``"spheres"``: five dark balls of radius
    ``dot_radius`` on a thin frame, seen from every side (a target for a path that goes
    round it, as the paper's annulus task does: its start lies behind the plane). The
    point model sees the five centres either way. The ``[landmark]`` table, declared
    once below (``facing_deg`` is accepted for ``facing``).
    """

    position_xy: tuple[float, float] = param((0.0, 0.0), "world (x, y) of the landmark "
                                             "centre", "m", low=-1e4, high=1e4)
    facing: float = param(math.pi / 2, "direction of the plane normal theta*, CCW from "
                          "world x", "rad", low=-1e3, high=1e3, perturb=True)
    size: float = param(0.3, "side b of the square of corner dots", "m", low=1e-4,
                        high=100.0, perturb=True)
    height: float | None = param(None, "height of the landmark centre above the ground "
                                 "(unset: the camera height at rho = 0, wheel_radius + "
                                 "mount_height)", "m", kind="real", low=0.0, high=100.0,
                                 low_open=True, optional=True, perturb=True)
    dot_radius: float = param(0.02, "radius of each dot (the rendered camera)", "m",
                              low=1e-4, high=10.0, perturb=True)
    plate_size: float | None = param(None, "side of the white plate the dots are printed "
                                     "on (unset: size + 6 dot_radius)", "m", kind="real",
                                     low=1e-4, high=100.0, optional=True, perturb=True)
    dot_reflectance: float = param(0.1, "brightness of a dot relative to the plate (the "
                                   "contrast)", "", low=0.0, high=1.0, high_open=True,
                                   perturb=True)
    form: str = param("plate", "what the rendered camera sees: a printed plate or five "
                      "balls", choices=LANDMARK_FORMS)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        pos = self.position_xy
        if isinstance(pos, np.ndarray):
            pos = tuple(pos.tolist())
        if hasattr(pos, "__len__") and not isinstance(pos, (str, bytes)):
            set_(self, "position_xy", tuple(_scalar(x) for x in pos))
        for name in ("facing", "size", "height", "dot_radius", "plate_size",
                     "dot_reflectance"):
            set_(self, name, _scalar(getattr(self, name)))
        validate(self)

    @property
    def resolved_plate_size(self) -> float:
        """Side of the white plate [m] (``size + 6 dot_radius`` unless set)."""
        return self.plate_size if self.plate_size is not None else \
            self.size + 6.0 * self.dot_radius

    def resolved_height(self, camera: Any = None, robot: Any = None) -> float:
        """Height of the landmark centre [m].

        Parameters
        ----------
        camera : CameraParams, optional
            Needed when ``height`` is ``None``: its ``mount_height`` is used.
        robot : WIPParams, optional
            Needed when ``height`` is ``None``: its ``wheel_radius`` is used.

        Returns
        -------
        float
            ``height`` if set, else ``robot.wheel_radius + camera.mount_height`` (the camera
            height at rho = 0).
        """
        if self.height is not None:
            return self.height
        if camera is None or robot is None:
            raise InputError(
                "LandmarkParams.height = None: the camera and robot parameters are needed "
                "to put the landmark at camera height"
            )
        return float(robot.wheel_radius) + float(camera.mount_height)

    @property
    def tangent(self) -> tuple[float, float, float]:
        """Unit tangent t_L of the landmark plane (horizontal) in world coordinates."""
        return (-math.sin(self.facing), math.cos(self.facing), 0.0)

    @property
    def normal(self) -> tuple[float, float, float]:
        """Unit normal of the landmark plane (horizontal, toward ``facing``)."""
        return (math.cos(self.facing), math.sin(self.facing), 0.0)

    def replace(self, **changes: Any) -> LandmarkParams:
        """Return a validated copy with some fields changed."""
        check_unknown_keys("LandmarkParams", changes, set(_FIELDS))
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """The fields as a plain dict (``position_xy`` as a list, TOML-friendly)."""
        d = {f: getattr(self, f) for f in _FIELDS}
        d["position_xy"] = list(self.position_xy)
        return d

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> LandmarkParams:
        """Build from a dict; unknown keys raise ``ValueError`` naming them."""
        check_unknown_keys("LandmarkParams", data, set(_FIELDS))
        data = dict(data)
        if "position_xy" in data and isinstance(data["position_xy"], list):
            data["position_xy"] = tuple(data["position_xy"])
        return cls(**data)

    @classmethod
    def from_toml(cls, path: str | Path, table: str | None = "landmark") -> LandmarkParams:
        """Load from a TOML file (by default its ``[landmark]`` table)."""
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
        if table is not None:
            data = data.get(table, {})
        return cls.from_dict(data)


def _scalar(value: Any) -> Any:
    """Unwrap 0-d numpy arrays so that ``check_real`` sees a plain number."""
    if getattr(value, "ndim", None) == 0 and hasattr(value, "item"):
        return value.item()
    return value


_FIELDS = tuple(f.name for f in dataclasses.fields(LandmarkParams))
