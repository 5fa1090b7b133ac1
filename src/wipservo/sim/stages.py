"""The stages of one tick of the closed loop, as pure functions over the flat layout.

Each stage reads the parameters ``P`` and codes ``I`` and updates the episode state ``X``
(:mod:`wipservo.sim.layout`); none keeps state of its own. The same source runs as plain
Python (the interpreted mode and :class:`wipservo.sim.Simulator`) and compiled by numba
(:mod:`wipservo.sim._jit`), so both modes give the same bits. The order in which the
stages run is written once, in :func:`wipservo.sim.episode.tick`.

Stages: :func:`sense` (gyro, tilt, encoders, odometry: SPEC.md 7), :func:`camera_frame`
(projection, pixel noise and dropout, pitch correction, range, bearing, theta_tilde
estimate, latency ring, lost-landmark rule, switched servo), :func:`balance_control`
(LQR with its reference bookkeeping, PFL, or the unicycle's pass-through; torque
saturation), :func:`plant_step` (motor lag, pushes, slope, the plant's one RK4 or the
exact unicycle arc).
"""

from __future__ import annotations

import math

import numpy as np

from .._jitable import jitable
from ..control import servo as _servo
from ..control.lqr import lqr_law, lqr_reference_rates
from ..control.pfl import pfl_law, pfl_outer_loop
from ..control.servo import (
    ACQUIRE,
    DONE,
    FINAL,
    M_BETA_T,
    M_D,
    M_MODE,
    acquire_law,
    final_b_update,
    servo_law,
)
from ..dynamics.contact import (
    CONTACT_LIFT_LEFT,
    CONTACT_LIFT_RIGHT,
    CONTACT_OK,
    CONTACT_SLIP_LEFT,
    contact_check,
)
from ..dynamics.integrate import wip_rk4_dist_scalar
from ..dynamics.kinematics import unicycle_step
from ..dynamics.state import N_STATE, S_OMEGA, S_RHODOT, S_V
from ..params.robot import N_PARAMS
from ..params.robot import P_R as RP_R
from ..params.robot import P_W as RP_W
from ..vision._kernels import (
    bearing_point,
    ibvs_two_dots,
    in_image,
    pitch_correct_exact_point,
    pitch_correct_first_order_point,
    project_point,
    track_theta_error,
    triangulate_theta_candidates,
    triangulate_theta_error,
)
from ..vision._kernels import wrap_angle as vision_wrap_angle
from .layout import (
    CAMERA_RENDERED,
    CAUSE_CONTROLLER,
    CTRL_LQR,
    CTRL_NONE,
    F_DOT_H,
    F_DOT_HC,
    F_DOT_N,
    F_DOT_NC,
    F_DOTS,
    F_MEAS,
    F_SERVO,
    F_SERVO_BETA_T,
    F_SERVO_BETA_USED,
    F_SERVO_D,
    F_SERVO_MODE,
    F_SERVO_OMEGA_D,
    F_SERVO_T_USED,
    F_SERVO_V_D,
    FINAL_B,
    I_CAMERA_MODEL,
    I_CTRL,
    I_ENC_COUNTS,
    I_FINAL,
    I_IBVS_I,
    I_IBVS_J,
    I_LAG,
    I_LATENCY,
    I_LQR_REF,
    I_METHOD,
    I_N_PUSH,
    I_PFL_LITERAL,
    I_PFL_ZERO,
    I_PITCH_GYRO,
    I_PLANT,
    I_RATES_ENC,
    I_REF,
    I_SENSORS,
    I_SLOPE,
    I_THETA_TRUE,
    LOST_BEHIND,
    LOST_DROPOUT,
    LOST_H,
    LOST_N,
    LOST_UNDETECTED,
    METHOD_EXACT,
    METHOD_FIRST_ORDER,
    N_DOT_COLS,
    N_DOTS,
    N_FMEAS,
    N_FRAME_SERVO,
    N_PT_FIELDS,
    N_PUSH_FIELDS,
    N_Q_FIELDS,
    P_AXLE,
    P_CONST_V,
    P_CONST_W,
    P_CPA,
    P_DROPOUT,
    P_FACING,
    P_G,
    P_GOAL_R_STAR,
    P_GOAL_TOL_BETA,
    P_GOAL_TOL_OMEGA,
    P_GOAL_TOL_R,
    P_GOAL_TOL_THETA,
    P_GOAL_TOL_V,
    P_HMAX,
    P_HMIN,
    P_IBVS_DEPTH_I,
    P_IBVS_DEPTH_J,
    P_IBVS_GAIN,
    P_IBVS_H_GOAL_I,
    P_IBVS_H_GOAL_J,
    P_IBVS_R_STAR,
    P_K,
    P_K1,
    P_K2,
    P_KOMEGA,
    P_KRHO,
    P_LAG_A,
    P_LAG_FRAC,
    P_LAM,
    P_LOST_TIMEOUT,
    P_LX,
    P_LY,
    P_MOUNT,
    P_MU,
    P_NMAX,
    P_NMIN,
    P_PIX_STD,
    P_PTS,
    P_PUSH_H0,
    P_PUSHES,
    P_RANGE_STD,
    P_RHO_MAX,
    P_S_GYRO_BIAS,
    P_S_GYRO_STD,
    P_S_ODO_BIAS_LEFT,
    P_S_ODO_BIAS_RIGHT,
    P_S_ODO_STD,
    P_S_PITCH_BIAS,
    P_S_PITCH_STD,
    P_S_R,
    P_S_TILT_TAU,
    P_S_W,
    P_SIZE,
    P_SLOPE_G_X,
    P_SLOPE_G_Y,
    P_TAU_CTRL,
    P_TAU_PLANT,
    P_TRACKER_GATE,
    P_TRACKER_LLR_LOCK,
    P_TRACKER_MAX_ACQUIRE_FRAMES,
    P_TRACKER_MIN_QUALITY,
    P_TRACKER_ON,
    P_TRACKER_PROCESS_STD,
    P_TRACKER_SIGMA_B,
    P_UNI_OMEGA_LIMIT,
    P_UNI_R,
    P_UNI_V_LIMIT,
    P_UNI_W,
    P_VPITCH_STD,
    PLANT_WIP,
    PT_X,
    PT_Y,
    PT_Z,
    PUSH_DURATION,
    PUSH_FORCE,
    PUSH_HEIGHT,
    PUSH_T,
    Q_BETA,
    Q_HC,
    Q_NC,
    Q_R,
    Q_T,
    Q_THETA,
    Q_V,
    Q_VIS,
    Q_W,
    REF_CONSTANT,
    ST_DIVERGED,
    ST_DONE,
    ST_LOST,
    ST_OFF_GOAL,
    ST_RUNNING,
    X_APPLIED_LEFT,
    X_APPLIED_RIGHT,
    X_CAUSE,
    X_CONTACT_CODE,
    X_CONTACT_FORCE,
    X_CTRL_RAN,
    X_DINDEX,
    X_DVALUE,
    X_ESTAT_FRAMES,
    X_ESTAT_RHO_MAX_ERR,
    X_ESTAT_RHO_SUM_ERR2,
    X_ESTAT_THETA_FRAMES,
    X_ESTAT_THETA_MAX_ERR,
    X_ESTAT_THETA_SUM_ERR2,
    X_ESTAT_V_MAX_ERR,
    X_ESTAT_V_SUM_ERR2,
    X_FH,
    X_FHC,
    X_FHC_BOTTOM_MINUS,
    X_FHC_BOTTOM_PLUS,
    X_FHC_CENTRE,
    X_FHC_TOP_MINUS,
    X_FHC_TOP_PLUS,
    X_FMEAS,
    X_FMEAS_BETA,
    X_FMEAS_BETA_TRUE,
    X_FMEAS_N_VISIBLE,
    X_FMEAS_OMEGA_MEAS,
    X_FMEAS_OMEGA_TRUE,
    X_FMEAS_R,
    X_FMEAS_R_TRUE,
    X_FMEAS_RHO_MEAS,
    X_FMEAS_RHO_TRUE,
    X_FMEAS_THETA_ERR,
    X_FMEAS_THETA_ERR_TRUE,
    X_FMEAS_V_MEAS,
    X_FMEAS_V_TRUE,
    X_FN,
    X_FNC,
    X_FSTAT_MAX_ABS_BETA_TRUE,
    X_FSTAT_MAX_R_TRUE,
    X_FSTAT_MIN_DOTS_IN_IMAGE,
    X_FSTAT_MIN_R_TRUE,
    X_FVIS,
    X_FVIS_BOTTOM_MINUS,
    X_FVIS_BOTTOM_PLUS,
    X_FVIS_CENTRE,
    X_FVIS_TOP_MINUS,
    X_FVIS_TOP_PLUS,
    X_INFO_ALPHA,
    X_INFO_H21,
    X_INFO_H21_GUARD,
    X_INFO_H22,
    X_INFO_LQR_RHO_D,
    X_INFO_LQR_SATURATED,
    X_INFO_LQR_TAU_SUM_RAW,
    X_INFO_LQR_THETA_L_REF,
    X_INFO_LQR_THETA_R_REF,
    X_INFO_RHO_D,
    X_INFO_SATURATED,
    X_INFO_TAU_SUM_RAW,
    X_K,
    X_LOST_NMAX,
    X_LOST_WHY,
    X_LQR_DTH_L_REF,
    X_LQR_DTH_R_REF,
    X_LQR_OK,
    X_LQR_T_PREV,
    X_LQR_TH_L_REF,
    X_LQR_TH_R_REF,
    X_MEAS,
    X_MEAS_OMEGA,
    X_MEAS_RHO,
    X_MEAS_RHODOT,
    X_MEAS_THETA_LW,
    X_MEAS_THETA_RW,
    X_MEAS_V,
    X_Q_HEAD,
    X_Q_LENGTH,
    X_QUEUE,
    X_REF_OMEGA,
    X_REF_V,
    X_RNG_CAM,
    X_RNG_SENS,
    X_S,
    X_S_OMEGA,
    X_S_PRE,
    X_S_PSI,
    X_S_RHO,
    X_S_RHODOT,
    X_S_THETA_LW,
    X_S_THETA_RW,
    X_S_V,
    X_S_X,
    X_S_Y,
    X_SENS_GYRO_PREV,
    X_SENS_OK,
    X_SENS_RHO_HAT,
    X_SENS_T_PREV,
    X_SENS_TH_L_PREV,
    X_SENS_TH_R_PREV,
    X_SERVO,
    X_SERVO_OUT_BETA_USED,
    X_SERVO_OUT_T_USED,
    X_SERVO_RAN,
    X_TRACK_EST,
    X_TRACK_LLR,
    X_TRACK_N_ACQ,
    X_TRACK_PHASE,
    X_TRACK_T_PREV,
    X_TRACK_VAR,
    X_U_LEFT,
    X_U_RIGHT,
    X_UCMD_LEFT,
    X_UCMD_RIGHT,
    X_VIS_LOST,
    X_VIS_LOST_SINCE,
    X_VIS_THETA,
)
from .rng import rng_normal, rng_uniform

