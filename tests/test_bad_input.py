"""The command line's contract under bad input and faults (issue 11).

Every case runs in-process through click's CliRunner and asserts the documented exit
code, one line on stderr (for exit 2), no traceback and the field or file named.
"""

from __future__ import annotations

import errno
import json
import math
import os
import tempfile
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from wipservo.cli.main import cli

BAL = ("run", "--scenario", "balance", "--plant", "pfl", "--set", "options.duration=0.2")
ANN = ("run", "--scenario", "annulus", "--plant", "kinematic", "--set", "task.duration=0.5")
STUDY = ("study", "--scenario", "balance", "--plant", "lqr", "--runs", "1", "--no-progress",
         "--set", "options.duration=0.2")


def invoke(*args: str):
    return CliRunner().invoke(cli, list(args))


def _files(tmp: Path) -> dict[str, str]:
    """Scenario and data files the cases read."""
    texts = {
        "study5.toml": 'scenario = "annulus"\nstudy = 5\n',
        "servo3.toml": 'scenario = "annulus"\nservo = 3\n',
        "badtoml.toml": 'scenario = "annulus"\n[task]\nr0 = \n',
        "typo_table.toml": 'scenario = "annulus"\n[servoo]\nv0 = 0.3\n',
        "typo_key.toml": 'scenario = "annulus"\n[servo]\nv00 = 0.3\n',
        "noscenario.toml": '[servo]\nv0 = 0.3\n',
        "badscenario.toml": 'scenario = "balanse"\n',
        "both_deg.toml": 'scenario = "annulus"\n[servo]\nbeta_s = 0.3\nbeta_s_deg = 10\n',
        "str_num.toml": 'scenario = "annulus"\n[servo]\nv0 = "fast"\n',
        "study_key.toml": 'scenario = "balance"\n[study]\nn_run = 3\n',
        "study_pert.toml": 'scenario = "balance"\n[study]\nperturbations = 3\n',
        "robot_bad.toml": '[robot]\nbody_mass = "heavy"\n',
        "robot_and_top.toml": 'body_mass = 3.0\n[robot]\nwheel_radius = 0.3\n',
        "notrun.txt": "not a run\n",
    }
    out = {}
    for name, text in texts.items():
        (tmp / name).write_text(text)
        out[name] = str(tmp / name)
    (tmp / "nonutf8.toml").write_bytes(b'scenario = "annulus"\n# caf\xe9\n')
    out["nonutf8.toml"] = str(tmp / "nonutf8.toml")
    np.savez(tmp / "other.npz", x=np.arange(3))
    out["other.npz"] = str(tmp / "other.npz")
    (tmp / "afile").write_text("x")
    out["afile"] = str(tmp / "afile")
    # issue 23: a decompression bomb (a PNG header of 30000 x 30000 px, 1 kB on disk)
    (tmp / "bomb.png").write_bytes(_png_header(30000, 30000))
    out["bomb.png"] = str(tmp / "bomb.png")
    # a folder of the user's (no store, no manifest), a store replaced by another file
    (tmp / "users").mkdir()
    (tmp / "users" / "runs.csv").write_text("the user's own table\n")
    out["users"] = str(tmp / "users")
    (tmp / "pngstore").mkdir()
    (tmp / "pngstore" / "runs.sqlite").write_bytes(_png_header(8, 8))
    out["pngstore"] = str(tmp / "pngstore")
    # a saved run (for animate)
    res = invoke(*BAL, "--engine", "python", "--out", str(tmp / "run"))
    assert res.exit_code == 0, res.output
    out["run.npz"] = str(next((tmp / "run").glob("*.npz")))
    return out


def _png_header(w: int, h: int) -> bytes:
    """A PNG signature, an IHDR chunk of ``w`` x ``h`` 8-bit RGB and an empty IEND."""
    import struct
    import zlib

    def chunk(kind: bytes, data: bytes) -> bytes:
        return (struct.pack(">I", len(data)) + kind + data
                + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF))

    ihdr = struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr)
            + chunk(b"IDAT", zlib.compress(b"\x00" * 64)) + chunk(b"IEND", b""))


