"""``wipservo sweep``: a full grid of scenario values into one run store.

Exit codes: 0 when the sweep ran (whatever its success rates), 2 on bad input or an
unwritable ``--out`` (one line naming the field), 3 internal error, 130 interrupted
(:mod:`wipservo.cli._errors`).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import click

from ..errors import InputError
from ._errors import EXIT_CODES_EPILOG, handle_errors
from ._options import (
    JOBS,
    RUNS_PER_POINT,
    SEED,
    THETA_TOL,
    option,
    out_dir_option,
    pick,
    plant_option,
    scenario_arguments,
    store_options,
)

__all__ = ["sweep"]

_SWEEP_KEYS = {"grid", "runs_per_point", "seed", "jobs", "engine", "theta_tol"}


@click.command("sweep", epilog=EXIT_CODES_EPILOG)
@scenario_arguments
@click.option("--grid", "grid_items", multiple=True, metavar="TABLE.KEY=START:STOP:N",
              help="A grid axis, e.g. task.r0=2:6:4 task.theta0=-3:3:8 (repeatable; the "
              "sweep runs every combination). start.rhodot0 is the balance start pitch "
              "rate.")
@plant_option()
@click.option("--runs-per-point", type=RUNS_PER_POINT,
              help="Seeded repeats per point (default: the file's, else 1).")
@option("--seed", show_default="the file's, else 0")
@option("--perturb")
@option("--set")
@out_dir_option("runs.sqlite, sweep.json, runs.csv and sweep.png")
@option("--json")
@option("--jobs")
@option("--engine")
@option("--theta-tol")
@option("--no-progress")
@store_options
@handle_errors
def sweep(scenario_arg: str | None, scenario_opt: str | None, grid_items: tuple[str, ...],
          plant: str | None, runs_per_point: int | None, seed: int | None,
          perturbs: tuple[str, ...], sets: tuple[str, ...], out_dir: str | None,
          as_json: bool, n_jobs: int | None, engine: str | None, theta_tol: float | None,
          no_progress: bool, resume: bool, overwrite: bool, scheduler: str,
          address: str | None, chunk_size: int | None, export: tuple[str, ...]) -> None:
    """Run a grid of scenario values (and seeded repeats) into one run store and draw
    its heatmap: for the annulus a polar map of success and completion time over the
    start pose (task.r0, task.theta0); for balance a region of attraction over
    (options.rho0, start.rhodot0); otherwise a 1-D or 2-D map.

    SCENARIO: annulus, balance, constant_velocity, a shipped file's name or a scenario
    TOML file, which may hold a [sweep] table (grid = {"task.r0" = "2:6:4", ...},
    runs_per_point, seed, jobs, engine, theta_tol) and a [study.perturbations] table;
    flags override it. Give it as the positional SCENARIO or as --scenario SCENARIO.
    """
    from ..experiments._engine import default_engine
    from ..experiments.execute import WorkerLostError, check_address
    from ..experiments.scenarios import check_document, read_toml, scenario_tables
    from ..experiments.schema import SCENARIO_TABLES, merge_sets
    from ..experiments.store import resume_hint
    from ..experiments.study import STUDY_SCENARIOS
    from ..experiments.sweep import parse_grid, run_sweep
    from ..params._validate import check_unknown_keys
    from ._options import parse_perturb, parse_set, require_store_extras, resolve_scenario

    require_store_extras(scheduler, export)
    scenario_file, name = resolve_scenario(scenario_arg, scenario_opt, STUDY_SCENARIOS)
    tables: dict = {}
    sw: dict = {}
    pert: dict = {}
    file_plant = None
    src = "[sweep]"
    if scenario_file is not None:
        path = Path(scenario_file)
        src = f"{path} [sweep]"
        data = read_toml(path, "sweep file")
        sw = dict(data.pop("sweep", {}) or {})
        check_unknown_keys(src, sw, _SWEEP_KEYS)
        name = check_document(path, data, STUDY_SCENARIOS, ("study",))
        pert = dict(data.get("study", {}).get("perturbations", {}))
        tables = scenario_tables(data)
        file_plant = data.get("plant")
        if isinstance(file_plant, dict):  # a [plant] table: its controller word
            file_plant = file_plant.get("controller")
    assert name is not None
    if (resume or overwrite) and out_dir is None:
        raise InputError("--resume / --overwrite: need --out DIR")
    check_address(scheduler, address)  # a handshake, before anything is written
    merge_sets(tables, parse_set(sets, name, SCENARIO_TABLES[name]))
    pert.update(parse_perturb(perturbs))
    grid = parse_grid(grid_items) if grid_items else parse_grid(sw.get("grid", {}))
    try:
        res = run_sweep(
            name, plant or file_plant or "pfl", grid, base=tables,
            runs_per_point=pick(runs_per_point, sw.get("runs_per_point"), RUNS_PER_POINT,
                                f"{src} runs_per_point", 1),
            seed=pick(seed, sw.get("seed"), SEED, f"{src} seed", 0), perturbations=pert,
            out_dir=out_dir, n_jobs=pick(n_jobs, sw.get("jobs"), JOBS, f"{src} jobs", 1),
            engine=engine or sw.get("engine") or default_engine(),
            theta_tol=pick(theta_tol, sw.get("theta_tol"), THETA_TOL, f"{src} theta_tol", 0.1),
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
