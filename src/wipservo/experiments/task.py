"""The annulus task's scalars (the ``[task]`` table) and its start state (equations.md
6.4)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

from ..control.servo import ServoParams
from ..dynamics.state import WIPState
from ..params import ImageParams
from ..params._validate import check_unknown_keys
from ..params.declare import param, validate
from ..params.landmark import LandmarkParams
from ..sim.visual import GoalTolerance, ThetaTracking, VisionNoise

__all__ = ["AnnulusTask", "start_state"]


@dataclass(frozen=True)
class AnnulusTask:
    """Geometry and options of the annulus task (defaults: equations.md 6.4).

    Its scalars are the ``[task]`` table, declared once below (``theta0_deg`` and
    ``beta0_deg`` are accepted); the landmark, servo, camera-noise and image parameters
    are the ``[landmark]``, ``[servo]``, ``[noise]`` and ``[camera.image]`` tables.
    ``done`` is judged on the true state when the servo declares DONE (else
    ``off_goal``): |r - r*| < goal_tol_r, |theta - theta*| < goal_tol_theta,
    |beta| < goal_tol_beta, |v| < rest_tol_v, |omega| < rest_tol_omega.
    """

    landmark: LandmarkParams = field(default_factory=LandmarkParams)
    r0: float = param(4.0, "start distance from the landmark", "m", low=0.0, high=1e4,
                      low_open=True, perturb=True)
    theta0: float = param(-math.pi / 4, "start polar angle about the landmark (-45 deg: "
                          "the lower right)", "rad", low=-1e3, high=1e3, perturb=True)
    beta0: float = param(0.0, "start bearing of the landmark from the heading (0: facing "
                         "it)", "rad", low=-math.pi, high=math.pi, perturb=True)
    servo: ServoParams = field(default_factory=ServoParams)
    duration: float = param(150.0, "time limit; the run ends timeout after it", "s",
                            low=0.0, high=1e6, low_open=True)
    method: str = param("exact", "feature pitch correction", choices=(
        "exact", "first_order", "raw", "h_only"))
    theta_source: str = param("image", "image (triangulation, equations.md 5.2) or true "
                              "(the simulator's value, flagged)", choices=("image", "true"))
    noise: VisionNoise = field(default_factory=VisionNoise)
    lost_timeout: float = param(0.0, "seconds the landmark centre may be out of view "
                                "before lost_landmark", "s", low=0.0, high=1e6,
                                perturb=True)
    theta_tracking: bool = param(True, "track the triangulated theta over frames "
                                 "(odometry prediction, mirror-root disambiguation); false: "
                                 "the raw per-frame triangulation")
    image: ImageParams = field(default_factory=ImageParams)
    goal_tol_r: float = param(0.02, "done: |r - r*| on the true state", "m", low=0.0,
                              high=100.0, low_open=True)
    goal_tol_theta: float = param(0.1, "done: |theta - theta*| on the true state", "rad",
                                  low=0.0, high=math.pi, low_open=True)
    goal_tol_beta: float = param(0.02, "done: |beta| on the true state", "rad", low=0.0,
                                 high=math.pi, low_open=True)
    rest_tol_v: float = param(0.02, "done: true |v| at rest", "m/s", low=0.0, high=100.0,
                              low_open=True)
    rest_tol_omega: float = param(0.04, "done: true |omega| at rest", "rad/s", low=0.0,
                                  high=100.0, low_open=True)

    def __post_init__(self) -> None:
        validate(self)

    @property
    def goal_xy(self) -> tuple[float, float]:
        """Goal position: r* in front of the landmark along its normal [m]."""
        lx, ly = self.landmark.position_xy
        f = self.landmark.facing
        return lx + self.servo.r_star * math.cos(f), ly + self.servo.r_star * math.sin(f)

    def source_options(self) -> dict[str, Any]:
        """Keyword arguments of :class:`~wipservo.sim.VisualServoSource` for this task."""
        return {"method": self.method, "theta_source": self.theta_source, "noise": self.noise,
                "lost_timeout": self.lost_timeout,
                "theta_tracking": ThetaTracking(enabled=self.theta_tracking),
                "image": self.image, "goal": self.goal_tolerance}

    @property
    def goal_tolerance(self) -> GoalTolerance:
        """The end rule's judge of a DONE (:class:`~wipservo.sim.visual.GoalTolerance`)."""
        return GoalTolerance(r_star=self.servo.r_star, r=self.goal_tol_r,
                             theta=self.goal_tol_theta, beta=self.goal_tol_beta,
                             v=self.rest_tol_v, omega=self.rest_tol_omega)

    def replace(self, **changes: Any) -> AnnulusTask:
        """A validated copy with some fields changed."""
        check_unknown_keys("AnnulusTask", changes, {f.name for f in dataclasses.fields(self)})
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able description (angles in radians)."""
        return {"landmark": self.landmark.to_dict(), "r0": self.r0, "theta0": self.theta0,
                "beta0": self.beta0, "servo": self.servo.to_dict(), "duration": self.duration,
                "method": self.method, "theta_source": self.theta_source,
                "noise": self.noise.to_dict(), "lost_timeout": self.lost_timeout,
                "theta_tracking": self.theta_tracking, "goal_tol_r": self.goal_tol_r,
                "goal_tol_theta": self.goal_tol_theta, "goal_tol_beta": self.goal_tol_beta,
                "rest_tol_v": self.rest_tol_v, "rest_tol_omega": self.rest_tol_omega, **(
                    {"image": self.image.to_dict()} if self.image.rendered else {})}


def start_state(task: AnnulusTask) -> WIPState:
    """Initial state at (r0, theta0) about the landmark with bearing beta0, at rest."""
    lx, ly = task.landmark.position_xy
    x = lx + task.r0 * math.cos(task.theta0)
    y = ly + task.r0 * math.sin(task.theta0)
    psi = task.theta0 + math.pi - task.beta0
    return WIPState(x=x, y=y, psi=(psi + math.pi) % (2 * math.pi) - math.pi)
