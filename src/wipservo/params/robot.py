"""Robot parameters of the wheeled inverted pendulum (equations.md 1.2 and 2).

``WIPParams`` is a frozen, validated dataclass in SI units. The hot dynamics functions
do not take it: they take the flat float64 array of :meth:`WIPParams.as_array`, whose
layout is given by the ``P_*`` index constants below, so that the same functions can be
compiled with numba unchanged.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError
from ._validate import check_unknown_keys
from .declare import param, validate

__all__ = ["WIPParams", "PARAM_FIELDS", "N_PARAMS"] + [
    "P_MB", "P_MW", "P_L", "P_R", "P_W", "P_IX", "P_IRHO", "P_IZ", "P_JW", "P_KW", "P_G",
    "P_BETA", "P_BG", "P_BM", "P_TAU", "P_HB", "P_MX", "P_IP", "P_IA", "P_IPSI0", "P_D",
]

# Layout of the flat parameter array: raw fields first, then derived constants that
# the hot path would otherwise recompute every step.
P_MB, P_MW, P_L, P_R, P_W, P_IX, P_IRHO, P_IZ, P_JW, P_KW, P_G = range(11)
P_BETA, P_BG, P_BM, P_TAU, P_HB = range(11, 16)
P_MX, P_IP, P_IA, P_IPSI0, P_D = range(16, 21)
N_PARAMS = 21



@dataclass(frozen=True)
class WIPParams:
    """Physical parameters of a wheeled inverted pendulum (SI units).

    The ``[robot]`` table (``preset = "pathak"`` selects the base set), declared once
    below; each field's packed slot is its ``P_*`` constant above. Viscous friction is
    equations.md 1.7.
    """

    body_mass: float = param(80.0, "M_b, mass of everything but the wheels", "kg",
                             low=0.0, high=1e7, low_open=True, perturb=True)
    wheel_mass: float = param(5.0, "M_w, mass of one wheel", "kg", low=0.0, high=1e7,
                              low_open=True, perturb=True)
    com_height: float = param(0.30, "L, axle to body centre of mass", "m", low=1e-4,
                              high=100.0, perturb=True)
    wheel_radius: float = param(0.24, "R, wheel radius", "m", low=1e-4, high=100.0,
                                perturb=True)
    track_width: float = param(0.545, "W, distance between the wheel contact points", "m",
                               low=1e-4, high=100.0, perturb=True)
    inertia_roll: float = param(3.9, "I_x, body roll inertia about its CoM", "kg m^2",
                                low=0.0, high=1e8, low_open=True, perturb=True)
    inertia_pitch: float = param(3.4, "I_rho, body pitch inertia about its CoM", "kg m^2",
                                 low=0.0, high=1e8, low_open=True, perturb=True)
    inertia_yaw: float = param(1.7, "I_z, body yaw inertia about its CoM", "kg m^2",
                               low=0.0, high=1e8, low_open=True, perturb=True)
    wheel_inertia_axle: float = param(0.144, "J_w, wheel inertia about the axle",
                                      "kg m^2", low=0.0, high=1e8, low_open=True,
                                      perturb=True)
    wheel_inertia_diameter: float = param(0.076, "K_w, wheel inertia about a diameter",
                                          "kg m^2", low=0.0, high=1e8, low_open=True,
                                          perturb=True)
    gravity: float = param(9.81, "g", "m/s^2", low=0.0, high=100.0, low_open=True,
                           perturb=True)
    motor_gain: float = param(1.0, "beta, generalized torque per unit command (1 for "
                              "commands in N m)", "", low=0.0, high=1e3, low_open=True,
                              perturb=True)
    ground_damping: float = param(0.0, "b_g, viscous wheel-ground friction per wheel",
                                  "N m s/rad", low=0.0, high=1e6, perturb=True)
    motor_damping: float = param(0.0, "b_m, viscous motor friction per wheel",
                                 "N m s/rad", low=0.0, high=1e6, perturb=True)
    torque_limit: float = param(100.0, "saturation of each commanded wheel torque (a huge "
                                "value: none; an overflow ends the run diverged)", "N m",
                                low=0.0, high=1e308, low_open=True, perturb=True)
    body_height: float = param(0.6, "body height along its axis above the axle (above "
                               "com_height)", "m", low=1e-4, high=100.0, perturb=True)
    _array: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        validate(self)
        if self.body_height <= self.com_height:
            raise InputError(
                f"WIPParams.body_height = {self.body_height!r}: must exceed "
                f"com_height = {self.com_height!r}"
            )
        arr = self._compute_array()
        arr.setflags(write=False)
        object.__setattr__(self, "_array", arr)

    # ----------------------------------------------------------------- presets
    @classmethod
    def segway_rmp200(cls) -> WIPParams:
        """Segway-RMP200-like defaults of equations.md 2 (URDF masses and geometry)."""
        return cls()

    @classmethod
    def pathak(cls) -> WIPParams:
        """The alternative set of equations.md 2 (dp834/TWIP, Pathak-model notebook).

        That source gives no body height or torque limit; ``body_height = 2 L`` (uniform
        body) and the default 100 N m limit are used.
        """
        return cls(
            body_mass=35.0, wheel_mass=5.0, com_height=0.25, wheel_radius=0.25,
            track_width=0.4, inertia_roll=2.1073, inertia_pitch=1.8299, inertia_yaw=0.6490,
            wheel_inertia_axle=0.1563, wheel_inertia_diameter=0.0781, body_height=0.5,
        )

    @classmethod
    def preset(cls, name: str) -> WIPParams:
        """Return a preset by name (``"segway_rmp200"`` or ``"pathak"``)."""
        presets = {"segway_rmp200": cls.segway_rmp200, "pathak": cls.pathak}
        if name not in presets:
            raise InputError(f"preset = {name!r}: unknown, allowed: {', '.join(presets)}")
        return presets[name]()

    # ----------------------------------------------------------------- copies and I/O
    def replace(self, **changes: Any) -> WIPParams:
        """Return a validated copy with some fields changed."""
        check_unknown_keys("WIPParams", changes, set(PARAM_FIELDS))
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, float]:
        """The fields as a plain dict (JSON/TOML friendly)."""
        return {f: getattr(self, f) for f in PARAM_FIELDS}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> WIPParams:
        """Build from a dict; an optional ``preset`` key selects the base set.

        Unknown keys raise ``ValueError`` naming them.
        """
        data = dict(data)
        base = cls.preset(data.pop("preset")) if "preset" in data else cls()
        check_unknown_keys("WIPParams", data, set(PARAM_FIELDS))
        return base.replace(**data)

    @classmethod
    def from_toml(cls, path: str | Path, table: str | None = None) -> WIPParams:
        """Load from a TOML file, optionally from one of its tables (e.g. ``"robot"``)."""
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
        if table is not None:
            if table not in data:
                raise InputError(f"{path}: no [{table}] table")
            data = data[table]
        return cls.from_dict(data)

    # ----------------------------------------------------------------- derived quantities
    def as_array(self) -> np.ndarray:
        """Flat read-only float64 array for the hot functions (layout: ``P_*`` constants)."""
        return self._array

    def _compute_array(self) -> np.ndarray:
        mb, mw, L, R, W = (self.body_mass, self.wheel_mass, self.com_height,
                           self.wheel_radius, self.track_width)
        jw, kw = self.wheel_inertia_axle, self.wheel_inertia_diameter
        mx = mb + 2.0 * mw + 2.0 * jw / R**2
        ip = self.inertia_pitch + mb * L**2
        ia = self.inertia_roll - self.inertia_yaw + mb * L**2
        ipsi0 = self.inertia_yaw + 2.0 * kw + (mw + jw / R**2) * W**2 / 2.0
        d = mx * ip - (mb * L) ** 2
        a = np.empty(N_PARAMS)
        a[:16] = [mb, mw, L, R, W, self.inertia_roll, self.inertia_pitch, self.inertia_yaw,
                  jw, kw, self.gravity, self.motor_gain, self.ground_damping,
                  self.motor_damping, self.torque_limit, self.body_height]
        a[16:] = [mx, ip, ia, ipsi0, d]
        return a

    @property
    def m_x(self) -> float:
        """Effective translational mass M_b + 2 M_w + 2 J_w/R^2 [kg] (equations.md 1.2)."""
        return float(self._array[P_MX])

    @property
    def I_p(self) -> float:  # noqa: N802 - the paper's symbol
        """Body pitch inertia about the axle I_rho + M_b L^2 [kg m^2]."""
        return float(self._array[P_IP])

    @property
    def I_a(self) -> float:  # noqa: N802
        """Yaw/pitch coupling inertia I_x - I_z + M_b L^2 [kg m^2]."""
        return float(self._array[P_IA])

    @property
    def I_psi0(self) -> float:  # noqa: N802
        """Yaw inertia at rho = 0 [kg m^2]."""
        return float(self._array[P_IPSI0])

    @property
    def D(self) -> float:  # noqa: N802
        """m_x I_p - M_b^2 L^2 > 0 [kg^2 m^2]."""
        return float(self._array[P_D])

    def linear_coefficients(self) -> dict[str, float]:
        """a1, a2, b1, b2, b3 of the paper's eq. (4), closed forms of equations.md 1.8.

        These are the frictionless, beta = 1 forms scaled by ``motor_gain`` for the inputs.
        """
        mb, L, R, W, g = (self.body_mass, self.com_height, self.wheel_radius,
                          self.track_width, self.gravity)
        mx, ip, d, ipsi0 = self.m_x, self.I_p, self.D, self.I_psi0
        beta = self.motor_gain
        return {
            "a1": -(mb**2) * g * L**2 / (R * d),
            "a2": mx * mb * g * L / d,
            "b1": beta * ((ip + mb * L * R) / (R**2 * d) + W**2 / (4 * R**2 * ipsi0)),
            "b2": beta * ((ip + mb * L * R) / (R**2 * d) - W**2 / (4 * R**2 * ipsi0)),
            "b3": -beta * (mx * R + mb * L) / (R * d),
        }

    @property
    def pitch_pole(self) -> float:
        """Open-loop unstable pitch pole sqrt(a2) [rad/s] of the linearized model."""
        return math.sqrt(self.linear_coefficients()["a2"])

    def derived(self) -> dict[str, float]:
        """Derived quantities for display: m_x, I_p, I_a, I_psi0, D, a1..b3, pitch pole."""
        out = {"m_x": self.m_x, "I_p": self.I_p, "I_a": self.I_a, "I_psi0": self.I_psi0,
               "D": self.D}
        out.update(self.linear_coefficients())
        out["pitch_pole"] = self.pitch_pole
        return out


PARAM_FIELDS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(WIPParams) if f.init)
