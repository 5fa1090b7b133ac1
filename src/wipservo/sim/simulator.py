"""The multi-rate closed loop (SPEC.md 2): plant RK4 at ``dt``, balance controller at
``control_dt`` and reference source (camera + servo controller) at ``frame_dt``, each
held between updates (zero-order hold).

One data flow per tick: plant state -> sensors -> (frame times: reference source ->
v_d, omega_d) -> balance controller -> torques -> saturation -> plant.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, NamedTuple, Protocol, runtime_checkable

import numpy as np

from ..dynamics.state import N_STATE, STATE_NAMES, WIPState
from .config import SimConfig
from .result import STATUSES, SimResult

__all__ = ["Simulator", "ReferenceSource", "ReferenceUpdate", "ConstantReference",
           "IdealSensors", "simulate"]


class ReferenceUpdate(NamedTuple):
    """What a reference source returns at a frame.

    ``status`` ends the run when not ``None`` (e.g. ``"done"``, ``"lost_landmark"``).
    """

    v_d: float
    omega_d: float
    status: str | None = None
    message: str = ""
    info: dict[str, float] | None = None


@runtime_checkable
class ReferenceSource(Protocol):
    """Produces (v_d, omega_d) at the camera frame rate from the true plant state.

    The visual-servo loop (camera, features, servo controller) is one such source; it
    owns the camera as its sensor. ``has_goal = True`` makes a run that ends by time
    ``timeout`` instead of ``completed``.
    """

    has_goal: bool

    def reset(self, rng: np.random.Generator) -> None:
        """Prepare for a new run."""

    def update(self, t: float, state: np.ndarray) -> ReferenceUpdate:
        """Command for the frame at time ``t``."""


class ConstantReference:
    """A fixed velocity command (v_d [m/s], omega_d [rad/s])."""

    has_goal = False

    def __init__(self, v_d: float = 0.0, omega_d: float = 0.0) -> None:
        self.v_d, self.omega_d = float(v_d), float(omega_d)

    def reset(self, rng: np.random.Generator) -> None:
        """Nothing to reset."""

    def update(self, t: float, state: np.ndarray) -> ReferenceUpdate:
        """The constant command."""
        return ReferenceUpdate(self.v_d, self.omega_d)


class _FunctionReference(ConstantReference):
    def __init__(self, fn: Callable[[float], tuple[float, float]]) -> None:
        super().__init__()
        self.fn = fn

    def update(self, t: float, state: np.ndarray) -> ReferenceUpdate:
        v, w = self.fn(t)
        return ReferenceUpdate(float(v), float(w))


class IdealSensors:
    """Measured state = true state (the noise models plug in here)."""

    def reset(self, rng: np.random.Generator) -> None:
        """Nothing to reset."""

    def measure(self, t: float, state: np.ndarray) -> np.ndarray:
        """A copy of the true state."""
        return state.copy()


class Simulator:
    """Steppable multi-rate closed loop.

    Parameters
    ----------
    plant : WIPPlant or UnicyclePlant
        The plant (see :mod:`wipservo.sim.plants`).
    controller : callable, optional
        Balance controller ``(t, measured_state, v_d, omega_d) -> ControlOutput`` (or any
        pair of torques). Required for the WIP; ``None`` for the unicycle, whose input is
        the velocity command itself.
    reference : tuple, callable or ReferenceSource
        Velocity command: a constant ``(v_d, omega_d)``, a function of time (evaluated at
        frame times) or a source object updated at the frame rate.
    config : SimConfig
        Rates, duration, fall limit, recording.
    sensors : object, optional
        ``reset(rng)`` and ``measure(t, state) -> measured state``; ideal by default.
    meta : dict, optional
        Stored in the result (scenario description, parameters).
    """

    def __init__(self, plant: Any, controller: Any = None,
                 reference: Any = (0.0, 0.0), config: SimConfig | None = None,
                 sensors: Any = None, meta: dict[str, Any] | None = None) -> None:
        if plant.needs_controller and controller is None:
            raise ValueError(f"controller: plant {plant.name!r} needs a balance controller")
        self.plant = plant
        self.controller = controller
        if isinstance(reference, ReferenceSource):
            self.reference = reference
        elif callable(reference):
            self.reference = _FunctionReference(reference)
        else:
            v, w = reference
            self.reference = ConstantReference(v, w)
        self.config = config or SimConfig()
        self.sensors = sensors or IdealSensors()
        self.meta = dict(meta or {})
        self._state: np.ndarray | None = None

    # ------------------------------------------------------------------ stepping
    def reset(self, state0: WIPState | np.ndarray | None = None) -> np.ndarray:
        """Start a run from ``state0``; returns a copy of the initial state."""
        cfg = self.config
        s = state0.to_array() if isinstance(state0, WIPState) else (
            np.zeros(N_STATE) if state0 is None else np.array(state0, dtype=float))
        if s.shape != (N_STATE,) or not np.all(np.isfinite(s)):
            raise ValueError(f"state0: expected {N_STATE} finite values {STATE_NAMES}, got {s}")
        self._state = s
        self._rng = np.random.default_rng(cfg.seed)
        if hasattr(self.plant, "reset"):  # plants with memory (motor lag, pushes)
            self.plant.reset()
        if hasattr(self.controller, "reset"):
            self.controller.reset()
        self.reference.reset(self._rng)
        self.sensors.reset(self._rng)
        self._k = 0
        self._ref = np.zeros(2)
        self._u_cmd = np.zeros(2)
        self._u = np.zeros(2)
        self._ctrl_info: dict[str, float] = {}
        nrec = cfg.n_steps // cfg.record_every + 2
        self._rec_t = np.empty(nrec)
        self._rec_s = np.empty((nrec, N_STATE))
        self._rec_ucmd = np.empty((nrec, 2))
        self._rec_u = np.empty((nrec, 2))
        self._rec_ref = np.empty((nrec, 2))
        self._rec_info: dict[str, np.ndarray] = {}
        self._nrec = 0
        self._frames: dict[str, list[float]] = {"t": []}
        self.status: str | None = None
        self.message = ""
        return s.copy()

    @property
    def t(self) -> float:
        """Current simulation time [s]."""
        return self._k * self.config.dt

    @property
    def state(self) -> np.ndarray:
        """A copy of the current true plant state."""
        if self._state is None:
            raise RuntimeError("Simulator.reset() must be called before stepping")
        return self._state.copy()

    def step(self) -> str | None:
        """Advance one plant step; returns the end status once the run has ended."""
        if self._state is None:
            raise RuntimeError("Simulator.reset() must be called before stepping")
        if self.status is not None:
            return self.status
        cfg, s, k = self.config, self._state, self._k
        t = k * cfg.dt
        if k % cfg.frame_every == 0:
            upd = self.reference.update(t, s)
            self._ref[0], self._ref[1] = upd.v_d, upd.omega_d
            self._record_frame(t, upd)
            if upd.status is not None:
                return self._finish(upd.status, upd.message or f"{upd.status} at t = {t:.3f} s")
        if k % cfg.control_every == 0:
            self._control(t, s)
            if self.status is not None:
                return self.status
        if k % cfg.record_every == 0:
            self._record(t, s)
        try:
            self.plant.step(s, self._u, cfg.dt)
        except (ValueError, OverflowError):  # math.sin(inf) and the like: the step blew up
            big = np.flatnonzero(~(np.abs(s) < 1e100))  # s is still the pre-step state
            bad = STATE_NAMES[int(big[0])] if len(big) else "state"
            return self._finish("diverged", f"non-finite {bad} at t = {(k + 1) * cfg.dt:.6g} s "
                                "(overflow in the plant step)", record=False)
        self._k = k = k + 1
        t = k * cfg.dt
        if not np.isfinite(s).all():
            bad = STATE_NAMES[int(np.flatnonzero(~np.isfinite(s))[0])]
            return self._finish("diverged", f"non-finite {bad} at t = {t:.6g} s", record=False)
        if self.plant.fell(s, cfg.fall_limit):
            return self._finish("fell", f"|rho| = {abs(s[3]):.3f} rad > fall_limit "
                                f"{cfg.fall_limit} at t = {t:.3f} s")
        if k >= cfg.n_steps:
            if self.reference.has_goal:
                return self._finish("timeout", f"goal not reached in {cfg.duration:g} s")
            return self._finish("completed", f"ran {cfg.duration:g} s")
        return None

    def run(self, state0: WIPState | np.ndarray | None = None) -> SimResult:
        """Reset, step to an end status, and return the result."""
        self.reset(state0)
        step = self.step
        # a diverging run ends with status "diverged" naming the field; numpy's overflow
        # warnings on the way there would only repeat that
        with np.errstate(over="ignore", invalid="ignore"):
            while step() is None:
                pass
        return self.result()

    # ------------------------------------------------------------------ internals
    def _control(self, t: float, s: np.ndarray) -> None:
        v_d, w_d = self._ref
        if self.controller is None:
            u_cmd = (v_d, w_d)
            info: dict[str, float] = {}
        else:
            out = self.controller(t, self.sensors.measure(t, s), v_d, w_d)
            u_cmd = (out[0], out[1])
            info = out[2] if len(out) > 2 else {}
        self._u_cmd[0], self._u_cmd[1] = u_cmd
        if not (math.isfinite(self._u_cmd[0]) and math.isfinite(self._u_cmd[1])):
            bad = self.plant.input_names[0 if not math.isfinite(self._u_cmd[0]) else 1]
            self._record(t, s)
            self._finish("diverged", f"controller returned non-finite {bad} at t = {t:.6g} s",
                         record=False)
            return
        self._u = self.plant.saturate(self._u_cmd)
        self._ctrl_info = info

    def _record(self, t: float, s: np.ndarray) -> None:
        i = self._nrec
        self._rec_t[i] = t
        self._rec_s[i] = s
        self._rec_ucmd[i] = self._u_cmd
        self._rec_u[i] = self._u
        self._rec_ref[i] = self._ref
        for key, val in self._ctrl_info.items():
            arr = self._rec_info.get(key)
            if arr is None:
                arr = self._rec_info[key] = np.full(len(self._rec_t), np.nan)
            arr[i] = val
        self._nrec = i + 1

    def _record_frame(self, t: float, upd: ReferenceUpdate) -> None:
        fr = self._frames
        n = len(fr["t"])
        fr["t"].append(t)
        for key, val in (upd.info or {}).items():
            col = fr.get(key)
            if col is None:
                col = fr[key] = [math.nan] * n
            col.append(val)
        for col in fr.values():
            if len(col) < n + 1:
                col.append(math.nan)

    def end(self, status: str, message: str) -> str:
        """End the run now with ``status`` (e.g. an environment's own goal test), recording
        the current state; later :meth:`step` calls return this status."""
        if status not in STATUSES:
            raise ValueError(f"status = {status!r}: allowed {', '.join(STATUSES)}")
        if self.status is None:
            self._finish(status, message)
        return self.status

    def _finish(self, status: str, message: str, record: bool = True) -> str:
        if record:
            self._record(self._k * self.config.dt, self._state)
        self.status, self.message = status, message
        return status

    def result(self) -> SimResult:
        """The record so far (complete once :meth:`step` has returned a status)."""
        n = self._nrec
        frames = {k: np.asarray(v, dtype=float) for k, v in self._frames.items()}
        meta = dict(self.meta)
        meta.setdefault("config", self.config.to_dict())
        meta.setdefault("plant", self.plant.name)
        if hasattr(self.plant, "params"):
            meta.setdefault("robot", self.plant.params.to_dict())
        return SimResult(status=self.status or "running", message=self.message,
                         t=self._rec_t[:n].copy(), states=self._rec_s[:n].copy(),
                         u_cmd=self._rec_ucmd[:n].copy(), u=self._rec_u[:n].copy(),
                         ref=self._rec_ref[:n].copy(),
                         info={k: v[:n].copy() for k, v in self._rec_info.items()},
                         frames=frames, meta=meta, input_names=tuple(self.plant.input_names))


def simulate(plant: Any, controller: Any = None, state0: WIPState | np.ndarray | None = None,
             reference: Any = (0.0, 0.0), config: SimConfig | None = None,
             engine: str = "python", **kwargs: Any) -> SimResult:
    """Run one closed loop to its end status (a shorthand for ``Simulator(...).run``).

    ``engine="compiled"`` runs the same loop in the numba kernel of
    :mod:`wipservo.sim.compiled` (built-in plants, controllers and references only);
    ``"auto"`` uses it when the components allow and the Python loop otherwise.
    """
    if engine != "python":
        from .compiled import run_compiled, supports_compiled

        if engine not in ("compiled", "auto"):
            raise ValueError(f"engine = {engine!r}: allowed 'python', 'compiled', 'auto'")
        if engine == "compiled" or supports_compiled(plant, controller, reference, **kwargs):
            return run_compiled(plant, controller, reference, config, state0, **kwargs)
    return Simulator(plant, controller, reference, config, **kwargs).run(state0)
