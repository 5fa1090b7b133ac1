"""Native vector environments: N lanes of the compiled tick stepped in parallel.

:class:`WIPBalanceVectorEnv` and :class:`WIPServoVectorEnv` hold the flat arrays of
``num_envs`` runs (one row per lane) and step every lane in one compiled call
(:func:`wipservo.sim.lockstep.balance_lanes`, threads over the lanes). Lane i is the
single environment (:class:`~wipservo.envs.WIPBalanceEnv`,
:class:`~wipservo.envs.WIPServoEnv`) with the seed a
:class:`gymnasium.vector.SyncVectorEnv` gives its i-th copy: the same observations,
rewards, terminations and truncations, bit for bit (``tests/test_vector_env.py``).

Autoreset: ``AutoresetMode.NEXT_STEP`` (gymnasium's default: the step after an episode
ends resets that lane and returns its first observation with reward 0) or ``SAME_STEP``
(the lane resets at once; ``info["final_obs"]`` holds the last observation), declared in
``metadata["autoreset_mode"]``. ``reset(options={"reset_mask": mask})`` resets some
lanes only.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ..errors import InputError
from ..sim import layout as lay
from ..sim import lockstep as _ls
from ..sim.episode import init_state
from ..sim.simulator import state_array
from .balance import BALANCE_FAIL, BALANCE_OBS_HIGH, WIPBalanceEnv, draw_balance_reset
from .servo import WIPServoEnv, draw_servo_task

__all__ = ["WIPBalanceVectorEnv", "WIPServoVectorEnv"]

_RUNNING = float(lay.ST_RUNNING)


def _codes(names: tuple[str, ...]) -> np.ndarray:
    """A lookup table over the loop's status codes (-1 running, then 0, 1, ...):
    ``table[code + 1]`` is True for the statuses ``names`` (a gather, where ``np.isin``
    sorts on every step)."""
    codes = [int(lay.STATUS_CODES[s]) for s in names]
    table = np.zeros(max(int(c) for c in lay.STATUS_CODES.values()) + 2, dtype=np.bool_)
    table[np.array(codes) + 1] = True
    return table


def _in(table: np.ndarray, status: np.ndarray) -> np.ndarray:
    """Per lane: is its status code (``X_STATUS``, a float) among ``table``'s."""
    return table[status.astype(np.intp) + 1]


