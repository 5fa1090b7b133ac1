"""How far the rendered camera's dot centroids are from the pinhole projections.

The point camera model (``VisionNoise.pixel_std``) adds independent Gaussian noise to the
true projections of the dot centres. The rendered camera (:mod:`wipservo.vision.render`)
forms an image instead and detects the dots on it; this module measures the error of
those detections against the true pinhole projection of each dot centre at the frame
time (:func:`wipservo.vision._kernels.project_point`), per image axis (h right, n down),
over many seeded sensor-noise draws and small pose jitters, as a function of

* the range (the landmark straight ahead, fronto-parallel up to the jitter),
* the pitch rate (motion blur over the exposure, at a fixed range), and
* the exposure time (at a fixed pitch rate; by default at constant image brightness, the
  plate flux scaled so the plate collects the same electrons; with
  ``constant_brightness=False`` at the fixed flux, where long exposures saturate).

Each cell is summarised per axis and detector (:func:`summarize`): bias (mean), spread
(std, the equivalent Gaussian ``pixel_std`` of that axis), RMS, 95th percentile of
|error|, detection rate, and normality indicators (skewness, excess kurtosis, the
Shapiro-Wilk p-value; ``gaussian`` when p > 0.01). The bias includes the perspective
bias: a disk on a plane tilted to the image plane images as an ellipse whose centroid is
not the projection of the disk centre; the column ``perspective_*`` gives that offset
alone (the ellipse centre from the conic through the projected outline, no rendering),
``bias_* - perspective_*`` is what the pixels, the blur and the detector add. A
fronto-parallel disk images as a circle about the projected centre (no perspective
bias).

The detectors are the OpenCV reference (:func:`wipservo.vision.detect.detect_dots`) and
the loop's compiled ROI detector (:func:`wipservo.sim.imaging.roi_detect_image`) on the
same images, both with the ROI detector's threshold (midway between the plate and dot
levels). For speed each image is rendered on a sensor cropped to the landmark (the same
intrinsics, the principal point moved with the crop): its pixels are those of the full
frame's window, the detections the same (nothing else in the frame is dark).

Everything is seeded: cell ``k`` draws its jitters and camera seeds from
``numpy.random.default_rng([seed, k])``.
"""

from __future__ import annotations

import csv
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError

#: Images per cell at most (the arrays are allocated per cell).
MAX_SAMPLES = 10**5

__all__ = ["CharacterizeConfig", "CellErrors", "CharacterizeResult", "cell_errors",
           "summarize", "characterize", "perspective_offset", "SWEEPS", "TABLE_COLUMNS"]

#: The sweeps, in table order.
SWEEPS = ("range", "pitch_rate", "exposure", "exposure_fixed_flux")
DETECTORS = ("opencv", "roi")
#: A detection this far [px] from its dot's true image is a wrong label (:func:`summarize`).
OUTLIER_PX = 3.0
#: Columns of ``characterize.csv`` (one row per cell, detector and axis).
TABLE_COLUMNS = (
    "sweep", "range_m", "rho_dot", "exposure_s", "plate_flux", "detector", "axis",
    "n_dots", "detection_rate", "mislabel_rate", "bias", "std", "rms", "p95_abs", "max_abs",
    "robust_std", "skew", "excess_kurtosis", "shapiro_p", "gaussian", "perspective",
    "bias_minus_perspective", "pixel_std_equiv", "dot_radius_px", "smear_px", "plate_dn",
)


