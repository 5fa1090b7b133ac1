"""The switched visual-servo controller around a landmark (equations.md 6.3-6.5).

A hybrid automaton with modes ROT (rotate in place to a target bearing), SPIRAL (drive
along a fixed-bearing logarithmic spiral, forward inward or backward outward), FINAL
(radial approach with the landmark centred) and DONE. The robot zig-zags around the
landmark inside the annulus [r_min, r_max] while the landmark bearing never leaves
[-beta_bar, beta_bar], beta_bar = max(|beta_0|, beta_s) < half field of view (6.5).

The per-frame law is the pure function :func:`servo_law`, on floats and two small
arrays (gains ``g`` and mode memory ``m``), so that it can be compiled unchanged.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from .._jitable import jitable
from ..errors import InputError
from ..params._validate import check_real, check_unknown_keys
from ..params.declare import param, validate

__all__ = ["ServoParams", "SwitchedServoController", "ServoMeasurement", "ServoOutput",
           "servo_law", "MODE_NAMES", "ROT", "SPIRAL", "FINAL", "DONE", "GUARDS",
           "N_GAINS", "N_MEM"]

ROT, SPIRAL, FINAL, DONE = 0, 1, 2, 3
#: ACQUIRE is not a mode of the automaton: the loop turns toward the landmark centre while
#: the angular position is unknown (:func:`acquire_law`), before the servo's first call.
ACQUIRE = 4
MODE_NAMES = ("ROT", "SPIRAL", "FINAL", "DONE", "ACQUIRE")

GUARDS = ("paper", "predictive")
GUARD_PAPER, GUARD_PREDICTIVE = 0, 1

# gain-array layout
G_BETA_S, G_RMIN, G_RMAX, G_RSTAR, G_V0, G_WMAX, G_KB, G_KR = range(8)
G_EPS_B, G_EPS_R, G_EPS_TH, G_DWELL = range(8, 12)
# done tolerance on theta_tilde; guard kind (GUARD_*); predictive guard's stopping time
# [s] (stopping distance per unit speed), fixed radial pad [m] and the speed below which
# the robot counts as stopped [m/s], yaw lag of the balance controller's closed loop [s]
G_EPS_TH_DONE, G_GUARD, G_T_STOP, G_R_PAD, G_V_STOP, G_T_YAW = range(12, 18)
# rest bounds of DONE on the measured speed [m/s] and yaw rate [rad/s], settle time [s]
G_V_REST, G_W_REST, G_SETTLE = range(18, 21)
N_GAINS = 21
# mode-memory layout: current mode, target bearing, direction d, mode after ROT,
# travel direction sigma, time the mode was entered, number of switches, initialised flag,
# unwrapped theta_tilde (continuous across +-pi), bearing and time of the previous frame,
# start of the current settle window in the goal tolerances (-1: none), first instant
# inside the goal tolerances (the paper's DONE instant; -1: not yet), the sums of the
# measured v and omega over the settle window and its frame count
(M_MODE, M_BETA_T, M_D, M_NEXT, M_SIGMA, M_T_ENTER, M_SWITCHES, M_INIT, M_TH_UNW,
 M_BETA_PREV, M_T_PREV, M_T_SETTLE, M_T_GOAL, M_SUM_V, M_SUM_W, M_N_SETTLE) = range(16)
N_MEM = 16


@dataclass(frozen=True)
class ServoParams:
    """Gains and geometry of the switched controller (defaults: equations.md 6.4): the
    ``[servo]`` table, declared once below (``beta_s_deg`` is accepted for ``beta_s``).

    ``guard = "paper"`` keeps the kinematic switching rules of equations.md 6.4 (the
    faithful controller); ``"predictive"`` (beyond the paper) ends the spirals, and counts
    the goal bearing as reached, when the *predicted* stopping point of the balancing
    robot reaches the boundary / theta* (:func:`servo_law`); ROT then hands over only
    once the robot has stopped (|v| < v_stop). ``stop_time`` and ``yaw_lag`` are
    identified from the balance controller's closed loop
    (:func:`wipservo.experiments.annulus.guard_model`) unless given. DONE needs
    |e_r| < eps_r, |e_beta| < eps_beta, |e_theta| < eps_theta_done and the robot at rest
    (mean measured |v| < v_rest, |omega| < omega_rest over settle_time); a FINAL that
    converges in r and beta away from theta* re-plans (ROT -> SPIRAL).
    """

    beta_s: float = param(math.radians(25.0), "spiral bearing (below the camera's half "
                          "field of view)", "rad", low=0.0, high=math.pi / 2, low_open=True,
                          high_open=True, perturb=True)
    r_min: float = param(1.5, "inner annulus radius", "m", low=0.0, high=1e4, low_open=True,
                         perturb=True)
    r_max: float = param(4.5, "outer annulus radius (above r_min)", "m", low=0.0, high=1e4,
                         low_open=True, perturb=True)
    r_star: float = param(2.5, "goal distance from the landmark, between r_min and r_max", "m",
                          low=0.0, high=1e4, low_open=True, perturb=True)
    v0: float = param(0.4, "spiral speed", "m/s", low=0.0, high=1e3, low_open=True,
                      perturb=True)
    omega_max: float = param(1.0, "yaw-rate command limit", "rad/s", low=0.0, high=1e3,
                             low_open=True, perturb=True)
    k_beta: float = param(2.0, "bearing gain", "1/s", low=0.0, high=1e4, low_open=True,
                          perturb=True)
    k_r: float = param(0.5, "radial gain of the final approach", "1/s", low=0.0, high=1e4,
                       low_open=True, perturb=True)
    eps_beta: float = param(0.01, "bearing switching tolerance", "rad", low=0.0, high=10.0,
                            low_open=True, perturb=True)
    eps_r: float = param(0.01, "range switching tolerance", "m", low=0.0, high=100.0,
                         low_open=True, perturb=True)
    eps_theta: float = param(1e-3, "angular-position switching tolerance", "rad", low=0.0,
                             high=10.0, low_open=True, perturb=True)
    dwell: float = param(0.0, "minimum time in a mode before a guard may fire", "s",
                         low=0.0, high=1e4, perturb=True)
    final: str = param("A", "FINAL variant: A radial approach, B h-only two-dot IBVS "
                       "(equations.md 5.5)", choices=("A", "B"))
    k_ibvs: float = param(0.5, "gain of the FINAL variant B", "1/s", low=0.0, high=1e4,
                          low_open=True, perturb=True)
    radius_margin: float = param(0.0, "stopping-distance margin: the spirals switch at "
                                 "r_min + margin and r_max - margin (equations.md 6.6; "
                                 "below half the annulus width)", "m", low=0.0, high=1e3,
                                 perturb=True)
    eps_theta_done: float = param(0.05, "DONE tolerance on |theta_tilde|", "rad", low=0.0,
                                  high=10.0, low_open=True, perturb=True)
    guard: str = param("paper", "switching rules: paper (equations.md 6.4) or predictive "
                       "(the predicted stopping point, beyond the paper)",
                       choices=GUARDS)
    stop_time: float = param(0.0, "predictive guard: stopping distance per unit speed, "
                             "D = stop_time |v| (stop_time, stop_pad and yaw_lag all 0: "
                             "identified from the balance loop; 0 for the unicycle)", "s",
                             low=0.0, high=1e3, perturb=True)
    stop_pad: float = param(0.0, "predictive guard: fixed radial pad added to D", "m",
                            low=0.0, high=1e3, perturb=True)
    v_stop: float = param(0.02, "predictive guard: speed below which ROT counts the robot "
                          "as stopped", "m/s", low=0.0, high=1e3, low_open=True,
                          perturb=True)
    yaw_lag: float = param(0.0, "predictive guard: effective lag of the yaw-rate loop, "
                           "for the bearing's phase lead", "s", low=0.0, high=1e3,
                           perturb=True)
    v_rest: float = param(0.01, "DONE: mean measured |v| below this over settle_time",
                          "m/s", low=0.0, high=1e3, low_open=True, perturb=True)
    omega_rest: float = param(0.02, "DONE: mean measured |omega| below this over "
                              "settle_time", "rad/s", low=0.0, high=1e3, low_open=True,
                              perturb=True)
    settle_time: float = param(0.5, "DONE: length of the rest window inside the goal "
                               "tolerances", "s", low=0.0, high=1e4, perturb=True)

    def __post_init__(self) -> None:
        validate(self)
        o = "ServoParams"
        if not self.r_max > self.r_min:
            raise InputError(f"{o}.r_max = {self.r_max!r}: out of range, allowed "
                             f"> r_min = {self.r_min:g}")
        if not self.r_min <= self.r_star <= self.r_max:
            raise InputError(f"{o}.r_star = {self.r_star!r}: out of range, allowed "
                             f"in [r_min, r_max] = [{self.r_min:g}, {self.r_max:g}]")
        half = 0.5 * (self.r_max - self.r_min)
        if not self.radius_margin < half:
            raise InputError(f"{o}.radius_margin = {self.radius_margin!r}: out of range, "
                             f"allowed in [0, {half:g}) (half the annulus width)")

    def replace(self, **changes: Any) -> ServoParams:
        """A validated copy with some fields changed."""
        check_unknown_keys("ServoParams", changes, {f.name for f in dataclasses.fields(self)})
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """The fields as a dict."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ServoParams:
        """Build from a dict (angles in radians; ``beta_s_deg`` accepted); unknown keys raise."""
        data = dict(data)
        if "beta_s_deg" in data:
            data["beta_s"] = math.radians(check_real("ServoParams", "beta_s_deg",
                                                     data.pop("beta_s_deg")))
        check_unknown_keys("ServoParams", data, {f.name for f in dataclasses.fields(cls)})
        return cls(**data)

    def gains(self) -> np.ndarray:
        """The flat gain array used by :func:`servo_law`."""
        g = np.empty(N_GAINS)
        g[:] = [self.beta_s, self.switch_r_min, self.switch_r_max, self.r_star, self.v0,
                self.omega_max,
                self.k_beta, self.k_r, self.eps_beta, self.eps_r, self.eps_theta, self.dwell,
                self.eps_theta_done, float(GUARDS.index(self.guard)), self.stop_time,
                self.stop_pad, self.v_stop, self.yaw_lag, self.v_rest, self.omega_rest,
                self.settle_time]
        return g

    @property
    def switch_r_min(self) -> float:
        """Radius where an inward spiral ends, r_min + radius_margin [m]."""
        return self.r_min + self.radius_margin

    @property
    def switch_r_max(self) -> float:
        """Radius where an outward spiral ends, r_max - radius_margin [m]."""
        return self.r_max - self.radius_margin

    @property
    def leg_progress(self) -> float:
        """Angular progress of one full spiral leg tan(beta_s) ln(r_max/r_min) [rad] (6.2),
        with the switching radii."""
        return math.tan(self.beta_s) * math.log(self.switch_r_max / self.switch_r_min)

    def max_legs(self, theta_err0: float) -> int:
        """Bound on the number of spiral legs, ceil(|theta_err0| / leg) + 1 (6.5)."""
        return math.ceil(abs(theta_err0) / self.leg_progress) + 1


