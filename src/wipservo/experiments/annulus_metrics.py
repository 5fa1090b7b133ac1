"""The annulus task's metrics from a run's record (equations.md 6.4, 6.7)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..control.servo import MODE_NAMES
from ..params import CameraParams
from ..sim import SimResult
from ..vision import wrap_angle
from .task import AnnulusTask

__all__ = ["annulus_metrics", "annulus_violation", "dots_in_image", "N_DOTS"]

N_DOTS = 5  # dots of the landmark (equations.md 5.1)


def annulus_metrics(res: SimResult, task: AnnulusTask, camera: CameraParams) -> dict[str, Any]:
    """Task metrics of equations.md 6.7 from a run's record.

    Completion time (first time in DONE, ``None`` if not reached), number of mode switches
    and time per mode, max |beta| against the half field of view, max |n| against the image
    half height, r range against the annulus and ``annulus_violation_m`` (the largest
    distance outside [r_min, r_max]), ``min_dots_in_image`` (the fewest of the landmark
    dots inside the image in any frame) with ``fov_kept`` true only when all dots stayed in
    every frame (``centre_dot_kept``: the centre dot's bearing below the half field of view
    and the centre dot seen, the weaker check), max and RMS rho, final errors.
    """
    fr = res.frames
    t = fr["t"]
    sp = task.servo
    rho = res["rho"]
    out: dict[str, Any] = {"status": res.status, "message": res.message,
                           "completion_time": res.t_end if res.status == "done" else None,
                           "t_end": res.t_end}
    if len(t) == 0:
        return out
    mode = fr.get("mode", np.full(len(t), np.nan))
    # the servo's modes (ACQUIRE frames come before its first call)
    valid = np.isfinite(mode) & (mode < len(MODE_NAMES) - 1)
    m = mode[valid].astype(int)
    out["switches"] = int(np.count_nonzero(np.diff(m))) if len(m) else 0
    dt_frame = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    out["time_in_mode"] = {MODE_NAMES[k]: round(float(np.count_nonzero(mode == k) * dt_frame),
                                                6) for k in range(len(MODE_NAMES))}
    # the paper's instant (first inside the goal tolerances, before the stop) beside the
    # completion time (stopped there), and the speed when each was reached
    in_goal = valid & (np.abs(fr["r"] - sp.r_star) < sp.eps_r) & \
        (np.abs(fr["beta"]) < sp.eps_beta) & (np.abs(fr["theta_err"]) < sp.eps_theta_done)
    idx = np.flatnonzero(in_goal & (mode == 2)) if "mode" in fr else np.zeros(0, int)
    out["goal_time"] = float(t[idx[0]]) if len(idx) else None
    out["v_at_goal_time"] = float(fr["v_true"][idx[0]]) if len(idx) else None
    out["v_at_done"] = float(res["v"][-1]) if res.status == "done" else None
    # legs: entries into SPIRAL
    out["spiral_legs"] = int(np.count_nonzero((m[1:] == 1) & (m[:-1] != 1)) + (m[:1] == 1).sum())
    out["rotations"] = int(np.count_nonzero((m[1:] == 0) & (m[:-1] != 0)) + (m[:1] == 0).sum())
    beta = fr["beta_true"]
    out["max_abs_beta"] = float(np.nanmax(np.abs(beta)))
    out["half_fov_h"] = camera.half_fov_h
    nc = np.column_stack([fr[f"n{i}"] for i in range(5)])
    out["max_abs_n_raw"] = float(np.nanmax(np.abs(nc))) if np.isfinite(nc).any() else None
    out["half_height_px"] = float(min(-camera.n_limits[0], camera.n_limits[1]))
    nvis = dots_in_image(fr, camera)
    n_dots = N_DOTS
    out["min_dots_in_image"] = int(np.min(nvis))
    out["frames_dots_missing"] = int(np.count_nonzero(nvis < n_dots))
    # all dots in the image in every frame (the centre-dot bearing is a second measure)
    out["fov_kept"] = bool(out["min_dots_in_image"] >= n_dots)
    out["centre_dot_kept"] = bool(out["max_abs_beta"] < camera.half_fov_h and
                                  np.all(nvis >= 1))
    r = fr["r_true"]
    out["r_min"], out["r_max"] = float(np.min(r)), float(np.max(r))
    out["annulus"] = [sp.r_min, sp.r_max]
    out["annulus_violation_m"] = annulus_violation(r, sp.r_min, sp.r_max)
    out["max_abs_rho"] = float(np.max(np.abs(rho)))
    out["rms_rho"] = float(np.sqrt(np.mean(rho**2)))
    out["final_e_r"] = float(r[-1] - sp.r_star)
    out["final_e_theta"] = float(fr["theta_err_true"][-1])
    out["final_e_beta"] = float(beta[-1])
    # estimation errors over every frame (each estimate beside its truth), as the episode
    # state sums them (the same sequential sums: a study row equals its replay's)
    ok = np.isfinite(fr["theta_err"]) & np.isfinite(fr["theta_err_true"])
    d = np.array([wrap_angle(a - b) for a, b in zip(fr["theta_err"][ok], fr["theta_err_true"][ok],
                                               strict=True)])
    out["theta_est_max_err"] = float(np.max(np.abs(d))) if len(d) else None
    out["theta_est_rms_err"] = _seq_rms(d) if len(d) else None
    dv = fr["v_meas"] - fr["v_true"]
    drho = fr["rho_meas"] - fr["rho_true"]
    out["v_meas_max_err"] = float(np.max(np.abs(dv)))
    out["v_meas_rms_err"] = _seq_rms(dv)
    out["rho_meas_max_err"] = float(np.max(np.abs(drho)))
    out["rho_meas_rms_err"] = _seq_rms(drho)
    out["max_theta_estimate_error"] = (float(np.max(np.abs(fr["theta_err"][ok]
                                                          - fr["theta_err_true"][ok])))
                                       if ok.any() else None)
    return out


def _seq_rms(x: np.ndarray) -> float:
    """sqrt(mean(x^2)) with the squares summed in order (as the episode state does)."""
    return float(math.sqrt(float(np.cumsum(np.asarray(x) ** 2)[-1]) / len(x)))


def dots_in_image(frames: dict[str, np.ndarray], camera: CameraParams) -> np.ndarray:
    """Number of landmark dots inside the image per frame, from the recorded raw image
    coordinates h_i, n_i and the image borders (the camera's geometry, independent of the
    pipeline's visibility flags, so a simulated dropout does not count as leaving)."""
    h_lo, h_hi = camera.h_limits
    n_lo, n_hi = camera.n_limits
    count = np.zeros(len(frames["t"]), dtype=int)
    for i in range(N_DOTS):
        h, n = frames[f"h{i}"], frames[f"n{i}"]
        with np.errstate(invalid="ignore"):
            count += (np.isfinite(h) & np.isfinite(n) & (h >= h_lo) & (h <= h_hi)
                      & (n >= n_lo) & (n <= n_hi))
    return count


def annulus_violation(r: np.ndarray, r_min: float, r_max: float) -> float:
    """Largest distance [m] of a range sample outside [r_min, r_max] (0 when inside)."""
    r = np.asarray(r, dtype=float)
    if r.size == 0:
        return 0.0
    return float(max(0.0, r_min - float(np.min(r)), float(np.max(r)) - r_max))
