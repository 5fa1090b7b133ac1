"""Hot scalar kernels of the vision layer: pure functions on floats using ``math``.

Each function takes and returns plain floats (tuples of floats), holds no state and calls
nothing but ``math`` and the other kernels here, so that a performance pass can compile
exactly these with ``numba.njit`` unchanged. The public, vectorized numpy functions of
:mod:`wipservo.vision` implement the same formulas over arrays; the tests check that the
two agree. Conventions are those of equations.md 0 and 5.1:

* body frame: x_b forward, y_b left, z up; yaw psi CCW; pitch rho > 0 leans forward;
* camera frame: x_c = -y_b (h right), y_c = -z_b' (n down), z_c = x_b' (optical axis),
  where x_b' = cos(rho) x_b - sin(rho) z and z_b' = sin(rho) x_b + cos(rho) z;
* camera centre p_cam = p_axle + mount_height * z_b', with p_axle = (x, y, axle_height).

No input validation happens here (the public wrappers validate); invalid geometry gives
``nan`` rather than an exception.
"""

from __future__ import annotations

import math

from .._jitable import jitable

__all__ = [
    "camera_centre_point",
    "project_point",
    "in_image",
    "pitch_correct_exact_point",
    "pitch_correct_first_order_point",
    "bearing_point",
    "wrap_angle",
    "triangulate_theta_error",
    "triangulate_theta_candidates",
    "track_theta_error",
]

_NAN = float("nan")


def camera_centre_point(
    x: float, y: float, psi: float, rho: float, axle_height: float, mount_height: float
) -> tuple[float, float, float]:
    """World coordinates of the camera centre for the pose (x, y, psi, rho)."""
    s = mount_height * math.sin(rho)
    return (x + s * math.cos(psi), y + s * math.sin(psi),
            axle_height + mount_height * math.cos(rho))


@jitable
def project_point(
    px: float,
    py: float,
    pz: float,
    x: float,
    y: float,
    psi: float,
    rho: float,
    axle_height: float,
    mount_height: float,
    focal_px: float,
) -> tuple[float, float, float]:
    """Project one world point through the camera of the pose (x, y, psi, rho).

    Returns
    -------
    (h, n, zc) : tuple of float
        Pixel coordinates from the principal point (h right, n down) and the depth zc along
        the optical axis [m]. If ``zc <= 0`` (point behind or in the plane of the camera)
        h and n are ``nan``; zc is still returned.
    """
    cpsi, spsi = math.cos(psi), math.sin(psi)
    crho, srho = math.cos(rho), math.sin(rho)
    # camera centre
    cxw = x + mount_height * srho * cpsi
    cyw = y + mount_height * srho * spsi
    czw = axle_height + mount_height * crho
    dx, dy, dz = px - cxw, py - cyw, pz - czw
    # body-frame horizontal components: forward f, left l, up u
    f = cpsi * dx + spsi * dy
    left = -spsi * dx + cpsi * dy
    xc = -left
    yc = -(srho * f + crho * dz)
    zc = crho * f - srho * dz
    if not zc > 0.0:
        return _NAN, _NAN, zc
    return focal_px * xc / zc, focal_px * yc / zc, zc


@jitable
def in_image(h: float, n: float, h_min: float, h_max: float, n_min: float, n_max: float) -> bool:
    """Image-border rule: True iff h_min <= h <= h_max and n_min <= n <= n_max (nan -> False)."""
    return (h_min <= h <= h_max) and (n_min <= n <= n_max)


@jitable
def pitch_correct_exact_point(
    h: float, n: float, rho: float, focal_px: float
) -> tuple[float, float]:
    """Exact de-rotation of one feature to the level camera at the same centre (5.4).

    h' = lambda x / (cos rho - y sin rho), n' = lambda (y cos rho + sin rho) / (cos rho -
    y sin rho) with x = h/lambda, y = n/lambda. Returns ``(nan, nan)`` when the ray lies
    behind the level camera (denominator <= 0).
    """
    xn = h / focal_px
    yn = n / focal_px
    c, s = math.cos(rho), math.sin(rho)
    den = c - yn * s
    if not den > 0.0:
        return _NAN, _NAN
    return focal_px * xn / den, focal_px * (yn * c + s) / den


