"""Tests of the vision layer, each against something independent of the code under test.

Independent references used: hand-computed projections; central finite differences of the
projection under the rigid robot kinematics (for the interaction matrices); re-projection
from a level camera at the same centre (for the exact pitch correction); the true pose
(for the triangulation).
"""

from __future__ import annotations

import io
import math

import numpy as np
import pytest

from wipservo import CameraParams, WIPParams
from wipservo.params.landmark import LandmarkParams
from wipservo.vision import (
    DOT_LABELS,
    MINUS_COLUMN,
    PLUS_COLUMN,
    bearing,
    bearing_point,
    camera_pose,
    camera_twist_matrix,
    estimate_theta_error,
    features_over_trajectory,
    h_only_ibvs,
    h_only_interaction_matrix,
    horizontal_features,
    interaction_matrix,
    interaction_matrix_6dof,
    interaction_matrix_full,
    landmark_points,
    pitch_correct,
    pitch_correct_exact_point,
    pitch_correct_first_order_point,
    project_point,
    project_points,
    project_world_points,
    range_to_landmark,
    theta_error_from_features,
    true_polar_pose,
    visible_mask,
)

LAM = 600.0
R_AXLE = 0.24
HC = 0.45
CAM_H = R_AXLE + HC  # camera height at rho = 0


def proj(points, x=0.0, y=0.0, psi=0.0, rho=0.0, hc=HC, lam=LAM, limits=True):
    cam = CameraParams()
    kw = {"h_limits": cam.h_limits, "n_limits": cam.n_limits} if limits else {}
    return project_world_points(points, x, y, psi, rho, focal_px=lam, axle_height=R_AXLE,
                                mount_height=hc, **kw)


# --------------------------------------------------------------------------- projection
class TestProjectionHandCases:
    def test_straight_ahead_at_camera_height_is_principal_point(self):
        p = proj([4.0, 0.0, CAM_H])
        assert p.h == pytest.approx(0.0, abs=1e-12)
        assert p.n == pytest.approx(0.0, abs=1e-12)
        assert p.depth == pytest.approx(4.0)
        assert bool(p.visible)

    def test_one_metre_left_four_ahead(self):
        p = proj([4.0, 1.0, CAM_H])
        assert p.h == pytest.approx(-LAM / 4, rel=1e-14)
        assert p.n == pytest.approx(0.0, abs=1e-12)

    def test_axis_signs(self):
        right = proj([4.0, -1.0, CAM_H])
        above = proj([4.0, 0.0, CAM_H + 0.5])
        below = proj([4.0, 0.0, CAM_H - 0.5])
        assert right.h > 0 and right.h == pytest.approx(LAM / 4)
        assert above.n < 0 and above.n == pytest.approx(-LAM * 0.5 / 4)
        assert below.n > 0

    def test_yawed_robot(self):
        # at (1, 2) facing +y: +x is to the robot's right
        ahead = proj([1.0, 6.0, CAM_H], x=1.0, y=2.0, psi=math.pi / 2)
        right = proj([2.0, 6.0, CAM_H], x=1.0, y=2.0, psi=math.pi / 2)
        assert ahead.h == pytest.approx(0.0, abs=1e-10) and ahead.n == pytest.approx(0, abs=1e-10)
        assert right.h == pytest.approx(LAM / 4, rel=1e-12)

    def test_pitched_point_level_with_camera_centre(self):
        # rho = 0.1: the camera centre moves to (h_c sin rho, 0, R + h_c cos rho) and looks
        # down by rho, so a point level with the centre, D ahead, is at n = -lambda tan rho.
        rho, D = 0.1, 3.0
        c = (HC * math.sin(rho), 0.0, R_AXLE + HC * math.cos(rho))
        p = proj([c[0] + D, 0.0, c[2]], rho=rho)
        assert p.h == pytest.approx(0.0, abs=1e-12)
        assert p.n == pytest.approx(-LAM * math.tan(rho), rel=1e-12)
        assert p.depth == pytest.approx(D * math.cos(rho), rel=1e-12)

    def test_pitched_point_on_optical_axis(self):
        rho, D = -0.2, 2.0
        c = np.array([HC * math.sin(rho), 0.0, R_AXLE + HC * math.cos(rho)])
        axis = np.array([math.cos(rho), 0.0, -math.sin(rho)])
        p = proj(c + D * axis, rho=rho)
        assert p.h == pytest.approx(0.0, abs=1e-10) and p.n == pytest.approx(0.0, abs=1e-10)
        assert p.depth == pytest.approx(D)

    def test_pitched_translation_case_by_hand(self):
        # rho = 30 deg: centre (0.225, 0, 0.24 + 0.45 cos 30deg); point (4, 0.5, 0.69).
        rho = math.pi / 6
        cx, cz = 0.45 * 0.5, 0.24 + 0.45 * math.sqrt(3) / 2
        dx, dy, dz = 4.0 - cx, 0.5, 0.69 - cz
        depth = dx * math.sqrt(3) / 2 - dz * 0.5          # along (cos, 0, -sin)
        down = -(dx * 0.5 + dz * math.sqrt(3) / 2)         # along -(sin, 0, cos)
        right = -dy
        p = proj([4.0, 0.5, 0.69], rho=rho)
        assert p.h == pytest.approx(LAM * right / depth, rel=1e-12)
        assert p.n == pytest.approx(LAM * down / depth, rel=1e-12)

    def test_pitch_forward_moves_level_points_up(self):
        assert proj([4.0, 0.0, CAM_H], rho=0.2).n < -100