# (class, arguments with {file} placeholders, exit code, words the message must contain)
BAD_INPUT = [
    # numbers out of range or not finite (overflow / zero division unreachable)
    ("range", BAL + ("--set", "robot.body_mass=1e300"), "robot.body_mass"),
    ("range", BAL + ("--set", "robot.wheel_radius=1e-300"), "robot.wheel_radius"),
    ("range", BAL + ("--set", "robot.wheel_radius=-1"), "robot.wheel_radius"),
    ("range", BAL + ("--set", "robot.body_mass=nan"), "robot.body_mass"),
    ("range", ANN + ("--set", "servo.v0=inf"), "servo.v0"),
    ("range", ANN + ("--set", "noise.dropout=2"), "noise.dropout"),
    ("range", ANN + ("--set", "sim.dt=0"), "sim.dt"),
    ("range", ANN + ("--set", "sim.seed=-1"), "sim.seed"),
    ("range", ANN + ("--set", "sim.seed=18446744073709551616"), "sim.seed"),
    ("range", ("study", "--scenario", "balance", "--seed", str(2**64)), "seed"),
    ("range", ("study", "--scenario", "balance", "--runs", "0"), "--runs"),
    # types: a list / table / word / boolean where something else belongs
    ("type", ANN + ("--set", "landmark.facing_deg=[1,2]"), "landmark.facing_deg"),
    ("type", BAL + ("--set", "options.rho0=[0.1]"), "options.rho0"),
    ("type", ANN + ("--set", "landmark.position_xy=[1]"), "landmark.position_xy"),
    ("type", BAL + ("--set", "robot.body_mass=heavy"), "robot.body_mass"),
    ("type", BAL + ("--set", "robot.body_mass=true"), "robot.body_mass"),
    ("type", ANN + ("--set", "camera.width_px=800.5"), "camera.width_px"),
    ("type", BAL + ("--set", "options.friction=maybe"), "options.friction"),
    ("type", BAL + ("--set", "options.friction=2"), "options.friction"),
    ("type", ("run", "{servo3.toml}"), "servo3.toml:2: servo = 3"),
    ("type", ("run", "{str_num.toml}"), "str_num.toml:3: servo.v0"),
    ("type", ("study", "{study5.toml}"), "study5.toml:2: study = 5"),
    ("type", ("study", "{study_pert.toml}"), "perturbations"),
    ("type", ("params", "--config", "{robot_bad.toml}"), "robot.body_mass"),
    # words and names
    ("name", ANN + ("--set", "task.method=bogus"), "task.method"),
    ("name", ANN + ("--set", "controller.weights=heavy"), "controller.weights"),
    ("name", ("run", "--scenario", "balanse"), "balanse"),
    ("name", ("run", "--scenario", "annulus", "--plant", "both"), "plant"),
    ("name", ("run", "--scenario", "annulus", "--plant", "xyz"), "--plant"),
    ("name", ANN + ("--engine", "fast"), "--engine"),
    ("name", ("study", "--scenario", "pitch_correction"), "pitch_correction"),
    ("name", STUDY + ("--perturb", "pixel_std=abc"), "pixel_std"),
    ("name", ("run", "--scenario", "annulus", "{servo3.toml}"), "exactly one"),
    # unknown tables and keys (with the allowed list), synonyms given twice
    ("unknown", ANN + ("--set", "robott.x=1"), "allowed tables: robot, camera"),
    ("unknown", ANN + ("--set", "robot.mass=1"), "robot.mass"),
    ("unknown", ANN + ("--set", "servo=3"), "TABLE.KEY=VALUE"),
    ("unknown", ("run", "{typo_table.toml}"), "typo_table.toml:2: [servoo]"),
    ("unknown", ("run", "{typo_key.toml}"), "typo_key.toml:3: servo.v00"),
    ("unknown", ("study", "{study_key.toml}"), "n_run"),
    ("unknown", BAL + ("--set", "options.pfl_K9=1"), "options.pfl_K9"),
    ("twice", ANN + ("--set", "servo.beta_s=0.3", "--set", "servo.beta_s_deg=10"),
     "servo.beta_s"),
    ("twice", ANN + ("--set", "task.theta0=0", "--set", "task.theta0_deg=0"), "task.theta0"),
    ("twice", ("run", "{both_deg.toml}"), "both_deg.toml"),
    # physics across fields: start pose, recording memory
    ("physics", ("run", "--scenario", "annulus", "--set", "task.r0=6"), "task.r0"),
    ("physics", ("run", "--scenario", "annulus", "--set", "task.duration=1e6", "--set",
                 "servo.v0=0.0001"), "task.duration"),
    ("physics", BAL + ("--set", "options.duration=1e6"), "options.duration"),
    # files: missing, invalid TOML, non-UTF-8, not a run
    ("file", ("run", "{tmp}/missing.toml"), "missing.toml"),
    ("file", ("run", "{noscenario.toml}"), "scenario"),
    ("file", ("run", "{badscenario.toml}"), "badscenario.toml:1: scenario"),
    ("file", ("run", "{badtoml.toml}"), "badtoml.toml:3: invalid TOML"),
    ("file", ("run", "{nonutf8.toml}"), "nonutf8.toml:2: not UTF-8"),
    ("file", ("params", "--config", "{badtoml.toml}"), "badtoml.toml:3"),
    ("file", ("animate", "{notrun.txt}"), "not a wipservo run"),
    ("file", ("animate", "{other.npz}"), "not a wipservo run"),
    ("file", ("animate", "{tmp}/none.npz"), "none.npz"),
    ("file", ("animate", "{other.npz}", "--fps", "0"), "--fps"),
    # outputs: a file where the folder belongs
    ("output", BAL + ("--out", "{afile}"), "--out"),
    ("output", BAL + ("--out", "{afile}/sub"), "--out"),
    ("output", STUDY + ("--out", "{afile}"), "--out"),
    ("output", ("reproduce", "--quick", "--out", "{afile}"), "--out"),
    ("output", ("animate", "{other.npz}", "--out", "{afile}/x.gif"), "--out"),
    # issue 23: sizes capped before anything is allocated (the flag and the cap named)
    ("cap", ("study", "--scenario", "balance", "--runs", "10000000000"), "--runs"),
    ("cap", ("study", "--scenario", "balance", "--runs", "10000001"), "10 000 000"),
    ("cap", ("sweep", "balance", "--grid", "options.rho0=0:0.1:1000000000"), "options.rho0"),
    ("cap", ("sweep", "balance", "--grid", "options.rho0=0:0.1:1000", "--grid",
             "start.rhodot0=0:1:1000", "--runs-per-point", "100"), "--runs-per-point"),
    ("cap", ("characterize", "--samples", "1000000000"), "--samples"),
    ("cap", ("animate", "{run.npz}", "--speed", "1e-9"), "--speed"),
    ("cap", ("detect", "{bomb.png}"), "30000 x 30000 px"),
    # issue 23: --address checked (a handshake) before anything is written
    ("address", STUDY + ("--scheduler", "dask", "--address", "tcp://127.0.0.1:1"),
     "connection refused"),
    ("address", STUDY + ("--address", "tcp://127.0.0.1:1"), "--scheduler dask"),
    ("address", STUDY + ("--scheduler", "dask", "--address", "127.0.0.1:8786"),
     "tcp://HOST:PORT"),
    ("address", ("sweep", "balance", "--grid", "options.rho0=0:0.1:2", "--scheduler",
                 "dask", "--address", "tcp://127.0.0.1:99999"), "port"),
    # issue 23 item 6: one check per option, the same in study and sweep (more cases,
    # generated per option per command: tests/test_cli_options.py)
    ("option", ("sweep", "balance", "--jobs", "0"), "--jobs"),
    ("option", ("sweep", "balance", "--runs-per-point", "0"), "--runs-per-point"),
    ("option", ("sweep", "balance", "--theta-tol", "inf"), "--theta-tol"),
    ("option", ("study", "--scenario", "balance", "--theta-tol", "inf"), "--theta-tol"),
    ("option", ("study", "--scenario", "balance", "--jobs", "0"), "--jobs"),
    ("option", ("params", "--config", "{robot_and_top.toml}"), "body_mass"),
    ("name", ("sweep", "--scenario", "balanse"), "balanse"),
    ("name", ("sweep", "balance", "--scenario", "annulus"), "exactly one"),
    # issue 23: the output folder and its store
    ("folder", STUDY + ("--out", "{tmp}/never", "--resume"), "holds no run store"),
    ("folder", STUDY + ("--out", "{users}", "--overwrite"), "not a wipservo output folder"),
    ("folder", STUDY + ("--out", "{users}"), "not empty"),
    ("store", STUDY + ("--out", "{pngstore}", "--resume"), "not an SQLite database"),
]


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    tmp = tmp_path_factory.mktemp("bad")
    f = _files(tmp)
    f["tmp"] = str(tmp)
    return f


