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
