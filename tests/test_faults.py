"""Faults a long-running user meets (issue 23): a damaged or full store, a lost worker,
a wrong ``--address``, Ctrl-C under Dask (the output folder: tests/test_out_folder.py).

Each case asserts the exit code, one line, the file or flag named and that nothing of
the user's is lost. Runs use the interpreted engine (no compile) and tiny scenarios.
"""

from __future__ import annotations

import http.server
import os
import signal
import socket
import sqlite3
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from click.testing import CliRunner

from wipservo.cli.main import cli
from wipservo.experiments.store import STORE_NAME, read_store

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


# ----------------------------------------------------------------------------- the store
def _truncate(p: Path) -> None:
    p.write_bytes(p.read_bytes()[:5000])


def _flip_header(p: Path) -> None:
    b = bytearray(p.read_bytes())
    for i in range(4096, 4096 + 64):  # the b-tree page header of the first table
        b[i] ^= 0x5A
    p.write_bytes(bytes(b))


def _replace_png(p: Path) -> None:
    p.write_bytes((p.parent / "study.png").read_bytes())


def _bad_row(p: Path) -> None:
    with sqlite3.connect(p) as c:
        c.execute("UPDATE runs SET row_json = '{bad' WHERE idx = 2")


def _row_of_another_index(p: Path) -> None:
    with sqlite3.connect(p) as c:
        c.execute("UPDATE runs SET row_json = (SELECT row_json FROM runs WHERE idx = 0) "
                  "WHERE idx = 1")


def _other_database(p: Path) -> None:
    p.unlink()
    with sqlite3.connect(p) as c:
        c.execute("CREATE TABLE t (x)")


DAMAGED_STORE = [
    ("truncated", _truncate, "malformed"),
    ("bit-flipped", _flip_header, "malformed"),
    ("replaced by a PNG", _replace_png, "not an SQLite database"),
    ("bad row", _bad_row, "row 2 is not a run row"),
    ("row of another index", _row_of_another_index, "row 1 is not a run row"),
    ("another database", _other_database, "not a wipservo run store"),
]


@pytest.mark.parametrize("name,damage,what", DAMAGED_STORE,
                         ids=[c[0] for c in DAMAGED_STORE])
def test_damaged_store_is_exit_2_naming_file_problem_and_remedy(
        name, damage, what, good_study: Path, tmp_path: Path) -> None:
    out = _copy(good_study, tmp_path / "out")
    damage(out / STORE_NAME)
    before = (out / STORE_NAME).read_bytes()
    res = invoke(*STUDY, "--out", out, "--resume")
    assert res.exit_code == 2, res.output
    line = one_line(res.stderr, str(out / STORE_NAME), what, "--overwrite")
    assert line.startswith("wipservo: error: ")
    assert (out / STORE_NAME).read_bytes() == before  # the evidence is kept
    res = invoke(*STUDY, "--out", out, "--overwrite")  # the remedy works
    assert res.exit_code == 0, res.output


def test_damaged_store_counts_the_runs_still_readable(good_study, tmp_path) -> None:
    out = _copy(good_study, tmp_path / "out")
    b = bytearray((out / STORE_NAME).read_bytes())
    for i in range(4096, 4096 + 64):
        b[i] ^= 0x5A
    (out / STORE_NAME).write_bytes(bytes(b))
    line = one_line(invoke(*STUDY, "--out", out, "--resume").stderr)
    assert "4 committed runs are still readable" in line and ".recover" in line


class _FullConnection:
    """A sqlite3 connection whose writes of runs fail as on a full disk."""

    def __init__(self, conn: sqlite3.Connection) -> None:
        self._c = conn

    def executemany(self, sql: str, data):
        if sql.startswith("INSERT OR REPLACE INTO runs"):
            raise sqlite3.OperationalError("database or disk is full")
        return self._c.executemany(sql, data)

    def __enter__(self):
        return self._c.__enter__()

    def __exit__(self, *exc):
        return self._c.__exit__(*exc)

    def __getattr__(self, name: str):
        return getattr(self._c, name)


