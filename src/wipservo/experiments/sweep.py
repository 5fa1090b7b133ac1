"""Parameter sweeps: a full grid of scenario values, seeded repeats, one run store.

``wipservo sweep SCENARIO --grid TABLE.KEY=START:STOP:N ...`` runs every point of the
grid (the product of the axes, ``N`` evenly spaced values from ``START`` to ``STOP``
each), ``runs_per_point`` seeded repeats per point under the study perturbations. Run
``i`` (point ``i // runs_per_point``) draws from child ``i`` of
``SeedSequence(seed).spawn(n_points * runs_per_point)``, exactly as a study does, and
the runs go through the same chunked execution and the same run store
(:mod:`wipservo.experiments.store`), so a sweep resumes, scales out and chunks like a
study. Each run row's ``values`` holds its grid values by ``TABLE.KEY``.

The ``[plant]`` table (``--set plant.model=mujoco``, a scenario file's table, or grid
axes such as ``plant.friction=0.05:1:4`` and ``plant.bump_height=0:0.08:5``) reaches
every run through the one assembly (``experiments.assemble.assemble``);
runs on MuJoCo add the columns ``max_slip_m_s``, ``slipped``, ``max_abs_roll_rad``,
``tipped``, ``lifted``, ``lift_time_s``, ``lift_wheel`` and ``max_lift_m``
(:func:`wipservo.experiments.physics.plant_row`), analytic runs leave them
out.

Axes are scenario values (``task.r0``, ``task.theta0``, ``options.rho0``, ...,
checked by the one schema) and ``start.rhodot0``, the initial pitch rate [rad/s] of the
balance scenarios. The figure (``sweep.png``) is the one a researcher wants:

* annulus over ``task.r0`` and ``task.theta0``: polar heatmaps of the success rate and
  of the median completion time over the start pose;
* balance over ``options.rho0`` and ``start.rhodot0``: the region-of-attraction map
  (fraction of runs that stay up);
* otherwise: the success rate over one axis (a line) or two (a heatmap).
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._atomic import save_figure, write_json
from ..errors import InputError
from ..params._validate import check_int
from .claims import jsonable
from .schema import TABLES, split_key

__all__ = ["parse_grid", "run_sweep", "SweepResult", "PSEUDO_AXES", "plot_sweep"]

#: Axes that are not scenario values: name -> (row value key, unit, scenarios).
PSEUDO_AXES = {"start.rhodot0": ("rhodot0_offset", "rad/s", ("balance",
                                                             "constant_velocity"))}
MAX_POINTS = 1_000_000
#: Runs of a sweep at most (points x runs per point), as for a study.
MAX_RUNS = 10**7


def _axis_values(spec: str, where: str) -> list[float]:
    parts = spec.split(":")
    if len(parts) != 3:
        raise InputError(f"{where} = {spec!r}: expected START:STOP:N, e.g. 2:6:4")
    try:
        lo, hi = float(parts[0]), float(parts[1])
        n = int(parts[2])
    except ValueError:
        raise InputError(f"{where} = {spec!r}: expected numbers START:STOP:N "
                         "(N an integer >= 1)") from None
    if n < 1 or not (math.isfinite(lo) and math.isfinite(hi)):
        raise InputError(f"{where} = {spec!r}: N must be >= 1 and START, STOP finite")
    if n > MAX_POINTS:
        raise InputError(f"{where} = {spec!r}: N = {n} is more than the cap of {MAX_POINTS} "
                         "grid points")
    return [float(v) for v in np.linspace(lo, hi, n)]


def parse_grid(items: Sequence[str] | Mapping[str, str]) -> dict[str, list[float]]:
    """``TABLE.KEY=START:STOP:N`` items (or a mapping ``{TABLE.KEY: "START:STOP:N"}``)."""
    pairs: list[tuple[str, str]] = []
    if isinstance(items, Mapping):
        pairs = [(str(k), str(v)) for k, v in items.items()]
    else:
        for it in items:
            if "=" not in it:
                raise InputError(f"--grid {it!r}: expected TABLE.KEY=START:STOP:N, "
                                 "e.g. task.r0=2:6:4")
            k, v = (s.strip() for s in it.split("=", 1))
            pairs.append((k, v))
    grid: dict[str, list[float]] = {}
    for k, v in pairs:
        t, name = split_key(k)
        if k not in PSEUDO_AXES and (not t or not name or t not in TABLES):
            raise InputError(f"--grid {k!r}: expected TABLE.KEY, e.g. task.r0")
        if k in grid:
            raise InputError(f"--grid {k!r}: given twice")
        grid[k] = _axis_values(v, f"--grid {k}")
    if not grid:
        raise InputError("--grid: give at least one axis TABLE.KEY=START:STOP:N")
    if math.prod(len(v) for v in grid.values()) > MAX_POINTS:
        raise InputError(f"--grid: more than {MAX_POINTS} points")
    return grid


def _point_base(base: Mapping[str, Any], point: Mapping[str, float]) -> dict[str, Any]:
    tables = {k: dict(v) for k, v in base.items()}
    for key, val in point.items():
        if key in PSEUDO_AXES:
            continue
        t, k = split_key(key)
        f = TABLES.get(t, {}).get(k)
        if f is not None and f.kind == "int" and float(val).is_integer():
            val = int(val)  # grid values are floats; an integer field takes 2.0 as 2
        tables.setdefault(t, {})[k] = val
    return tables


@dataclass
class SweepResult:
    """Rows of a sweep and its grid (``study``-like rows with the grid values)."""

    scenario: str
    plant: str
    grid: dict[str, list[float]]
    runs_per_point: int
    seed: int
    perturbations: dict[str, Any]
    runs: list[dict[str, Any]]
    files: dict[str, Any] = field(default_factory=dict)
    wall_time_s: float = 0.0

    def points(self) -> list[dict[str, Any]]:
        """Per grid point: its values, runs, successes, success rate, median completion
        (on the MuJoCo plant also the largest slip and |roll| and the tipped- and
        lifted-run counts)."""
        out = []
        axes = list(self.grid)
        k = self.runs_per_point
        for p in range(len(self.runs) // k):
            rs = self.runs[p * k:(p + 1) * k]
            ok = [r for r in rs if r["success"]]
            ct = [r["completion_time"] for r in ok if r.get("completion_time") is not None]
            pt = {**{a: rs[0]["values"][a] for a in axes}, "runs": k,
                  "successes": len(ok), "success_rate": len(ok) / k,
                  "median_completion_time": float(np.median(ct)) if ct else None}
            if any("max_slip_m_s" in r for r in rs):  # the MuJoCo plant's diagnostics
                pt["max_slip_m_s"] = max(float(r.get("max_slip_m_s") or 0.0) for r in rs)
                pt["max_abs_roll_rad"] = max(float(r.get("max_abs_roll_rad") or 0.0)
                                             for r in rs)
                pt["tipped"] = sum(1 for r in rs if r.get("tipped"))
                pt["lifted"] = sum(1 for r in rs if r.get("lifted"))
            out.append(pt)
        return out

    def to_dataframe(self) -> Any:
        """One row per run (:meth:`StudyResult.to_dataframe`), grid values as columns."""
        from .study import runs_dataframe

        return runs_dataframe(self.runs)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able summary (``sweep.json``): grid, per-point table, no run rows."""
        return jsonable({"format": "wipservo-sweep-1", "scenario": self.scenario,
                         "plant": self.plant, "grid": self.grid,
                         "runs_per_point": self.runs_per_point, "seed": self.seed,
                         "perturbations": self.perturbations, "points": self.points(),
                         "n_runs": len(self.runs), "files": self.files,
                         "wall_time_s": self.wall_time_s})

    def text(self) -> str:
        """A few human-readable lines."""
        pts = self.points()
        succ = sum(p["successes"] for p in pts)
        axes = ", ".join(f"{k} ({len(v)} values {v[0]:g}..{v[-1]:g})"
                         for k, v in self.grid.items())
        return (f"sweep {self.scenario} [{self.plant}]: {len(pts)} points x "
                f"{self.runs_per_point} runs over {axes}\n  success {succ}/{len(self.runs)}"
                f"; wall time {self.wall_time_s:.1f} s")