@dataclass(frozen=True)
class CharacterizeConfig:
    """What :func:`characterize` measures.

    Parameters
    ----------
    ranges : sequence of float
        Ranges [m] of the range sweep (pitch rate 0, the image's exposure).
    rates : sequence of float
        Pitch rates rho_dot [rad/s] of the blur sweep, at ``fixed_range``.
    exposures : sequence of float
        Exposure times [s] of the exposure sweeps, at ``fixed_range`` and ``fixed_rate``.
    fixed_range : float
        Range [m] of the pitch-rate and exposure sweeps.
    fixed_rate : float
        Pitch rate [rad/s] of the exposure sweeps.
    samples : int
        Images per cell (each gives up to five dots).
    seed : int
        Seed of the jitters and the camera noise.
    jitter : tuple of float
        Uniform half-widths of the pose jitter: lateral [m], range [m], yaw [rad],
        pitch [rad].
    fixed_flux : bool
        Also run the exposure sweep at the image's fixed plate flux (sweep
        ``exposure_fixed_flux``).
    image : ImageParams or None
        The rendered camera (default ``ImageParams(model="rendered")``).
    """

    ranges: tuple[float, ...] = (1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 4.5, 5.0)
    rates: tuple[float, ...] = (0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0)
    exposures: tuple[float, ...] = (0.0, 0.002, 0.004, 0.008, 0.012, 0.016, 0.020)
    fixed_range: float = 3.0
    fixed_rate: float = 1.0
    samples: int = 40
    seed: int = 0
    jitter: tuple[float, float, float, float] = (0.03, 0.03, 0.01, 0.01)
    fixed_flux: bool = True
    image: Any = None

    def __post_init__(self) -> None:
        from ..params import ImageParams

        set_ = object.__setattr__
        if isinstance(self.samples, bool) or not isinstance(self.samples, (int, np.integer)) \
                or self.samples < 2:
            raise InputError(f"samples = {self.samples!r}: expected an integer >= 2")
        if self.samples > MAX_SAMPLES:
            raise InputError(f"samples = {self.samples!r}: more than the cap of "
                             f"{MAX_SAMPLES} images per cell")
        set_(self, "samples", int(self.samples))
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or \
                not 0 <= int(self.seed) < 2 ** 64:
            raise InputError(f"seed = {self.seed!r}: expected an integer in [0, 2^64)")
        for name, low in (("ranges", 0.3), ("rates", 0.0), ("exposures", 0.0)):
            vals = tuple(float(v) for v in getattr(self, name))
            if not all(math.isfinite(v) and v >= low for v in vals):
                raise InputError(f"{name} = {vals!r}: expected finite values >= {low}")
            set_(self, name, vals)
        if not (math.isfinite(self.fixed_range) and self.fixed_range >= 0.3):
            raise InputError(f"fixed_range = {self.fixed_range!r}: expected >= 0.3 m")
        if len(self.jitter) != 4 or not all(math.isfinite(j) and j >= 0 for j in self.jitter):
            raise InputError(f"jitter = {self.jitter!r}: expected four values >= 0")
        image = self.image if self.image is not None else ImageParams(model="rendered")
        if image.model != "rendered":  # the package's renderer is what is measured
            image = image.replace(model="rendered")
        set_(self, "image", image)

    def cells(self) -> list[dict[str, Any]]:
        """The cells in table order: sweep, range, pitch rate, ImageParams."""
        im = self.image
        out = [{"sweep": "range", "range_m": r, "rho_dot": 0.0, "image": im}
               for r in self.ranges]
        out += [{"sweep": "pitch_rate", "range_m": self.fixed_range, "rho_dot": w,
                 "image": im} for w in self.rates]
        plate = im.plate_e()
        for e in self.exposures:
            flux = plate / (e if e > 0.0 else 1e-3)
            out.append({"sweep": "exposure", "range_m": self.fixed_range,
                        "rho_dot": self.fixed_rate,
                        "image": im.replace(exposure=e, plate_flux=flux)})
        if self.fixed_flux:
            out += [{"sweep": "exposure_fixed_flux", "range_m": self.fixed_range,
                     "rho_dot": self.fixed_rate, "image": im.replace(exposure=e)}
                    for e in self.exposures]
        return out

    def to_dict(self) -> dict[str, Any]:
        """Plain values (the image as its dict)."""
        d = asdict(self)
        d["image"] = self.image.to_dict()
        d["jitter"] = list(self.jitter)
        return d


@dataclass
class CellErrors:
    """The raw measurements of one cell (``samples`` images x 5 dots).

    ``truth`` (S, 5, 2) true (h, n); ``det[name]`` (S, 5, 2) detected (h, n), nan where
    not detected; ``persp`` (S, 5, 2) the perspective offset (ellipse centre minus
    projected centre).
    """

    info: dict[str, Any]
    truth: np.ndarray
    det: dict[str, np.ndarray]
    persp: np.ndarray

    def errors(self, detector: str = "opencv") -> np.ndarray:
        """Detected minus true (S, 5, 2), nan where not detected."""
        return self.det[detector] - self.truth


