"""The camera frame of the visual loop split where a real robot splits it.

:func:`wipservo.sim.stages.measure_frame` and :func:`~wipservo.sim.stages.camera_frame`
run a frame in one process. Over the bridge the robot runs the camera (the sensor:
projection of the landmark from the true pose, pixel noise, dropout, the range sensor and
the pitch estimate at exposure) and the servo node the rest (pitch correction, bearing,
theta estimate and its tracker, latency ring, lost-landmark rule, switched servo). The two
halves here are those functions' statements in the same order, on the same pure
kernels, so the bridged run draws the same random numbers and computes the same bits
(``tests/test_robot_bridge.py`` checks it end to end against the in-process run).
A change to either stage function must be mirrored here; the lockstep test fails
otherwise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..control import servo as _servo
from ..control.servo import DONE, FINAL, M_MODE, MODE_NAMES, acquire_law, final_b_update
from ..sim import layout as lay
from ..sim import stages as st
from ..sim.rng import rng_normal, rng_uniform

__all__ = ["Capture", "capture", "HostFrame", "host_frame"]

_NAN = math.nan


@dataclass(frozen=True)
class Capture:
    """What the robot's camera gives for one frame.

    Attributes
    ----------
    pitch : float
        Pitch estimate at exposure [rad] (the IMU estimate, plus the configured
        ``noise.pitch_std``).
    range : float
        Measured range to the landmark centre [m].
    h, n : tuple of float
        Image coordinates of each dot [px] (``nan`` for a dot the rendered camera's
        detector did not find).
    visible : tuple of int
        1 where the dot is seen (in the image, found, not dropped out).
    """

    pitch: float
    range: float
    h: tuple[float, ...]
    n: tuple[float, ...]
    visible: tuple[int, ...]


def capture(P: np.ndarray, I: np.ndarray, X: np.ndarray, t: float,
            camera_hook) -> Capture:  # noqa: ANN001 - a Python callable or None
    """The robot's half of :func:`~wipservo.sim.stages.measure_frame`: the camera.

    Draws the camera stream's random numbers in the loop's order (pitch, then per dot
    pixel noise and dropout, then range), writes the robot's frame fields (raw dots,
    the loss diagnosis, the true values beside the measured ones in ``X_FMEAS``; the
    estimates there are ``nan``: the servo node makes them) and the frame statistics.
    """
    x, y, psi, rho = X[lay.X_S], X[lay.X_S + 1], X[lay.X_S + 2], X[lay.X_S + 3]
    lam, axle_h, mount_h = P[lay.P_LAM], P[lay.P_AXLE], P[lay.P_MOUNT]
    h_min, h_max, n_min, n_max = P[lay.P_HMIN], P[lay.P_HMAX], P[lay.P_NMIN], P[lay.P_NMAX]
    pix_std, dropout = P[lay.P_PIX_STD], P[lay.P_DROPOUT]
    pitch_std = P[lay.P_VPITCH_STD]
    rho_meas = X[lay.X_MEAS + 3] + (pitch_std * rng_normal(X, lay.X_RNG_CAM)
                                    if pitch_std != 0.0 else 0.0)
    nvis = 0
    n_in = 0
    rendered = I[lay.I_CAMERA_MODEL] == lay.CAMERA_RENDERED
    if rendered and camera_hook is not None:
        camera_hook(P, I, X, t)
    for i in range(lay.N_DOTS):
        o = lay.P_PTS + 3 * i
        hi, ni, zc = st.project_point(P[o], P[o + 1], P[o + 2], x, y, psi, rho, axle_h,
                                      mount_h, lam)
        why_h, why_n = hi, ni
        found = True
        if rendered:
            found = X[lay.X_FVIS + i] != 0.0
            inside = zc > 0.0 and st.in_image(hi, ni, h_min, h_max, n_min, n_max)
            vis = found and inside
            if found:
                hi, ni = X[lay.X_FH + i], X[lay.X_FN + i]
            else:
                hi = ni = _NAN
        else:
            if pix_std != 0.0 and zc > 0.0:
                hi += pix_std * rng_normal(X, lay.X_RNG_CAM)
                ni += pix_std * rng_normal(X, lay.X_RNG_CAM)
            why_h, why_n = hi, ni
            vis = zc > 0.0 and st.in_image(hi, ni, h_min, h_max, n_min, n_max)
            inside = vis
        if inside:
            n_in += 1
        if dropout != 0.0 and rng_uniform(X, lay.X_RNG_CAM) < dropout:
            vis = False
        if vis:
            nvis += 1
        if i == 0 and not vis:
            if not zc > 0.0:
                X[lay.X_LOST_WHY] = lay.LOST_BEHIND
            elif not (h_min <= why_h <= h_max):
                X[lay.X_LOST_WHY] = lay.LOST_H
            elif not (n_min <= why_n <= n_max):
                X[lay.X_LOST_WHY] = lay.LOST_N
            elif not found:
                X[lay.X_LOST_WHY] = lay.LOST_UNDETECTED
            else:
                X[lay.X_LOST_WHY] = lay.LOST_DROPOUT
            X[lay.X_LOST_NMAX] = why_n
        X[lay.X_FVIS + i] = 1.0 if vis else 0.0
        X[lay.X_FH + i] = hi
        X[lay.X_FN + i] = ni
        X[lay.X_FHC + i] = _NAN
        X[lay.X_FNC + i] = _NAN
    lx, ly = P[lay.P_LX], P[lay.P_LY]
    r_true = st.py_hypot(x - lx, y - ly)
    rstd = P[lay.P_RANGE_STD]
    r = r_true + (rstd * rng_normal(X, lay.X_RNG_CAM) if rstd != 0.0 else 0.0)
    theta_true = st.vision_wrap_angle(math.atan2(y - ly, x - lx) - P[lay.P_FACING])
    beta_true = st.vision_wrap_angle(math.atan2(y - ly, x - lx) + math.pi - psi)
    f = lay.X_FMEAS
    X[f], X[f + 1], X[f + 2], X[f + 3] = _NAN, beta_true, r, r_true
    X[f + 4], X[f + 5], X[f + 6], X[f + 7] = _NAN, theta_true, float(nvis), rho_meas
    X[f + 8], X[f + 9], X[f + 10] = rho, X[lay.X_MEAS + 4], X[lay.X_S + 4]
    X[f + 11], X[f + 12] = X[lay.X_MEAS + 5], X[lay.X_S + 5]
    s = lay.X_FSTAT
    ab = abs(beta_true)
    if not ab <= X[s]:
        X[s] = ab
    if not r_true >= X[s + 1]:
        X[s + 1] = r_true
    if not r_true <= X[s + 2]:
        X[s + 2] = r_true
    if not float(n_in) >= X[s + 3]:
        X[s + 3] = float(n_in)
    sl = slice(0, lay.N_DOTS)
    return Capture(float(rho_meas), float(r),
                   tuple(float(v) for v in X[lay.X_FH:lay.X_FH + lay.N_DOTS][sl]),
                   tuple(float(v) for v in X[lay.X_FN:lay.X_FN + lay.N_DOTS][sl]),
                   tuple(int(v) for v in X[lay.X_FVIS:lay.X_FVIS + lay.N_DOTS][sl]))


@dataclass(frozen=True)
class HostFrame:
    """The servo node's answer to one frame.

    Attributes
    ----------
    v_d, omega_d : float
        The command [m/s, rad/s].
    verdict : str
        ``running`` (the servo ran), ``acquire`` (turning toward the landmark while
        theta is unknown), ``rest`` (no command: landmark centre missing or the latency
        ring filling), ``done`` (the servo declared DONE; the robot judges it on its true
        state) or ``lost_landmark``.
    mode : str
        The switched controller's mode after the frame (``""`` before it ran).
    """

    v_d: float
    omega_d: float
    verdict: str
    mode: str


def host_frame(P: np.ndarray, I: np.ndarray, X: np.ndarray, t: float, cap: Capture,
               v_meas: float, omega_meas: float) -> HostFrame:
    """The servo node's half: estimation and servo on its own memory ``X``.

    ``X`` is the servo node's episode state (``init_state`` of the same packed run); only
    its frame, tracker, visual-memory, latency-ring and servo fields are used, never the
    plant state. ``v_meas``, ``omega_meas``: the robot's odometry at the frame.
    """
    lam, mount_h = P[lay.P_LAM], P[lay.P_MOUNT]
    method = I[lay.I_METHOD]
    rho_meas = cap.pitch
    nvis = 0
    for i in range(lay.N_DOTS):
        hi, ni, vis = cap.h[i], cap.n[i], cap.visible[i] != 0
        if vis:
            nvis += 1
        X[lay.X_FVIS + i] = 1.0 if vis else 0.0
        X[lay.X_FH + i] = hi
        X[lay.X_FN + i] = ni
        if method == lay.METHOD_EXACT:
            hc, nc = st.pitch_correct_exact_point(hi, ni, rho_meas, lam)
        elif method == lay.METHOD_FIRST_ORDER:
            hc, nc = st.pitch_correct_first_order_point(hi, ni, rho_meas, lam)
        else:
            hc, nc = hi, ni
        X[lay.X_FHC + i] = hc
        X[lay.X_FNC + i] = nc
    r = cap.range
    centre = X[lay.X_FVIS] != 0.0
    beta = st.bearing_point(X[lay.X_FHC], lam) if centre else _NAN
    fv = lay.X_FVIS
    cols_ok = centre and X[fv + 1] != 0.0 and X[fv + 4] != 0.0 and X[fv + 2] != 0.0 and \
        X[fv + 3] != 0.0
    size = P[lay.P_SIZE]
    fhc = lay.X_FHC
    if P[lay.P_TRACKER] != 0.0:
        c1 = c2 = c3 = c4 = _NAN
        if cols_ok:
            b_plus = st.bearing_point((X[fhc + 1] + X[fhc + 4]) / 2.0, lam)
            b_minus = st.bearing_point((X[fhc + 2] + X[fhc + 3]) / 2.0, lam)
            c1, c2, c3, c4, _cq = st.triangulate_theta_candidates(
                beta, b_plus, b_minus, r, size, mount_h * math.sin(rho_meas))
        o = lay.X_TRACK
        tk = lay.P_TRACKER
        (X[o], X[o + 1], X[o + 2], X[o + 3], X[o + 4], X[o + 5],
         theta) = st.track_theta_error(X[o], X[o + 1], X[o + 2], X[o + 3], X[o + 4],
                                       X[o + 5], t, v_meas, beta, r, size, c1, c2, c3, c4,
                                       P[tk + 1], P[tk + 2], P[tk + 3], P[tk + 4],
                                       P[tk + 5], P[tk + 6])
        X[lay.X_VIS + 2] = theta
    else:
        if cols_ok:
            b_plus = st.bearing_point((X[fhc + 1] + X[fhc + 4]) / 2.0, lam)
            b_minus = st.bearing_point((X[fhc + 2] + X[fhc + 3]) / 2.0, lam)
            est = st.triangulate_theta_error(beta, b_plus, b_minus, r, size,
                                             mount_h * math.sin(rho_meas))
            if math.isfinite(est):
                X[lay.X_VIS + 2] = est
        theta = X[lay.X_VIS + 2]
    f = lay.X_FMEAS
    X[f], X[f + 2], X[f + 4], X[f + 6], X[f + 7] = beta, r, theta, float(nvis), rho_meas
    X[f + 9], X[f + 11] = v_meas, omega_meas
    return _servo_step(P, I, X, t, centre)


def _servo_step(P: np.ndarray, I: np.ndarray, X: np.ndarray, t: float,
                visible: bool) -> HostFrame:
    """The tail of :func:`~wipservo.sim.stages.camera_frame` after the measurement."""
    vd = wd = 0.0
    if not visible:
        if X[lay.X_VIS] == 0.0:
            X[lay.X_VIS] = 1.0
            X[lay.X_VIS + 1] = t
        if t - X[lay.X_VIS + 1] >= P[lay.P_LOST_TIMEOUT]:
            return HostFrame(0.0, 0.0, "lost_landmark", _mode(X))
    else:
        X[lay.X_VIS] = 0.0
    qlen = I[lay.I_LATENCY] + 1
    head, n = int(X[lay.X_Q]), int(X[lay.X_Q + 1])
    q = lay.X_QUEUE + lay.N_Q_FIELDS * ((head + n) % qlen)
    f = lay.X_FMEAS
    X[q + lay.Q_T], X[q + lay.Q_R], X[q + lay.Q_V] = t, X[f + 2], X[f + 9]
    X[q + lay.Q_THETA], X[q + lay.Q_BETA], X[q + lay.Q_W] = X[f + 4], X[f], X[f + 11]
    for i in range(lay.N_DOTS):
        X[q + lay.Q_HC + i] = X[lay.X_FHC + i]
        X[q + lay.Q_NC + i] = X[lay.X_FNC + i]
        X[q + lay.Q_VIS + i] = X[lay.X_FVIS + i]
    n += 1
    verdict = "rest"
    if n > I[lay.I_LATENCY]:
        q = lay.X_QUEUE + lay.N_Q_FIELDS * head
        head = (head + 1) % qlen
        n -= 1
        if visible and math.isfinite(X[q + lay.Q_BETA]) and math.isfinite(X[q + lay.Q_THETA]):
            verdict = "running"
            g = P[lay.P_G:lay.P_G + _servo.N_GAINS]
            m = X[lay.X_SERVO:lay.X_SERVO + _servo.N_MEM]
            vd, wd = st.servo_law(g, m, X[q + lay.Q_T], X[q + lay.Q_BETA], X[q + lay.Q_R],
                                  X[q + lay.Q_THETA], X[q + lay.Q_V], X[q + lay.Q_W])
            if I[lay.I_FINAL] == lay.FINAL_B and int(m[M_MODE]) == FINAL:
                vb, wb = st._final_b(P, I, X, q)
                vd, wd = final_b_update(g, m, X[q + lay.Q_BETA], vb, wb)
            if int(m[M_MODE]) == DONE:
                verdict = "done"
            X[lay.X_SERVO_RAN] = 1.0
            X[lay.X_SERVO_OUT], X[lay.X_SERVO_OUT + 1] = X[q + lay.Q_T], X[q + lay.Q_BETA]
        elif visible and math.isfinite(X[q + lay.Q_BETA]):
            verdict = "acquire"
            vd, wd = acquire_law(P[lay.P_G:lay.P_G + _servo.N_GAINS], X[q + lay.Q_BETA])
    X[lay.X_Q], X[lay.X_Q + 1] = float(head), float(n)
    X[lay.X_REF], X[lay.X_REF + 1] = vd, wd
    return HostFrame(float(vd), float(wd), verdict, _mode(X))


def _mode(X: np.ndarray) -> str:
    return MODE_NAMES[int(X[lay.X_SERVO + M_MODE])] if X[lay.X_SERVO_RAN] != 0.0 else ""
