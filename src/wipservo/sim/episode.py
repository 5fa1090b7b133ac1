"""The closed loop's one tick, and the episode loop around it (``ENGINE.md``).

:func:`tick` is the only place where the order of operations of the closed loop is
written (SPEC.md 2):

1. at a control instant: the sensors (``X_MEAS``: the only view of the plant that the
   estimators, the servo and the balance controller get);
2. at a frame instant: the reference source (constant, the visual loop: camera ->
   features -> correction with the measured pitch -> estimation -> latency -> servo,
   with the end rule that judges a DONE on the true state; or a user source);
3. at a control instant: the balance controller on the measured state -> saturation;
4. the record row (every ``record_every`` plant steps, and at the end);
5. actuators and disturbances -> the plant's RK4 (or the unicycle arc);
6. the end rules: non-finite state (``diverged``), ``|rho| > fall_limit`` (``fell``),
   the duration (``completed``, or ``timeout`` for a source with a goal).

It runs interpreted (plain Python: :class:`~wipservo.sim.Simulator`, ``engine=
"python"``) and compiled by numba (:mod:`wipservo.sim._jit`: ``engine="compiled"`` and
:func:`~wipservo.sim.compiled.run_batch`) from this source; the interpreted mode may pass
Python hooks (a user controller, sensor model, reference source or servo), which numba
prunes (they are ``None`` there, or a jitted user controller).
"""

from __future__ import annotations

import math

import numpy as np

from .._jitable import jitable
from ..control.servo import M_T_GOAL
from ..dynamics.contact import CONTACT_LIFT_LEFT, CONTACT_LIFT_RIGHT, CONTACT_SLIP_LEFT
from ..dynamics.state import STATE_NAMES
from .layout import (
    CAUSE_CONTROLLER,
    CAUSE_OVERFLOW,
    CAUSE_PLANT,
    GOAL_TOL_BETA,
    GOAL_TOL_OMEGA,
    GOAL_TOL_R,
    GOAL_TOL_THETA,
    GOAL_TOL_V,
    I_CTRL_HOOK,
    I_HAS_GOAL,
    I_LATENCY,
    I_N_STEPS,
    I_PLANT,
    I_RECORD_EVERY,
    LOST_BEHIND,
    LOST_DROPOUT,
    LOST_H,
    LOST_N,
    LOST_UNDETECTED,
    N_DOTS,
    N_FMEAS,
    N_FRAME_COLS,
    N_INFO,
    N_REC_COLS,
    P_CTRL_RATIO,
    P_DT,
    P_FACING,
    P_FALL,
    P_FRAME_RATIO,
    P_GOAL,
    P_HMAX,
    P_HMIN,
    P_IMG,
    P_LAM,
    P_MU,
    P_NMAX,
    P_NMIN,
    P_PTS,
    PLANT_WIP,
    PT_X,
    PT_Y,
    R_INFO,
    R_MEAS,
    R_REF,
    R_S,
    R_U,
    R_UCMD,
    ST_COMPLETED,
    ST_DIVERGED,
    ST_DONE,
    ST_FELL,
    ST_LOST,
    ST_OFF_GOAL,
    ST_RUNNING,
    ST_TIMEOUT,
    ST_WHEEL_LIFT,
    ST_WHEEL_SLIP,
    X_CAUSE,
    X_CONTACT_CODE,
    X_CONTACT_FORCE,
    X_CTRL_J,
    X_CTRL_NEXT,
    X_CTRL_RAN,
    X_DINDEX,
    X_DVALUE,
    X_FMEAS,
    X_FMEAS_N_VISIBLE,
    X_FMEAS_THETA_ERR,
    X_FRAME_J,
    X_FRAME_NEXT,
    X_FSTAT,
    X_INFO,
    X_INFO_SEEN,
    X_K,
    X_LAST_T,
    X_LOST_NMAX,
    X_LOST_WHY,
    X_MAX_RHO,
    X_MAX_TAU,
    X_MEAS,
    X_NFR,
    X_NREC,
    X_RCOUNT,
    X_REF,
    X_RNG_CAM,
    X_S,
    X_S_OMEGA,
    X_S_PRE,
    X_S_RHO,
    X_S_V,
    X_S_X,
    X_S_Y,
    X_SERVO,
    X_SERVO_RAN,
    X_STATUS,
    X_SUM_RHO2,
    X_TRACK,
    X_U,
    X_U_LEFT,
    X_U_RIGHT,
    X_UCMD,
    X_UCMD_LEFT,
    X_UCMD_RIGHT,
    X_VIS_THETA,
    x_size,
)
from .rng import N_RNG, seed_state
from .stages import (
    balance_control,
    goal_errors,
    hooked_control,
    next_event_k,
    plant_step,
    reference,
    sensing,
)