def _fill(args: tuple[str, ...], files: dict[str, str]) -> list[str]:
    out = []
    for a in args:
        for k, v in files.items():
            a = a.replace("{" + k + "}", v)
        out.append(a)
    return out


def _assert_one_line(res, word: str) -> None:
    assert "Traceback" not in res.output, res.output
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith("wipservo: error: "), lines[0]
    assert word in lines[0], lines[0]


def test_table_has_the_cases_of_the_issue() -> None:
    assert len(BAD_INPUT) + len(FAILURE) + len(EXTREME) + len(ACCEPTED) >= 40


@pytest.mark.parametrize("cls,args,word", BAD_INPUT,
                         ids=[f"{c[0]}-{i}" for i, c in enumerate(BAD_INPUT)])
def test_bad_input_exit_2_one_line(cls: str, args: tuple[str, ...], word: str,
                                   files: dict[str, str]) -> None:
    before = _snapshot(files["tmp"])
    res = invoke(*_fill(args, files))
    assert res.exit_code == 2, (res.exit_code, res.output)
    _assert_one_line(res, word.replace("{tmp}", files["tmp"]))
    after = _snapshot(files["tmp"])
    assert {k: v for k, v in after.items() if k in before} == before  # nothing lost
    assert not [k for k in after if k not in before and not k.endswith("/")], after


