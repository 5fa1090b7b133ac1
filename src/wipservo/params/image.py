"""The rendered camera: image formation and detection settings (``[camera.image]``)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from ._validate import check_unknown_keys
from .declare import param, validate

__all__ = ["ImageParams", "CAMERA_MODELS", "DETECTORS"]

CAMERA_MODELS = ("points", "rendered", "mujoco")
DETECTORS = ("roi", "opencv")


@dataclass(frozen=True)
class ImageParams:
    """How the camera forms and reads its image (:mod:`wipservo.vision.render`).

    ``model = "points"`` (default, the paper's model): the dot centres are projected and
    the Gaussian pixel noise of ``VisionNoise`` added; ``"rendered"``: an image is
    rendered and the dots detected on it (``pixel_std`` is then not used); ``"mujoco"``:
    MuJoCo's offscreen image of its plant at its full 3-D pose, detected by the OpenCV
    detector (needs ``plant.model = "mujoco"`` and EGL or OSMesa; interpreted only; tens
    of ms a frame: for single runs and figures, not studies;
    :mod:`wipservo.plants.mujoco_camera`). ``detector = "roi"``
    renders and detects only regions around the predicted dots (compiles); ``"opencv"``
    renders the whole image and runs the OpenCV reference detector (interpreted only).
    The ``[camera.image]`` table, declared once below.
    """

    model: str = param("points", "image model: points, rendered or mujoco",
                       choices=CAMERA_MODELS)
    detector: str = param("roi", "detector: roi (compiles) or opencv (interpreted only)",
                          choices=DETECTORS)
    exposure: float = param(0.004, "exposure time, centred on the frame time (motion "
                            "blur)", "s", low=0.0, high=1.0, perturb=True)
    blur_samples: int = param(4, "sub-instants of the exposure averaged for the motion "
                              "blur", "", low=1, high=64, perturb=True)
    supersample: int = param(4, "S: outline pixels are sampled on an S x S grid (area "
                             "coverage)", "", low=1, high=32, perturb=True)
    k1: float = param(0.0, "radial distortion k1 (OpenCV model) of normalized "
                      "coordinates", "", low=-1.0, high=1.0, low_open=True, perturb=True)
    k2: float = param(0.0, "radial distortion k2", "", low=-1.0, high=1.0, low_open=True,
                      perturb=True)
    plate_flux: float = param(2.0e6, "electrons per second a pixel collects from the "
                              "white plate", "e-/s", low=0.0, high=1e12, low_open=True,
                              perturb=True)
    background_level: float = param(0.7, "background brightness relative to the plate",
                                    "", low=0.0, high=10.0, perturb=True)
    read_noise: float = param(5.0, "read noise", "e-", low=0.0, high=1e6, perturb=True)
    gain: float = param(40.0, "electrons per digital number", "e-/DN", low=0.0, high=1e6,
                        low_open=True, perturb=True)
    shot_noise: bool = param(True, "photon shot noise on", perturb=True)
    threshold: float | None = param(None, "detection threshold (unset: midway between the "
                                    "dot level and what surrounds the dots, as the sensor "
                                    "delivers them)", "DN", kind="real", low=0.0,
                                    high=255.0, low_open=True, optional=True, perturb=True)
    margin: float = param(3.0, "pixels added around a dot's predicted outline for its "
                          "region of interest", "px", low=0.0, high=100.0, perturb=True)
    min_area: float = param(3.0, "blobs with fewer pixels are rejected", "px", low=0.0,
                            high=1e6, perturb=True)
    centroid_std: float = param(0.05, "centroid noise the estimator assumes for this "
                                "camera (the theta tracker's bearing noise)", "px",
                                low=0.0, high=100.0, low_open=True, perturb=True)

    def __post_init__(self) -> None:
        validate(self, "camera.image")

    @property
    def rendered(self) -> bool:
        """True for an image camera (``"rendered"`` or ``"mujoco"``)."""
        return self.model in ("rendered", "mujoco")

    def plate_e(self) -> float:
        """Mean electrons of a plate pixel over the exposure (1 ms if the exposure is 0)."""
        return self.plate_flux * (self.exposure if self.exposure > 0.0 else 1e-3)

    def replace(self, **changes: Any) -> ImageParams:
        """A validated copy with some fields changed."""
        check_unknown_keys("camera.image", changes, set(_FIELDS))
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """The fields as a plain dict (``threshold`` omitted when ``None``)."""
        d = {f: getattr(self, f) for f in _FIELDS}
        if d["threshold"] is None:
            del d["threshold"]
        return d

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ImageParams:
        """Build from a dict; unknown keys raise ``ValueError`` naming them."""
        check_unknown_keys("camera.image", data, set(_FIELDS))
        return cls(**data)


_FIELDS = tuple(f.name for f in dataclasses.fields(ImageParams))
