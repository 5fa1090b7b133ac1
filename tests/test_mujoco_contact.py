"""The rigid model's contact forces against MuJoCo, and MuJoCo's lift / slip diagnostics
(issue 18 item 5).

Manoeuvre: from upright at v0 = 1 m/s, wheel torques -15 / +15 N m (a tightening left
turn). The rigid model's inner (left) wheel load reaches zero at 0.448 s.
"""

from __future__ import annotations

import numpy as np
import pytest

from wipservo.dynamics import contact
from wipservo.dynamics.integrate import wip_rk4_step
from wipservo.params import WIPParams

# the package module first: it picks MuJoCo's offscreen GL backend (egl / osmesa) before
# mujoco is imported (mujoco fixes its backend at import; glfw would abort a later render
# in this process without a display)
from wipservo.plants.mujoco import GroundSpec, MuJoCoPlant  # noqa: E402

mujoco = pytest.importorskip("mujoco")

P = WIPParams()
U = np.array([-15.0, 15.0])
DT = 1e-3


def _start(v0: float = 1.0, omega0: float = 0.0) -> np.ndarray:
    s = np.zeros(9)
    s[4], s[5] = v0, omega0
    return s


def _mujoco_run(friction: float, u: np.ndarray, s0: np.ndarray, t_end: float,
                record: bool = False):
    plant = MuJoCoPlant(P, ground=GroundSpec(friction=friction))
    s = s0.copy()
    rows = []
    for _ in range(int(round(t_end / DT))):
        prev = s.copy()
        plant.step(s, u, DT)
        if record:
            rows.append((prev, s.copy(), plant.normal_forces))
    return plant, rows


def _analytic_lift_time() -> tuple[float, float]:
    pa = P.as_array()
    s = _start()
    for k in range(1000):
        n_l, n_r = contact.normal_forces(pa, s[3], s[4], s[5], s[6],
                                         *contact.xi_dot_exact(pa, s, *U))
        assert n_r > 0.0
        if n_l < 0.0:
            return k * DT, n_r
        s = wip_rk4_step(pa, s, *U, DT)
    raise AssertionError("no lift in 1 s")


def test_normal_forces_match_mujoco_before_lift() -> None:
    """Per wheel within 3 N (0.7 % of a wheel's static load of 441 N) while the inner
    wheel unloads from 441 to 200 N (t <= 0.25 s), both on MuJoCo's own states (xi_dot by
    finite difference over the step) and on the analytic plant's trajectory. (Later
    MuJoCo's soft contact of the unloading wheel chatters: it touches and leaves the
    ground within milliseconds, its 10 ms mean still following the rigid model.)"""
    pa = P.as_array()
    _, rows = _mujoco_run(10.0, U, _start(), 0.25, record=True)
    s_an = _start()
    n_l_min = np.inf
    for prev, s, (mj_l, mj_r) in rows:
        xd = (s[4:7] - prev[4:7]) / DT
        mid = 0.5 * (prev + s)
        n_l, n_r = contact.normal_forces(pa, mid[3], mid[4], mid[5], mid[6], *xd)
        assert abs(n_l - mj_l) < 3.0 and abs(n_r - mj_r) < 3.0
        s_an = wip_rk4_step(pa, s_an, *U, DT)
        a_l, a_r = contact.normal_forces(pa, s_an[3], s_an[4], s_an[5], s_an[6],
                                         *contact.xi_dot_exact(pa, s_an, *U))
        assert abs(a_l - mj_l) < 3.0 and abs(a_r - mj_r) < 3.0
        n_l_min = min(n_l_min, n_l)
    assert n_l_min < 200.0  # the test saw the load transfer


@pytest.mark.parametrize("friction", [1.0, 3.0, 10.0])
def test_turn_lifts_inner_wheel_not_slip(friction: float) -> None:
    """The rigid model's inner wheel load crosses zero at 0.448 s; MuJoCo's inner wheel
    lifts within 0.04 s of it and is not reported as slip (before: 1.1 m/s of "slip")."""
    t_lift, _ = _analytic_lift_time()
    assert 0.44 <= t_lift <= 0.46
    plant, _ = _mujoco_run(friction, U, _start(), 0.5)
    assert plant.lifted and plant.lift_wheel == "left"
    assert abs(plant.lift_time - t_lift) < 0.04
    assert plant.max_lift > 0.0
    assert not plant.slipped and plant.max_slip < plant.slip_tol


def test_low_friction_acceleration_slips_not_lifts() -> None:
    """8 N m on both wheels from rest needs a friction coefficient of 0.061 (rigid model):
    MuJoCo slips at mu = 0.05 and holds at mu = 0.08, neither lifts."""
    pa = P.as_array()
    u = np.array([8.0, 8.0])
    xd = contact.xi_dot_exact(pa, np.zeros(9), *u)
    assert contact.contact_check(pa, 0.0, 0.0, 0.0, 0.0, *u, *xd, 0.05)[0] == \
        contact.CONTACT_SLIP_LEFT
    assert contact.contact_check(pa, 0.0, 0.0, 0.0, 0.0, *u, *xd, 0.08)[0] == \
        contact.CONTACT_OK
    slipping, _ = _mujoco_run(0.05, u, np.zeros(9), 0.2)
    assert slipping.slipped and slipping.max_slip > 0.1 and not slipping.lifted
    holding, _ = _mujoco_run(0.08, u, np.zeros(9), 0.2)
    assert not holding.slipped and not holding.lifted


def test_plant_row_carries_lift_columns() -> None:
    from wipservo.experiments.physics import ROW_COLUMNS, plant_row

    plant, _ = _mujoco_run(1.0, U, _start(), 0.5)
    row = plant_row(plant)
    assert set(row) == set(ROW_COLUMNS)
    assert row["lifted"] is True and row["lift_wheel"] == "left"
    assert row["lift_time_s"] == pytest.approx(plant.lift_time)
    assert row["max_lift_m"] > 0.0 and row["slipped"] is False
    calm, _ = _mujoco_run(1.0, np.zeros(2), np.zeros(9), 0.01)
    row = plant_row(calm)
    assert row["lifted"] is False and row["lift_time_s"] is None and row["lift_wheel"] is None


@pytest.mark.parametrize("v0, omega0", [(1.0, 0.0), (0.0, 1.5), (0.8, -1.0)])
def test_initial_wheel_rates_match_analytic(v0: float, omega0: float) -> None:
    """Started moving (wheel rates from v0 and omega0, equations.md 0), MuJoCo follows the
    analytic plant over the first 50 ms without torque: speeds within 5e-3, wheel angles
    within 1e-3 rad, no slip."""
    pa = P.as_array()
    s0 = _start(v0, omega0)
    plant, rows = _mujoco_run(1.0, np.zeros(2), s0, 0.05, record=True)
    s_an = s0.copy()
    for _, s, _ in rows:
        s_an = wip_rk4_step(pa, s_an, 0.0, 0.0, DT)
        np.testing.assert_allclose(s[4:7], s_an[4:7], atol=5e-3)  # scrub: 0.1 %
        np.testing.assert_allclose(s[7:9], s_an[7:9], atol=1e-3)
    assert plant.max_slip < 1e-3 and not plant.lifted
