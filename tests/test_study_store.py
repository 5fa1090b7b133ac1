"""Durable studies: the run store, resume after SIGINT/SIGKILL, batch rows, schedulers."""

from __future__ import annotations

import errno
import json
import os
import random
import signal
import sqlite3
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

from wipservo.experiments import study as st
from wipservo.experiments.execute import run_chunk
from wipservo.experiments.store import STORE_NAME, RunStore, read_store

PERT = {"pixel_std": [0.0, 1.0], "latency_frames": [0, 1], "x0_std": 0.05}
CLI = [sys.executable, "-c", "from wipservo.cli.main import main; main()"]


def _jobs(dists: dict, seed: int, n: int) -> list[dict]:
    out = []
    for i, c in enumerate(np.random.SeedSequence(seed).spawn(n)):
        v, s = st.sample_run_values(dists, c)
        out.append({"index": i, "seed": s, "values": v})
    return out


@pytest.mark.parametrize(("scenario", "plant", "pert"), [
    ("annulus", "pfl", {**PERT, "dropout": [0.0, 0.2]}),
    ("annulus", "kinematic", PERT),
    ("balance", "lqr", {"rho0_std": 0.2, "gyro_std": 0.01}),
])
def test_batch_row_equals_the_recorded_run(scenario: str, plant: str, pert: dict) -> None:
    """The row from the final episode state (batch, no recording) equals the row computed
    from the recorded run (annulus_metrics / scenario_metrics), in both engines."""
    jobs = _jobs(st.parse_perturbations(pert), 3, 4)
    ctx = {"scenario": scenario, "plant": plant, "base": {}, "engine": "auto",
           "theta_tol": 0.1}
    batch = run_chunk(ctx, jobs)
    interp = run_chunk({**ctx, "engine": "python"}, jobs)
    assert {r["engine"] for r in batch} == {"compiled"}
    for job, rb, ri in zip(jobs, batch, interp, strict=True):
        res = st.run_one(scenario, plant, job["values"], job["seed"], engine="compiled")
        assert st._row(scenario, job["index"], job["seed"], res, job["values"]) == rb
        assert {**ri, "engine": "compiled"} == rb
    if scenario == "annulus":
        assert all(r["min_dots_in_image"] is not None for r in batch)


def test_chunking_and_schedulers_do_not_change_a_bit() -> None:
    kw = {"n_runs": 10, "seed": 11, "perturbations": PERT}
    serial = st.run_study("annulus", "pfl", **kw).runs
    assert st.run_study("annulus", "pfl", chunk_size=3, **kw).runs == serial
    assert st.run_study("annulus", "pfl", n_jobs=2, chunk_size=1, **kw).runs == serial
    pytest.importorskip("dask.distributed")
    assert st.run_study("annulus", "pfl", n_jobs=2, chunk_size=4, scheduler="dask",
                        **kw).runs == serial


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _children(pid: int) -> list[int]:
    out = []
    for p in Path("/proc").iterdir():
        if p.name.isdigit():
            try:
                stat = (p / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(p.name))
    return out


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


STUDY_ARGS = ["study", "--scenario", "annulus", "--plant", "kinematic", "--runs", "60",
              "--seed", "4", "--perturb", "pixel_std=[0,1]", "--perturb",
              "latency_frames=[0,1]", "--worst", "1", "--no-progress", "--chunk-size", "2"]


