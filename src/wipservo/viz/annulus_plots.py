"""Figures 6-8: top view of the annulus task and the polar pose errors e_r, e_theta."""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ..sim.result import SimResult

__all__ = ["plot_annulus_run", "plot_annulus_overlay", "draw_scene", "PLANT_STYLE",
           "legend_below"]


def legend_below(ax: Axes, ncol: int = 2, fontsize: float = 7) -> None:
    """The axes' legend under its x label, outside the data area (it hides nothing;
    ``tight_layout`` makes room for it)."""
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=ncol, fontsize=fontsize,
              frameon=False)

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


def _outside(r: np.ndarray, r_min: float, r_max: float) -> np.ndarray:
    """Mask of the samples outside the annulus [r_min, r_max]."""
    return (r < r_min) | (r > r_max)


def _shade_outside(a: Axes, t: np.ndarray, out: np.ndarray, label: str | None) -> None:
    """Shade the time stretches where ``out`` holds (one legend entry)."""
    if not out.any():
        return
    edges = np.flatnonzero(np.diff(np.concatenate([[0], out.astype(int), [0]])))
    for k, (i, j) in enumerate(zip(edges[::2], edges[1::2], strict=True)):
        a.axvspan(t[i], t[min(j, len(t) - 1)], color="orange", alpha=0.25, lw=0,
                  label=label if k == 0 else None)


def plot_annulus_run(res: SimResult, title: str | None = None) -> Figure:
    """One run: (a) top-view trajectory with annulus, landmark, start, goal and heading
    marks, the stretches outside the annulus drawn over in orange; (b) e_r = r - r* [m]
    with the annulus bounds r_min - r*, r_max - r* and (c) e_theta = wrap(theta -
    theta*) [rad] against time, on separate axes, the stretches outside the annulus
    shaded. The legend names the annulus bounds and r*."""
    task = res.meta["task"]
    sp = task["servo"]
    kind = res.meta.get("plant_kind", "")
    color, label = PLANT_STYLE.get(kind, ("k", kind))
    fig = Figure(figsize=(14, 5.8))
    FigureCanvasAgg(fig)  # Agg canvas, independent of the pyplot backend
    ax, bx, cx = fig.subplots(1, 3, width_ratios=[1.1, 1, 1])
    draw_scene(ax, task, res.states[0])
    ax.plot([], [], "--", color="0.6", lw=0.8,
            label=f"annulus [{sp['r_min']:g}, {sp['r_max']:g}] m")
    ax.plot([], [], ":", color="0.6", lw=0.8, label=f"r* = {sp['r_star']:g} m")
    ax.plot(res["x"], res["y"], color=color, lw=1.4, label=label)
    lx, ly = task["landmark"]["position_xy"]
    r_path = np.hypot(res["x"] - lx, res["y"] - ly)
    out_path = _outside(r_path, sp["r_min"], sp["r_max"])
    if out_path.any():
        xo = np.where(out_path, res["x"], np.nan)
        yo = np.where(out_path, res["y"], np.nan)
        ax.plot(xo, yo, color="orange", lw=3.0, alpha=0.8, label="outside the annulus")
    step = max(1, len(res.t) // 40)
    ax.quiver(res["x"][::step], res["y"][::step], np.cos(res["psi"][::step]),
              np.sin(res["psi"][::step]), color=color, alpha=0.5, width=0.003, scale=30)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("(a) trajectory (top view)")
    legend_below(ax)
    t, er, eth = _errors(res, task)
    out = _outside(er + sp["r_star"], sp["r_min"], sp["r_max"])
    bx.plot(t, er, color=color, label=r"$e_r = r - r^*$")
    bx.axhline(0, color="0.7", lw=0.8)
    bx.axhline(sp["r_min"] - sp["r_star"], color="0.4", ls="--", lw=0.8,
               label=f"annulus: r_min = {sp['r_min']:g} m, r_max = {sp['r_max']:g} m")
    bx.axhline(sp["r_max"] - sp["r_star"], color="0.4", ls="--", lw=0.8)
    _shade_outside(bx, t, out, "outside the annulus")
    bx.set_xlabel("t [s]")
    bx.set_ylabel(r"$e_r$ [m]")
    bx.set_title(f"(b) range error (r* = {sp['r_star']:g} m)")
    legend_below(bx, ncol=1)
    cx.plot(t, eth, color=color, label=r"$e_\theta = \mathrm{wrap}(\theta - \theta^*)$")
    cx.axhline(0, color="0.7", lw=0.8)
    _shade_outside(cx, t, out, "outside the annulus")
    cx.set_xlabel("t [s]")
    cx.set_ylabel(r"$e_\theta$ [rad]")
    cx.set_title(f"(c) angular error; status {res.status}, t = {res.t_end:.2f} s")
    legend_below(cx, ncol=1)
    fig.suptitle(title or f"Annulus task: {label}")
    fig.tight_layout()
    return fig


def plot_annulus_overlay(results: Mapping[str, SimResult]) -> Figure:
    """All plants on one top view, and their e_r, e_theta on shared axes."""
    first = next(iter(results.values()))
    task = first.meta["task"]
    fig = Figure(figsize=(15, 5.6))
    FigureCanvasAgg(fig)
    ax, bx, cx = fig.subplots(1, 3)
    draw_scene(ax, task, first.states[0])
    others = iter(("k", "tab:orange", "tab:green", "tab:purple", "tab:brown"))
    for n, (kind, res) in enumerate(results.items()):
        color, label = PLANT_STYLE.get(kind) or (next(others, "k"), kind)
        ls = "--" if n % 2 else "-"  # curves that nearly coincide stay visible
        ax.plot(res["x"], res["y"], color=color, ls=ls, lw=1.2,
                label=f"{label} ({res.status})")
        t, er, eth = _errors(res, task)
        bx.plot(t, er, color=color, ls=ls, label=label)
        cx.plot(t, eth, color=color, ls=ls, label=label)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    legend_below(ax)
    ax.set_title("trajectories")
    for a, name in ((bx, r"$e_r$ [m]"), (cx, r"$e_\theta$ [rad]")):
        a.axhline(0, color="0.7", lw=0.8)
        a.set_xlabel("t [s]")
        a.set_ylabel(name)
        legend_below(a, fontsize=8)
    bx.set_title("range error")
    cx.set_title("angular position error")
    fig.tight_layout()
    return fig
