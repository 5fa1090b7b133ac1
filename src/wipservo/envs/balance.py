"""``WIPBalance-v0``: the agent is the balance controller (wheel torques in, the measured
pitch and velocity errors out), on the compiled or the interpreted tick."""

from __future__ import annotations

import math
from typing import Any, SupportsFloat

import numpy as np
from gymnasium import spaces

from ..control.pfl import PFLController
from ..dynamics.state import N_STATE, S_OMEGA, S_RHO, S_RHODOT, S_V
from ..errors import InputError
from ..experiments.world import default_world, make_world_plant, sensors_of, world_objects
from ..params import WIPParams
from ..sim import ConstantReference, SensorNoise, SimConfig, SimResult
from . import _loop
from ._base import SimEnv, check_multiple, check_positive, check_steps

__all__ = ["WIPBalanceEnv", "BALANCE_OBS_NAMES", "BALANCE_OBS_HIGH", "state_from_observation",
           "balance_sensors", "draw_balance_reset", "BALANCE_FAIL"]

#: Observation layout of :class:`WIPBalanceEnv`.
BALANCE_OBS_NAMES = ("rho", "rhodot", "v", "omega", "v_err", "omega_err")
#: Observation bounds of :class:`WIPBalanceEnv` (|value| <=; values are clipped to them):
#: rad, rad/s, m/s, rad/s, m/s, rad/s.
BALANCE_OBS_HIGH = np.array([math.pi, 50.0, 20.0, 50.0, 40.0, 100.0])
_HIGH = tuple(float(h) for h in BALANCE_OBS_HIGH)
#: The statuses that terminate a balance episode.
BALANCE_FAIL = ("fell", "diverged", "wheel_lift", "wheel_slip")
#: Measured-state indices of the observation's first four entries.
OBS_STATE_INDEX = (S_RHO, S_RHODOT, S_V, S_OMEGA)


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
        raise InputError(f"obs: expected shape ({len(BALANCE_OBS_NAMES)},), got {o.shape}")
    s = np.zeros(N_STATE)
    s[S_RHO], s[S_RHODOT], s[S_V], s[S_OMEGA] = o[0], o[1], o[2], o[3]
    return s, float(o[4] + o[2]), float(o[5] + o[3])


def balance_sensors(params: WIPParams, sensors: Any) -> Any:
    """The sensor model of a balance environment: ``None`` (ideal), a
    :class:`~wipservo.sim.SensorNoise` (the robot's :class:`~wipservo.sim.NoisySensors`)
    or a sensor object."""
    if isinstance(sensors, SensorNoise):  # the [sensors] table's objects (one assembly)
        return sensors_of(params, world_objects({"sensors": sensors.to_dict()}))
    return sensors


def draw_balance_reset(env: Any, rng: np.random.Generator, options: dict[str, Any] | None
                       ) -> tuple[np.ndarray, float, float, int]:
    """The initial state, command and run seed of an episode, drawn from ``rng`` in the
    order :meth:`WIPBalanceEnv.reset` draws them (the vector environment's lanes draw
    the same)."""
    opts = dict(options or {})
    unknown = set(opts) - {"rho0", "state", "command"}
    if unknown:
        raise InputError(f"options: unknown keys {sorted(unknown)}; allowed "
                         "'rho0', 'state', 'command'")
    if "command" in opts:
        v, w = opts["command"]
    elif env.command == "random":
        v = rng.uniform(-env.command_range[0], env.command_range[0])
        w = rng.uniform(-env.command_range[1], env.command_range[1])
    else:
        v, w = env.command
    s0 = np.zeros(N_STATE)
    if "state" in opts:
        s0 = np.array(opts["state"], dtype=float)
    elif "rho0" in opts:
        s0[S_RHO] = float(opts["rho0"])
    else:
        s0[S_RHO] = rng.uniform(-env.rho0_max, env.rho0_max)
    seed = int(rng.integers(0, 2**31 - 1))
    return s0, float(v), float(w), seed


