"""Shipped scenario, study and example files: ``wipservo scenarios``, ``run --scenario NAME``,
and a built wheel that carries them and runs the annulus task from outside the repository."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest
from click.testing import CliRunner

from wipservo.cli.main import cli
from wipservo.cli.scenarios_cmd import find_shipped, shipped_files

ROOT = Path(__file__).resolve().parents[1]
FAST = ["--plant", "kinematic", "--set", "task.duration=2"]


def _repo_files() -> set[str]:
    out = {f"scenarios/{p.name}" for p in (ROOT / "scenarios").glob("*.toml")}
    out |= {f"scenarios/studies/{p.name}" for p in (ROOT / "scenarios" / "studies").glob("*.toml")}
    return out | {f"examples/{p.name}" for p in (ROOT / "examples").glob("*.py")}


def test_every_repository_file_is_shipped_with_its_description():
    files = shipped_files()
    assert {f.rel for f in files} == _repo_files()
    for f in files:
        assert f.description, f.rel
        if f.kind != "example":
            assert f.description == tomllib.loads(f.path.read_text())["description"]


def test_names_resolve():
    assert find_shipped("annulus_pfl").rel == "scenarios/annulus_pfl.toml"
    assert find_shipped("scenarios/annulus_pfl.toml").rel == "scenarios/annulus_pfl.toml"
    assert find_shipped("study_annulus_noise").kind == "study"
    assert find_shipped("01_balance_lqr_vs_pfl.py").kind == "example"
    assert find_shipped("no_such_thing") is None


def test_list_print_and_copy(tmp_path):
    r = CliRunner().invoke(cli, ["scenarios"])
    assert r.exit_code == 0, r.output
    for f in shipped_files():
        assert f"  {f.name}" in r.output and f.description in r.output
    r = CliRunner().invoke(cli, ["scenarios", "annulus_lqr"])
    assert r.exit_code == 0 and r.output == (ROOT / "scenarios" / "annulus_lqr.toml").read_text()
    out = tmp_path / "a.toml"
    r = CliRunner().invoke(cli, ["scenarios", "annulus_lqr", "--out", str(out)])
    assert r.exit_code == 0 and out.read_text() == (ROOT / "scenarios/annulus_lqr.toml").read_text()
    r = CliRunner().invoke(cli, ["scenarios", "annulus_lqr", "--out", str(out)])
    assert r.exit_code == 2 and "--out" in r.output and "exists" in r.output
    r = CliRunner().invoke(cli, ["scenarios", "--copy", str(tmp_path / "c")])
    assert r.exit_code == 0, r.output
    for rel in _repo_files():
        assert (tmp_path / "c" / rel).read_bytes() == (ROOT / rel).read_bytes(), rel
    r = CliRunner().invoke(cli, ["scenarios", "--copy", str(tmp_path / "c")])
    assert r.exit_code == 2 and "--overwrite" in r.output
    assert CliRunner().invoke(cli, ["scenarios", "--copy", str(tmp_path / "c"),
                                    "--overwrite"]).exit_code == 0
    r = CliRunner().invoke(cli, ["scenarios", "nope"])
    assert r.exit_code == 2 and "'nope'" in r.output and "annulus_pfl" in r.output


def test_run_by_shipped_name_equals_run_of_the_file(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # no scenarios/ here: the shipped file is used
    a = CliRunner().invoke(cli, ["run", "--scenario", "annulus_kinematic", *FAST, "--json"])
    b = CliRunner().invoke(cli, ["run", "scenarios/annulus_kinematic.toml", *FAST, "--json"])
    c = CliRunner().invoke(cli, ["run", str(ROOT / "scenarios/annulus_kinematic.toml"), *FAST,
                                 "--json"])
    assert a.exit_code == b.exit_code == c.exit_code == 1  # timeout after 2 s
    assert json.loads(a.output) == json.loads(b.output) == json.loads(c.output)
    r = CliRunner().invoke(cli, ["run", "--scenario", "no_such", *FAST])
    assert r.exit_code == 2 and "--scenario 'no_such'" in r.output


@pytest.mark.slow
def test_wheel_carries_the_files_and_runs_the_task(tmp_path):
    """Build the wheel, install it in a fresh venv, run from outside the repository."""
    # from a clean copy of the source tree: a stale build/ must not supply the files
    src = tmp_path / "src"
    shutil.copytree(ROOT, src, symlinks=True, ignore=shutil.ignore_patterns(
        ".git", ".venv", "build", "dist", "site", "*.egg-info", "__pycache__", ".*_cache",
        "results", "out", "*.nbi", "*.nbc"))
    wheels = tmp_path / "wheels"
    subprocess.run([sys.executable, "-m", "pip", "wheel", str(src), "--no-deps", "-q", "-w",
                    str(wheels)], check=True, capture_output=True, text=True)
    (whl,) = wheels.glob("wipservo-*.whl")
    names = set(zipfile.ZipFile(whl).namelist())
    assert {f"wipservo/data/{rel}" for rel in _repo_files()} <= names
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--system-site-packages", str(venv)],
                   check=True)
    py = venv / "bin" / "python"
    # the test venv's site-packages (numpy, numba, ...) resolve the dependencies offline
    subprocess.run([str(py), "-m", "pip", "install", "-q", "--no-deps", "--no-index", str(whl)],
                   check=True, capture_output=True, text=True)
    work = tmp_path / "elsewhere"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env["MPLBACKEND"] = "Agg"
    exe = venv / "bin" / "wipservo"
    where = subprocess.run([str(py), "-c", "import wipservo; print(wipservo.__file__)"],
                           cwd=work, env=env, capture_output=True, text=True, check=True)
    assert str(venv) in where.stdout, "the wheel's package must be the one imported"
    run = subprocess.run([str(exe), "run", "scenarios/annulus_kinematic.toml", "--plant",
                          "kinematic", "--set", "task.duration=70", "--engine", "python",
                          "--json"], cwd=work, env=env, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    summary = json.loads(run.stdout)
    assert summary["status"] == "done" and summary["plant"] == "kinematic"
    lst = subprocess.run([str(exe), "scenarios"], cwd=work, env=env, capture_output=True,
                         text=True, check=True)
    assert "annulus_pfl" in lst.stdout and "study_annulus_noise" in lst.stdout
    subprocess.run([str(exe), "scenarios", "--copy", "mine"], cwd=work, env=env, check=True,
                   capture_output=True)
    for rel in _repo_files():
        assert (work / "mine" / rel).read_bytes() == (ROOT / rel).read_bytes(), rel
