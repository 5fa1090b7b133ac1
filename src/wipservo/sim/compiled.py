"""The compiled engine: the closed loop of :class:`~wipservo.sim.Simulator` as one numba
kernel, and a parallel batch of independent episodes.

Supported components (anything else stays on the Python path):

* plant: :class:`~wipservo.sim.WIPPlant`, :class:`~wipservo.sim.UnicyclePlant`;
* controller: :class:`~wipservo.control.lqr.LQRController` (references integrated,
  velocity, literal; CARE or DARE gains), :class:`~wipservo.control.pfl.PFLController`
  (velocity / zero_input, exact / paper_literal), or ``None`` for the unicycle;
* reference: a constant ``(v_d, omega_d)`` or :class:`~wipservo.sim.ConstantReference`,
  or :class:`~wipservo.sim.VisualServoSource` with the
  :class:`~wipservo.control.servo.SwitchedServoController` (FINAL variant A), feature
  methods ``exact``, ``first_order``, ``raw``/``h_only``, theta from the image or true,
  with or without :class:`~wipservo.sim.VisionNoise`;
* sensors: ideal.

Without noise the compiled run equals the Python run bit for bit (states, inputs,
references, diagnostics, frames, status, message). With noise the kernel draws from
numba's generator seeded with ``config.seed``: the same seed gives the same bits in the
compiled engine (single run and batch alike), but a different realisation from the
Python engine's ``numpy.random.Generator``.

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
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..control.lqr import REFERENCE_VARIANTS, LQRController
from ..control.pfl import PFLController
from ..control.servo import MODE_NAMES, SwitchedServoController
from ..dynamics.state import N_STATE, STATE_NAMES, WIPState
from .config import SimConfig
from .plants import UnicyclePlant, WIPPlant
from .result import STATUSES, SimResult
from .simulator import ConstantReference, IdealSensors, ReferenceSource

__all__ = ["NotCompilableError", "compile_reason", "supports_compiled", "pack_episode",
           "run_compiled", "run_batch", "run_batch_packed", "simd_reason", "BatchResult", "warmup",
           "ENGINES"]

ENGINES = ("python", "compiled", "auto")

_LQR_INFO = ("rho_d", "saturated", "theta_r_ref", "theta_l_ref", "tau_sum_raw")
_PFL_INFO = ("rho_d", "alpha", "h21", "h22", "h21_guard", "saturated", "tau_sum_raw")
_FRAME_BASE = ("beta", "beta_true", "r", "r_true", "theta_err", "theta_err_true",
               "n_visible", "rho_meas") + tuple(
    f"{p}{i}" for i in range(5) for p in ("h", "n", "hc", "nc"))
_FRAME_SERVO = ("mode", "beta_t", "d", "v_d", "omega_d")


class NotCompilableError(TypeError):
    """The components of a run are outside what the compiled kernel implements."""


def _k():
    """The kernel module (imported on first use: numba is only loaded when needed)."""
    from . import _kernel

    return _kernel


# --------------------------------------------------------------------------- packing
def _reference_source(reference: Any) -> Any:
    if isinstance(reference, ReferenceSource):
        return reference
    if callable(reference):
        raise NotCompilableError("reference: a function of time runs on the Python engine only")
    v, w = reference
    return ConstantReference(v, w)


def compile_reason(plant: Any, controller: Any = None, reference: Any = (0.0, 0.0),
                   sensors: Any = None) -> str | None:
    """Why a run cannot use the compiled engine, or ``None`` when it can."""
    try:
        pack_episode(plant, controller, reference, SimConfig(), sensors=sensors)
    except NotCompilableError as exc:
        return str(exc)
    return None


def supports_compiled(plant: Any, controller: Any = None, reference: Any = (0.0, 0.0),
                      sensors: Any = None, meta: Any = None) -> bool:
    """True when :func:`run_compiled` implements these components (see :func:`compile_reason`)."""
    return compile_reason(plant, controller, reference, sensors) is None


def pack_episode(plant: Any, controller: Any = None, reference: Any = (0.0, 0.0),
                 config: SimConfig | None = None, *, sensors: Any = None
                 ) -> tuple[np.ndarray, np.ndarray]:
    """The flat (int64, float64) description of one episode for the kernels.

    Parameters
    ----------
    plant, controller, reference, config, sensors
        As for :class:`~wipservo.sim.Simulator`.

    Returns
    -------
    ip : ndarray of int64, shape (``_kernel.N_I``,)
    fp : ndarray of float64, shape (``_kernel.N_F``,)
        Layouts: the ``I_*`` and ``F_*`` constants of :mod:`wipservo.sim._kernel`. Rows
        of these may be edited (e.g. gains) and stacked for :func:`run_batch_packed`.

    Raises
    ------
    NotCompilableError
        When a component is not one the kernel implements (the message says which).
    """
    K = _k()
    cfg = config or SimConfig()
    if sensors is not None and type(sensors) is not IdealSensors:
        raise NotCompilableError("sensors: only ideal sensors are compiled")
    ip = np.zeros(K.N_I, dtype=np.int64)
    fp = np.zeros(K.N_F)
    # plant
    if type(plant) is WIPPlant:
        ip[K.I_PLANT] = K.PLANT_WIP
        fp[K.F_PA:K.F_PA + K.N_PA] = plant.pa
        fp[K.F_TAU_PLANT] = float(plant.limit)
        fp[K.F_UNI:K.F_UNI + 4] = (1.0, 1.0, math.inf, math.inf)
    elif type(plant) is UnicyclePlant:
        ip[K.I_PLANT] = K.PLANT_UNICYCLE
        fp[K.F_UNI:K.F_UNI + 4] = (plant.R, plant.W, plant.v_limit, plant.omega_limit)
        fp[K.F_TAU_PLANT] = math.inf
    else:
        raise NotCompilableError(f"plant: {type(plant).__name__} is not compiled "
                            "(WIPPlant and UnicyclePlant are)")
    # controller
    fp[K.F_CPA:K.F_CPA + K.N_PA] = fp[K.F_PA:K.F_PA + K.N_PA]
    if controller is None:
        if plant.needs_controller:
            raise ValueError(f"controller: plant {plant.name!r} needs a balance controller")
        ip[K.I_CTRL] = K.CTRL_NONE
    elif type(plant) is not WIPPlant:
        raise NotCompilableError("controller: the compiled unicycle takes no balance controller")
    elif type(controller) is LQRController:
        ip[K.I_CTRL] = K.CTRL_LQR
        ip[K.I_LQR_REF] = REFERENCE_VARIANTS.index(controller.reference)
        fp[K.F_CPA:K.F_CPA + K.N_PA] = controller._pa
        fp[K.F_K:K.F_K + 12] = np.asarray(controller.K, dtype=float).reshape(12)
        fp[K.F_TAU_CTRL] = controller._tau_max
    elif type(controller) is PFLController:
        ip[K.I_CTRL] = K.CTRL_PFL
        ip[K.I_PFL_ZERO] = int(controller._zero)
        ip[K.I_PFL_LITERAL] = int(controller._literal)
        fp[K.F_CPA:K.F_CPA + K.N_PA] = controller._pa
        fp[K.F_TAU_CTRL] = controller._tau_max
        fp[K.F_K1:K.F_KOMEGA + 1] = (controller.K1, controller.K2, controller.k_rho,
                                     controller.rho_max, controller.k_omega)
    else:
        raise NotCompilableError(f"controller: {type(controller).__name__} is not compiled "
                            "(LQRController and PFLController are); use engine='python'")
    # reference
    src = _reference_source(reference)
    from .visual import VisualServoSource

    if type(src) is ConstantReference:
        ip[K.I_REF] = K.REF_CONSTANT
        fp[K.F_CONST_V], fp[K.F_CONST_W] = src.v_d, src.omega_d
    elif type(src) is VisualServoSource:
        servo = src.servo
        if type(servo) is not SwitchedServoController or servo.params.final != "A":
            raise NotCompilableError("reference: the compiled visual servo needs "
                                "SwitchedServoController with FINAL variant A")
        ip[K.I_REF] = K.REF_VISUAL
        ip[K.I_METHOD] = {"exact": K.METHOD_EXACT, "first_order": K.METHOD_FIRST_ORDER,
                          "raw": K.METHOD_RAW, "h_only": K.METHOD_RAW}[src.method]
        ip[K.I_THETA_TRUE] = int(src.theta_source == "true")
        nz = src.noise
        ip[K.I_LATENCY] = nz.latency_frames
        ip[K.I_NOISE] = int(bool(nz.pixel_std or nz.range_std or nz.pitch_std or nz.dropout))
        fp[K.F_G:K.F_G + len(servo.g)] = servo.g
        fp[K.F_PTS:K.F_PTS + 15] = np.asarray(src.points, dtype=float).reshape(15)
        cam, lm = src.camera, src.landmark
        fp[K.F_LAM], fp[K.F_AXLE], fp[K.F_MOUNT] = (cam.focal_px, src.robot.wheel_radius,
                                                    cam.mount_height)
        fp[K.F_HMIN], fp[K.F_HMAX] = src.h_lim
        fp[K.F_NMIN], fp[K.F_NMAX] = src.n_lim
        fp[K.F_LX], fp[K.F_LY] = lm.position_xy
        fp[K.F_FACING], fp[K.F_SIZE] = lm.facing, lm.size
        fp[K.F_LOST_TIMEOUT] = src.lost_timeout
        fp[K.F_PIX_STD], fp[K.F_RANGE_STD] = nz.pixel_std, nz.range_std
        fp[K.F_PITCH_STD], fp[K.F_DROPOUT] = nz.pitch_std, nz.dropout
        tr = src.theta_tracking
        fp[K.F_TR_ON] = float(tr.enabled)
        fp[K.F_TR_SIGMA_B] = tr.bearing_std(nz, cam.focal_px)
        fp[K.F_TR_PROC], fp[K.F_TR_QMIN] = tr.process_std, tr.min_quality
        fp[K.F_TR_GATE], fp[K.F_TR_LLR] = tr.gate, tr.llr_lock
        fp[K.F_TR_MAXACQ] = float(tr.max_acquire_frames)
    else:
        raise NotCompilableError(f"reference: {type(src).__name__} is not compiled "
                            "(constants and VisualServoSource are)")
    ip[K.I_HAS_GOAL] = int(bool(src.has_goal))
    # configuration
    ip[K.I_N_STEPS] = cfg.n_steps
    ip[K.I_CONTROL_EVERY] = cfg.control_every
    ip[K.I_FRAME_EVERY] = cfg.frame_every
    ip[K.I_RECORD_EVERY] = cfg.record_every
    ip[K.I_SEED] = cfg.seed
    fp[K.F_DT] = cfg.dt
    fp[K.F_FALL] = cfg.fall_limit
    return ip, fp


def _state_array(state0: WIPState | np.ndarray | None) -> np.ndarray:
    s = state0.to_array() if isinstance(state0, WIPState) else (
        np.zeros(N_STATE) if state0 is None else np.array(state0, dtype=float))
    if s.shape != (N_STATE,) or not np.all(np.isfinite(s)):
        raise ValueError(f"state0: expected {N_STATE} finite values {STATE_NAMES}, got {s}")
    return s


# --------------------------------------------------------------------------- one run
def run_compiled(plant: Any, controller: Any = None, reference: Any = (0.0, 0.0),
                 config: SimConfig | None = None,
                 state0: WIPState | np.ndarray | None = None, *, sensors: Any = None,
                 meta: dict[str, Any] | None = None) -> SimResult:
    """Run one closed loop in the compiled kernel; the same :class:`SimResult` as
    ``Simulator(plant, controller, reference, config).run(state0)``.

    Parameters
    ----------
    plant, controller, reference, config, sensors, meta
        As for :class:`~wipservo.sim.Simulator` (see the module docstring for what is
        supported).
    state0 : WIPState or ndarray, optional
        Initial state (zeros by default).

    Returns
    -------
    SimResult
        ``meta["engine"] == "compiled"``.

    Raises
    ------
    NotCompilableError
        For components the kernel does not implement.
    """
    K = _k()
    cfg = config or SimConfig()
    ip, fp = pack_episode(plant, controller, reference, cfg, sensors=sensors)
    s0 = _state_array(state0)
    if hasattr(controller, "reset"):
        controller.reset()
    nrec = cfg.n_steps // cfg.record_every + 2
    nfr = cfg.n_steps // cfg.frame_every + 2
    rec_t = np.empty(nrec)
    rec_s = np.empty((nrec, N_STATE))
    rec_ucmd = np.empty((nrec, 2))
    rec_u = np.empty((nrec, 2))
    rec_ref = np.empty((nrec, 2))
    rec_info = np.empty((nrec, K.N_INFO))
    frames = np.empty((nfr, K.N_FRAME_COLS))
    summ = np.empty(K.N_SUMMARY)
    s_out = np.empty(N_STATE)
    diag = np.empty(K.N_DIAG)
    K.run_episode(ip, fp, s0, rec_t, rec_s, rec_ucmd, rec_u, rec_ref, rec_info, frames, summ,
                  s_out, diag)
    n, nf = int(summ[K.S_N_REC]), int(summ[K.S_N_FRAMES])
    status = STATUSES[int(summ[K.S_STATUS])]
    info: dict[str, np.ndarray] = {}
    if summ[K.S_INFO_SEEN]:
        names = {K.CTRL_LQR: _LQR_INFO, K.CTRL_PFL: _PFL_INFO}.get(int(ip[K.I_CTRL]), ())
        info = {name: rec_info[:n, i].copy() for i, name in enumerate(names)}
    frame_cols = {"t": frames[:nf, 0].copy()}
    if ip[K.I_REF] == K.REF_VISUAL:
        names = _FRAME_BASE + (_FRAME_SERVO if summ[K.S_SERVO_RAN] else ())
        frame_cols.update({name: frames[:nf, 1 + i].copy() for i, name in enumerate(names)})
    src = _reference_source(reference)
    _sync_objects(controller, src, summ)
    res_meta = dict(meta or {})
    res_meta.setdefault("config", cfg.to_dict())
    res_meta.setdefault("plant", plant.name)
    if hasattr(plant, "params"):
        res_meta.setdefault("robot", plant.params.to_dict())
    res_meta["engine"] = "compiled"
    return SimResult(status=status, message=_message(status, plant, src, cfg, rec_s[:n],
                                                     diag),
                     t=rec_t[:n].copy(), states=rec_s[:n].copy(), u_cmd=rec_ucmd[:n].copy(),
                     u=rec_u[:n].copy(), ref=rec_ref[:n].copy(), info=info,
                     frames=frame_cols, meta=res_meta, input_names=tuple(plant.input_names))


def _sync_objects(controller: Any, src: Any, summ: np.ndarray) -> None:
    """Leave the servo controller in its end mode, as the Python run does."""
    K = _k()
    servo = getattr(src, "servo", None)
    if type(servo) is SwitchedServoController and summ[K.S_SERVO_RAN]:
        servo.m[:] = 0.0
        servo.m[K.M_MODE] = summ[K.S_MODE]
        servo.m[K.M_SWITCHES] = summ[K.S_SWITCHES]


def _message(status: str, plant: Any, src: Any, cfg: SimConfig, states: np.ndarray,
             diag: np.ndarray) -> str:
    """The Python engine's message for the end status."""
    K = _k()
    k = int(diag[K.D_K])
    t = k * cfg.dt
    if status == "completed":
        return f"ran {cfg.duration:g} s"
    if status == "timeout":
        return f"goal not reached in {cfg.duration:g} s"
    if status == "done":
        return f"goal reached at t = {t:.2f} s"
    if status == "lost_landmark":
        return (f"landmark centre out of view at t = {t:.2f} s (beta = "
                f"{diag[K.D_VALUE]:.3f} rad, half FOV {src.camera.half_fov_h:.3f})")
    if status == "fell":
        return (f"|rho| = {abs(states[-1, 3]):.3f} rad > fall_limit {cfg.fall_limit} at "
                f"t = {t:.3f} s")
    if diag[K.D_CAUSE] == K.CAUSE_CONTROLLER:
        bad = plant.input_names[int(diag[K.D_INDEX])]
        return f"controller returned non-finite {bad} at t = {t:.6g} s"
    # plant step: Python raises on math.sin(inf) where numba returns nan; replay the step
    s = diag[K.D_SPRE:K.D_SPRE + N_STATE].copy()
    u = diag[K.D_UAPP:K.D_UAPP + 2].copy()
    try:
        plant.step(s, u, cfg.dt)
    except (ValueError, OverflowError):
        pre = diag[K.D_SPRE:K.D_SPRE + N_STATE]
        big = np.flatnonzero(~(np.abs(pre) < 1e100))
        bad = STATE_NAMES[int(big[0])] if len(big) else "state"
        return f"non-finite {bad} at t = {t:.6g} s (overflow in the plant step)"
    return f"non-finite {STATE_NAMES[int(diag[K.D_INDEX])]} at t = {t:.6g} s"


