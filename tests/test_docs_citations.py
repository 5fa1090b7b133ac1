"""Every design section the code and the README cite exists in docs/."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SOURCES = [*ROOT.glob("src/wipservo/**/*.py"), *ROOT.glob("tests/*.py"),
           *ROOT.glob("tools/*.py"), *ROOT.glob("examples/*.py"), *ROOT.glob("scenarios/**/*.toml"),
           ROOT / "README.md"]


def _headings(doc: str) -> set[str]:
    text = (ROOT / "docs" / doc).read_text(encoding="utf-8")
    return set(re.findall(r"^#{2,3} (\d+(?:\.\d+)?)[. ]", text, re.M))


def _cited(name: str) -> dict[str, list[str]]:
    """Section numbers cited as ``NAME N.M`` (also ``NAME N.M-N.K``, ``NAME N.M / N.K``)."""
    out: dict[str, list[str]] = {}
    pat = re.compile(re.escape(name) + r"`?\s+(\d+(?:\.\d+)?(?:\s*(?:-|,|/|and)\s*\d+(?:\.\d+)?)*)")
    for path in SOURCES:
        if "test_docs_citations" in path.name:
            continue
        for m in pat.finditer(path.read_text(encoding="utf-8")):
            for num in re.findall(r"\d+(?:\.\d+)?", m.group(1)):
                out.setdefault(num, []).append(str(path.relative_to(ROOT)))
    return out


def test_every_cited_equations_section_exists():
    cited, have = _cited("equations.md"), _headings("equations.md")
    assert len(cited) > 20  # the extraction works
    missing = {n: f for n, f in cited.items() if n not in have}
    assert not missing, f"cited in code, missing from docs/equations.md: {missing}"


def test_every_cited_spec_section_exists():
    cited, have = _cited("SPEC.md"), _headings("design.md")
    assert cited
    missing = {n: f for n, f in cited.items() if n not in have}
    assert not missing, f"cited as SPEC.md N, missing from docs/design.md: {missing}"


def test_readme_cites_no_file_outside_the_repository():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    assert "shared/" not in text
    for rel in re.findall(r"`(docs/[\w/.-]+\.md)`", text):
        assert (ROOT / rel).is_file(), rel
