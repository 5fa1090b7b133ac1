"""The compiled mode: the one tick of :mod:`wipservo.sim.episode`, compiled by numba.

Nothing here re-implements the loop. The package's functions that the tick calls
(stages, plant RK4, control laws, camera, servo, generator) are registered with
:func:`numba.extending.register_jitable` *at import of this module*: they stay the very
same Python function objects, so the interpreted mode keeps calling them as plain
Python, and numba compiles those same sources when the kernels below call them. The
only substitution is :func:`wipservo.sim.stages.py_hypot`, overloaded with a port of
CPython's correctly rounded ``math.hypot`` (numba's calls the C library, which differs in
the last bit for about 0.5 % of arguments).

Kernels: :func:`run_episode_kernel` (one recorded episode) and :func:`run_batch_kernel`
(episodes in parallel, ``prange`` over the lanes, summaries only).

The on-disk cache (``cache=True``) is stamped with a digest of every source of the
package (:func:`_install_cache_locator`) and its entries are verified on load
(:mod:`wipservo.sim._cache`): a damaged cache file is removed and rebuilt with one log
line. Where the package directory is not
writable numba keeps the cache in its user-wide directory (``NUMBA_CACHE_DIR``
overrides both).
"""

from __future__ import annotations

import math
import os
import pickle
from typing import Any

import numpy as np
from numba import njit, prange, types
from numba.extending import overload, register_jitable

from ..control import base as _base
from ..control import lqr as _lqr
from ..control import pfl as _pfl
from ..control import servo as _servo
from ..dynamics import contact as _contact
from ..dynamics import integrate as _integrate
from ..dynamics import kinematics as _kinematics
from ..dynamics import trig as _trig
from ..dynamics import wip as _wip
from ..vision import _kernels as _vk
from ..vision import render as _render
from . import _cache
from . import episode as _episode
from . import imaging as _imaging
from . import rng as _rng
from . import stages as _stages
from .layout import N_FRAME_COLS, N_REC_COLS

# --------------------------------------------------------------------------- one source
#: The package functions compiled into the kernels (registered, not copied).
JITABLE_FUNCTIONS = (
    _trig.sincos,
    _wip.generalized_forces, _wip.xi_bias, _wip.xi_bias_sc, _wip.yaw_inertia, _wip.xi_accel,
    _wip.xi_accel_sc, _wip.torque_free_row, _wip.torque_free_row_sc,
    _integrate.wip_deriv_scalar, _integrate.wip_deriv, _integrate.wip_rk4_scalar,
    _integrate.wip_rk4_inplace, _integrate.disturbance_forces, _integrate.slope_push_forces,
    _integrate.wip_deriv_dist_scalar, _integrate.wip_rk4_dist_scalar,
    _contact.contact_forces, _contact.friction_ratios, _contact.contact_check,
    _kinematics.unicycle_step, _kinematics.wrap_angle, _base.saturate,
    _lqr.lqr_law, _lqr.lqr_reference_rates, _pfl._pfl_terms, _pfl._pfl_terms_sc, _pfl.pfl_law,
    _pfl.pfl_outer_loop, *_servo.JITABLE_FUNCTIONS,
    _vk.project_point, _vk.in_image, _vk.pitch_correct_exact_point,
    _vk.pitch_correct_first_order_point, _vk.bearing_point, _vk.triangulate_theta_error,
    _vk.wrap_angle, _vk.triangulate_theta_candidates, _vk.track_theta_error,
    _vk.ibvs_two_dots,
    _rng.mrg32k3a_next, _rng.rng_uniform, _rng.rng_normal,
    _render.distort_point, _render.undistort_point, _render.pose_basis, _render._sphere_miss,
    _render._level,
    _render._mixed, _render._pose, _render._ball_footprint, _render._ball_sweeps,
    _render._ball_in_camera,
    _render._far_level, _render.render_patch, _render.detect_blob,
    _render.blob_holds_other_dot, _render.predict_dot,
    _render.exposure_poses, _render.plane_dots,
    _imaging.sensor_dn, _imaging.roi_window, _imaging._detect_blob_hn,
    _imaging.roi_windows, _imaging._merged,
    _imaging._detect_in_window,
    _imaging.roi_detect_image, _imaging.render_detect_roi,
    _imaging.render_frame, _imaging.roi_camera,
    _stages.clip, _stages.next_event_k, _stages.sense, _stages.measure_frame,
    _stages._final_b, _stages.camera_frame, _stages.frame_row, _stages.reference,
    _stages.balance_control, _stages.builtin_law, _stages.apply_command,
    _stages.hooked_control, _stages.plant_step, _stages.sensing, _stages.goal_errors,
    _stages.judge_goal,
    _episode.record_row, _episode.tick, _episode.run_episode,
)
#: Inlined at numba IR level (``inline="always"``): LLVM's own inliner leaves these
#: large functions as calls inside the tick, and the plant step and the control laws
#: then cost a call with a 9-tuple return per evaluation.
INLINED_FUNCTIONS = (
    _integrate.wip_deriv_scalar, _integrate.wip_deriv_dist_scalar,
    _integrate.wip_rk4_dist_scalar, _integrate.wip_rk4_scalar,
    _lqr.lqr_law, _pfl.pfl_law, _pfl.pfl_outer_loop, _integrate.slope_push_forces,
    _stages.plant_step, _stages.next_event_k, _episode.record_row, _stages.balance_control,
    _stages.builtin_law, _stages.apply_command, _stages.sense,
)
for _fn in JITABLE_FUNCTIONS:
    if any(_fn is f for f in INLINED_FUNCTIONS):
        register_jitable(inline="always")(_fn)
    else:
        register_jitable(_fn)