__all__ = ["tick", "run_episode", "init_state", "record_row", "end_message",
           "record_capacity", "frame_capacity"]


@jitable(inline=True)
def record_row(X: np.ndarray, rec: np.ndarray, record: bool, t: float) -> None:
    """Append the record row at time ``t`` (when ``record``) and update the statistics."""
    if record:
        row = rec[int(X[X_NREC])]
        row[0] = t
        for i in range(9):
            row[R_S + i] = X[X_S + i]
        for i in range(2):
            row[R_UCMD + i] = X[X_UCMD + i]
            row[R_U + i] = X[X_U + i]
            row[R_REF + i] = X[X_REF + i]
        for i in range(N_INFO):
            row[R_INFO + i] = X[X_INFO + i]
        for i in range(9):
            row[R_MEAS + i] = X[X_MEAS + i]
    if X[X_CTRL_RAN] != 0.0:
        X[X_INFO_SEEN] = 1.0
    X[X_LAST_T] = t
    rho, u0, u1 = X[X_S_RHO], X[X_U_LEFT], X[X_U_RIGHT]
    ar = abs(rho)
    if ar > X[X_MAX_RHO]:
        X[X_MAX_RHO] = ar
    X[X_SUM_RHO2] += rho * rho
    if abs(u0) > X[X_MAX_TAU]:
        X[X_MAX_TAU] = abs(u0)
    if abs(u1) > X[X_MAX_TAU]:
        X[X_MAX_TAU] = abs(u1)
    X[X_NREC] += 1.0


