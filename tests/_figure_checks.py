"""Checks of a matplotlib figure a reader needs: units on every axis with data, and
legends that hide no plotted point (test helper)."""

from __future__ import annotations

import re

import numpy as np

UNIT = re.compile(r"\[[^\]]+\]")


def _points(ax) -> np.ndarray:
    """Display coordinates of the data points drawn in ``ax`` (line vertices, scatter
    offsets), clipped to the axes area (what a reader sees)."""
    pts = []
    for line in ax.get_lines():
        if not line.get_visible():
            continue
        xy = np.asarray(line.get_xydata(), dtype=float)
        if xy.size == 0:
            continue
        # axhline/axvline: axes-coordinate spans, not data points
        if line.get_transform() != ax.transData and not line.get_transform().contains_branch(
                ax.transData):
            continue
        pts.append(line.get_transform().transform(xy))
    for coll in ax.collections:
        offs = getattr(coll, "get_offsets", lambda: np.empty((0, 2)))()
        offs = np.asarray(offs, dtype=float)
        if offs.ndim == 2 and len(offs) and type(coll).__name__ == "PathCollection":
            pts.append(coll.get_offset_transform().transform(offs))
    if not pts:
        return np.empty((0, 2))
    p = np.concatenate(pts)
    p = p[np.all(np.isfinite(p), axis=1)]
    box = ax.get_window_extent()
    inside = ((p[:, 0] >= box.x0) & (p[:, 0] <= box.x1) & (p[:, 1] >= box.y0)
              & (p[:, 1] <= box.y1))
    return p[inside]


def has_data(ax) -> bool:
    return any(len(ln.get_xydata()) > 1 for ln in ax.get_lines()) or any(
        len(getattr(c, "get_offsets", lambda: [])()) for c in ax.collections)


def problems(fig) -> list[str]:
    """What is wrong with ``fig``: axis labels without a unit in brackets (on axes with
    data and visible tick labels) and legends whose box covers a data point."""
    fig.canvas.draw()
    out: list[str] = []
    axes = fig.get_axes()
    pts = {id(ax): _points(ax) for ax in axes}
    def twin_labels(ax, which):  # twinx/twiny axes share the other one's label
        pos = ax.get_position().bounds
        return [getattr(o, f"get_{which}label")() for o in axes
                if o is not ax and np.allclose(o.get_position().bounds, pos)]

    for ax in axes:
        if not has_data(ax) or ax.name == "polar":
            continue
        for which, label, ticks in (("x", ax.get_xlabel(), ax.get_xticklabels()),
                                    ("y", ax.get_ylabel(), ax.get_yticklabels())):
            shown = [t for t in ticks if t.get_visible() and t.get_text()]
            if not label and any(UNIT.search(t) for t in twin_labels(ax, which)):
                continue
            if shown and not UNIT.search(label):
                out.append(f"{ax.get_title() or ax}: {which} label {label!r} has no [unit]")
    legends = [lg for lg in [ax.get_legend() for ax in axes] + list(fig.legends) if lg]
    for lg in legends:
        box = lg.get_window_extent()
        for ax in axes:
            p = pts[id(ax)]
            hit = ((p[:, 0] > box.x0) & (p[:, 0] < box.x1) & (p[:, 1] > box.y0)
                   & (p[:, 1] < box.y1))
            if hit.any():
                out.append(f"legend {[t.get_text() for t in lg.get_texts()][:2]} covers "
                           f"{int(hit.sum())} data points of {ax.get_title()!r}")
    return out
