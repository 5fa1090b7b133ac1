"""Actuator imperfections and external disturbances on the WIP (SPEC.md 7).

:class:`ActuatedWIPPlant` keeps the plant interface of :class:`~wipservo.sim.WIPPlant`
(``name``, ``input_names``, ``needs_controller``, ``saturate``, ``step``, ``fell``,
``params``) and adds:

* **Motor lag** (:class:`MotorLag`): each applied wheel torque follows its (saturated)
  command through a first-order lag ``tau_m dtau/dt = tau_cmd - tau``, starting from
  zero torque. The lag is solved exactly over each plant step with the command held, and
  the plant is integrated with the step's mean torque held (zero-order hold of the
  exact average), so ``tau_m = 0`` is the unlagged plant bit for bit and the difference
  shrinks in proportion to ``tau_m / dt`` as ``tau_m -> 0``. An optional extra torque
  limit (weaker motors than the controller's model) clips the command first.
* **Pushes** (:class:`Push`): a horizontal force along the heading on the body, at a
  height along the body above the axle (default: the centre of mass), over a time
  window. Its generalized forces are ``Q_v = F`` and ``Q_rho = F h cos(rho)`` (virtual
  work of ``F`` at the point ``x + h sin(rho)``); over each plant step the force is
  averaged over the step, so the impulse delivered is exactly ``F * duration``.
* **Ground slope**: a plane rising by ``slope`` [rad] towards the world azimuth
  ``slope_heading``; along the heading the incline is ``gamma_e`` with
  ``tan(gamma_e) = tan(slope) cos(psi - slope_heading)``. Gravity then adds
  ``Q_v = -(M_b + 2 M_w) g sin(gamma_e)`` and, with rho measured from the ground normal,
  ``Q_rho = M_b g L [(cos(gamma_e) - 1) sin(rho) - sin(gamma_e) cos(rho)]`` to the
  flat-ground model. The plane's geometry is not modelled otherwise (x, y stay ground
  coordinates, the camera sees a flat world): a small-slope approximation.

The plant keeps a clock and the lagged torques, which :meth:`ActuatedWIPPlant.reset`
clears; use a fresh plant (or call ``reset``) for each run.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..dynamics.integrate import disturbance_forces
from ..dynamics.state import S_RHO
from ..errors import InputError
from ..params import WIPParams
from ..params._validate import check_positive_or_inf, check_real, check_unknown_keys

__all__ = ["MotorLag", "Push", "ActuatedWIPPlant", "disturbance_forces"]


@dataclass(frozen=True)
class MotorLag:
    """First-order torque lag and an optional extra torque limit of the wheel motors.

    Parameters
    ----------
    tau : float
        Motor time constant [s]; 0 is no lag.
    torque_limit : float, optional
        Extra limit on each wheel torque [N m] (``None``: the robot's ``torque_limit``).
    """

    tau: float = 0.0
    torque_limit: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "tau", check_real("MotorLag", "tau", self.tau, low=0.0,
                                                   high=10.0, low_inclusive=True))
        if self.torque_limit is not None:
            object.__setattr__(self, "torque_limit", check_real(
                "MotorLag", "torque_limit", self.torque_limit, low=0.0))

    def to_dict(self) -> dict[str, Any]:
        """The fields as a dict."""
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class Push:
    """A horizontal push on the body along the robot's heading.

    Parameters
    ----------
    t : float
        Start time [s].
    force : float
        Force along the heading [N] (positive pushes forward).
    duration : float
        Length of the push [s]; the impulse is ``force * duration`` [N s].
    height : float, optional
        Application point along the body above the axle [m] (default: ``com_height``).
    """

    t: float
    force: float
    duration: float = 0.1
    height: float | None = None

    def __post_init__(self) -> None:
        o = "Push"
        object.__setattr__(self, "t", check_real(o, "t", self.t, low=0.0, low_inclusive=True))
        object.__setattr__(self, "force", check_real(o, "force", self.force, low=-1e5,
                                                     high=1e5, low_inclusive=True))
        object.__setattr__(self, "duration", check_real(o, "duration", self.duration,
                                                        low=0.0, high=1e3))
        if self.height is not None:
            object.__setattr__(self, "height", check_real(o, "height", self.height, low=0.0,
                                                          high=100.0, low_inclusive=True))

    def mean_force(self, t0: float, dt: float) -> float:
        """The push force averaged over the step [t0, t0 + dt] [N]."""
        overlap = min(t0 + dt, self.t + self.duration) - max(t0, self.t)
        return self.force * overlap / dt if overlap > 0.0 else 0.0

    def to_dict(self) -> dict[str, Any]:
        """The fields as a dict."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Push:
        """Build from a dict; unknown keys raise ``ValueError`` naming them."""
        check_unknown_keys("Push", data, {f.name for f in dataclasses.fields(cls)})
        return cls(**data)


class ActuatedWIPPlant:
    """The nonlinear WIP with motor lag, an extra torque limit, pushes and a slope.

    Parameters
    ----------
    params : WIPParams
        The true robot (may differ from the controller's model).
    motor : MotorLag, optional
        Torque lag and extra limit (default: none).
    pushes : sequence of Push
        Pushes on the body.
    slope : float
        Ground incline [rad], in (-0.5, 0.5).
    slope_heading : float
        World azimuth towards which the ground rises [rad].

    Attributes
    ----------
    applied : ndarray, shape (2,)
        The lagged torques at the end of the last step [N m].
    """

    name = "wip"
    input_names = ("tau_l", "tau_r")
    needs_controller = True

    def __init__(self, params: WIPParams, *, motor: MotorLag | None = None,
                 pushes: Sequence[Push] = (), slope: float = 0.0,
                 slope_heading: float = 0.0, friction: float = float("inf")) -> None:
        self.params = params
        self.friction = check_positive_or_inf("ActuatedWIPPlant", "friction", friction)
        self.pa = params.as_array()
        self.motor = motor or MotorLag()
        self.pushes = tuple(pushes)
        for p in self.pushes:
            if not isinstance(p, Push):
                raise InputError(f"pushes: expected Push objects, got {p!r}")
        self.slope = check_real("ActuatedWIPPlant", "slope", slope, low=-0.5, high=0.5,
                                low_inclusive=True, high_inclusive=False)
        self.slope_heading = check_real("ActuatedWIPPlant", "slope_heading", slope_heading)
        lim = params.torque_limit
        if self.motor.torque_limit is not None:
            lim = min(lim, self.motor.torque_limit)
        self.limit = lim
        self._episode: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self.reset()

    def reset(self) -> None:
        """Zero the clock and the lagged torques (a new run)."""
        self.t = 0.0
        self._k = 0
        self.applied = np.zeros(2)

    def saturate(self, u: np.ndarray) -> np.ndarray:
        """Clip the torques to the lower of the robot's and the motors' limits."""
        return np.clip(u, -self.limit, self.limit)

    def step(self, s: np.ndarray, u: np.ndarray, dt: float) -> None:
        """Advance ``s`` in place by ``dt`` with the command ``u`` held.

        The closed loop's own plant stage (:func:`wipservo.sim.stages.plant_step`) on
        this plant's packed parameters; the plant keeps the lagged torques and its clock
        between calls (for use outside a simulator).
        """
        from . import layout as lay
        from .packers import pack_actuated, pack_context
        from .stages import plant_step

        if self._episode is None or self._episode[0][lay.P_DT] != dt:
            P = np.zeros(lay.p_size(len(self.pushes)))
            I = np.zeros(lay.N_I, dtype=np.int64)
            P[lay.P_DT] = dt
            pack_actuated(self, P, I, pack_context())
            self._episode = (P, I, np.zeros(lay.x_size(0)))
        P, I, X = self._episode
        X[lay.X_S:lay.X_S + 9] = s
        X[lay.X_U], X[lay.X_U + 1] = float(u[0]), float(u[1])
        X[lay.X_K] = self._k
        X[lay.X_APPLIED:lay.X_APPLIED + 2] = self.applied
        plant_step(P, I, X, dt)
        s[:] = X[lay.X_S:lay.X_S + 9]
        self.applied[:] = X[lay.X_APPLIED:lay.X_APPLIED + 2]
        self._k += 1
        self.t = self._k * dt

    def fell(self, s: np.ndarray, fall_limit: float) -> bool:
        """True when the body is past the fall limit."""
        return abs(s[S_RHO]) > fall_limit

    def describe(self) -> dict[str, Any]:
        """JSON-able description of the imperfections."""
        return {"motor": self.motor.to_dict(), "pushes": [p.to_dict() for p in self.pushes],
                "slope": self.slope, "slope_heading": self.slope_heading,
                "torque_limit_applied": self.limit}

    def __repr__(self) -> str:
        return (f"ActuatedWIPPlant(motor={self.motor!r}, pushes={self.pushes!r}, "
                f"slope={self.slope!r})")

