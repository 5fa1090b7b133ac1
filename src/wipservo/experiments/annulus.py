"""The annulus visual-servo task of the paper's Sec. IV (equations.md 6.4, 6.7).

One switched controller, one simulator, three plants: the kinematic unicycle driven
directly by (v_d, omega_d), and the WIP tracking (v_d, omega_d) with the LQR or the PFL
balance controller.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..control.servo import MODE_NAMES, SwitchedServoController
from ..dynamics.state import WIPState
from ..params import CameraParams, WIPParams
from ..sim import (
    SimConfig,
    SimResult,
    UnicyclePlant,
    VisualServoSource,
    WIPPlant,
    simulate,
)
from ..vision import landmark_points, project_points, wrap_angle
from ._engine import default_engine
from .controllers import make_controller
from .physics import describe_plant, make_plant, plant_model
from .task import AnnulusTask, start_state

__all__ = ["AnnulusTask", "PLANTS", "run_annulus", "annulus_violation", "dots_in_image",
           "guard_model", "with_guard_model",
           "annulus_metrics", "start_state", "goal_image", "default_servo"]

PLANTS = ("kinematic", "lqr", "pfl")
N_DOTS = 5  # dots of the landmark (equations.md 5.1)


def run_annulus(plant: str = "pfl", *, robot: WIPParams | None = None,
                camera: CameraParams | None = None, task: AnnulusTask | None = None,
                config: SimConfig | None = None,
                controller_options: dict[str, Any] | None = None,
                servo: Any = None, engine: str | None = None,
                physics: dict[str, Any] | None = None) -> SimResult:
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
    """
    if plant not in PLANTS:
        raise ValueError(f"plant = {plant!r}: allowed {', '.join(PLANTS)}")
    robot = robot or WIPParams.segway_rmp200()
    camera = camera or CameraParams.for_robot(robot)
    task = task or AnnulusTask()
    if task.servo.beta_s >= camera.half_fov_h:
        raise ValueError(f"servo.beta_s = {task.servo.beta_s:.4f} rad: must be below the "
                         f"camera's half field of view {camera.half_fov_h:.4f} rad")
    config = (config or SimConfig()).replace(duration=task.duration)
    if servo is None:
        task = with_guard_model(task, plant, robot, controller_options, config)
    ctrl = make_controller(plant, robot, controller_options, config.control_dt)
    servo = servo or default_servo(task, camera, robot)
    source = VisualServoSource(servo, camera, task.landmark, robot, **task.source_options())
    if plant == "kinematic":
        if physics and plant_model(physics) != "analytic":
            raise ValueError(f"plant.model = {physics['model']!r}: the kinematic plant has "
                             "no physics; allowed with plant lqr or pfl")
        plant_obj: Any = UnicyclePlant(robot.wheel_radius, robot.track_width)
    elif physics:
        plant_obj = make_plant(robot, physics)
    else:
        plant_obj = WIPPlant(robot)
    meta = {"scenario": "annulus", "plant_kind": plant, "task": task.to_dict(),
            "camera": camera.to_dict(), "robot": robot.to_dict(),
            "controller_options": _jsonable(controller_options)}
    res = simulate(plant_obj, ctrl, start_state(task), reference=source, config=config,
                   meta=meta, engine=engine or default_engine())
    res.plant_kind = plant  # type: ignore[attr-defined]
    res.meta["metrics"] = annulus_metrics(res, task, camera)
    res.meta["physics"] = describe_plant(plant_obj)
    return res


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