_TWO_PI = 2.0 * math.pi
_NAN = math.nan


# --------------------------------------------------------------------------- helpers
def py_hypot(a: float, b: float) -> float:
    """CPython's ``math.hypot`` (correctly rounded).

    numba's ``math.hypot`` calls the C library, which differs from CPython in the last
    bit for about 0.5 % of arguments; :mod:`wipservo.sim._jit` overloads this function
    with a port of CPython's ``vector_norm`` for the compiled mode, so both modes agree.
    """
    return math.hypot(a, b)


@jitable
def clip(x: float, lim: float) -> float:
    """``np.clip(x, -lim, lim)`` for a finite x."""
    return -lim if x < -lim else (lim if x > lim else x)


@jitable(inline=True)
def next_event_k(j: float, ratio: float) -> float:
    """Plant step of event ``j`` of a period ``ratio`` plant steps long.

    Event j is due at ``j * ratio`` steps; it is taken at the first plant step at or
    after that instant (``ratio`` need not be an integer: a 30 Hz camera on a 1 ms
    plant). A due instant within 1e-9 (relative) of a step counts as that step.
    """
    x = j * ratio
    r = math.floor(x + 0.5)
    if abs(x - r) <= 1e-9 * max(1.0, x):
        return r
    return math.ceil(x)


