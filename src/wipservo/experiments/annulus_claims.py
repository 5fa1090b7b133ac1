"""Claims C9-C13 of equations.md 7 (the annulus task, Figs. 6-8), with fixed criteria.

The criteria are pure functions of measured numbers (so they are testable both ways on
constructed inputs); :func:`annulus_claims` runs the task and applies them.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from ..control.servo import MODE_NAMES
from ..params import WIPParams
from ..sim.result import SimResult
from .annulus import AnnulusTask, run_annulus
from .balance import FRICTION_B_G, K_RHO_KV3
from .claims import NOT_REPRODUCED, PARTIAL, REPRODUCED, Claim, status_all_any, status_count

__all__ = ["path_deviation", "error_difference", "criterion_c9", "criterion_c10",
           "criterion_c11", "criterion_c12", "criterion_c13", "annulus_claims", "paper_numbers",
           "C10_SIMILAR_PATH_M", "C10_ERRORS_DIFFER_M", "C11_TWICE", "C11_PARTIAL",
           "LQR_SENSITIVITY"]

C10_SIMILAR_PATH_M = 0.25   # mean distance to the kinematic path below which paths are "similar"
C10_ERRORS_DIFFER_M = 0.25  # RMS difference of e_r(t) above which errors "differ quite a bit"
C11_TWICE = 1.7             # completion-time ratio counted as "almost twice"
C11_PARTIAL = 1.25          # ratio counted as clearly slower
PFL_RADIUS_MARGIN = 0.5     # m: switching radii shrunk by the PFL's stopping distance (6.6)
C9_E_THETA = 0.01           # final |e_theta| [rad] for "e_theta -> 0"

LQR_SENSITIVITY: dict[str, dict[str, Any]] = {
    "default weights, (A) integrated": {"reference": "integrated"},
    "default weights, (B) velocity-only": {"reference": "velocity"},
    "default weights, (C) literal (7)/(9)": {"reference": "literal"},
    "mild Q=I R=I, (A) integrated": {"Q_diag": [1.0] * 6, "R_diag": [1.0, 1.0],
                                     "reference": "integrated"},
    "mild Q=I R=I, (B) velocity-only": {"Q_diag": [1.0] * 6, "R_diag": [1.0, 1.0],
                                        "reference": "velocity"},
}


def path_deviation(res: SimResult, ref: SimResult) -> float:
    """Mean distance [m] from each point of ``res``'s path to the nearest point of ``ref``'s."""
    tree = cKDTree(ref.states[:, :2])
    d, _ = tree.query(res.states[:, :2])
    return float(np.mean(d))


def error_difference(res: SimResult, ref: SimResult, r_star: float) -> dict[str, float]:
    """RMS differences of e_r(t) [m] and e_theta(t) [rad] over the common time span.

    Both runs are sampled at their frame times; the shorter run's final values are held
    to the longer run's end, so a slower run is penalised for its extra time.
    """
    t1, t2 = res.frames["t"], ref.frames["t"]
    t = t1 if len(t1) >= len(t2) else t2
    out = {}
    for key, off in (("r_true", r_star), ("theta_err_true", 0.0)):
        a = np.interp(t, t1, res.frames[key] - off)
        b = np.interp(t, t2, ref.frames[key] - off)
        out["e_r" if key == "r_true" else "e_theta"] = float(np.sqrt(np.mean((a - b) ** 2)))
    return out


def criterion_c9(m: Mapping[str, Any], max_legs: int, eps_r: float) -> str:
    """C9 (Fig. 6): the kinematic unicycle goes around the annulus with rotations and
    curves and e_r, e_theta -> 0. Reproduced iff status done, >= 1 rotation and >= 1
    spiral leg, legs <= the bound of 6.5, final |e_r| <= 2 eps_r and |e_theta| <= 0.01 rad."""
    ok = (m["status"] == "done" and m["rotations"] >= 1 and 1 <= m["spiral_legs"] <= max_legs
          and abs(m["final_e_r"]) <= 2 * eps_r and abs(m["final_e_theta"]) <= C9_E_THETA)
    return REPRODUCED if ok else NOT_REPRODUCED


def criterion_c10(path_dev: float, err_rms_e_r: float, done: bool) -> str:
    """C10 (Fig. 7): the LQR path looks like the kinematic one (mean distance < 0.25 m) but
    the pose errors differ quite a bit (RMS of the e_r(t) difference > 0.25 m). Both:
    reproduced; one: partial; none or the run not done: not reproduced."""
    if not done:
        return NOT_REPRODUCED
    return status_all_any([path_dev < C10_SIMILAR_PATH_M, err_rms_e_r > C10_ERRORS_DIFFER_M])


def criterion_c11(ratio: float | None, sensitivity_ratios: list[float | None]) -> str:
    """C11: LQR takes almost twice as long as the kinematic model. Reproduced iff the
    default ratio T_LQR / T_kin >= 1.7; partial iff it is >= 1.25 or some sensitivity
    configuration that completes reaches >= 1.7; else not reproduced."""
    if ratio is not None and ratio >= C11_TWICE:
        return REPRODUCED
    if (ratio is not None and ratio >= C11_PARTIAL) or any(
            r is not None and r >= C11_TWICE for r in sensitivity_ratios):
        return PARTIAL
    return NOT_REPRODUCED


def criterion_c12(checks: Mapping[str, bool]) -> str:
    """C12 (Fig. 8): PFL path closer to the kinematic one than LQR's, its errors closer,
    its RMS rho lower and its completion time shorter. All four: reproduced; some:
    partial; none: not reproduced."""
    return status_all_any(list(checks.values()))


def criterion_c13(kept: Mapping[str, bool]) -> str:
    """C13: the field of view is kept: all 5 landmark dots inside the image in every frame
    (``fov_kept``; the centre dot's bearing max |beta| < phi_h is reported as a second,
    weaker measure) for each plant: all plants reproduced, some partial, none not
    reproduced."""
    return status_count(sum(bool(v) for v in kept.values()), len(kept))


def _task_row(m: Mapping[str, Any], t_kin: float | None) -> dict[str, Any]:
    t = m["completion_time"]
    return {"status": m["status"], "completion_time": t, "t_end": m["t_end"],
            "ratio_to_kinematic": None if t is None or not t_kin else t / t_kin,
            "final_mode": m.get("final_mode"),
            "annulus_violation_m": m.get("annulus_violation_m"),
            "min_dots_in_image": m.get("min_dots_in_image"),
            "max_abs_beta": m.get("max_abs_beta"), "max_abs_rho": m.get("max_abs_rho")}


def paper_numbers(task: AnnulusTask, main: Mapping[str, Mapping[str, Any]],
                  t_kin: float | None) -> dict[str, dict[str, Any]]:
    """The task runs that show where C11-like numbers come from (issue 10, report only).

    The LQR with the paper's literal references (7)/(9); the PFL ``paper_literal``
    variant without and with ground friction b_g = 2 (plant and model); and the
    predictive guard (beyond the paper) on the LQR and the PFL, next to the paper's
    guard (the main runs) with their annulus violation and dots in the image.
    """
    robot = WIPParams.segway_rmp200()
    fric = robot.replace(ground_damping=FRICTION_B_G)
    pred = task.replace(servo=task.servo.replace(guard="predictive"))
    runs: dict[str, Any] = {
        "lqr, literal (7)/(9)": run_annulus("lqr", task=task,
                                            controller_options={"reference": "literal"}),
        "pfl paper_literal": run_annulus("pfl", task=task,
                                         controller_options={"variant": "paper_literal"}),
        "pfl paper_literal, friction b_g = 2": run_annulus(
            "pfl", task=task, robot=fric, controller_options={"variant": "paper_literal"}),
        "pfl exact, friction b_g = 2": run_annulus("pfl", task=task, robot=fric),
        "lqr, predictive guard": run_annulus("lqr", task=pred),
        "pfl, predictive guard": run_annulus("pfl", task=pred),
    }
    out = {"lqr, paper guard (default)": _task_row(main["lqr"], t_kin),
           "pfl, paper guard (default)": _task_row(main["pfl"], t_kin)}
    for name, res in runs.items():
        row = _task_row(res.meta["metrics"], t_kin)
        if res.frames.get("mode") is not None and len(res.frames["mode"]):
            modes = res.frames["mode"][np.isfinite(res.frames["mode"])]
            row["final_mode"] = MODE_NAMES[int(modes[-1])] if len(modes) else None
        out[name] = row
    return out


def _criterion_text(fn: Callable[..., str]) -> str:
    """The first paragraph of a criterion's docstring, on one line."""
    return " ".join((fn.__doc__ or "").split("\n\n")[0].split())


