"""Imperfect on-board sensors between the plant and the balance controller (SPEC.md 7).

:class:`NoisySensors` implements the simulator's sensors protocol (``reset(rng)``,
``measure(t, state) -> measured state``) with the models below, all off by default; with
every field of :class:`SensorNoise` at its default the measured state is the true state,
bit for bit (the same as :class:`~wipservo.sim.IdealSensors`).

Models (the 9-state layout of :mod:`wipservo.dynamics.state`):

* **Gyro** (pitch rate): ``rhodot_meas = rhodot + gyro_bias + gyro_std * N(0, 1)``, a
  fresh draw at each controller sample.
* **Pitch**: by default an inclinometer / tilt estimate ``rho + pitch_bias + pitch_std *
  N(0, 1)``.
  With ``pitch_from_gyro=True`` the pitch is the trapezoidal integral of the measured gyro
  rate over the controller samples, started at the true initial pitch, so that a gyro
  bias b makes the estimate drift at b rad/s. ``tilt_filter_tau > 0`` blends the
  integral with the inclinometer reading in a complementary filter of that time
  constant: ``rho_hat = a (rho_hat + h * gyro) + (1 - a) * incl`` with
  ``a = tau / (tau + h)``, which bounds the drift to about ``gyro_bias * tau``.
* **Wheel encoders**: with ``encoder_counts_per_rev = N > 0`` the wheel angles
  theta_lw, theta_rw are rounded to the nearest multiple of ``2 pi / N`` (error at most
  half a count). The wheel angles are those of the state (measured from the
  non-pitching frame), i.e. the motor encoder plus the pitch, as the LQR uses them.
* **Odometry** (v, omega): by default the true wheel rates, plus a bias
  (``odometry_bias_l``, ``odometry_bias_r``) and ``odometry_std * N(0, 1)`` on each wheel
  rate [rad/s]. With ``rates_from_encoders=True`` the wheel rates
  are the backward differences of the (quantized) encoder angles over the controller
  period instead (the first sample uses the true rates); v and omega follow from the
  wheel rates through the wheel radius and the track width.
* Position and yaw (x, y, psi) are passed through: no controller, estimator or servo
  reads them (the servo has the camera; :class:`~wipservo.sim.VisualServoSource`).

These measurements are the only view of the plant that the loop's estimators and
controllers get: the balance controller, the servo's speed and rest test, the theta
tracker's prediction and the camera's pitch correction all read them
(:func:`wipservo.sim.stages.sense`, at the start of each control tick).

In a simulation the models are the sensor stage of the closed loop's tick
(:func:`wipservo.sim.stages.sense`, interpreted and compiled alike); they draw from the
run's second generator stream (:mod:`wipservo.sim.rng`), so switching sensor noise on
does not change the camera's noise realisation.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..params import WIPParams
from ..params._validate import check_real, check_unknown_keys
from ..params.declare import param, validate

__all__ = ["SensorNoise", "NoisySensors", "quantize_angle"]

_TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class SensorNoise:
    """Imperfections of the balance controller's sensors (all off by default): the
    ``[sensors]`` table (every field perturbable as ``sensors.KEY``; the models are in
    the module docstring). The fields are declared once below (:mod:`wipservo.params.
    declare`); ``wipservo params --table sensors`` and docs/parameters.md list them."""

    pitch_std: float = param(0.0, "inclinometer / tilt-estimate white noise on rho", "rad",
                             low=0.0, high=10.0, perturb=True)
    gyro_std: float = param(0.0, "pitch-rate gyro white noise", "rad/s", low=0.0, high=10.0,
                            perturb=True)
    gyro_bias: float = param(0.0, "pitch-rate gyro bias (either sign)", "rad/s", low=-10.0,
                             high=10.0, perturb=True)
    pitch_from_gyro: bool = param(False, "estimate rho by integrating the measured gyro "
                                  "rate", perturb=True)
    tilt_filter_tau: float = param(0.0, "complementary-filter time constant when "
                                   "pitch_from_gyro (0: pure integration)", "s", low=0.0,
                                   high=1e6, perturb=True)
    encoder_counts_per_rev: int = param(0, "wheel encoder resolution (0: ideal, "
                                        "unquantized)", "counts/rev", low=0, high=10**9,
                                        perturb=True)
    rates_from_encoders: bool = param(False, "wheel rates (hence v, omega) from encoder "
                                      "differences instead of the true rates", perturb=True)
    odometry_std: float = param(0.0, "white noise on each wheel rate", "rad/s", low=0.0,
                                high=10.0, perturb=True)
    pitch_bias: float = param(0.0, "inclinometer / tilt-estimate bias (either sign)", "rad",
                              low=-1.0, high=1.0, perturb=True)
    odometry_bias_l: float = param(0.0, "left wheel-rate bias (a wheel-radius error or a "
                                   "miscalibrated encoder)", "rad/s", low=-100.0,
                                   high=100.0, perturb=True)
    odometry_bias_r: float = param(0.0, "right wheel-rate bias", "rad/s", low=-100.0,
                                   high=100.0, perturb=True)

    def __post_init__(self) -> None:
        validate(self)

    @property
    def is_ideal(self) -> bool:
        """True when every model is off (measured state = true state)."""
        return self == SensorNoise()

    def replace(self, **changes: Any) -> SensorNoise:
        """A validated copy with some fields changed."""
        check_unknown_keys("SensorNoise", changes, {f.name for f in dataclasses.fields(self)})
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """The fields as a dict."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> SensorNoise:
        """Build from a dict; unknown keys raise ``ValueError`` naming them."""
        check_unknown_keys("SensorNoise", data, {f.name for f in dataclasses.fields(cls)})
        return cls(**data)