# --------------------------------------------------------------------------- sensors
@jitable(inline=True)
def sense(P: np.ndarray, I: np.ndarray, X: np.ndarray, t: float) -> None:
    """The balance controller's measured state ``X[X_MEAS:]`` at control time ``t``.

    Ideal sensors copy the true state. The noisy models (:class:`~wipservo.sim.
    SensorNoise`): gyro ``rhodot + bias + std N``; pitch from the inclinometer
    ``rho + std N`` or, with ``pitch_from_gyro``, the trapezoidal integral of the gyro
    from the true initial pitch, blended with the inclinometer by a complementary filter
    of time constant ``tau`` (``a = tau / (tau + h)``); encoder angles rounded to the
    count; wheel rates true or from encoder differences, plus ``odometry_std N`` each.
    """
    for i in range(9):
        X[X_MEAS + i] = X[X_S + i]
    if I[I_SENSORS] == 0:
        return
    first = X[X_SENS_OK] == 0.0
    h = 0.0 if first else t - X[X_SENS_T_PREV]
    bias, gstd = P[P_S_GYRO_BIAS], P[P_S_GYRO_STD]
    gyro = X[X_S_RHODOT] + bias
    if gstd != 0.0:
        gyro += gstd * rng_normal(X, X_RNG_SENS)
    if bias != 0.0 or gstd != 0.0:
        X[X_MEAS_RHODOT] = gyro
    incl = X[X_S_RHO] + P[P_S_PITCH_BIAS]
    if P[P_S_PITCH_STD] != 0.0:
        incl += P[P_S_PITCH_STD] * rng_normal(X, X_RNG_SENS)
    if I[I_PITCH_GYRO] != 0:
        if first:
            rho_hat = X[X_S_RHO]
        else:
            rho_hat = X[X_SENS_RHO_HAT] + 0.5 * h * (X[X_SENS_GYRO_PREV] + gyro)
            tau = P[P_S_TILT_TAU]
            if tau > 0.0:
                a = tau / (tau + h)
                rho_hat = a * rho_hat + (1.0 - a) * incl
        X[X_SENS_RHO_HAT] = rho_hat
        X[X_MEAS_RHO] = rho_hat
    else:
        X[X_MEAS_RHO] = incl
    X[X_SENS_GYRO_PREV] = gyro
    counts = I[I_ENC_COUNTS]
    if counts > 0:
        q = _TWO_PI / counts
        X[X_MEAS_THETA_LW] = q * np.rint(X[X_S_THETA_LW] / q)
        X[X_MEAS_THETA_RW] = q * np.rint(X[X_S_THETA_RW] / q)
    ostd = P[P_S_ODO_STD]
    b_l, b_r = P[P_S_ODO_BIAS_LEFT], P[P_S_ODO_BIAS_RIGHT]
    if I[I_RATES_ENC] != 0 or ostd != 0.0 or b_l != 0.0 or b_r != 0.0:
        R, W = P[P_S_R], P[P_S_W]
        v, w = X[X_S_V], X[X_S_OMEGA]
        if I[I_RATES_ENC] != 0 and not first and h > 0.0:
            dl = (X[X_MEAS_THETA_LW] - X[X_SENS_TH_L_PREV]) / h
            dr = (X[X_MEAS_THETA_RW] - X[X_SENS_TH_R_PREV]) / h
        else:
            dl, dr = (v - 0.5 * W * w) / R, (v + 0.5 * W * w) / R
        dl += b_l
        dr += b_r
        if ostd != 0.0:
            dl += ostd * rng_normal(X, X_RNG_SENS)
            dr += ostd * rng_normal(X, X_RNG_SENS)
        X[X_MEAS_V] = 0.5 * R * (dl + dr)
        X[X_MEAS_OMEGA] = R * (dr - dl) / W
    X[X_SENS_TH_L_PREV], X[X_SENS_TH_R_PREV] = X[X_MEAS_THETA_LW], X[X_MEAS_THETA_RW]
    X[X_SENS_T_PREV] = t
    X[X_SENS_OK] = 1.0


# --------------------------------------------------------------------------- camera
@jitable
def camera_capture(P: np.ndarray, I: np.ndarray, X: np.ndarray, t: float,
                   camera_hook) -> tuple[float, float, float, int, int]:  # noqa: ANN001
    """The camera, a sensor model (equations.md 5): what it delivers for one frame.

    Sees the landmark from the true pose: the projected (or, ``CAMERA_RENDERED``,
    detected through ``camera_hook``) dots with pixel noise and dropout into ``X_FH``,
    ``X_FN``, ``X_FVIS``, the loss diagnosis, the range sensor, and the pitch estimate
    at exposure (the IMU's ``X_MEAS`` plus ``noise.pitch_std``). Draws the camera
    stream in this order: pitch, per dot pixel noise and dropout, range. On a robot this
    is the robot's half of a frame (:mod:`wipservo.ros.frame_split`).

    Returns
    -------
    rho_meas, r, r_true : float
        Pitch estimate [rad], measured and true range [m].
    n_visible, n_in_image : int
        Dots seen, and dots inside the image before dropout.
    """
    # the camera (a sensor model) sees the landmark from the true pose; everything that
    # estimates from it reads measurements only: the pitch of the correction is the IMU
    # estimate the balance controller uses (X_MEAS), the tracker's speed is odometry
    x, y, psi, rho = X[X_S_X], X[X_S_Y], X[X_S_PSI], X[X_S_RHO]
    lam, axle_h, mount_h = P[P_LAM], P[P_AXLE], P[P_MOUNT]
    h_min, h_max, n_min, n_max = P[P_HMIN], P[P_HMAX], P[P_NMIN], P[P_NMAX]
    pix_std, dropout = P[P_PIX_STD], P[P_DROPOUT]
    pitch_std = P[P_VPITCH_STD]
    rho_meas = X[X_MEAS_RHO] + (pitch_std * rng_normal(X, X_RNG_CAM) if pitch_std != 0.0
                                else 0.0)
    nvis = 0
    n_in = 0
    rendered = I[I_CAMERA_MODEL] == CAMERA_RENDERED
    if rendered and camera_hook is not None:
        # the image camera (:func:`wipservo.sim.imaging.roi_camera`, jitted in the
        # compiled mode, or the OpenCV reference): detections into X_FH/X_FN/X_FVIS
        camera_hook(P, I, X, t)
    for i in range(N_DOTS):
        o = P_PTS + N_PT_FIELDS * i
        hi, ni, zc = project_point(P[o + PT_X], P[o + PT_Y], P[o + PT_Z], x, y, psi, rho, axle_h,
                                   mount_h, lam)
        why_h, why_n = hi, ni  # where the dot is (for the message of a loss)
        found = True
        if rendered:
            found = X[X_FVIS + i] != 0.0
            inside = zc > 0.0 and in_image(hi, ni, h_min, h_max, n_min, n_max)
            vis = found and inside
            if found:
                hi, ni = X[X_FH + i], X[X_FN + i]
            else:
                hi = ni = _NAN
        else:
            if pix_std != 0.0 and zc > 0.0:
                hi += pix_std * rng_normal(X, X_RNG_CAM)
                ni += pix_std * rng_normal(X, X_RNG_CAM)
            why_h, why_n = hi, ni
            vis = zc > 0.0 and in_image(hi, ni, h_min, h_max, n_min, n_max)
            inside = vis
        if inside:
            n_in += 1
        if dropout != 0.0 and rng_uniform(X, X_RNG_CAM) < dropout:
            vis = False
        if vis:
            nvis += 1
        if i == 0 and not vis:  # which bound the centre crossed (for the message)
            if not zc > 0.0:
                X[X_LOST_WHY] = LOST_BEHIND
            elif not (h_min <= why_h <= h_max):
                X[X_LOST_WHY] = LOST_H
            elif not (n_min <= why_n <= n_max):
                X[X_LOST_WHY] = LOST_N
            elif not found:
                X[X_LOST_WHY] = LOST_UNDETECTED
            else:
                X[X_LOST_WHY] = LOST_DROPOUT
            X[X_LOST_NMAX] = why_n
        X[X_FVIS + i] = 1.0 if vis else 0.0
        X[X_FH + i] = hi
        X[X_FN + i] = ni
    lx, ly = P[P_LX], P[P_LY]
    r_true = py_hypot(x - lx, y - ly)
    rstd = P[P_RANGE_STD]
    r = r_true + (rstd * rng_normal(X, X_RNG_CAM) if rstd != 0.0 else 0.0)
    return rho_meas, r, r_true, nvis, n_in