@jitable
def tick(P: np.ndarray, I: np.ndarray, X: np.ndarray, rec: np.ndarray, frames: np.ndarray,
         record: bool, ctrl_hook, sens_hook, ref_hook, servo_hook,
         plant_hook, camera_hook) -> int:  # noqa: ANN001
    """Advance the closed loop by one plant step; the status code after it.

    Parameters
    ----------
    P, I, X : ndarray
        Parameters, codes and episode state (:mod:`wipservo.sim.layout`); ``X`` is
        updated in place.
    rec, frames : ndarray
        Record rows (``layout.REC_COLUMNS``) and frame rows (``layout.FRAME_COLUMNS``),
        written at ``X[X_NREC]`` and ``X[X_NFR]`` when ``record``.
    record : bool
        Keep the time series (a batch keeps only the summary statistics in ``X``).
    ctrl_hook, sens_hook, ref_hook, servo_hook, plant_hook : callable or None
        User components of the interpreted mode (``None``: the built-in ones of
        ``I``/``P``); ``ctrl_hook`` may be a jitted function in the compiled mode.
        ``plant_hook(X, dt)`` advances an external plant (e.g. a physics engine) by
        one step with the held command ``X_U`` and writes its state into ``X_S``.
    camera_hook : callable or None
        A detector without a compiled form (the OpenCV one) on the rendered camera:
        ``camera_hook(P, I, X, t)`` writes the frame's labelled dots
        (:func:`wipservo.sim.stages.measure_frame`).

    Returns
    -------
    int
        ``ST_RUNNING`` (-1) while the run goes on, else the end status code (an index
        into :data:`wipservo.sim.result.STATUSES`).
    """
    status = int(X[X_STATUS])
    if status != ST_RUNNING:
        return status
    dt = P[P_DT]
    k = X[X_K]
    t = k * dt
    do_record = False
    control = k == X[X_CTRL_NEXT]
    if control:
        sensing(P, I, X, t, sens_hook)
    if k == X[X_FRAME_NEXT]:
        fi = int(X[X_NFR]) if record else 0
        st = reference(P, I, X, t, frames[fi], record, ref_hook, servo_hook,
                       camera_hook)
        X[X_NFR] += 1.0
        j = X[X_FRAME_J] + 1.0
        X[X_FRAME_J] = j
        X[X_FRAME_NEXT] = next_event_k(j, P[P_FRAME_RATIO])
        if st != ST_RUNNING:
            status = st
            do_record = True
    if status == ST_RUNNING and control:
        if I[I_CTRL_HOOK] == 0:
            st = balance_control(P, I, X, t)
        else:
            st = hooked_control(P, I, X, t, ctrl_hook)
        j = X[X_CTRL_J] + 1.0
        X[X_CTRL_J] = j
        X[X_CTRL_NEXT] = next_event_k(j, P[P_CTRL_RATIO])
        if st != ST_RUNNING:
            status = st
            do_record = True
    if status == ST_RUNNING and X[X_RCOUNT] == 0.0:
        do_record = True
    if do_record:
        record_row(X, rec, record, t)
    if status != ST_RUNNING:
        X[X_STATUS] = status
        return status
    # ------------------------------------------------------------------ plant step
    if plant_hook is not None:
        plant_hook(X, dt)
    else:
        plant_step(P, I, X, dt)
    k += 1.0
    X[X_K] = k
    t = k * dt
    rc = X[X_RCOUNT] + 1.0
    X[X_RCOUNT] = 0.0 if rc == I[I_RECORD_EVERY] else rc
    for i in range(9):
        if not math.isfinite(X[X_S + i]):
            X[X_CAUSE] = CAUSE_PLANT
            X[X_DINDEX] = i
            X[X_STATUS] = ST_DIVERGED
            return ST_DIVERGED
    if X[X_CONTACT_CODE] != 0.0:
        c = int(X[X_CONTACT_CODE])
        status = ST_WHEEL_LIFT if c == CONTACT_LIFT_LEFT or c == CONTACT_LIFT_RIGHT \
            else ST_WHEEL_SLIP
        X[X_DINDEX] = k  # the step the model stopped holding in
    elif I[I_PLANT] == PLANT_WIP and abs(X[X_S_RHO]) > P[P_FALL]:
        status = ST_FELL
    elif k >= I[I_N_STEPS]:
        status = ST_TIMEOUT if I[I_HAS_GOAL] != 0 else ST_COMPLETED
    if status != ST_RUNNING:
        record_row(X, rec, record, t)
        X[X_STATUS] = status
    return status


@jitable
def run_episode(P: np.ndarray, I: np.ndarray, X: np.ndarray, rec: np.ndarray,
                frames: np.ndarray, record: bool, ctrl_hook, sens_hook, ref_hook,
                servo_hook, plant_hook, camera_hook) -> int:  # noqa: ANN001
    """Tick until the run ends; the end status code."""
    status = ST_RUNNING
    while status == ST_RUNNING:
        status = tick(P, I, X, rec, frames, record, ctrl_hook, sens_hook, ref_hook,
                      servo_hook, plant_hook, camera_hook)
    return status


# --------------------------------------------------------------------------- set-up
def init_state(P: np.ndarray, I: np.ndarray, s0: np.ndarray, seed: int) -> np.ndarray:
    """The episode state ``X`` at t = 0 from the initial plant state and the run seed.

    The camera and the on-board sensors draw from two MRG32k3a streams (children 0 and
    1 of ``SeedSequence(seed)``), so switching one noise model on leaves the other's
    draws unchanged.
    """
    X = np.zeros(x_size(int(I[I_LATENCY])))
    X[X_S:X_S + 9] = s0
    X[X_S_PRE:X_S_PRE + 9] = math.nan
    X[X_INFO:X_INFO + N_INFO] = math.nan
    X[X_MEAS:X_MEAS + 9] = math.nan
    X[X_STATUS] = ST_RUNNING
    X[X_TRACK:X_TRACK + 6] = (math.nan, math.nan, 0.0, 0.0, 0.0, math.nan)
    X[X_VIS_THETA] = math.nan
    X[X_FMEAS:X_FMEAS + N_FMEAS] = math.nan
    X[X_FSTAT:X_FSTAT + 4] = math.nan
    X[X_RNG_CAM:X_RNG_CAM + 2 * N_RNG] = seed_state(seed, 2)
    return X


