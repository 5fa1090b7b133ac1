"""What the robot process and the servo node share (issue 22, ``docs/robot.md``): the
assembly of the annulus task from a scenario, the topic names and the observation
messages of one frame.

Both processes assemble the very same run (:func:`annulus_setup`, the assembly of
:func:`wipservo.experiments.annulus.run_annulus`) and pack it
(:func:`wipservo.sim.pack.build_episode`): the robot runs the plant, its sensors, the
camera model and the balance controller from it; the servo node reads only the
parameters of the estimation and the servo (``P``, ``I``) and keeps its own memory.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import InputError
from ..experiments.annulus import AnnulusTask, annulus_parts
from ..experiments.world import world_objects
from ..params import CameraParams, WIPParams
from ..sim import SimConfig, VisualServoSource
from ..sim import layout as lay
from ..sim.pack import Episode, build_episode
from . import dds

__all__ = ["TaskSetup", "annulus_setup", "setup_from_scenario", "OBSERVATION_TOPICS",
           "COMMAND_TOPICS", "WHEEL_JOINTS", "observation_messages", "BridgeError"]

#: Topics the robot publishes at every camera frame (ROS name -> type).
OBSERVATION_TOPICS = ("/clock", "/imu", "/joint_states", "/odom", "/camera/detections")
#: Topics the servo node publishes (``/cmd_vel``: Twist; ``/servo/status``: ServoStatus).
COMMAND_TOPICS = ("/cmd_vel", "/servo/status")
WHEEL_JOINTS = ("left_wheel_joint", "right_wheel_joint")


class BridgeError(InputError):
    """A run that the bridge cannot split (named option and why)."""


@dataclass(frozen=True)
class TaskSetup:
    """One assembled annulus run: the components and their packed form.

    Attributes
    ----------
    plant_kind : str
        ``kinematic``, ``lqr`` or ``pfl``.
    plant, controller, source, config, state0, meta
        As :func:`wipservo.sim.simulate` takes them.
    episode : Episode
        The packed run (``P``, ``I``, hooks).
    robot : WIPParams
    """

    plant_kind: str
    plant: Any
    controller: Any
    source: VisualServoSource
    config: SimConfig
    state0: np.ndarray
    meta: dict[str, Any]
    episode: Episode
    robot: WIPParams


def annulus_setup(plant: str = "pfl", *, robot: WIPParams | None = None,
                  camera: CameraParams | None = None, task: AnnulusTask | None = None,
                  config: SimConfig | None = None,
                  controller_options: dict[str, Any] | None = None,
                  physics: dict[str, Any] | None = None,
                  world: dict[str, Any] | None = None) -> TaskSetup:
    """The annulus run of :func:`~wipservo.experiments.annulus.run_annulus` with these
    arguments, assembled (by the same :func:`~wipservo.experiments.annulus.annulus_parts`)
    but not run.

    Raises
    ------
    BridgeError
        For what the split cannot carry: ``task.theta_source = "true"`` (the simulator's
        value is no robot measurement).
    """
    robot = robot or WIPParams.segway_rmp200()
    tables = dict(world or {})
    if physics:
        tables["plant"] = {**physics, **tables.get("plant", {})}
    parts = annulus_parts(plant, robot, camera or CameraParams.for_robot(robot),
                          task or AnnulusTask(), config or SimConfig(), controller_options,
                          world_objects(tables))
    return setup_from_parts(parts, robot)


def setup_from_parts(parts: dict[str, Any], robot: WIPParams) -> TaskSetup:
    """The bridge's view of an assembled annulus run (its packed episode)."""
    task = parts["task"]
    if task.theta_source != "image":
        raise BridgeError(f"task.theta_source = {task.theta_source!r}: the servo node "
                          "estimates theta from the image; allowed 'image' over the bridge")
    ep = build_episode(parts["plant"], parts["controller"], parts["reference"],
                       parts["config"], sensors=parts["sensors"])
    if ep.hooks[3] is not None:
        raise BridgeError("a user servo controller: the servo node runs the built-in "
                          "switched controller")
    return TaskSetup(parts["plant_kind"], parts["plant"], parts["controller"],
                     parts["reference"], parts["config"], np.asarray(parts["state0"], float),
                     parts["meta"], ep, robot)


