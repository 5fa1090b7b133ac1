"""Animations of a run: top view of the trajectory and a side view of the pitching body.

:func:`animate_run` writes a GIF (with Pillow, always available) or an MP4 (H.264, with
the ffmpeg binary of the ``imageio-ffmpeg`` wheel, ``pip install 'wipservo[video]'``, else
an ``ffmpeg`` on the ``PATH``) of a :class:`~wipservo.sim.SimResult`. The left panel is the
top view: the whole path faintly, the path travelled so far, the robot's pose and, for
the annulus task (``result.meta["task"]``), the landmark, the annulus and the goal. The
right panel is the side view of the robot, forward to the right: wheel with a spoke
(wheel angle), the body tilted by the pitch rho, the camera and its optical axis, on a
ground with tick marks that scroll as the robot drives. Annulus (visual) runs get a third
panel, the camera's view (:class:`CameraPanel`): the recorded image dots of the frame in
the image rectangle with the goal image's dots, or, for the rendered camera, the frame's
rendered image with the recorded detections on it.

Frames are taken at ``t0 + k * speed / fps`` (``speed`` simulated seconds per second of
video), each showing the last record at or before its time, so a run of length T gives
``floor(T * fps / speed) + 1`` frames (:func:`frame_times`).

Figures are built on the Agg canvas without pyplot: nothing is shown and no global
backend is changed. :class:`RobotSideView` is the side-view drawing, reused by the
Gymnasium environments' ``render()``.
"""

from __future__ import annotations

import math
import zipfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib import animation
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Polygon, Rectangle

from .._atomic import atomic_path
from ..control.servo import MODE_NAMES
from ..dynamics.state import S_PSI, S_RHO, S_THL, S_THR, S_V, S_X, S_Y
from ..errors import InputError, InputFileError
from ..sim.result import SimResult
from .annulus_plots import PLANT_STYLE, draw_scene

__all__ = ["animate_run", "animate_from_npz", "frame_times", "frame_indices",
           "RobotSideView", "CameraPanel", "ffmpeg_available", "ffmpeg_exe",
           "AUTO_VIDEO_SECONDS"]

#: With ``speed=None`` a run longer than this plays in this many seconds of video.
AUTO_VIDEO_SECONDS = 20.0

_DEFAULT_GEOMETRY = {"wheel_radius": 0.24, "body_height": 0.6, "com_height": 0.3,
                     "mount_height": 0.45}


# --------------------------------------------------------------------------- timing
def frame_times(t_start: float, t_end: float, fps: float, speed: float) -> np.ndarray:
    """Times shown by the frames of an animation.

    Parameters
    ----------
    t_start, t_end : float
        First and last record time of the run [s].
    fps : float
        Video frames per second (> 0).
    speed : float
        Simulated seconds per second of video (> 0; 1 is real time).

    Returns
    -------
    ndarray
        ``t_start + k * speed / fps`` for ``k = 0 .. floor((t_end - t_start) * fps / speed)``.
    """
    if not (fps > 0 and math.isfinite(fps)):
        raise InputError(f"fps = {fps!r}: must be a positive finite number")
    if not (speed > 0 and math.isfinite(speed)):
        raise InputError(f"speed = {speed!r}: must be a positive finite number")
    span = max(0.0, float(t_end) - float(t_start))
    n = int(math.floor(span * fps / speed + 1e-9)) + 1
    return float(t_start) + np.arange(n) * (speed / fps)


def frame_indices(t: np.ndarray, fps: float, speed: float) -> np.ndarray:
    """Index of the record shown by each frame (the last record at or before its time).

    Parameters
    ----------
    t : ndarray, shape (N,)
        Record times of the run (non-decreasing, N >= 1).
    fps, speed : float
        As in :func:`frame_times`.

    Returns
    -------
    ndarray of int
    """
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or len(t) == 0:
        raise InputError("t: need a non-empty 1-D array of record times")
    ft = frame_times(t[0], t[-1], fps, speed)
    idx = np.searchsorted(t, ft + 1e-9, side="right") - 1
    return np.clip(idx, 0, len(t) - 1)


def _auto_speed(duration: float) -> float:
    return 1.0 if duration <= AUTO_VIDEO_SECONDS else duration / AUTO_VIDEO_SECONDS


