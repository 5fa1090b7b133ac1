"""Chunked execution of study and sweep runs: in process, a process pool, or Dask.

A *job* is one run: ``{"index", "seed", "values"}`` and optionally ``"base"`` (the
scenario tables of a sweep point). A *chunk* is a list of jobs; :func:`run_chunk` runs
it through the compiled batch of the single loop (:func:`wipservo.sim.compiled.
run_batch_packed`, lanes = runs) where every component compiles, and through the
interpreted loop (:class:`wipservo.sim.Simulator`) otherwise. Each run's row comes from
its final episode state ``X`` only (the running statistics of
:mod:`wipservo.sim.layout`), the same in both modes, so neither the chunking nor the
scheduler changes a bit of any row. A run on the MuJoCo plant (interpreted only) adds
its plant's diagnostics (:func:`wipservo.experiments.physics.plant_row`: max wheel
slip, slip flag, max |roll|, tipped) to its row.

Schedulers
----------
``processes``
    A local :class:`concurrent.futures.ProcessPoolExecutor` with ``n_jobs`` workers
    (``n_jobs = 1``: in this process). The workers end with their parent, even when it
    is killed with SIGKILL (``PR_SET_PDEATHSIG`` and a parent watchdog).
``dask``
    Chunks as ``dask.distributed`` tasks: a ``LocalCluster`` of ``n_jobs`` single-
    threaded worker processes on 127.0.0.1, or an existing scheduler at ``address``.
"""

from __future__ import annotations

import math
import os
import threading
from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import Any

import numpy as np

from ..errors import InputError

__all__ = ["SCHEDULERS", "run_chunk", "chunked", "execute", "default_chunk_size",
           "WorkerLostError", "check_address"]

SCHEDULERS = ("processes", "dask")


class WorkerLostError(RuntimeError):
    """A worker process died (e.g. killed by the out-of-memory killer) twice."""


# --------------------------------------------------------------------------- one chunk
def _interpreted(b: Mapping[str, Any]) -> tuple[str, str, np.ndarray]:
    from ..sim import Simulator

    kw: dict[str, Any] = {}
    if b["sensors"] is not None:
        kw["sensors"] = b["sensors"]
    sim = Simulator(b["plant"], b["controller"], b["reference"], b["config"], **kw)
    res = sim.run(b["state0"])
    return res.status, res.message, sim.episode_state


