"""The study's driver: the jobs, the store, the schedulers."""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ...errors import InputError
from ...params._validate import check_int, check_real
from ..claims import jsonable
from .perturb import _check_applicable, parse_perturbations, sample_run_values
from .results import EXPORTS, STUDY_FORMAT, StudyResult, _worst
from .scoring import _BASE_TABLES, ENGINES, STUDY_SCENARIOS, THETA_TOL, _build, _row, run_one


# --------------------------------------------------------------------------- the study
def _finish_rows(store: Any, rows: dict[int, dict[str, Any]], chunk: list[dict[str, Any]],
                 bar: Any) -> None:
    if store is not None:
        store.add(chunk)  # one transaction per finished chunk
    for r in chunk:
        rows[r["index"]] = r
    bar.update(len(chunk))


def run_jobs(ctx: Mapping[str, Any], jobs: Sequence[Mapping[str, Any]], *, store: Any = None,
             scheduler: str = "processes", n_jobs: int = 1, address: str | None = None,
             chunk_size: int | None = None, progress: bool = False,
             desc: str = "runs") -> list[dict[str, Any]]:
    """Run the jobs not yet in ``store`` in chunks; every row (committed ones included).

    Parameters
    ----------
    ctx : mapping
        ``scenario``, ``plant``, ``base``, ``engine``, ``theta_tol``.
    jobs : sequence of mapping
        ``index``, ``seed``, ``values`` (and ``base`` for a sweep point).
    store : RunStore, optional
        Where finished chunks are committed; its runs are not run again (resume).
    scheduler, n_jobs, address, chunk_size
        :func:`wipservo.experiments.execute.execute`; none of them changes a row.
    progress : bool
        A tqdm bar on stderr, updated as chunks finish.
    """
    from tqdm import tqdm

    from ..execute import chunked, default_chunk_size, execute

    rows: dict[int, dict[str, Any]] = {}
    if store is not None:
        rows = {r["index"]: r for r in store.rows()}
    todo = [j for j in jobs if j["index"] not in rows]
    size = chunk_size or default_chunk_size(len(todo), n_jobs)
    with tqdm(total=len(jobs), initial=len(rows), desc=desc, unit="run",
              disable=not progress, file=sys.stderr) as bar:
        for chunk in execute(ctx, chunked(todo, size), scheduler=scheduler, n_jobs=n_jobs,
                             address=address):
            _finish_rows(store, rows, chunk, bar)
    return [rows[j["index"]] for j in jobs]


def _study_spec(scenario: str, plant: str, n_runs: int, seed: int, dists: Mapping[str, Any],
                base: Mapping[str, Any], engine: str, theta_tol: float) -> dict[str, Any]:
    return {"format": STUDY_FORMAT, "scenario": scenario, "plant": plant, "n_runs": n_runs,
            "seed": str(seed), "perturbations": {k: d.describe() for k, d in dists.items()},
            "base": jsonable(base), "engine": engine, "theta_tol": theta_tol}


