"""Checks of the WIP dynamics (equations.md 1.3-1.9) against independent references.

References used: the Kane's-method model of ``_kane_model.py`` (sympy.physics.mechanics,
nonholonomic rolling constraints), conservation laws (energy, power balance), central
finite differences, the closed forms and printed numbers of equations.md 1.8 computed here
from the raw parameter fields, the exact circle of the unicycle, and reflection symmetries.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from _kane_model import KaneModel, kane_model, param_vector
from wipservo import WIPParams
from wipservo.dynamics import (
    applied_power,
    dissipated_power,
    energy,
    eom_q,
    linearize,
    planar_rates,
    torque_free_row,
    unicycle_step,
    wip_rk4_step,
    xi_accel,
)
from wipservo.dynamics.integrate import wip_rk4_inplace

DAMPING = {"ground_damping": 0.7, "motor_damping": 0.35}


def own_params() -> WIPParams:
    """A third, deliberately lopsided set: small robot, beta != 1, both dampings on."""
    return WIPParams(
        body_mass=12.3, wheel_mass=1.7, com_height=0.41, wheel_radius=0.09, track_width=0.33,
        inertia_roll=0.9, inertia_pitch=0.55, inertia_yaw=0.21, wheel_inertia_axle=0.006,
        wheel_inertia_diameter=0.004, gravity=9.7, motor_gain=1.3, ground_damping=0.4,
        motor_damping=0.25, body_height=0.9,
    )


PARAM_SETS = {
    "segway_rmp200": WIPParams.segway_rmp200(),
    "pathak": WIPParams.pathak(),
    "segway_damped": WIPParams.segway_rmp200().replace(**DAMPING),
    "pathak_damped": WIPParams.pathak().replace(**DAMPING),
    "own": own_params(),
}


def wheel_to_xi(p: WIPParams, dl: float, dr: float) -> tuple[float, float]:
    """(v, omega) from wheel rates, written out here from equations.md 0."""
    return p.wheel_radius * (dl + dr) / 2.0, p.wheel_radius * (dr - dl) / p.track_width


def xi_to_wheel_acc(p: WIPParams, vdot: float, wdot: float) -> tuple[float, float]:
    """Wheel accelerations (theta_lw'', theta_rw'') from (v', omega')."""
    R, W = p.wheel_radius, p.track_width
    return (vdot - 0.5 * W * wdot) / R, (vdot + 0.5 * W * wdot) / R


def rel_err(a: np.ndarray, b: np.ndarray) -> float:
    """max|a - b| / max|b| (norm-wise relative error)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


@pytest.fixture(scope="module")
def kane() -> KaneModel:
    return kane_model()


