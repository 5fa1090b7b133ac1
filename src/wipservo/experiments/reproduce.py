"""``wipservo reproduce``: every paper scenario (Figs. 2-8), claims C1-C13 with measured
numbers and computed statuses, ``metrics.json`` and ``report.md`` (SPEC.md 6)."""

from __future__ import annotations

import platform
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from .. import __version__
from .._atomic import save_figure, write_json, write_text
from .annulus_claims import annulus_claims
from .claims import jsonable, validate_claim_dict
from .report_html import (
    CLAIM_FIGURES,
    FIGURES,
    HEADLINE,
    _flat,
    _fmt,
    headline,
    render_report_html,
)

__all__ = ["reproduce", "render_report", "render_report_html", "claims_table", "task_table",
           "FIGURES", "HEADLINE", "CLAIM_FIGURES", "provenance"]



def reproduce(out_dir: str | Path = "results", *, quick: bool = False,
              progress: Callable[[str], None] | None = None,
              extended: bool = False) -> dict[str, Any]:
    """Run all paper scenarios and write figures, ``metrics.json`` and ``report.md``.

    Parameters
    ----------
    out_dir : path
        Output folder (created).
    quick : bool
        Skip the display-only sensitivity runs (the claim statuses use the same runs).
    progress : callable, optional
        Called with a short text when each stage starts (the previous one has ended then;
        the last stage, writing the report, ends when this function returns).
    extended : bool
        Also run the paper's scenarios on the MuJoCo plant (:func:`mujoco_extension`):
        task-table rows ``lqr (mujoco)``, ``pfl (mujoco)``, the overlays
        ``fig7_mujoco.png``, ``fig8_mujoco.png`` and the balance agreement.

    Returns
    -------
    dict
        The content of ``metrics.json``.
    """
    from ..viz.annulus_plots import plot_annulus_overlay, plot_annulus_run
    from .balance import balance_claims, region_of_attraction
    from .vision_scenarios import vision_claims

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    say = progress or (lambda s: None)
    t0 = time.perf_counter()
    timings: dict[str, float] = {}

    t = time.perf_counter()
    if compile_stage(say, extended):
        timings["compile"] = time.perf_counter() - t
    say("balance and constant-velocity scenarios (Figs. 2, 3; claims C1-C6)")
    t = time.perf_counter()
    claims = list(balance_claims(quick, out_dir=out))
    roa = {k: region_of_attraction(k) for k in ("lqr", "pfl")}
    timings["balance"] = time.perf_counter() - t

    say("camera scenarios (Figs. 4, 5; claims C7, C8)")
    t = time.perf_counter()
    claims += vision_claims(quick, out_dir=out)
    timings["vision"] = time.perf_counter() - t

    t = time.perf_counter()
    task_claims, results, sensitivity = annulus_claims(quick, progress=say)
    claims += task_claims
    say("annulus figures (Figs. 6-8, the overlay) and runs")
    for fig, plant in (("fig6.png", "kinematic"), ("fig7.png", "lqr"), ("fig8.png", "pfl")):
        f = plot_annulus_run(results[plant], title=FIGURES[fig])
        save_figure(f, out / fig, dpi=110)
        results[plant].save(out / f"annulus_{plant}.npz")
    save_figure(plot_annulus_overlay(results), out / "fig_annulus_overlay.png", dpi=110)
    timings["annulus"] = time.perf_counter() - t
    mj_section = rendered_section = None
    if extended:
        say("the paper scenarios on the MuJoCo plant (--extended)")
        t = time.perf_counter()
        mj_section, mj_results = mujoco_extension(results, out)
        timings["mujoco"] = time.perf_counter() - t
        say("the annulus task on rendered camera images, the camera characterized "
            "(--extended)")
        t = time.perf_counter()
        rendered_section = rendered_extension(out, quick)
        timings["rendered"] = time.perf_counter() - t

    claims.sort(key=lambda c: int(c["id"][1:]))
    for c in claims:
        validate_claim_dict(c)
    metrics = {
        "wipservo_version": __version__,
        "python": platform.python_version(),
        "provenance": provenance(),
        "quick": quick,
        "claims": claims,
        "task_metrics": {**{k: r.meta["metrics"] for k, r in results.items()},
                         **({f"{k} (mujoco)": r.meta["metrics"]
                             for k, r in mj_results.items()} if extended else {})},
        "mujoco": mj_section,
        "rendered_camera": rendered_section,
        "lqr_sensitivity": sensitivity,
        "region_of_attraction": roa,
        "timings_s": timings,
        "wall_time_s": time.perf_counter() - t0,
        "figures": [f for f in FIGURES if (out / f).exists()]
        + (["fig7_mujoco.png", "fig8_mujoco.png", "fig_rendered_overlay.png",
            "characterize/characterize.png"] if extended else []),
    }
    say("metrics.json, report.md and report.html")
    metrics = jsonable(metrics)
    write_json(out / "metrics.json", metrics)
    write_text(out / "report.md", render_report(metrics))
    write_text(out / "report.html", render_report_html(metrics))
    return metrics


