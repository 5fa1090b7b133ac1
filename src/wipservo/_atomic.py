"""Atomic file output: every file the package writes goes through these helpers.

A file is written to a temporary name in its own folder, flushed to disk and moved into
place with :func:`os.replace`, so that a process killed half-way leaves either the old
file or the new one, never a truncated one. An ``OSError`` while writing (disk full,
permission denied, a file where a folder belongs) becomes :class:`OutputError`, one line
that names the file; the temporary file is removed and files written before stay valid.

Files get the mode a plain ``open(path, "w")`` would give them, ``0o666 & ~umask``
(``-rw-r--r--`` under the usual umask 022), not the ``0o600`` of the temporary file:
results are for sharing. The umask is read without changing it (``/proc/self/status`` on
Linux; elsewhere once, at import, when no other thread runs yet).
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

__all__ = ["OutputError", "atomic_path", "write_text", "write_json", "save_npz",
           "save_figure", "ensure_writable_dir", "ensure_writable_file", "current_umask",
           "file_mode", "create_shared_file"]


def _umask_once() -> int:
    mask = os.umask(0o022)  # at import: no other thread of this package runs yet
    os.umask(mask)
    return mask


_UMASK_AT_IMPORT = _umask_once()


def current_umask() -> int:
    """The process's file-mode creation mask, read without changing it.

    Linux: the ``Umask:`` line of ``/proc/self/status`` (so a later ``os.umask`` call is
    seen); elsewhere the mask at import of this module.
    """
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    return _UMASK_AT_IMPORT


def file_mode() -> int:
    """The mode of a new output file: ``0o666 & ~umask``."""
    return 0o666 & ~current_umask()


def create_shared_file(path: str | Path) -> Path:
    """Create ``path`` empty (if missing) with the umask's mode, for a writer that opens
    an existing file itself (the SQLite run store): ``os.open(..., 0o666)`` lets the
    kernel apply the umask, as ``open(path, "w")`` would."""
    p = Path(path)
    try:
        fd = os.open(p, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    except FileExistsError:
        return p
    os.close(fd)
    return p


class OutputError(OSError):
    """An output file or folder cannot be written (a user-facing, one-line error)."""

    def __str__(self) -> str:
        return str(self.strerror)


def _reason(exc: OSError) -> str:
    if exc.errno == errno.ENOSPC:
        return "no space left on the device"
    if exc.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
        return "permission denied (read-only folder or file)"
    if exc.errno == errno.ENOTDIR:
        return "a path component is a file, not a folder"
    if exc.errno == errno.EISDIR:
        return "it is a folder, not a file"
    return exc.strerror or str(exc)


def _temp_name(path: Path) -> Path:
    """A fresh temporary name next to ``path`` that keeps its suffix (format detection)."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=f".tmp{path.suffix}",
                               dir=path.parent)
    os.close(fd)
    return Path(tmp)


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path to write; on success move it onto ``path`` atomically.

    Parameters
    ----------
    path : str or Path
        The final file. Its folder must exist (see :func:`ensure_writable_dir`).

    Yields
    ------
    Path
        A temporary file in the same folder with the same suffix.

    Raises
    ------
    OutputError
        If the temporary file cannot be created, written, synced or moved into place.
        The temporary file is removed; an existing ``path`` is left unchanged.
    """
    path = Path(path)
    try:
        tmp = _temp_name(path)
    except OSError as exc:
        raise OutputError(exc.errno, f"cannot write {str(path)!r}: {_reason(exc)}") from None
    try:
        yield tmp
        os.chmod(tmp, file_mode())  # mkstemp made it 0o600; the writer may have replaced it
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        _unlink(tmp)
        if isinstance(exc, OutputError):
            raise
        raise OutputError(exc.errno, f"cannot write {str(path)!r}: {_reason(exc)}") from None
    except BaseException:
        _unlink(tmp)
        raise


def _unlink(p: Path) -> None:
    with contextlib.suppress(OSError):
        p.unlink()


def write_text(path: str | Path, text: str, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` atomically and return the path."""
    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding=encoding)
    return path


def write_json(path: str | Path, obj: Any, **kwargs: Any) -> Path:
    """Write ``json.dumps(obj, indent=2, **kwargs)`` to ``path`` atomically."""
    kwargs.setdefault("indent", 2)
    return write_text(path, json.dumps(obj, **kwargs))


def save_npz(path: str | Path, compressed: bool = True, **arrays: Any) -> Path:
    """``numpy.savez_compressed`` (or ``savez``) to ``path`` atomically."""
    import numpy as np

    path = Path(path)
    fn: Callable[..., None] = np.savez_compressed if compressed else np.savez
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        fn(fh, **arrays)
    return path


def save_figure(fig: Any, path: str | Path, **kwargs: Any) -> Path:
    """``fig.savefig(path, **kwargs)`` atomically (format from the suffix of ``path``)."""
    path = Path(path)
    kwargs.setdefault("format", path.suffix.lstrip(".") or None)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, **kwargs)
    return path


def ensure_writable_dir(path: str | Path, what: str = "--out") -> Path:
    """Create the folder ``path`` if needed and check that files can be written in it.

    Parameters
    ----------
    path : str or Path
        Output folder.
    what : str
        How the user gave it (flag or field name), for the message.

    Raises
    ------
    OutputError
        One line naming ``what`` and the path: a file where the folder belongs, a
        read-only or otherwise unwritable folder.
    """
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise OutputError(errno.ENOTDIR, f"{what} {str(p)!r}: is a file, expected a folder")
    try:
        p.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".wipservo-write-test.", dir=p)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise OutputError(exc.errno, f"{what} {str(p)!r}: cannot write there "
                          f"({_reason(exc)})") from None
    return p


def ensure_writable_file(path: str | Path, what: str = "--out") -> Path:
    """Check that the file ``path`` can be written (its folder created and writable)."""
    p = Path(path)
    if p.is_dir():
        raise OutputError(errno.EISDIR, f"{what} {str(p)!r}: is a folder, expected a file")
    ensure_writable_dir(p.parent if str(p.parent) else Path("."), what=f"{what} folder")
    return p
