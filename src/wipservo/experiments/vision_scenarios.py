"""The vision scenarios of the paper (Figs. 4, 5) and claims C7, C8 (equations.md 5, 7).

Scenarios
---------
``pitch_correction`` (Fig. 4)
    A static geometry: the robot at the origin facing +x, pitched by rho = 0.2 rad, the
    5-dot landmark 2.5 m ahead at camera height facing the robot. The features as if
    unpitched, as seen, and pitch-corrected (exact de-rotation, 5.4; eq. (28) as well).
    What remains after the exact correction is only the camera *translation* caused by
    the pitch (the camera centre sits ``mount_height`` above the axle).
``feature_errors`` (Fig. 5)
    The LQR-balanced WIP (default Bryson weights, integrated references, v_d = omega_d = 0)
    released at rest from rho0 = 0.25 rad (what equations.md 5.4 reports the prototype
    used), 10 s, 1 ms RK4, 1 kHz control. Geometry (chosen here, the paper gives none):
    the robot starts at the origin facing +x; the landmark is 3.5 m ahead, at
    (3.5, 0) with its normal facing the robot (``facing = pi``) and its centre at camera
    height. The features h and n of every dot are computed at every 1 ms step with the
    full projection (5.1): raw, pitch-corrected (exact, and first-order for comparison).

Feature ranges are max - min over the whole run of the projected coordinates; the image
border is not applied to them (the fraction of visible samples is reported separately).

Claims (fixed criteria, thresholds are module constants)
--------------------------------------------------------
* **C7** (:func:`criterion_c7`): raw n range (max over dots) > :data:`C7_RAW_N_MIN_PX`
  AND exactly corrected n range (max over dots) < :data:`C7_CORRECTED_N_MAX_PX` in the
  default ``feature_errors`` run -> reproduced; one of the two -> partial; else
  not_reproduced.
* **C8** (:func:`criterion_c8`): max |h_raw - h_corrected| over the run and all dots
  < :data:`C8_H_DIFF_MAX_PX` AND raw n range >= :data:`C8_RATIO_MIN` x that maximum (pitch
  moves h at least 20x less than n) -> reproduced; one -> partial; else not_reproduced.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .._atomic import save_npz, write_json
from ..control.lqr import Q_DEFAULT, R_DEFAULT, LQRController
from ..dynamics.state import WIPState
from ..params.camera import CameraParams
from ..params.landmark import LandmarkParams
from ..params.robot import WIPParams
from ..sim import SimConfig, SimResult, WIPPlant, simulate
from ..vision.features import FeatureTrack, features_over_trajectory
from ..vision.landmark import DOT_LABELS
from ._engine import default_engine
from .claims import NOT_REPRODUCED, PARTIAL, REPRODUCED, Claim, jsonable

__all__ = [
    "C7_RAW_N_MIN_PX", "C7_CORRECTED_N_MAX_PX", "C8_H_DIFF_MAX_PX", "C8_RATIO_MIN",
    "NARROW_CAMERA", "narrow_camera", "run_pitch_correction", "feature_errors_landmark",
    "simulate_feature_errors", "feature_measures", "run_feature_errors", "criterion_c7",
    "criterion_c8", "vision_claims",
]

#: C7: the raw n of some dot must move by more than this [px] (the paper's "> 150 px").
C7_RAW_N_MIN_PX = 150.0
#: C7: the corrected n of every dot must move by less than this [px] (the paper's "< 5 px").
C7_CORRECTED_N_MAX_PX = 5.0
#: C8: bound on max |h_raw - h_corrected| [px]. The exact correction changes h by
#: h (1/(cos rho - (n/lambda) sin rho) - 1) ~ |h| rho^2 / 2 + |h n0 / lambda| |rho| (n0 the
#: unpitched n); for the corner dots at 3.5 m (|h|, |n0| ~ 26 px, lambda = 600) and
#: rho = 0.25 rad this is ~ 0.8 + 0.3 = 1.1 px, and the prototype measured <= 2.1 px for
#: rho <= 0.13 rad; 3 px leaves a margin for the nearer landmark distances (3-4.5 m).
C8_H_DIFF_MAX_PX = 3.0
#: C8: the raw n range must be at least this multiple of max |h_raw - h_corrected|.
C8_RATIO_MIN = 20.0
#: The narrower camera of equations.md 5.1 (lambda = 1000 px, 1024 x 768).
NARROW_CAMERA: dict[str, Any] = {"focal_px": 1000.0, "width_px": 1024, "height_px": 768}

_TITLE_FIG5 = "Fig. 5: LQR-balanced WIP from rho0 = {rho0:g} rad, landmark {d:g} m ahead"


# --------------------------------------------------------------------------- helpers
def narrow_camera(robot: WIPParams | None = None) -> CameraParams:
    """The narrow camera (lambda = 1000 px, 1024 x 768, principal point at the centre),
    mounted 3/4 of the way up ``robot``'s body (default ``WIPParams()``)."""
    rob = WIPParams() if robot is None else robot
    return CameraParams.for_robot(rob, **NARROW_CAMERA)


