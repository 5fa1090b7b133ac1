"""Which simulation engine the experiments use.

The paper scenarios run on the compiled engine when their components allow it
(``"auto"``; bit-identical to the Python loop, see tests/test_compiled.py). Set the
environment variable ``WIPSERVO_ENGINE=python`` to force the pure-Python loop.
"""

from __future__ import annotations

import os

ENGINES = ("python", "compiled", "auto")


def default_engine() -> str:
    """``$WIPSERVO_ENGINE`` if set (python, compiled or auto), else ``"auto"``."""
    engine = os.environ.get("WIPSERVO_ENGINE", "auto")
    if engine not in ENGINES:
        raise ValueError(f"WIPSERVO_ENGINE = {engine!r}: allowed {', '.join(ENGINES)}")
    return engine
