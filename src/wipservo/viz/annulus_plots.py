"""Figures 6-8: top view of the annulus task and the polar pose errors e_r, e_theta."""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ..sim.result import SimResult

__all__ = ["plot_annulus_run", "plot_annulus_overlay", "draw_scene", "PLANT_STYLE"]

PLANT_STYLE = {"kinematic": ("tab:gray", "kinematic unicycle"),
               "lqr": ("tab:blue", "LQR-balanced WIP"),
               "pfl": ("tab:red", "PFL-balanced WIP")}


def draw_scene(ax: Axes, task: Mapping, start: np.ndarray) -> None:
    """Annulus radii, r* circle, landmark, start and goal of a task (``meta["task"]``)."""
    sp = task["servo"]
    lm = task["landmark"]
    lx, ly = lm["position_xy"]
    phi = np.linspace(0, 2 * np.pi, 361)
    for r, ls in ((sp["r_min"], "--"), (sp["r_max"], "--"), (sp["r_star"], ":")):
        ax.plot(lx + r * np.cos(phi), ly + r * np.sin(phi), ls, color="0.6", lw=0.8)
    f = lm["facing"]
    t_l = np.array([-math.sin(f), math.cos(f)])
    half = 0.5 * lm["size"]
    ax.plot([lx - 2 * half * t_l[0], lx + 2 * half * t_l[0]],
            [ly - 2 * half * t_l[1], ly + 2 * half * t_l[1]], "k-", lw=3)
    ax.plot([lx], [ly], "ko", ms=4, label="landmark (dots)")
    gx, gy = lx + sp["r_star"] * math.cos(f), ly + sp["r_star"] * math.sin(f)
    ax.plot(start[0], start[1], "gs", ms=7, label="start")
    ax.plot(gx, gy, "m*", ms=12, label="goal")
    ax.annotate("", xy=(gx + 0.4 * math.cos(f + math.pi), gy + 0.4 * math.sin(f + math.pi)),
                xytext=(gx, gy), arrowprops={"arrowstyle": "->", "color": "m"})


def _errors(res: SimResult, task: Mapping) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    fr = res.frames
    return fr["t"], fr["r_true"] - task["servo"]["r_star"], fr["theta_err_true"]


def plot_annulus_run(res: SimResult, title: str | None = None) -> Figure:
    """One run: (a) top-view trajectory with annulus, landmark, start, goal and heading
    marks; (b) e_r = r - r* and e_theta = wrap(theta - theta*) against time."""
    task = res.meta["task"]
    kind = res.meta.get("plant_kind", "")
    color, label = PLANT_STYLE.get(kind, ("k", kind))
    fig = Figure(figsize=(11, 4.8))
    FigureCanvasAgg(fig)  # Agg canvas, independent of the pyplot backend
    ax, bx = fig.subplots(1, 2, width_ratios=[1.05, 1])
    draw_scene(ax, task, res.states[0])
    ax.plot(res["x"], res["y"], color=color, lw=1.4, label=label)
    step = max(1, len(res.t) // 40)
    ax.quiver(res["x"][::step], res["y"][::step], np.cos(res["psi"][::step]),
              np.sin(res["psi"][::step]), color=color, alpha=0.5, width=0.003, scale=30)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("(a) trajectory (top view)")
    ax.legend(loc="lower left", fontsize=8)
    t, er, eth = _errors(res, task)
    bx.plot(t, er, color=color, label=r"$e_r = r - r^*$ [m]")
    bx.plot(t, eth, color=color, ls="--", label=r"$e_\theta$ [rad]")
    bx.axhline(0, color="0.7", lw=0.8)
    bx.set_xlabel("t [s]")
    bx.set_ylabel("error")
    bx.set_title(f"(b) pose errors; status {res.status}, t = {res.t_end:.2f} s")
    bx.legend(fontsize=8)
    fig.suptitle(title or f"Annulus task: {label}")
    fig.tight_layout()
    return fig


def plot_annulus_overlay(results: Mapping[str, SimResult]) -> Figure:
    """All plants on one top view, and their e_r, e_theta on shared axes."""
    first = next(iter(results.values()))
    task = first.meta["task"]
    fig = Figure(figsize=(15, 4.6))
    FigureCanvasAgg(fig)
    ax, bx, cx = fig.subplots(1, 3)
    draw_scene(ax, task, first.states[0])
    for kind, res in results.items():
        color, label = PLANT_STYLE.get(kind, ("k", kind))
        ax.plot(res["x"], res["y"], color=color, lw=1.2, label=f"{label} ({res.status})")
        t, er, eth = _errors(res, task)
        bx.plot(t, er, color=color, label=label)
        cx.plot(t, eth, color=color, label=label)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(fontsize=7, loc="lower left")
    ax.set_title("trajectories")
    for a, name in ((bx, r"$e_r$ [m]"), (cx, r"$e_\theta$ [rad]")):
        a.axhline(0, color="0.7", lw=0.8)
        a.set_xlabel("t [s]")
        a.set_ylabel(name)
        a.legend(fontsize=8)
    bx.set_title("range error")
    cx.set_title("angular position error")
    fig.tight_layout()
    return fig
