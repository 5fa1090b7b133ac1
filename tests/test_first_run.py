"""The first run on a fresh install (issue 20, item 1): interpreted now, the loop compiled
in the background for the runs that follow (:mod:`wipservo.sim.tiering`)."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from wipservo.sim import SimConfig, tiering


class _Rendered:
    class image:  # noqa: N801 - stands in for ImageParams
        rendered = True


@pytest.fixture
def cold(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """The loop kernel reported cold; background starts recorded, none spawned."""
    import wipservo.sim.precompile as pre

    started: list[int] = []
    monkeypatch.setattr(pre, "cold_kernels", lambda: ["episode", "batch"])
    monkeypatch.setattr(tiering, "start_background_compile",
                        lambda: started.append(1) or 4242)
    return started


def test_only_inside_first_run(cold: list[int]) -> None:
    cfg = SimConfig(duration=150.0)
    assert not tiering.interpret_cold_run(cfg, (0.0, 0.0))
    assert cold == []
    with tiering.first_run():
        assert tiering.interpret_cold_run(cfg, (0.0, 0.0))
    assert cold == [1]
    assert not tiering.interpret_cold_run(cfg, (0.0, 0.0))  # the block has ended


def test_a_long_or_rendered_run_compiles_first(cold: list[int]) -> None:
    long = SimConfig(duration=tiering.COMPILE_S / tiering.INTERPRETED_S_PER_STEP * 1e-3 * 1.01)
    with tiering.first_run():
        assert not tiering.interpret_cold_run(long, (0.0, 0.0))
        assert not tiering.interpret_cold_run(SimConfig(duration=5.0), _Rendered())
    assert cold == []


def test_a_warm_loop_runs_compiled(monkeypatch: pytest.MonkeyPatch) -> None:
    import wipservo.sim.precompile as pre

    monkeypatch.setattr(pre, "cold_kernels", lambda: ["camera"])
    monkeypatch.setattr(tiering, "start_background_compile", lambda: pytest.fail("spawned"))
    with tiering.first_run():
        assert not tiering.interpret_cold_run(SimConfig(duration=5.0), (0.0, 0.0))


def test_the_lock_keeps_one_background_compile(tmp_path: Path,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    fcntl = pytest.importorskip("fcntl")
    lock = tmp_path / "x.lock"
    monkeypatch.setattr(tiering, "lock_path", lambda: lock)
    spawned: list[list[str]] = []
    monkeypatch.setattr(tiering.subprocess, "Popen",
                        lambda argv, **kw: spawned.append(argv) or type("P", (), {"pid": 7}))
    with open(lock, "a+") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)  # a compile at work
        assert tiering.start_background_compile() is None
    assert tiering.start_background_compile() == 7
    assert spawned == [[sys.executable, "-m", "wipservo.sim.tiering", str(lock)]]


def test_waiting_for_the_background_compile(tmp_path: Path,
                                            monkeypatch: pytest.MonkeyPatch) -> None:
    fcntl = pytest.importorskip("fcntl")
    lock = tmp_path / "x.lock"
    monkeypatch.setattr(tiering, "lock_path", lambda: lock)
    with open(lock, "a+") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)  # a compile at work: the wait runs out
        t0 = time.monotonic()
        assert tiering.wait_for_background_compile(timeout=0.3, poll=0.05) is False
        assert time.monotonic() - t0 >= 0.3
    assert tiering.wait_for_background_compile(timeout=0.3, poll=0.05) is True


def _wipservo(args: list[str], env: dict[str, str]) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "wipservo", *args], capture_output=True,
                          text=True, env=env, timeout=1800)


def test_cold_cli_run_is_interpreted_with_the_same_result(tmp_path: Path) -> None:
    """A fresh cache: ``wipservo run`` says so, runs interpreted, starts the background
    compile (killed here), and prints what the compiled engine prints."""
    args = ["run", "--scenario", "annulus", "--plant", "pfl", "--json",
            "--set", "task.duration=3", "--set", "sensors.gyro_std=0.01"]
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache"), "PYTHONHASHSEED": "0"}
    env.pop("WIPSERVO_ENGINE", None)
    cold = _wipservo(args, env)
    pid = None
    try:
        assert cold.returncode == 1, cold.stderr  # the 3 s limit: timeout
        assert "this run takes the interpreted tick" in cold.stderr, cold.stderr
        assert "compiles it for the runs that follow" in cold.stderr
        m = re.search(r"while process (\d+) compiles", cold.stderr)
        assert m, cold.stderr
        pid = int(m.group(1))
        warm_env = {k: v for k, v in env.items() if k != "NUMBA_CACHE_DIR"}
        warm = _wipservo([*args, "--engine", "compiled"], warm_env)
        a, b = json.loads(cold.stdout), json.loads(warm.stdout)
        assert a["status"] == b["status"] == "timeout"
        assert a["engine"] == "python" and b["engine"] == "compiled"
        assert a["message"] == b["message"] and a["metrics"] == b["metrics"]
    finally:
        if pid is not None:
            for _ in range(50):  # the child may still be importing
                try:
                    os.killpg(pid, signal.SIGKILL)
                    break
                except ProcessLookupError:
                    break
                except PermissionError:
                    time.sleep(0.1)
