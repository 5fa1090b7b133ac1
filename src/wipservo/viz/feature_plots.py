"""Fig. 5 of the paper: landmark feature coordinates over time.

Three stacked panels sharing the time axis:

(a) raw features h (solid) and n (dashed) of every dot, as seen by the pitching camera;
(b) the same after pitch correction;
(c) h only: raw h (solid) and corrected h (dotted), on its own scale, showing that the
    horizontal coordinates are nearly pitch-invariant.

The figure is built on the Agg canvas without pyplot (no global backend state, nothing
shown), like :mod:`wipservo.viz.vision_plots`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ..errors import InputError
from ..params.camera import CameraParams
from ..params.landmark import LandmarkParams
from ..params.robot import WIPParams
from ..vision.features import FeatureTrack, features_over_trajectory

__all__ = ["plot_fig5", "track_from_result"]

_COLORS = ("k", "tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")


def track_from_result(
    result: Any,
    camera: CameraParams | None = None,
    landmark: LandmarkParams | None = None,
    robot: WIPParams | None = None,
    method: str = "exact",
) -> FeatureTrack:
    """Landmark features along a :class:`~wipservo.sim.SimResult`'s states.

    Parameters
    ----------
    result : SimResult
        A run; its ``meta`` may hold ``"camera"``, ``"landmark"`` and ``"robot"`` dicts
        (as written by :func:`wipservo.experiments.vision_scenarios.run_feature_errors`),
        used where the arguments are ``None``.
    camera, landmark, robot : optional
        Override the ones in ``result.meta``. Without a landmark in either place a
        ``ValueError`` is raised; the camera defaults to ``CameraParams.for_robot(robot)``
        and the robot to ``WIPParams()``.
    method : {"exact", "first_order"}
        Pitch-correction method.

    Returns
    -------
    FeatureTrack
    """
    meta = getattr(result, "meta", {}) or {}
    if robot is None:
        robot = WIPParams.from_dict(meta["robot"]) if "robot" in meta else WIPParams()
    if camera is None:
        camera = (CameraParams.from_dict(meta["camera"]) if "camera" in meta
                  else CameraParams.for_robot(robot))
    if landmark is None:
        if "landmark" not in meta:
            raise InputError("plot_fig5.landmark: the result's meta has no 'landmark'; "
                             "pass landmark=LandmarkParams(...)")
        landmark = LandmarkParams.from_dict(meta["landmark"])
    return features_over_trajectory(result.states, camera, landmark, robot, method=method)


def plot_fig5(
    track_or_result: Any,
    t: Any = None,
    *,
    camera: CameraParams | None = None,
    landmark: LandmarkParams | None = None,
    robot: WIPParams | None = None,
    method: str = "exact",
    title: str | None = None,
) -> Figure:
    """Draw Fig. 5 (raw, pitch-corrected and h-only feature coordinates vs time).

    Parameters
    ----------
    track_or_result : FeatureTrack or SimResult
        Features (then ``t`` is required) or a run (then its ``t`` is used and the
        features are computed by :func:`track_from_result`).
    t : array_like, shape (T,), optional
        Times of the track's rows [s]; required for a ``FeatureTrack``.
    camera, landmark, robot : optional
        Only for a ``SimResult``; see :func:`track_from_result`.
    method : {"exact", "first_order"}
        Only for a ``SimResult``: the pitch-correction method.
    title : str, optional
        Figure title (default names the correction method).

    Returns
    -------
    matplotlib.figure.Figure
    """
    if isinstance(track_or_result, FeatureTrack):
        track = track_or_result
        if t is None:
            raise InputError("plot_fig5.t: the times are required with a FeatureTrack")
    else:
        track = track_from_result(track_or_result, camera, landmark, robot, method)
        if t is None:
            t = track_or_result.t
    t = np.asarray(t, dtype=float)
    if t.shape != track.h.shape[:1]:
        raise InputError(f"plot_fig5.t: expected shape {track.h.shape[:1]}, got {t.shape}")

    fig = Figure(figsize=(9, 10))
    FigureCanvasAgg(fig)  # Agg canvas, independent of the pyplot backend; no plt.show
    axes = fig.subplots(3, 1, sharex=True)
    labels = track.labels
    for k, lab in enumerate(labels):
        c = _COLORS[k % len(_COLORS)]
        lw = max(0.8, 2.6 - 0.4 * k)  # dots sharing a column overlap in h: thicker below
        axes[0].plot(t, track.h[:, k], "-", color=c, lw=lw, label=f"h {lab}")
        axes[0].plot(t, track.n[:, k], "--", color=c, lw=lw, label=f"n {lab}")
        axes[1].plot(t, track.h_corrected[:, k], "-", color=c, lw=lw, label=f"h {lab}")
        axes[1].plot(t, track.n_corrected[:, k], "--", color=c, lw=lw, label=f"n {lab}")
        axes[2].plot(t, track.h[:, k], "-", color=c, lw=lw, label=f"h raw {lab}")
        axes[2].plot(t, track.h_corrected[:, k], ":", color=c, lw=lw + 0.3,
                     label=f"h corrected {lab}")
    axes[0].set_title("(a) raw features (pitched camera)")
    axes[1].set_title(f"(b) pitch-corrected features ({track.method})")
    axes[2].set_title("(c) h only: raw (solid) and corrected (dotted)")
    for ax in axes:
        ax.grid(True, lw=0.3)
        ax.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize=7, ncol=1)
    axes[0].set_ylabel("h, n [px]")
    axes[1].set_ylabel("h, n [px]")
    axes[2].set_ylabel("h [px]")
    axes[2].set_xlabel("time [s]")
    fig.suptitle(title or f"Fig. 5: landmark features over time (correction: {track.method})")
    fig.tight_layout()
    return fig