def run_study(scenario: str = "annulus", plant: str = "pfl", n_runs: int = 20,
              seed: int = 0, perturbations: Mapping[str, Any] | None = None, *,
              base: Mapping[str, Any] | None = None, out_dir: str | Path | None = None,
              n_worst: int = 3, n_jobs: int = 1, engine: str = "auto",
              theta_tol: float = THETA_TOL, progress: bool = False,
              figure: bool = True, resume: bool = False, overwrite: bool = False,
              scheduler: str = "processes", address: str | None = None,
              chunk_size: int | None = None, export: Sequence[str] = ()) -> StudyResult:
    """Run ``n_runs`` seeded runs of a scenario under perturbations.

    Parameters
    ----------
    scenario : {"annulus", "balance", "constant_velocity"}
    plant : str
        ``kinematic``, ``lqr`` or ``pfl`` (annulus); ``lqr`` or ``pfl`` (balance).
    n_runs : int
        Number of runs (>= 1).
    seed : int
        Study seed; run ``i`` uses ``SeedSequence(seed).spawn(n_runs)[i]``.
    perturbations : mapping, optional
        Key -> value specification (module docstring, :data:`PERTURBATIONS`).
    base : mapping, optional
        Scenario tables (as in a scenario TOML file) the runs start from.
    out_dir : path, optional
        The run store ``runs.sqlite`` (written as chunks finish,
        :mod:`wipservo.experiments.store`), then ``study.json``, ``runs.csv``,
        ``study.png`` and the worst runs (``run_<index>.npz``) rendered from it. A
        non-empty folder needs ``resume`` or ``overwrite``.
    n_worst : int
        How many worst runs to save (re-run in this process, checked against their rows).
    n_jobs : int
        Local workers (1: in this process). Results do not depend on it.
    engine : {"auto", "compiled", "python"}
        Execution mode of every run (``auto``: the compiled batch where every component
        compiles, which all built-in ones do). The modes give the same bits.
    theta_tol : float
        Annulus success needs ``|final e_theta| <= theta_tol`` [rad] besides ``done``.
    progress : bool
        Show a tqdm progress bar on stderr.
    figure : bool
        Write ``study.png`` with the outputs.
    resume : bool
        Continue the study whose store is in ``out_dir`` (same spec, else ``ValueError``);
        the result equals an uninterrupted run's.
    overwrite : bool
        Replace a previous study's files in ``out_dir``.
    scheduler : {"processes", "dask"}
        Where chunks run (:mod:`wipservo.experiments.execute`).
    address : str, optional
        ``tcp://HOST:PORT`` of an existing Dask scheduler.
    chunk_size : int, optional
        Runs per chunk (default: about four chunks per worker, at most 64).
    export : sequence of str
        Extra table formats beside CSV: ``"parquet"`` (``runs.parquet``, pyarrow).

    Returns
    -------
    StudyResult
    """
    from ..execute import SCHEDULERS

    t0 = time.perf_counter()
    n_runs = check_int("study", "n_runs", n_runs, low=1)
    if n_runs > 10**7:  # before the seeds are spawned (issue 23)
        raise InputError(f"study.n_runs = {n_runs}: more than the cap of 10000000 runs")
    seed = check_int("study", "seed", seed, low=0)
    if seed > 2**64 - 1:
        raise InputError(f"study.seed = {seed}: out of range, allowed integer in [0, 2^64 - 1]")
    n_worst = check_int("study", "n_worst", n_worst, low=0)
    n_jobs = check_int("study", "n_jobs", n_jobs, low=1)
    if chunk_size is not None:
        chunk_size = check_int("study", "chunk_size", chunk_size, low=1)
    theta_tol = check_real("study", "theta_tol", theta_tol, low=0.0, high=math.pi)
    if engine not in ENGINES:
        raise InputError(f"engine = {engine!r}: allowed {', '.join(ENGINES)}")
    if scheduler not in SCHEDULERS:
        raise InputError(f"scheduler = {scheduler!r}: allowed {', '.join(SCHEDULERS)}")
    for e in export:
        if e not in EXPORTS:
            raise InputError(f"export = {e!r}: allowed {', '.join(EXPORTS)}")
    from ..schema import check_physics, check_tables

    if scenario in STUDY_SCENARIOS:
        check_tables(base or {}, scenario=scenario,
                     allowed_tables=tuple(sorted(_BASE_TABLES[scenario])))
        if scenario != "annulus":
            check_physics(scenario, base or {})
    base = {k: dict(v) for k, v in (base or {}).items()}
    dists = parse_perturbations(perturbations)
    _check_applicable(scenario, plant, list(dists))
    model = base.get("camera.image", {}).get("model", "points")
    if scenario == "annulus" and model != "points" and "pixel_std" in dists:
        raise InputError(f"perturbations.pixel_std: does not apply to camera.image.model = "
                         f"{model!r} (its pixel noise is in the image: camera.image."
                         "read_noise, plate_flux, exposure; the estimator's assumption is "
                         "camera.image.centroid_std)")
    children = np.random.SeedSequence(seed).spawn(n_runs)
    jobs = []
    for i, child in enumerate(children):
        values, sim_seed = sample_run_values(dists, child)
        jobs.append({"index": i, "seed": sim_seed, "values": values})
    _build(scenario, plant, base, jobs[0]["values"], jobs[0]["seed"])  # bad input: fail fast
    ctx = {"scenario": scenario, "plant": plant, "base": base, "engine": engine,
           "theta_tol": theta_tol}
    store = None
    if out_dir is not None:
        from ..execute import check_address
        from ..store import STORE_NAME, RunStore, clear_worst_runs, finish_out_dir, prepare_out_dir

        check_address(scheduler, address)  # a handshake, before anything is written
        d = prepare_out_dir(out_dir, resume=resume, overwrite=overwrite)
        store = RunStore(d / STORE_NAME, _study_spec(scenario, plant, n_runs, seed, dists,
                                                      base, engine, theta_tol),
                         kind="study", seed=seed)
        store.expected = n_runs
        clear_worst_runs(d)
    try:
        runs = run_jobs(ctx, jobs, store=store, scheduler=scheduler, n_jobs=n_jobs,
                        address=address, chunk_size=chunk_size, progress=progress,
                        desc=f"study {scenario} [{plant}]")
    finally:
        if store is not None:
            store.close()
    study = StudyResult(scenario=scenario, plant=plant, n_runs=n_runs, seed=seed,
                        perturbations={k: d.describe() for k, d in dists.items()},
                        base=base, engine=engine, runs=runs,
                        worst=_worst(scenario, runs, n_worst), theta_tol=theta_tol)
    if out_dir is not None:
        d = Path(out_dir)
        saved = []
        for idx in study.worst:
            res = run_one(scenario, plant, jobs[idx]["values"], jobs[idx]["seed"], base=base,
                          engine=runs[idx]["engine"])
            row = _row(scenario, idx, jobs[idx]["seed"], res, jobs[idx]["values"], theta_tol)
            study.replay_checks[str(idx)] = bool(row == runs[idx])
            name = f"run_{idx:04d}.npz"
            res.save(d / name)
            saved.append(name)
        study.files["worst_runs"] = saved
        study.files["store"] = "runs.sqlite"
        study.wall_time_s = time.perf_counter() - t0
        study.save(d, figure=figure, export=export)
        finish_out_dir(d, [*study.files.values(), *saved])  # manifest; unlock
    study.wall_time_s = time.perf_counter() - t0
    return study
