"""Wheel-ground contact forces of the rigid model (wipservo.dynamics.contact, issue 18 item 5).

References, none of them the module's own formulas:
* the static closed form (each wheel carries half the weight);
* a steady turn's closed form (textbook load transfer: every mass's centripetal force at its
  height over the ground plus the wheels' gyroscopic moment);
* a world-frame Newton-Euler computation written here: positions, rotation matrices and
  angular momenta of the three bodies along a trajectory of the analytic plant,
  differentiated numerically, and the ground forces solved from the whole system's force
  and moment balances (the motor torques, internal, do not enter: the per-wheel
  longitudinal forces come from the yaw balance, not from the wheels' spin equations);
* MuJoCo's contact forces on the same manoeuvre (tests/test_mujoco_contact.py).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from wipservo.dynamics import contact
from wipservo.dynamics.integrate import wip_rk4_step
from wipservo.params import WIPParams


def _rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _ry(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _bodies(p: WIPParams, s: np.ndarray) -> list[tuple[float, np.ndarray, np.ndarray, np.ndarray]]:
    """(mass, CoM position, rotation, central inertia in its own frame) of body and wheels."""
    x, y, psi, rho, _, _, _, thl, thr = s
    axle = np.array([x, y, p.wheel_radius])
    rz = _rz(psi)
    rb = rz @ _ry(rho)
    out = [(p.body_mass, axle + rb @ np.array([0.0, 0.0, p.com_height]), rb,
            np.diag([p.inertia_roll, p.inertia_pitch, p.inertia_yaw]))]
    iw = np.diag([p.wheel_inertia_diameter, p.wheel_inertia_axle, p.wheel_inertia_diameter])
    for side, th in ((1.0, thl), (-1.0, thr)):
        out.append((p.wheel_mass, axle + rz @ np.array([0.0, side * p.track_width / 2, 0.0]),
                    rz @ _ry(th), iw))
    return out


def newton_euler_reference(p: WIPParams, s: np.ndarray, u: tuple[float, float],
                           h: float = 1e-4) -> dict[str, float]:
    """Ground forces at state ``s`` solved from world-frame Newton-Euler along the plant's
    own trajectory (states at t - 2h .. t + 2h by RK4 with ``u`` held)."""
    pa = p.as_array()
    traj = {0: np.asarray(s, dtype=float)}
    for k in (1, 2):
        traj[k] = wip_rk4_step(pa, traj[k - 1], u[0], u[1], h)
        traj[-k] = wip_rk4_step(pa, traj[-k + 1], u[0], u[1], -h)
    bodies = {k: _bodies(p, traj[k]) for k in traj}
    g = np.array([0.0, 0.0, -p.gravity])
    axle = np.array([s[0], s[1], p.wheel_radius])
    force = np.zeros(3)
    moment = np.zeros(3)

    def omega_world(k: int, i: int) -> np.ndarray:
        rdot = (bodies[k + 1][i][2] - bodies[k - 1][i][2]) / (2 * h)
        w = rdot @ bodies[k][i][2].T
        return np.array([w[2, 1], w[0, 2], w[1, 0]])

    def momentum(k: int, i: int) -> np.ndarray:
        rot, inertia = bodies[k][i][2], bodies[k][i][3]
        return rot @ inertia @ rot.T @ omega_world(k, i)

    for i in range(3):
        m, r0 = bodies[0][i][0], bodies[0][i][1]
        acc = (bodies[1][i][1] - 2 * r0 + bodies[-1][i][1]) / h**2
        hdot = (momentum(1, i) - momentum(-1, i)) / (2 * h)
        # ground force + gravity = m a;  ground moment + gravity moment = dH/dt + r x m a
        force += m * acc - m * g
        moment += hdot + np.cross(r0 - axle, m * acc) - np.cross(r0 - axle, m * g)
    # ground viscous torque on the wheels (-b_g theta_i' about the axle) is external too
    e1, e2, e3 = _rz(s[2]).T
    for idx in (7, 8):
        thd = (traj[1][idx] - traj[-1][idx]) / (2 * h)
        moment -= -p.ground_damping * thd * e2
    R, W = p.wheel_radius, p.track_width
    n_sum, f_y, fx_sum = force @ e3, force @ e2, force @ e1
    n_diff = 2.0 * (moment @ e1 - R * f_y) / W
    fx_diff = 2.0 * (moment @ e3) / W  # fx_r - fx_l
    n_l, n_r = 0.5 * (n_sum + n_diff), 0.5 * (n_sum - n_diff)
    return {"n_l": n_l, "n_r": n_r, "fx_l": 0.5 * (fx_sum - fx_diff),
            "fx_r": 0.5 * (fx_sum + fx_diff), "fy": f_y}


def test_static_closed_form() -> None:
    p = WIPParams()
    f = contact.contact_forces_state(p.as_array(), np.zeros(9), 0.0, 0.0)
    half = (p.body_mass + 2 * p.wheel_mass) * p.gravity / 2
    assert f["n_l"] == pytest.approx(half, rel=1e-12)
    assert f["n_r"] == pytest.approx(half, rel=1e-12)
    assert f["ratio_l"] == 0.0 and f["ratio_r"] == 0.0


@pytest.mark.parametrize("rho", [0.0, 0.15])
def test_steady_turn_closed_form(rho: float) -> None:
    """Constant v, omega, pitch held (xi_dot = 0, rho' = 0): the load moves to the outer
    wheel by sum_k m_k (v omega) h_k + 2 J_w (v / R) omega over W; the lateral force is the
    total centripetal force."""
    p = WIPParams()
    v, om = 1.5, 0.8
    m_tot = p.body_mass + 2 * p.wheel_mass
    R, L = p.wheel_radius, p.com_height
    heights = p.body_mass * (R + L * math.cos(rho)) + 2 * p.wheel_mass * R
    transfer = (v * om * heights + 2 * p.wheel_inertia_axle * (v / R) * om) / p.track_width
    n_l, n_r, fx_l, fx_r, fy_l, fy_r = contact.contact_forces(
        p.as_array(), rho, v, om, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert n_l == pytest.approx(m_tot * p.gravity / 2 - transfer, rel=1e-12)
    assert n_r == pytest.approx(m_tot * p.gravity / 2 + transfer, rel=1e-12)
    assert fy_l + fy_r == pytest.approx(m_tot * v * om, rel=1e-12)
    assert fy_l / n_l == pytest.approx(fy_r / n_r, rel=1e-12)
    assert fx_l == 0.0 and fx_r == 0.0  # no torque, no damping, no wheel acceleration


@pytest.mark.parametrize("case", [
    (np.array([0.3, -0.2, 0.7, 0.2, 1.2, 0.8, -0.5, 1.0, 2.0]), (7.0, -3.0)),
    (np.array([0.0, 0.0, -2.0, -0.35, -0.6, -1.7, 1.4, 0.0, 0.0]), (-15.0, 15.0)),
    (np.zeros(9), (-15.0, 15.0)),
])
def test_against_world_frame_newton_euler(case) -> None:
    """All forces match the independent world-frame computation (to 1e-4 N: its finite
    differences, which converge as h^2: 1e-5 N at h = 1e-4 s), with motor and ground
    damping on, xi_dot from the dynamics."""
    s, u = case
    p = WIPParams(motor_damping=0.3, ground_damping=0.2)
    ref = newton_euler_reference(p, s, u)
    got = contact.contact_forces_state(p.as_array(), s, *u)
    for k in ("n_l", "n_r", "fx_l", "fx_r"):
        assert got[k] == pytest.approx(ref[k], abs=1e-4), k
    assert got["fy_l"] + got["fy_r"] == pytest.approx(ref["fy"], abs=1e-4)


def test_friction_ratio_and_check_codes() -> None:
    p = WIPParams()
    pa = p.as_array()
    s = np.zeros(9)
    xd = contact.xi_dot_exact(pa, s, 20.0, 20.0)
    f = contact.contact_forces_state(pa, s, 20.0, 20.0, xd)
    assert f["ratio_l"] == pytest.approx(abs(f["fx_l"]) / f["n_l"], rel=1e-12)
    # straight acceleration: both wheels push the same (a small friction demand)
    assert f["ratio_l"] == pytest.approx(f["ratio_r"], rel=1e-12)
    assert 0.01 < f["ratio_l"] < 0.5
    args = (pa, 0.0, 0.0, 0.0, 0.0, 20.0, 20.0, *xd)
    assert contact.contact_check(*args, 0.0)[0] == contact.CONTACT_OK  # no slip check
    assert contact.contact_check(*args, 1.0)[0] == contact.CONTACT_OK
    assert contact.contact_check(*args, 0.5 * f["ratio_l"])[0] == contact.CONTACT_SLIP_LEFT
    # a hard left turn at speed lifts the left (inner) wheel
    code, n_l, n_r, q_l, _ = contact.contact_check(pa, 0.0, 3.0, 3.0, 0.0, 0.0, 0.0, 0.0,
                                                   0.0, 0.0, 1.0)
    assert code == contact.CONTACT_LIFT_LEFT and n_l < 0.0 < n_r and q_l == math.inf
    code = contact.contact_check(pa, 0.0, 3.0, -3.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)[0]
    assert code == contact.CONTACT_LIFT_RIGHT


@pytest.mark.parametrize("mu", [0.0, math.inf])
def test_lift_only_check_decides_as_the_full_forces(mu) -> None:
    """Without a slip check the normal forces alone are computed: over states that keep
    both wheels down and that lift either one, the code and the normal forces are those of
    :func:`contact_forces` (bit for bit), the ratios NaN only while both wheels press."""
    pa = WIPParams().as_array()
    rng = np.random.default_rng(3)
    seen = set()
    for _ in range(400):
        rho, rhodot, tl, tr = rng.uniform(-0.3, 0.3), rng.normal(0, 1), *rng.normal(0, 10, 2)
        v, omega = rng.uniform(-3, 3), rng.uniform(-4, 4)
        xd = tuple(rng.normal(0, 3, 3))
        n_l, n_r, *_ = contact.contact_forces(pa, rho, v, omega, rhodot, tl, tr, *xd)
        code, got_l, got_r, q_l, q_r = contact.contact_check(pa, rho, v, omega, rhodot, tl,
                                                            tr, *xd, mu)
        want = (contact.CONTACT_LIFT_LEFT if n_l < 0.0 else
                contact.CONTACT_LIFT_RIGHT if n_r < 0.0 else contact.CONTACT_OK)
        assert (code, got_l, got_r) == (want, n_l, n_r)
        assert math.isnan(q_l) == (code == contact.CONTACT_OK)
        seen.add(code)
    assert seen == {contact.CONTACT_OK, contact.CONTACT_LIFT_LEFT, contact.CONTACT_LIFT_RIGHT}


def test_numba_compiles_the_same_bits() -> None:
    numba = pytest.importorskip("numba")
    from numba.extending import register_jitable

    import wipservo.sim._jit  # noqa: F401 - registers sincos

    register_jitable(contact.contact_forces)
    register_jitable(contact.friction_ratios)
    check = numba.njit(contact.contact_check)
    pa = WIPParams(motor_damping=0.3).as_array()
    args = (pa, 0.2, 1.2, 0.8, -0.5, 7.0, -3.0, 0.4, -1.1, 2.5, 0.6)
    assert check(*args) == contact.contact_check(*args)
