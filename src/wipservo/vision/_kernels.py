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

__all__ = [
    "camera_centre_point",
    "project_point",
    "in_image",
    "pitch_correct_exact_point",
    "pitch_correct_first_order_point",
    "bearing_point",
    "wrap_angle",
    "triangulate_theta_error",
]

_NAN = float("nan")


def camera_centre_point(
    x: float, y: float, psi: float, rho: float, axle_height: float, mount_height: float
) -> tuple[float, float, float]:
    """World coordinates of the camera centre for the pose (x, y, psi, rho)."""
    s = mount_height * math.sin(rho)
    return (x + s * math.cos(psi), y + s * math.sin(psi),
            axle_height + mount_height * math.cos(rho))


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


def in_image(h: float, n: float, h_min: float, h_max: float, n_min: float, n_max: float) -> bool:
    """Image-border rule: True iff h_min <= h <= h_max and n_min <= n <= n_max (nan -> False)."""
    return (h_min <= h <= h_max) and (n_min <= n <= n_max)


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


def pitch_correct_first_order_point(
    h: float, n: float, rho: float, focal_px: float
) -> tuple[float, float]:
    """The paper's first-order correction, eq. (28): h' = h + (h n/lambda) rho,
    n' = n + ((lambda^2 + n^2)/lambda) rho."""
    return h + h * n / focal_px * rho, n + (focal_px * focal_px + n * n) / focal_px * rho


def bearing_point(h: float, focal_px: float) -> float:
    """Bearing of a feature, CCW positive from the optical axis: beta = -atan(h/lambda)."""
    return -math.atan(h / focal_px)


def wrap_angle(a: float) -> float:
    """Wrap an angle to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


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
        theta_tilde in [-pi, pi]; ``nan`` if the geometry admits no solution.
    """
    off = camera_forward_offset
    cb, sb = math.cos(beta_c), math.sin(beta_c)
    # distance camera -> landmark centre: |off e_x + d u_c| = r
    disc0 = r * r - off * off * sb * sb
    if not disc0 >= 0.0:
        return _NAN
    dc = -off * cb + math.sqrt(disc0)
    cx, cy = dc * cb, dc * sb
    u1x, u1y = math.cos(beta_plus), math.sin(beta_plus)
    a = u1x * cx + u1y * cy
    half = 0.5 * size
    q = a * a - dc * dc + half * half
    if q < 0.0:  # tangent ray up to noise
        q = 0.0
    sq = math.sqrt(q)
    best_err = math.inf
    tx = ty = _NAN
    for d in (a + sq, a - sq):
        if not d > 0.0:
            continue
        ttx = (d * u1x - cx) / half
        tty = (d * u1y - cy) / half
        b2 = math.atan2(cy - half * tty, cx - half * ttx)
        err = abs(wrap_angle(b2 - beta_minus))
        if err < best_err:
            best_err, tx, ty = err, ttx, tty
    if best_err == math.inf:
        return _NAN
    nx, ny = ty, -tx
    gx, gy = -(cx + off), -cy  # axle position relative to the landmark, robot frame
    return math.atan2(nx * gy - ny * gx, nx * gx + ny * gy)
