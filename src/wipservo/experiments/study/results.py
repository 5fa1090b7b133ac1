"""A finished study: its table, DataFrame, Parquet, CSV and figure."""

from __future__ import annotations

import csv
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..._atomic import atomic_path, save_figure, write_json
from ...sim import STATUSES
from ..claims import jsonable
from .scoring import (
    _INF,
    _ROW_METRICS,
    _STAT_METRICS,
    SUCCESS_STATUS,
    THETA_TOL,
    _describe,
    clopper_pearson,
)

STUDY_FORMAT = "wipservo-study-2"
#: Table formats beside runs.csv (``--export``).
EXPORTS = ("parquet",)



# --------------------------------------------------------------------------- results
@dataclass
class StudyResult:
    """Outcome of a study.

    Attributes
    ----------
    scenario, plant : str
    n_runs, seed : int
    perturbations : dict
        The perturbation specification as given (normalised).
    base : dict
        Scenario tables the runs started from.
    engine : str
    runs : list of dict
        Per-run rows: ``index``, ``seed`` (simulation seed), ``status``, ``outcome``,
        ``success``, ``t_end``, ``completion_time``, ``max_abs_beta``, ``max_abs_rho``,
        ``rms_rho``, ``switches``, ``final_e_r``, ``final_e_theta``, ``engine``,
        ``message`` and ``values`` (the concrete perturbation values of the run); on the
        MuJoCo plant also ``max_slip_m_s``, ``slipped``, ``max_abs_roll_rad``, ``tipped``
        (:func:`wipservo.experiments.physics.plant_row`).
    worst : list of int
        Indices of the worst runs (failures first, then the longest completions or the
        largest max |rho|).
    files : dict
        Paths written by :meth:`save` (and the worst-run ``.npz`` files).
    wall_time_s : float
    """

    scenario: str
    plant: str
    n_runs: int
    seed: int
    perturbations: dict[str, Any]
    base: dict[str, Any]
    engine: str
    runs: list[dict[str, Any]]
    worst: list[int] = field(default_factory=list)
    files: dict[str, Any] = field(default_factory=dict)
    wall_time_s: float = 0.0
    replay_checks: dict[str, bool] = field(default_factory=dict)
    theta_tol: float = THETA_TOL

    @property
    def successes(self) -> int:
        """Number of successful runs."""
        return sum(1 for r in self.runs if r["success"])

    @property
    def success_rate(self) -> float:
        """Fraction of successful runs."""
        return self.successes / self.n_runs

    @property
    def ci(self) -> tuple[float, float]:
        """Clopper-Pearson 95 % interval of the success rate."""
        return clopper_pearson(self.successes, self.n_runs)

    @property
    def breakdown(self) -> dict[str, int]:
        """Run count per end status (every status listed; sums to ``n_runs``)."""
        out = {s: 0 for s in STATUSES}
        for r in self.runs:
            out[r["status"]] = out.get(r["status"], 0) + 1
        return out

    @property
    def outcomes(self) -> dict[str, int]:
        """Run count per outcome (``success``, ``done_wrong_pose`` or a failure status)."""
        out: dict[str, int] = {}
        for r in self.runs:
            out[r["outcome"]] = out.get(r["outcome"], 0) + 1
        return dict(sorted(out.items(), key=lambda kv: (kv[0] != "success", kv[0])))

    @property
    def failures(self) -> dict[str, int]:
        """Counts of the outcomes other than success (the failure breakdown)."""
        return {k: v for k, v in self.outcomes.items() if k != "success"}

    def statistics(self) -> dict[str, dict[str, Any]]:
        """Summary statistics (n, mean, std, min, median, p95, max) of the run metrics.

        ``completion_time`` is over the successful runs only.
        """
        out = {}
        for k in _STAT_METRICS:
            rows = [r for r in self.runs if r["success"]] if k == "completion_time" else self.runs
            out[k] = _describe([r.get(k) for r in rows])
        return out

    def to_dataframe(self) -> Any:
        """The runs as a :class:`pandas.DataFrame` (one row per run, typed columns).

        Columns: ``index`` (int64), ``seed`` (uint64), ``status`` and ``outcome``
        (category), ``success`` (bool), the float metrics (float64, NaN where a run has
        none), ``switches`` and ``min_dots_in_image`` (nullable Int64), ``fov_kept``
        (nullable boolean), on the MuJoCo plant ``max_slip_m_s``, ``max_abs_roll_rad``
        (float64) and ``slipped``, ``tipped`` (nullable boolean; absent when no run is on
        MuJoCo), ``engine`` and ``message`` (string) and one column per sampled value.
        Needs the ``data`` extra (``pip install 'wipservo[data]'``).
        """
        return runs_dataframe(self.runs)

    def table(self) -> list[dict[str, Any]]:
        """Flat per-run rows (values as columns), as written to ``runs.csv``."""
        out = []
        for r in self.runs:
            flat = {k: v for k, v in r.items() if k != "values"}
            flat.update(r["values"])
            out.append(flat)
        return out

    def summary(self) -> dict[str, Any]:
        """JSON-able summary without the per-run rows."""
        lo, hi = self.ci
        return jsonable({
            "scenario": self.scenario, "plant": self.plant, "n_runs": self.n_runs,
            "seed": self.seed, "engine": self.engine, "perturbations": self.perturbations,
            "success_status": SUCCESS_STATUS[self.scenario],
            "theta_tol": self.theta_tol if self.scenario == "annulus" else None,
            "successes": self.successes,
            "success_rate": self.success_rate,
            "ci95": {"method": "clopper-pearson", "low": lo, "high": hi},
            "breakdown": self.breakdown, "outcomes": self.outcomes,
            "failures": self.failures,
            "statistics": self.statistics(), "worst": self.worst,
            "replay_checks": self.replay_checks, "files": self.files,
            "wall_time_s": self.wall_time_s,
        })

    def to_dict(self) -> dict[str, Any]:
        """Everything, JSON-able (the content of ``study.json``)."""
        d = self.summary()
        d["format"] = STUDY_FORMAT
        d["base"] = jsonable(self.base)
        d["runs"] = jsonable(self.runs)
        return d

    def save(self, out_dir: str | Path, figure: bool = True,
             export: Sequence[str] = ()) -> dict[str, str]:
        """Write ``study.json``, ``runs.csv``, (``figure``) ``study.png`` and the
        ``export`` formats (``"parquet"``: ``runs.parquet``) to ``out_dir``, atomically."""
        d = Path(out_dir)
        d.mkdir(parents=True, exist_ok=True)
        self.files["runs_csv"] = "runs.csv"
        _write_csv(d / "runs.csv", self.table())
        if "parquet" in export:
            write_parquet(self.to_dataframe(), d / "runs.parquet")
            self.files["runs_parquet"] = "runs.parquet"
        if figure:
            plot_study(self, d / "study.png")
            self.files["figure"] = "study.png"
        self.files["study_json"] = "study.json"
        write_json(d / "study.json", self.to_dict())
        return dict(self.files)

    def _criterion(self) -> str:
        ok = SUCCESS_STATUS[self.scenario]
        return f"{ok}, |e_theta| <= {self.theta_tol:g} rad" if self.scenario == "annulus" else ok

    def text(self) -> str:
        """A few human-readable lines."""
        lo, hi = self.ci
        pert = ", ".join(f"{k}={_short(v)}" for k, v in self.perturbations.items()) or "none"
        lines = [f"study {self.scenario} [{self.plant}]: {self.n_runs} runs, seed "
                 f"{self.seed}, perturbations: {pert}",
                 f"  success ({self._criterion()}) {self.successes}/{self.n_runs}"
                 f" = {100 * self.success_rate:.1f} %  (Clopper-Pearson 95 %: "
                 f"{100 * lo:.1f} - {100 * hi:.1f} %)"]
        fails = self.failures
        lines.append("  failures: " + (", ".join(f"{k} {v}" for k, v in fails.items())
                                       if fails else "none"))
        for k, s in self.statistics().items():
            if s.get("n"):
                lines.append(f"  {k:<16s} median {s['median']:.4g}  mean {s['mean']:.4g}  "
                             f"min {s['min']:.4g}  p95 {s['p95']:.4g}  max {s['max']:.4g}"
                             f"  (n = {s['n']})")
        if self.worst:
            by = {r["index"]: r for r in self.runs}
            lines.append("  worst runs: " + ", ".join(f"{i} ({by[i]['outcome']})"
                                                      for i in self.worst))
        lines.append(f"  wall time {self.wall_time_s:.1f} s")
        return "\n".join(lines)


