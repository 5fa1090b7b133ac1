"""One way to build the built-in balance controllers from plain options (CLI, TOML, studies).

Option names are the controllers' own keyword arguments: for the LQR ``Q``, ``R`` (or
``Q_diag``, ``R_diag``), ``weights`` ("default" Bryson set of equations.md 4.3, or "mild"
Q = I, R = I), ``reference``, ``discrete``; for the PFL ``K1``, ``K2``, ``k_rho``,
``rho_max``, ``k_omega``, ``mode``, ``variant``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from ..control.lqr import Q_DEFAULT, Q_MILD, R_DEFAULT, R_MILD, LQRController
from ..control.pfl import PFLController
from ..params import WIPParams
from ..params._validate import check_unknown_keys

__all__ = ["LQR_OPTIONS", "PFL_OPTIONS", "LQR_WEIGHTS", "make_controller", "split_options",
           "controller_tables", "controller_options"]

LQR_OPTIONS = frozenset({"Q", "R", "Q_diag", "R_diag", "weights", "reference", "discrete"})
PFL_OPTIONS = frozenset({"K1", "K2", "k_rho", "rho_max", "k_omega", "mode", "variant"})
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
            raise ValueError(f"controller: the kinematic plant takes no options, got {opts}")
        return None
    if kind == "lqr":
        check_unknown_keys("controller (lqr)", opts, set(LQR_OPTIONS))
        wname = opts.pop("weights", "default")
        if wname not in LQR_WEIGHTS:
            raise ValueError(f"controller.weights = {wname!r}: allowed "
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
        return PFLController(params, **opts)
    raise ValueError(f"plant = {kind!r}: allowed kinematic, lqr, pfl")
