"""``wipservo detect``: the detector on image files (issue 13 item 5)."""

from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pytest
from click.testing import CliRunner

from wipservo.cli.main import cli
from wipservo.params import CameraParams, LandmarkParams, WIPParams
from wipservo.sim.view import render_view
from wipservo.vision import landmark_points, pitch_correct, project_points, true_polar_pose
from wipservo.vision.detect import detect_dots

ROBOT = WIPParams.segway_rmp200()
CAMERA = CameraParams.for_robot(ROBOT)
LANDMARK = LandmarkParams(position_xy=(0.0, 0.0), facing=-math.pi / 2)  # render_view's


def invoke(*args: str):
    return CliRunner().invoke(cli, list(args), catch_exceptions=False)


def _state(d: float = 3.0, theta_err: float = 0.4, beta: float = -0.05, rho: float = 0.0
           ) -> np.ndarray:
    """A state d m from the landmark at theta_tilde, bearing beta, pitch rho, at rest."""
    th = LANDMARK.facing + theta_err
    x, y = d * math.cos(th), d * math.sin(th)
    return np.array([x, y, th + math.pi - beta, rho, 0.0, 0.0, 0.0, 0.0, 0.0])


def _truth(s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    proj = project_points(landmark_points(LANDMARK, CAMERA, ROBOT), s, CAMERA, ROBOT)
    return np.asarray(proj.h, float).ravel(), np.asarray(proj.n, float).ravel()


@pytest.fixture(scope="module")
def view():
    s = _state()
    return s, render_view(s, seed=3)


def _run_json(path, *extra: str):
    res = invoke("detect", str(path), "--json", *extra)
    return res, json.loads(res.stdout)


def test_png_matches_detect_dots_and_projection(view, tmp_path):
    s, img = view
    path = tmp_path / "vue #1 é.png"   # odd characters: read through cv2.imdecode
    assert cv2.imencode(".png", img)[1].tofile(str(path)) is None
    res, out = _run_json(path)
    assert res.exit_code == 0, res.output
    assert out["found"] and out["n_valid"] == 5 and (out["width"], out["height"]) == (800, 600)
    ref = detect_dots(img, CAMERA, LANDMARK)
    h = np.array([d["h"] for d in out["dots"]])
    n = np.array([d["n"] for d in out["dots"]])
    np.testing.assert_allclose(h, ref["h"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(n, ref["n"], rtol=0, atol=1e-9)
    np.testing.assert_allclose([[d["col"], d["row"]] for d in out["dots"]], ref["cols_rows"],
                               rtol=0, atol=1e-9)
    ht, nt = _truth(s)
    np.testing.assert_allclose(h, ht, atol=1.0)
    np.testing.assert_allclose(n, nt, atol=1.0)
    assert out["features"]["h"] == pytest.approx(list(h), abs=1e-9)
    r, th, beta = (float(np.squeeze(v)) for v in true_polar_pose(s[0], s[1], s[2], LANDMARK))
    assert out["range"] == pytest.approx(r, rel=0.01)
    assert out["bearing"] == pytest.approx(beta, abs=2e-3)
    cands = out["theta"]["candidates"]
    assert min(abs(c - th) for c in cands if c is not None) < 0.03
    assert out["range_columns"] == ["plus", "minus"]


def test_table_output(view, tmp_path):
    path = tmp_path / "v.png"
    cv2.imwrite(str(path), view[1])
    res = invoke("detect", str(path))
    assert res.exit_code == 0
    for word in ("centre", "bottom_plus", "range", "bearing", "theta"):
        assert word in res.output


def test_pitched_view_with_pitch_correction(tmp_path):
    rho = 0.15
    s = _state(d=2.5, theta_err=-0.5, beta=0.1, rho=rho)
    img = render_view(s, seed=5)
    path = tmp_path / "pitched.png"
    cv2.imwrite(str(path), img)
    res, out = _run_json(path, "--pitch", str(rho))
    assert res.exit_code == 0 and out["found"] and out["pitch"] == rho
    ht, nt = _truth(s)
    h = np.array([d["h"] for d in out["dots"]])
    n = np.array([d["n"] for d in out["dots"]])
    np.testing.assert_allclose(h, ht, atol=1.0)
    np.testing.assert_allclose(n, nt, atol=1.0)
    hc, nc = pitch_correct(h, n, rho, CAMERA.focal_px)
    np.testing.assert_allclose(out["features"]["h"], hc, atol=1e-9)
    np.testing.assert_allclose(out["features"]["n"], nc, atol=1e-9)
    assert out["features"]["pitch_corrected"]
    r, th, beta = (float(np.squeeze(v)) for v in true_polar_pose(s[0], s[1], s[2], LANDMARK))
    assert out["range"] == pytest.approx(r, rel=0.01)
    assert min(abs(c - th) for c in out["theta"]["candidates"] if c is not None) < 0.05
    # without the correction the range from the raw spread is off
    _, raw = _run_json(path)
    assert abs(raw["range"] - r) > abs(out["range"] - r)


@pytest.mark.parametrize("kind", ["blank", "noise"])
def test_no_landmark_exit_1(kind, tmp_path):
    rng = np.random.default_rng(0)
    img = (np.full((120, 160), 200, np.uint8) if kind == "blank"
           else rng.integers(0, 256, (120, 160), dtype=np.uint8))
    path = tmp_path / f"{kind}.png"
    cv2.imwrite(str(path), img)
    res = invoke("detect", str(path), "--json")
    assert res.exit_code == 1
    out = json.loads(res.stdout)
    assert not out["found"] and out["range"] is None and out["theta"] is None
    assert "no landmark found" in res.stderr and "blob" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


def test_bad_images_exit_2(tmp_path):
    text = tmp_path / "text.png"
    text.write_text("not an image\n")
    missing = tmp_path / "missing.png"
    for path, needle in ((text, "not an image"), (missing, "not found")):
        res = invoke("detect", str(path))
        assert res.exit_code == 2
        assert needle in res.output and str(path.name) in res.output
        assert len(res.output.strip().splitlines()) == 1


def test_out_writes_overlay_and_json(view, tmp_path):
    path = tmp_path / "v.png"
    cv2.imwrite(str(path), view[1])
    res = invoke("detect", str(path), "--out", str(tmp_path / "o"))
    assert res.exit_code == 0
    over = cv2.imread(str(tmp_path / "o" / "overlay.png"), cv2.IMREAD_COLOR)
    assert over.shape == (600, 800, 3)
    b, g, r = (over[..., k].astype(int) for k in range(3))
    assert np.count_nonzero((g - r > 80) & (g - b > 80)) > 50      # green circles
    assert np.count_nonzero(b - r > 80) > 10                        # principal point cross
    saved = json.loads((tmp_path / "o" / "detect.json").read_text())
    assert saved["found"] and len(saved["dots"]) == 5


def test_jpeg_within_looser_bound(view, tmp_path):
    s, img = view
    path = tmp_path / "v.jpg"
    cv2.imwrite(str(path), img, [cv2.IMWRITE_JPEG_QUALITY, 90])
    res, out = _run_json(path)
    assert res.exit_code == 0 and out["found"]
    ht, nt = _truth(s)
    np.testing.assert_allclose([d["h"] for d in out["dots"]], ht, atol=2.0)
    np.testing.assert_allclose([d["n"] for d in out["dots"]], nt, atol=2.0)


def test_colour_image_is_converted(view, tmp_path):
    path = tmp_path / "colour.png"
    cv2.imwrite(str(path), cv2.cvtColor(view[1], cv2.COLOR_GRAY2BGR))
    res, out = _run_json(path)
    assert res.exit_code == 0 and out["n_valid"] == 5


def test_camera_file(view, tmp_path):
    path = tmp_path / "v.png"
    cv2.imwrite(str(path), view[1])
    cam = tmp_path / "cam.toml"
    cam.write_text("[camera]\nfocal_px = 600.0\n\n[landmark]\nsize = 0.3\ndot_radius = 0.02\n"
                   "\n[camera.image]\nthreshold = 120.0\nmin_area = 4\n")
    res, out = _run_json(path, "--camera", str(cam))
    assert res.exit_code == 0 and out["found"]
    assert out["threshold"] == 120.0 and out["detector"]["min_area"] == 4
    assert (out["camera"]["cx"], out["camera"]["cy"]) == (400.0, 300.0)
    # the focal length scales the range
    res2, out2 = _run_json(path, "--focal-px", "1200")
    assert out2["range"] == pytest.approx(2 * out["range"], rel=0.02)
    bad = {"[camera]\nwidth_px = 640\n": "width_px = 640",
           "[camera]\nfocal_px = -1.0\n": "focal_px",
           "[camera.image]\nthreshold = 300.0\n": "threshold",
           "[camera.image]\nbogus = 1\n": "bogus",
           "[landmark]\ndot_radius = 0.0\n": "dot_radius"}
    for text, needle in bad.items():
        cam.write_text(text)
        res = invoke("detect", str(path), "--camera", str(cam))
        assert res.exit_code == 2, text
        assert needle in res.output and len(res.output.strip().splitlines()) == 1
