"""Figs. 6-8 and Fig. 2: legends and axes (issue 10)."""

from __future__ import annotations

from wipservo.experiments.annulus import run_annulus
from wipservo.experiments.balance import simulate_scenario
from wipservo.viz.annulus_plots import plot_annulus_run
from wipservo.viz.time_series import plot_rho_comparison


def _legend_texts(ax):
    leg = ax.get_legend()
    return [t.get_text() for t in leg.get_texts()] if leg else []


def test_annulus_figure_axes_and_legend():
    res = run_annulus("pfl")  # the paper's guard: it leaves the annulus
    fig = plot_annulus_run(res)
    ax, bx, cx = fig.axes[:3]
    assert bx.get_ylabel() == r"$e_r$ [m]" and cx.get_ylabel() == r"$e_\theta$ [rad]"
    top = " ".join(_legend_texts(ax))
    assert "annulus [1.5, 4.5] m" in top and "r* = 2.5 m" in top
    assert "outside the annulus" in top
    assert any("r_min = 1.5 m, r_max = 4.5 m" in s for s in _legend_texts(bx))
    assert "outside the annulus" in _legend_texts(bx)
    assert "r* = 2.5 m" in bx.get_title()
    # the bounds lines sit at r_min - r*, r_max - r*
    ys = sorted({line.get_ydata()[0] for line in bx.get_lines()[1:]})
    assert ys == [-1.0, 0.0, 2.0]


def test_fig2_has_a_velocity_panel():
    results = simulate_scenario("balance", "both", duration=2.0)
    fig = plot_rho_comparison(results, "Fig. 2", show_velocity=True)
    assert len(fig.axes) == 2
    assert fig.axes[1].get_ylabel() == "forward speed v [m/s]"
    assert len(fig.axes[1].get_lines()) == 3  # LQR, PFL, zero line