def ffmpeg_exe() -> str | None:
    """The ffmpeg executable for MP4 output: ``imageio_ffmpeg.get_ffmpeg_exe()`` (the
    binary the ``imageio-ffmpeg`` wheel ships) when installed, else ``ffmpeg`` on the
    ``PATH`` (or matplotlib's ``animation.ffmpeg_path``), else ``None``."""
    import shutil

    import matplotlib

    try:
        import imageio_ffmpeg

        return str(imageio_ffmpeg.get_ffmpeg_exe())
    except (ImportError, RuntimeError):  # not installed, or its binary is missing
        pass
    return shutil.which(str(matplotlib.rcParams["animation.ffmpeg_path"])) or shutil.which(
        "ffmpeg")


def ffmpeg_available() -> bool:
    """True when an ffmpeg executable is found (:func:`ffmpeg_exe`; MP4 output)."""
    return ffmpeg_exe() is not None


# --------------------------------------------------------------------------- drawing
class RobotSideView:
    """The robot seen from its right side (forward to the right), as updatable artists.

    The axle stays at the centre of the view; the ground tick marks (every 0.25 m) move
    backward as the robot drives forward.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        Axes to draw on (aspect set to equal, x ticks hidden).
    wheel_radius, body_height : float
        Robot geometry [m].
    mount_height : float, optional
        Camera distance from the axle along the body [m]; no camera drawn if ``None``.
    com_height : float, optional
        Axle to body centre-of-mass distance [m], marked with a dot.
    window : float
        Half width of the view around the axle [m].
    animated : bool
        Mark the moving artists as animated (for blitting: a normal draw skips them and
        :meth:`draw_artists` draws them).
    """

    TICK = 0.25

    def __init__(self, ax: Axes, wheel_radius: float, body_height: float,
                 mount_height: float | None = None, com_height: float | None = None,
                 window: float = 1.0, animated: bool = False) -> None:
        self.ax, self.R, self.H = ax, float(wheel_radius), float(body_height)
        self.cam_h = None if mount_height is None else float(mount_height)
        self.com_h = None if com_height is None else float(com_height)
        self.window = float(window)
        self.half_w = max(0.04, 0.25 * self.R)
        ax.axhline(0.0, color="0.35", lw=1.2)
        (self.ground,) = ax.plot([], [], color="0.45", lw=1.0)
        self.wheel = Circle((0.0, self.R), self.R, fill=False, lw=2.0, color="k")
        ax.add_patch(self.wheel)
        (self.spoke,) = ax.plot([], [], color="k", lw=1.5)
        self.body = Polygon(np.zeros((4, 2)), closed=True, fc="0.82", ec="k", lw=1.5)
        ax.add_patch(self.body)
        (self.com,) = ax.plot([], [], "o", color="tab:red", ms=4)
        (self.camera,) = ax.plot([], [], "s", color="tab:blue", ms=6)
        (self.ray,) = ax.plot([], [], "--", color="tab:blue", lw=0.8)
        self.artists = [self.ground, self.wheel, self.spoke, self.body, self.com,
                        self.camera, self.ray]
        for a in self.artists:
            a.set_animated(animated)
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlim(-self.window, self.window)
        ax.set_ylim(-0.12, self.R + self.H + 0.2)
        ax.set_xticks([])
        ax.set_xlabel(f"ground marks every {self.TICK:g} m")
        ax.set_ylabel("height [m]")

    def update(self, travel: float, rho: float, wheel_angle: float) -> None:
        """Pose the robot: forward ``travel`` [m] along its path, pitch ``rho`` [rad] and
        mean wheel angle ``wheel_angle`` [rad] (absolute, rolling forward > 0)."""
        R, w = self.R, self.window
        first = -math.fmod(travel, self.TICK) - math.ceil(w / self.TICK) * self.TICK
        ticks = first + self.TICK * np.arange(int(2 * w / self.TICK) + 3)
        self.ground.set_data(np.repeat(ticks, 3), np.tile([0.0, -0.05, np.nan], len(ticks)))
        axle = np.array([0.0, R])
        up = np.array([math.sin(rho), math.cos(rho)])
        fwd = np.array([math.cos(rho), -math.sin(rho)])
        tip = axle + R * np.array([math.sin(wheel_angle), math.cos(wheel_angle)])
        self.spoke.set_data([axle[0], tip[0]], [axle[1], tip[1]])
        hw = self.half_w
        self.body.set_xy(np.array([axle + hw * fwd, axle + hw * fwd + self.H * up,
                                   axle - hw * fwd + self.H * up, axle - hw * fwd]))
        if self.com_h is not None:
            c = axle + self.com_h * up
            self.com.set_data([c[0]], [c[1]])
        if self.cam_h is not None:
            c = axle + self.cam_h * up
            self.camera.set_data([c[0]], [c[1]])
            e = c + 0.8 * w * fwd
            self.ray.set_data([c[0], e[0]], [c[1], e[1]])

    def draw_artists(self) -> None:
        """Draw the moving artists on the current renderer (blitting)."""
        for a in self.artists:
            self.ax.draw_artist(a)


