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

import errno
import json
import sqlite3
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from .._atomic import OutputError, create_shared_file
from ..errors import InputError, InputFileError

__all__ = ["STORE_NAME", "STORE_FORMAT", "RunStore", "StoreMismatchError", "OUR_FILES",
           "prepare_out_dir", "finish_out_dir", "clear_worst_runs", "read_store",
           "StoreDamagedError"]

STORE_NAME = "runs.sqlite"
STORE_FORMAT = "wipservo-store-1"
#: Files a study or sweep writes into its folder (``--overwrite`` removes only these).
OUR_FILES = ("study.json", "runs.csv", "runs.parquet", "study.png", "sweep.json",
             "sweep.png", STORE_NAME, STORE_NAME + "-wal", STORE_NAME + "-shm",
             STORE_NAME + "-journal")


class StoreMismatchError(InputError):
    """``--resume`` into a store of another study (the message names the field)."""


def _canonical(spec: Mapping[str, Any]) -> str:
    return json.dumps(spec, sort_keys=True, separators=(",", ":"), allow_nan=True)


def prepare_out_dir(out_dir: str | Path, *, resume: bool, overwrite: bool,
                    what: str = "--out") -> Path:
    """Check, lock and clear the output folder before a study starts (before any run).

    Parameters
    ----------
    out_dir : path
        The folder (created when missing).
    resume : bool
        Keep the existing store (its spec is checked when the study opens it); a folder
        without a store is refused.
    overwrite : bool
        Remove the files of a previous study or sweep: those its manifest lists, the
        store and the worst runs (``run_*.npz``); other files are left alone. A
        non-empty folder that is not wipservo's (no store, no manifest) is refused.
    what : str
        The flag, for messages.

    Raises
    ------
    ValueError
        A non-empty folder without ``resume`` or ``overwrite``, both flags, ``resume``
        without a store, ``overwrite`` of a folder wipservo did not write, or another
        live writer (:class:`wipservo.experiments.outdir.FolderLockedError`).
    OutputError
        An unwritable folder (before the first run).

    Notes
    -----
    The folder's lock (:mod:`wipservo.experiments.outdir`) is held from here to the end
    of the study (:func:`finish_out_dir`) or of the process; the atomic writer's
    temporary files left by a killed process are removed.
    """
    from .._atomic import ensure_writable_dir
    from . import outdir

    if resume and overwrite:
        raise InputError("--resume and --overwrite: give at most one")
    d = Path(out_dir)
    if d.exists() and not d.is_dir():
        raise OutputError(20, f"{what} {str(d)!r}: is a file, expected a folder")
    entries = sorted(p.name for p in d.iterdir()) if d.is_dir() else []
    has_store = STORE_NAME in entries
    manifest = outdir.read_manifest(d) if d.is_dir() else None
    if resume and not has_store:
        raise InputError(f"--resume: {what} {str(d)!r} holds no run store ({STORE_NAME}): "
                         "nothing to continue; allowed: the --out of a stopped study or "
                         "sweep, or leave out --resume")
    if resume:
        check_store_file(d / STORE_NAME)  # damage is named before anything is written
    mine = [n for n in entries if n not in (outdir.LOCK_NAME, outdir.MANIFEST_NAME)
            and not outdir._TEMP.match(n)]  # noqa: SLF001
    if mine and not (resume or overwrite):
        kind = ("holds a study store (runs.sqlite)" if has_store
                else f"is not empty ({len(mine)} entries)")
        raise InputError(f"{what} {str(d)!r}: {kind}; allowed: an empty folder, "
                         "--resume (continue that study) or --overwrite (replace it)")
    if overwrite and mine and not has_store and manifest is None:
        raise InputError(f"--overwrite: {what} {str(d)!r} is not a wipservo output folder "
                         f"(no {STORE_NAME}, no {outdir.MANIFEST_NAME}), and --overwrite "
                         "deletes only files wipservo wrote; allowed: an empty or new folder")
    ensure_writable_dir(d, what)
    outdir.acquire_lock(d, what)
    try:
        outdir.clean_temporaries(d)
        if overwrite:
            listed = set(manifest["files"]) if manifest is not None else set(OUR_FILES)
            for name in entries:
                if (name in listed or name.startswith(STORE_NAME) or _worst_run(name)) \
                        and (d / name).is_file() and not (d / name).is_symlink():
                    (d / name).unlink()
        outdir.record_outputs(d, [STORE_NAME])
    except BaseException:
        outdir.release_lock(d)
        raise
    return d


