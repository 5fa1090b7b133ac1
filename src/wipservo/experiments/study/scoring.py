"""One run of a study and its row: outcome, metrics, the success statistics."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from scipy import stats

from ...errors import InputError
from ...params._validate import check_int, check_real
from ...sim import SimResult
from ..assemble import assemble, merge_tables, run_assembled, values_to_tables
from ..claims import jsonable
from ..schema import SCENARIO_TABLES

STUDY_SCENARIOS = ("annulus", "balance", "constant_velocity")
SUCCESS_STATUS = {"annulus": "done", "balance": "completed", "constant_velocity": "completed"}
_PLANTS = {"annulus": ("kinematic", "lqr", "pfl"), "balance": ("lqr", "pfl"),
           "constant_velocity": ("lqr", "pfl")}
#: The tables a study's or sweep's base may hold: the scenario's own (the one list).
_BASE_TABLES = {s: set(SCENARIO_TABLES[s]) for s in STUDY_SCENARIOS}
ENGINES = ("python", "compiled", "auto")
_INF = math.inf


_ROW_METRICS = ("t_end", "completion_time", "max_abs_beta", "max_abs_rho", "rms_rho",
                "switches", "final_e_r", "final_e_theta", "annulus_violation_m",
                "min_dots_in_image", "fov_kept", "theta_est_max_err", "theta_est_rms_err",
                "v_meas_max_err", "v_meas_rms_err", "rho_meas_max_err", "rho_meas_rms_err")
WRONG_POSE = "done_wrong_pose"
THETA_TOL = 0.1
_STAT_METRICS = ("completion_time", "max_abs_beta", "max_abs_rho", "rms_rho", "t_end")


#: Format of study.json. 2: run seeds are full 64-bit and every run's noise comes from
#: the one-loop generator (MRG32k3a, wipservo.sim.rng), the same in every engine.


# --------------------------------------------------------------------------- statistics
def clopper_pearson(successes: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Exact (Clopper-Pearson) confidence interval of a binomial proportion.

    Parameters
    ----------
    successes : int
        Number of successes k, ``0 <= k <= n``.
    n : int
        Number of trials, ``n >= 1``.
    confidence : float
        Two-sided confidence level in (0, 1).

    Returns
    -------
    (float, float)
        ``(lower, upper)``: ``Beta(a/2; k, n-k+1)`` and ``Beta(1-a/2; k+1, n-k)``
        quantiles (``a = 1 - confidence``), 0 and 1 at the ends.

    Examples
    --------
    >>> [round(x, 4) for x in clopper_pearson(5, 10)]
    [0.1871, 0.8129]
    """
    n = check_int("clopper_pearson", "n", n, low=1)
    k = check_int("clopper_pearson", "successes", successes, low=0)
    if k > n:
        raise InputError(f"clopper_pearson.successes = {k}: out of range, allowed [0, {n}]")
    conf = check_real("clopper_pearson", "confidence", confidence, low=0.0, high=1.0,
                      high_inclusive=False)
    a = 1.0 - conf
    lo = 0.0 if k == 0 else float(stats.beta.ppf(a / 2, k, n - k + 1))
    hi = 1.0 if k == n else float(stats.beta.ppf(1 - a / 2, k + 1, n - k))
    return lo, hi


def _describe(x: Sequence[float]) -> dict[str, Any]:
    arr = np.asarray([v for v in x if v is not None and math.isfinite(v)], dtype=float)
    if len(arr) == 0:
        return {"n": 0}
    return {"n": int(len(arr)), "mean": float(np.mean(arr)), "std": float(np.std(arr)),
            "min": float(np.min(arr)), "median": float(np.median(arr)),
            "p95": float(np.percentile(arr, 95)), "max": float(np.max(arr))}


# --------------------------------------------------------------------------- one run
def _build(scenario: str, plant: str, base: Mapping[str, Any], values: Mapping[str, Any],
           sim_seed: int) -> dict[str, Any]:
    """The components of one run: the base tables with the run's values merged, through
    the one assembly (:func:`wipservo.experiments.assemble.assemble`)."""
    return assemble(scenario, plant, merge_tables(base, values_to_tables(values)), sim_seed)


def run_one(scenario: str, plant: str, values: Mapping[str, Any] | None = None,
            seed: int = 0, *, base: Mapping[str, Any] | None = None,
            engine: str = "auto") -> SimResult:
    """One run of a study with concrete perturbation values.

    Parameters
    ----------
    scenario : {"annulus", "balance", "constant_velocity"}
    plant : str
        ``kinematic``, ``lqr`` or ``pfl`` for the annulus; ``lqr`` or ``pfl`` otherwise.
    values : mapping, optional
        Concrete values as :func:`sample_run_values` returns them.
    seed : int
        Simulation seed (``SimConfig.seed``).
    base : mapping, optional
        Scenario tables as in a scenario TOML file (``robot``, ``task``, ``sim``, ...).
    engine : {"auto", "compiled", "python"}
        Execution mode (:func:`wipservo.sim.simulate`); the same bits in each.

    Returns
    -------
    SimResult
        With ``meta["metrics"]`` and ``meta["study_values"]``
        (:func:`~wipservo.experiments.assemble.run_assembled`).
    """
    if engine not in ENGINES:
        raise InputError(f"engine = {engine!r}: allowed {', '.join(ENGINES)}")
    values = dict(values or {})
    return run_assembled(_build(scenario, plant, base or {}, values, seed), engine, values)


def _outcome(scenario: str, status: str, metrics: Mapping[str, Any], theta_tol: float) -> str:
    if status != SUCCESS_STATUS[scenario]:
        return status
    if scenario == "annulus":
        e = metrics.get("final_e_theta")
        if e is None or not abs(e) <= theta_tol:
            return WRONG_POSE
    return "success"


