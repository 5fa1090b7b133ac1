"""report.html in a real browser (Debian's Chromium through playwright): at 1024, 1280 and
1920 px the page does not scroll sideways and every figure loads; a screenshot per width
is saved beside the report (``report_<width>.png``).

The report is built from a small metrics dict shaped like ``wipservo reproduce``'s (the
same claims, long claim texts, wide measured tables, a 14-metric task table) with blank
figures of the real figures' pixel sizes, so the test takes seconds. Without Chromium or
playwright the test fails under ``CI`` and is skipped elsewhere.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from PIL import Image

from wipservo._atomic import write_text
from wipservo.experiments.report_html import CLAIM_FIGURES, FIGURES, render_report_html

# pixel sizes of the figures `wipservo reproduce --quick` writes (dpi 110)
SIZES = {"fig2.png": (840, 1120), "fig3.png": (840, 560), "fig4.png": (1440, 560),
         "fig5.png": (1080, 1450), "fig6.png": (1540, 560), "fig7.png": (1540, 560),
         "fig8.png": (1540, 560), "fig_annulus_overlay.png": (1650, 560)}


def _browser_or_fail() -> None:
    from wipservo.experiments.report_check import chromium_path

    why = None
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        why = "playwright is not installed (pip install -e '.[test]')"
    exe = chromium_path()
    if why is None and (exe is None or not os.path.exists(exe)):
        why = "no Chromium (apt-get install chromium; .ci/run installs it)"
    if why is not None:
        if os.environ.get("CI"):
            pytest.fail(f"the report check needs a browser under CI: {why}")
        pytest.skip(why)


def _metrics() -> dict:
    long_keys = {f"max_range_corrected_component_{k}": 1.2345678e-7 * (k + 1) for k in range(9)}
    claims = []
    for i in range(1, 14):
        claims.append({
            "id": f"C{i}", "status": ("reproduced", "partial", "not_reproduced")[i % 3],
            "claim": "PFL-WIP very similar to kinematic; errors closer than LQR's; better "
                     "attitude and task time than LQR (Fig. 8) " * (1 + i % 2),
            "criterion": "reproduced if the PFL's path deviation from the kinematic one is "
                         "below the LQR's AND its RMS rho and completion time are lower; "
                         "partial if one or two hold; else not_reproduced",
            "measured": {"path_deviation_m_between_the_kinematic_and_wip": 0.4985,
                         "landmark_range_m": [3.345, 3.5],
                         "sensitivity": {f"lqr_ref_C_friction_variant_{j}": dict(long_keys)
                                         for j in range(4)},
                         "checks": {"sensitivity_both.lqr_ref_B_friction": False}},
        })
    task = {k: "completed" if k == "status" else 12345.678901 for k in (
        "status", "completion_time", "switches", "max_abs_beta", "half_fov_h", "r_min",
        "r_max", "annulus_violation_m", "min_dots_in_image", "fov_kept", "max_abs_rho",
        "rms_rho", "final_e_r", "final_e_theta")}
    return {"claims": claims, "quick": True, "wall_time_s": 1.0,
            "provenance": {"platform": "Linux-6.1.0-x86_64-with-glibc2.36-a-long-name" * 2},
            "task_metrics": {"kinematic": task, "lqr": task, "pfl": task,
                             "lqr (mujoco)": task, "pfl (mujoco)": task},
            "lqr_sensitivity": {"paper_numbers": {
                f"lqr_paper_literal_variant_number_{j}": task for j in range(4)}},
            "figures": list(FIGURES)}


def _report(folder: Path) -> Path:
    for name, (w, h) in SIZES.items():
        Image.new("RGB", (w, h), (200, 220, 240)).save(folder / name)
    return write_text(folder / "report.html", render_report_html(_metrics()))


def test_report_reads_at_1024_to_1920_px(tmp_path):
    _browser_or_fail()
    from wipservo.experiments.report_check import WIDTHS, check_report

    assert set(SIZES) == set(FIGURES) >= {f for v in CLAIM_FIGURES.values() for f in v}
    html = _report(tmp_path)
    checks = check_report(html)
    assert [c.width for c in checks] == list(WIDTHS) == [1024, 1280, 1920]
    n_img = render_report_html(_metrics()).count("<img ")
    for c in checks:
        assert c.scroll_width == c.width, (c.width, c.overflowing)
        assert len(c.images) == n_img >= len(FIGURES)
        for src, complete, natural, shown in c.images:
            assert complete and natural > 0, src
            assert shown <= c.width
            # three-panel figures get the column's full width (up to their own size)
            if src in ("fig6.png", "fig7.png", "fig8.png"):
                assert shown >= min(natural, 0.85 * (min(c.width, 1500) - 48)), (c.width, src)
        shot = Path(c.screenshot)
        assert shot == tmp_path / f"report_{c.width}.png"
        with Image.open(shot) as im:
            assert im.size[0] == c.width and im.size[1] > 2000
    print(f"screenshots in {tmp_path}")


def test_check_report_sees_sideways_scrolling(tmp_path):
    """The check itself: a page with a fixed 3000 px table scrolls sideways."""
    _browser_or_fail()
    from wipservo.experiments.report_check import check_report

    Image.new("RGB", (50, 50)).save(tmp_path / "a.png")
    html = write_text(tmp_path / "wide.html", "<html><body><table style='width:3000px'>"
                      "<tr><td>x</td></tr></table><img src='a.png'><img src='missing.png'>"
                      "</body></html>")
    (c,) = check_report(html, widths=(1280,), screenshots=False)
    assert c.scroll_width > c.width == 1280 and not c.ok and c.screenshot is None
    assert [(s, n > 0) for s, _, n, _ in c.images] == [("a.png", True), ("missing.png", False)]


def test_reproduce_screenshots_flag(tmp_path, monkeypatch):
    """``wipservo reproduce --screenshots`` saves report_<width>.png beside the report."""
    _browser_or_fail()
    from click.testing import CliRunner

    import wipservo.experiments.reproduce as rp
    from wipservo.cli.main import cli

    def fake(out_dir, *, quick, progress, extended):
        progress("the report")
        _report(Path(out_dir))
        return {"claims": [], "figures": list(FIGURES), "wall_time_s": 1.0}

    monkeypatch.setattr(rp, "reproduce", fake)
    res = CliRunner().invoke(cli, ["reproduce", "--out", str(tmp_path), "--screenshots"],
                             catch_exceptions=False)
    assert res.exit_code == 0, res.output
    for w in (1024, 1280, 1920):
        assert f"report at {w} px: fits; {tmp_path / f'report_{w}.png'}" in res.stdout
        assert (tmp_path / f"report_{w}.png").stat().st_size > 10_000