def annulus_metrics(res: SimResult, task: AnnulusTask, camera: CameraParams) -> dict[str, Any]:
    """Task metrics of equations.md 6.7 from a run's record.

    Completion time (first time in DONE, ``None`` if not reached), number of mode switches
    and time per mode, max |beta| against the half field of view, max |n| against the image
    half height, r range against the annulus and ``annulus_violation_m`` (the largest
    distance outside [r_min, r_max]), ``min_dots_in_image`` (the fewest of the landmark
    dots inside the image in any frame) with ``fov_kept`` true only when all dots stayed in
    every frame (``centre_dot_kept``: the centre dot's bearing below the half field of view
    and the centre dot seen, the weaker check), max and RMS rho, final errors.
    """
    fr = res.frames
    t = fr["t"]
    sp = task.servo
    rho = res["rho"]
    out: dict[str, Any] = {"status": res.status, "message": res.message,
                           "completion_time": res.t_end if res.status == "done" else None,
                           "t_end": res.t_end}
    if len(t) == 0:
        return out
    mode = fr.get("mode", np.full(len(t), np.nan))
    # the servo's modes (ACQUIRE frames come before its first call)
    valid = np.isfinite(mode) & (mode < len(MODE_NAMES) - 1)
    m = mode[valid].astype(int)
    out["switches"] = int(np.count_nonzero(np.diff(m))) if len(m) else 0
    dt_frame = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    out["time_in_mode"] = {MODE_NAMES[k]: round(float(np.count_nonzero(mode == k) * dt_frame),
                                                6) for k in range(len(MODE_NAMES))}
    # the paper's instant (first inside the goal tolerances, before the stop) beside the
    # completion time (stopped there), and the speed when each was reached
    in_goal = valid & (np.abs(fr["r"] - sp.r_star) < sp.eps_r) & \
        (np.abs(fr["beta"]) < sp.eps_beta) & (np.abs(fr["theta_err"]) < sp.eps_theta_done)
    idx = np.flatnonzero(in_goal & (mode == 2)) if "mode" in fr else np.zeros(0, int)
    out["goal_time"] = float(t[idx[0]]) if len(idx) else None
    out["v_at_goal_time"] = float(fr["v_true"][idx[0]]) if len(idx) else None
    out["v_at_done"] = float(res["v"][-1]) if res.status == "done" else None
    # legs: entries into SPIRAL
    out["spiral_legs"] = int(np.count_nonzero((m[1:] == 1) & (m[:-1] != 1)) + (m[:1] == 1).sum())
    out["rotations"] = int(np.count_nonzero((m[1:] == 0) & (m[:-1] != 0)) + (m[:1] == 0).sum())
    beta = fr["beta_true"]
    out["max_abs_beta"] = float(np.nanmax(np.abs(beta)))
    out["half_fov_h"] = camera.half_fov_h
    nc = np.column_stack([fr[f"n{i}"] for i in range(5)])
    out["max_abs_n_raw"] = float(np.nanmax(np.abs(nc))) if np.isfinite(nc).any() else None
    out["half_height_px"] = float(min(-camera.n_limits[0], camera.n_limits[1]))
    nvis = dots_in_image(fr, camera)
    n_dots = N_DOTS
    out["min_dots_in_image"] = int(np.min(nvis))
    out["frames_dots_missing"] = int(np.count_nonzero(nvis < n_dots))
    # all dots in the image in every frame (the centre-dot bearing is a second measure)
    out["fov_kept"] = bool(out["min_dots_in_image"] >= n_dots)
    out["centre_dot_kept"] = bool(out["max_abs_beta"] < camera.half_fov_h and
                                  np.all(nvis >= 1))
    r = fr["r_true"]
    out["r_min"], out["r_max"] = float(np.min(r)), float(np.max(r))
    out["annulus"] = [sp.r_min, sp.r_max]
    out["annulus_violation_m"] = annulus_violation(r, sp.r_min, sp.r_max)
    out["max_abs_rho"] = float(np.max(np.abs(rho)))
    out["rms_rho"] = float(np.sqrt(np.mean(rho**2)))
    out["final_e_r"] = float(r[-1] - sp.r_star)
    out["final_e_theta"] = float(fr["theta_err_true"][-1])
    out["final_e_beta"] = float(beta[-1])
    # estimation errors over every frame (each estimate beside its truth), as the episode
    # state sums them (the same sequential sums: a study row equals its replay's)
    ok = np.isfinite(fr["theta_err"]) & np.isfinite(fr["theta_err_true"])
    d = np.array([wrap_angle(a - b) for a, b in zip(fr["theta_err"][ok], fr["theta_err_true"][ok],
                                               strict=True)])
    out["theta_est_max_err"] = float(np.max(np.abs(d))) if len(d) else None
    out["theta_est_rms_err"] = _seq_rms(d) if len(d) else None
    dv = fr["v_meas"] - fr["v_true"]
    drho = fr["rho_meas"] - fr["rho_true"]
    out["v_meas_max_err"] = float(np.max(np.abs(dv)))
    out["v_meas_rms_err"] = _seq_rms(dv)
    out["rho_meas_max_err"] = float(np.max(np.abs(drho)))
    out["rho_meas_rms_err"] = _seq_rms(drho)
    out["max_theta_estimate_error"] = (float(np.max(np.abs(fr["theta_err"][ok]
                                                          - fr["theta_err_true"][ok])))
                                       if ok.any() else None)
    return out


def _seq_rms(x: np.ndarray) -> float:
    """sqrt(mean(x^2)) with the squares summed in order (as the episode state does)."""
    return float(math.sqrt(float(np.cumsum(np.asarray(x) ** 2)[-1]) / len(x)))


def dots_in_image(frames: dict[str, np.ndarray], camera: CameraParams) -> np.ndarray:
    """Number of landmark dots inside the image per frame, from the recorded raw image
    coordinates h_i, n_i and the image borders (the camera's geometry, independent of the
    pipeline's visibility flags, so a simulated dropout does not count as leaving)."""
    h_lo, h_hi = camera.h_limits
    n_lo, n_hi = camera.n_limits
    count = np.zeros(len(frames["t"]), dtype=int)
    for i in range(N_DOTS):
        h, n = frames[f"h{i}"], frames[f"n{i}"]
        with np.errstate(invalid="ignore"):
            count += (np.isfinite(h) & np.isfinite(n) & (h >= h_lo) & (h <= h_hi)
                      & (n >= n_lo) & (n <= n_hi))
    return count


def annulus_violation(r: np.ndarray, r_min: float, r_max: float) -> float:
    """Largest distance [m] of a range sample outside [r_min, r_max] (0 when inside)."""
    r = np.asarray(r, dtype=float)
    if r.size == 0:
        return 0.0
    return float(max(0.0, r_min - float(np.min(r)), float(np.max(r)) - r_max))


def _jsonable(d: dict[str, Any] | None) -> dict[str, Any] | None:
    if d is None:
        return None
    return {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in d.items()}