@dataclass
class CharacterizeResult:
    """Table rows (:data:`TABLE_COLUMNS`), the raw cells, the config and the wall time."""

    rows: list[dict[str, Any]]
    cells: list[CellErrors]
    config: CharacterizeConfig
    wall_time_s: float
    files: dict[str, str] = field(default_factory=dict)

    def to_dataframe(self) -> Any:
        """The rows as a :class:`pandas.DataFrame`."""
        from .._optional import require

        pd = require("pandas", "CharacterizeResult.to_dataframe")
        return pd.DataFrame(self.rows, columns=list(TABLE_COLUMNS))

    def to_dict(self) -> dict[str, Any]:
        """``characterize.json``: config, wall time, the rows, the headline numbers."""
        return {"config": self.config.to_dict(), "wall_time_s": self.wall_time_s,
                "headline": headline(self.rows, self.config), "rows": self.rows,
                "files": dict(self.files)}

    def write(self, out_dir: str | Path, figures: bool = True) -> dict[str, str]:
        """Write ``characterize.csv``, ``characterize.json`` and (``figures``) the PNGs
        into ``out_dir`` (created), each atomically; returns the file names."""
        from .._atomic import atomic_path, ensure_writable_dir, write_json

        d = ensure_writable_dir(out_dir, "out_dir")
        with atomic_path(d / "characterize.csv") as tmp, open(tmp, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(TABLE_COLUMNS))
            w.writeheader()
            for r in self.rows:
                w.writerow({k: _csv_value(r[k]) for k in TABLE_COLUMNS})
        self.files["csv"] = "characterize.csv"
        if figures:
            from ..viz.camera_plots import plot_centroid_errors, plot_error_distribution

            plot_centroid_errors(self, d / "characterize.png")
            self.files["figure"] = "characterize.png"
            plot_error_distribution(self, d / "characterize_hist.png", outlier_px=OUTLIER_PX)
            self.files["histogram"] = "characterize_hist.png"
        self.files["json"] = "characterize.json"
        write_json(d / "characterize.json", _json_clean(self.to_dict()))
        return dict(self.files)

    def text(self) -> str:
        """A compact table of the measured numbers, one line per cell: the OpenCV
        reference detector's statistics, or the ROI detector's (``from`` = roi) where the
        reference finds under half the dots (both agree where both detect)."""
        lines = [f"centroid error of the rendered camera [px], detected minus true projection "
                 f"({self.config.samples} images x 5 dots per cell; std = equivalent "
                 "pixel_std per axis)",
                 f"{'sweep':<19s} {'range':>5s} {'rho_dot':>7s} {'exp_ms':>6s} {'smear':>5s} "
                 f"{'det_cv':>6s} {'det_roi':>7s} {'from':>4s} {'bias_h':>7s} {'bias_n':>7s} "
                 f"{'std_h':>6s} {'std_n':>6s} {'p95_h':>6s} {'p95_n':>6s} {'kurt_h':>6s} "
                 f"{'kurt_n':>6s} {'gauss':>5s}"]
        by: dict[tuple, dict[str, dict[str, Any]]] = {}
        for r in self.rows:
            key = (r["sweep"], r["range_m"], r["rho_dot"], r["exposure_s"])
            by.setdefault(key, {})[f"{r['detector']}_{r['axis']}"] = r
        for (sw, rng, rd, ex), c in by.items():
            cv, roi = c.get("opencv_h"), c.get("roi_h")
            src = "cv" if cv is not None and cv["detection_rate"] >= 0.5 else "roi"
            if src == "roi" and roi is None:
                src = "cv"
            det = "opencv" if src == "cv" else "roi"
            h, n = c[f"{det}_h"], c[f"{det}_n"]
            g = "yes" if (h["gaussian"] and n["gaussian"]) else "no"
            lines.append(
                f"{sw:<19s} {rng:5.2f} {rd:7.2f} {1e3 * ex:6.1f} {h['smear_px']:5.1f} "
                f"{_f(cv['detection_rate'] if cv else None, 6, 2)} "
                f"{_f(roi['detection_rate'] if roi else None, 7, 2)} {src:>4s} "
                f"{_f(h['bias'])} {_f(n['bias'])} {_f(h['std'], 6)} {_f(n['std'], 6)} "
                f"{_f(h['p95_abs'], 6)} {_f(n['p95_abs'], 6)} "
                f"{_f(h['excess_kurtosis'], 6, 2)} {_f(n['excess_kurtosis'], 6, 2)} {g:>5s}")
        return "\n".join(lines)