def finish_out_dir(out_dir: str | Path, names: Iterable[str] = ()) -> None:
    """Record the files written into the folder's manifest and release its lock."""
    from . import outdir

    d = Path(out_dir)
    flat = [STORE_NAME]
    for n in names:
        flat.extend([n] if isinstance(n, str) else [str(x) for x in n])
    try:
        outdir.record_outputs(d, flat)
    finally:
        outdir.release_lock(d)


def _worst_run(name: str) -> bool:
    return name.startswith("run_") and name.endswith(".npz")


def clear_worst_runs(out_dir: str | Path) -> None:
    """Remove the ``run_*.npz`` files of a resumed study (rendered anew at its end)."""
    for p in Path(out_dir).glob("run_*.npz"):
        if p.is_file():
            p.unlink()


class StoreDamagedError(InputError, sqlite3.DatabaseError):
    """A run store that SQLite cannot read, or that is not a wipservo store (bad input,
    exit 2; still a :class:`sqlite3.DatabaseError` for callers that catch those)."""


def _full(exc: BaseException) -> bool:
    return ("disk is full" in str(exc) or "database or disk is full" in str(exc)
            or (isinstance(exc, OSError) and exc.errno == errno.ENOSPC))


def _size(n: float) -> str:
    for unit in ("B", "kB", "MB", "GB", "TB"):
        if n < 1000 or unit == "TB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1000
    return f"{n:.1f} TB"  # pragma: no cover


def _readable_runs(path: Path) -> int | None:
    """How many run rows of a damaged store can still be read (None: none at all)."""
    try:
        conn = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
    except sqlite3.Error:
        return None
    n = 0
    try:
        for (text,) in conn.execute("SELECT row_json FROM runs ORDER BY idx"):
            json.loads(text)
            n += 1
    except (sqlite3.Error, ValueError):
        pass
    finally:
        conn.close()
    return n


def damaged(path: Path, exc: BaseException) -> StoreDamagedError:
    """The one-line error of a damaged store: the file, what SQLite says, the remedy."""
    what = str(exc).strip() or type(exc).__name__
    if "not a database" in what:
        what = "not an SQLite database (truncated, overwritten or another file)"
    n = _readable_runs(path)
    rescue = (f"{n} committed runs are still readable (`sqlite3 {path} .recover` saves "
              "them), " if n else "")
    return StoreDamagedError(f"{path}: damaged run store ({what}); {rescue}allowed: "
                             "--overwrite (start the study again) or another --out")


def check_store_file(path: Path) -> None:
    """Raise :class:`StoreDamagedError` for a store file SQLite finds damaged
    (``quick_check``) or that is not a wipservo store (read-only; nothing written)."""
    try:
        conn = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
    except sqlite3.Error as exc:
        raise damaged(path, exc) from None
    try:
        problems = [str(r[0]) for r in conn.execute("PRAGMA quick_check(3)").fetchall()]
        if problems != ["ok"]:
            raise sqlite3.DatabaseError("quick_check: " + "; ".join(problems))
        tables = {r[0] for r in conn.execute("SELECT name FROM sqlite_master "
                                             "WHERE type = 'table'")}
    except sqlite3.DatabaseError as exc:
        conn.close()
        raise damaged(path, exc) from None
    conn.close()
    if not {"meta", "runs"} <= tables:
        raise StoreDamagedError(f"{path}: not a wipservo run store (an SQLite database "
                                f"with the tables {sorted(tables)}); allowed: --overwrite "
                                "(replace it) or another --out")


