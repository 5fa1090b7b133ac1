"""Landmark parameters: the five-dot planar target of equations.md 5.1."""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ._validate import check_real, check_unknown_keys

__all__ = ["LandmarkParams", "LANDMARK_FORMS"]


#: Physical forms of the landmark (:attr:`LandmarkParams.form`).
LANDMARK_FORMS = ("plate", "spheres")


@dataclass(frozen=True)
class LandmarkParams:
    """A planar landmark of five labelled dots (centre + corners of a square).

    The dots lie in a vertical plane through the landmark centre. The plane normal points
    horizontally in the direction ``facing`` (the goal direction theta*, CCW from world x);
    the plane tangent is t_L = [-sin(facing), cos(facing), 0] (equations.md 5.1).

    Parameters
    ----------
    position_xy : tuple of float
        World (x, y) of the landmark centre [m].
    facing : float
        Direction of the plane normal theta* [rad, CCW from world x]. Any finite value.
    size : float
        Side b of the square of corner dots [m] (> 0).
    height : float or None
        Height of the landmark centre above the ground [m] (> 0). ``None`` puts it at the
        camera height at rho = 0, i.e. ``wheel_radius + mount_height`` (see
        :meth:`resolved_height`).
    dot_radius : float
        Radius of each printed dot [m] (> 0; used by the rendered camera).
    plate_size : float or None
        Side of the square white plate the dots are printed on [m]; ``None``: ``size +
        6 dot_radius``.
    dot_reflectance : float
        Brightness of a dot relative to the plate, in [0, 1) (the contrast).
    form : {"plate", "spheres"}
        What the rendered camera sees (the point model sees the five centres either way):
        ``"plate"``, dots printed on the front of a white plate (seen edge-on, the dots
        vanish; from behind, its blank back); ``"spheres"``, five dark balls of radius
        ``dot_radius`` on a thin frame, seen from every side (a target for a path that
        goes round it, as the paper's annulus task does: its start lies behind the
        plane).
    """

    position_xy: tuple[float, float] = (0.0, 0.0)
    facing: float = math.pi / 2
    size: float = 0.3
    height: float | None = None
    dot_radius: float = 0.02
    plate_size: float | None = None
    dot_reflectance: float = 0.1
    form: str = "plate"

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        if self.form not in LANDMARK_FORMS:
            raise ValueError(f"LandmarkParams.form = {self.form!r}: allowed "
                             f"{', '.join(LANDMARK_FORMS)}")
        pos = self.position_xy
        if isinstance(pos, (str, bytes)) or not hasattr(pos, "__len__") or len(pos) != 2:
            raise ValueError(
                f"LandmarkParams.position_xy = {pos!r}: expected a pair (x, y) of finite reals"
            )
        set_(self, "position_xy", (
            check_real("LandmarkParams", "position_xy[0]", _scalar(pos[0])),
            check_real("LandmarkParams", "position_xy[1]", _scalar(pos[1])),
        ))
        set_(self, "facing", check_real("LandmarkParams", "facing", _scalar(self.facing)))
        set_(self, "size", check_real("LandmarkParams", "size", _scalar(self.size), low=0.0))
        if self.height is not None:
            set_(self, "height",
                 check_real("LandmarkParams", "height", _scalar(self.height), low=0.0))
        set_(self, "dot_radius", check_real("LandmarkParams", "dot_radius",
                                            _scalar(self.dot_radius), low=0.0))
        if self.plate_size is not None:
            set_(self, "plate_size", check_real("LandmarkParams", "plate_size",
                                                _scalar(self.plate_size),
                                                low=0.0))
        set_(self, "dot_reflectance", check_real("LandmarkParams", "dot_reflectance",
                                                 _scalar(self.dot_reflectance), low=0.0,
                                                 low_inclusive=True, high=1.0,
                                                 high_inclusive=False))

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
            raise ValueError(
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