def _f(v: float, w: int = 7, p: int = 3) -> str:
    return f"{v:{w}.{p}f}" if v is not None and math.isfinite(v) else f"{'-':>{w}s}"


def _csv_value(v: Any) -> Any:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return ""
    return v


def _json_clean(obj: Any) -> Any:
    """nan/inf -> None (strict JSON)."""
    if isinstance(obj, dict):
        return {k: _json_clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_clean(v) for v in obj]
    if isinstance(obj, (float, np.floating)):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


# --------------------------------------------------------------------------- geometry
def perspective_offset(centre: Sequence[float], radius: float, facing: float,
                       state: Sequence[float], axle_height: float, mount_height: float,
                       focal_px: float, n_outline: int = 16) -> tuple[float, float]:
    """The perspective bias of one disk: image-ellipse centre minus projected centre [px].

    The disk (``centre`` world point, ``radius``, in the vertical plane whose normal
    points along ``facing``) projects to a conic; it is fitted exactly through
    ``n_outline`` projected outline points and its centre compared with the projection
    of the disk centre (:func:`~wipservo.vision._kernels.project_point`). Zero for a
    plane parallel to the image plane.
    """
    from ..vision._kernels import project_point

    c = np.asarray(centre, dtype=float)
    t = np.array([-math.sin(facing), math.cos(facing), 0.0])
    z = np.array([0.0, 0.0, 1.0])
    x, y, psi, rho = (float(v) for v in state[:4])
    hn = np.empty((n_outline, 2))
    for k in range(n_outline):
        a = 2.0 * math.pi * k / n_outline
        p = c + radius * (math.cos(a) * t + math.sin(a) * z)
        h, n, _ = project_point(p[0], p[1], p[2], x, y, psi, rho, axle_height, mount_height,
                                focal_px)
        hn[k] = h, n
    h0, n0, _ = project_point(c[0], c[1], c[2], x, y, psi, rho, axle_height, mount_height,
                              focal_px)
    # conic a u^2 + b uv + c v^2 + d u + e v = 1 in coordinates about the projected centre
    u, v = hn[:, 0] - h0, hn[:, 1] - n0
    s = max(float(np.max(np.abs(u))), float(np.max(np.abs(v))), 1e-12)
    u, v = u / s, v / s
    A = np.column_stack([u * u, u * v, v * v, u, v])
    a, b, cc, d, e = np.linalg.lstsq(A, np.ones_like(u), rcond=None)[0]
    cu, cv = np.linalg.solve([[2 * a, b], [b, 2 * cc]], [-d, -e])
    return float(cu * s), float(cv * s)


# --------------------------------------------------------------------------- one cell
def _crop_camera(camera: Any, truth: np.ndarray, landmark: Any, image: Any, range_m: float,
                 rho_dot: float, jitter: Sequence[float]) -> Any:
    """A sensor cropped to the dots' nominal projections ``truth`` (5, 2) and the principal
    point, with room for the jitter, the dot outlines and the blur (same focal length)."""
    lam = camera.focal_px
    z = max(range_m - jitter[1], 0.2)
    ang = max(jitter[2], jitter[3]) + 0.5 * abs(rho_dot) * image.exposure
    pad = (lam * (1.5 * landmark.dot_radius + jitter[0]) / z
           + lam * math.tan(ang) * (1.0 + float(np.max(np.abs(truth))) / lam) ** 2
           + image.margin + 8.0)
    h_lo = min(0.0, float(np.min(truth[:, 0]))) - pad
    h_hi = max(0.0, float(np.max(truth[:, 0]))) + pad
    n_lo = min(0.0, float(np.min(truth[:, 1]))) - pad
    n_hi = max(0.0, float(np.max(truth[:, 1]))) + pad
    # within the full sensor
    h_lo, h_hi = max(h_lo, -camera.cx), min(h_hi, camera.width_px - camera.cx)
    n_lo, n_hi = max(n_lo, -camera.cy), min(n_hi, camera.height_px - camera.cy)
    c0, c1 = int(math.floor(camera.cx + h_lo)), int(math.ceil(camera.cx + h_hi))
    r0, r1 = int(math.floor(camera.cy + n_lo)), int(math.ceil(camera.cy + n_hi))
    return camera.replace(width_px=c1 - c0, height_px=r1 - r0, cx=camera.cx - c0,
                          cy=camera.cy - r0)


