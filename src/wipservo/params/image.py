"""The rendered camera: image formation and detection settings (``[camera.image]``)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from ._validate import check_int, check_real, check_unknown_keys

__all__ = ["ImageParams", "CAMERA_MODELS", "DETECTORS"]

CAMERA_MODELS = ("points", "rendered", "mujoco")
DETECTORS = ("roi", "opencv")


@dataclass(frozen=True)
class ImageParams:
    """How the camera forms and reads its image (:mod:`wipservo.vision.render`).

    Parameters
    ----------
    model : {"points", "rendered", "mujoco"}
        ``"points"`` (default, the paper's model): the dot centres are projected and the
        Gaussian pixel noise of ``VisionNoise`` added; ``"rendered"``: an image is
        rendered and the dots detected on it (``pixel_std`` is then not used);
        ``"mujoco"``: MuJoCo's offscreen image of its plant at its full 3-D pose, detected
        by the OpenCV detector (needs ``plant.model = "mujoco"`` and EGL or OSMesa;
        interpreted only; tens of ms a frame: for single runs and figures, not studies;
        :mod:`wipservo.plants.mujoco_camera`).
    detector : {"roi", "opencv"}
        ``"roi"``: render and detect only regions around the predicted dots (compiles);
        ``"opencv"``: render the whole image and run the OpenCV reference detector
        (interpreted mode only).
    exposure : float
        Exposure time [s] (>= 0), centred on the frame time (motion blur).
    blur_samples : int
        Sub-instants of the exposure averaged for the motion blur (>= 1).
    supersample : int
        S: pixels on an outline are sampled on an S x S grid (area coverage, >= 1).
    k1, k2 : float
        Radial distortion (OpenCV model) of normalized coordinates.
    plate_flux : float
        Electrons per second a pixel collects from the white plate (> 0).
    background_level : float
        Background brightness relative to the plate (>= 0).
    read_noise : float
        Read noise [e-] (>= 0).
    gain : float
        Electrons per digital number (> 0).
    shot_noise : bool
        Photon shot noise on.
    threshold : float or None
        Detection threshold [DN]; ``None``: midway between the dot level and what
        surrounds the dots (the plate, or the background for ``"spheres"``), each as the
        sensor delivers it (at most 255 DN: a saturated plate). Both detectors use it.
    margin : float
        Pixels added around a dot's predicted outline for its region of interest.
    min_area : float
        Blobs with fewer pixels are rejected.
    centroid_std : float
        Centroid noise [px] the estimator assumes for this camera (the theta tracker's
        bearing noise, :class:`wipservo.sim.ThetaTracking`, unless it sets its own
        ``pixel_std``); ``wipservo characterize`` measures the detector's.
    """

    model: str = "points"
    detector: str = "roi"
    exposure: float = 0.004
    blur_samples: int = 4
    supersample: int = 4
    k1: float = 0.0
    k2: float = 0.0
    plate_flux: float = 2.0e6
    background_level: float = 0.7
    read_noise: float = 5.0
    gain: float = 40.0
    shot_noise: bool = True
    threshold: float | None = None
    margin: float = 3.0
    min_area: float = 3.0
    centroid_std: float = 0.05

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        o = "camera.image"
        if self.model not in CAMERA_MODELS:
            raise ValueError(f"{o}.model = {self.model!r}: allowed {', '.join(CAMERA_MODELS)}")
        if self.detector not in DETECTORS:
            raise ValueError(f"{o}.detector = {self.detector!r}: allowed "
                             f"{', '.join(DETECTORS)}")
        set_(self, "exposure", check_real(o, "exposure", self.exposure, low=0.0,
                                          low_inclusive=True, high=1.0))
        set_(self, "blur_samples", check_int(o, "blur_samples", self.blur_samples))
        set_(self, "supersample", check_int(o, "supersample", self.supersample))
        set_(self, "k1", check_real(o, "k1", self.k1, low=-1.0, high=1.0))
        set_(self, "k2", check_real(o, "k2", self.k2, low=-1.0, high=1.0))
        set_(self, "plate_flux", check_real(o, "plate_flux", self.plate_flux, low=0.0))
        set_(self, "background_level", check_real(o, "background_level",
                                                  self.background_level, low=0.0,
                                                  low_inclusive=True, high=10.0))
        set_(self, "read_noise", check_real(o, "read_noise", self.read_noise, low=0.0,
                                            low_inclusive=True))
        set_(self, "gain", check_real(o, "gain", self.gain, low=0.0))
        if not isinstance(self.shot_noise, bool):
            raise ValueError(f"{o}.shot_noise = {self.shot_noise!r}: expected true or false")
        if self.threshold is not None:
            set_(self, "threshold", check_real(o, "threshold", self.threshold, low=0.0,
                                               high=255.0))
        set_(self, "margin", check_real(o, "margin", self.margin, low=0.0,
                                        low_inclusive=True, high=100.0))
        set_(self, "min_area", check_real(o, "min_area", self.min_area, low=0.0,
                                          low_inclusive=True))
        set_(self, "centroid_std", check_real(o, "centroid_std", self.centroid_std, low=0.0,
                                              high=100.0))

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