@pytest.fixture(scope="module")
def reference_rows(tmp_path_factory: pytest.TempPathFactory) -> list[dict]:
    d = tmp_path_factory.mktemp("ref")
    subprocess.run([*CLI, *STUDY_ARGS, "--out", str(d)], check=True, capture_output=True)
    return json.loads((d / "study.json").read_text())["runs"]


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL])
def test_killed_study_resumes_to_the_identical_result(tmp_path: Path, sig: int,
                                                      reference_rows: list[dict]) -> None:
    rng = random.Random(sig)
    for attempt in range(3):
        out = tmp_path / f"study{attempt}"
        # Ctrl-C as from a terminal: a test run started in the background (``cmd &``)
        # ignores SIGINT, and a child would inherit that and ignore the signal
        p = subprocess.Popen([*CLI, *STUDY_ARGS, "--jobs", "2", "--out", str(out)],
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                             preexec_fn=_default_sigint)
        # generous: workers may compile their kernels first on a cold, loaded machine
        deadline = time.time() + 400
        while time.time() < deadline and not (out / STORE_NAME).exists():
            time.sleep(0.05)
        committed = 0
        target = rng.randint(4, 20)  # well before the end (60 runs)
        while time.time() < deadline and p.poll() is None and committed < target:
            try:
                committed = len(read_store(out / STORE_NAME)[1])
            except (sqlite3.Error, FileNotFoundError):
                pass
            time.sleep(0.02)
        workers = _children(p.pid)
        t_signal = time.time()
        p.send_signal(sig)
        rc = p.wait(30)
        if rc == 0:
            # the whole study (about a second) ended before the signal (this process was
            # descheduled on a busy machine): its results were written before the signal,
            # not after it (a signal that was ignored)
            assert (out / "study.json").stat().st_mtime <= t_signal, "Ctrl-C was ignored"
            assert json.loads((out / "study.json").read_text())["runs"] == reference_rows
            continue
        break
    else:
        pytest.fail("the study ended before the signal in 3 attempts")
    assert workers, "the study runs worker processes"
    assert rc == (130 if sig == signal.SIGINT else -signal.SIGKILL)
    t0 = time.time()
    while any(_alive(w) for w in workers) and time.time() - t0 < 10:
        time.sleep(0.1)
    assert not [w for w in workers if _alive(w)], "a worker outlived its parent"
    meta, rows = read_store(out / STORE_NAME)
    assert 0 < len(rows) < 60
    assert rows == [r for r in reference_rows if r["index"] in {x["index"] for x in rows}]
    assert not (out / "study.json").exists()
    r = subprocess.run([*CLI, *STUDY_ARGS, "--out", str(out)], capture_output=True, text=True)
    assert r.returncode == 2 and "--resume" in r.stderr
    subprocess.run([*CLI, *STUDY_ARGS, "--jobs", "2", "--out", str(out), "--resume"],
                   check=True, capture_output=True)
    assert json.loads((out / "study.json").read_text())["runs"] == reference_rows
    assert len(read_store(out / STORE_NAME)[1]) == 60


_WRITER = """
import sys
from wipservo.experiments.store import RunStore
s = RunStore(sys.argv[1], {"k": 1})
row = {"index": 0, "seed": 1, "status": "done", "outcome": "success", "success": True,
       "values": {"a": 0.5}, "message": "x" * 2000}
i = 0
print("ready", flush=True)
while True:
    s.add([{**row, "index": i + j} for j in range(500)])
    i += 500
"""


def test_store_is_valid_after_a_kill_during_a_commit(tmp_path: Path) -> None:
    db = tmp_path / STORE_NAME
    p = subprocess.Popen([sys.executable, "-c", _WRITER, str(db)], stdout=subprocess.PIPE)
    assert p.stdout is not None and p.stdout.readline().strip() == b"ready"
    time.sleep(random.Random(7).uniform(0.3, 1.0))
    p.kill()
    p.wait()
    conn = sqlite3.connect(db)
    assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    n = conn.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
    conn.close()
    assert n > 0 and n % 500 == 0  # whole transactions only
    with RunStore(db, {"k": 1}) as s:
        assert len(s) == n
    with pytest.raises(ValueError, match="another study"):
        RunStore(db, {"k": 2})


def test_read_only_out_fails_before_the_first_run(tmp_path: Path, monkeypatch) -> None:
    # tests run as root, which ignores permissions: simulate the error
    def denied(*a, **k):
        raise PermissionError(errno.EACCES, "Permission denied")

    def no_run(*a, **k):
        raise AssertionError("a run started")

    monkeypatch.setattr(tempfile, "mkstemp", denied)
    monkeypatch.setattr("wipservo.experiments.execute.run_chunk", no_run)
    from wipservo._atomic import OutputError

    with pytest.raises(OutputError, match="cannot write"):
        st.run_study("annulus", "kinematic", n_runs=3, out_dir=tmp_path / "ro")


