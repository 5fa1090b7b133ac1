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

__all__ = ["SCHEDULERS", "run_chunk", "chunked", "execute", "default_chunk_size"]

SCHEDULERS = ("processes", "dask")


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
    from .study import _build, state_row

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
        raise ValueError(f"scheduler = {scheduler!r}: allowed {', '.join(SCHEDULERS)}")
    if address is not None and scheduler != "dask":
        raise ValueError(f"address = {address!r}: needs scheduler = 'dask'")
    if not chunks:
        return
    if scheduler == "dask":
        yield from _execute_dask(ctx, chunks, n_jobs, address, on_start)
        return
    if n_jobs == 1:
        for ch in chunks:
            yield run_chunk(ctx, ch)
        return
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    ex = ProcessPoolExecutor(max_workers=min(n_jobs, len(chunks)),
                             mp_context=mp.get_context("fork"), initializer=worker_init)
    try:
        futs = [ex.submit(run_chunk, ctx, ch) for ch in chunks]
        for fut in as_completed(futs):
            yield fut.result()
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
        cluster = LocalCluster(n_workers=n_jobs, threads_per_worker=1, processes=True,
                               host="127.0.0.1", dashboard_address=None,
                               silence_logs=40)
        client = Client(cluster)
    else:
        if not address.startswith(("tcp://", "tls://", "inproc://", "ucx://")):
            raise ValueError(f"address = {address!r}: expected tcp://HOST:PORT")
        try:
            client = Client(address, timeout=10)
        except OSError as exc:
            raise ValueError(f"address = {address!r}: no Dask scheduler there ({exc})") \
                from None
    if on_start is not None:
        on_start(f"dask scheduler {client.scheduler.address}")
    futs = []
    try:
        futs = [client.submit(run_chunk, ctx, ch, pure=False) for ch in chunks]
        for fut in as_completed(futs):
            yield fut.result()
    finally:
        for f in futs:
            f.cancel()
        client.close()
        if cluster is not None:
            cluster.close()
