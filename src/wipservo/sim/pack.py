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

from ..control.lqr import REFERENCE_VARIANTS, LQRController
from ..control.pfl import PFLController
from ..control.servo import N_GAINS, ServoMeasurement, SwitchedServoController
from . import layout as lay
from .actuators import ActuatedWIPPlant
from .config import SimConfig
from .plants import UnicyclePlant, WIPPlant
from .protocols import ConstantReference, IdealSensors, ReferenceSource
from .result import STATUSES
from .sensors import NoisySensors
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


@dataclass
class _Ctx:
    """What packers need from each other (e.g. the robot for the sensors)."""

    robot: Any = None


def pack_context() -> _Ctx:
    """A fresh packing context (for packing one component on its own)."""
    return _Ctx()


# --------------------------------------------------------------------------- plants
@register_packer(WIPPlant)
def _pack_wip(plant: WIPPlant, P: np.ndarray, I: np.ndarray, ctx: _Ctx) -> None:
    I[lay.I_PLANT] = lay.PLANT_WIP
    P[lay.P_PA:lay.P_PA + 21] = plant.params.as_array()
    P[lay.P_TAU_PLANT] = float(plant.limit)
    P[lay.P_UNI:lay.P_UNI + 4] = (1.0, 1.0, math.inf, math.inf)
    P[lay.P_PUSH_H0] = plant.params.com_height
    P[lay.P_MU] = plant.friction
    ctx.robot = plant.params


@register_packer(ActuatedWIPPlant)
def _pack_actuated(plant: ActuatedWIPPlant, P: np.ndarray, I: np.ndarray, ctx: _Ctx) -> None:
    _pack_wip(plant, P, I, ctx)  # type: ignore[arg-type]
    tau_m = plant.motor.tau
    if tau_m > 0.0:
        dt = P[lay.P_DT]
        a = math.exp(-dt / tau_m)
        I[lay.I_LAG] = 1
        P[lay.P_LAG_A] = a
        P[lay.P_LAG_FRAC] = tau_m / dt * (1.0 - a)  # mean of exp(-t / tau_m) over a step
    I[lay.I_SLOPE] = int(plant.slope != 0.0)
    P[lay.P_TAN_SLOPE], P[lay.P_SLOPE_HEADING] = math.tan(plant.slope), plant.slope_heading
    for i, p in enumerate(plant.pushes):  # the P tail (sized by build_episode)
        o = lay.P_PUSHES + lay.N_PUSH_FIELDS * i
        P[o:o + 4] = (p.t, p.force, p.duration,
                      p.height if p.height is not None else P[lay.P_PUSH_H0])
    I[lay.I_N_PUSH] = len(plant.pushes)


@register_packer(UnicyclePlant)
def _pack_unicycle(plant: UnicyclePlant, P: np.ndarray, I: np.ndarray, ctx: _Ctx) -> None:
    I[lay.I_PLANT] = lay.PLANT_UNICYCLE
    P[lay.P_UNI:lay.P_UNI + 4] = (plant.R, plant.W, plant.v_limit, plant.omega_limit)
    P[lay.P_TAU_PLANT] = math.inf


# --------------------------------------------------------------------------- controllers
@register_packer(LQRController)
def _pack_lqr(c: LQRController, P: np.ndarray, I: np.ndarray, ctx: _Ctx) -> None:
    I[lay.I_CTRL] = lay.CTRL_LQR
    I[lay.I_LQR_REF] = REFERENCE_VARIANTS.index(c.reference)
    P[lay.P_CPA:lay.P_CPA + 21] = c.params.as_array()
    P[lay.P_K:lay.P_K + 12] = np.asarray(c.K, dtype=float).reshape(12)
    P[lay.P_TAU_CTRL] = float(c.params.torque_limit)


@register_packer(PFLController)
def _pack_pfl(c: PFLController, P: np.ndarray, I: np.ndarray, ctx: _Ctx) -> None:
    I[lay.I_CTRL] = lay.CTRL_PFL
    I[lay.I_PFL_ZERO] = int(c.mode == "zero_input")
    I[lay.I_PFL_LITERAL] = int(c.variant == "paper_literal")
    P[lay.P_CPA:lay.P_CPA + 21] = c.params.as_array()
    P[lay.P_TAU_CTRL] = float(c.params.torque_limit)
    P[lay.P_K1], P[lay.P_K2], P[lay.P_KRHO] = c.K1, c.K2, c.k_rho
    P[lay.P_RHO_MAX], P[lay.P_KOMEGA] = c.rho_max, c.k_omega


