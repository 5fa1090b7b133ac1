"""The wipservo command: exit codes, errors, scenario files and the reproduction."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from wipservo.cli.main import cli
from wipservo.experiments.reproduce import FIGURES
from wipservo.experiments.scenarios import SCENARIO_NAMES, load_scenario

ROOT = Path(__file__).resolve().parents[1]
FAST_KIN = ["--set", "sim.dt=0.02", "--set", "sim.control_dt=0.02"]


def invoke(*args: str):
    return CliRunner().invoke(cli, list(args), catch_exceptions=False)


def test_params_prints_derived_quantities():
    res = invoke("params", "--preset", "segway_rmp200", "--json")
    assert res.exit_code == 0
    data = json.loads(res.output)
    assert data["derived"]["m_x"] == pytest.approx(95.0)
    assert data["derived"]["pitch_pole"] == pytest.approx(7.2038, abs=1e-3)


def test_bad_robot_file_is_one_line_exit_2(tmp_path):
    f = tmp_path / "robot.toml"
    f.write_text("[robot]\nbody_mass = -3.0\n")
    res = invoke("params", "--config", str(f))
    assert res.exit_code == 2
    assert "body_mass" in res.output and "Traceback" not in res.output
    f.write_text("[robot]\nbody_mas = 3.0\n")
    res = invoke("params", "--config", str(f))
    assert res.exit_code == 2 and "body_mas" in res.output


@pytest.mark.parametrize(("args", "needle"), [
    (["--scenario", "annulus", "--set", "servo.v0=-1"], "v0"),
    (["--scenario", "annulus", "--set", "task.bogus=1"], "bogus"),
    (["--scenario", "nope"], "scenario"),
    (["--scenario", "balance", "--plant", "kinematic"], "plant"),
    (["--scenario", "annulus", "--set", "novalue"], "--set"),
    (["missing.toml"], "not found"),
])
def test_run_bad_input_exit_2(args, needle):
    res = invoke("run", *args)
    assert res.exit_code == 2
    assert needle in res.output
    assert len(res.output.strip().splitlines()) == 1


def test_run_annulus_json_and_files(tmp_path):
    res = invoke("run", "--scenario", "annulus", "--plant", "kinematic", "--json",
                 "--out", str(tmp_path), *FAST_KIN)
    assert res.exit_code == 0
    summary = json.loads(res.output)
    assert summary["status"] == "done"
    assert summary["metrics"]["completion_time"] == pytest.approx(59.46, abs=0.05)
    for name in ("annulus_kinematic.png", "annulus_kinematic.npz", "summary.json"):
        assert (tmp_path / name).is_file()


def test_run_failure_status_exit_1():
    # the landmark starts outside the image
    res = invoke("run", "--scenario", "annulus", "--plant", "kinematic",
                 "--set", "task.beta0_deg=60", *FAST_KIN)
    assert res.exit_code == 1
    assert "lost_landmark" in res.output


def test_shipped_scenario_files_parse_and_name_known_scenarios():
    files = sorted((ROOT / "scenarios").glob("*.toml"))
    assert {load_scenario(f).scenario for f in files} == set(SCENARIO_NAMES)


def test_unknown_table_in_scenario_file(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text('scenario = "annulus"\n[servoo]\nv0 = 1\n')
    res = invoke("run", str(f))
    assert res.exit_code == 2 and "servoo" in res.output


def test_shipped_kinematic_scenario_runs(tmp_path):
    res = invoke("run", str(ROOT / "scenarios" / "annulus_kinematic.toml"), *FAST_KIN)
    assert res.exit_code == 0 and "done" in res.output


def test_reproduce_quick_writes_every_file(tmp_path):
    res = invoke("reproduce", "--quick", "--out", str(tmp_path))
    assert res.exit_code == 0, res.output
    for fig in FIGURES:
        assert (tmp_path / fig).stat().st_size > 10_000, fig
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    ids = [c["id"] for c in metrics["claims"]]
    assert ids == [f"C{i}" for i in range(1, 14)]
    for c in metrics["claims"]:
        assert c["status"] in ("reproduced", "partial", "not_reproduced")
        assert c["measured"]
    report = (tmp_path / "report.md").read_text()
    for i in range(1, 14):
        assert f"| C{i} |" in report
    assert "![fig8.png](fig8.png)" in report
    html = (tmp_path / "report.html").read_text()
    for c in metrics["claims"]:
        assert f"id='{c['id']}'" in html and f">{c['status']}<" in html
    for fig in metrics["figures"]:
        assert f"<img src='{fig}'" in html, fig
    assert "numba" in html and "Provenance" in html
    assert html.index("<h2>Claims</h2>") < html.index("<h2>Claim details</h2>")
    # the region-of-attraction scan (0.01 rad grid) as recorded
    from wipservo.experiments.balance import ROA_RECORDED

    for plant, roa in metrics["region_of_attraction"].items():
        assert roa["roa"] == pytest.approx(ROA_RECORDED[plant])
        assert roa["first_failure"] == pytest.approx(ROA_RECORDED[plant] + 0.01)


def test_animate_a_saved_run(tmp_path):
    out = tmp_path / "run"
    assert invoke("run", "--scenario", "balance", "--plant", "pfl", "--set",
                  "options.duration=1.0", "--out", str(out)).exit_code == 0
    res = invoke("animate", str(out / "balance_pfl.npz"), "--out", str(tmp_path / "a.gif"),
                 "--fps", "10")
    assert res.exit_code == 0, res.output
    from PIL import Image

    with Image.open(tmp_path / "a.gif") as im:
        assert im.n_frames == 11          # 1 s at 10 fps, both ends included
    assert invoke("animate", str(tmp_path / "none.npz")).exit_code == 2