def setup_from_scenario(scenario_file: str | None, name: str | None, plant: str | None,
                        sets: dict[str, dict[str, Any]] | None = None) -> TaskSetup:
    """The bridged run of an annulus scenario (a file, or ``annulus`` by name), with
    ``--set`` overrides, built by the one assembly as ``wipservo run`` builds it."""
    from ..experiments.assemble import assemble
    from ..experiments.scenarios import ScenarioSpec, load_scenario
    from ..experiments.schema import check_tables, merge_sets

    spec = load_scenario(scenario_file) if scenario_file else ScenarioSpec(name or "annulus")
    if spec.scenario != "annulus":
        raise InputError(f"scenario = {spec.scenario!r}: the robot bridge runs the annulus "
                         "task; allowed annulus (or an annulus scenario file)")
    merge_sets(spec.tables, sets or {})
    check_tables(spec.tables, source=spec.source, scenario="annulus")
    plant = plant or spec.plant or spec.tables.get("plant", {}).get("controller") or "pfl"
    parts = assemble("annulus", plant, spec.tables)
    robot = WIPParams.from_dict(spec.tables["robot"]) if "robot" in spec.tables \
        else WIPParams()
    return setup_from_parts(parts, robot)


def _quaternion(yaw: float, pitch: float) -> dds.Quaternion:
    """Orientation of yaw about z then pitch about the body y axis (ROS's ZYX order)."""
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    return dds.Quaternion(x=-sy * sp, y=cy * sp, z=sy * cp, w=cy * cp)


def observation_messages(t: float, X: np.ndarray, P: np.ndarray, cap: Any,
                         robot: WIPParams) -> dict[str, Any]:
    """The messages of one frame (ROS topic -> message), all stamped ``t``.

    From the sensors' output ``X_MEAS`` (never the plant state): ``/imu`` orientation
    (measured yaw and pitch), angular velocity (0, pitch rate, yaw rate), linear
    acceleration absent (covariance[0] = -1); ``/joint_states`` the two wheel angles
    (encoders) and rates (from the measured v, omega); ``/odom`` the measured planar
    pose and (v, omega); ``/camera/detections`` the camera's dots ``cap``
    (:class:`wipservo.ros.robot.Capture`); ``/clock`` the simulated time.
    """
    m = X[lay.X_MEAS:lay.X_MEAS + 9]
    stamp = dds.time_msg(t)
    x, y, psi, rho, v, w, rhodot, th_l, th_r = (float(a) for a in m)
    R, W = robot.wheel_radius, robot.track_width
    imu = dds.Imu(header=dds.Header(stamp, "base_link"), orientation=_quaternion(psi, rho),
                  angular_velocity=dds.Vector3(0.0, rhodot, w),
                  linear_acceleration_covariance=[-1.0] + [0.0] * 8)
    joints = dds.JointState(header=dds.Header(stamp, "base_link"), name=list(WHEEL_JOINTS),
                            position=[th_l, th_r],
                            velocity=[(v - 0.5 * W * w) / R, (v + 0.5 * W * w) / R])
    odom = dds.Odometry(header=dds.Header(stamp, "odom"), child_frame_id="base_link",
                        pose=dds.PoseWithCovariance(dds.Pose(dds.Point(x, y, 0.0),
                                                             _quaternion(psi, 0.0))),
                        twist=dds.TwistWithCovariance(dds.Twist(dds.Vector3(x=v),
                                                                dds.Vector3(z=w))))
    det = dds.LandmarkDetections(header=dds.Header(stamp, "camera_optical_frame"),
                                 time=float(t), pitch=cap.pitch, range=cap.range,
                                 h=list(cap.h), n=list(cap.n), visible=list(cap.visible))
    return {"/clock": dds.Clock(stamp), "/imu": imu, "/joint_states": joints,
            "/odom": odom, "/camera/detections": det}
