"""stable-baselines3's vector-environment API over a native vector environment.

stable-baselines3 (``pip install "wipservo[rl]"``) trains on its own ``VecEnv`` protocol
(reset the lane at once, the last observation in ``info["terminal_observation"]``);
:class:`SB3VecEnv` gives it a :class:`~wipservo.envs.WIPBalanceVectorEnv` or
:class:`~wipservo.envs.WIPServoVectorEnv` in ``SAME_STEP`` autoreset mode, so PPO steps
the compiled batch directly (no per-environment Python objects).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .._optional import require
from ..errors import InputError

_vec = require("stable_baselines3.common.vec_env", "wipservo.envs.sb3")

__all__ = ["SB3VecEnv"]


class SB3VecEnv(_vec.VecEnv):  # type: ignore[misc, name-defined]
    """A native vector environment as a stable-baselines3 ``VecEnv``.

    Parameters
    ----------
    venv : WIPBalanceVectorEnv or WIPServoVectorEnv
        Made with ``autoreset_mode="SameStep"``.
    """

    def __init__(self, venv: Any) -> None:
        from gymnasium.vector import AutoresetMode

        if venv.metadata.get("autoreset_mode") != AutoresetMode.SAME_STEP:
            raise InputError("venv: needs autoreset_mode='SameStep' (stable-baselines3 "
                             "resets a lane in the step that ends it)")
        self.venv = venv
        super().__init__(venv.num_envs, venv.single_observation_space,
                         venv.single_action_space)
        self._actions = np.zeros((venv.num_envs, 2))

    def reset(self) -> np.ndarray:
        """Reset every lane (with the seeds of :meth:`seed`, once)."""
        seeds = self._seeds
        seed = None if all(s is None for s in seeds) else [
            None if s is None else int(s) for s in seeds]
        obs, _ = self.venv.reset(seed=seed)
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        obs, rew, term, trunc, info = self.venv.step(self._actions)
        dones = term | trunc
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if dones.any():
            final = info["final_obs"]
            for i in np.flatnonzero(dones):
                infos[i] = {"terminal_observation": final[i],
                            "TimeLimit.truncated": bool(trunc[i] and not term[i])}
        return obs, rew.astype(np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        value = getattr(self.venv._env, attr_name)  # noqa: SLF001 - every lane's setting
        return [value for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        raise AttributeError(f"set_attr({attr_name!r}): the lanes share one configuration")

    def env_method(self, method_name: str, *method_args: Any, indices: Any = None,
                   **method_kwargs: Any) -> list[Any]:
        raise AttributeError(f"env_method({method_name!r}): the lanes are not env objects")

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]
