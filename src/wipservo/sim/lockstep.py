"""Drivers that advance the one tick an action at a time: the Gymnasium environments.

An environment step is a few ticks of :func:`wipservo.sim.episode.tick` with the agent's
action held, then the observation the loop's own sensors take at the next instant. Both
parts are written once here, as plain functions on the flat arrays
(:mod:`wipservo.sim.layout`), and run two ways from this one source:

* interpreted: :func:`advance`, :func:`peek_sense` and :func:`peek_frame` called from
  Python (``engine="python"``);
* compiled: the same functions registered with numba (as :mod:`wipservo.sim._jit` does
  for the tick) inside :func:`balance_step`, :func:`servo_step` (one environment) and
  :func:`balance_lanes`, :func:`servo_lanes` (the vector environments: ``prange`` over
  the lanes, each lane the single environment's arithmetic).

The agent enters the loop where a component would:

* balance (the agent is the balance controller): the plant runs without a controller
  (``CTRL_NONE``, whose law passes its input through, as for the unicycle) and a
  constant reference whose value ``P[P_CONST_V], P[P_CONST_W]`` is the agent's torque
  pair; the tick saturates it at the plant's limit like any command;
* servo (the agent is the servo controller): the visual loop's servo is
  :func:`agent_servo`, which returns the agent's command held in the servo memory
  (``X[AGENT_V], X[AGENT_W]``).

The observation is computed on a copy of the episode state (:func:`peek_sense`,
:func:`peek_frame`): the copy draws exactly the noise the loop draws at that instant, so
the agent sees what the loop's controller or servo sees, and the run is left unchanged.
"""

from __future__ import annotations

import functools
import os
from typing import Any

import numpy as np
from numba import prange, types
from numba.extending import register_jitable, typeof_impl

from ..control.servo import M_SUM_V, M_SUM_W
from . import _cache
from . import _jit as _jitmod
from . import episode as _episode
from . import stages as _stages
from .layout import (
    P_CONST_V,
    P_CONST_W,
    P_DT,
    ST_RUNNING,
    X_CTRL_NEXT,
    X_K,
    X_SERVO,
    X_STATUS,
)

__all__ = ["AGENT_V", "AGENT_W", "agent_servo", "advance", "peek_sense", "peek_frame",
           "balance_step", "servo_step", "balance_lanes", "servo_lanes", "peek_lanes"]

#: Where :func:`agent_servo` holds the agent's command (v_d [m/s], omega_d [rad/s]): two
#: slots of the servo memory, which no built-in servo uses while the agent is the servo.
AGENT_V = X_SERVO + M_SUM_V
AGENT_W = X_SERVO + M_SUM_W


# --------------------------------------------------------------------------- one source
def agent_servo(X: np.ndarray, q: int) -> tuple[float, float, bool]:
    """The servo that an agent is: its held command; it never declares DONE (the
    environment judges the goal on the true state)."""
    return X[AGENT_V], X[AGENT_W], False


def advance(P: np.ndarray, I: np.ndarray, X: np.ndarray, rec: np.ndarray,
            frames: np.ndarray, record: bool, n_sub: int, servo, ctrl,
            cam) -> int:  # noqa: ANN001
    """Up to ``n_sub`` ticks (fewer when the run ends); the status code after them.

    ``servo`` is ``None`` (the built-in components) or :func:`agent_servo` (compiled:
    its jitted form); ``ctrl``, ``cam``: the tick's controller and camera hooks (``None``
    interpreted; compiled, the kernels' stand-ins, :func:`wipservo.sim._jit.hooks`).
    """
    st = ST_RUNNING
    for _ in range(n_sub):
        st = _episode.tick(P, I, X, rec, frames, record, ctrl, None, None, servo, None,
                           cam)
        if st != ST_RUNNING:
            break
    return st


def peek_sense(P: np.ndarray, I: np.ndarray, X: np.ndarray, Xc: np.ndarray) -> None:
    """``Xc``: a copy of ``X`` with the measured state the sensors take at this instant
    (``X_MEAS``; at a control instant, or at the end of a run, the sensor stage runs on
    the copy, else the held measurement stays)."""
    for i in range(X.shape[0]):
        Xc[i] = X[i]
    if X[X_K] == X[X_CTRL_NEXT] or X[X_STATUS] != ST_RUNNING:
        _stages.sensing(P, I, Xc, X[X_K] * P[P_DT], None)


def peek_frame(P: np.ndarray, I: np.ndarray, X: np.ndarray, Xc: np.ndarray) -> None:
    """``Xc``: a copy of ``X`` with the camera frame the visual loop takes at this
    instant (``X_FMEAS`` and the dots), after the sensor stage where the tick runs it
    first (the pitch correction reads the measured pitch)."""
    peek_sense(P, I, X, Xc)
    _stages.measure_frame(P, I, Xc, X[X_K] * P[P_DT], None)