def run_sweep(scenario: str, plant: str, grid: Mapping[str, Sequence[float]], *,
              base: Mapping[str, Any] | None = None, runs_per_point: int = 1,
              seed: int = 0, perturbations: Mapping[str, Any] | None = None,
              out_dir: str | Path | None = None, n_jobs: int = 1, engine: str = "auto",
              theta_tol: float = 0.1, progress: bool = False, resume: bool = False,
              overwrite: bool = False, scheduler: str = "processes",
              address: str | None = None, chunk_size: int | None = None,
              export: Sequence[str] = (), figure: bool = True) -> SweepResult:
    """Run a full grid of scenario values (module docstring).

    Parameters
    ----------
    scenario, plant : str
        As for :func:`~wipservo.experiments.study.run_study`.
    grid : mapping
        ``TABLE.KEY`` -> values (:func:`parse_grid`).
    base : mapping, optional
        Scenario tables the grid values are set into.
    runs_per_point : int
        Seeded repeats per point (>= 1).
    seed : int
        Sweep seed.
    perturbations : mapping, optional
        Study perturbations of every run.
    out_dir : path, optional
        ``runs.sqlite`` (as chunks finish), then ``sweep.json``, ``runs.csv`` and
        ``sweep.png``.
    n_jobs, engine, theta_tol, progress, resume, overwrite, scheduler, address, \
chunk_size, export, figure
        As for :func:`~wipservo.experiments.study.run_study`.

    Returns
    -------
    SweepResult
    """
    from . import study as st
    from .schema import check_tables

    t0 = time.perf_counter()
    runs_per_point = check_int("sweep", "runs_per_point", runs_per_point, low=1)
    seed = check_int("sweep", "seed", seed, low=0)
    n_jobs = check_int("sweep", "n_jobs", n_jobs, low=1)
    if engine not in st.ENGINES:
        raise InputError(f"engine = {engine!r}: allowed {', '.join(st.ENGINES)}")
    if scenario not in st.STUDY_SCENARIOS:
        raise InputError(f"scenario = {scenario!r}: allowed {', '.join(st.STUDY_SCENARIOS)}")
    grid = {str(k): [float(x) for x in v] for k, v in grid.items()}
    for k in grid:
        if k in PSEUDO_AXES and scenario not in PSEUDO_AXES[k][2]:
            raise InputError(f"--grid {k}: applies to {', '.join(PSEUDO_AXES[k][2])}, "
                             f"not {scenario!r}")
    base = {k: dict(v) for k, v in (base or {}).items()}
    dists = st.parse_perturbations(perturbations)
    st._check_applicable(scenario, plant, list(dists))
    axes = list(grid)
    n_points = math.prod(len(grid[a]) for a in axes)
    if n_points * runs_per_point > MAX_RUNS:
        raise InputError(f"--grid x --runs-per-point: {n_points} points x {runs_per_point} "
                         f"= {n_points * runs_per_point} runs, more than the cap of "
                         f"{MAX_RUNS} runs of a sweep")
    points = [dict(zip(axes, combo, strict=True))
              for combo in itertools.product(*(grid[a] for a in axes))]
    tables = [_point_base(base, p) for p in points]
    for p, tb in zip(points, tables, strict=True):  # every point through the one schema
        try:
            check_tables(tb, scenario=scenario,
                         allowed_tables=tuple(sorted(st._BASE_TABLES[scenario])))
        except ValueError as exc:
            raise InputError(f"--grid point {jsonable(p)}: {exc}") from None
    n_total = len(points) * runs_per_point
    jobs = []
    for i, child in enumerate(np.random.SeedSequence(seed).spawn(n_total)):
        p = i // runs_per_point
        values, sim_seed = st.sample_run_values(dists, child)
        for key, val in points[p].items():
            values[key] = val
            if key in PSEUDO_AXES:
                values[PSEUDO_AXES[key][0]] = val
        jobs.append({"index": i, "seed": sim_seed, "values": values, "base": tables[p]})
    for p in range(len(points)):  # bad input fails before the store and the first run
        j = jobs[p * runs_per_point]
        try:
            st._build(scenario, plant, tables[p], j["values"], j["seed"])
        except ValueError as exc:
            raise InputError(f"--grid point {jsonable(points[p])}: {exc}") from None
    ctx = {"scenario": scenario, "plant": plant, "base": base, "engine": engine,
           "theta_tol": theta_tol}
    store = None
    if out_dir is not None:
        from .execute import check_address
        from .store import STORE_NAME, RunStore, finish_out_dir, prepare_out_dir

        check_address(scheduler, address)  # a handshake, before anything is written

        d = prepare_out_dir(out_dir, resume=resume, overwrite=overwrite)
        spec = {"format": "wipservo-sweep-1", "scenario": scenario, "plant": plant,
                "grid": grid, "runs_per_point": runs_per_point, "seed": str(seed),
                "perturbations": {k: v.describe() for k, v in dists.items()},
                "base": jsonable(base), "engine": engine, "theta_tol": theta_tol}
        store = RunStore(d / STORE_NAME, spec, kind="sweep", seed=seed)
        store.expected = len(jobs)
    try:
        runs = st.run_jobs(ctx, jobs, store=store, scheduler=scheduler, n_jobs=n_jobs,
                           address=address, chunk_size=chunk_size, progress=progress,
                           desc=f"sweep {scenario} [{plant}]")
    finally:
        if store is not None:
            store.close()
    res = SweepResult(scenario, plant, grid, runs_per_point, seed,
                      {k: v.describe() for k, v in dists.items()}, runs)
    if out_dir is not None:
        d = Path(out_dir)
        sr = st.StudyResult(scenario=scenario, plant=plant, n_runs=len(runs), seed=seed,
                            perturbations=res.perturbations, base=base, engine=engine,
                            runs=runs)
        st._write_csv(d / "runs.csv", sr.table())
        res.files.update({"store": "runs.sqlite", "runs_csv": "runs.csv"})
        if "parquet" in export:
            st.write_parquet(res.to_dataframe(), d / "runs.parquet")
            res.files["runs_parquet"] = "runs.parquet"
        if figure:
            plot_sweep(res, d / "sweep.png")
            res.files["figure"] = "sweep.png"
        res.files["sweep_json"] = "sweep.json"
        res.wall_time_s = time.perf_counter() - t0
        write_json(d / "sweep.json", res.to_dict())
        finish_out_dir(d, res.files.values())  # manifest; unlock
    res.wall_time_s = time.perf_counter() - t0
    return res