_NAN = math.nan
_DBL_MIN = 2.2250738585072014e-308


@register_jitable
def _two_prod(x: float, y: float) -> tuple[float, float]:
    """Exact product x y = p + e (Dekker / Veltkamp split)."""
    p = x * y
    c = 134217729.0 * x
    xh = c - (c - x)
    xl = x - xh
    c = 134217729.0 * y
    yh = c - (c - y)
    yl = y - yh
    return p, ((xh * yh - p) + xh * yl + xl * yh) + xl * yl


@register_jitable
def _vector_norm2(x0: float, x1: float, mx: float) -> float:
    """CPython's ``vector_norm`` for two finite, non-negative entries, max ``mx`` > 0."""
    e = math.frexp(mx)[1]
    scale = math.ldexp(1.0, -e)
    csum, f1, f2 = 1.0, 0.0, 0.0
    for x in (x0 * scale, x1 * scale):
        hi, lo = _two_prod(x, x)
        s = csum + hi
        f2 += (csum - s) + hi
        csum = s
        f1 += lo
    h = math.sqrt(csum - 1.0 + (f1 + f2))
    hi, lo = _two_prod(-h, h)
    s = csum + hi
    f2 += (csum - s) + hi
    csum = s
    f1 += lo
    x = csum - 1.0 + (f1 + f2)
    h += x / (2.0 * h)
    return h / scale


@register_jitable
def cpython_hypot(a: float, b: float) -> float:
    """CPython's ``math.hypot`` (its correctly rounded ``vector_norm``) bit for bit."""
    x0, x1 = abs(a), abs(b)
    if math.isinf(x0) or math.isinf(x1):
        return math.inf
    if x0 != x0 or x1 != x1:
        return _NAN
    mx = x0 if x0 > x1 else x1
    if mx == 0.0:
        return mx
    if math.frexp(mx)[1] < -1023:  # subnormal: scale up first, as CPython does
        return _DBL_MIN * _vector_norm2(x0 / _DBL_MIN, x1 / _DBL_MIN, mx / _DBL_MIN)
    return _vector_norm2(x0, x1, mx)


@overload(_stages.py_hypot)
def _ol_py_hypot(a, b):  # noqa: ANN001, ANN202 - numba overload protocol
    return lambda a, b: cpython_hypot(a, b)


# --------------------------------------------------------------------------- cache stamp
_THIS_FILE = os.path.abspath(__file__)


def _dependency_digest() -> bytes:
    """sha256 over every source of the package and the library versions
    (:func:`wipservo.sim._cache.dependency_digest`)."""
    return _cache.dependency_digest()


def _install_cache_locator() -> None:
    """Stamp the cache of this file's kernels with :func:`_dependency_digest`.

    numba keys a cached kernel on its own file only; the kernels inline functions and
    freeze constants (the layout's offsets, parameter tables) from the whole package, so
    editing any of its files recompiles instead of loading a stale kernel
    (:mod:`wipservo.sim._cache`).
    """
    _cache.install_cache_locator(_THIS_FILE, _dependency_digest())


_install_cache_locator()


def _cjit(**options: Any) -> Any:
    """``numba.njit(**options)`` whose on-disk cache verifies its entries
    (:class:`wipservo.sim._cache.CheckedCache`)."""
    return lambda fn: _cache.checked(njit(**options)(fn))