class TestVisibility:
    def test_behind_camera_never_projected(self):
        pts = np.array([[-4.0, 0.0, CAM_H], [-0.1, 3.0, CAM_H], [0.0, 1.0, CAM_H]])
        p = proj(pts, limits=False)
        assert np.all(np.isnan(p.h)) and np.all(np.isnan(p.n))
        assert not p.visible.any()
        assert np.all(p.depth <= 0.0)

    def test_behind_camera_when_pitched(self):
        # a point just below the camera, ahead of it: behind the optical plane at big pitch
        rho = 1.0
        c = np.array([HC * math.sin(rho), 0.0, R_AXLE + HC * math.cos(rho)])
        p = proj(c + [0.05, 0.0, 1.0], rho=rho, limits=False)
        assert p.depth < 0 and math.isnan(float(p.h)) and not p.visible

    def test_border_rule_closed_bounds(self):
        cam = CameraParams()
        h = np.array([-400.0, 400.0, 400.0 + 1e-9, 0.0, 0.0, 0.0, np.nan])
        n = np.array([0.0, 0.0, 0.0, -300.0, 300.0, 300.0 + 1e-9, 0.0])
        vis = visible_mask(h, n, np.ones_like(h), cam.h_limits, cam.n_limits)
        assert vis.tolist() == [True, True, False, True, True, False, False]
        assert not visible_mask(0.0, 0.0, 0.0, cam.h_limits, cam.n_limits)

    def test_border_rule_on_random_points(self):
        rng = np.random.default_rng(1)
        pts = rng.uniform([-3, -6, -2], [8, 6, 3], size=(2000, 3))
        cam = CameraParams()
        p = proj(pts, x=0.3, y=-0.2, psi=0.4, rho=0.15)
        h0, h1 = cam.h_limits
        n0, n1 = cam.n_limits
        with np.errstate(invalid="ignore"):
            expect = (p.depth > 0) & (p.h >= h0) & (p.h <= h1) & (p.n >= n0) & (p.n <= n1)
        assert np.array_equal(p.visible, expect)
        assert p.visible.any() and (~p.visible).any()
        # in front but outside the image: finite coordinates, not visible
        out = (p.depth > 0) & ~p.visible
        assert out.any() and np.all(np.isfinite(p.h[out]))

    def test_kernel_agrees_with_vectorized(self):
        rng = np.random.default_rng(2)
        pts = rng.uniform([-2, -5, -1], [8, 5, 3], size=(200, 3))
        pose = (0.4, -0.3, 0.7, -0.25)
        p = proj(pts, *pose, limits=False)
        for k, q in enumerate(pts):
            h, n, z = project_point(*q, *pose, R_AXLE, HC, LAM)
            assert z == pytest.approx(float(p.depth[k]), rel=1e-13, abs=1e-13)
            if z > 0:
                assert h == pytest.approx(float(p.h[k]), rel=1e-12, abs=1e-9)
                assert n == pytest.approx(float(p.n[k]), rel=1e-12, abs=1e-9)
            else:
                assert math.isnan(h) and math.isnan(n)

    def test_camera_pose_consistent_with_projection(self):
        R, c = camera_pose(0.3, 0.1, 1.1, 0.2, R_AXLE, HC)
        assert np.allclose(R @ R.T, np.eye(3), atol=1e-14)
        assert np.linalg.det(R) == pytest.approx(1.0)
        P = np.array([3.0, 2.5, 0.9])
        Pc = R @ (P - c)
        p = proj(P, 0.3, 0.1, 1.1, 0.2, limits=False)
        assert p.h == pytest.approx(LAM * Pc[0] / Pc[2])
        assert p.n == pytest.approx(LAM * Pc[1] / Pc[2])
        # broadcasting over poses
        Rb, cb = camera_pose(np.zeros(4), 0.0, np.linspace(0, 1, 4), 0.1, R_AXLE, HC)
        assert Rb.shape == (4, 3, 3) and cb.shape == (4, 3)

    def test_project_points_shapes(self):
        cam, rob = CameraParams(), WIPParams()
        pts = landmark_points(LandmarkParams(), cam, rob)
        states = np.zeros((7, 9))
        states[:, 1] = 2.5
        states[:, 2] = -math.pi / 2
        states[:, 3] = np.linspace(-0.2, 0.2, 7)
        p = project_points(pts, states, cam, rob)
        assert p.h.shape == (7, 5) and p.visible.all()
        assert project_points(pts, states[0], cam, rob).h.shape == (5,)


