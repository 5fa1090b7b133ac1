"""``wipservo compile``: build every kernel of the closed loop ahead of use.

For CI images and cluster workers: after it, no run, study or worker pays the compile
(the kernels are cached on disk, in the package's ``__pycache__`` or ``NUMBA_CACHE_DIR``).
"""

from __future__ import annotations

import json

import click

from ._errors import EXIT_CODES_EPILOG, handle_errors
from ._options import option

__all__ = ["compile_kernels"]


@click.command("compile", epilog=EXIT_CODES_EPILOG)
@option("--json")
@handle_errors
def compile_kernels(as_json: bool) -> None:
    """Compile (or load from the cache) every kernel of the closed loop, once.

    The first compiled run otherwise compiles the closed loop itself (about 40 s on two
    cores); afterwards every run loads it from the cache in well under a second.
    """
    import time

    from ..sim.precompile import cold_kernels, compile_all
    from ._progress import Stages

    cold = cold_kernels()
    t0 = time.perf_counter()
    with Stages("compile: ", quiet=as_json) as stages:
        secs = compile_all(progress=lambda name: stages(f"kernel {name}"))
    total = time.perf_counter() - t0
    if as_json:
        click.echo(json.dumps({"seconds": secs, "total_s": total, "cold": cold}))
        return
    state = (f"compiled {len(cold)} cold kernel(s) ({', '.join(cold)})" if cold
             else "every kernel was cached already")
    click.echo(f"{state}; {len(secs) - 1} kernels ready in {total:.1f} s")
