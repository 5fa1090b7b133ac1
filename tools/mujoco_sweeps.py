"""What the analytic model hides, measured on the MuJoCo plant: friction, bumps, pushes.

Run ``python tools/mujoco_sweeps.py [--out results/mujoco_sweeps] [--jobs 2]
[--only friction|bumps|push ...]`` (``--only`` reruns those sweeps and keeps the other
rows of an existing ``sweeps.json`` in ``--out``). For LQR and PFL it sweeps

* the wheel-ground friction coefficient: balance from rho0 = 0.1 rad (10 s), the
  constant-velocity turn (v_d = 0.5 m/s, omega_d = 1 rad/s, 15 s) and the annulus task
  (the switched servo, 150 s limit);
* the height of random bumps (peak to peak over the field, 0.3 m correlation length)
  under the constant-velocity turn and the same speed in a straight line (omega_d = 0);
* a lateral push (0.1 s at the centre of mass, t = 1 s) while balancing (3 s);

and writes ``sweeps.json``, ``sweeps.md`` (the README table) and ``sweep_friction.png``,
``sweep_bumps.png``, ``sweep_push.png``. A run "fails" when it ends ``fell``, ``timeout``
or ``lost_landmark``; the slip [m/s] is the largest wheel-contact slip speed seen.
"""

from __future__ import annotations

import argparse
import json
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

FRICTION = (0.02, 0.05, 0.1, 0.2, 0.5, 1.0)
FRICTION_ANNULUS = (0.05, 0.1, 0.2, 1.0)
BUMPS = (0.0, 0.02, 0.04, 0.08, 0.16, 0.32)
SWEEPS = ("friction", "bumps", "push")
PUSHES = (0.0, 500.0, 1000.0, 1200.0, 1400.0, 1800.0)
CONTROLLERS = ("lqr", "pfl")


def _balance(job: dict[str, Any]) -> dict[str, Any]:
    from wipservo.experiments.balance import scenario_metrics, simulate_scenario

    over = dict(job.get("over", {}))
    res = simulate_scenario(job["scenario"], job["ctrl"], physics=job["physics"], **over)
    r = res[job["ctrl"]]
    cv = job["scenario"] == "constant_velocity"
    m = scenario_metrics(r, v_d=over.get("v_d", 0.5 if cv else 0.0),
                         omega_d=over.get("omega_d", 1.0 if cv else 0.0))
    ph = r.meta["physics"]
    return {**job, "status": r.status, "max_abs_rho": m["max_abs_rho"],
            "omega_rel_error_last5": m["omega_rel_error_last5"],
            "v_error_last5": m["v_error_last5"], "max_slip": ph["max_slip_m_s"],
            "max_roll": ph["max_abs_roll_rad"], "tipped": ph["tipped"]}


def _annulus(job: dict[str, Any]) -> dict[str, Any]:
    from wipservo.experiments.annulus import run_annulus

    r = run_annulus(job["ctrl"], physics=job["physics"])
    ph = r.meta["physics"]
    return {**job, "status": r.status, "completion_time": r.meta["metrics"]["completion_time"],
            "max_abs_rho": r.meta["metrics"].get("max_abs_rho"),
            "max_slip": ph["max_slip_m_s"], "max_roll": ph["max_abs_roll_rad"],
            "tipped": ph["tipped"]}


def _run(job: dict[str, Any]) -> dict[str, Any]:
    t = time.perf_counter()
    out = _annulus(job) if job["scenario"] == "annulus" else _balance(job)
    out["wall_s"] = time.perf_counter() - t
    print(f"  {job['sweep']:8s} {job['ctrl']} {label(job):17s} {job['value']:>8g}: "
          f"{out['status']:10s} slip {out['max_slip']:.3g} m/s, roll {out['max_roll']:.3g} "
          f"rad ({out['wall_s']:.0f} s)", flush=True)
    return out


def label(job: dict[str, Any]) -> str:
    """The row's scenario word (the straight line is the constant-velocity scenario)."""
    return str(job.get("label", job["scenario"]))


def bump_stats(h: float) -> tuple[float, float]:
    """(standard deviation [m], rms slope) of the bump field of peak-to-peak height h."""
    import numpy as np

    from wipservo.plants.mujoco import GroundSpec, _bump_field, _hfield_n

    g = GroundSpec(bump_height=h)
    z = _bump_field(g, _hfield_n(g)) * h
    cell = 2.0 * g.extent / (z.shape[0] - 1)
    gy, gx = np.gradient(z, cell)
    return float(z.std()), float(np.sqrt(np.mean(gx ** 2 + gy ** 2)))


def jobs(only: tuple[str, ...] = SWEEPS) -> list[dict[str, Any]]:
    """Every run of the sweeps named in ``only``."""
    out: list[dict[str, Any]] = []
    for c in CONTROLLERS:
        for mu in FRICTION:
            for sc in ("balance", "constant_velocity"):
                out.append({"sweep": "friction", "ctrl": c, "scenario": sc, "value": mu,
                            "physics": {"model": "mujoco", "friction": mu}})
        for mu in FRICTION_ANNULUS:
            out.append({"sweep": "friction", "ctrl": c, "scenario": "annulus", "value": mu,
                        "physics": {"model": "mujoco", "friction": mu}})
        for h in BUMPS:
            out.append({"sweep": "bumps", "ctrl": c, "scenario": "constant_velocity",
                        "value": h, "physics": {"model": "mujoco", "bump_height": h}})
            out.append({"sweep": "bumps", "ctrl": c, "scenario": "constant_velocity",
                        "label": "straight", "value": h, "over": {"omega_d": 0.0},
                        "physics": {"model": "mujoco", "bump_height": h}})
        for f in PUSHES:
            out.append({"sweep": "push", "ctrl": c, "scenario": "balance", "value": f,
                        "over": {"rho0": 0.0, "duration": 3.0},
                        "physics": {"model": "mujoco", "push_force": f, "push_time": 1.0,
                                    "push_duration": 0.1, "push_direction": "lateral"}})
    return [j for j in out if j["sweep"] in only]


