"""Components -> the flat episode layout: one packer per built-in component type.

:func:`build_episode` turns a plant, a balance controller, a sensor model, a reference
source and a :class:`~wipservo.sim.SimConfig` into the arrays ``P`` and ``I`` of
:mod:`wipservo.sim.layout`, plus Python hooks for the user components that have no
packer (they run in the interpreted mode only). Packers are registered per exact type
with :func:`register_packer` (a subclass that changes behaviour is a user component
until it registers its own), and read only the components' public attributes.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..control.servo import ServoMeasurement, SwitchedServoController
from ..errors import InputError
from . import layout as lay
from . import packers
from .config import SimConfig
from .protocols import ConstantReference, ReferenceSource
from .result import STATUSES
from .visual import VisualServoSource

__all__ = ["NotCompilableError", "Episode", "build_episode", "register_packer", "PACKERS"]


class NotCompilableError(TypeError):
    """A component of a run has no compiled form (the message names it)."""


#: exact type -> packer(obj, P, I, ctx) for the built-in components
PACKERS: dict[type, Callable[..., None]] = {}


def register_packer(cls: type) -> Callable[[Callable[..., None]], Callable[..., None]]:
    """Decorator: ``fn(obj, P, I, ctx)`` packs instances of exactly ``cls``."""

    def deco(fn: Callable[..., None]) -> Callable[..., None]:
        PACKERS[cls] = fn
        return fn

    return deco


pack_context = packers.pack_context
_Ctx = packers.PackContext

# --------------------------------------------------------------------------- built-ins
def _register_builtins() -> None:
    """Register :data:`wipservo.sim.packers.BUILTIN` (``"module.Class"`` -> packer)."""
    import importlib

    for name, fn in packers.BUILTIN.items():
        module, _, cls = name.rpartition(".")
        PACKERS.setdefault(getattr(importlib.import_module(module), cls), fn)


_register_builtins()


# --------------------------------------------------------------------------- hooks
class ControllerHook:
    """A Python balance controller in the interpreted tick; keeps its info dict."""

    def __init__(self, controller: Any) -> None:
        self.controller = controller
        self.info: dict[str, float] = {}

    def __call__(self, t: float, meas: np.ndarray, v_d: float, omega_d: float
                 ) -> tuple[float, float]:
        out = self.controller(t, np.array(meas), v_d, omega_d)
        self.info = out[2] if len(out) > 2 else {}
        return out[0], out[1]


class SensorHook:
    """A Python sensor model (``reset(rng)``, ``measure(t, state)``) in the tick."""

    def __init__(self, sensors: Any) -> None:
        self.sensors = sensors

    def __call__(self, t: float, X: np.ndarray) -> None:
        X[lay.X_MEAS:lay.X_MEAS + 9] = self.sensors.measure(t, np.array(X[lay.X_S:lay.X_S + 9]))


class ReferenceHook:
    """A Python reference source (``update(t, state) -> ReferenceUpdate``) in the tick."""

    def __init__(self, source: Any) -> None:
        self.source = source
        self.info: dict[str, float] | None = None
        self.message = ""

    def __call__(self, t: float, X: np.ndarray) -> tuple[float, float, int]:
        # a user source sees what the sensors measured, as every controller does
        upd = self.source.update(t, np.array(X[lay.X_MEAS:lay.X_MEAS + 9]))
        self.info = upd.info
        code = lay.ST_RUNNING
        if upd.status is not None:
            if upd.status not in STATUSES:
                raise InputError(f"reference source returned status {upd.status!r}: allowed "
                                 f"{', '.join(STATUSES)}")
            code = lay.STATUS_CODES[upd.status]
            self.message = upd.message or f"{upd.status} at t = {t:.3f} s"
        return float(upd.v_d), float(upd.omega_d), code


class ServoHook:
    """A Python servo controller (``__call__(ServoMeasurement) -> ServoOutput``) fed
    the delayed measurement of the visual loop."""

    def __init__(self, servo: Any) -> None:
        self.servo = servo
        self.info: dict[str, float] | None = None

    def __call__(self, X: np.ndarray, q: int) -> tuple[float, float, bool]:
        meas = ServoMeasurement(
            float(X[q + lay.Q_T]), np.array(X[q + lay.Q_HC:q + lay.Q_HC + 5]),
            np.array(X[q + lay.Q_NC:q + lay.Q_NC + 5]), X[q + lay.Q_VIS:q + lay.Q_VIS + 5] != 0.0,
            float(X[q + lay.Q_R]), float(X[q + lay.Q_V]), float(X[q + lay.Q_THETA]),
            float(X[q + lay.Q_BETA]), float(X[q + lay.Q_W]))
        out = self.servo(meas)
        self.info = dict(out.info)
        return float(out.v_d), float(out.omega_d), out.mode == "DONE"


class PlantHook:
    """A plant without a compiled form (``step(s, u, dt)`` in place, ``fell``, ``limit``
    or ``saturate``; e.g. a physics engine) in the interpreted tick."""

    def __init__(self, plant: Any) -> None:
        self.plant = plant
        self._s = np.zeros(9)
        self._u = np.zeros(2)

    def __call__(self, X: np.ndarray, dt: float) -> None:
        s = self._s
        s[:] = X[lay.X_S:lay.X_S + 9]
        X[lay.X_S_PRE:lay.X_S_PRE + 9] = s
        self._u[0], self._u[1] = X[lay.X_U], X[lay.X_U + 1]
        X[lay.X_APPLIED], X[lay.X_APPLIED + 1] = self._u[0], self._u[1]
        self.plant.step(s, self._u, dt)
        X[lay.X_S:lay.X_S + 9] = s


def _is_jitted(fn: Any) -> bool:
    return hasattr(fn, "py_func") and hasattr(fn, "signatures")


# --------------------------------------------------------------------------- episode
@dataclass
class Episode:
    """The packed description of one run.

    Attributes
    ----------
    P, I : ndarray
        Parameters and codes (:mod:`wipservo.sim.layout`).
    hooks : tuple
        ``(ctrl_hook, sens_hook, ref_hook, servo_hook, plant_hook, camera_hook)`` for the
        interpreted mode.
    jit_controller : callable or None
        A numba-jitted user controller (passed to the compiled kernel).
    jit_camera : str or None
        ``"roi"``: the compiled kernel takes the jitted ROI camera as its camera hook.
    python_only : list of str
        The components that only run interpreted (why the run cannot compile).
    input_names : tuple of str
    has_goal : bool
    frame_kind : {"none", "visual", "hook"}
        What the frame records hold besides the time.
    """

    P: np.ndarray
    I: np.ndarray
    hooks: tuple[Any, Any, Any, Any, Any, Any]
    jit_controller: Any
    jit_camera: Any
    python_only: list[str]
    input_names: tuple[str, ...]
    has_goal: bool
    frame_kind: str
    components: dict[str, Any]

    @property
    def compilable(self) -> bool:
        """True when every component has a compiled form."""
        return not self.python_only

    def compile_reason(self) -> str | None:
        """Why the run cannot compile (``None`` when it can)."""
        if not self.python_only:
            return None
        return "; ".join(self.python_only)


def _as_source(reference: Any) -> Any:
    if isinstance(reference, ReferenceSource):
        return reference
    if callable(reference):
        return None
    try:
        v, w = reference
    except (TypeError, ValueError):
        raise InputError(f"reference = {reference!r}: expected (v_d, omega_d), a function "
                         "of time or a ReferenceSource") from None
    return ConstantReference(v, w)


def _packer(obj: Any) -> Callable[..., None] | None:
    return PACKERS.get(type(obj))


def build_episode(plant: Any, controller: Any = None, reference: Any = (0.0, 0.0),
                  config: SimConfig | None = None, sensors: Any = None) -> Episode:
    """Pack a run's components; Python hooks for those without a packer.

    Raises
    ------
    ValueError
        For an inconsistent set (a WIP without a controller, a plant that is neither a
        built-in one nor packable).
    """
    cfg = config or SimConfig()
    ctx = _Ctx()
    python_only: list[str] = []
    ctrl_hook = sens_hook = ref_hook = servo_hook = plant_hook = camera_hook = None
    jit_camera = None
    jit_ctrl = None
    n_push = len(getattr(plant, "pushes", ()))
    P = np.zeros(lay.p_size(n_push))
    I = np.zeros(lay.N_I, dtype=np.int64)
    # configuration first (packers use dt)
    P[lay.P_DT] = cfg.dt
    P[lay.P_CTRL_RATIO] = cfg.control_ratio
    P[lay.P_FRAME_RATIO] = cfg.frame_ratio
    P[lay.P_FALL] = cfg.fall_limit
    I[lay.I_N_STEPS] = cfg.n_steps
    I[lay.I_RECORD_EVERY] = cfg.record_every
    # plant
    pk = _packer(plant)
    if pk is not None:
        pk(plant, P, I, ctx)
    else:
        for attr in ("step", "name", "input_names", "needs_controller"):
            if not hasattr(plant, attr):
                raise InputError(f"plant: {type(plant).__name__} has no {attr!r} (a plant "
                                 "needs step(s, u, dt), name, input_names, needs_controller)")
        # an external plant: the loop's rules (saturation, fall) use its declared limits
        I[lay.I_PLANT] = lay.PLANT_WIP if plant.needs_controller else lay.PLANT_UNICYCLE
        params = getattr(plant, "params", None)
        if params is not None:
            P[lay.P_PA:lay.P_PA + 21] = params.as_array()
            ctx.robot = params
        lim = float(getattr(plant, "limit", math.inf))
        P[lay.P_TAU_PLANT] = lim
        P[lay.P_UNI:lay.P_UNI + 4] = (1.0, 1.0, getattr(plant, "v_limit", math.inf),
                                      getattr(plant, "omega_limit", math.inf))
        plant_hook = PlantHook(plant)
        python_only.append(f"plant: {type(plant).__name__} has no compiled form")
    # controller
    P[lay.P_CPA:lay.P_CPA + 21] = P[lay.P_PA:lay.P_PA + 21]
    if controller is None:
        if plant.needs_controller:
            raise InputError(f"controller: plant {plant.name!r} needs a balance controller")
        I[lay.I_CTRL] = lay.CTRL_NONE
    elif not plant.needs_controller:
        raise InputError(f"controller: plant {plant.name!r} takes the velocity command "
                         "directly (no balance controller)")
    else:
        ck = _packer(controller)
        if ck is not None:
            ck(controller, P, I, ctx)
        elif _is_jitted(controller):
            I[lay.I_CTRL] = lay.CTRL_NONE
            I[lay.I_CTRL_HOOK] = 1
            jit_ctrl = controller
            ctrl_hook = controller.py_func
        elif callable(controller):
            I[lay.I_CTRL] = lay.CTRL_NONE
            I[lay.I_CTRL_HOOK] = 1
            ctrl_hook = ControllerHook(controller)
            python_only.append(f"controller: {type(controller).__name__} is a Python "
                               "callable (a numba-jitted function compiles)")
        else:
            raise InputError(f"controller: {controller!r} is not callable")
    # sensors
    if sensors is not None:
        sk = _packer(sensors)
        if sk is not None:
            sk(sensors, P, I, ctx)
        else:
            sens_hook = SensorHook(sensors)
            python_only.append(f"sensors: {type(sensors).__name__} has no compiled form")
    # reference
    src = _as_source(reference)
    frame_kind = "none"
    if src is None:
        from .protocols import FunctionReference

        src = FunctionReference(reference)
    rk = _packer(src)
    if rk is not None:
        rk(src, P, I, ctx)
        if type(src) is VisualServoSource:
            frame_kind = "visual"
            if src.image.model == "mujoco":
                from .camera_hooks import MuJoCoCameraHook

                camera_hook = MuJoCoCameraHook(src, plant)
                python_only.append("camera: MuJoCo's renderer (camera.image.model = "
                                   "'mujoco') runs interpreted only")
            elif src.image.rendered and src.image.detector == "opencv":
                from .camera_hooks import OpenCVCameraHook

                camera_hook = OpenCVCameraHook(src)
                python_only.append("camera: the OpenCV detector (camera.image.detector = "
                                   "'opencv') runs interpreted only ('roi' compiles)")
            elif src.image.rendered:
                from .imaging import roi_camera

                camera_hook = roi_camera
                jit_camera = "roi"
            if type(src.servo) is SwitchedServoController:
                packers.pack_servo(src.servo, P, I)
            else:
                servo_hook = ServoHook(src.servo)
                python_only.append(f"servo: {type(src.servo).__name__} has no compiled "
                                   "form (SwitchedServoController has)")
    else:
        ref_hook = ReferenceHook(src)
        frame_kind = "hook"
        python_only.append(f"reference: {type(src).__name__} has no compiled form "
                           "(constants and VisualServoSource have)")
    I[lay.I_HAS_GOAL] = int(bool(src.has_goal))
    return Episode(P=P, I=I, hooks=(ctrl_hook, sens_hook, ref_hook, servo_hook, plant_hook,
                                                camera_hook),
                   jit_controller=jit_ctrl, jit_camera=jit_camera, python_only=python_only,
                   input_names=tuple(plant.input_names), has_goal=bool(src.has_goal),
                   frame_kind=frame_kind,
                   components={"plant": plant, "controller": controller, "sensors": sensors,
                               "reference": src})