@jitable
def estimate_frame(P: np.ndarray, I: np.ndarray, X: np.ndarray, t: float, rho_meas: float,
                   r: float, v_meas: float, theta_true: float) -> tuple[float, float, bool]:
    """The estimation of a frame from the camera's output only (equations.md 5.2-5.5).

    The pitch correction of each dot (``X_FH``, ``X_FN`` -> ``X_FHC``, ``X_FNC``, with
    the pitch estimate ``rho_meas``), the bearing of the centre, and theta_tilde (the
    tracker with odometry speed ``v_meas``, or the plain triangulation; ``theta_true``
    only when ``task.theta_source = "true"``). On a robot this is the host's half
    (:mod:`wipservo.ros.frame_split`).

    Returns
    -------
    beta, theta : float
        Bearing [rad] and angular position error [rad] (``nan`` while unknown).
    centre : bool
        Whether the landmark centre is seen.
    """
    lam, mount_h = P[P_LAM], P[P_MOUNT]
    method = I[I_METHOD]
    for i in range(N_DOTS):
        hi, ni = X[X_FH + i], X[X_FN + i]
        if method == METHOD_EXACT:
            hc, nc = pitch_correct_exact_point(hi, ni, rho_meas, lam)
        elif method == METHOD_FIRST_ORDER:
            hc, nc = pitch_correct_first_order_point(hi, ni, rho_meas, lam)
        else:
            hc, nc = hi, ni
        X[X_FHC + i] = hc
        X[X_FNC + i] = nc
    centre = X[X_FVIS_CENTRE] != 0.0
    beta = bearing_point(X[X_FHC_CENTRE], lam) if centre else _NAN
    cols_ok = centre and X[X_FVIS_TOP_PLUS] != 0.0 and X[X_FVIS_BOTTOM_PLUS] != 0.0 and \
        X[X_FVIS_TOP_MINUS] != 0.0 and X[X_FVIS_BOTTOM_MINUS] != 0.0
    size = P[P_SIZE]
    if I[I_THETA_TRUE] != 0:
        theta = theta_true
    elif P[P_TRACKER_ON] != 0.0:
        c1 = c2 = c3 = c4 = _NAN
        if cols_ok:
            b_plus = bearing_point((X[X_FHC_TOP_PLUS] + X[X_FHC_BOTTOM_PLUS]) / 2.0, lam)
            b_minus = bearing_point((X[X_FHC_TOP_MINUS] + X[X_FHC_BOTTOM_MINUS]) / 2.0, lam)
            c1, c2, c3, c4, _cq = triangulate_theta_candidates(
                beta, b_plus, b_minus, r, size, mount_h * math.sin(rho_meas))
        (X[X_TRACK_EST], X[X_TRACK_VAR], X[X_TRACK_LLR], X[X_TRACK_PHASE], X[X_TRACK_N_ACQ],
         X[X_TRACK_T_PREV], theta) = track_theta_error(
            X[X_TRACK_EST], X[X_TRACK_VAR], X[X_TRACK_LLR], X[X_TRACK_PHASE],
            X[X_TRACK_N_ACQ], X[X_TRACK_T_PREV], t, v_meas, beta, r, size, c1, c2, c3, c4,
            P[P_TRACKER_SIGMA_B], P[P_TRACKER_PROCESS_STD], P[P_TRACKER_MIN_QUALITY],
            P[P_TRACKER_GATE], P[P_TRACKER_LLR_LOCK], P[P_TRACKER_MAX_ACQUIRE_FRAMES])
        X[X_VIS_THETA] = theta
    else:
        if cols_ok:
            b_plus = bearing_point((X[X_FHC_TOP_PLUS] + X[X_FHC_BOTTOM_PLUS]) / 2.0, lam)
            b_minus = bearing_point((X[X_FHC_TOP_MINUS] + X[X_FHC_BOTTOM_MINUS]) / 2.0, lam)
            est = triangulate_theta_error(beta, b_plus, b_minus, r, size,
                                          mount_h * math.sin(rho_meas))
            if math.isfinite(est):
                X[X_VIS_THETA] = est
        theta = X[X_VIS_THETA]
    return beta, theta, centre