for _fn in (agent_servo, advance, peek_sense, peek_frame):
    register_jitable(_fn)

# --------------------------------------------------------------------------- kernels
_cache.install_cache_locator(os.path.abspath(__file__), _cache.dependency_digest())
_cjit = _jitmod._cjit  # noqa: SLF001 - the verified on-disk cache of the compiled mode
_OPTS: dict[str, Any] = {"cache": True, "error_model": "numpy", "_nrt": False}


_A1 = types.Array(types.float64, 1, "C")
_A2 = types.Array(types.float64, 2, "C")
_A3 = types.Array(types.float64, 3, "C")
_I1 = types.Array(types.int64, 1, "C")
_I2 = types.Array(types.int64, 2, "C")
_B1 = types.Array(types.boolean, 1, "C")
#: ``servo(X, q) -> (v_d, omega_d, done)``: the servo hook's type. The agent's servo is
#: passed to the kernels as a typed function (as the compiled mode's user hooks are):
#: a jitted function referenced as a value would keep the kernel out of the cache.
SERVO_TYPE = types.FunctionType(types.Tuple((types.float64, types.float64, types.boolean))(
    _A1, types.int64))
_agent_servo_jit = _jitmod._Lazy(agent_servo, SERVO_TYPE.signature, cache=True,  # noqa: SLF001
                                 error_model="numpy", _nrt=False)


_CTRL, _CAM = _jitmod.CTRL_TYPE, _jitmod.CAM_TYPE


def _balance_step_fn(P, I, X, rec, frames, record, n_sub, Xc, ctrl, cam):  # noqa: ANN001, ANN202
    st = advance(P, I, X, rec, frames, record, n_sub, None, ctrl, cam)
    peek_sense(P, I, X, Xc)
    return st


_balance_step = _jitmod._Lazy(  # noqa: SLF001
    _balance_step_fn, types.int64(_A1, _I1, _A1, _A2, _A2, types.boolean, types.int64, _A1,
                                  _CTRL, _CAM), **_OPTS)


def _servo_step_fn(P, I, X, rec, frames, record, n_sub, Xc, servo, ctrl, cam):  # noqa: ANN001, ANN202
    st = advance(P, I, X, rec, frames, record, n_sub, servo, ctrl, cam)
    peek_frame(P, I, X, Xc)
    return st


_servo_step = _jitmod._Lazy(  # noqa: SLF001
    _servo_step_fn, types.int64(_A1, _I1, _A1, _A2, _A2, types.boolean, types.int64, _A1,
                                SERVO_TYPE, _CTRL, _CAM), **_OPTS)


def _balance_lanes_fn(PP, II, XX, XC, REC, FR, ACT, ACTIVE, n_sub, ctrl, cam):  # noqa: ANN001, ANN202
    for e in prange(XX.shape[0]):
        if ACTIVE[e]:
            PP[e, P_CONST_V] = ACT[e, 0]
            PP[e, P_CONST_W] = ACT[e, 1]
            advance(PP[e], II[e], XX[e], REC[e], FR[e], False, n_sub, None, ctrl, cam)
        peek_sense(PP[e], II[e], XX[e], XC[e])


_balance_lanes = _jitmod._Lazy(  # noqa: SLF001
    _balance_lanes_fn, types.none(_A2, _I2, _A2, _A2, _A3, _A3, _A2, _B1, types.int64,
                                  _CTRL, _CAM), parallel=True, **_OPTS)


def _servo_lanes_fn(PP, II, XX, XC, REC, FR, ACT, ACTIVE, n_sub, servo, ctrl, cam):  # noqa: ANN001, ANN202
    for e in prange(XX.shape[0]):
        if ACTIVE[e]:
            XX[e, AGENT_V] = ACT[e, 0]
            XX[e, AGENT_W] = ACT[e, 1]
            advance(PP[e], II[e], XX[e], REC[e], FR[e], False, n_sub, servo, ctrl, cam)
        peek_frame(PP[e], II[e], XX[e], XC[e])


_servo_lanes = _jitmod._Lazy(  # noqa: SLF001
    _servo_lanes_fn, types.none(_A2, _I2, _A2, _A2, _A3, _A3, _A2, _B1, types.int64,
                                SERVO_TYPE, _CTRL, _CAM), parallel=True, **_OPTS)


class HookAddress(types.WrapperAddressProtocol):
    """A compiled hook passed to a kernel by its address, resolved once.

    A dispatcher passed as a typed-function argument is resolved by numba at *every*
    call (its compile result looked up and its signature hashed, twice): about 27 us of
    an environment step that is otherwise 25 us. This object answers numba's wrapper
    address protocol with the address found once, and its numba type is fixed
    (:func:`_typeof_hook_address`); the kernel then calls the hook's C wrapper, the same
    compiled code (tests/test_envs.py compares the bits with the interpreted tick).
    """

    def __init__(self, lazy: Any, ftype: Any) -> None:
        cres = lazy.dispatcher.get_compile_result(ftype.signature)
        self._cres, self.ftype = cres, ftype
        self._addr = cres.library.get_pointer_to_function(cres.fndesc.llvm_cfunc_wrapper_name)

    def __wrapper_address__(self) -> int:
        return self._addr

    def signature(self) -> Any:
        return self.ftype.signature

    def __call__(self, *args: Any) -> Any:  # object mode / plain Python
        return self._cres.entry_point(*args)