def compile_stage(say: Callable[[str], None], extended: bool = False) -> bool:
    """Compile the closed loop's kernels as a stage of its own when they are cold (the
    first compiled run would otherwise compile inside the first scenario stage, with no
    word of it); whether it compiled. Nothing for ``$WIPSERVO_ENGINE=python``."""
    from ..sim.precompile import LOOP_KERNELS, cold_kernels, compile_all
    from ._engine import default_engine

    if default_engine() == "python":
        return False
    if not [k for k in cold_kernels() if k in LOOP_KERNELS or extended]:
        return False
    say("compiling the closed loop (once: it is cached afterwards; about 40 s on 2 cores)")
    compile_all(names=None if extended else LOOP_KERNELS)
    return True


def mujoco_extension(results: Mapping[str, Any], out: Path) -> tuple[dict[str, Any],
                                                                     dict[str, Any]]:
    """The paper's scenarios on the MuJoCo plant beside the analytic ones.

    Runs the annulus task (LQR, PFL; Figs. 7, 8 overlays ``fig7_mujoco.png``,
    ``fig8_mujoco.png``), and the balance (rho0 = 0.1 rad) and constant-velocity
    scenarios on both plants, with friction 1 on flat ground. The kinematic unicycle
    (Fig. 6) has no physics to swap. Returns (the ``mujoco`` section of metrics.json,
    the annulus results).
    """
    import numpy as np

    from ..viz.annulus_plots import plot_annulus_overlay
    from .annulus import run_annulus
    from .balance import simulate_scenario

    physics = {"model": "mujoco"}
    mj = {k: run_annulus(k, physics=physics) for k in ("lqr", "pfl")}
    for fig, k in (("fig7_mujoco.png", "lqr"), ("fig8_mujoco.png", "pfl")):
        save_figure(plot_annulus_overlay({k: results[k], f"{k} (mujoco)": mj[k]}),
                    out / fig, dpi=110)
        mj[k].save(out / f"annulus_{k}_mujoco.npz")
    section: dict[str, Any] = {"physics": mj["lqr"].meta["physics"], "annulus": {},
                               "agreement": {}}
    for k in ("lqr", "pfl"):
        ta = results[k].meta["metrics"]["completion_time"]
        tb = mj[k].meta["metrics"]["completion_time"]
        section["annulus"][k] = {"status_analytic": results[k].status,
                                 "status_mujoco": mj[k].status, "completion_time_analytic": ta,
                                 "completion_time_mujoco": tb,
                                 "max_slip_m_s": mj[k].meta["physics"]["max_slip_m_s"]}
    for sc in ("balance", "constant_velocity"):
        a = simulate_scenario(sc, "both")
        b = simulate_scenario(sc, "both", physics=physics)
        section["agreement"][sc] = {
            k: {"status_analytic": a[k].status, "status_mujoco": b[k].status,
                "max_abs_delta_rho": float(np.max(np.abs(a[k]["rho"] - b[k]["rho"]))),
                "max_abs_delta_psi": float(np.max(np.abs(a[k]["psi"] - b[k]["psi"]))),
                "max_abs_delta_x": float(np.max(np.abs(a[k]["x"] - b[k]["x"])))}
            for k in a}
    return section, mj