#: Errors a damaged cache file raises while numba loads it.
_CACHE_ERRORS = (pickle.UnpicklingError, EOFError, ValueError, TypeError, AttributeError,
                 ImportError, IndexError, KeyError, OSError, RuntimeError)


def is_cold(kernel: Any) -> bool:
    """True when ``kernel`` is neither compiled in this process nor in its on-disk cache
    (its first call compiles, about a minute for the closed loop). Cheap: it reads the
    cache's small index file (numba returns no entries when the source stamp changed)."""
    try:
        if isinstance(kernel, _Lazy):
            if kernel._dispatcher is not None:  # noqa: SLF001
                return False
            probe = njit(**kernel.options)(kernel.fn)  # no signature: compiles nothing
        else:
            if kernel.signatures:
                return False
            probe = kernel
        cache_file = getattr(getattr(probe, "_cache", None), "_cache_file", None)
        if cache_file is None:
            return not getattr(probe, "signatures", True)
        return not cache_file._load_index()  # noqa: SLF001 - numba's cache index
    except Exception:  # noqa: BLE001 - numba internals moved: say nothing
        return False


_compile_announced = False


def call_kernel(kernel: Any, *args: Any) -> Any:
    """Call a cached kernel; a damaged cache entry is removed, rebuilt, and warned about.

    numba loads a cached kernel at its first call with new argument types; a truncated
    or corrupted index or data file then raises (``UnpicklingError``, ``EOFError``, ...)
    on every call until someone deletes it. Here the kernel's cache is flushed and the
    call compiles afresh (and saves a good entry). The first cold kernel of a process
    (:func:`is_cold`) is announced on the ``wipservo`` logger (the command line prints it
    on stderr), and so is the compile time when it returns.
    """
    global _compile_announced
    if not _compile_announced and is_cold(kernel):
        import logging
        import time

        _compile_announced = True
        log = logging.getLogger("wipservo")
        log.info("compiling the closed loop (once; cached afterwards, about a minute)...")
        t0 = time.perf_counter()
        try:
            return call_kernel(kernel, *args)
        finally:
            log.info(f"compiled (and ran the first episode) in {time.perf_counter() - t0:.1f} s")
    if isinstance(kernel, _Lazy):
        kernel = kernel.dispatcher
    try:
        return kernel(*args)
    except _CACHE_ERRORS as exc:
        cache = getattr(kernel, "_cache", None)
        if cache is None or not _is_cache_error(exc):
            raise
        path = getattr(cache, "_cache_path", "?")
        _cache.warn_rebuild(f"in {path}", type(exc).__name__)
        _purge_cache(cache)
        return kernel(*args)


def _is_cache_error(exc: BaseException) -> bool:
    """True when the traceback passes through numba's cache loading."""
    tb = exc.__traceback__
    while tb is not None:
        if "numba/core/caching" in tb.tb_frame.f_code.co_filename.replace("\\", "/"):
            return True
        tb = tb.tb_next
    return False


def _purge_cache(cache: Any) -> None:
    """Remove every cache file of ``cache``'s function (index and data)."""
    cache_path = getattr(cache, "_cache_path", None)
    impl = getattr(cache, "_impl", None)
    prefix = getattr(impl, "filename_base", None) if impl is not None else None
    if cache_path and prefix:
        stem = prefix
        for name in os.listdir(cache_path):
            if name.startswith(stem):
                try:
                    os.remove(os.path.join(cache_path, name))
                except OSError:
                    pass
    try:
        cache.flush()
    except Exception:  # noqa: BLE001 - the files are gone either way
        pass


# --------------------------------------------------------------------------- kernels
# The kernels are compiled without numba's reference-counting runtime (``_nrt=False``):
# the tick passes its flat arrays through every stage call, and with NRT on each pass
# costs an atomic incref/decref pair (measured: 270 -> 69 ns per unicycle step, 340 ->
# 180 ns per balance step). Nothing in the tick allocates; the drivers allocate the
# record arrays (and the batch's unrecorded scratch rows) in Python.
@_cjit(cache=True, error_model="numpy", _nrt=False)
def run_episode_kernel(P, I, X, rec, frames):  # noqa: ANN001, ANN201
    """One recorded episode with the built-in components; its end status code."""
    return _episode.run_episode(P, I, X, rec, frames, True, None, None, None, None, None, None)


