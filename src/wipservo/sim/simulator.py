"""The multi-rate closed loop (SPEC.md 2): plant RK4 at ``dt``, balance controller at
``control_dt`` and reference source (camera + servo controller) at ``frame_dt``, each
held between updates (zero-order hold).

:class:`Simulator` is the steppable driver of the one tick of
:mod:`wipservo.sim.episode` (interpreted: plain Python calling the same stage functions
that the compiled engine compiles); :func:`simulate` runs it to the end on the engine
asked for.
"""

from __future__ import annotations

import logging
import math
from typing import Any

import numpy as np

from ..control.servo import ServoMeasurement
from ..dynamics.state import WIPState
from ..errors import InputError
from . import layout as lay
from .config import SimConfig
from .episode import end_message, init_state, new_records, record_row, tick
from .outcome import ENGINES, result_from_arrays, state_array
from .pack import Episode, NotCompilableError, build_episode
from .protocols import (
    ConstantReference,
    FunctionReference,
    IdealSensors,
    ReferenceSource,
    ReferenceUpdate,
)
from .result import STATUSES, SimResult
from .stages import measure_frame

__all__ = ["Simulator", "ReferenceSource", "ReferenceUpdate", "ConstantReference",
           "FunctionReference", "IdealSensors", "simulate", "ENGINES", "state_array",
           "result_from_arrays"]

_log = logging.getLogger("wipservo")


def mark_plant_overflow(X: np.ndarray) -> int:
    """End the episode ``X`` as ``diverged`` by an overflow in a Python plant step (the
    state before the step kept as the last finite one); the status code."""
    X[lay.X_S_PRE:lay.X_S_PRE + 9] = X[lay.X_S:lay.X_S + 9]
    X[lay.X_S:lay.X_S + 9] = math.nan
    X[lay.X_K] += 1.0
    X[lay.X_CAUSE] = lay.CAUSE_OVERFLOW
    X[lay.X_DINDEX] = 0.0
    X[lay.X_STATUS] = lay.ST_DIVERGED
    return lay.ST_DIVERGED