@jitable
def _sat(x: float, lim: float) -> float:
    return lim if x > lim else (-lim if x < -lim else x)


@jitable
def _wrap(a: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    return a - 2.0 * math.pi * math.floor((a + math.pi) / (2.0 * math.pi))


@jitable
def _enter(m: np.ndarray, mode: int, t: float) -> None:
    m[M_MODE] = mode
    m[M_T_ENTER] = t
    m[M_SWITCHES] += 1.0


@jitable
def _plan(m: np.ndarray, g: np.ndarray, t: float, r: float, theta_err: float) -> None:
    """(Re-)initialise: direction sigma = -sign(theta_tilde), then ROT -> SPIRAL or FINAL (6.4)."""
    m[M_INIT] = 1.0
    m[M_TH_UNW] = theta_err
    sigma = -1.0 if theta_err > 0.0 else 1.0
    m[M_SIGMA] = sigma
    if abs(theta_err) <= g[G_EPS_TH]:
        m[M_BETA_T], m[M_NEXT] = 0.0, FINAL
    else:
        d = 1.0 if r > 0.5 * (g[G_RMIN] + g[G_RMAX]) else -1.0
        m[M_D], m[M_BETA_T], m[M_NEXT] = d, d * sigma * g[G_BETA_S], SPIRAL
    _enter(m, ROT, t)


@jitable
def _goal_rule(g: np.ndarray, m: np.ndarray, t: float, beta: float, r: float,
               theta_err: float, v_meas: float, omega_meas: float) -> int:
    """The FINAL -> DONE rule (equations.md 6.4, with rest): 0 go on, 1 DONE, 2 re-plan.

    In the goal tolerances (|r - r*| < eps_r, |beta| < eps_beta) with |theta_tilde| <
    eps_theta_done, the first such instant is kept (``M_T_GOAL``: the paper's DONE
    instant) and a settle window opens; DONE once the window has lasted settle_time with
    every frame inside the tolerances and the robot at rest over it: the *mean* measured
    |v| < v_rest and |omega| < omega_rest (the distance and turn travelled over the
    window, as odometry gives them: a per-frame test would read wheel-rate noise as
    motion). A window that ends moving opens the next; leaving the tolerances closes it.
    With theta_tilde outside its tolerance there, the approach ended on the wrong side:
    re-plan.
    """
    if abs(r - g[G_RSTAR]) < g[G_EPS_R] and abs(beta) < g[G_EPS_B]:
        if not abs(theta_err) < g[G_EPS_TH_DONE]:
            m[M_T_SETTLE] = -1.0
            return 2
        if m[M_T_GOAL] < 0.0:
            m[M_T_GOAL] = t
        if m[M_T_SETTLE] < 0.0:
            m[M_T_SETTLE] = t
            m[M_SUM_V], m[M_SUM_W], m[M_N_SETTLE] = 0.0, 0.0, 0.0
            return 0
        m[M_SUM_V] += v_meas
        m[M_SUM_W] += omega_meas
        m[M_N_SETTLE] += 1.0
        if t - m[M_T_SETTLE] >= g[G_SETTLE] - 1e-12:
            n = m[M_N_SETTLE]
            if abs(m[M_SUM_V] / n) < g[G_V_REST] and abs(m[M_SUM_W] / n) < g[G_W_REST]:
                return 1
            m[M_T_SETTLE] = t  # still moving: the next window starts now
            m[M_SUM_V], m[M_SUM_W], m[M_N_SETTLE] = 0.0, 0.0, 0.0
        return 0
    m[M_T_SETTLE] = -1.0
    return 0


@jitable
def acquire_law(g: np.ndarray, beta: float) -> tuple[float, float]:
    """While the angular position is unknown (the tracker has no lock: corner dots outside
    the image), turn in place toward the landmark centre: v = 0, omega = sat(k_beta beta,
    omega_max) (equations.md 6.4, ACQUIRE). Bounded by omega_max, it ends once beta ~ 0,
    where the whole landmark is in the image and the tracker can lock."""
    return 0.0, _sat(g[G_KB] * beta, g[G_WMAX])


@jitable
def servo_law(g: np.ndarray, m: np.ndarray, t: float, beta: float, r: float,
              theta_err: float, v_meas: float, omega_meas: float) -> tuple[float, float]:
    """One frame of the switched controller: update the mode memory ``m``, return (v, omega).

    Modes and laws are those of equations.md 6.3; the switching logic is 6.4 with two
    changes that apply to both guards:

    * the progress guard (i) uses the *unwrapped* angular error theta_u, accumulated as
      theta_u <- theta_u + wrap(theta_tilde - theta_u), so a crossing of theta_tilde over
      +-pi (the start opposite the goal, where a small backward motion flips the sign)
      never reads as "theta* reached";
    * FINAL -> DONE needs |r - r*| < eps_r, |beta| < eps_beta and
      |theta_tilde| < eps_theta_done, *and the robot at rest*: measured |v| < v_rest and
      |omega| < omega_rest held for settle_time (:func:`_goal_rule`; the FINAL law acts
      meanwhile, so a stop that carries the robot out of tolerance is corrected); a FINAL
      converged in r and beta with theta_tilde outside the tolerance re-plans (ROT ->
      SPIRAL) instead of ending.

    With ``guard = "predictive"`` (beyond the paper) the balancing robot's stopping
    distance after a stop command, D = T_stop |v_meas| + r_pad (T_stop identified from
    the balance controller's closed loop, r_pad its inverse-response excursion plus a
    pad), is anticipated: an inward spiral ends when r - D <= r_min, an outward one when
    r + D >= r_max, and (i) fires when sigma (theta_u + T_stop v_meas sin(beta) / r) >= 0
    (theta-dot = v sin(beta) / r, 6.2, integrated over the stop). ROT hands over only
    when also |v_meas| < v_stop, so each spiral starts from rest, on its fixed-bearing
    curve. The bearing laws act on the predicted bearing b = beta + T_yaw beta-dot
    (T_yaw: the yaw-rate loop's lag): with a first-order yaw lag T_yaw
    omega-dot = omega_d - omega and ROT's omega_d = k_beta (b - beta_t), the bearing
    error e obeys T_yaw e'' + (1 + k_beta T_yaw) e' + k_beta e = 0, whose roots
    -k_beta and -1/T_yaw are real: no overshoot of beta_t, so |beta| stays <= beta_s
    as in 6.5 (without the lead, T_yaw e'' + e' + k_beta e = 0 overshoots by ~9 % of the
    2 beta_s rotation for the PFL). With |beta| <= beta_s and r >= r_min - 0.05 the
    outer landmark dots stay within beta_s + atan(size / (2 r)) of the image centre.

    Parameters
    ----------
    g : ndarray
        Gains (:meth:`ServoParams.gains`), length ``N_GAINS``.
    m : ndarray
        Mode memory, length ``N_MEM``, zeros before the first frame (updated in place).
    t : float
        Time [s].
    beta : float
        Landmark bearing, CCW from the heading [rad] (from the image: beta = -atan(h/lambda)).
    r : float
        Range to the landmark [m].
    theta_err : float
        Angular position error wrap(theta - theta*) around the landmark [rad].
    v_meas : float
        Measured forward speed [m/s] (wheel odometry).
    omega_meas : float
        Measured yaw rate [rad/s] (wheel odometry); DONE's rest test.

    Returns
    -------
    v_d, omega_d : float
        Velocity command. FINAL variant B is handled by the caller (it needs features).
    """
    beta_s, kb, wmax, v0 = g[G_BETA_S], g[G_KB], g[G_WMAX], g[G_V0]
    if m[M_INIT] == 0.0:
        m[M_SWITCHES] = -1.0
        m[M_BETA_PREV], m[M_T_PREV] = beta, t
        m[M_T_SETTLE], m[M_T_GOAL] = -1.0, -1.0
        _plan(m, g, t, r, theta_err)
    else:
        m[M_TH_UNW] += _wrap(theta_err - m[M_TH_UNW])
    th_u = m[M_TH_UNW]
    predictive = g[G_GUARD] == GUARD_PREDICTIVE
    # bearing the laws act on: beta itself (paper) or, predictive, the bearing one yaw
    # lag ahead, beta + T_yaw d(beta)/dt (finite difference over the last frame)
    b_ctl = beta
    if predictive and t > m[M_T_PREV]:
        b_ctl = beta + g[G_T_YAW] * _wrap(beta - m[M_BETA_PREV]) / (t - m[M_T_PREV])
    m[M_BETA_PREV], m[M_T_PREV] = beta, t
    dwell_ok = t - m[M_T_ENTER] >= g[G_DWELL] - 1e-12
    mode = int(m[M_MODE])
    # guards (evaluated before the law so that a switch takes effect in this frame)
    if dwell_ok:
        if mode == ROT and abs(b_ctl - m[M_BETA_T]) < g[G_EPS_B] and (
                not predictive or abs(v_meas) < g[G_V_STOP]):
            _enter(m, int(m[M_NEXT]), t)
        elif mode == SPIRAL:
            d, sigma = m[M_D], m[M_SIGMA]
            reach, th_pred = 0.0, th_u
            if predictive:
                reach = g[G_T_STOP] * abs(v_meas) + g[G_R_PAD]
                th_pred = th_u + g[G_T_STOP] * v_meas * math.sin(beta) / r
            if sigma * th_pred >= 0.0:
                m[M_BETA_T], m[M_NEXT] = 0.0, FINAL
                _enter(m, ROT, t)
            elif (d > 0.0 and r - reach <= g[G_RMIN]) or (d < 0.0 and r + reach >= g[G_RMAX]):
                d = -d
                m[M_D], m[M_BETA_T], m[M_NEXT] = d, d * sigma * beta_s, SPIRAL
                _enter(m, ROT, t)
        elif mode == FINAL:
            rule = _goal_rule(g, m, t, beta, r, theta_err, v_meas, omega_meas)
            if rule == 1:
                _enter(m, DONE, t)
            elif rule == 2:
                _plan(m, g, t, r, theta_err)
    mode = int(m[M_MODE])
    if mode == ROT:
        return 0.0, _sat(kb * (b_ctl - m[M_BETA_T]), wmax)
    if mode == SPIRAL:
        v = m[M_D] * v0
        return v, _sat(v_meas * math.sin(beta) / r + kb * (b_ctl - m[M_BETA_T]), wmax)
    if mode == FINAL:
        v = _sat(g[G_KR] * (r - g[G_RSTAR]), v0)
        return v, _sat(v_meas * math.sin(beta) / r + kb * b_ctl, wmax)
    return 0.0, 0.0


#: The numba-compilable functions of this module, in dependency order (the compiled engine
#: registers them with ``register_jitable``).
@jitable
def final_b_update(g: np.ndarray, m: np.ndarray, beta: float, v_ibvs: float,
                   omega_ibvs: float) -> tuple[float, float]:
    """FINAL variant B after :func:`servo_law`: the h-only IBVS command (5.5); DONE by the
    same goal-and-rest rule as variant A (:func:`_goal_rule`), a re-plan where the
    approach ended on the wrong side."""
    if int(m[M_MODE]) == DONE:
        return 0.0, 0.0
    if int(m[M_MODE]) != FINAL:  # servo_law re-planned this frame
        return 0.0, _sat(g[G_KB] * (beta - m[M_BETA_T]), g[G_WMAX])
    return v_ibvs, omega_ibvs


class ServoMeasurement(NamedTuple):
    """What the servo controller sees at a frame.

    Attributes
    ----------
    t : float
        Frame time [s].
    h, n : ndarray
        Image coordinates of the landmark dots [px] (pitch-corrected as configured).
    visible : ndarray of bool
        Which dots are in the image.
    r : float
        Range measurement [m].
    v_meas : float
        Odometry forward speed [m/s] (the wheel encoders, not the plant's true speed).
    theta_err : float
        wrap(theta - theta*) [rad], from image triangulation (5.2) or the simulator.
    beta : float
        Bearing of the landmark centre [rad], -atan(h_centre / lambda).
    omega_meas : float
        Odometry yaw rate [rad/s]; DONE needs it below ``ServoParams.omega_rest`` (the
        default nan never counts as at rest).
    """

    t: float
    h: np.ndarray
    n: np.ndarray
    visible: np.ndarray
    r: float
    v_meas: float
    theta_err: float
    beta: float
    omega_meas: float = math.nan


class ServoOutput(NamedTuple):
    """Servo command: velocity, the current mode name, and diagnostics."""

    v_d: float
    omega_d: float
    mode: str
    info: dict[str, float]


class SwitchedServoController:
    """The switched controller of equations.md 6.3-6.4 behind the servo protocol.

    Servo protocol: ``reset()`` and ``__call__(measurement) -> ServoOutput``; the mode
    ``"DONE"`` means the goal is reached. A user's own servo controller plugs into
    :class:`wipservo.sim.VisualServoSource` the same way.

    Parameters
    ----------
    params : ServoParams
        Gains and geometry.
    h_goal : ndarray, optional
        Goal image h of two dots (FINAL variant B); required when ``params.final == "B"``.
    goal_depths : ndarray, optional
        Depths of those two dots at the goal [m] (variant B's interaction matrix).
    focal_px : float
        Focal length, for variant B.
    ibvs_dots : tuple of int
        Which two dots variant B uses.
    """

    def __init__(self, params: ServoParams | None = None, *, h_goal: np.ndarray | None = None,
                 goal_depths: np.ndarray | None = None, focal_px: float = 600.0,
                 ibvs_dots: tuple[int, int] = (1, 2)) -> None:
        self.params = params or ServoParams()
        self.g = self.params.gains()
        self.m = np.zeros(N_MEM)
        if self.params.final == "B" and (h_goal is None or goal_depths is None):
            raise InputError("h_goal: FINAL variant B needs the goal image h and depths")
        self.h_goal = None if h_goal is None else np.asarray(h_goal, dtype=float)
        self.goal_depths = None if goal_depths is None else np.asarray(goal_depths, float)
        self.focal_px = focal_px
        self.ibvs_dots = ibvs_dots

    def reset(self) -> None:
        """Forget the mode (the next call re-initialises from the measurement)."""
        self.m[:] = 0.0

    @property
    def mode(self) -> str:
        """Current mode name."""
        return MODE_NAMES[int(self.m[M_MODE])]

    @property
    def switches(self) -> int:
        """Mode switches so far (the initial entry not counted)."""
        return int(self.m[M_SWITCHES])

    def __call__(self, meas: ServoMeasurement) -> ServoOutput:
        """Velocity command for one frame."""
        v, w = servo_law(self.g, self.m, meas.t, meas.beta, meas.r, meas.theta_err, meas.v_meas,
                         meas.omega_meas)
        mode = int(self.m[M_MODE])
        if mode == FINAL and self.params.final == "B":
            v, w = self._ibvs(meas)
            v, w = final_b_update(self.g, self.m, meas.beta, v, w)
        return ServoOutput(v, w, MODE_NAMES[int(self.m[M_MODE])],
                           {"mode": float(self.m[M_MODE]), "beta_t": float(self.m[M_BETA_T]),
                            "d": float(self.m[M_D])})

    def _ibvs(self, meas: ServoMeasurement) -> tuple[float, float]:
        """FINAL variant B: [v, omega] = -k L_h^-1 (h - h*) on two dots (5.5)."""
        from ..vision import h_only_ibvs  # vision is a lower layer; imported lazily

        i, j = self.ibvs_dots
        h = np.array([meas.h[i], meas.h[j]])
        # depths from range and geometry: current depth ~ goal depth scaled by r / r*
        z = self.goal_depths * (meas.r / self.params.r_star)
        v, w = h_only_ibvs(h, self.h_goal, z, self.focal_px, self.params.k_ibvs)
        return _sat(v, self.params.v0), _sat(w, self.params.omega_max)