# Hooks of the compiled mode are first-class function arguments with declared types, so
# one cached kernel serves every user function of that signature (a dispatcher argument
# would compile, and not cache, the whole tick again for each function), and the hook
# itself is compiled on its own, with numba's runtime where it allocates (the camera).
_F8 = types.float64
_A1 = types.Array(types.float64, 1, "C")
_A2 = types.Array(types.float64, 2, "C")
_A3 = types.Array(types.float64, 3, "C")
_I1 = types.Array(types.int64, 1, "C")
_I2 = types.Array(types.int64, 2, "C")
#: ``ctrl(t, measured_state, v_d, omega_d) -> (tau_l, tau_r)``
CTRL_TYPE = types.FunctionType(types.UniTuple(_F8, 2)(_F8, _A1, _F8, _F8))
#: ``cam(P, I, X, t)``: the detections of one frame into ``X``
CAM_TYPE = types.FunctionType(types.none(_A1, _I1, _A1, _F8))



class _Lazy:
    """A kernel with a declared signature, compiled (or loaded from the cache) at its
    first call rather than at import (``njit(signature)`` compiles eagerly)."""

    def __init__(self, fn: Any, sig: Any, **options: Any) -> None:
        self.fn, self.sig, self.options = fn, sig, options
        self._dispatcher: Any = None

    @property
    def dispatcher(self) -> Any:
        """The compiled dispatcher (built on first use; a damaged cache is rebuilt)."""
        if self._dispatcher is None:
            # njit(sig) would compile (load) before the verified cache is in place
            disp = _cjit(**self.options)(self.fn)
            try:
                disp.compile(self.sig)
            except _CACHE_ERRORS as exc:
                if not _is_cache_error(exc):
                    raise
                _cache.warn_rebuild(f"of {self.fn.__name__}", type(exc).__name__)
                _purge_cache(disp._cache)  # noqa: SLF001 - numba's cache object
                disp = _cjit(**self.options)(self.fn)
                disp.compile(self.sig)
            disp.disable_compile()
            self._dispatcher = disp
        return self._dispatcher

    def __call__(self, *args: Any) -> Any:
        return self.dispatcher(*args)


def _lazy(sig: Any, **options: Any) -> Any:
    return lambda fn: _Lazy(fn, sig, **options)


def _roi_camera(P, I, X, t):  # noqa: ANN001, ANN202
    # defined here, not in imaging.py, so that its cache entry carries the digest of
    # every compiled source (the layout's offsets included; see _install_cache_locator)
    _imaging.roi_camera(P, I, X, t)


#: The rendered camera with the ROI detector, jitted: the compiled kernels' camera hook.
roi_camera_jit = _Lazy(_roi_camera, types.none(_A1, _I1, _A1, _F8), cache=True,
                       error_model="numpy")

_EP = (_A1, _I1, _A1, _A2, _A2)
_BATCH = (_A2, _I2, _A2, _A3, _A3)


@_lazy(types.int64(*_EP, CTRL_TYPE), cache=True, error_model="numpy", _nrt=False)
def run_episode_kernel_ctrl(P, I, X, rec, frames, ctrl):  # noqa: ANN001, ANN201
    """One recorded episode with a jitted user balance controller ``ctrl``."""
    return _episode.run_episode(P, I, X, rec, frames, True, ctrl, None, None, None, None, None)


@_lazy(types.int64(*_EP, CAM_TYPE), cache=True, error_model="numpy", _nrt=False)
def run_episode_kernel_cam(P, I, X, rec, frames, cam):  # noqa: ANN001, ANN201
    """One recorded episode with the jitted camera ``cam`` (the rendered camera)."""
    return _episode.run_episode(P, I, X, rec, frames, True, None, None, None, None, None, cam)


@_lazy(types.int64(*_EP, CTRL_TYPE, CAM_TYPE), cache=True, error_model="numpy", _nrt=False)
def run_episode_kernel_ctrl_cam(P, I, X, rec, frames, ctrl, cam):  # noqa: ANN001, ANN201
    """One recorded episode with a jitted user controller and the jitted camera."""
    return _episode.run_episode(P, I, X, rec, frames, True, ctrl, None, None, None, None, cam)


def run_episode_kernel_hooks(P, I, X, rec, frames, ctrl, cam):  # noqa: ANN001, ANN201
    """One recorded episode with jitted hooks (either may be ``None``)."""
    if ctrl is None and cam is None:
        return call_kernel(run_episode_kernel, P, I, X, rec, frames)
    if cam is None:
        return call_kernel(run_episode_kernel_ctrl, P, I, X, rec, frames, ctrl)
    if ctrl is None:
        return call_kernel(run_episode_kernel_cam, P, I, X, rec, frames, cam)
    return call_kernel(run_episode_kernel_ctrl_cam, P, I, X, rec, frames, ctrl, cam)