# --------------------------------------------------------------------------- figure
def _edges(c: np.ndarray) -> np.ndarray:
    if len(c) == 1:
        return np.array([c[0] - 0.5, c[0] + 0.5])
    mid = (c[1:] + c[:-1]) / 2
    return np.concatenate([[2 * c[0] - mid[0]], mid, [2 * c[-1] - mid[-1]]])


def _field(res: SweepResult, a: str, b: str, key: str) -> tuple[np.ndarray, np.ndarray,
                                                                 np.ndarray]:
    xa, xb = np.array(res.grid[a]), np.array(res.grid[b])
    z = np.full((len(xb), len(xa)), np.nan)
    for p in res.points():
        i, j = res.grid[b].index(p[b]), res.grid[a].index(p[a])
        v = p[key]
        z[i, j] = np.nan if v is None else v
    return xa, xb, z


#: Units of the common sweep axes (the axis labels); other keys are labelled "[SI]".
AXIS_UNITS = {"task.r0": "m", "task.theta0": "rad", "task.theta0_deg": "deg",
              "task.beta0": "rad", "task.beta0_deg": "deg", "options.rho0": "rad",
              "start.rho0": "rad", "start.rhodot0": "rad/s", "options.duration": "s",
              "servo.v0": "m/s", "servo.omega0": "rad/s", "servo.r_star": "m",
              "servo.r_min": "m", "servo.r_max": "m", "sim.dt": "s", "sim.control_dt": "s",
              "sensors.pixel_std": "px", "camera.pixel_std": "px",
              "robot.torque_limit": "N m", "robot.body_mass": "kg",
              "robot.ground_damping": "N m s/rad", "physics.friction": "-",
              "physics.slope": "rad", "options.v_d": "m/s", "options.omega_d": "rad/s"}


