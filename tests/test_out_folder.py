"""The output folder of a study (issue 23): ownership and the manifest, ``--resume``
without a store, the lock against a second writer, leftover temporaries; the resume
path's own checks (committed runs skipped, the spec and the kind compared) and the
atomic writer's sync and temporary folder.

Each case asserts the exit code, one line, the file or flag named and that nothing of
the user's is lost. Runs use the interpreted engine (no compile) and tiny scenarios.
"""

from __future__ import annotations

import errno
import json
import os
import socket
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest
from click.testing import CliRunner

from wipservo.cli.main import cli
from wipservo.experiments import study as st
from wipservo.experiments.outdir import LOCK_NAME, MANIFEST_NAME, process_start_time
from wipservo.experiments.store import STORE_NAME, RunStore, read_store

CLI = [sys.executable, "-c", "from wipservo.cli.main import main; main()"]
STUDY = ["study", "--scenario", "balance", "--plant", "lqr", "--runs", "4", "--no-progress",
         "--set", "options.duration=0.2", "--engine", "python", "--worst", "1"]


def invoke(*args: str):
    return CliRunner().invoke(cli, [str(a) for a in args])


def one_line(text: str, *words: str) -> str:
    lines = [ln for ln in text.splitlines() if ln.strip()]
    assert len(lines) == 1, text
    assert "Traceback" not in text
    for w in words:
        assert w in lines[0], lines[0]
    return lines[0]


