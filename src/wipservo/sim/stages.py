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
    F_DOTS,
    F_MEAS,
    F_SERVO,
    FINAL_B,
    GOAL_RSTAR,
    GOAL_TOL_BETA,
    GOAL_TOL_OMEGA,
    GOAL_TOL_R,
    GOAL_TOL_THETA,
    GOAL_TOL_V,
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
    N_DOTS,
    N_FMEAS,
    N_PUSH_FIELDS,
    N_Q_FIELDS,
    P_AXLE,
    P_CONST_V,
    P_CONST_W,
    P_CPA,
    P_DROPOUT,
    P_FACING,
    P_G,
    P_GOAL,
    P_HMAX,
    P_HMIN,
    P_IBVS,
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
    P_S_ODO_BIAS,
    P_S_ODO_STD,
    P_S_PITCH_BIAS,
    P_S_PITCH_STD,
    P_S_R,
    P_S_TILT_TAU,
    P_S_W,
    P_SIZE,
    P_SLOPE_HEADING,
    P_TAN_SLOPE,
    P_TAU_CTRL,
    P_TAU_PLANT,
    P_TRACKER,
    P_UNI,
    P_VPITCH_STD,
    PLANT_WIP,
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
    X_APPLIED,
    X_CAUSE,
    X_CONTACT,
    X_CTRL_RAN,
    X_DINDEX,
    X_DVALUE,
    X_ESTAT,
    X_FH,
    X_FHC,
    X_FMEAS,
    X_FN,
    X_FNC,
    X_FSTAT,
    X_FVIS,
    X_INFO,
    X_K,
    X_LOST_NMAX,
    X_LOST_WHY,
    X_LQR,
    X_MEAS,
    X_Q,
    X_QUEUE,
    X_REF,
    X_RNG_CAM,
    X_RNG_SENS,
    X_S,
    X_S_PRE,
    X_SENS,
    X_SERVO,
    X_SERVO_OUT,
    X_SERVO_RAN,
    X_TRACK,
    X_U,
    X_UCMD,
    X_VIS,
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


def clip(x: float, lim: float) -> float:
    """``np.clip(x, -lim, lim)`` for a finite x."""
    return -lim if x < -lim else (lim if x > lim else x)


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
    o = X_SENS
    first = X[o] == 0.0
    h = 0.0 if first else t - X[o + 1]
    bias, gstd = P[P_S_GYRO_BIAS], P[P_S_GYRO_STD]
    gyro = X[X_S + 6] + bias
    if gstd != 0.0:
        gyro += gstd * rng_normal(X, X_RNG_SENS)
    if bias != 0.0 or gstd != 0.0:
        X[X_MEAS + 6] = gyro
    incl = X[X_S + 3] + P[P_S_PITCH_BIAS]
    if P[P_S_PITCH_STD] != 0.0:
        incl += P[P_S_PITCH_STD] * rng_normal(X, X_RNG_SENS)
    if I[I_PITCH_GYRO] != 0:
        if first:
            rho_hat = X[X_S + 3]
        else:
            rho_hat = X[o + 2] + 0.5 * h * (X[o + 3] + gyro)
            tau = P[P_S_TILT_TAU]
            if tau > 0.0:
                a = tau / (tau + h)
                rho_hat = a * rho_hat + (1.0 - a) * incl
        X[o + 2] = rho_hat
        X[X_MEAS + 3] = rho_hat
    else:
        X[X_MEAS + 3] = incl
    X[o + 3] = gyro
    counts = I[I_ENC_COUNTS]
    if counts > 0:
        q = _TWO_PI / counts
        X[X_MEAS + 7] = q * np.rint(X[X_S + 7] / q)
        X[X_MEAS + 8] = q * np.rint(X[X_S + 8] / q)
    ostd = P[P_S_ODO_STD]
    b_l, b_r = P[P_S_ODO_BIAS], P[P_S_ODO_BIAS + 1]
    if I[I_RATES_ENC] != 0 or ostd != 0.0 or b_l != 0.0 or b_r != 0.0:
        R, W = P[P_S_R], P[P_S_W]
        v, w = X[X_S + 4], X[X_S + 5]
        if I[I_RATES_ENC] != 0 and not first and h > 0.0:
            dl = (X[X_MEAS + 7] - X[o + 4]) / h
            dr = (X[X_MEAS + 8] - X[o + 5]) / h
        else:
            dl, dr = (v - 0.5 * W * w) / R, (v + 0.5 * W * w) / R
        dl += b_l
        dr += b_r
        if ostd != 0.0:
            dl += ostd * rng_normal(X, X_RNG_SENS)
            dr += ostd * rng_normal(X, X_RNG_SENS)
        X[X_MEAS + 4] = 0.5 * R * (dl + dr)
        X[X_MEAS + 5] = R * (dr - dl) / W
    X[o + 4], X[o + 5] = X[X_MEAS + 7], X[X_MEAS + 8]
    X[o + 1] = t
    X[o] = 1.0