def cell_errors(range_m: float, rho_dot: float = 0.0, *, image: Any = None,
                samples: int = 40, seed: int | Sequence[int] = 0,
                jitter: Sequence[float] = (0.03, 0.03, 0.01, 0.01), pitch: float = 0.0,
                noise: bool = True, detectors: Sequence[str] = DETECTORS,
                robot: Any = None, camera: Any = None, landmark: Any = None,
                crop: bool = True, perspective: bool = True) -> CellErrors:
    """Render ``samples`` images of the landmark and detect its dots on each.

    Parameters
    ----------
    range_m : float
        Distance of the camera's axle point from the landmark plane [m]; the robot on
        the landmark normal, looking at it.
    rho_dot : float
        Pitch rate [rad/s] (motion blur over ``image.exposure``; v = omega = 0).
    image : ImageParams, optional
        Default ``ImageParams(model="rendered")``.
    samples : int
        Images (each with its own jitter and camera seed).
    seed : int or sequence of int
        Seed of ``numpy.random.default_rng`` for the jitters and the camera seeds.
    jitter : sequence of 4 float
        Uniform half-widths: lateral [m], range [m], yaw [rad], pitch [rad].
    pitch : float
        Nominal pitch rho [rad] (0: the landmark plane parallel to the image plane).
    noise : bool
        With the sensor (8-bit images) or the noiseless mean level (float DN).
    detectors : sequence of {"opencv", "roi"}
    robot, camera, landmark : optional
        Defaults: ``WIPParams.segway_rmp200()``, ``CameraParams.for_robot(robot)``, the
        landmark at the origin facing -y.
    crop : bool
        Render on a sensor cropped to the landmark (faster, same pixels).
    perspective : bool
        Compute the perspective offset of each dot (:func:`perspective_offset`).
    """
    from ..sim import _jit
    from ..sim import layout as lay
    from ..sim.episode import init_state
    from ..sim.view import pack_view
    from ..vision import render as rd
    from ..vision._kernels import project_point

    for d in detectors:
        if d not in DETECTORS:
            raise InputError(f"detector {d!r}: allowed {', '.join(DETECTORS)}")
    if "opencv" in detectors:
        from ..vision.detect import detect_dots
    robot, camera, landmark, image, P, I = pack_view(robot, camera, landmark, image)
    pts = P[lay.P_PTS:lay.P_PTS + 15].reshape(5, 3).copy()
    ah, mh, lam = robot.wheel_radius, camera.mount_height, camera.focal_px
    lx, ly = landmark.position_xy
    nx, ny = math.cos(landmark.facing), math.sin(landmark.facing)

    def pose(jl: float, jr: float, jy: float, jp: float) -> np.ndarray:
        # on the normal at range + jr, shifted jl along the plate, looking back at it
        r = range_m + jr
        return np.array([lx + r * nx - jl * ny, ly + r * ny + jl * nx,
                         landmark.facing + math.pi + jy, pitch + jp, 0.0, 0.0, rho_dot,
                         0.0, 0.0])

    def project(state: np.ndarray) -> np.ndarray:
        return np.array([project_point(*pts[i], *state[:4], ah, mh, lam)[:2]
                         for i in range(5)])

    nominal = project(pose(0.0, 0.0, 0.0, 0.0))
    if not np.all(np.isfinite(nominal)):
        raise InputError(f"range {range_m} m, pitch {pitch} rad: a dot is behind the camera")
    cam = camera
    if crop:
        cam = _crop_camera(camera, nominal, landmark, image, range_m, rho_dot, jitter)
        *_, P, I = pack_view(robot, cam, landmark, image)
    G = P[lay.P_IMG:lay.P_IMG + rd.N_IMG]
    rng = np.random.default_rng(seed)
    img = np.zeros((cam.height_px, cam.width_px))
    truth = np.full((samples, 5, 2), np.nan)
    det = {d: np.full((samples, 5, 2), np.nan) for d in detectors}
    persp = np.full((samples, 5, 2), np.nan)
    out = np.zeros((5, 3))
    for k in range(samples):
        jl, jr, jy, jp = (rng.uniform(-1.0, 1.0, 4) * np.asarray(jitter, dtype=float))
        cam_seed = int(rng.integers(0, 2 ** 63))
        state = pose(jl, jr, jy, jp)
        truth[k] = project(state)
        for i in range(5):
            if perspective:
                persp[k, i] = perspective_offset(pts[i], landmark.dot_radius,
                                                 landmark.facing, state, ah, mh, lam)
        X = init_state(P, I, state, cam_seed)
        _jit.render_frame_kernel(P, X, img, bool(noise))
        if "roi" in det:
            _jit.roi_detect_image_kernel(P, X, img, out)
            ok = out[:, 2] == 0
            det["roi"][k, ok] = out[ok, :2]
        if "opencv" in det:
            dd = detect_dots(img, cam, landmark, image.k1, image.k2,
                             threshold=float(G[rd.IM_THRESH]), min_area=image.min_area)
            v = dd["valid"]
            det["opencv"][k, v, 0] = dd["h"][v]
            det["opencv"][k, v, 1] = dd["n"][v]
    plate_dn = min(float(G[rd.IM_PLATE_E] / G[rd.IM_GAIN]), 255.0)
    info = {"range_m": float(range_m), "rho_dot": float(rho_dot),
            "exposure_s": float(image.exposure), "plate_flux": float(image.plate_flux),
            "dot_radius_px": lam * landmark.dot_radius / range_m,
            "smear_px": lam * abs(rho_dot) * image.exposure, "plate_dn": plate_dn,
            "threshold_dn": float(G[rd.IM_THRESH]), "crop_px": int(cam.width_px)}
    return CellErrors(info, truth, det, persp)