class Simulator:
    """Steppable multi-rate closed loop (the interpreted driver of the one tick).

    Parameters
    ----------
    plant : WIPPlant, ActuatedWIPPlant or UnicyclePlant
        The plant (see :mod:`wipservo.sim.plants`, :mod:`wipservo.sim.actuators`).
    controller : callable, optional
        Balance controller: a built-in one (:class:`~wipservo.control.lqr.LQRController`,
        :class:`~wipservo.control.pfl.PFLController`), any Python callable ``(t,
        measured_state, v_d, omega_d) -> (tau_l, tau_r[, info])`` or a numba-jitted one
        returning ``(tau_l, tau_r)``. Required for the WIP; ``None`` for the unicycle,
        whose input is the velocity command itself.
    reference : tuple, callable or ReferenceSource
        Velocity command: a constant ``(v_d, omega_d)``, a function of time (evaluated at
        frame times) or a source (:class:`~wipservo.sim.VisualServoSource`, or any object
        with ``has_goal``, ``reset(rng)`` and ``update(t, state) -> ReferenceUpdate``).
    config : SimConfig
        Rates, duration, fall limit, recording, seed.
    sensors : object, optional
        :class:`~wipservo.sim.NoisySensors`, or any ``reset(rng)`` / ``measure(t, state)
        -> measured state`` object; ideal by default.
    meta : dict, optional
        Stored in the result (scenario description, parameters).

    Notes
    -----
    Every component runs inside :func:`wipservo.sim.episode.tick`; the built-in ones
    from their packed parameters (the same bits as the compiled engine), user ones as
    Python hooks. ``config`` may be replaced before :meth:`reset`.
    """

    def __init__(self, plant: Any, controller: Any = None,
                 reference: Any = (0.0, 0.0), config: SimConfig | None = None,
                 sensors: Any = None, meta: dict[str, Any] | None = None) -> None:
        if plant.needs_controller and controller is None:
            raise InputError(f"controller: plant {plant.name!r} needs a balance controller")
        self.plant = plant
        self.controller = controller
        if isinstance(reference, ReferenceSource):
            self.reference = reference
        elif callable(reference):
            self.reference = FunctionReference(reference)
        else:
            v, w = reference
            self.reference = ConstantReference(v, w)
        self.config = config or SimConfig()
        self.sensors = sensors or IdealSensors()
        self.meta = dict(meta or {})
        self._X: np.ndarray | None = None
        self.status: str | None = None
        self.message = ""

    # ------------------------------------------------------------------ stepping
    def reset(self, state0: WIPState | np.ndarray | None = None) -> np.ndarray:
        """Start a run from ``state0``; returns a copy of the initial state."""
        cfg = self.config
        s = state_array(state0)
        self._ep = ep = build_episode(self.plant, self.controller, self.reference, cfg,
                                      self.sensors)
        self._X = init_state(ep.P, ep.I, s, cfg.seed)
        self._rec, self._frames = new_records(ep.P, ep.I)
        rng = np.random.default_rng(cfg.seed)  # for user components' own draws
        for obj in (self.plant, self.controller):
            if hasattr(obj, "reset"):
                obj.reset()
        self.reference.reset(rng)
        if hasattr(self.sensors, "reset") and ep.hooks[1] is not None:
            self.sensors.reset(rng)
        (self._ctrl_hook, self._sens_hook, self._ref_hook, self._servo_hook,
         self._plant_hook, self._camera_hook) = ep.hooks
        self._tick_hooks = ep.hooks
        self._user_info = hasattr(self._ctrl_hook, "info")
        self._info_cols: dict[str, np.ndarray] = {}
        self._hook_frames: dict[str, list[float]] = {}
        self.status = None
        self.message = ""
        return s.copy()

    @property
    def t(self) -> float:
        """Current simulation time [s]."""
        self._check()
        return float(self._X[lay.X_K] * self._ep.P[lay.P_DT])

    @property
    def state(self) -> np.ndarray:
        """A copy of the current true plant state."""
        self._check()
        return self._X[lay.X_S:lay.X_S + 9].copy()

    @property
    def episode(self) -> Episode:
        """The packed description of the current run."""
        self._check()
        return self._ep

    @property
    def episode_state(self) -> np.ndarray:
        """A copy of the current episode state ``X`` (:mod:`wipservo.sim.layout`)."""
        self._check()
        return self._X.copy()

    def _check(self) -> None:
        if self._X is None:
            raise RuntimeError("Simulator.reset() must be called before stepping")

    def step(self) -> str | None:
        """Advance one plant step; returns the end status once the run has ended."""
        self._check()
        if self.status is not None:
            return self.status
        X, ep = self._X, self._ep
        nrec, nfr = X[lay.X_NREC], X[lay.X_NFR]
        try:
            with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
                code = tick(ep.P, ep.I, X, self._rec, self._frames, True, *self._tick_hooks)
        except (ValueError, OverflowError, ZeroDivisionError):
            # a Python math function raised where the compiled mode gets inf/nan: the
            # plant step blew up
            if any(h is not None for h in self._tick_hooks):
                raise
            code = self._plant_overflow()
        if X[lay.X_NFR] != nfr and (self._ref_hook is not None or self._servo_hook is not None):
            self._hook_frame(int(nfr))
        if self._user_info and X[lay.X_NREC] != nrec:
            self._record_user_info(int(nrec), int(X[lay.X_NREC]))
        if code == lay.ST_RUNNING:
            return None
        return self._finish(code)

    def _plant_overflow(self) -> int:
        return mark_plant_overflow(self._X)

    def _hook_frame(self, i: int) -> None:
        """Frame columns a Python reference source or servo reported (by key)."""
        info = (self._ref_hook.info if self._ref_hook is not None else
                self._servo_hook.info if self._servo_hook is not None else None)
        if self._servo_hook is not None:
            self._servo_hook.info = None
        if self._ref_hook is not None:
            self._ref_hook.info = None
        fr = self._hook_frames
        for key, val in (info or {}).items():
            if key in lay.FRAME_COLUMNS and self._ep.frame_kind == "visual":
                self._frames[i, lay.FRAME_COLUMNS.index(key)] = val
                continue
            col = fr.get(key)
            if col is None:
                col = fr[key] = [math.nan] * i
            col.append(float(val))
        for col in fr.values():
            while len(col) < i + 1:
                col.append(math.nan)

    def _record_user_info(self, lo: int, hi: int) -> None:
        info = self._ctrl_hook.info if self._X[lay.X_CTRL_RAN] != 0.0 else {}
        cap = len(self._rec)
        for key, val in (info or {}).items():
            arr = self._info_cols.get(key)
            if arr is None:
                arr = self._info_cols[key] = np.full(cap, np.nan)
            arr[lo:hi] = val

    def run(self, state0: WIPState | np.ndarray | None = None) -> SimResult:
        """Reset, step to an end status, and return the result."""
        self.reset(state0)
        step = self.step
        while step() is None:
            pass
        return self.result()

    def end(self, status: str, message: str) -> str:
        """End the run now with ``status`` (e.g. an environment's own goal test), recording
        the current state; later :meth:`step` calls return this status."""
        if status not in STATUSES:
            raise InputError(f"status = {status!r}: allowed {', '.join(STATUSES)}")
        self._check()
        if self.status is None:
            X = self._X
            nrec = int(X[lay.X_NREC])
            record_row(X, self._rec, True, self.t)
            if self._user_info:
                self._record_user_info(nrec, nrec + 1)
            X[lay.X_STATUS] = lay.STATUS_CODES[status]
            self.status, self.message = status, message
        return self.status

    def _finish(self, code: int) -> str:
        self.status = STATUSES[code]
        if self._ref_hook is not None and self._ref_hook.message:
            self.message = self._ref_hook.message
        else:
            self.message = end_message(self._ep.P, self._ep.I, self._X, self.config.duration,
                                       self._ep.input_names)
        return self.status

    def observe_frame(self) -> tuple[ServoMeasurement, dict[str, float]]:
        """The camera measurement the visual loop takes at the current instant.

        Computed on a copy of the episode state, so it draws exactly the noise the loop
        draws at its frame at this time (one image per frame for an agent and the loop
        alike) and leaves the run unchanged.
        """
        self._check()
        if self._ep.frame_kind != "visual":
            raise InputError("observe_frame: the reference source is not a VisualServoSource")
        X = self._X.copy()
        P = self._ep.P
        measure_frame(P, self._ep.I, X, self.t, self._camera_hook)
        f = lay.X_FMEAS
        vis = X[lay.X_FVIS:lay.X_FVIS + 5] != 0.0
        meas = ServoMeasurement(self.t, X[lay.X_FHC:lay.X_FHC + 5].copy(),
                                X[lay.X_FNC:lay.X_FNC + 5].copy(), vis,
                                float(X[lay.X_FMEAS_R]), float(X[lay.X_FMEAS_V_MEAS]),
                                float(X[lay.X_FMEAS_THETA_ERR]), float(X[lay.X_FMEAS_BETA]),
                                float(X[lay.X_FMEAS_OMEGA_MEAS]))
        info = {name: float(X[f + i]) for i, name in enumerate(lay.FRAME_MEAS)}
        for i in range(5):
            info[f"h{i}"], info[f"n{i}"] = float(X[lay.X_FH + i]), float(X[lay.X_FN + i])
            info[f"hc{i}"], info[f"nc{i}"] = float(X[lay.X_FHC + i]), float(X[lay.X_FNC + i])
        return meas, info

    def result(self) -> SimResult:
        """The record so far (complete once :meth:`step` has returned a status)."""
        self._check()
        res = result_from_arrays(self._ep, self._X, self._rec, self._frames, self.config,
                                 self.meta, self.plant, message=self.message,
                                 info_cols=self._info_cols if self._user_info else None,
                                 hook_frames=self._hook_frames)
        if self.status is None:
            res.status = "running"
        res.meta.setdefault("engine", "python")
        return res