def _snapshot(root: str) -> dict[str, bytes | None]:
    """Every file under ``root`` with its bytes (folders end with "/")."""
    out: dict[str, bytes | None] = {}
    for p in sorted(Path(root).rglob("*")):
        key = str(p.relative_to(root)) + ("/" if p.is_dir() else "")
        out[key] = None if p.is_dir() else p.read_bytes()
    return out


def test_engine_compiled_with_an_interpreted_only_component_is_exit_2(monkeypatch) -> None:
    """Every built-in component compiles; a component without a packer (here the noisy
    sensors with their packer removed) under --engine compiled is one line, exit 2."""
    from wipservo.sim import NoisySensors, pack

    monkeypatch.delitem(pack.PACKERS, NoisySensors)
    res = invoke(*(STUDY + ("--perturb", "gyro_std=0.01", "--engine", "compiled")))
    assert res.exit_code == 2, (res.exit_code, res.output)
    _assert_one_line(res, "sensors")


# runs that end in a failure status: exit 1, the worst status of --plant both decides
FAILURE = [
    (("run", "--scenario", "balance", "--plant", "both", "--set", "options.rho0=1.3"), "fell"),
    (("run", "--scenario", "balance", "--plant", "lqr", "--set", "options.rho0=1.3"), "fell"),
    (("run", "--scenario", "balance", "--plant", "both", "--set", "robot.torque_limit=1",
      "--set", "options.duration=3"), "fell"),
    (("run", "--scenario", "balance", "--plant", "pfl", "--set", "robot.body_mass=1e6",
      "--set", "options.duration=1"), "fell"),
    (("run", "--scenario", "constant_velocity", "--plant", "both", "--set",
      "options.rho0=0.7", "--set", "options.duration=1"), "fell"),
    (("run", "--scenario", "annulus", "--plant", "lqr", "--set", "servo.v0=2.0",
      "--set", "task.duration=10"), "lost_landmark"),
    (ANN, "timeout"),
]