# --------------------------------------------------------------------------- batch
@dataclass
class BatchResult:
    """Outcome of N compiled episodes (no time series; use :func:`run_compiled` to replay).

    Attributes
    ----------
    status : ndarray of str, shape (N,)
        End status of each episode (one of ``STATUSES``).
    status_code : ndarray of int, shape (N,)
        Index of the status in ``STATUSES``.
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
    wall_s : float
        Kernel wall time [s].
    """

    status: np.ndarray
    status_code: np.ndarray
    t_end: np.ndarray
    max_abs_rho: np.ndarray
    rms_rho: np.ndarray
    max_abs_tau: np.ndarray
    final_state: np.ndarray
    servo_mode: np.ndarray
    switches: np.ndarray
    n_steps: np.ndarray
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


def _per_episode(x: Any, n: int, name: str) -> list[Any]:
    if isinstance(x, (list, tuple)) and len(x) == n and name != "reference":
        return list(x)
    if name == "reference" and isinstance(x, list) and len(x) == n:
        return list(x)
    return [x] * n


def run_batch(plant: Any, controller: Any = None, reference: Any = (0.0, 0.0),
              config: SimConfig | None = None,
              states0: np.ndarray | Sequence[WIPState] | None = None, *,
              n: int | None = None, seeds: Sequence[int] | None = None,
              parallel: bool = True, layout: str = "episode") -> BatchResult:
    """Run N independent compiled episodes in parallel.

    Parameters
    ----------
    plant, controller, config : object or list of N objects
        One for all episodes, or one per episode (parameter or gain sweeps).
    reference : tuple, source, or list of N
        As for :class:`~wipservo.sim.Simulator`; a *list* of N gives one per episode (a
        tuple is one constant command).
    states0 : array_like, shape (N, 9), or list of WIPState, optional
        Initial states; zeros when omitted (then ``n`` or a list argument sets N).
    n : int, optional
        Number of episodes when no argument has one entry per episode.
    seeds : sequence of int, optional
        Per-episode seeds (override ``config.seed``; used by the noise models).
    parallel : bool
        ``prange`` over the episodes (all cores); ``False`` runs them on one thread.
    layout : {"episode", "simd", "auto"}
        Kernel layout, see :func:`run_batch_packed` (``"simd"``: the vectorized lockstep
        kernel for balance batches with shared parameters).

    Returns
    -------
    BatchResult
        Episode i equals ``run_compiled`` with episode i's inputs.
    """
    if states0 is not None:
        S0 = np.array([_state_array(s) for s in states0]) if not isinstance(
            states0, np.ndarray) else np.array(states0, dtype=float)
        if S0.ndim != 2 or S0.shape[1] != N_STATE or not np.all(np.isfinite(S0)):
            raise ValueError(f"states0: expected shape (N, {N_STATE}) finite, got {S0.shape}")
        n_ep = S0.shape[0]
    else:
        lens = [len(x) for x in (plant, controller, config, seeds) if isinstance(x, list)]
        lens += [len(reference)] if isinstance(reference, list) else []
        n_ep = n if n is not None else (lens[0] if lens else 1)
        S0 = np.zeros((n_ep, N_STATE))
    plants = _per_episode(plant, n_ep, "plant")
    ctrls = _per_episode(controller, n_ep, "controller")
    refs = _per_episode(reference, n_ep, "reference")
    cfgs = _per_episode(config or SimConfig(), n_ep, "config")
    packed: dict[tuple[int, int, int, int], tuple[np.ndarray, np.ndarray]] = {}
    K = _k()
    IP = np.empty((n_ep, K.N_I), dtype=np.int64)
    FP = np.empty((n_ep, K.N_F))
    for i in range(n_ep):
        key = (id(plants[i]), id(ctrls[i]), id(refs[i]), id(cfgs[i]))
        if key not in packed:
            packed[key] = pack_episode(plants[i], ctrls[i], refs[i], cfgs[i])
        IP[i], FP[i] = packed[key]
    if seeds is not None:
        seeds_arr = np.asarray(seeds, dtype=np.int64)
        if seeds_arr.shape != (n_ep,):
            raise ValueError(f"seeds: expected {n_ep} seeds, got shape {seeds_arr.shape}")
        IP[:, K.I_SEED] = seeds_arr
    return run_batch_packed(IP, FP, S0, parallel=parallel, layout=layout)


