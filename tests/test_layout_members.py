"""The flat layout's named members (sim/layout.py): in range, disjoint, used.

Each block of the episode layout declares its fields and, where a stage reads single
entries, the names of the entries (``members``); the stages read them through the module
constants ``<prefix>_<MEMBER>``. These tests hold the declarations against the constants
and against the sources that read and write them.
"""

from __future__ import annotations

import functools
import re
from pathlib import Path

import pytest

import wipservo.sim.layout as lay
from wipservo.sim.layout import I_BLOCK, P_BLOCK, X_BLOCK, Block

BLOCKS = (P_BLOCK, I_BLOCK, X_BLOCK)
SIM = Path(lay.__file__).resolve().parent
#: Where the layout is read and written: the package (the tick, its drivers, the packers
#: and hooks, the study rows), the layout's own declarations left out.
SOURCES = [p for p in sorted(SIM.parent.rglob("*.py")) if p != SIM / "layout.py"]


def _members() -> list[tuple[Block, object, int, str]]:
    return [(b, f, i, m) for b in BLOCKS for f in b.fields.values()
            for i, m in enumerate(f.members)]


def test_fields_tile_each_block_without_overlap() -> None:
    for block in BLOCKS:
        end = 0
        for f in sorted(block.fields.values(), key=lambda f: f.offset):
            assert f.offset == end, f"{block.name}.{f.name} at {f.offset}, expected {end}"
            assert f.size >= 0
            end = f.offset + f.size
        assert end == block.size


def test_every_member_constant_is_its_declared_offset_in_range() -> None:
    seen: dict[tuple[str, int], str] = {}
    assert len(_members()) > 100
    for block, f, i, m in _members():
        name = f.constant(m)
        assert hasattr(lay, name), f"{block.name}.{f.name}.{m}: no constant {name}"
        off = getattr(lay, name)
        assert off == f.offset + i, f"{name} = {off}, declared {f.offset + i}"
        assert f.offset <= off < f.offset + f.size <= block.size
        key = (block.name, off)
        assert key not in seen, f"{name} overlaps {seen[key]}"
        seen[key] = name


def test_members_are_declared_once_per_entry() -> None:
    for block in BLOCKS:
        for f in block.fields.values():
            if f.members:
                assert len(f.members) == f.size == len(set(f.members)), f.name
                assert f.prefix, f.name


def test_a_bad_member_declaration_is_refused() -> None:
    b = Block("T")
    with pytest.raises(ValueError, match="distinct members"):
        b.add("a", 2, members=("x", "x"), prefix="T_A")
    with pytest.raises(ValueError, match="distinct members"):
        b.add("b", 3, members=("x", "y"), prefix="T_B")
    with pytest.raises(ValueError, match="distinct members"):
        b.add("c", 2, members=("x", "y"))


_ASSIGN = re.compile(r"(?<![=!<>+\-*/])=(?!=)|\+=|-=")


@functools.cache
def _code_lines() -> tuple[str, ...]:
    """The sim sources' code lines, comments and import lists left out."""
    out = []
    for path in SOURCES:
        for line in path.read_text().splitlines():
            code = line.split("#", 1)[0]
            if re.fullmatch(r"\s*[A-Za-z0-9_]+,\s*", code) or code.lstrip().startswith("from "):
                continue
            if "[" in code:
                out.append(code)
    return tuple(out)


def _uses(pattern: str) -> tuple[bool, bool]:
    """(written, read) of ``pattern`` as an index in the sim sources: written where it
    stands before the line's assignment (``A[NAME] = ...``, ``+=``, a tuple target),
    read anywhere else."""
    written = read = False
    pat = re.compile(pattern)
    for code in _code_lines():
        eq = _ASSIGN.search(code)
        for m in pat.finditer(code):
            if eq is not None and m.start() < eq.start():
                written = True
                read = read or eq.group(0) != "="  # += reads too
            else:
                read = True
    return written, read


@pytest.mark.parametrize("block", BLOCKS, ids=lambda b: b.name)
def test_every_member_is_written_and_read(block: Block) -> None:
    missing = []
    for f in block.fields.values():
        for m in f.members:
            name = f.constant(m)
            w, r = _uses(rf"\[(?:lay\.)?{name}\]")
            # a member may also be reached as a whole-field slice or a loop over the field
            # (X[X_S + i], X[X_MEAS:X_MEAS + 9]): then the field counts for it
            whole_w, whole_r = _uses(rf"\[(?:lay\.)?{f.prefix}(?::| \+ [a-z]\b)")
            if not (w or whole_w) or not (r or whole_r):
                missing.append(f"{name} (written {w or whole_w}, read {r or whole_r})")
    assert not missing, missing


def test_the_stages_read_no_member_by_number() -> None:
    """stages.py and episode.py read single entries by name: no ``X[o + 2]``,
    ``X[X_S + 3]``, ``P[g + 4]`` (a loop index or a per-dot stride is allowed)."""
    bad = []
    pat = re.compile(r"\b(?:[XPIR]|F)_[A-Z_]+ \+ [0-9]+\b(?!\])|\[[a-z]+ \+ [0-9]+\]|"
                     r"\[(?:[XP]_[A-Z_]+) \+ [0-9]+\]")
    for name in ("stages.py", "episode.py"):
        for k, line in enumerate((SIM / name).read_text().splitlines(), 1):
            code = line.split("#", 1)[0]
            for m in pat.finditer(code):
                txt = m.group(0)
                if re.search(r":\s*$", code[:m.start()]) or re.search(r"\[[A-Z_]+:", code):
                    continue  # a slice's end: the field's size
                if "P_K + 12" in txt or "N_RNG" in code:
                    continue
                bad.append(f"{name}:{k}: {txt}")
    assert not bad, bad
