"""Linearization about the upright equilibrium, the paper's eq. (4) (equations.md 1.8)."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import InputError
from ..params import WIPParams
from .wip import generalized_forces

__all__ = ["linearize", "linearize_ss", "LINEAR_STATE_NAMES", "LINEAR_INPUT_NAMES"]

LINEAR_STATE_NAMES = ("theta_rw", "dtheta_rw", "theta_lw", "dtheta_lw", "rho", "drho")
LINEAR_INPUT_NAMES = ("tau_rw", "tau_lw")


def linearize(p: WIPParams) -> tuple[np.ndarray, np.ndarray]:
    """State-space (A, B) of the paper's eq. (4) at q = 0, qdot = 0.

    State X = [theta_rw, dtheta_rw, theta_lw, dtheta_lw, rho, drho], input
    u = [tau_rw, tau_lw]. The entries a1, a2, b1, b2, b3 are the closed forms of
    equations.md 1.8 (``WIPParams.linear_coefficients``). With the optional damping of
    1.7 the velocity columns gain the (exactly linear) damping terms, mapped through the
    same upright mass matrix.

    Returns
    -------
    A : ndarray, shape (6, 6)
    B : ndarray, shape (6, 2)
    """
    k = p.linear_coefficients()
    a1, a2, b1, b2, b3 = k["a1"], k["a2"], k["b1"], k["b2"], k["b3"]
    A = np.zeros((6, 6))
    A[0, 1] = A[2, 3] = A[4, 5] = 1.0
    A[1, 4] = A[3, 4] = a1
    A[5, 4] = a2
    B = np.array([[0, 0], [b1, b2], [0, 0], [b2, b1], [0, 0], [b3, b3]], dtype=float)
    if p.ground_damping or p.motor_damping:
        A[:, [1, 3, 5]] += _damping_columns(p)
    return A, B


def linearize_ss(p: WIPParams, outputs: str = "state") -> Any:
    """The linearization (:func:`linearize`) as a python-control ``StateSpace``.

    States ``theta_rw, dtheta_rw, theta_lw, dtheta_lw, rho, drho`` [rad, rad/s] and inputs
    ``tau_rw, tau_lw`` [N m] are named (:data:`LINEAR_STATE_NAMES`,
    :data:`LINEAR_INPUT_NAMES`), so ``control.lqr(sys, Q, R)`` and interconnections by
    name work on it. Needs python-control (``pip install 'wipservo[control]'``).

    Parameters
    ----------
    p : WIPParams
        Robot parameters.
    outputs : {"state"}
        The outputs: the full state (C = I, D = 0), named like the states.

    Returns
    -------
    control.StateSpace
        Continuous time, name ``"wip_linear"``.

    Raises
    ------
    MissingDependencyError
        Without python-control.
    """
    from .._optional import require

    if outputs != "state":
        raise InputError(f"outputs = {outputs!r}: allowed 'state'")
    ct = require("control", "linearize_ss (a python-control StateSpace)")
    A, B = linearize(p)
    n, m = B.shape
    return ct.ss(A, B, np.eye(n), np.zeros((n, m)), name="wip_linear",
                 states=list(LINEAR_STATE_NAMES), inputs=list(LINEAR_INPUT_NAMES),
                 outputs=list(LINEAR_STATE_NAMES))


def _damping_columns(p: WIPParams) -> np.ndarray:
    """d(X_dot)/d(dtheta_rw, dtheta_lw, drho) from damping alone, at the upright state."""
    pa = p.as_array()
    R, W = p.wheel_radius, p.track_width
    m0 = np.array([[p.m_x, p.body_mass * p.com_height], [p.body_mass * p.com_height, p.I_p]])
    m0inv = np.linalg.inv(m0)
    cols = np.zeros((6, 3))
    # unit wheel/pitch rates -> (v, omega, rhodot); the forces are linear in these
    for j, (dr, dl, drho) in enumerate(((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))):
        v, omega = 0.5 * R * (dl + dr), R * (dr - dl) / W
        f_v, f_w, f_rho = generalized_forces(pa, v, omega, drho, 0.0, 0.0)
        vdot, rhoddot = m0inv @ np.array([f_v, f_rho])
        wdot = f_w / p.I_psi0
        cols[1, j] = (vdot + 0.5 * W * wdot) / R
        cols[3, j] = (vdot - 0.5 * W * wdot) / R
        cols[5, j] = rhoddot
    return cols
