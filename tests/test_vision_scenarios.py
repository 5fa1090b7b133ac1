"""Tests of the vision scenarios (Figs. 4, 5) and claims C7, C8."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from matplotlib.figure import Figure

from wipservo.experiments.claims import (
    NOT_REPRODUCED,
    PARTIAL,
    REPRODUCED,
    STATUSES,
    validate_claim_dict,
)
from wipservo.experiments.vision_scenarios import (
    C7_CORRECTED_N_MAX_PX,
    C7_RAW_N_MIN_PX,
    C8_H_DIFF_MAX_PX,
    C8_RATIO_MIN,
    criterion_c7,
    criterion_c8,
    feature_measures,
    narrow_camera,
    run_feature_errors,
    run_pitch_correction,
    simulate_feature_errors,
    vision_claims,
)
from wipservo.params import CameraParams, WIPParams
from wipservo.sim import SimResult
from wipservo.vision import DOT_LABELS, FeatureTrack
from wipservo.viz.feature_plots import plot_fig5


# --------------------------------------------------------------------------- criteria
@pytest.mark.parametrize(
    ("raw", "corr", "expected"),
    [
        (190.0, 3.3, REPRODUCED),
        (190.0, 8.0, PARTIAL),      # correction not good enough
        (120.0, 3.3, PARTIAL),      # pitch too small to move n by 150 px
        (120.0, 8.0, NOT_REPRODUCED),
        (C7_RAW_N_MIN_PX, C7_CORRECTED_N_MAX_PX, NOT_REPRODUCED),  # strict bounds
        (math.nan, math.nan, NOT_REPRODUCED),
    ],
)
def test_criterion_c7(raw: float, corr: float, expected: str) -> None:
    assert criterion_c7(raw, corr) == expected


@pytest.mark.parametrize(
    ("dh", "raw_n", "expected"),
    [
        (1.2, 190.0, REPRODUCED),
        (4.0, 190.0, PARTIAL),      # above the bound, ratio 47 >= 20
        (2.0, 30.0, PARTIAL),       # below the bound, ratio 15 < 20
        (5.0, 50.0, NOT_REPRODUCED),
        (C8_H_DIFF_MAX_PX, C8_RATIO_MIN * C8_H_DIFF_MAX_PX, PARTIAL),  # bound strict, ratio not
        (math.nan, 190.0, NOT_REPRODUCED),
    ],
)
def test_criterion_c8(dh: float, raw_n: float, expected: str) -> None:
    assert criterion_c8(dh, raw_n) == expected


def test_feature_measures_constructed() -> None:
    T = 4
    h = np.tile(np.arange(5.0), (T, 1))
    n = np.outer(np.array([0.0, 10.0, -5.0, 2.0]), np.ones(5))
    hc = h + np.array([[0.0], [0.5], [-1.0], [0.0]])
    nc = 0.1 * n
    vis = np.ones((T, 5), dtype=bool)
    vis[2, 3] = False
    tr = FeatureTrack(h=h, n=n, h_corrected=hc, n_corrected=nc, visible=vis,
                      depth=np.full((T, 5), 3.0), range_m=np.full(T, 3.5), method="exact")
    m = feature_measures(tr)
    assert m["max_range_raw_n"] == pytest.approx(15.0)
    assert m["max_range_corrected_n"] == pytest.approx(1.5)
    assert m["max_range_raw_h"] == pytest.approx(0.0)
    assert m["max_range_corrected_h"] == pytest.approx(1.5)
    assert m["max_abs_h_raw_minus_corrected"] == pytest.approx(1.0)
    assert set(m["range_raw_n"]) == set(DOT_LABELS)
    assert m["visible_fraction"] == pytest.approx(0.75)
    assert "max_range_first_order_n" not in m


# --------------------------------------------------------------------------- Fig. 4
def test_pitch_correction_residual_is_camera_translation(tmp_path) -> None:
    s = run_pitch_correction(out_dir=tmp_path)
    assert (tmp_path / "fig4.png").stat().st_size > 0
    assert json.loads((tmp_path / "pitch_correction.json").read_text())["scenario"] == \
        "pitch_correction"
    assert set(s["dots"]) == set(DOT_LABELS)
    for d in s["dots"].values():
        assert len(d["unpitched"]) == len(d["seen"]) == len(d["corrected"]) == 2
    # with the 0.45 m mount the residual is a few px, far below the pitch shift itself
    assert 0.5 < s["max_residual_px"] < 10.0
    assert s["max_pitch_shift_px"] > 20 * s["max_residual_px"]
    # camera centre on the pitch axis: the exact de-rotation is exact
    tiny = run_pitch_correction(camera=CameraParams(mount_height=1e-14))
    assert tiny["max_residual_px"] < 1e-9
    assert tiny["max_pitch_shift_px"] > 100.0
    # the residual shrinks with the mount height
    half = run_pitch_correction(camera=CameraParams(mount_height=0.225))
    assert half["max_residual_px"] < 0.6 * s["max_residual_px"]


# --------------------------------------------------------------------------- Fig. 5
@pytest.fixture(scope="module")
def fe_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("fe")
    return out, run_feature_errors(out_dir=out)


def test_feature_errors_run(fe_run) -> None:
    out, s = fe_run
    assert s["status"] == "completed"
    m = s["measures"]
    assert m["max_range_corrected_n"] * 20.0 <= m["max_range_raw_n"]
    assert m["max_range_raw_n"] > 100.0
    assert m["max_range_raw_h"] < 10.0
    assert m["visible_fraction"] == 1.0
    for name in ("fig5.png", "feature_errors.npz", "feature_errors_features.npz",
                 "feature_errors.json"):
        assert (out / name).stat().st_size > 0
    res = SimResult.load(out / "feature_errors.npz")
    assert res.status == "completed"
    with np.load(out / "feature_errors_features.npz") as z:
        assert z["n"].shape == (len(res.t), 5)
        assert np.ptp(z["n"], axis=0).max() == pytest.approx(m["max_range_raw_n"])
    json.dumps(s)  # JSON-able


def test_plot_fig5_from_result_and_track(fe_run) -> None:
    out, _ = fe_run
    res = SimResult.load(out / "feature_errors.npz")
    fig = plot_fig5(res)        # landmark and camera from the result's meta
    assert isinstance(fig, Figure)
    assert len(fig.axes) == 3
    assert fig.axes[2].get_xlabel() == "time [s]"
    assert "top_plus" in " ".join(t.get_text() for t in fig.axes[0].get_legend().get_texts())
    no_meta = SimResult(status=res.status, message="", t=res.t, states=res.states,
                        u_cmd=res.u_cmd, u=res.u, ref=res.ref)
    with pytest.raises(ValueError, match="landmark"):
        plot_fig5(no_meta)


def test_plot_fig5_track_needs_times() -> None:
    res = simulate_feature_errors(duration=0.05)
    from wipservo.viz.feature_plots import track_from_result

    tr = track_from_result(res)
    with pytest.raises(ValueError, match="times"):
        plot_fig5(tr)
    assert len(plot_fig5(tr, res.t).axes) == 3


def test_narrow_camera() -> None:
    c = narrow_camera(WIPParams())
    assert (c.focal_px, c.width_px, c.height_px) == (1000.0, 1024, 768)
    assert (c.cx, c.cy) == (512.0, 384.0)


# --------------------------------------------------------------------------- claims
def test_vision_claims_quick(tmp_path) -> None:
    claims = vision_claims(quick=True, out_dir=tmp_path)
    assert [c["id"] for c in claims] == ["C7", "C8"]
    for c in claims:
        validate_claim_dict(c)
        assert c["status"] in STATUSES
        assert "narrow_camera_rho0_0.25" in c["measured"]["sensitivity"]
        assert "rho0_0.1" in c["measured"]["sensitivity"]
    c7, c8 = claims
    m7, m8 = c7["measured"], c8["measured"]
    assert c7["status"] == criterion_c7(m7["max_range_raw_n"], m7["max_range_corrected_n"])
    assert c8["status"] == criterion_c8(m8["max_abs_h_raw_minus_corrected"],
                                        m8["max_range_raw_n"])
    assert m7["run_status"] == "completed"
    assert (tmp_path / "fig4.png").exists() and (tmp_path / "fig5.png").exists()
    json.dumps(claims)
