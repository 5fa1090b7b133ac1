"""``report.html``: the reproduction report as a web page that reads well from 1024 to
1920 px wide (:func:`render_report_html`), and the figure captions, claim headlines and
number formatting it shares with ``report.md`` (:mod:`wipservo.experiments.reproduce`).

Layout: one column of at most 1500 px; no element is wider than the window (images
``max-width: 100%; height: auto``, tables with breakable cells), so the page never
scrolls sideways. A claim whose figures are single panels shows them beside its text; one
with a multi-panel figure (Figs. 4-8, the overlays) shows its figures full width under the
text. Checked in a real browser by :mod:`wipservo.experiments.report_check`.
"""

from __future__ import annotations

import html
from collections.abc import Mapping
from typing import Any

__all__ = ["FIGURES", "CLAIM_FIGURES", "WIDE_FIGURES", "HEADLINE", "headline",
           "render_report_html"]

FIGURES = {
    "fig2.png": "Fig. 2: pitch rho(t) and speed v(t) of both controllers with zero input "
                "(rho0 = 0.1 rad)",
    "fig3.png": "Fig. 3: pitch rho(t) under v_d = 0.5 m/s, omega_d = 1 rad/s",
    "fig4.png": "Fig. 4: pitch correction, side view and camera view",
    "fig5.png": "Fig. 5: feature coordinates of a balancing LQR robot (raw, corrected, h only)",
    "fig6.png": "Fig. 6: annulus task, kinematic unicycle",
    "fig7.png": "Fig. 7: annulus task, LQR-balanced WIP",
    "fig8.png": "Fig. 8: annulus task, PFL-balanced WIP",
    "fig_annulus_overlay.png": "All three plants on the annulus task",
}
#: The figures each claim is judged on (report.html shows them next to the claim).
CLAIM_FIGURES: dict[str, tuple[str, ...]] = {
    "C1": ("fig2.png",), "C2": ("fig3.png",), "C3": ("fig3.png",), "C4": ("fig3.png",),
    "C5": ("fig3.png",), "C6": ("fig3.png",), "C7": ("fig5.png",),
    "C8": ("fig4.png", "fig5.png"), "C9": ("fig6.png",), "C10": ("fig7.png",),
    "C11": ("fig7.png",), "C12": ("fig8.png",), "C13": ("fig_annulus_overlay.png",),
}

#: Multi-panel figures: shown full width under the claim text (readable panels).
WIDE_FIGURES = frozenset({"fig4.png", "fig5.png", "fig6.png", "fig7.png", "fig8.png",
                          "fig_annulus_overlay.png", "fig7_mujoco.png", "fig8_mujoco.png",
                          "fig_rendered_overlay.png", "characterize/characterize.png"})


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
    "C6": ("holds_against", "abs_v_error.pfl", "abs_v_error.lqr_C", "abs_v_error.lqr_A",
           "abs_v_error.lqr_B", "abs_v_error.pfl_friction", "abs_v_error.lqr_C_friction",
           "abs_v_error.lqr_A_friction", "abs_v_error.lqr_B_friction"),
    "C7": ("max_range_raw_n", "max_range_corrected_n", "max_range_raw_h"),
    "C8": ("max_abs_h_raw_minus_corrected", "ratio_raw_n_range_to_h_diff"),
    "C9": ("completion_time", "rotations", "spiral_legs", "final_e_r", "final_e_theta"),
    "C10": ("path_deviation_m", "rms_diff_e_r_m"),
    "C11": ("t_kinematic", "t_lqr", "ratio"),
    "C12": ("path_deviation_m.pfl", "path_deviation_m.lqr", "rms_rho.pfl", "rms_rho.lqr",
            "completion_time.pfl", "completion_time.lqr", "goal_time.pfl", "goal_time.lqr"),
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


def _h(v: Any) -> str:
    return html.escape(_fmt(v))


def _key(k: str) -> str:
    """A field name, escaped, with break opportunities after underscores and dots."""
    return html.escape(k).replace("_", "_<wbr>").replace(".", ".<wbr>")