def _ptp(a: np.ndarray) -> np.ndarray:
    """Per-column max - min over finite values (nan for a column without any)."""
    a = np.asarray(a, dtype=float)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmax(a, axis=0) - np.nanmin(a, axis=0)


def _nanmax(a: np.ndarray) -> float:
    a = np.asarray(a, dtype=float)
    return float(np.nanmax(a)) if np.isfinite(a).any() else math.nan


def _per_dot(values: np.ndarray, labels: tuple[str, ...]) -> dict[str, float]:
    return {lab: float(v) for lab, v in zip(labels, values, strict=True)}


# --------------------------------------------------------------------------- Fig. 4
def run_pitch_correction(
    *,
    out_dir: str | Path | None = None,
    rho: float = 0.2,
    distance: float = 2.5,
    camera: CameraParams | None = None,
    robot: WIPParams | None = None,
    landmark_size: float = 0.3,
    method: str = "exact",
) -> dict[str, Any]:
    """Scenario ``pitch_correction`` (Fig. 4): features unpitched, seen and corrected.

    Parameters
    ----------
    out_dir : path, optional
        Write ``fig4.png`` and ``pitch_correction.json`` there.
    rho : float
        Pitch of the robot [rad] (forward > 0).
    distance : float
        Axle-to-landmark-centre distance [m]; the landmark faces the robot at camera height.
    camera, robot : CameraParams, WIPParams, optional
        Defaults ``CameraParams()`` and ``WIPParams()`` (as :func:`~wipservo.viz.vision_plots.
        fig4_data`).
    landmark_size : float
        Side of the dot square [m].
    method : {"exact", "first_order"}
        The correction whose residual is the headline.

    Returns
    -------
    dict
        JSON-able: ``scenario``, ``parameters``, ``dots`` (per label: ``unpitched``,
        ``seen``, ``corrected``, ``first_order`` as [h, n] px, ``visible``,
        ``residual_px`` = |corrected - unpitched| (Euclidean) and ``pitch_shift_px`` =
        |seen - unpitched|), ``max_residual_px`` (max over dots), ``max_residual_h_px``,
        ``max_residual_n_px``, ``max_residual_first_order_px``, ``max_pitch_shift_px``,
        and ``figure`` when written.
    """
    from ..viz.vision_plots import fig4_data

    d = fig4_data(rho, distance, camera, robot, landmark_size, method)
    un, seen, corr, first = (np.asarray(d[k], dtype=float)
                             for k in ("unpitched", "seen", "corrected", "first_order"))
    res = corr - un
    res_norm = np.hypot(res[0], res[1])
    fo_norm = np.hypot(*(first - un))
    shift = np.hypot(*(seen - un))
    dots = {}
    for k, lab in enumerate(DOT_LABELS):
        dots[lab] = {"unpitched": un[:, k], "seen": seen[:, k], "corrected": corr[:, k],
                     "first_order": first[:, k], "visible": bool(d["visible"][k]),
                     "residual_px": res_norm[k], "residual_first_order_px": fo_norm[k],
                     "pitch_shift_px": shift[k]}
    cam: CameraParams = d["camera"]
    rob: WIPParams = d["robot"]
    summary: dict[str, Any] = {
        "scenario": "pitch_correction",
        "parameters": {"rho": rho, "distance": distance, "landmark_size": landmark_size,
                       "method": method, "camera": cam.to_dict(),
                       "wheel_radius": rob.wheel_radius},
        "dots": dots,
        "max_residual_px": float(np.max(res_norm)),
        "max_residual_h_px": float(np.max(np.abs(res[0]))),
        "max_residual_n_px": float(np.max(np.abs(res[1]))),
        "max_residual_first_order_px": float(np.max(fo_norm)),
        "max_pitch_shift_px": float(np.max(shift)),
        "all_visible": bool(np.all(d["visible"])),
    }
    if out_dir is not None:
        from ..viz.time_series import save_figure
        from ..viz.vision_plots import plot_fig4

        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        fig = plot_fig4(rho, distance, camera, robot, landmark_size, method)
        summary["figure"] = str(save_figure(fig, out / "fig4.png"))
        write_json(out / "pitch_correction.json", jsonable(summary))
    return jsonable(summary)


