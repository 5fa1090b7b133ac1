"""The closed loop an environment steps: one packed episode and its two engines.

:class:`EnvLoop` holds the flat arrays of one run (:mod:`wipservo.sim.layout`) and
advances them an action at a time with :mod:`wipservo.sim.lockstep`, interpreted or
compiled: the same functions, the same bits (``tests/test_envs.py`` compares them).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import InputError
from ..sim import layout as lay
from ..sim import lockstep as _ls
from ..sim.episode import init_state, new_records, record_row
from ..sim.pack import Episode, build_episode
from ..sim.result import STATUSES, SimResult
from ..sim.simulator import result_from_arrays, state_array

__all__ = ["EnvLoop", "ENGINES", "resolve_engine"]

#: The engines of an environment: ``"compiled"`` (numba), ``"python"`` (interpreted) or
#: ``"auto"`` (compiled when every component has a compiled form).
ENGINES = ("auto", "compiled", "python")


def resolve_engine(engine: str, ep: Episode) -> str:
    """``"compiled"`` or ``"python"`` for an environment's episode."""
    if engine not in ENGINES:
        raise InputError(f"engine = {engine!r}: allowed {', '.join(ENGINES)}")
    reason = ep.compile_reason()
    if reason is None and ep.jit_camera is not None:
        reason = "the rendered camera (its kernel is not in the environment step)"
    if engine == "compiled" and reason is not None:
        raise InputError(f"engine = 'compiled': {reason}")
    if engine == "auto":
        return "compiled" if reason is None else "python"
    return engine


class EnvLoop:
    """One run of the loop for an environment.

    Parameters
    ----------
    ep : Episode
        The packed components (:func:`wipservo.sim.pack.build_episode`); ``ep.P`` is
        copied (the balance agent's torques are written into the copy).
    kind : {"balance", "servo"}
        Where the agent's action goes (:mod:`wipservo.sim.lockstep`).
    engine : {"compiled", "python"}
    plant : object
        For the result's metadata.
    """

    def __init__(self, ep: Episode, kind: str, engine: str, plant: Any) -> None:
        self.ep, self.kind, self.engine, self.plant = ep, kind, engine, plant
        self.P = ep.P.copy()
        self.I = ep.I
        self.X = np.zeros(0)
        self.Xc = np.zeros(0)
        self.status: str | None = None
        self.message = ""

    def reset(self, s0: Any, seed: int) -> None:
        """A new run from the plant state ``s0`` (9 values or a WIPState) with the run
        seed ``seed``."""
        self.X = init_state(self.P, self.I, state_array(s0), seed)
        if self.Xc.shape != self.X.shape:
            self.Xc = np.empty_like(self.X)
            # the record arrays are reused from run to run (rows are written as recorded)
            self.rec, self.frames = new_records(self.P, self.I)
        self.status, self.message = None, ""
        self.peek()

    @property
    def t(self) -> float:
        """Simulation time [s]."""
        return float(self.X[lay.X_K] * self.P[lay.P_DT])

    @property
    def state(self) -> np.ndarray:
        """A copy of the true plant state."""
        return self.X[lay.X_S:lay.X_S + 9].copy()

    @property
    def measured(self) -> np.ndarray:
        """The measured state the sensors take at this instant (a view of the peek)."""
        return self.Xc[lay.X_MEAS:lay.X_MEAS + 9]

    def peek(self) -> None:
        """The observation copy ``Xc`` at the current instant (no stepping)."""
        fn = _ls.peek_sense if self.kind == "balance" else _ls.peek_frame
        if self.engine == "python":
            fn(self.P, self.I, self.X, self.Xc)
        else:
            self.advance(0, action=None)

    def advance(self, n_sub: int, action: tuple[float, float] | None) -> str | None:
        """Hold ``action`` for ``n_sub`` plant steps (fewer when the run ends), then peek;
        the end status, or ``None`` while the run goes on."""
        P, I, X = self.P, self.I, self.X
        if action is not None:
            if self.kind == "balance":
                P[lay.P_CONST_V], P[lay.P_CONST_W] = action
            else:
                X[_ls.AGENT_V], X[_ls.AGENT_W] = action
        if self.status is not None:
            n_sub = 0
        if self.engine == "python":
            servo = None if self.kind == "balance" else _ls.agent_servo
            try:
                with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
                    code = _ls.advance(P, I, X, self.rec, self.frames, True, n_sub, servo, None,
                                      None)
            except (ValueError, OverflowError, ZeroDivisionError):
                code = self._plant_overflow()  # as Simulator.step: the plant blew up
            (_ls.peek_sense if self.kind == "balance" else _ls.peek_frame)(P, I, X, self.Xc)
        else:
            fn = _ls.balance_step if self.kind == "balance" else _ls.servo_step
            code = fn(P, I, X, self.rec, self.frames, True, n_sub, self.Xc)
        if self.status is None and code != lay.ST_RUNNING:
            from ..sim.episode import end_message

            self.status = STATUSES[code]
            self.message = end_message(P, I, X, self.duration, self.ep.input_names)
        return self.status

    @property
    def duration(self) -> float:
        """The run's duration [s] (its step count times dt)."""
        return float(self.I[lay.I_N_STEPS] * self.P[lay.P_DT])

    def _plant_overflow(self) -> int:
        from ..sim.simulator import mark_plant_overflow

        return mark_plant_overflow(self.X)

    def end(self, status: str, message: str) -> str:
        """End the run now (the environment's own rule), recording the current state."""
        if self.status is None:
            record_row(self.X, self.rec, True, self.t)
            self.X[lay.X_STATUS] = lay.STATUS_CODES[status]
            self.status, self.message = status, message
        return self.status

    def result(self, config: Any, meta: dict[str, Any]) -> SimResult:
        """The record so far as a :class:`SimResult` (status ``running`` until it ends)."""
        res = result_from_arrays(self.ep, self.X, self.rec, self.frames, config, meta,
                                 self.plant, message=self.message)
        if self.status is None:
            res.status = "running"
        res.meta["engine"] = self.engine
        return res


def build(plant: Any, controller: Any, reference: Any, config: Any, sensors: Any,
          kind: str, engine: str) -> EnvLoop:
    """Pack the components and make the loop (``kind`` balance: no controller in the
    loop, the agent's torques pass through)."""
    ep = build_episode(plant, controller, reference, config, sensors)
    if kind == "balance":
        ep.I[lay.I_CTRL] = lay.CTRL_NONE
    return EnvLoop(ep, kind, resolve_engine(engine, ep), plant)