def run_chunk(ctx: Mapping[str, Any], jobs: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Run one chunk of jobs; their rows, in job order.

    Parameters
    ----------
    ctx : mapping
        ``scenario``, ``plant``, ``base``, ``engine`` and ``theta_tol`` of the study.
    jobs : sequence of mapping
        ``index``, ``seed``, ``values`` and optionally ``base`` (overrides ``ctx``).

    Returns
    -------
    list of dict
        One row per job (:func:`wipservo.experiments.study.state_row`).
    """
    from ..sim.compiled import run_batch_packed
    from ..sim.pack import NotCompilableError, build_episode
    from ..sim.result import STATUSES
    from .physics import plant_row
    from .study.scoring import _build, state_row

    scenario, plant, engine = ctx["scenario"], ctx["plant"], ctx["engine"]
    out: list[dict[str, Any] | None] = [None] * len(jobs)
    lanes: dict[int, list[tuple[int, Any, Any, Mapping[str, Any]]]] = {}
    for i, job in enumerate(jobs):
        b = _build(scenario, plant, job.get("base", ctx["base"]), job["values"], job["seed"])
        if engine != "python":
            ep = build_episode(b["plant"], b["controller"], b["reference"], b["config"],
                               b["sensors"])
            reason = ep.compile_reason()
            if reason is None:
                lanes.setdefault(id(ep.jit_controller), []).append((i, ep, b, job))
                continue
            if engine == "compiled":
                raise NotCompilableError(reason)
        status, message, X = _interpreted(b)
        row = state_row(scenario, job, status, message, X, b, ctx["theta_tol"], "python")
        row.update(plant_row(b["plant"]))  # MuJoCo: slip, roll, tipped; analytic: nothing
        out[i] = row
    for group in lanes.values():
        eps = [g[1] for g in group]
        S0 = np.array([g[2]["state0"] for g in group], dtype=float)
        res = run_batch_packed(eps, S0, [g[3]["seed"] for g in group],
                               durations=[g[2]["config"].duration for g in group],
                               parallel=False)
        for lane, (i, _ep, b, job) in enumerate(group):
            X = res.episode_state[lane]
            out[i] = state_row(scenario, job, STATUSES[int(res.status_code[lane])],
                               str(res.message[lane]), X, b, ctx["theta_tol"], "compiled")
    return [r for r in out if r is not None]


# --------------------------------------------------------------------------- chunking
def default_chunk_size(n_runs: int, n_workers: int) -> int:
    """About four chunks per worker, 1 to 64 runs each."""
    return int(min(64, max(1, math.ceil(n_runs / (4 * max(1, n_workers))))))


def chunked(jobs: Sequence[Mapping[str, Any]], size: int) -> list[list[Mapping[str, Any]]]:
    """Consecutive chunks of ``size`` jobs (the last may be shorter)."""
    return [list(jobs[i:i + size]) for i in range(0, len(jobs), size)]


# --------------------------------------------------------------------------- workers
def _watch_parent(ppid: int) -> None:
    import time

    while True:
        if os.getppid() != ppid:
            os._exit(1)
        time.sleep(0.5)


def worker_init() -> None:
    """Process-pool worker set-up: Ctrl-C goes to the parent; die with the parent.

    On Linux the kernel sends SIGKILL to the worker when its parent dies
    (``prctl(PR_SET_PDEATHSIG)``); a daemon thread that watches the parent id covers
    the other platforms and the case of a parent thread ending first.
    """
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    ppid = os.getppid()
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass
    if os.getppid() != ppid:  # the parent died before prctl
        os._exit(1)
    threading.Thread(target=_watch_parent, args=(ppid,), daemon=True).start()


def _stop_pool(ex: Any) -> None:
    procs = list((getattr(ex, "_processes", None) or {}).values())
    ex.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        if p.is_alive():
            p.terminate()
    for p in procs:
        p.join(timeout=5)


# --------------------------------------------------------------------------- schedulers
def execute(ctx: Mapping[str, Any], chunks: Sequence[Sequence[Mapping[str, Any]]], *,
            scheduler: str = "processes", n_jobs: int = 1, address: str | None = None,
            on_start: Callable[[str], None] | None = None
            ) -> Iterator[list[dict[str, Any]]]:
    """Run chunks; yield each chunk's rows as it finishes (in completion order).

    Parameters
    ----------
    ctx : mapping
        As for :func:`run_chunk`.
    chunks : sequence of sequence of mapping
        The chunks (:func:`chunked`).
    scheduler : {"processes", "dask"}
    n_jobs : int
        Local workers (``processes``, or the ``LocalCluster`` of ``dask``).
    address : str, optional
        ``tcp://HOST:PORT`` of an existing Dask scheduler (``dask`` only).
    on_start : callable, optional
        Called with a one-line description of where the chunks run.
    """
    if scheduler not in SCHEDULERS:
        raise InputError(f"scheduler = {scheduler!r}: allowed {', '.join(SCHEDULERS)}")
    if address is not None and scheduler != "dask":
        raise InputError(f"address = {address!r}: needs scheduler = 'dask'")
    if not chunks:
        return
    if scheduler == "dask":
        yield from _execute_dask(ctx, chunks, n_jobs, address, on_start)
        return
    if n_jobs == 1:
        for ch in chunks:
            yield run_chunk(ctx, ch)
        return
    yield from _execute_pool(ctx, chunks, n_jobs)


def _exit_reason(procs: Sequence[Any]) -> str:
    import time

    t_end = time.monotonic() + 2.0
    while time.monotonic() < t_end and not any(p.exitcode for p in procs):
        for p in procs:
            p.join(timeout=0.05)  # reap the dead one (its exit code)
    codes = sorted({p.exitcode for p in procs if p.exitcode not in (None, 0)})
    if not codes:
        return "a worker process ended unexpectedly"
    sig = [-c for c in codes if c < 0]
    if len(sig) > 1 and 15 in sig:  # the pool ends the others with SIGTERM
        sig.remove(15)
    if sig:
        import signal

        names = ", ".join(signal.Signals(s).name if s in signal.Signals._value2member_map_
                          else str(s) for s in sig)
        hint = " (perhaps the out-of-memory killer)" if 9 in sig else ""
        return f"a worker process was killed by {names}{hint}"
    return f"a worker process exited with code {codes[0]}"


def _execute_pool(ctx: Mapping[str, Any], chunks: Sequence[Sequence[Mapping[str, Any]]],
                  n_jobs: int) -> Iterator[list[dict[str, Any]]]:
    """The process pool; a pool broken by a lost worker is replaced once and the
    chunks not yet finished run again (their rows are the same bits)."""
    import logging
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

    pending = dict(enumerate(chunks))
    lost = 0
    while pending:
        ex = ProcessPoolExecutor(max_workers=min(n_jobs, len(pending)),
                                 mp_context=mp.get_context("fork"), initializer=worker_init)
        procs: list[Any] = []
        try:
            futs = {ex.submit(run_chunk, ctx, ch): i for i, ch in pending.items()}
            procs = list((getattr(ex, "_processes", None) or {}).values())
            for fut in as_completed(futs):
                rows = fut.result()
                del pending[futs[fut]]
                yield rows
        except BrokenProcessPool:
            procs = procs or list((getattr(ex, "_processes", None) or {}).values())
            reason = _exit_reason(procs)  # before the others are ended (SIGTERM)
            _stop_pool(ex)
            lost += 1
            if lost > 1:
                raise WorkerLostError(f"{reason}, twice; {len(pending)} of {len(chunks)} "
                                      "chunks did not finish") from None
            logging.getLogger("wipservo").warning(
                "%s; running its %d unfinished chunks again in a fresh pool", reason,
                len(pending))
            continue
        except BaseException:  # Ctrl-C, a failed run, or the consumer stopped: end the workers
            _stop_pool(ex)
            raise
        ex.shutdown()


def _execute_dask(ctx: Mapping[str, Any], chunks: Sequence[Sequence[Mapping[str, Any]]],
                  n_jobs: int, address: str | None,
                  on_start: Callable[[str], None] | None) -> Iterator[list[dict[str, Any]]]:
    from .._optional import require

    dd = require("dask.distributed", "scheduler = 'dask'")
    Client, LocalCluster, as_completed = dd.Client, dd.LocalCluster, dd.as_completed
    cluster = None
    if address is None:
        with _sigint_ignored():  # the workers inherit it: Ctrl-C reaches the parent only
            cluster = LocalCluster(n_workers=min(n_jobs, len(chunks)), threads_per_worker=1,
                                   processes=True, host="127.0.0.1", dashboard_address=None,
                                   silence_logs=50)  # CRITICAL: a worker's errors
        # reach the client as the chunk's exception; at a shutdown a worker would log
        # its lost heartbeat (ERROR) with a traceback
        client = Client(cluster)
    else:
        check_address("dask", address)
        try:
            client = Client(address, timeout=HANDSHAKE_TIMEOUT_S)
        except (OSError, TimeoutError) as exc:
            raise InputError(f"--address {address!r}: no Dask scheduler there ({exc})") \
                from None
    if on_start is not None:
        on_start(f"dask scheduler {client.scheduler.address}")
    futs = []
    quiet = False
    try:
        futs = [client.submit(run_chunk, ctx, ch, pure=False) for ch in chunks]
        for fut in as_completed(futs):
            yield fut.result()
    except BaseException:
        quiet = True  # Ctrl-C or a failure: the shutdown's own complaints are noise
        raise
    finally:
        with _quiet_logs(quiet):
            for f in futs:
                f.cancel()
            _close(client)
            if cluster is not None:
                _close(cluster)


def _close(obj: Any) -> None:
    try:
        obj.close()
    except Exception:  # noqa: BLE001 - a shutdown that fails has nothing left to save
        pass


class _sigint_ignored:  # noqa: N801 - a context manager, used as a statement
    """Ignore SIGINT while worker processes are started (main thread only)."""

    def __enter__(self) -> None:
        import signal

        self._old = None
        if threading.current_thread() is threading.main_thread():
            self._old = signal.signal(signal.SIGINT, signal.SIG_IGN)

    def __exit__(self, *exc: object) -> None:
        import signal

        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)


class _quiet_logs:  # noqa: N801
    """Silence Dask's, Tornado's and asyncio's loggers (``on``) for a shutdown."""

    _NAMES = ("distributed", "tornado", "asyncio")

    def __init__(self, on: bool) -> None:
        self.on = on

    def __enter__(self) -> None:
        import logging

        self._old = {}
        if self.on:
            for n in self._NAMES:
                log = logging.getLogger(n)
                self._old[n] = (log.level, log.disabled)
                log.disabled = True

    def __exit__(self, *exc: object) -> None:
        import logging

        for n, (_level, disabled) in self._old.items():
            logging.getLogger(n).disabled = disabled


# --------------------------------------------------------------------------- --address
#: Seconds the address check waits for a Dask scheduler's handshake.
HANDSHAKE_TIMEOUT_S = 10.0


def _looks_like_dask(data: bytes) -> bool:
    """A Dask TCP comm's first message: an 8-byte little-endian byte count, the frame
    lengths, then a msgpack handshake (its keys include ``compression``/``python``)."""
    if len(data) < 8:
        return False
    size = int.from_bytes(data[:8], "little")
    return 0 < size < 2**26 and (b"compression" in data or b"python" in data
                                  or b"pickle-protocol" in data)


def check_address(scheduler: str, address: str | None,
                  timeout: float = HANDSHAKE_TIMEOUT_S) -> None:
    """Check ``--address`` before anything is written: a Dask scheduler must answer there.

    A plain socket connects (within ``timeout``) and reads the first bytes: a Dask
    scheduler sends its handshake at once; a peer that stays silent for a second gets
    an HTTP request line, so that an HTTP server (or anything else) says what it is.

    Raises
    ------
    ValueError
        ``--address`` without ``--scheduler dask``, a malformed address, nothing
        listening, no answer within ``timeout``, or a peer that is not a Dask scheduler
        (the message names the address and what answered).
    """
    import socket
    import time

    if address is None:
        return
    if scheduler != "dask":
        raise InputError(f"--address {address!r}: needs --scheduler dask")
    if not address.startswith(("tcp://", "tls://", "inproc://", "ucx://")):
        raise InputError(f"--address {address!r}: expected tcp://HOST:PORT")
    if not address.startswith("tcp://"):
        return  # tls/ucx/inproc: the client's own handshake (with its timeout) decides
    hostport = address[len("tcp://"):].rstrip("/")
    host, _, port_s = hostport.rpartition(":")
    host = host.strip("[]")
    if not host or not port_s.isdigit() or not 0 < int(port_s) < 65536:
        raise InputError(f"--address {address!r}: expected tcp://HOST:PORT with a port "
                         "in 1..65535")
    where = f"--address {address!r}"
    deadline = time.monotonic() + timeout
    try:
        sock = socket.create_connection((host, int(port_s)), timeout=timeout)
    except ConnectionRefusedError:
        raise InputError(f"{where}: nothing listens there (connection refused); allowed: "
                         "the address a running Dask scheduler prints") from None
    except TimeoutError:
        raise InputError(f"{where}: no answer within {timeout:g} s (connect timed "
                         "out)") from None
    except OSError as exc:
        raise InputError(f"{where}: cannot connect ({exc.strerror or exc})") from None
    data = b""
    probed = False
    try:
        with sock:
            while len(data) < 64:
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                sock.settimeout(min(left, 1.0) if not probed else left)
                try:
                    chunk = sock.recv(256)
                except TimeoutError:
                    if not probed:
                        probed = True
                        sock.sendall(b"GET / HTTP/1.0\r\n\r\n")
                    continue
                if not chunk:
                    break
                data += chunk
                if _looks_like_dask(data) or data.startswith(b"HTTP/"):
                    break
    except OSError as exc:
        raise InputError(f"{where}: the connection failed during the handshake "
                         f"({exc.strerror or exc})") from None
    if _looks_like_dask(data):
        return
    if data.startswith(b"HTTP/"):
        first = data.split(b"\r\n", 1)[0].split(b"\n", 1)[0].decode("latin-1")[:60]
        raise InputError(f"{where}: an HTTP server answered ({first!r}), not a Dask "
                         "scheduler; allowed: the scheduler's tcp:// address (not its "
                         "dashboard)")
    if not data:
        raise InputError(f"{where}: not a Dask scheduler (the peer sent nothing within "
                         f"{timeout:g} s)" if not probed or time.monotonic() >= deadline
                         else f"{where}: not a Dask scheduler (the peer closed the "
                         "connection without a handshake)")
    raise InputError(f"{where}: not a Dask scheduler (it answered {data[:24]!r})")