# ------------------------------------------------------------------------ landmark
class TestLandmark:
    def test_dots_geometry(self):
        cam, rob = CameraParams(), WIPParams()
        lm = LandmarkParams(position_xy=(1.0, -2.0), facing=0.3, size=0.4)
        pts = landmark_points(lm, cam, rob)
        assert pts.shape == (5, 3) and len(DOT_LABELS) == 5
        assert np.allclose(pts[0], [1.0, -2.0, rob.wheel_radius + cam.mount_height])
        normal = np.array([math.cos(0.3), math.sin(0.3), 0.0])
        assert np.allclose((pts[1:] - pts[0]) @ normal, 0.0, atol=1e-15)
        assert np.allclose(np.linalg.norm(pts[1:] - pts[0], axis=1), 0.4 / math.sqrt(2))
        assert np.allclose(pts[1:, 2] - pts[0, 2], [0.2, 0.2, -0.2, -0.2])

    def test_plus_column_is_right_when_seen_from_front(self):
        cam, rob = CameraParams(), WIPParams()
        pts = landmark_points(LandmarkParams(), cam, rob)  # at origin facing +y
        p = proj(pts, x=0.0, y=2.5, psi=-math.pi / 2)
        assert np.all(p.h[list(PLUS_COLUMN)] > 0) and np.all(p.h[list(MINUS_COLUMN)] < 0)
        assert np.all(p.n[[1, 2]] < 0) and np.all(p.n[[3, 4]] > 0)  # top dots up

    def test_height_and_range(self):
        lm = LandmarkParams(position_xy=(1.0, 1.0), height=1.2)
        assert landmark_points(lm)[0, 2] == 1.2
        with pytest.raises(ValueError, match="height"):
            landmark_points(LandmarkParams())
        assert range_to_landmark(4.0, 5.0, lm) == pytest.approx(5.0)
        r, th, beta = true_polar_pose(1.0, 3.0, -math.pi / 2, lm)
        assert r == pytest.approx(2.0) and th == pytest.approx(-math.pi / 2 + math.pi / 2 - 0.0)
        assert beta == pytest.approx(0.0, abs=1e-12)

    @pytest.mark.parametrize("kw, field", [({"size": 0.0}, "size"), ({"size": -1}, "size"),
                                           ({"facing": float("nan")}, "facing"),
                                           ({"height": 0.0}, "height"),
                                           ({"position_xy": (0.0,)}, "position_xy"),
                                           ({"position_xy": (0.0, "a")}, "position_xy")])
    def test_bad_params(self, kw, field):
        with pytest.raises(ValueError, match=field):
            LandmarkParams(**kw)

    def test_dict_roundtrip(self):
        lm = LandmarkParams(position_xy=(1.0, 2.0), facing=0.1, size=0.2, height=0.5)
        assert LandmarkParams.from_dict(lm.to_dict()) == lm
        with pytest.raises(ValueError, match="bogus"):
            lm.replace(bogus=1)


