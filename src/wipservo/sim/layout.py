"""The declared flat layout of one episode of the closed loop (``ENGINE.md``).

Everything the single tick (:mod:`wipservo.sim.episode`) reads or changes lives in four
flat arrays, whose fields are declared here once, with names and units:

* ``P`` (float64): parameters of every component (plant, controller model and gains,
  camera, landmark, servo, noise, actuators, disturbances, rates);
* ``I`` (int64): integer codes (which plant, controller, reference, feature method) and
  counts;
* ``X`` (float64): the mutable episode state: plant state, held inputs, every
  component's memory (motor lag, sensor filters, LQR reference, servo modes, tracker,
  latency ring, lost timer), the random generator streams, counters and the end status;
* record rows ``R`` (one row per recorded plant step) and frame rows ``F`` (one per
  camera frame), whose column names are the result's column names.

The offsets are module constants (numba folds them into the compiled code); the
variable-length tails (latency ring in ``X``, pushes in ``P``) start at the end of their
fixed blocks and are sized by ``I``. Column names, info keys and status messages come
from ..errors import InputError
from these declarations only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..control.servo import N_GAINS, N_MEM
from ..params.robot import N_PARAMS
from ..vision.render import N_IMG
from .rng import N_RNG

__all__ = ["Block", "P_BLOCK", "I_BLOCK", "X_BLOCK", "REC_COLUMNS", "FRAME_COLUMNS",
           "LQR_INFO", "PFL_INFO", "INFO_NAMES", "STATUS_CODES", "x_size", "p_size"]


@dataclass(frozen=True)
class Field:
    """One named field of a flat block: offset, length, unit, description, and the names
    of its entries (``members``; the module constant of entry ``m`` is
    ``<prefix>_<M>``, e.g. ``X_MEAS_RHO = X_MEAS + 3``)."""

    name: str
    offset: int
    size: int
    unit: str
    doc: str
    members: tuple[str, ...] = ()
    prefix: str = ""

    def constant(self, member: str) -> str:
        """The name of the module constant that holds the entry ``member``'s offset."""
        return f"{self.prefix}_{member.upper()}"


