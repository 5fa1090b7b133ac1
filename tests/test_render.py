"""The rendered camera: image formation against closed forms, the sensor's noise against
its parameters, the ROI detector in the loop (same bits in both modes)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wipservo.params import CameraParams, ImageParams, LandmarkParams, WIPParams
from wipservo.sim import layout as lay
from wipservo.sim import packers as pk
from wipservo.sim.episode import init_state
from wipservo.sim.visual import VisualServoSource


def packed(image: ImageParams, landmark: LandmarkParams | None = None,
           camera: CameraParams | None = None):
    robot = WIPParams.segway_rmp200()
    cam = camera or CameraParams.for_robot(robot)
    lm = landmark or LandmarkParams(position_xy=(0.0, 0.0), facing=-math.pi / 2)
    src = VisualServoSource(lambda m: None, cam, lm, robot, image=image)
    P = np.zeros(lay.p_size(0))
    I = np.zeros(lay.N_I, dtype=np.int64)
    pk.pack_visual(src, P, I, pk.pack_context())
    return P, I, cam, lm, robot


def render(P, I, cam, state, noise=False, seed=1):
    from wipservo.sim._jit import render_frame_kernel

    X = init_state(P, I, np.asarray(state, dtype=float), seed)
    img = np.zeros((cam.height_px, cam.width_px))
    render_frame_kernel(P, X, img, noise)
    return img, X


QUIET = ImageParams(model="rendered", exposure=0.0, shot_noise=False, read_noise=0.0,
                    supersample=8)


@pytest.mark.parametrize("dist", [1.0, 2.5])
def test_fronto_parallel_disk_area_and_centroid(dist):
    """A disk facing the camera at depth Z images as a circle of radius lambda R / Z about
    the projected centre: its darkness-weighted area and centroid against the closed form."""
    P, I, cam, lm, robot = packed(QUIET)
    # robot on the landmark normal (facing -y: the robot at y = -dist looks along +y)
    img, X = render(P, I, cam, (0.0, -dist, math.pi / 2, 0, 0, 0, 0, 0, 0))
    G = P[lay.P_IMG:]
    from wipservo.vision import render as rd

    plate, dot = G[rd.IM_PLATE_E] / G[rd.IM_GAIN], G[rd.IM_DOT_E] / G[rd.IM_GAIN]
    lam = cam.focal_px
    # camera height = landmark height: the centre dot projects to the principal point
    zc = dist
    win = img[int(cam.cy) - 20:int(cam.cy) + 20, int(cam.cx) - 20:int(cam.cx) + 20]
    cover = (plate - win) / (plate - dot)
    area = cover.sum()
    assert area == pytest.approx(math.pi * (lam * lm.dot_radius / zc) ** 2, rel=2e-3)
    rows, cols = np.mgrid[0:40, 0:40]
    cu = (cover * (cols + 0.5)).sum() / area + int(cam.cx) - 20
    cv = (cover * (rows + 0.5)).sum() / area + int(cam.cy) - 20
    assert cu == pytest.approx(cam.cx, abs=2e-3)
    assert cv == pytest.approx(cam.cy, abs=2e-3)


def test_oblique_disk_centroid_is_the_ellipse_centroid():
    """Seen obliquely, the disk's image centroid is the centre of the projected ellipse
    (computed here from the conic of the projected circle), not the projected centre."""
    P, I, cam, lm, robot = packed(QUIET)
    # view from 50 deg off the normal, 1.2 m away, and turned so the dot sits off-axis
    ang = math.radians(50.0)
    d = 1.2
    x, y = d * math.sin(ang), -d * math.cos(ang)
    psi = math.atan2(-y, -x) + 0.25
    state = (x, y, psi, 0.1, 0, 0, 0, 0, 0)
    img, X = render(P, I, cam, state)
    G = P[lay.P_IMG:]
    from wipservo.vision import render as rd
    from wipservo.vision._kernels import project_point

    plate, dot = G[rd.IM_PLATE_E] / G[rd.IM_GAIN], G[rd.IM_DOT_E] / G[rd.IM_GAIN]
    lam = cam.focal_px
    c = P[lay.P_PTS:lay.P_PTS + 3]
    # boundary of the disk, many points, projected: the ellipse; its centre = centroid
    R = lm.dot_radius
    t_l = np.array([-math.sin(lm.facing), math.cos(lm.facing), 0.0])
    z = np.array([0.0, 0.0, 1.0])
    phis = np.linspace(0, 2 * math.pi, 721)[:-1]
    pts = [c + R * (math.cos(p) * t_l + math.sin(p) * z) for p in phis]
    hn = np.array([project_point(*p, *state[:4], robot.wheel_radius, cam.mount_height,
                                 lam)[:2] for p in pts])
    # fit the conic a h^2 + b hn + c n^2 + d h + e n = 1 through the boundary exactly
    hh, nn = hn[:, 0], hn[:, 1]
    A = np.column_stack([hh * hh, hh * nn, nn * nn, hh, nn])
    a, b, cc, dd, ee = np.linalg.lstsq(A, np.ones_like(hh), rcond=None)[0]
    centre = np.linalg.solve([[2 * a, b], [b, 2 * cc]], [-dd, -ee])
    hp, np_, _ = project_point(*c, *state[:4], robot.wheel_radius, cam.mount_height, lam)
    assert abs(centre[0] - hp) + abs(centre[1] - np_) > 0.05  # the perspective bias exists
    u0, v0 = int(cam.cx + centre[0]) - 25, int(cam.cy + centre[1]) - 25
    win = img[v0:v0 + 50, u0:u0 + 50]
    cover = (plate - win) / (plate - dot)
    rows, cols = np.mgrid[0:50, 0:50]
    area = cover.sum()
    ch = (cover * (cols + 0.5)).sum() / area + u0 - cam.cx
    cn = (cover * (rows + 0.5)).sum() / area + v0 - cam.cy
    assert ch == pytest.approx(centre[0], abs=0.01)
    assert cn == pytest.approx(centre[1], abs=0.01)


def test_sensor_noise_mean_and_variance():
    """Uniform plate pixels: mean DN = e / gain, variance = (e + read^2) / gain^2 + 1/12."""
    im = ImageParams(model="rendered", exposure=0.004, read_noise=12.0, gain=20.0,
                     plate_flux=1.0e6)
    P, I, cam, lm, robot = packed(im, camera=CameraParams(focal_px=3000.0, width_px=200,
                                                           height_px=200,
                                                           mount_height=0.45))
    from wipservo.sim._jit import render_frame_kernel

    # close to the plate, looking between the dots: every pixel sees plate
    lm2 = lm
    X = init_state(P, I, np.array([0.05, -0.6, math.pi / 2, 0, 0, 0, 0, 0, 0]), 3)
    del lm2
    img = np.zeros((200, 200))
    render_frame_kernel(P, X, img, True)
    e = im.plate_e()
    mean, var = img.mean(), img.var()
    assert np.all(np.abs(img - e / im.gain) < 8 * math.sqrt(e + 144) / im.gain + 1)
    sd = math.sqrt((e + 144.0) / im.gain ** 2 + 1 / 12)
    n = img.size
    assert mean == pytest.approx(e / im.gain, abs=4 * sd / math.sqrt(n))
    assert var == pytest.approx(sd ** 2, rel=4 * math.sqrt(2 / n))


def _short_run(engine, image):
    from wipservo.experiments.annulus import AnnulusTask, run_annulus
    from wipservo.sim import SimConfig

    task = AnnulusTask(image=image, duration=0.4, r0=2.0, theta0=math.radians(-60.0),
                       landmark=LandmarkParams(facing=-math.pi / 4))
    return run_annulus("kinematic", task=task, config=SimConfig(), engine=engine)


def test_rendered_loop_same_bits_in_both_modes():
    """The ROI camera inside the tick: interpreted and compiled give the same bits."""
    im = ImageParams(model="rendered", blur_samples=2, supersample=3)
    a = _short_run("python", im)
    b = _short_run("compiled", im)
    assert a.frames["n_visible"][0] == 5
    for k in ("h0", "n0", "h3", "nc4", "beta", "theta_err", "r"):
        np.testing.assert_array_equal(a.frames[k], b.frames[k])
    np.testing.assert_array_equal(a.states, b.states)
    # and they are measurements: near the noise-free projection of the centre dot at the
    # run's own recorded states (the pinhole model, independent of the renderer)
    from wipservo.params import CameraParams, WIPParams
    from wipservo.vision._kernels import project_point

    robot = WIPParams.segway_rmp200()
    cam = CameraParams.for_robot(robot)
    lm = LandmarkParams(facing=-math.pi / 4)
    k = np.searchsorted(b.t, b.frames["t"] - 1e-9)
    truth = np.array([project_point(*lm.position_xy, lm.resolved_height(cam, robot),
                                    *b.states[j, :4], robot.wheel_radius, cam.mount_height,
                                    cam.focal_px)[0] for j in k])
    err = np.abs(b.frames["h0"] - truth)
    assert np.nanmax(err) < 0.5
    assert np.nanmax(err) > 0.0


@pytest.mark.parametrize("side", [-1.0, 1.0])
def test_sphere_on_the_axis_images_as_its_tangent_cone(side):
    """A ball of radius R at distance Z on the optical axis images as a circle of radius
    lambda R / sqrt(Z^2 - R^2) (the tangent cone's half angle is asin(R / Z)), seen the
    same from either side of the landmark's plane (form "spheres")."""
    from wipservo.vision import render as rd

    lm = LandmarkParams(position_xy=(0.0, 0.0), facing=-math.pi / 2, form="spheres",
                        dot_radius=0.05)
    P, I, cam, lm, robot = packed(QUIET, landmark=lm)
    dist = 1.3
    img, X = render(P, I, cam, (0.0, side * dist, -side * math.pi / 2, 0, 0, 0, 0, 0, 0))
    G = P[lay.P_IMG:]
    bg, dot = G[rd.IM_BG_E] / G[rd.IM_GAIN], G[rd.IM_DOT_E] / G[rd.IM_GAIN]
    lam, R = cam.focal_px, lm.dot_radius
    half = 45
    win = img[int(cam.cy) - half:int(cam.cy) + half, int(cam.cx) - half:int(cam.cx) + half]
    cover = (bg - win) / (bg - dot)
    area = cover.sum()
    assert area == pytest.approx(math.pi * (lam * R / math.sqrt(dist**2 - R**2)) ** 2,
                                 rel=2e-3)
    rows, cols = np.mgrid[0:2 * half, 0:2 * half]
    assert (cover * (cols + 0.5)).sum() / area + int(cam.cx) - half == pytest.approx(
        cam.cx, abs=2e-3)
    assert (cover * (rows + 0.5)).sum() / area + int(cam.cy) - half == pytest.approx(
        cam.cy, abs=2e-3)


def test_plate_from_behind_shows_its_blank_back():
    """The dots are printed on the plate's front: from behind, no dot is dark."""
    P, I, cam, lm, robot = packed(QUIET)
    front, _ = render(P, I, cam, (0.0, -2.0, math.pi / 2, 0, 0, 0, 0, 0, 0))
    back, _ = render(P, I, cam, (0.0, 2.0, -math.pi / 2, 0, 0, 0, 0, 0, 0))
    from wipservo.vision import render as rd

    G = P[lay.P_IMG:]
    plate, bg = G[rd.IM_PLATE_E] / G[rd.IM_GAIN], G[rd.IM_BG_E] / G[rd.IM_GAIN]
    assert front.min() < 0.5 * bg  # the dots, darker than anything else
    assert back.min() >= bg - 1e-9  # nothing darker than the background
    assert back.max() == pytest.approx(plate)  # the plate's back is there


@pytest.mark.parametrize("blur,ss", [(4, 4), (8, 4), (8, 2)])
def test_blurred_dot_centroid_is_the_mean_of_its_sub_instant_images(blur, ss):
    """A dot smeared by the pitch rate over the exposure: the darkness centroid of the
    image is the mean of the dot's projected centres over the sub-instants (pinhole
    projection, independent of the renderer), whatever blur_samples and supersample."""
    from wipservo.vision import render as rd
    from wipservo.vision._kernels import project_point

    im = ImageParams(model="rendered", exposure=0.008, blur_samples=blur, supersample=ss,
                     shot_noise=False, read_noise=0.0)
    P, I, cam, lm, robot = packed(im)
    rd_rate, dist = 1.5, 2.5
    state = (0.0, -dist, math.pi / 2, 0.0, 0.0, 0.0, rd_rate, 0, 0)
    img, X = render(P, I, cam, state)
    G = P[lay.P_IMG:]
    plate, dot = G[rd.IM_PLATE_E] / G[rd.IM_GAIN], G[rd.IM_DOT_E] / G[rd.IM_GAIN]
    c0, r0, half = int(cam.cx) - 25, int(cam.cy) - 25, 25
    win = img[r0:r0 + 2 * half, c0:c0 + 2 * half]
    cover = (plate - win) / (plate - dot)
    rows, cols = np.mgrid[0:2 * half, 0:2 * half]
    cv = (cover * (rows + 0.5)).sum() / cover.sum() + r0
    taus = ((np.arange(blur) + 0.5) / blur - 0.5) * 0.008
    pz = lm.resolved_height(cam, robot)
    n = [project_point(0.0, 0.0, pz, 0.0, -dist, math.pi / 2, rd_rate * tau,
                       robot.wheel_radius, cam.mount_height, cam.focal_px)[1] for tau in taus]
    assert cv == pytest.approx(cam.cy + np.mean(n), abs=0.03)


@pytest.mark.parametrize("blur,ss,k1", [(1, 4, 0.0), (4, 4, 0.05), (3, 3, 0.0)])
def test_ball_fast_path_equals_the_full_evaluation(blur, ss, k1, monkeypatch):
    """Pixels whose ball outlines stay clear over the whole exposure take one level
    (``_far_level``); the same patch evaluated in full at every sub-instant and sample
    (the fast path switched off) is identical, and most pixels took the fast path."""
    from wipservo.vision import render as rd

    im = ImageParams(model="rendered", exposure=0.01, blur_samples=blur, supersample=ss,
                     k1=k1)
    lm = LandmarkParams(position_xy=(0.0, 0.0), facing=-math.pi / 2, form="spheres",
                        dot_radius=0.03)
    P, I, cam, lm, robot = packed(im, landmark=lm)
    st = np.array([0.4, -1.8, math.pi / 2 + 0.1, 0.1, 0.6, -1.0, 1.5, 0, 0])
    G = P[lay.P_IMG:lay.P_IMG + rd.N_IMG]
    dots = P[lay.P_IMG_DOTS:lay.P_IMG_DOTS + 10].reshape(5, 2)
    poses = rd.exposure_poses(G, st, P[lay.P_AXLE], P[lay.P_MOUNT], *P[lay.P_PTS:lay.P_PTS + 3],
                              P[lay.P_FACING])
    col, row, _ = rd.predict_dot(G, *P[lay.P_PTS:lay.P_PTS + 3], *st[:4], P[lay.P_AXLE],
                                 P[lay.P_MOUNT], P[lay.P_LAM])
    r0, c0 = int(row) - 20, int(col) - 20
    fast, full = np.zeros((40, 40)), np.zeros((40, 40))
    real = rd._far_level
    taken = []
    monkeypatch.setattr(rd, "_far_level", lambda *a: taken.append(real(*a)) or taken[-1])
    rd.render_patch(G, dots, poses, P[lay.P_LAM], fast, r0, c0)  # the Python source
    monkeypatch.setattr(rd, "_far_level", lambda *a: -1.0)
    rd.render_patch(G, dots, poses, P[lay.P_LAM], full, r0, c0)
    np.testing.assert_array_equal(fast, full)
    assert np.mean(np.asarray(taken) >= 0.0) > 0.3
    assert fast.min() < 0.5 * G[rd.IM_BG_E]  # a ball is in the patch
