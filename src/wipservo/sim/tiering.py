"""The first run on a fresh install: interpreted now, compiled in the background.

A cold closed loop costs about 40 s of numba compiling on two cores
(:data:`wipservo.sim._jit.COMPILE_HINT`); the interpreted tick of the same loop gives the
same bits (tests/test_compiled.py) at about 0.1 ms a step, so a single task of 10^5
steps finishes interpreted in about 10 s. Inside :func:`first_run` (``wipservo run``
enters it), a run with ``engine="auto"`` whose loop kernel is cold and whose
interpreted estimate (:data:`INTERPRETED_S_PER_STEP`) is under the compile estimate
(:data:`COMPILE_S`) therefore runs interpreted, and one detached process compiles the
loop kernels into the cache for the runs that follow (:func:`start_background_compile`,
``python -m wipservo.sim.tiering``); a lock file keeps it to one such process per
source digest. Everywhere else (studies, sweeps, ``reproduce``, the Python API's
``simulate``) a cold kernel is compiled in the foreground, announced with a running
count (:func:`wipservo.sim._jit.compiling`), since many runs follow.

``WIPSERVO_ENGINE=compiled`` (or ``--engine compiled``) always compiles first;
``--engine python`` never compiles.
"""

from __future__ import annotations

import contextlib
import contextvars
import logging
import os
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

__all__ = ["first_run", "interpret_cold_run", "start_background_compile", "lock_path",
           "INTERPRETED_S_PER_STEP", "COMPILE_S"]

_log = logging.getLogger("wipservo")

#: Interpreted cost of one plant step of the annulus task with every stage on, s
#: (benchmarks/run.py group (b): 0.105 ms ideal, 0.139 ms realistic; the larger, so a
#: run that is estimated faster interpreted is).
INTERPRETED_S_PER_STEP = 1.4e-4
#: What a cold compile of the loop kernels takes on a loaded 2-core machine, s (the
#: smaller end of what we measured, 35-45 s, so the interpreted run is chosen only
#: when it clearly wins).
COMPILE_S = 30.0

_ACTIVE: contextvars.ContextVar[bool] = contextvars.ContextVar("wipservo_first_run",
                                                              default=False)


@contextlib.contextmanager
def first_run() -> Iterator[None]:
    """Within the block, a cold ``engine="auto"`` run that is faster interpreted runs
    interpreted while the loop compiles in the background (module docstring)."""
    token = _ACTIVE.set(True)
    try:
        yield
    finally:
        _ACTIVE.reset(token)


def lock_path() -> Path:
    """The lock file of the background compile for this package's sources and cache
    directory (``NUMBA_CACHE_DIR``)."""
    import hashlib

    from . import _cache

    where = os.environ.get("NUMBA_CACHE_DIR", "").encode()
    tag = hashlib.sha256(_cache.dependency_digest() + b"\0" + where).hexdigest()[:16]
    return Path(tempfile.gettempdir()) / f"wipservo-compile-{tag}.lock"


def _compile_running(path: Path) -> bool:
    """True while a background compile holds ``path``'s lock."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - no flock: no background compile
        return True
    try:
        with open(path, "a+") as fh:
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                return True
            fcntl.flock(fh, fcntl.LOCK_UN)
    except OSError:
        return True  # no lock file possible: do not start one
    return False


def wait_for_background_compile(timeout: float = 600.0, poll: float = 0.1) -> bool:
    """Wait until no background compile holds this cache's lock (True) or ``timeout``
    seconds pass (False): for benchmarks and scripts that time the compiled run after a
    first interpreted one."""
    import time

    path = lock_path()
    deadline = time.monotonic() + timeout
    while _compile_running(path):
        if time.monotonic() >= deadline:
            return False
        time.sleep(poll)
    return True


def start_background_compile() -> int | None:
    """Start the detached compile of the loop kernels unless one runs; its pid or None.

    The child (``python -m wipservo.sim.tiering``) takes the lock, lowers its priority
    and compiles :data:`wipservo.sim.precompile.LOOP_KERNELS` into the on-disk cache;
    numba writes each cache file through a temporary file and a rename, and the cache
    verifies its entries (:mod:`wipservo.sim._cache`), so a kill leaves no torn kernel.
    """
    path = lock_path()
    if _compile_running(path):
        return None
    try:
        proc = subprocess.Popen(  # noqa: S603 - our own module, no shell
            [sys.executable, "-m", "wipservo.sim.tiering", str(path)],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            start_new_session=True, close_fds=True)
    except OSError:
        return None
    return proc.pid


def interpret_cold_run(config: Any, reference: Any) -> bool:
    """True when this run should take the interpreted tick (and the background compile
    was started or is running): inside :func:`first_run`, the loop kernel cold, the
    camera not rendered (its own kernel and a slow interpreted frame) and the
    interpreted estimate under :data:`COMPILE_S`."""
    if not _ACTIVE.get():
        return False
    image = getattr(reference, "image", None)
    if image is not None and getattr(image, "rendered", False):
        return False
    steps = float(getattr(config, "duration", 10.0)) / float(getattr(config, "dt", 1e-3))
    estimate = steps * INTERPRETED_S_PER_STEP
    if estimate >= COMPILE_S:
        return False
    from .precompile import cold_kernels

    if "episode" not in cold_kernels():
        return False
    pid = start_background_compile()
    from ._jit import COMPILE_HINT

    where = (f"process {pid}" if pid is not None else "the process already at it")
    _log.info("the compiled loop is not built yet (%s, once, then cached): this run "
              "takes the interpreted tick, the same bits, about %.0f s at most, while %s "
              "compiles it for the runs that follow (wipservo compile builds it ahead)",
              COMPILE_HINT, estimate, where)
    return True


def _main(argv: list[str]) -> int:
    """The detached background compile: hold the lock, compile, release."""
    import fcntl

    path = Path(argv[0]) if argv else lock_path()
    with open(path, "a+") as fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            return 0  # another one is at it
        fh.seek(0)
        fh.truncate()
        fh.write(f"{os.getpid()}\n")
        fh.flush()
        with contextlib.suppress(OSError):
            os.nice(10)  # the foreground run keeps its core
        from .precompile import LOOP_KERNELS, compile_all

        compile_all(names=LOOP_KERNELS)
    return 0


if __name__ == "__main__":  # pragma: no cover - exercised through a subprocess
    sys.exit(_main(sys.argv[1:]))
