"""The annulus visual-servo task of the paper's Sec. IV (equations.md 6.4, 6.7).

One switched controller, one simulator, three plants: the kinematic unicycle driven
directly by (v_d, omega_d), and the WIP tracking (v_d, omega_d) with the LQR or the PFL
balance controller.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..control.servo import SwitchedServoController
from ..dynamics.state import WIPState
from ..errors import InputError
from ..params import CameraParams, WIPParams
from ..sim import (
    SimConfig,
    SimResult,
    UnicyclePlant,
    VisualServoSource,
    WIPPlant,
    simulate,
)
from ..vision import landmark_points, project_points
from .annulus_metrics import annulus_metrics, annulus_violation, dots_in_image
from .controllers import make_controller
from .run_parts import run_assembled
from .task import AnnulusTask, start_state
from .world import (
    check_kinematic,
    default_world,
    make_world_plant,
    sensors_of,
    start_of,
    world_objects,
)

__all__ = ["AnnulusTask", "PLANTS", "run_annulus", "annulus_parts", "annulus_violation",
           "dots_in_image",
           "guard_model", "with_guard_model",
           "annulus_metrics", "start_state", "goal_image", "default_servo"]

PLANTS = ("kinematic", "lqr", "pfl")


def annulus_parts(plant: str, robot: WIPParams, camera: CameraParams, task: AnnulusTask,
                  config: SimConfig, controller_options: dict[str, Any] | None = None,
                  world: dict[str, Any] | None = None, servo: Any = None) -> dict[str, Any]:
    """The components of one annulus run from its objects: the one place an annulus run
    is put together (:func:`run_annulus`, and through
    :func:`~wipservo.experiments.assemble.assemble` every scenario file, study run and
    sweep point).

    Parameters
    ----------
    plant : {"kinematic", "lqr", "pfl"}
    robot, camera, task, config
        The model, the camera, the task and the rates (``config.duration`` is set to
        ``task.duration``).
    controller_options : dict, optional
        Balance-controller options (:func:`~wipservo.experiments.controllers.make_controller`).
    world : dict, optional
        The world's objects (:func:`~wipservo.experiments.world.world_objects`; default:
        the ideal world).
    servo : object, optional
        A servo controller object; default: the switched controller with ``task.servo``
        (the predictive guard's stopping model identified, :func:`with_guard_model`).
    """
    if plant not in PLANTS:
        raise InputError(f"plant = {plant!r}: allowed {', '.join(PLANTS)}")
    if task.servo.beta_s >= camera.half_fov_h:
        raise InputError(f"servo.beta_s = {task.servo.beta_s:.4f} rad: must be below the "
                         f"camera's half field of view {camera.half_fov_h:.4f} rad")
    config = config.replace(duration=task.duration)
    if servo is None:
        task = with_guard_model(task, plant, robot, controller_options, config)
    ctrl = make_controller(plant, robot, controller_options, config.control_dt)
    servo = servo or default_servo(task, camera, robot)
    source = VisualServoSource(servo, camera, task.landmark, robot, **task.source_options())
    w = world if world is not None else default_world()
    if plant == "kinematic":
        check_kinematic(w)
        plant_obj: Any = UnicyclePlant(robot.wheel_radius, robot.track_width)
        sensors = None
    else:
        plant_obj = make_world_plant(robot, w)
        sensors = sensors_of(robot, w)
    state0 = start_of(w["start"], start_state(task).to_array())
    meta = {"scenario": "annulus", "plant_kind": plant, "task": task.to_dict(),
            "camera": camera.to_dict(), "robot": robot.to_dict(),
            "controller_options": _jsonable(controller_options)}
    return {"scenario": "annulus", "plant": plant_obj, "controller": ctrl,
            "reference": source, "config": config, "sensors": sensors, "state0": state0,
            "meta": meta, "task": task, "camera": camera, "plant_kind": plant}


def run_annulus(plant: str = "pfl", *, robot: WIPParams | None = None,
                camera: CameraParams | None = None, task: AnnulusTask | None = None,
                config: SimConfig | None = None,
                controller_options: dict[str, Any] | None = None,
                servo: Any = None, engine: str | None = None,
                physics: dict[str, Any] | None = None,
                world: dict[str, Any] | None = None) -> SimResult:
    """Run the annulus task for one plant and return the result with its metrics in meta.

    Parameters
    ----------
    plant : {"kinematic", "lqr", "pfl"}
    robot, camera, task, config : optional
        Defaults: Segway RMP200 preset, the camera 3/4 up the body, the paper scenario,
        1 ms plant step, 1 kHz control, 50 Hz vision.
    controller_options : dict, optional
        Balance-controller options (:func:`wipservo.experiments.controllers.make_controller`).
    servo : object, optional
        A servo controller object (protocol of :class:`SwitchedServoController`); the
        default is the switched controller with ``task.servo``.
    engine : {"auto", "compiled", "python"}, optional
        Simulation engine (default: :func:`~wipservo.experiments._engine.default_engine`).
    physics : dict, optional
        A ``[plant]`` table (:mod:`wipservo.experiments.physics`), e.g.
        ``{"model": "mujoco"}``; default: the analytic model.
    world : dict, optional
        The ``[sensors]``, ``[actuators]``, ``[disturbance]``, ``[mismatch]`` and
        ``[start]`` tables (as in a scenario file); default: the ideal world.
    """
    robot = robot or WIPParams.segway_rmp200()
    camera = camera or CameraParams.for_robot(robot)
    tables = dict(world or {})
    if physics:
        tables["plant"] = {**physics, **tables.get("plant", {})}
    parts = annulus_parts(plant, robot, camera, task or AnnulusTask(), config or SimConfig(),
                          controller_options, world_objects(tables), servo)
    return run_assembled(parts, engine)


GUARD_PAD_M = 0.02   # safety pad of the predictive guard's radial reach [m]


def with_guard_model(task: AnnulusTask, plant: str, robot: WIPParams,
                     controller_options: dict[str, Any] | None, config: SimConfig
                     ) -> AnnulusTask:
    """The task with the predictive guard's stopping model identified for this plant and
    balance controller (:func:`guard_model`), where ``servo.guard = "predictive"`` and
    the file left stop_time, stop_pad and yaw_lag at 0; the task itself otherwise. Every
    entry point that builds an annulus run (``run_annulus``, studies, sweeps) goes
    through here, so they run the same servo."""
    sp = task.servo
    if sp.guard != "predictive" or (sp.stop_time, sp.stop_pad, sp.yaw_lag) != (0, 0, 0):
        return task
    gm = guard_model(plant, robot, controller_options, config, sp.v0)
    return task.replace(servo=sp.replace(stop_time=gm["stop_time"], stop_pad=gm["stop_pad"],
                                         yaw_lag=gm["yaw_lag"]))


def guard_model(plant: str, robot: WIPParams, controller_options: dict[str, Any] | None,
                config: SimConfig, v0: float) -> dict[str, float]:
    """The predictive guard's stopping model of a balance controller (issue 10).

    The closed loop (this plant, the balance controller with its actual gains, control
    rate ``config.control_dt`` and plant step ``config.dt``, commands held over a frame
    ``config.frame_dt`` as in the task) is driven with the command the servo gives it
    at a spiral's end: v_d = v0 for T_1 = 8 s (steady motion), then v_d = 0. Measured:

    * stop_time = (x_peak - x(T_1)) / v(T_1): the distance travelled after the stop
      command per unit speed (the LQR with integrated references overshoots its stop
      point and returns; the PFL's velocity lag carries it on);
    * d_inv = -min_{t < T_1} x(t): the inverse response (the WIP first rolls *backward*
      to lean into a forward start), the excursion at the start of the next leg.

    The guard's radial reach is then D = stop_time |v| + stop_pad with
    stop_pad = d_inv + GUARD_PAD_M. A second run, omega_d = omega_max for 1 s from rest,
    gives the yaw loop's effective lag yaw_lag = integral of (1 - omega / omega_d) dt over
    that second (= the time constant of a first-order lag). For the kinematic unicycle
    (no lag) all are 0.

    Returns
    -------
    dict
        ``stop_time`` [s], ``stop_pad`` [m], ``yaw_lag`` [s], and the raw
        ``stop_distance`` [m],
        ``inverse_response`` [m], ``v_at_stop`` [m/s].
    """
    if plant == "kinematic":
        return {"stop_time": 0.0, "stop_pad": 0.0, "yaw_lag": 0.0, "stop_distance": 0.0,
                "inverse_response": 0.0, "v_at_stop": v0}
    key = (plant, repr(sorted(robot.to_dict().items())),
           repr(sorted((controller_options or {}).items())), config.dt, config.control_dt,
           config.frame_dt, v0)
    return dict(_guard_model_cached(key, plant, robot, controller_options, config, v0))


_GUARD_CACHE: dict[Any, dict[str, float]] = {}


def _guard_model_cached(key: Any, plant: str, robot: WIPParams,
                        controller_options: dict[str, Any] | None, config: SimConfig,
                        v0: float) -> dict[str, float]:
    if key in _GUARD_CACHE:
        return _GUARD_CACHE[key]
    t1, t2 = 8.0, 16.0
    cfg = config.replace(duration=t2)
    ctrl = make_controller(plant, robot, controller_options, cfg.control_dt)
    res = simulate(WIPPlant(robot), ctrl, WIPState(),
                   reference=lambda t: (v0 if t < t1 - 1e-9 else 0.0, 0.0), config=cfg,
                   engine="python")
    t, x, v = res.t, res["x"], res["v"]
    i1 = int(np.searchsorted(t, t1 - 1e-9))
    v1 = float(v[i1])
    dist = float(np.max(x[i1:]) - x[i1])
    inv = float(max(0.0, -np.min(x[:i1])))
    w_d = 1.0
    ctrl = make_controller(plant, robot, controller_options, cfg.control_dt)
    res = simulate(WIPPlant(robot), ctrl, WIPState(), reference=(0.0, w_d),
                   config=cfg.replace(duration=1.0), engine="python")
    yaw_lag = float(np.sum(1.0 - res["omega"][:-1] / w_d) * cfg.dt)
    out = {"stop_time": dist / v1 if v1 > 0 else 0.0, "stop_pad": inv + GUARD_PAD_M,
           "yaw_lag": yaw_lag, "stop_distance": dist, "inverse_response": inv,
           "v_at_stop": v1}
    _GUARD_CACHE[key] = out
    return out


def default_servo(task: AnnulusTask, camera: CameraParams, robot: WIPParams
                  ) -> SwitchedServoController:
    """The switched controller of ``task.servo`` (with the goal image for FINAL variant B)."""
    h_goal, z_goal = goal_image(task, camera, robot)
    return SwitchedServoController(task.servo, h_goal=h_goal[[1, 2]],
                                   goal_depths=z_goal[[1, 2]], focal_px=camera.focal_px)


def goal_image(task: AnnulusTask, camera: CameraParams, robot: WIPParams
               ) -> tuple[np.ndarray, np.ndarray]:
    """h and depth of the five landmark dots seen from the goal pose (upright, at rest).

    FINAL variant B servoes the h of two dots to these values (equations.md 5.5).
    """
    gx, gy = task.goal_xy
    goal = WIPState(x=gx, y=gy, psi=task.landmark.facing + math.pi).to_array()
    proj = project_points(landmark_points(task.landmark, camera, robot), goal, camera, robot)
    return np.asarray(proj.h, dtype=float), np.asarray(proj.depth, dtype=float)


def _jsonable(d: dict[str, Any] | None) -> dict[str, Any] | None:
    if d is None:
        return None
    return {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in d.items()}