_INT_METRICS = ("switches", "min_dots_in_image")


def runs_dataframe(runs: Sequence[Mapping[str, Any]]) -> Any:
    """Typed :class:`pandas.DataFrame` of run rows (:meth:`StudyResult.to_dataframe`)."""
    from ..._optional import require

    pd = require("pandas", "the run table as a DataFrame (to_dataframe, --export parquet)")
    n = len(runs)
    cols: dict[str, Any] = {
        "index": pd.array([int(r["index"]) for r in runs], dtype="int64"),
        "seed": np.array([int(r["seed"]) for r in runs], dtype=np.uint64),
        "status": pd.Categorical([r["status"] for r in runs], categories=list(STATUSES)),
        "outcome": pd.Categorical([r["outcome"] for r in runs]),
        "success": np.array([bool(r["success"]) for r in runs], dtype=bool),
    }
    for k in _ROW_METRICS:
        vals = [r.get(k) for r in runs]
        if k in _INT_METRICS:
            cols[k] = pd.array(vals, dtype="Int64")
        elif k == "fov_kept":
            cols[k] = pd.array(vals, dtype="boolean")
        else:
            cols[k] = np.array([np.nan if v is None else float(v) for v in vals])
    from ..physics import ROW_BOOL_COLUMNS, ROW_COLUMNS, ROW_TEXT_COLUMNS

    for k in ROW_COLUMNS:  # MuJoCo runs only; NaN / NA in the rows of analytic runs
        if any(k in r for r in runs):
            vals = [r.get(k) for r in runs]
            cols[k] = (pd.array(vals, dtype="boolean") if k in ROW_BOOL_COLUMNS else
                       pd.array(vals, dtype="string") if k in ROW_TEXT_COLUMNS else
                       np.array([np.nan if v is None else float(v) for v in vals]))
    cols["engine"] = pd.array([r.get("engine") for r in runs], dtype="string")
    cols["message"] = pd.array([r.get("message") for r in runs], dtype="string")
    keys = sorted({k for r in runs for k in r.get("values", {})})
    for k in keys:
        vals = [r.get("values", {}).get(k) for r in runs]
        if all(isinstance(v, bool) for v in vals):
            cols[k] = np.array(vals, dtype=bool)
        elif all(isinstance(v, int) and not isinstance(v, bool) for v in vals):
            cols[k] = pd.array(vals, dtype="int64")
        elif all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals):
            cols[k] = np.array(vals, dtype=float)
        else:
            cols[k] = pd.array(vals, dtype="object")
    df = pd.DataFrame(cols, index=pd.RangeIndex(n))
    return df