class Block:
    """A flat array layout built field by field (``add`` returns the offset)."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.fields: dict[str, Field] = {}
        self.size = 0

    def add(self, name: str, size: int = 1, unit: str = "", doc: str = "",
            members: tuple[str, ...] = (), prefix: str = "") -> int:
        """Declare a field of ``size`` entries; its offset. ``members``: the names of its
        entries (``size`` of them), whose offsets are the constants ``<prefix>_<MEMBER>``
        (:meth:`offsets`)."""
        if name in self.fields:
            raise ValueError(f"{self.name}.{name}: declared twice")
        if members and (len(members) != size or len(set(members)) != size or not prefix):
            raise ValueError(f"{self.name}.{name}: {size} distinct members and a prefix "
                             f"needed, got {members!r}")
        off = self.size
        self.fields[name] = Field(name, off, size, unit, doc, tuple(members), prefix)
        self.size += size
        return off

    def offsets(self, name: str) -> tuple[int, ...]:
        """The absolute offsets of the members of field ``name``, in order."""
        f = self.fields[name]
        return tuple(range(f.offset, f.offset + len(f.members)))

    def __getitem__(self, name: str) -> Field:
        return self.fields[name]

    def describe(self) -> list[tuple[str, int, int, str, str]]:
        """(name, offset, size, unit, doc) of every field, in offset order."""
        return [(f.name, f.offset, f.size, f.unit, f.doc) for f in self.fields.values()]


# --------------------------------------------------------------------------- codes
PLANT_WIP, PLANT_UNICYCLE = 0, 1
CTRL_NONE, CTRL_LQR, CTRL_PFL = 0, 1, 2
REF_CONSTANT, REF_VISUAL = 0, 1
METHOD_EXACT, METHOD_FIRST_ORDER, METHOD_RAW = 0, 1, 2
FINAL_A, FINAL_B = 0, 1
#: End status codes: index into :data:`wipservo.sim.result.STATUSES` (-1 running).
(ST_RUNNING, ST_COMPLETED, ST_DONE, ST_FELL, ST_LOST, ST_TIMEOUT, ST_DIVERGED, ST_OFF_GOAL,
 ST_WHEEL_LIFT, ST_WHEEL_SLIP) = range(-1, 9)
STATUS_CODES = {"completed": ST_COMPLETED, "done": ST_DONE, "fell": ST_FELL,
                "lost_landmark": ST_LOST, "timeout": ST_TIMEOUT, "diverged": ST_DIVERGED,
                "off_goal": ST_OFF_GOAL, "wheel_lift": ST_WHEEL_LIFT,
                "wheel_slip": ST_WHEEL_SLIP}
#: Why a run diverged (for the message).
CAUSE_NONE, CAUSE_CONTROLLER, CAUSE_PLANT, CAUSE_OVERFLOW = 0, 1, 2, 3
#: Which image bound a lost landmark crossed (for the message).
LOST_BEHIND, LOST_H, LOST_N, LOST_DROPOUT = 1, 2, 3, 4
N_DOTS = 5
MAX_PUSHES_HINT = 8
#: Camera models (``[camera.image] model``) and detectors on the rendered image.
CAMERA_POINTS, CAMERA_RENDERED = 0, 1
DETECTOR_ROI, DETECTOR_OPENCV = 0, 1
#: A dot inside the image that the detector on the rendered image did not find.
LOST_UNDETECTED = 5

#: The names of the five dots, in the landmark's order (:data:`wipservo.vision.landmark.
#: DOT_LABELS`), and their indices.
DOT_LABELS = ("centre", "top_plus", "top_minus", "bottom_minus", "bottom_plus")
DOT_CENTRE, DOT_TOP_PLUS, DOT_TOP_MINUS, DOT_BOTTOM_MINUS, DOT_BOTTOM_PLUS = range(N_DOTS)
STATE_COLUMNS = ("x", "y", "psi", "rho", "v", "omega", "rhodot", "theta_lw", "theta_rw")
#: Controller diagnostics: names of the info slots per controller.
LQR_INFO = ("rho_d", "saturated", "theta_r_ref", "theta_l_ref", "tau_sum_raw")
PFL_INFO = ("rho_d", "alpha", "h21", "h22", "h21_guard", "saturated", "tau_sum_raw")
#: The frame's measurement (``X_FMEAS``, the frame record's first columns).
FRAME_MEAS = ("beta", "beta_true", "r", "r_true", "theta_err", "theta_err_true",
              "n_visible", "rho_meas", "rho_true", "v_meas", "v_true", "omega_meas",
              "omega_true")

# --------------------------------------------------------------------------- I (int64)
I_BLOCK = Block("I")
I_PLANT = I_BLOCK.add("plant", doc="PLANT_WIP or PLANT_UNICYCLE")
I_CTRL = I_BLOCK.add("controller", doc="CTRL_NONE, CTRL_LQR, CTRL_PFL")
I_LQR_REF = I_BLOCK.add("lqr_reference", doc="index in lqr.REFERENCE_VARIANTS")
I_PFL_ZERO = I_BLOCK.add("pfl_zero_input", doc="PFL zero-input mode")
I_PFL_LITERAL = I_BLOCK.add("pfl_paper_literal", doc="PFL paper-literal variant")
I_REF = I_BLOCK.add("reference", doc="REF_CONSTANT or REF_VISUAL")
I_METHOD = I_BLOCK.add("feature_method", doc="METHOD_EXACT, METHOD_FIRST_ORDER, METHOD_RAW")
I_THETA_TRUE = I_BLOCK.add("theta_true", doc="theta_tilde from the simulator (1) or image")
I_LATENCY = I_BLOCK.add("latency_frames", doc="frames between capture and use")
I_N_STEPS = I_BLOCK.add("n_steps", doc="plant steps in the duration")
I_RECORD_EVERY = I_BLOCK.add("record_every", doc="plant steps per record row")
I_HAS_GOAL = I_BLOCK.add("has_goal", doc="the reference has a goal (timeout at the end)")
I_FINAL = I_BLOCK.add("servo_final", doc="FINAL_A or FINAL_B")
I_IBVS_I = I_BLOCK.add("ibvs_dot_i", doc="first dot of FINAL variant B")
I_IBVS_J = I_BLOCK.add("ibvs_dot_j", doc="second dot of FINAL variant B")
I_SENSORS = I_BLOCK.add("sensors_on", doc="the noisy sensor models are on")
I_PITCH_GYRO = I_BLOCK.add("pitch_from_gyro", doc="pitch integrated from the gyro")
I_RATES_ENC = I_BLOCK.add("rates_from_encoders", doc="wheel rates from encoder differences")
I_ENC_COUNTS = I_BLOCK.add("encoder_counts", doc="encoder counts per revolution (0 ideal)")
I_LAG = I_BLOCK.add("motor_lag_on", doc="first-order motor lag on")
I_N_PUSH = I_BLOCK.add("n_pushes", doc="number of pushes in the P tail")
I_SLOPE = I_BLOCK.add("slope_on", doc="ground slope on")
I_CAMERA_MODEL = I_BLOCK.add("camera_model", doc="CAMERA_POINTS or CAMERA_RENDERED")
I_DETECTOR = I_BLOCK.add("detector", doc="DETECTOR_ROI or DETECTOR_OPENCV (interpreted)")
I_CTRL_HOOK = I_BLOCK.add("controller_hook", doc="the balance law is the controller hook "
                          "(a jitted or Python user controller), not the built-in one")
N_I = I_BLOCK.size

# --------------------------------------------------------------------------- P (float64)
P_BLOCK = Block("P")
P_PA = P_BLOCK.add("plant", N_PARAMS, doc="true robot (WIPParams.as_array); first, so "
                   "that P itself is the plant's parameter array")
assert P_PA == 0
P_UNI = P_BLOCK.add("unicycle", 4, "m, m, m/s, rad/s", "R, W, v limit, omega limit",
                    members=("r", "w", "v_limit", "omega_limit"), prefix="P_UNI")
P_UNI_R, P_UNI_W, P_UNI_V_LIMIT, P_UNI_OMEGA_LIMIT = P_BLOCK.offsets("unicycle")
P_DT = P_BLOCK.add("dt", unit="s", doc="plant step")
P_CTRL_RATIO = P_BLOCK.add("control_ratio", doc="control period / dt")
P_FRAME_RATIO = P_BLOCK.add("frame_ratio", doc="frame period / dt")
P_FALL = P_BLOCK.add("fall_limit", unit="rad")
P_TAU_PLANT = P_BLOCK.add("plant_torque_limit", unit="N m",
                          doc="lower of the robot's and the motors' limit")
P_CONST_V = P_BLOCK.add("const_v", unit="m/s", doc="constant reference")
P_CONST_W = P_BLOCK.add("const_omega", unit="rad/s", doc="constant reference")
P_CPA = P_BLOCK.add("controller_model", N_PARAMS, doc="controller's robot model")
P_K = P_BLOCK.add("lqr_gain", 12, doc="LQR gain (2, 6) row-major")
P_TAU_CTRL = P_BLOCK.add("controller_torque_limit", unit="N m")
P_K1 = P_BLOCK.add("pfl_K1", unit="1/s^2")
P_K2 = P_BLOCK.add("pfl_K2", unit="1/s")
P_KRHO = P_BLOCK.add("pfl_k_rho", unit="rad s/m")
P_RHO_MAX = P_BLOCK.add("pfl_rho_max", unit="rad")
P_KOMEGA = P_BLOCK.add("pfl_k_omega", unit="1/s")
P_G = P_BLOCK.add("servo_gains", N_GAINS, doc="ServoParams.gains()")
P_IBVS = P_BLOCK.add("ibvs", 6, "px, px, m, m, 1/s, -",
                     "FINAL B: goal h (2), goal depths (2), gain, r*",
                     members=("h_goal_i", "h_goal_j", "depth_i", "depth_j", "gain",
                              "r_star"), prefix="P_IBVS")
(P_IBVS_H_GOAL_I, P_IBVS_H_GOAL_J, P_IBVS_DEPTH_I, P_IBVS_DEPTH_J, P_IBVS_GAIN,
 P_IBVS_R_STAR) = P_BLOCK.offsets("ibvs")
P_PTS = P_BLOCK.add("landmark_points", 3 * N_DOTS, "m", "dots (5, 3) in the world")
P_LAM = P_BLOCK.add("focal_px", unit="px")
P_AXLE = P_BLOCK.add("axle_height", unit="m")
P_MOUNT = P_BLOCK.add("mount_height", unit="m")
P_HMIN = P_BLOCK.add("h_min", unit="px")
P_HMAX = P_BLOCK.add("h_max", unit="px")
P_NMIN = P_BLOCK.add("n_min", unit="px")
P_NMAX = P_BLOCK.add("n_max", unit="px")
P_LX = P_BLOCK.add("landmark_x", unit="m")
P_LY = P_BLOCK.add("landmark_y", unit="m")
P_FACING = P_BLOCK.add("landmark_facing", unit="rad")
P_SIZE = P_BLOCK.add("landmark_size", unit="m")
P_LOST_TIMEOUT = P_BLOCK.add("lost_timeout", unit="s")
P_GOAL = P_BLOCK.add("goal_judge", 6, "m, m, rad, rad, m/s, rad/s",
                     "the end rule's goal: r*, tolerances on |e_r|, |e_theta|, |e_beta|, "
                     "|v|, |omega| of the true state at a DONE (GOAL_* indices)",
                     members=("r_star", "tol_r", "tol_theta", "tol_beta", "tol_v",
                              "tol_omega"), prefix="P_GOAL")
(P_GOAL_R_STAR, P_GOAL_TOL_R, P_GOAL_TOL_THETA, P_GOAL_TOL_BETA, P_GOAL_TOL_V,
 P_GOAL_TOL_OMEGA) = P_BLOCK.offsets("goal_judge")
P_PIX_STD = P_BLOCK.add("pixel_std", unit="px")
P_RANGE_STD = P_BLOCK.add("range_std", unit="m")
P_VPITCH_STD = P_BLOCK.add("vision_pitch_std", unit="rad")
P_DROPOUT = P_BLOCK.add("dropout", doc="probability a dot is missed")
P_TRACKER = P_BLOCK.add("tracker", 7, doc="on, sigma_b, process_std, min_quality, gate, "
                        "llr_lock, max_acquire_frames",
                        members=("on", "sigma_b", "process_std", "min_quality", "gate",
                                 "llr_lock", "max_acquire_frames"), prefix="P_TRACKER")
(P_TRACKER_ON, P_TRACKER_SIGMA_B, P_TRACKER_PROCESS_STD, P_TRACKER_MIN_QUALITY, P_TRACKER_GATE,
 P_TRACKER_LLR_LOCK, P_TRACKER_MAX_ACQUIRE_FRAMES) = P_BLOCK.offsets("tracker")
P_S_PITCH_STD = P_BLOCK.add("sensor_pitch_std", unit="rad")
P_S_GYRO_STD = P_BLOCK.add("gyro_std", unit="rad/s")
P_S_GYRO_BIAS = P_BLOCK.add("gyro_bias", unit="rad/s")
P_S_TILT_TAU = P_BLOCK.add("tilt_filter_tau", unit="s")
P_S_ODO_STD = P_BLOCK.add("odometry_std", unit="rad/s")
P_S_PITCH_BIAS = P_BLOCK.add("sensor_pitch_bias", unit="rad")
P_S_ODO_BIAS = P_BLOCK.add("odometry_bias", 2, "rad/s", "left, right wheel-rate bias",
                           members=("left", "right"), prefix="P_S_ODO_BIAS")
P_S_ODO_BIAS_LEFT, P_S_ODO_BIAS_RIGHT = P_BLOCK.offsets("odometry_bias")
P_S_R = P_BLOCK.add("sensor_wheel_radius", unit="m")
P_S_W = P_BLOCK.add("sensor_track_width", unit="m")
P_LAG_A = P_BLOCK.add("lag_decay", doc="exp(-dt / tau_m)")
P_LAG_FRAC = P_BLOCK.add("lag_mean", doc="tau_m / dt (1 - exp(-dt / tau_m))")
P_SLOPE_G = P_BLOCK.add("slope_gradient", 2, doc="tan(slope) (cos, sin)(slope_heading): the "
                        "ground's gradient in the world frame (computed once)",
                        members=("x", "y"), prefix="P_SLOPE_G")
P_SLOPE_G_X, P_SLOPE_G_Y = P_BLOCK.offsets("slope_gradient")
P_PUSH_H0 = P_BLOCK.add("push_default_height", unit="m", doc="com_height")
P_MU = P_BLOCK.add("ground_friction", doc="friction coefficient of the no-slip check "
                   "(inf: the wheel-lift check only)")
P_IMG = P_BLOCK.add("image", N_IMG, doc="rendered camera (vision.render IM_* indices)")
P_IMG_DOTS = P_BLOCK.add("image_dots", 2 * N_DOTS, "m", "dots (5, 2) in plane coordinates "
                         "(tangent, up) about the centre dot")
P_PUSHES = P_BLOCK.add("pushes", 0, "s, N, s, m", "tail: (t, force, duration, height) each")
N_P_FIXED = P_BLOCK.size
#: Entries of one push in the ``P_PUSHES`` tail (from ``P_PUSHES + N_PUSH_FIELDS * i``).
PUSH_T, PUSH_FORCE, PUSH_DURATION, PUSH_HEIGHT = range(4)
N_PUSH_FIELDS = 4
#: Entries of one dot in ``P_PTS`` (from ``P_PTS + N_PT_FIELDS * i``).
PT_X, PT_Y, PT_Z = range(3)
N_PT_FIELDS = 3
#: Entries of the goal judge ``P_GOAL``.
GOAL_RSTAR, GOAL_TOL_R, GOAL_TOL_THETA, GOAL_TOL_BETA, GOAL_TOL_V, GOAL_TOL_OMEGA = range(6)

# --------------------------------------------------------------------------- X (float64)
X_BLOCK = Block("X")
X_S = X_BLOCK.add("state", 9, doc="plant state (STATE_NAMES)",
                  members=STATE_COLUMNS, prefix="X_S")
(X_S_X, X_S_Y, X_S_PSI, X_S_RHO, X_S_V, X_S_OMEGA, X_S_RHODOT, X_S_THETA_LW,
 X_S_THETA_RW) = X_BLOCK.offsets("state")
X_S_PRE = X_BLOCK.add("state_pre", 9, doc="state before the last plant step")
X_MEAS = X_BLOCK.add("measured", 9, doc="sensor output of the last control tick",
                     members=STATE_COLUMNS, prefix="X_MEAS")
(X_MEAS_X, X_MEAS_Y, X_MEAS_PSI, X_MEAS_RHO, X_MEAS_V, X_MEAS_OMEGA, X_MEAS_RHODOT,
 X_MEAS_THETA_LW, X_MEAS_THETA_RW) = X_BLOCK.offsets("measured")
X_UCMD = X_BLOCK.add("u_cmd", 2, doc="commanded input",
                     members=("left", "right"), prefix="X_UCMD")
X_UCMD_LEFT, X_UCMD_RIGHT = X_BLOCK.offsets("u_cmd")
X_U = X_BLOCK.add("u", 2, doc="applied (saturated) command, held",
                  members=("left", "right"), prefix="X_U")
X_U_LEFT, X_U_RIGHT = X_BLOCK.offsets("u")
X_REF = X_BLOCK.add("ref", 2, "m/s, rad/s", "velocity command in force",
                    members=("v", "omega"), prefix="X_REF")
X_REF_V, X_REF_OMEGA = X_BLOCK.offsets("ref")
X_INFO = X_BLOCK.add("info", 7, doc="controller diagnostics (INFO_NAMES)",
                     members=PFL_INFO, prefix="X_INFO")
(X_INFO_RHO_D, X_INFO_ALPHA, X_INFO_H21, X_INFO_H22, X_INFO_H21_GUARD, X_INFO_SATURATED,
 X_INFO_TAU_SUM_RAW) = X_BLOCK.offsets("info")
#: The LQR's view of the info slots (:data:`LQR_INFO`; the PFL's are the members).
(X_INFO_LQR_RHO_D, X_INFO_LQR_SATURATED, X_INFO_LQR_THETA_R_REF, X_INFO_LQR_THETA_L_REF,
 X_INFO_LQR_TAU_SUM_RAW) = (X_INFO + i for i in range(len(LQR_INFO)))
X_APPLIED = X_BLOCK.add("motor_torque", 2, "N m", "lagged torques at the wheels",
                        members=("left", "right"), prefix="X_APPLIED")
X_APPLIED_LEFT, X_APPLIED_RIGHT = X_BLOCK.offsets("motor_torque")
X_K = X_BLOCK.add("k", doc="plant steps taken")
X_CTRL_J = X_BLOCK.add("control_j", doc="control ticks taken")
X_CTRL_NEXT = X_BLOCK.add("control_next_k", doc="plant step of the next control tick")
X_FRAME_J = X_BLOCK.add("frame_j", doc="frames taken")
X_FRAME_NEXT = X_BLOCK.add("frame_next_k", doc="plant step of the next frame")
X_RCOUNT = X_BLOCK.add("record_count", doc="steps since the last record")
X_NREC = X_BLOCK.add("n_records")
X_NFR = X_BLOCK.add("n_frames")
X_STATUS = X_BLOCK.add("status", doc="ST_* code")
X_CAUSE = X_BLOCK.add("cause", doc="CAUSE_* code of a divergence")
X_DINDEX = X_BLOCK.add("d_index", doc="non-finite entry index")
X_DVALUE = X_BLOCK.add("d_value", doc="value for the end message (beta at loss)")
X_LOST_WHY = X_BLOCK.add("lost_why", doc="LOST_* code of a lost landmark")
X_LOST_NMAX = X_BLOCK.add("lost_max_abs_n", unit="px", doc="max |n| of the centre at loss")
X_CTRL_RAN = X_BLOCK.add("controller_ran")
X_INFO_SEEN = X_BLOCK.add("info_seen")
X_SERVO_RAN = X_BLOCK.add("servo_ran")
X_LAST_T = X_BLOCK.add("last_t", unit="s", doc="time of the last record")
X_MAX_RHO = X_BLOCK.add("max_abs_rho", unit="rad")
X_SUM_RHO2 = X_BLOCK.add("sum_rho2", unit="rad^2")
X_MAX_TAU = X_BLOCK.add("max_abs_u")
X_LQR = X_BLOCK.add("lqr_memory", 6, doc="t_prev ok, t_prev, th_r ref, th_l ref, "
                    "dth_r ref prev, dth_l ref prev",
                    members=("ok", "t_prev", "th_r_ref", "th_l_ref", "dth_r_ref",
                             "dth_l_ref"), prefix="X_LQR")
(X_LQR_OK, X_LQR_T_PREV, X_LQR_TH_R_REF, X_LQR_TH_L_REF, X_LQR_DTH_R_REF,
 X_LQR_DTH_L_REF) = X_BLOCK.offsets("lqr_memory")
X_SENS = X_BLOCK.add("sensor_memory", 6, doc="t_prev ok, t_prev, rho_hat, gyro_prev, "
                     "th_l prev, th_r prev",
                     members=("ok", "t_prev", "rho_hat", "gyro_prev", "th_l_prev",
                              "th_r_prev"), prefix="X_SENS")
(X_SENS_OK, X_SENS_T_PREV, X_SENS_RHO_HAT, X_SENS_GYRO_PREV, X_SENS_TH_L_PREV,
 X_SENS_TH_R_PREV) = X_BLOCK.offsets("sensor_memory")
X_SERVO = X_BLOCK.add("servo_memory", N_MEM, doc="servo_law mode memory")
X_SERVO_OUT = X_BLOCK.add("servo_out", 2, "s, rad", "time and bearing of the measurement "
                          "the servo last used",
                          members=("t_used", "beta_used"), prefix="X_SERVO_OUT")
X_SERVO_OUT_T_USED, X_SERVO_OUT_BETA_USED = X_BLOCK.offsets("servo_out")
X_VIS = X_BLOCK.add("visual_memory", 3, doc="lost flag, lost since [s], theta estimate",
                    members=("lost", "lost_since", "theta"), prefix="X_VIS")
X_VIS_LOST, X_VIS_LOST_SINCE, X_VIS_THETA = X_BLOCK.offsets("visual_memory")
X_TRACK = X_BLOCK.add("tracker", 6, doc="est, var, llr, phase, n_acq, t_prev",
                      members=("est", "var", "llr", "phase", "n_acq", "t_prev"), prefix="X_TRACK")
(X_TRACK_EST, X_TRACK_VAR, X_TRACK_LLR, X_TRACK_PHASE, X_TRACK_N_ACQ,
 X_TRACK_T_PREV) = X_BLOCK.offsets("tracker")
X_RNG_CAM = X_BLOCK.add("rng_camera", N_RNG, doc="MRG32k3a stream of the camera")
X_RNG_SENS = X_BLOCK.add("rng_sensors", N_RNG, doc="MRG32k3a stream of the sensors")
X_FH = X_BLOCK.add("frame_h", N_DOTS, "px", "raw image h of the last frame",
                   members=DOT_LABELS, prefix="X_FH")
(X_FH_CENTRE, X_FH_TOP_PLUS, X_FH_TOP_MINUS, X_FH_BOTTOM_MINUS,
 X_FH_BOTTOM_PLUS) = X_BLOCK.offsets("frame_h")
X_FN = X_BLOCK.add("frame_n", N_DOTS, "px", "raw image n of the last frame",
                   members=DOT_LABELS, prefix="X_FN")
(X_FN_CENTRE, X_FN_TOP_PLUS, X_FN_TOP_MINUS, X_FN_BOTTOM_MINUS,
 X_FN_BOTTOM_PLUS) = X_BLOCK.offsets("frame_n")
X_FHC = X_BLOCK.add("frame_hc", N_DOTS, "px", "corrected h of the last frame",
                    members=DOT_LABELS, prefix="X_FHC")
(X_FHC_CENTRE, X_FHC_TOP_PLUS, X_FHC_TOP_MINUS, X_FHC_BOTTOM_MINUS,
 X_FHC_BOTTOM_PLUS) = X_BLOCK.offsets("frame_hc")
X_FNC = X_BLOCK.add("frame_nc", N_DOTS, "px", "corrected n of the last frame",
                    members=DOT_LABELS, prefix="X_FNC")
(X_FNC_CENTRE, X_FNC_TOP_PLUS, X_FNC_TOP_MINUS, X_FNC_BOTTOM_MINUS,
 X_FNC_BOTTOM_PLUS) = X_BLOCK.offsets("frame_nc")
X_FVIS = X_BLOCK.add("frame_visible", N_DOTS, doc="dot visible in the last frame",
                     members=DOT_LABELS, prefix="X_FVIS")
(X_FVIS_CENTRE, X_FVIS_TOP_PLUS, X_FVIS_TOP_MINUS, X_FVIS_BOTTOM_MINUS,
 X_FVIS_BOTTOM_PLUS) = X_BLOCK.offsets("frame_visible")
X_FMEAS = X_BLOCK.add("frame_measurement", 13, doc="beta, beta_true, r, r_true, theta, "
                      "theta_true, n_visible, rho_meas, rho_true, v_meas, v_true, "
                      "omega_meas, omega_true of the last frame (each estimate beside its "
                      "truth)",
                      members=FRAME_MEAS, prefix="X_FMEAS")
(X_FMEAS_BETA, X_FMEAS_BETA_TRUE, X_FMEAS_R, X_FMEAS_R_TRUE, X_FMEAS_THETA_ERR,
 X_FMEAS_THETA_ERR_TRUE, X_FMEAS_N_VISIBLE, X_FMEAS_RHO_MEAS, X_FMEAS_RHO_TRUE, X_FMEAS_V_MEAS,
 X_FMEAS_V_TRUE, X_FMEAS_OMEGA_MEAS, X_FMEAS_OMEGA_TRUE) = X_BLOCK.offsets("frame_measurement")
X_FSTAT = X_BLOCK.add("frame_statistics", 4, "rad, m, m, -",
                      "over every frame: max |beta_true|, min r_true, max r_true, fewest "
                      "dots inside the image (raw h, n against the borders, before "
                      "dropout); nan before the first frame",
                      members=("max_abs_beta_true", "min_r_true", "max_r_true",
                               "min_dots_in_image"), prefix="X_FSTAT")
(X_FSTAT_MAX_ABS_BETA_TRUE, X_FSTAT_MIN_R_TRUE, X_FSTAT_MAX_R_TRUE,
 X_FSTAT_MIN_DOTS_IN_IMAGE) = X_BLOCK.offsets("frame_statistics")
X_CONTACT = X_BLOCK.add("contact", 2, "-, N", "CONTACT_* code of the last plant step, "
                        "the lifting wheel's normal force or the slipping wheel's "
                        "friction ratio",
                        members=("code", "force"), prefix="X_CONTACT")
X_CONTACT_CODE, X_CONTACT_FORCE = X_BLOCK.offsets("contact")
X_ESTAT = X_BLOCK.add("estimation_statistics", 8, "-, rad, rad^2, -, m/s, (m/s)^2, rad, "
                      "rad^2", "over every frame: frames with a theta estimate, max and sum "
                      "of squares of its error (wrapped), frames, max and sum of squares of "
                      "the speed error v_meas - v, of the pitch error rho_meas - rho",
                      members=("theta_frames", "theta_max_err", "theta_sum_err2", "frames",
                               "v_max_err", "v_sum_err2", "rho_max_err", "rho_sum_err2"),
                      prefix="X_ESTAT")
(X_ESTAT_THETA_FRAMES, X_ESTAT_THETA_MAX_ERR, X_ESTAT_THETA_SUM_ERR2, X_ESTAT_FRAMES,
 X_ESTAT_V_MAX_ERR, X_ESTAT_V_SUM_ERR2, X_ESTAT_RHO_MAX_ERR,
 X_ESTAT_RHO_SUM_ERR2) = X_BLOCK.offsets("estimation_statistics")
X_Q = X_BLOCK.add("latency_queue", 2, doc="head, length",
                  members=("head", "length"), prefix="X_Q")
X_Q_HEAD, X_Q_LENGTH = X_BLOCK.offsets("latency_queue")
X_QUEUE = X_BLOCK.add("latency_ring", 0, doc="tail: per slot t, r, v, theta, beta, "
                      "hc (5), nc (5), visible (5), omega")
N_X_FIXED = X_BLOCK.size
#: Floats per latency slot: t, r, measured v, theta, beta, hc (5), nc (5), visible (5),
#: measured omega.
Q_T, Q_R, Q_V, Q_THETA, Q_BETA, Q_HC, Q_NC, Q_VIS, Q_W = 0, 1, 2, 3, 4, 5, 10, 15, 20
N_Q_FIELDS = 21


def x_size(latency_frames: int) -> int:
    """Length of ``X`` for a latency of ``latency_frames``."""
    return N_X_FIXED + N_Q_FIELDS * (int(latency_frames) + 1)


def p_size(n_pushes: int) -> int:
    """Length of ``P`` with ``n_pushes`` pushes."""
    return N_P_FIXED + N_PUSH_FIELDS * int(n_pushes)


# --------------------------------------------------------------------------- records
#: Record row: t, state (9), u_cmd (2), u (2), ref (2), info (7), the balance controller's
#: measured state (9; nan before the first control tick).
R_T, R_S, R_UCMD, R_U, R_REF, R_INFO = 0, 1, 10, 12, 14, 16
N_INFO = 7
R_MEAS = R_INFO + N_INFO
N_REC_COLS = R_MEAS + 9
REC_COLUMNS = (("t",) + STATE_COLUMNS + ("u_cmd_0", "u_cmd_1", "u_0", "u_1", "v_d",
                                         "omega_d")
               + tuple(f"info_{i}" for i in range(N_INFO))
               + tuple(f"{c}_meas" for c in STATE_COLUMNS))
INFO_NAMES = {CTRL_LQR: LQR_INFO, CTRL_PFL: PFL_INFO, CTRL_NONE: ()}
#: Frame row: t, the measurement, the five dots' raw and corrected coordinates, the servo.
N_FMEAS = len(FRAME_MEAS)
FRAME_BASE = FRAME_MEAS + tuple(
    f"{p}{i}" for i in range(N_DOTS) for p in ("h", "n", "hc", "nc"))
FRAME_SERVO = ("mode", "beta_t", "d", "v_d", "omega_d", "t_used", "beta_used")
FRAME_COLUMNS = ("t",) + FRAME_BASE + FRAME_SERVO
F_MEAS = 1
F_DOTS = 1 + N_FMEAS
F_SERVO = 1 + len(FRAME_BASE)
(F_SERVO_MODE, F_SERVO_BETA_T, F_SERVO_D, F_SERVO_V_D, F_SERVO_OMEGA_D, F_SERVO_T_USED,
 F_SERVO_BETA_USED) = (F_SERVO + i for i in range(len(FRAME_SERVO)))
N_FRAME_SERVO = len(FRAME_SERVO)
#: Columns of one dot in the frame row, from ``F_DOTS + N_DOT_COLS * i``.
F_DOT_H, F_DOT_N, F_DOT_HC, F_DOT_NC = range(4)
N_DOT_COLS = 4
N_FRAME_COLS = len(FRAME_COLUMNS)


def new_arrays(n_p: int, n_x: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Zeroed (P, I, X) arrays of the given lengths."""
    return np.zeros(n_p), np.zeros(N_I, dtype=np.int64), np.zeros(n_x)
