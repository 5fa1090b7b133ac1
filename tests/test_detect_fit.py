"""``wipservo detect`` reports only the landmark (issue 18 item 6): the landmark-fit tests
of wipservo.vision.fit, and the detector rules the suite did not pin (threshold level,
border cut on every side, the merged-blob margin)."""

from __future__ import annotations

import io
import json
import math

import numpy as np
import pytest

cv2 = pytest.importorskip("cv2")

from click.testing import CliRunner  # noqa: E402

from test_detect_cli import CAMERA, LANDMARK, _state  # noqa: E402
from wipservo.cli.main import cli  # noqa: E402
from wipservo.params import CameraParams, LandmarkParams  # noqa: E402
from wipservo.sim.view import render_view  # noqa: E402
from wipservo.vision.detect import detect_dots, find_blobs  # noqa: E402
from wipservo.vision.fit import landmark_fit  # noqa: E402

LM = LandmarkParams()  # b = 0.3 m, r = 0.02 m: a dot's radius is b / 15 of a column


def _detect_cli(img: np.ndarray, tmp_path, name: str = "img.png"):
    path = tmp_path / name
    cv2.imwrite(str(path), img)
    res = CliRunner().invoke(cli, ["detect", str(path), "--json"], catch_exceptions=False)
    return res, json.loads(res.stdout)


def _synthetic(centre_shift=(0.0, 0.0), big: int | None = None, ring: int | None = None,
               half: int = 75, lean: int = 0, radii: dict[int, int] | None = None
               ) -> np.ndarray:
    """A drawn front view: the centre at (400, 300), corners +-half px, radius half / 7.5."""
    img = np.full((600, 800), 230, np.uint8)
    r = round(2 * half * LM.dot_radius / LM.size)
    pts = [(400 + centre_shift[0], 300 + centre_shift[1]), (400 + half + lean, 300 - half),
           (400 - half + lean, 300 - half), (400 - half, 300 + half), (400 + half, 300 + half)]
    for i, (c, rw) in enumerate(pts):
        rad = (radii or {}).get(i, 2 * r if i == big else r)
        thick = 2 if i == ring else -1
        cv2.circle(img, (int(c), int(rw)), rad, 20, thick, cv2.LINE_AA)
    return img


def _fit(img: np.ndarray, camera=None, landmark=LM) -> tuple[str, str]:
    cam = camera or CameraParams(width_px=img.shape[1], height_px=img.shape[0])
    return landmark_fit(detect_dots(img, cam, landmark), landmark)


@pytest.mark.parametrize("d, theta_err, rho", [
    (1.2, -0.9, 0.0), (1.5, 0.6, -0.1), (3.0, 0.4, 0.0), (3.0, -0.4, 0.15), (5.0, 0.0, -0.1),
    (8.0, 0.6, 0.0),
])
def test_rendered_landmark_is_found(d, theta_err, rho, tmp_path):
    img = render_view(_state(d, theta_err, -0.05, rho), seed=2)
    res, out = _detect_cli(img, tmp_path)
    assert res.exit_code == 0, res.stderr
    assert out["found"] and out["detection"] == "found" and out["reason"] == ""


def test_rendered_spheres_are_found():
    lm = LandmarkParams(position_xy=LANDMARK.position_xy, facing=LANDMARK.facing,
                        form="spheres")
    img = render_view(_state(2.5, 0.5, -0.05, 0.0), landmark=lm, seed=1)
    assert landmark_fit(detect_dots(img, CAMERA, lm), lm) == ("found", "")


def test_drawn_landmark_and_each_rule():
    assert _fit(_synthetic()) == ("found", "")
    status, why = _fit(_synthetic(centre_shift=(14, 0)))
    assert status == "none" and "diagonals' intersection" in why
    status, why = _fit(_synthetic(big=4))
    assert status == "none" and "sizes differ" in why
    status, why = _fit(_synthetic(ring=2))
    assert status == "none" and "not a filled disc" in why
    status, why = _fit(_synthetic(lean=40))
    assert status == "none" and "leans" in why
    # a corner 1.7x the radius its column implies (10 px), within 1.6x of the others
    status, why = _fit(_synthetic(radii={0: 12, 1: 17, 2: 12, 3: 12, 4: 12}))
    assert status == "none" and "does not fit the range" in why


