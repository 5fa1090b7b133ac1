"""What the analytic model hides, measured on the MuJoCo plant: friction, bumps, pushes.

Run ``python tools/mujoco_sweeps.py [--out results/mujoco_sweeps] [--jobs 2]``. For LQR
and PFL it sweeps

* the wheel-ground friction coefficient: balance from rho0 = 0.1 rad (10 s), the
  constant-velocity turn (v_d = 0.5 m/s, omega_d = 1 rad/s, 15 s) and the annulus task
  (the switched servo, 150 s limit);
* the height of random bumps (0.3 m correlation length) under the constant-velocity turn;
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
BUMPS = (0.0, 0.01, 0.02, 0.04, 0.08)
PUSHES = (0.0, 500.0, 1000.0, 1200.0, 1400.0, 1800.0)
CONTROLLERS = ("lqr", "pfl")


def _balance(job: dict[str, Any]) -> dict[str, Any]:
    from wipservo.experiments.balance import scenario_metrics, simulate_scenario

    over = dict(job.get("over", {}))
    res = simulate_scenario(job["scenario"], job["ctrl"], physics=job["physics"], **over)
    r = res[job["ctrl"]]
    m = scenario_metrics(r, v_d=0.5 if job["scenario"] == "constant_velocity" else 0.0,
                         omega_d=1.0 if job["scenario"] == "constant_velocity" else 0.0)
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
    print(f"  {job['sweep']:8s} {job['ctrl']} {job['scenario']:17s} {job['value']:>8g}: "
          f"{out['status']:10s} slip {out['max_slip']:.3g} m/s, roll {out['max_roll']:.3g} "
          f"rad ({out['wall_s']:.0f} s)", flush=True)
    return out


def jobs() -> list[dict[str, Any]]:
    """Every run of the three sweeps."""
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
        for f in PUSHES:
            out.append({"sweep": "push", "ctrl": c, "scenario": "balance", "value": f,
                        "over": {"rho0": 0.0, "duration": 3.0},
                        "physics": {"model": "mujoco", "push_force": f, "push_time": 1.0,
                                    "push_duration": 0.1, "push_direction": "lateral"}})
    return out


def table(rows: list[dict[str, Any]]) -> str:
    """The README table: one line per sweep value, LQR and PFL side by side."""
    def cell(r: dict[str, Any]) -> str:
        extra = ""
        if r["scenario"] == "annulus" and r["status"] == "done":
            extra = f" {r['completion_time']:.1f} s"
        elif r["sweep"] == "push":
            extra = f", roll {r['max_roll']:.3f}"
        elif r["sweep"] == "bumps":
            extra = f", max rho {r['max_abs_rho']:.3f}"
        return f"{r['status']}{extra}, slip {r['max_slip']:.2g}"

    lines = ["| sweep | scenario | value | LQR | PFL |", "|---|---|---|---|---|"]
    keys = sorted({(r["sweep"], r["scenario"], r["value"]) for r in rows},
                  key=lambda k: (("friction", "bumps", "push").index(k[0]), k[1], k[2]))
    unit = {"friction": "mu = ", "bumps": "h = ", "push": "F = "}
    suffix = {"friction": "", "bumps": " m", "push": " N"}
    for sw, sc, v in keys:
        by = {r["ctrl"]: r for r in rows if (r["sweep"], r["scenario"], r["value"]) == (sw, sc, v)}
        lines.append(f"| {sw} | {sc} | {unit[sw]}{v:g}{suffix[sw]} | "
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
                                   ("balance", "constant_velocity", "annulus")],
                                  ["o-", "s-", "^-", "o--", "s--", "^--"], strict=True):
            rs = sorted((r for r in rows if r["sweep"] == sw and r["ctrl"] == c
                         and r["scenario"] == sc), key=lambda r: r["value"])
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
    args = ap.parse_args()
    from wipservo._atomic import write_json, write_text

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t = time.perf_counter()
    js = jobs()
    js.sort(key=lambda j: j["scenario"] != "annulus")  # the long runs first
    with ProcessPoolExecutor(args.jobs) as ex:
        rows = list(ex.map(_run, js))
    write_json(out / "sweeps.json", {"rows": rows, "wall_s": time.perf_counter() - t})
    write_text(out / "sweeps.md", table(rows) + "\n")
    figures(rows, out)
    print(table(rows))
    print(f"wrote {out}/ in {time.perf_counter() - t:.0f} s")
    json.dumps(rows)


if __name__ == "__main__":
    main()
