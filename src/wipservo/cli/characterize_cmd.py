"""``wipservo characterize``: the rendered camera's centroid error against the truth.

Exit codes: 0 when the measurement ran, 2 on bad input or an unwritable ``--out`` (one
line naming the flag), 3 internal error, 130 interrupted (:mod:`wipservo.cli._errors`).
"""

from __future__ import annotations

import sys

import click

from ._errors import EXIT_CODES_EPILOG, handle_errors
from ._options import SAMPLES, option, out_dir_option

__all__ = ["characterize"]

#: ``--quick``: three ranges, two pitch rates, two exposures, few images.
QUICK = {"ranges": (1.0, 3.0, 5.0), "rates": (0.0, 2.0), "exposures": (0.002, 0.012),
         "samples": 8}


@click.command("characterize", epilog=EXIT_CODES_EPILOG)
@out_dir_option("characterize.csv, characterize.json and the PNG figures",
                default="results/characterize")
@click.option("--quick", is_flag=True,
              help="A few cells and images (seconds; for CI), not for quoting.")
@option("--seed", default=0, show_default=True)
@click.option("--samples", type=SAMPLES,
              help="Images per cell, >= 2 (default 100; 8 with --quick).")
@option("--no-progress")
@handle_errors
def characterize(out_dir: str, quick: bool, seed: int, samples: int | None,
                 no_progress: bool) -> None:
    """Measure the rendered camera's dot-centroid error (detected minus the true pinhole
    projection of each dot centre, per axis h and n) vs range, pitch rate (motion blur)
    and exposure, over seeded sensor noise and small pose jitters; print the bias,
    spread (the equivalent pixel_std of the point model), 95th percentile, detection
    rate and normality per cell, and write the table and figures.
    """
    from .._atomic import ensure_writable_dir
    from ..experiments.characterize import CharacterizeConfig
    from ..experiments.characterize import characterize as run

    ensure_writable_dir(out_dir, "--out")
    kw = dict(QUICK) if quick else {"samples": 100}
    if samples is not None:
        kw["samples"] = samples
    cfg = CharacterizeConfig(seed=seed, **kw)
    n_cells = len(cfg.cells())
    with click.progressbar(length=n_cells, label="characterizing", file=sys.stderr,
                           show_eta=True, hidden=no_progress,
                           item_show_func=lambda s: s) as bar:
        def progress(done: int, total: int, label: str) -> None:
            bar.update(1, label)

        res = run(cfg, progress=progress)
    files = res.write(out_dir)
    click.echo(res.text())
    click.echo(f"\n{n_cells} cells x {cfg.samples} images in {res.wall_time_s:.1f} s; "
               f"files in {out_dir}/: " + ", ".join(files.values()))
    sys.stdout.flush()
