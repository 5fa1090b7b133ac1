"""The centroid-error characterization of the rendered camera, against references that do
not come from its own code: closed-form perspective offsets, an independent Monte Carlo of
the read noise with a plain numpy centroid, the physics of range and symmetric blur, and
the CLI's files and exit codes."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

pytest.importorskip("cv2")
pytest.importorskip("scipy")

from wipservo.experiments.characterize import (  # noqa: E402
    CharacterizeConfig,
    cell_errors,
    perspective_offset,
    summarize,
)
from wipservo.params import CameraParams, ImageParams, LandmarkParams, WIPParams  # noqa: E402
from wipservo.vision._kernels import project_point  # noqa: E402

ROBOT = WIPParams.segway_rmp200()
CAM = CameraParams.for_robot(ROBOT)
LM = LandmarkParams(position_xy=(0.0, 0.0), facing=-math.pi / 2)
QUIET = ImageParams(model="rendered", exposure=0.0, shot_noise=False, read_noise=0.0)


def centre_world() -> np.ndarray:
    return np.array([0.0, 0.0, ROBOT.wheel_radius + CAM.mount_height])


def test_fronto_parallel_noiseless_bias_is_zero_up_to_pixel_sampling():
    """A disk on a plane parallel to the image plane images as a circle about the projected
    centre: no perspective offset, and averaged over sub-pixel positions (lateral and
    range jitter only, the plane stays parallel) the centroid is unbiased."""
    c = cell_errors(2.0, image=QUIET, samples=40, seed=11, noise=False,
                    jitter=(0.03, 0.03, 0.0, 0.0), detectors=("roi", "opencv"))
    assert np.all(np.abs(c.persp) < 1e-9)
    for d in ("roi", "opencv"):
        e = c.errors(d)
        assert np.all(np.isfinite(e))
        bias = e.reshape(-1, 2).mean(axis=0)
        assert np.all(np.abs(bias) < 0.01), bias
        # the single-image error is pixel sampling, a few hundredths of a pixel
        assert np.max(np.abs(e)) < 0.1


def _midpoint_offset(dist: float, rho: float) -> float:
    """Closed form: the image of the centre disk is symmetric about h = 0, so the ellipse
    centre is the midpoint of the images of the disk's top and bottom points."""
    c = centre_world()
    state = (0.0, -dist, math.pi / 2, rho)
    top = project_point(*(c + [0, 0, LM.dot_radius]), *state, ROBOT.wheel_radius,
                        CAM.mount_height, CAM.focal_px)[1]
    bot = project_point(*(c - [0, 0, LM.dot_radius]), *state, ROBOT.wheel_radius,
                        CAM.mount_height, CAM.focal_px)[1]
    mid = project_point(*c, *state, ROBOT.wheel_radius, CAM.mount_height, CAM.focal_px)[1]
    return 0.5 * (top + bot) - mid


@pytest.mark.parametrize("rho", [-0.3, 0.15])
def test_pitched_view_bias_is_the_closed_form_perspective_offset(rho):
    """Pitched, the landmark plane is tilted to the image plane: the centre dot's
    detected n is off the projected centre by the ellipse-centre offset (closed form),
    with its sign; h stays unbiased (mirror symmetry)."""
    ref = _midpoint_offset(1.0, rho)
    assert abs(ref) > 0.02  # a measurable effect at 1 m
    off = perspective_offset(centre_world(), LM.dot_radius, LM.facing,
                             (0.0, -1.0, math.pi / 2, rho), ROBOT.wheel_radius,
                             CAM.mount_height, CAM.focal_px)
    assert off[1] == pytest.approx(ref, abs=1e-6)
    assert abs(off[0]) < 1e-9
    c = cell_errors(1.0, image=QUIET, samples=40, seed=5, noise=False, pitch=rho,
                    jitter=(0.02, 0.02, 0.003, 0.003), detectors=("roi",))
    e = c.errors("roi")[:, 0]  # the centre dot
    assert np.all(np.isfinite(e))
    assert np.mean(e[:, 1]) == pytest.approx(ref, abs=0.01)
    assert np.sign(np.mean(e[:, 1])) == np.sign(ref)
    assert abs(np.mean(e[:, 0])) < 0.01
    rows = summarize(c)
    n_row = [r for r in rows if r["axis"] == "n"][0]
    assert abs(n_row["bias_minus_perspective"]) < 0.01


