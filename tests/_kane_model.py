"""An independent WIP model built with sympy.physics.mechanics (Kane's method).

This is the second formulation the dynamics tests compare against. It shares nothing with
``wipservo.dynamics`` except the conventions of equations.md 0:

* frames: N (world, z up), B = N rotated by psi about N.z (yaws, does not pitch),
  C = B rotated by rho about B.y (the pitched chassis), and each wheel frame = B rotated by
  theta_i about B.y (so theta_i is measured from the non-pitching frame);
* bodies: chassis (mass M_b, central inertia diag(I_x, I_rho, I_z) in C, CoM at L along
  C.z above the axle midpoint), two wheels (mass M_w, inertia J_w about the axle and K_w
  about diameters) centred at +-W/2 along B.y (left = +);
* constraints: the material point of each wheel touching the flat ground has zero velocity
  (two rolling and one independent lateral no-slip equation; the second lateral one is the
  same equation);
* loads: gravity, the motor torque beta*tau_i on wheel i about +B.y with the reaction on the
  chassis, motor viscous friction -b_m * (theta_i - rho)' on the wheel (reaction on the
  chassis), ground viscous friction -b_g * theta_i' on the wheel (reaction on the ground).

Coordinates q = [x, y, psi, rho, theta_lw, theta_rw], speeds u = q' with the independent
speeds [rho', theta_lw', theta_rw'].
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import sympy as sp
from sympy.physics import mechanics as me

__all__ = ["KaneModel", "kane_model", "param_vector"]

# Order of the numeric parameter vector the lambdified functions take.
PARAM_NAMES = (
    "body_mass", "wheel_mass", "com_height", "wheel_radius", "track_width", "inertia_roll",
    "inertia_pitch", "inertia_yaw", "wheel_inertia_axle", "wheel_inertia_diameter", "gravity",
    "motor_gain", "ground_damping", "motor_damping",
)


def param_vector(p: object) -> np.ndarray:
    """The raw fields of a ``WIPParams``-like object in ``PARAM_NAMES`` order."""
    return np.array([float(getattr(p, n)) for n in PARAM_NAMES])


@dataclass(frozen=True)
class KaneModel:
    """Lambdified Kane model.

    Attributes
    ----------
    mass : callable
        ``mass(q, u, par, tau) -> (6, 6)`` matrix of the speed derivatives: the three
        dynamical equations plus the three differentiated velocity constraints.
    forcing : callable
        ``forcing(q, u, par, tau) -> (6, 1)`` right-hand side, so ``mass @ u' = forcing``.
    dependent : callable
        ``dependent(q, u_ind, par) -> (3,)`` dependent speeds [x', y', psi'] that satisfy the
        velocity constraints for the independent speeds [rho', theta_lw', theta_rw'].
    energy : callable
        ``energy(q, u, par) -> float`` total T + V of the rigid bodies.
    """

    mass: Callable[..., np.ndarray]
    forcing: Callable[..., np.ndarray]
    dependent: Callable[..., np.ndarray]
    energy: Callable[..., float]

    def accelerations(
        self, q: np.ndarray, u_ind: np.ndarray, par: np.ndarray, tau: tuple[float, float]
    ) -> tuple[float, float, float]:
        """(v', omega', rho'') at the state, the dependent speeds filled in.

        v' is taken as R (theta_lw'' + theta_rw'') / 2; omega' = psi''.
        """
        u = self.full_speeds(q, u_ind, par)
        m = np.asarray(self.mass(q, u, par, tau), dtype=float)
        f = np.asarray(self.forcing(q, u, par, tau), dtype=float).ravel()
        ud = np.linalg.solve(m, f)
        R = par[PARAM_NAMES.index("wheel_radius")]
        return 0.5 * R * (ud[4] + ud[5]), ud[2], ud[3]

    def full_speeds(self, q: np.ndarray, u_ind: np.ndarray, par: np.ndarray) -> np.ndarray:
        """All six coordinate rates [x', y', psi', rho', theta_lw', theta_rw']."""
        dep = np.asarray(self.dependent(q, u_ind, par), dtype=float).ravel()
        return np.array([dep[0], dep[1], dep[2], u_ind[0], u_ind[1], u_ind[2]])


@functools.lru_cache(maxsize=1)
def kane_model() -> KaneModel:
    """Build (once per process) and lambdify the Kane model."""
    t = me.dynamicsymbols._t
    x, y, psi, rho, thl, thr = me.dynamicsymbols("x y psi rho theta_l theta_r")
    ux, uy, upsi, urho, ul, ur = me.dynamicsymbols("u_x u_y u_psi u_rho u_l u_r")
    q = [x, y, psi, rho, thl, thr]
    u = [ux, uy, upsi, urho, ul, ur]
    par = sp.symbols("M_b M_w L R W I_x I_rho I_z J_w K_w g beta b_g b_m", real=True)
    Mb, Mw, L, R, W, Ix, Ir, Iz, Jw, Kw, g, beta, bg, bm = par
    tau_l, tau_r = sp.symbols("tau_l tau_r", real=True)

    N = me.ReferenceFrame("N")
    B = N.orientnew("B", "Axis", [psi, N.z])
    C = B.orientnew("C", "Axis", [rho, B.y])
    WL = B.orientnew("WL", "Axis", [thl, B.y])
    WR = B.orientnew("WR", "Axis", [thr, B.y])
    B.set_ang_vel(N, upsi * N.z)
    C.set_ang_vel(B, urho * B.y)
    WL.set_ang_vel(B, ul * B.y)
    WR.set_ang_vel(B, ur * B.y)

    O = me.Point("O")
    O.set_vel(N, 0)
    A = O.locatenew("A", x * N.x + y * N.y + R * N.z)  # axle midpoint
    A.set_vel(N, ux * N.x + uy * N.y)
    Gb = A.locatenew("Gb", L * C.z)
    Gb.v2pt_theory(A, N, C)
    cl = A.locatenew("cl", W / 2 * B.y)
    cr = A.locatenew("cr", -W / 2 * B.y)
    cl.v2pt_theory(A, N, B)
    cr.v2pt_theory(A, N, B)
    # material contact points of the wheels (fixed in the wheel frames)
    kl = cl.locatenew("kl", -R * N.z)
    kr = cr.locatenew("kr", -R * N.z)
    kl.v2pt_theory(cl, N, WL)
    kr.v2pt_theory(cr, N, WR)

    vkl, vkr = kl.vel(N), kr.vel(N)
    constraints = [vkl.dot(B.x), vkr.dot(B.x), vkl.dot(B.y)]
    # the fourth horizontal component is redundant: check it is the same equation
    assert sp.simplify(vkr.dot(B.y) - vkl.dot(B.y)) == 0

    chassis = me.RigidBody("chassis", Gb, C, Mb, (me.inertia(C, Ix, Ir, Iz), Gb))
    wheel_l = me.RigidBody("wheel_l", cl, WL, Mw, (me.inertia(WL, Kw, Jw, Kw), cl))
    wheel_r = me.RigidBody("wheel_r", cr, WR, Mw, (me.inertia(WR, Kw, Jw, Kw), cr))
    bodies = [chassis, wheel_l, wheel_r]

    motor_l = beta * tau_l - bm * (ul - urho)
    motor_r = beta * tau_r - bm * (ur - urho)
    loads = [
        (Gb, -Mb * g * N.z),
        (cl, -Mw * g * N.z),
        (cr, -Mw * g * N.z),
        (WL, (motor_l - bg * ul) * B.y),
        (WR, (motor_r - bg * ur) * B.y),
        (C, -(motor_l + motor_r) * B.y),
    ]

    kd = [qi.diff(t) - ui for qi, ui in zip(q, u, strict=True)]
    kane = me.KanesMethod(
        N, q_ind=q, u_ind=[urho, ul, ur], kd_eqs=kd, u_dependent=[ux, uy, upsi],
        velocity_constraints=constraints,
    )
    kane.kanes_equations(bodies, loads)

    mass = kane.mass_matrix
    forcing = kane.forcing
    # mass/forcing may contain q' through the kinematic equations: replace by u
    qd_to_u = dict(zip([qi.diff(t) for qi in q], u, strict=True))
    mass = mass.subs(qd_to_u)
    forcing = forcing.subs(qd_to_u)

    # dependent speeds from the constraints (linear in u)
    sol = sp.solve(constraints, [ux, uy, upsi], dict=True)[0]
    dep = sp.Matrix([sol[ux], sol[uy], sol[upsi]])

    # energy of the bodies (T + V), from their own kinetic energies
    T = sum(b.kinetic_energy(N) for b in bodies)
    V = Mb * g * Gb.pos_from(O).dot(N.z)
    E = (T + V).subs(qd_to_u)

    # plain symbols for lambdify
    qs = sp.symbols("q0:6", real=True)
    us = sp.symbols("u0:6", real=True)
    rep = dict(zip(q + u, list(qs) + list(us), strict=True))
    uind = [us[3], us[4], us[5]]
    # the mass matrix columns follow kane.u = u_ind + u_dep: reorder to the u order above
    perm = [u.index(ui) for ui in kane.u]
    assert perm == [3, 4, 5, 0, 1, 2]
    mass = mass[:, perm]
    args = (qs, us, par, (tau_l, tau_r))
    f_mass = sp.lambdify(args, mass.xreplace(rep), modules="numpy", cse=True)
    f_forcing = sp.lambdify(args, forcing.xreplace(rep), modules="numpy", cse=True)
    f_dep = sp.lambdify((qs, uind, par), dep.xreplace(rep), modules="numpy", cse=True)
    f_energy = sp.lambdify((qs, us, par), E.xreplace(rep), modules="numpy", cse=True)
    return KaneModel(mass=f_mass, forcing=f_forcing, dependent=f_dep, energy=f_energy)