# --------------------------------------------------------------------------- Fig. 5
def feature_errors_landmark(distance: float = 3.5, size: float = 0.3) -> LandmarkParams:
    """The ``feature_errors`` landmark: ``distance`` m ahead of a robot at the origin facing
    +x, its normal facing the robot, centre at camera height."""
    return LandmarkParams(position_xy=(float(distance), 0.0), facing=math.pi, size=size)


def simulate_feature_errors(
    *,
    rho0: float = 0.25,
    duration: float = 10.0,
    distance: float = 3.5,
    robot: WIPParams | None = None,
    camera: CameraParams | None = None,
    landmark_size: float = 0.3,
    lqr_Q: Any = None,
    lqr_R: Any = None,
    dt: float = 1e-3,
    fall_limit: float = 0.6,
) -> SimResult:
    """The closed-loop run of ``feature_errors``: LQR balancing from rho0 at rest.

    The result's ``meta`` holds ``scenario``, ``robot``, ``camera`` and ``landmark`` dicts,
    so :func:`wipservo.viz.feature_plots.plot_fig5` can recompute the features from it.

    Parameters
    ----------
    rho0 : float
        Initial pitch [rad], all velocities zero.
    duration : float
        Run length [s].
    distance : float
        Landmark distance ahead of the start [m].
    robot, camera : WIPParams, CameraParams, optional
        Defaults ``WIPParams.segway_rmp200()`` and ``CameraParams.for_robot(robot)``.
    landmark_size : float
        Side of the dot square [m].
    lqr_Q, lqr_R : array_like, optional
        LQR weights (default the Bryson set of equations.md 4.3).
    dt : float
        Plant step and controller period [s].
    fall_limit : float
        |rho| that ends the run with ``fell`` [rad].

    Returns
    -------
    SimResult
    """
    rob = WIPParams.segway_rmp200() if robot is None else robot
    cam = CameraParams.for_robot(rob) if camera is None else camera
    lm = feature_errors_landmark(distance, landmark_size)
    ctrl = LQRController(rob, Q=Q_DEFAULT if lqr_Q is None else lqr_Q,
                         R=R_DEFAULT if lqr_R is None else lqr_R, reference="integrated",
                         dt=dt)
    cfg = SimConfig(dt=dt, control_dt=dt, duration=duration, fall_limit=fall_limit)
    meta = {"scenario": "feature_errors", "controller": repr(ctrl), "rho0": rho0,
            "camera": cam.to_dict(), "landmark": lm.to_dict(), "robot": rob.to_dict()}
    return simulate(WIPPlant(rob), ctrl, WIPState(rho=float(rho0)), reference=(0.0, 0.0),
                    config=cfg, meta=meta, engine=default_engine())


