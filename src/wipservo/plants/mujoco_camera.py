"""The MuJoCo camera: MuJoCo's offscreen image of its own plant, beside that plant.

With ``camera.image.model = "mujoco"`` and the MuJoCo plant
(:class:`wipservo.plants.mujoco.MuJoCoPlant`), each frame is MuJoCo's render of the
landmark plate (or balls) from the body camera at the plant's current full 3-D pose
(roll included: the free joint's ``qpos``, not the analytic state), detected by the
OpenCV reference detector (:func:`wipservo.vision.detect.detect_dots`). The closed loop
takes the labelled centroids through its camera hook
(:class:`wipservo.sim.camera_hooks.MuJoCoCameraHook`) for its unchanged correction,
bearing and estimation; this module knows nothing of the loop's layout.

The image is flat-shaded (headlight only; no sensor noise, blur or distortion: those are
``camera.image.model = "rendered"``'s). Rendering is offscreen GL (EGL, or OSMesa where
EGL is missing) at tens of milliseconds a frame: for single runs and figures, not
studies. Interpreted mode only.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from ..errors import InputError

__all__ = ["MuJoCoCamera"]


class MuJoCoCamera:
    """Render and detect one frame from the plant's pose (see the module docstring).

    Parameters
    ----------
    source : VisualServoSource
        Its camera, landmark and ``image`` options (threshold, min_area).
    plant : MuJoCoPlant
        The plant whose pose is rendered.

    Raises
    ------
    ValueError
        When ``plant`` is not the MuJoCo plant, or no offscreen GL backend starts (one
        line each).

    Attributes
    ----------
    frames : int
        Frames rendered.
    render_s, detect_s : float
        Total wall time spent rendering and detecting [s].
    last : dict or None
        The last frame's detection (:func:`~wipservo.vision.detect.detect_dots`).
    """

    def __init__(self, source: Any, plant: Any) -> None:
        if getattr(plant, "name", "") != "mujoco":
            raise InputError(
                "camera.image.model = 'mujoco': the images are MuJoCo's render of its own "
                f"plant, and this run's plant is {type(plant).__name__}; allowed: "
                "plant.model = 'mujoco', or camera.image.model = 'rendered' | 'points'")
        from ..vision.detect import _cv2
        from .mujoco import GLUnavailableError, MuJoCoPlant, gl_backend

        _cv2()  # a clear error now when OpenCV is not installed
        cam = source.camera
        if abs(cam.cx - cam.width_px / 2) > 1e-9 or abs(cam.cy - cam.height_px / 2) > 1e-9:
            raise InputError(f"camera.cx, cy = {cam.cx:g}, {cam.cy:g}: camera.image.model = "
                             "'mujoco' needs the principal point at the image centre; "
                             f"allowed {cam.width_px / 2:g}, {cam.height_px / 2:g}")
        self.plant = plant
        self.camera = cam
        self.landmark = source.landmark
        self.image = source.image
        try:
            gl_backend()
            # a copy of the plant with the landmark and the body camera, posed from the
            # plant's qpos each frame (the plant itself is left as it was built)
            self.view = MuJoCoPlant(plant.params, ground=plant.ground,
                                    wheel_width=plant.wheel_width, landmark=source.landmark,
                                    camera=cam)
            mj = self.view.mujoco
            try:
                self.renderer = mj.Renderer(self.view.model, int(cam.height_px),
                                            int(cam.width_px))
            except Exception as exc:  # noqa: BLE001 - GL start-up fails in many ways
                raise GLUnavailableError(f"offscreen rendering failed to start ({exc}); "
                                         "allowed: MUJOCO_GL=egl or osmesa with its "
                                         "library") from None
        except GLUnavailableError as exc:
            raise InputError(f"camera.image.model = 'mujoco': {exc}") from None
        self.frames = 0
        self.render_s = 0.0
        self.detect_s = 0.0
        self.last: dict[str, Any] | None = None

    def close(self) -> None:
        """Free the GL context."""
        r, self.renderer = getattr(self, "renderer", None), None
        if r is not None:
            r.close()

    def __del__(self) -> None:  # pragma: no cover - GC timing
        try:
            self.close()
        except Exception:  # noqa: BLE001
            pass

    @property
    def ms_per_frame(self) -> float:
        """Mean render + detect wall time per frame [ms] (nan before the first)."""
        if self.frames == 0:
            return float("nan")
        return 1e3 * (self.render_s + self.detect_s) / self.frames

    def _pose_view(self, s: np.ndarray) -> None:
        pl, v = self.plant, self.view
        if pl._need_init or not np.array_equal(s, pl._last):
            # the plant has not stepped from this state yet (the frame at t = 0): it
            # will start MuJoCo from s, so the view does the same
            v._init_from(s)
        else:
            v.data.qpos[:] = pl.data.qpos
            v.data.qvel[:] = pl.data.qvel

    def frame(self, state: np.ndarray, predicted: np.ndarray) -> dict[str, Any]:
        """The detection (:func:`~wipservo.vision.detect.detect_dots`) of the frame seen
        from the plant at ``state`` (9 entries, :data:`wipservo.dynamics.state.
        STATE_NAMES`), its dots labelled by their ``predicted`` image positions."""
        from ..vision.detect import detect_dots
        from .mujoco import render_gray

        t0 = time.perf_counter()
        self._pose_view(np.array(state, dtype=float))
        img = render_gray(self.view, self.camera, self.renderer)
        t1 = time.perf_counter()
        im = self.image
        u8 = np.clip(np.rint(255.0 * img), 0, 255).astype(np.uint8)
        thr = getattr(im, "threshold", None)
        if thr is None:
            # half the level of the darkest large region (the floor, under the horizon):
            # the black dots cover far under 5 % of the frame; Otsu's threshold would split
            # floor from sky and merge the lower dots into the floor
            thr = 0.5 * float(np.percentile(u8, 5.0))
        det = detect_dots(u8, self.camera, self.landmark, threshold=thr,
                          min_area=getattr(im, "min_area", 3.0),
                          predicted=predicted)  # the loop's correspondence
        self.render_s += t1 - t0
        self.detect_s += time.perf_counter() - t1
        self.frames += 1
        self.last = det
        return det