def _row_head(scenario: str, index: int, sim_seed: int, status: str, message: str,
              metrics: Mapping[str, Any], values: Mapping[str, Any], theta_tol: float,
              engine: str) -> dict[str, Any]:
    outcome = _outcome(scenario, status, metrics, theta_tol)
    row: dict[str, Any] = {"index": index, "seed": sim_seed, "status": status,
                           "outcome": outcome, "success": outcome == "success"}
    for k in _ROW_METRICS:
        row[k] = metrics.get(k)
    row["engine"] = engine
    row["message"] = message
    row["values"] = dict(values)
    return jsonable(row)


def state_metrics(scenario: str, X: np.ndarray, status: str, r_star: float | None = None,
                  annulus: tuple[float, float] | None = None) -> dict[str, Any]:
    """The row metrics of one run from its final episode state ``X`` alone.

    The batch records nothing, so a study row comes from the running statistics of the
    episode state (:mod:`wipservo.sim.layout`: ``max_abs_rho``, ``sum_rho2``,
    ``frame_statistics``, the last frame's measurement, the servo's switch count), the
    same in the interpreted and the compiled loop. :func:`recorded_metrics` computes the
    same numbers from a recorded run (the check of ``replay_checks`` and the tests).

    Parameters
    ----------
    scenario : str
    X : ndarray
        Final episode state.
    status : str
        The run's end status.
    r_star, annulus : float and (float, float), optional
        The annulus task's goal range and [r_min, r_max] (annulus only).
    """
    from ...control.servo import M_SWITCHES
    from ...sim import layout as lay

    nrec = X[lay.X_NREC]
    t_end = float(X[lay.X_LAST_T]) if nrec > 0 else 0.0
    m: dict[str, Any] = {"t_end": t_end}
    if scenario != "annulus":
        if nrec > 0:
            m["max_abs_rho"] = float(X[lay.X_MAX_RHO])
            m["rms_rho"] = float(math.sqrt(X[lay.X_SUM_RHO2] / nrec))
        m["completion_time"] = None
        return m
    m["completion_time"] = t_end if status == "done" else None
    if X[lay.X_NFR] == 0 or not math.isfinite(X[lay.X_FSTAT + 1]):
        return m
    f, fs = lay.X_FMEAS, lay.X_FSTAT
    m["switches"] = (max(0, int(X[lay.X_SERVO + M_SWITCHES]))
                     if X[lay.X_SERVO_RAN] != 0.0 else 0)
    m["max_abs_beta"] = float(X[fs])
    m["min_dots_in_image"] = int(X[fs + 3])
    m["fov_kept"] = bool(m["min_dots_in_image"] >= 5)
    assert annulus is not None and r_star is not None
    m["annulus_violation_m"] = float(max(0.0, annulus[0] - float(X[fs + 1]),
                                         float(X[fs + 2]) - annulus[1]))
    m["max_abs_rho"] = float(X[lay.X_MAX_RHO])
    m["rms_rho"] = float(math.sqrt(X[lay.X_SUM_RHO2] / nrec))
    m["final_e_r"] = float(X[f + 3] - r_star)
    m["final_e_theta"] = float(X[f + 5])
    e = lay.X_ESTAT
    m["theta_est_max_err"] = float(X[e + 1]) if X[e] > 0 else None
    m["theta_est_rms_err"] = float(math.sqrt(X[e + 2] / X[e])) if X[e] > 0 else None
    m["v_meas_max_err"] = float(X[e + 4])
    m["v_meas_rms_err"] = float(math.sqrt(X[e + 5] / X[e + 3]))
    m["rho_meas_max_err"] = float(X[e + 6])
    m["rho_meas_rms_err"] = float(math.sqrt(X[e + 7] / X[e + 3]))
    return m


def recorded_metrics(scenario: str, res: SimResult) -> dict[str, Any]:
    """The row metrics of :func:`state_metrics` from a recorded run (an independent check).

    Everything but ``rms_rho`` is taken from ``res.meta["metrics"]`` (the recorded
    metrics of :func:`run_one`); ``rms_rho`` is the root of the sequential sum of rho^2
    over the records, the sum the episode state keeps.
    """
    m = dict(res.meta.get("metrics", {}))
    rho = res["rho"]
    out = {k: m.get(k) for k in _ROW_METRICS}
    out["t_end"] = res.t_end
    if len(rho):
        out["rms_rho"] = float(math.sqrt(float(np.cumsum(rho * rho)[-1]) / len(rho)))
        out["max_abs_rho"] = float(np.max(np.abs(rho)))
    if scenario == "annulus" and out.get("switches") is None and len(res.frames["t"]):
        out["switches"] = 0
    return out


def state_row(scenario: str, job: Mapping[str, Any], status: str, message: str,
              X: np.ndarray, b: Mapping[str, Any], theta_tol: float,
              engine: str) -> dict[str, Any]:
    """The table row of one run from its final episode state (:func:`state_metrics`)."""
    if scenario == "annulus":
        sp = b["task"].servo
        m = state_metrics(scenario, X, status, sp.r_star, (sp.r_min, sp.r_max))
    else:
        m = state_metrics(scenario, X, status)
    return _row_head(scenario, int(job["index"]), int(job["seed"]), status, message, m,
                     job["values"], theta_tol, engine)


def _row(scenario: str, index: int, sim_seed: int, res: SimResult,
         values: Mapping[str, Any], theta_tol: float = THETA_TOL) -> dict[str, Any]:
    """The table row of a recorded run (:func:`recorded_metrics`); equals its state row."""
    return _row_head(scenario, index, sim_seed, res.status, res.message,
                     recorded_metrics(scenario, res), values, theta_tol,
                     res.meta.get("engine", "python"))
