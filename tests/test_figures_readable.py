"""Every figure a reader gets has a unit in brackets on every axis with data, and no
legend box covers a plotted point (line vertices and markers in display coordinates,
after ``fig.canvas.draw()``; :mod:`_figure_checks`). The figures that are cheap to build
are checked on real runs (the annulus task on all three plants, the balance scenarios,
Fig. 4) or on small synthetic results (sweeps, the camera characterization)."""

from __future__ import annotations

import itertools
from types import SimpleNamespace

import numpy as np
import pytest

from _figure_checks import problems


@pytest.fixture(scope="module")
def annulus_runs():
    from wipservo.experiments.annulus import run_annulus

    return {k: run_annulus(k) for k in ("kinematic", "lqr", "pfl")}


@pytest.mark.parametrize("plant", ["kinematic", "lqr", "pfl"])
def test_annulus_run_figure(annulus_runs, plant):
    """Figs. 6-8 (fig8(b)'s legend hid the PFL's deepest annulus dip)."""
    from wipservo.viz.annulus_plots import plot_annulus_run

    assert problems(plot_annulus_run(annulus_runs[plant])) == []


def test_annulus_overlay_figure(annulus_runs):
    from wipservo.viz.annulus_plots import plot_annulus_overlay

    assert problems(plot_annulus_overlay(annulus_runs)) == []


@pytest.mark.parametrize("scenario", ["balance", "constant_velocity"])
def test_pitch_figures(scenario):
    """Figs. 2 and 3."""
    from wipservo.experiments.balance import simulate_scenario
    from wipservo.viz.time_series import plot_rho_comparison

    fig = plot_rho_comparison(simulate_scenario(scenario, "both"), "t",
                              show_velocity=scenario == "balance")
    assert problems(fig) == []


def test_fig4():
    from wipservo.viz.vision_plots import plot_fig4

    assert problems(plot_fig4()) == []


def _sweep(scenario, grid, ok):
    from wipservo.experiments.sweep import SweepResult

    keys, runs = list(grid), []
    for i, vals in enumerate(itertools.product(*grid.values())):
        v = dict(zip(keys, vals, strict=True))
        s = bool(ok(v))
        runs.append({"index": i, "seed": i, "status": "done" if s else "fell", "success": s,
                     "completion_time": 50.0 + i % 7 if s else None, "values": v})
    return SweepResult(scenario, "pfl", grid, 1, 0, {}, runs)


@pytest.mark.parametrize("case", ["polar", "roa", "line"])
def test_sweep_figures(case):
    """The annulus start-pose polar maps (radial labels overlapped), the region of
    attraction (its axes had no units) and a 1-D sweep."""
    from wipservo.experiments.sweep import sweep_figure

    res = {"polar": lambda: _sweep("annulus", {"task.theta0": list(np.linspace(-1.5, 0, 6)),
                                               "task.r0": [2.0, 3.0, 4.0, 5.0]},
                                   lambda v: v["task.r0"] < 4.5),
           "roa": lambda: _sweep("balance", {"options.rho0": [0.0, 0.1, 0.2, 0.3],
                                             "start.rhodot0": [-1.0, 0.0, 1.0]},
                                 lambda v: v["options.rho0"] < 0.25),
           "line": lambda: _sweep("annulus", {"servo.v0": [0.2, 0.3, 0.4]},
                                  lambda v: v["servo.v0"] < 0.35)}[case]()
    fig = sweep_figure(res)
    assert problems(fig) == []
    if case == "roa":
        ax = fig.axes[0]
        assert ax.get_xlabel() == "options.rho0 [rad]"
        assert ax.get_ylabel() == "start.rhodot0 [rad/s]"
    if case == "polar":  # radial tick labels do not overlap one another
        fig.canvas.draw()
        for ax in (a for a in fig.axes if a.name == "polar"):
            boxes = [t.get_window_extent() for t in ax.get_yticklabels() if t.get_text()]
            assert len(boxes) >= 2
            for a, b in itertools.combinations(boxes, 2):
                assert not a.overlaps(b)


def test_characterization_figure():
    """The centroid-error panels (the legend sat on the first panel's data)."""
    from wipservo.viz.camera_plots import centroid_errors_figure

    rows = []
    for sweep, key, vals in (("range", "range_m", [1, 2, 3, 4, 5]),
                             ("pitch_rate", "rho_dot", [0, 0.5, 1, 2]),
                             ("exposure", "exposure_s", [0.001, 0.005, 0.01]),
                             ("exposure_fixed_flux", "exposure_s", [0.001, 0.005, 0.01])):
        for det, axis, v in itertools.product(("opencv", "roi"), ("h", "n"), vals):
            sign = 1 if axis == "h" else -1
            rows.append({"sweep": sweep, "detector": det, "axis": axis, "range_m": 3.0,
                         "rho_dot": 0.0, "exposure_s": 0.005, key: v,
                         "bias": 0.05 * v * sign, "std": 0.02 + 0.01 * v,
                         "perspective": 0.01 * v, "pixel_std_equiv": 0.05 + 0.02 * v,
                         "detection_rate": 1.0 - 0.05 * v})
    cfg = SimpleNamespace(image=SimpleNamespace(exposure=0.005), fixed_range=3.0,
                          fixed_rate=1.0, samples=8, seed=0)
    assert problems(centroid_errors_figure(SimpleNamespace(rows=rows, config=cfg))) == []


def test_the_check_finds_a_covering_legend_and_a_missing_unit():
    """The checker itself: a legend on the data and a bare axis label are reported."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(4, 3))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    x = np.linspace(0, 1, 200)
    ax.plot(x, np.ones_like(x), label="flat line across the whole axes")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("height")
    ax.legend(loc="center")
    found = problems(fig)
    assert any("covers" in p for p in found) and any("'height'" in p for p in found)
