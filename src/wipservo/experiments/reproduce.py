"""``wipservo reproduce``: every paper scenario (Figs. 2-8), claims C1-C13 with measured
numbers and computed statuses, ``metrics.json`` and ``report.md`` (SPEC.md 6)."""

from __future__ import annotations

import json
import platform
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from .. import __version__
from .annulus_claims import annulus_claims
from .claims import jsonable, validate_claim_dict

__all__ = ["reproduce", "render_report", "claims_table", "task_table", "FIGURES", "HEADLINE"]

FIGURES = {
    "fig2.png": "Fig. 2: pitch rho(t) of both controllers with zero input (rho0 = 0.1 rad)",
    "fig3.png": "Fig. 3: pitch rho(t) under v_d = 0.5 m/s, omega_d = 1 rad/s",
    "fig4.png": "Fig. 4: pitch correction, side view and camera view",
    "fig5.png": "Fig. 5: feature coordinates of a balancing LQR robot (raw, corrected, h only)",
    "fig6.png": "Fig. 6: annulus task, kinematic unicycle",
    "fig7.png": "Fig. 7: annulus task, LQR-balanced WIP",
    "fig8.png": "Fig. 8: annulus task, PFL-balanced WIP",
    "fig_annulus_overlay.png": "All three plants on the annulus task",
}


def reproduce(out_dir: str | Path = "results", *, quick: bool = False,
              progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Run all paper scenarios and write figures, ``metrics.json`` and ``report.md``.

    Parameters
    ----------
    out_dir : path
        Output folder (created).
    quick : bool
        Skip the display-only sensitivity runs (the claim statuses use the same runs).
    progress : callable, optional
        Called with a short text before each stage.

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
    for fig, plant in (("fig6.png", "kinematic"), ("fig7.png", "lqr"), ("fig8.png", "pfl")):
        f = plot_annulus_run(results[plant], title=FIGURES[fig])
        f.savefig(out / fig, dpi=110)
        results[plant].save(out / f"annulus_{plant}.npz")
    plot_annulus_overlay(results).savefig(out / "fig_annulus_overlay.png", dpi=110)
    timings["annulus"] = time.perf_counter() - t

    claims.sort(key=lambda c: int(c["id"][1:]))
    for c in claims:
        validate_claim_dict(c)
    metrics = {
        "wipservo_version": __version__,
        "python": platform.python_version(),
        "quick": quick,
        "claims": claims,
        "task_metrics": {k: r.meta["metrics"] for k, r in results.items()},
        "lqr_sensitivity": sensitivity,
        "region_of_attraction": roa,
        "timings_s": timings,
        "wall_time_s": time.perf_counter() - t0,
        "figures": [f for f in FIGURES if (out / f).exists()],
    }
    metrics = jsonable(metrics)
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2))
    (out / "report.md").write_text(render_report(metrics))
    return metrics


def _fmt(v: Any) -> str:
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.4g}"
    if v is None:
        return "n/a"
    if isinstance(v, list):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return str(v)


def _flat(d: Mapping[str, Any], prefix: str = "") -> list[tuple[str, Any]]:
    items: list[tuple[str, Any]] = []
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            items += _flat(v, key + ".")
        else:
            items.append((key, v))
    return items


# measured values shown in the claims table, per claim (flattened key paths)
HEADLINE: dict[str, tuple[str, ...]] = {
    "C1": ("pfl.rho_rms_1_T", "lqr.rho_rms_1_T", "pfl.undershoot", "lqr.undershoot",
           "pfl.final_x", "lqr.final_x"),
    "C2": ("pfl.max_abs_rhodot", "lqr.max_abs_rhodot", "pfl.max_abs_rho", "lqr.max_abs_rho"),
    "C3": ("pfl.mean_rho_last5", "pfl_friction.mean_rho_last5"),
    "C4": ("lqr.mean_rho_last5", "lqr.std_rho_last5", "lqr.min_rho"),
    "C5": ("lqr.mean_abs_rho", "pfl.mean_abs_rho"),
    "C6": ("abs_v_error.pfl", "abs_v_error.lqr_A", "abs_v_error.lqr_B",
           "abs_v_error.pfl_friction", "abs_v_error.lqr_A_friction",
           "abs_v_error.lqr_B_friction"),
    "C7": ("max_range_raw_n", "max_range_corrected_n", "max_range_raw_h"),
    "C8": ("max_abs_h_raw_minus_corrected", "ratio_raw_n_range_to_h_diff"),
    "C9": ("completion_time", "rotations", "spiral_legs", "final_e_r", "final_e_theta"),
    "C10": ("path_deviation_m", "rms_diff_e_r_m"),
    "C11": ("t_kinematic", "t_lqr", "ratio"),
    "C12": ("path_deviation_m.pfl", "path_deviation_m.lqr", "rms_rho.pfl", "rms_rho.lqr",
            "completion_time.pfl", "completion_time.lqr"),
    "C13": ("min_dots_in_image.kinematic", "min_dots_in_image.lqr", "min_dots_in_image.pfl",
            "max_abs_beta.kinematic", "max_abs_beta.lqr", "max_abs_beta.pfl", "half_fov_h"),
}


def headline(c: Mapping[str, Any], limit: int = 6) -> str:
    """The headline measured values of a claim (:data:`HEADLINE`, else the first few)."""
    flat = dict(_flat(c["measured"]))
    keys = [k for k in HEADLINE.get(c["id"], ()) if k in flat]
    if not keys:
        keys = [k for k in flat if not k.startswith("sensitivity")][:limit]
    return "; ".join(f"{k} = {_fmt(flat[k])}" for k in keys)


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
        "| plant | status | completion time [s] | switches | max abs beta [rad] (half FOV) "
        "| r range [m] | annulus violation [m] | min dots in image (of 5) "
        "| max abs rho [rad] | RMS rho [rad] | final e_r [m] | final e_theta [rad] |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for plant, m in task_metrics.items():
        lines.append(
            f"| {plant} | {m['status']} | {_fmt(m['completion_time'])} | {m.get('switches')} | "
            f"{_fmt(m.get('max_abs_beta'))} ({_fmt(m.get('half_fov_h'))}) | "
            f"[{_fmt(m.get('r_min'))}, {_fmt(m.get('r_max'))}] | "
            f"{_fmt(m.get('annulus_violation_m'))} | {_fmt(m.get('min_dots_in_image'))} | "
            f"{_fmt(m.get('max_abs_rho'))} | "
            f"{_fmt(m.get('rms_rho'))} | {_fmt(m.get('final_e_r'))} | "
            f"{_fmt(m.get('final_e_theta'))} |")
    return "\n".join(lines)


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
    ]
    lines += ["", "LQR sensitivity on the task (claims C11, C13):", "",
              "| configuration | status | completion time [s] | ratio to kinematic | "
              "max abs beta [rad] |", "|---|---|---|---|---|"]
    for name, s in metrics["lqr_sensitivity"].items():
        lines.append(f"| {name} | {s['status']} | {_fmt(s['completion_time'])} | "
                     f"{_fmt(s['ratio_to_kinematic'])} | {_fmt(s['max_abs_beta'])} |")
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