def simulate(plant: Any, controller: Any = None, state0: WIPState | np.ndarray | None = None,
             reference: Any = (0.0, 0.0), config: SimConfig | None = None,
             engine: str = "auto", **kwargs: Any) -> SimResult:
    """Run one closed loop to its end status.

    Parameters
    ----------
    plant, controller, reference, config
        As for :class:`Simulator`.
    state0 : WIPState or ndarray, optional
        Initial state (zeros by default).
    engine : {"auto", "compiled", "python"}
        ``"python"``: the interpreted tick (:class:`Simulator`); ``"compiled"``: the
        same tick compiled by numba (:func:`wipservo.sim.compiled.run_compiled`; a
        component without a compiled form raises
        :class:`~wipservo.sim.pack.NotCompilableError` naming it); ``"auto"``: compiled
        when every component compiles, otherwise interpreted (logged once per reason).
        Both give the same bits.
    **kwargs
        ``sensors``, ``meta`` (as for :class:`Simulator`).
    """
    if engine not in ENGINES:
        raise InputError(f"engine = {engine!r}: allowed {', '.join(ENGINES)}")
    if engine == "auto":
        from .tiering import interpret_cold_run

        if interpret_cold_run(config, reference):  # a cold first run (sim/tiering.py)
            return Simulator(plant, controller, reference, config, **kwargs).run(state0)
    if engine != "python":
        from .compiled import run_compiled

        try:
            return run_compiled(plant, controller, reference, config, state0, **kwargs)
        except NotCompilableError as exc:
            if engine == "compiled":
                raise
            _note_interpreted(str(exc))
    return Simulator(plant, controller, reference, config, **kwargs).run(state0)


_NOTED: set[str] = set()


def _note_interpreted(reason: str) -> None:
    """Say once per reason why ``engine='auto'`` runs interpreted."""
    if reason not in _NOTED:
        _NOTED.add(reason)
        _log.info("engine='auto' runs interpreted: %s", reason)