def _measured_html(measured: Mapping[str, Any]) -> str:
    """A claim's measured values as small tables: one per group (a dict of dicts becomes
    rows x columns, e.g. plant x metric), scalars in a two-column table."""
    parts: list[str] = []
    scalars = [(k, v) for k, v in measured.items() if not isinstance(v, Mapping)]
    if scalars:
        parts.append("<div class='grp'><table class='m'>" + "".join(
            f"<tr><th>{_key(k)}</th><td>{_h(v)}</td></tr>" for k, v in scalars)
            + "</table></div>")
    for key, v in measured.items():
        if not isinstance(v, Mapping):
            continue
        label = f"<div class='grp'><p class='g'>{html.escape(key)}</p>"
        sub = [x for x in v.values() if isinstance(x, Mapping)]
        if sub and len(sub) == len(v) and all(
                not any(isinstance(y, Mapping) for y in x.values()) for x in sub):
            cols: list[str] = []
            for x in sub:
                cols += [c for c in x if c not in cols]
            head = "".join(f"<th>{_key(c)}</th>" for c in cols)
            body = "".join(
                f"<tr><th>{_key(r)}</th>"
                + "".join(f"<td>{_h(x.get(c))}</td>" for c in cols) + "</tr>"
                for r, x in v.items())
            parts.append(f"{label}<table class='m'><tr><th></th>{head}</tr>{body}</table></div>")
        elif v:
            rows = "".join(f"<tr><th>{_key(k)}</th><td>{_h(x)}</td></tr>"
                           for k, x in _flat(v))
            parts.append(f"{label}<table class='m'>{rows}</table></div>")
    return "<div class='ms'>" + "".join(parts) + "</div>"


_CSS = """
*,*::before,*::after{box-sizing:border-box}
body{font-family:sans-serif;line-height:1.35;max-width:1500px;margin:0 auto;padding:1em 1.5em}
h1{font-size:1.6em}
img{display:block;max-width:100%;height:auto}
figure{margin:.6em 0 1em}
figcaption{font-size:90%;color:#333}
table{border-collapse:collapse;margin:.3em 0;max-width:100%}
td,th{border:1px solid #ccc;padding:2px 6px;font-size:90%;text-align:left;
  vertical-align:top;overflow-wrap:anywhere}
table.claims{width:100%;table-layout:fixed}
table.m td{white-space:nowrap}
col.c-id{width:3.5em}col.c-st{width:9.5em}col.c-claim{width:38%}
.reproduced{color:#060}.partial{color:#a60}.not_reproduced{color:#a00}
.claim{display:grid;grid-template-columns:minmax(0,1fr) minmax(0,1fr);gap:.5em 1.5em;
  border-top:1px solid #999;padding:.5em 0}
.claim>div{min-width:0}
.claim.wide{grid-template-columns:minmax(0,1fr)}
.ms{display:flex;flex-wrap:wrap;gap:0 1.5em;align-items:flex-start}.grp{min-width:0;max-width:100%}
@media (max-width:1100px){.claim{grid-template-columns:minmax(0,1fr)}}
p.g{margin:.4em 0 0;font-weight:bold}
"""


def _figure(f: str) -> str:
    cap = html.escape(FIGURES.get(f, f))
    return (f"<figure><a href='{html.escape(f)}'><img src='{html.escape(f)}' alt='{cap}'>"
            f"</a><figcaption>{cap}</figcaption></figure>")


def _transposed(rows: Mapping[str, Mapping[str, Any]], keys: tuple[str, ...],
                corner: str) -> str:
    """A table with one column per row of ``rows`` and one row per key (few columns, so it
    fits the page whatever the number of metrics)."""
    head = "".join(f"<th>{html.escape(name)}</th>" for name in rows)
    body = "".join(f"<tr><th>{_key(k)}</th>"
                   + "".join(f"<td>{_h(r.get(k))}</td>" for r in rows.values()) + "</tr>"
                   for k in keys)
    return f"<table><tr><th>{html.escape(corner)}</th>{head}</tr>{body}</table>"