def rendered_extension(out: Path, quick: bool = False) -> dict[str, Any]:
    """The annulus task on rendered camera images on every plant beside the point model
    (:func:`~wipservo.experiments.rendered.rendered_task`; overlay
    ``fig_rendered_overlay.png``), and the camera's centroid error characterized
    (:func:`~wipservo.experiments.characterize.characterize`, 40 images a cell, 8 with
    ``quick``; into ``characterize/``). Returns the ``rendered_camera`` section of
    metrics.json."""
    from ..viz.annulus_plots import plot_annulus_overlay
    from .characterize import CharacterizeConfig, characterize, headline
    from .rendered import rendered_task

    rt = rendered_task()
    res = rt["results"]
    save_figure(plot_annulus_overlay({f"{p} ({c})": r for (p, c), r in res.items()
                                      if p == "pfl" and c in ("points", "rendered")}),
                out / "fig_rendered_overlay.png", dpi=110)
    cfg = CharacterizeConfig(samples=8 if quick else 40)
    ch = characterize(cfg)
    files = ch.write(out / "characterize")
    return {"task": rt["rows"], "characterize": headline(ch.rows, cfg),
            "characterize_files": [f"characterize/{f}" for f in files.values()],
            "characterize_samples": cfg.samples}


def mujoco_table(section: Mapping[str, Any]) -> str:
    """Markdown table of the analytic-vs-MuJoCo agreement (``reproduce --extended``)."""
    lines = ["| scenario | controller | analytic | MuJoCo | agreement |", "|---|---|---|---|---|"]
    for k, r in section["annulus"].items():
        lines.append(f"| annulus | {k.upper()} | {r['status_analytic']} "
                     f"{_fmt(r['completion_time_analytic'])} s | {r['status_mujoco']} "
                     f"{_fmt(r['completion_time_mujoco'])} s | completion time differs by "
                     f"{_fmt(abs(r['completion_time_analytic'] - r['completion_time_mujoco']))}"
                     " s |")
    for sc, by in section["agreement"].items():
        for k, r in by.items():
            lines.append(f"| {sc} | {k.upper()} | {r['status_analytic']} | "
                         f"{r['status_mujoco']} | max abs delta rho "
                         f"{r['max_abs_delta_rho']:.2e} rad, delta psi "
                         f"{r['max_abs_delta_psi']:.2e} rad |")
    return "\n".join(lines)


def _rendered_md(section: Mapping[str, Any]) -> list[str]:
    from .rendered import rendered_table

    ch = section["characterize"]
    plate = [r for r in section["task"] if r["camera"].endswith("plate")]
    plate_txt = "".join(f" The printed plate ({r['plant']}) ended {r['status']}: "
                        f"{r['message']}." for r in plate)
    lines = ["", "## The annulus task on rendered camera images (--extended)", "",
             "The landmark is five dark balls (landmark.form = 'spheres'), seen from every "
             "side; the start lies behind the landmark plane." + plate_txt + " Rendered "
             "with the default camera.image settings, the compiled ROI detector. The "
             "range r comes from the range sensor (noise-free here) in both.", "",
             rendered_table(section["task"]), "",
             f"Centroid error of the detector ({section['characterize_samples']} images a "
             "cell, `wipservo characterize` for the full table): equivalent pixel_std "]
    parts = []
    for sweep, label in (("range", "over range 1-5 m"), ("pitch_rate", "over pitch rate"),
                         ("exposure", "over exposure")):
        if sweep in ch and ch[sweep]["pixel_std_equiv_min"] is not None:
            parts.append(f"{ch[sweep]['pixel_std_equiv_min']:.3f}-"
                         f"{ch[sweep]['pixel_std_equiv_max']:.3f} px {label}")
    lines[-1] += "; ".join(parts) + "."
    return lines


def provenance() -> dict[str, Any]:
    """Versions (wipservo, Python, numpy, scipy, numba, matplotlib), the git commit when
    the package runs from a checkout, and the platform."""
    import subprocess

    out: dict[str, Any] = {"wipservo": __version__, "python": platform.python_version()}
    for mod in ("numpy", "scipy", "numba", "matplotlib"):
        try:
            out[mod] = __import__(mod).__version__
        except ImportError:
            out[mod] = None
    out["platform"] = platform.platform()
    here = Path(__file__).resolve().parent
    try:
        r = subprocess.run(["git", "-C", str(here), "rev-parse", "HEAD"], capture_output=True,
                           text=True, timeout=5, check=False)
        commit = r.stdout.strip() if r.returncode == 0 else None
        if commit:
            d = subprocess.run(["git", "-C", str(here), "status", "--porcelain"],
                               capture_output=True, text=True, timeout=5, check=False)
            out["git_dirty"] = bool(d.stdout.strip())
    except (OSError, subprocess.SubprocessError):
        commit = None
    out["git_commit"] = commit
    return out


