"""The durable run store of a study or sweep: one SQLite database in the output folder.

A study writes its runs into ``DIR/runs.sqlite`` as they finish, one transaction per
finished chunk, in WAL mode (``sqlite3`` from the standard library). A study killed at
any point (Ctrl-C, SIGKILL, power loss) leaves a valid database holding every committed
run; ``--resume`` continues from it, and the files ``study.json``, ``runs.csv`` and
``study.png`` are rendered from it at the end.

Tables
------
``meta(key, value)``
    ``format`` (:data:`STORE_FORMAT`), ``kind`` (``study`` or ``sweep``),
    ``package_version``, ``seed`` and ``spec``: the canonical JSON of everything that
    decides the runs (scenario, plant, number of runs, seed, perturbations, base tables,
    engine, success tolerance, grid). A resume must give the same spec.
``runs(idx, seed, status, outcome, success, values_json, row_json)``
    One row per finished run: its index, simulation seed (as decimal text: a full
    64-bit seed does not fit SQLite's signed integers), status, outcome, success and
    the sampled perturbations; ``row_json`` is the whole run row (metrics included),
    whose floats round-trip exactly through JSON.
"""

from __future__ import annotations

import json
import sqlite3
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from .._atomic import OutputError, create_shared_file

__all__ = ["STORE_NAME", "STORE_FORMAT", "RunStore", "StoreMismatchError", "OUR_FILES",
           "prepare_out_dir", "clear_worst_runs", "read_store"]

STORE_NAME = "runs.sqlite"
STORE_FORMAT = "wipservo-store-1"
#: Files a study or sweep writes into its folder (``--overwrite`` removes only these).
OUR_FILES = ("study.json", "runs.csv", "runs.parquet", "study.png", "sweep.json",
             "sweep.png", STORE_NAME, STORE_NAME + "-wal", STORE_NAME + "-shm",
             STORE_NAME + "-journal")


class StoreMismatchError(ValueError):
    """``--resume`` into a store of another study (the message names the field)."""


def _canonical(spec: Mapping[str, Any]) -> str:
    return json.dumps(spec, sort_keys=True, separators=(",", ":"), allow_nan=True)


def _ours(name: str) -> bool:
    return name in OUR_FILES or (name.startswith("run_") and name.endswith(".npz"))


def prepare_out_dir(out_dir: str | Path, *, resume: bool, overwrite: bool,
                    what: str = "--out") -> Path:
    """Check and clear the output folder before a study starts (before any run).

    Parameters
    ----------
    out_dir : path
        The folder (created when missing).
    resume : bool
        Keep an existing store (its spec is checked when the study opens it).
    overwrite : bool
        Remove the files of a previous study or sweep (only the names in
        :data:`OUR_FILES` and ``run_*.npz``; other files are left alone).
    what : str
        The flag, for messages.

    Raises
    ------
    ValueError
        A non-empty folder without ``resume`` or ``overwrite``, or both flags.
    OutputError
        An unwritable folder (before the first run).
    """
    from .._atomic import ensure_writable_dir

    if resume and overwrite:
        raise ValueError("--resume and --overwrite: give at most one")
    d = Path(out_dir)
    if d.exists() and not d.is_dir():
        raise OutputError(20, f"{what} {str(d)!r}: is a file, expected a folder")
    entries = sorted(p.name for p in d.iterdir()) if d.is_dir() else []
    if entries and not (resume or overwrite):
        kind = ("holds a study store (runs.sqlite)" if STORE_NAME in entries
                else f"is not empty ({len(entries)} entries)")
        raise ValueError(f"{what} {str(d)!r}: {kind}; allowed: an empty folder, "
                         "--resume (continue that study) or --overwrite (replace it)")
    ensure_writable_dir(d, what)
    if overwrite:
        for name in entries:
            if _ours(name) and (d / name).is_file():
                (d / name).unlink()
    return d


def clear_worst_runs(out_dir: str | Path) -> None:
    """Remove the ``run_*.npz`` files of a resumed study (rendered anew at its end)."""
    for p in Path(out_dir).glob("run_*.npz"):
        if p.is_file():
            p.unlink()