@jitable
def measure_frame(P: np.ndarray, I: np.ndarray, X: np.ndarray, t: float,
                  camera_hook) -> bool:  # noqa: ANN001 - a Python callable or None
    """Image, range and pose-error measurement of the current state (equations.md 5).

    Writes the dots' raw and corrected coordinates and visibility (``X_FH`` ...
    ``X_FVIS``) and ``X_FMEAS`` = (beta, beta_true, r, r_true, theta_err,
    theta_err_true, n_visible, rho_meas, rho_true, v_meas, v_true, omega_meas,
    omega_true); updates the theta_tilde estimate. Returns whether the landmark centre is
    visible. The estimation reads the sensors' outputs ``X_MEAS`` only (the pitch of the
    correction, the speed of the tracker's prediction); the true state is read by the
    camera model (projection, range sensor) and for the records beside each estimate.

    The camera model ``I[I_CAMERA_MODEL]``: ``CAMERA_POINTS`` projects the dot centres
    and adds the Gaussian pixel noise; ``CAMERA_RENDERED`` renders the image and detects
    the dots on it through ``camera_hook`` (:func:`wipservo.sim.imaging.roi_camera`, the
    same source jitted in the compiled mode, or the interpreted mode's OpenCV detector);
    its centroids (``nan`` for a dot not found) and validity flags go through the same
    correction, bearing and estimation.
    """
    rho_meas, r, r_true, nvis, n_in = camera_capture(P, I, X, t, camera_hook)
    x, y, psi, rho = X[X_S_X], X[X_S_Y], X[X_S_PSI], X[X_S_RHO]
    lx, ly = P[P_LX], P[P_LY]
    v_meas = X[X_MEAS_V]
    theta_true = vision_wrap_angle(math.atan2(y - ly, x - lx) - P[P_FACING])
    beta_true = vision_wrap_angle(math.atan2(y - ly, x - lx) + math.pi - psi)
    beta, theta, centre = estimate_frame(P, I, X, t, rho_meas, r, v_meas, theta_true)
    X[X_FMEAS_BETA], X[X_FMEAS_BETA_TRUE] = beta, beta_true
    X[X_FMEAS_R], X[X_FMEAS_R_TRUE] = r, r_true
    X[X_FMEAS_THETA_ERR], X[X_FMEAS_THETA_ERR_TRUE] = theta, theta_true
    X[X_FMEAS_N_VISIBLE] = float(nvis)
    X[X_FMEAS_RHO_MEAS], X[X_FMEAS_RHO_TRUE] = rho_meas, rho
    X[X_FMEAS_V_MEAS], X[X_FMEAS_V_TRUE] = v_meas, X[X_S_V]
    X[X_FMEAS_OMEGA_MEAS], X[X_FMEAS_OMEGA_TRUE] = X[X_MEAS_OMEGA], X[X_S_OMEGA]
    # running frame statistics (the study metrics of a run without a recording);
    # ``not (a <= b)`` also replaces the nan of the first frame
    ab = abs(beta_true)
    if not ab <= X[X_FSTAT_MAX_ABS_BETA_TRUE]:
        X[X_FSTAT_MAX_ABS_BETA_TRUE] = ab
    if not r_true >= X[X_FSTAT_MIN_R_TRUE]:
        X[X_FSTAT_MIN_R_TRUE] = r_true
    if not r_true <= X[X_FSTAT_MAX_R_TRUE]:
        X[X_FSTAT_MAX_R_TRUE] = r_true
    if not float(n_in) >= X[X_FSTAT_MIN_DOTS_IN_IMAGE]:
        X[X_FSTAT_MIN_DOTS_IN_IMAGE] = float(n_in)
    # estimation errors (a run's study row reports them without a recording)
    if math.isfinite(theta) and math.isfinite(theta_true):
        d = vision_wrap_angle(theta - theta_true)
        X[X_ESTAT_THETA_FRAMES] += 1.0
        if abs(d) > X[X_ESTAT_THETA_MAX_ERR]:
            X[X_ESTAT_THETA_MAX_ERR] = abs(d)
        X[X_ESTAT_THETA_SUM_ERR2] += d * d
    X[X_ESTAT_FRAMES] += 1.0
    dv, dr = v_meas - X[X_S_V], rho_meas - rho
    if abs(dv) > X[X_ESTAT_V_MAX_ERR]:
        X[X_ESTAT_V_MAX_ERR] = abs(dv)
    X[X_ESTAT_V_SUM_ERR2] += dv * dv
    if abs(dr) > X[X_ESTAT_RHO_MAX_ERR]:
        X[X_ESTAT_RHO_MAX_ERR] = abs(dr)
    X[X_ESTAT_RHO_SUM_ERR2] += dr * dr
    return centre


@jitable
def _final_b(P: np.ndarray, I: np.ndarray, X: np.ndarray, q: int) -> tuple[float, float]:
    """FINAL variant B: the h-only IBVS on two dots of the queued frame at ``X[q:]``."""
    i, j = I[I_IBVS_I], I[I_IBVS_J]
    scale = X[q + Q_R] / P[P_IBVS_R_STAR]  # depths ~ goal depths scaled by r / r*
    v, w, _ok = ibvs_two_dots(X[q + Q_HC + i], X[q + Q_HC + j], P[P_IBVS_H_GOAL_I],
                              P[P_IBVS_H_GOAL_J], P[P_IBVS_DEPTH_I] * scale,
                              P[P_IBVS_DEPTH_J] * scale, P[P_LAM], P[P_IBVS_GAIN])
    return clip(v, P[P_G + _servo.G_V0]), clip(w, P[P_G + _servo.G_WMAX])


@jitable
def camera_frame(P: np.ndarray, I: np.ndarray, X: np.ndarray, t: float,
                 servo_hook, camera_hook) -> int:  # noqa: ANN001 - callables or None
    """One camera frame of the visual loop: measure, delay, servo; the frame's status.

    :func:`measure_frame`, then :func:`servo_frame`; a DONE is judged on the true state
    (:func:`judge_goal`), a lost landmark records its true bearing.
    """
    visible = measure_frame(P, I, X, t, camera_hook)
    status = servo_frame(P, I, X, t, visible, servo_hook)
    if status == ST_LOST:
        X[X_DVALUE] = X[X_FMEAS_BETA_TRUE]
    elif status == ST_DONE:
        status = judge_goal(P, X)
    return status