def _simd_call(kernel: Any, *args: Any) -> None:
    """Call a SIMD kernel; its first compilation in a process uses 8-wide vectors.

    LLVM picks 256-bit vectors on this AVX-512 CPU ("prefer-vector-width"); 512-bit ones
    are ~1.25x faster for the lockstep kernel. The vector width changes no result (the
    lanes are independent, every operation is the same IEEE operation), so it is set
    only while numba compiles the kernel (LLVM's ``-force-vector-width``, reset to 0 =
    LLVM's own choice afterwards). ``WIPSERVO_SIMD_VECTOR_WIDTH`` overrides the width
    (0: LLVM's choice). A kernel loaded from numba's cache keeps the width it was
    compiled with.
    """
    width = int(os.environ.get("WIPSERVO_SIMD_VECTOR_WIDTH", "8"))
    if kernel.signatures or width <= 0:
        kernel(*args)
        return
    import warnings

    import llvmlite.binding as ll
    from numba.core.errors import NumbaIRAssumptionWarning

    ll.set_option("", f"-force-vector-width={width}")
    try:
        with warnings.catch_warnings():
            # the forced IR inlining of the per-lane statistics is intended
            warnings.simplefilter("ignore", NumbaIRAssumptionWarning)
            kernel(*args)
    finally:
        ll.set_option("", "-force-vector-width=0")


