"""Time-series figures: the pitch comparison of the paper's Figs. 2 and 3.

Figures are built with the object-oriented matplotlib API on the Agg canvas, so nothing
here needs a display or touches pyplot's global state.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

__all__ = ["plot_rho_comparison", "save_figure"]

_STYLES = {
    "lqr": {"color": "tab:blue", "linestyle": "--"},
    "pfl": {"color": "tab:red", "linestyle": "-"},
}
_LABELS = {"lqr": "LQR (linearized)", "pfl": "PFL (partial feedback linearization)"}


def plot_rho_comparison(
    results: Mapping[str, Any],
    title: str,
    *,
    t_window: tuple[float, float] | None = None,
    show_rho_d: bool = False,
    figsize: tuple[float, float] | None = None,
    show_velocity: bool = False,
) -> Figure:
    """Pitch rho(t) of several runs on one axes (the paper's Figs. 2 and 3).

    Parameters
    ----------
    results : mapping of str to SimResult
        Label (``"lqr"``, ``"pfl"`` or any text) to a run; each run needs ``.t`` and a
        ``"rho"`` column.
    title : str
        Axes title.
    t_window : (float, float), optional
        Restrict the time axis to this window [s].
    show_rho_d : bool
        Also draw the controller's desired lean ``rho_d`` when the run recorded it.
    figsize : (float, float), optional
        Figure size [in] (default 7 x 3.6, or 7 x 5.6 with the velocity panel).
    show_velocity : bool
        Add a second panel with the forward speed v(t) [m/s] of each run (Fig. 2: the
        PFL's zero-input mode keeps rolling while the LQR returns to rest).

    Returns
    -------
    matplotlib.figure.Figure
        A figure on an Agg canvas (save with ``fig.savefig`` or :func:`save_figure`).
    """
    if figsize is None:
        figsize = (7.0, 5.6) if show_velocity else (7.0, 3.6)
    fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(2 if show_velocity else 1, 1, 1)
    vx = fig.add_subplot(2, 1, 2, sharex=ax) if show_velocity else None
    for name, res in results.items():
        t = np.asarray(res.t, dtype=float)
        rho = np.asarray(res["rho"], dtype=float)
        style = dict(_STYLES.get(name, {}))
        label = _LABELS.get(name, name)
        status = getattr(res, "status", "completed")
        if status not in ("completed", "done"):
            label = f"{label} [{status}]"
        ax.plot(t, rho, label=label, linewidth=1.4, **style)
        if vx is not None:
            vx.plot(t, np.asarray(res["v"], dtype=float), label=label, linewidth=1.2,
                    **style)
        if show_rho_d and "rho_d" in getattr(res, "info", {}):
            ax.plot(t, np.asarray(res.info["rho_d"]), linewidth=0.8, alpha=0.6,
                    color=style.get("color"), linestyle=":", label=f"{name} rho_d")
    ax.axhline(0.0, color="0.5", linewidth=0.6)
    if t_window is not None:
        ax.set_xlim(*t_window)
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("pitch \u03c1 [rad]  (> 0: forward)")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    if vx is not None:
        vx.axhline(0.0, color="0.5", linewidth=0.6)
        vx.set_xlabel("time t [s]")
        vx.set_ylabel("forward speed v [m/s]")
        vx.grid(True, alpha=0.3)
        vx.legend(loc="best", fontsize="small")
    return fig


def save_figure(fig: Figure, path: str | Path, dpi: int = 120) -> Path:
    """Write ``fig`` to ``path`` (format from the suffix), creating the folder."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    from .._atomic import save_figure as _atomic_save

    return _atomic_save(fig, path, dpi=dpi)