def test_spread_grows_with_range():
    """Fewer pixels per dot at range: the centroid spread grows (here ~3x from 1 to 5 m),
    the detection stays complete."""
    im = ImageParams(model="rendered")
    near = summarize(cell_errors(1.0, image=im, samples=30, seed=1, detectors=("roi",)))
    far = summarize(cell_errors(5.0, image=im, samples=30, seed=1, detectors=("roi",)))
    for a in (0, 1):
        assert far[a]["std"] > 1.8 * near[a]["std"]
        assert near[a]["detection_rate"] == far[a]["detection_rate"] == 1.0


def test_symmetric_blur_gives_little_bias():
    """The exposure is centred on the frame time: the pitch smear is symmetric about the
    true projection to first order (the second-order term of tan is ~1e-3 px here), so
    the n bias stays near zero while the smear is longer than the dot."""
    im = ImageParams(model="rendered", exposure=0.004)
    c = cell_errors(3.0, 2.0, image=im, samples=30, seed=2, detectors=("roi",))
    assert c.info["smear_px"] == pytest.approx(4.8)
    rows = summarize(c)
    assert rows[1]["detection_rate"] == 1.0
    assert abs(rows[1]["bias"]) < 0.02
    assert abs(rows[0]["bias"]) < 0.03


def _numpy_centroid(img: np.ndarray, u: float, v: float, rad: float, thr: float
                    ) -> tuple[float, float]:
    """Intensity-weighted centroid (weights thr - I) of the pixels under ``thr`` within
    ``rad`` of continuous image point (u, v)."""
    i0, j0 = int(v - rad), int(u - rad)
    win = img[i0:i0 + int(2 * rad) + 1, j0:j0 + int(2 * rad) + 1]
    rows, cols = np.mgrid[0:win.shape[0], 0:win.shape[1]]
    w = np.clip(thr - win, 0.0, None)
    return (float((w * (cols + 0.5)).sum() / w.sum() + j0),
            float((w * (rows + 0.5)).sum() / w.sum() + i0))


def test_read_noise_sigma_matches_an_independent_monte_carlo():
    """Pure read noise (no shot noise, one fixed pose): the within-dot spread of the
    centroids equals that of a numpy Monte Carlo (the noiseless full frame + Gaussian read
    noise, 8-bit rounding, a plain weighted centroid) within the sampling tolerance."""
    from wipservo.sim.view import render_view

    read_e, gain = 400.0, 40.0  # 10 DN
    im = ImageParams(model="rendered", exposure=0.004, shot_noise=False, read_noise=read_e,
                     gain=gain)
    n = 60
    c = cell_errors(2.0, image=im, samples=n, seed=9, jitter=(0, 0, 0, 0), detectors=("roi",),
                    perspective=False)
    e = c.errors("roi")
    assert np.all(np.isfinite(e))
    ours = np.sqrt(np.mean(np.var(e, axis=0, ddof=1), axis=0))  # per axis
    state = (0.0, -2.0, math.pi / 2, 0, 0, 0, 0, 0, 0)
    mean = render_view(state, image=im, noise=False)  # full frame, no crop
    thr = 0.5 * (1.0 + LM.dot_reflectance) * im.plate_e() / gain
    rng = np.random.default_rng(123)
    truth = c.truth[0]
    mc = np.empty((n, 5, 2))
    for k in range(n):
        img = np.clip(np.floor(mean + rng.normal(0.0, read_e / gain, mean.shape) + 0.5), 0, 255)
        for i in range(5):
            u, v = truth[i, 0] + CAM.cx, truth[i, 1] + CAM.cy
            cu, cv = _numpy_centroid(img, u, v, 0.02 * CAM.focal_px / 2.0 + 4, thr)
            mc[k, i] = cu - CAM.cx - truth[i, 0], cv - CAM.cy - truth[i, 1]
    ref = np.sqrt(np.mean(np.var(mc, axis=0, ddof=1), axis=0))
    assert np.all(ref > 0.01)  # the noise dominates here
    # 5 x 59 degrees of freedom: the std of a std estimate ~ 1/sqrt(2 * 295) ~ 4 %
    np.testing.assert_allclose(ours, ref, rtol=0.15)
    # and the fixed per-dot offsets of the two agree (same pixels, same centroid)
    np.testing.assert_allclose(e.mean(axis=0), mc.mean(axis=0), atol=0.015)


