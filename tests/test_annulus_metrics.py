"""The constraint metrics of the annulus task on constructed inputs (issue 10)."""

from __future__ import annotations

import numpy as np
import pytest

from wipservo.experiments.annulus import annulus_violation, dots_in_image
from wipservo.experiments.annulus_claims import criterion_c13
from wipservo.params import CameraParams

CAM = CameraParams()


def test_annulus_violation_both_ways():
    assert annulus_violation(np.array([1.5, 3.0, 4.5]), 1.5, 4.5) == 0.0
    assert annulus_violation(np.array([1.4, 3.0, 4.52]), 1.5, 4.5) == pytest.approx(0.1)
    assert annulus_violation(np.array([2.0, 4.75]), 1.5, 4.5) == pytest.approx(0.25)
    assert annulus_violation(np.array([]), 1.5, 4.5) == 0.0


def test_dots_in_image_counts_from_the_image_borders():
    h_lo, h_hi = CAM.h_limits
    n_lo, n_hi = CAM.n_limits
    fr = {"t": np.arange(3.0)}
    for i in range(5):
        fr[f"h{i}"] = np.array([0.0, 0.0, 0.0])
        fr[f"n{i}"] = np.array([0.0, 0.0, 0.0])
    fr["h1"][1] = h_hi + 1.0          # one dot right of the image
    fr["n2"][1] = n_lo - 1.0          # one above it
    fr["h3"][2] = np.nan              # behind the camera / not projected
    fr["h4"][2] = h_lo                # on the border counts as inside
    assert list(dots_in_image(fr, CAM)) == [5, 3, 4]


def test_criterion_c13_needs_all_dots_for_every_plant():
    # fov_kept per plant = all 5 dots in every frame; the centre dot alone is not enough
    assert criterion_c13({"kinematic": True, "lqr": True, "pfl": True}) == "reproduced"
    assert criterion_c13({"kinematic": True, "lqr": True, "pfl": False}) == "partial"
    assert criterion_c13({"kinematic": False, "lqr": False, "pfl": False}) == "not_reproduced"