# ---------------------------------------------------------------- interaction matrix
def _fd_jacobian(points, pose, hc, eps=1e-5):
    """Central differences of (h, n) under the rigid robot motions xi = e_v, e_w, e_rhodot."""
    x, y, psi, rho = pose
    cols = []
    for xi in np.eye(3):
        v, w, rd = xi

        def moved(s, v=v, w=w, rd=rd):
            return proj(points, x + s * v * math.cos(psi), y + s * v * math.sin(psi),
                        psi + s * w, rho + s * rd, hc=hc, limits=False)

        pp, pm = moved(eps), moved(-eps)
        cols.append(np.stack([(pp.h - pm.h), (pp.n - pm.n)], axis=-1) / (2 * eps))
    return np.stack(cols, axis=-1)  # (N, 2, 3)


def _random_points_in_view(rng, pose, hc, count=40):
    x, y, psi, rho = pose
    fwd = np.array([math.cos(psi), math.sin(psi), 0.0])
    left = np.array([-math.sin(psi), math.cos(psi), 0.0])
    d = rng.uniform(1.5, 6.0, count)
    lat = rng.uniform(-0.5, 0.5, count) * d
    up = rng.uniform(-0.4, 0.4, count) * d
    base = np.array([x, y, R_AXLE + hc])
    return base + d[:, None] * fwd + lat[:, None] * left + up[:, None] * [0, 0, 1]


def _rel_err(A, B):
    return np.max(np.abs(A - B) / np.maximum(np.abs(B), np.linalg.norm(B, axis=-2,
                                                                         keepdims=True)))


class TestInteractionMatrix:
    def test_paper_form_matches_fd_at_zero_offset_and_pitch(self):
        rng = np.random.default_rng(3)
        for _ in range(5):
            pose = (*rng.uniform(-3, 3, 2), rng.uniform(-math.pi, math.pi), 0.0)
            pts = _random_points_in_view(rng, pose, 0.0)
            p = proj(pts, *pose, hc=0.0, limits=False)
            L = interaction_matrix(p.h, p.n, p.depth, LAM)
            J = _fd_jacobian(pts, pose, 0.0)
            assert _rel_err(L, J) < 1e-6

    def test_paper_form_fails_with_offset_and_pitch(self):
        rng = np.random.default_rng(4)
        pose = (0.0, 0.0, 0.3, 0.2)
        pts = _random_points_in_view(rng, pose, HC)
        p = proj(pts, *pose, limits=False)
        J = _fd_jacobian(pts, pose, HC)
        assert _rel_err(interaction_matrix(p.h, p.n, p.depth, LAM), J) > 1e-2

    @pytest.mark.parametrize("hc", [0.0, HC, 1.0])
    def test_full_form_matches_fd_at_any_pitch(self, hc):
        rng = np.random.default_rng(5)
        for rho in (-0.6, -0.2, 0.0, 0.13, 0.4, 0.8):
            pose = (*rng.uniform(-3, 3, 2), rng.uniform(-math.pi, math.pi), rho)
            pts = _random_points_in_view(rng, pose, hc)
            p = proj(pts, *pose, hc=hc, limits=False)
            assert np.all(p.depth > 0)
            L = interaction_matrix_full(p.h, p.n, p.depth, LAM, rho, hc)
            J = _fd_jacobian(pts, pose, hc)
            assert _rel_err(L, J) < 1e-6

    def test_full_equals_6dof_times_twist_and_reduces_to_paper(self):
        rng = np.random.default_rng(6)
        h, n = rng.uniform(-400, 400, 10), rng.uniform(-300, 300, 10)
        Z, rho = rng.uniform(1, 5, 10), rng.uniform(-0.5, 0.5, 10)
        full = interaction_matrix_full(h, n, Z, LAM, rho, HC)
        prod = interaction_matrix_6dof(h, n, Z, LAM) @ camera_twist_matrix(rho, HC)
        assert np.allclose(full, prod, rtol=1e-13, atol=1e-12)
        assert np.allclose(interaction_matrix_full(h, n, Z, LAM, 0.0, 0.0),
                           interaction_matrix(h, n, Z, LAM), rtol=0, atol=1e-12)

    def test_v_column_sign_corrected(self):
        L = interaction_matrix(100.0, 50.0, 2.0, LAM)
        assert L.shape == (2, 3)
        assert L[0, 0] == 50.0 and L[1, 0] == 25.0   # +h/Z, +n/Z: expansion when driving

    def test_broadcasting(self):
        L = interaction_matrix(np.zeros((4, 1)), np.zeros(5), 2.0, LAM)
        assert L.shape == (4, 5, 2, 3)
        Lf = interaction_matrix_full(np.zeros((4, 1)), 0.0, np.ones(5), LAM, np.zeros((4, 5)), HC)
        assert Lf.shape == (4, 5, 2, 3)


