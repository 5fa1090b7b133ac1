"""Gymnasium environments on :class:`wipservo.sim.Simulator`.

Both environments step the same multi-rate closed loop as every other run (RK4 plant at
``dt``, zero-order hold between updates), so what an agent learns transfers to
:func:`wipservo.sim.simulate` runs unchanged, and :meth:`result` returns the episode as a
:class:`~wipservo.sim.SimResult` (plots, ``.npz``, :func:`wipservo.viz.animate.animate_run`).

:class:`WIPBalanceEnv`
    The agent is the balance controller: it sets the wheel torques.
:class:`WIPServoEnv`
    The agent is the servo controller: it sets (v_d, omega_d) from the landmark image
    and range, and a built-in balance controller keeps the robot upright.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ..control.lqr import LQRController
from ..control.pfl import PFLController
from ..control.servo import ServoMeasurement, ServoOutput, SwitchedServoController
from ..dynamics.state import N_STATE, S_OMEGA, S_RHO, S_RHODOT, S_THL, S_THR, S_V
from ..experiments.annulus import AnnulusTask, goal_image, start_state
from ..params import CameraParams, WIPParams
from ..sim import (
    ConstantReference,
    SimConfig,
    SimResult,
    Simulator,
    UnicyclePlant,
    VisualServoSource,
    WIPPlant,
)

__all__ = ["WIPBalanceEnv", "WIPServoEnv", "BALANCE_OBS_NAMES", "servo_obs_names",
           "state_from_observation"]

#: Observation layout of :class:`WIPBalanceEnv`.
BALANCE_OBS_NAMES = ("rho", "rhodot", "v", "omega", "v_err", "omega_err")
#: Observation bounds of :class:`WIPBalanceEnv` (|value| <=; values are clipped to them):
#: rad, rad/s, m/s, rad/s, m/s, rad/s.
BALANCE_OBS_HIGH = np.array([math.pi, 50.0, 20.0, 50.0, 40.0, 100.0])

_END_FAIL = ("fell", "diverged", "lost_landmark", "off_goal", "wheel_lift", "wheel_slip")


def state_from_observation(obs: np.ndarray) -> tuple[np.ndarray, float, float]:
    """A 9-state and the command behind a :class:`WIPBalanceEnv` observation.

    Lets any balance controller of the controller protocol act as a policy::

        s, v_d, w_d = state_from_observation(obs)
        tau_l, tau_r = controller(t, s, v_d, w_d)[:2]

    Parameters
    ----------
    obs : ndarray, shape (6,)
        ``[rho, rhodot, v, omega, v_d - v, omega_d - omega]``.

    Returns
    -------
    state : ndarray, shape (9,)
        ``[0, 0, 0, rho, v, omega, rhodot, 0, 0]``: the pose and wheel angles are not
        observed (use controllers that need only rates and pitch, e.g. the PFL or the LQR
        with ``reference="velocity"``).
    v_d, omega_d : float
        The velocity command.
    """
    o = np.asarray(obs, dtype=float)
    if o.shape != (len(BALANCE_OBS_NAMES),):
        raise ValueError(f"obs: expected shape ({len(BALANCE_OBS_NAMES)},), got {o.shape}")
    s = np.zeros(N_STATE)
    s[S_RHO], s[S_RHODOT], s[S_V], s[S_OMEGA] = o[0], o[1], o[2], o[3]
    return s, float(o[4] + o[2]), float(o[5] + o[3])


def servo_obs_names(n_points: int = 5) -> tuple[str, ...]:
    """Observation layout of :class:`WIPServoEnv`: ``h0..``, ``n0..``, ``vis0..``, ``r``."""
    return (tuple(f"h{i}" for i in range(n_points)) + tuple(f"n{i}" for i in range(n_points))
            + tuple(f"vis{i}" for i in range(n_points)) + ("r",))


def _check_positive(name: str, value: Any) -> float:
    x = float(value)
    if not (x > 0 and math.isfinite(x)):
        raise ValueError(f"{name} = {value!r}: must be a positive finite number")
    return x


def _check_multiple(name: str, value: float, dt: float) -> None:
    """An action interval must be a whole number of plant steps (it is held over them)."""
    ratio = value / dt
    if abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio) or round(ratio) < 1:
        raise ValueError(f"{name} = {value!r}: must be a positive integer multiple of "
                         f"dt = {dt!r}")


def _check_steps(value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"max_episode_steps = {value!r}: must be an integer >= 1")
    return int(value)


class _SimEnv(gym.Env):  # type: ignore[misc]
    """Shared stepping, rendering and record access."""

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 50}

    _sim: Simulator
    _n_sub: int
    _steps: int
    max_episode_steps: int
    _render_fig: Any = None

    def _init_render(self, render_mode: str | None, action_dt: float) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode = {render_mode!r}: allowed None or "
                             f"{', '.join(self.metadata['render_modes'])}")
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": max(1, int(round(1.0 / action_dt)))}
        self._render_fig = None

    def _sim_seed(self) -> int:
        return int(self.np_random.integers(0, 2**31 - 1))

    def _require_reset(self) -> None:
        if not getattr(self, "_was_reset", False):
            raise RuntimeError(f"{type(self).__name__}.step() called before reset()")

    def _advance(self) -> str | None:
        """Run one action interval (``_n_sub`` plant steps); the end status or None."""
        step = self._sim.step
        status = None
        for _ in range(self._n_sub):
            status = step()
            if status is not None:
                break
        self._steps += 1
        return status

    @property
    def t(self) -> float:
        """Simulation time of the current state [s]."""
        return self._sim.t

    @property
    def state(self) -> np.ndarray:
        """A copy of the true 9-state ``[x, y, psi, rho, v, omega, rhodot, th_l, th_r]``."""
        return self._sim.state

    def result(self) -> SimResult:
        """The episode so far as a :class:`~wipservo.sim.SimResult` (status ``running``
        until it ends)."""
        return self._sim.result()

    # ----------------------------------------------------------------- rendering
    def render(self) -> np.ndarray | None:  # type: ignore[override]
        """With ``render_mode="rgb_array"``: an (H, W, 3) uint8 side view of the robot."""
        if self.render_mode is None:
            gym.logger.warn("render() called without render_mode; pass "
                            "render_mode='rgb_array' to the constructor")
            return None
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        from ..viz.animate import RobotSideView

        p = self._render_params()
        if self._render_fig is None:
            fig = Figure(figsize=(4.0, 3.2), dpi=80)
            FigureCanvasAgg(fig)
            ax = fig.add_subplot(1, 1, 1)
            side = RobotSideView(ax, p.wheel_radius, p.body_height, self._render_mount(),
                                 p.com_height, window=0.9 * (p.wheel_radius + p.body_height))
            text = ax.set_title("", fontsize=9, family="monospace")
            fig.subplots_adjust(left=0.16, right=0.97, top=0.88, bottom=0.12)
            self._render_fig = (fig, side, text)
        fig, side, text = self._render_fig
        s = self._sim.state
        wheel = 0.5 * float(s[S_THL] + s[S_THR])
        side.update(p.wheel_radius * wheel, float(s[S_RHO]), wheel)
        text.set_text(f"t = {self._sim.t:6.2f} s  rho = {s[S_RHO]:+.3f}  v = {s[S_V]:+.2f}")
        fig.canvas.draw()
        return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()

    def _render_params(self) -> WIPParams:
        raise NotImplementedError

    def _render_mount(self) -> float | None:
        return None

    def close(self) -> None:
        """Release the render figure (safe to call more than once)."""
        self._render_fig = None


# =========================================================================== balance
class WIPBalanceEnv(_SimEnv):
    """Balance the WIP with the wheel torques (the agent is the balance controller).

    Parameters
    ----------
    params : WIPParams, optional
        Robot; default :meth:`WIPParams.segway_rmp200`.
    action_dt : float
        Time an action is held (zero-order hold) [s]; an integer multiple of ``dt``.
        Default 0.01 s (10 plant steps).
    dt : float
        Plant RK4 step [s].
    max_episode_steps : int
        Episodes are truncated after this many actions (default 500: 5 s).
    rho0_max : float
        Initial pitch drawn uniformly from [-rho0_max, rho0_max] with the environment's
        ``np_random`` (seeded by ``reset(seed=...)``); the robot starts at rest.
    command : (float, float) or "random"
        Velocity command (v_d [m/s], omega_d [rad/s]) of every episode, or ``"random"``:
        drawn per episode uniformly from ``[-v, v] x [-w, w]``, ``(v, w) = command_range``.
    command_range : (float, float)
        Range of the random command.
    fall_limit : float
        |rho| beyond which the episode terminates (status ``fell``) [rad].
    reward_weights : (float, float, float, float)
        ``(w_rho, w_v, w_omega, w_tau)`` of the cost (see Notes).
    alive_bonus : float
        Reward for every step that does not terminate (so that falling early never pays).
    normalized_actions : bool
        ``False`` (default): actions are torques in N m, ``Box(-limit, limit)``. ``True``:
        ``Box(-1, 1)`` scaled by ``params.torque_limit``.
    obs_dtype : numpy dtype
        ``np.float32`` (default) or ``np.float64``.
    render_mode : {None, "rgb_array"}
        ``"rgb_array"``: :meth:`render` returns an image of the side view.

    Notes
    -----
    **Observation** (``BALANCE_OBS_NAMES``): ``[rho, rhodot, v, omega, v_d - v,
    omega_d - omega]`` in rad, rad/s, m/s, rad/s, m/s, rad/s, the true state after the
    action interval, clipped to ``+-BALANCE_OBS_HIGH`` (non-finite values, only after a
    divergence, become 0).

    **Action**: ``[tau_l, tau_r]``. Values outside the action space are clipped to it,
    i.e. to the motor limit ``params.torque_limit``, which is also the plant's own
    saturation; a non-finite action raises ``ValueError``.

    **Reward** per step, with ``tau`` the applied (clipped) torques::

        r = alive_bonus * (not terminated)
            - (w_rho rho^2 + w_v (v - v_d)^2 + w_omega (omega - omega_d)^2 + w_tau |tau|^2)

    evaluated at the end of the interval; default weights (1, 0.1, 0.1, 1e-4).

    **Termination**: the simulator's status ``fell`` (|rho| > ``fall_limit``) or
    ``diverged``. **Truncation**: after ``max_episode_steps`` actions.

    ``info`` holds ``t``, ``status`` (``None`` while running), ``message``, ``v_d``,
    ``omega_d`` and ``tau`` (the applied torques).

    ``reset(options=...)`` accepts ``{"rho0": float}``, ``{"state": 9 floats}`` (a full
    initial state) and ``{"command": (v_d, omega_d)}``; :meth:`set_command` changes the
    command during an episode (from the next action on).
    """

    def __init__(self, params: WIPParams | None = None, *, action_dt: float = 0.01,
                 dt: float = 1e-3, max_episode_steps: int = 500, rho0_max: float = 0.1,
                 command: tuple[float, float] | str = (0.0, 0.0),
                 command_range: tuple[float, float] = (0.5, 0.5), fall_limit: float = 0.6,
                 reward_weights: tuple[float, float, float, float] = (1.0, 0.1, 0.1, 1e-4),
                 alive_bonus: float = 1.0, normalized_actions: bool = False,
                 obs_dtype: Any = np.float32, render_mode: str | None = None) -> None:
        super().__init__()
        self.params = params or WIPParams.segway_rmp200()
        self.action_dt = _check_positive("action_dt", action_dt)
        _check_multiple("action_dt", self.action_dt, dt)
        self.max_episode_steps = _check_steps(max_episode_steps)
        self.rho0_max = float(rho0_max)
        if not (0.0 <= self.rho0_max < fall_limit):
            raise ValueError(f"rho0_max = {rho0_max!r}: must be in [0, fall_limit)")
        if isinstance(command, str):
            if command != "random":
                raise ValueError(f"command = {command!r}: a pair (v_d, omega_d) or 'random'")
            self.command: tuple[float, float] | str = command
        else:
            v, w = command
            self.command = (float(v), float(w))
        self.command_range = (float(command_range[0]), float(command_range[1]))
        w = tuple(float(x) for x in reward_weights)
        if len(w) != 4 or any(not (x >= 0 and math.isfinite(x)) for x in w):
            raise ValueError(f"reward_weights = {reward_weights!r}: four finite values >= 0")
        self.reward_weights = w
        self.alive_bonus = float(alive_bonus)
        self.normalized_actions = bool(normalized_actions)
        self.obs_dtype = np.dtype(obs_dtype)
        if self.obs_dtype not in (np.float32, np.float64):
            raise ValueError(f"obs_dtype = {obs_dtype!r}: float32 or float64")
        self._init_render(render_mode, self.action_dt)

        lim = float(self.params.torque_limit)
        self.torque_limit = lim
        a_high = 1.0 if self.normalized_actions else lim
        self.action_space = spaces.Box(-a_high, a_high, shape=(2,), dtype=np.float32)
        high = BALANCE_OBS_HIGH.astype(self.obs_dtype)
        self.observation_space = spaces.Box(-high, high, dtype=self.obs_dtype)

        self.config = SimConfig(dt=dt, control_dt=self.action_dt, frame_dt=self.action_dt,
                                duration=(self.max_episode_steps + 1) * self.action_dt,
                                fall_limit=fall_limit, record_every=1)
        self._n_sub = self.config.control_every
        self._tau = np.zeros(2)
        self._reference = ConstantReference()
        self._sim = Simulator(WIPPlant(self.params), self._controller, self._reference,
                              self.config, meta={"scenario": "gym_balance", "plant_kind": "gym"})
        self._sim.reset()
        self._steps = 0

    def _controller(self, t: float, state: np.ndarray, v_d: float, omega_d: float
                    ) -> tuple[float, float]:
        return float(self._tau[0]), float(self._tau[1])

    def _render_params(self) -> WIPParams:
        return self.params

    def set_command(self, v_d: float, omega_d: float) -> None:
        """Change the velocity command; it takes effect with the next action."""
        self._reference.v_d, self._reference.omega_d = float(v_d), float(omega_d)

    def _obs(self) -> np.ndarray:
        s = self._sim.state
        ref = self._reference
        raw = np.array([s[S_RHO], s[S_RHODOT], s[S_V], s[S_OMEGA], ref.v_d - s[S_V],
                        ref.omega_d - s[S_OMEGA]])
        raw = np.nan_to_num(raw, nan=0.0, posinf=0.0, neginf=0.0)
        return np.clip(raw, -BALANCE_OBS_HIGH, BALANCE_OBS_HIGH).astype(self.obs_dtype)

    def _info(self) -> dict[str, Any]:
        return {"t": self._sim.t, "status": self._sim.status, "message": self._sim.message,
                "v_d": self._reference.v_d, "omega_d": self._reference.omega_d,
                "tau": self._tau.copy()}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode (see the class notes for ``options``)."""
        super().reset(seed=seed)
        self._was_reset = True
        opts = dict(options or {})
        unknown = set(opts) - {"rho0", "state", "command"}
        if unknown:
            raise ValueError(f"options: unknown keys {sorted(unknown)}; allowed "
                             "'rho0', 'state', 'command'")
        if "command" in opts:
            v, w = opts["command"]
        elif self.command == "random":
            v = self.np_random.uniform(-self.command_range[0], self.command_range[0])
            w = self.np_random.uniform(-self.command_range[1], self.command_range[1])
        else:
            v, w = self.command  # type: ignore[misc]
        self.set_command(v, w)
        s0 = np.zeros(N_STATE)
        if "state" in opts:
            s0 = np.array(opts["state"], dtype=float)
        elif "rho0" in opts:
            s0[S_RHO] = float(opts["rho0"])
        else:
            s0[S_RHO] = self.np_random.uniform(-self.rho0_max, self.rho0_max)
        self._tau[:] = 0.0
        # the run's own generator (sensor models, perturbations) follows the env's seed
        self._sim.config = self.config.replace(seed=self._sim_seed())
        self._sim.reset(s0)
        self._steps = 0
        return self._obs(), self._info()

    def step(self, action: Any) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        """Hold the torques for ``action_dt``; returns (obs, reward, terminated, truncated,
        info)."""
        self._require_reset()
        a = np.asarray(action, dtype=float).reshape(-1)
        if a.shape != (2,) or not np.all(np.isfinite(a)):
            raise ValueError(f"action: expected 2 finite torques [tau_l, tau_r], got {action!r}")
        if self.normalized_actions:
            a = np.clip(a, -1.0, 1.0) * self.torque_limit
        self._tau[:] = np.clip(a, -self.torque_limit, self.torque_limit)
        status = self._advance()
        terminated = status in ("fell", "diverged", "wheel_lift", "wheel_slip")
        truncated = not terminated and (self._steps >= self.max_episode_steps
                                        or status is not None)
        if truncated and self._sim.status is None:  # close the record like a finished run
            self._sim.end("completed", f"episode truncated after {self._steps} actions")
        obs = self._obs()
        w_rho, w_v, w_w, w_tau = self.reward_weights
        cost = (w_rho * float(obs[0]) ** 2 + w_v * float(obs[4]) ** 2
                + w_w * float(obs[5]) ** 2 + w_tau * float(self._tau @ self._tau))
        reward = (0.0 if terminated else self.alive_bonus) - cost
        return obs, float(reward), bool(terminated), bool(truncated), self._info()


