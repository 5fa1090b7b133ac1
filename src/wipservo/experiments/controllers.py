"""One way to build the built-in balance controllers from plain options (CLI, TOML, studies).

Option names are the controllers' own keyword arguments: for the LQR ``Q``, ``R`` (or
``Q_diag``, ``R_diag``), ``weights`` ("default" Bryson set of equations.md 4.3, or "mild"
Q = I, R = I), ``reference``, ``discrete``; for the PFL ``K1``, ``K2``, ``k_rho``,
``rho_max``, ``k_omega``, ``mode``, ``variant``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..control.lqr import Q_DEFAULT, Q_MILD, R_DEFAULT, R_MILD, LQRController
from ..control.pfl import PFLController
from ..errors import InputError
from ..params import WIPParams
from ..params._validate import check_unknown_keys
from ..params.declare import declared, param, validate

__all__ = ["LQROptions", "PFLOptions", "LQR_OPTIONS", "PFL_OPTIONS", "LQR_WEIGHTS",
           "make_controller", "split_options", "controller_tables", "controller_options"]



@dataclass(frozen=True)
class LQROptions:
    """The LQR's options (``[controller.lqr]``; equations.md 4.3), declared once."""

    weights: str = param("default", "weight set: default (Bryson, equations.md 4.3) or "
                         "mild (Q = I, R = I)", choices=("default", "mild"))
    Q: Any = param(None, "state weight matrix (overrides weights)", kind="matrix",
                   optional=True)
    R: Any = param(None, "input weight matrix (overrides weights)", kind="matrix",
                   optional=True)
    Q_diag: Any = param(None, "diagonal of Q", kind="reals", optional=True)
    R_diag: Any = param(None, "diagonal of R", kind="reals", optional=True)
    reference: str = param("integrated", "reference variant: integrated (tracking), "
                           "velocity, or literal (the paper's (7)/(9))",
                           choices=("integrated", "velocity", "literal"))
    discrete: bool = param(False, "discrete-time LQR at the control period")

    def __post_init__(self) -> None:
        validate(self, "controller.lqr")


@dataclass(frozen=True)
class PFLOptions:
    """The PFL's options (``[controller.pfl]``), declared once."""

    K1: float = param(10.0, "inner pitch-loop gain on rho", "1/s^2", perturb=True)
    K2: float = param(25.0, "inner pitch-loop gain on rho_dot", "1/s", perturb=True)
    k_rho: float = param(0.114, "outer velocity-loop gain: rho_d per m/s of speed error "
                         "", "rad s/m", perturb=True)
    rho_max: float = param(0.3, "limit of the commanded pitch", "rad", low=0.0,
                           high=math.pi / 2, high_open=True, perturb=True)
    k_omega: float = param(3.0, "yaw-rate loop gain", "1/s", low=0.0, high=1e9,
                           low_open=True, perturb=True)
    mode: str = param("velocity", "velocity (the outer loop) or zero_input",
                      choices=("velocity", "zero_input"))
    variant: str = param("exact", "exact, or paper_literal (the paper's printed law)",
                         choices=("exact", "paper_literal"))

    def __post_init__(self) -> None:
        validate(self, "controller.pfl")


LQR_OPTIONS = frozenset(declared(LQROptions))
PFL_OPTIONS = frozenset(declared(PFLOptions))
LQR_WEIGHTS = {"default": (Q_DEFAULT, R_DEFAULT), "mild": (Q_MILD, R_MILD)}


def split_options(options: Mapping[str, Any] | None) -> tuple[dict[str, Any], dict[str, Any]]:
    """Split a mixed option table into (LQR options, PFL options); unknown keys raise."""
    opts = dict(options or {})
    check_unknown_keys("controller", opts, set(LQR_OPTIONS | PFL_OPTIONS))
    return ({k: v for k, v in opts.items() if k in LQR_OPTIONS},
            {k: v for k, v in opts.items() if k in PFL_OPTIONS})


def controller_tables(tables: Mapping[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """(LQR options, PFL options) of a scenario's tables: the shared ``[controller]`` table
    (each key goes to the controller it belongs to) overridden by ``[controller.lqr]`` and
    ``[controller.pfl]``, so that one file runs on every plant with ``--plant``."""
    lqr, pfl = split_options(tables.get("controller"))
    lqr.update(tables.get("controller.lqr") or {})
    pfl.update(tables.get("controller.pfl") or {})
    return lqr, pfl


def controller_options(tables: Mapping[str, Any], plant: str) -> dict[str, Any] | None:
    """The balance-controller options of ``plant`` from a scenario's tables
    (:func:`controller_tables`; ``None`` for the kinematic plant or none given)."""
    lqr, pfl = controller_tables(tables)
    own = {"lqr": lqr, "pfl": pfl}.get(plant, {})
    return own or None


def make_controller(kind: str, params: WIPParams, options: Mapping[str, Any] | None = None,
                    control_dt: float = 1e-3) -> LQRController | PFLController | None:
    """The balance controller ``kind`` ("lqr", "pfl"; ``None`` for "kinematic").

    Options meant for the other controller are an error, so that a typo never passes
    silently; use :func:`split_options` to share one table between both.
    """
    opts = dict(options or {})
    if kind == "kinematic":
        if opts:
            raise InputError(f"controller: the kinematic plant takes no options, got {opts}")
        return None
    if kind == "lqr":
        check_unknown_keys("controller (lqr)", opts, set(LQR_OPTIONS))
        LQROptions(**opts)  # the declared ranges
        wname = opts.pop("weights", "default")
        if wname not in LQR_WEIGHTS:
            raise InputError(f"controller.weights = {wname!r}: allowed "
                             f"{', '.join(LQR_WEIGHTS)}")
        Q, R = LQR_WEIGHTS[wname]
        if "Q_diag" in opts:
            opts["Q"] = np.diag(np.asarray(opts.pop("Q_diag"), dtype=float))
        if "R_diag" in opts:
            opts["R"] = np.diag(np.asarray(opts.pop("R_diag"), dtype=float))
        opts.setdefault("Q", Q)
        opts.setdefault("R", R)
        return LQRController(params, dt=control_dt, **opts)
    if kind == "pfl":
        check_unknown_keys("controller (pfl)", opts, set(PFL_OPTIONS))
        PFLOptions(**opts)  # the declared ranges
        return PFLController(params, **opts)
    raise InputError(f"plant = {kind!r}: allowed kinematic, lqr, pfl")
