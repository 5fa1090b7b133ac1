"""The annulus task on rendered images beside the point model (issue 13 item 4)."""

from __future__ import annotations

import math

import numpy as np

from wipservo.experiments.rendered import estimate_errors, rendered_table, rendered_task


def test_estimate_errors_against_hand_computed_values():
    frames = {"beta": np.array([0.1, 0.2, np.nan]), "beta_true": np.array([0.0, 0.2, 0.1]),
              "r": np.array([2.0, 2.5, 3.0]), "r_true": np.array([2.0, 2.0, 3.0]),
              "theta_err": np.array([math.pi - 0.01, 0.0, 0.0]),
              "theta_err_true": np.array([-math.pi + 0.01, 0.0, np.nan]),
              "n_visible": np.array([5, 4, 5])}
    e = estimate_errors(frames)
    assert abs(e["rms_beta_error"] - np.sqrt(0.1**2 / 2)) < 1e-15
    assert abs(e["max_abs_beta_error"] - 0.1) < 1e-15
    assert e["max_abs_r_error"] == 0.5
    assert abs(e["max_abs_theta_error"] - 0.02) < 1e-12  # across the +-pi wrap
    assert e["frames"] == 3 and e["frames_dots_missing"] == 1


def test_short_rendered_task_statuses_are_honest():
    """3 s of the task: neither camera reaches the goal (timeout, not done); the printed
    plate seen from behind ends lost_landmark at once and says why."""
    out = rendered_task(("kinematic",), plate_plant="kinematic",
                        tables={"task": {"duration": 3.0}})
    by = {r["camera"]: r for r in out["rows"]}
    assert by["points"]["status"] == by["rendered"]["status"] == "timeout"
    assert by["rendered"]["max_abs_theta_error"] < 0.05
    plate = by["rendered, plate"]
    assert plate["status"] == "lost_landmark" and "behind the plate" in plate["message"]
    table = rendered_table(out["rows"])
    assert table.count("\n") == 1 + len(out["rows"])  # header, rule, one line a run


def test_pixel_std_does_not_apply_to_the_rendered_camera():
    import pytest

    from wipservo.experiments.study import run_study
    from wipservo.params import CameraParams, ImageParams, LandmarkParams, WIPParams
    from wipservo.sim import VisionNoise, VisualServoSource

    robot = WIPParams.segway_rmp200()
    with pytest.raises(ValueError, match="noise.pixel_std = 0.5: does not apply"):
        VisualServoSource(lambda m: None, CameraParams.for_robot(robot), LandmarkParams(),
                          robot, noise=VisionNoise(pixel_std=0.5),
                          image=ImageParams(model="rendered"))
    with pytest.raises(ValueError, match="background_level"):
        VisualServoSource(lambda m: None, CameraParams.for_robot(robot),
                          LandmarkParams(form="spheres", dot_reflectance=0.8), robot,
                          image=ImageParams(model="rendered", background_level=0.5))
    with pytest.raises(ValueError, match="perturbations.pixel_std: does not apply"):
        run_study("annulus", "kinematic", n_runs=2,
                  base={"camera.image": {"model": "rendered"}},
                  perturbations={"pixel_std": 0.5})


def test_camera_image_table_errors_name_the_table(tmp_path):
    from click.testing import CliRunner

    from wipservo.cli.main import cli

    run = CliRunner().invoke
    res = run(cli, ["run", "--scenario", "annulus", "--set", "camera.image.threshold=0"])
    assert res.exit_code == 2 and "--set camera.image.threshold = 0" in res.output
    res = run(cli, ["run", "--scenario", "annulus", "--set", "camera.image=3"])
    assert res.exit_code == 2 and "a table [camera.image]" in res.output
    f = tmp_path / "b.toml"
    f.write_text('scenario = "balance"\n[camera.image]\nmodel = "rendered"\n')
    res = run(cli, ["run", str(f)])
    assert res.exit_code == 2 and "[camera.image]: not a table" in res.output


def test_sweep_grid_takes_the_start_pseudo_axis_and_integer_fields():
    from wipservo.experiments.sweep import _point_base, parse_grid

    g = parse_grid(["start.rhodot0=0:1:2", "camera.image.supersample=1:4:2"])
    assert list(g) == ["start.rhodot0", "camera.image.supersample"]
    t = _point_base({}, {"camera.image.supersample": 4.0})
    assert t["camera.image"]["supersample"] == 4 and isinstance(
        t["camera.image"]["supersample"], int)


def test_timeout_says_when_theta_is_unknown():
    """The tracker is still acquiring after one frame (image noise assumed): the servo
    waits at rest, and the timeout says that theta was unknown, not only 'not reached'."""
    out = rendered_task(("kinematic",), plate_plant=None, tables={"task": {"duration": 0.01}})
    by = {r["camera"]: r for r in out["rows"]}
    assert by["rendered"]["status"] == "timeout"
    assert "theta unknown" in by["rendered"]["message"]
    assert "theta unknown" not in by["points"]["message"]  # noise-free: locked at once
