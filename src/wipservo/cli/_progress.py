"""Progress on stderr for the long commands, and numbers rounded to their meaning.

:class:`Stages` prints one finishing line per stage, ``wipservo: <stage>: done in 12.3 s``,
when it ends (at the next stage or at :meth:`Stages.close`), so the last line appears only
when all the work is done; on a terminal it also prints ``wipservo: <stage>...`` when a
stage starts (not in logs and pipes, where a bad input's error stays the only line). The
compile of the closed loop announces itself on the ``wipservo`` logger
(:func:`wipservo.sim._jit.call_kernel`).
"""

from __future__ import annotations

import math
import time
from typing import Any

import click

__all__ = ["Stages", "fmt_metric", "METRIC_UNITS"]


class Stages:
    """Start and finishing lines of a command's stages on stderr.

    Parameters
    ----------
    prefix : str
        Put before each stage name (e.g. ``"reproduce: "``).
    show_start : bool, optional
        Print the start lines too; default: when stderr is a terminal.
    quiet : bool
        Print nothing (``--json``: the output is for a program).
    """

    def __init__(self, prefix: str = "", show_start: bool | None = None,
                 quiet: bool = False) -> None:
        import sys

        self.prefix = prefix
        self.quiet = bool(quiet)
        self.show_start = sys.stderr.isatty() if show_start is None else bool(show_start)
        self.current: str | None = None
        self.t0 = 0.0
        self.n = 0

    def __call__(self, text: str) -> None:
        """Finish the running stage (if any) and start ``text``."""
        self.finish()
        self.n += 1
        self.current = text
        self.t0 = time.perf_counter()
        if self.show_start and not self.quiet:
            click.echo(f"wipservo: {self.prefix}{text}...", err=True)

    def finish(self) -> None:
        """Print the running stage's finishing line."""
        if self.current is not None and not self.quiet:
            dt = time.perf_counter() - self.t0
            click.echo(f"wipservo: {self.prefix}{self.current}: done in {dt:.1f} s", err=True)
            self.current = None

    def close(self) -> None:
        """Finish the last stage."""
        self.finish()

    def __enter__(self) -> Stages:
        return self

    def __exit__(self, exc_type: Any, *exc: Any) -> None:
        if exc_type is None:
            self.finish()
        else:
            self.current = None  # no "done" line for a failed stage


#: Printed unit and rounding of run metrics: (unit, kind); kind "time" rounds to
#: 0.01 s, "count" prints an integer, otherwise 4 significant digits.
METRIC_UNITS: dict[str, tuple[str, str]] = {
    "completion_time": ("s", "time"), "t_end": ("s", "time"),
    "switches": ("", "count"), "rotations": ("", "count"),
    "min_dots_in_image": ("", "count"),
    "max_abs_beta": ("rad", "sig"), "max_abs_rho": ("rad", "sig"),
    "rms_rho": ("rad", "sig"), "final_e_theta": ("rad", "sig"),
    "final_e_r": ("m", "sig"), "annulus_violation_m": ("m", "sig"),
    "path_deviation_m": ("m", "sig"),
}


def fmt_metric(key: str, value: Any) -> str:
    """``value`` rounded to its meaning, with its unit: times to 0.01 s, counts as
    integers, angles and lengths to 4 significant digits (``56.480000000000004`` ->
    ``56.48 s``). Non-numbers print as they are."""
    unit, kind = METRIC_UNITS.get(key, ("", "sig"))
    if isinstance(value, bool) or not isinstance(value, int | float):
        return str(value)
    if not math.isfinite(value):
        text = str(value)
    elif kind == "time":
        text = f"{value:.2f}"
    elif kind == "count" and float(value).is_integer():
        text = f"{int(value)}"
    else:
        text = f"{value:.4g}"
    return f"{text} {unit}" if unit else text