# --------------------------------------------------------------------------- camera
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
    # the camera (a sensor model) sees the landmark from the true pose; everything that
    # estimates from it reads measurements only: the pitch of the correction is the IMU
    # estimate the balance controller uses (X_MEAS), the tracker's speed is odometry
    x, y, psi, rho = X[X_S], X[X_S + 1], X[X_S + 2], X[X_S + 3]
    lam, axle_h, mount_h = P[P_LAM], P[P_AXLE], P[P_MOUNT]
    h_min, h_max, n_min, n_max = P[P_HMIN], P[P_HMAX], P[P_NMIN], P[P_NMAX]
    pix_std, dropout = P[P_PIX_STD], P[P_DROPOUT]
    pitch_std = P[P_VPITCH_STD]
    method = I[I_METHOD]
    v_meas = X[X_MEAS + 4]
    rho_meas = X[X_MEAS + 3] + (pitch_std * rng_normal(X, X_RNG_CAM) if pitch_std != 0.0
                                else 0.0)
    nvis = 0
    n_in = 0
    rendered = I[I_CAMERA_MODEL] == CAMERA_RENDERED
    if rendered and camera_hook is not None:
        # the image camera (:func:`wipservo.sim.imaging.roi_camera`, jitted in the
        # compiled mode, or the OpenCV reference): detections into X_FH/X_FN/X_FVIS
        camera_hook(P, I, X, t)
    for i in range(N_DOTS):
        o = P_PTS + 3 * i
        hi, ni, zc = project_point(P[o], P[o + 1], P[o + 2], x, y, psi, rho, axle_h,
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
        if method == METHOD_EXACT:
            hc, nc = pitch_correct_exact_point(hi, ni, rho_meas, lam)
        elif method == METHOD_FIRST_ORDER:
            hc, nc = pitch_correct_first_order_point(hi, ni, rho_meas, lam)
        else:
            hc, nc = hi, ni
        X[X_FHC + i] = hc
        X[X_FNC + i] = nc
    lx, ly = P[P_LX], P[P_LY]
    r_true = py_hypot(x - lx, y - ly)
    rstd = P[P_RANGE_STD]
    r = r_true + (rstd * rng_normal(X, X_RNG_CAM) if rstd != 0.0 else 0.0)
    theta_true = vision_wrap_angle(math.atan2(y - ly, x - lx) - P[P_FACING])
    beta_true = vision_wrap_angle(math.atan2(y - ly, x - lx) + math.pi - psi)
    centre = X[X_FVIS] != 0.0
    beta = bearing_point(X[X_FHC], lam) if centre else _NAN
    cols_ok = centre and X[X_FVIS + 1] != 0.0 and X[X_FVIS + 4] != 0.0 and \
        X[X_FVIS + 2] != 0.0 and X[X_FVIS + 3] != 0.0
    size = P[P_SIZE]
    if I[I_THETA_TRUE] != 0:
        theta = theta_true
    elif P[P_TRACKER] != 0.0:
        c1 = c2 = c3 = c4 = _NAN
        if cols_ok:
            b_plus = bearing_point((X[X_FHC + 1] + X[X_FHC + 4]) / 2.0, lam)
            b_minus = bearing_point((X[X_FHC + 2] + X[X_FHC + 3]) / 2.0, lam)
            c1, c2, c3, c4, _cq = triangulate_theta_candidates(
                beta, b_plus, b_minus, r, size, mount_h * math.sin(rho_meas))
        o = X_TRACK
        tk = P_TRACKER
        (X[o], X[o + 1], X[o + 2], X[o + 3], X[o + 4], X[o + 5],
         theta) = track_theta_error(X[o], X[o + 1], X[o + 2], X[o + 3], X[o + 4], X[o + 5],
                                    t, v_meas, beta, r, size, c1, c2, c3, c4, P[tk + 1],
                                    P[tk + 2], P[tk + 3], P[tk + 4], P[tk + 5], P[tk + 6])
        X[X_VIS + 2] = theta
    else:
        if cols_ok:
            b_plus = bearing_point((X[X_FHC + 1] + X[X_FHC + 4]) / 2.0, lam)
            b_minus = bearing_point((X[X_FHC + 2] + X[X_FHC + 3]) / 2.0, lam)
            est = triangulate_theta_error(beta, b_plus, b_minus, r, size,
                                          mount_h * math.sin(rho_meas))
            if math.isfinite(est):
                X[X_VIS + 2] = est
        theta = X[X_VIS + 2]
    f = X_FMEAS
    X[f], X[f + 1], X[f + 2], X[f + 3] = beta, beta_true, r, r_true
    X[f + 4], X[f + 5], X[f + 6], X[f + 7] = theta, theta_true, float(nvis), rho_meas
    X[f + 8], X[f + 9], X[f + 10] = rho, v_meas, X[X_S + 4]
    X[f + 11], X[f + 12] = X[X_MEAS + 5], X[X_S + 5]
    # running frame statistics (the study metrics of a run without a recording);
    # ``not (a <= b)`` also replaces the nan of the first frame
    s = X_FSTAT
    ab = abs(beta_true)
    if not ab <= X[s]:
        X[s] = ab
    if not r_true >= X[s + 1]:
        X[s + 1] = r_true
    if not r_true <= X[s + 2]:
        X[s + 2] = r_true
    if not float(n_in) >= X[s + 3]:
        X[s + 3] = float(n_in)
    # estimation errors (a run's study row reports them without a recording)
    e = X_ESTAT
    if math.isfinite(theta) and math.isfinite(theta_true):
        d = vision_wrap_angle(theta - theta_true)
        X[e] += 1.0
        if abs(d) > X[e + 1]:
            X[e + 1] = abs(d)
        X[e + 2] += d * d
    X[e + 3] += 1.0
    dv, dr = v_meas - X[X_S + 4], rho_meas - rho
    if abs(dv) > X[e + 4]:
        X[e + 4] = abs(dv)
    X[e + 5] += dv * dv
    if abs(dr) > X[e + 6]:
        X[e + 6] = abs(dr)
    X[e + 7] += dr * dr
    return centre


def _final_b(P: np.ndarray, I: np.ndarray, X: np.ndarray, q: int) -> tuple[float, float]:
    """FINAL variant B: the h-only IBVS on two dots of the queued frame at ``X[q:]``."""
    i, j = I[I_IBVS_I], I[I_IBVS_J]
    g = P_IBVS
    scale = X[q + Q_R] / P[g + 5]  # depths ~ goal depths scaled by r / r*
    v, w, _ok = ibvs_two_dots(X[q + Q_HC + i], X[q + Q_HC + j], P[g], P[g + 1],
                              P[g + 2] * scale, P[g + 3] * scale, P[P_LAM], P[g + 4])
    gains = P_G
    return clip(v, P[gains + _servo.G_V0]), clip(w, P[gains + _servo.G_WMAX])


def camera_frame(P: np.ndarray, I: np.ndarray, X: np.ndarray, t: float,
                 servo_hook, camera_hook) -> int:  # noqa: ANN001 - callables or None
    """One camera frame of the visual loop: measure, delay, servo; the frame's status.

    The measurement enters a ring of ``latency_frames + 1`` slots; the servo uses the
    one captured ``latency_frames`` frames ago (the current one at 0). The run ends
    ``lost_landmark`` once the centre dot has been out of the image for
    ``lost_timeout``; while the centre is missing, or the delayed measurement has no
    bearing or theta_tilde yet, the robot is commanded to rest. ``servo_hook`` (the
    interpreted mode's user servo, else ``None``) replaces the switched controller.
    """
    visible = measure_frame(P, I, X, t, camera_hook)
    status = ST_RUNNING
    vd = wd = 0.0
    if not visible:
        if X[X_VIS] == 0.0:
            X[X_VIS] = 1.0
            X[X_VIS + 1] = t
        if t - X[X_VIS + 1] >= P[P_LOST_TIMEOUT]:
            X[X_DVALUE] = X[X_FMEAS + 1]
            X[X_REF], X[X_REF + 1] = 0.0, 0.0
            return ST_LOST
    else:
        X[X_VIS] = 0.0
    # the latency ring
    qlen = I[I_LATENCY] + 1
    head, n = int(X[X_Q]), int(X[X_Q + 1])
    q = X_QUEUE + N_Q_FIELDS * ((head + n) % qlen)
    f = X_FMEAS
    X[q + Q_T], X[q + Q_R], X[q + Q_V] = t, X[f + 2], X[f + 9]
    X[q + Q_THETA], X[q + Q_BETA], X[q + Q_W] = X[f + 4], X[f], X[f + 11]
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
            X[X_SERVO_OUT], X[X_SERVO_OUT + 1] = X[q + Q_T], X[q + Q_BETA]
            if status == ST_DONE:
                status = judge_goal(P, X)
        elif visible and math.isfinite(X[q + Q_BETA]):
            # the angular position is not known yet (corner dots outside the image):
            # turn toward the landmark centre instead of waiting at rest
            kind = -3
            vd, wd = acquire_law(P[P_G:P_G + _servo.N_GAINS], X[q + Q_BETA])
    X[X_Q], X[X_Q + 1] = float(head), float(n)
    X[X_REF], X[X_REF + 1] = vd, wd
    return status if status != ST_RUNNING else kind


def judge_goal(P: np.ndarray, X: np.ndarray) -> int:
    """The end rule of a DONE: the *true* state at the goal and at rest, else off_goal.

    The servo declares DONE from its measurements; the task is judged on the plant state:
    |r - r*|, |theta - theta*| (wrapped), |beta| and the true |v|, |omega| within the
    goal judge's tolerances (``P_GOAL``, :class:`~wipservo.sim.visual.GoalTolerance`).
    """
    e_r, e_th, e_b = goal_errors(P, X)
    g = P_GOAL
    ok = (abs(e_r) <= P[g + GOAL_TOL_R] and abs(e_th) <= P[g + GOAL_TOL_THETA]
          and abs(e_b) <= P[g + GOAL_TOL_BETA] and abs(X[X_S + 4]) <= P[g + GOAL_TOL_V]
          and abs(X[X_S + 5]) <= P[g + GOAL_TOL_OMEGA])
    return ST_DONE if ok else ST_OFF_GOAL


def goal_errors(P: np.ndarray, X: np.ndarray) -> tuple[float, float, float]:
    """True (e_r, e_theta, e_beta) of the plant state against the task's goal [m, rad]."""
    dx, dy = X[X_S] - P[P_LX], X[X_S + 1] - P[P_LY]
    ang = math.atan2(dy, dx)
    e_r = py_hypot(dx, dy) - P[P_GOAL + GOAL_RSTAR]
    e_th = vision_wrap_angle(ang - P[P_FACING])
    e_b = vision_wrap_angle(ang + math.pi - X[X_S + 2])
    return e_r, e_th, e_b


def frame_row(X: np.ndarray, row: np.ndarray, t: float, kind: int) -> None:
    """Write the frame record ``row`` (columns :data:`~wipservo.sim.layout.FRAME_COLUMNS`);
    ``kind``: the servo ran (>= -1), ACQUIRE (-3), or no command (-2: rest)."""
    row[0] = t
    for i in range(N_FMEAS):
        row[F_MEAS + i] = X[X_FMEAS + i]
    for i in range(N_DOTS):
        row[F_DOTS + 4 * i] = X[X_FH + i]
        row[F_DOTS + 4 * i + 1] = X[X_FN + i]
        row[F_DOTS + 4 * i + 2] = X[X_FHC + i]
        row[F_DOTS + 4 * i + 3] = X[X_FNC + i]
    if kind >= -1:
        row[F_SERVO] = X[X_SERVO + M_MODE]
        row[F_SERVO + 1] = X[X_SERVO + M_BETA_T]
        row[F_SERVO + 2] = X[X_SERVO + M_D]
        row[F_SERVO + 3], row[F_SERVO + 4] = X[X_REF], X[X_REF + 1]
        row[F_SERVO + 5], row[F_SERVO + 6] = X[X_SERVO_OUT], X[X_SERVO_OUT + 1]
    else:
        for i in range(7):
            row[F_SERVO + i] = _NAN
        if kind == -3:
            row[F_SERVO] = float(ACQUIRE)
            row[F_SERVO + 3], row[F_SERVO + 4] = X[X_REF], X[X_REF + 1]


def reference(P: np.ndarray, I: np.ndarray, X: np.ndarray, t: float, frame: np.ndarray,
              record: bool, ref_hook, servo_hook, camera_hook) -> int:  # noqa: ANN001
    """The reference source at a frame instant: (v_d, omega_d) into ``X_REF``; a status.

    A constant command, the visual loop (:func:`camera_frame`), or the interpreted
    mode's user source ``ref_hook``. Writes the frame record ``frame`` when ``record``.
    """
    if ref_hook is not None:
        v, w, st = ref_hook(t, X)
        X[X_REF], X[X_REF + 1] = v, w
        if record:
            frame[0] = t
        return st
    if I[I_REF] == REF_CONSTANT:
        X[X_REF], X[X_REF + 1] = P[P_CONST_V], P[P_CONST_W]
        if record:
            frame[0] = t
        return ST_RUNNING
    st = camera_frame(P, I, X, t, servo_hook, camera_hook)
    if record:
        frame_row(X, frame, t, -2 if st == ST_LOST else st)
    return ST_RUNNING if st < ST_RUNNING else st


# --------------------------------------------------------------------------- control
def builtin_law(P: np.ndarray, I: np.ndarray, X: np.ndarray, t: float
                ) -> tuple[float, float]:
    """The built-in balance law on the measured state ``X_MEAS``: (u0, u1) unsaturated.

    The LQR (equations.md 4, with the reference bookkeeping of the integrated,
    velocity-only or literal variants) or the PFL (3.2); for the unicycle
    (``CTRL_NONE``) the velocity command itself. Writes the controller's diagnostics
    (``X_INFO``) when the command is finite.
    """
    ref0, ref1 = X[X_REF], X[X_REF + 1]
    ctrl = I[I_CTRL]
    if ctrl == CTRL_NONE:
        return ref0, ref1
    m = X_MEAS
    info = X_INFO
    if ctrl == CTRL_LQR:
        cpa = P[P_CPA:P_CPA + 21]
        c_R, c_W = cpa[3], cpa[4]
        v, omega = X[m + 4], X[m + 5]
        th_l, th_r = X[m + 7], X[m + 8]
        dth_r = (v + 0.5 * c_W * omega) / c_R
        dth_l = (v - 0.5 * c_W * omega) / c_R
        dth_r_ref, dth_l_ref = lqr_reference_rates(cpa, ref0, ref1)
        o = X_LQR
        variant = I[I_LQR_REF]
        if variant == 0:  # integrated references (A)
            if X[o] == 0.0:
                X[o + 2], X[o + 3] = th_r, th_l
            else:
                hstep = t - X[o + 1]
                X[o + 2] += X[o + 4] * hstep
                X[o + 3] += X[o + 5] * hstep
            th_r_ref, th_l_ref = X[o + 2], X[o + 3]
        elif variant == 1:  # velocity only (B)
            th_r_ref, th_l_ref = th_r, th_l
        else:  # the paper's literal (7)/(9) (C)
            th_r_ref, th_l_ref = -th_l, -th_r
        X[o] = 1.0
        X[o + 1] = t
        X[o + 4], X[o + 5] = dth_r_ref, dth_l_ref
        K = P[P_K:P_K + 12].reshape((2, 6))
        c0, c1, raw_l, raw_r = lqr_law(K, th_r, dth_r, th_l, dth_l, X[m + 3], X[m + 6],
                                       th_r_ref, dth_r_ref, th_l_ref, dth_l_ref,
                                       P[P_TAU_CTRL])
        if math.isfinite(c0) and math.isfinite(c1):
            X[info] = 0.0
            X[info + 1] = 1.0 if (c0 != raw_l or c1 != raw_r) else 0.0
            X[info + 2], X[info + 3] = th_r_ref, th_l_ref
            X[info + 4] = raw_l + raw_r
        return c0, c1
    v, omega = X[m + 4], X[m + 5]
    a, alpha, rho_d = pfl_outer_loop(v, omega, ref0, ref1, P[P_KRHO], P[P_RHO_MAX],
                                     P[P_KOMEGA], I[I_PFL_ZERO] != 0)
    c0, c1, raw_l, raw_r, h21, h22, guard = pfl_law(
        P[P_CPA:P_CPA + 21], X[m + 3], v, omega, X[m + 6], a, alpha, rho_d, P[P_K1],
        P[P_K2], I[I_PFL_LITERAL] != 0, P[P_TAU_CTRL])
    if math.isfinite(c0) and math.isfinite(c1):
        X[info], X[info + 1], X[info + 2], X[info + 3] = rho_d, alpha, h21, h22
        X[info + 4] = guard
        X[info + 5] = 1.0 if (c0 != raw_l or c1 != raw_r) else 0.0
        X[info + 6] = raw_l + raw_r
    return c0, c1


def apply_command(P: np.ndarray, I: np.ndarray, X: np.ndarray, c0: float, c1: float) -> int:
    """Hold the command: ``X_UCMD``, saturated at the plant's limit into ``X_U``.

    Returns ``ST_DIVERGED`` (cause and input index in ``X``) for a non-finite command.
    """
    X[X_UCMD], X[X_UCMD + 1] = c0, c1
    if not (math.isfinite(c0) and math.isfinite(c1)):
        X[X_CAUSE] = CAUSE_CONTROLLER
        X[X_DINDEX] = 0.0 if not math.isfinite(c0) else 1.0
        return ST_DIVERGED
    if I[I_PLANT] == PLANT_WIP:
        lim = P[P_TAU_PLANT]
        X[X_U], X[X_U + 1] = clip(c0, lim), clip(c1, lim)
    else:
        X[X_U], X[X_U + 1] = clip(c0, P[P_UNI + 2]), clip(c1, P[P_UNI + 3])
    X[X_CTRL_RAN] = 1.0
    return ST_RUNNING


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


def balance_control(P: np.ndarray, I: np.ndarray, X: np.ndarray, t: float) -> int:
    """The balance controller at control time ``t`` with the built-in components: the law
    (:func:`builtin_law`) on the measured state -> :func:`apply_command`."""
    c0, c1 = builtin_law(P, I, X, t)
    return apply_command(P, I, X, c0, c1)


def hooked_control(P: np.ndarray, I: np.ndarray, X: np.ndarray, t: float,
                   ctrl_hook) -> int:  # noqa: ANN001 - a Python callable or None
    """:func:`balance_control` with a user controller ``ctrl_hook(t, measured, v_d,
    omega_d) -> (u0, u1)`` in place of the built-in one."""
    if ctrl_hook is None and I[I_CTRL] == CTRL_NONE:
        c0, c1 = X[X_REF], X[X_REF + 1]
    elif ctrl_hook is not None:
        c0, c1 = ctrl_hook(t, X[X_MEAS:X_MEAS + 9], X[X_REF], X[X_REF + 1])
    else:
        c0, c1 = builtin_law(P, I, X, t)
    return apply_command(P, I, X, c0, c1)


# --------------------------------------------------------------------------- plant
def plant_step(P: np.ndarray, I: np.ndarray, X: np.ndarray, dt: float) -> None:
    """Advance the plant one step ``dt`` with the held command ``X_U``.

    WIP: the motor lag (first-order, solved exactly over the step, the plant driven by
    the step's mean torque), the pushes (each averaged over the step, so the impulse is
    exact) and the slope enter the plant's one RK4 (:func:`~wipservo.dynamics.
    integrate.wip_rk4_dist_scalar`). Unicycle: the exact arc with (v, omega) held.
    """
    s = X_S
    for i in range(9):
        X[X_S_PRE + i] = X[s + i]
    u0, u1 = X[X_U], X[X_U + 1]
    if I[I_PLANT] == PLANT_WIP:
        if I[I_LAG] != 0:
            a, frac = P[P_LAG_A], P[P_LAG_FRAC]
            l0, r0 = X[X_APPLIED], X[X_APPLIED + 1]
            X[X_APPLIED] = u0 + (l0 - u0) * a
            X[X_APPLIED + 1] = u1 + (r0 - u1) * a
            u0, u1 = u0 + (l0 - u0) * frac, u1 + (r0 - u1) * frac
        else:
            X[X_APPLIED], X[X_APPLIED + 1] = u0, u1
        f_push, h_push = 0.0, P[P_PUSH_H0]
        n_push = I[I_N_PUSH]
        if n_push > 0:
            t0 = X[X_K] * dt
            for i in range(n_push):
                o = P_PUSHES + N_PUSH_FIELDS * i
                pt, pd = P[o], P[o + 2]
                overlap = min(t0 + dt, pt + pd) - max(t0, pt)
                f = P[o + 1] * overlap / dt if overlap > 0.0 else 0.0
                if f != 0.0:
                    f_push += f
                    h_push = P[o + 3]
        tan_slope = P[P_TAN_SLOPE] if I[I_SLOPE] != 0 else 0.0
        n = wip_rk4_dist_scalar(P, X[s], X[s + 1], X[s + 2], X[s + 3],
                                X[s + 4], X[s + 5], X[s + 6], X[s + 7], X[s + 8], u0, u1,
                                dt, f_push, h_push, tan_slope, P[P_SLOPE_HEADING])
        if f_push == 0.0 and tan_slope == 0.0:
            # does the rigid model still hold? each wheel's normal force and the friction
            # its no-slip constraint needs, with the step's mean acceleration (flat
            # ground, no push: the contact model's assumptions)
            code, n_l, n_r, q_l, q_r = contact_check(
                P, X[s + 3], X[s + 4], X[s + 5], X[s + 6], u0, u1, (n[4] - X[s + 4]) / dt,
                (n[5] - X[s + 5]) / dt, (n[6] - X[s + 6]) / dt, P[P_MU])
            if code != CONTACT_OK:
                X[X_CONTACT] = code
                lift = code == CONTACT_LIFT_LEFT or code == CONTACT_LIFT_RIGHT
                X[X_CONTACT + 1] = (n_l if code == CONTACT_LIFT_LEFT else n_r) if lift \
                    else (q_l if code == CONTACT_SLIP_LEFT else q_r)
        for i in range(9):
            X[s + i] = n[i]
    else:
        R, W = P[P_UNI], P[P_UNI + 1]
        X[s], X[s + 1], X[s + 2] = unicycle_step(X[s], X[s + 1], X[s + 2], u0, u1, dt)
        X[s + 4], X[s + 5] = u0, u1
        X[s + 7] += (u0 - 0.5 * W * u1) / R * dt
        X[s + 8] += (u0 + 0.5 * W * u1) / R * dt


__all__ = ["builtin_law", "apply_command", "hooked_control", "sense", "sensing",
           "judge_goal", "goal_errors", "measure_frame",
           "camera_frame", "frame_row", "reference", "balance_control", "plant_step",
           "next_event_k", "clip", "py_hypot"]