def _full_error(path: Path, exc: BaseException, done: int, todo: int) -> OutputError:
    """The one-line error of a full disk under the store: path, free, needed, remedy."""
    import shutil

    try:
        size = sum(p.stat().st_size for p in (path, path.with_name(path.name + "-wal"))
                   if p.exists())
        free = shutil.disk_usage(path.parent).free
    except OSError:
        size, free = 0, 0
    per_run = size / done if done else 4096.0
    wal_room = 1000 * 4096  # SQLite checkpoints its write-ahead log at 1000 pages
    need = per_run * todo + wal_room
    return OutputError(errno.ENOSPC, f"cannot write {str(path)!r}: no space left on the "
                       f"device ({_size(free)} free; the remaining {todo} runs need about "
                       f"{_size(need)} with the write-ahead log's room); the {done} "
                       "committed runs are kept: free space and run the same command "
                       "with --resume")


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
    StoreDamagedError
        The file is damaged (SQLite's ``quick_check`` fails, or it is no SQLite
        database) or not a wipservo store; the message names the file, what is wrong,
        how many runs are still readable and the remedy.
    OutputError
        The disk is full (the message names the space needed).
    """

    def __init__(self, path: str | Path, spec: Mapping[str, Any], *, kind: str = "study",
                 seed: int = 0) -> None:
        from .. import __version__

        self.path = Path(path)
        #: Runs still to commit (for the full-disk estimate; set by the study).
        self.expected = 0
        existed = self.path.is_file() and self.path.stat().st_size > 0
        try:
            # SQLite would create the file 0o644 & ~umask; its -wal and -shm files copy
            # the database file's mode, so creating it with the umask's mode covers all
            # three
            create_shared_file(self.path)
            self._conn = sqlite3.connect(str(self.path), timeout=30.0)
        except sqlite3.Error as exc:
            raise damaged(self.path, exc) from None
        try:
            meta = self._open(spec, kind, seed, existed, __version__)
        except StoreDamagedError:
            self._conn.close()
            raise
        except sqlite3.DatabaseError as exc:
            self._conn.close()
            if _full(exc):
                raise _full_error(self.path, exc, 0, 0) from None
            raise damaged(self.path, exc) from None
        if meta is None:
            return
        canon = _canonical(spec)
        if meta.get("format") != STORE_FORMAT:
            self.close()
            raise StoreMismatchError(f"{self.path}: format {meta.get('format')!r}, "
                                     f"allowed {STORE_FORMAT!r}")
        if meta.get("kind") != kind:
            self.close()
            raise StoreMismatchError(f"--resume: {self.path} holds a {meta.get('kind')}, "
                                     f"not a {kind}; allowed: the same command, or "
                                     "--overwrite")
        if meta.get("spec") != canon:
            try:
                old = json.loads(meta.get("spec") or "")
            except ValueError:
                self.close()
                raise StoreDamagedError(f"{self.path}: damaged run store (its spec is not "
                                        "JSON); allowed: --overwrite") from None
            new = json.loads(canon)
            old = old if isinstance(old, dict) else {}
            diff = sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))
            self.close()
            shown = ", ".join(f"{k} = {old.get(k)!r} (stored) vs {new.get(k)!r}"
                              for k in diff[:3])
            raise StoreMismatchError(f"--resume: {self.path} holds another {kind}: {shown}; "
                                     "allowed: the same spec, or --overwrite")

    def _open(self, spec: Mapping[str, Any], kind: str, seed: int, existed: bool,
              version: str) -> dict[str, str] | None:
        """Set up (a new file: None) or check (an existing file: its meta) the database."""
        c = self._conn
        if existed:
            problems = [str(r[0]) for r in c.execute("PRAGMA quick_check(3)").fetchall()]
            if problems != ["ok"]:
                raise sqlite3.DatabaseError("quick_check: " + "; ".join(problems))
            tables = {r[0] for r in c.execute("SELECT name FROM sqlite_master "
                                              "WHERE type = 'table'")}
            if not {"meta", "runs"} <= tables:
                raise StoreDamagedError(f"{self.path}: not a wipservo run store (an SQLite "
                                        f"database with the tables {sorted(tables)}); "
                                        "allowed: --overwrite (replace it) or another --out")
        c.execute("PRAGMA journal_mode=WAL")
        c.execute("PRAGMA synchronous=NORMAL")
        with c:
            c.execute("CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT)")
            c.execute("CREATE TABLE IF NOT EXISTS runs (idx INTEGER PRIMARY KEY, "
                      "seed TEXT NOT NULL, status TEXT NOT NULL, outcome TEXT NOT NULL, "
                      "success INTEGER NOT NULL, values_json TEXT NOT NULL, "
                      "row_json TEXT NOT NULL)")
        meta = dict(c.execute("SELECT key, value FROM meta").fetchall())
        if not meta:
            if existed and len(self):
                raise StoreDamagedError(f"{self.path}: damaged run store (runs without "
                                        "their meta table); allowed: --overwrite")
            with c:
                c.executemany("INSERT INTO meta VALUES (?, ?)", [
                    ("format", STORE_FORMAT), ("kind", kind),
                    ("package_version", version), ("seed", str(seed)),
                    ("spec", _canonical(spec))])
            return None
        return meta

    # ------------------------------------------------------------------ access
    def done(self) -> set[int]:
        """Indices of the committed runs."""
        return {int(r[0]) for r in self._conn.execute("SELECT idx FROM runs")}

    def add(self, rows: Iterable[Mapping[str, Any]]) -> int:
        """Commit finished run rows in one transaction; how many.

        Raises
        ------
        OutputError
            The disk is full (the message names the store, the space free and about
            how much the remaining runs need; the committed runs are kept).
        """
        data = [(int(r["index"]), str(r["seed"]), str(r["status"]), str(r["outcome"]),
                 int(bool(r["success"])), _canonical(r.get("values", {})), _canonical(r))
                for r in rows]
        try:
            with self._conn:
                self._conn.executemany(
                    "INSERT OR REPLACE INTO runs VALUES (?, ?, ?, ?, ?, ?, ?)", data)
        except (sqlite3.Error, OSError) as exc:
            if _full(exc):
                done = len(self)
                raise _full_error(self.path, exc, done,
                                  max(len(data), self.expected - done)) from None
            if isinstance(exc, sqlite3.DatabaseError):
                raise damaged(self.path, exc) from None
            raise
        return len(data)

    def rows(self) -> list[dict[str, Any]]:
        """Every committed run row, by index.

        Raises
        ------
        StoreDamagedError
            A row that is not a JSON run row of its index (names the file and the row).
        """
        out = []
        try:
            cur = self._conn.execute("SELECT idx, row_json FROM runs ORDER BY idx")
            for idx, text in cur:
                try:
                    row = json.loads(text)
                except (TypeError, ValueError):
                    row = None
                if not isinstance(row, dict) or row.get("index") != idx or not all(
                        k in row for k in ("seed", "status", "outcome", "success")):
                    raise StoreDamagedError(
                        f"{self.path}: damaged run store (row {idx} is not a run row); "
                        f"{len(out)} runs before it are readable; allowed: --overwrite "
                        "(start again) or another --out")
                out.append(row)
        except StoreDamagedError:
            raise
        except sqlite3.DatabaseError as exc:
            raise damaged(self.path, exc) from None
        return out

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
    """``(meta, rows)`` of a store file, read-only.

    Raises
    ------
    FileNotFoundError
        No such file.
    StoreDamagedError
        The file is damaged or not a run store.
    """
    p = Path(path)
    if not p.is_file():
        raise InputFileError(f"{str(p)!r} not found (not a run store)")
    try:
        conn = sqlite3.connect(f"file:{p}?mode=ro", uri=True)
    except sqlite3.Error as exc:
        raise damaged(p, exc) from None
    try:
        meta = dict(conn.execute("SELECT key, value FROM meta").fetchall())
        rows = [json.loads(r[0]) for r in conn.execute("SELECT row_json FROM runs ORDER BY idx")]
    except (sqlite3.DatabaseError, ValueError) as exc:
        raise damaged(p, exc) from None
    finally:
        conn.close()
    return meta, rows


def resume_hint(out_dir: str | Path | None, kind: str = "study") -> str:
    """How to continue a stopped study or sweep (for the message of a lost worker)."""
    if out_dir is None:
        return (f"the {kind} had no --out, so nothing was kept: run it again (with --out "
                f"DIR a stopped {kind} continues with --resume)")
    path = Path(out_dir) / STORE_NAME
    try:
        n = len(read_store(path)[1])
    except (OSError, ValueError):
        n = 0
    return (f"{n} runs are committed in {path}: the same command with --resume continues "
            f"the {kind}")