def test_overwrite_replaces_a_previous_study(tmp_path: Path) -> None:
    kw = {"n_runs": 4, "seed": 1, "perturbations": {"pixel_std": 0.5}}
    st.run_study("annulus", "kinematic", out_dir=tmp_path, n_worst=2, **kw)
    (tmp_path / "run_0099.npz").write_bytes(b"old")
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(ValueError, match="--resume"):
        st.run_study("annulus", "kinematic", out_dir=tmp_path, **kw)
    res = st.run_study("annulus", "kinematic", out_dir=tmp_path, n_worst=1, overwrite=True,
                       **{**kw, "seed": 2})
    names = sorted(p.name for p in tmp_path.iterdir())
    assert "run_0099.npz" not in names and "notes.txt" in names
    assert [n for n in names if n.startswith("run_")] == [f"run_{res.worst[0]:04d}.npz"]
    assert json.loads((tmp_path / "study.json").read_text())["seed"] == 2


def test_dataframe_dtypes_and_parquet(tmp_path: Path) -> None:
    pd = pytest.importorskip("pandas")
    pytest.importorskip("pyarrow")
    res = st.run_study("annulus", "kinematic", n_runs=5, seed=3, out_dir=tmp_path,
                       perturbations={"pixel_std": [0.0, 1.0], "latency_frames": [0, 2]},
                       export=("parquet",), n_worst=0)
    df = res.to_dataframe()
    assert len(df) == 5
    assert str(df["index"].dtype) == "int64" and str(df["seed"].dtype) == "uint64"
    assert isinstance(df["status"].dtype, pd.CategoricalDtype)
    assert df["success"].dtype == bool
    assert df["completion_time"].dtype == np.float64
    assert str(df["switches"].dtype) == "Int64" and str(df["fov_kept"].dtype) == "boolean"
    assert df["latency_frames"].dtype == np.int64 and df["pixel_std"].dtype == np.float64
    loaded = st.load_study(tmp_path).to_dataframe()
    pd.testing.assert_frame_equal(loaded, df)
    pq = pd.read_parquet(tmp_path / "runs.parquet")
    assert len(pq) == 5 and list(pq["seed"]) == list(df["seed"])
    assert os.path.exists(tmp_path / STORE_NAME)


def test_start_pose_sweep_writes_its_heatmap_and_store(tmp_path: Path) -> None:
    from wipservo.experiments.sweep import parse_grid, run_sweep

    grid = parse_grid(["task.r0=1.8:4.2:4", "task.theta0=-2.4:2.4:4"])
    res = run_sweep("annulus", "kinematic", grid, out_dir=tmp_path, n_jobs=2)
    assert len(res.runs) == 16 and len(res.points()) == 16
    png = (tmp_path / "sweep.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    meta, rows = read_store(tmp_path / STORE_NAME)
    assert meta["kind"] == "sweep" and rows == res.runs
    assert {(r["values"]["task.r0"], r["values"]["task.theta0"]) for r in rows} == {
        (a, b) for a in grid["task.r0"] for b in grid["task.theta0"]}
    with pytest.raises(ValueError, match="START:STOP:N"):
        parse_grid(["task.r0=1:2"])


def test_balance_sweep_region_of_attraction(tmp_path: Path) -> None:
    from wipservo.experiments.sweep import run_sweep

    res = run_sweep("balance", "lqr", {"options.rho0": [0.05, 0.6], "start.rhodot0":
                                       [0.0, 3.0]}, out_dir=tmp_path,
                    base={"options": {"duration": 2.0}})
    pts = {(p["options.rho0"], p["start.rhodot0"]): p["success_rate"] for p in res.points()}
    assert pts[(0.05, 0.0)] == 1.0 and pts[(0.6, 3.0)] == 0.0
    assert (tmp_path / "sweep.png").is_file()