# --------------------------------------------------------------------------- summary
def _stats(e: np.ndarray) -> dict[str, Any]:
    from scipy import stats

    e = e[np.isfinite(e)]
    n = int(e.size)
    if n < 3:
        nan = math.nan
        return {"n_dots": n, "bias": nan, "std": nan, "rms": nan, "p95_abs": nan,
                "max_abs": nan, "robust_std": nan, "skew": nan, "excess_kurtosis": nan,
                "shapiro_p": nan, "gaussian": False}
    std = float(np.std(e, ddof=1))
    mad = float(np.median(np.abs(e - np.median(e))))
    if std > 0.0:
        skew = float(stats.skew(e))
        kurt = float(stats.kurtosis(e, fisher=True))
        p = float(stats.shapiro(e[:5000]).pvalue)
    else:
        skew = kurt = p = math.nan
    return {"n_dots": n, "bias": float(np.mean(e)), "std": std,
            "rms": float(np.sqrt(np.mean(e * e))),
            "p95_abs": float(np.percentile(np.abs(e), 95.0)),
            "max_abs": float(np.max(np.abs(e))), "robust_std": 1.482602218505602 * mad,
            "skew": skew, "excess_kurtosis": kurt, "shapiro_p": p,
            "gaussian": bool(p > 0.01) if math.isfinite(p) else False}