@jitable
def servo_frame(P: np.ndarray, I: np.ndarray, X: np.ndarray, t: float, visible: bool,
                servo_hook) -> int:  # noqa: ANN001 - a Python callable or None
    """The frame's measurement through the latency ring to the servo; its status.

    The measurement (``X_FMEAS``, ``X_FHC``, ``X_FNC``, ``X_FVIS``) enters a ring of
    ``latency_frames + 1`` slots; the servo uses the one captured ``latency_frames``
    frames ago (the current one at 0). ``ST_LOST`` once the centre dot has been out of
    the image for ``lost_timeout``; while the centre is missing, or the delayed
    measurement has no bearing or theta_tilde yet, the robot is commanded to rest (-2),
    or turns toward the landmark (ACQUIRE, -3) when only theta is unknown. ``servo_hook``
    (the interpreted mode's user servo, else ``None``) replaces the switched controller.
    Reads no plant state (the host's half of a frame on a robot,
    :mod:`wipservo.ros.frame_split`).
    """
    status = ST_RUNNING
    vd = wd = 0.0
    if not visible:
        if X[X_VIS_LOST] == 0.0:
            X[X_VIS_LOST] = 1.0
            X[X_VIS_LOST_SINCE] = t
        if t - X[X_VIS_LOST_SINCE] >= P[P_LOST_TIMEOUT]:
            X[X_REF_V], X[X_REF_OMEGA] = 0.0, 0.0
            return ST_LOST
    else:
        X[X_VIS_LOST] = 0.0
    # the latency ring
    qlen = I[I_LATENCY] + 1
    head, n = int(X[X_Q_HEAD]), int(X[X_Q_LENGTH])
    q = X_QUEUE + N_Q_FIELDS * ((head + n) % qlen)
    X[q + Q_T], X[q + Q_R], X[q + Q_V] = t, X[X_FMEAS_R], X[X_FMEAS_V_MEAS]
    X[q + Q_THETA], X[q + Q_BETA] = X[X_FMEAS_THETA_ERR], X[X_FMEAS_BETA]
    X[q + Q_W] = X[X_FMEAS_OMEGA_MEAS]
    for i in range(N_DOTS):
        X[q + Q_HC + i] = X[X_FHC + i]
        X[q + Q_NC + i] = X[X_FNC + i]
        X[q + Q_VIS + i] = X[X_FVIS + i]
    n += 1
    kind = -2  # -2: no servo call (rest), -3: ACQUIRE, else the servo ran
    if n > I[I_LATENCY]:
        q = X_QUEUE + N_Q_FIELDS * head
        head = (head + 1) % qlen
        n -= 1
        if visible and math.isfinite(X[q + Q_BETA]) and math.isfinite(X[q + Q_THETA]):
            kind = ST_RUNNING
            if servo_hook is not None:
                vd, wd, done = servo_hook(X, q)
                if done:
                    status = ST_DONE
            else:
                g = P[P_G:P_G + _servo.N_GAINS]
                m = X[X_SERVO:X_SERVO + _servo.N_MEM]
                vd, wd = servo_law(g, m, X[q + Q_T], X[q + Q_BETA], X[q + Q_R],
                                   X[q + Q_THETA], X[q + Q_V], X[q + Q_W])
                if I[I_FINAL] == FINAL_B and int(m[M_MODE]) == FINAL:
                    vb, wb = _final_b(P, I, X, q)
                    vd, wd = final_b_update(g, m, X[q + Q_BETA], vb, wb)
                if int(m[M_MODE]) == DONE:
                    status = ST_DONE
            X[X_SERVO_RAN] = 1.0
            X[X_SERVO_OUT_T_USED], X[X_SERVO_OUT_BETA_USED] = X[q + Q_T], X[q + Q_BETA]
        elif visible and math.isfinite(X[q + Q_BETA]):
            # the angular position is not known yet (corner dots outside the image):
            # turn toward the landmark centre instead of waiting at rest
            kind = -3
            vd, wd = acquire_law(P[P_G:P_G + _servo.N_GAINS], X[q + Q_BETA])
    X[X_Q_HEAD], X[X_Q_LENGTH] = float(head), float(n)
    X[X_REF_V], X[X_REF_OMEGA] = vd, wd
    return status if status != ST_RUNNING else kind


@jitable
def judge_goal(P: np.ndarray, X: np.ndarray) -> int:
    """The end rule of a DONE: the *true* state at the goal and at rest, else off_goal.

    The servo declares DONE from its measurements; the task is judged on the plant state:
    |r - r*|, |theta - theta*| (wrapped), |beta| and the true |v|, |omega| within the
    goal judge's tolerances (``P_GOAL``, :class:`~wipservo.sim.visual.GoalTolerance`).
    """
    e_r, e_th, e_b = goal_errors(P, X)
    ok = (abs(e_r) <= P[P_GOAL_TOL_R] and abs(e_th) <= P[P_GOAL_TOL_THETA]
          and abs(e_b) <= P[P_GOAL_TOL_BETA] and abs(X[X_S_V]) <= P[P_GOAL_TOL_V]
          and abs(X[X_S_OMEGA]) <= P[P_GOAL_TOL_OMEGA])
    return ST_DONE if ok else ST_OFF_GOAL


@jitable
def goal_errors(P: np.ndarray, X: np.ndarray) -> tuple[float, float, float]:
    """True (e_r, e_theta, e_beta) of the plant state against the task's goal [m, rad]."""
    dx, dy = X[X_S_X] - P[P_LX], X[X_S_Y] - P[P_LY]
    ang = math.atan2(dy, dx)
    e_r = py_hypot(dx, dy) - P[P_GOAL_R_STAR]
    e_th = vision_wrap_angle(ang - P[P_FACING])
    e_b = vision_wrap_angle(ang + math.pi - X[X_S_PSI])
    return e_r, e_th, e_b


@jitable
def frame_row(X: np.ndarray, row: np.ndarray, t: float, kind: int) -> None:
    """Write the frame record ``row`` (columns :data:`~wipservo.sim.layout.FRAME_COLUMNS`);
    ``kind``: the servo ran (>= -1), ACQUIRE (-3), or no command (-2: rest)."""
    row[0] = t
    for i in range(N_FMEAS):
        row[F_MEAS + i] = X[X_FMEAS + i]
    for i in range(N_DOTS):
        c = F_DOTS + N_DOT_COLS * i
        row[c + F_DOT_H] = X[X_FH + i]
        row[c + F_DOT_N] = X[X_FN + i]
        row[c + F_DOT_HC] = X[X_FHC + i]
        row[c + F_DOT_NC] = X[X_FNC + i]
    if kind >= -1:
        row[F_SERVO_MODE] = X[X_SERVO + M_MODE]
        row[F_SERVO_BETA_T] = X[X_SERVO + M_BETA_T]
        row[F_SERVO_D] = X[X_SERVO + M_D]
        row[F_SERVO_V_D], row[F_SERVO_OMEGA_D] = X[X_REF_V], X[X_REF_OMEGA]
        row[F_SERVO_T_USED] = X[X_SERVO_OUT_T_USED]
        row[F_SERVO_BETA_USED] = X[X_SERVO_OUT_BETA_USED]
    else:
        for i in range(N_FRAME_SERVO):
            row[F_SERVO + i] = _NAN
        if kind == -3:
            row[F_SERVO_MODE] = float(ACQUIRE)
            row[F_SERVO_V_D], row[F_SERVO_OMEGA_D] = X[X_REF_V], X[X_REF_OMEGA]


