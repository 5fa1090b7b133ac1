"""Animations: frame timing, GIF frame count and size, npz entry point, errors."""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest
from PIL import Image

from wipservo import WIPParams
from wipservo.control import PFLController
from wipservo.dynamics.state import WIPState
from wipservo.experiments.annulus import AnnulusTask, goal_image, run_annulus
from wipservo.params import CameraParams, ImageParams, LandmarkParams
from wipservo.sim import SimConfig, WIPPlant, simulate
from wipservo.viz import animate as anim


@pytest.fixture(scope="module")
def balance_run():
    p = WIPParams.segway_rmp200()
    return simulate(WIPPlant(p), PFLController(p), WIPState(rho=0.1), reference=(0.3, 0.2),
                    config=SimConfig(duration=2.0, record_every=5),
                    meta={"scenario": "balance"})


def test_frame_times_and_indices():
    ft = anim.frame_times(0.0, 2.0, 25, 1.0)
    assert len(ft) == 51 and ft[-1] == pytest.approx(2.0)
    assert len(anim.frame_times(0.0, 2.0, 10, 4.0)) == 6         # 0, 0.4, ..., 2.0
    assert len(anim.frame_times(1.0, 1.0, 25, 1.0)) == 1
    t = np.arange(0, 2.0005, 0.005)
    idx = anim.frame_indices(t, 25, 1.0)
    np.testing.assert_allclose(t[idx], ft, atol=1e-12)
    t_irregular = np.array([0.0, 0.03, 0.05, 0.2])
    np.testing.assert_array_equal(anim.frame_indices(t_irregular, 10, 1.0), [0, 2, 3])
    with pytest.raises(ValueError):
        anim.frame_times(0, 1, 0, 1)
    with pytest.raises(ValueError):
        anim.frame_times(0, 1, 25, -1)


def test_gif_frame_count_and_size(balance_run, tmp_path):
    path = anim.animate_run(balance_run, tmp_path / "sub" / "run.gif", fps=10, dpi=50,
                         figsize=(8.0, 4.0))
    n = len(anim.frame_times(balance_run.t[0], balance_run.t[-1], 10, 1.0))
    assert n == 21
    with Image.open(path) as im:
        assert im.n_frames == n
        assert im.size == (400, 200)
        assert im.info["duration"] == 100
        im.seek(0)
        first = np.asarray(im.convert("RGB"))
        im.seek(n - 1)
        last = np.asarray(im.convert("RGB"))
    assert not np.array_equal(first, last)


def test_gif_speed_decimates(balance_run, tmp_path):
    path = anim.animate_run(balance_run, tmp_path / "fast.gif", fps=5, speed=2.0, dpi=40)
    with Image.open(path) as im:
        assert im.n_frames == 6


@pytest.fixture(scope="module")
def annulus_run():
    return run_annulus("kinematic", task=AnnulusTask(duration=4.0))


def test_annulus_run_draws_scene(annulus_run, tmp_path):
    res = annulus_run
    assert res.status == "timeout" and "task" in res.meta
    path = anim.animate_run(res, tmp_path / "annulus.gif", fps=5, dpi=40)
    with Image.open(path) as im:
        assert im.n_frames == len(anim.frame_times(res.t[0], res.t[-1], 5, 1.0))
        assert im.size == (14 * 40, 176)   # three panels: wider by default


