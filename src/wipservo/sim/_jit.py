"""The compiled mode: the one tick of :mod:`wipservo.sim.episode`, compiled by numba.

Nothing here re-implements the loop. The package's functions that the tick calls
(stages, plant RK4, control laws, camera, servo, generator) are marked ``@jitable`` where
they are defined (:mod:`wipservo._jitable`) and registered with
:func:`numba.extending.register_jitable` *at import of this module*: they stay the very
same Python function objects, so the interpreted mode keeps calling them as plain
Python, and numba compiles those same sources when the kernels below call them. The
only substitution is :func:`wipservo.sim.stages.py_hypot`, overloaded with a port of
CPython's correctly rounded ``math.hypot`` (numba's calls the C library, which differs in
the last bit for about 0.5 % of arguments).

Kernels (:data:`KERNELS`), one per driver: :func:`run_episode_kernel` (one episode,
recorded or not) and :func:`_batch_kernel` (episodes in parallel, ``prange`` over the
lanes, summaries only); each takes the compiled mode's hooks (a jitted user controller,
the jitted camera) as first-class function arguments, stand-ins where a run has none.

The on-disk cache (``cache=True``) is stamped with a digest of every source of the
package (:func:`_install_cache_locator`) and its entries are verified on load
(:mod:`wipservo.sim._cache`): a damaged cache file is removed and rebuilt with one log
line. Where the package directory is not
writable numba keeps the cache in its user-wide directory (``NUMBA_CACHE_DIR``
overrides both).
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import pickle
import sys
import threading
import time
from collections.abc import Iterator
from typing import Any

import numpy as np
from numba import njit, prange, types
from numba.extending import overload, register_jitable

from .. import _jitable
from ..errors import InputError
from . import _cache
from . import episode as _episode
from . import imaging as _imaging
from . import stages as _stages
from .layout import N_FRAME_COLS, N_REC_COLS


# --------------------------------------------------------------------------- one source
def _register(fn: Any, inline: bool) -> None:
    """numba's ``register_jitable`` for a function marked ``@jitable`` (the function
    object stays the same: the interpreted mode keeps calling it as plain Python)."""
    if inline:
        register_jitable(inline="always")(fn)
    else:
        register_jitable(fn)


# Every function the tick calls is marked ``@jitable`` where it is defined
# (:mod:`wipservo._jitable`); ``inline=True`` marks those inlined at numba IR level
# (LLVM's own inliner leaves these large functions as calls inside the tick, and the
# plant step and the control laws then cost a call with a 9-tuple return each).
# The imports above load every marking module before a kernel compiles.
_jitable.on_register(_register)


def jitable_functions() -> tuple[Any, ...]:
    """The package functions compiled into the kernels (registered, not copied)."""
    return tuple(fn for fn, _ in _jitable.registered())


def inlined_functions() -> tuple[Any, ...]:
    """The marked functions inlined at numba IR level."""
    return tuple(fn for fn, inline in _jitable.registered() if inline)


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
#: What the announcement says a cold compile of the closed loop takes.
COMPILE_HINT = "about 40 s on 2 cores"


@contextlib.contextmanager
def compiling(what: str = "the closed loop") -> Iterator[None]:
    """Announce a compile on the ``wipservo`` logger (the command line prints it on
    stderr): one line when it starts, one with its time when it ends, and on a terminal
    a running count of the seconds in between (a progress indication: numba says
    nothing while it compiles)."""
    log = logging.getLogger("wipservo")
    log.info(f"compiling {what} (once: it is cached afterwards; {COMPILE_HINT})...")
    t0 = time.perf_counter()
    stop = threading.Event()
    ticker = None
    if log.isEnabledFor(logging.INFO) and log.handlers and _stderr_is_terminal():
        def tick() -> None:
            while not stop.wait(1.0):
                sys.stderr.write(f"\rwipservo: compiling... {time.perf_counter() - t0:.0f} s")
                sys.stderr.flush()
            sys.stderr.write("\r" + " " * 40 + "\r")
            sys.stderr.flush()

        ticker = threading.Thread(target=tick, name="wipservo-compile-progress", daemon=True)
        ticker.start()
    try:
        yield
    finally:
        stop.set()
        if ticker is not None:
            ticker.join(timeout=2.0)
        log.info(f"compiled {what} in {time.perf_counter() - t0:.1f} s")


def _stderr_is_terminal() -> bool:
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False


def call_kernel(kernel: Any, *args: Any) -> Any:
    """Call a cached kernel; a damaged cache entry is removed, rebuilt, and warned about.

    numba loads a cached kernel at its first call with new argument types; a truncated
    or corrupted index or data file then raises (``UnpicklingError``, ``EOFError``, ...)
    on every call until someone deletes it. Here the kernel's cache is flushed and the
    call compiles afresh (and saves a good entry). The first cold kernel of a process
    (:func:`is_cold`) is announced (:func:`compiling`).
    """
    global _compile_announced
    lazy = [a for a in (kernel, *args) if isinstance(a, _Lazy)]
    if not _compile_announced and any(is_cold(k) for k in (kernel, *lazy)):
        _compile_announced = True
        with compiling():
            for k in lazy:
                k.dispatcher  # noqa: B018 - compiles (the run is not compile time)
            if not isinstance(kernel, _Lazy):
                return call_kernel(kernel, *args)
    args = tuple(a.dispatcher if isinstance(a, _Lazy) else a for a in args)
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
# One kernel per driver, whatever the hooks: a recorded episode (:func:`run_episode_kernel`)
# and the parallel batch (:func:`_batch_kernel`). Hooks of the compiled mode (a jitted
# user balance controller, the rendered camera) are first-class function arguments with
# declared types, always passed: a run without one passes the stand-ins below, which the
# tick never calls (``I_CTRL_HOOK`` is 0, the camera model is the point model). So the
# closed loop compiles once and is cached once, and a user controller of that signature
# costs its own compile only (a dispatcher argument would compile the whole tick again
# for each function); the hook itself is compiled on its own, with numba's runtime where
# it allocates (the camera).
#
# The kernels are compiled without numba's reference-counting runtime (``_nrt=False``):
# the tick passes its flat arrays through every stage call, and with NRT on each pass
# costs an atomic incref/decref pair (measured: 270 -> 69 ns per unicycle step, 340 ->
# 180 ns per balance step). Nothing in the tick allocates; the drivers allocate the
# record arrays (and the batch's unrecorded scratch rows) in Python.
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


def _no_controller(t, m, v_d, omega_d):  # noqa: ANN001, ANN202
    # the stand-in controller hook (never called: I_CTRL_HOOK is 0)
    return 0.0, 0.0


def _no_camera(P, I, X, t):  # noqa: ANN001, ANN202
    # the stand-in camera hook (never called: the camera model is the point model)
    return None


def _roi_camera(P, I, X, t):  # noqa: ANN001, ANN202
    # defined here, not in imaging.py, so that its cache entry carries the digest of
    # every compiled source (the layout's offsets included; see _install_cache_locator)
    _imaging.roi_camera(P, I, X, t)


no_controller_jit = _Lazy(_no_controller, CTRL_TYPE.signature, cache=True)
no_camera_jit = _Lazy(_no_camera, CAM_TYPE.signature, cache=True)
#: The rendered camera with the ROI detector, jitted: the compiled kernels' camera hook.
roi_camera_jit = _Lazy(_roi_camera, CAM_TYPE.signature, cache=True, error_model="numpy")

_EP = (_A1, _I1, _A1, _A2, _A2, types.boolean, CTRL_TYPE, CAM_TYPE)
_BATCH = (_A2, _I2, _A2, _A3, _A3, CTRL_TYPE, CAM_TYPE)


@_lazy(types.int64(*_EP), cache=True, error_model="numpy", _nrt=False)
def run_episode_kernel(P, I, X, rec, frames, record, ctrl, cam):  # noqa: ANN001, ANN201
    """One episode (recorded when ``record``); its end status code. ``ctrl``, ``cam``: the
    jitted hooks (:func:`hooks`)."""
    return _episode.run_episode(P, I, X, rec, frames, record, ctrl, None, None, None, None,
                                cam)


@_lazy(types.none(*_BATCH), cache=True, parallel=True, error_model="numpy", _nrt=False)
def _batch_kernel(PP, II, XX, REC, FRAMES, ctrl, cam):  # noqa: ANN001, ANN201
    n = XX.shape[0]
    for e in prange(n):
        _episode.run_episode(PP[e], II[e], XX[e], REC[e], FRAMES[e], False, ctrl, None,
                             None, None, None, cam)


#: Every kernel of the closed loop (what ``wipservo compile`` builds ahead).
KERNELS = {"episode": run_episode_kernel, "batch": _batch_kernel,
           "no_controller": no_controller_jit, "no_camera": no_camera_jit,
           "roi_camera": roi_camera_jit}


def hooks(ctrl: Any = None, camera: str | None = None) -> tuple[Any, Any]:
    """The kernels' (ctrl, cam) hook arguments: a jitted user controller or the stand-in,
    the jitted camera of an episode's ``jit_camera`` code (``"roi"``) or the stand-in
    (compiled kernels, :class:`_Lazy`, resolved by :func:`call_kernel`)."""
    if camera not in (None, "roi"):
        raise InputError(f"jit_camera = {camera!r}: allowed None, 'roi'")
    return (ctrl if ctrl is not None else no_controller_jit,
            roi_camera_jit if camera == "roi" else no_camera_jit)


def run_episode_hooks(P, I, X, rec, frames, ctrl=None, camera=None):  # noqa: ANN001, ANN201
    """One recorded episode with the jitted hooks (either may be ``None``)."""
    return call_kernel(run_episode_kernel, P, I, X, rec, frames, True, *hooks(ctrl, camera))


def _scratch(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Per-lane scratch rows for the unrecorded batch (the tick writes no record, but
    its record/frame arguments must be arrays)."""
    return np.empty((n, 1, N_REC_COLS)), np.empty((n, 1, N_FRAME_COLS))


