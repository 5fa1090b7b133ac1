"""``wipservo study``: many seeded runs of a scenario under perturbations (SPEC.md 7).

Exit codes: 0 when the study ran (whatever its success rate), 2 on bad input or an
unwritable ``--out`` (one line naming the field), 3 internal error, 130 interrupted
(:mod:`wipservo.cli._errors`).
"""

from __future__ import annotations

import json
import sys
from typing import Any

import click

from ._errors import EXIT_CODES_EPILOG, handle_errors

__all__ = ["study", "parse_perturb_flags", "store_options"]


def parse_perturb_flags(items: tuple[str, ...]) -> dict[str, Any]:
    """``--perturb KEY=VALUE`` flags; values are TOML (``0.5``, ``[0, 2]``, ``{dist=...}``)."""
    import tomllib

    out: dict[str, Any] = {}
    for item in items:
        if "=" not in item:
            raise ValueError(f"--perturb {item!r}: expected KEY=VALUE, e.g. pixel_std=0.5")
        key, raw = (s.strip() for s in item.split("=", 1))
        try:
            out[key] = tomllib.loads(f"v = {raw}")["v"]
        except tomllib.TOMLDecodeError:
            raise ValueError(f"--perturb {item!r}: {raw!r} is not a TOML value (a number, "
                             "true/false, [low, high] or {dist = ...})") from None
    return out


def store_options(f: Any) -> Any:
    """The run-store and scheduler flags shared by ``study`` and ``sweep``."""
    opts = [
        click.option("--resume", is_flag=True, help="Continue the killed study whose "
                     "store (runs.sqlite) is in --out; the result equals an "
                     "uninterrupted run's."),
        click.option("--overwrite", is_flag=True, help="Replace a previous study's files "
                     "in --out (a non-empty --out is refused otherwise)."),
        click.option("--scheduler", type=click.Choice(["processes", "dask"]),
                     default="processes", show_default=True,
                     help="Where chunks run: local processes, or Dask (a LocalCluster "
                     "of --jobs workers, or --address)."),
        click.option("--address", metavar="tcp://HOST:PORT",
                     help="An existing Dask scheduler (with --scheduler dask)."),
        click.option("--chunk-size", type=int, help="Runs per chunk (default: about 4 "
                     "chunks per worker, at most 64); results do not depend on it."),
        click.option("--export", multiple=True, type=click.Choice(["parquet"]),
                     help="Also write the run table as runs.parquet (pyarrow)."),
    ]
    for o in reversed(opts):
        f = o(f)
    return f


def require_store_extras(scheduler: str | None, export: tuple[str, ...]) -> None:
    """Before any run: the optional packages ``--scheduler dask`` and ``--export parquet``
    need (exit 2 naming the pip line, not a failure after the study ran)."""
    from .._optional import require

    if scheduler == "dask":
        require("dask.distributed", "--scheduler dask")
    if "parquet" in export:
        require("pandas", "--export parquet")
        require("pyarrow", "--export parquet")


@click.command("study", epilog=EXIT_CODES_EPILOG)
@click.argument("scenario_file", required=False, type=click.Path(dir_okay=False))
@click.option("--scenario", "name", help="Scenario name: annulus, balance, constant_velocity.")
@click.option("--plant", type=click.Choice(["kinematic", "lqr", "pfl"]),
              help="Plant (default pfl; kinematic for the annulus only).")
@click.option("--runs", "n_runs", type=int, help="Number of runs (default 20).")
@click.option("--seed", type=int, help="Study seed (default 0, at most 2^64 - 1).")
@click.option("--perturb", "perturbs", multiple=True, metavar="KEY=VALUE",
              help="Perturbation, e.g. pixel_std=0.5, latency_frames=[0,2], "
              "gyro_bias='{dist=\"normal\",mean=0,std=0.01}' (repeatable).")
@click.option("--set", "sets", multiple=True, metavar="TABLE.KEY=VALUE",
              help="Override a scenario value, e.g. --set sim.dt=0.002 (repeatable).")
@click.option("--out", "out_dir", type=click.Path(file_okay=False),
              help="Write study.json, runs.csv, study.png and the worst runs here.")
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON.")
@click.option("--jobs", "n_jobs", type=int, help="Worker processes (default 1).")
@click.option("--engine", type=click.Choice(["auto", "compiled", "python"]),
              help="Simulation engine: auto (compiled where the components allow), compiled "
              "(bad input if a component cannot compile) or python; default auto, or "
              "$WIPSERVO_ENGINE if set.")
