"""Building the built-in controllers from option tables (CLI, TOML, studies)."""

from __future__ import annotations

import numpy as np
import pytest

from wipservo.control import Q_DEFAULT, Q_MILD, LQRController, PFLController
from wipservo.experiments.controllers import make_controller, split_options
from wipservo.params import WIPParams

P = WIPParams.segway_rmp200()


def test_lqr_weights_and_diagonals():
    default = make_controller("lqr", P)
    assert isinstance(default, LQRController)
    np.testing.assert_array_equal(default.Q, Q_DEFAULT)
    mild = make_controller("lqr", P, {"weights": "mild"})
    np.testing.assert_array_equal(mild.Q, Q_MILD)
    diag = make_controller("lqr", P, {"Q_diag": [1, 1, 1, 1, 400, 4],
                                      "R_diag": [1 / 400, 1 / 400]})
    np.testing.assert_allclose(diag.K, default.K, rtol=1e-12)


def test_pfl_options_and_kinematic():
    c = make_controller("pfl", P, {"K1": 12.0, "k_rho": 0.2})
    assert isinstance(c, PFLController)
    assert make_controller("kinematic", P) is None


@pytest.mark.parametrize(("kind", "opts", "needle"), [
    ("lqr", {"K1": 3.0}, "K1"), ("pfl", {"reference": "velocity"}, "reference"),
    ("lqr", {"weights": "heavy"}, "weights"), ("kinematic", {"K1": 1.0}, "kinematic"),
    ("mpc", {}, "plant"),
])
def test_bad_options_name_the_key(kind, opts, needle):
    with pytest.raises(ValueError, match=needle):
        make_controller(kind, P, opts)


def test_split_options_shares_one_table():
    lqr, pfl = split_options({"reference": "velocity", "K1": 12.0})
    assert lqr == {"reference": "velocity"} and pfl == {"K1": 12.0}
    with pytest.raises(ValueError, match="Kx"):
        split_options({"Kx": 1})
