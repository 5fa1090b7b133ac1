"""``wipservo animate``: a saved run (``.npz`` from ``--out``) as a GIF or MP4.

Exit codes: 0 written, 2 bad input (not a run, a bad flag) or an unwritable ``--out``, 3
internal error, 130 interrupted (:mod:`wipservo.cli._errors`).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any

import click

from ..errors import InputError
from ._errors import EXIT_CODES_EPILOG, handle_errors
from ._options import FPS, SPEED, option, out_file_option

__all__ = ["animate"]


@click.command("animate", epilog=EXIT_CODES_EPILOG)
@click.argument("run_file", type=click.Path(dir_okay=False))
@out_file_option(".gif, or .mp4 (needs the video extra: pip install 'wipservo[video]'); "
                 "default: RUN_FILE with .gif")
@click.option("--fps", default=25, show_default=True, type=FPS, help="Frames per second.")
@click.option("--speed", type=SPEED,
              help="Playback speed factor (default: real time up to 20 s of video).")
@option("--no-progress")
@handle_errors
def animate(run_file: str, out_path: str | None, fps: int, speed: float | None,
            no_progress: bool) -> None:
    """Animate a saved run (.npz from --out): top view and side view of the body."""
    from tqdm import tqdm

    from .._atomic import ensure_writable_file
    from ..viz.animate import animate_from_npz

    target = Path(out_path) if out_path else Path(run_file).with_suffix(".gif")
    ensure_writable_file(target, "--out" if out_path else "output")
    bar: Any = None

    def progress(done: int, total: int) -> None:
        nonlocal bar
        if bar is None:
            bar = tqdm(total=total, desc=f"wipservo: rendering {target.name}", unit="frame",
                       file=sys.stderr, leave=False, mininterval=0.5,
                       disable=no_progress or not sys.stderr.isatty())
        bar.update(done - bar.n)

    t0 = time.perf_counter()
    try:
        path = animate_from_npz(run_file, out_path, fps=fps, speed=speed, progress=progress)
    except RuntimeError as exc:  # e.g. ffmpeg failed
        raise InputError(str(exc)) from None
    finally:
        if bar is not None:
            bar.close()
    n = bar.total if bar is not None else 0
    if not no_progress:
        click.echo(f"wipservo: rendered {n} frames in {time.perf_counter() - t0:.1f} s",
                   err=True)
    click.echo(f"wrote {path}")
