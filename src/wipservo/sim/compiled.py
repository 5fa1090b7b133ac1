"""The compiled drivers of the one tick: a single recorded run and a parallel batch.

Both drive :func:`wipservo.sim.episode.tick` compiled by numba (:mod:`wipservo.sim._jit`),
the same source the interpreted :class:`~wipservo.sim.Simulator` runs, so the results
are the same bits, noise included (the generator's state is part of the episode state).

Compiled components: the plants :class:`~wipservo.sim.WIPPlant`,
:class:`~wipservo.sim.ActuatedWIPPlant` (motor lag, torque limit, pushes, slope) and
:class:`~wipservo.sim.UnicyclePlant`; the controllers
:class:`~wipservo.control.lqr.LQRController` (all reference variants, CARE or DARE
gains), :class:`~wipservo.control.pfl.PFLController` (all modes and variants) and any
numba-jitted function ``(t, measured_state, v_d, omega_d) -> (tau_l, tau_r)``; the
sensors :class:`~wipservo.sim.IdealSensors` and :class:`~wipservo.sim.NoisySensors`;
the references: constants and :class:`~wipservo.sim.VisualServoSource` with the
:class:`~wipservo.control.servo.SwitchedServoController` (FINAL variants A and B, every
feature method, the theta_tilde tracker, every :class:`~wipservo.sim.VisionNoise`
option). Anything else runs interpreted (``engine="auto"`` falls back to it).

Examples
--------
>>> from wipservo import WIPParams
>>> from wipservo.control.pfl import PFLController
>>> from wipservo.sim import SimConfig, WIPPlant, WIPState
>>> from wipservo.sim.compiled import run_compiled
>>> p = WIPParams()
>>> res = run_compiled(WIPPlant(p), PFLController(p), (0.5, 0.0), SimConfig(duration=2.0),
...                    WIPState(rho=0.05))
>>> res.status
'completed'
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..control.servo import M_MODE, M_SWITCHES, MODE_NAMES
from ..dynamics.state import N_STATE, WIPState
from ..errors import InputError
from . import layout as lay
from .config import SimConfig
from .episode import end_message, init_state, new_records
from .outcome import ENGINES, result_from_arrays, state_array
from .pack import Episode, NotCompilableError, build_episode
from .result import STATUSES, SimResult

__all__ = ["NotCompilableError", "compile_reason", "supports_compiled", "pack_episode",
           "run_compiled", "run_batch", "run_batch_packed", "BatchResult", "warmup",
           "ENGINES"]


def _jit() -> Any:
    """The compiled kernels (numba is loaded on first use)."""
    from . import _jit

    return _jit


def compile_reason(plant: Any, controller: Any = None, reference: Any = (0.0, 0.0),
                   sensors: Any = None) -> str | None:
    """Why a run cannot use the compiled engine, or ``None`` when it can."""
    return build_episode(plant, controller, reference, SimConfig(), sensors).compile_reason()


def supports_compiled(plant: Any, controller: Any = None, reference: Any = (0.0, 0.0),
                      sensors: Any = None, meta: Any = None) -> bool:
    """True when every component has a compiled form (see :func:`compile_reason`)."""
    return compile_reason(plant, controller, reference, sensors) is None


def pack_episode(plant: Any, controller: Any = None, reference: Any = (0.0, 0.0),
                 config: SimConfig | None = None, *, sensors: Any = None) -> Episode:
    """The packed episode of a run, for the compiled engine.

    Raises
    ------
    NotCompilableError
        When a component has no compiled form (the message names it).
    """
    ep = build_episode(plant, controller, reference, config, sensors)
    reason = ep.compile_reason()
    if reason is not None:
        raise NotCompilableError(reason)
    return ep


def run_compiled(plant: Any, controller: Any = None, reference: Any = (0.0, 0.0),
                 config: SimConfig | None = None,
                 state0: WIPState | np.ndarray | None = None, *, sensors: Any = None,
                 meta: dict[str, Any] | None = None) -> SimResult:
    """Run one closed loop compiled; the same :class:`SimResult`, bit for bit, as
    ``Simulator(plant, controller, reference, config, sensors).run(state0)``.

    Returns
    -------
    SimResult
        ``meta["engine"] == "compiled"``.

    Raises
    ------
    NotCompilableError
        For a component without a compiled form (the message names it).
    """
    cfg = config or SimConfig()
    ep = pack_episode(plant, controller, reference, cfg, sensors=sensors)
    X = init_state(ep.P, ep.I, state_array(state0), cfg.seed)
    rec, frames = new_records(ep.P, ep.I)
    for obj in (plant, controller):
        if hasattr(obj, "reset") and not hasattr(obj, "py_func"):
            obj.reset()
    _jit().run_episode_hooks(ep.P, ep.I, X, rec, frames, ep.jit_controller, ep.jit_camera)
    _leave_servo(ep, X)
    res = result_from_arrays(ep, X, rec, frames, cfg, dict(meta or {}), plant)
    res.meta["engine"] = "compiled"
    return res


def _leave_servo(ep: Episode, X: np.ndarray) -> None:
    """Leave the servo controller object in its end mode, as an interactive user expects."""
    src = ep.components["reference"]
    servo = getattr(src, "servo", None)
    if X[lay.X_SERVO_RAN] != 0.0 and hasattr(servo, "m"):
        servo.m[:] = X[lay.X_SERVO:lay.X_SERVO + len(servo.m)]


# --------------------------------------------------------------------------- batch
@dataclass
class BatchResult:
    """Outcome of N compiled episodes (no time series; replay one with :func:`run_compiled`).

    Attributes
    ----------
    status : ndarray of str, shape (N,)
        End status of each episode (one of ``STATUSES``).
    status_code : ndarray of int, shape (N,)
        Index of the status in ``STATUSES``.
    message : ndarray of str, shape (N,)
        The end message of each episode (as :class:`SimResult` has it).
    t_end : ndarray, shape (N,)
        Time of the last record [s] (``SimResult.t_end``).
    max_abs_rho, rms_rho, max_abs_tau : ndarray, shape (N,)
        ``SimResult.summary()`` metrics over the records.
    final_state : ndarray, shape (N, 9)
        Plant state at the end (the non-finite one for ``diverged``).
    servo_mode : ndarray of str, shape (N,)
        Final mode of the switched servo controller ("" without one).
    switches : ndarray, shape (N,)
        Mode switches of the servo controller (nan without one).
    n_steps : ndarray of int, shape (N,)
        Plant steps taken.
    final_frame : ndarray, shape (N, 13)
        The last frame's measurement, columns ``layout.FRAME_MEAS`` (beta, beta_true, r,
        r_true, theta_err, theta_err_true, n_visible, rho_meas, rho_true, v_meas,
        v_true, omega_meas, omega_true; nan without a camera).
    episode_state : ndarray, shape (N, n_x)
        The final episode states ``X`` (:mod:`wipservo.sim.layout`).
    wall_s : float
        Kernel wall time [s].
    """

    status: np.ndarray
    status_code: np.ndarray
    message: np.ndarray
    t_end: np.ndarray
    max_abs_rho: np.ndarray
    rms_rho: np.ndarray
    max_abs_tau: np.ndarray
    final_state: np.ndarray
    servo_mode: np.ndarray
    switches: np.ndarray
    n_steps: np.ndarray
    final_frame: np.ndarray
    episode_state: np.ndarray
    wall_s: float = 0.0
    extra: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.status)

    def counts(self) -> dict[str, int]:
        """Number of episodes per status."""
        return {s: int(np.sum(self.status == s)) for s in STATUSES if np.any(self.status == s)}

    @property
    def steps_per_second(self) -> float:
        """Plant steps (all episodes) per wall second of the kernel."""
        return float(self.n_steps.sum()) / self.wall_s if self.wall_s > 0 else math.nan


def _per_episode(x: Any, n: int, is_list: bool) -> list[Any]:
    return list(x) if is_list else [x] * n


def run_batch(plant: Any, controller: Any = None, reference: Any = (0.0, 0.0),
              config: SimConfig | None = None,
              states0: np.ndarray | Sequence[WIPState] | None = None, *,
              n: int | None = None, seeds: Sequence[int] | None = None,
              sensors: Any = None, parallel: bool = True) -> BatchResult:
    """Run N independent compiled episodes (lanes) in parallel.

    Parameters
    ----------
    plant, controller, config, sensors : object or list of N objects
        One for all episodes, or a list with one per episode (parameter or gain sweeps).
    reference : tuple, source, or list of N
        As for :class:`~wipservo.sim.Simulator`; a *list* of N gives one per episode (a
        tuple is one constant command).
    states0 : array_like, shape (N, 9), or list of WIPState, optional
        Initial states; zeros when omitted (then ``n`` or a list argument sets N).
    n : int, optional
        Number of episodes when no argument has one entry per episode.
    seeds : sequence of int, optional
        Per-episode seeds (override ``config.seed``): lane i draws the noise of a single
        run with ``config.seed = seeds[i]``.
    parallel : bool
        ``prange`` over the episodes (all cores); ``False`` runs them on one thread.

    Returns
    -------
    BatchResult
        Episode i equals ``run_compiled`` with episode i's inputs and seed.
    """
    lists = {name: isinstance(x, list) for name, x in
             (("plant", plant), ("controller", controller), ("reference", reference),
              ("config", config), ("sensors", sensors))}
    if states0 is not None:
        S0 = np.array([state_array(s) for s in states0]) if not isinstance(
            states0, np.ndarray) else np.array(states0, dtype=float)
        if S0.ndim != 2 or S0.shape[1] != N_STATE or not np.all(np.isfinite(S0)):
            raise InputError(f"states0: expected shape (N, {N_STATE}) finite, got {S0.shape}")
        n_ep = S0.shape[0]
    else:
        lens = [len(x) for x, is_list in zip((plant, controller, reference, config, sensors),
                                             lists.values(), strict=True) if is_list]
        lens += [len(seeds)] if seeds is not None else []
        n_ep = n if n is not None else (lens[0] if lens else 1)
        S0 = np.zeros((n_ep, N_STATE))
    plants = _per_episode(plant, n_ep, lists["plant"])
    ctrls = _per_episode(controller, n_ep, lists["controller"])
    refs = _per_episode(reference, n_ep, lists["reference"])
    cfgs = _per_episode(config or SimConfig(), n_ep, lists["config"])
    sens = _per_episode(sensors, n_ep, lists["sensors"])
    if seeds is not None and len(seeds) != n_ep:
        raise InputError(f"seeds: expected {n_ep} seeds, got {len(seeds)}")
    packed: dict[tuple[int, ...], Episode] = {}
    eps: list[Episode] = []
    for i in range(n_ep):
        key = (id(plants[i]), id(ctrls[i]), id(refs[i]), id(cfgs[i]), id(sens[i]))
        if key not in packed:
            packed[key] = pack_episode(plants[i], ctrls[i], refs[i], cfgs[i], sensors=sens[i])
        eps.append(packed[key])
    seed_list = [cfgs[i].seed if seeds is None else int(seeds[i]) for i in range(n_ep)]
    return run_batch_packed(eps, S0, seed_list, durations=[c.duration for c in cfgs],
                            parallel=parallel)


def run_batch_packed(episodes: Sequence[Episode], S0: np.ndarray, seeds: Sequence[int], *,
                     durations: Sequence[float] | None = None,
                     parallel: bool = True) -> BatchResult:
    """Run packed episodes (lanes with their own parameters, states and seeds).

    Parameters
    ----------
    episodes : sequence of Episode
        One per lane (:func:`pack_episode`); their ``P`` rows may be edited (gains).
    S0 : ndarray, shape (N, 9)
    seeds : sequence of int
        The lanes' run seeds.
    durations : sequence of float, optional
        For the end messages (default: from the step count).
    parallel : bool
        Use all cores (``prange``).
    """
    n = len(episodes)
    S0 = np.ascontiguousarray(S0, dtype=float)
    if S0.shape != (n, N_STATE) or len(seeds) != n:
        raise InputError(f"run_batch_packed: {n} episodes, S0 {S0.shape}, {len(seeds)} seeds")
    jits = {(id(ep.jit_controller), ep.jit_camera) for ep in episodes}
    if len(jits) > 1:
        raise InputError("run_batch_packed: all lanes must share the jitted controller "
                         "and the camera model")
    n_p = max(len(ep.P) for ep in episodes)
    xs = [init_state(ep.P, ep.I, S0[i], seeds[i]) for i, ep in enumerate(episodes)]
    n_x = max(len(x) for x in xs)
    PP = np.zeros((n, n_p))
    II = np.stack([ep.I for ep in episodes])
    XX = np.zeros((n, n_x))
    for i, ep in enumerate(episodes):
        PP[i, :len(ep.P)] = ep.P
        XX[i, :len(xs[i])] = xs[i]
    J = _jit()
    t0 = time.perf_counter()
    ctrl = episodes[0].jit_controller if n else None
    cam = episodes[0].jit_camera if n else None
    (J.run_batch_kernel if parallel else J.run_batch_serial)(PP, II, XX, ctrl, cam)
    wall = time.perf_counter() - t0
    codes = XX[:, lay.X_STATUS].astype(int)
    nrec = XX[:, lay.X_NREC]
    with np.errstate(invalid="ignore", divide="ignore"):
        rms = np.where(nrec > 0, np.sqrt(XX[:, lay.X_SUM_RHO2] / np.maximum(nrec, 1)), 0.0)
    ran = XX[:, lay.X_SERVO_RAN] != 0.0
    modes = np.array([MODE_NAMES[int(m)] if r else "" for m, r in
                      zip(XX[:, lay.X_SERVO + M_MODE], ran, strict=True)])
    switches = np.where(ran, XX[:, lay.X_SERVO + M_SWITCHES], np.nan)
    durs = durations if durations is not None else [
        float(ep.I[lay.I_N_STEPS] * ep.P[lay.P_DT]) for ep in episodes]
    msgs = np.array([end_message(ep.P, ep.I, XX[i], durs[i], ep.input_names)
                     for i, ep in enumerate(episodes)])
    return BatchResult(status=np.array([STATUSES[c] for c in codes]), status_code=codes,
                       message=msgs,
                       t_end=np.where(nrec > 0, XX[:, lay.X_LAST_T], 0.0),
                       max_abs_rho=XX[:, lay.X_MAX_RHO].copy(), rms_rho=rms,
                       max_abs_tau=XX[:, lay.X_MAX_TAU].copy(),
                       final_state=XX[:, lay.X_S:lay.X_S + 9].copy(), servo_mode=modes,
                       switches=switches, n_steps=XX[:, lay.X_K].astype(np.int64),
                       final_frame=XX[:, lay.X_FMEAS:lay.X_FMEAS + lay.N_FMEAS].copy(),
                       episode_state=XX,
                       wall_s=wall)


# --------------------------------------------------------------------------- compilation
def warmup() -> dict[str, float]:
    """Load (or compile) every kernel (:func:`wipservo.sim.precompile.compile_all`) and run
    the episode and batch kernels once; seconds spent per step.

    With numba's on-disk cache (``cache=True``, in ``__pycache__`` or ``NUMBA_CACHE_DIR``)
    a second process only loads them.
    """
    from ..control.pfl import PFLController
    from ..params import WIPParams
    from .plants import WIPPlant
    from .precompile import compile_all

    out = compile_all()
    p = WIPParams()
    cfg = SimConfig(duration=0.01)
    t0 = time.perf_counter()
    run_compiled(WIPPlant(p), PFLController(p), (0.0, 0.0), cfg)
    out["run_episode"] = time.perf_counter() - t0
    ep = pack_episode(WIPPlant(p), PFLController(p), (0.0, 0.0), cfg)
    for name, par in (("run_batch_kernel", True), ("run_batch_serial", False)):
        t0 = time.perf_counter()
        run_batch_packed([ep], np.zeros((1, N_STATE)), [0], parallel=par)
        out[name] = time.perf_counter() - t0
    return out
