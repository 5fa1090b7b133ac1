"""``wipservo params``: robot parameters and derived quantities; with ``--table``, the
declared parameters of any scenario table (their one declaration,
:mod:`wipservo.params.declare`).

Exit codes: 0 printed, 2 bad input (a bad ``--config`` file), 3 internal error
(:mod:`wipservo.cli._errors`).
"""

from __future__ import annotations

import json
from pathlib import Path

import click

from ..errors import InputError
from ..params import WIPParams
from ._errors import EXIT_CODES_EPILOG, handle_errors
from ._options import option

__all__ = ["params", "load_robot_toml"]

_UNITS = {"m_x": "kg", "I_p": "kg m^2", "I_a": "kg m^2", "I_psi0": "kg m^2",
          "D": "kg^2 m^2", "a1": "s^-2", "a2": "s^-2", "b1": "rad s^-2/(N m)",
          "b2": "rad s^-2/(N m)", "b3": "rad s^-2/(N m)", "pitch_pole": "rad/s"}


@click.command("params", epilog=EXIT_CODES_EPILOG)
@click.option("--preset", type=click.Choice(["segway_rmp200", "pathak"]),
              default="segway_rmp200", show_default=True, help="Parameter preset.")
@click.option("--config", "config_path", type=click.Path(dir_okay=False),
              help="TOML file with robot parameters: a [robot] table (other tables, e.g. "
              "of a scenario file, are ignored) or top-level keys, not both.")
@click.option("--table", "table", metavar="TABLE",
              help="List the declared parameters of a scenario table instead (name, "
              "default, allowed values, unit, whether a study may perturb it, meaning): "
              "robot, servo, sensors, ... or 'all'.")
@option("--json")
@handle_errors
def params(preset: str, config_path: str | None, table: str | None, as_json: bool) -> None:
    """Print robot parameters and derived quantities (m_x, I_p, D, a1..b3, pitch pole),
    or with --table the declared parameters of a scenario table."""
    if table is not None:
        _print_declarations(table, as_json)
        return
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
    for k, v in out["derived"].items():
        click.echo(f"  {k:<24s} {v:12.6g}  {_UNITS.get(k, '')}")


def _print_declarations(table: str, as_json: bool) -> None:
    from ..experiments.schema import DECLARING
    from ..params.declare import declared

    names = list(DECLARING) if table == "all" else [table]
    if any(n not in DECLARING for n in names):
        raise InputError(f"--table {table!r}: allowed all, {', '.join(DECLARING)}")
    out = {}
    for name in names:
        cls = DECLARING[name]
        defaults = cls()
        out[name] = {k: {"default": getattr(defaults, k), "allowed": p.allowed(),
                         "unit": p.unit, "perturbable": p.perturb, "doc": p.doc}
                     for k, p in declared(cls).items()}
    if as_json:
        click.echo(json.dumps(out, indent=2, default=repr))
        return
    for name, fields in out.items():
        click.echo(f"[{name}] ({DECLARING[name].__name__})")
        for k, d in fields.items():
            unit = f" [{d['unit']}]" if d["unit"] else ""
            mark = " *" if d["perturbable"] else ""
            click.echo(f"  {k:<24s} = {d['default']!r:<10}{mark}  {d['allowed']}{unit}: "
                       f"{d['doc']}")
    click.echo("(* a study may perturb it: --perturb TABLE.KEY=...)")


def load_robot_toml(path: Path, base: WIPParams | None = None) -> WIPParams:
    """Robot parameters from a TOML file: its ``[robot]`` table, else its top level.

    A file with a ``[robot]`` table and top-level values beside it is refused (naming
    them): they would be silently dropped. Other tables (a scenario file's ``[servo]``,
    ``[task]``, ...) and the scenario file's own top-level keys (``scenario``,
    ``description``, ``plant``) are ignored.
    """
    from ..experiments.scenarios import read_toml
    from ..experiments.schema import check_tables

    data = read_toml(Path(path), "--config file")
    if "robot" in data:
        if not isinstance(data["robot"], dict):
            raise InputError(f"{path}: robot = {data['robot']!r}: expected a table [robot]")
        stray = sorted(k for k, v in data.items()
                       if k != "robot" and not isinstance(v, dict)
                       and k not in ("scenario", "description", "plant"))
        if stray:
            raise InputError(f"{path}: top-level {', '.join(stray)} beside a [robot] table "
                             "would be ignored; allowed: robot parameters in [robot] only, "
                             "or top-level keys only (no [robot] table)")
        data = data["robot"]
    check_tables({"robot": data}, source=str(path), allowed_tables=("robot",))
    if base is not None and "preset" not in data:
        return base.replace(**data)
    return WIPParams.from_dict(data)