@click.option("--worst", "n_worst", type=int, help="Worst runs to save (default 3).")
@click.option("--theta-tol", type=float, help="Annulus success: |final e_theta| bound "
              "[rad] (default 0.1).")
@click.option("--no-progress", is_flag=True, help="No progress bar.")
@store_options
@handle_errors
def study(scenario_file: str | None, name: str | None, plant: str | None,
          n_runs: int | None, seed: int | None, perturbs: tuple[str, ...],
          sets: tuple[str, ...], out_dir: str | None, as_json: bool, n_jobs: int | None,
          engine: str | None, n_worst: int | None, theta_tol: float | None,
          no_progress: bool, resume: bool, overwrite: bool, scheduler: str,
          address: str | None, chunk_size: int | None, export: tuple[str, ...]) -> None:
    """Run many seeded runs of a scenario under noise, latency, torque limits and
    parameter mismatch; report the success rate with a Clopper-Pearson 95 % interval.

    SCENARIO_FILE is a scenario TOML file with a [study] table (n_runs, seed, jobs,
    engine, worst, theta_tol and a [study.perturbations] table); flags override it.
    Exit code 0 whenever the study ran, whatever its success rate.
    """
    from .._atomic import ensure_writable_dir
    from ..experiments._engine import default_engine
    from ..experiments.execute import WorkerLostError, check_address
    from ..experiments.schema import SCENARIO_TABLES, merge_sets
    from ..experiments.store import resume_hint
    from ..experiments.study import STUDY_SCENARIOS, StudySpec, load_study_file, run_study
    from ._limits import MAX_RUNS, check_cap
    from .main import _check_scenario_name, _parse_set
    from .scenarios_cmd import resolve_scenario_arg

    require_store_extras(scheduler, export)
    if (scenario_file is None) == (name is None):
        raise ValueError("give a SCENARIO_FILE or --scenario NAME (exactly one)")
    scenario_file, name = resolve_scenario_arg(scenario_file, name, STUDY_SCENARIOS)
    if name is not None:
        _check_scenario_name(name, STUDY_SCENARIOS)
    if n_runs is not None:
        check_cap("--runs", n_runs, MAX_RUNS, "runs of a study")
    check_address(scheduler, address)  # a handshake, before anything is written
    if out_dir is not None:
        ensure_writable_dir(out_dir, "--out")
    elif resume or overwrite:
        raise ValueError("--resume / --overwrite: need --out DIR")
    spec = load_study_file(scenario_file) if scenario_file else StudySpec(name or "")
    merge_sets(spec.tables, _parse_set(sets, spec.scenario, SCENARIO_TABLES[spec.scenario]))
    pert = dict(spec.perturbations)
    pert.update(parse_perturb_flags(perturbs))
    try:
        res = run_study(
            spec.scenario, plant or spec.plant or "pfl",
            n_runs=n_runs if n_runs is not None else (spec.n_runs or 20),
            seed=seed if seed is not None else (spec.seed or 0),
            perturbations=pert, base=spec.tables, out_dir=out_dir,
            n_worst=n_worst if n_worst is not None else (
                spec.n_worst if spec.n_worst is not None else 3),
            n_jobs=n_jobs if n_jobs is not None else (spec.n_jobs or 1),
            engine=engine or spec.engine or default_engine(),
            theta_tol=theta_tol if theta_tol is not None else (
                spec.theta_tol if spec.theta_tol is not None else 0.1),
            progress=not no_progress, resume=resume, overwrite=overwrite,
            scheduler=scheduler, address=address, chunk_size=chunk_size, export=export,
        )
    except WorkerLostError as exc:  # a worker killed twice (e.g. out of memory)
        raise WorkerLostError(f"{exc}; {resume_hint(out_dir, 'study')}") from None
    if as_json:
        click.echo(json.dumps(res.summary(), indent=2))
    else:
        click.echo(res.text())
        if out_dir:
            click.echo(f"  files in {out_dir}/: " + ", ".join(
                [res.files.get("study_json", ""), res.files.get("runs_csv", ""),
                 res.files.get("figure", "")] + list(res.files.get("worst_runs", []))))
    sys.stdout.flush()