def axis_label(key: str) -> str:
    """``key [unit]`` for a sweep axis (:data:`AXIS_UNITS`)."""
    return f"{key} [{AXIS_UNITS.get(key, 'SI')}]"


def plot_sweep(res: SweepResult, path: str | Path) -> Path:
    """The sweep's heatmap (module docstring) as a PNG (Agg, atomic)."""
    return save_figure(sweep_figure(res), Path(path), dpi=110)


def sweep_figure(res: SweepResult) -> Any:
    """The sweep's heatmap (module docstring) on an Agg canvas."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    axes = list(res.grid)
    title = f"{res.scenario} [{res.plant}], {res.runs_per_point} run(s)/point, seed {res.seed}"
    theta_key = next((a for a in axes if a in ("task.theta0", "task.theta0_deg")), None)
    if res.scenario == "annulus" and "task.r0" in axes and theta_key and len(axes) == 2:
        fig = Figure(figsize=(10, 4.8))
        FigureCanvasAgg(fig)
        th, r, succ = _field(res, theta_key, "task.r0", "success_rate")
        _, _, ct = _field(res, theta_key, "task.r0", "median_completion_time")
        thr = np.deg2rad(th) if theta_key.endswith("_deg") else th
        for k, (z, lab, cmap) in enumerate(((succ, "success rate [-]", "RdYlGn"),
                                            (ct, "median completion time [s]", "viridis"))):
            ax = fig.add_subplot(1, 2, k + 1, projection="polar")
            e = _edges(thr)  # wedges: each cell's arc in 16 straight pieces
            fine = np.concatenate([np.linspace(e[i], e[i + 1], 16, endpoint=False)
                                   for i in range(len(e) - 1)] + [e[-1:]])
            zf = np.repeat(z, 16, axis=1)
            m = ax.pcolormesh(fine, _edges(r), np.ma.masked_invalid(zf), cmap=cmap,
                              shading="flat", **({"vmin": 0, "vmax": 1} if k == 0 else {}))
            ax.set_title(f"{lab.split(' [')[0]} over the start pose", fontsize=10, pad=14)
            ax.set_rorigin(0)
            # a few radial labels, small, on a clear ray with a background: they
            # overlapped the wedges and each other
            from matplotlib.ticker import MaxNLocator

            r_hi = float(_edges(r)[-1])
            ticks = [v for v in MaxNLocator(4).tick_values(0.0, r_hi) if 0.0 < v <= r_hi]
            ax.set_rticks(ticks)
            ax.set_yticklabels([f"{v:g} m" for v in ticks], fontsize=7,
                               bbox={"boxstyle": "round,pad=0.1", "fc": "white",
                                     "ec": "none", "alpha": 0.8})
            ax.set_rlabel_position(float(np.rad2deg(thr.min())) - 35.0)
            ax.tick_params(axis="x", labelsize=8)
            ax.set_xlabel(f"theta0 [deg] (angle); {axis_label('task.r0')} (radius)",
                          fontsize=8)
            fig.colorbar(m, ax=ax, shrink=0.7, pad=0.12, label=lab)
        fig.suptitle(f"start pose (r0, theta0): {title}", fontsize=10)
    elif len(axes) == 2:
        fig = Figure(figsize=(6.4, 4.8))
        FigureCanvasAgg(fig)
        ax = fig.add_subplot(1, 1, 1)
        xa, xb, z = _field(res, axes[0], axes[1], "success_rate")
        m = ax.pcolormesh(_edges(xa), _edges(xb), np.ma.masked_invalid(z), cmap="RdYlGn",
                          vmin=0, vmax=1, shading="flat")
        roa = res.scenario != "annulus" and set(axes) == {"options.rho0", "start.rhodot0"}
        fig.colorbar(m, ax=ax, label="fraction that stays up [-]" if roa else
                     "success rate [-]")
        ax.set_xlabel(axis_label(axes[0]))
        ax.set_ylabel(axis_label(axes[1]))
        ax.set_title(("region of attraction: " if roa else "") + title, fontsize=9)
    else:
        fig = Figure(figsize=(6.4, 4.0))
        FigureCanvasAgg(fig)
        ax = fig.add_subplot(1, 1, 1)
        pts = res.points()
        if len(axes) == 1:
            ax.plot([p[axes[0]] for p in pts], [p["success_rate"] for p in pts], "o-")
            ax.set_xlabel(axis_label(axes[0]))
        else:
            ax.plot(range(len(pts)), [p["success_rate"] for p in pts], "o")
            ax.set_xlabel("grid point [index]")
        ax.set_ylim(-0.05, 1.05)
        ax.set_ylabel("success rate [-]")
        ax.set_title(title, fontsize=9)
    fig.tight_layout()
    return fig
