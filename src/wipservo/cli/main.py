"""The ``wipservo`` command (SPEC.md 3).

Exit codes (:mod:`wipservo.cli._errors`): 0 success, 1 a run ended in a failure status
(fell, lost_landmark, timeout, diverged, off_goal, wheel_lift, wheel_slip; with
``--plant both`` the worst decides), 2 bad
input or an unwritable output (one line naming the file or flag, the field, the value and
what is allowed; never a traceback), 3 internal error (one line; ``--debug`` shows the
traceback), 130 interrupted.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import Any

import click

from .. import __version__
from ..params import WIPParams
from ._errors import (
    EXIT_BAD_INPUT,
    EXIT_CODES_EPILOG,
    EXIT_FAILURE_STATUS,
    WipservoGroup,
    exit_for_status,
    handle_errors,
    worst_status,
)

__all__ = ["cli", "main", "EXIT_BAD_INPUT", "EXIT_FAILURE_STATUS", "load_robot_toml"]

_user_errors = handle_errors  # the name the study command used
_ENGINE_HELP = ("Simulation engine: auto (compiled where the components allow), compiled "
                "(bad input if a component cannot compile) or python; default auto, or "
                "$WIPSERVO_ENGINE if set.")


@click.group(cls=WipservoGroup, context_settings={"help_option_names": ["-h", "--help"]},
             epilog=EXIT_CODES_EPILOG)
@click.version_option(__version__, prog_name="wipservo")
@click.option("--debug", is_flag=True, help="Show tracebacks of errors.")
@click.pass_context
def cli(ctx: click.Context, debug: bool) -> None:
    """Visual-servo velocity and pose control of a wheeled inverted pendulum."""
    ctx.obj = {"debug": debug}


@cli.command(epilog=EXIT_CODES_EPILOG)
@click.option("--preset", type=click.Choice(["segway_rmp200", "pathak"]),
              default="segway_rmp200", show_default=True, help="Parameter preset.")
@click.option("--config", "config_path", type=click.Path(dir_okay=False),
              help="TOML file with robot parameters (a [robot] table or top-level keys).")
@click.option("--json", "as_json", is_flag=True, help="Print JSON instead of a table.")
@handle_errors
def params(preset: str, config_path: str | None, as_json: bool) -> None:
    """Print robot parameters and derived quantities (m_x, I_p, D, a1..b3, pitch pole)."""
    p = WIPParams.preset(preset)
    if config_path:
        p = load_robot_toml(Path(config_path), base=p)
    out = {"parameters": p.to_dict(), "derived": p.derived()}
    if as_json:
        click.echo(json.dumps(out, indent=2))
        return
    click.echo(f"WIP parameters ({config_path or preset}):")
    for k, v in out["parameters"].items():
        click.echo(f"  {k:<24s} {v:12.6g}")
    click.echo("Derived (equations.md 1.2, 1.8):")
    units = {"m_x": "kg", "I_p": "kg m^2", "I_a": "kg m^2", "I_psi0": "kg m^2",
             "D": "kg^2 m^2", "a1": "s^-2", "a2": "s^-2", "b1": "rad s^-2/(N m)",
             "b2": "rad s^-2/(N m)", "b3": "rad s^-2/(N m)", "pitch_pole": "rad/s"}
    for k, v in out["derived"].items():
        click.echo(f"  {k:<24s} {v:12.6g}  {units.get(k, '')}")


def _parse_set(items: tuple[str, ...], scenario: str | None = None,
               allowed_tables: tuple[str, ...] | None = None) -> dict[str, dict[str, Any]]:
    """``--set table.key=value`` overrides, type-checked by the scenario schema.

    Values are TOML, except that a string field takes a bare word
    (:func:`wipservo.experiments.schema.parse_set_value`).
    """
    from ..experiments.schema import check_tables, parse_set_value, split_key

    out: dict[str, dict[str, Any]] = {}
    for item in items:
        key = item.split("=", 1)[0].strip()
        table, name = split_key(key)
        if "=" not in item or not table or not name or not all(table.split(".")):
            raise ValueError(f"--set {item!r}: expected TABLE.KEY=VALUE, e.g. servo.v0=0.3 "
                             "or camera.image.model=rendered")
        raw = item.split("=", 1)[1].strip()
        out.setdefault(table, {})[name] = parse_set_value(table, name, raw)
    if scenario is not None:
        check_tables(out, source="--set", scenario=scenario, allowed_tables=allowed_tables)
    return out


def _check_scenario_name(name: str, names: tuple[str, ...]) -> None:
    if name not in names:
        raise ValueError(f"--scenario {name!r}: allowed {', '.join(names)}")


@cli.command(epilog=EXIT_CODES_EPILOG)
@click.argument("scenario_file", required=False, type=click.Path(dir_okay=False))
@click.option("--scenario", "name", help="Scenario name: balance, constant_velocity, "
              "pitch_correction, feature_errors, annulus, or a shipped scenario file "
              "(wipservo scenarios lists them).")
@click.option("--plant", type=click.Choice(["kinematic", "lqr", "pfl", "both"]),
              help="Plant (kinematic unicycle, LQR- or PFL-balanced WIP; both for balance).")
@click.option("--out", "out_dir", type=click.Path(file_okay=False),
              help="Write figures, time series (.npz) and summary.json here.")
@click.option("--json", "as_json", is_flag=True, help="Print the run's summary as JSON.")
@click.option("--set", "sets", multiple=True, metavar="TABLE.KEY=VALUE",
              help="Override a scenario value, e.g. --set servo.v0=0.3 (repeatable); a "
              "text field takes a bare word (--set task.theta_source=true).")
@click.option("--engine", type=click.Choice(["auto", "compiled", "python"]),
              help=_ENGINE_HELP)
@click.option("--mcap", "mcap_path", type=click.Path(dir_okay=False),
              help="Also write the run as MCAP with ROS 2 messages (Foxglove); --plant both "
              "puts each plant under its own namespace. Needs the ros extra.")
@click.option("--mcap-images", is_flag=True, help="With --mcap: render every frame's "
              "camera image (rendered camera only; slow).")
@handle_errors
def run(scenario_file: str | None, name: str | None, plant: str | None, out_dir: str | None,
        as_json: bool, sets: tuple[str, ...], engine: str | None, mcap_path: str | None,
        mcap_images: bool) -> None:
    """Run one scenario from a TOML file or by name, on one plant.

    Exit code 1 when the run ends in a failure status (fell, lost_landmark, timeout,
    diverged, off_goal, wheel_lift, wheel_slip); with --plant both the worst of the two decides.
    """
    from .._atomic import ensure_writable_dir
    from ..experiments._engine import use_engine
    from ..experiments.scenarios import SCENARIO_NAMES, ScenarioSpec, load_scenario, run_scenario
    from ..experiments.schema import merge_sets
    from .scenarios_cmd import resolve_scenario_arg

    if (scenario_file is None) == (name is None):
        raise ValueError("give a SCENARIO_FILE or --scenario NAME (exactly one)")
    scenario_file, name = resolve_scenario_arg(scenario_file, name, SCENARIO_NAMES)
    if name is not None:
        _check_scenario_name(name, SCENARIO_NAMES)
    if out_dir is not None:
        ensure_writable_dir(out_dir, "--out")
    from ._progress import Stages, fmt_metric

    spec = load_scenario(scenario_file) if scenario_file else ScenarioSpec(name or "")
    merge_sets(spec.tables, _parse_set(sets, spec.scenario))
    what = f"running {spec.scenario}" + (f" [{plant}]" if plant else "") + (
        f", writing {out_dir}/" if out_dir else "")
    mcap_dir = mcap_run_dir(mcap_path, out_dir, mcap_images, spec.scenario)
    with mcap_dir as run_dir, use_engine(engine), Stages(quiet=as_json) as stages:
        stages(what)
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


@cli.command(epilog=EXIT_CODES_EPILOG)
@click.option("--out", "out_dir", default="results", show_default=True,
              type=click.Path(file_okay=False), help="Output folder.")
@click.option("--quick", is_flag=True, help="Skip display-only sensitivity runs (for CI).")
@click.option("--extended", is_flag=True,
              help="Also run the paper scenarios on the MuJoCo plant (needs the mujoco "
              "extra): task-table rows, fig7_mujoco.png, fig8_mujoco.png, agreement.")
@click.option("--engine", type=click.Choice(["auto", "compiled", "python"]),
              help=_ENGINE_HELP)
@click.option("--screenshots", is_flag=True,
              help="Also open report.html in headless Chromium at 1024, 1280 and 1920 px "
              "and save report_<width>.png beside it (needs the report extra and a "
              "chromium).")
@handle_errors
def reproduce(out_dir: str, quick: bool, engine: str | None, extended: bool,
              screenshots: bool) -> None:
    """Regenerate the paper figures 2-8, metrics.json, report.md and report.html (claims C1-C13).

    Exit code 0 whatever the claims' statuses.
    """
    from .._atomic import ensure_writable_dir
    from ..experiments._engine import use_engine
    from ..experiments.reproduce import claims_table
    from ..experiments.reproduce import reproduce as run_all
    from ._progress import Stages

    ensure_writable_dir(out_dir, "--out")
    if extended:
        from .._optional import require

        require("mujoco", "--extended (the paper scenarios on the MuJoCo plant)")
    if screenshots:  # before the work, not after it
        from .._optional import require
        from ..experiments.report_check import chromium_path

        require("playwright.sync_api", "--screenshots")
        if chromium_path() is None:
            raise ValueError("--screenshots: no Chromium found; allowed: install Debian's "
                             "chromium (apt-get install chromium) or set $WIPSERVO_CHROMIUM")
    # one start and one finishing line per stage; the last finishing line comes when the
    # last stage (--extended's included) and the report are done
    with use_engine(engine), Stages("reproduce: ") as stages:
        metrics = run_all(out_dir, quick=quick, progress=stages, extended=extended)
        if screenshots:
            from ..experiments.report_check import check_report

            stages("report.html in Chromium at 1024, 1280, 1920 px (screenshots)")
            checks = check_report(Path(out_dir) / "report.html")
    click.echo(claims_table(metrics["claims"]))
    if screenshots:
        for c in checks:
            state = "fits" if c.ok else (f"scrolls sideways ({c.scroll_width} px)"
                                         if c.scroll_width != c.width else "an image is missing")
            click.echo(f"report at {c.width} px: {state}; {c.screenshot}")
    click.echo(f"\nwrote {len(metrics['figures'])} figures, metrics.json, report.md and "
               f"report.html to {out_dir}/ in {metrics['wall_time_s']:.1f} s")


@cli.command(epilog=EXIT_CODES_EPILOG)
@click.argument("run_file", type=click.Path(dir_okay=False))
@click.option("--out", "out_path", type=click.Path(dir_okay=False),
              help="Output .gif, or .mp4 (needs the video extra: pip install "
              "'wipservo[video]'); default: RUN_FILE with .gif.")
@click.option("--fps", default=25, show_default=True, type=click.IntRange(1, 120),
              help="Frames per second.")
@click.option("--speed", type=click.FloatRange(min=0.0, min_open=True),
              help="Playback speed factor (default: real time up to 20 s of video).")
@handle_errors
def animate(run_file: str, out_path: str | None, fps: int, speed: float | None) -> None:
    """Animate a saved run (.npz from --out): top view and side view of the body."""
    from tqdm import tqdm

    from .._atomic import ensure_writable_file
    from ..viz.animate import animate_from_npz

    target = Path(out_path) if out_path else Path(run_file).with_suffix(".gif")
    ensure_writable_file(target, "--out" if out_path else "output")
    bar: Any = None

    def progress(done: int, total: int) -> None:
        nonlocal bar
        if bar is None:
            bar = tqdm(total=total, desc=f"wipservo: rendering {target.name}", unit="frame",
                       file=sys.stderr, leave=False, mininterval=0.5,
                       disable=not sys.stderr.isatty())
        bar.update(done - bar.n)

    t0 = time.perf_counter()
    try:
        path = animate_from_npz(run_file, out_path, fps=fps, speed=speed, progress=progress)
    except RuntimeError as exc:  # e.g. ffmpeg failed
        raise ValueError(str(exc)) from None
    finally:
        if bar is not None:
            bar.close()
    n = bar.total if bar is not None else 0
    click.echo(f"wipservo: rendered {n} frames in {time.perf_counter() - t0:.1f} s", err=True)
    click.echo(f"wrote {path}")


def load_robot_toml(path: Path, base: WIPParams | None = None) -> WIPParams:
    """Robot parameters from a TOML file: its ``[robot]`` table, else its top level."""
    from ..experiments.scenarios import read_toml
    from ..experiments.schema import check_tables

    data = read_toml(Path(path), "--config file")
    data = data.get("robot", data)
    check_tables({"robot": data}, source=str(path), allowed_tables=("robot",))
    if base is not None and "preset" not in data:
        return base.replace(**data)
    return WIPParams.from_dict(data)


from .study_cmd import study as _study_cmd  # noqa: E402

cli.add_command(_study_cmd)
from .sweep_cmd import sweep as _sweep_cmd  # noqa: E402

cli.add_command(_sweep_cmd)
from .characterize_cmd import characterize as _characterize_cmd  # noqa: E402

cli.add_command(_characterize_cmd)
from .detect_cmd import detect as _detect_cmd  # noqa: E402

cli.add_command(_detect_cmd)
from .mcap_cmd import mcap as _mcap_cmd  # noqa: E402
from .mcap_cmd import mcap_run_dir, write_summary_mcap  # noqa: E402

cli.add_command(_mcap_cmd)
from .scenarios_cmd import scenarios as _scenarios_cmd  # noqa: E402

cli.add_command(_scenarios_cmd)
from .compile_cmd import compile_kernels as _compile_cmd  # noqa: E402

cli.add_command(_compile_cmd)


def _log_to_stderr() -> None:
    """The package's log lines (e.g. why ``--engine auto`` runs a component interpreted)
    as one ``wipservo: ...`` line each on stderr."""
    import logging

    log = logging.getLogger("wipservo")
    if not log.handlers:
        handler = logging.StreamHandler()
        handler.setFormatter(logging.Formatter("wipservo: %(message)s"))
        log.addHandler(handler)
        log.setLevel(logging.INFO)
        log.propagate = False


def main() -> None:
    """Console-script entry point."""
    _log_to_stderr()
    cli(prog_name="wipservo")


if __name__ == "__main__":  # pragma: no cover
    main()