@jitable
def pitch_correct_first_order_point(
    h: float, n: float, rho: float, focal_px: float
) -> tuple[float, float]:
    """The paper's first-order correction, eq. (28): h' = h + (h n/lambda) rho,
    n' = n + ((lambda^2 + n^2)/lambda) rho."""
    return h + h * n / focal_px * rho, n + (focal_px * focal_px + n * n) / focal_px * rho


@jitable
def bearing_point(h: float, focal_px: float) -> float:
    """Bearing of a feature, CCW positive from the optical axis: beta = -atan(h/lambda)."""
    return -math.atan(h / focal_px)


@jitable
def wrap_angle(a: float) -> float:
    """Wrap an angle to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@jitable
def triangulate_theta_candidates(
    beta_c: float,
    beta_plus: float,
    beta_minus: float,
    r: float,
    size: float,
    camera_forward_offset: float,
) -> tuple[float, float, float, float, float]:
    """Both roots of the planar triangulation of theta_tilde (equations.md 5.2) and their quality.

    Steps 1-4 of 5.2 give two roots d = a +- sqrt(q) for the distance to the ``+`` column;
    each root is one candidate landmark orientation and one theta_tilde. Step 3 keeps the
    root whose opposite column has the measured bearing ``beta_minus``. That test relies
    on perspective only: the second root is (up to the finite size of the landmark) the
    mirror theta_tilde -> -theta_tilde (which side of the landmark normal the camera is
    on), whose opposite column differs in bearing by only ~ (b/2)^2 sin(2 theta_tilde) /
    r^2 rad (under 1 px at r = 4 m), so pixel noise flips the choice. This kernel returns
    both candidates with their bearing residuals for a tracker to choose from
    (:func:`track_theta_error`).

    Parameters
    ----------
    beta_c, beta_plus, beta_minus, r, size, camera_forward_offset
        As in :func:`triangulate_theta_error`.

    Returns
    -------
    theta_1, res_1 : float
        The root that step 3 keeps (``theta_1`` is bit for bit the value of
        :func:`triangulate_theta_error`) and its opposite-column bearing residual
        wrap(beta_2(root) - beta_minus) [rad].
    theta_2, res_2 : float
        The other root and its residual; ``nan`` when only one root has d > 0.
    quality : float
        Conditioning of the root, sqrt(q) / (b/2) = |t . u_1| in [0, 1]: the half chord
        of the ``+`` column's ray through the circle of radius b/2 about the centre, in
        units of b/2. It is 1 when the ray runs along the landmark (edge-on view) and 0 when
        the ray is tangent to that circle (near the face-on view, where the two roots merge
        and d = a +- sqrt(q) is ill-conditioned: its error grows like 1/quality).

    All five are ``nan`` if the geometry admits no solution.
    """
    off = camera_forward_offset
    cb, sb = math.cos(beta_c), math.sin(beta_c)
    # distance camera -> landmark centre: |off e_x + d u_c| = r
    disc0 = r * r - off * off * sb * sb
    if not disc0 >= 0.0:
        return _NAN, _NAN, _NAN, _NAN, _NAN
    dc = -off * cb + math.sqrt(disc0)
    cx, cy = dc * cb, dc * sb
    u1x, u1y = math.cos(beta_plus), math.sin(beta_plus)
    a = u1x * cx + u1y * cy
    half = 0.5 * size
    q = a * a - dc * dc + half * half
    if q < 0.0:  # tangent ray up to noise
        q = 0.0
    sq = math.sqrt(q)
    gx, gy = -(cx + off), -cy  # axle position relative to the landmark, robot frame
    best_err = math.inf
    th1 = res1 = th2 = res2 = _NAN
    for d in (a + sq, a - sq):
        if not d > 0.0:
            continue
        ttx = (d * u1x - cx) / half
        tty = (d * u1y - cy) / half
        b2 = math.atan2(cy - half * tty, cx - half * ttx)
        res = wrap_angle(b2 - beta_minus)
        err = abs(res)
        nx, ny = tty, -ttx
        th = math.atan2(nx * gy - ny * gx, nx * gx + ny * gy)
        if err < best_err:
            if best_err < math.inf:
                th2, res2 = th1, res1
            best_err, th1, res1 = err, th, res
        else:
            th2, res2 = th, res
    if best_err == math.inf:
        return _NAN, _NAN, _NAN, _NAN, _NAN
    return th1, res1, th2, res2, sq / half


@jitable
def triangulate_theta_error(
    beta_c: float,
    beta_plus: float,
    beta_minus: float,
    r: float,
    size: float,
    camera_forward_offset: float,
) -> float:
    """Planar triangulation of theta_tilde = theta - theta* (equations.md 5.2).

    Parameters
    ----------
    beta_c, beta_plus, beta_minus : float
        Level-camera bearings [rad, CCW] of the landmark centre, of the dot column at
        +(b/2) t_L and of the column at -(b/2) t_L.
    r : float
        Range: horizontal distance from the axle midpoint to the landmark centre [m].
    size : float
        Landmark side b [m].
    camera_forward_offset : float
        Horizontal forward offset of the camera centre from the axle [m]
        (``mount_height * sin(rho)``; 0 at rho = 0).

    Returns
    -------
    float
        theta_tilde in [-pi, pi]; ``nan`` if the geometry admits no solution. This is the
        first candidate of :func:`triangulate_theta_candidates` (the root chosen by the
        opposite column's bearing, unreliable under pixel noise; see there).
    """
    return triangulate_theta_candidates(beta_c, beta_plus, beta_minus, r, size,
                                        camera_forward_offset)[0]


#: Measurement std of a candidate theta_tilde is about ``_TRACK_MEAS_K * sigma_b * r /
#: (b/2) / quality`` and the opposite-column bearing residual's std about ``_TRACK_RES_K *
#: sigma_b``, sigma_b = pixel std / lambda the bearing noise of one dot [RECONSTRUCTED:
#: Monte Carlo fits of this kernel at 0.5 px, r = 1.5-4 m, the default 0.3 m landmark].
_TRACK_MEAS_K = 1.2
_TRACK_RES_K = 2.2


@jitable
def track_theta_error(
    est: float, var: float, llr: float, phase: float, n_acq: float, t_prev: float,
    t: float, v: float, beta: float, r: float, size: float,
    th1: float, res1: float, th2: float, res2: float,
    sigma_b: float, process_std: float, min_quality: float, gate: float, llr_lock: float,
    max_acquire: float,
) -> tuple[float, float, float, float, float, float, float]:
    """One frame of the theta_tilde tracker over the triangulation candidates [RECONSTRUCTED].

    A design choice of this package, not from the paper: a scalar Kalman filter on
    theta_tilde whose prediction integrates the odometry and the measured bearing,
    theta_dot = v sin(beta) / r (equations.md 6.2), over the frame period; the measurement
    is the candidate of :func:`triangulate_theta_candidates` closest to the prediction,
    with variance (``_TRACK_MEAS_K`` sigma_b r / (b/2) / quality)^2, where quality =
    |sin(prediction)| approximates the root's conditioning (the ``quality`` of
    :func:`triangulate_theta_candidates` at the predicted pose, far from the landmark);
    when ``quality < min_quality`` (ill-conditioned, near the face-on view, where the
    candidates are also biased) the measurement is not used and the filter dead-reckons.
    The measured ``quality`` is not used for this: it is noisy and correlated with the
    candidate's error, so that a threshold on it would select biased measurements.
    The front/back mirror (the other candidate) is resolved by a sequential
    log-likelihood ratio ``llr`` of the two branches' opposite-column bearing residuals
    (std ``_TRACK_RES_K`` sigma_b): the tracker reports ``nan`` (the servo waits) until
    ``llr >= llr_lock`` or ``max_acquire`` measured frames have passed ("acquiring"), then
    "locked"; a locked tracker changes branch only if ``llr < -llr_lock``. The first
    frame starts on the root of step 3 of 5.2. With ``sigma_b == 0`` (no pixel noise
    assumed) step 3 is decisive: the tracker locks at once and takes ``th1`` as it is
    (bit for bit the plain triangulation), dead-reckoning only through frames without a
    measurement. A locked filter rejects a measurement more than ``gate`` rad from the
    prediction.

    Parameters
    ----------
    est, var, llr, phase, n_acq, t_prev : float
        Tracker state: estimate [rad], its variance [rad^2], log-likelihood ratio of the
        tracked branch over the other, phase (0 no estimate yet, 1 acquiring, 2 locked),
        measured frames while acquiring, time of the previous frame [s]. Start from
        ``(nan, nan, 0, 0, 0, nan)``.
    t, v, beta, r, size : float
        Frame time [s], odometry forward speed [m/s], measured landmark bearing [rad]
        (``nan`` if unseen: the prediction then holds), measured range [m], landmark side b.
    th1, res1, th2, res2 : float
        The candidates of :func:`triangulate_theta_candidates` (``th1 = nan``: no
        measurement this frame).
    sigma_b : float
        Bearing noise of one dot, pixel std / lambda [rad] (0: noise-free model).
    process_std : float
        Prediction noise [rad / sqrt(s)].
    min_quality : float
        Below this predicted conditioning |sin(theta_tilde)| measurements are not used
        (dead reckoning).
    gate, llr_lock, max_acquire : float
        Innovation gate [standard deviations], lock threshold of ``llr``, measured frames
        after which an acquiring tracker locks anyway.

    Returns
    -------
    (est, var, llr, phase, n_acq, t_prev, out) : tuple of float
        The new state and the reported theta_tilde (``est`` once locked, else ``nan``).
    """
    if phase > 0.0:
        rate = 0.0
        if beta == beta and r > 0.0:
            rate = v * math.sin(beta) / r
        dt = t - t_prev
        est = wrap_angle(est + rate * dt)
        var = var + process_std * process_std * dt
    t_prev = t
    if th1 == th1:
        rvar = math.inf
        # conditioning predicted from the estimate (not the noisy measured quality, whose
        # threshold would select a biased subset of measurements)
        quality = abs(math.sin(est)) if phase > 0.0 else 1.0
        if quality > 0.0 and quality >= min_quality and sigma_b > 0.0:
            sm = _TRACK_MEAS_K * sigma_b * r / (0.5 * size) / quality
            rvar = sm * sm
        if phase == 0.0:
            est, var, llr, n_acq = th1, rvar, 0.0, 0.0
            phase = 2.0 if sigma_b == 0.0 else 1.0
        elif sigma_b == 0.0:
            est, var = th1, 0.0
        else:
            m, rm, o, ro = th1, res1, th2, res2
            if th2 == th2 and abs(wrap_angle(th2 - est)) < abs(wrap_angle(th1 - est)):
                m, rm, o, ro = th2, res2, th1, res1
            if o == o:
                sr = _TRACK_RES_K * sigma_b
                llr += (ro * ro - rm * rm) / (2.0 * sr * sr)
            swap = llr < 0.0 if phase == 1.0 else llr < -llr_lock
            if swap:
                est, var, llr = o, rvar, -llr
            elif rvar < math.inf:
                innov = wrap_angle(m - est)
                if phase == 1.0 or innov * innov <= gate * gate * (var + rvar):
                    if var == math.inf:
                        est, var = m, rvar
                    else:
                        k = var / (var + rvar)
                        est = wrap_angle(est + k * innov)
                        var = (1.0 - k) * var
            if phase == 1.0:
                n_acq += 1.0
                if llr >= llr_lock or n_acq >= max_acquire:
                    phase = 2.0
    out = est if phase == 2.0 else _NAN
    return est, var, llr, phase, n_acq, t_prev, out


@jitable
def ibvs_two_dots(h1: float, h2: float, h1_star: float, h2_star: float, z1: float,
                  z2: float, lam: float, gain: float) -> tuple[float, float, bool]:
    """The h-only IBVS law on two dots, [v, omega] = -k L_h^-1 (h - h*) (5.5).

    ``L_h`` rows are ``[h_i / Z_i, (lambda^2 + h_i^2) / lambda]``
    (:func:`wipservo.vision.h_only_interaction_matrix`); the 2 x 2 system is solved by
    Cramer's rule. Returns ``(v, omega, ok)``; ``ok`` is False (and the command zero)
    where L_h is singular (equal h of the two dots, or h1 h2 = lambda^2).
    """
    a, b = h1 / z1, (lam * lam + h1 * h1) / lam
    c, d = h2 / z2, (lam * lam + h2 * h2) / lam
    det = a * d - b * c
    scale = abs(a * d) + abs(b * c)
    if not abs(det) > 1e-12 * scale:
        return 0.0, 0.0, False
    e1, e2 = h1 - h1_star, h2 - h2_star
    return -gain * (d * e1 - b * e2) / det, -gain * (a * e2 - c * e1) / det, True