def test_camera_panel_shows_recorded_dots(annulus_run):
    res = annulus_run
    rf = anim._RunFigure(res, (14.0, 4.4), 40, None, blit=False)
    assert len(rf.fig.axes) == 3 and rf.camera is not None and not rf.camera.rendered
    cam = CameraParams.from_dict(res.meta["camera"])
    for i in (0, len(res.t) // 2, len(res.t) - 1):
        rf.update(i, last=False)
        j = rf.camera.frame_index(float(res.t[i]))
        assert res.frames["t"][j] <= res.t[i] < res.frames["t"][j] + 0.02 + 1e-9
        h = [res.frames[f"h{k}"][j] for k in range(5)]
        n = [res.frames[f"n{k}"][j] for k in range(5)]
        np.testing.assert_allclose(rf.camera.dots.get_offsets(),
                                   np.column_stack([cam.cx + np.array(h), cam.cy + np.array(n)]),
                                   atol=1e-9)
    task = AnnulusTask(duration=4.0)
    h_goal, _ = goal_image(task, cam, WIPParams.segway_rmp200())
    np.testing.assert_allclose(rf.camera.goal.get_offsets()[:, 0], cam.cx + h_goal, atol=1e-9)
    ax = rf.camera.ax
    assert ax.get_xlim() == (0.0, 800.0) and ax.get_ylim() == (600.0, 0.0)  # n down


def test_no_camera_panel_for_balance(balance_run):
    rf = anim._RunFigure(balance_run, (10.0, 4.4), 40, None, blit=False)
    assert len(rf.fig.axes) == 2 and rf.camera is None


def test_camera_panel_rendered_image(annulus_run, monkeypatch):
    """A run with the rendered camera shows render_view's image of the frame (seeded by
    the frame index), rendered once per camera frame, with the detections on it."""
    from wipservo.sim import view as imaging

    res = dataclasses.replace(annulus_run, meta=copy.deepcopy(annulus_run.meta))
    res.meta["task"]["image"] = ImageParams(model="rendered").to_dict()
    # the paper's start lies behind the landmark plane: balls are seen from every side
    res.meta["task"]["landmark"]["form"] = "spheres"
    calls = []
    real = imaging.render_view
    monkeypatch.setattr(imaging, "render_view",
                        lambda *a, **k: calls.append(k["seed"]) or real(*a, **k))
    rf = anim._RunFigure(res, (14.0, 4.4), 40, None, blit=True)
    assert len(rf.fig.axes) == 3 and rf.camera.rendered
    i = len(res.t) // 2
    rf.update(i, last=False)
    rf.render()
    j = rf.camera.frame_index(float(res.t[i]))
    assert calls == [j]
    k = int(np.searchsorted(res.t, res.frames["t"][j] + 1e-9, side="right")) - 1
    img = real(res.states[k], camera=CameraParams.from_dict(res.meta["camera"]),
               landmark=LandmarkParams.from_dict(res.meta["task"]["landmark"]), seed=j)
    np.testing.assert_array_equal(rf.camera.im.get_array(), img[::2, ::2])
    col, row = rf.camera.dots.get_offsets()[0]
    assert img[int(row), int(col)] < 100           # the centre dot is dark there
    rf.update(i, last=False)                        # same camera frame: not rendered again
    assert calls == [j]


def test_old_npz_without_robot_meta_animates(annulus_run, tmp_path):
    res = dataclasses.replace(annulus_run, meta=copy.deepcopy(annulus_run.meta))
    del res.meta["robot"]
    npz = res.save(tmp_path / "old.npz")
    out = anim.animate_from_npz(npz, fps=2, speed=2.0)
    with Image.open(out) as im:
        assert im.n_frames == 5


def test_auto_speed_caps_long_runs():
    assert anim._auto_speed(10.0) == 1.0
    assert anim._auto_speed(60.0) == pytest.approx(3.0)


def test_errors(balance_run, tmp_path):
    with pytest.raises(ValueError, match="suffix"):
        anim.animate_run(balance_run, tmp_path / "x.avi")
    with pytest.raises(ValueError, match="max_frames"):
        anim.animate_run(balance_run, tmp_path / "x.gif", fps=25, max_frames=10)



def test_mp4_through_imageio_ffmpeg(balance_run, tmp_path):
    """The wheel's ffmpeg writes an MP4 (no system ffmpeg needed): an ISO-BMFF file whose
    first box is ftyp, with an moov box, that decodes to the expected frames."""
    imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg")
    assert anim.ffmpeg_exe() == imageio_ffmpeg.get_ffmpeg_exe()
    path = anim.animate_run(balance_run, tmp_path / "x.mp4", fps=5, dpi=41)  # odd -> even
    data = path.read_bytes()
    assert data[4:8] == b"ftyp"
    boxes, pos = [], 0
    while pos + 8 <= len(data):  # top-level boxes: 32-bit size, 4-byte type
        size = int.from_bytes(data[pos:pos + 4], "big")
        boxes.append(data[pos + 4:pos + 8])
        if size < 8:
            break
        pos += size
    assert pos == len(data) and b"moov" in boxes and b"mdat" in boxes
    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    frames = list(reader)
    n = len(anim.frame_times(float(balance_run.t[0]), float(balance_run.t[-1]), 5, 1.0))
    assert len(frames) == n
    w, h = meta["size"]
    assert w % 2 == 0 and h % 2 == 0 and len(frames[0]) == w * h * 3
    assert len({bytes(f) for f in frames}) > 1  # the robot moves


def test_mp4_without_ffmpeg_names_the_extra(balance_run, tmp_path, monkeypatch):
    from wipservo._optional import MissingDependencyError

    monkeypatch.setattr(anim, "ffmpeg_exe", lambda: None)
    with pytest.raises(MissingDependencyError, match=r"pip install 'wipservo\[video\]'"):
        anim.animate_run(balance_run, tmp_path / "x.mp4")
    assert not list(tmp_path.iterdir())


def test_animate_from_npz(balance_run, tmp_path):
    npz = balance_run.save(tmp_path / "run.npz")
    out = anim.animate_from_npz(npz, fps=5)
    assert out == tmp_path / "run.gif"
    with Image.open(out) as im:
        assert im.n_frames == 11
    out2 = anim.animate_from_npz(npz, tmp_path / "other.gif", fps=4, speed=2.0)
    with Image.open(out2) as im:
        assert im.n_frames == 5
    with pytest.raises(FileNotFoundError):
        anim.animate_from_npz(tmp_path / "missing.npz")
    bad = tmp_path / "bad.npz"
    bad.write_text("not a run")
    with pytest.raises(ValueError, match="not a wipservo run; wipservo runs are"):
        anim.animate_from_npz(bad)
    np.savez(tmp_path / "other.npz", a=np.zeros(3))
    with pytest.raises(ValueError, match="not a wipservo run; wipservo runs are"):
        anim.animate_from_npz(tmp_path / "other.npz")
