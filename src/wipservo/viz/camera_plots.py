"""Figures of the rendered camera's centroid error (:mod:`wipservo.experiments.characterize`).

:func:`plot_centroid_errors`: three panels (vs range, vs pitch rate, vs exposure), the
bias per axis with the spread as error bars, the equivalent Gaussian sigma of the point
model and the perspective bias alone, the detection rate on a second axis.
:func:`plot_error_distribution`: the errors of one cell against the fitted Gaussian
(histograms and a normal QQ plot). Built on the Agg canvas without pyplot.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from .._atomic import save_figure

__all__ = ["plot_centroid_errors", "centroid_errors_figure", "plot_error_distribution"]

_AXIS_STYLE = {"h": ("tab:blue", "o"), "n": ("tab:orange", "s")}
_PANELS = (("range", "range_m", "range [m]", 1.0),
           ("pitch_rate", "rho_dot", "pitch rate rho_dot [rad/s]", 1.0),
           ("exposure", "exposure_s", "exposure [ms]", 1e3))


def _sel(rows: list[dict[str, Any]], sweep: str, detector: str, axis: str) -> list[dict]:
    return [r for r in rows if r["sweep"] == sweep and r["detector"] == detector
            and r["axis"] == axis]


def _arr(rows: list[dict[str, Any]], key: str) -> np.ndarray:
    return np.array([np.nan if r[key] is None else float(r[key]) for r in rows])


def plot_centroid_errors(result: Any, path: str | Path, detector: str = "opencv") -> Path:
    """Bias +- spread per axis vs range, pitch rate and exposure (one PNG)."""
    return save_figure(centroid_errors_figure(result, detector), path, dpi=110)


def centroid_errors_figure(result: Any, detector: str = "opencv") -> Figure:
    """The figure of :func:`plot_centroid_errors`; one legend under the panels (it sat
    on the data of the first panel)."""
    rows = result.rows
    cfg = result.config
    fig = Figure(figsize=(15, 5.4))
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 3)
    fixed = {"range": f"rho_dot = 0, exposure {1e3 * cfg.image.exposure:g} ms",
             "pitch_rate": f"range {cfg.fixed_range:g} m, exposure "
                           f"{1e3 * cfg.image.exposure:g} ms",
             "exposure": f"range {cfg.fixed_range:g} m, rho_dot {cfg.fixed_rate:g} rad/s, "
                         "constant brightness"}
    for ax, (sweep, key, label, scale) in zip(axes, _PANELS, strict=True):
        any_rows = False
        for axis, (color, marker) in _AXIS_STYLE.items():
            sel = _sel(rows, sweep, detector, axis)
            if not sel:
                continue
            any_rows = True
            x = _arr(sel, key) * scale
            off = 0.01 * (np.nanmax(x) - np.nanmin(x) or 1.0) * (1 if axis == "n" else -1)
            ax.errorbar(x + off, _arr(sel, "bias"), yerr=_arr(sel, "std"), color=color,
                        marker=marker, ms=4, capsize=3, lw=1.2,
                        label=f"{axis}: bias +- std")
            ax.plot(x, _arr(sel, "perspective"), color=color, ls=":", lw=1,
                    label=f"{axis}: perspective bias")
            roi = _sel(rows, sweep, "roi", axis) if detector != "roi" else []
            if roi:  # the loop's ROI detector on the same images, where the reference fails
                xr = _arr(roi, key) * scale
                ax.errorbar(xr + 2 * off, _arr(roi, "bias"), yerr=_arr(roi, "std"),
                            color=color, marker=marker, mfc="none", ms=4, capsize=2, lw=0.7,
                            ls="none", alpha=0.7, label=f"{axis}: ROI detector")
        sel = _sel(rows, sweep, detector, "h")
        if any_rows:
            x = _arr(sel, key) * scale
            ax.plot(x, _arr(sel, "pixel_std_equiv"), color="k", ls="--", lw=1.2,
                    label="equivalent pixel_std")
            ax.plot(x, -_arr(sel, "pixel_std_equiv"), color="k", ls="--", lw=1.2)
            if sweep == "exposure":
                ff = _sel(rows, "exposure_fixed_flux", detector, "h")
                if ff:
                    ax.plot(_arr(ff, key) * scale, _arr(ff, "pixel_std_equiv"), color="0.5",
                            ls="-.", lw=1, label="equiv. pixel_std, fixed flux")
            tw = ax.twinx()
            tw.plot(x, _arr(sel, "detection_rate"), color="tab:green", lw=1, alpha=0.6)
            roi_h = _sel(rows, sweep, "roi", "h") if detector != "roi" else []
            if roi_h:
                tw.plot(_arr(roi_h, key) * scale, _arr(roi_h, "detection_rate"),
                        color="tab:green", lw=2.5, alpha=0.25)
            if sweep == "exposure":
                ff = _sel(rows, "exposure_fixed_flux", detector, "h")
                if ff:
                    tw.plot(_arr(ff, key) * scale, _arr(ff, "detection_rate"),
                            color="tab:green", ls="-.", lw=1, alpha=0.6)
            tw.set_ylim(0.0, 1.05)
            tw.set_ylabel(f"detection rate [-] ({detector} thin, ROI wide)",
                          color="tab:green")
        ax.axhline(0.0, color="0.8", lw=0.8, zorder=0)
        ax.set_xlabel(label)
        ax.set_ylabel("centroid error [px]")
        ax.set_title(f"vs {label.split(' [')[0]}\n({fixed[sweep]})", fontsize=9)
        ax.grid(alpha=0.3)
    handles: dict[str, Any] = {}
    for ax in axes:  # every entry once (the exposure panel adds the fixed-flux curve)
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            handles.setdefault(lab, h)
    if handles:
        fig.legend(list(handles.values()), list(handles), loc="lower center",
                   ncol=min(4, len(handles)), fontsize=8, frameon=False)
    fig.suptitle(f"Rendered camera: detected ({detector}) minus true projection of the dot "
                 f"centres, {cfg.samples} images x 5 dots per point (seed {cfg.seed})",
                 fontsize=10)
    n_rows = math.ceil(len(handles) / 4) if handles else 0
    fig.tight_layout(rect=(0.0, 0.035 * n_rows + 0.01, 1.0, 1.0))
    return fig


def _pick_cell(result: Any) -> Any:
    cfg = result.config
    for c in result.cells:
        if c.info.get("sweep") == "range" and abs(c.info["range_m"] - cfg.fixed_range) < 1e-9:
            return c
    return result.cells[len(result.cells) // 2] if result.cells else None


def plot_error_distribution(result: Any, path: str | Path, cell: Any = None,
                            detector: str = "opencv", *, outlier_px: float) -> Path:
    """Histograms of the h and n errors of one cell (default: the range sweep at the
    fixed range) with the fitted Gaussian, and their normal QQ plot.

    ``outlier_px`` [px]: errors larger than this are wrong labels and left out (the
    characterization passes its own bound, ``experiments.characterize.OUTLIER_PX``; the
    plotting side imports nothing from the experiments).
    """
    from scipy import stats

    c = cell if cell is not None else _pick_cell(result)
    fig = Figure(figsize=(13, 4))
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 3)
    if c is None:
        save_figure(fig, path, dpi=110)
        return Path(path)
    e = c.errors(detector)
    for a, (axis, (color, _m)) in enumerate(_AXIS_STYLE.items()):
        v = e[..., a].reshape(-1)
        v = v[np.isfinite(v) & (np.abs(v) <= outlier_px)]
        ax = axes[a]
        if v.size < 3:
            ax.set_title(f"{axis}: too few detections")
            continue
        mu, sd = float(v.mean()), float(v.std(ddof=1))
        ax.hist(v, bins=max(10, int(math.sqrt(v.size))), density=True, color=color,
                alpha=0.6, label=f"{v.size} dots")
        xs = np.linspace(v.min() - sd, v.max() + sd, 200)
        if sd > 0:
            ax.plot(xs, stats.norm.pdf(xs, mu, sd), "k-", lw=1.2,
                    label=f"N({mu:.3f}, {sd:.3f}^2)")
            kurt = float(stats.kurtosis(v))
            ax.set_title(f"{axis} error: excess kurtosis {kurt:.2f}, Shapiro p "
                         f"{stats.shapiro(v[:5000]).pvalue:.2g}", fontsize=9)
        ax.set_xlabel(f"{axis} error [px]")
        ax.legend(fontsize=7)
        (osm, osr), _ = stats.probplot(v, dist="norm")
        axes[2].plot(osm, (osr - mu) / sd if sd > 0 else osr, ".", ms=2, color=color,
                     label=axis)
    lim = 3.5
    axes[2].plot([-lim, lim], [-lim, lim], "k--", lw=1, label="Gaussian")
    axes[2].set_xlabel("normal quantile")
    axes[2].set_ylabel("standardized error")
    axes[2].set_title("normal QQ plot", fontsize=9)
    axes[2].legend(fontsize=7)
    info = c.info
    fig.suptitle(f"Centroid errors ({detector}) at range {info['range_m']:g} m, rho_dot "
                 f"{info['rho_dot']:g} rad/s, exposure {1e3 * info['exposure_s']:g} ms",
                 fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path, dpi=110)