@typeof_impl.register(HookAddress)
def _typeof_hook_address(val: HookAddress, c: Any) -> Any:
    return val.ftype


@functools.cache
def _stand_ins() -> tuple[Any, Any]:
    """The kernels' controller and camera hooks: the stand-ins (the environments run the
    built-in controllers and the point camera), by address."""
    return (HookAddress(_jitmod.no_controller_jit, _CTRL),
            HookAddress(_jitmod.no_camera_jit, _CAM))


@functools.cache
def _agent_servo() -> HookAddress:
    return HookAddress(_agent_servo_jit, SERVO_TYPE)


_WARM: set[int] = set()


def _call(kernel: Any, *args: Any) -> Any:
    """The kernel's first call through :func:`wipservo.sim._jit.call_kernel` (compile
    announcement, damaged-cache rebuild), later calls straight to the dispatcher: an
    environment step is a few microseconds, and the cold-cache probe costs more."""
    if id(kernel) in _WARM:
        return (kernel.dispatcher if isinstance(kernel, _jitmod._Lazy) else kernel)(*args)  # noqa: SLF001
    out = _jitmod.call_kernel(kernel, *args)
    _WARM.add(id(kernel))
    return out


def balance_step(P: np.ndarray, I: np.ndarray, X: np.ndarray, rec: np.ndarray,
                 frames: np.ndarray, record: bool, n_sub: int, Xc: np.ndarray) -> int:
    """Compiled: :func:`advance` (the torques already in ``P``), then :func:`peek_sense`
    into ``Xc``; the status code."""
    return _call(_balance_step, P, I, X, rec, frames, record, n_sub, Xc, *_stand_ins())


def servo_step(P: np.ndarray, I: np.ndarray, X: np.ndarray, rec: np.ndarray,
               frames: np.ndarray, record: bool, n_sub: int, Xc: np.ndarray) -> int:
    """Compiled: :func:`advance` with :func:`agent_servo` (the command already in ``X``),
    then :func:`peek_frame` into ``Xc``; the status code."""
    return _call(_servo_step, P, I, X, rec, frames, record, n_sub, Xc,
                 _agent_servo(), *_stand_ins())


def _lanes(kernel: Any, PP: np.ndarray, II: np.ndarray, XX: np.ndarray, XC: np.ndarray,
           scratch: tuple[np.ndarray, np.ndarray], ACT: np.ndarray, ACTIVE: np.ndarray,
           n_sub: int, *hooks: Any) -> None:
    _call(kernel, PP, II, XX, XC, scratch[0], scratch[1], ACT, ACTIVE, n_sub, *hooks)


def balance_lanes(PP: np.ndarray, II: np.ndarray, XX: np.ndarray, XC: np.ndarray,
                  scratch: tuple[np.ndarray, np.ndarray], ACT: np.ndarray,
                  ACTIVE: np.ndarray, n_sub: int) -> None:
    """Every lane ``e`` with ``ACTIVE[e]``: the torques ``ACT[e]`` into ``PP[e]``, then
    :func:`advance`; every lane: :func:`peek_sense` into ``XC[e]`` (threads over the
    lanes)."""
    _lanes(_balance_lanes, PP, II, XX, XC, scratch, ACT, ACTIVE, n_sub, *_stand_ins())


def servo_lanes(PP: np.ndarray, II: np.ndarray, XX: np.ndarray, XC: np.ndarray,
                scratch: tuple[np.ndarray, np.ndarray], ACT: np.ndarray,
                ACTIVE: np.ndarray, n_sub: int) -> None:
    """Every lane ``e`` with ``ACTIVE[e]``: the command ``ACT[e]`` into the servo memory,
    then :func:`advance` with :func:`agent_servo`; every lane: :func:`peek_frame`."""
    _lanes(_servo_lanes, PP, II, XX, XC, scratch, ACT, ACTIVE, n_sub,
           _agent_servo(), *_stand_ins())


def peek_lanes(kind: str, PP: np.ndarray, II: np.ndarray, XX: np.ndarray, XC: np.ndarray,
               scratch: tuple[np.ndarray, np.ndarray]) -> None:
    """The observation copies of every lane without stepping any (after resets)."""
    act = np.zeros((XX.shape[0], 2))
    off = np.zeros(XX.shape[0], dtype=np.bool_)
    (balance_lanes if kind == "balance" else servo_lanes)(PP, II, XX, XC, scratch, act,
                                                          off, 0)
