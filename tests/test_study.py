"""Monte Carlo studies: Clopper-Pearson, determinism, breakdowns, replay and the CLI."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from wipservo.cli.main import cli
from wipservo.experiments.annulus import run_annulus
from wipservo.experiments.study import (
    PERTURBATIONS,
    _build,
    clopper_pearson,
    load_study_file,
    parse_perturbations,
    replay_run,
    run_one,
    run_study,
)
from wipservo.params import WIPParams
from wipservo.sim import SimConfig, SimResult

ROOT = Path(__file__).resolve().parents[1]
FAST_KIN = {"sim": {"dt": 0.02, "control_dt": 0.02, "frame_dt": 0.02}}
# short WIP horizon (the PFL annulus run at 2 ms steps, 3 s)
SHORT_PFL = {"sim": {"dt": 0.002, "control_dt": 0.002, "frame_dt": 0.02},
             "task": {"duration": 3.0, "theta_source": "true"}}
SHORT_BAL = {"options": {"duration": 1.0, "dt": 0.002, "control_dt": 0.002}}


# ----------------------------------------------------------------------------- statistics
@pytest.mark.parametrize("k, n, lo, hi", [
    (0, 10, 0.0, 0.3085), (10, 10, 0.6915, 1.0), (5, 10, 0.1871, 0.8129),
    (1, 10, 0.0025, 0.4450), (48, 50, 0.8629, 0.9951), (0, 1, 0.0, 0.975),
])
def test_clopper_pearson_known_values(k, n, lo, hi):
    a, b = clopper_pearson(k, n)
    assert a == pytest.approx(lo, abs=1e-4)
    assert b == pytest.approx(hi, abs=1e-4)


def test_clopper_pearson_rejects_bad_counts():
    with pytest.raises(ValueError, match="successes"):
        clopper_pearson(11, 10)
    with pytest.raises(ValueError, match="n"):
        clopper_pearson(0, 0)


# ----------------------------------------------------------------------------- perturbations
def test_perturbation_specs_are_validated():
    d = parse_perturbations({"pixel_std": 0.5, "latency_frames": [0, 2],
                             "gyro_bias": {"dist": "normal", "mean": 0.0, "std": 0.01},
                             "dropout": {"dist": "choice", "values": [0.0, 0.1]}})
    assert set(d) == {"pixel_std", "latency_frames", "gyro_bias", "dropout"}
    bad = [({"pixel_std": -1.0}, "pixel_std"), ({"bogus": 1.0}, "bogus"),
           ({"dropout": 1.0}, "dropout"), ({"latency_frames": 0.5}, "latency_frames"),
           ({"pixel_std": [2.0, 1.0]}, "pixel_std"),
           ({"pixel_std": {"dist": "gamma"}}, "dist"),
           ({"pixel_std": {"dist": "normal", "mean": 1.0}}, "std"),
           ({"pitch_from_gyro": [0, 1]}, "pitch_from_gyro")]
    for spec, word in bad:
        with pytest.raises(ValueError, match=word):
            parse_perturbations(spec)
    assert all(k.group for k in PERTURBATIONS.values())


def test_perturbations_that_do_not_apply_are_errors():
    with pytest.raises(ValueError, match="kinematic"):
        run_study("annulus", "kinematic", 2, 0, {"gyro_std": 0.01}, base=FAST_KIN)
    with pytest.raises(ValueError, match="annulus"):
        run_study("balance", "pfl", 2, 0, {"pixel_std": 0.5}, base=SHORT_BAL)
    with pytest.raises(ValueError, match="plant"):
        run_study("balance", "kinematic", 2, 0, base=SHORT_BAL)
    with pytest.raises(ValueError, match="scenario"):
        run_study("nope", "pfl", 2, 0)


def test_unperturbed_study_run_equals_the_scenario_run_bit_for_bit():
    res = run_one("annulus", "kinematic", {}, seed=0, base=FAST_KIN)
    ref = run_annulus("kinematic", config=SimConfig(dt=0.02, control_dt=0.02, frame_dt=0.02))
    assert res.status == ref.status == "done"
    assert np.array_equal(res.states, ref.states)
    assert np.array_equal(res.frames["mode"], ref.frames["mode"])


# ----------------------------------------------------------------------------- studies
PERT_KIN = {"pixel_std": 0.3, "latency_frames": [0, 2], "psi0_std": 0.05, "x0_std": 0.1}


def _table(study):
    return [{k: v for k, v in r.items() if k != "message"} for r in study.runs]


def test_study_is_deterministic_and_seed_dependent():
    a = run_study("annulus", "kinematic", 4, 11, PERT_KIN, base=FAST_KIN)
    b = run_study("annulus", "kinematic", 4, 11, PERT_KIN, base=FAST_KIN)
    c = run_study("annulus", "kinematic", 4, 12, PERT_KIN, base=FAST_KIN)
    assert _table(a) == _table(b)
    assert _table(a) != _table(c)
    assert [r["seed"] for r in a.runs] != [r["seed"] for r in c.runs]
    # the sampled values differ between runs, and each run's seeds differ
    assert len({r["values"]["x0_offset"] for r in a.runs}) == 4
    assert len({r["seed"] for r in a.runs}) == 4


def test_adding_a_perturbation_keeps_the_others_draws():
    a = run_study("annulus", "kinematic", 3, 5, {"x0_std": 0.1}, base=FAST_KIN)
    b = run_study("annulus", "kinematic", 3, 5, {"x0_std": 0.1, "y0_std": 0.1}, base=FAST_KIN)
    assert [r["values"]["x0_offset"] for r in a.runs] == \
        [r["values"]["x0_offset"] for r in b.runs]


def test_parallel_study_equals_serial():
    a = run_study("annulus", "kinematic", 4, 3, PERT_KIN, base=FAST_KIN, n_jobs=1)
    b = run_study("annulus", "kinematic", 4, 3, PERT_KIN, base=FAST_KIN, n_jobs=2)
    assert _table(a) == _table(b)


def test_breakdowns_sum_to_n_runs_and_ci_matches():
    # a tight time limit: some runs time out, others (tracked image theta under pixel
    # noise and a spread of start positions) end done in time
    base = {**FAST_KIN, "task": {"duration": 59.5}}  # done is at rest: about 59.5 s
    st = run_study("annulus", "kinematic", 8, 0, {"pixel_std": 0.3, "x0_std": 0.3},
                   base=base)
    assert sum(st.breakdown.values()) == st.n_runs == 8
    assert sum(st.outcomes.values()) == 8
    assert sum(st.failures.values()) + st.successes == 8
    assert st.ci == clopper_pearson(st.successes, 8)
    assert set(st.breakdown) >= {"done", "timeout", "fell", "lost_landmark"}
    assert len(st.outcomes) >= 2 and st.breakdown["timeout"] >= 1  # a real mix
    s = st.summary()
    json.dumps(s)  # JSON-able
    assert s["ci95"]["low"] <= s["success_rate"] <= s["ci95"]["high"]


def test_success_needs_the_right_pose_on_the_annulus():
    base = {**FAST_KIN, "task": {"theta_source": "true"}}
    ok = run_study("annulus", "kinematic", 2, 0, {"pixel_std": 0.3}, base=base)
    assert ok.successes == 2 and ok.outcomes == {"success": 2}
    assert all(abs(r["final_e_theta"]) <= 0.1 for r in ok.runs)


def test_wip_study_with_sensor_actuator_and_mismatch_perturbations():
    pert = {"gyro_std": 0.002, "gyro_bias": [-0.01, 0.01], "encoder_counts_per_rev": 4096,
            "mass_rel_std": 0.1, "inertia_rel_std": 0.1, "com_height_rel_std": 0.05,
            "motor_tau": 0.01, "torque_limit": 60.0, "rho0_std": 0.02,
            "push_force": 150.0, "push_time": 0.3}
    st = run_study("balance", "pfl", 3, 0, pert, base=SHORT_BAL)
    assert sum(st.breakdown.values()) == 3
    for r in st.runs:
        v = r["values"]
        assert {"body_mass_factor", "inertia_pitch_factor", "com_height_factor",
                "rho0_offset"} <= set(v)
        assert 0.5 <= v["body_mass_factor"] <= 1.5
    res = run_one("balance", "pfl", st.runs[0]["values"], st.runs[0]["seed"], base=SHORT_BAL)
    assert res.meta["actuators"]["motor"]["tau"] == 0.01
    assert res.meta["robot"]["torque_limit"] == 60.0  # the plant's limit
    assert res.meta["robot"]["body_mass"] != 80.0  # the plant is mismatched ...
    b = _build("balance", "pfl", SHORT_BAL, st.runs[0]["values"], 0)
    assert b["controller"].params == WIPParams()  # ... the controller keeps the nominal model
    assert b["plant"].params.body_mass == 80.0 * st.runs[0]["values"]["body_mass_factor"]


def test_worst_runs_saved_and_replayed_bit_for_bit(tmp_path):
    pert = {"pixel_std": 0.5, "latency_frames": 1, "gyro_std": 0.001, "mass_rel_std": 0.05}
    st = run_study("annulus", "pfl", 3, 2, pert, base=SHORT_PFL, out_dir=tmp_path, n_worst=2)
    assert len(st.worst) == 2
    assert all(st.replay_checks.values())
    for name in ("study.json", "runs.csv", "study.png"):
        assert (tmp_path / name).is_file()
    idx = st.worst[0]
    saved = SimResult.load(tmp_path / f"run_{idx:04d}.npz")
    again = replay_run(tmp_path, idx)
    assert again.status == saved.status
    for a, b in [(again.t, saved.t), (again.states, saved.states), (again.u, saved.u),
                 (again.u_cmd, saved.u_cmd), (again.ref, saved.ref)]:
        assert np.array_equal(a, b)
    for k in saved.frames:
        assert np.array_equal(again.frames[k], saved.frames[k], equal_nan=True)
    with open(tmp_path / "runs.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 3 and {"index", "status", "outcome", "pixel_std",
                               "body_mass_factor"} <= set(rows[0])
    with pytest.raises(ValueError, match="index"):
        replay_run(tmp_path, 99)


# ----------------------------------------------------------------------------- CLI
def invoke(*args: str):
    return CliRunner().invoke(cli, list(args), catch_exceptions=False)


FAST_SET = ["--set", "sim.dt=0.02", "--set", "sim.control_dt=0.02"]


def test_cli_study_runs_and_writes(tmp_path):
    res = invoke("study", "--scenario", "annulus", "--plant", "kinematic", "--runs", "3",
                 "--seed", "1", "--perturb", "pixel_std=0.2", "--perturb",
                 "latency_frames=[0, 1]", *FAST_SET, "--out", str(tmp_path), "--json",
                 "--no-progress")
    assert res.exit_code == 0, res.output
    data = json.loads(res.stdout)
    assert data["n_runs"] == 3 and sum(data["breakdown"].values()) == 3
    assert data["perturbations"]["latency_frames"] == {"dist": "uniform", "low": 0,
                                                       "high": 1}
    assert (tmp_path / "study.json").is_file() and (tmp_path / "study.png").is_file()
    assert len(list(tmp_path.glob("run_*.npz"))) == 3


def test_cli_study_exit_0_even_when_every_run_fails():
    res = invoke("study", "--scenario", "annulus", "--plant", "kinematic", "--runs", "2",
                 *FAST_SET, "--set", "task.duration=2.0", "--no-progress")
    assert res.exit_code == 0, res.output
    assert "0/2" in res.output and "timeout 2" in res.output


@pytest.mark.parametrize("args, word", [
    (["--scenario", "annulus", "--perturb", "bogus=1"], "bogus"),
    (["--scenario", "annulus", "--perturb", "pixel_std=-1"], "pixel_std"),
    (["--scenario", "annulus", "--perturb", "pixel_std"], "KEY=VALUE"),
    (["--scenario", "annulus", "--runs", "0"], "--runs"),
    (["--scenario", "balance", "--perturb", "pixel_std=1"], "annulus"),
    (["--scenario", "balance", "--plant", "kinematic"], "plant"),
    (["--scenario", "nope"], "scenario"),
    ([], "SCENARIO"),
    (["missing.toml"], "missing.toml"),
])
def test_cli_study_bad_input_is_one_line_exit_2(args, word):
    res = invoke("study", *args, "--no-progress")
    assert res.exit_code == 2
    assert word in res.output and "Traceback" not in res.output
    assert len(res.output.strip().splitlines()) == 1


def test_study_toml_file(tmp_path):
    spec = load_study_file(ROOT / "scenarios" / "studies" / "study_annulus_noise.toml")
    assert spec.scenario == "annulus" and spec.plant == "pfl" and spec.n_runs == 50
    assert spec.perturbations == {"pixel_std": 0.5, "latency_frames": 1}
    f = tmp_path / "s.toml"
    f.write_text('scenario = "annulus"\nplant = "kinematic"\n[sim]\ndt = 0.02\n'
                 'control_dt = 0.02\n[study]\nn_runs = 2\nseed = 4\n'
                 '[study.perturbations]\nx0_std = 0.1\n')
    res = invoke("study", str(f), "--no-progress", "--json")
    assert res.exit_code == 0, res.output
    data = json.loads(res.stdout)
    assert data["n_runs"] == 2 and data["seed"] == 4 and "x0_std" in data["perturbations"]
    f.write_text('scenario = "annulus"\n[study]\nn_run = 2\n')
    res = invoke("study", str(f), "--no-progress")
    assert res.exit_code == 2 and "n_run" in res.output
