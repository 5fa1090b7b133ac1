"""Marking a package function as part of the compiled closed loop (``@jitable``).

The one tick (:mod:`wipservo.sim.episode`) runs as plain Python and compiled by numba
from the same source. Every function the compiled tick calls is marked where it is
defined::

    @jitable
    def saturate(u, limit): ...

    @jitable(inline=True)      # inlined at numba IR level (hot, large)
    def wip_deriv_scalar(...): ...

The decorator returns the function itself (the interpreted mode keeps calling plain
Python) and records it here; importing numba is left to :mod:`wipservo.sim._jit`,
which registers every recorded function with :func:`numba.extending.register_jitable`
when it loads (and, from then on, each function marked later at once). Nothing here
imports numba, so marking costs nothing to a program that never compiles.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar, overload

__all__ = ["jitable", "registered", "on_register"]

F = TypeVar("F", bound=Callable[..., Any])

#: (function, inline) in the order they were marked.
_REGISTRY: list[tuple[Callable[..., Any], bool]] = []
#: Called with (function, inline) for each function marked after the compiler loaded.
_LISTENER: list[Callable[[Callable[..., Any], bool], None]] = []


def _mark(fn: F, inline: bool) -> F:
    if any(f is fn for f, _ in _REGISTRY):
        return fn
    _REGISTRY.append((fn, bool(inline)))
    for listener in _LISTENER:
        listener(fn, bool(inline))
    return fn


@overload
def jitable(fn: F) -> F: ...


@overload
def jitable(*, inline: bool = False) -> Callable[[F], F]: ...


def jitable(fn: Any = None, *, inline: bool = False) -> Any:
    """Mark ``fn`` as compiled into the closed loop's kernels; returns ``fn`` unchanged.

    Parameters
    ----------
    fn : callable, optional
        The function (``@jitable``); omitted for ``@jitable(inline=True)``.
    inline : bool
        Inline it at numba IR level (``register_jitable(inline="always")``): for large
        hot functions that LLVM's inliner would leave as calls inside the tick.
    """
    if fn is None:
        return lambda f: _mark(f, inline)
    return _mark(fn, inline)


def registered() -> tuple[tuple[Callable[..., Any], bool], ...]:
    """Every marked (function, inline) pair so far, in marking order."""
    return tuple(_REGISTRY)


def on_register(listener: Callable[[Callable[..., Any], bool], None]) -> None:
    """Call ``listener(fn, inline)`` for every marked function, now and from now on."""
    for fn, inline in _REGISTRY:
        listener(fn, inline)
    _LISTENER.append(listener)