@_cjit(cache=True, parallel=True, error_model="numpy", _nrt=False)
def _batch_parallel(PP, II, XX, REC, FRAMES):  # noqa: ANN001, ANN201
    n = XX.shape[0]
    for e in prange(n):
        _episode.run_episode(PP[e], II[e], XX[e], REC[e], FRAMES[e], False, None, None,
                             None, None, None, None)


@_cjit(cache=True, error_model="numpy", _nrt=False)
def _batch_serial(PP, II, XX, REC, FRAMES):  # noqa: ANN001, ANN201
    n = XX.shape[0]
    for e in range(n):
        _episode.run_episode(PP[e], II[e], XX[e], REC[e], FRAMES[e], False, None, None,
                             None, None, None, None)


@_lazy(types.none(*_BATCH, CTRL_TYPE), cache=True, error_model="numpy", _nrt=False)
def _batch_ctrl(PP, II, XX, REC, FRAMES, ctrl):  # noqa: ANN001, ANN201
    for e in range(XX.shape[0]):
        _episode.run_episode(PP[e], II[e], XX[e], REC[e], FRAMES[e], False, ctrl, None,
                             None, None, None, None)


@_lazy(types.none(*_BATCH, CAM_TYPE), cache=True, error_model="numpy", _nrt=False)
def _batch_cam(PP, II, XX, REC, FRAMES, cam):  # noqa: ANN001, ANN201
    for e in range(XX.shape[0]):
        _episode.run_episode(PP[e], II[e], XX[e], REC[e], FRAMES[e], False, None, None,
                             None, None, None, cam)


@_lazy(types.none(*_BATCH, CTRL_TYPE, CAM_TYPE), cache=True, error_model="numpy", _nrt=False)
def _batch_ctrl_cam(PP, II, XX, REC, FRAMES, ctrl, cam):  # noqa: ANN001, ANN201
    for e in range(XX.shape[0]):
        _episode.run_episode(PP[e], II[e], XX[e], REC[e], FRAMES[e], False, ctrl, None,
                             None, None, None, cam)


def _scratch(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Per-lane scratch rows for the unrecorded batch (the tick writes no record, but
    its record/frame arguments must be arrays)."""
    return np.empty((n, 1, N_REC_COLS)), np.empty((n, 1, N_FRAME_COLS))


def run_batch_kernel(PP, II, XX):  # noqa: ANN001, ANN201
    """Episodes in parallel (``prange`` over the rows of P, I, X), summaries only."""
    call_kernel(_batch_parallel, PP, II, XX, *_scratch(XX.shape[0]))


def run_batch_serial(PP, II, XX):  # noqa: ANN001, ANN201
    """:func:`run_batch_kernel` on one thread (for timing and checks)."""
    call_kernel(_batch_serial, PP, II, XX, *_scratch(XX.shape[0]))


def run_batch_kernel_hooks(PP, II, XX, ctrl, cam):  # noqa: ANN001, ANN201
    """:func:`run_batch_serial` with jitted hooks (a user controller and/or the camera)."""
    REC, FRAMES = _scratch(XX.shape[0])
    if ctrl is None and cam is None:
        call_kernel(_batch_serial, PP, II, XX, REC, FRAMES)
    elif cam is None:
        call_kernel(_batch_ctrl, PP, II, XX, REC, FRAMES, ctrl)
    elif ctrl is None:
        call_kernel(_batch_cam, PP, II, XX, REC, FRAMES, cam)
    else:
        call_kernel(_batch_ctrl_cam, PP, II, XX, REC, FRAMES, ctrl, cam)


def camera_kernel(name: str | None):  # noqa: ANN201
    """The jitted camera hook for an episode's ``jit_camera`` code (None: none)."""
    return {None: None, "roi": roi_camera_jit.dispatcher if name else None}[name]


# --------------------------------------------------------------------------- camera
@_cjit(cache=True, error_model="numpy")
def render_frame_kernel(P, X, img, noise):  # noqa: ANN001, ANN201
    """:func:`wipservo.sim.imaging.render_frame` compiled (the whole image)."""
    _imaging.render_frame(P, X, img, noise)


@_cjit(cache=True, error_model="numpy")
def roi_detect_image_kernel(P, X, img, out):  # noqa: ANN001, ANN201
    """:func:`wipservo.sim.imaging.roi_detect_image` compiled."""
    _imaging.roi_detect_image(P, X, img, out)