def summarize(cell: CellErrors, sweep: str = "", outlier_px: float = OUTLIER_PX
              ) -> list[dict[str, Any]]:
    """Rows (:data:`TABLE_COLUMNS`) of one cell: per detector, per axis h and n.

    A detection farther than ``outlier_px`` from its dot's true image (either axis) is a
    wrong label (another dot, or a merged or split blob), not a centroid error: it
    counts in ``mislabel_rate``, not in ``detection_rate`` nor in the statistics.

    ``pixel_std_equiv`` is the isotropic sigma of the point model with the same mean
    per-axis variance, sqrt((std_h^2 + std_n^2) / 2); the per-axis ``std`` is the
    axis's own equivalent sigma. ``perspective`` is the mean perspective offset of the
    detected dots.
    """
    rows = []
    info = cell.info
    for d, hn in cell.det.items():
        e = hn - cell.truth
        found = np.isfinite(e[..., 0])
        wrong = found & np.any(np.abs(np.nan_to_num(e)) > outlier_px, axis=-1)
        found &= ~wrong
        e[~found] = np.nan
        rate = float(found.mean())
        per_axis = []
        for a, axis in enumerate("hn"):
            st = _stats(e[..., a].reshape(-1))
            pa = cell.persp[..., a][found]
            persp = float(np.mean(pa)) if pa.size and np.all(np.isfinite(pa)) else math.nan
            row = {"sweep": sweep, "range_m": info["range_m"], "rho_dot": info["rho_dot"],
                   "exposure_s": info["exposure_s"], "plate_flux": info["plate_flux"],
                   "detector": d, "axis": axis, "detection_rate": rate,
                   "mislabel_rate": float(wrong.mean()), **st,
                   "perspective": persp, "bias_minus_perspective": st["bias"] - persp,
                   "dot_radius_px": info["dot_radius_px"], "smear_px": info["smear_px"],
                   "plate_dn": info["plate_dn"]}
            per_axis.append(row)
        eq = math.sqrt(0.5 * (per_axis[0]["std"] ** 2 + per_axis[1]["std"] ** 2))
        for row in per_axis:
            row["pixel_std_equiv"] = eq
            rows.append({k: row.get(k) for k in TABLE_COLUMNS})
    return rows


def characterize(config: CharacterizeConfig | None = None, *,
                 progress: Callable[[int, int, str], None] | None = None,
                 **kwargs: Any) -> CharacterizeResult:
    """Measure every cell of ``config`` (or ``CharacterizeConfig(**kwargs)``).

    ``progress(done, total, label)`` is called after each cell.
    """
    cfg = config if config is not None else CharacterizeConfig(**kwargs)
    t0 = time.perf_counter()
    cells = cfg.cells()
    rows: list[dict[str, Any]] = []
    raw = []
    for k, c in enumerate(cells):
        ce = cell_errors(c["range_m"], c["rho_dot"], image=c["image"], samples=cfg.samples,
                         seed=[int(cfg.seed), k], jitter=cfg.jitter)
        ce.info["sweep"] = c["sweep"]
        raw.append(ce)
        rows += summarize(ce, c["sweep"])
        if progress is not None:
            progress(k + 1, len(cells), c["sweep"])
    return CharacterizeResult(rows, raw, cfg, time.perf_counter() - t0)


def _row(rows: list[dict[str, Any]], sweep: str, axis: str, detector: str = "opencv",
         **match: float) -> dict[str, Any] | None:
    for r in rows:
        if r["sweep"] == sweep and r["axis"] == axis and r["detector"] == detector and all(
                abs(r[k] - v) < 1e-9 for k, v in match.items()):
            return r
    return None


def headline(rows: list[dict[str, Any]], cfg: CharacterizeConfig) -> dict[str, Any]:
    """The numbers the README quotes (OpenCV detector): per sweep the extremes of the
    equivalent sigma and the bias; and the largest bias difference between the two
    detectors over the cells where both find (nearly) every dot."""
    out: dict[str, Any] = {}
    for sweep in SWEEPS:
        sel = [r for r in rows if r["sweep"] == sweep and r["detector"] == "opencv"]
        if not sel:
            continue
        eq = [r["pixel_std_equiv"] for r in sel if math.isfinite(r["pixel_std_equiv"])]
        out[sweep] = {
            "pixel_std_equiv_max": max(eq) if eq else None,
            "pixel_std_equiv_min": min(eq) if eq else None,
            "abs_bias_max": max((abs(r["bias"]) for r in sel if math.isfinite(r["bias"])),
                                default=None),
            "detection_rate_min": min(r["detection_rate"] for r in sel),
            "gaussian_cells": sum(1 for r in sel if r["gaussian"]),
            "axis_cells": len(sel)}
    agree = []
    for r in rows:
        if r["detector"] == "roi":
            o = _row(rows, r["sweep"], r["axis"], "opencv", range_m=r["range_m"],
                     rho_dot=r["rho_dot"], exposure_s=r["exposure_s"])
            if o is not None and min(o["detection_rate"], r["detection_rate"]) >= 0.99 and \
                    math.isfinite(o["bias"]) and math.isfinite(r["bias"]):
                agree.append(abs(o["bias"] - r["bias"]))
    out["roi_vs_opencv_bias_diff_max"] = max(agree) if agree else None
    return out
