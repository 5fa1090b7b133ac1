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

from ._validate import check_real, check_unknown_keys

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

_POSITIVE = "positive"
_NONNEG = "nonnegative"


@dataclass(frozen=True)
class WIPParams:
    """Physical parameters of a wheeled inverted pendulum (SI units).

    Parameters
    ----------
    body_mass : float
        M_b, mass of everything but the wheels [kg].
    wheel_mass : float
        M_w, mass of one wheel [kg].
    com_height : float
        L, distance from the axle to the body centre of mass [m].
    wheel_radius : float
        R [m].
    track_width : float
        W, distance between the two wheel contact points [m].
    inertia_roll, inertia_pitch, inertia_yaw : float
        I_x, I_rho, I_z, principal inertias of the body about its CoM [kg m^2].
    wheel_inertia_axle : float
        J_w, wheel inertia about the axle [kg m^2].
    wheel_inertia_diameter : float
        K_w, wheel inertia about a diameter [kg m^2].
    gravity : float
        g [m/s^2].
    motor_gain : float
        beta, generalized torque per unit command (1 when commands are in N m).
    ground_damping : float
        b_g, viscous wheel-ground friction per wheel [N m s/rad] (equations.md 1.7).
    motor_damping : float
        b_m, viscous motor friction per wheel [N m s/rad] (equations.md 1.7).
    torque_limit : float
        Saturation of each commanded wheel torque [N m].
    body_height : float
        Height of the body along its axis above the axle [m]; must exceed ``com_height``.
    """

    body_mass: float = 80.0
    wheel_mass: float = 5.0
    com_height: float = 0.30
    wheel_radius: float = 0.24
    track_width: float = 0.545
    inertia_roll: float = 3.9
    inertia_pitch: float = 3.4
    inertia_yaw: float = 1.7
    wheel_inertia_axle: float = 0.144
    wheel_inertia_diameter: float = 0.076
    gravity: float = 9.81
    motor_gain: float = 1.0
    ground_damping: float = 0.0
    motor_damping: float = 0.0
    torque_limit: float = 100.0
    body_height: float = 0.6
    _array: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for f in PARAM_FIELDS:
            kind = _FIELD_KIND[f]
            low_inc = kind == _NONNEG
            x = check_real("WIPParams", f, getattr(self, f), low=0.0, low_inclusive=low_inc)
            object.__setattr__(self, f, x)
        if self.body_height <= self.com_height:
            raise ValueError(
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
            raise ValueError(f"preset = {name!r}: unknown, allowed: {', '.join(presets)}")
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
                raise ValueError(f"{path}: no [{table}] table")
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
_FIELD_KIND = {f: _POSITIVE for f in PARAM_FIELDS}
_FIELD_KIND.update(ground_damping=_NONNEG, motor_damping=_NONNEG)