def simd_reason(IP: np.ndarray, FP: np.ndarray) -> str | None:
    """Why the stacked episodes cannot run on the SIMD lockstep kernel (None: they can).

    The lockstep kernel runs the balance loop: WIP plant, LQR/PFL/no controller, a
    constant reference, no noise, and every row equal except the constant command.
    """
    K = _k()
    IP = np.asarray(IP)
    FP = np.asarray(FP)
    if IP.shape[0] == 0:
        return "no episodes"
    ip = IP[0]
    if ip[K.I_PLANT] != K.PLANT_WIP:
        return "the SIMD kernel runs the WIP plant only"
    if ip[K.I_REF] != K.REF_CONSTANT:
        return "the SIMD kernel takes constant references only (no visual servo)"
    if ip[K.I_NOISE] != 0:
        return "the SIMD kernel has no noise models"
    if not np.all(IP == ip):
        return "the SIMD kernel needs the same integer episode row for all episodes"
    rest = np.delete(FP, [K.F_CONST_V, K.F_CONST_W], axis=1)
    if not np.array_equal(rest, np.broadcast_to(rest[0], rest.shape)):
        return ("the SIMD kernel needs the same plant, controller and config for all "
                "episodes (only the initial state and the constant command may differ)")
    return None


def run_batch_packed(IP: np.ndarray, FP: np.ndarray, S0: np.ndarray, *,
                     parallel: bool = True, layout: str = "episode") -> BatchResult:
    """Run the episodes given as stacked :func:`pack_episode` rows.

    Parameters
    ----------
    IP : ndarray of int64, shape (N, N_I)
    FP : ndarray of float64, shape (N, N_F)
    S0 : ndarray, shape (N, 9)
    parallel : bool
        Use all cores (``prange``).
    layout : {"episode", "simd", "auto"}
        ``"episode"``: one scalar episode per lane (any episode). ``"simd"``: the
        lockstep kernel (robots in the inner loop, vectorized; :func:`simd_reason` says
        which batches qualify: the balance loop with shared parameters), with the same
        bits per episode. ``"auto"``: ``"simd"`` where it qualifies.
    """
    K = _k()
    IP = np.ascontiguousarray(IP, dtype=np.int64)
    FP = np.ascontiguousarray(FP, dtype=float)
    S0 = np.ascontiguousarray(S0, dtype=float)
    n = IP.shape[0]
    if FP.shape != (n, K.N_F) or IP.shape != (n, K.N_I) or S0.shape != (n, N_STATE):
        raise ValueError(f"run_batch_packed: shapes IP {IP.shape}, FP {FP.shape}, "
                         f"S0 {S0.shape} do not match")
    if layout not in ("episode", "simd", "auto"):
        raise ValueError(f"layout: expected 'episode', 'simd' or 'auto', got {layout!r}")
    SUMM = np.empty((n, K.N_SUMMARY))
    S_OUT = np.empty((n, N_STATE))
    DIAG = np.empty((n, K.N_DIAG))
    simd = False
    if layout != "episode":
        reason = simd_reason(IP, FP)
        if reason is not None and layout == "simd":
            raise ValueError(f"layout='simd': {reason}")
        simd = reason is None
    t0 = time.perf_counter()
    if simd:
        REF = np.ascontiguousarray(FP[:, [K.F_CONST_V, K.F_CONST_W]])
        kernel = K.run_batch_simd_kernel if parallel else K.run_batch_simd_serial
        _simd_call(kernel, IP[0].copy(), FP[0].copy(), REF, S0, SUMM, S_OUT, DIAG)
    else:
        kernel = K.run_batch_kernel if parallel else K.run_batch_serial
        kernel(IP, FP, S0, SUMM, S_OUT, DIAG)
    wall = time.perf_counter() - t0
    codes = SUMM[:, K.S_STATUS].astype(int)
    modes = np.array([MODE_NAMES[int(m)] if math.isfinite(m) else ""
                      for m in SUMM[:, K.S_MODE]])
    return BatchResult(status=np.array([STATUSES[c] for c in codes]), status_code=codes,
                       t_end=SUMM[:, K.S_T_END].copy(), max_abs_rho=SUMM[:, K.S_MAX_RHO].copy(),
                       rms_rho=SUMM[:, K.S_RMS_RHO].copy(),
                       max_abs_tau=SUMM[:, K.S_MAX_TAU].copy(), final_state=S_OUT,
                       servo_mode=modes, switches=SUMM[:, K.S_SWITCHES].copy(),
                       n_steps=SUMM[:, K.S_K_END].astype(np.int64), wall_s=wall)


# --------------------------------------------------------------------------- compilation
def warmup() -> dict[str, float]:
    """Load (or compile) the kernels and run each once; seconds spent per kernel.

    With numba's on-disk cache (``cache=True``, in ``__pycache__`` or ``NUMBA_CACHE_DIR``)
    a second process only loads them.
    """
    from ..params import WIPParams

    out: dict[str, float] = {}
    t0 = time.perf_counter()
    _k()
    out["import"] = time.perf_counter() - t0
    p = WIPParams()
    cfg = SimConfig(duration=0.01)
    t0 = time.perf_counter()
    run_compiled(WIPPlant(p), PFLController(p), (0.0, 0.0), cfg)
    out["run_episode"] = time.perf_counter() - t0
    ip, fp = pack_episode(WIPPlant(p), PFLController(p), (0.0, 0.0), cfg)
    t0 = time.perf_counter()
    run_batch_packed(ip[None], fp[None], np.zeros((1, N_STATE)))
    out["run_batch_kernel"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    run_batch_packed(ip[None], fp[None], np.zeros((1, N_STATE)), parallel=False)
    out["run_batch_serial"] = time.perf_counter() - t0
    return out