def annulus_claims(quick: bool = False, *, task: AnnulusTask | None = None,
                   progress: Callable[[str], None] | None = None
                   ) -> tuple[list[dict[str, Any]], dict[str, SimResult], dict[str, Any]]:
    """Run the annulus task on the three plants plus the LQR sensitivity set and evaluate
    C9-C13.

    Returns
    -------
    claims : list of dict
        SPEC.md 6 claim records.
    results : dict
        The three main runs by plant.
    sensitivity : dict
        Completion times and statuses of the LQR sensitivity runs, and under
        ``"paper_numbers"`` the runs of :func:`paper_numbers`.
    """
    task = task or AnnulusTask()
    say = progress or (lambda s: None)
    results: dict[str, SimResult] = {}
    for plant in ("kinematic", "lqr", "pfl"):
        say(f"annulus task, {plant}")
        results[plant] = run_annulus(plant, task=task)
    met = {k: r.meta["metrics"] for k, r in results.items()}
    kin = results["kinematic"]
    r_star = task.servo.r_star
    t_kin = met["kinematic"]["completion_time"]

    def ratio(m: Mapping[str, Any]) -> float | None:
        t = m["completion_time"]
        return None if t is None or t_kin is None else t / t_kin

    sens: dict[str, Any] = {}
    configs = list(LQR_SENSITIVITY.items())
    if quick:
        configs = [configs[1], configs[3]]
    for name, opts in configs:
        if opts == {"reference": "integrated"}:
            m = met["lqr"]
        else:
            say(f"annulus task, LQR sensitivity: {name}")
            m = run_annulus("lqr", task=task, controller_options=opts).meta["metrics"]
        sens[name] = {"status": m["status"], "completion_time": m["completion_time"],
                      "ratio_to_kinematic": ratio(m), "max_abs_beta": m["max_abs_beta"],
                      "max_abs_rho": m["max_abs_rho"]}

    dev = {k: path_deviation(results[k], kin) for k in ("lqr", "pfl")}
    err = {k: error_difference(results[k], kin, r_star) for k in ("lqr", "pfl")}
    say("annulus task, PFL sensitivity: k_v = 3")
    pfl3 = run_annulus("pfl", task=task, controller_options={"k_rho": K_RHO_KV3})
    m3 = pfl3.meta["metrics"]
    pfl_kv3 = {"status": m3["status"], "completion_time": m3["completion_time"],
               "path_deviation_m": path_deviation(pfl3, kin),
               "rms_diff_e_r_m": error_difference(pfl3, kin, r_star)["e_r"],
               "rms_rho": m3["rms_rho"], "max_abs_rho": m3["max_abs_rho"],
               "r_range": [m3["r_min"], m3["r_max"]], "max_abs_beta": m3["max_abs_beta"]}
    say("annulus task, PFL sensitivity: stopping-distance margin")
    task_m = task.replace(servo=task.servo.replace(radius_margin=PFL_RADIUS_MARGIN))
    pflm = run_annulus("pfl", task=task_m)
    mm = pflm.meta["metrics"]
    pfl_margin = {"radius_margin_m": PFL_RADIUS_MARGIN, "status": mm["status"],
                  "completion_time": mm["completion_time"],
                  "path_deviation_m": path_deviation(pflm, kin),
                  "rms_diff_e_r_m": error_difference(pflm, kin, r_star)["e_r"],
                  "rms_rho": mm["rms_rho"], "r_range": [mm["r_min"], mm["r_max"]],
                  "max_abs_beta": mm["max_abs_beta"]}
    # what the paper's C11-like numbers need (report only; no status depends on them)
    say("annulus task, sensitivity: paper-literal variants and the predictive guard")
    numbers = paper_numbers(task, met, t_kin)
    claims = []
    mk = met["kinematic"]
    sp = task.servo
    legs_bound = sp.max_legs(task.theta0 - task.landmark.facing)
    claims.append(Claim(
        "C9", "Kinematic unicycle goes around the annulus by rotations and curves; e_r, "
        "e_theta -> 0 (Fig. 6)", _criterion_text(criterion_c9),
        {"status": mk["status"], "completion_time": t_kin, "rotations": mk["rotations"],
         "spiral_legs": mk["spiral_legs"], "legs_bound": legs_bound,
         "final_e_r": mk["final_e_r"], "final_e_theta": mk["final_e_theta"],
         "r_range": [mk["r_min"], mk["r_max"]]},
        criterion_c9(mk, legs_bound, sp.eps_r), {"task": task.to_dict()}).to_dict())
    claims.append(Claim(
        "C10", "LQR-WIP trajectory similar to the kinematic one, pose errors differ quite a "
        "bit (Fig. 7)", _criterion_text(criterion_c10),
        {"path_deviation_m": dev["lqr"], "rms_diff_e_r_m": err["lqr"]["e_r"],
         "rms_diff_e_theta_rad": err["lqr"]["e_theta"], "lqr_status": met["lqr"]["status"]},
        criterion_c10(dev["lqr"], err["lqr"]["e_r"], met["lqr"]["status"] == "done"),
        {"lqr": "default weights, (A) integrated references"}).to_dict())
    r_lqr = ratio(met["lqr"])
    claims.append(Claim(
        "C11", "LQR-WIP takes almost twice as long as the kinematic model",
        _criterion_text(criterion_c11),
        {"t_kinematic": t_kin, "t_lqr": met["lqr"]["completion_time"], "ratio": r_lqr,
         "goal_time": {k: met[k].get("goal_time") for k in met}, "sensitivity": sens},
        criterion_c11(r_lqr, [v["ratio_to_kinematic"] for v in sens.values()]),
        {"sensitivity_configs": [k for k, _ in configs]}).to_dict())
    t_pfl, t_lqr = met["pfl"]["completion_time"], met["lqr"]["completion_time"]
    both_done = met["pfl"]["status"] == "done" and met["lqr"]["status"] == "done"
    checks = {
        "path_closer_than_lqr": both_done and dev["pfl"] < dev["lqr"],
        "errors_closer_than_lqr": both_done and err["pfl"]["e_r"] < err["lqr"]["e_r"],
        "rms_rho_below_lqr": met["pfl"]["rms_rho"] < met["lqr"]["rms_rho"],
        "faster_than_lqr": both_done and t_pfl < t_lqr,
    }
    claims.append(Claim(
        "C12", "PFL-WIP very similar to kinematic; errors closer than LQR's; better attitude "
        "and task time than LQR (Fig. 8)", _criterion_text(criterion_c12),
        {"path_deviation_m": dev, "rms_diff_e_r_m": {k: v["e_r"] for k, v in err.items()},
         "rms_rho": {k: met[k]["rms_rho"] for k in ("lqr", "pfl")},
         "max_abs_rho": {k: met[k]["max_abs_rho"] for k in ("lqr", "pfl")},
         "completion_time": {k: met[k]["completion_time"] for k in met}, "checks": checks,
         # the paper's instant (first inside the goal tolerances, still moving) beside
         # the completion time (stopped at the goal): the PFL is first there but arrives
         # at 0.24 m/s and comes to rest only after its overshoot
         "goal_time": {k: met[k].get("goal_time") for k in met},
         "v_at_goal_time": {k: met[k].get("v_at_goal_time") for k in met},
         "info_faster_at_paper_instant": bool(
             met["pfl"].get("goal_time") is not None and met["lqr"].get("goal_time")
             is not None and met["pfl"]["goal_time"] < met["lqr"]["goal_time"]),
         "sensitivity": {"pfl_k_v_3": pfl_kv3, "pfl_radius_margin": pfl_margin}},
        criterion_c12(checks), {"pfl": "K1=10, K2=25, k_rho=0.114 (k_v=1)"}).to_dict())
    kept = {k: bool(m["fov_kept"] and m["status"] != "lost_landmark") for k, m in met.items()}
    claims.append(Claim(
        "C13", "The landmark stays in the field of view throughout",
        _criterion_text(criterion_c13),
        {"min_dots_in_image": {k: m["min_dots_in_image"] for k, m in met.items()},
         "frames_dots_missing": {k: m["frames_dots_missing"] for k, m in met.items()},
         "max_abs_beta": {k: m["max_abs_beta"] for k, m in met.items()},
         "half_fov_h": mk["half_fov_h"],
         "centre_dot_kept": {k: m["centre_dot_kept"] for k, m in met.items()},
         "max_abs_n_raw_px": {k: m["max_abs_n_raw"] for k, m in met.items()},
         "half_height_px": mk["half_height_px"], "kept": kept,
         "sensitivity_max_abs_beta": {k: v["max_abs_beta"] for k, v in sens.items()}},
        criterion_c13(kept), {}).to_dict())
    return claims, results, {**sens, "paper_numbers": numbers}
