"""``wipservo reproduce``: the paper's figures 2-8, metrics.json and the reports.

Exit codes: 0 whatever the claims' statuses, 2 bad input or an unwritable ``--out``, 3
internal error, 130 interrupted (:mod:`wipservo.cli._errors`).
"""

from __future__ import annotations

from pathlib import Path

import click

from ..errors import InputError
from ._errors import EXIT_CODES_EPILOG, handle_errors
from ._options import option, out_dir_option

__all__ = ["reproduce"]


@click.command("reproduce", epilog=EXIT_CODES_EPILOG)
@out_dir_option("figures, metrics.json, report.md and report.html", default="results")
@click.option("--quick", is_flag=True, help="Skip display-only sensitivity runs (for CI).")
@click.option("--extended", is_flag=True,
              help="Also run the paper scenarios on the MuJoCo plant (needs the mujoco "
              "extra): task-table rows, fig7_mujoco.png, fig8_mujoco.png, agreement.")
@option("--engine")
@click.option("--screenshots", is_flag=True,
              help="Also open report.html in headless Chromium at 1024, 1280 and 1920 px "
              "and save report_<width>.png beside it (needs the report extra and a "
              "chromium).")
@option("--no-progress")
@handle_errors
def reproduce(out_dir: str, quick: bool, engine: str | None, extended: bool,
              screenshots: bool, no_progress: bool) -> None:
    """Regenerate the paper figures 2-8, metrics.json, report.md and report.html (claims C1-C13).

    Exit code 0 whatever the claims' statuses.
    """
    from .._atomic import ensure_writable_dir
    from ..experiments._engine import use_engine
    from ..experiments.reproduce import claims_table
    from ..experiments.reproduce import reproduce as run_all
    from ._progress import Stages

    ensure_writable_dir(out_dir, "--out")
    if extended:
        from .._optional import require

        require("mujoco", "--extended (the paper scenarios on the MuJoCo plant)")
    if screenshots:  # before the work, not after it
        from .._optional import require
        from ..experiments.report_check import chromium_path

        require("playwright.sync_api", "--screenshots")
        if chromium_path() is None:
            raise InputError("--screenshots: no Chromium found; allowed: install Debian's "
                             "chromium (apt-get install chromium) or set $WIPSERVO_CHROMIUM")
    # one start and one finishing line per stage; the last finishing line comes when the
    # last stage (--extended's included) and the report are done
    with use_engine(engine), Stages("reproduce: ", quiet=no_progress) as stages:
        metrics = run_all(out_dir, quick=quick, progress=stages, extended=extended)
        if screenshots:
            from ..experiments.report_check import check_report

            stages("report.html in Chromium at 1024, 1280, 1920 px (screenshots)")
            checks = check_report(Path(out_dir) / "report.html")
    click.echo(claims_table(metrics["claims"]))
    if screenshots:
        for c in checks:
            state = "fits" if c.ok else (f"scrolls sideways ({c.scroll_width} px)"
                                         if c.scroll_width != c.width else "an image is missing")
            click.echo(f"report at {c.width} px: {state}; {c.screenshot}")
    click.echo(f"\nwrote {len(metrics['figures'])} figures, metrics.json, report.md and "
               f"report.html to {out_dir}/ in {metrics['wall_time_s']:.1f} s")
