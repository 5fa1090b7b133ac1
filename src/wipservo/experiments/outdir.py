"""The output folder of a study or sweep: ownership, one writer, no leftovers.

A folder that wipservo writes a study or sweep into holds, besides the outputs:

``.wipservo-manifest.json``
    The folder is wipservo's (``--overwrite`` refuses a non-empty folder that holds
    neither this file nor a run store) and the names of the files it wrote there; an
    ``--overwrite`` deletes those (and the store), never a file it did not write.
``.wipservo.lock``
    Held while a study or sweep writes the folder: created with ``O_EXCL`` and holding
    the writer's host, process id and start time (``/proc/PID/stat``). A second writer
    is refused (exit 2, naming the holder); a stale lock (its process gone, or the id
    reused by another process: a different start time) is taken over. Released at the
    end of the study and at exit.

Temporary files of the atomic writer (``.NAME.XXXX.tmp.SUFFIX``) left by a process
killed mid-write are removed when the next study or sweep starts in the folder.
"""

from __future__ import annotations

import atexit
import contextlib
import errno
import json
import os
import re
import socket
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from .._atomic import OutputError, write_json
from ..errors import InputError

__all__ = ["MANIFEST_NAME", "LOCK_NAME", "acquire_lock", "release_lock", "read_manifest",
           "record_outputs", "clean_temporaries", "process_start_time", "FolderLockedError"]

MANIFEST_NAME = ".wipservo-manifest.json"
LOCK_NAME = ".wipservo.lock"
MANIFEST_FORMAT = "wipservo-out-1"
#: Hidden temporaries of the atomic writer (``_atomic._temp_name``: ``.STEM.`` and
#: mkstemp's 8 characters, ``.tmp.SUFFIX``) for the files a study or sweep writes, its
#: write probe, and numba-style ``NAME.tmp.UID`` leftovers of those names. Nothing else.
_TEMP = re.compile(r"^\.(?:(?:study|runs|sweep|run_[0-9]+|wipservo-manifest)"
                   r"\.[a-z0-9_]{8}\.tmp(?:\.[a-z]+)?"
                   r"|wipservo-write-test\.[a-z0-9_]{8})$")
_held: dict[str, str] = {}


class FolderLockedError(InputError):
    """Another live process writes the folder (the message names it)."""


def process_start_time(pid: int) -> str | None:
    """The start time of process ``pid`` (clock ticks since boot, ``/proc/PID/stat``
    field 22), or None where it is gone or unknown."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = stat.rsplit(")", 1)[-1].split()
    if len(fields) < 20 or fields[0] == "Z":
        return None
    return fields[19]


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _me() -> dict[str, Any]:
    return {"host": socket.gethostname(), "pid": os.getpid(),
            "start": process_start_time(os.getpid())}


def _read_lock(path: Path) -> dict[str, Any] | None:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return None
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def _stale(holder: dict[str, Any]) -> bool:
    if holder.get("host") not in (None, socket.gethostname()):
        return False  # another machine's process: cannot tell
    pid = holder.get("pid")
    if not isinstance(pid, int) or pid <= 0:
        return True
    if pid == os.getpid():
        return True  # this process (an earlier study in it): re-entrant
    if not _alive(pid):
        return True
    start = process_start_time(pid)
    return start is not None and holder.get("start") not in (None, start)


def acquire_lock(d: Path, what: str = "--out") -> Path:
    """Take the folder's lock (module docstring); a live holder is refused.

    Raises
    ------
    FolderLockedError
        Another live process holds the lock (its host, id and start time named).
    """
    path = d / LOCK_NAME
    me = _me()
    for _ in range(10):
        try:
            fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        except FileExistsError:
            holder = _read_lock(path)
            if holder is None:
                continue  # released meanwhile
            if holder and not _stale(holder):
                raise FolderLockedError(
                    f"{what} {str(d)!r}: another study or sweep is writing there (process "
                    f"{holder.get('pid')} on {holder.get('host')}, lock {path}); allowed: "
                    "wait for it to end, or another --out") from None
            if not holder:  # unreadable: being written just now, or its writer killed
                try:
                    age = time.time() - path.stat().st_mtime
                except FileNotFoundError:
                    continue
                if age < 2.0:
                    time.sleep(0.5)
                    continue
            with contextlib.suppress(FileNotFoundError):
                os.unlink(path)
            continue
        except OSError as exc:
            raise OutputError(exc.errno, f"{what} {str(d)!r}: cannot write the lock "
                              f"{LOCK_NAME} ({exc.strerror})") from None
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            json.dump(me, fh)
        _held[str(path)] = json.dumps(me, sort_keys=True)
        return path
    raise FolderLockedError(f"{what} {str(d)!r}: the lock {path} keeps changing hands; "
                            "allowed: one study or sweep at a time per folder")


def release_lock(d: Path) -> None:
    """Release the folder's lock if this process holds it."""
    path = Path(d) / LOCK_NAME
    if _held.pop(str(path), None) is None:
        return
    holder = _read_lock(path)
    if holder and holder.get("pid") == os.getpid():
        with contextlib.suppress(OSError):
            path.unlink()


@atexit.register
def _release_all() -> None:
    for p in list(_held):
        release_lock(Path(p).parent)


def read_manifest(d: Path) -> dict[str, Any] | None:
    """The folder's manifest, or None where it has none (or an unreadable one)."""
    try:
        data = json.loads((d / MANIFEST_NAME).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(data, dict) or data.get("format") != MANIFEST_FORMAT:
        return None
    files = data.get("files")
    data["files"] = sorted({str(f) for f in files if isinstance(f, str)
                            and "/" not in f and f not in ("", ".", "..")}) \
        if isinstance(files, list) else []
    return data


def record_outputs(d: str | Path, names: Iterable[str] = ()) -> None:
    """Add ``names`` (files written in ``d``) to its manifest; create it if missing."""
    d = Path(d)
    old = read_manifest(d) or {"format": MANIFEST_FORMAT, "files": []}
    files = sorted(set(old["files"]) | {str(n) for n in names})
    write_json(d / MANIFEST_NAME, {"format": MANIFEST_FORMAT, "files": files})


def clean_temporaries(d: Path) -> list[str]:
    """Remove the atomic writer's hidden temporary files left in ``d``; their names."""
    removed = []
    for p in d.iterdir():
        if _TEMP.match(p.name) and p.is_file() and not p.is_symlink():
            try:
                p.unlink()
            except OSError as exc:
                if exc.errno != errno.ENOENT:
                    raise OutputError(exc.errno, f"cannot remove {str(p)!r}: "
                                      f"{exc.strerror}") from None
            removed.append(p.name)
    return removed
