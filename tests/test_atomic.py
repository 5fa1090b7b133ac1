"""Atomic output helpers: a failed or interrupted write leaves the old file intact."""

from __future__ import annotations

import errno
import os
from pathlib import Path

import numpy as np
import pytest

from wipservo._atomic import (
    OutputError,
    atomic_path,
    ensure_writable_dir,
    save_npz,
    write_json,
    write_text,
)


def test_write_text_replaces_and_leaves_no_temp(tmp_path: Path) -> None:
    p = tmp_path / "a.json"
    write_json(p, {"x": 1})
    write_json(p, {"x": 2})
    assert p.read_text().count("2") == 1
    assert sorted(os.listdir(tmp_path)) == ["a.json"]


def test_interrupted_write_keeps_old_file(tmp_path: Path) -> None:
    p = tmp_path / "report.md"
    write_text(p, "old")
    with pytest.raises(KeyboardInterrupt), atomic_path(p) as tmp:
        tmp.write_text("half")
        raise KeyboardInterrupt
    assert p.read_text() == "old"
    assert os.listdir(tmp_path) == ["report.md"]


def test_disk_full_is_one_line_naming_the_file(tmp_path: Path, monkeypatch) -> None:
    p = tmp_path / "run.npz"
    save_npz(p, t=np.arange(3.0))

    def full(*a, **k):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "replace", full)
    with pytest.raises(OutputError) as ei:
        save_npz(p, t=np.arange(5.0))
    msg = str(ei.value)
    assert "run.npz" in msg and "no space" in msg and "\n" not in msg
    monkeypatch.undo()
    with np.load(p) as z:  # the old file is still whole
        assert len(z["t"]) == 3
    assert os.listdir(tmp_path) == ["run.npz"]


def test_ensure_writable_dir_rejects_a_file(tmp_path: Path) -> None:
    f = tmp_path / "f"
    f.write_text("x")
    with pytest.raises(OutputError, match="is a file"):
        ensure_writable_dir(f)
    with pytest.raises(OutputError, match="cannot write"):
        ensure_writable_dir(f / "sub")


@pytest.mark.skipif(os.geteuid() == 0, reason="root ignores permissions")
def test_ensure_writable_dir_rejects_read_only(tmp_path: Path) -> None:
    d = tmp_path / "ro"
    d.mkdir()
    d.chmod(0o500)
    try:
        with pytest.raises(OutputError, match="permission denied"):
            ensure_writable_dir(d)
    finally:
        d.chmod(0o700)