def test_cropped_sensor_has_the_full_frames_pixels():
    """The speed-up: rendering on the sensor cropped to the landmark gives the full
    frame's pixels in that window."""
    from wipservo.experiments.characterize import _crop_camera
    from wipservo.sim.view import render_view

    state = np.array([0.02, -2.5, math.pi / 2 + 0.004, -0.05, 0, 0, 1.0, 0, 0])
    im = ImageParams(model="rendered")
    full = render_view(state, image=im, noise=False)
    nominal = np.array([project_point(*p, *state[:4], ROBOT.wheel_radius, CAM.mount_height,
                                      CAM.focal_px)[:2] for p in _points()])
    crop = _crop_camera(CAM, nominal, LM, im, 2.5, 1.0, (0.03, 0.03, 0.01, 0.01))
    assert crop.width_px < CAM.width_px / 2
    small = render_view(state, image=im, camera=crop, noise=False)
    r0, c0 = int(round(CAM.cy - crop.cy)), int(round(CAM.cx - crop.cx))
    np.testing.assert_allclose(small, full[r0:r0 + crop.height_px, c0:c0 + crop.width_px],
                               rtol=0, atol=1e-9)


def _points() -> np.ndarray:
    from wipservo.vision.landmark import landmark_points

    return np.asarray(landmark_points(LM, CAM, ROBOT), dtype=float).reshape(5, 3)


def test_config_rejects_bad_values():
    with pytest.raises(ValueError, match="samples"):
        CharacterizeConfig(samples=1)
    with pytest.raises(ValueError, match="ranges"):
        CharacterizeConfig(ranges=(0.0,))
    with pytest.raises(ValueError, match="seed"):
        CharacterizeConfig(seed=-1)


def test_cli_quick_writes_its_files(tmp_path):
    from click.testing import CliRunner

    from wipservo.cli.main import cli

    out = tmp_path / "ch"
    res = CliRunner().invoke(cli, ["characterize", "--quick", "--out", str(out),
                                   "--samples", "4", "--no-progress"])
    assert res.exit_code == 0, res.output
    for f in ("characterize.csv", "characterize.json", "characterize.png",
              "characterize_hist.png"):
        assert (out / f).stat().st_size > 0
    data = json.loads((out / "characterize.json").read_text())
    assert data["config"]["samples"] == 4
    rows = data["rows"]
    assert {r["sweep"] for r in rows} == {"range", "pitch_rate", "exposure",
                                          "exposure_fixed_flux"}
    assert "bias_h" in res.output and "range" in res.output
    # the two detectors agree where both find the dots (same images)
    for r in rows:
        if r["detector"] == "roi" and r["bias"] is not None:
            o = [q for q in rows if q["detector"] == "opencv" and q["axis"] == r["axis"]
                 and q["sweep"] == r["sweep"] and q["range_m"] == r["range_m"]
                 and q["exposure_s"] == r["exposure_s"] and q["rho_dot"] == r["rho_dot"]][0]
            if o["detection_rate"] == r["detection_rate"] == 1.0:
                assert abs(o["bias"] - r["bias"]) < 0.02
    csv_head = (out / "characterize.csv").read_text().splitlines()[0]
    assert csv_head.startswith("sweep,range_m,rho_dot")


@pytest.mark.parametrize("args", [["--samples", "1"], ["--samples", "x"], ["--seed", "-3"]])
def test_cli_bad_input_exits_2(tmp_path, args):
    from click.testing import CliRunner

    from wipservo.cli.main import cli

    res = CliRunner().invoke(cli, ["characterize", "--quick", "--out", str(tmp_path), *args])
    assert res.exit_code == 2, res.output
    assert "Traceback" not in res.output


def test_cli_unwritable_out_exits_2(tmp_path):
    from click.testing import CliRunner

    from wipservo.cli.main import cli

    f = tmp_path / "a_file"
    f.write_text("x")
    res = CliRunner().invoke(cli, ["characterize", "--quick", "--out", str(f)])
    assert res.exit_code == 2
    assert "--out" in res.output
