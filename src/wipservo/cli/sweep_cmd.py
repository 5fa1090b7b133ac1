"""``wipservo sweep``: a full grid of scenario values into one run store.

Exit codes: 0 when the sweep ran (whatever its success rates), 2 on bad input or an
unwritable ``--out`` (one line naming the field), 3 internal error, 130 interrupted
(:mod:`wipservo.cli._errors`).
"""

from __future__ import annotations

import json
import sys

import click

from ._errors import EXIT_CODES_EPILOG, handle_errors
from .study_cmd import parse_perturb_flags, require_store_extras, store_options

__all__ = ["sweep"]

_SWEEP_KEYS = {"grid", "runs_per_point", "seed", "jobs", "engine", "theta_tol"}


@click.command("sweep", epilog=EXIT_CODES_EPILOG)
@click.argument("scenario")
@click.option("--grid", "grid_items", multiple=True, metavar="TABLE.KEY=START:STOP:N",
              help="A grid axis, e.g. task.r0=2:6:4 task.theta0=-3:3:8 (repeatable; the "
              "sweep runs every combination). start.rhodot0 is the balance start pitch "
              "rate.")
@click.option("--plant", type=click.Choice(["kinematic", "lqr", "pfl"]),
              help="Plant (default pfl).")
@click.option("--runs-per-point", type=int, help="Seeded repeats per point (default 1).")
@click.option("--seed", type=int, help="Sweep seed (default 0).")
@click.option("--perturb", "perturbs", multiple=True, metavar="KEY=VALUE",
              help="Study perturbation of every run (repeatable), e.g. pixel_std=[0,1].")
@click.option("--set", "sets", multiple=True, metavar="TABLE.KEY=VALUE",
              help="Override a scenario value (repeatable).")
@click.option("--out", "out_dir", type=click.Path(file_okay=False),
              help="Write runs.sqlite, sweep.json, runs.csv and sweep.png here.")
@click.option("--json", "as_json", is_flag=True, help="Print sweep.json's content.")
@click.option("--jobs", "n_jobs", type=int, help="Local workers (default 1).")
@click.option("--engine", type=click.Choice(["auto", "compiled", "python"]),
              help="Simulation engine (default auto).")
@click.option("--theta-tol", type=float, help="Annulus success bound on |e_theta| [rad].")
@click.option("--no-progress", is_flag=True, help="No progress bar.")
@store_options
@handle_errors
def sweep(scenario: str, grid_items: tuple[str, ...], plant: str | None,
          runs_per_point: int | None, seed: int | None, perturbs: tuple[str, ...],
          sets: tuple[str, ...], out_dir: str | None, as_json: bool, n_jobs: int | None,
          engine: str | None, theta_tol: float | None, no_progress: bool, resume: bool,
          overwrite: bool, scheduler: str, address: str | None, chunk_size: int | None,
          export: tuple[str, ...]) -> None:
    """Run a grid of scenario values (and seeded repeats) into one run store and draw
    its heatmap: for the annulus a polar map of success and completion time over the
    start pose (task.r0, task.theta0); for balance a region of attraction over
    (options.rho0, start.rhodot0); otherwise a 1-D or 2-D map.

    SCENARIO is a scenario name (annulus, balance, constant_velocity) or a scenario TOML
    file, which may hold a [sweep] table (grid = {"task.r0" = "2:6:4", ...},
    runs_per_point, seed, jobs, engine, theta_tol) and a [study.perturbations] table;
    flags override it.
    """
    from ..experiments._engine import default_engine
    from ..experiments.execute import WorkerLostError, check_address
    from ..experiments.scenarios import check_document, read_toml, scenario_tables
    from ..experiments.schema import SCENARIO_TABLES, merge_sets
    from ..experiments.store import resume_hint
    from ..experiments.study import STUDY_SCENARIOS
    from ..experiments.sweep import parse_grid, run_sweep
    from ..params._validate import check_unknown_keys
    from .main import _check_scenario_name, _parse_set

    require_store_extras(scheduler, export)

    tables: dict = {}
    sw: dict = {}
    pert: dict = {}
    file_plant = None
    if scenario.endswith(".toml"):
        from pathlib import Path

        path = Path(scenario)
        data = read_toml(path, "sweep file")
        sw = dict(data.pop("sweep", {}) or {})
        check_unknown_keys(f"{path} [sweep]", sw, _SWEEP_KEYS)
        name = check_document(path, data, STUDY_SCENARIOS, ("study",))
        pert = dict(data.get("study", {}).get("perturbations", {}))
        tables = scenario_tables(data)
        file_plant = data.get("plant")
    else:
        _check_scenario_name(scenario, STUDY_SCENARIOS)
        name = scenario
    if (resume or overwrite) and out_dir is None:
        raise ValueError("--resume / --overwrite: need --out DIR")
    check_address(scheduler, address)  # a handshake, before anything is written
    merge_sets(tables, _parse_set(sets, name, SCENARIO_TABLES[name]))
    pert.update(parse_perturb_flags(perturbs))
    grid = parse_grid(grid_items) if grid_items else parse_grid(sw.get("grid", {}))
    try:
        res = run_sweep(
            name, plant or file_plant or "pfl", grid, base=tables,
            runs_per_point=runs_per_point or sw.get("runs_per_point", 1),
            seed=seed if seed is not None else sw.get("seed", 0), perturbations=pert,
            out_dir=out_dir, n_jobs=n_jobs or sw.get("jobs", 1),
            engine=engine or sw.get("engine") or default_engine(),
            theta_tol=theta_tol if theta_tol is not None else sw.get("theta_tol", 0.1),
            progress=not no_progress, resume=resume, overwrite=overwrite, scheduler=scheduler,
            address=address, chunk_size=chunk_size, export=export)
    except WorkerLostError as exc:  # a worker killed twice (e.g. out of memory)
        raise WorkerLostError(f"{exc}; {resume_hint(out_dir, 'sweep')}") from None
    if as_json:
        click.echo(json.dumps(res.to_dict(), indent=2))
    else:
        click.echo(res.text())
        if out_dir:
            click.echo(f"  files in {out_dir}/: " + ", ".join(
                str(v) for v in res.files.values()))
    sys.stdout.flush()