def write_parquet(df: Any, path: str | Path) -> Path:
    """Write a DataFrame to ``path`` as Parquet (pyarrow), atomically."""
    from ..._optional import require

    require("pyarrow", "export = 'parquet'")
    path = Path(path)
    with atomic_path(path) as tmp:
        df.to_parquet(tmp, engine="pyarrow", index=False)
    return path


def _short(v: Any) -> str:
    return json.dumps(v, separators=(",", ":")) if isinstance(v, (dict, list)) else str(v)


def _write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    from ..physics import ROW_COLUMNS

    phys = [k for k in ROW_COLUMNS if any(k in r for r in rows)]  # MuJoCo runs only
    first = ["index", "seed", "status", "outcome", "success", *_ROW_METRICS, *phys, "engine"]
    extra = sorted({k for r in rows for k in r} - set(first) - {"message"})
    cols = first + extra + ["message"]
    with atomic_path(path) as tmp, open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols)
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in cols})


def plot_study(study: StudyResult, path: str | Path) -> Path:
    """Bar chart of the run outcomes and histogram of a run metric (Agg, no pyplot)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10, 4))
    FigureCanvasAgg(fig)
    ax1, ax2 = fig.subplots(1, 2)
    oc = {"success": 0, **study.outcomes}
    ax1.bar(list(oc), list(oc.values()),
            color=["tab:green" if k == "success" else "tab:red" for k in oc])
    ax1.set_ylabel("runs")
    ax1.tick_params(axis="x", labelsize=8)
    lo, hi = study.ci
    ax1.set_title(f"{study.successes}/{study.n_runs} success (95 % CI "
                  f"{100 * lo:.0f}-{100 * hi:.0f} %)")
    metric = "completion_time" if study.scenario == "annulus" else "max_abs_rho"
    groups = {"success": [r[metric] for r in study.runs
                          if r["success"] and r.get(metric) is not None],
              "not success": [r[metric] for r in study.runs
                        if not r["success"] and r.get(metric) is not None]}
    groups = {k: v for k, v in groups.items() if v}
    if groups:
        ax2.hist(list(groups.values()), bins=min(30, max(5, study.n_runs // 3)),
                 color=["tab:blue", "tab:orange"][:len(groups)] if "success" in groups
                 else ["tab:orange"], label=list(groups), stacked=True)
        ax2.legend(fontsize=8)
    ax2.set_xlabel({"completion_time": "completion time [s]",
                    "max_abs_rho": "max |rho| [rad]"}[metric])
    ax2.set_ylabel("runs")
    ax2.set_title(f"{study.scenario} [{study.plant}], seed {study.seed}")
    fig.tight_layout()
    path = Path(path)
    return save_figure(fig, path, dpi=110)


def _worst(scenario: str, runs: list[dict[str, Any]], k: int) -> list[int]:
    metric = "completion_time" if scenario == "annulus" else "max_abs_rho"

    def key(r: dict[str, Any]) -> tuple[int, float, int]:
        v = r.get(metric)
        return (1 if r["success"] else 0, -(v if v is not None else _INF), r["index"])

    return [r["index"] for r in sorted(runs, key=key)[:k]]
