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


def load_robot_toml(path: Path, base: WIPParams | None = None) -> WIPParams:
    """Robot parameters from a TOML file: its ``[robot]`` table, else its top level."""
    import tomllib

    with open(path, "rb") as fh:
        data = tomllib.load(fh)
    data = data.get("robot", data)
    if base is not None and "preset" not in data:
        return base.replace(**data)
    return WIPParams.from_dict(data)


def main() -> None:
    """Console-script entry point."""
    cli(prog_name="wipservo")


if __name__ == "__main__":  # pragma: no cover
    main()