def _geometry(result: SimResult) -> dict[str, float]:
    geo = dict(_DEFAULT_GEOMETRY)
    robot = result.meta.get("robot") or {}
    for key in ("wheel_radius", "body_height", "com_height"):
        if key in robot:
            geo[key] = float(robot[key])
    cam = result.meta.get("camera") or {}
    geo["mount_height"] = float(cam["mount_height"]) if "mount_height" in cam else (
        0.75 * geo["body_height"])
    return geo


def _robot_marker(x: float, y: float, psi: float, size: float) -> np.ndarray:
    c, s = math.cos(psi), math.sin(psi)
    local = np.array([[1.0, 0.0], [-0.6, 0.55], [-0.35, 0.0], [-0.6, -0.55]]) * size
    return np.column_stack([x + c * local[:, 0] - s * local[:, 1],
                            y + s * local[:, 0] + c * local[:, 1]])


def _top_limits(xy: np.ndarray, task: Mapping[str, Any] | None) -> tuple[float, ...]:
    xs, ys = list(xy[:, 0]), list(xy[:, 1])
    if task is not None:
        lx, ly = task["landmark"]["position_xy"]
        r = float(task["servo"]["r_max"])
        xs += [lx - r, lx + r]
        ys += [ly - r, ly + r]
    x0, x1, y0, y1 = min(xs), max(xs), min(ys), max(ys)
    pad = 0.08 * max(x1 - x0, y1 - y0, 1.0)
    return x0 - pad, x1 + pad, y0 - pad, y1 + pad


_DOT_COLORS = ("tab:red", "tab:blue", "tab:green", "tab:orange", "tab:purple")


def _has_camera_frames(result: SimResult) -> bool:
    """An annulus (visual) run with the per-frame image coordinates h_i, n_i recorded."""
    fr = result.frames
    return (result.meta.get("task") is not None and "t" in fr
            and all(f"h{i}" in fr and f"n{i}" in fr for i in range(5)))