class WIPBalanceEnv(SimEnv):
    """Balance the WIP with the wheel torques (the agent is the balance controller).

    Parameters
    ----------
    params : WIPParams, optional
        Robot; default :meth:`WIPParams.segway_rmp200`.
    action_dt : float
        Time an action is held (zero-order hold) [s]; an integer multiple of ``dt``. It
        is the loop's control period (the sensors measure once per action). Default
        0.01 s (10 plant steps).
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
    sensors : SensorNoise or sensor object, optional
        The loop's sensors, which the observation comes from: ideal by default (the
        measurement equals the plant state), a :class:`~wipservo.sim.SensorNoise`
        (gyro noise and bias, integrated pitch, encoders, odometry noise; seeded by the
        environment's seed) or a :class:`~wipservo.sim.NoisySensors`.
    observe_true_state : bool
        ``True``: observe the plant's true state instead of the measurement (a baseline
        for RL only: no controller of the project reads the true state). Default False.
    engine : {"auto", "compiled", "python"}
        The tick the environment steps: compiled by numba (about 100x faster) or
        interpreted; both give the same bits. ``"auto"``: compiled when every component
        has a compiled form.
    render_mode : {None, "rgb_array"}
        ``"rgb_array"``: :meth:`render` returns an image of the side view.

    Notes
    -----
    **Observation** (``BALANCE_OBS_NAMES``): ``[rho, rhodot, v, omega, v_d - v,
    omega_d - omega]`` in rad, rad/s, m/s, rad/s, m/s, rad/s: the *measured* state the
    loop's sensors take at the end of the action interval (what a balance controller in
    the loop sees), clipped to ``+-BALANCE_OBS_HIGH`` (non-finite values, only after a
    divergence, become 0).

    **Action**: ``[tau_l, tau_r]``. Values outside the action space are clipped to it,
    i.e. to the motor limit ``params.torque_limit``, which is also the plant's own
    saturation; a non-finite action raises ``ValueError``.

    **Reward** per step, with ``tau`` the applied (clipped) torques and the observed
    values::

        r = alive_bonus * (not terminated)
            - (w_rho rho^2 + w_v (v - v_d)^2 + w_omega (omega - omega_d)^2 + w_tau |tau|^2)

    evaluated at the end of the interval; default weights (1, 0.1, 0.1, 1e-4).

    **Termination**: the loop's status ``fell`` (true |rho| > ``fall_limit``),
    ``diverged``, ``wheel_lift`` or ``wheel_slip``. **Truncation**: after
    ``max_episode_steps`` actions.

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
                 obs_dtype: Any = np.float32, sensors: Any = None,
                 observe_true_state: bool = False, engine: str = "auto",
                 render_mode: str | None = None) -> None:
        super().__init__()
        self.params = params or WIPParams.segway_rmp200()
        self.action_dt = check_positive("action_dt", action_dt)
        check_multiple("action_dt", self.action_dt, dt)
        self.max_episode_steps = check_steps(max_episode_steps)
        self.rho0_max = float(rho0_max)
        if not (0.0 <= self.rho0_max < fall_limit):
            raise InputError(f"rho0_max = {rho0_max!r}: must be in [0, fall_limit)")
        if isinstance(command, str):
            if command != "random":
                raise InputError(f"command = {command!r}: a pair (v_d, omega_d) or 'random'")
            self.command: tuple[float, float] | str = command
        else:
            v, w = command
            self.command = (float(v), float(w))
        self.command_range = (float(command_range[0]), float(command_range[1]))
        wts = tuple(float(x) for x in reward_weights)
        if len(wts) != 4 or any(not (x >= 0 and math.isfinite(x)) for x in wts):
            raise InputError(f"reward_weights = {reward_weights!r}: four finite values >= 0")
        self.reward_weights = wts
        self.alive_bonus = float(alive_bonus)
        self.normalized_actions = bool(normalized_actions)
        self.obs_dtype = np.dtype(obs_dtype)
        if self.obs_dtype not in (np.float32, np.float64):
            raise InputError(f"obs_dtype = {obs_dtype!r}: float32 or float64")
        self.observe_true_state = bool(observe_true_state)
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
        self.sensors = balance_sensors(self.params, sensors)
        # the agent's torques pass through the loop in place of a controller (the PFL
        # only gives the packer a valid component; lockstep.py explains the path)
        self._loop = _loop.build(make_world_plant(self.params, default_world()),
                                 PFLController(self.params),
                                 ConstantReference(), self.config, self.sensors, "balance",
                                 engine)
        self.v_d = self.omega_d = 0.0
        self._cmd_log: list[tuple[float, float, float]] = []
        self._loop.reset(np.zeros(N_STATE), 0)
        self._steps = 0

    def _meta(self) -> dict[str, Any]:
        return {"scenario": "gym_balance", "plant_kind": "gym"}

    def _render_params(self) -> WIPParams:
        return self.params

    def set_command(self, v_d: float, omega_d: float) -> None:
        """Change the velocity command; it takes effect with the next action."""
        self.v_d, self.omega_d = float(v_d), float(omega_d)
        if self._loop.status is None:
            self._cmd_log.append((self._loop.t, self.v_d, self.omega_d))

    def _obs(self) -> np.ndarray:
        s = self._loop.state if self.observe_true_state else self._loop.measured
        v, w = float(s[S_V]), float(s[S_OMEGA])
        vals = [float(s[S_RHO]), float(s[S_RHODOT]), v, w, self.v_d - v, self.omega_d - w]
        if not all(map(math.isfinite, vals)):  # only after a divergence
            vals = [x if math.isfinite(x) else 0.0 for x in vals]
        # np.clip's values, on floats (min and max return an operand: the same bits)
        return np.array([min(max(x, -h), h) for x, h in zip(vals, _HIGH, strict=True)],
                        dtype=self.obs_dtype)

    def _info(self) -> dict[str, Any]:
        return {"t": self._loop.t, "status": self._loop.status,
                "message": self._loop.message, "v_d": self.v_d, "omega_d": self.omega_d,
                "tau": self._tau.copy()}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode (see the class notes for ``options``)."""
        super().reset(seed=seed)
        self._was_reset = True
        s0, v, w, run_seed = draw_balance_reset(self, self.np_random, options)
        self._tau[:] = 0.0
        self._cmd_log = []
        # the run's own generator (sensor noise) follows the env's seed
        self._loop.reset(s0, run_seed)
        self.set_command(v, w)
        self._steps = 0
        return self._obs(), self._info()

    def step(self, action: Any) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        """Hold the torques for ``action_dt``; returns (obs, reward, terminated, truncated,
        info)."""
        self._require_reset()
        a = np.asarray(action, dtype=float).reshape(-1)
        if a.shape != (2,) or not (math.isfinite(a[0]) and math.isfinite(a[1])):
            raise InputError(f"action: expected 2 finite torques [tau_l, tau_r], got {action!r}")
        if self.normalized_actions:
            a = np.clip(a, -1.0, 1.0) * self.torque_limit
        tau = self._tau
        tau[:] = np.clip(a, -self.torque_limit, self.torque_limit)
        t0, t1 = float(tau[0]), float(tau[1])
        status = self._advance((t0, t1))
        terminated = status in BALANCE_FAIL
        truncated = not terminated and (self._steps >= self.max_episode_steps
                                        or status is not None)
        if truncated and self._loop.status is None:  # close the record like a finished run
            self._loop.end("completed", f"episode truncated after {self._steps} actions")
        obs = self._obs()
        w_rho, w_v, w_w, w_tau = self.reward_weights
        o0, o4, o5 = float(obs[0]), float(obs[4]), float(obs[5])
        cost = w_rho * o0 * o0 + w_v * o4 * o4 + w_w * o5 * o5 + w_tau * (t0 * t0 + t1 * t1)
        reward = (0.0 if terminated else self.alive_bonus) - cost
        return obs, float(reward), bool(terminated), bool(truncated), self._info()

    def result(self) -> SimResult:
        """The episode so far as a :class:`~wipservo.sim.SimResult` (status ``running``
        until it ends); its ``ref`` columns hold the velocity command, ``u`` the torques."""
        res = super().result()
        if self._cmd_log and len(res.t):
            times = np.array([c[0] for c in self._cmd_log])
            idx = np.searchsorted(times, res.t, side="right") - 1
            cmd = np.array([c[1:] for c in self._cmd_log])
            res.ref[:] = cmd[np.maximum(idx, 0)]
        return res
