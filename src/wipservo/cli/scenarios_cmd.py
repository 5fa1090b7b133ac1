"""``wipservo scenarios``: the scenario, study and example files shipped with the package.

The files and their names: :mod:`wipservo.cli._shipped`.
"""

from __future__ import annotations

from pathlib import Path

import click

from ..errors import InputError
from ._errors import EXIT_CODES_EPILOG, handle_errors
from ._options import option, out_file_option
from ._shipped import ShippedFile, find_shipped, shipped_files

__all__ = ["ShippedFile", "shipped_files", "find_shipped", "scenarios"]


@click.command(epilog=EXIT_CODES_EPILOG)
@click.argument("name", required=False)
@out_file_option("write the shipped file NAME here instead of printing it")
@click.option("--copy", "copy_dir", type=click.Path(file_okay=False),
              help="Copy every shipped file into DIR (scenarios/, scenarios/studies/, "
              "examples/ as in the repository).")
@option("--overwrite")
@handle_errors
def scenarios(name: str | None, out_path: str | None, copy_dir: str | None,
              overwrite: bool) -> None:
    """List the shipped scenario, study and example files, print one or copy them out.

    Without arguments: one line per file (name and description). With NAME: print the
    file (or write it to --out). With --copy DIR: copy them all. A shipped scenario runs
    by name: wipservo run --scenario annulus_pfl.
    """
    from .._atomic import ensure_writable_dir, ensure_writable_file, write_text

    files = shipped_files()
    if copy_dir is not None:
        if name is not None or out_path is not None:
            raise InputError("--copy DIR: give no NAME and no --out")
        root = ensure_writable_dir(copy_dir, "--copy")
        targets = [(f, Path(root) / f.rel) for f in files]
        existing = [str(t) for _, t in targets if t.exists()]
        if existing and not overwrite:
            raise InputError(f"--copy {copy_dir}: {existing[0]} exists "
                             f"({len(existing)} of {len(targets)} files); allowed: a folder "
                             "without them, or --overwrite")
        for f, t in targets:
            t.parent.mkdir(parents=True, exist_ok=True)
            write_text(t, f.path.read_text(encoding="utf-8"))
        click.echo(f"copied {len(targets)} files into {copy_dir}/")
        return
    if name is None:
        if out_path is not None:
            raise InputError("--out F: give the NAME of the file to write")
        width = max(len(f.name) for f in files)
        for kind, title in (("scenario", "Scenarios (wipservo run --scenario NAME):"),
                            ("study", "Studies (wipservo study --scenario NAME):"),
                            ("example", "Examples (python FILE [OUT_DIR]):")):
            click.echo(title)
            for f in (f for f in files if f.kind == kind):
                click.echo(f"  {f.name:<{width}s}  {f.description}")
        return
    f = find_shipped(name)
    if f is None:
        raise InputError(f"NAME {name!r}: not a shipped file; allowed: "
                         + ", ".join(f.name for f in files))
    text = f.path.read_text(encoding="utf-8")
    if out_path is None:
        click.echo(text, nl=False)
        return
    if Path(out_path).exists() and not overwrite:
        raise InputError(f"--out {out_path}: exists; allowed: a new file, or --overwrite")
    ensure_writable_file(out_path, "--out")
    write_text(out_path, text)
    click.echo(f"wrote {out_path}")