# ------------------------------------------------------------------ pitch correction
class TestPitchCorrection:
    def test_exact_equals_level_reprojection(self):
        rng = np.random.default_rng(7)
        worst = 0.0
        for _ in range(20):
            rho = rng.uniform(-0.5, 0.5)
            pose = (*rng.uniform(-3, 3, 2), rng.uniform(-math.pi, math.pi), rho)
            pts = _random_points_in_view(rng, pose, HC)
            seen = proj(pts, *pose, limits=False)
            _, c = camera_pose(*pose, R_AXLE, HC)
            # level camera at the same centre: pitch 0, centre on the pitch axis at c
            level = project_world_points(pts, c[0], c[1], pose[2], 0.0, focal_px=LAM,
                                         axle_height=c[2], mount_height=0.0)
            h2, n2 = pitch_correct(seen.h, seen.n, rho, LAM, method="exact")
            ok = level.depth > 0
            worst = max(worst, np.max(np.abs(h2[ok] - level.h[ok])),
                        np.max(np.abs(n2[ok] - level.n[ok])))
        assert worst < 1e-9

    def test_first_order_error_is_second_order(self):
        rng = np.random.default_rng(8)
        h, n = rng.uniform(-300, 300, 20), rng.uniform(-200, 200, 20)

        def diff(r):
            he, ne = pitch_correct(h, n, r, LAM, "exact")
            hf, nf = pitch_correct(h, n, r, LAM, "first_order")
            return np.hypot(hf - he, nf - ne)

        # ratio = 4 (1 + O(rho)): about 4 at small rho, tending to 4 as rho shrinks
        for rho in (0.004, -0.004):
            ratio = diff(rho) / diff(rho / 2)
            assert np.all(np.abs(ratio - 4.0) < 0.1), ratio
        dev = [np.max(np.abs(diff(r) / diff(r / 2) - 4.0)) for r in (0.04, 0.01, 0.0025)]
        assert dev[0] > dev[1] > dev[2]
        assert np.all(np.abs(diff(0.04) / diff(0.02) - 4.0) < 1.0)

    def test_first_order_is_eq28(self):
        h, n, rho = 120.0, -80.0, 0.05
        h2, n2 = pitch_correct(h, n, rho, LAM, method="first_order")
        # p' = p - [-h n/lambda, (-lambda^2 - n^2)/lambda] rho, literally
        assert h2 == pytest.approx(h - (-h * n / LAM) * rho, rel=1e-15)
        assert n2 == pytest.approx(n - ((-LAM**2 - n**2) / LAM) * rho, rel=1e-15)

    def test_pitch_error_shifts_n_by_lambda_delta(self):
        # raw image of a point near the level optical axis, pitched camera
        rho, drho = 0.15, 2e-3
        c = (HC * math.sin(rho), 0.0, R_AXLE + HC * math.cos(rho))
        p = proj([c[0] + 3.0, -0.01, c[2] + 0.01], rho=rho)
        _, n_ok = pitch_correct(p.h, p.n, rho, LAM)
        _, n_bad = pitch_correct(p.h, p.n, rho + drho, LAM)
        assert abs(float(n_ok)) < 3.0
        assert float(n_bad - n_ok) == pytest.approx(LAM * drho, rel=0.01)

    def test_nan_and_behind_level_camera(self):
        h2, n2 = pitch_correct(np.nan, np.nan, 0.1, LAM)
        assert math.isnan(float(h2)) and math.isnan(float(n2))
        # y sin rho >= cos rho: ray behind the level camera
        h2, n2 = pitch_correct(0.0, 2 * LAM, 1.0, LAM)
        assert math.isnan(float(h2)) and math.isnan(float(n2))
        assert math.isnan(pitch_correct_exact_point(0.0, 2 * LAM, 1.0, LAM)[0])

    def test_kernels_agree(self):
        rng = np.random.default_rng(9)
        for _ in range(50):
            h, n, rho = rng.uniform(-400, 400), rng.uniform(-300, 300), rng.uniform(-0.4, 0.4)
            for fun, method in ((pitch_correct_exact_point, "exact"),
                                (pitch_correct_first_order_point, "first_order")):
                a = fun(h, n, rho, LAM)
                b = pitch_correct(h, n, rho, LAM, method)
                assert a[0] == pytest.approx(float(b[0]), rel=1e-13, abs=1e-10)
                assert a[1] == pytest.approx(float(b[1]), rel=1e-13, abs=1e-10)
            assert bearing_point(h, LAM) == pytest.approx(float(bearing(h, LAM)), rel=1e-14)

    def test_bad_method(self):
        with pytest.raises(ValueError, match="method"):
            pitch_correct(0.0, 0.0, 0.1, LAM, method="second_order")


