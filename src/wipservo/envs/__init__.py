"""Gymnasium environments on the steppable simulator (SPEC.md 7, "Interfaces").

Importing this package registers

``wipservo/WIPBalance-v0``
    :class:`WIPBalanceEnv`: wheel torques in, pitch and velocity errors out.
``wipservo/WIPServo-v0``
    :class:`WIPServoEnv`: velocity command (v_d, omega_d) in, landmark image features and
    range out; a built-in balance controller (PFL or LQR) turns the command into torques.

Both step the compiled tick (or, with ``engine="python"``, the interpreted one: the same
bits). Their native vector environments :class:`WIPBalanceVectorEnv` and
:class:`WIPServoVectorEnv` run the lanes in parallel on the compiled batch
(``gymnasium.make_vec(env_id, num_envs, vectorization_mode="vector_entry_point")``).

so that ``gymnasium.make("wipservo/WIPBalance-v0")`` works after ``import wipservo.envs``
(or, without the import, ``gymnasium.make("wipservo.envs:wipservo/WIPBalance-v0")``).

Needs the optional dependency gymnasium: ``pip install "wipservo[gym]"``.
"""

from __future__ import annotations

from .._optional import require

_gym = require("gymnasium", "wipservo.envs (gymnasium >= 1.0)")

from .balance import (  # noqa: E402 - after the gymnasium check
    BALANCE_OBS_NAMES,
    WIPBalanceEnv,
    state_from_observation,
)
from .servo import WIPServoEnv, servo_obs_names  # noqa: E402
from .vector import WIPBalanceVectorEnv, WIPServoVectorEnv  # noqa: E402

__all__ = ["WIPBalanceEnv", "WIPServoEnv", "WIPBalanceVectorEnv", "WIPServoVectorEnv",
           "BALANCE_OBS_NAMES", "servo_obs_names",
           "state_from_observation", "register_envs", "ENV_IDS"]

#: The registered environment ids.
ENV_IDS = ("wipservo/WIPBalance-v0", "wipservo/WIPServo-v0")


def register_envs() -> None:
    """Register the environments with gymnasium (idempotent; done on import)."""
    entry = {"wipservo/WIPBalance-v0": ("balance:WIPBalanceEnv", "vector:WIPBalanceVectorEnv",
                                        500),
             "wipservo/WIPServo-v0": ("servo:WIPServoEnv", "vector:WIPServoVectorEnv", 4000)}
    for env_id, (entry_point, vector_entry, steps) in entry.items():
        if env_id not in _gym.registry:
            # the environments truncate (and close their record) at their own
            # max_episode_steps; the registered value is the same default, so gym's
            # TimeLimit wrapper and spec.max_episode_steps agree with them.
            # gymnasium.make_vec(env_id, n, vectorization_mode="vector_entry_point")
            # gives the native vector environment on the compiled batch
            _gym.register(id=env_id, entry_point=f"wipservo.envs.{entry_point}",
                          vector_entry_point=f"wipservo.envs.{vector_entry}",
                          max_episode_steps=steps, kwargs={"max_episode_steps": steps})


register_envs()
