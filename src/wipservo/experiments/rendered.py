"""The annulus task seen by the rendered camera beside the point model (issue 13).

:func:`rendered_task` runs the paper's annulus scenario (Figs. 6-8 set-up) on each plant
twice, with the projected dot centres plus Gaussian pixel noise (the paper's camera
model) and with the rendered camera (an image of the landmark formed and its dots
detected, :mod:`wipservo.vision.render`), and returns the status, completion time and
the estimate errors of both. The landmark is five dark balls (``landmark.form =
"spheres"``): the scenario's start lies 135 deg off the landmark normal, behind its
plane, where a printed plate shows its blank back; :func:`rendered_task` also runs the
plate on one plant to show that. ``wipservo reproduce --extended`` writes the table.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

__all__ = ["estimate_errors", "rendered_task", "rendered_table"]


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def estimate_errors(frames: Mapping[str, np.ndarray]) -> dict[str, Any]:
    """Errors of the image-based estimates against the simulator's true values, per frame:
    RMS and max |error| of the bearing beta [rad], range r [m] and angular position
    theta_tilde [rad] (frames where both are finite), and the frames with fewer than five
    dots detected."""
    out: dict[str, Any] = {}
    for name, true, wrap in (("beta", "beta_true", True), ("r", "r_true", False),
                             ("theta", "theta_err_true", True)):
        est = np.asarray(frames["theta_err" if name == "theta" else name], dtype=float)
        ref = np.asarray(frames[true], dtype=float)
        ok = np.isfinite(est) & np.isfinite(ref)
        err = est[ok] - ref[ok]
        if wrap:
            err = _wrap(err)
        out[f"rms_{name}_error"] = float(np.sqrt(np.mean(err**2))) if err.size else None
        out[f"max_abs_{name}_error"] = float(np.max(np.abs(err))) if err.size else None
    nv = np.asarray(frames["n_visible"], dtype=float)
    out["frames"] = int(nv.size)
    out["frames_dots_missing"] = int(np.sum(nv < 5))
    return out


def rendered_task(plants: Sequence[str] = ("kinematic", "lqr", "pfl"), *,
                  plate_plant: str | None = "pfl", tables: Mapping[str, Any] | None = None,
                  engine: str | None = None) -> dict[str, Any]:
    """The annulus task per plant on the point model and on rendered images.

    Parameters
    ----------
    plants : sequence of str
        Plants (``kinematic``, ``lqr``, ``pfl``).
    plate_plant : str or None
        Also run this plant with the printed plate (``landmark.form = "plate"``).
    tables : mapping, optional
        Extra scenario tables (as a scenario file's), over the defaults.
    engine : str, optional
        Simulation engine.

    Returns
    -------
    dict
        ``rows``: one dict per (plant, camera): ``plant``, ``camera`` ("points",
        "rendered", "rendered, plate"), ``status``, ``message``, ``completion_time``,
        ``final_e_r``, ``final_e_theta``, ``wall_s`` and :func:`estimate_errors`;
        ``results``: the :class:`~wipservo.sim.SimResult` per (plant, camera).
    """
    from .annulus import run_annulus
    from .scenarios import ScenarioSpec, build_annulus

    rows: list[dict[str, Any]] = []
    results: dict[tuple[str, str], Any] = {}
    runs = [(p, c) for p in plants for c in ("points", "rendered")]
    if plate_plant:
        runs.append((plate_plant, "rendered, plate"))
    for plant, cam in runs:
        t = {k: dict(v) for k, v in (tables or {}).items()}
        t.setdefault("camera.image", {})["model"] = "points" if cam == "points" else \
            "rendered"
        t.setdefault("landmark", {})["form"] = "plate" if cam.endswith("plate") else \
            "spheres"
        b = build_annulus(ScenarioSpec("annulus", plant, t))
        t0 = time.perf_counter()
        res = run_annulus(plant, **b, engine=engine)
        wall = time.perf_counter() - t0
        m = res.meta["metrics"]
        rows.append({"plant": plant, "camera": cam, "status": res.status,
                     "message": res.message, "completion_time": m.get("completion_time"),
                     "final_e_r": m.get("final_e_r"), "final_e_theta": m.get("final_e_theta"),
                     "wall_s": wall, **estimate_errors(res.frames)})
        results[(plant, cam)] = res
    return {"rows": rows, "results": results}


def _f(x: Any, spec: str = ".3g") -> str:
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else \
        format(x, spec)


def rendered_table(rows: Sequence[Mapping[str, Any]]) -> str:
    """Markdown table of :func:`rendered_task` rows."""
    lines = ["| plant | camera | status | completion time [s] | RMS / max beta error [rad] "
             "| RMS / max r error [m] | RMS / max theta error [rad] | frames with dots "
             "missing | final e_r [m] | final e_theta [rad] |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(
            f"| {r['plant']} | {r['camera']} | {r['status']} | {_f(r['completion_time'])} | "
            f"{_f(r['rms_beta_error'])} / {_f(r['max_abs_beta_error'])} | "
            f"{_f(r['rms_r_error'])} / {_f(r['max_abs_r_error'])} | "
            f"{_f(r['rms_theta_error'])} / {_f(r['max_abs_theta_error'])} | "
            f"{r['frames_dots_missing']} of {r['frames']} | {_f(r['final_e_r'])} | "
            f"{_f(r['final_e_theta'])} |")
    return "\n".join(lines)