def test_line_plot_is_not_the_landmark(tmp_path):
    """The issue's case: a line plot's tick labels gave five "dots" and a range."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.4, 4.8), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    t = np.linspace(0.0, 10.0, 200)
    ax.plot(t, np.sin(t))
    ax.set_xlabel("t [s]")
    ax.set_ylabel("x [m]")
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    img = cv2.imdecode(np.frombuffer(buf.getvalue(), np.uint8), cv2.IMREAD_GRAYSCALE)
    res, out = _detect_cli(img, tmp_path)
    assert res.exit_code == 1
    assert not out["found"] and out["detection"] == "none" and out["range"] is None
    assert out["reason"] and out["reason"] in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("drop, status", [((1, 3), "none"), ((3, 4), "none"), ((2,), "partial")])
def test_partial_views_are_not_found(drop, status, tmp_path):
    """Three (or four) of the five dots: not found, the reason says which."""
    img = render_view(_state(), seed=3).copy()
    det = detect_dots(img, CAMERA, LANDMARK)
    assert det["valid"].all()
    for i in drop:
        c, r = det["cols_rows"][i]
        cv2.circle(img, (int(c), int(r)), 25, int(np.median(img)), -1)
    res, out = _detect_cli(img, tmp_path)
    assert res.exit_code == 1 and not out["found"] and out["detection"] == status
    assert out["n_valid"] == 5 - len(drop) and out["reason"] in res.stderr
    if status == "partial":
        assert "only 4 of the 5" in out["reason"] and "top_minus" in out["reason"]


@pytest.mark.parametrize("seed", range(6))
def test_random_blobs_are_not_found(seed, tmp_path):
    """Twelve discs of one size at random: whatever label_dots makes of them fails."""
    rng = np.random.default_rng(seed)
    img = np.full((600, 800), 230, np.uint8)
    for _ in range(12):
        cv2.circle(img, (int(rng.integers(40, 760)), int(rng.integers(40, 560))), 9, 20, -1,
                   cv2.LINE_AA)
    res, out = _detect_cli(img, tmp_path)
    assert res.exit_code == 1 and out["detection"] in ("none", "partial") and out["reason"]


# --------------------------------------------------------------------------- detector rules
def test_roi_threshold_is_midway_between_dot_and_plate():
    """The loop's detector threshold (ImageParams.threshold None) is midway between the
    dots' level and the plate's, both read off a noise-free rendered image."""
    from test_detect import IM, front_state
    from test_render import packed
    from wipservo.sim import layout as lay
    from wipservo.sim._jit import render_frame_kernel
    from wipservo.sim.episode import init_state
    from wipservo.vision import render as rd

    P, I, cam, lm, robot = packed(IM)
    st = front_state(1.5, 0.0, 0.0, 0.0)
    X = init_state(P, I, np.asarray(st, dtype=float), 0)
    img = np.zeros((cam.height_px, cam.width_px))
    render_frame_kernel(P, X, img, False)
    d = detect_dots(np.round(img), cam, lm, threshold=128.0)
    (c0, r0), (c1, r1) = d["cols_rows"][0], d["cols_rows"][1]
    dot = img[int(r0), int(c0)]
    plate = img[int(0.5 * (r0 + r1)), int(0.5 * (c0 + c1))]
    assert plate - dot > 50.0
    assert P[lay.P_IMG + rd.IM_THRESH] == pytest.approx(0.5 * (dot + plate), abs=0.5)


@pytest.mark.parametrize("side", ["top", "bottom", "left", "right"])
def test_blob_touching_any_border_is_cut(side):
    """A dark disc touching the image border is cut, in both detectors (ROI detect_blob:
    code 2; OpenCV find_blobs: cut, so label_dots rejects it)."""
    from wipservo.vision.render import detect_blob

    H, W = 60, 80
    img = np.full((H, W), 230.0)
    centre = {"top": (40, 6), "bottom": (40, H - 7), "left": (6, 30), "right": (W - 7, 30)}
    c, r = centre[side]
    cv2.circle(img, (c, r), 6, 20, -1)
    col, row, area, code = detect_blob(img, 0, 0, W, H, c + 0.5, r + 0.5, 128.0, 3.0,
                                       np.empty(H * W, dtype=np.int64))
    assert code == 2 and area > 20
    blobs, _ = find_blobs(img, threshold=128.0)
    assert len(blobs) == 1 and blobs[0].cut
    # one pixel further in: clear
    img2 = np.full((H, W), 230.0)
    dc, dr = {"top": (0, 1), "bottom": (0, -1), "left": (1, 0), "right": (-1, 0)}[side]
    cv2.circle(img2, (c + dc, r + dr), 6, 20, -1)
    assert detect_blob(img2, 0, 0, W, H, c + 0.5, r + 0.5, 128.0, 3.0,
                       np.empty(H * W, dtype=np.int64))[3] == 0
    assert not find_blobs(img2, threshold=128.0)[0][0].cut


def test_merged_blob_margin_is_one_pixel():
    """A blob holds another dot's prediction within its equivalent radius + 1 px."""
    from wipservo.vision.render import blob_holds_other_dot

    area = math.pi * 10.0**2  # equivalent radius 10 px: the margin reaches 11 px
    for dist, held in ((10.5, True), (10.9, True), (11.1, False)):
        cols = np.array([50.0, 50.0 + dist])
        rows = np.array([40.0, 40.0])
        assert blob_holds_other_dot(cols, rows, 0, 50.0, 40.0, area) is held, dist
    # nan predictions (behind the camera) never hold
    assert not blob_holds_other_dot(np.array([50.0, np.nan]), np.array([40.0, np.nan]), 0,
                                    50.0, 40.0, area)