def test_full_disk_in_the_store_is_exit_2_naming_path_and_space(tmp_path, monkeypatch):
    from wipservo.experiments import store

    real = sqlite3.connect
    monkeypatch.setattr(store.sqlite3, "connect",
                        lambda *a, **k: _FullConnection(real(*a, **k)))
    out = tmp_path / "out"
    res = invoke(*STUDY, "--out", out)
    assert res.exit_code == 2, res.output
    line = one_line(res.stderr, str(out / STORE_NAME), "no space left", "free",
                    "need about", "--resume")
    assert "the remaining 4 runs" in line


def test_full_disk_on_a_real_small_filesystem(tmp_path: Path) -> None:
    """A 96 kB tmpfs (root only; skipped elsewhere): exit 2 naming a file and the lack
    of space, whichever writer meets it first; what was committed stays readable."""
    mnt = tmp_path / "small"
    mnt.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=96k", "tmpfs", str(mnt)],
                       capture_output=True, check=False)
    if r.returncode != 0:
        pytest.skip("cannot mount a tmpfs here")
    try:
        out = mnt / "out"
        p = subprocess.run([*CLI, *STUDY[:6], "120", *STUDY[7:], "--chunk-size", "4",
                            "--out", str(out)], capture_output=True, text=True, timeout=600,
                           check=False)
        assert p.returncode == 2, p.stderr
        line = one_line(p.stderr, "no space left", str(out))
        assert line.startswith("wipservo: error: ")
        if (out / STORE_NAME).exists():
            try:
                read_store(out / STORE_NAME)
            except ValueError as exc:  # damaged is allowed only with a one-line reason
                assert "damaged" in str(exc)
    finally:
        subprocess.run(["umount", str(mnt)], check=False)


# ----------------------------------------------------------------------------- lost worker
_KILL: dict[str, Path | None] = {"marker": None}


def _kill_chunk(ctx, jobs):
    """``run_chunk`` whose worker dies by SIGKILL on the chunk holding run 0 (once if
    ``_KILL["marker"]`` is a path: the file records that it happened). Module level:
    the pool pickles it by name."""
    from wipservo.experiments.execute import _run_chunk_for_tests

    marker = _KILL["marker"]
    if any(j["index"] == 0 for j in jobs) and (marker is None or not marker.exists()):
        if marker is not None:
            marker.write_text("killed")
        os.kill(os.getpid(), signal.SIGKILL)
    return _run_chunk_for_tests(ctx, jobs)


def _killer(monkeypatch, marker: Path | None) -> None:
    from wipservo.experiments import execute

    monkeypatch.setitem(_KILL, "marker", marker)
    monkeypatch.setattr(execute, "_run_chunk_for_tests", execute.run_chunk, raising=False)
    monkeypatch.setattr(execute, "run_chunk", _kill_chunk)


def test_a_lost_worker_is_retried_once(tmp_path: Path, monkeypatch, good_study,
                                       caplog) -> None:
    marker = tmp_path / "killed"
    _killer(monkeypatch, marker)
    out = tmp_path / "out"
    res = invoke(*STUDY, "--jobs", "2", "--chunk-size", "1", "--out", out)
    assert res.exit_code == 0, res.output
    assert marker.exists(), "the worker was not killed"
    said = " ".join(r.getMessage() for r in caplog.records)
    assert "killed by SIGKILL" in said and "again in a fresh pool" in said, said
    assert read_store(out / STORE_NAME)[1] == read_store(good_study / STORE_NAME)[1]


def test_a_worker_lost_twice_says_resume_continues(tmp_path: Path, monkeypatch) -> None:
    _killer(monkeypatch, None)
    out = tmp_path / "out"
    res = invoke(*STUDY, "--jobs", "2", "--chunk-size", "1", "--out", out)
    assert res.exit_code == 3, res.output
    line = [ln for ln in res.stderr.splitlines() if ln.startswith("wipservo: error:")]
    assert len(line) == 1 and "Traceback" not in res.output
    assert "SIGKILL" in line[0] and "twice" in line[0] and "--resume continues" in line[0]
    assert str(out / STORE_NAME) in line[0]
    n = len(read_store(out / STORE_NAME)[1])
    assert f"{n} runs are committed" in line[0]


