"""The camera hooks of the interpreted mode: detectors without a compiled form.

:class:`OpenCVCameraHook`: the whole rendered image, detected by OpenCV
(:func:`wipservo.vision.detect.detect_dots`). :class:`MuJoCoCameraHook`: MuJoCo's image
of its own plant (:class:`wipservo.plants.mujoco_camera.MuJoCoCamera`, beside the MuJoCo
plant). Each writes its labelled dots into the frame's ``X_FH``/``X_FN``/``X_FVIS``.

The OpenCV hook

It replaces the compiled ROI detector of :func:`wipservo.sim.imaging.render_detect_roi`
inside :func:`wipservo.sim.stages.measure_frame` when ``camera.image.detector =
"opencv"``: the image comes from the same renderer and sensor model
(:func:`wipservo.sim.imaging.render_frame`, drawing from the camera's generator stream),
labelled by the dots' predicted positions at the robot's state (as the ROI detector's
regions are, so a view from behind does not mirror the labels), and the undistorted
centroids go into ``X_FH``/``X_FN``/``X_FVIS`` for the
loop's unchanged correction, bearing and estimation.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import layout as lay

__all__ = ["OpenCVCameraHook", "MuJoCoCameraHook", "write_detection"]


def write_detection(X: np.ndarray, det: dict[str, Any]) -> None:
    """A full-image detection (:func:`wipservo.vision.detect.detect_dots`) into the
    frame's ``X_FH``/``X_FN``/``X_FVIS`` (an undetected dot: nan, visibility 0), as the
    ROI detector writes them."""
    for i in range(lay.N_DOTS):
        ok = bool(det["valid"][i])
        X[lay.X_FH + i] = det["h"][i] if ok else np.nan
        X[lay.X_FN + i] = det["n"][i] if ok else np.nan
        X[lay.X_FVIS + i] = 1.0 if ok else 0.0


class OpenCVCameraHook:
    """``camera_hook(P, I, X, t)`` of the interpreted tick (see the module docstring).

    Parameters
    ----------
    source : VisualServoSource
        Its camera, landmark and ``image`` options (distortion, threshold).
    """

    def __init__(self, source: Any) -> None:
        from ..vision.detect import _cv2

        _cv2()  # a clear error now when OpenCV is not installed
        self.camera = source.camera
        self.landmark = source.landmark
        self.image = source.image
        self._img = np.empty((int(self.camera.height_px), int(self.camera.width_px)))
        self.last: dict[str, Any] | None = None

    def __call__(self, P: np.ndarray, I: np.ndarray, X: np.ndarray, t: float) -> None:
        from ..vision.detect import detect_dots
        from ..vision.render import IM_THRESH
        from .imaging import predicted_dots, render_frame

        img = self._img
        render_frame(P, X, img, True)
        im = self.image
        det = detect_dots(np.clip(np.rint(img), 0, 255).astype(np.uint8), self.camera,
                          self.landmark, k1=getattr(im, "k1", 0.0), k2=getattr(im, "k2", 0.0),
                          threshold=float(P[lay.P_IMG + IM_THRESH]),  # as the ROI detector
                          predicted=predicted_dots(P, X),  # its correspondence too
                          min_area=getattr(im, "min_area", 3.0))
        self.last = det
        write_detection(X, det)


class MuJoCoCameraHook:
    """``camera_hook(P, I, X, t)``: MuJoCo's image of its plant at the frame
    (:class:`~wipservo.plants.mujoco_camera.MuJoCoCamera`), labelled by the loop's
    predicted dots.

    Raises
    ------
    ValueError
        When ``plant`` is not the MuJoCo plant, or no offscreen GL backend starts.
    """

    def __init__(self, source: Any, plant: Any) -> None:
        from ..plants.mujoco_camera import MuJoCoCamera

        self.camera = MuJoCoCamera(source, plant)

    def __getattr__(self, name: str) -> Any:  # frames, render_s, ms_per_frame, last, close
        if name == "camera":
            raise AttributeError(name)
        return getattr(self.camera, name)

    def __call__(self, P: np.ndarray, I: np.ndarray, X: np.ndarray, t: float) -> None:
        from .imaging import predicted_dots

        write_detection(X, self.camera.frame(X[lay.X_S:lay.X_S + 9], predicted_dots(P, X)))