# ---------------------------------------------------------------------- Kane's method
def _random_full_state(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    q = np.array([rng.uniform(-20, 20), rng.uniform(-20, 20), rng.uniform(-np.pi, np.pi),
                  rng.uniform(-np.pi, np.pi), rng.uniform(-50, 50), rng.uniform(-50, 50)])
    u_ind = rng.uniform(-6.0, 6.0, 3)  # rho', theta_lw', theta_rw'
    return q, u_ind


@pytest.mark.parametrize("name", list(PARAM_SETS))
@pytest.mark.parametrize("with_torque", [False, True])
def test_xi_accel_matches_kane(kane: KaneModel, name: str, with_torque: bool) -> None:
    """xi_accel = Kane's-method accelerations to 1e-10 at 100 random states."""
    p = PARAM_SETS[name]
    pa, par = p.as_array(), param_vector(p)
    rng = np.random.default_rng(2024 + 7 * with_torque)
    worst = 0.0
    for _ in range(100):
        q, u_ind = _random_full_state(rng)
        tau = tuple(rng.uniform(-80, 80, 2)) if with_torque else (0.0, 0.0)
        u = kane.full_speeds(q, u_ind, par)
        psi = q[2]
        v = u[0] * math.cos(psi) + u[1] * math.sin(psi)
        lateral = -u[0] * math.sin(psi) + u[1] * math.cos(psi)
        assert abs(lateral) < 1e-12 * (1 + abs(v))
        omega, rhodot = u[2], u[3]
        ref = kane.accelerations(q, u_ind, par, tau)
        got = xi_accel(pa, q[3], v, omega, rhodot, tau[0], tau[1])
        worst = max(worst, rel_err(got, ref))
    assert worst < 1e-10, f"{name}: max rel err {worst:.3e}"


@pytest.mark.parametrize("name", ["segway_rmp200", "pathak", "own"])
def test_energy_matches_kane_bodies(kane: KaneModel, name: str) -> None:
    """energy() = sum of rigid-body kinetic energies + V (axle height constant M_b g R off)."""
    p = PARAM_SETS[name]
    pa, par = p.as_array(), param_vector(p)
    rng = np.random.default_rng(5)
    for _ in range(50):
        q, u_ind = _random_full_state(rng)
        u = kane.full_speeds(q, u_ind, par)
        v = u[0] * math.cos(q[2]) + u[1] * math.sin(q[2])
        ref = float(kane.energy(q, u, par)) - p.body_mass * p.gravity * p.wheel_radius
        got = energy(pa, q[3], v, u[2], u[3])
        assert abs(got - ref) <= 1e-12 * max(abs(ref), 1.0)


@pytest.mark.parametrize("name", ["segway_damped", "pathak_damped", "own"])
def test_torque_free_row_vanishes_on_kane_accelerations(kane: KaneModel, name: str) -> None:
    """h21 v' + h22 rho'' + c_u + g_u = 0 with Kane's (and xi_accel's) accelerations."""
    p = PARAM_SETS[name]
    pa, par = p.as_array(), param_vector(p)
    rng = np.random.default_rng(77)
    for _ in range(50):
        q, u_ind = _random_full_state(rng)
        tau = tuple(rng.uniform(-80, 80, 2))
        u = kane.full_speeds(q, u_ind, par)
        v = u[0] * math.cos(q[2]) + u[1] * math.sin(q[2])
        h21, h22, c_u, g_u = torque_free_row(pa, q[3], v, u[2], u[3])
        for vdot, _, rhoddot in (kane.accelerations(q, u_ind, par, tau),
                                 xi_accel(pa, q[3], v, u[2], u[3], *tau)):
            terms = np.array([h21 * vdot, h22 * rhoddot, c_u, g_u])
            assert abs(terms.sum()) <= 1e-12 * np.max(np.abs(terms))


# ---------------------------------------------------------------------- conservation
def _start_state(p: WIPParams, rho0: float, dl: float, dr: float, rhodot: float) -> np.ndarray:
    v, omega = wheel_to_xi(p, dl, dr)
    return np.array([0.0, 0.0, 0.0, rho0, v, omega, rhodot, 0.0, 0.0])


@pytest.mark.parametrize("name", ["segway_rmp200", "pathak"])
def test_energy_conserved_rk4(name: str) -> None:
    """Zero torque and damping, falling and spinning start (equations.md 1.9), 10 s at 1 ms.

    The body falls through and turns over several times (rho reaches about 6 rad), so
    this exercises the full nonlinear model. Measured drift: 2.8e-9 (segway), 4.1e-10
    (pathak), relative to E0 with V = M_b g L cos(rho).
    """
    p = PARAM_SETS[name]
    assert p.ground_damping == 0.0 and p.motor_damping == 0.0
    pa = p.as_array()
    s = _start_state(p, 0.3, 2.0, -1.0, 0.5)
    e0 = energy(pa, s[3], s[4], s[5], s[6])
    work = np.empty((5, s.size))
    dt, drift, rho_max = 1e-3, 0.0, 0.0
    for k in range(10_000):
        wip_rk4_inplace(pa, s, 0.0, 0.0, dt, work)
        if k % 10 == 9:
            e = energy(pa, s[3], s[4], s[5], s[6])
            drift = max(drift, abs(e - e0) / abs(e0))
            rho_max = max(rho_max, abs(s[3]))
    assert rho_max > 3.0  # it really did fall over: large-angle motion was tested
    assert drift < 1e-8, f"energy drift {drift:.3e}"
    # the wrapper step agrees with the in-place step
    s0 = _start_state(p, 0.3, 2.0, -1.0, 0.5)
    s1 = s0.copy()
    wip_rk4_inplace(pa, s1, 0.0, 0.0, dt, work)
    np.testing.assert_array_equal(wip_rk4_step(pa, s0, 0.0, 0.0, dt), s1)


def _motor_power(p: WIPParams, v: float, omega: float, rhodot: float, tl: float,
                 tr: float) -> tuple[float, float]:
    """Applied and dissipated power from the loads of equations.md 0 and 1.7, written here."""
    R, W, beta = p.wheel_radius, p.track_width, p.motor_gain
    dl, dr = (v - W * omega / 2) / R, (v + W * omega / 2) / R
    phil, phir = dl - rhodot, dr - rhodot  # motor angle rates
    app = beta * (tl * phil + tr * phir)
    diss = p.motor_damping * (phil**2 + phir**2) + p.ground_damping * (dl**2 + dr**2)
    return app, diss


@pytest.mark.parametrize("name", ["segway_damped", "own"])
def test_power_balance(name: str) -> None:
    """E(t) - E(0) = integral of applied - dissipated power, varying torques, damping on.

    RK4 at 0.1 ms with the torque held over pairs of steps; Simpson's rule over each pair.
    """
    p = PARAM_SETS[name]
    pa = p.as_array()
    s = _start_state(p, 0.1, 1.0, 3.0, -0.4)
    dt, n_pairs = 1e-4, 5000  # 1 s
    work = np.empty((5, s.size))
    e0 = energy(pa, s[3], s[4], s[5], s[6])
    integral, worst, de_max = 0.0, 0.0, 0.0
    for j in range(n_pairs):
        t = 2 * j * dt
        tl, tr = 30.0 * math.sin(3.0 * t), -20.0 + 25.0 * math.cos(5.0 * t)
        pw = []
        for k in range(3):
            if k:
                wip_rk4_inplace(pa, s, tl, tr, dt, work)
            app, diss = _motor_power(p, s[4], s[5], s[6], tl, tr)
            assert math.isclose(applied_power(pa, s[4], s[5], s[6], tl, tr), app,
                                rel_tol=1e-12, abs_tol=1e-12)
            assert math.isclose(dissipated_power(pa, s[4], s[5], s[6]), diss,
                                rel_tol=1e-12, abs_tol=1e-12)
            pw.append(app - diss)
        integral += dt / 3.0 * (pw[0] + 4.0 * pw[1] + pw[2])
        de = energy(pa, s[3], s[4], s[5], s[6]) - e0
        worst = max(worst, abs(de - integral))
        de_max = max(de_max, abs(de))
    assert de_max > 1.0  # the torques did real work
    assert worst / de_max < 1e-5, f"power balance rel err {worst / de_max:.3e}"


# ---------------------------------------------------------------------- q-form
def _random_xi_state(rng: np.random.Generator) -> tuple[float, float, float, float]:
    return (rng.uniform(-np.pi, np.pi), rng.uniform(-3, 3), rng.uniform(-3, 3),
            rng.uniform(-4, 4))


@pytest.mark.parametrize("name", ["segway_damped", "pathak_damped", "own"])
def test_xi_form_and_eom_q_agree(name: str) -> None:
    """H q'' + C + G = Q u with q'' from xi_accel (damping on), to 1e-12."""
    p = PARAM_SETS[name]
    pa = p.as_array()
    rng = np.random.default_rng(11)
    for _ in range(100):
        rho, v, omega, rhodot = _random_xi_state(rng)
        tau = rng.uniform(-80, 80, 2)
        R, W = p.wheel_radius, p.track_width
        qdot = np.array([(v - W * omega / 2) / R, (v + W * omega / 2) / R, rhodot])
        q = np.array([rng.uniform(-9, 9), rng.uniform(-9, 9), rho])
        vdot, wdot, rhoddot = xi_accel(pa, rho, v, omega, rhodot, tau[0], tau[1])
        qdd = np.array([*xi_to_wheel_acc(p, vdot, wdot), rhoddot])
        H, C, G, Q = eom_q(p, q, qdot)
        lhs_terms = np.concatenate([H @ qdd, C, G, Q @ tau])
        residual = H @ qdd + C + G - Q @ tau
        assert np.max(np.abs(residual)) <= 1e-12 * np.max(np.abs(lhs_terms))


@pytest.mark.parametrize("name", list(PARAM_SETS))
def test_eom_q_mass_matrix_spd(name: str) -> None:
    p = PARAM_SETS[name]
    rng = np.random.default_rng(3)
    for _ in range(100):
        q = np.array([rng.uniform(-9, 9), rng.uniform(-9, 9), rng.uniform(-np.pi, np.pi)])
        H = eom_q(p, q, rng.uniform(-5, 5, 3))[0]
        assert np.max(np.abs(H - H.T)) <= 1e-14 * np.max(np.abs(H))
        assert np.min(np.linalg.eigvalsh(H)) > 0.0
        np.linalg.cholesky(H)


@pytest.mark.parametrize("name", ["segway_damped", "pathak_damped", "own"])
def test_torque_free_row_on_xi_accel(name: str) -> None:
    """The unactuated row holds at random states and torques (ground + motor damping on)."""
    p = PARAM_SETS[name]
    pa = p.as_array()
    rng = np.random.default_rng(99)
    for _ in range(200):
        rho, v, omega, rhodot = _random_xi_state(rng)
        tau = rng.uniform(-80, 80, 2)
        vdot, _, rhoddot = xi_accel(pa, rho, v, omega, rhodot, tau[0], tau[1])
        h21, h22, c_u, g_u = torque_free_row(pa, rho, v, omega, rhodot)
        terms = np.array([h21 * vdot, h22 * rhoddot, c_u, g_u])
        assert abs(terms.sum()) <= 1e-12 * np.max(np.abs(terms))
    # and it does not hold for a wrong acceleration (the check can fail)
    rho, v, omega, rhodot = 0.4, 1.0, 0.5, 0.2
    vdot, _, rhoddot = xi_accel(pa, rho, v, omega, rhodot, 5.0, 5.0)
    h21, h22, c_u, g_u = torque_free_row(pa, rho, v, omega, rhodot)
    assert abs(h21 * (vdot + 1e-3) + h22 * rhoddot + c_u + g_u) > 1e-6


# ---------------------------------------------------------------------- linearization
def _nonlinear_f(p: WIPParams, X: np.ndarray, u: np.ndarray) -> np.ndarray:
    """X' for X = [th_r, dth_r, th_l, dth_l, rho, drho], u = [tau_r, tau_l], via xi_accel."""
    pa = p.as_array()
    v, omega = wheel_to_xi(p, X[3], X[1])
    vdot, wdot, rhoddot = xi_accel(pa, X[4], v, omega, X[5], u[1], u[0])
    ddl, ddr = xi_to_wheel_acc(p, vdot, wdot)
    return np.array([X[1], ddr, X[3], ddl, X[5], rhoddot])


def _fd_jacobians(p: WIPParams, h: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    X0, u0 = np.zeros(6), np.zeros(2)
    A = np.zeros((6, 6))
    B = np.zeros((6, 2))
    for j in range(6):
        e = np.zeros(6)
        e[j] = h
        A[:, j] = (_nonlinear_f(p, X0 + e, u0) - _nonlinear_f(p, X0 - e, u0)) / (2 * h)
    for j in range(2):
        e = np.zeros(2)
        e[j] = h
        B[:, j] = (_nonlinear_f(p, X0, u0 + e) - _nonlinear_f(p, X0, u0 - e)) / (2 * h)
    return A, B


@pytest.mark.parametrize("name", list(PARAM_SETS))
def test_linearize_matches_finite_differences(name: str) -> None:
    p = PARAM_SETS[name]
    A, B = linearize(p)
    Afd, Bfd = _fd_jacobians(p)
    assert np.max(np.abs(A - Afd)) <= 1e-6 * np.max(np.abs(Afd))
    assert np.max(np.abs(B - Bfd)) <= 1e-6 * np.max(np.abs(Bfd))
    damped = p.ground_damping > 0 or p.motor_damping > 0
    # damping shows up in the velocity columns exactly when it is on
    assert (np.max(np.abs(Afd[np.ix_([1, 3, 5], [1, 3, 5])])) > 1e-3) == damped


@pytest.mark.parametrize("name", ["segway_rmp200", "pathak", "own"])
def test_pitch_pole(name: str) -> None:
    """Largest real eigenvalue of A (no damping) = sqrt(m_x M_b g L / D), from raw fields."""
    p = PARAM_SETS[name].replace(ground_damping=0.0, motor_damping=0.0)
    mb, mw, L, R, jw = (p.body_mass, p.wheel_mass, p.com_height, p.wheel_radius,
                        p.wheel_inertia_axle)
    mx = mb + 2 * mw + 2 * jw / R**2
    ip = p.inertia_pitch + mb * L**2
    D = mx * ip - (mb * L) ** 2
    pole = math.sqrt(mx * mb * p.gravity * L / D)
    eig = np.linalg.eigvals(linearize(p)[0])
    assert math.isclose(float(np.max(eig.real)), pole, rel_tol=1e-9)
    assert math.isclose(p.pitch_pole, pole, rel_tol=1e-12)


def test_linear_coefficients_printed_numbers() -> None:
    """a1..b3 and derived constants of the default preset, to the digits of equations.md 1.8."""
    p = WIPParams.segway_rmp200()
    k = p.linear_coefficients()
    assert round(k["a1"], 2) == -54.63
    assert round(k["a2"], 2) == 51.90
    assert round(k["b1"], 4) == 1.0937
    assert round(k["b2"], 4) == 0.2243
    assert round(k["b3"], 4) == -0.4524
    assert round(p.pitch_pole, 2) == 7.20
    assert round(p.m_x, 6) == 95.0
    assert round(p.I_p, 6) == 10.6
    assert round(p.D) == 431
    assert round(p.I_psi0, 3) == 2.966
    A, B = linearize(p)
    assert round(A[1, 4], 2) == round(A[3, 4], 2) == -54.63
    assert round(A[5, 4], 2) == 51.90
    assert round(B[1, 0], 4) == round(B[3, 1], 4) == 1.0937
    assert round(B[1, 1], 4) == round(B[3, 0], 4) == 0.2243
    assert round(B[5, 0], 4) == round(B[5, 1], 4) == -0.4524


# ---------------------------------------------------------------------- kinematics
def test_constant_wheel_speeds_drive_a_circle() -> None:
    """R_circ = (W/2)(r + l)/(r - l): unicycle_step, integrated planar_rates, full WIP."""
    from scipy.integrate import solve_ivp

    p = WIPParams.segway_rmp200()
    R, W = p.wheel_radius, p.track_width
    dl, dr = 1.5, 4.0
    r_circ = (W / 2) * (dr + dl) / (dr - dl)
    v, omega = wheel_to_xi(p, dl, dr)
    x0, y0, psi0 = 1.0, -2.0, 0.7
    cx, cy = x0 - r_circ * math.sin(psi0), y0 + r_circ * math.cos(psi0)

    sol = solve_ivp(lambda t, z: planar_rates(z[2], v, omega), (0.0, 6.0), [x0, y0, psi0],
                    rtol=1e-12, atol=1e-12, dense_output=True)
    for t in np.linspace(0.0, 6.0, 25):
        xi, yi, psii = sol.sol(t)
        xu, yu, psiu = unicycle_step(x0, y0, psi0, v, omega, t)
        assert abs(xu - xi) < 1e-9 and abs(yu - yi) < 1e-9 and abs(psiu - psii) < 1e-9
        assert abs(math.hypot(xu - cx, yu - cy) - r_circ) < 1e-12
        # velocity along the heading, none sideways
        xd, yd, _ = planar_rates(psiu, v, omega)
        assert abs(-xd * math.sin(psiu) + yd * math.cos(psiu)) < 1e-14
        assert math.isclose(xd * math.cos(psiu) + yd * math.sin(psiu), v, rel_tol=1e-14)

    # the full WIP held upright (rho = rho' = 0, zero torque, no friction) is in
    # equilibrium and drives the same circle
    pa = p.as_array()
    s = np.array([x0, y0, psi0, 0.0, v, omega, 0.0, 0.0, 0.0])
    work = np.empty((5, 9))
    dt = 1e-3
    for _ in range(4000):
        wip_rk4_inplace(pa, s, 0.0, 0.0, dt, work)
    t = 4000 * dt
    assert s[3] == 0.0 and s[6] == 0.0
    assert math.isclose(s[4], v, rel_tol=1e-14) and math.isclose(s[5], omega, rel_tol=1e-14)
    assert abs(math.hypot(s[0] - cx, s[1] - cy) - r_circ) < 1e-9
    assert math.isclose(s[7], dl * t, rel_tol=1e-12)
    assert math.isclose(s[8], dr * t, rel_tol=1e-12)
    assert abs(s[2] - (psi0 + R * (dr - dl) / W * t)) < 1e-12


def test_straight_line_when_wheels_equal() -> None:
    x, y, psi = unicycle_step(0.5, 0.5, 0.3, 2.0, 0.0, 1.5)
    assert math.isclose(x, 0.5 + 3.0 * math.cos(0.3), rel_tol=1e-14)
    assert math.isclose(y, 0.5 + 3.0 * math.sin(0.3), rel_tol=1e-14)
    assert psi == 0.3


# ---------------------------------------------------------------------- symmetries
@pytest.mark.parametrize("name", ["segway_damped", "own"])
def test_symmetries(name: str) -> None:
    """Left/right mirror, fore/aft mirror and turning around, with damping on."""
    p = PARAM_SETS[name]
    pa = p.as_array()
    rng = np.random.default_rng(8)
    for _ in range(100):
        rho, v, omega, rhodot = _random_xi_state(rng)
        tl, tr = rng.uniform(-80, 80, 2)
        vd, wd, rd = xi_accel(pa, rho, v, omega, rhodot, tl, tr)
        scale = max(abs(vd), abs(wd), abs(rd))
        tol = 1e-13 * scale

        # mirror in the x_b-z plane: left <-> right, omega negated
        vd2, wd2, rd2 = xi_accel(pa, rho, v, -omega, rhodot, tr, tl)
        assert abs(vd2 - vd) <= tol and abs(wd2 + wd) <= tol and abs(rd2 - rd) <= tol

        # mirror in the y_b-z plane: v, rho, rho', omega, torques negated
        vd3, wd3, rd3 = xi_accel(pa, -rho, -v, -omega, -rhodot, -tl, -tr)
        assert abs(vd3 + vd) <= tol and abs(wd3 + wd) <= tol and abs(rd3 + rd) <= tol

        # turning the robot around (rotation by pi about z): v, rho, rho' negated, the
        # wheels swap and each torque (about the new y_b = -y_b) changes sign
        vd4, wd4, rd4 = xi_accel(pa, -rho, -v, omega, -rhodot, -tr, -tl)
        assert abs(vd4 + vd) <= tol and abs(wd4 - wd) <= tol and abs(rd4 + rd) <= tol

    # at omega = 0 (the brief's statement): negating v, rho, rho', torques negates v', rho''
    vd, _, rd = xi_accel(pa, 0.3, 1.2, 0.0, -0.5, 7.0, 2.0)
    vd5, _, rd5 = xi_accel(pa, -0.3, -1.2, 0.0, 0.5, -7.0, -2.0)
    assert math.isclose(vd5, -vd, rel_tol=1e-14) and math.isclose(rd5, -rd, rel_tol=1e-14)