# ----------------------------------------------------------------------------- --address
class _Quiet(http.server.BaseHTTPRequestHandler):
    def log_message(self, *a) -> None:
        pass


def _http_server():
    srv = http.server.ThreadingHTTPServer(("127.0.0.1", 0), _Quiet)
    threading.Thread(target=srv.serve_forever, daemon=True).start()
    return srv, srv.server_address[1]


def _http_400_peer():
    """Answers 'HTTP/1.1 400 Bad Request' at once on every connection."""
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen()

    def serve() -> None:
        while True:
            try:
                c, _ = s.accept()
            except OSError:
                return
            with c:
                c.sendall(b"HTTP/1.1 400 Bad Request\r\nContent-Length: 0\r\n\r\n")

    threading.Thread(target=serve, daemon=True).start()
    return s, s.getsockname()[1]


def _closed_port() -> int:
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


@pytest.mark.parametrize("peer,what", [("http", "an HTTP server answered"),
                                       ("http400", "HTTP/1.1 400 Bad Request"),
                                       ("closed", "connection refused")])
@pytest.mark.parametrize("cmd", ["study", "sweep"])
def test_wrong_address_is_exit_2_before_any_file(peer: str, what: str, cmd: str,
                                                 tmp_path: Path) -> None:
    pytest.importorskip("dask.distributed")
    srv = None
    if peer == "http":
        srv, port = _http_server()
    elif peer == "http400":
        srv, port = _http_400_peer()
    else:
        port = _closed_port()
    address = f"tcp://127.0.0.1:{port}"
    out = tmp_path / "out"
    args = (STUDY if cmd == "study" else
            ["sweep", "balance", "--grid", "options.rho0=0.05:0.1:2", "--plant", "lqr",
             "--set", "options.duration=0.2", "--no-progress", "--engine", "python"])
    try:
        p = subprocess.run([*CLI, *args, "--scheduler", "dask", "--address", address,
                            "--out", str(out)], capture_output=True, text=True, timeout=120,
                           check=False)
    finally:
        if srv is not None:
            (srv.shutdown() if peer == "http" else srv.close())
    assert p.returncode == 2, p.stderr
    one_line(p.stderr, f"--address {address!r}", what)
    assert not (out / STORE_NAME).exists()
    assert not out.exists() or not [x for x in out.iterdir()]


def test_address_needs_the_dask_scheduler() -> None:
    res = invoke(*STUDY, "--address", "tcp://127.0.0.1:1")
    assert res.exit_code == 2
    one_line(res.stderr, "--address", "--scheduler dask")


# ----------------------------------------------------------------------------- Ctrl-C
def _own_group_default_sigint() -> None:
    os.setpgrp()
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_ctrl_c_under_dask_is_exit_130_and_quiet(tmp_path: Path) -> None:
    pytest.importorskip("dask.distributed")
    out = tmp_path / "out"
    args = [*CLI, "study", "--scenario", "balance", "--plant", "lqr", "--runs", "400",
            "--no-progress", "--set", "options.duration=1", "--engine", "python",
            "--scheduler", "dask", "--jobs", "2", "--chunk-size", "2", "--out", str(out)]
    for _attempt in range(3):
        # Ctrl-C as from a terminal: SIGINT to the whole process group (the workers
        # too), with the default disposition (tests/test_study_store.py)
        p = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                             text=True, preexec_fn=_own_group_default_sigint)
        deadline = time.time() + 300
        n = 0
        while time.time() < deadline and p.poll() is None and n < 4:
            try:
                n = len(read_store(out / STORE_NAME)[1])
            except (OSError, ValueError):
                pass
            time.sleep(0.1)
        if p.poll() is not None:
            err = p.communicate()[1]
            pytest.fail(f"the study ended before Ctrl-C: {p.returncode} {err}")
        os.killpg(p.pid, signal.SIGINT)
        _, err = p.communicate(timeout=120)
        if p.returncode == 0:  # pragma: no cover - it finished first on a busy machine
            continue
        break
    assert p.returncode == 130, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) <= 2 and "Traceback" not in err, err
    assert 0 < len(read_store(out / STORE_NAME)[1]) < 400


