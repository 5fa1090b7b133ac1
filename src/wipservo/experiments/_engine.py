"""Which simulation engine the experiments use.

The paper scenarios run on the compiled engine when their components allow it
(``"auto"``; bit-identical to the Python loop, see tests/test_compiled.py). Set the
environment variable ``WIPSERVO_ENGINE=python`` (or use :func:`use_engine`, as the
``--engine`` flags do) to force the pure-Python loop.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator

from ..errors import InputError

ENGINES = ("python", "compiled", "auto")


def default_engine() -> str:
    """``$WIPSERVO_ENGINE`` if set (python, compiled or auto), else ``"auto"``."""
    engine = os.environ.get("WIPSERVO_ENGINE", "auto")
    if engine not in ENGINES:
        raise InputError(f"WIPSERVO_ENGINE = {engine!r}: allowed {', '.join(ENGINES)}")
    return engine


@contextlib.contextmanager
def use_engine(engine: str | None) -> Iterator[str]:
    """Run the experiments inside the block on ``engine`` (``None``: leave the default).

    Sets ``$WIPSERVO_ENGINE`` for the block (so worker processes inherit it) and restores
    it afterwards.

    Parameters
    ----------
    engine : {"auto", "compiled", "python"} or None

    Yields
    ------
    str
        The engine in force.
    """
    if engine is None:
        yield default_engine()
        return
    if engine not in ENGINES:
        raise InputError(f"engine = {engine!r}: allowed {', '.join(ENGINES)}")
    old = os.environ.get("WIPSERVO_ENGINE")
    os.environ["WIPSERVO_ENGINE"] = engine
    try:
        yield engine
    finally:
        if old is None:
            os.environ.pop("WIPSERVO_ENGINE", None)
        else:
            os.environ["WIPSERVO_ENGINE"] = old
