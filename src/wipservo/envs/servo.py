"""``WIPServo-v0``: the agent is the visual servo (velocity command in, the landmark's
image features and range out), on the compiled or the interpreted tick."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, SupportsFloat

import numpy as np
from gymnasium import spaces

from ..control.servo import ServoMeasurement, SwitchedServoController
from ..dynamics.state import S_OMEGA, S_V
from ..errors import InputError
from ..experiments.annulus import AnnulusTask, annulus_parts, goal_image, start_state
from ..params import CameraParams, WIPParams
from ..sim import SimConfig, VisualServoSource
from ..sim import layout as lay
from . import _loop
from ._base import END_FAIL, SimEnv, check_multiple, check_positive, check_steps
from ._loop import EnvLoop

__all__ = ["WIPServoEnv", "servo_obs_names", "frame_measurement", "draw_servo_task"]


def servo_obs_names(n_points: int = 5) -> tuple[str, ...]:
    """Observation layout of :class:`WIPServoEnv`: ``h0..``, ``n0..``, ``vis0..``, ``r``."""
    return (tuple(f"h{i}" for i in range(n_points)) + tuple(f"n{i}" for i in range(n_points))
            + tuple(f"vis{i}" for i in range(n_points)) + ("r",))


def frame_measurement(X: np.ndarray, t: float) -> tuple[ServoMeasurement, dict[str, float]]:
    """The servo's measurement and the frame's values (``layout.FRAME_MEAS``, the dots)
    from an episode state that holds a camera frame (:func:`wipservo.sim.lockstep.
    peek_frame`)."""
    f = lay.X_FMEAS
    vis = X[lay.X_FVIS:lay.X_FVIS + 5] != 0.0
    meas = ServoMeasurement(t, X[lay.X_FHC:lay.X_FHC + 5].copy(),
                            X[lay.X_FNC:lay.X_FNC + 5].copy(), vis, float(X[f + 2]),
                            float(X[f + 9]), float(X[f + 4]), float(X[f]), float(X[f + 11]))
    info = {name: float(X[f + i]) for i, name in enumerate(lay.FRAME_MEAS)}
    for i in range(5):
        info[f"h{i}"], info[f"n{i}"] = float(X[lay.X_FH + i]), float(X[lay.X_FN + i])
        info[f"hc{i}"], info[f"nc{i}"] = float(X[lay.X_FHC + i]), float(X[lay.X_FNC + i])
    return meas, info


def draw_servo_task(env: Any, rng: np.random.Generator, options: dict[str, Any] | None
                    ) -> AnnulusTask:
    """The task of an episode (the start pose jittered with ``rng``), drawn as
    :meth:`WIPServoEnv.reset` draws it (the vector environment's lanes draw the same)."""
    opts = dict(options or {})
    unknown = set(opts) - {"task"}
    if unknown:
        raise InputError(f"options: unknown keys {sorted(unknown)}; allowed 'task'")
    task = opts.get("task", env.task)
    if "task" not in opts and env.randomize_start:
        jr, jt, jb = env.start_jitter
        u = rng.uniform(-1.0, 1.0, size=3)
        task = task.replace(r0=max(0.5, task.r0 + jr * u[0]), theta0=task.theta0 + jt * u[1],
                            beta0=float(np.clip(task.beta0 + jb * u[2], -math.pi, math.pi)))
    return task


def _scene(task: AnnulusTask) -> tuple[Any, ...]:
    """What the packed episode depends on (the start pose is the initial state)."""
    return (task.landmark, task.servo, task.source_options())


class WIPServoEnv(SimEnv):
    """Drive to the goal pose in front of the landmark by visual servoing (the agent is the
    servo controller; the annulus task of the paper's Sec. IV).

    Parameters
    ----------
    plant : {"pfl", "lqr", "kinematic"}
        Plant and built-in balance controller turning (v_d, omega_d) into torques: the
        WIP with the PFL or the LQR (integrated references), or the kinematic unicycle.
    robot, camera : optional
        Defaults: :meth:`WIPParams.segway_rmp200` and ``CameraParams.for_robot(robot)``.
    task : AnnulusTask, optional
        Landmark, start pose, feature correction method, camera noise, annulus; the
        default is the paper's scenario.
    action_dt : float
        Time an action is held [s]; it is also the camera frame period (default 0.02 s,
        50 Hz).
    dt, control_dt : float
        Plant step and balance-controller period [s].
    max_episode_steps : int
        Truncation (default 4000 actions: 80 s at 50 Hz).
    randomize_start : bool
        Perturb the task's start pose per episode with ``np_random``: r0, theta0 and
        beta0 by uniform offsets up to ``start_jitter`` (m, rad, rad).
    start_jitter : (float, float, float)
        Maximum offsets of (r0, theta0, beta0).
    v_max, omega_max : float
        Action bounds [m/s], [rad/s]; actions are clipped to them.
    goal_tolerance : (float, float, float)
        The episode terminates with status ``done`` once |r - r*| [m], |e_theta| [rad]
        and |beta| [rad] (true values) are all below these *and* the robot is at rest
        (``rest_tolerance``): done means stopped at the goal, not driving through it.
    rest_tolerance : (float, float)
        Bounds on the true |v| [m/s] and |omega| [rad/s] at ``done``.
    reward_weights : (float, float, float)
        ``(w_r, w_theta, w_beta)`` of the cost (see Notes).
    goal_bonus, failure_penalty : float
        Added at ``done``; subtracted at ``lost_landmark``, ``fell`` or ``diverged``.
    engine : {"auto", "compiled", "python"}
        The tick the environment steps (the same bits either way); ``"auto"``: compiled
        when every component has a compiled form (the rendered camera runs interpreted).
    render_mode : {None, "rgb_array"}

    Notes
    -----
    **Observation** (:func:`servo_obs_names`): the pitch-corrected image coordinates
    ``h0..h4``, ``n0..n4`` [px] of the five landmark dots (centre first, the task's
    ``method``), their visibility ``vis0..vis4`` (1 or 0; invisible dots read 0 px),
    and the range ``r`` [m], from the camera image of the state after the action.
    Pixels are clipped to the image, r to [0, 100].

    **Action**: ``[v_d, omega_d]`` in ``Box([-v_max, -omega_max], [v_max, omega_max])``,
    values outside are clipped. While the landmark centre is momentarily out of view
    (within ``task.lost_timeout``) the loop commands zero velocity.

    **Reward** per step, with e_r = r - r*, e_theta = wrap(theta - theta*) and the
    bearing beta (true values after the interval)::

        r = -action_dt (w_r e_r^2 + w_theta e_theta^2 + w_beta beta^2)
            + goal_bonus [done] - failure_penalty [lost_landmark, fell, diverged]

    **Termination**: ``done`` (goal tolerance), ``lost_landmark``, ``fell``,
    ``diverged``; **truncation** after ``max_episode_steps``.

    ``info`` holds ``t``, ``status``, ``message``, ``e_r``, ``e_theta``, ``beta`` and
    ``measurement``: the :class:`~wipservo.control.ServoMeasurement` of the observed image
    (with the triangulated angular error), which :meth:`expert_policy` uses.
    """

    def __init__(self, plant: str = "pfl", *, robot: WIPParams | None = None,
                 camera: CameraParams | None = None, task: AnnulusTask | None = None,
                 action_dt: float = 0.02, dt: float = 1e-3, control_dt: float = 1e-3,
                 max_episode_steps: int = 4000, randomize_start: bool = True,
                 start_jitter: tuple[float, float, float] = (0.5, 0.3, 0.1),
                 v_max: float = 1.0, omega_max: float = 1.0,
                 goal_tolerance: tuple[float, float, float] = (0.05, 0.05, 0.05),
                 rest_tolerance: tuple[float, float] = (0.02, 0.04),
                 reward_weights: tuple[float, float, float] = (1.0, 1.0, 0.1),
                 goal_bonus: float = 100.0, failure_penalty: float = 100.0,
                 engine: str = "auto", render_mode: str | None = None) -> None:
        super().__init__()
        if plant not in ("pfl", "lqr", "kinematic"):
            raise InputError(f"plant = {plant!r}: allowed 'pfl', 'lqr', 'kinematic'")
        self.plant_kind = plant
        self.robot = robot or WIPParams.segway_rmp200()
        self.camera = camera or CameraParams.for_robot(self.robot)
        self.task = task or AnnulusTask()
        if self.task.servo.beta_s >= self.camera.half_fov_h:
            raise InputError(f"task.servo.beta_s = {self.task.servo.beta_s:.4f} rad: must be "
                             f"below the camera's half field of view "
                             f"{self.camera.half_fov_h:.4f} rad")
        self.action_dt = check_positive("action_dt", action_dt)
        check_multiple("action_dt", self.action_dt, dt)
        self.max_episode_steps = check_steps(max_episode_steps)
        self.randomize_start = bool(randomize_start)
        self.start_jitter = tuple(float(x) for x in start_jitter)
        self.v_max = check_positive("v_max", v_max)
        self.omega_max = check_positive("omega_max", omega_max)
        self.goal_tolerance = tuple(float(x) for x in goal_tolerance)
        self.rest_tolerance = tuple(float(x) for x in rest_tolerance)
        self.reward_weights = tuple(float(x) for x in reward_weights)
        self.goal_bonus, self.failure_penalty = float(goal_bonus), float(failure_penalty)
        self._init_render(render_mode, self.action_dt)

        self.action_space = spaces.Box(np.array([-self.v_max, -self.omega_max], np.float32),
                                       np.array([self.v_max, self.omega_max], np.float32),
                                       dtype=np.float32)
        (h0, h1), (n0, n1) = self.camera.h_limits, self.camera.n_limits
        npt = 5
        low = np.concatenate([np.full(npt, min(h0, 0.0)), np.full(npt, min(n0, 0.0)),
                              np.zeros(npt), [0.0]])
        high = np.concatenate([np.full(npt, max(h1, 0.0)), np.full(npt, max(n1, 0.0)),
                               np.ones(npt), [100.0]])
        self._obs_low, self._obs_high = low, high
        self.observation_space = spaces.Box(low.astype(np.float32), high.astype(np.float32),
                                            dtype=np.float32)

        # the plant and the balance controller of the one assembly (as ``wipservo run``
        # builds them, annulus.annulus_parts); the agent takes the servo's place
        parts = annulus_parts(plant, self.robot, self.camera, self.task,
                              SimConfig(dt=dt, control_dt=control_dt,
                                        frame_dt=self.action_dt))
        self.config = parts["config"].replace(
            duration=(self.max_episode_steps + 1) * self.action_dt,
            record_every=max(1, int(round(self.action_dt / dt)) // 2))
        self._n_sub = self.config.frame_every
        self._plant = parts["plant"]
        self._ctrl = parts["controller"]
        self._engine_choice = engine
        self._task_now = self.task
        self._loop = self._make_loop(self.task)
        self._loop.reset(start_state(self.task), 0)
        self._steps = 0
        self._last: tuple[ServoMeasurement, dict[str, float]] | None = None

    def _make_loop(self, task: AnnulusTask) -> EnvLoop:
        # the agent is the visual loop's servo (lockstep.agent_servo); the switched
        # controller only gives the packer a valid component
        source = VisualServoSource(SwitchedServoController(task.servo), self.camera,
                                   task.landmark, self.robot, **task.source_options())
        return _loop.build(self._plant, self._ctrl, source, self.config, None, "servo",
                           self._engine_choice)

    def _meta(self) -> dict[str, Any]:
        return {"scenario": "gym_servo", "plant_kind": self.plant_kind,
                "task": self._task_now.to_dict(), "camera": self.camera.to_dict()}

    def _render_params(self) -> WIPParams:
        return self.robot

    def _render_mount(self) -> float | None:
        return self.camera.mount_height

    def _observe(self) -> tuple[np.ndarray, dict[str, Any]]:
        # the frame the loop takes at this instant (on a copy of the episode state: the
        # same noise draw, one image for the agent and the loop)
        meas, finfo = frame_measurement(self._loop.Xc, self._loop.t)
        self._last = (meas, finfo)
        vis = np.asarray(meas.visible, dtype=bool)
        h = np.where(vis, meas.h, 0.0)
        n = np.where(vis, meas.n, 0.0)
        raw = np.concatenate([h, n, vis.astype(float), [meas.r]])
        raw = np.nan_to_num(raw, nan=0.0, posinf=0.0, neginf=0.0)
        obs = np.clip(raw, self._obs_low, self._obs_high).astype(np.float32)
        info = {"t": self._loop.t, "status": self._loop.status,
                "message": self._loop.message,
                "e_r": finfo["r_true"] - self.task.servo.r_star,
                "e_theta": finfo["theta_err_true"], "beta": finfo["beta_true"],
                "measurement": meas}
        return obs, info

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode; ``options={"task": AnnulusTask}`` replaces the start pose and
        scene of this episode (no randomization then)."""
        super().reset(seed=seed)
        self._was_reset = True
        task = draw_servo_task(self, self.np_random, options)
        if _scene(task) != _scene(self._task_now):
            self._loop = self._make_loop(task)
        self._task_now = task
        # the camera noise stream follows the env's seed
        self._loop.reset(start_state(task), self._sim_seed())
        self._steps = 0
        return self._observe()

    def step(self, action: Any) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        """Hold (v_d, omega_d) for one frame; returns (obs, reward, terminated, truncated,
        info)."""
        self._require_reset()
        a = np.asarray(action, dtype=float).reshape(-1)
        if a.shape != (2,) or not np.all(np.isfinite(a)):
            raise InputError(f"action: expected 2 finite values [v_d, omega_d], got {action!r}")
        v_d = float(np.clip(a[0], -self.v_max, self.v_max))
        omega_d = float(np.clip(a[1], -self.omega_max, self.omega_max))
        status = self._advance((v_d, omega_d))
        obs, info = self._observe()
        e_r, e_th, beta = info["e_r"], info["e_theta"], info["beta"]
        tr, tt, tb = self.goal_tolerance
        s = self._loop.X[lay.X_S:lay.X_S + 9]
        at_rest = abs(s[S_V]) < self.rest_tolerance[0] and abs(s[S_OMEGA]) < \
            self.rest_tolerance[1]
        if status is None and abs(e_r) < tr and abs(e_th) < tt and abs(beta) < tb and at_rest:
            # end the run as the simulator would (final record, status, message)
            status = self._loop.end("done", f"goal reached at t = {self.t:.2f} s, at rest")
            info["status"], info["message"] = self._loop.status, self._loop.message
        terminated = status in ("done",) + END_FAIL
        truncated = not terminated and (self._steps >= self.max_episode_steps
                                        or status is not None)
        if truncated and self._loop.status is None:  # the goal was not reached in time
            self._loop.end("timeout", f"episode truncated after {self._steps} actions")
        w_r, w_t, w_b = self.reward_weights
        cost = w_r * e_r * e_r + w_t * e_th * e_th + w_b * beta * beta
        reward = -self.action_dt * (cost if math.isfinite(cost) else 0.0)
        if status == "done":
            reward += self.goal_bonus
        elif status in END_FAIL:
            reward -= self.failure_penalty
        return obs, float(reward), bool(terminated), bool(truncated), info

    def expert_policy(self) -> Callable[[np.ndarray, dict[str, Any]], np.ndarray]:
        """The paper's switched controller as a policy ``(obs, info) -> action``.

        It reads ``info["measurement"]`` (image, range, triangulated angular error), so it
        is a baseline and a demonstrator, not an image-only policy. Create one per
        episode (it holds the controller's mode).
        """
        task = self._task_now
        h_goal, z_goal = goal_image(task, self.camera, self.robot)
        servo = SwitchedServoController(task.servo, h_goal=h_goal[[1, 2]],
                                        goal_depths=z_goal[[1, 2]],
                                        focal_px=self.camera.focal_px)
        servo.reset()

        def policy(obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
            meas: ServoMeasurement = info["measurement"]
            if not (bool(meas.visible[0]) and math.isfinite(meas.beta)
                    and math.isfinite(meas.theta_err)):
                return np.zeros(2, dtype=np.float32)
            out = servo(meas)
            return np.array([out.v_d, out.omega_d], dtype=np.float32)

        return policy