class CameraPanel:
    """The camera's view in the animation: the image rectangle (width x height px, n
    down) with the recorded dots of the frame shown, and the goal image's dots.

    Points model: the dots are the recorded raw image coordinates h_i, n_i (filled) and
    the goal image's (hollow), the landmark seen from the goal pose. Rendered camera
    (``meta["task"]["image"]["model"] == "rendered"``): the frame's image is rendered
    with :func:`wipservo.sim.view.render_view` at the record of the frame time (noise
    on, seeded by the frame index; rendered once per camera frame shown and cached) and
    the recorded detections are drawn on it (re-distorted with k1, k2). Older runs
    without ``meta["robot"]`` use the Segway RMP200 preset (the default of
    :func:`~wipservo.experiments.annulus.run_annulus`).

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    result : SimResult
        An annulus run (:func:`_has_camera_frames`).
    animated : bool
        Mark the moving artists as animated (blitting).
    stride : int
        Show every ``stride``-th pixel of a rendered image (display cost only).
    """

    def __init__(self, ax: Axes, result: SimResult, animated: bool = False,
                 stride: int = 2) -> None:
        from ..params import CameraParams, ImageParams, LandmarkParams, WIPParams

        meta, fr = result.meta, result.frames
        task = meta["task"]
        self.ax, self.res = ax, result
        self.robot = (WIPParams.from_dict(meta["robot"]) if meta.get("robot")
                      else WIPParams.segway_rmp200())
        cam_d = dict(meta.get("camera") or {})
        self.camera = (CameraParams.from_dict(cam_d) if cam_d
                       else CameraParams.for_robot(self.robot))
        self.landmark = LandmarkParams.from_dict(task["landmark"])
        img_d = task.get("image")
        self.image = ImageParams.from_dict(img_d) if img_d else None
        # the package's renderer (model "rendered"); MuJoCo images are not re-rendered here
        self.rendered = self.image is not None and self.image.model == "rendered"
        self.stride = max(1, int(stride))
        self.frame_t = np.asarray(fr["t"], dtype=float)
        self.h = np.column_stack([np.asarray(fr[f"h{i}"], dtype=float) for i in range(5)])
        self.n = np.column_stack([np.asarray(fr[f"n{i}"], dtype=float) for i in range(5)])
        W, H = self.camera.width_px, self.camera.height_px
        ax.set_xlim(0, W)
        ax.set_ylim(H, 0)
        ax.set_aspect("equal")
        ax.set_xticks([0, W])
        ax.set_yticks([0, H])
        ax.tick_params(labelsize=7)
        ax.set_title("camera image (rendered)" if self.rendered else "camera view (points)")
        self.artists: list[Any] = []
        self.im = None
        self._shown = -2
        if self.rendered:
            self.im = ax.imshow(np.zeros((H // self.stride + 1, W // self.stride + 1)),
                                cmap="gray", vmin=0, vmax=255, extent=(0, W, H, 0),
                                interpolation="nearest", animated=animated, zorder=0)
            self.artists.append(self.im)
        # drawn over the (moving) image: animated too when the image is
        frame = Rectangle((0, 0), W, H, fill=False, ec="k", lw=1.0, animated=self.rendered
                          and animated)
        ax.add_patch(frame)
        (pp,) = ax.plot([self.camera.cx], [self.camera.cy], "+", color="0.5", ms=8,
                        animated=self.rendered and animated)
        if self.rendered:
            self.artists += [frame, pp]
        gh, gn = self._goal_image(task)
        self.goal = ax.scatter(self._col(gh, gn)[0], self._col(gh, gn)[1], s=40,
                               facecolors="none", edgecolors=list(_DOT_COLORS), lw=1.2,
                               label="goal image", animated=animated, zorder=2)
        self.dots = ax.scatter(np.full(5, np.nan), np.full(5, np.nan), s=22 if not
                               self.rendered else 30, c=list(_DOT_COLORS),
                               marker="o" if not self.rendered else "x", lw=1.5,
                               label="detected" if self.rendered else "dots",
                               animated=animated, zorder=3)
        self.artists += [self.goal, self.dots]
        legend = ax.legend(loc="lower left", fontsize=6, framealpha=0.6)
        if self.rendered:
            legend.set_animated(animated)
            self.artists.append(legend)

    def _goal_image(self, task: Mapping[str, Any]) -> tuple[np.ndarray, np.ndarray]:
        """Raw h, n of the dots seen from the goal pose (upright, at rest, facing it)."""
        from ..vision import landmark_points, project_points

        lm = self.landmark
        r_star = float(task["servo"]["r_star"])
        gx = lm.position_xy[0] + r_star * math.cos(lm.facing)
        gy = lm.position_xy[1] + r_star * math.sin(lm.facing)
        goal = np.array([gx, gy, lm.facing + math.pi, 0, 0, 0, 0, 0, 0], dtype=float)
        proj = project_points(landmark_points(lm, self.camera, self.robot), goal,
                              self.camera, self.robot)
        return (np.asarray(proj.h, dtype=float).ravel(),
                np.asarray(proj.n, dtype=float).ravel())

    def _col(self, h: np.ndarray, n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Continuous image coordinates (col, row) of (h, n); with the rendered camera the
        undistorted measurements are distorted back onto the image (k1, k2)."""
        lam, cam = self.camera.focal_px, self.camera
        if self.rendered and (self.image.k1 != 0.0 or self.image.k2 != 0.0):  # type: ignore[union-attr]
            x, y = h / lam, n / lam
            r2 = x * x + y * y
            f = 1.0 + self.image.k1 * r2 + self.image.k2 * r2 * r2  # type: ignore[union-attr]
            h, n = lam * x * f, lam * y * f
        return cam.cx + h, cam.cy + n

    def frame_index(self, t: float) -> int:
        """The camera frame shown at time ``t``: the last one at or before it (-1: none)."""
        return int(np.searchsorted(self.frame_t, t + 1e-9, side="right")) - 1

    def update(self, t: float) -> int:
        """Show the camera frame of time ``t``; returns its index."""
        j = self.frame_index(t)
        if j < 0:
            self.dots.set_offsets(np.full((5, 2), np.nan))
            return j
        col, row = self._col(self.h[j], self.n[j])
        self.dots.set_offsets(np.column_stack([col, row]))
        if self.im is not None and j != self._shown:
            self.im.set_data(self.render(j)[:: self.stride, :: self.stride])
            self._shown = j
        return j

    def render(self, j: int) -> np.ndarray:
        """The rendered image of camera frame ``j`` (uint8, height x width)."""
        from ..sim.view import render_view

        k = int(np.searchsorted(self.res.t, self.frame_t[j] + 1e-9, side="right")) - 1
        return render_view(self.res.states[max(k, 0)], robot=self.robot, camera=self.camera,
                           landmark=self.landmark, image=self.image, seed=j, noise=True)

    def draw_artists(self) -> None:
        """Draw the moving artists on the current renderer (blitting)."""
        for a in self.artists:
            self.ax.draw_artist(a)


class _RunFigure:
    """The figure of :func:`animate_run` (two panels, three with the camera view of an
    annulus run), updated frame by frame.

    With ``blit`` the static parts (axes, scene, full path) are rendered once and each
    frame redraws only the moving artists on a copy of that background.
    """

    def __init__(self, result: SimResult, figsize: tuple[float, float], dpi: float,
                 title: str | None, blit: bool) -> None:
        self.res, self.blit = result, blit
        s = result.states
        task = result.meta.get("task")
        kind = str(result.meta.get("plant_kind", result.meta.get("plant", "")))
        color, label = PLANT_STYLE.get(kind, ("tab:red", kind or "robot"))
        geo = _geometry(result)
        self.R = geo["wheel_radius"]
        self.fig = Figure(figsize=figsize, dpi=dpi)
        self.canvas = FigureCanvasAgg(self.fig)
        with_camera = _has_camera_frames(result)
        if with_camera:
            ax, bx, camx = self.fig.subplots(1, 3, gridspec_kw={"width_ratios": [1.25, 0.8,
                                                                                1.25]})
        else:
            ax, bx = self.fig.subplots(1, 2, gridspec_kw={"width_ratios": [1.25, 1.0]})
        self.ax = ax
        if task is not None:
            draw_scene(ax, task, s[0])
        else:
            ax.plot(s[0, S_X], s[0, S_Y], "gs", ms=7, label="start")
        # the path drawn through at most ~2000 records (drawing cost, not accuracy)
        self.stride = max(1, len(s) // 2000)
        ax.plot(s[:: self.stride, S_X], s[:: self.stride, S_Y], color=color, lw=0.8,
                alpha=0.25)
        (self.path,) = ax.plot([], [], color=color, lw=1.5, label=label, animated=blit)
        x0, x1, y0, y1 = _top_limits(s[:, [S_X, S_Y]], task)
        self.marker_size = 0.035 * max(x1 - x0, y1 - y0)
        self.marker = Polygon(_robot_marker(s[0, S_X], s[0, S_Y], s[0, S_PSI],
                                            self.marker_size), closed=True, fc=color, ec="k",
                              animated=blit)
        ax.add_patch(self.marker)
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_title("top view")
        ax.legend(loc="lower left", fontsize=7)
        self.travel = self.R * 0.5 * (s[:, S_THL] + s[:, S_THR])
        self.side = RobotSideView(bx, geo["wheel_radius"], geo["body_height"],
                                  geo["mount_height"], geo["com_height"],
                                  window=max(0.9, 0.9 * (geo["wheel_radius"]
                                                         + geo["body_height"])),
                                  animated=blit)
        bx.set_title("side view")
        self.text = self.fig.text(0.5, 0.015, "", ha="center", va="bottom", family="monospace",
                                  fontsize=9, animated=blit)
        self.fig.suptitle(title or f"{result.meta.get('scenario', 'run')}: {label}",
                          fontsize=11)
        self.camera = CameraPanel(camx, result, animated=blit) if with_camera else None
        self.fig.subplots_adjust(left=0.07 if not with_camera else 0.05, right=0.98,
                                 top=0.86, bottom=0.17, wspace=0.25)
        fr = result.frames
        self.frame_t = np.asarray(fr.get("t", []), dtype=float)
        self.frame_mode = np.asarray(fr["mode"], dtype=float) if "mode" in fr else None
        self._background: Any = None

    def update(self, i: int, last: bool) -> None:
        """Set the moving artists to record ``i``."""
        res, s = self.res, self.res.states[i]
        past = res.states[: i + 1 : self.stride]
        self.path.set_data(np.append(past[:, S_X], s[S_X]), np.append(past[:, S_Y], s[S_Y]))
        self.marker.set_xy(_robot_marker(s[S_X], s[S_Y], s[S_PSI], self.marker_size))
        self.side.update(float(self.travel[i]), float(s[S_RHO]),
                         0.5 * float(s[S_THL] + s[S_THR]))
        t = float(res.t[i])
        if self.camera is not None:
            self.camera.update(t)
        txt = f"t = {t:7.2f} s   rho = {s[S_RHO]:+.3f} rad   v = {s[S_V]:+.2f} m/s"
        if self.frame_mode is not None and len(self.frame_t):
            j = int(np.searchsorted(self.frame_t, t + 1e-9, side="right")) - 1
            m = self.frame_mode[max(j, 0)]
            if math.isfinite(m) and 0 <= int(m) < len(MODE_NAMES):
                txt += f"   mode {MODE_NAMES[int(m)]}"
        if last:
            txt += f"   [{res.status}]"
        self.text.set_text(txt)

    def render(self) -> np.ndarray:
        """The current frame as an (H, W, 3) uint8 array."""
        if not self.blit:
            self.canvas.draw()
        else:
            if self._background is None:
                self.canvas.draw()
                self._background = self.canvas.copy_from_bbox(self.fig.bbox)
            self.canvas.restore_region(self._background)
            self.ax.draw_artist(self.path)
            self.ax.draw_artist(self.marker)
            self.side.draw_artists()
            if self.camera is not None:
                self.camera.draw_artists()
            self.fig.draw_artist(self.text)
        return np.asarray(self.canvas.buffer_rgba())[..., :3].copy()


def _write_gif(frames: list[Any], path: Path, fps: float) -> None:
    with atomic_path(path) as tmp:
        frames[0].save(tmp, save_all=True, append_images=frames[1:],
                       duration=max(10, int(round(1000 / fps))), loop=0)


def animate_run(result: SimResult, path: str | Path, fps: float = 25, *,
                speed: float | None = None, max_frames: int = 1000, dpi: float = 80,
                figsize: tuple[float, float] | None = None, title: str | None = None,
                progress: Callable[[int, int], None] | None = None) -> Path:
    """Write an animation of a run (GIF, or MP4 when ffmpeg is available).

    Parameters
    ----------
    result : SimResult
        The run (any plant; the annulus scene is drawn when ``result.meta["task"]`` holds
        the task description written by :func:`wipservo.experiments.annulus.run_annulus`).
    path : str or Path
        Output file; the suffix chooses the format: ``.gif`` (Pillow, 256 colours per
        frame) or ``.mp4`` (matplotlib's ``FFMpegWriter``, H.264). The folder is created.
    fps : float
        Video frames per second.
    speed : float, optional
        Simulated seconds per second of video. ``None``: real time for runs up to
        ``AUTO_VIDEO_SECONDS`` (20 s), else the run is compressed into 20 s of video.
    max_frames : int
        Refuse to render more frames than this (raise ``speed`` or lower ``fps``).
    dpi : float
        Resolution; a frame is ``figsize * dpi`` pixels.
    figsize : (float, float), optional
        Figure size [in]; default (10, 4.4), or (14, 4.4) with the camera panel.
    title : str, optional
        Figure title (default: scenario and plant from ``result.meta``).
    progress : callable, optional
        Called as ``progress(done, total)`` after each rendered frame.

    Returns
    -------
    Path
        The written file. It has ``len(frame_times(t0, t_end, fps, speed))`` frames.

    Raises
    ------
    ValueError
        On an unknown suffix, an empty result, bad ``fps``/``speed`` or too many frames.
    MissingDependencyError
        For ``.mp4`` when neither imageio-ffmpeg nor a system ffmpeg is installed (an
        ``ImportError`` naming ``pip install 'wipservo[video]'``).
    """
    from PIL import Image

    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise InputError(f"path = {str(path)!r}: the suffix must be .gif or .mp4")
    if len(result.t) == 0:
        raise InputError("result: the run has no records to animate")
    exe = ffmpeg_exe() if suffix == ".mp4" else None
    if suffix == ".mp4" and exe is None:
        from .._optional import MissingDependencyError

        raise MissingDependencyError("imageio_ffmpeg", "MP4 output (or write a .gif, or put "
                                     "ffmpeg on the PATH)")
    duration = float(result.t[-1] - result.t[0])
    speed = _auto_speed(duration) if speed is None else float(speed)
    if not (speed > 0 and math.isfinite(speed)):
        raise InputError(f"speed = {speed!r}: must be a positive finite number")
    n = math.floor(duration * fps / speed + 1e-9) + 1  # before the frame times exist
    if n > max_frames:
        raise InputError(f"{n} frames at --fps {fps:g}, --speed {speed:g} exceed the cap "
                         f"max_frames = {max_frames}: raise --speed or lower --fps")
    idx = frame_indices(result.t, fps, speed)
    path.parent.mkdir(parents=True, exist_ok=True)
    if figsize is None:
        figsize = (14.0, 4.4) if _has_camera_frames(result) else (10.0, 4.4)
    last = len(idx) - 1
    if suffix == ".gif":
        rf = _RunFigure(result, figsize, dpi, title, blit=True)
        frames = []
        for k, i in enumerate(idx):
            rf.update(int(i), last=k == last)
            if progress is not None:
                progress(k + 1, len(idx))
            frames.append(Image.fromarray(rf.render(), "RGB").quantize(
                colors=256, method=Image.Quantize.FASTOCTREE))
        _write_gif(frames, path, fps)
        return path
    import matplotlib

    rf = _RunFigure(result, figsize, dpi, title, blit=False)
    with matplotlib.rc_context({"animation.ffmpeg_path": exe}):
        # the frame size must be even for yuv420p: round the canvas down to even pixels
        w, h = rf.fig.get_size_inches() * dpi
        rf.fig.set_size_inches((int(w) // 2 * 2) / dpi, (int(h) // 2 * 2) / dpi)
        writer = animation.FFMpegWriter(fps=fps, codec="h264",
                                        extra_args=["-pix_fmt", "yuv420p"])
        with atomic_path(path) as tmp, writer.saving(rf.fig, str(tmp), dpi):
            for k, i in enumerate(idx):
                rf.update(int(i), last=k == last)
                writer.grab_frame()
                if progress is not None:
                    progress(k + 1, len(idx))
    return path


def animate_from_npz(npz_path: str | Path, out_path: str | Path | None = None,
                     fps: float = 25, speed: float | None = None,
                     progress: Callable[[int, int], None] | None = None) -> Path:
    """Animate a run saved with :meth:`SimResult.save` (the ``wipservo animate`` command).

    Parameters
    ----------
    npz_path : str or Path
        A ``.npz`` written by :meth:`~wipservo.sim.SimResult.save`.
    out_path : str or Path, optional
        Output ``.gif`` or ``.mp4``; default: ``npz_path`` with the suffix ``.gif``.
    fps : float
        Video frames per second.
    speed : float, optional
        Simulated seconds per second of video (see :func:`animate_run`).
    progress : callable, optional
        ``progress(done, total)`` after each frame (see :func:`animate_run`).

    Returns
    -------
    Path
        The written animation.

    Raises
    ------
    FileNotFoundError
        When ``npz_path`` does not exist.
    ValueError, RuntimeError
        As :func:`animate_run`, and for a file that is not a saved run.
    """
    npz_path = Path(npz_path)
    if not npz_path.is_file():
        raise InputFileError(f"{npz_path}: no such file")
    try:
        result = SimResult.load(npz_path)
    except (KeyError, ValueError, OSError, EOFError, zipfile.BadZipFile):
        # no detail from numpy: its hints (allow_pickle) do not apply to a run file
        raise InputError(f"{npz_path}: not a wipservo run; wipservo runs are the .npz files "
                         "that wipservo run --out, wipservo reproduce and wipservo study "
                         "--out write (e.g. annulus_pfl.npz, balance_lqr.npz, "
                         "run_0003.npz)") from None
    out = npz_path.with_suffix(".gif") if out_path is None else Path(out_path)
    return animate_run(result, out, fps=fps, speed=speed, progress=progress)
