"""The compiled kernels' on-disk cache: a key over every source, verified entries.

numba keys a cached kernel on the source file of the kernel itself; the kernels of
:mod:`wipservo.sim._jit` inline functions from most of the package and freeze its
module-level constants (the layout's offsets, the parameter tables, the renderer's
constants) into the machine code. Two guards make the cache safe:

* **The key** (:func:`dependency_digest`) is a sha256 over every ``.py`` file of the
  ``wipservo`` package (path and content), the Python, numpy, numba and llvmlite
  versions. Any edit anywhere in the package, a constants-only module included,
  recompiles instead of loading a kernel built from other sources. It is installed as
  numba's source stamp of ``_jit.py``'s kernels (:func:`install_cache_locator`,
  numba's documented extension point ``CacheImpl._locator_classes``).
* **Verified entries** (:class:`CheckedCache`): each data file's sha256 is recorded
  beside it when numba saves it (``<name>.sha256``) and checked before it is loaded;
  an index or data file that is truncated, bit-flipped, swapped for another kernel's,
  written by another numba version or otherwise unreadable is removed and the kernel
  compiled afresh, with one log line (``wipservo: the compiled-kernel cache ... was
  damaged (...); rebuilding it``). A cache from other sources (a stale stamp) is
  rebuilt silently, as numba does.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import pickle
import sys
from pathlib import Path
from typing import Any

__all__ = ["dependency_digest", "install_cache_locator", "CheckedCache", "checked",
           "warn_rebuild"]

_log = logging.getLogger("wipservo")
_PACKAGE_ROOT = Path(__file__).resolve().parent.parent


def dependency_digest(root: Path = _PACKAGE_ROOT) -> bytes:
    """sha256 over every ``.py`` file under ``root`` (relative path and bytes) and the
    versions of Python, numpy, numba and llvmlite."""
    import llvmlite
    import numba
    import numpy

    h = hashlib.sha256()
    for p in sorted(root.rglob("*.py")):
        rel = p.relative_to(root).parts
        # package data (the shipped scenarios and examples, linked in from the source
        # tree) is no code a kernel uses
        if "__pycache__" in rel or rel[0] == "data":
            continue
        h.update(p.relative_to(root).as_posix().encode() + b"\0")
        h.update(p.read_bytes())
        h.update(b"\0")
    for v in (sys.version, numpy.__version__, numba.__version__, llvmlite.__version__):
        h.update(str(v).encode() + b"\0")
    return h.digest()


#: The kernel files stamped so far and their digests (several modules define kernels).
_TARGETS: dict[str, bytes] = {}


def install_cache_locator(kernel_file: str, digest: bytes) -> None:
    """Stamp the cache of the kernels defined in ``kernel_file`` with ``digest``.

    A locator that behaves like numba's default ones for that file, with the source
    stamp ``(numba's stamp, digest)``; other files keep numba's behaviour.
    """
    try:
        from numba.core import caching
    except ImportError:  # pragma: no cover - numba internals moved
        return
    impl = getattr(caching, "CacheImpl", None) or getattr(caching, "_CacheImpl", None)
    if impl is None or not hasattr(impl, "_locator_classes"):  # pragma: no cover
        return
    _TARGETS[os.path.abspath(kernel_file)] = digest
    impl._locator_classes = [c for c in impl._locator_classes
                             if not getattr(c, "_wipservo", False)]
    defaults = list(impl._locator_classes)
    targets = dict(_TARGETS)

    class _DependencyStampedLocator:
        _wipservo = True

        @classmethod
        def from_function(cls, py_func, py_file):  # noqa: ANN001, ANN206 - numba API
            digest = targets.get(os.path.abspath(py_file))
            if digest is None:
                return None
            for base in defaults:
                loc = base.from_function(py_func, py_file)
                if loc is not None:
                    stamp = loc.get_source_stamp()
                    loc.get_source_stamp = lambda stamp=stamp: (stamp, digest)
                    return loc
            return None

    impl._locator_classes = [_DependencyStampedLocator] + defaults


def warn_rebuild(where: str, why: str) -> None:
    """The one log line of a damaged cache entry that is rebuilt."""
    _log.warning("the compiled-kernel cache %s was damaged (%s); rebuilding it (about a "
                 "minute)", where, why)


class _DamagedError(Exception):
    """A cache entry that cannot be trusted (the message says why)."""


def _make_checked_cache() -> type:
    from numba.core.caching import FunctionCache

    class _CheckedCache(FunctionCache):
        """numba's :class:`FunctionCache` with verified entries (module docstring)."""

        def _sums_path(self) -> str:
            return os.path.join(self._cache_path, self._impl.filename_base + ".sha256")

        def _read_sums(self) -> dict[str, str]:
            try:
                with open(self._sums_path(), encoding="utf-8") as fh:
                    data = json.load(fh)
            except FileNotFoundError:
                return {}
            except (OSError, ValueError) as exc:
                raise _DamagedError(f"checksums unreadable: {type(exc).__name__}") from None
            return data if isinstance(data, dict) else {}

        def _index(self) -> dict | None:
            """The index's overloads; None when there is no usable index (missing or
            from other sources: numba's silent miss)."""
            cf = self._cache_file
            try:
                with open(cf._index_path, "rb") as f:  # noqa: SLF001 - numba's file
                    version = pickle.load(f)
                    data = f.read()
            except FileNotFoundError:
                return None
            except Exception as exc:  # noqa: BLE001 - any damage to the index
                raise _DamagedError(f"index unreadable: {type(exc).__name__}") from None
            if version != cf._version:  # noqa: SLF001
                raise _DamagedError(f"index written by numba {version!r}, this is "
                               f"{cf._version}")  # noqa: SLF001
            try:
                stamp, overloads = pickle.loads(data)
            except Exception as exc:  # noqa: BLE001
                raise _DamagedError(f"index unreadable: {type(exc).__name__}") from None
            if not isinstance(overloads, dict):
                raise _DamagedError("index unreadable: not a table")
            if stamp != cf._source_stamp:  # noqa: SLF001 - stale: other sources
                return None
            return overloads

        def _load_overload(self, sig, target_context):  # noqa: ANN001, ANN202
            if not self._enabled:
                return None
            try:
                overloads = self._index()
                if overloads is None:
                    return None
                key = self._index_key(sig, target_context.codegen())
                name = overloads.get(key)
                if name is None:
                    return None
                path = os.path.join(self._cache_path, str(name))
                try:
                    with open(path, "rb") as fh:
                        blob = fh.read()
                except FileNotFoundError:
                    raise _DamagedError(f"{name} missing") from None
                want = self._read_sums().get(str(name))
                if want is None:
                    raise _DamagedError(f"{name} has no recorded checksum")
                if hashlib.sha256(blob).hexdigest() != want:
                    raise _DamagedError(f"{name} does not match its checksum")
                try:
                    cres = self._impl.rebuild(target_context, pickle.loads(blob))
                except Exception as exc:  # noqa: BLE001 - any damage to the data
                    raise _DamagedError(f"{name} unreadable: {type(exc).__name__}") from None
                fndesc = getattr(cres, "fndesc", None)
                qual = getattr(fndesc, "qualname", None)
                if qual is not None and qual != self._py_func.__qualname__:
                    raise _DamagedError(f"{name} holds {qual}, not {self._py_func.__qualname__}")
                return cres
            except _DamagedError as exc:
                warn_rebuild(f"of {self._py_func.__name__} in {self._cache_path}", str(exc))
                self.purge()
                return None

        def _save_overload(self, sig, data):  # noqa: ANN001, ANN202
            super()._save_overload(sig, data)
            if not self._enabled:
                return
            try:
                overloads = self._cache_file._load_index()  # noqa: SLF001
                key = self._index_key(sig, data.codegen)
                name = overloads.get(key)
                if name is None:
                    return
                with open(os.path.join(self._cache_path, name), "rb") as fh:
                    digest = hashlib.sha256(fh.read()).hexdigest()
                try:
                    sums = self._read_sums()
                except _DamagedError:
                    sums = {}
                sums[name] = digest
                tmp = f"{self._sums_path()}.tmp.{os.getpid()}"
                with open(tmp, "w", encoding="utf-8") as fh:
                    json.dump(sums, fh)
                os.replace(tmp, self._sums_path())
            except Exception:  # noqa: BLE001 - an unrecorded entry is rebuilt next time
                return

        def purge(self) -> None:
            """Remove every cache file of this function (index, data, checksums)."""
            base = self._impl.filename_base
            try:
                names = os.listdir(self._cache_path)
            except OSError:
                return
            for n in names:
                if n.startswith(base + ".") or n.startswith(base + "-"):
                    try:
                        os.remove(os.path.join(self._cache_path, n))
                    except OSError:
                        pass

    return _CheckedCache


_CHECKED: list[type] = []


def CheckedCache() -> type:  # noqa: N802 - a class, built on first use
    """The :class:`numba.core.caching.FunctionCache` subclass with verified entries."""
    if not _CHECKED:
        _CHECKED.append(_make_checked_cache())
    return _CHECKED[0]


def checked(dispatcher: Any) -> Any:
    """Give a ``cache=True`` dispatcher the verified cache (before its first compile)."""
    if getattr(dispatcher, "_cache", None) is not None and hasattr(dispatcher, "py_func"):
        cls = CheckedCache()
        if type(dispatcher._cache).__name__ != "NullCache":  # noqa: SLF001
            dispatcher._cache = cls(dispatcher.py_func)  # noqa: SLF001
    return dispatcher