def feature_measures(track: FeatureTrack, first_order: FeatureTrack | None = None
                     ) -> dict[str, Any]:
    """The Fig. 5 / C7 / C8 measures of a feature track (pure function of the arrays).

    Parameters
    ----------
    track : FeatureTrack
        Raw and (exactly) corrected features.
    first_order : FeatureTrack, optional
        The same run corrected with eq. (28); adds the first-order ranges.

    Returns
    -------
    dict
        Per-dot ranges (max - min over the run) ``range_raw_n``, ``range_corrected_n``,
        ``range_raw_h``, ``range_corrected_h`` (and ``range_first_order_n``/``_h``), each
        also as ``max_range_*`` over dots; ``max_abs_h_raw_minus_corrected`` and
        ``max_abs_n_raw_minus_corrected`` [px]; ``visible_fraction`` (all dots visible).
    """
    lab = track.labels
    out: dict[str, Any] = {}
    series = {"raw_n": track.n, "corrected_n": track.n_corrected, "raw_h": track.h,
              "corrected_h": track.h_corrected}
    if first_order is not None:
        series["first_order_n"] = first_order.n_corrected
        series["first_order_h"] = first_order.h_corrected
    for name, arr in series.items():
        r = _ptp(arr)
        out[f"range_{name}"] = _per_dot(r, lab)
        out[f"max_range_{name}"] = _nanmax(r)
    out["max_abs_h_raw_minus_corrected"] = _nanmax(np.abs(track.h - track.h_corrected))
    out["max_abs_n_raw_minus_corrected"] = _nanmax(np.abs(track.n - track.n_corrected))
    if first_order is not None:
        out["max_abs_exact_minus_first_order_n"] = _nanmax(
            np.abs(track.n_corrected - first_order.n_corrected))
        out["max_abs_exact_minus_first_order_h"] = _nanmax(
            np.abs(track.h_corrected - first_order.h_corrected))
    vis = np.asarray(track.visible, dtype=bool)
    out["visible_fraction"] = float(np.mean(np.all(vis, axis=1))) if vis.size else math.nan
    out["range_m"] = [float(np.min(track.range_m)), float(np.max(track.range_m))]
    return out


def run_feature_errors(
    *,
    out_dir: str | Path | None = None,
    rho0: float = 0.25,
    distance: float = 3.5,
    method: str = "exact",
    duration: float = 10.0,
    robot: WIPParams | None = None,
    camera: CameraParams | None = None,
    landmark_size: float = 0.3,
    lqr_Q: Any = None,
    lqr_R: Any = None,
    dt: float = 1e-3,
) -> dict[str, Any]:
    """Scenario ``feature_errors`` (Fig. 5): features of an LQR-balanced WIP over time.

    Parameters
    ----------
    out_dir : path, optional
        Write ``fig5.png``, the run ``feature_errors.npz`` (:meth:`SimResult.save`), the
        features ``feature_errors_features.npz`` and ``feature_errors.json`` there.
    rho0 : float
        Initial pitch [rad] (at rest).
    distance : float
        Landmark distance ahead of the start [m].
    method : {"exact", "first_order"}
        Correction used for the "corrected" measures and panel (b). The first-order
        (eq. 28) ranges are always reported too.
    duration, robot, camera, landmark_size, lqr_Q, lqr_R, dt
        See :func:`simulate_feature_errors`.

    Returns
    -------
    dict
        JSON-able: ``scenario``, ``status``, ``parameters``, ``measures``
        (:func:`feature_measures`), ``max_abs_rho`` and, when written, ``figure`` and
        ``files``.
    """
    res = simulate_feature_errors(rho0=rho0, duration=duration, distance=distance, robot=robot,
                                  camera=camera, landmark_size=landmark_size, lqr_Q=lqr_Q,
                                  lqr_R=lqr_R, dt=dt)
    rob = WIPParams.from_dict(res.meta["robot"])
    cam = CameraParams.from_dict(res.meta["camera"])
    lm = LandmarkParams.from_dict(res.meta["landmark"])
    track = features_over_trajectory(res.states, cam, lm, rob, method=method)
    first = features_over_trajectory(res.states, cam, lm, rob, method="first_order")
    summary: dict[str, Any] = {
        "scenario": "feature_errors",
        "status": res.status,
        "parameters": {"rho0": rho0, "distance": distance, "duration": duration,
                       "method": method, "dt": dt, "controller": res.meta["controller"],
                       "lqr_weights": "default" if lqr_Q is None and lqr_R is None
                       else "custom", "camera": cam.to_dict(), "landmark": lm.to_dict()},
        "measures": feature_measures(track, first),
        "max_abs_rho": float(np.max(np.abs(res["rho"]))),
        "t_end": res.t_end,
    }
    if out_dir is not None:
        from ..viz.feature_plots import plot_fig5
        from ..viz.time_series import save_figure

        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        fig = plot_fig5(track, res.t, title=_TITLE_FIG5.format(rho0=rho0, d=distance))
        summary["figure"] = str(save_figure(fig, out / "fig5.png"))
        feat = out / "feature_errors_features.npz"
        save_npz(feat, t=res.t, h=track.h, n=track.n, h_corrected=track.h_corrected,
                            n_corrected=track.n_corrected, h_first_order=first.h_corrected,
                 n_first_order=first.n_corrected, visible=track.visible,
                 depth=track.depth, range_m=track.range_m, labels=np.array(track.labels))
        summary["files"] = {"run": str(res.save(out / "feature_errors.npz")),
                            "features": str(feat)}
        write_json(out / "feature_errors.json", jsonable(summary))
    return jsonable(summary)