class _LaneVectorEnv(VectorEnv):  # type: ignore[misc]
    """What both vector environments share: lanes, seeding, autoreset."""

    metadata: dict[str, Any] = {"autoreset_mode": AutoresetMode.NEXT_STEP,
                                "render_modes": []}
    _kind: str
    _env: Any

    def _setup(self, num_envs: int, env: Any, autoreset_mode: Any) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) \
                or num_envs < 1:
            raise InputError(f"num_envs = {num_envs!r}: must be an integer >= 1")
        mode = AutoresetMode(autoreset_mode) if not isinstance(autoreset_mode, AutoresetMode) \
            else autoreset_mode
        if mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
            raise InputError(f"autoreset_mode = {autoreset_mode!r}: allowed 'NextStep' or "
                             "'SameStep'")
        if env.engine != "compiled":
            raise InputError(f"{type(self).__name__}: the lanes run compiled only "
                             f"(this configuration runs interpreted)")
        self.autoreset_mode = mode
        self.metadata = {**self.metadata, "autoreset_mode": mode}
        self.render_mode = None
        self._env = env
        self.num_envs = n = int(num_envs)
        self.single_observation_space = env.observation_space
        self.single_action_space = env.action_space
        self.observation_space = batch_space(env.observation_space, n)
        self.action_space = batch_space(env.action_space, n)
        loop = env._loop  # noqa: SLF001 - the template lane
        self._P = np.tile(loop.P, (n, 1))
        self._I = np.tile(loop.I, (n, 1))
        self._XX = np.tile(loop.X, (n, 1))
        self._XC = np.empty_like(self._XX)
        self._scratch = (np.empty((n, 1, lay.N_REC_COLS)), np.empty((n, 1, lay.N_FRAME_COLS)))
        self._steps = np.zeros(n, dtype=np.int64)
        self._autoreset = np.zeros(n, dtype=np.bool_)
        self._rngs: list[np.random.Generator | None] = [None] * n
        self._act = np.zeros((n, 2))
        self._all = np.ones(n, dtype=np.bool_)
        self._was_reset = False

    # ------------------------------------------------------------------ lanes
    def _lane_rng(self, i: int, seed: int | None) -> np.random.Generator:
        if seed is not None or self._rngs[i] is None:
            self._rngs[i] = seeding.np_random(seed)[0]
        return self._rngs[i]  # type: ignore[return-value]

    def _reset_lane(self, i: int, rng: np.random.Generator, options: dict[str, Any] | None
                    ) -> None:
        raise NotImplementedError

    def _peek(self) -> None:
        _ls.peek_lanes(self._kind, self._P, self._I, self._XX, self._XC, self._scratch)

    def reset(self, *, seed: int | list[int | None] | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every lane (or those of ``options["reset_mask"]``); lane i is seeded with
        ``seed + i`` (an int), ``seed[i]`` (a list) or not reseeded (``None``)."""
        n = self.num_envs
        if seed is None:
            seeds: list[int | None] = [None] * n
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(n)]
        else:
            seeds = list(seed)
            if len(seeds) != n:
                raise InputError(f"seed: expected {n} seeds, got {len(seeds)}")
        opts = dict(options or {})
        mask = opts.pop("reset_mask", None)
        if mask is None:
            mask = self._all
        else:
            mask = np.asarray(mask)
            if mask.shape != (n,) or mask.dtype != np.bool_ or not mask.any():
                raise InputError(f"options['reset_mask']: a bool array of shape ({n},) with "
                                 "a True value")
        for i in np.flatnonzero(mask):
            self._reset_lane(int(i), self._lane_rng(int(i), seeds[i]), opts)
        self._autoreset[mask] = False
        self._was_reset = True
        self._peek()
        return self._observe(), {}

    def _act_array(self, actions: Any) -> np.ndarray:
        a = np.asarray(actions, dtype=float)
        if a.shape != (self.num_envs, 2) or not np.all(np.isfinite(a)):
            raise InputError(f"actions: expected {self.num_envs} x 2 finite values, got shape "
                             f"{a.shape}")
        return a

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                          dict[str, Any]]:
        """Step every lane (NEXT_STEP: the lanes that ended last step reset instead)."""
        if not self._was_reset:
            raise RuntimeError(f"{type(self).__name__}.step() called before reset()")
        self._set_actions(self._act_array(actions))
        pending = self._autoreset
        for i in np.flatnonzero(pending):
            self._reset_lane(int(i), self._rngs[i], None)  # type: ignore[arg-type]
        active = ~pending
        (_ls.balance_lanes if self._kind == "balance" else _ls.servo_lanes)(
            self._P, self._I, self._XX, self._XC, self._scratch, self._act, active,
            self._n_sub)
        self._steps[active] += 1
        obs = self._observe()
        rew, term, trunc = self._outcome(obs, active)
        rew[pending], term[pending], trunc[pending] = 0.0, False, False
        info: dict[str, Any] = {}
        done = term | trunc
        if self.autoreset_mode == AutoresetMode.SAME_STEP:
            if done.any():
                final = np.empty(self.num_envs, dtype=object)
                for i in np.flatnonzero(done):
                    final[i] = obs[i].copy()
                    self._reset_lane(int(i), self._rngs[i], None)  # type: ignore[arg-type]
                self._peek()
                obs = self._observe()
                info = {"final_obs": final, "_final_obs": done.copy(),
                        "final_info": {}, "_final_info": done.copy()}
            self._autoreset = np.zeros(self.num_envs, dtype=np.bool_)
        else:
            self._autoreset = done
        return obs, rew, term, trunc, info

    def _set_actions(self, a: np.ndarray) -> None:
        raise NotImplementedError

    def _observe(self) -> np.ndarray:
        raise NotImplementedError

    def _outcome(self, obs: np.ndarray, active: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        raise NotImplementedError

    @property
    def states(self) -> np.ndarray:
        """A copy of every lane's true plant state, shape (num_envs, 9)."""
        return self._XX[:, lay.X_S:lay.X_S + 9].copy()

    @property
    def status_codes(self) -> np.ndarray:
        """Every lane's loop status code (``-1`` running, else an index of STATUSES)."""
        return self._XX[:, lay.X_STATUS].astype(np.int64)


class WIPBalanceVectorEnv(_LaneVectorEnv):
    """``num_envs`` lanes of :class:`~wipservo.envs.WIPBalanceEnv` on the compiled batch.

    Parameters
    ----------
    num_envs : int
        Lanes.
    autoreset_mode : AutoresetMode or str
        ``NEXT_STEP`` (default) or ``SAME_STEP`` (see the module notes).
    **kwargs
        Those of :class:`~wipservo.envs.WIPBalanceEnv` (every lane the same; ``engine``
        and ``render_mode`` excepted).

    Notes
    -----
    Observations, actions, rewards, terminations and truncations are those of the
    single environment, lane by lane; ``info`` is empty (``SAME_STEP``: the final
    observations).
    """

    _kind = "balance"

    def __init__(self, num_envs: int = 256, *,
                 autoreset_mode: Any = AutoresetMode.NEXT_STEP, **kwargs: Any) -> None:
        env = WIPBalanceEnv(engine="compiled", **kwargs)
        self._setup(num_envs, env, autoreset_mode)
        self._n_sub = env._n_sub  # noqa: SLF001
        self._cmd = np.zeros((self.num_envs, 2))
        self._tt = np.zeros(self.num_envs)
        self._fail = _codes(BALANCE_FAIL)
        self._raw = np.empty((self.num_envs, 6))
        self._meas = not env.observe_true_state

    def _reset_lane(self, i: int, rng: np.random.Generator, options: dict[str, Any] | None
                    ) -> None:
        s0, v, w, run_seed = draw_balance_reset(self._env, rng, options)
        self._XX[i] = init_state(self._P[i], self._I[i], s0, run_seed)
        self._cmd[i] = (v, w)
        self._steps[i] = 0

    def _set_actions(self, a: np.ndarray) -> None:
        env = self._env
        if env.normalized_actions:
            a = np.clip(a, -1.0, 1.0) * env.torque_limit
        act = self._act
        act[:] = np.clip(a, -env.torque_limit, env.torque_limit)
        self._tt = act[:, 0] * act[:, 0] + act[:, 1] * act[:, 1]

    def _observe(self) -> np.ndarray:
        S = self._XC[:, lay.X_MEAS:lay.X_MEAS + 9] if self._meas else \
            self._XX[:, lay.X_S:lay.X_S + 9]
        raw = self._raw  # filled in place: six columns, no temporaries
        raw[:, 0], raw[:, 1], raw[:, 2], raw[:, 3] = S[:, 3], S[:, 6], S[:, 4], S[:, 5]
        np.subtract(self._cmd[:, 0], S[:, 4], out=raw[:, 4])
        np.subtract(self._cmd[:, 1], S[:, 5], out=raw[:, 5])
        if not np.isfinite(raw).all():  # only after a divergence
            np.nan_to_num(raw, copy=False, nan=0.0, posinf=0.0, neginf=0.0)
        np.clip(raw, -BALANCE_OBS_HIGH, BALANCE_OBS_HIGH, out=raw)
        return raw.astype(self._env.obs_dtype)

    def _outcome(self, obs: np.ndarray, active: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        env = self._env
        st = self._XX[:, lay.X_STATUS]
        term = _in(self._fail, st)
        trunc = ~term & ((self._steps >= env.max_episode_steps) | (st != _RUNNING))
        w_rho, w_v, w_w, w_tau = env.reward_weights
        o = obs.astype(np.float64)
        o0, o4, o5 = o[:, 0], o[:, 4], o[:, 5]
        cost = w_rho * o0 * o0 + w_v * o4 * o4 + w_w * o5 * o5 + w_tau * self._tt
        rew = np.where(term, 0.0, env.alive_bonus) - cost
        return rew, term, trunc


class WIPServoVectorEnv(_LaneVectorEnv):
    """``num_envs`` lanes of :class:`~wipservo.envs.WIPServoEnv` on the compiled batch.

    Parameters
    ----------
    num_envs : int
    autoreset_mode : AutoresetMode or str
    **kwargs
        Those of :class:`~wipservo.envs.WIPServoEnv` (every lane the same scene; the
        start poses are drawn per lane). ``reset(options={"task": ...})`` is not
        supported (one scene for all lanes: make the environment with ``task=``).
    """

    _kind = "servo"

    def __init__(self, num_envs: int = 64, *,
                 autoreset_mode: Any = AutoresetMode.NEXT_STEP, **kwargs: Any) -> None:
        env = WIPServoEnv(engine="compiled", **kwargs)
        self._setup(num_envs, env, autoreset_mode)
        self._n_sub = env._n_sub  # noqa: SLF001
        self._fail = _codes(("lost_landmark", "fell", "diverged", "off_goal", "wheel_lift",
                             "wheel_slip"))

    def _reset_lane(self, i: int, rng: np.random.Generator, options: dict[str, Any] | None
                    ) -> None:
        if options and "task" in options:
            raise InputError("options: 'task' is not supported by the vector environment "
                             "(make it with task=...)")
        from ..experiments.annulus import start_state

        task = draw_servo_task(self._env, rng, options)
        seed = int(rng.integers(0, 2**31 - 1))
        self._XX[i] = init_state(self._P[i], self._I[i], state_array(start_state(task)),
                                   seed)
        self._steps[i] = 0

    def _set_actions(self, a: np.ndarray) -> None:
        env = self._env
        self._act[:, 0] = np.clip(a[:, 0], -env.v_max, env.v_max)
        self._act[:, 1] = np.clip(a[:, 1], -env.omega_max, env.omega_max)

    def _observe(self) -> np.ndarray:
        XC = self._XC
        vis = XC[:, lay.X_FVIS:lay.X_FVIS + 5] != 0.0
        h = np.where(vis, XC[:, lay.X_FHC:lay.X_FHC + 5], 0.0)
        n = np.where(vis, XC[:, lay.X_FNC:lay.X_FNC + 5], 0.0)
        raw = np.concatenate([h, n, vis.astype(float), XC[:, lay.X_FMEAS + 2:lay.X_FMEAS + 3]],
                             axis=1)
        raw = np.nan_to_num(raw, nan=0.0, posinf=0.0, neginf=0.0)
        env = self._env
        return np.clip(raw, env._obs_low, env._obs_high).astype(np.float32)  # noqa: SLF001

    def _outcome(self, obs: np.ndarray, active: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        env = self._env
        XC, XX = self._XC, self._XX
        f = lay.X_FMEAS
        e_r = XC[:, f + 3] - env.task.servo.r_star
        e_th, beta = XC[:, f + 5], XC[:, f + 1]
        tr, tt, tb = env.goal_tolerance
        v, w = XX[:, lay.X_S + 4], XX[:, lay.X_S + 5]
        st = XX[:, lay.X_STATUS]
        with np.errstate(invalid="ignore"):
            done = (active & (st == _RUNNING) & (np.abs(e_r) < tr) & (np.abs(e_th) < tt)
                    & (np.abs(beta) < tb) & (np.abs(v) < env.rest_tolerance[0])
                    & (np.abs(w) < env.rest_tolerance[1]))
        XX[done, lay.X_STATUS] = float(lay.ST_DONE)
        fail = _in(self._fail, st)
        term = done | fail
        trunc = ~term & ((self._steps >= env.max_episode_steps) | (st != _RUNNING))
        w_r, w_t, w_b = env.reward_weights
        cost = w_r * e_r * e_r + w_t * e_th * e_th + w_b * beta * beta
        rew = -env.action_dt * np.where(np.isfinite(cost), cost, 0.0)
        rew = rew + np.where(done, env.goal_bonus, 0.0) - np.where(fail, env.failure_penalty,
                                                                   0.0)
        return rew, term, trunc
