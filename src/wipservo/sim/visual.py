"""The visual-servo loop as a reference source: camera -> features -> pitch correction ->
servo controller -> (v_d, omega_d), at the camera frame rate (SPEC.md 2).

:class:`VisualServoSource` describes the loop (camera, landmark, feature method, theta
source, noise, latency, tracker, servo controller); the loop itself runs as stages of the
closed loop's one tick (:func:`wipservo.sim.stages.measure_frame` and
:func:`~wipservo.sim.stages.camera_frame`), interpreted and compiled alike: the camera
projects the landmark dots through the full pose of the pitching camera (equations.md
5.1), adds the configured pixel noise and dropout, corrects the features with the measured
pitch (5.4) and hands the servo controller the features, the range and the angular
position error (image triangulation, 5.2, or the simulator's true value when
``theta_source="true"``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import InputError
from ..params import CameraParams, ImageParams, WIPParams
from ..params._validate import check_int, check_real, check_unknown_keys
from ..params.declare import param, validate
from ..params.landmark import LandmarkParams
from ..vision import landmark_points
from .protocols import ReferenceUpdate

__all__ = ["VisionNoise", "ThetaTracking", "GoalTolerance", "VisualServoSource",
           "FEATURE_METHODS"]

FEATURE_METHODS = ("exact", "first_order", "raw", "h_only")


@dataclass(frozen=True)
class VisionNoise:
    """Imperfections of the camera pipeline (all zero by default): the ``[noise]`` table
    (every field perturbable as ``noise.KEY``), declared once below."""

    pixel_std: float = param(0.0, "Gaussian pixel noise on h and n", "px", low=0.0,
                             high=1e4, perturb=True)
    range_std: float = param(0.0, "range measurement noise", "m", low=0.0, high=1e3,
                             perturb=True)
    pitch_std: float = param(0.0, "noise of the pitch the camera's correction uses "
                             "(camera-IMU mismatch, on top of the IMU estimate)", "rad",
                             low=0.0, high=10.0, perturb=True)
    dropout: float = param(0.0, "probability that a dot is missed in a frame", "", low=0.0,
                           high=1.0, high_open=True, perturb=True)
    latency_frames: int = param(0, "frames between image capture and the command that "
                                "uses it (0: the same frame)", "frames", low=0, high=1000,
                                perturb=True)

    def __post_init__(self) -> None:
        validate(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> VisionNoise:
        """Build from a dict; unknown keys raise ``ValueError`` naming them."""
        check_unknown_keys("VisionNoise", data, {f.name for f in dataclasses.fields(cls)})
        return cls(**data)

    def to_dict(self) -> dict[str, Any]:
        """The fields as a dict."""
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class ThetaTracking:
    """Options of the frame-to-frame tracker of theta_tilde [RECONSTRUCTED].

    Not from the paper: a design choice of this package in the spirit of a real visual
    servo system. Planar triangulation (equations.md 5.2) has two roots, theta_tilde and
    (nearly) its mirror -theta_tilde, told apart only by a sub-pixel perspective effect,
    and its root is ill-conditioned near the face-on view; under pixel noise the plain
    estimate flips by up to pi. The tracker
    (:func:`wipservo.vision.track_theta_error`) predicts theta_tilde with odometry and
    the measured bearing (theta_dot = v sin(beta) / r, 6.2) over the frame period, takes
    the candidate closest to the prediction, weights it by the root's conditioning (a
    scalar Kalman filter: dead reckoning where the root is ill-conditioned), and resolves
    the mirror with a sequential likelihood ratio before it reports anything (the servo
    waits meanwhile). No ground truth is used.

    Parameters
    ----------
    enabled : bool
        False: the plain triangulation of every frame, holding the last value through
        frames without one (the behaviour before the tracker).
    pixel_std : float or None
        Pixel noise the estimator assumes [px]; ``None`` takes the camera's configured
        ``VisionNoise.pixel_std``. 0 (noise-free model): the triangulation's own root
        choice is trusted and every measured frame reports it unchanged.
    process_std : float
        Prediction noise [rad / sqrt(s)] (odometry, range and bearing errors).
    min_quality : float
        Where the root's conditioning predicted from the estimate, |sin(theta_tilde)|
        (about the ``quality`` of :func:`wipservo.vision.triangulate_theta_candidates`:
        1 edge-on, 0 face-on), is below this, measurements are not used and the tracker
        dead-reckons (0.4: within about 24 deg of the landmark normal).
    gate : float
        A locked tracker rejects a candidate whose innovation exceeds this many standard
        deviations of the prediction and the measurement together.
    llr_lock : float
        Log-likelihood ratio of the tracked branch over the mirror needed to lock (and its
        negative to change branch once locked); 6.9 is 1000 : 1.
    max_acquire_frames : int
        Measured frames after which the tracker locks on the more likely branch anyway.
    """

    enabled: bool = True
    pixel_std: float | None = None
    process_std: float = 0.01
    min_quality: float = 0.4
    gate: float = 3.0
    llr_lock: float = 6.9
    max_acquire_frames: int = 100

    def __post_init__(self) -> None:
        o = "ThetaTracking"
        object.__setattr__(self, "enabled", bool(self.enabled))
        if self.pixel_std is not None:
            object.__setattr__(self, "pixel_std", check_real(o, "pixel_std", self.pixel_std,
                                                             low=0.0, low_inclusive=True))
        object.__setattr__(self, "process_std", check_real(o, "process_std",
                                                           self.process_std, low=0.0,
                                                           low_inclusive=True))
        object.__setattr__(self, "min_quality", check_real(o, "min_quality", self.min_quality,
                                                           low=0.0, high=1.0,
                                                           low_inclusive=True))
        object.__setattr__(self, "gate", check_real(o, "gate", self.gate, low=0.0))
        object.__setattr__(self, "llr_lock", check_real(o, "llr_lock", self.llr_lock,
                                                        low=0.0))
        object.__setattr__(self, "max_acquire_frames",
                           check_int(o, "max_acquire_frames", self.max_acquire_frames, low=1))

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ThetaTracking:
        """Build from a dict; unknown keys raise ``ValueError`` naming them."""
        check_unknown_keys("ThetaTracking", data, {f.name for f in dataclasses.fields(cls)})
        return cls(**data)

    def to_dict(self) -> dict[str, Any]:
        """The fields as a dict."""
        return dataclasses.asdict(self)

    def bearing_std(self, noise: VisionNoise, focal_px: float, image: Any = None) -> float:
        """The assumed bearing noise of one dot, pixel std / lambda [rad].

        ``pixel_std`` unless it is ``None``: then the rendered camera's
        ``image.centroid_std`` (its pixel noise is in the image, not in
        ``VisionNoise``), else ``noise.pixel_std``.
        """
        if self.pixel_std is not None:
            px = self.pixel_std
        elif image is not None and image.rendered:
            px = image.centroid_std
        else:
            px = noise.pixel_std
        return px / focal_px


@dataclass(frozen=True)
class GoalTolerance:
    """The end rule's goal: what a ``done`` means, judged on the *true* plant state.

    The servo declares DONE from its measurements (its own, tighter tolerances and rest
    test, :class:`~wipservo.control.servo.ServoParams`); the run's status is ``done``
    only if the true state is then within these bounds, else ``off_goal`` (a failure
    that names what was off).

    Parameters
    ----------
    r_star : float
        Goal range from the landmark [m] (``servo.r_star``).
    r : float
        Bound on |r - r*| [m].
    theta : float
        Bound on |theta - theta*| (wrapped) [rad].
    beta : float
        Bound on the true bearing |beta| [rad].
    v : float
        Bound on the true |v| [m/s] (at rest).
    omega : float
        Bound on the true |omega| [rad/s] (at rest).
    """

    r_star: float = 2.5
    r: float = 0.02
    theta: float = 0.1
    beta: float = 0.02
    v: float = 0.02
    omega: float = 0.04

    def __post_init__(self) -> None:
        o = "GoalTolerance"
        object.__setattr__(self, "r_star", check_real(o, "r_star", self.r_star, low=0.0))
        for name in ("r", "theta", "beta", "v", "omega"):
            object.__setattr__(self, name, check_real(o, name, getattr(self, name),
                                                      low=0.0))


class VisualServoSource:
    """Camera, feature pipeline and servo controller, updated at the frame rate.

    Parameters
    ----------
    servo : object
        Servo controller: ``reset()`` and ``__call__(ServoMeasurement) -> ServoOutput``
        whose ``mode == "DONE"`` ends the run with status ``done``.
    camera : CameraParams
    landmark : LandmarkParams
    robot : WIPParams
        Its wheel radius is the axle height.
    method : {"exact", "first_order", "raw", "h_only"}
        Feature pitch correction (5.4); ``raw`` and ``h_only`` use the uncorrected image
        (the switched controller uses only h, the pitch-invariant coordinate of 5.5).
    theta_source : {"image", "true"}
        Angular position error from triangulation (5.2) or the simulator's true value
        (flagged; ``"simulator"`` is accepted for ``"true"``).
    noise : VisionNoise
    lost_timeout : float
        The run ends ``lost_landmark`` once the landmark centre has been out of the image
        longer than this [s] (0: at the first frame without it).
    theta_tracking : ThetaTracking, optional
        The image-based theta_tilde is tracked over frames (default on; see
        :class:`ThetaTracking`, a [RECONSTRUCTED] design choice): each frame the
        triangulation's two candidates (:func:`wipservo.vision.triangulate_theta_candidates`)
        update a filter whose prediction is odometry and bearing, theta_dot = v sin(beta)
        / r over the frame period; the candidate closest to the prediction is used,
        weighted by the root's conditioning (dead reckoning near the ill-conditioned
        view). Until the mirror ambiguity is resolved the reported theta_err is ``nan``
        and the servo waits at rest. Without pixel noise the result is the plain
        triangulation of each frame.
    image : ImageParams, optional
        The camera model (``[camera.image]``): the projected points (default) or a
        rendered image with a detector on it (:mod:`wipservo.vision.render`).
    goal : GoalTolerance, optional
        How a DONE is judged on the true state (default: the servo's ``r_star`` with
        the default bounds).
    """

    has_goal = True

    def __init__(self, servo: Any, camera: CameraParams, landmark: LandmarkParams,
                 robot: WIPParams, *, method: str = "exact", theta_source: str = "image",
                 noise: VisionNoise | None = None, lost_timeout: float = 0.0,
                 theta_tracking: ThetaTracking | None = None,
                 image: ImageParams | None = None, goal: GoalTolerance | None = None
                 ) -> None:
        if method not in FEATURE_METHODS:
            raise InputError(f"method = {method!r}: allowed {', '.join(FEATURE_METHODS)}")
        theta_source = {"simulator": "true"}.get(theta_source, theta_source)
        if theta_source not in ("image", "true"):
            raise InputError(f"theta_source = {theta_source!r}: allowed 'image' or 'true' "
                             "(the simulator's value)")
        self.servo, self.camera, self.landmark, self.robot = servo, camera, landmark, robot
        self.method, self.theta_source = method, theta_source
        self.noise = noise or VisionNoise()
        self.lost_timeout = check_real("VisualServoSource", "lost_timeout", lost_timeout,
                                       low=0.0, low_inclusive=True)
        self.theta_tracking = theta_tracking or ThetaTracking()
        self.image = image or ImageParams()
        if self.image.rendered and self.noise.pixel_std > 0.0:
            raise InputError(f"noise.pixel_std = {self.noise.pixel_std:g}: does not apply to "
                             f"camera.image.model = {self.image.model!r} (its pixel noise "
                             "is in the image: camera.image.read_noise, plate_flux, "
                             "exposure); allowed 0")
        if (self.image.rendered and landmark.form == "spheres"
                and self.image.background_level <= landmark.dot_reflectance):
            raise InputError(f"camera.image.background_level = {self.image.background_level:g}"
                             f": the balls (landmark.dot_reflectance = "
                             f"{landmark.dot_reflectance:g}) must be darker than the "
                             "background they are seen against; allowed above "
                             f"{landmark.dot_reflectance:g}")
        if goal is None:
            r_star = getattr(getattr(servo, "params", None), "r_star", None)
            goal = GoalTolerance(r_star=r_star) if r_star is not None else GoalTolerance()
        self.goal = goal
        self.points = landmark_points(landmark, camera, robot)
        self.h_lim, self.n_lim = camera.h_limits, camera.n_limits

    def reset(self, rng: np.random.Generator | None = None) -> None:
        """New run: the servo controller forgets its mode (the loop state lives in the
        episode state of :mod:`wipservo.sim.layout`)."""
        if hasattr(self.servo, "reset"):
            self.servo.reset()

    def update(self, t: float, state: np.ndarray) -> ReferenceUpdate:
        """Not a stand-alone step: the visual loop runs inside the closed loop's tick
        (:func:`wipservo.sim.stages.camera_frame`); use :class:`~wipservo.sim.Simulator`
        or :func:`~wipservo.sim.simulate`, and :meth:`~wipservo.sim.Simulator.
        observe_frame` for a measurement."""
        raise TypeError("VisualServoSource.update: the visual loop runs inside the "
                        "simulator's tick; use Simulator / simulate")
