"""The packers: each built-in component type -> its entries of the flat layout.

One function per component type writes the component's public attributes into the
arrays ``P`` and ``I`` of :mod:`wipservo.sim.layout` (``fn(obj, P, I, ctx)``). They read
attributes only, so this module imports no component class: :mod:`wipservo.sim.pack`
registers them per exact type (:data:`~wipservo.sim.pack.PACKERS`), and a component that
packs itself for stand-alone use (``ActuatedWIPPlant.step``, ``NoisySensors.reset``)
calls its packer from here without an import circle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..control.lqr import REFERENCE_VARIANTS
from ..control.servo import N_GAINS
from ..dynamics.integrate import slope_gradient
from . import layout as lay

__all__ = ["BUILTIN", "packs", "pack_context", "pack_wip", "pack_actuated", "pack_unicycle",
           "pack_lqr", "pack_pfl", "pack_ideal", "pack_noisy", "pack_constant", "pack_visual",
           "pack_image", "pack_servo"]


#: "module.Class" of a built-in component type -> its packer (registered for exactly that
#: type by :mod:`wipservo.sim.pack`, which resolves the names).
BUILTIN: dict[str, Any] = {}


def packs(type_name: str) -> Any:
    """Decorator: the packer ``fn(obj, P, I, ctx)`` of the component type ``type_name``
    (``"module.Class"``; a name, so that this module imports no component)."""

    def deco(fn: Any) -> Any:
        BUILTIN[type_name] = fn
        return fn

    return deco


@dataclass
class PackContext:
    """What packers need from each other (e.g. the robot for the sensors)."""

    robot: Any = None


def pack_context() -> PackContext:
    """A fresh packing context (for packing one component on its own)."""
    return PackContext()


# --------------------------------------------------------------------------- plants
@packs("wipservo.sim.plants.WIPPlant")
def pack_wip(plant: Any, P: np.ndarray, I: np.ndarray, ctx: PackContext) -> None:
    I[lay.I_PLANT] = lay.PLANT_WIP
    P[lay.P_PA:lay.P_PA + 21] = plant.params.as_array()
    P[lay.P_TAU_PLANT] = float(plant.limit)
    P[lay.P_UNI:lay.P_UNI + 4] = (1.0, 1.0, math.inf, math.inf)
    P[lay.P_PUSH_H0] = plant.params.com_height
    P[lay.P_MU] = plant.friction
    ctx.robot = plant.params


@packs("wipservo.sim.actuators.ActuatedWIPPlant")
def pack_actuated(plant: Any, P: np.ndarray, I: np.ndarray, ctx: PackContext) -> None:
    pack_wip(plant, P, I, ctx)
    tau_m = plant.motor.tau
    if tau_m > 0.0:
        dt = P[lay.P_DT]
        a = math.exp(-dt / tau_m)
        I[lay.I_LAG] = 1
        P[lay.P_LAG_A] = a
        P[lay.P_LAG_FRAC] = tau_m / dt * (1.0 - a)  # mean of exp(-t / tau_m) over a step
    I[lay.I_SLOPE] = int(plant.slope != 0.0)
    P[lay.P_SLOPE_G_X], P[lay.P_SLOPE_G_Y] = slope_gradient(plant.slope, plant.slope_heading)
    for i, p in enumerate(plant.pushes):  # the P tail (sized by build_episode)
        o = lay.P_PUSHES + lay.N_PUSH_FIELDS * i
        P[o:o + 4] = (p.t, p.force, p.duration,
                      p.height if p.height is not None else P[lay.P_PUSH_H0])
    I[lay.I_N_PUSH] = len(plant.pushes)


@packs("wipservo.sim.plants.UnicyclePlant")
def pack_unicycle(plant: Any, P: np.ndarray, I: np.ndarray, ctx: PackContext) -> None:
    I[lay.I_PLANT] = lay.PLANT_UNICYCLE
    P[lay.P_UNI:lay.P_UNI + 4] = (plant.R, plant.W, plant.v_limit, plant.omega_limit)
    P[lay.P_TAU_PLANT] = math.inf


# --------------------------------------------------------------------------- controllers
@packs("wipservo.control.lqr.LQRController")
def pack_lqr(c: Any, P: np.ndarray, I: np.ndarray, ctx: PackContext) -> None:
    I[lay.I_CTRL] = lay.CTRL_LQR
    I[lay.I_LQR_REF] = REFERENCE_VARIANTS.index(c.reference)
    P[lay.P_CPA:lay.P_CPA + 21] = c.params.as_array()
    P[lay.P_K:lay.P_K + 12] = np.asarray(c.K, dtype=float).reshape(12)
    P[lay.P_TAU_CTRL] = float(c.params.torque_limit)


@packs("wipservo.control.pfl.PFLController")
def pack_pfl(c: Any, P: np.ndarray, I: np.ndarray, ctx: PackContext) -> None:
    I[lay.I_CTRL] = lay.CTRL_PFL
    I[lay.I_PFL_ZERO] = int(c.mode == "zero_input")
    I[lay.I_PFL_LITERAL] = int(c.variant == "paper_literal")
    P[lay.P_CPA:lay.P_CPA + 21] = c.params.as_array()
    P[lay.P_TAU_CTRL] = float(c.params.torque_limit)
    P[lay.P_K1], P[lay.P_K2], P[lay.P_KRHO] = c.K1, c.K2, c.k_rho
    P[lay.P_RHO_MAX], P[lay.P_KOMEGA] = c.rho_max, c.k_omega


# --------------------------------------------------------------------------- sensors
@packs("wipservo.sim.protocols.IdealSensors")
def pack_ideal(s: Any, P: np.ndarray, I: np.ndarray, ctx: PackContext) -> None:
    I[lay.I_SENSORS] = 0


@packs("wipservo.sim.sensors.NoisySensors")
def pack_noisy(s: Any, P: np.ndarray, I: np.ndarray, ctx: PackContext) -> None:
    nz = s.noise
    I[lay.I_SENSORS] = int(not nz.is_ideal)
    I[lay.I_PITCH_GYRO] = int(nz.pitch_from_gyro)
    I[lay.I_RATES_ENC] = int(nz.rates_from_encoders)
    I[lay.I_ENC_COUNTS] = nz.encoder_counts_per_rev
    P[lay.P_S_PITCH_STD], P[lay.P_S_GYRO_STD] = nz.pitch_std, nz.gyro_std
    P[lay.P_S_GYRO_BIAS], P[lay.P_S_TILT_TAU] = nz.gyro_bias, nz.tilt_filter_tau
    P[lay.P_S_ODO_STD] = nz.odometry_std
    P[lay.P_S_PITCH_BIAS] = nz.pitch_bias
    P[lay.P_S_ODO_BIAS_LEFT], P[lay.P_S_ODO_BIAS_RIGHT] = nz.odometry_bias_l, nz.odometry_bias_r
    P[lay.P_S_R], P[lay.P_S_W] = s.R, s.W


# --------------------------------------------------------------------------- references
@packs("wipservo.sim.protocols.ConstantReference")
def pack_constant(r: Any, P: np.ndarray, I: np.ndarray, ctx: PackContext) -> None:
    I[lay.I_REF] = lay.REF_CONSTANT
    P[lay.P_CONST_V], P[lay.P_CONST_W] = r.v_d, r.omega_d


@packs("wipservo.sim.visual.VisualServoSource")
def pack_visual(src: Any, P: np.ndarray, I: np.ndarray, ctx: PackContext) -> None:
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
    pack_image(src, P, I)
    tr = src.theta_tracking
    P[lay.P_TRACKER:lay.P_TRACKER + 7] = (float(tr.enabled), tr.bearing_std(nz, cam.focal_px,
                                                                   src.image),
                                      tr.process_std, tr.min_quality, tr.gate, tr.llr_lock,
                                      float(tr.max_acquire_frames))


def pack_image(src: Any, P: np.ndarray, I: np.ndarray) -> None:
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


def pack_servo(servo: Any, P: np.ndarray, I: np.ndarray) -> None:
    P[lay.P_G:lay.P_G + N_GAINS] = servo.g
    if servo.params.final == "B":
        I[lay.I_FINAL] = lay.FINAL_B
        I[lay.I_IBVS_I], I[lay.I_IBVS_J] = servo.ibvs_dots
        P[lay.P_IBVS:lay.P_IBVS + 6] = (servo.h_goal[0], servo.h_goal[1], servo.goal_depths[0],
                                    servo.goal_depths[1], servo.params.k_ibvs,
                                    servo.params.r_star)