# =========================================================================== servo
class _CommandServo:
    """Servo-protocol object that returns the agent's command."""

    def __init__(self) -> None:
        self.v_d = 0.0
        self.omega_d = 0.0

    def reset(self) -> None:
        """Nothing to reset."""

    def __call__(self, meas: ServoMeasurement) -> ServoOutput:
        return ServoOutput(self.v_d, self.omega_d, "AGENT", {})


class WIPServoEnv(_SimEnv):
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
                 render_mode: str | None = None) -> None:
        super().__init__()
        if plant not in ("pfl", "lqr", "kinematic"):
            raise ValueError(f"plant = {plant!r}: allowed 'pfl', 'lqr', 'kinematic'")
        self.plant_kind = plant
        self.robot = robot or WIPParams.segway_rmp200()
        self.camera = camera or CameraParams.for_robot(self.robot)
        self.task = task or AnnulusTask()
        if self.task.servo.beta_s >= self.camera.half_fov_h:
            raise ValueError(f"task.servo.beta_s = {self.task.servo.beta_s:.4f} rad: must be "
                             f"below the camera's half field of view "
                             f"{self.camera.half_fov_h:.4f} rad")
        self.action_dt = _check_positive("action_dt", action_dt)
        _check_multiple("action_dt", self.action_dt, dt)
        self.max_episode_steps = _check_steps(max_episode_steps)
        self.randomize_start = bool(randomize_start)
        self.start_jitter = tuple(float(x) for x in start_jitter)
        self.v_max = _check_positive("v_max", v_max)
        self.omega_max = _check_positive("omega_max", omega_max)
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

        self.config = SimConfig(dt=dt, control_dt=control_dt, frame_dt=self.action_dt,
                                duration=(self.max_episode_steps + 1) * self.action_dt,
                                record_every=max(1, int(round(self.action_dt / dt)) // 2))
        self._n_sub = self.config.frame_every
        self._servo = _CommandServo()
        self._source = VisualServoSource(
            self._servo, self.camera, self.task.landmark, self.robot,
            **self.task.source_options())
        if plant == "kinematic":
            plant_obj: Any = UnicyclePlant(self.robot.wheel_radius, self.robot.track_width)
            ctrl = None
        elif plant == "pfl":
            plant_obj, ctrl = WIPPlant(self.robot), PFLController(self.robot)
        else:
            plant_obj = WIPPlant(self.robot)
            ctrl = LQRController(self.robot, dt=self.config.control_dt)
        self._plant = plant_obj
        self._ctrl = ctrl
        self._task_now = self.task
        self._sim = self._make_sim(self.task)
        self._sim.reset(start_state(self.task))
        self._steps = 0
        self._last: tuple[ServoMeasurement, dict[str, float]] | None = None

    def _make_sim(self, task: AnnulusTask) -> Simulator:
        meta = {"scenario": "gym_servo", "plant_kind": self.plant_kind,
                "task": task.to_dict(), "camera": self.camera.to_dict()}
        return Simulator(self._plant, self._ctrl, self._source, self.config, meta=meta)

    def _render_params(self) -> WIPParams:
        return self.robot

    def _render_mount(self) -> float | None:
        return self.camera.mount_height

    def _observe(self) -> tuple[np.ndarray, dict[str, Any]]:
        # the frame the loop takes at this instant (computed on a copy of the episode
        # state: the same noise draw, one image for the agent and the loop)
        meas, finfo = self._sim.observe_frame()
        self._last = (meas, finfo)
        vis = np.asarray(meas.visible, dtype=bool)
        h = np.where(vis, meas.h, 0.0)
        n = np.where(vis, meas.n, 0.0)
        raw = np.concatenate([h, n, vis.astype(float), [meas.r]])
        raw = np.nan_to_num(raw, nan=0.0, posinf=0.0, neginf=0.0)
        obs = np.clip(raw, self._obs_low, self._obs_high).astype(np.float32)
        info = {"t": self._sim.t, "status": self._sim.status, "message": self._sim.message,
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
        opts = dict(options or {})
        unknown = set(opts) - {"task"}
        if unknown:
            raise ValueError(f"options: unknown keys {sorted(unknown)}; allowed 'task'")
        task = opts.get("task", self.task)
        if "task" not in opts and self.randomize_start:
            jr, jt, jb = self.start_jitter
            u = self.np_random.uniform(-1.0, 1.0, size=3)
            task = task.replace(r0=max(0.5, task.r0 + jr * u[0]), theta0=task.theta0 + jt * u[1],
                                beta0=float(np.clip(task.beta0 + jb * u[2], -math.pi,
                                                    math.pi)))
        if task.landmark != self._task_now.landmark:
            self._source = VisualServoSource(
                self._servo, self.camera, task.landmark, self.robot, **task.source_options())
        self._task_now = task
        self._sim = self._make_sim(task)
        # the camera noise stream follows the env's seed
        self._sim.config = self.config.replace(seed=self._sim_seed())
        self._servo.v_d = self._servo.omega_d = 0.0
        self._sim.reset(start_state(task))
        self._steps = 0
        return self._observe()

    def step(self, action: Any) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        """Hold (v_d, omega_d) for one frame; returns (obs, reward, terminated, truncated,
        info)."""
        self._require_reset()
        a = np.asarray(action, dtype=float).reshape(-1)
        if a.shape != (2,) or not np.all(np.isfinite(a)):
            raise ValueError(f"action: expected 2 finite values [v_d, omega_d], got {action!r}")
        self._servo.v_d = float(np.clip(a[0], -self.v_max, self.v_max))
        self._servo.omega_d = float(np.clip(a[1], -self.omega_max, self.omega_max))
        status = self._advance()
        obs, info = self._observe()
        e_r, e_th, beta = info["e_r"], info["e_theta"], info["beta"]
        tr, tt, tb = self.goal_tolerance
        s = self._sim.state
        at_rest = abs(s[S_V]) < self.rest_tolerance[0] and abs(s[S_OMEGA]) < \
            self.rest_tolerance[1]
        if status is None and abs(e_r) < tr and abs(e_th) < tt and abs(beta) < tb and at_rest:
            # end the run as the simulator would (final record, status, message)
            status = self._sim.end("done", f"goal reached at t = {self.t:.2f} s, at rest")
            info["status"], info["message"] = self._sim.status, self._sim.message
        terminated = status in ("done",) + _END_FAIL
        truncated = not terminated and (self._steps >= self.max_episode_steps
                                        or status is not None)
        if truncated and self._sim.status is None:  # the goal was not reached in time
            self._sim.end("timeout", f"episode truncated after {self._steps} actions")
        w_r, w_t, w_b = self.reward_weights
        cost = w_r * e_r**2 + w_t * e_th**2 + w_b * beta**2
        reward = -self.action_dt * (cost if math.isfinite(cost) else 0.0)
        if status == "done":
            reward += self.goal_bonus
        elif status in _END_FAIL:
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