# ------------------------------------------------------------ features and bearings
class TestFeatures:
    def test_bearing_sign(self):
        # landmark 1 m left at 4 m: CCW bearing atan(1/4)
        p = proj([4.0, 1.0, CAM_H])
        assert float(bearing(p.h, LAM)) == pytest.approx(math.atan(0.25), rel=1e-14)

    def test_h_only_ibvs_law(self):
        h = np.array([60.0, -40.0])
        hs = np.array([75.0, -75.0])
        Z = np.array([3.0, 3.1])
        L = h_only_interaction_matrix(h, Z, LAM)
        full = interaction_matrix(h, 0.0, Z, LAM)
        assert np.allclose(L, full[..., 0, :2])
        u = h_only_ibvs(h, hs, Z, LAM, gain=0.7)
        assert np.allclose(L @ u, -0.7 * (h - hs))
        # more than two features: least squares; batch over time steps
        h3 = np.array([[60.0, -40.0, 10.0]] * 4)
        u3 = h_only_ibvs(h3, h3 + 1.0, np.full(3, 3.0), LAM)
        assert u3.shape == (4, 2)
        with pytest.raises(ValueError, match="h"):
            h_only_ibvs([10.0, 10.0], [0.0, 0.0], [3.0, 3.0], LAM)

    def test_horizontal_features(self):
        h = np.arange(10.0).reshape(2, 5)
        assert horizontal_features(h).tolist() == [[1.0, 2.0], [6.0, 7.0]]

    def test_triangulated_theta_error_exact(self):
        cam, rob = CameraParams(), WIPParams()
        lm = LandmarkParams(position_xy=(0.5, -0.3), facing=1.2)
        pts = landmark_points(lm, cam, rob)
        rng = np.random.default_rng(10)
        worst, count = 0.0, 0
        while count < 300:
            r = rng.uniform(1.5, 4.5)
            th_err = rng.uniform(-math.pi, math.pi)
            if abs(abs(th_err) - math.pi / 2) < 0.15:   # landmark seen edge-on
                continue
            th = lm.facing + th_err
            x, y = lm.position_xy[0] + r * math.cos(th), lm.position_xy[1] + r * math.sin(th)
            psi = th + math.pi + rng.uniform(-0.3, 0.3)   # facing roughly the landmark
            rho = rng.uniform(-0.25, 0.25) if count % 2 else 0.0
            p = proj(pts, x, y, psi, rho)
            assert p.visible.all()
            hc, _ = pitch_correct(p.h, p.n, rho, LAM)
            rng_m = float(range_to_landmark(x, y, lm))
            est = theta_error_from_features(hc, rng_m, LAM, size=lm.size,
                                            camera_forward_offset=HC * math.sin(rho))
            _, truth, _ = true_polar_pose(x, y, psi, lm)
            worst = max(worst, abs((est - float(truth) + math.pi) % (2 * math.pi) - math.pi))
            count += 1
        assert worst < 1e-9

    def test_estimate_theta_error_direct(self):
        # robot at (0, 2.5) facing the landmark at the origin facing +y: theta_tilde = 0
        b = math.atan(0.15 / 2.5)
        assert estimate_theta_error(0.0, -b, b, 2.5) == pytest.approx(0.0, abs=1e-12)

    def test_features_over_trajectory(self):
        cam, rob = CameraParams(), WIPParams()
        T = 11
        s = np.zeros((T, 9))
        s[:, 1] = 3.0
        s[:, 2] = -math.pi / 2
        s[:, 3] = 0.25 * np.cos(np.linspace(0, 3, T))
        ft = features_over_trajectory(s, cam, LandmarkParams(), rob, method="exact")
        assert ft.h.shape == (T, 5) and ft.visible.all() and ft.labels == DOT_LABELS
        assert np.allclose(ft.range_m, 3.0)
        hc, nc = pitch_correct(ft.h, ft.n, s[:, 3:4], LAM)
        assert np.array_equal(hc, ft.h_corrected) and np.array_equal(nc, ft.n_corrected)
        assert np.ptp(ft.n[:, 0]) > 100 and np.ptp(ft.n_corrected[:, 0]) < 5
        fo = features_over_trajectory(s, cam, None, rob, method="first_order")
        assert fo.method == "first_order"
        one = features_over_trajectory(s[0], cam, None, rob)
        assert one.h.shape == (1, 5)
        with pytest.raises(ValueError, match="method"):
            features_over_trajectory(s, cam, None, rob, method="bogus")