@pytest.fixture(scope="module")
def good_study(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("good") / "out"
    res = invoke(*STUDY, "--out", d)
    assert res.exit_code == 0, res.output
    return d


def _copy(src: Path, dst: Path) -> Path:
    import shutil

    shutil.copytree(src, dst)
    return dst


# ----------------------------------------------------------------------------- the folder
def test_overwrite_refuses_a_folder_wipservo_did_not_write(tmp_path: Path) -> None:
    out = tmp_path / "mine"
    out.mkdir()
    (out / "runs.csv").write_text("my own table\n")
    (out / "study.json").write_text("{}")
    res = invoke(*STUDY, "--out", out, "--overwrite")
    assert res.exit_code == 2
    one_line(res.stderr, str(out), "not a wipservo output folder", "--overwrite")
    assert (out / "runs.csv").read_text() == "my own table\n"
    assert sorted(p.name for p in out.iterdir()) == ["runs.csv", "study.json"]


def test_overwrite_deletes_only_the_files_the_manifest_lists(good_study, tmp_path) -> None:
    out = _copy(good_study, tmp_path / "out")
    manifest = json.loads((out / MANIFEST_NAME).read_text())
    assert {"runs.csv", "study.json", "study.png", STORE_NAME} <= set(manifest["files"])
    assert not (out / LOCK_NAME).exists()  # released at the end
    (out / "notes.txt").write_text("mine")
    (out / "runs.parquet").write_text("mine too: never written by this study")
    res = invoke(*STUDY, "--out", out, "--overwrite", "--seed", "3")
    assert res.exit_code == 0, res.output
    assert (out / "notes.txt").read_text() == "mine"
    assert (out / "runs.parquet").read_text().startswith("mine too")
    assert json.loads((out / "study.json").read_text())["seed"] == 3


@pytest.mark.parametrize("state", ["new", "empty"])
def test_resume_without_a_store_is_exit_2(state: str, tmp_path: Path) -> None:
    out = tmp_path / "out"
    if state == "empty":
        out.mkdir()
    res = invoke(*STUDY, "--out", out, "--resume")
    assert res.exit_code == 2
    one_line(res.stderr, str(out), "holds no run store", "--resume")
    assert not (out / STORE_NAME).exists()


def _sleeper():
    return subprocess.Popen([sys.executable, "-c", "import time; time.sleep(600)"])


def _lock(out: Path, pid: int, start: str | None) -> None:
    (out / LOCK_NAME).write_text(json.dumps({"host": socket.gethostname(), "pid": pid,
                                             "start": start}))


def test_a_second_writer_is_exit_2_naming_the_holder(good_study, tmp_path) -> None:
    out = _copy(good_study, tmp_path / "out")
    holder = _sleeper()
    try:
        _lock(out, holder.pid, process_start_time(holder.pid))
        before = {p.name: p.read_bytes() for p in out.iterdir()}
        res = invoke(*STUDY, "--out", out, "--overwrite")
        assert res.exit_code == 2
        one_line(res.stderr, f"process {holder.pid}", str(out / LOCK_NAME))
        assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # untouched
    finally:
        holder.kill()
        holder.wait()


@pytest.mark.parametrize("stale", ["dead pid", "pid reused"])
def test_a_stale_lock_is_taken_over(stale: str, good_study, tmp_path) -> None:
    out = _copy(good_study, tmp_path / "out")
    p = _sleeper()
    try:
        if stale == "dead pid":
            p.kill()
            p.wait()
            _lock(out, p.pid, "12345")
        else:  # a live process, but not the one that took the lock (other start time)
            _lock(out, p.pid, str(int(process_start_time(p.pid)) - 1))
        res = invoke(*STUDY, "--out", out, "--resume")
        assert res.exit_code == 0, res.output
        assert not (out / LOCK_NAME).exists()
    finally:
        p.kill()
        p.wait()


def test_two_concurrent_overwrites_leave_one_whole_study(good_study, tmp_path) -> None:
    """The issue's case: two --overwrite runs into one folder; the lock lets one write,
    the other is exit 2, and the folder holds one study's files only."""
    out = _copy(good_study, tmp_path / "out")
    args = [*CLI, *STUDY[:6], "40", *STUDY[7:], "--out", str(out), "--overwrite"]
    a = subprocess.Popen([*args, "--seed", "1"], stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while time.time() < deadline and not (out / LOCK_NAME).exists() and a.poll() is None:
        time.sleep(0.02)
    b = subprocess.run([*args, "--seed", "2"], capture_output=True, text=True, timeout=300,
                       check=False)
    a_err = a.communicate(timeout=300)[1]
    codes = sorted([a.returncode, b.returncode])
    if codes == [0, 0]:
        pytest.skip("the first study ended before the second started (a busy machine)")
    assert codes == [0, 2], (a_err, b.stderr)
    loser = b.stderr if b.returncode == 2 else a_err
    one_line(loser, "another study or sweep is writing there")
    seed = json.loads((out / "study.json").read_text())["seed"]
    meta, rows = read_store(out / STORE_NAME)
    assert meta["seed"] == str(seed) and len(rows) == 40


def test_leftover_temporaries_are_cleaned_on_the_next_start(good_study, tmp_path) -> None:
    out = _copy(good_study, tmp_path / "out")
    left = [".run_0001.k2j3h4ab.tmp.npz", ".study.a8b9c0_x.tmp.json",
            ".runs.zz11zz11.tmp.csv", ".wipservo-write-test.q1w2e3r4",
            ".wipservo-manifest.abcdefgh.tmp.json"]
    for n in left:
        (out / n).write_bytes(b"half")
    mine = [".my_notes", ".config.backup.tmp", ".study.json.tmp", "x.abcdefgh.tmp.npz"]
    for n in mine:
        (out / n).write_text("mine")
    res = invoke(*STUDY, "--out", out, "--resume")
    assert res.exit_code == 0, res.output
    names = {p.name for p in out.iterdir()}
    assert not names & set(left)
    assert all((out / n).read_text() == "mine" for n in mine)


# ----------------------------------------------------------------------------- resume
_KW = {"n_runs": 6, "seed": 5, "perturbations": {"rho0_std": 0.05},
       "base": {"options": {"duration": 0.2}}, "engine": "python", "n_worst": 0,
       "figure": False}


def test_resume_runs_only_the_runs_not_committed(tmp_path: Path, monkeypatch) -> None:
    from wipservo.experiments import execute

    full = st.run_study("balance", "lqr", out_dir=tmp_path / "full", **_KW)
    out = tmp_path / "part"
    st.run_study("balance", "lqr", out_dir=out, **_KW)
    with sqlite3.connect(out / STORE_NAME) as c:  # as if killed after 2 runs
        c.execute("DELETE FROM runs WHERE idx >= 2")
    ran: list[int] = []
    real = execute.run_chunk

    def counting(ctx, jobs):
        ran.extend(j["index"] for j in jobs)
        return real(ctx, jobs)

    monkeypatch.setattr(execute, "run_chunk", counting)
    res = st.run_study("balance", "lqr", out_dir=out, resume=True, **_KW)
    assert sorted(ran) == [2, 3, 4, 5]
    assert res.runs == full.runs


@pytest.mark.parametrize("field,change", [("theta_tol", {"theta_tol": 0.2}),
                                          ("engine", {"engine": "compiled"}),
                                          ("n_runs", {"n_runs": 7})])
def test_resume_with_another_spec_names_the_field(field, change, tmp_path) -> None:
    out = tmp_path / "out"
    st.run_study("balance", "lqr", out_dir=out, **_KW)
    with pytest.raises(ValueError, match=f"{field} = "):
        st.run_study("balance", "lqr", out_dir=out, resume=True, **{**_KW, **change})


def test_resume_checks_the_kind_of_the_store(tmp_path: Path) -> None:
    from wipservo.experiments.sweep import run_sweep

    out = tmp_path / "out"
    run_sweep("balance", "lqr", {"options.rho0": [0.05]}, out_dir=out, engine="python",
              base={"options": {"duration": 0.2}}, figure=False)
    with pytest.raises(ValueError, match="holds a sweep, not a study"):
        st.run_study("balance", "lqr", out_dir=out, resume=True, **_KW)
    with pytest.raises(ValueError, match="holds a sweep, not a study"):
        RunStore(out / STORE_NAME, {}, kind="study")


# ----------------------------------------------------------------------------- atomic
def test_atomic_writer_syncs_before_the_rename_in_the_same_folder(tmp_path, monkeypatch):
    from wipservo import _atomic

    events: list[tuple[str, str]] = []
    real_fsync, real_replace = os.fsync, os.replace

    def fsync(fd):
        events.append(("fsync", os.readlink(f"/proc/self/fd/{fd}")))
        return real_fsync(fd)

    def replace(src, dst):
        events.append(("replace", str(src)))
        return real_replace(src, dst)

    monkeypatch.setattr(os, "fsync", fsync)
    monkeypatch.setattr(os, "replace", replace)
    target = tmp_path / "sub" / "a.json"
    target.parent.mkdir()
    _atomic.write_json(target, {"x": 1})
    kinds = [e[0] for e in events]
    assert "fsync" in kinds and kinds.index("fsync") < kinds.index("replace")
    synced = next(e[1] for e in events if e[0] == "fsync")
    moved = next(e[1] for e in events if e[0] == "replace")
    assert Path(synced) == Path(moved)  # the temporary file itself is synced
    assert Path(moved).parent == target.parent  # same folder: no cross-device rename
    assert json.loads(target.read_text()) == {"x": 1}


def test_errno_of_a_full_disk_in_any_writer_is_exit_2(tmp_path, monkeypatch) -> None:
    """ENOSPC from the atomic writer (figures, tables) is one line naming the file."""
    real = os.replace

    def replace(src, dst):
        if str(dst).endswith("study.json"):
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(src, dst)

    monkeypatch.setattr(os, "replace", replace)
    out = tmp_path / "out"
    res = invoke(*STUDY, "--out", out)
    assert res.exit_code == 2
    one_line(res.stderr, "study.json", "no space left")
    assert len(read_store(out / STORE_NAME)[1]) == 4  # the runs are kept
