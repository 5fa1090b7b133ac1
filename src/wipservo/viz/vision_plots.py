"""Fig. 4 of the paper: removing the effect of pitch from the image.

(a) side view of the pitched robot (wheel, body, camera) with camera rays to the landmark
dots; (b) the camera view: features as if unpitched (circles), as seen (diamonds) and
pitch-corrected (squares), with the image border. Figures are built on the Agg canvas
without pyplot, so nothing is shown and no global backend is changed.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Polygon, Rectangle

from ..params.camera import CameraParams
from ..params.landmark import LandmarkParams
from ..params.robot import WIPParams
from ..vision.camera import project_world_points
from ..vision.correction import pitch_correct
from ..vision.landmark import landmark_points

__all__ = ["plot_fig4", "fig4_data"]


def fig4_data(
    rho: float = 0.2,
    distance: float = 2.5,
    camera: CameraParams | None = None,
    robot: WIPParams | None = None,
    landmark_size: float = 0.3,
    method: str = "exact",
) -> dict[str, Any]:
    """The numbers behind Fig. 4: the robot at the origin facing +x, pitched by ``rho``, and
    the landmark ``distance`` metres ahead facing the robot, at camera height.

    Returns
    -------
    dict
        ``points`` (5, 3) world dots; ``centre`` camera centre; ``unpitched``, ``seen``,
        ``corrected`` and ``first_order`` (each a (2, 5) array of h, n [px]) and
        ``visible`` (mask of the seen features).
    """
    cam = CameraParams() if camera is None else camera
    rob = WIPParams() if robot is None else robot
    lm = LandmarkParams(position_xy=(distance, 0.0), facing=math.pi, size=landmark_size)
    pts = landmark_points(lm, cam, rob)
    kw = dict(focal_px=cam.focal_px, axle_height=rob.wheel_radius,
              mount_height=cam.mount_height, h_limits=cam.h_limits, n_limits=cam.n_limits)
    flat = project_world_points(pts, 0.0, 0.0, 0.0, 0.0, **kw)
    seen = project_world_points(pts, 0.0, 0.0, 0.0, rho, **kw)
    corr = pitch_correct(seen.h, seen.n, rho, cam.focal_px, method=method)
    first = pitch_correct(seen.h, seen.n, rho, cam.focal_px, method="first_order")
    centre = np.array([cam.mount_height * math.sin(rho), 0.0,
                       rob.wheel_radius + cam.mount_height * math.cos(rho)])
    return {
        "points": pts, "centre": centre, "rho": rho, "camera": cam, "robot": rob,
        "unpitched": np.array([flat.h, flat.n]), "seen": np.array([seen.h, seen.n]),
        "corrected": np.array(corr), "first_order": np.array(first), "visible": seen.visible,
        "method": method,
    }


def plot_fig4(
    rho: float = 0.2,
    distance: float = 2.5,
    camera: CameraParams | None = None,
    robot: WIPParams | None = None,
    landmark_size: float = 0.3,
    method: str = "exact",
    show_first_order: bool = True,
) -> Figure:
    """Draw Fig. 4 (side view and camera view of the pitch correction).

    Parameters
    ----------
    rho : float
        Pitch of the robot [rad] (forward > 0).
    distance : float
        Distance from the axle to the landmark centre [m].
    camera, robot : CameraParams, WIPParams, optional
        Defaults: ``CameraParams()`` and ``WIPParams()``.
    landmark_size : float
        Side of the dot square [m].
    method : {"exact", "first_order"}
        Correction shown as squares.
    show_first_order : bool
        Also mark the first-order (eq. 28) correction with crosses when ``method`` is exact.

    Returns
    -------
    matplotlib.figure.Figure
    """
    d = fig4_data(rho, distance, camera, robot, landmark_size, method)
    cam: CameraParams = d["camera"]
    rob: WIPParams = d["robot"]
    fig = Figure(figsize=(12, 5.6))
    FigureCanvasAgg(fig)  # Agg canvas, independent of the pyplot backend; no plt.show
    ax_a, ax_b = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1.25, 1.0]})

    # (a) side view --------------------------------------------------------------
    R = rob.wheel_radius
    axle = np.array([0.0, R])
    up = np.array([math.sin(rho), math.cos(rho)])        # pitched body axis z_b'
    fwd = np.array([math.cos(rho), -math.sin(rho)])      # optical axis x_b'
    ax_a.axhline(0.0, color="0.4", lw=1)
    ax_a.add_patch(Circle(axle, R, fill=False, lw=2, color="k"))
    half_w = 0.06
    body = [axle + half_w * fwd, axle + half_w * fwd + rob.body_height * up,
            axle - half_w * fwd + rob.body_height * up, axle - half_w * fwd]
    ax_a.add_patch(Polygon(body, closed=True, fc="0.85", ec="k", lw=1.5))
    cpos = d["centre"][[0, 2]]
    tri = [cpos + 0.05 * up, cpos + 0.12 * fwd, cpos - 0.05 * up]
    ax_a.add_patch(Polygon(tri, closed=True, fc="tab:blue", ec="k"))
    pts = d["points"]
    ax_a.plot([cpos[0], cpos[0] + 1.2 * distance * fwd[0]],
              [cpos[1], cpos[1] + 1.2 * distance * fwd[1]], "b--", lw=1, label="optical axis")
    for k, p in enumerate(pts):
        ax_a.plot([cpos[0], p[0]], [cpos[1], p[2]], color="tab:orange", lw=0.8,
                  label="camera rays" if k == 0 else None)
    ax_a.plot(pts[:, 0], pts[:, 2], "ko", ms=5, label="landmark dots")
    level_c = np.array([0.0, R + cam.mount_height])
    ax_a.plot(*level_c, "o", mfc="none", mec="0.5", label="camera at rho = 0")
    ax_a.set_aspect("equal")
    ax_a.set_xlim(-0.5, distance + 0.4)
    ax_a.set_ylim(-0.1, max(rob.body_height + R, float(pts[:, 2].max())) + 0.3)
    ax_a.set_xlabel("forward x_b [m]")
    ax_a.set_ylabel("height z [m]")
    ax_a.set_title(f"(a) side view, rho = {rho:.3f} rad, camera at {cam.mount_height:.2f} m")
    ax_a.legend(loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2, fontsize=8,
                frameon=False)  # under the axes: it hid the robot

    # (b) camera view ------------------------------------------------------------
    (h0, h1), (n0, n1) = cam.h_limits, cam.n_limits
    ax_b.add_patch(Rectangle((h0, n0), h1 - h0, n1 - n0, fill=False, lw=1.5, color="k"))
    ax_b.plot(*d["unpitched"], "o", mfc="none", mec="tab:green", ms=10, label="no pitch")
    ax_b.plot(*d["seen"], "D", color="tab:red", ms=7, label="seen (pitched)")
    ax_b.plot(*d["corrected"], "s", mfc="none", mec="tab:blue", ms=12, mew=1.5,
              label=f"corrected ({method})")
    if show_first_order and method == "exact":
        ax_b.plot(*d["first_order"], "x", color="tab:purple", ms=7,
                  label="corrected (eq. 28)")
    ax_b.axhline(0.0, color="0.8", lw=0.5)
    ax_b.axvline(0.0, color="0.8", lw=0.5)
    ax_b.set_xlim(h0 - 40, h1 + 40)
    ax_b.set_ylim(n1 + 40, n0 - 40)   # n down
    ax_b.set_aspect("equal")
    ax_b.set_xlabel("h [px] (right)")
    ax_b.set_ylabel("n [px] (down)")
    ax_b.set_title(f"(b) camera view, lambda = {cam.focal_px:g} px")
    ax_b.legend(loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2, fontsize=8,
                frameon=False)
    fig.tight_layout()
    return fig
