"""``wipservo run``: one scenario on one plant (or both balancing plants).

Exit codes: 0 the run succeeded, 1 it ended in a failure status (fell, lost_landmark,
timeout, diverged, off_goal, wheel_lift, wheel_slip; with ``--plant both`` the worst
decides), 2 bad input or an unwritable output, 3 internal error, 130 interrupted
(:mod:`wipservo.cli._errors`).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import click

from ._errors import EXIT_CODES_EPILOG, exit_for_status, handle_errors, worst_status
from ._options import option, out_dir_option, plant_option, resolve_scenario, scenario_arguments

__all__ = ["run"]


@click.command("run", epilog=EXIT_CODES_EPILOG)
@scenario_arguments
@plant_option(both=True)
@out_dir_option("figures, time series (.npz) and summary.json")
@option("--json")
@option("--set")
@option("--engine")
@click.option("--mcap", "mcap_path", type=click.Path(dir_okay=False),
              help="Also write the run as MCAP with ROS 2 messages (Foxglove); --plant both "
              "puts each plant under its own namespace. Needs the ros extra.")
@click.option("--mcap-images", is_flag=True, help="With --mcap: render every frame's "
              "camera image (rendered camera only; slow).")
@option("--no-progress")
@handle_errors
def run(scenario_arg: str | None, scenario_opt: str | None, plant: str | None,
        out_dir: str | None, as_json: bool, sets: tuple[str, ...], engine: str | None,
        mcap_path: str | None, mcap_images: bool, no_progress: bool) -> None:
    """Run one scenario on one plant (or on both balancing plants).

    SCENARIO: balance, constant_velocity, pitch_correction, feature_errors, annulus, a
    shipped scenario file (wipservo scenarios lists them) or a scenario TOML file; give it
    as the positional SCENARIO or as --scenario SCENARIO.

    Exit code 1 when the run ends in a failure status (fell, lost_landmark, timeout,
    diverged, off_goal, wheel_lift, wheel_slip); with --plant both the worst of the two decides.
    """
    from .._atomic import ensure_writable_dir
    from ..experiments._engine import use_engine
    from ..experiments.scenarios import SCENARIO_NAMES, ScenarioSpec, load_scenario, run_scenario
    from ..experiments.schema import merge_sets
    from ..sim.tiering import first_run
    from ._options import parse_set
    from ._progress import Stages, fmt_metric
    from .mcap_cmd import mcap_run_dir, write_summary_mcap

    scenario_file, name = resolve_scenario(scenario_arg, scenario_opt, SCENARIO_NAMES)
    if out_dir is not None:
        ensure_writable_dir(out_dir, "--out")
    spec = load_scenario(scenario_file) if scenario_file else ScenarioSpec(name or "")
    merge_sets(spec.tables, parse_set(sets, spec.scenario))
    what = f"running {spec.scenario}" + (f" [{plant}]" if plant else "") + (
        f", writing {out_dir}/" if out_dir else "")
    mcap_dir = mcap_run_dir(mcap_path, out_dir, mcap_images, spec.scenario)
    with (mcap_dir as run_dir, use_engine(engine), first_run(),
          Stages(quiet=as_json or no_progress) as st):
        st(what)
        summary = run_scenario(spec, plant=plant, out_dir=run_dir)
        if mcap_path is not None:
            write_summary_mcap(summary, Path(run_dir), Path(mcap_path), images=mcap_images)
    results = summary.get("results") or {}
    status = worst_status([r["status"] for r in results.values()]) if results else (
        summary["status"])
    if as_json:
        click.echo(json.dumps(summary, indent=2))
    else:
        plants = summary.get("plant") or ", ".join(summary.get("plants") or []) or plant or ""
        if results:
            message = "; ".join(f"{k}: {r['status']} {r.get('message', '')}".strip()
                                for k, r in results.items())
        else:
            message = summary.get("message", "")
        click.echo(f"{spec.scenario} [{plants}]: {status}  {message}")
        for key in ("completion_time", "switches", "max_abs_beta", "max_abs_rho", "rms_rho"):
            if key in summary.get("metrics", {}):
                click.echo(f"  {key:<18s} {fmt_metric(key, summary['metrics'][key])}")
        if out_dir:
            click.echo(f"  files in {out_dir}/")
        if mcap_path:
            click.echo(f"  wrote {mcap_path}")
    sys.stdout.flush()
    sys.exit(exit_for_status(status))