# ------------------------------------------------------------------------ bad input
class TestBadInput:
    @pytest.mark.parametrize("focal", [0.0, -600.0, float("nan"), float("inf")])
    def test_focal(self, focal):
        for call in (lambda: interaction_matrix(0.0, 0.0, 1.0, focal),
                     lambda: interaction_matrix_full(0.0, 0.0, 1.0, focal, 0.1, HC),
                     lambda: pitch_correct(0.0, 0.0, 0.1, focal),
                     lambda: bearing(0.0, focal),
                     lambda: proj([1.0, 0.0, 0.5], lam=focal)):
            with pytest.raises(ValueError, match="focal_px"):
                call()

    @pytest.mark.parametrize("Z", [0.0, -1.0, float("nan"), [1.0, 0.0], [2.0, float("nan")]])
    def test_depth(self, Z):
        with pytest.raises(ValueError, match=r"\.Z"):
            interaction_matrix([0.0, 1.0], 0.0, Z, LAM)
        with pytest.raises(ValueError, match=r"\.Z"):
            interaction_matrix_full([0.0, 1.0], 0.0, Z, LAM, 0.1, HC)
        with pytest.raises(ValueError, match=r"\.Z"):
            h_only_interaction_matrix([0.0, 1.0], Z, LAM)

    def test_mount_height_negative(self):
        with pytest.raises(ValueError, match="mount_height"):
            proj([1.0, 0.0, 0.5], hc=-0.1)


# ----------------------------------------------------------------------------- Fig. 4
def test_plot_fig4():
    from matplotlib.figure import Figure

    from wipservo.viz.vision_plots import fig4_data, plot_fig4

    fig = plot_fig4(rho=0.2)
    assert isinstance(fig, Figure) and len(fig.axes) == 2
    assert "px" in fig.axes[1].get_xlabel() and "px" in fig.axes[1].get_ylabel()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    assert buf.getvalue()[:4] == b"\x89PNG"
    d = fig4_data(rho=0.2)
    # corrected features land within a few px of the unpitched ones (translation residual)
    assert np.max(np.abs(d["corrected"] - d["unpitched"])) < 10
    assert np.max(np.abs(d["seen"] - d["unpitched"])) > 100