@jitable
def reference(P: np.ndarray, I: np.ndarray, X: np.ndarray, t: float, frame: np.ndarray,
              record: bool, ref_hook, servo_hook, camera_hook) -> int:  # noqa: ANN001
    """The reference source at a frame instant: (v_d, omega_d) into ``X_REF``; a status.

    A constant command, the visual loop (:func:`camera_frame`), or the interpreted
    mode's user source ``ref_hook``. Writes the frame record ``frame`` when ``record``.
    """
    if ref_hook is not None:
        v, w, st = ref_hook(t, X)
        X[X_REF_V], X[X_REF_OMEGA] = v, w
        if record:
            frame[0] = t
        return st
    if I[I_REF] == REF_CONSTANT:
        X[X_REF_V], X[X_REF_OMEGA] = P[P_CONST_V], P[P_CONST_W]
        if record:
            frame[0] = t
        return ST_RUNNING
    st = camera_frame(P, I, X, t, servo_hook, camera_hook)
    if record:
        frame_row(X, frame, t, -2 if st == ST_LOST else st)
    return ST_RUNNING if st < ST_RUNNING else st


# --------------------------------------------------------------------------- control
@jitable(inline=True)
def builtin_law(P: np.ndarray, I: np.ndarray, X: np.ndarray, t: float
                ) -> tuple[float, float]:
    """The built-in balance law on the measured state ``X_MEAS``: (u0, u1) unsaturated.

    The LQR (equations.md 4, with the reference bookkeeping of the integrated,
    velocity-only or literal variants) or the PFL (3.2); for the unicycle
    (``CTRL_NONE``) the velocity command itself. Writes the controller's diagnostics
    (``X_INFO``) when the command is finite.
    """
    ref0, ref1 = X[X_REF_V], X[X_REF_OMEGA]
    ctrl = I[I_CTRL]
    if ctrl == CTRL_NONE:
        return ref0, ref1
    if ctrl == CTRL_LQR:
        cpa = P[P_CPA:P_CPA + N_PARAMS]
        c_R, c_W = cpa[RP_R], cpa[RP_W]
        v, omega = X[X_MEAS_V], X[X_MEAS_OMEGA]
        th_l, th_r = X[X_MEAS_THETA_LW], X[X_MEAS_THETA_RW]
        dth_r = (v + 0.5 * c_W * omega) / c_R
        dth_l = (v - 0.5 * c_W * omega) / c_R
        dth_r_ref, dth_l_ref = lqr_reference_rates(cpa, ref0, ref1)
        variant = I[I_LQR_REF]
        if variant == 0:  # integrated references (A)
            if X[X_LQR_OK] == 0.0:
                X[X_LQR_TH_R_REF], X[X_LQR_TH_L_REF] = th_r, th_l
            else:
                hstep = t - X[X_LQR_T_PREV]
                X[X_LQR_TH_R_REF] += X[X_LQR_DTH_R_REF] * hstep
                X[X_LQR_TH_L_REF] += X[X_LQR_DTH_L_REF] * hstep
            th_r_ref, th_l_ref = X[X_LQR_TH_R_REF], X[X_LQR_TH_L_REF]
        elif variant == 1:  # velocity only (B)
            th_r_ref, th_l_ref = th_r, th_l
        else:  # the paper's literal (7)/(9) (C)
            th_r_ref, th_l_ref = -th_l, -th_r
        X[X_LQR_OK] = 1.0
        X[X_LQR_T_PREV] = t
        X[X_LQR_DTH_R_REF], X[X_LQR_DTH_L_REF] = dth_r_ref, dth_l_ref
        K = P[P_K:P_K + 12].reshape((2, 6))
        c0, c1, raw_l, raw_r = lqr_law(K, th_r, dth_r, th_l, dth_l, X[X_MEAS_RHO],
                                       X[X_MEAS_RHODOT],
                                       th_r_ref, dth_r_ref, th_l_ref, dth_l_ref,
                                       P[P_TAU_CTRL])
        if math.isfinite(c0) and math.isfinite(c1):
            X[X_INFO_LQR_RHO_D] = 0.0
            X[X_INFO_LQR_SATURATED] = 1.0 if (c0 != raw_l or c1 != raw_r) else 0.0
            X[X_INFO_LQR_THETA_R_REF], X[X_INFO_LQR_THETA_L_REF] = th_r_ref, th_l_ref
            X[X_INFO_LQR_TAU_SUM_RAW] = raw_l + raw_r
        return c0, c1
    v, omega = X[X_MEAS_V], X[X_MEAS_OMEGA]
    a, alpha, rho_d = pfl_outer_loop(v, omega, ref0, ref1, P[P_KRHO], P[P_RHO_MAX],
                                     P[P_KOMEGA], I[I_PFL_ZERO] != 0)
    c0, c1, raw_l, raw_r, h21, h22, guard = pfl_law(
        P[P_CPA:P_CPA + N_PARAMS], X[X_MEAS_RHO], v, omega, X[X_MEAS_RHODOT], a, alpha,
        rho_d, P[P_K1],
        P[P_K2], I[I_PFL_LITERAL] != 0, P[P_TAU_CTRL])
    if math.isfinite(c0) and math.isfinite(c1):
        X[X_INFO_RHO_D], X[X_INFO_ALPHA] = rho_d, alpha
        X[X_INFO_H21], X[X_INFO_H22] = h21, h22
        X[X_INFO_H21_GUARD] = guard
        X[X_INFO_SATURATED] = 1.0 if (c0 != raw_l or c1 != raw_r) else 0.0
        X[X_INFO_TAU_SUM_RAW] = raw_l + raw_r
    return c0, c1


@jitable(inline=True)
def apply_command(P: np.ndarray, I: np.ndarray, X: np.ndarray, c0: float, c1: float) -> int:
    """Hold the command: ``X_UCMD``, saturated at the plant's limit into ``X_U``.

    Returns ``ST_DIVERGED`` (cause and input index in ``X``) for a non-finite command.
    """
    X[X_UCMD_LEFT], X[X_UCMD_RIGHT] = c0, c1
    if not (math.isfinite(c0) and math.isfinite(c1)):
        X[X_CAUSE] = CAUSE_CONTROLLER
        X[X_DINDEX] = 0.0 if not math.isfinite(c0) else 1.0
        return ST_DIVERGED
    if I[I_PLANT] == PLANT_WIP:
        lim = P[P_TAU_PLANT]
        X[X_U_LEFT], X[X_U_RIGHT] = clip(c0, lim), clip(c1, lim)
    else:
        X[X_U_LEFT], X[X_U_RIGHT] = clip(c0, P[P_UNI_V_LIMIT]), clip(c1, P[P_UNI_OMEGA_LIMIT])
    X[X_CTRL_RAN] = 1.0
    return ST_RUNNING