# --------------------------------------------------------------------------- claims
def criterion_c7(raw_n_range: float, corrected_n_range: float) -> str:
    """C7 status from the max-over-dots n ranges [px] of the default run.

    ``raw_n_range > C7_RAW_N_MIN_PX`` and ``corrected_n_range < C7_CORRECTED_N_MAX_PX``:
    both -> reproduced, one -> partial, none (or a nan) -> not_reproduced.
    """
    checks = [bool(raw_n_range > C7_RAW_N_MIN_PX),
              bool(corrected_n_range < C7_CORRECTED_N_MAX_PX)]
    if all(checks):
        return REPRODUCED
    return PARTIAL if any(checks) else NOT_REPRODUCED


def criterion_c8(max_h_diff: float, raw_n_range: float) -> str:
    """C8 status from max |h_raw - h_corrected| and the raw n range [px] of the default run.

    ``max_h_diff < C8_H_DIFF_MAX_PX`` and ``raw_n_range >= C8_RATIO_MIN * max_h_diff``:
    both -> reproduced, one -> partial, none (or a nan) -> not_reproduced.
    """
    checks = [bool(max_h_diff < C8_H_DIFF_MAX_PX),
              bool(raw_n_range >= C8_RATIO_MIN * max_h_diff)]
    if all(checks):
        return REPRODUCED
    return PARTIAL if any(checks) else NOT_REPRODUCED


_HEAD = ("max_range_raw_n", "max_range_corrected_n", "max_range_first_order_n",
         "max_range_raw_h", "max_range_corrected_h", "max_abs_h_raw_minus_corrected",
         "visible_fraction")


def _headline(summary: Mapping[str, Any]) -> dict[str, Any]:
    m = summary["measures"]
    return {"status": summary["status"], "max_abs_rho": summary["max_abs_rho"],
            **{k: m[k] for k in _HEAD}}