@pytest.mark.parametrize("args,status", FAILURE)
def test_failure_status_exit_1(args: tuple[str, ...], status: str) -> None:
    res = invoke(*args, "--json")
    assert res.exit_code == 1, res.output
    assert "Traceback" not in res.output
    assert json.loads(res.stdout)["status"] == status


def test_plant_both_worst_status_decides_text() -> None:
    res = invoke("run", "--scenario", "balance", "--plant", "both",
                 "--set", "options.rho0=1.3")
    assert res.exit_code == 1
    assert res.stdout.startswith("balance [lqr, pfl]: fell")


# extreme but valid: an honest status (exit code matching it) and no NaN in any output
EXTREME = [
    ("1 mm wheel", ("run", "--scenario", "balance", "--plant", "both", "--set",
                    "robot.wheel_radius=0.001", "--set", "options.duration=2")),
    ("1 N m torque limit", ("run", "--scenario", "balance", "--plant", "both", "--set",
                            "robot.torque_limit=1", "--set", "options.duration=2")),
    ("0.5 s frames", ("run", "--scenario", "annulus", "--plant", "pfl", "--set",
                      "sim.frame_dt=0.5", "--set", "task.duration=10")),
    ("beta_s 1 deg", ("run", "--scenario", "annulus", "--plant", "pfl", "--set",
                      "servo.beta_s_deg=1", "--set", "task.duration=5")),
    ("100 m/s v0, 50 px noise", ("run", "--scenario", "annulus", "--plant", "pfl", "--set",
                                 "servo.v0=100", "--set", "noise.pixel_std=50",
                                 "--set", "task.duration=10")),
]


def _no_nan(obj) -> None:
    if isinstance(obj, float):
        assert math.isfinite(obj) or obj is None
    elif isinstance(obj, dict):
        for v in obj.values():
            _no_nan(v)
    elif isinstance(obj, list):
        for v in obj:
            _no_nan(v)


@pytest.mark.parametrize("name,args", EXTREME, ids=[e[0] for e in EXTREME])
def test_extreme_but_valid_honest_status(name: str, args: tuple[str, ...],
                                         tmp_path: Path) -> None:
    from wipservo.sim import SimResult

    res = invoke(*args, "--json", "--out", str(tmp_path))
    assert "Traceback" not in res.output
    summary = json.loads(res.stdout)
    statuses = [r["status"] for r in summary.get("results", {}).values()] or [summary["status"]]
    expected = 0 if all(s in ("completed", "done") for s in statuses) else 1
    assert res.exit_code == expected, (statuses, res.output)
    assert "NaN" not in res.stdout and "Infinity" not in res.stdout
    _no_nan(json.loads((tmp_path / "summary.json").read_text()))
    for npz in tmp_path.glob("*.npz"):
        r = SimResult.load(npz)
        assert np.all(np.isfinite(r.states)) and np.all(np.isfinite(r.u))
    if name in ("1 N m torque limit", "100 m/s v0, 50 px noise", "0.5 s frames"):
        assert expected == 1  # these cannot succeed; the status says so


# accepted: a string field takes the bare word; a documented escape for the start pose
ACCEPTED = [
    (ANN + ("--set", "task.theta_source=true"), "timeout"),
    (ANN + ("--set", "task.r0=6", "--set", "task.allow_outside_annulus=true"), "timeout"),
]