class RunStore:
    """The SQLite run store of one study or sweep (module docstring).

    Parameters
    ----------
    path : path
        The database file (``DIR/runs.sqlite``).
    spec : mapping
        What decides the runs (JSON-able); written on creation, compared on reopening.
    kind : {"study", "sweep"}
    seed : int
        The study seed (also inside ``spec``).

    Raises
    ------
    StoreMismatchError
        The file holds another study (the message names the differing fields).
    """

    def __init__(self, path: str | Path, spec: Mapping[str, Any], *, kind: str = "study",
                 seed: int = 0) -> None:
        from .. import __version__

        self.path = Path(path)
        # SQLite would create the file 0o644 & ~umask; its -wal and -shm files copy the
        # database file's mode, so creating it with the umask's mode covers all three
        create_shared_file(self.path)
        self._conn = sqlite3.connect(str(self.path), timeout=30.0)
        c = self._conn
        c.execute("PRAGMA journal_mode=WAL")
        c.execute("PRAGMA synchronous=NORMAL")
        with c:
            c.execute("CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT)")
            c.execute("CREATE TABLE IF NOT EXISTS runs (idx INTEGER PRIMARY KEY, "
                      "seed TEXT NOT NULL, status TEXT NOT NULL, outcome TEXT NOT NULL, "
                      "success INTEGER NOT NULL, values_json TEXT NOT NULL, "
                      "row_json TEXT NOT NULL)")
        meta = dict(c.execute("SELECT key, value FROM meta").fetchall())
        canon = _canonical(spec)
        if not meta:
            with c:
                c.executemany("INSERT INTO meta VALUES (?, ?)", [
                    ("format", STORE_FORMAT), ("kind", kind),
                    ("package_version", __version__), ("seed", str(seed)),
                    ("spec", canon)])
            return
        if meta.get("format") != STORE_FORMAT:
            self.close()
            raise StoreMismatchError(f"{self.path}: format {meta.get('format')!r}, "
                                     f"allowed {STORE_FORMAT!r}")
        if meta.get("kind") != kind:
            self.close()
            raise StoreMismatchError(f"{self.path}: holds a {meta.get('kind')}, not a {kind}")
        if meta.get("spec") != canon:
            old = json.loads(meta["spec"])
            new = json.loads(canon)
            diff = sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))
            self.close()
            shown = ", ".join(f"{k} = {old.get(k)!r} (stored) vs {new.get(k)!r}"
                              for k in diff[:3])
            raise StoreMismatchError(f"--resume: {self.path} holds another {kind}: {shown}; "
                                     "allowed: the same spec, or --overwrite")

    # ------------------------------------------------------------------ access
    def done(self) -> set[int]:
        """Indices of the committed runs."""
        return {int(r[0]) for r in self._conn.execute("SELECT idx FROM runs")}

    def add(self, rows: Iterable[Mapping[str, Any]]) -> int:
        """Commit finished run rows in one transaction; how many."""
        data = [(int(r["index"]), str(r["seed"]), str(r["status"]), str(r["outcome"]),
                 int(bool(r["success"])), _canonical(r.get("values", {})), _canonical(r))
                for r in rows]
        with self._conn:
            self._conn.executemany("INSERT OR REPLACE INTO runs VALUES (?, ?, ?, ?, ?, ?, ?)",
                                   data)
        return len(data)

    def rows(self) -> list[dict[str, Any]]:
        """Every committed run row, by index."""
        return [json.loads(r[0]) for r in
                self._conn.execute("SELECT row_json FROM runs ORDER BY idx")]

    def meta(self) -> dict[str, str]:
        """The ``meta`` table."""
        return dict(self._conn.execute("SELECT key, value FROM meta").fetchall())

    def __len__(self) -> int:
        return int(self._conn.execute("SELECT COUNT(*) FROM runs").fetchone()[0])

    def close(self) -> None:
        """Checkpoint the WAL into the database and close."""
        try:
            self._conn.execute("PRAGMA wal_checkpoint(TRUNCATE)")
        except sqlite3.Error:
            pass
        self._conn.close()

    def __enter__(self) -> RunStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def read_store(path: str | Path) -> tuple[dict[str, str], list[dict[str, Any]]]:
    """``(meta, rows)`` of a store file, read-only."""
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"{str(p)!r} not found (not a run store)")
    conn = sqlite3.connect(f"file:{p}?mode=ro", uri=True)
    try:
        meta = dict(conn.execute("SELECT key, value FROM meta").fetchall())
        rows = [json.loads(r[0]) for r in conn.execute("SELECT row_json FROM runs ORDER BY idx")]
    finally:
        conn.close()
    return meta, rows
