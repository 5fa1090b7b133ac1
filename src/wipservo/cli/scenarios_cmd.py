"""``wipservo scenarios``: the scenario, study and example files shipped with the package.

The files live in ``wipservo/data`` (in a source checkout: links to the repository's
``scenarios/`` and ``examples/``), so a wheel install can run and copy them. A shipped
file is named by its file stem (``annulus_pfl``, ``study_annulus_noise``), its file name
(``annulus_pfl.toml``, ``01_balance_lqr_vs_pfl.py``) or the path a source checkout uses
(``scenarios/annulus_pfl.toml``, ``scenarios/studies/study_annulus_noise.toml``).
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import click

from ._errors import EXIT_CODES_EPILOG, handle_errors

__all__ = ["ShippedFile", "shipped_files", "find_shipped", "resolve_scenario_arg", "scenarios"]


@dataclass(frozen=True)
class ShippedFile:
    """One shipped file: its name, kind, path and one-line description."""

    name: str        #: e.g. "annulus_pfl", "study_annulus_noise", "01_balance_lqr_vs_pfl.py"
    kind: str        #: "scenario", "study" or "example"
    rel: str         #: path under the data root, e.g. "scenarios/annulus_pfl.toml"
    path: Path       #: the file on disk
    description: str


def _data_root() -> Path:
    return Path(str(resources.files("wipservo.data")))


def _toml_description(path: Path) -> str:
    try:
        return str(tomllib.loads(path.read_text(encoding="utf-8")).get("description", ""))
    except (OSError, tomllib.TOMLDecodeError):
        return ""


def _example_description(path: Path) -> str:
    """First sentence of the script's module docstring."""
    import ast

    doc = ast.get_docstring(ast.parse(path.read_text(encoding="utf-8"))) or ""
    para = " ".join(doc.split("\n\n", 1)[0].split()).replace("``", "`")
    return para.split(". ", 1)[0].rstrip(".") + "." if para else ""


def shipped_files() -> list[ShippedFile]:
    """Every shipped scenario, study and example file, sorted by kind and name."""
    root = _data_root()
    out: list[ShippedFile] = []
    for p in sorted((root / "scenarios").glob("*.toml")):
        out.append(ShippedFile(p.stem, "scenario", f"scenarios/{p.name}", p,
                               _toml_description(p)))
    for p in sorted((root / "scenarios" / "studies").glob("*.toml")):
        out.append(ShippedFile(p.stem, "study", f"scenarios/studies/{p.name}", p,
                               _toml_description(p)))
    for p in sorted((root / "examples").glob("*.py")):
        out.append(ShippedFile(p.name, "example", f"examples/{p.name}", p,
                               _example_description(p)))
    return out


def find_shipped(name: str) -> ShippedFile | None:
    """The shipped file called ``name`` (see the module docstring), or None."""
    key = name.replace("\\", "/").removeprefix("./")
    for f in shipped_files():
        stem = f.rel.rsplit("/", 1)[-1].removesuffix(".toml")
        if key in (f.name, f.rel, f.rel.removeprefix("scenarios/"), stem, stem + ".toml"):
            return f
    return None


def resolve_scenario_arg(scenario_file: str | None, name: str | None,
                         builtin: tuple[str, ...]) -> tuple[str | None, str | None]:
    """``(SCENARIO_FILE, --scenario NAME)`` with shipped files resolved.

    A SCENARIO_FILE that does not exist but names a shipped file (``scenarios/annulus_pfl.toml``
    run outside a source checkout) becomes that file; a NAME that is not a built-in scenario
    but names a shipped scenario or study file becomes that file.
    """
    if scenario_file is not None and not Path(scenario_file).exists():
        f = find_shipped(scenario_file)
        if f is not None and f.kind != "example":
            return str(f.path), name
    if name is not None and name not in builtin:
        f = find_shipped(name)
        if f is not None and f.kind != "example":
            return str(f.path), None
    return scenario_file, name


@click.command(epilog=EXIT_CODES_EPILOG)
@click.argument("name", required=False)
@click.option("--out", "out_file", type=click.Path(dir_okay=False),
              help="Write the file NAME here instead of printing it.")
@click.option("--copy", "copy_dir", type=click.Path(file_okay=False),
              help="Copy every shipped file into DIR (scenarios/, scenarios/studies/, "
              "examples/ as in the repository).")
@click.option("--overwrite", is_flag=True, help="With --copy or --out: replace existing files.")
@handle_errors
def scenarios(name: str | None, out_file: str | None, copy_dir: str | None,
              overwrite: bool) -> None:
    """List the shipped scenario, study and example files, print one or copy them out.

    Without arguments: one line per file (name and description). With NAME: print the
    file (or write it to --out). With --copy DIR: copy them all. A shipped scenario runs
    by name: wipservo run --scenario annulus_pfl.
    """
    from .._atomic import ensure_writable_dir, ensure_writable_file, write_text

    files = shipped_files()
    if copy_dir is not None:
        if name is not None or out_file is not None:
            raise ValueError("--copy DIR: give no NAME and no --out")
        root = ensure_writable_dir(copy_dir, "--copy")
        targets = [(f, Path(root) / f.rel) for f in files]
        existing = [str(t) for _, t in targets if t.exists()]
        if existing and not overwrite:
            raise ValueError(f"--copy {copy_dir}: {existing[0]} exists "
                             f"({len(existing)} of {len(targets)} files); allowed: a folder "
                             "without them, or --overwrite")
        for f, t in targets:
            t.parent.mkdir(parents=True, exist_ok=True)
            write_text(t, f.path.read_text(encoding="utf-8"))
        click.echo(f"copied {len(targets)} files into {copy_dir}/")
        return
    if name is None:
        if out_file is not None:
            raise ValueError("--out F: give the NAME of the file to write")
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
        raise ValueError(f"NAME {name!r}: not a shipped file; allowed: "
                         + ", ".join(f.name for f in files))
    text = f.path.read_text(encoding="utf-8")
    if out_file is None:
        click.echo(text, nl=False)
        return
    if Path(out_file).exists() and not overwrite:
        raise ValueError(f"--out {out_file}: exists; allowed: a new file, or --overwrite")
    ensure_writable_file(out_file, "--out")
    write_text(out_file, text)
    click.echo(f"wrote {out_file}")
