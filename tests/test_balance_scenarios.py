"""Scenarios ``balance`` / ``constant_velocity`` (Figs. 2, 3), claims C1-C6, the claim
record helpers, the rho comparison plot and the locked regions of attraction."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from wipservo.experiments.balance import (
    ROA_RECORDED,
    balance_claims,
    recovers,
    region_of_attraction,
    run_balance,
    run_constant_velocity,
    scenario_options,
    scenario_params,
    simulate_scenario,
)
from wipservo.experiments.claims import (
    Claim,
    claims_table_markdown,
    jsonable,
    status_all_any,
    status_count,
    status_primary_fallback,
    validate_claim_dict,
)
from wipservo.viz.time_series import plot_rho_comparison


def test_run_balance_writes_outputs(tmp_path):
    s = run_balance("both", out_dir=tmp_path)
    json.dumps(s)  # JSON-able
    assert s["scenario"] == "balance" and s["plants"] == ["lqr", "pfl"]
    assert s["status"] == "completed"
    assert (tmp_path / "fig2.png").stat().st_size > 10_000
    assert (tmp_path / "balance_lqr.npz").exists() and (tmp_path / "balance_pfl.npz").exists()
    assert json.loads((tmp_path / "balance.json").read_text())["scenario"] == "balance"
    pfl, lqr = s["results"]["pfl"]["metrics"], s["results"]["lqr"]["metrics"]
    # Fig. 2 shapes (equations.md 3.3 / 7, C1): PFL monotone without undershoot,
    # LQR undershoots to about -0.02 rad
    assert pfl["undershoot"] < 1e-6 and pfl["min_rho"] >= -1e-6
    assert lqr["undershoot"] == pytest.approx(0.020, abs=0.003)
    assert pfl["rho_at_1s"] == pytest.approx(0.1 * 6 * math.exp(-5), abs=3e-4)
    assert pfl["final_v"] > 0.1  # zero input: the velocity is not regulated
    for m in (pfl, lqr):
        assert m["max_abs_tau"] <= 100.0


def test_run_constant_velocity_single_plant_short(tmp_path):
    s = run_constant_velocity("pfl", out_dir=tmp_path, duration=6.0)
    assert s["plants"] == ["pfl"] and s["results"]["pfl"]["status"] == "completed"
    assert (tmp_path / "fig3.png").exists()
    m = s["results"]["pfl"]["metrics"]
    assert m["max_abs_rho"] == pytest.approx(0.048, abs=0.003)
    assert abs(m["omega_rel_error_last5"]) < 0.02


def test_bad_scenario_arguments():
    with pytest.raises(ValueError, match="plant"):
        run_balance("segway")
    with pytest.raises(ValueError, match="bogus"):
        run_balance("lqr", bogus=1)
    with pytest.raises(ValueError, match="lqr_weights"):
        run_balance("lqr", lqr_weights="heavy", duration=0.01)
    with pytest.raises(ValueError, match="k_rho"):
        run_constant_velocity("pfl", pfl_k_rho=5.0, duration=0.01)


def test_friction_and_unmodelled_friction_options():
    r = simulate_scenario("constant_velocity", "both", friction=True, duration=0.05)
    assert r["lqr"].meta["robot"]["ground_damping"] == 2.0
    r2 = simulate_scenario("constant_velocity", "pfl", friction=True, controller_friction=False,
                           duration=0.05)
    # the option named: friction in the plant, none in the controller's model
    assert r2["pfl"].meta["robot"]["ground_damping"] == 2.0
    assert r2["pfl"].meta["options"]["controller_friction"] is False
    plant_p, ctrl_p = scenario_params(scenario_options("constant_velocity", True,
                                                       {"controller_friction": False}))
    assert plant_p.ground_damping == 2.0 and ctrl_p.ground_damping == 0.0
    r1 = simulate_scenario("constant_velocity", "pfl", friction=True, duration=0.05)
    assert not np.array_equal(r1["pfl"].u, r2["pfl"].u)  # the controller model differs


@pytest.mark.parametrize("plant", ["lqr", "pfl"])
def test_region_of_attraction_locked(plant):
    """``region_of_attraction`` measured ROA_RECORDED (0.01 rad grid, 5 s, from rest).

    Lock it to +- one grid step without the full scan: the point one step below must
    recover and the point two steps above must not (the scan stops at the first failure).
    """
    roa = ROA_RECORDED[plant]
    # the LQR's recovery from 0.81 rad would lift a wheel (the rigid model's limit)
    assert roa == pytest.approx({"lqr": 0.80, "pfl": 1.19}[plant])
    assert recovers(plant, round(roa - 0.01, 2))
    assert not recovers(plant, round(roa + 0.02, 2))


def test_balance_claims_quick():
    claims = balance_claims(quick=True)
    assert [c["id"] for c in claims] == ["C1", "C2", "C3", "C4", "C5", "C6"]
    for c in claims:
        validate_claim_dict(c)
    json.dumps(claims)
    status = {c["id"]: c["status"] for c in claims}
    # regression lock of the computed statuses under the default design (see the
    # criteria in balance_claims); a change here is a change of behaviour, not a target
    assert status == {"C1": "reproduced", "C2": "reproduced", "C3": "partial",
                      "C4": "not_reproduced", "C5": "not_reproduced", "C6": "partial"}
    c3 = claims[2]["measured"]
    assert abs(c3["pfl"]["mean_rho_last5"]) < 1e-3 < c3["pfl_friction"]["mean_rho_last5"]
    table = claims_table_markdown(claims)
    assert table.count("\n") == 7 and "| C4 |" in table


def test_claim_helpers():
    assert status_all_any([True, True]) == "reproduced"
    assert status_all_any([True, False]) == "partial"
    assert status_all_any([False, False]) == "not_reproduced"
    assert status_primary_fallback(True, False) == "reproduced"
    assert status_primary_fallback(False, [False, True]) == "partial"
    assert status_primary_fallback(False, []) == "not_reproduced"
    assert status_count(0, 3) == "not_reproduced" and status_count(3, 3) == "reproduced"
    with pytest.raises(ValueError, match="status"):
        Claim("C0", "x", "y", {}, "maybe")
    d = Claim("C0", "x", "y", {"a": np.float64(np.nan), "b": np.arange(2)}, "partial").to_dict()
    assert d["measured"] == {"a": None, "b": [0, 1]}
    assert jsonable({"t": (np.int64(1), np.bool_(True))}) == {"t": [1, True]}
    with pytest.raises(ValueError, match="missing"):
        validate_claim_dict({"id": "C0"})


def test_plot_rho_comparison():
    res = simulate_scenario("balance", "both", duration=0.5)
    fig = plot_rho_comparison(res, "Fig. 2 test")
    (ax,) = fig.axes
    labels = [ln.get_label() for ln in ax.get_lines()]
    assert any("LQR" in s for s in labels) and any("PFL" in s for s in labels)
    assert "[s]" in ax.get_xlabel() and "[rad]" in ax.get_ylabel()
    assert ax.get_title() == "Fig. 2 test"


# ------------------------------------------------------------ claim criteria both ways
def test_criteria_c1_c2_on_constructed_inputs():
    from wipservo.experiments.balance import criterion_c1, criterion_c2

    good = {"rho_rms_1_T": 1e-4, "min_rho": 0.0}
    lqr = {"rho_rms_1_T": 1e-3, "min_rho": -0.02}
    assert criterion_c1(good, lqr)[0] == "reproduced"
    assert criterion_c1({**good, "min_rho": -0.01}, lqr)[0] == "partial"
    assert criterion_c1({"rho_rms_1_T": 2e-3, "min_rho": -0.01}, lqr)[0] == "not_reproduced"
    smooth = {"max_abs_rhodot": 0.1, "rho_total_variation": 0.1}
    rough = {"max_abs_rhodot": 1.0, "rho_total_variation": 0.3}
    assert criterion_c2(smooth, rough)[0] == "reproduced"
    assert criterion_c2({**smooth, "rho_total_variation": 0.5}, rough)[0] == "partial"
    assert criterion_c2(rough, smooth)[0] == "not_reproduced"


def test_criteria_c3_c4_on_constructed_inputs():
    from wipservo.experiments.balance import criterion_c3, criterion_c4

    lean, upright = {"mean_rho_last5": 0.02}, {"mean_rho_last5": 1e-6}
    assert criterion_c3(lean, lean)[0] == "reproduced"
    assert criterion_c3(upright, lean)[0] == "partial"
    assert criterion_c3(upright, upright)[0] == "not_reproduced"
    back = {"mean_rho_last5": -0.02, "std_rho_last5": 0.01}
    steady = {"mean_rho_last5": 1e-7, "std_rho_last5": 1e-7}
    assert criterion_c4(back, {"x": steady})[0] == "reproduced"
    assert criterion_c4(steady, {"x": back})[0] == "partial"
    assert criterion_c4({"mean_rho_last5": -0.02, "std_rho_last5": 0.0}, {})[0] == "partial"
    assert criterion_c4(steady, {"x": steady})[0] == "not_reproduced"


def test_criteria_c5_c6_on_constructed_inputs():
    from wipservo.experiments.balance import criterion_c5, criterion_c6

    small, big = {"mean_abs_rho": 0.005}, {"mean_abs_rho": 0.008}
    assert criterion_c5(small, big, {})[0] == "reproduced"
    assert criterion_c5(big, small, {"friction": (small, big)})[0] == "partial"
    assert criterion_c5(big, small, {"friction": (big, small)})[0] == "not_reproduced"
    def e(pfl, pfl_f, a, b, a_f, b_f, c=0.5):
        return {"pfl": pfl, "pfl_friction": pfl_f, "lqr_A": a, "lqr_B": b,
                "lqr_A_friction": a_f, "lqr_B_friction": b_f, "lqr_C": c, "lqr_C_friction": c}

    assert criterion_c6(e(0.0, 0.01, 0.1, 0.1, 0.1, 0.1))[0] == "reproduced"
    # the measured pattern: better than the paper's LQR (C) in both conditions, worse than
    # the tracking (A) with friction: partial, and it says against which
    st, checks, holds = criterion_c6(e(0.0, 0.18, 0.0, 0.0, 0.0, 0.08))
    assert st == "partial" and "paper's LQR (C) only" in holds
    assert checks["pfl_below_lqr_C"] and not checks["pfl_below_lqr_A_friction"]
    # the paper's comparison failing in one condition: partial on the others, not "paper"
    st, _, holds = criterion_c6(e(0.0, 0.6, 0.1, 0.1, 0.7, 0.7))
    assert st == "partial" and "some" in holds
    # nothing holds, within 1e-3 m/s
    assert criterion_c6(e(0.0, 0.0, 5e-4, 5e-4, 5e-4, 5e-4, c=5e-4))[0] == "not_reproduced"


@pytest.mark.parametrize("plant", ["lqr", "pfl"])
def test_region_of_attraction_scan_on_a_coarse_grid(plant):
    """The scan itself (grid points i * grid, i = 1, 2, ...; stop at the first failure) on a
    cheap 0.3 rad grid: 0.3, 0.6 and 0.9 rad recover, 1.2 rad (> the recorded 1.19) does
    not. A scan shifted by one grid step reports 0.6 / 0.9 or 1.2 / 1.5 instead."""
    roa = region_of_attraction(plant, grid=0.3)
    # the LQR at 0.9 rad would lift a wheel (its region is 0.80 rad within the model)
    expect = {"lqr": (0.6, 0.9), "pfl": (0.9, 1.2)}[plant]
    assert roa["roa"] == pytest.approx(expect[0])
    assert roa["first_failure"] == pytest.approx(expect[1])
    assert roa["grid"] == 0.3 and roa["horizon"] == 5.0
