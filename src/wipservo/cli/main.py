"""The ``wipservo`` command (SPEC.md 3).

Exit codes: 0 success, 1 the run ended in a failure status (fell, lost the landmark,
timeout, diverged), 2 bad input (one line naming the field; never a traceback).
"""

from __future__ import annotations

import functools
import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import click

from .. import __version__
from ..params import WIPParams

EXIT_FAILURE_STATUS = 1
EXIT_BAD_INPUT = 2


def _user_errors(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Turn user errors into a one-line message and exit code 2."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except (ValueError, FileNotFoundError, KeyError) as exc:
            msg = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
            click.echo(f"wipservo: error: {msg}", err=True)
            sys.exit(EXIT_BAD_INPUT)

    return wrapper


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="wipservo")
def cli() -> None:
    """Visual-servo velocity and pose control of a wheeled inverted pendulum."""


@cli.command()
@click.option("--preset", type=click.Choice(["segway_rmp200", "pathak"]),
              default="segway_rmp200", show_default=True, help="Parameter preset.")
@click.option("--config", "config_path", type=click.Path(dir_okay=False),
              help="TOML file with robot parameters (a [robot] table or top-level keys).")
@click.option("--json", "as_json", is_flag=True, help="Print JSON instead of a table.")
@_user_errors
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


def _parse_set(items: tuple[str, ...]) -> dict[str, dict[str, Any]]:
    """``--set table.key=value`` overrides (values parsed as TOML scalars)."""
    import tomllib

    out: dict[str, dict[str, Any]] = {}
    for item in items:
        if "=" not in item or "." not in item.split("=", 1)[0]:
            raise ValueError(f"--set {item!r}: expected TABLE.KEY=VALUE, e.g. servo.v0=0.3")
        key, raw = item.split("=", 1)
        table, name = key.split(".", 1)
        try:
            value = tomllib.loads(f"v = {raw}")["v"]
        except tomllib.TOMLDecodeError:
            value = raw  # a bare word: keep it as a string
        out.setdefault(table, {})[name] = value
    return out


@cli.command()
@click.argument("scenario_file", required=False, type=click.Path(dir_okay=False))
@click.option("--scenario", "name", help="Scenario name: balance, constant_velocity, "
              "pitch_correction, feature_errors, annulus.")
@click.option("--plant", type=click.Choice(["kinematic", "lqr", "pfl", "both"]),
              help="Plant (kinematic unicycle, LQR- or PFL-balanced WIP; both for balance).")
@click.option("--out", "out_dir", type=click.Path(file_okay=False),
              help="Write figures, time series (.npz) and summary.json here.")
@click.option("--json", "as_json", is_flag=True, help="Print the run's summary as JSON.")
@click.option("--set", "sets", multiple=True, metavar="TABLE.KEY=VALUE",
              help="Override a scenario value, e.g. --set servo.v0=0.3 (repeatable).")
@_user_errors
def run(scenario_file: str | None, name: str | None, plant: str | None, out_dir: str | None,
        as_json: bool, sets: tuple[str, ...]) -> None:
    """Run one scenario from a TOML file or by name, on one plant.

    Exit code 1 when the run ends in a failure status (fell, lost_landmark, timeout,
    diverged).
    """
    from ..experiments.scenarios import ScenarioSpec, load_scenario, run_scenario

    if (scenario_file is None) == (name is None):
        raise ValueError("give a SCENARIO_FILE or --scenario NAME (exactly one)")
    spec = load_scenario(scenario_file) if scenario_file else ScenarioSpec(name)
    for table, values in _parse_set(sets).items():
        spec.tables.setdefault(table, {}).update(values)
    summary = run_scenario(spec, plant=plant, out_dir=out_dir)
    if as_json:
        click.echo(json.dumps(summary, indent=2))
    else:
        plants = summary.get("plant") or summary.get("plants") or plant or ""
        click.echo(f"{spec.scenario} [{plants}]: "
                   f"{summary['status']}  {summary.get('message', '')}")
        for key in ("completion_time", "switches", "max_abs_beta", "max_abs_rho", "rms_rho"):
            if key in summary.get("metrics", {}):
                click.echo(f"  {key:<18s} {summary['metrics'][key]}")
        if out_dir:
            click.echo(f"  files in {out_dir}/")
    if summary["status"] in ("fell", "lost_landmark", "timeout", "diverged"):
        sys.exit(EXIT_FAILURE_STATUS)


@cli.command()
@click.option("--out", "out_dir", default="results", show_default=True,
              type=click.Path(file_okay=False), help="Output folder.")
@click.option("--quick", is_flag=True, help="Skip display-only sensitivity runs (for CI).")
@_user_errors
def reproduce(out_dir: str, quick: bool) -> None:
    """Regenerate the paper figures 2-8, metrics.json and report.md (claims C1-C13)."""
    from ..experiments.reproduce import claims_table
    from ..experiments.reproduce import reproduce as run_all

    with click.progressbar(length=100, label="reproducing", file=sys.stderr,
                           show_eta=False, item_show_func=lambda s: s) as bar:
        stage = {"n": 0}

        def progress(text: str) -> None:
            stage["n"] += 1
            bar.update(min(12, 100 - bar.pos), text)

        metrics = run_all(out_dir, quick=quick, progress=progress)
        bar.update(100 - bar.pos, "done")
    click.echo(claims_table(metrics["claims"]))
    click.echo(f"\nwrote {len(metrics['figures'])} figures, metrics.json and report.md to "
               f"{out_dir}/ in {metrics['wall_time_s']:.1f} s")


@cli.command()
@click.argument("run_file", type=click.Path(dir_okay=False))
@click.option("--out", "out_path", type=click.Path(dir_okay=False),
              help="Output .gif (or .mp4 with ffmpeg); default: RUN_FILE with .gif.")
@click.option("--fps", default=25, show_default=True, type=click.IntRange(1, 120),
              help="Frames per second.")
@click.option("--speed", type=click.FloatRange(min=0.0, min_open=True),
              help="Playback speed factor (default: real time up to 20 s of video).")
@_user_errors
def animate(run_file: str, out_path: str | None, fps: int, speed: float | None) -> None:
    """Animate a saved run (.npz from --out): top view and side view of the body."""
    from ..viz.animate import animate_from_npz

    try:
        path = animate_from_npz(run_file, out_path, fps=fps, speed=speed)
    except RuntimeError as exc:  # e.g. no ffmpeg for .mp4
        raise ValueError(str(exc)) from None
    click.echo(f"wrote {path}")


def load_robot_toml(path: Path, base: WIPParams | None = None) -> WIPParams:
    """Robot parameters from a TOML file: its ``[robot]`` table, else its top level."""
    import tomllib

    with open(path, "rb") as fh:
        data = tomllib.load(fh)
    data = data.get("robot", data)
    if base is not None and "preset" not in data:
        return base.replace(**data)
    return WIPParams.from_dict(data)


from .study_cmd import study as _study_cmd  # noqa: E402

cli.add_command(_study_cmd)


def main() -> None:
    """Console-script entry point."""
    cli(prog_name="wipservo")


if __name__ == "__main__":  # pragma: no cover
    main()
