"""The balancing scenarios of the paper (Figs. 2, 3) and claims C1-C6 (equations.md 7).

Scenarios
---------
``balance`` (Fig. 2)
    Zero input from rho0 = 0.1 rad at rest for 10 s: the LQR with v_d = omega_d = 0, the
    PFL in its ``zero_input`` mode (a = alpha = 0, the paper's (23)).
``constant_velocity`` (Fig. 3)
    v_d = 0.5 m/s, omega_d = 1 rad/s from rest, upright, for 15 s: the LQR with the
    integrated references (4.2 A), the PFL with its lean-angle outer loop (k_v = 1).

Both run the nonlinear plant (RK4, 1 ms) through :class:`wipservo.sim.Simulator` with
the torque controllers at 1 kHz and saturation at ``torque_limit``. Ground friction
(b_g = 2 N m s/rad per wheel, equations.md 1.7 / 8.3) is optional; by default the
controllers' models know it (the PFL cancels it, the LQR's linearization includes it).

:func:`balance_claims` runs the default configurations and the sensitivity runs and
computes the statuses of C1-C6 by the fixed criteria stated in its docstring.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .._atomic import write_json
from ..control.lqr import LQRController
from ..control.pfl import PFLController, pfl_equivalent_kv
from ..dynamics.state import WIPState
from ..errors import InputError
from ..params import WIPParams
from ..params._validate import check_unknown_keys
from ..sim import SimConfig, SimResult, simulate
from ._engine import default_engine
from .claims import REPRODUCED, Claim, jsonable, status_all_any, status_primary_fallback
from .controllers import LQR_WEIGHTS
from .controllers import make_controller as build_controller

__all__ = [
    "SCENARIOS", "FRICTION_B_G", "K_RHO_KV1", "K_RHO_KV3", "ROA_RECORDED", "ROA_FALL_LIMIT",
    "make_controller", "simulate_scenario", "scenario_options", "scenario_params",
    "scenario_metrics", "run_balance",
    "run_constant_velocity", "recovers", "region_of_attraction", "balance_claims",
    "criterion_c1", "criterion_c2", "criterion_c3", "criterion_c4", "criterion_c5", "criterion_c6",
]

#: Ground friction used when ``friction=True`` [N m s/rad per wheel] (equations.md 1.7).
FRICTION_B_G = 2.0
#: k_rho giving the equivalent k_v = 1 and k_v = 3 with K2 = 25 (equations.md 3.3).
K_RHO_KV1 = 0.114
K_RHO_KV3 = 0.34
#: Regions of attraction measured by :func:`region_of_attraction` with the defaults
#: (largest recoverable rho0 on a 0.01 rad grid, from rest, 5 s, fall limit 1.5 rad);
#: locked by a test. At 1.20 rad the LQR falls backward after its overshoot while the
#: PFL does not fall but has not settled within 5 s (|rho| = 0.051 rad at 4-5 s: its
#: slow outer velocity pole); with the simulator's default fall limit 0.6 rad both
#: recover from every rho0 up to 0.59 rad (the limit itself).
#: Since the plant checks its wheels' contact (issue 18): the LQR's recovery from 0.81 rad
#: would lift a wheel at 0.19 s (normal force < 0), so its region within the rigid model
#: is 0.80 rad (1.19 rad when the lift went unnoticed); the PFL's stays 1.19 rad.
ROA_RECORDED = {"lqr": 0.80, "pfl": 1.19}

SCENARIOS: dict[str, dict[str, Any]] = {
    "balance": {"rho0": 0.1, "duration": 10.0, "v_d": 0.0, "omega_d": 0.0,
                "pfl_mode": "zero_input", "figure": "fig2.png",
                "title": "Fig. 2: pitch \u03c1 with zero input (\u03c1\u2080 = 0.1 rad)"},
    "constant_velocity": {"rho0": 0.0, "duration": 15.0, "v_d": 0.5, "omega_d": 1.0,
                          "pfl_mode": "velocity", "figure": "fig3.png",
                          "title": "Fig. 3: pitch \u03c1 under v_d = 0.5 m/s, \u03c9_d = 1 rad/s"},
}

_OVERRIDES = {
    "rho0", "duration", "v_d", "omega_d", "dt", "control_dt", "params", "ground_damping",
    "controller_friction", "lqr_weights", "lqr_Q", "lqr_R", "lqr_Q_diag", "lqr_R_diag",
    "lqr_reference", "lqr_discrete",
    "pfl_K1", "pfl_K2", "pfl_k_rho", "pfl_rho_max", "pfl_k_omega", "pfl_mode", "pfl_variant",
    "fall_limit", "physics", "world",
}


# --------------------------------------------------------------------------- building
def make_controller(kind: str, params: WIPParams, opts: Mapping[str, Any] | None = None
                    ) -> LQRController | PFLController:
    """Build the ``"lqr"`` or ``"pfl"`` controller from scenario options.

    Options (all optional): ``lqr_weights`` ("default" | "mild"), ``lqr_Q``, ``lqr_R``,
    ``lqr_reference``, ``lqr_discrete``, ``control_dt``, ``pfl_K1``, ``pfl_K2``,
    ``pfl_k_rho``, ``pfl_rho_max``, ``pfl_k_omega``, ``pfl_mode``, ``pfl_variant``: the
    options of :func:`wipservo.experiments.controllers.make_controller` with the
    controller's prefix.
    """
    if kind not in ("lqr", "pfl"):
        raise InputError(f"plant = {kind!r}: allowed 'lqr', 'pfl'")
    o = dict(opts or {})
    prefix = f"{kind}_"
    own = {k[len(prefix):]: v for k, v in o.items() if k.startswith(prefix)}
    if kind == "pfl":
        own.setdefault("k_rho", K_RHO_KV1)
    elif own.get("weights", "default") not in LQR_WEIGHTS:
        raise InputError(f"lqr_weights = {own['weights']!r}: allowed {', '.join(LQR_WEIGHTS)}")
    return build_controller(kind, params, own, o.get("control_dt", 1e-3))


def _plants(plant: str) -> list[str]:
    if plant == "both":
        return ["lqr", "pfl"]
    if plant in ("lqr", "pfl"):
        return [plant]
    raise InputError(f"plant = {plant!r}: allowed 'lqr', 'pfl', 'both'")


def scenario_options(scenario: str, friction: bool, overrides: Mapping[str, Any]
                     ) -> dict[str, Any]:
    """The full option set of a scenario: its defaults, friction, then ``overrides``
    (unknown names raise ``ValueError``)."""
    if scenario not in SCENARIOS:
        raise InputError(f"scenario = {scenario!r}: allowed {', '.join(SCENARIOS)}")
    check_unknown_keys(f"{scenario} scenario", dict(overrides), _OVERRIDES)
    o = {k: v for k, v in SCENARIOS[scenario].items() if k not in ("figure", "title")}
    o.update({"dt": 1e-3, "control_dt": 1e-3, "controller_friction": True,
              "ground_damping": FRICTION_B_G if friction else 0.0, "fall_limit": 0.6})
    o.update(overrides)
    return o


def scenario_params(o: Mapping[str, Any]) -> tuple[WIPParams, WIPParams]:
    """(plant params, controller-model params) for scenario options."""
    base = o.get("params") or WIPParams.segway_rmp200()
    plant_p = base.replace(ground_damping=float(o["ground_damping"]))
    ctrl_p = plant_p if o["controller_friction"] else plant_p.replace(ground_damping=0.0)
    return plant_p, ctrl_p


def simulate_scenario(scenario: str, plant: str = "both", *, friction: bool = False,
                      **overrides: Any) -> dict[str, SimResult]:
    """Run a scenario and return the raw results, plant name -> ``SimResult``.

    Parameters
    ----------
    scenario : {"balance", "constant_velocity"}
    plant : {"lqr", "pfl", "both"}
    friction : bool
        Ground friction b_g = :data:`FRICTION_B_G` in the plant (and, unless
        ``controller_friction=False``, in the controllers' model).
    **overrides
        Scenario options: ``rho0``, ``duration``, ``v_d``, ``omega_d``, ``dt``,
        ``control_dt``, ``fall_limit``, ``params`` (a ``WIPParams``), ``ground_damping``,
        ``controller_friction``, ``physics`` (a ``[plant]`` table,
        :mod:`wipservo.experiments.physics`: ``{"model": "mujoco", ...}``) and the
        controller options of :func:`make_controller`, and ``world``: the
        ``[sensors]``, ``[actuators]``, ``[disturbance]``, ``[mismatch]`` and ``[start]``
        tables (:func:`wipservo.experiments.assemble.world_objects`). Unknown names raise
        ``ValueError``.
    """
    from .physics import describe_plant
    from .world import make_world_plant, sensors_of, start_of, world_objects

    o = scenario_options(scenario, friction, overrides)
    plant_p, ctrl_p = scenario_params(o)
    cfg = SimConfig(dt=o["dt"], control_dt=o["control_dt"], duration=o["duration"],
                    fall_limit=o["fall_limit"])
    out: dict[str, SimResult] = {}
    for kind in _plants(plant):
        ctrl = make_controller(kind, ctrl_p, o)
        meta = {"scenario": scenario, "controller": repr(ctrl),
                "options": jsonable({k: v for k, v in o.items() if k != "params"})}
        world = dict(o.get("world") or {})
        if o.get("physics"):
            world["plant"] = {**o["physics"], **world.get("plant", {})}
        w = world_objects(world)
        plant_obj = make_world_plant(plant_p, w)
        sensors = sensors_of(ctrl_p, w)
        out[kind] = simulate(plant_obj, ctrl, start_of(w["start"],
            WIPState(rho=float(o["rho0"])).to_array()), reference=(o["v_d"], o["omega_d"]),
            config=cfg, meta=meta, engine=default_engine(),
            **({} if sensors is None else {"sensors": sensors}))
        out[kind].meta["physics"] = describe_plant(plant_obj)
    return out


# --------------------------------------------------------------------------- metrics
def _window(res: SimResult, t0: float, t1: float) -> np.ndarray:
    t = res.t
    return (t >= t0 - 1e-9) & (t <= t1 + 1e-9)


def scenario_metrics(res: SimResult, *, v_d: float = 0.0, omega_d: float = 0.0,
                     rho0: float = 0.0) -> dict[str, float]:
    """Attitude, tracking and effort metrics of one run (JSON-able floats).

    Windows: ``rms`` over [1 s, T]; ``last5`` over [T - 5 s, T]; ``10_15`` over
    [T - 5 s, T] as well when T = 15 s (the tail of Fig. 3). ``undershoot`` is the
    largest excursion past zero opposite to rho0 (0 if none); ``settle_time`` is the
    first time after which |rho| < 0.01 rad for the rest of the run.
    """
    t = res.t
    T = float(t[-1]) if len(t) else 0.0
    rho, rhodot, v, om = res["rho"], res["rhodot"], res["v"], res["omega"]
    dt = float(t[1] - t[0]) if len(t) > 1 else 1.0
    w_rms = _window(res, 1.0, T)
    w_last = _window(res, max(0.0, T - 5.0), T)
    sgn = 1.0 if rho0 >= 0.0 else -1.0
    above = np.flatnonzero(np.abs(rho) >= 0.01)
    settle = 0.0 if len(above) == 0 else (
        float(t[above[-1] + 1]) if above[-1] + 1 < len(t) else math.nan)
    rl = rho[w_last]
    mean_last = float(np.mean(rl))
    crossings = int(np.count_nonzero(np.diff(np.sign(rl - mean_last)) != 0))
    m = {
        "t_end": T,
        "rho_rms_1_T": float(np.sqrt(np.mean(rho[w_rms] ** 2))) if w_rms.any() else math.nan,
        "rho_rms_all": float(np.sqrt(np.mean(rho**2))),
        "max_abs_rho": float(np.max(np.abs(rho))),
        "min_rho": float(np.min(rho)),
        "max_rho": float(np.max(rho)),
        "undershoot": float(max(0.0, -sgn * float(np.min(sgn * rho)))),
        "settle_time_001": settle,
        "rho_at_1s": float(np.interp(1.0, t, rho)),
        "mean_rho_last5": mean_last,
        "std_rho_last5": float(np.std(rl)),
        "crossings_last5": float(crossings),
        "mean_abs_rho": float(np.mean(np.abs(rho))),
        "mean_abs_rho_last5": float(np.mean(np.abs(rl))),
        "max_abs_rhodot": float(np.max(np.abs(rhodot))),
        "max_abs_rhodot_last5": float(np.max(np.abs(rhodot[w_last]))),
        "rho_total_variation": float(np.sum(np.abs(np.diff(rho)))),
        "rho_total_variation_last5": float(np.sum(np.abs(np.diff(rl)))),
        "v_mean_last5": float(np.mean(v[w_last])),
        "v_error_last5": float(v_d - np.mean(v[w_last])),
        "omega_mean_last5": float(np.mean(om[w_last])),
        "omega_rel_error_last5": (float((omega_d - np.mean(om[w_last])) / omega_d)
                                  if omega_d else float(-np.mean(om[w_last]))),
        "final_v": float(v[-1]),
        "final_x": float(res["x"][-1]),
        "max_abs_tau": float(np.max(np.abs(res.u))),
        "max_abs_tau_cmd": float(np.max(np.abs(res.u_cmd))),
        "saturated_fraction": _sat_fraction(res),
        "dt": dt,
    }
    return m


def _sat_fraction(res: SimResult) -> float:
    if "saturated" in res.info:
        s = res.info["saturated"]
        s = s[np.isfinite(s)]
        return float(np.mean(s)) if len(s) else 0.0
    return 0.0


def _summary(scenario: str, o: Mapping[str, Any], results: Mapping[str, SimResult]
             ) -> dict[str, Any]:
    out: dict[str, Any] = {
        "scenario": scenario,
        "plants": list(results),
        # the worst status of the plants decides (wipservo run exits 1 on a failure)
        "status": next((st for st in ("diverged", "fell", "lost_landmark", "timeout")
                        if any(r.status == st for r in results.values())), "completed"),
        "friction": bool(o["ground_damping"] > 0.0),
        "parameters": jsonable({k: v for k, v in o.items() if k != "params"}),
        "results": {},
    }
    for name, res in results.items():
        out["results"][name] = {
            "status": res.status, "message": res.message,
            "controller": res.meta.get("controller", ""),
            "physics": res.meta.get("physics", {"model": "analytic"}),
            "metrics": jsonable(scenario_metrics(res, v_d=o["v_d"], omega_d=o["omega_d"],
                                                 rho0=o["rho0"])),
        }
    return out


def _run(scenario: str, plant: str, out_dir: str | Path | None, friction: bool,
         overrides: Mapping[str, Any]) -> dict[str, Any]:
    o = scenario_options(scenario, friction, overrides)
    results = simulate_scenario(scenario, plant, friction=friction, **overrides)
    summary = _summary(scenario, o, results)
    if out_dir is not None:
        from ..viz.time_series import plot_rho_comparison, save_figure

        d = Path(out_dir)
        d.mkdir(parents=True, exist_ok=True)
        spec = SCENARIOS[scenario]
        title = spec["title"] + (" (ground friction)" if summary["friction"] else "")
        fig = plot_rho_comparison(results, title, show_velocity=scenario == "balance")
        summary["figure"] = str(save_figure(fig, d / spec["figure"]))
        files = {}
        for name, res in results.items():
            files[name] = str(res.save(d / f"{scenario}_{name}.npz"))
        summary["time_series"] = files
        write_json(d / f"{scenario}.json", summary)
    return summary


def run_balance(plant: str = "both", *, out_dir: str | Path | None = None,
                friction: bool = False, **overrides: Any) -> dict[str, Any]:
    """Scenario ``balance`` (Fig. 2): zero input from rho0 = 0.1 rad, 10 s.

    Parameters
    ----------
    plant : {"lqr", "pfl", "both"}
    out_dir : path, optional
        Write ``fig2.png``, ``balance_<plant>.npz`` and ``balance.json`` there.
    friction : bool
        Ground friction b_g = 2 N m s/rad.
    **overrides
        See :func:`simulate_scenario`.

    Returns
    -------
    dict
        JSON-able summary: scenario, plants, overall status, parameters and per-plant
        status and :func:`scenario_metrics` (e.g. ``rho_rms_1_T`` is the RMS over [1, 10] s).
    """
    return _run("balance", plant, out_dir, friction, overrides)


def run_constant_velocity(plant: str = "both", *, out_dir: str | Path | None = None,
                          friction: bool = False, **overrides: Any) -> dict[str, Any]:
    """Scenario ``constant_velocity`` (Fig. 3): v_d = 0.5 m/s, omega_d = 1 rad/s, 15 s.

    Same arguments and summary as :func:`run_balance`; writes ``fig3.png``.
    """
    return _run("constant_velocity", plant, out_dir, friction, overrides)


# --------------------------------------------------------------------------- region of attraction
ROA_FALL_LIMIT = 1.5  # rad: body close to horizontal, the physical fall


def _recovered(res: SimResult, rho_tol: float = 0.05, rhodot_tol: float = 0.1) -> bool:
    if res.status != "completed":
        return False
    w = res.t >= res.t[-1] - 1.0
    return bool(np.max(np.abs(res["rho"][w])) < rho_tol
                and np.max(np.abs(res["rhodot"][w])) < rhodot_tol)


def recovers(plant: str, rho0: float, *, horizon: float = 5.0, **overrides: Any) -> bool:
    """True if ``plant`` ("lqr"/"pfl", velocity command 0) recovers from rho0 at rest.

    Recovery: the run completes ``horizon`` seconds without |rho| exceeding
    ``fall_limit`` (default :data:`ROA_FALL_LIMIT` = 1.5 rad, the body nearly lying on
    the ground) and, over its last second, |rho| < 0.05 rad and |rho_dot| < 0.1 rad/s
    (back near upright and slow, inside the linear basin). Torque saturation is on.
    """
    o: dict[str, Any] = {"pfl_mode": "velocity", "fall_limit": ROA_FALL_LIMIT}
    o.update(overrides)
    res = simulate_scenario("balance", plant, rho0=rho0, duration=horizon, **o)[plant]
    return _recovered(res)


def region_of_attraction(plant: str, *, grid: float = 0.01, horizon: float = 5.0,
                         rho_limit: float = 1.45, **overrides: Any) -> dict[str, Any]:
    """Largest recoverable rho0 > 0 on a grid, scanning upward from ``grid``.

    The run is the ``balance`` scenario with v_d = omega_d = 0 (the PFL in its velocity
    mode, i.e. balancing in place), from rest, saturation on, for ``horizon`` seconds;
    recovery is :func:`recovers`. The scan stops at the first failure; the model is
    symmetric under rho -> -rho, so the negative side is the mirror image.

    Returns
    -------
    dict
        ``{"plant", "roa", "first_failure", "grid", "horizon", "fall_limit"}`` (``roa``
        = 0 when even the first grid point fails; ``first_failure`` is None when none
        failed up to ``rho_limit``).
    """
    n = int(math.floor(rho_limit / grid + 1e-9))
    roa, first_fail = 0.0, None
    for i in range(1, n + 1):
        rho0 = round(i * grid, 10)
        if recovers(plant, rho0, horizon=horizon, **overrides):
            roa = rho0
        else:
            first_fail = rho0
            break
    return {"plant": plant, "roa": roa, "first_failure": first_fail, "grid": grid,
            "horizon": horizon, "fall_limit": overrides.get("fall_limit", ROA_FALL_LIMIT)}


# --------------------------------------------------------------------------- claims
_SMALL = 1e-3  # rad: a mean lean smaller than this counts as zero


def _m(res: SimResult, scenario: str, **kw: Any) -> dict[str, float]:
    spec = SCENARIOS[scenario]
    return scenario_metrics(res, v_d=kw.get("v_d", spec["v_d"]),
                            omega_d=kw.get("omega_d", spec["omega_d"]),
                            rho0=kw.get("rho0", spec["rho0"]))


def _pick(m: Mapping[str, float], *keys: str) -> dict[str, float]:
    return {k: m[k] for k in keys}


# --------------------------------------------------------------------------- criteria
# Pure functions of measured numbers (scenario_metrics dicts), so that each criterion is
# testable on constructed inputs; balance_claims documents them in words.
def criterion_c1(pfl: Mapping[str, float], lqr: Mapping[str, float]) -> tuple[str, list[bool]]:
    """C1: PFL rho RMS over [1, 10] s < LQR's; PFL min rho >= -1e-3 rad (no undershoot)."""
    checks = [pfl["rho_rms_1_T"] < lqr["rho_rms_1_T"], pfl["min_rho"] >= -_SMALL]
    return status_all_any(checks), checks


def criterion_c2(pfl: Mapping[str, float], lqr: Mapping[str, float]) -> tuple[str, list[bool]]:
    """C2: PFL max |rho_dot| < LQR's; PFL total variation of rho < LQR's (whole run)."""
    checks = [pfl["max_abs_rhodot"] < lqr["max_abs_rhodot"],
              pfl["rho_total_variation"] < lqr["rho_total_variation"]]
    return status_all_any(checks), checks


def criterion_c3(pfl: Mapping[str, float], pfl_friction: Mapping[str, float]
                 ) -> tuple[str, tuple[bool, bool]]:
    """C3: PFL mean rho over the last 5 s > +1e-3 rad; default, else with friction."""
    default = pfl["mean_rho_last5"] > _SMALL
    friction = pfl_friction["mean_rho_last5"] > _SMALL
    return status_primary_fallback(default, friction), (default, friction)


def criterion_c4(lqr: Mapping[str, float], sensitivity: Mapping[str, Mapping[str, float]]
                 ) -> tuple[str, tuple[bool, bool], dict[str, bool]]:
    """C4: LQR mean rho over the last 5 s < -1e-3 rad and its std > 1e-3 rad. Both in the
    default: reproduced; both in a sensitivity run, or one in the default: partial."""

    def checks(m: Mapping[str, float]) -> tuple[bool, bool]:
        return m["mean_rho_last5"] < -_SMALL, m["std_rho_last5"] > _SMALL

    default = checks(lqr)
    both = {n: all(checks(m)) for n, m in sensitivity.items()}
    if all(default):
        return REPRODUCED, default, both
    return status_primary_fallback(False, [any(default), *both.values()]), default, both


def criterion_c5(lqr: Mapping[str, float], pfl: Mapping[str, float],
                 pairs: Mapping[str, tuple[Mapping[str, float], Mapping[str, float]]]
                 ) -> tuple[str, bool, dict[str, bool]]:
    """C5: LQR mean |rho| < PFL's in the default; else in a sensitivity (LQR, PFL) pair."""
    default = lqr["mean_abs_rho"] < pfl["mean_abs_rho"]
    sens = {n: a["mean_abs_rho"] < b["mean_abs_rho"] for n, (a, b) in pairs.items()}
    return status_primary_fallback(default, sens.values()), default, sens


C6_V_TOL = 1e-3  # m/s: the PFL tracks "better" only by more than this


def criterion_c6(abs_v_error: Mapping[str, float]) -> tuple[str, dict[str, bool], str]:
    """C6: the PFL's speed error |v_d - mean v| (last 5 s at v_d = 0.5 m/s) is smaller, by
    more than 1e-3 m/s, than the LQR's. Two comparisons: against the paper's LQR (its
    literal references (C), eqs. (7)/(9), open loop in velocity), frictionless and with
    friction b_g = 2 known to the models; and against the LQR variants that do track
    speed, references (A) integrated and (B) velocity-only, in both conditions.
    Reproduced if the PFL beats every variant; partial if it beats the paper's LQR in both
    conditions but not every tracking variant (or only some comparisons hold); else not
    reproduced. The third return value says which comparison holds."""
    e = abs_v_error
    pairs = (("lqr_C", "pfl"), ("lqr_C_friction", "pfl_friction"), ("lqr_A", "pfl"),
             ("lqr_B", "pfl"), ("lqr_A_friction", "pfl_friction"),
             ("lqr_B_friction", "pfl_friction"))
    checks = {f"pfl_below_{k}": bool(e[p] + C6_V_TOL < e[k]) for k, p in pairs}
    paper = checks["pfl_below_lqr_C"] and checks["pfl_below_lqr_C_friction"]
    tracking = [v for k, v in checks.items() if not k.startswith("pfl_below_lqr_C")]
    if paper and all(tracking):
        return "reproduced", checks, "the paper's LQR (C) and the tracking LQRs (A, B)"
    if paper:
        return "partial", checks, "the paper's LQR (C) only, not the tracking LQRs (A, B)"
    if any(checks.values()):
        return "partial", checks, "some comparisons only (see checks)"
    return "not_reproduced", checks, "none"


def balance_claims(quick: bool = False, *, out_dir: str | Path | None = None
                   ) -> list[dict[str, Any]]:
    """Compute claims C1-C6 (equations.md 7) from the Fig. 2 / Fig. 3 runs.

    Default configuration ("default"): default parameters, frictionless, LQR with the
    Bryson weights of equations.md 4.3 and the integrated references (4.2 A), PFL with
    K1 = 10, K2 = 25, k_rho = 0.114 (k_v = 1), k_omega = 3, rho_max = 0.3; 1 ms RK4, 1 kHz
    control, torque limit 100 N m. "Friction" adds b_g = 2 N m s/rad to plant and models.

    Fixed criteria (thresholds chosen before looking at the numbers):

    * **C1** (Fig. 2, PFL regulates rho better): two checks on the ``balance`` runs,
      (i) PFL RMS of rho over [1, 10] s < LQR's and (ii) no PFL undershoot,
      min rho >= -1e-3 rad. Both -> reproduced, one -> partial, none -> not_reproduced.
      Caveat (stated in the criterion): the PFL is in the zero-input mode and rolls on
      at ~0.2 m/s (x ~ 2 m at 10 s), while the LQR returns to x = 0.
    * **C2** (Fig. 3, PFL much smoother): on the default ``constant_velocity`` runs over
      the whole 15 s, (i) PFL max |rho_dot| < LQR's and (ii) PFL total variation of rho
      < LQR's. Both / one / none. (The 10-15 s tail alone, where both have settled to
      ~1e-5 rad, is reported as information only.)
    * **C3** (PFL holds a positive lean): PFL mean rho over the last 5 s > +1e-3 rad.
      Holds in the default -> reproduced; only with friction -> partial; else
      not_reproduced.
    * **C4** (LQR leans backward, no steady state): (i) LQR mean rho over the last 5 s
      < -1e-3 rad and (ii) oscillation, std of rho over the last 5 s > 1e-3 rad. Both in
      the default -> reproduced; both in one of the LQR sensitivity runs (friction, mild
      weights Q = I R = I, references B or C) or exactly one in the default -> partial;
      else not_reproduced.
    * **C5** (average |rho| smaller for LQR): LQR mean |rho| over the whole 15 s < PFL's.
      Default -> reproduced; only in a sensitivity pair (friction; PFL k_v = 3 vs default
      LQR; mild LQR vs default PFL) -> partial; else not_reproduced. (The last-5-s
      means, ~1e-6 rad for both, are reported as information only.)
    * **C6** (PFL closed-loop, LQR "effectively open-loop" velocity control): the PFL's
      |v_d - mean v| over the last 5 s is compared, with a 1e-3 m/s margin, with the
      LQR variants that track speed, references (A) and (B), frictionless and with
      friction known to the models: below all four -> reproduced; below some ->
      partial; none -> not_reproduced (:func:`criterion_c6`).

    Parameters
    ----------
    quick : bool
        Run only the configurations that the statuses depend on (skips the display-only
        sensitivity runs: unmodelled friction, paper-literal PFL, discrete LQR, mild
        weights in Fig. 2, references B/C without friction, k_v = 3 with friction).
        The statuses are the same in both modes.
    out_dir : path, optional
        Also write fig2.png / fig3.png and the default runs' time series there.

    Returns
    -------
    list of dict
        The six claim records (:class:`~wipservo.experiments.claims.Claim` dicts); each
        ``measured`` has the headline numbers and a ``sensitivity`` sub-dict.
    """
    cv, bal = "constant_velocity", "balance"
    # ---- runs the statuses depend on
    if out_dir is not None:
        run_balance("both", out_dir=out_dir)
        run_constant_velocity("both", out_dir=out_dir)
    b = simulate_scenario(bal, "both")
    c = simulate_scenario(cv, "both")
    cf = simulate_scenario(cv, "both", friction=True)
    lqr_b_f = simulate_scenario(cv, "lqr", friction=True, lqr_reference="velocity")["lqr"]
    lqr_c_f = simulate_scenario(cv, "lqr", friction=True, lqr_reference="literal")["lqr"]
    lqr_mild = simulate_scenario(cv, "lqr", lqr_weights="mild")["lqr"]
    pfl_kv3 = simulate_scenario(cv, "pfl", pfl_k_rho=K_RHO_KV3)["pfl"]
    lqr_b = simulate_scenario(cv, "lqr", lqr_reference="velocity")["lqr"]
    lqr_c = simulate_scenario(cv, "lqr", lqr_reference="literal")["lqr"]

    mb = {k: _m(r, bal) for k, r in b.items()}
    mc = {k: _m(r, cv) for k, r in c.items()}
    mcf = {k: _m(r, cv) for k, r in cf.items()}
    m_lqr_b_f, m_lqr_c_f = _m(lqr_b_f, cv), _m(lqr_c_f, cv)
    m_lqr_mild, m_pfl_kv3 = _m(lqr_mild, cv), _m(pfl_kv3, cv)
    m_lqr_b, m_lqr_c = _m(lqr_b, cv), _m(lqr_c, cv)

    # ---- display-only sensitivity runs
    extra: dict[str, dict[str, float]] = {}
    if not quick:
        extra["balance_lqr_mild"] = _m(simulate_scenario(bal, "lqr", lqr_weights="mild")["lqr"],
                                       bal)
        extra["balance_lqr_discrete"] = _m(
            simulate_scenario(bal, "lqr", lqr_discrete=True)["lqr"], bal)
        extra["balance_pfl_paper_literal"] = _m(
            simulate_scenario(bal, "pfl", pfl_variant="paper_literal")["pfl"], bal)
        bf = simulate_scenario(bal, "both", friction=True)
        extra["balance_lqr_friction"] = _m(bf["lqr"], bal)
        extra["balance_pfl_friction"] = _m(bf["pfl"], bal)
        extra["cv_pfl_kv3_friction"] = _m(
            simulate_scenario(cv, "pfl", friction=True, pfl_k_rho=K_RHO_KV3)["pfl"], cv)
        um = simulate_scenario(cv, "both", friction=True, controller_friction=False)
        extra["cv_lqr_unmodelled_friction"] = _m(um["lqr"], cv)
        extra["cv_pfl_unmodelled_friction"] = _m(um["pfl"], cv)
        extra["cv_lqr_discrete"] = _m(simulate_scenario(cv, "lqr", lqr_discrete=True)["lqr"],
                                      cv)

    def sens(*names: str, keys: tuple[str, ...]) -> dict[str, dict[str, float]]:
        return {n: _pick(extra[n], *keys) for n in names if n in extra}

    base_params = {
        "lqr": {"Q": "diag(1,1,1,1,400,4)", "R": "diag(1/400,1/400)",
                "reference": "integrated (4.2 A)", "rate_hz": 1000},
        "pfl": {"K1": 10.0, "K2": 25.0, "k_rho": K_RHO_KV1,
                "k_v": pfl_equivalent_kv(WIPParams(), 25.0, K_RHO_KV1), "k_omega": 3.0,
                "rho_max": 0.3, "variant": "exact"},
        "plant": {"dt": 1e-3, "torque_limit": 100.0, "ground_damping": 0.0},
    }
    claims: list[Claim] = []

    # C1 -------------------------------------------------------------------------------
    k = ("rho_rms_1_T", "min_rho", "undershoot", "rho_at_1s", "settle_time_001",
         "max_abs_tau", "final_v", "final_x")
    st1, c1 = criterion_c1(mb["pfl"], mb["lqr"])
    claims.append(Claim(
        "C1", "Zero input (Fig. 2): PFL regulates rho about 0 much better than LQR",
        "reproduced if PFL rho RMS over [1, 10] s < LQR's AND PFL min rho >= -1e-3 rad "
        "(no undershoot); partial if one holds. Caveat: the PFL runs in the zero-input "
        "mode (a = alpha = 0, no velocity or position loop), so it keeps rolling "
        "(final_v, final_x) while the LQR returns to x = 0; the missing undershoot is "
        "bought with that drift",
        {"pfl": _pick(mb["pfl"], *k), "lqr": _pick(mb["lqr"], *k),
         "checks": {"pfl_rms_lower": c1[0], "pfl_no_undershoot": c1[1]},
         "sensitivity": sens("balance_lqr_mild", "balance_lqr_discrete",
                             "balance_pfl_paper_literal", "balance_lqr_friction",
                             "balance_pfl_friction", keys=k)},
        st1,
        {**base_params, "scenario": "balance", "rho0": 0.1, "duration": 10.0,
         "pfl_mode": "zero_input"}))

    # C2 -------------------------------------------------------------------------------
    k = ("max_abs_rhodot", "rho_total_variation", "max_abs_rho", "max_abs_rhodot_last5",
         "rho_total_variation_last5")
    st2, c2 = criterion_c2(mc["pfl"], mc["lqr"])
    claims.append(Claim(
        "C2", "Constant v = 0.5 m/s, omega = 1 rad/s (Fig. 3): PFL response much smoother",
        "reproduced if, over the whole 15 s, PFL max |rho_dot| < LQR's AND PFL total "
        "variation of rho < LQR's; partial if one holds",
        {"pfl": _pick(mc["pfl"], *k), "lqr": _pick(mc["lqr"], *k),
         "checks": {"pfl_max_rhodot_lower": c2[0], "pfl_tv_lower": c2[1],
                    # informational, not used for the status: the 10-15 s tail alone
                    "info_pfl_max_rhodot_lower_10_15": mc["pfl"]["max_abs_rhodot_last5"]
                    < mc["lqr"]["max_abs_rhodot_last5"],
                    "info_pfl_tv_lower_10_15": mc["pfl"]["rho_total_variation_last5"]
                    < mc["lqr"]["rho_total_variation_last5"]},
         "sensitivity": {"pfl_kv3": _pick(m_pfl_kv3, *k), "lqr_mild": _pick(m_lqr_mild, *k),
                         "pfl_friction": _pick(mcf["pfl"], *k),
                         "lqr_friction": _pick(mcf["lqr"], *k)}},
        st2,
        {**base_params, "scenario": "constant_velocity", "v_d": 0.5, "omega_d": 1.0,
         "duration": 15.0}))

    # C3 -------------------------------------------------------------------------------
    k = ("mean_rho_last5", "std_rho_last5", "v_mean_last5")
    st3, (c3_default, c3_fric) = criterion_c3(mc["pfl"], mcf["pfl"])
    claims.append(Claim(
        "C3", "In Fig. 3 the PFL holds a positive (forward) steady lean",
        "reproduced if PFL mean rho over the last 5 s > +1e-3 rad in the default "
        "(frictionless) run; partial if only with ground friction b_g = 2; else "
        "not_reproduced",
        {"pfl": _pick(mc["pfl"], *k), "pfl_friction": _pick(mcf["pfl"], *k),
         "checks": {"default": c3_default, "friction": c3_fric},
         "sensitivity": {"pfl_kv3": _pick(m_pfl_kv3, *k),
                         **sens("cv_pfl_kv3_friction", "cv_pfl_unmodelled_friction",
                                keys=k)}},
        st3,
        {**base_params, "scenario": "constant_velocity", "friction_b_g": FRICTION_B_G}))

    # C4 -------------------------------------------------------------------------------
    k = ("mean_rho_last5", "std_rho_last5", "crossings_last5", "min_rho", "v_mean_last5")
    c4_sens = {"lqr_friction": mcf["lqr"], "lqr_mild": m_lqr_mild, "lqr_ref_B": m_lqr_b,
               "lqr_ref_C": m_lqr_c, "lqr_ref_B_friction": m_lqr_b_f,
               "lqr_ref_C_friction": m_lqr_c_f}
    st4, c4d, sens_both = criterion_c4(mc["lqr"], c4_sens)
    claims.append(Claim(
        "C4", "In Fig. 3 the LQR leans backward (negative rho) with no steady state",
        "reproduced if LQR mean rho over the last 5 s < -1e-3 rad AND its std there "
        "> 1e-3 rad in the default run; partial if both hold in an LQR sensitivity run "
        "(friction, mild weights, references B/C) or one holds in the default; else "
        "not_reproduced",
        {"lqr": _pick(mc["lqr"], *k),
         "checks": {"negative_mean": c4d[0], "oscillating": c4d[1],
                    "sensitivity_both": sens_both},
         "sensitivity": {n: _pick(m, *k) for n, m in c4_sens.items()}},
        st4, {**base_params, "scenario": "constant_velocity"}))

    # C5 -------------------------------------------------------------------------------
    k = ("mean_abs_rho", "mean_abs_rho_last5", "max_abs_rho")
    st5, c5d, c5s = criterion_c5(mc["lqr"], mc["pfl"], {
        "friction": (mcf["lqr"], mcf["pfl"]), "pfl_kv3": (mc["lqr"], m_pfl_kv3),
        "lqr_mild": (m_lqr_mild, mc["pfl"])})
    claims.append(Claim(
        "C5", "In Fig. 3 the average |rho| is smaller for the LQR than for the PFL",
        "reproduced if LQR mean |rho| over 15 s < PFL's in the default run; partial if "
        "only in a sensitivity pair (friction; PFL k_v = 3; mild LQR weights); else "
        "not_reproduced",
        {"lqr": _pick(mc["lqr"], *k), "pfl": _pick(mc["pfl"], *k),
         "checks": {"default": c5d, **c5s,
                    # informational, not used for the status: the 10-15 s tail alone
                    "info_default_last5": mc["lqr"]["mean_abs_rho_last5"]
                    < mc["pfl"]["mean_abs_rho_last5"]},
         "sensitivity": {"pfl_kv3": _pick(m_pfl_kv3, *k), "lqr_mild": _pick(m_lqr_mild, *k),
                         "pfl_friction": _pick(mcf["pfl"], *k),
                         "lqr_friction": _pick(mcf["lqr"], *k)}},
        st5,
        {**base_params, "scenario": "constant_velocity"}))

    # C6 -------------------------------------------------------------------------------
    k = ("v_mean_last5", "v_error_last5", "omega_rel_error_last5", "mean_rho_last5")
    e = {"pfl": abs(mc["pfl"]["v_error_last5"]), "lqr_A": abs(mc["lqr"]["v_error_last5"]),
         "lqr_B": abs(m_lqr_b["v_error_last5"]),
         "pfl_friction": abs(mcf["pfl"]["v_error_last5"]),
         "lqr_A_friction": abs(mcf["lqr"]["v_error_last5"]),
         "lqr_B_friction": abs(m_lqr_b_f["v_error_last5"]),
         "lqr_C": abs(m_lqr_c["v_error_last5"]),
         "lqr_C_friction": abs(m_lqr_c_f["v_error_last5"])}
    st6, c6, holds6 = criterion_c6(e)
    claims.append(Claim(
        "C6", "PFL gives closed-loop velocity control; LQR is effectively open-loop",
        " ".join(criterion_c6.__doc__.split()),
        {"abs_v_error": e, "holds_against": holds6,
         "pfl_friction": _pick(mcf["pfl"], *k), "lqr_A_friction": _pick(mcf["lqr"], *k),
         "lqr_B_friction": _pick(m_lqr_b_f, *k), "lqr_C_friction": _pick(m_lqr_c_f, *k),
         "frictionless": {"pfl": _pick(mc["pfl"], *k), "lqr_A": _pick(mc["lqr"], *k),
                          "lqr_B": _pick(m_lqr_b, *k), "lqr_C": _pick(m_lqr_c, *k)},
         "checks": c6,
         "sensitivity": sens("cv_lqr_unmodelled_friction", "cv_pfl_unmodelled_friction",
                             "cv_pfl_kv3_friction", "cv_lqr_discrete", keys=k)},
        st6,
        {**base_params, "scenario": "constant_velocity", "friction_b_g": FRICTION_B_G}))

    return [cl.to_dict() for cl in claims]
