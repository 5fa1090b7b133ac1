"""One assembly of a run (issue 19, item 2): ``wipservo run``, a study's run and a sweep's
point with the same tables and seed give the same bits, the predictive guard among them
(its stopping model is identified in one place, ``annulus.with_guard_model``)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from wipservo.cli.main import cli
from wipservo.experiments.study import run_one, run_study
from wipservo.sim import SimResult


@pytest.mark.slow
def test_run_study_and_sweep_agree_on_the_predictive_guard(tmp_path):
    base = {"servo": {"guard": "predictive"}, "task": {"duration": 40.0}}
    r = CliRunner().invoke(cli, ["run", "--scenario", "annulus", "--plant", "pfl",
                                 "--set", "servo.guard=predictive",
                                 "--set", "task.duration=40", "--out", str(tmp_path / "run"),
                                 "--json"])
    assert r.exit_code in (0, 1), r.output
    ran = SimResult.load(tmp_path / "run" / "annulus_pfl.npz")
    one = run_one("annulus", "pfl", {}, 0, base=base)
    np.testing.assert_array_equal(ran.states, one.states)
    assert ran.meta["task"]["servo"]["stop_time"] > 0.0  # the identified guard model
    assert one.meta["task"]["servo"]["stop_time"] == ran.meta["task"]["servo"]["stop_time"]
    # a one-run study without perturbations: its row is that run's (seed drawn per run,
    # but a noise-free run does not depend on it)
    st = run_study("annulus", "pfl", n_runs=1, seed=3, base=base, figure=False)
    row = st.runs[0]
    assert row["status"] == ran.status
    assert row["t_end"] == pytest.approx(ran.t_end, abs=0.0)
    summary = json.loads(r.output)
    assert summary["status"] == ran.status
    # the same point of a sweep (a grid of one value: servo.v0 at its default)
    from wipservo.experiments.sweep import run_sweep

    sw = run_sweep("annulus", "pfl", {"servo.v0": [0.4]}, base=base, seed=3, figure=False)
    (srow,) = sw.runs
    assert srow["status"] == ran.status
    for k in ("t_end", "max_abs_rho", "rms_rho", "final_e_r", "final_e_theta"):
        assert srow[k] == row[k], k  # the same bits as the study's run


@pytest.mark.parametrize("plant", ["kinematic", "lqr", "pfl"])
def test_one_scenario_file_runs_on_every_plant(plant, tmp_path):
    """The shipped PFL file (its gains in [controller.pfl]) runs with --plant lqr and
    kinematic too (it exited 2 when [controller] held PFL gains)."""
    r = CliRunner().invoke(cli, ["run", "scenarios/annulus_pfl.toml", "--plant", plant,
                                 "--set", "task.duration=2", "--json"])
    assert r.exit_code in (0, 1), r.output
    assert json.loads(r.output)["status"] == "timeout"


def test_per_controller_tables_reach_the_controller():
    from wipservo.experiments.controllers import controller_options

    t = {"controller": {"K1": 9.0, "reference": "velocity"}, "controller.pfl": {"K2": 20.0},
         "controller.lqr": {"weights": "mild"}}
    assert controller_options(t, "pfl") == {"K1": 9.0, "K2": 20.0}
    assert controller_options(t, "lqr") == {"reference": "velocity", "weights": "mild"}
    assert controller_options(t, "kinematic") is None
    with pytest.raises(ValueError, match="K3"):
        controller_options({"controller": {"K3": 1.0}}, "pfl")