# --------------------------------------------------------------------------- sensors
@register_packer(IdealSensors)
def _pack_ideal(s: IdealSensors, P: np.ndarray, I: np.ndarray, ctx: _Ctx) -> None:
    I[lay.I_SENSORS] = 0


@register_packer(NoisySensors)
def _pack_noisy(s: NoisySensors, P: np.ndarray, I: np.ndarray, ctx: _Ctx) -> None:
    nz = s.noise
    I[lay.I_SENSORS] = int(not nz.is_ideal)
    I[lay.I_PITCH_GYRO] = int(nz.pitch_from_gyro)
    I[lay.I_RATES_ENC] = int(nz.rates_from_encoders)
    I[lay.I_ENC_COUNTS] = nz.encoder_counts_per_rev
    P[lay.P_S_PITCH_STD], P[lay.P_S_GYRO_STD] = nz.pitch_std, nz.gyro_std
    P[lay.P_S_GYRO_BIAS], P[lay.P_S_TILT_TAU] = nz.gyro_bias, nz.tilt_filter_tau
    P[lay.P_S_ODO_STD] = nz.odometry_std
    P[lay.P_S_PITCH_BIAS] = nz.pitch_bias
    P[lay.P_S_ODO_BIAS], P[lay.P_S_ODO_BIAS + 1] = nz.odometry_bias_l, nz.odometry_bias_r
    P[lay.P_S_R], P[lay.P_S_W] = s.R, s.W


# --------------------------------------------------------------------------- references
@register_packer(ConstantReference)
def _pack_constant(r: ConstantReference, P: np.ndarray, I: np.ndarray, ctx: _Ctx) -> None:
    I[lay.I_REF] = lay.REF_CONSTANT
    P[lay.P_CONST_V], P[lay.P_CONST_W] = r.v_d, r.omega_d


@register_packer(VisualServoSource)
def _pack_visual(src: VisualServoSource, P: np.ndarray, I: np.ndarray, ctx: _Ctx) -> None:
    I[lay.I_REF] = lay.REF_VISUAL
    I[lay.I_METHOD] = {"exact": lay.METHOD_EXACT, "first_order": lay.METHOD_FIRST_ORDER,
                     "raw": lay.METHOD_RAW, "h_only": lay.METHOD_RAW}[src.method]
    I[lay.I_THETA_TRUE] = int(src.theta_source == "true")
    nz = src.noise
    I[lay.I_LATENCY] = nz.latency_frames
    P[lay.P_PTS:lay.P_PTS + 15] = np.asarray(src.points, dtype=float).reshape(15)
    cam, lm = src.camera, src.landmark
    P[lay.P_LAM], P[lay.P_AXLE], P[lay.P_MOUNT] = cam.focal_px, src.robot.wheel_radius, \
        cam.mount_height
    P[lay.P_HMIN], P[lay.P_HMAX] = src.h_lim
    P[lay.P_NMIN], P[lay.P_NMAX] = src.n_lim
    P[lay.P_LX], P[lay.P_LY] = lm.position_xy
    P[lay.P_FACING], P[lay.P_SIZE] = lm.facing, lm.size
    P[lay.P_LOST_TIMEOUT] = src.lost_timeout
    gt = src.goal
    P[lay.P_GOAL:lay.P_GOAL + 6] = (gt.r_star, gt.r, gt.theta, gt.beta, gt.v, gt.omega)
    P[lay.P_PIX_STD], P[lay.P_RANGE_STD] = nz.pixel_std, nz.range_std
    P[lay.P_VPITCH_STD], P[lay.P_DROPOUT] = nz.pitch_std, nz.dropout
    _pack_image(src, P, I)
    tr = src.theta_tracking
    P[lay.P_TRACKER:lay.P_TRACKER + 7] = (float(tr.enabled), tr.bearing_std(nz, cam.focal_px,
                                                                   src.image),
                                      tr.process_std, tr.min_quality, tr.gate, tr.llr_lock,
                                      float(tr.max_acquire_frames))


