"""``linearize_ss``: the linearization as a python-control StateSpace with the paper's
state and input names; python-control's own LQR on it gives the project's gain."""

from __future__ import annotations

import numpy as np
import pytest

from wipservo import WIPParams
from wipservo.control.lqr import Q_DEFAULT, R_DEFAULT, LQRController
from wipservo.dynamics import linearize, linearize_ss

control = pytest.importorskip("control")


@pytest.mark.parametrize("preset", ["segway_rmp200", "pathak"])
def test_statespace_matches_linearize_and_names(preset):
    p = WIPParams.preset(preset)
    if preset == "pathak":  # the damping columns too
        p = p.replace(ground_damping=0.3, motor_damping=0.05)
    sys_ = linearize_ss(p)
    A, B = linearize(p)
    assert isinstance(sys_, control.StateSpace) and sys_.isctime()
    np.testing.assert_array_equal(np.asarray(sys_.A), A)
    np.testing.assert_array_equal(np.asarray(sys_.B), B)
    np.testing.assert_array_equal(np.asarray(sys_.C), np.eye(6))
    np.testing.assert_array_equal(np.asarray(sys_.D), np.zeros((6, 2)))
    assert sys_.state_labels == ["theta_rw", "dtheta_rw", "theta_lw", "dtheta_lw", "rho",
                                 "drho"]
    assert sys_.input_labels == ["tau_rw", "tau_lw"]
    assert sys_.output_labels == sys_.state_labels


def test_control_lqr_on_it_gives_the_project_gain():
    p = WIPParams.preset("segway_rmp200")
    K, _, _ = control.lqr(linearize_ss(p), Q_DEFAULT, R_DEFAULT)
    ours = LQRController(p).K
    np.testing.assert_allclose(np.asarray(K), ours, rtol=1e-9, atol=1e-9)


def test_bad_outputs():
    with pytest.raises(ValueError, match="outputs"):
        linearize_ss(WIPParams.preset("segway_rmp200"), outputs="y")