@pytest.mark.parametrize("args,status", ACCEPTED)
def test_accepted_values(args: tuple[str, ...], status: str) -> None:
    res = invoke(*args, "--json")
    assert res.exit_code == 1 and json.loads(res.stdout)["status"] == status, res.output


def test_read_only_out_is_exit_2(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    def denied(*a, **k):
        raise PermissionError(errno.EACCES, "Permission denied")

    monkeypatch.setattr(tempfile, "mkstemp", denied)
    res = invoke(*BAL, "--out", str(tmp_path / "ro"))
    assert res.exit_code == 2
    _assert_one_line(res, "permission denied")


def test_disk_full_mid_way_is_exit_2_and_earlier_files_stay(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    real = os.replace
    calls = {"n": 0}

    def replace(src, dst):
        calls["n"] += 1
        if str(dst).endswith(".npz"):
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(src, dst)

    monkeypatch.setattr(os, "replace", replace)
    res = invoke(*BAL, "--out", str(tmp_path))
    assert res.exit_code == 2
    _assert_one_line(res, "no space left")
    assert "balance_pfl.npz" in res.stderr
    names = sorted(os.listdir(tmp_path))
    assert names == ["fig2.png"]  # written before the failure, whole; no temporary file
    from PIL import Image

    with Image.open(tmp_path / "fig2.png") as im:
        im.verify()


def test_internal_error_exit_3_one_line_and_debug(monkeypatch: pytest.MonkeyPatch) -> None:
    from wipservo.experiments import scenarios

    def boom(*a, **k):
        raise RuntimeError("boom")

    monkeypatch.setattr(scenarios, "run_scenario", boom)
    res = invoke(*BAL)
    assert res.exit_code == 3
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "run with --debug for the traceback" in lines[0]
    res = invoke("--debug", *BAL)
    assert res.exit_code == 3 and "Traceback" in res.stderr
    res = invoke(*BAL, "--debug")
    assert res.exit_code == 3 and "Traceback" in res.stderr


def test_ctrl_c_exit_130_quietly(monkeypatch: pytest.MonkeyPatch) -> None:
    from wipservo.experiments import scenarios

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(scenarios, "run_scenario", interrupted)
    res = invoke(*BAL)
    assert res.exit_code == 130
    assert "Traceback" not in res.output and res.stderr.strip() == ""


@pytest.mark.parametrize("cmd", ["run", "reproduce", "study", "animate", "params"])
def test_every_help_documents_exit_codes(cmd: str) -> None:
    res = invoke(cmd, "--help")
    assert res.exit_code == 0
    text = " ".join(res.output.split())
    assert "Exit codes: 0 success; 1 a run ended in a failure status" in text
    assert "130 interrupted" in text and "--debug" in text


@pytest.mark.parametrize("flag,expected", [((), "auto"), (("--engine", "python"), "python"),
                                           (("--engine", "compiled"), "compiled")])
def test_run_engine_flag_reaches_the_experiments(flag, expected, monkeypatch) -> None:
    from wipservo.experiments import _engine, scenarios

    monkeypatch.delenv("WIPSERVO_ENGINE", raising=False)
    seen = {}

    def fake(*a, **k):
        seen["engine"] = _engine.default_engine()
        return {"status": "completed"}

    monkeypatch.setattr(scenarios, "run_scenario", fake)
    res = invoke(*BAL, *flag)
    assert res.exit_code == 0, res.output
    assert seen["engine"] == expected
    assert "WIPSERVO_ENGINE" not in os.environ


def test_study_engine_defaults_to_auto(monkeypatch) -> None:
    from wipservo.experiments import study

    monkeypatch.delenv("WIPSERVO_ENGINE", raising=False)
    seen = {}

    def fake(*a, **k):
        seen.update(k)
        raise KeyboardInterrupt  # stop here

    monkeypatch.setattr(study, "run_study", fake)
    res = invoke("study", "--scenario", "balance", "--no-progress")
    assert res.exit_code == 130 and seen["engine"] == "auto"
