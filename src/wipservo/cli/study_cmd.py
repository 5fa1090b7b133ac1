"""``wipservo study``: many seeded runs of a scenario under perturbations (SPEC.md 7).

Exit codes: 0 when the study ran (whatever its success rate), 2 on bad input or an
unwritable ``--out`` (one line naming the field), 3 internal error, 130 interrupted
(:mod:`wipservo.cli._errors`).
"""

from __future__ import annotations

import json
import sys

import click

from ..errors import InputError
from ._errors import EXIT_CODES_EPILOG, handle_errors
from ._options import (
    JOBS,
    RUNS,
    SEED,
    THETA_TOL,
    WORST,
    option,
    out_dir_option,
    pick,
    plant_option,
    scenario_arguments,
    store_options,
)

__all__ = ["study"]


@click.command("study", epilog=EXIT_CODES_EPILOG)
@scenario_arguments
@plant_option()
@click.option("--runs", "n_runs", type=RUNS, help="Number of runs (default: the file's, "
              "else 20).")
@option("--seed", show_default="the file's, else 0")
@option("--perturb")
@option("--set")
@out_dir_option("study.json, runs.csv, study.png, the worst runs and the run store "
                "runs.sqlite")
@option("--json")
@option("--jobs")
@option("--engine")
@click.option("--worst", "n_worst", type=WORST, help="Worst runs to save (default: the "
              "file's, else 3).")
@option("--theta-tol")
@option("--no-progress")
@store_options
@handle_errors
def study(scenario_arg: str | None, scenario_opt: str | None, plant: str | None,
          n_runs: int | None, seed: int | None, perturbs: tuple[str, ...],
          sets: tuple[str, ...], out_dir: str | None, as_json: bool, n_jobs: int | None,
          engine: str | None, n_worst: int | None, theta_tol: float | None,
          no_progress: bool, resume: bool, overwrite: bool, scheduler: str,
          address: str | None, chunk_size: int | None, export: tuple[str, ...]) -> None:
    """Run many seeded runs of a scenario under noise, latency, torque limits and
    parameter mismatch; report the success rate with a Clopper-Pearson 95 % interval.

    SCENARIO: annulus, balance, constant_velocity, a shipped study file (wipservo
    scenarios lists them) or a scenario TOML file with a [study] table (n_runs, seed,
    jobs, engine, worst, theta_tol and a [study.perturbations] table); flags override
    it. Give it as the positional SCENARIO or as --scenario SCENARIO.
    Exit code 0 whenever the study ran, whatever its success rate.
    """
    from .._atomic import ensure_writable_dir
    from ..experiments._engine import default_engine
    from ..experiments.execute import WorkerLostError, check_address
    from ..experiments.schema import SCENARIO_TABLES, merge_sets
    from ..experiments.store import resume_hint
    from ..experiments.study import STUDY_SCENARIOS, StudySpec, load_study_file, run_study
    from ._options import parse_perturb, parse_set, require_store_extras, resolve_scenario

    require_store_extras(scheduler, export)
    scenario_file, name = resolve_scenario(scenario_arg, scenario_opt, STUDY_SCENARIOS)
    check_address(scheduler, address)  # a handshake, before anything is written
    if out_dir is not None:
        ensure_writable_dir(out_dir, "--out")
    elif resume or overwrite:
        raise InputError("--resume / --overwrite: need --out DIR")
    spec = load_study_file(scenario_file) if scenario_file else StudySpec(name or "")
    src = f"{spec.source} [study]"
    merge_sets(spec.tables, parse_set(sets, spec.scenario, SCENARIO_TABLES[spec.scenario]))
    pert = dict(spec.perturbations)
    pert.update(parse_perturb(perturbs))
    try:
        res = run_study(
            spec.scenario, plant or spec.plant or "pfl",
            n_runs=pick(n_runs, spec.n_runs, RUNS, f"{src} n_runs", 20),
            seed=pick(seed, spec.seed, SEED, f"{src} seed", 0),
            perturbations=pert, base=spec.tables, out_dir=out_dir,
            n_worst=pick(n_worst, spec.n_worst, WORST, f"{src} worst", 3),
            n_jobs=pick(n_jobs, spec.n_jobs, JOBS, f"{src} jobs", 1),
            engine=engine or spec.engine or default_engine(),
            theta_tol=pick(theta_tol, spec.theta_tol, THETA_TOL, f"{src} theta_tol", 0.1),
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