def _paper_numbers_md(rows: Mapping[str, Mapping[str, Any]]) -> list[str]:
    lines = ["", "## What the paper's numbers need (task sensitivity)", "",
             "Runs that show where C11-like completion-time ratios come from; no status "
             "depends on them. The predictive guard (`servo.guard = \"predictive\"`) is "
             "beyond the paper.", "",
             "| run | status | completion time [s] | ratio to kinematic | final mode | "
             "annulus violation [m] | min dots in image | max abs beta [rad] |",
             "|---|---|---|---|---|---|---|---|"]
    for name, r in rows.items():
        lines.append(f"| {name} | {r['status']} | {_fmt(r['completion_time'])} | "
                     f"{_fmt(r['ratio_to_kinematic'])} | {_fmt(r.get('final_mode'))} | "
                     f"{_fmt(r['annulus_violation_m'])} | {_fmt(r['min_dots_in_image'])} | "
                     f"{_fmt(r['max_abs_beta'])} |")
    return lines




def claims_table(claims: list[Mapping[str, Any]]) -> str:
    """Markdown table: id, claim, status, headline measured values."""
    lines = ["| id | claim (paper) | status | measured |", "|---|---|---|---|"]
    for c in claims:
        text = c["claim"].replace("|", "\\|")  # a literal | would split the table cell
        lines.append(f"| {c['id']} | {text} | **{c['status']}** | {headline(c)} |")
    return "\n".join(lines)