def table(rows: list[dict[str, Any]]) -> str:
    """The README table: one line per sweep value, LQR and PFL side by side."""
    def cell(r: dict[str, Any]) -> str:
        extra = ""
        if r["scenario"] == "annulus" and r["status"] == "done":
            extra = f" {r['completion_time']:.1f} s"
        elif r["sweep"] == "push":
            extra = f", roll {r['max_roll']:.3f}"
        elif r["sweep"] == "bumps":
            extra = f", max rho {r['max_abs_rho']:.3f}, roll {r['max_roll']:.3f}"
        return f"{r['status']}{extra}, slip {r['max_slip']:.2g}"

    lines = ["| sweep | scenario | value | LQR | PFL |", "|---|---|---|---|---|"]
    keys = sorted({(r["sweep"], label(r), r["value"]) for r in rows},
                  key=lambda k: (("friction", "bumps", "push").index(k[0]), k[1], k[2]))
    unit = {"friction": "mu = ", "bumps": "h = ", "push": "F = "}
    suffix = {"friction": "", "bumps": " m", "push": " N"}
    for sw, sc, v in keys:
        by = {r["ctrl"]: r for r in rows if (r["sweep"], label(r), r["value"]) == (sw, sc, v)}
        value = f"{unit[sw]}{v:g}{suffix[sw]}"
        if sw == "bumps" and v > 0.0:
            sd, slope = bump_stats(v)
            value += f" (sd {100 * sd:.2g} cm, rms slope {slope:.2g})"
        lines.append(f"| {sw} | {sc} | {value} | "
                     + " | ".join(cell(by[c]) if c in by else "-" for c in CONTROLLERS) + " |")
    return "\n".join(lines)


def figures(rows: list[dict[str, Any]], out: Path) -> None:
    """One figure per sweep: status (failed = x) and the slip or roll against the value."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from wipservo._atomic import save_figure

    specs = {"friction": ("friction coefficient mu", "max_slip", "max slip [m/s]", True),
             "bumps": ("bump height [m]", "max_abs_rho", "max |rho| [rad]", False),
             "push": ("lateral push force [N] (0.1 s at the CoM)", "max_roll",
                      "max |roll| [rad]", False)}
    for sw, (xlabel, key, ylabel, logx) in specs.items():
        fig = Figure(figsize=(6.5, 4.0))
        FigureCanvasAgg(fig)
        ax = fig.subplots()
        for (c, sc), style in zip([(c, sc) for c in CONTROLLERS for sc in
                                   ("balance", "constant_velocity", "annulus", "straight")],
                                  ["o-", "s-", "^-", "d-", "o--", "s--", "^--", "d--"],
                                  strict=True):
            rs = sorted((r for r in rows if r["sweep"] == sw and r["ctrl"] == c
                         and label(r) == sc), key=lambda r: r["value"])
            if not rs:
                continue
            xs = [r["value"] for r in rs]
            ys = [max(float(r[key] or 0.0), 1e-9) for r in rs]
            ax.plot(xs, ys, style, label=f"{c.upper()} {sc}")
            bad = [(x, y) for x, y, r in zip(xs, ys, rs, strict=True)
                   if r["status"] in ("fell", "timeout", "lost_landmark", "diverged")]
            if bad:
                ax.plot(*zip(*bad, strict=True), "kx", ms=10, mew=2)
        if logx:
            ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.set_title(f"MuJoCo plant: {sw} sweep (x = run failed)")
        ax.legend(fontsize=7)
        fig.tight_layout()
        save_figure(fig, out / f"sweep_{sw}.png", dpi=110)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="results/mujoco_sweeps")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--only", nargs="+", choices=SWEEPS, default=list(SWEEPS),
                    help="rerun these sweeps; the other rows of OUT/sweeps.json are kept")
    args = ap.parse_args()
    from wipservo._atomic import write_json, write_text

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t = time.perf_counter()
    only = tuple(args.only)
    js = jobs(only)
    js.sort(key=lambda j: j["scenario"] != "annulus")  # the long runs first
    with ProcessPoolExecutor(args.jobs) as ex:
        rows = list(ex.map(_run, js))
    wall = {sw: time.perf_counter() - t for sw in only}
    old = out / "sweeps.json"
    if set(only) != set(SWEEPS) and old.exists():
        prev = json.loads(old.read_text())
        rows = [r for r in prev["rows"] if r["sweep"] not in only] + rows
        kept = prev.get("wall_s_by_sweep", {})
        wall = {**{k: v for k, v in kept.items() if k not in only}, **wall}
    write_json(out / "sweeps.json", {"rows": rows, "wall_s_by_sweep": wall})
    write_text(out / "sweeps.md", table(rows) + "\n")
    figures(rows, out)
    print(table(rows))
    print(f"wrote {out}/ in {time.perf_counter() - t:.0f} s")


if __name__ == "__main__":
    main()