def vision_claims(quick: bool = False, out_dir: str | Path | None = None
                  ) -> list[dict[str, Any]]:
    """Compute claims C7 and C8 (equations.md 7) from the ``feature_errors`` runs.

    Default case (the statuses come from it only): ``feature_errors`` with rho0 = 0.25 rad,
    landmark 3.5 m ahead, lambda = 600 px (800 x 600), mount 0.45 m, exact correction,
    default LQR. Criteria: :func:`criterion_c7`, :func:`criterion_c8`.

    Sensitivity (reported in ``measured["sensitivity"]``, not in the status): rho0 = 0.1
    rad, and the narrow camera (lambda = 1000 px, 1024 x 768) at rho0 = 0.25; unless
    ``quick``, also the narrow camera at rho0 = 0.1 and the landmark at 3.0 and 4.5 m.

    Parameters
    ----------
    quick : bool
        Skip the extra sensitivity runs (statuses unchanged).
    out_dir : path, optional
        Also write ``fig4.png`` (:func:`run_pitch_correction`) and ``fig5.png`` with the
        default run's files (:func:`run_feature_errors`).

    Returns
    -------
    list of dict
        The two claim records.
    """
    base = run_feature_errors(out_dir=out_dir)
    fig4 = run_pitch_correction(out_dir=out_dir)
    m = base["measures"]
    sens_cases: dict[str, dict[str, Any]] = {
        "rho0_0.1": {"rho0": 0.1},
        "narrow_camera_rho0_0.25": {"camera": narrow_camera(WIPParams.segway_rmp200())},
    }
    if not quick:
        sens_cases["narrow_camera_rho0_0.1"] = {
            "rho0": 0.1, "camera": narrow_camera(WIPParams.segway_rmp200())}
        sens_cases["distance_3.0"] = {"distance": 3.0}
        sens_cases["distance_4.5"] = {"distance": 4.5}
    sens = {name: _headline(run_feature_errors(**kw)) for name, kw in sens_cases.items()}

    raw_n, corr_n = m["max_range_raw_n"], m["max_range_corrected_n"]
    dh = m["max_abs_h_raw_minus_corrected"]
    params = {
        "scenario": "feature_errors", "rho0": 0.25, "duration": 10.0, "distance": 3.5,
        "method": "exact", "controller": "LQR, Q = diag(1,1,1,1,400,4), R = diag(1/400,1/400),"
                                          " integrated references (4.2 A)",
        "camera": base["parameters"]["camera"], "landmark": base["parameters"]["landmark"],
        "ranges": "max - min over 10 s at 1 ms of the projected coordinates (image border "
                  "not applied)",
    }
    c7 = Claim(
        "C7", "Fig. 5: with an LQR-balanced WIP, raw n moves > 150 px while h stays small; "
              "after correction n < 5 px, and h shows only drift",
        f"reproduced if the raw n range (max over dots) > {C7_RAW_N_MIN_PX:g} px AND the "
        f"exactly corrected n range (max over dots) < {C7_CORRECTED_N_MAX_PX:g} px in the "
        "default run (rho0 = 0.25 rad, landmark 3.5 m, lambda = 600 px); partial if one "
        "holds; else not_reproduced",
        {"max_range_raw_n": raw_n, "max_range_corrected_n": corr_n,
         "max_range_first_order_n": m["max_range_first_order_n"],
         "max_range_raw_h": m["max_range_raw_h"],
         "max_range_corrected_h": m["max_range_corrected_h"],
         "range_raw_n": m["range_raw_n"], "range_corrected_n": m["range_corrected_n"],
         "range_raw_h": m["range_raw_h"], "range_corrected_h": m["range_corrected_h"],
         "range_first_order_n": m["range_first_order_n"],
         "run_status": base["status"], "max_abs_rho": base["max_abs_rho"],
         "visible_fraction": m["visible_fraction"], "landmark_range_m": m["range_m"],
         "checks": {"raw_n_above": bool(raw_n > C7_RAW_N_MIN_PX),
                    "corrected_n_below": bool(corr_n < C7_CORRECTED_N_MAX_PX)},
         "sensitivity": sens},
        criterion_c7(raw_n, corr_n), params)
    ratio = raw_n / dh if dh > 0 else math.inf
    c8 = Claim(
        "C8", "h-only features are nearly pitch-invariant",
        f"reproduced if max |h_raw - h_corrected| over the run and all dots < "
        f"{C8_H_DIFF_MAX_PX:g} px AND the raw n range >= {C8_RATIO_MIN:g} x that maximum, "
        "in the default run; partial if one holds; else not_reproduced",
        {"max_abs_h_raw_minus_corrected": dh, "max_range_raw_n": raw_n,
         "ratio_raw_n_range_to_h_diff": ratio,
         "max_abs_n_raw_minus_corrected": m["max_abs_n_raw_minus_corrected"],
         "max_range_raw_h": m["max_range_raw_h"],
         "max_abs_exact_minus_first_order_h": m["max_abs_exact_minus_first_order_h"],
         "fig4_max_residual_px": fig4["max_residual_px"],
         "checks": {"h_diff_below": bool(dh < C8_H_DIFF_MAX_PX),
                    "ratio_at_least": bool(raw_n >= C8_RATIO_MIN * dh)},
         "sensitivity": sens},
        criterion_c8(dh, raw_n), {**params, "h_diff_bound_px": C8_H_DIFF_MAX_PX,
                                  "ratio_min": C8_RATIO_MIN})
    return [c7.to_dict(), c8.to_dict()]