def _pack_image(src: VisualServoSource, P: np.ndarray, I: np.ndarray) -> None:
    """The rendered camera's block ``P_IMG`` (``vision.render`` ``IM_*`` indices)."""
    from ..vision import render as rd

    im, cam, lm = src.image, src.camera, src.landmark
    I[lay.I_CAMERA_MODEL] = lay.CAMERA_RENDERED if im.rendered else lay.CAMERA_POINTS
    I[lay.I_DETECTOR] = lay.DETECTOR_OPENCV if im.detector == "opencv" else lay.DETECTOR_ROI
    G = np.zeros(rd.N_IMG)
    G[rd.IM_CX], G[rd.IM_CY] = cam.cx, cam.cy
    G[rd.IM_W], G[rd.IM_H] = cam.width_px, cam.height_px
    G[rd.IM_K1], G[rd.IM_K2] = im.k1, im.k2
    G[rd.IM_EXPOSURE] = im.exposure
    plate = im.plate_e()
    G[rd.IM_PLATE_E], G[rd.IM_DOT_E] = plate, plate * lm.dot_reflectance
    G[rd.IM_BG_E] = plate * im.background_level
    G[rd.IM_READ_E], G[rd.IM_GAIN] = im.read_noise, im.gain
    G[rd.IM_SHOT] = float(im.shot_noise)
    spheres = lm.form == "spheres"
    G[rd.IM_FORM] = rd.FORM_SPHERES if spheres else rd.FORM_PLATE
    # midway between the dots and what surrounds them (the plate, or the background)
    around = G[rd.IM_BG_E] if spheres else G[rd.IM_PLATE_E]
    # levels as the sensor delivers them: a bright scene saturates at 255 DN
    G[rd.IM_THRESH] = im.threshold if im.threshold is not None else \
        0.5 * (min(around / im.gain, 255.0) + min(G[rd.IM_DOT_E] / im.gain, 255.0))
    G[rd.IM_DOT_R] = lm.dot_radius
    half = 0.5 * lm.resolved_plate_size
    G[rd.IM_PLATE_HW] = G[rd.IM_PLATE_HH] = half
    G[rd.IM_MARGIN], G[rd.IM_MIN_AREA] = im.margin, im.min_area
    G[rd.IM_SS], G[rd.IM_BLUR_N] = im.supersample, im.blur_samples
    P[lay.P_IMG:lay.P_IMG + rd.N_IMG] = G
    pts = np.asarray(src.points, dtype=float).reshape(5, 3)
    P[lay.P_IMG_DOTS:lay.P_IMG_DOTS + 10] = rd.plane_dots(pts, lm.facing).reshape(10)


def _pack_servo(servo: SwitchedServoController, P: np.ndarray, I: np.ndarray) -> None:
    P[lay.P_G:lay.P_G + N_GAINS] = servo.g
    if servo.params.final == "B":
        I[lay.I_FINAL] = lay.FINAL_B
        I[lay.I_IBVS_I], I[lay.I_IBVS_J] = servo.ibvs_dots
        P[lay.P_IBVS:lay.P_IBVS + 6] = (servo.h_goal[0], servo.h_goal[1], servo.goal_depths[0],
                                    servo.goal_depths[1], servo.params.k_ibvs,
                                    servo.params.r_star)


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
                raise ValueError(f"reference source returned status {upd.status!r}: allowed "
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
        raise ValueError(f"reference = {reference!r}: expected (v_d, omega_d), a function "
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
                raise ValueError(f"plant: {type(plant).__name__} has no {attr!r} (a plant "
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
            raise ValueError(f"controller: plant {plant.name!r} needs a balance controller")
        I[lay.I_CTRL] = lay.CTRL_NONE
    elif not plant.needs_controller:
        raise ValueError(f"controller: plant {plant.name!r} takes the velocity command "
                         "directly (no balance controller)")
    else:
        ck = _packer(controller)
        if ck is not None:
            ck(controller, P, I, ctx)
        elif _is_jitted(controller):
            I[lay.I_CTRL] = lay.CTRL_NONE
            jit_ctrl = controller
            ctrl_hook = controller.py_func
        elif callable(controller):
            I[lay.I_CTRL] = lay.CTRL_NONE
            ctrl_hook = ControllerHook(controller)
            python_only.append(f"controller: {type(controller).__name__} is a Python "
                               "callable (a numba-jitted function compiles)")
        else:
            raise ValueError(f"controller: {controller!r} is not callable")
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
                from .mujoco_camera import MuJoCoCameraHook

                camera_hook = MuJoCoCameraHook(src, plant)
                python_only.append("camera: MuJoCo's renderer (camera.image.model = "
                                   "'mujoco') runs interpreted only")
            elif src.image.rendered and src.image.detector == "opencv":
                from .opencv_camera import OpenCVCameraHook

                camera_hook = OpenCVCameraHook(src)
                python_only.append("camera: the OpenCV detector (camera.image.detector = "
                                   "'opencv') runs interpreted only ('roi' compiles)")
            elif src.image.rendered:
                from .imaging import roi_camera

                camera_hook = roi_camera
                jit_camera = "roi"
            if type(src.servo) is SwitchedServoController:
                _pack_servo(src.servo, P, I)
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