def task_table(task_metrics: Mapping[str, Mapping[str, Any]]) -> str:
    """Markdown table of the annulus-task metrics per plant."""
    lines = [
        "| plant | status | completion time [s] (at rest) | paper's instant [s] (speed there "
        "[m/s]) | switches | max abs beta [rad] (half FOV) "
        "| r range [m] | annulus violation [m] | min dots in image (of 5) "
        "| max abs rho [rad] | RMS rho [rad] | final e_r [m] | final e_theta [rad] |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for plant, m in task_metrics.items():
        lines.append(
            f"| {plant} | {m['status']} | {_fmt(m['completion_time'])} | "
            f"{_fmt(m.get('goal_time'))} ({_fmt(m.get('v_at_goal_time'))}) | "
            f"{m.get('switches')} | "
            f"{_fmt(m.get('max_abs_beta'))} ({_fmt(m.get('half_fov_h'))}) | "
            f"[{_fmt(m.get('r_min'))}, {_fmt(m.get('r_max'))}] | "
            f"{_fmt(m.get('annulus_violation_m'))} | {_fmt(m.get('min_dots_in_image'))} | "
            f"{_fmt(m.get('max_abs_rho'))} | "
            f"{_fmt(m.get('rms_rho'))} | {_fmt(m.get('final_e_r'))} | "
            f"{_fmt(m.get('final_e_theta'))} |")
    return "\n".join(lines)


def stopped_time_notes(metrics: Mapping[str, Any]) -> list[str]:
    """What changed with "done means stopped at the goal" (issue 18), from the metrics:
    the paper's instant against the stopped time per plant, and the C12 check it flips."""
    tm = metrics["task_metrics"]
    lines = ["`done` means at the goal *and at rest* (the mean measured |v| < v_rest and "
             "|omega| < omega_rest over a settle_time window inside the tolerances; the "
             "true state then judged against the task's tolerances). The paper's instant, "
             "the first frame inside the goal tolerances, is kept beside it:", ""]
    for plant, m in tm.items():
        if m.get("goal_time") is not None and m.get("completion_time") is not None:
            lines.append(f"- {plant}: first inside the tolerances at {_fmt(m['goal_time'])} s "
                         f"at {_fmt(m.get('v_at_goal_time'))} m/s; at rest at the goal at "
                         f"{_fmt(m['completion_time'])} s")
    c12 = next((c for c in metrics["claims"] if c["id"] == "C12"), None)
    if c12 is not None:
        meas = c12["measured"]
        was = meas.get("info_faster_at_paper_instant")
        now = meas.get("checks", {}).get("faster_than_lqr")
        if was is not None and was != now:
            lines += ["", f"C12's task-time check changes with it: the PFL is first at the "
                      f"paper's instant ({_fmt(meas['goal_time'].get('pfl'))} s against "
                      f"{_fmt(meas['goal_time'].get('lqr'))} s) but arrives still driving and "
                      f"is at rest only at {_fmt(meas['completion_time'].get('pfl'))} s "
                      f"(LQR {_fmt(meas['completion_time'].get('lqr'))} s): "
                      f"faster_than_lqr = {_fmt(now)} (it read {_fmt(was)} on the paper's "
                      "instant)."]
    return lines


def render_report(metrics: Mapping[str, Any]) -> str:
    """``report.md``: the claims table, the task metrics, each claim's criterion and all
    its measured numbers (sensitivity runs included), and the figures."""
    claims = metrics["claims"]
    counts = {s: sum(c["status"] == s for c in claims)
              for s in ("reproduced", "partial", "not_reproduced")}
    lines = [
        "# wipservo: reproduction of Gans & Hutchinson (IROS 2006)",
        "",
        f"wipservo {metrics['wipservo_version']}, Python {metrics['python']}"
        f"{', quick mode' if metrics['quick'] else ''}; wall time "
        f"{metrics['wall_time_s']:.1f} s.",
        "",
        f"**{counts['reproduced']} reproduced, {counts['partial']} partial, "
        f"{counts['not_reproduced']} not reproduced** of {len(claims)} claims. Every status "
        "is computed from the fixed criterion listed under each claim.",
        "",
        "## Claims",
        "",
        claims_table(claims),
        "",
        "## Annulus task metrics",
        "",
        task_table(metrics["task_metrics"]),
        "",
        *stopped_time_notes(metrics),
        *(["", "## The paper scenarios on MuJoCo (--extended)", "",
           "Friction 1 on flat ground, RK4 at 0.5 ms (2 substeps of the 1 ms plant step); "
           "the kinematic unicycle (Fig. 6) has no physics to swap.", "",
           mujoco_table(metrics["mujoco"])] if metrics.get("mujoco") else []),
        *(_rendered_md(metrics["rendered_camera"]) if metrics.get("rendered_camera")
          else []),
    ]
    lines += ["", "LQR sensitivity on the task (claims C11, C13):", "",
              "| configuration | status | completion time [s] | ratio to kinematic | "
              "max abs beta [rad] |", "|---|---|---|---|---|"]
    for name, s in metrics["lqr_sensitivity"].items():
        if name == "paper_numbers":
            continue
        lines.append(f"| {name} | {s['status']} | {_fmt(s['completion_time'])} | "
                     f"{_fmt(s['ratio_to_kinematic'])} | {_fmt(s['max_abs_beta'])} |")
    if "paper_numbers" in metrics["lqr_sensitivity"]:
        lines += _paper_numbers_md(metrics["lqr_sensitivity"]["paper_numbers"])
    roa = metrics.get("region_of_attraction")
    if roa:
        lines += ["", "## Region of attraction (balance, from rest, saturation on)", "",
                  "| controller | largest recoverable rho0 [rad] | first failure [rad] | "
                  "grid [rad] | horizon [s] |", "|---|---|---|---|---|"]
        lines += [f"| {k} | {v['roa']} | {v['first_failure']} | {v['grid']} | {v['horizon']} |"
                  for k, v in roa.items()]
    lines += ["", "## Claim details", ""]
    for c in claims:
        lines += [f"### {c['id']}: {c['status']}", "", f"*Paper:* {c['claim']}", "",
                  f"*Criterion:* {c['criterion']}", "", "*Measured:*", ""]
        lines += [f"- `{k}` = {_fmt(v)}" for k, v in _flat(c["measured"])]
        if c.get("parameters"):
            lines += ["", "*Parameters:* " + "; ".join(
                f"`{k}` = {_fmt(v)}" for k, v in _flat(c["parameters"])
                if not k.startswith("task."))]
        lines.append("")
    lines += ["## Figures", ""]
    for f in metrics["figures"]:
        lines += [f"### {FIGURES.get(f, f)}", "", f"![{f}]({f})", ""]
    return "\n".join(lines)
