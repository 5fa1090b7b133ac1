"""docs/parameters.md is what tools/gen_parameters.py generates from the code now."""

from __future__ import annotations

import dataclasses
import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _gen():
    spec = importlib.util.spec_from_file_location("gen_parameters",
                                                  ROOT / "tools" / "gen_parameters.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_committed_reference_is_current():
    gen = _gen()
    text = (ROOT / "docs" / "parameters.md").read_text(encoding="utf-8")
    assert text == gen.render(gen.sources()), (
        "docs/parameters.md is out of date: run python tools/gen_parameters.py")


def test_every_schema_key_and_perturbation_is_listed():
    from wipservo.experiments.schema import TABLES
    from wipservo.experiments.study import PERTURBATIONS

    text = (ROOT / "docs" / "parameters.md").read_text(encoding="utf-8")
    for table, fields in TABLES.items():
        assert f"## `[{table}]`" in text
        for key, f in fields.items():
            assert f"| `{key}` | {f.allowed().replace('|', chr(92) + '|')} |" in text, (table, key)
    from wipservo.experiments.assemble import LEGACY_KEYS

    for key in PERTURBATIONS:
        if key in LEGACY_KEYS:  # listed as "`old` = `TABLE.KEY`"
            assert f"`{key}` = `{LEGACY_KEYS[key]}`" in text
        else:
            assert f"| `{key}` |" in text


def test_reference_follows_its_sources():
    """A changed bound, default or doc in the sources shows in the output."""
    gen = _gen()
    src = gen.sources()
    base = gen.render(src)
    from wipservo.experiments.schema import Field

    tables = {t: dict(f) for t, f in src["tables"].items()}
    tables["servo"]["v0"] = Field("real", 0.0, 7.0)
    assert "| `v0` | a finite number in [0, 7] |" in gen.render({**src, "tables": tables})

    @dataclasses.dataclass(frozen=True)
    class Fake:
        """A stand-in.

        Parameters
        ----------
        v0 : float
            A documented speed [m/s].
        """

        v0: float = 0.123

    out = gen.render({**src, "dataclasses": {**src["dataclasses"], "servo": Fake}})
    assert "| 0.123 | A documented speed [m/s]. |" in out and out != base


def test_no_text_reads_as_a_reference_link():
    """'[a, b] [m]' is a Markdown reference link to 'm' for mkdocs-autorefs, and the
    strict docs build of .ci/run fails on its missing target; meanings avoid it."""
    import re

    text = (ROOT / "docs" / "parameters.md").read_text(encoding="utf-8")
    hits = [line for line in text.splitlines() if re.search(r"\][ ]?\[[^\]]*\]", line)]
    assert not hits, hits[:3]