@jitable
def sensing(P: np.ndarray, I: np.ndarray, X: np.ndarray, t: float,
            sens_hook) -> None:  # noqa: ANN001 - a Python callable or None
    """The sensor stage at a control instant: ``X_MEAS`` from the built-in models
    (:func:`sense`) or a user sensor model ``sens_hook(t, X)``. Every plant is sensed (the
    unicycle's wheel encoders too): the frame that follows at the same instant and the
    balance law read these measurements, never the plant state."""
    if sens_hook is not None:
        sens_hook(t, X)
    else:
        sense(P, I, X, t)


@jitable(inline=True)
def balance_control(P: np.ndarray, I: np.ndarray, X: np.ndarray, t: float) -> int:
    """The balance controller at control time ``t`` with the built-in components: the law
    (:func:`builtin_law`) on the measured state -> :func:`apply_command`."""
    c0, c1 = builtin_law(P, I, X, t)
    return apply_command(P, I, X, c0, c1)


@jitable
def hooked_control(P: np.ndarray, I: np.ndarray, X: np.ndarray, t: float,
                   ctrl_hook) -> int:  # noqa: ANN001 - a jitted or Python callable
    """:func:`balance_control` with a user controller ``ctrl_hook(t, measured, v_d,
    omega_d) -> (u0, u1)`` in place of the built-in one (``I_CTRL_HOOK`` set)."""
    c0, c1 = ctrl_hook(t, X[X_MEAS:X_MEAS + N_STATE], X[X_REF_V], X[X_REF_OMEGA])
    return apply_command(P, I, X, c0, c1)


# --------------------------------------------------------------------------- plant
@jitable(inline=True)
def plant_step(P: np.ndarray, I: np.ndarray, X: np.ndarray, dt: float) -> None:
    """Advance the plant one step ``dt`` with the held command ``X_U``.

    WIP: the motor lag (first-order, solved exactly over the step, the plant driven by
    the step's mean torque), the pushes (each averaged over the step, so the impulse is
    exact) and the slope enter the plant's one RK4 (:func:`~wipservo.dynamics.
    integrate.wip_rk4_dist_scalar`). Unicycle: the exact arc with (v, omega) held.
    """
    for i in range(N_STATE):
        X[X_S_PRE + i] = X[X_S + i]
    u0, u1 = X[X_U_LEFT], X[X_U_RIGHT]
    if I[I_PLANT] == PLANT_WIP:
        if I[I_LAG] != 0:
            a, frac = P[P_LAG_A], P[P_LAG_FRAC]
            l0, r0 = X[X_APPLIED_LEFT], X[X_APPLIED_RIGHT]
            X[X_APPLIED_LEFT] = u0 + (l0 - u0) * a
            X[X_APPLIED_RIGHT] = u1 + (r0 - u1) * a
            u0, u1 = u0 + (l0 - u0) * frac, u1 + (r0 - u1) * frac
        else:
            X[X_APPLIED_LEFT], X[X_APPLIED_RIGHT] = u0, u1
        f_push, h_push = 0.0, P[P_PUSH_H0]
        n_push = I[I_N_PUSH]
        if n_push > 0:
            t0 = X[X_K] * dt
            for i in range(n_push):
                o = P_PUSHES + N_PUSH_FIELDS * i
                pt, pd = P[o + PUSH_T], P[o + PUSH_DURATION]
                overlap = min(t0 + dt, pt + pd) - max(t0, pt)
                f = P[o + PUSH_FORCE] * overlap / dt if overlap > 0.0 else 0.0
                if f != 0.0:
                    f_push += f
                    h_push = P[o + PUSH_HEIGHT]
        slope_on = I[I_SLOPE] != 0
        g_x = P[P_SLOPE_G_X] if slope_on else 0.0
        g_y = P[P_SLOPE_G_Y] if slope_on else 0.0
        n = wip_rk4_dist_scalar(P, X[X_S_X], X[X_S_Y], X[X_S_PSI], X[X_S_RHO], X[X_S_V],
                                X[X_S_OMEGA], X[X_S_RHODOT], X[X_S_THETA_LW],
                                X[X_S_THETA_RW], u0, u1, dt, f_push, h_push, g_x, g_y)
        if f_push == 0.0 and g_x == 0.0 and g_y == 0.0:
            # does the rigid model still hold? each wheel's normal force and the friction
            # its no-slip constraint needs, with the step's mean acceleration (flat
            # ground, no push: the contact model's assumptions)
            code, n_l, n_r, q_l, q_r = contact_check(
                P, X[X_S_RHO], X[X_S_V], X[X_S_OMEGA], X[X_S_RHODOT], u0, u1,
                (n[S_V] - X[X_S_V]) / dt, (n[S_OMEGA] - X[X_S_OMEGA]) / dt,
                (n[S_RHODOT] - X[X_S_RHODOT]) / dt, P[P_MU])
            if code != CONTACT_OK:
                X[X_CONTACT_CODE] = code
                lift = code == CONTACT_LIFT_LEFT or code == CONTACT_LIFT_RIGHT
                X[X_CONTACT_FORCE] = (n_l if code == CONTACT_LIFT_LEFT else n_r) if lift \
                    else (q_l if code == CONTACT_SLIP_LEFT else q_r)
        for i in range(N_STATE):
            X[X_S + i] = n[i]
    else:
        R, W = P[P_UNI_R], P[P_UNI_W]
        X[X_S_X], X[X_S_Y], X[X_S_PSI] = unicycle_step(X[X_S_X], X[X_S_Y], X[X_S_PSI], u0,
                                                       u1, dt)
        X[X_S_V], X[X_S_OMEGA] = u0, u1
        X[X_S_THETA_LW] += (u0 - 0.5 * W * u1) / R * dt
        X[X_S_THETA_RW] += (u0 + 0.5 * W * u1) / R * dt


__all__ = ["builtin_law", "apply_command", "hooked_control", "sense", "sensing",
           "judge_goal", "goal_errors", "measure_frame",
           "camera_frame", "frame_row", "reference", "balance_control", "plant_step",
           "next_event_k", "clip", "py_hypot"]