def quantize_angle(theta: float, counts_per_rev: int) -> float:
    """``theta`` rounded to the nearest encoder count (``counts_per_rev > 0``) [rad]."""
    q = _TWO_PI / counts_per_rev
    return q * round(theta / q)


class NoisySensors:
    """Sensors protocol with gyro, tilt, encoder and odometry errors (module docstring).

    Parameters
    ----------
    noise : SensorNoise, optional
        The error models; keyword arguments (``gyro_std=...``) may be given instead.
    wheel_radius, track_width : float
        Geometry used to turn wheel rates into (v, omega) [m] (the controller's model).
    **fields
        :class:`SensorNoise` fields, applied on top of ``noise``.

    Examples
    --------
    >>> import numpy as np
    >>> sens = NoisySensors(gyro_bias=0.01, pitch_from_gyro=True)
    >>> sens.reset(np.random.default_rng(0))
    >>> s = np.zeros(9)
    >>> _ = sens.measure(0.0, s)
    >>> round(float(sens.measure(1.0, s)[3]), 6)   # rho estimate after 1 s of bias
    0.01
    """

    def __init__(self, noise: SensorNoise | None = None, *, wheel_radius: float = 0.24,
                 track_width: float = 0.545, **fields: Any) -> None:
        base = noise or SensorNoise()
        self.noise = base.replace(**fields) if fields else base
        self.R = check_real("NoisySensors", "wheel_radius", wheel_radius, low=0.0)
        self.W = check_real("NoisySensors", "track_width", track_width, low=0.0)
        self._episode: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    @classmethod
    def for_robot(cls, robot: WIPParams, noise: SensorNoise | None = None,
                  **fields: Any) -> NoisySensors:
        """Sensors using ``robot``'s wheel radius and track width."""
        return cls(noise, wheel_radius=robot.wheel_radius, track_width=robot.track_width,
                   **fields)

    def reset(self, rng: np.random.Generator | int | None = None) -> None:
        """New run for stand-alone use of :meth:`measure`: fresh filter states and a
        noise stream seeded from ``rng`` (a generator or an integer seed).

        Inside a simulation the sensors are a stage of the closed loop's tick
        (:func:`wipservo.sim.stages.sense`), whose noise comes from the run's own
        generator stream (seeded by ``SimConfig.seed``); this method is not used there.
        """
        from . import layout as lay
        from .rng import N_RNG, seed_state

        if rng is None:
            seed = 0
        elif isinstance(rng, (int, np.integer)):
            seed = int(rng)
        else:  # a child of the generator: the parent's own stream stays untouched
            seed = int(rng.spawn(1)[0].integers(0, 2**63))
        P = np.zeros(lay.N_P_FIXED)
        I = np.zeros(lay.N_I, dtype=np.int64)
        from .packers import pack_context, pack_noisy

        pack_noisy(self, P, I, pack_context())
        X = np.zeros(lay.x_size(0))
        X[lay.X_RNG_SENS:lay.X_RNG_SENS + N_RNG] = seed_state(seed, 2)[N_RNG:]
        self._episode = (P, I, X)

    def measure(self, t: float, state: np.ndarray) -> np.ndarray:
        """The measured state at controller time ``t`` [s] (a new array).

        Runs the loop's sensor stage (:func:`wipservo.sim.stages.sense`) on this
        object's own memory; call :meth:`reset` first.
        """
        if self._episode is None:
            raise RuntimeError("NoisySensors.reset(rng) must be called before measure()")
        from . import layout as lay
        from .stages import sense

        P, I, X = self._episode
        X[lay.X_S:lay.X_S + 9] = state
        sense(P, I, X, t)
        return X[lay.X_MEAS:lay.X_MEAS + 9].copy()

    def __repr__(self) -> str:
        return f"NoisySensors({self.noise!r}, wheel_radius={self.R}, track_width={self.W})"