def run_batch_kernel(PP, II, XX, ctrl=None, camera=None):  # noqa: ANN001, ANN201
    """Episodes in parallel (``prange`` over the rows of P, I, X), summaries only."""
    call_kernel(_batch_kernel, PP, II, XX, *_scratch(XX.shape[0]), *hooks(ctrl, camera))


def run_batch_serial(PP, II, XX, ctrl=None, camera=None):  # noqa: ANN001, ANN201
    """:func:`run_batch_kernel` on one thread: the episode kernel, lane by lane, unrecorded
    (for timing and checks)."""
    c, m = hooks(ctrl, camera)
    rec, frames = _scratch(1)
    for e in range(XX.shape[0]):
        call_kernel(run_episode_kernel, PP[e], II[e], XX[e], rec[0], frames[0], False, c, m)


# --------------------------------------------------------------------------- camera
@_cjit(cache=True, error_model="numpy")
def render_frame_kernel(P, X, img, noise):  # noqa: ANN001, ANN201
    """:func:`wipservo.sim.imaging.render_frame` compiled (the whole image)."""
    _imaging.render_frame(P, X, img, noise)


@_cjit(cache=True, error_model="numpy")
def roi_detect_image_kernel(P, X, img, out):  # noqa: ANN001, ANN201
    """:func:`wipservo.sim.imaging.roi_detect_image` compiled."""
    _imaging.roi_detect_image(P, X, img, out)
