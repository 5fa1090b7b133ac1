"""The OpenCV reference detector: labelling under pitch, range and border cuts, and its
agreement with the compiled ROI detector on the same rendered images."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("cv2")

from test_render import packed  # noqa: E402
from wipservo.params import ImageParams  # noqa: E402
from wipservo.sim import layout as lay  # noqa: E402
from wipservo.sim.episode import init_state  # noqa: E402
from wipservo.vision._kernels import project_point  # noqa: E402
from wipservo.vision.detect import detect_dots  # noqa: E402

IM = ImageParams(model="rendered", exposure=0.004, blur_samples=2, supersample=3)


def frame(P, I, cam, state, seed):
    from wipservo.sim._jit import render_frame_kernel

    X = init_state(P, I, np.asarray(state, dtype=float), seed)
    img = np.zeros((cam.height_px, cam.width_px))
    render_frame_kernel(P, X, img, True)
    return img, X


def truth(P, cam, robot, state):
    return np.array([project_point(*P[lay.P_PTS + 3 * i:lay.P_PTS + 3 * i + 3], *state[:4],
                                   robot.wheel_radius, cam.mount_height, cam.focal_px)[:2]
                     for i in range(5)])


def front_state(r, theta, rho, yaw_off, rhodot=0.0):
    # landmark facing -y: the front is the y < 0 side
    x, y = r * math.sin(theta), -r * math.cos(theta)
    return (x, y, math.atan2(-y, -x) + yaw_off, rho, 0.3, 0.0, rhodot, 0, 0)


@pytest.mark.parametrize("r", [1.0, 2.0, 3.5, 5.0])
@pytest.mark.parametrize("rho", [-0.3, 0.0, 0.3])
def test_labels_under_pitch_and_range(r, rho):
    P, I, cam, lm, robot = packed(IM)
    st = front_state(r, 0.3, rho, 0.05, rhodot=0.5)
    img, X = frame(P, I, cam, st, 7)
    tr = truth(P, cam, robot, st)
    inside = (np.abs(tr[:, 0]) < cam.cx - 8) & (np.abs(tr[:, 1]) < cam.cy - 8)
    d = detect_dots(img, cam, lm)
    assert d["valid"][0]
    np.testing.assert_array_equal(d["valid"], inside)
    err = np.hypot(d["h"] - tr[:, 0], d["n"] - tr[:, 1])[inside]
    assert np.all(err < 1.0)


@pytest.mark.parametrize("n_cut", [2, 3])
def test_labels_with_dots_cut_by_the_border(n_cut):
    """Turn / pitch the camera so 1-3 corner dots leave the image or sit on its edge."""
    from wipservo.params import CameraParams

    P, I, cam, lm, robot = packed(IM, camera=CameraParams(width_px=320, height_px=240,
                                                           mount_height=0.45))
    r = 1.5 if n_cut != 1 else 2.5
    found = None
    for yaw in np.linspace(0.0, 0.6, 1201):
        for rho in np.linspace(0.0, 0.3, 31):
            st = front_state(r, 0.0, rho, yaw)
            tr = truth(P, cam, robot, st)
            lim = np.array([cam.cx, cam.cy])
            out = np.any(np.abs(tr) > lim - 5.0, axis=1)  # the 8 px radius crosses it
            clear = np.all(np.abs(tr) < lim - 12.0, axis=1)
            ok = np.all(out | clear) and not out[0] and np.all(np.abs(tr[0]) < lim - 20)
            if out.sum() == n_cut and ok:
                found = st
                break
        if found:
            break
    assert found is not None
    img, X = frame(P, I, cam, found, 3)
    tr = truth(P, cam, robot, found)
    inside = np.all(np.abs(tr) < np.array([cam.cx, cam.cy]) - 12.0, axis=1)
    d = detect_dots(img, cam, lm)
    assert inside.sum() == 5 - n_cut
    np.testing.assert_array_equal(d["valid"], inside)
    err = np.hypot(d["h"] - tr[:, 0], d["n"] - tr[:, 1])[d["valid"]]
    assert np.all(err < 1.0)


def test_roi_detector_agrees_with_opencv_on_the_same_images():
    """Over 200 rendered frames (focal 300 px, range 1-2.5 m, i.e. 2-5 m at 600 px; pitch
    +-0.3 rad, pitch rates, distortion):
    the compiled ROI detector and the OpenCV path agree within 0.02 px."""
    from wipservo.params import CameraParams
    from wipservo.sim._jit import roi_detect_image_kernel

    im = IM.replace(k1=-0.05, k2=0.01)
    P, I, cam, lm, robot = packed(im, camera=CameraParams(focal_px=300.0, width_px=400,
                                                           height_px=300, mount_height=0.45))
    G = P[lay.P_IMG:]
    from wipservo.vision import render as rd

    rng = np.random.default_rng(5)
    n_cmp = 0
    worst = 0.0
    for k in range(200):
        st = front_state(rng.uniform(1.0, 2.5), rng.uniform(-0.8, 0.8),
                         rng.uniform(-0.3, 0.3), rng.uniform(-0.2, 0.2),
                         rhodot=rng.uniform(-2.0, 2.0))
        img, X = frame(P, I, cam, st, 100 + k)
        out = np.zeros((5, 3))
        roi_detect_image_kernel(P, X, img, out)
        d = detect_dots(img, cam, lm, im.k1, im.k2, threshold=G[rd.IM_THRESH],
                        min_area=im.min_area)
        both = d["valid"] & (out[:, 2] == 0)
        assert d["valid"][0] and out[0, 2] == 0
        e = np.hypot(d["h"] - out[:, 0], d["n"] - out[:, 1])[both]
        worst = max(worst, float(e.max()))
        n_cmp += int(both.sum())
    assert worst < 0.02
    assert n_cmp > 500


def test_labels_by_prediction_from_behind_the_landmark():
    """Balls seen from behind mirror the layout: the layout labelling swaps the columns,
    the labelling by predicted positions (the loop's) matches the true projections."""
    from wipservo.params import LandmarkParams
    from wipservo.sim.imaging import predicted_dots

    lm = LandmarkParams(position_xy=(0.0, 0.0), facing=-math.pi / 2, form="spheres")
    P, I, cam, lm, robot = packed(IM, landmark=lm)
    st = (0.3, 2.5, -math.pi / 2 - 0.1, 0.05, 0.0, 0.0, 0.0, 0, 0)  # behind: y > 0
    img, X = frame(P, I, cam, st, 5)
    tr = truth(P, cam, robot, st)
    d = detect_dots(img, cam, lm, predicted=predicted_dots(P, X))
    assert d["valid"].all()
    assert np.max(np.hypot(d["h"] - tr[:, 0], d["n"] - tr[:, 1])) < 0.5
    layout = detect_dots(img, cam, lm)
    assert not np.allclose(layout["h"][layout["valid"]], tr[layout["valid"], 0], atol=1.0)


def test_prediction_labelling_rejects_merged_balls():
    """Near the edge-on view two balls image as one blob: neither dot is labelled."""
    from wipservo.params import LandmarkParams
    from wipservo.sim.imaging import predicted_dots

    lm = LandmarkParams(position_xy=(0.0, 0.0), facing=-math.pi / 2, form="spheres")
    P, I, cam, lm, robot = packed(IM, landmark=lm)
    # on the landmark plane's line (y = 0), looking along -x at it: columns overlap
    st = (2.5, 0.0, math.pi, 0.0, 0.0, 0.0, 0.0, 0, 0)
    img, X = frame(P, I, cam, st, 5)
    d = detect_dots(img, cam, lm, predicted=predicted_dots(P, X))
    assert d["valid"][0] and not d["valid"][1:].any()


def test_labels_with_one_dot_cut_by_the_border():
    """Seen obliquely (0.6 rad off the normal, 1 m, the near column taller), turned and
    pitched so that exactly one corner dot sits on the image edge (found by a search over
    poses; here fixed): the four others keep their labels, the cut one is rejected."""
    from wipservo.params import CameraParams

    P, I, cam, lm, robot = packed(IM, camera=CameraParams(width_px=320, height_px=240,
                                                           mount_height=0.45))
    st = front_state(1.0, 0.6, -0.03, -0.12)
    tr = truth(P, cam, robot, st)
    lim = np.array([cam.cx, cam.cy])
    # the dots' image radius is about 12 px at 1 m: cut within 8 px of the edge, clear
    # beyond 18 px
    out = np.any(np.abs(tr) > lim - 8.0, axis=1)
    assert out.sum() == 1 and np.all(out | np.all(np.abs(tr) < lim - 18.0, axis=1))
    img, X = frame(P, I, cam, st, 3)
    d = detect_dots(img, cam, lm)
    np.testing.assert_array_equal(d["valid"], ~out)
    err = np.hypot(d["h"] - tr[:, 0], d["n"] - tr[:, 1])[d["valid"]]
    assert np.all(err < 1.0)