def render_report_html(metrics: Mapping[str, Any]) -> str:
    """``report.html`` from the same data as ``report.md``: the claims table first, then
    each claim with its criterion, its measured values as small tables and its figures
    (:data:`CLAIM_FIGURES`) beside or under it, the task tables, and the provenance."""
    claims = metrics["claims"]
    prov = metrics.get("provenance") or {}
    esc = html.escape
    out = ["<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
           "<meta name='viewport' content='width=device-width, initial-scale=1'>",
           f"<title>wipservo reproduction report</title><style>{_CSS}</style></head><body>",
           "<h1>wipservo: reproduction of Gans &amp; Hutchinson (IROS 2006)</h1>",
           "<h2>Claims</h2><table class='claims'><colgroup><col class='c-id'>"
           "<col class='c-claim'><col class='c-st'><col></colgroup><tr><th>id</th>"
           "<th>claim (paper)</th><th>status</th><th>measured</th></tr>"]
    for c in claims:
        out.append(f"<tr><td><a href='#{c['id']}'>{c['id']}</a></td><td>{esc(c['claim'])}"
                   f"</td><td class='{c['status']}'><b>{c['status']}</b></td>"
                   f"<td>{esc(headline(c))}</td></tr>")
    out.append("</table>")
    out.append("<h2>Claim details</h2>")
    figs = set(metrics.get("figures", []))
    for c in claims:
        shown = [f for f in CLAIM_FIGURES.get(c["id"], ()) if f in figs]
        wide = " wide" if any(f in WIDE_FIGURES for f in shown) else ""
        out.append(f"<div class='claim{wide}' id='{c['id']}'><div class='text'><h3>{c['id']}: "
                   f"<span class='{c['status']}'>{c['status']}</span></h3>"
                   f"<p><i>Paper:</i> {esc(c['claim'])}</p>"
                   f"<p><i>Criterion:</i> {esc(c['criterion'])}</p>"
                   f"{_measured_html(c['measured'])}</div><div class='figs'>")
        out += [_figure(f) for f in shown]
        out.append("</div></div>")
    out.append("<h2>Annulus task metrics</h2>")
    keys = ("status", "completion_time", "switches", "max_abs_beta", "half_fov_h", "r_min",
            "r_max", "annulus_violation_m", "min_dots_in_image", "fov_kept", "max_abs_rho",
            "rms_rho", "final_e_r", "final_e_theta")
    out.append(_transposed(metrics["task_metrics"], keys, "plant"))
    pn = metrics["lqr_sensitivity"].get("paper_numbers")
    if pn:
        out.append("<h2>What the paper's numbers need (task sensitivity)</h2>")
        cols = ("status", "completion_time", "ratio_to_kinematic", "final_mode",
                "annulus_violation_m", "min_dots_in_image", "max_abs_beta")
        out.append("<table><tr><th>run</th>" + "".join(f"<th>{_key(k)}</th>" for k in cols)
                   + "</tr>")
        for name, r in pn.items():
            out.append(f"<tr><th>{_key(name)}</th>"
                       + "".join(f"<td>{_h(r.get(k))}</td>" for k in cols) + "</tr>")
        out.append("</table>")
    shown_all = {f for c in claims for f in CLAIM_FIGURES.get(c["id"], ())}
    rest = [f for f in metrics.get("figures", []) if f not in shown_all]
    if rest:
        out.append("<h2>Other figures</h2>")
        out += [_figure(f) for f in rest]
    out.append("<h2>Provenance</h2><table>")
    out += [f"<tr><th>{esc(k)}</th><td>{_h(v)}</td></tr>" for k, v in prov.items()]
    out.append(f"<tr><th>quick mode</th><td>{_h(metrics['quick'])}</td></tr>")
    out.append(f"<tr><th>wall time [s]</th><td>{metrics['wall_time_s']:.1f}</td></tr>")
    out.append("</table></body></html>")
    return "\n".join(out)