def record_capacity(I: np.ndarray) -> int:
    """Record rows a run can write (every ``record_every`` steps, and the end)."""
    return int(I[I_N_STEPS]) // int(I[I_RECORD_EVERY]) + 2


def frame_capacity(P: np.ndarray, I: np.ndarray) -> int:
    """Frame rows a run can write."""
    return int(math.floor(int(I[I_N_STEPS]) / P[P_FRAME_RATIO])) + 2


def new_records(P: np.ndarray, I: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Uninitialised record and frame arrays for one recorded run."""
    return (np.empty((record_capacity(I), N_REC_COLS)),
            np.empty((frame_capacity(P, I), N_FRAME_COLS)))


# --------------------------------------------------------------------------- messages
_LOST_BOUND = {
    LOST_BEHIND: "the landmark is behind the camera",
    LOST_DROPOUT: "the centre dot was not detected (dropout)",
    LOST_UNDETECTED: "the centre dot was not found in the rendered image",
}


def _view_notes(P: np.ndarray, X: np.ndarray) -> list[str]:
    """How the rendered camera saw a plate landmark: from behind, or nearly edge-on."""
    from ..vision.render import FORM_SPHERES, IM_FORM

    if P[P_IMG + IM_FORM] == FORM_SPHERES:
        return []
    dx, dy = X[X_S_X] - P[P_PTS + PT_X], X[X_S_Y] - P[P_PTS + PT_Y]
    d = math.hypot(dx, dy)
    if d == 0.0:
        return []
    cos_off = (dx * math.cos(P[P_FACING]) + dy * math.sin(P[P_FACING])) / d
    off = math.degrees(math.acos(max(-1.0, min(1.0, cos_off))))
    if cos_off <= 0.0:
        return [f"the camera is behind the plate ({off:.0f} deg from its normal: its blank "
                "back faces the camera; landmark.form = 'spheres' is seen from every side)"]
    if off > 70.0:
        return [f"the plate is seen {off:.0f} deg from its normal (nearly edge-on)"]
    return []


def end_message(P: np.ndarray, I: np.ndarray, X: np.ndarray, duration: float,
                input_names: tuple[str, ...]) -> str:
    """The message of the end status in ``X``: what happened, where and when."""
    status = int(X[X_STATUS])
    t = X[X_K] * P[P_DT]
    if status == ST_COMPLETED:
        return f"ran {duration:g} s"
    if status == ST_TIMEOUT:
        msg = f"goal not reached in {duration:g} s"
        if I[I_HAS_GOAL] and X[X_FRAME_J] > 0 and X[X_FMEAS_THETA_ERR] != X[X_FMEAS_THETA_ERR]:
            # the servo waits at rest while theta_tilde is unknown: say so
            msg += (f"; no angular-position estimate at the end (theta unknown; "
                    f"{int(X[X_FMEAS_N_VISIBLE])} of {N_DOTS} dots in the last frame)")
        return msg
    if status == ST_DONE:
        msg = f"goal reached at t = {t:.2f} s, at rest"
        t_goal = X[X_SERVO + M_T_GOAL] if X[X_SERVO_RAN] != 0.0 else -1.0
        if t_goal >= 0.0:
            msg += f" (first within the goal tolerances at {t_goal:.2f} s)"
        return msg
    if status == ST_OFF_GOAL:
        e_r, e_th, e_b = goal_errors(P, X)
        g = P_GOAL
        bad = [f"{name} = {val:.3g} {unit} > {P[g + k]:g}" for name, val, k, unit in (
            ("|e_r|", abs(e_r), GOAL_TOL_R, "m"), ("|e_theta|", abs(e_th), GOAL_TOL_THETA,
                                                  "rad"),
            ("|e_beta|", abs(e_b), GOAL_TOL_BETA, "rad"),
            ("|v|", abs(X[X_S_V]), GOAL_TOL_V, "m/s"),
            ("|omega|", abs(X[X_S_OMEGA]), GOAL_TOL_OMEGA, "rad/s")) if not val <= P[g + k]]
        return (f"the servo stopped at t = {t:.2f} s believing the robot at the goal, but "
                f"the true state is not: {', '.join(bad)} (its estimates were off)")
    if status == ST_LOST:
        why = int(X[X_LOST_WHY])
        half_fov = min(math.atan(-P[P_HMIN] / P[P_LAM]), math.atan(P[P_HMAX] / P[P_LAM]))
        if why == LOST_H:
            bound = (f"it crossed the image's horizontal edge (beta = {X[X_DVALUE]:.3f} rad, "
                     f"half FOV {half_fov:.3f})")
        elif why == LOST_N:
            bound = (f"it crossed the image's vertical edge (n = {X[X_LOST_NMAX]:.1f} px, "
                     f"image n in [{P[P_NMIN]:g}, {P[P_NMAX]:g}] px)")
        else:
            bound = _LOST_BOUND.get(why, "not in the image")
        notes = []
        if why == LOST_UNDETECTED:
            notes.extend(_view_notes(P, X))
            shown = "detected"
        else:
            shown = "in the image"
        msg = (f"landmark centre out of view at t = {t:.2f} s: {bound}; "
               f"{int(X[X_FMEAS_N_VISIBLE])} of {N_DOTS} dots {shown}")
        rho = X[X_S_RHO]
        if I[I_PLANT] == PLANT_WIP and abs(rho) > 0.5 * P[P_FALL]:
            notes.append(f"the robot was falling (|rho| = {abs(rho):.3f} rad, fall_limit "
                         f"{P[P_FALL]:g})")
        if X[X_CTRL_RAN] != 0.0 and (X[X_U_LEFT] != X[X_UCMD_LEFT]
                                     or X[X_U_RIGHT] != X[X_UCMD_RIGHT]):
            notes.append("the wheel command was saturated")
        return msg + "".join(f"; {n}" for n in notes)
    if status == ST_WHEEL_LIFT or status == ST_WHEEL_SLIP:
        c = int(X[X_CONTACT_CODE])
        wheel = "left" if c == CONTACT_LIFT_LEFT or c == CONTACT_SLIP_LEFT else "right"
        t_at = (X[X_DINDEX] - 1.0) * P[P_DT]
        if status == ST_WHEEL_LIFT:
            return (f"the {wheel} wheel would lift at t = {t_at:.3f} s (normal force "
                    f"{X[X_CONTACT_FORCE]:.1f} N): the rigid two-wheel model no longer holds "
                    "(a physics plant such as plant.model = 'mujoco' models it)")
        return (f"the {wheel} wheel would slip at t = {t_at:.3f} s (it needs a friction "
                f"coefficient of {X[X_CONTACT_FORCE]:.3g}, the ground has "
                f"{P[P_MU]:g}): the no-slip model no longer holds")
    if status == ST_FELL:
        return (f"|rho| = {abs(X[X_S_RHO]):.3f} rad > fall_limit {P[P_FALL]} at "
                f"t = {t:.3f} s")
    if status == ST_DIVERGED:
        idx = int(X[X_DINDEX])
        if X[X_CAUSE] == CAUSE_CONTROLLER:
            return f"controller returned non-finite {input_names[idx]} at t = {t:.6g} s"
        if X[X_CAUSE] == CAUSE_OVERFLOW:  # a Python math function raised (interpreted)
            pre = X[X_S_PRE:X_S_PRE + 9]
            big = np.flatnonzero(~(np.abs(pre) < 1e100))
            bad = STATE_NAMES[int(big[0])] if len(big) else "state"
            return f"non-finite {bad} at t = {t:.6g} s (overflow in the plant step)"
        return f"non-finite {STATE_NAMES[idx]} at t = {t:.6g} s"
    return "running"

