"""The scenario, study and example files shipped with the package (``wipservo/data``).

In a source checkout ``wipservo/data`` links to the repository's ``scenarios/`` and
``examples/``, so a wheel install can run and copy them. A shipped file is named by its
file stem (``annulus_pfl``, ``study_annulus_noise``), its file name (``annulus_pfl.toml``,
``01_balance_lqr_vs_pfl.py``) or the path a source checkout uses
(``scenarios/annulus_pfl.toml``, ``scenarios/studies/study_annulus_noise.toml``).
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

__all__ = ["ShippedFile", "shipped_files", "find_shipped"]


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
