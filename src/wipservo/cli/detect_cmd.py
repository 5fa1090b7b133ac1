"""``wipservo detect``: the reference dot detector on an image file (issue 13 item 5).

Reads a PNG or JPEG (any file OpenCV decodes; colour images are converted to gray), runs
:func:`wipservo.vision.detect.detect_dots` and reports the five labelled centroids, the
(pitch-corrected) h and n features, the range from the landmark's known size and the
dots' vertical spread, the bearing of the centre dot and the two triangulation
candidates of theta_tilde (equations.md 5.2, 5.4).

Range: after the pitch correction the camera is level, so a dot column (top and bottom
dot, b apart vertically) at horizontal depth Z spans ``lambda b / Z`` pixels in n. The
centre lies midway between the two columns, so its depth is the mean of the columns'
depths (exact for a pinhole; with one column only, that column's depth). The camera's
horizontal distance to the centre is ``Z / cos(beta)`` and the range from the axle adds
the camera's forward offset ``mount_height * sin(pitch)``.

A detection counts only when the five blobs fit the landmark
(:func:`wipservo.vision.fit.landmark_fit`: filled discs of consistent size, sized as the
range their columns imply, the corners a convex quadrilateral with upright columns whose
diagonals meet at the centre dot; the tolerances are in that module's docstring). The
result's ``detection`` is ``"found"``, ``"partial"`` (three or four dots that fit: a
partial view) or ``"none"``, with the ``reason`` in one line.

Exit codes: 0 the landmark was found (all five dots, fitting the landmark), 1 it was not
(partial or none; the reason and what was found are reported), 2 bad input (unreadable
image, bad camera file, unwritable ``--out``; one line), 3 internal error.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Any

import click
import numpy as np

from ..errors import InputError, InputFileError
from ._errors import EXIT_CODES_EPILOG, EXIT_FAILURE_STATUS, handle_errors
from ._options import FOCAL_PX, PITCH, option, out_dir_option

__all__ = ["detect", "read_image", "camera_from_toml", "analyse", "draw_overlay",
           "MIN_DOTS"]

#: Labelled dots needed (the centre among them) to call the landmark found: all five,
#: fitting the landmark (:func:`wipservo.vision.fit.landmark_fit`).
MIN_DOTS = 5
_DETECTOR_KEYS = ("k1", "k2", "threshold", "min_area")
#: Overlay labels.
_SHORT = {"centre": "C", "top_plus": "T+", "top_minus": "T-", "bottom_minus": "B-",
          "bottom_plus": "B+"}


def _cv2() -> Any:
    from ..vision.detect import _cv2 as get

    return get()


def read_image(path: str | Path, what: str = "IMAGE", color: bool = False) -> np.ndarray:
    """An image file as an 8-bit gray (H, W) array (or BGR (H, W, 3) with ``color``).

    Read through ``cv2.imdecode`` on the file's bytes, so paths with any characters work.
    A missing file, a folder or a file OpenCV cannot decode raise one-line errors.
    """
    cv2 = _cv2()
    p = Path(path)
    if not p.exists():
        raise InputFileError(f"{what} {str(p)!r}: not found")
    if p.is_dir():
        raise InputError(f"{what} {str(p)!r}: is a folder; allowed: a PNG or JPEG file")
    from ._limits import check_image_size

    check_image_size(p, what)  # from the header, before decoding (a decompression bomb)
    try:
        data = np.fromfile(p, dtype=np.uint8)
    except OSError as exc:
        raise InputError(f"{what} {str(p)!r}: cannot read ({exc.strerror or exc})") from None
    img = None
    if data.size:
        try:
            img = cv2.imdecode(data, cv2.IMREAD_COLOR if color else cv2.IMREAD_GRAYSCALE)
        except cv2.error:
            img = None
    if img is None or img.size == 0:
        why = "empty file" if not data.size else "not an image OpenCV can decode"
        raise InputError(f"{what} {str(p)!r}: {why}; allowed: a PNG or JPEG image")
    return img


def camera_from_toml(path: str | Path, width: int, height: int,
                     focal_px: float | None = None) -> tuple[Any, Any, Any]:
    """(CameraParams, LandmarkParams, ImageParams) from a TOML file for a W x H image.

    ``[camera]`` (intrinsics; ``width_px``/``height_px``, when given, must equal the
    image's size, else they and ``cx``/``cy`` default to the image's size and centre),
    ``[landmark]`` (``size``, ``dot_radius``) and ``[camera.image]`` (``k1``, ``k2``,
    ``threshold``, ``min_area``, validated by :meth:`ImageParams.from_dict`). Other tables
    are ignored, so a scenario file serves too. ``focal_px`` overrides the file's.
    """
    from ..experiments.assemble import _angle_fields
    from ..experiments.scenarios import read_toml
    from ..experiments.schema import check_tables
    from ..params import CameraParams, ImageParams, LandmarkParams

    src = str(path)
    data = read_toml(Path(path), "--camera file")
    cam = data.get("camera", {})
    lm = data.get("landmark", {})
    for name, table in (("camera", cam), ("landmark", lm)):
        if not isinstance(table, dict):
            raise InputError(f"{src}: {name} = {table!r}: expected a table [{name}]")
    cam, lm = dict(cam), dict(lm)
    img_t = cam.pop("image", {})
    if not isinstance(img_t, dict):
        raise InputError(f"{src}: camera.image = {img_t!r}: expected a table [camera.image]")
    check_tables({"camera": cam, "landmark": lm}, source=src,
                 allowed_tables=("camera", "landmark"))
    for key, size in (("width_px", width), ("height_px", height)):
        if key in cam and int(cam[key]) != size:
            raise InputError(f"{src}: camera.{key} = {cam[key]!r} does not match the image "
                             f"({width} x {height} px); allowed: {size}, or leave width_px "
                             "and height_px out to take the image's size")
    cam["width_px"], cam["height_px"] = width, height
    if focal_px is not None:
        cam["focal_px"] = focal_px
    camera = CameraParams.from_dict(cam)
    landmark = LandmarkParams.from_dict(_angle_fields(lm, "landmark", ("facing",)))
    image = ImageParams.from_dict(img_t)
    return camera, landmark, image


def _f(x: Any) -> float | None:
    """A JSON number: ``None`` for nan/inf."""
    x = float(x)
    return x if math.isfinite(x) else None


def analyse(gray: np.ndarray, camera: Any, landmark: Any, image: Any,
            pitch: float = 0.0) -> dict[str, Any]:
    """Detect the landmark in ``gray`` and estimate range, bearing and theta candidates.

    Returns a JSON-able dict (``nan`` as ``None``); ``detection`` is ``"found"``,
    ``"partial"`` or ``"none"`` (:func:`wipservo.vision.fit.landmark_fit`), ``reason`` why
    it is not found, ``found`` true for ``"found"`` only (estimates only then). ``_det``
    holds the raw :func:`~wipservo.vision.detect.detect_dots` result (not JSON-able; removed by the
    command before printing).
    """
    from ..vision import (
        CENTRE,
        DOT_LABELS,
        MINUS_COLUMN,
        PLUS_COLUMN,
        bearing_point,
        estimate_theta_candidates,
        pitch_correct,
    )
    from ..vision.detect import detect_dots
    from ..vision.fit import landmark_fit

    lam, b = camera.focal_px, landmark.size
    det = detect_dots(gray, camera, landmark, k1=image.k1, k2=image.k2,
                      threshold=image.threshold, min_area=image.min_area)
    valid = np.asarray(det["valid"], dtype=bool)
    h, n = np.asarray(det["h"], dtype=float), np.asarray(det["n"], dtype=float)
    hc, nc = pitch_correct(h, n, float(pitch), lam, method="exact")
    cr = det["cols_rows"]
    dots = [{"label": DOT_LABELS[i], "valid": bool(valid[i]), "col": _f(cr[i, 0]),
             "row": _f(cr[i, 1]), "h": _f(h[i]), "n": _f(n[i]), "h_corrected": _f(hc[i]),
             "n_corrected": _f(nc[i])} for i in range(len(DOT_LABELS))]
    labelled = {(float(cr[i, 0]), float(cr[i, 1])): DOT_LABELS[i]
                for i in range(len(DOT_LABELS)) if valid[i]}
    blobs = []
    for bl in det["blobs"]:
        lab = labelled.get((bl.col, bl.row))
        status = lab if lab else ("cut by the image border" if bl.cut else "not in the layout")
        blobs.append({"col": bl.col, "row": bl.row, "area": int(bl.area),
                      "radius": bl.r_vert, "cut": bl.cut, "label": lab, "status": status})
    status, reason = landmark_fit(det, landmark)
    found = status == "found"
    off = camera.mount_height * math.sin(float(pitch))
    out: dict[str, Any] = {
        "found": found, "detection": status, "reason": reason,
        "n_valid": int(valid.sum()), "n_blobs": len(blobs),
        "pitch": float(pitch), "threshold": float(det["threshold"]),
        "dots": dots, "blobs": blobs,
        "features": {"h": [_f(v) for v in hc], "n": [_f(v) for v in nc],
                     "pitch_corrected": float(pitch) != 0.0},
        "bearing": None, "range": None, "depth": None, "range_columns": [],
        "theta": None,
    }
    if not found:  # no estimates from a partial or spurious match
        return {**out, "_det": det}
    beta_c = bearing_point(float(hc[CENTRE]), lam)
    out["bearing"] = beta_c
    depths, col_h = [], {}
    for name, (top, bottom) in (("plus", PLUS_COLUMN), ("minus", MINUS_COLUMN)):
        if valid[top] and valid[bottom] and nc[bottom] - nc[top] > 0.0:
            depths.append(lam * b / float(nc[bottom] - nc[top]))
            out["range_columns"].append(name)
        seen = [float(hc[k]) for k in (top, bottom) if valid[k]]
        if seen:
            col_h[name] = sum(seen) / len(seen)
    if depths:
        z = sum(depths) / len(depths)
        d = z / math.cos(beta_c)  # horizontal camera -> centre distance
        r = math.sqrt(d * d + 2.0 * off * d * math.cos(beta_c) + off * off)
        out["depth"], out["range"] = z, r
        if "plus" in col_h and "minus" in col_h:
            th1, res1, th2, res2, q = estimate_theta_candidates(
                beta_c, bearing_point(col_h["plus"], lam), bearing_point(col_h["minus"], lam),
                r, b, off)
            out["theta"] = {"candidates": [_f(th1), _f(th2)], "residuals": [_f(res1), _f(res2)],
                            "quality": _f(q)}
    return {**out, "_det": det}


def draw_overlay(bgr: np.ndarray, result: dict[str, Any], camera: Any) -> np.ndarray:
    """The image with the labelled dots circled in green (C centre, T+/T-/B-/B+ the
    corners), rejected blobs crossed in red (not those over 1 % of the image: the dark
    background around the plate is a component too, with its centroid anywhere) and the
    principal point as a blue cross (a new BGR array)."""
    cv2 = _cv2()
    img = bgr.copy()
    scale = max(1.0, max(img.shape[:2]) / 800.0)
    th = max(1, int(round(scale)))
    big = img.shape[0] * img.shape[1]
    for bl in result["blobs"]:
        c = (int(round(bl["col"] - 0.5)), int(round(bl["row"] - 0.5)))
        rad = int(round(min(30.0 * scale, max(4.0, 1.2 * bl["radius"]) + 3)))
        if bl["label"]:
            cv2.circle(img, c, rad, (0, 200, 0), th, cv2.LINE_AA)
            text = _SHORT[bl["label"]]
            (tw, _), _ = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, 0.45 * scale, th)
            x = c[0] - rad - 2 - tw if "minus" in bl["label"] else c[0] + rad + 2
            cv2.putText(img, text, (x, c[1] - rad), cv2.FONT_HERSHEY_SIMPLEX, 0.45 * scale,
                        (0, 160, 0), th, cv2.LINE_AA)
        elif bl["area"] <= 0.01 * big:  # not the background around the plate
            cv2.circle(img, c, rad, (0, 0, 230), th, cv2.LINE_AA)
            cv2.line(img, (c[0] - rad, c[1] - rad), (c[0] + rad, c[1] + rad), (0, 0, 230), th)
            cv2.line(img, (c[0] - rad, c[1] + rad), (c[0] + rad, c[1] - rad), (0, 0, 230), th)
    px, py = int(round(camera.cx - 0.5)), int(round(camera.cy - 0.5))
    arm = int(round(12 * scale))
    cv2.line(img, (px - arm, py), (px + arm, py), (230, 120, 0), th)
    cv2.line(img, (px, py - arm), (px, py + arm), (230, 120, 0), th)
    return img


def _write_png(path: Path, img: np.ndarray) -> None:
    from .._atomic import atomic_path

    ok, buf = _cv2().imencode(".png", img)
    if not ok:  # pragma: no cover
        raise RuntimeError(f"cv2.imencode could not encode {path.name}")
    with atomic_path(path) as tmp:
        tmp.write_bytes(buf.tobytes())


def _fmt(x: float | None, spec: str = "9.2f") -> str:
    return format(x, spec) if x is not None else "-".rjust(int(spec.split(".")[0]))


def _text(res: dict[str, Any]) -> str:
    lines = [f"{res['image']}: {res['width']} x {res['height']} px, focal "
             f"{res['camera']['focal_px']:g} px, threshold {res['threshold']:g} DN, "
             f"{_plural(res['n_blobs'], 'blob')}, {_plural(res['n_valid'], 'labelled dot')}"
             + (f", pitch {res['pitch']:+.4f} rad" if res["pitch"] else "")]
    lines.append(f"  {'dot':<13s} {'col':>9s} {'row':>9s} {'h':>9s} {'n':>9s}"
                 + (f" {'h_corr':>9s} {'n_corr':>9s}" if res["pitch"] else ""))
    for d in res["dots"]:
        row = (f"  {d['label']:<13s} {_fmt(d['col'])} {_fmt(d['row'])} {_fmt(d['h'])} "
               f"{_fmt(d['n'])}")
        if res["pitch"]:
            row += f" {_fmt(d['h_corrected'])} {_fmt(d['n_corrected'])}"
        lines.append(row + ("" if d["valid"] else "  (not found)"))
    if res["bearing"] is not None:
        lines.append(f"  bearing   {res['bearing']:+.5f} rad ({math.degrees(res['bearing']):+.2f}"
                     " deg)")
    if res["range"] is not None:
        lines.append(f"  range     {res['range']:.4f} m (depth {res['depth']:.4f} m, from "
                     f"the {' and '.join(res['range_columns'])} column"
                     f"{'s' if len(res['range_columns']) > 1 else ''})")
    if res["theta"] is not None:
        c = res["theta"]["candidates"]
        lines.append(f"  theta     candidates {_fmt(c[0], '+.4f')} / {_fmt(c[1], '+.4f')} "
                     f"rad (quality {_fmt(res['theta']['quality'], '.3f')})")
    return "\n".join(lines)


def _plural(k: int, word: str) -> str:
    return f"{k} {word}{'' if k == 1 else 's'}"


def _found_summary(res: dict[str, Any]) -> str:
    blobs = sorted(res["blobs"], key=lambda b: -b["area"])
    parts = [f"{b['area']} px at ({b['col']:.1f}, {b['row']:.1f})"
             + (" cut" if b["cut"] else "") for b in blobs[:6]]
    more = f"; {len(blobs) - 6} more" if len(blobs) > 6 else ""
    found = f" ({'; '.join(parts)}{more})" if blobs else ""
    return (f"no landmark found in {res['image']!r} ({res['detection']}): {res['reason']}; "
            f"{_plural(len(blobs), 'dark blob')}{found}, "
            f"{_plural(res['n_valid'], 'labelled dot')} (threshold {res['threshold']:g} DN)")


@click.command("detect", epilog=EXIT_CODES_EPILOG)
@click.argument("image_path", metavar="IMAGE", type=click.Path(dir_okay=False))
@click.option("--camera", "camera_file", type=click.Path(dir_okay=False),
              help="TOML with [camera] (intrinsics; width_px/height_px must match the image "
              "or be left out), [landmark] (size, dot_radius) and [camera.image] (k1, k2, "
              "threshold, min_area); a scenario file works.")
@click.option("--focal-px", type=FOCAL_PX,
              help="Focal length [px] (default: the --camera file's, else 600).")
@click.option("--pitch", type=PITCH, default=0.0, show_default=True,
              help="Camera pitch rho [rad] for the exact pitch correction.")
@option("--json")
@out_dir_option("overlay.png (detections drawn) and detect.json")
@handle_errors
def detect(image_path: str, camera_file: str | None, focal_px: float | None, pitch: float,
           as_json: bool, out_dir: str | None) -> None:
    """Find the five-dot landmark in an image (PNG, JPEG): labelled centroids, h and n
    features, range, bearing and the theta triangulation candidates.

    Exit code 1 when no landmark is found: all five dots must fit the landmark (sizes,
    range, square under perspective); a partial view or stray blobs say why in one line,
    and what was found (blobs) is reported.
    """
    from .._atomic import ensure_writable_dir, write_json
    from ..params import CameraParams, ImageParams, LandmarkParams

    if out_dir is not None:
        ensure_writable_dir(out_dir, "--out")
    gray = read_image(image_path)
    H, W = gray.shape[:2]
    if camera_file is not None:
        camera, landmark, image = camera_from_toml(camera_file, W, H, focal_px)
    else:
        camera = CameraParams(focal_px=focal_px if focal_px is not None else
                              CameraParams().focal_px, width_px=W, height_px=H)
        landmark, image = LandmarkParams(), ImageParams()
    res = analyse(gray, camera, landmark, image, pitch)
    res.pop("_det")
    res = {"image": str(image_path), "width": W, "height": H, "camera": camera.to_dict(),
           "landmark": {"size": landmark.size, "dot_radius": landmark.dot_radius},
           "detector": {k: getattr(image, k) for k in _DETECTOR_KEYS}, **res}
    if landmark.form == "spheres":
        # one image cannot tell the front of five balls from their back
        res["note"] = ("landmark.form = 'spheres': five balls look the same from behind "
                       "(mirrored); the labels and theta candidates assume the front view")
    if out_dir is not None:
        out = Path(out_dir)
        _write_png(out / "overlay.png", draw_overlay(read_image(image_path, color=True),
                                                     res, camera))
        write_json(out / "detect.json", res)
    click.echo(json.dumps(res, indent=2) if as_json else _text(res))
    if "note" in res and not as_json:
        click.echo(f"  note: {res['note']}")
    if out_dir is not None and not as_json:
        click.echo(f"  files in {out_dir}/: overlay.png, detect.json")
    sys.stdout.flush()
    if not res["found"]:
        click.echo(f"wipservo: {_found_summary(res)}", err=True)
        sys.exit(EXIT_FAILURE_STATUS)
