"""Closed-loop speed of wipservo's engines against peers, side by side in one process.

Run ``python benchmarks/run.py [--quick] [--json out.json]`` (MuJoCo rows need
``pip install wipservo[mujoco]``). Every row simulates the same robot
(``WIPParams.segway_rmp200()``) balancing at 1 kHz with zero-order hold:

a. compiled closed loop (the one tick, numba): balance with PFL / LQR, and the full
   annulus task (plant + PFL or LQR at 1 kHz + camera, pitch correction and switched
   servo at 50 Hz); unrecorded kernel and the recorded ``run_compiled``; the annulus
   task with every realistic option on, at levels with which it completes (gyro noise,
   integrated and filtered pitch, encoders, odometry noise, motor lag, torque limit, a
   push, a slope, pixel / range / pitch noise, dropout, one frame latency, 10 % mass mismatch);
b. the same tick interpreted (``Simulator``), ideal and realistic;
c. ``scipy.integrate.solve_ivp`` (RK45) called once per control period on the same model;
d. MuJoCo: an MJCF of the same robot (body + two wheel bodies on hinge joints, cylinder
   wheels on a ground plane with friction contact), ``mj_step`` alone and with the LQR
   law in Python;
e. the parallel batch kernel against ``mujoco.rollout`` (open-loop controls, all cores);
f. a 1,000-run realistic annulus study (``run_study``, 2 jobs, compiled runs);
h. time to first result: a fresh install's first ``wipservo run --scenario annulus`` (empty
   kernel cache), the same run warm, and a jitted user controller's first use
   (``--only first-result``); ``--only loop`` runs the compiled rows of (a) alone.
i. the Gymnasium environments (``envs_bench.py``): CartPole-v1, WIPBalance-v0 and
   WIPServo-v0 on the interpreted and the compiled tick, the native vector environments;
j. where the compiled loop's time goes (``tick_profile.py``): the RK4 plant alone, plus
   the LQR law in a bare loop, the tick on the balance task and on the annulus task.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
from typing import Any

import numpy as np
from _rows import row as _row  # noqa: E402 - the benchmarks' folder is on sys.path
from _setup import S_ANN, S_BAL, P, _annulus, _best, _kernel_call  # noqa: E402

from wipservo import WIPParams
from wipservo._atomic import write_json
from wipservo.control.lqr import LQRController, lqr_law
from wipservo.control.pfl import PFLController
from wipservo.control.servo import SwitchedServoController
from wipservo.dynamics.integrate import wip_deriv
from wipservo.sim import (
    ActuatedWIPPlant,
    MotorLag,
    NoisySensors,
    Push,
    SensorNoise,
    SimConfig,
    VisionNoise,
    WIPPlant,
)
from wipservo.sim import simulate as py_simulate
from wipservo.sim.compiled import pack_episode, run_batch_packed, run_compiled, warmup

#: Every realistic option of the loop at once (the benchmark's "realistic" rows), at levels
#: with which the task completes (issue 20: the cost of a realistic *task*, not of a
#: failure): a range noise above the servo's 0.01 m DONE tolerance (0.02 m) keeps both
#: controllers from DONE, a gyro bias (0.001 rad/s here) the PFL (timeout or
#: lost_landmark); with dropout the landmark may be missing for 0.2 s. The bias is still
#: added (0), so the row pays for it.
REAL_SENSORS = SensorNoise(gyro_std=0.01, gyro_bias=0.0, pitch_std=0.002,
                           pitch_from_gyro=True, tilt_filter_tau=0.5,
                           encoder_counts_per_rev=4096, odometry_std=0.02)
REAL_VISION = VisionNoise(pixel_std=0.5, range_std=0.002, pitch_std=0.002, dropout=0.01,
                          latency_frames=1)
REAL_LOST_TIMEOUT = 0.2


def _realistic_annulus(ctrl: Any) -> tuple[Any, Any, Any, Any]:
    plant = ActuatedWIPPlant(P.replace(body_mass=1.1 * P.body_mass),
                             motor=MotorLag(tau=0.02, torque_limit=80.0),
                             pushes=[Push(t=5.0, force=30.0, duration=0.2)], slope=0.01)
    _, c, src = _annulus(ctrl, plant, REAL_VISION, REAL_LOST_TIMEOUT)
    return plant, c, src, NoisySensors.for_robot(P, REAL_SENSORS)


# --------------------------------------------------------------------------- (a), (b)
def bench_compiled_and_python(rows: list[dict[str, Any]], quick: bool,
                              python_rows: bool = True) -> None:
    cfg10 = SimConfig(duration=10.0)
    rep = 3 if quick else 7
    for name, ctrl in (("PFL", PFLController(P)), ("LQR", LQRController(P))):
        ep = pack_episode(WIPPlant(P), ctrl, (0.5, 0.2), cfg10)
        sec = _best(_kernel_call(ep, S_BAL), rep)
        _row(rows, f"(a) compiled balance {name}, 1 robot, kernel", sec, 1e4,
             group="a", task="balance", controller=name)
        sec = _best(lambda c=ctrl: run_compiled(WIPPlant(P), c, (0.5, 0.2), cfg10, S_BAL), rep)
        _row(rows, f"(a) compiled balance {name}, run_compiled (recorded)", sec, 1e4,
             group="a", task="balance", controller=name)
    for name, ctrl in (("PFL", PFLController(P)), ("LQR", LQRController(P))):
        plant, c, src = _annulus(ctrl)
        res = run_compiled(plant, c, src, SimConfig(duration=150), S_ANN)
        steps = round(res.t_end / 1e-3)
        ep = pack_episode(plant, c, src, SimConfig(duration=150))
        sec = _best(_kernel_call(ep, S_ANN), rep)
        _row(rows, f"(a) compiled annulus task {name} + camera + servo, kernel", sec, steps,
             group="a", task="annulus", controller=name)
        plant, c, src, sens = _realistic_annulus(ctrl)
        ep = pack_episode(plant, c, src, SimConfig(duration=150), sensors=sens)
        X = _kernel_call(ep, S_ANN, seed=1)
        res = run_compiled(plant, c, src, SimConfig(duration=150, seed=1), S_ANN, sensors=sens)
        steps_r = round(res.t_end / 1e-3)
        sec = _best(X, rep)
        _row(rows, f"(a) compiled annulus task {name}, every realistic option on, kernel",
             sec, steps_r, group="a", task="annulus_realistic", controller=name,
             status=res.status)
    if not python_rows:
        return
    # (b) the pure-Python loop
    dur = 1.0 if quick else 3.0
    for name, ctrl in (("PFL", PFLController(P)), ("LQR", LQRController(P))):
        cfg = SimConfig(duration=dur)
        sec = _best(lambda c=ctrl, cfg=cfg: py_simulate(WIPPlant(P), c, S_BAL, (0.5, 0.2),
                                                        cfg, engine="python"), 2)
        _row(rows, f"(b) Python Simulator balance {name}", sec, dur / 1e-3, group="b",
             task="balance", controller=name)
    plant, c, src = _annulus(PFLController(P))
    cfg = SimConfig(duration=dur * 3)
    sec = _best(lambda: py_simulate(plant, c, S_ANN, src, cfg, engine="python"), 1)
    _row(rows, "(b) Python Simulator annulus task PFL + camera + servo", sec, dur * 3 / 1e-3,
         group="b", task="annulus", controller="PFL")
    plant, c, src, sens = _realistic_annulus(PFLController(P))
    res = py_simulate(plant, c, S_ANN, src, cfg.replace(seed=1), engine="python",
                      sensors=sens)
    sec = _best(lambda: py_simulate(plant, c, S_ANN, src, cfg.replace(seed=1),
                                    engine="python", sensors=sens), 1)
    _row(rows, "(b) Python Simulator annulus task PFL, every realistic option on", sec,
         round(res.t_end / 1e-3), group="b", task="annulus_realistic", controller="PFL",
         status=res.status)


# --------------------------------------------------------------------------- (f)
def bench_camera(rows: list[dict[str, Any]], quick: bool) -> dict[str, Any]:
    """The rendered camera: per-frame render + detect (ROI compiled, OpenCV reference) and
    the annulus task on rendered images against the point model (issue 13)."""
    from wipservo.experiments.annulus import run_annulus
    from wipservo.experiments.scenarios import ScenarioSpec, build_annulus
    from wipservo.sim import _jit
    from wipservo.sim import layout as lay
    from wipservo.sim.episode import init_state
    from wipservo.sim.visual import VisualServoSource
    from wipservo.vision.detect import detect_dots

    out: dict[str, Any] = {}
    task_wall: dict[str, float] = {}
    for model in ("points", "rendered"):
        tables = {"camera.image": {"model": model}, "landmark": {"form": "spheres"}}
        b = build_annulus(ScenarioSpec("annulus", "pfl", tables))
        if quick:
            b["task"] = b["task"].replace(duration=10.0)
        res = run_annulus("pfl", **b)  # warm (compiles on a cold cache)
        sec = _best(lambda b=b: run_annulus("pfl", **b), 1 if quick else 3)
        task_wall[model] = sec
        _row(rows, f"(g) annulus task PFL, {model} camera, run_annulus (recorded)", sec,
             round(res.t_end / 1e-3), group="g", task="annulus_camera", camera=model,
             status=res.status, frames=len(res.frames["t"]))
    out["rendered_task_vs_points"] = task_wall["rendered"] / task_wall["points"]
    # one frame at 2.5 m, moving (motion blur): ROI render + detect, and the full image
    # rendered and detected by OpenCV
    b = build_annulus(ScenarioSpec("annulus", "pfl", {"camera.image": {"model": "rendered"},
                                                       "landmark": {"form": "spheres"}}))
    src = VisualServoSource(SwitchedServoController(), b["camera"], b["task"].landmark,
                            P, image=b["task"].image)
    ep = pack_episode(WIPPlant(P), PFLController(P), src, SimConfig(duration=1.0))
    s0 = np.array([0.0, -2.5, math.pi / 2, 0.05, 0.3, 0.2, 0.5, 0.0, 0.0])
    X = init_state(ep.P, ep.I, s0, 3)
    cam_fn = _jit.roi_camera_jit.dispatcher
    n = 200 if quick else 1000
    cam_fn(ep.P, ep.I, X, 0.0)

    def roi() -> None:
        for _ in range(n):
            cam_fn(ep.P, ep.I, X, 0.0)

    sec = _best(roi, 3)
    assert X[lay.X_FVIS:lay.X_FVIS + 5].sum() == 5
    out["roi_frame_us"] = 1e6 * sec / n
    img = np.zeros((b["camera"].height_px, b["camera"].width_px))
    m = 10 if quick else 30

    def full() -> None:
        for _ in range(m):
            _jit.render_frame_kernel(ep.P, X, img, True)
            detect_dots(np.clip(np.rint(img), 0, 255).astype(np.uint8), b["camera"],
                        b["task"].landmark)

    full()
    out["opencv_frame_us"] = 1e6 * _best(full, 2) / m
    print(f"  (g) camera frame: ROI render + detect {out['roi_frame_us']:.0f} us, full "
          f"image + OpenCV {out['opencv_frame_us']:.0f} us; rendered task / points task "
          f"{out['rendered_task_vs_points']:.1f}x", flush=True)
    return {"camera": out}


# --------------------------------------------------------------------------- (c)
def bench_solve_ivp(rows: list[dict[str, Any]], quick: bool) -> None:
    from scipy.integrate import solve_ivp

    pa = P.as_array()
    ctrl = PFLController(P)
    dur = 0.5 if quick else 2.0
    n = round(dur / 1e-3)

    def run() -> None:
        s = S_BAL.to_array()
        ctrl.reset()
        for k in range(n):
            t = k * 1e-3
            tau_l, tau_r, _ = ctrl(t, s, 0.5, 0.2)
            tl, tr = max(-100.0, min(100.0, tau_l)), max(-100.0, min(100.0, tau_r))

            def rhs(_t: float, y: np.ndarray, tl: float = tl, tr: float = tr) -> np.ndarray:
                out = np.empty(9)
                wip_deriv(pa, y, tl, tr, out)
                return out

            s = solve_ivp(rhs, (t, t + 1e-3), s, method="RK45", rtol=1e-8, atol=1e-10).y[:, -1]

    sec = _best(run, 1)
    _row(rows, "(c) scipy solve_ivp RK45 per 1 ms period + PFL (Python)", sec, n, group="c",
         task="balance", controller="PFL")


# --------------------------------------------------------------------------- (d), (e)
def wip_mjcf(p: WIPParams, timestep: float = 1e-3, integrator: str = "implicitfast") -> str:
    """The library's MJCF of the WIP (:func:`wipservo.plants.mujoco.wip_mjcf`)."""
    from wipservo.plants.mujoco import wip_mjcf as build

    return build(p, timestep=timestep, integrator=integrator)


def _mj_state(d: Any) -> tuple[float, float, float, float, float, float]:
    """(rho, rhodot, theta_l, dtheta_l, theta_r, dtheta_r) in the project's conventions."""
    w, x, y, z = d.qpos[3:7]
    rho = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    rhodot = d.qvel[4]                     # body-frame pitch rate of the free joint
    return (rho, rhodot, d.qpos[7] + rho, d.qvel[6] + rhodot, d.qpos[8] + rho,
            d.qvel[7] + rhodot)


def bench_mujoco(rows: list[dict[str, Any]], quick: bool) -> dict[str, Any]:
    try:
        import mujoco
    except ImportError:
        print("  (d) MuJoCo not installed: pip install wipservo[mujoco]")
        return {}
    m_rk4 = mujoco.MjModel.from_xml_string(wip_mjcf(P, integrator="RK4"))
    m = mujoco.MjModel.from_xml_string(wip_mjcf(P))
    d = mujoco.MjData(m)
    K = LQRController(P, reference="velocity").K
    n = 3000 if quick else 10000

    def reset() -> None:
        mujoco.mj_resetData(m, d)
        d.qpos[3:7] = (math.cos(0.025), 0.0, math.sin(0.025), 0.0)  # rho = 0.05

    def steps_only(model: Any = m) -> None:
        reset()
        for _ in range(n):
            mujoco.mj_step(model, d)

    def with_ctrl() -> None:
        reset()
        for _ in range(n):
            rho, rhod, thl, dthl, thr, dthr = _mj_state(d)
            tau_l, tau_r, _, _ = lqr_law(K, thr, dthr, thl, dthl, rho, rhod,
                                         thr, 0.0, thl, 0.0, 100.0)
            d.ctrl[0], d.ctrl[1] = tau_l, tau_r
            mujoco.mj_step(m, d)

    sec = _best(steps_only, 3)
    _row(rows, "(d) MuJoCo mj_step alone (implicitfast, contact)", sec, n, group="d")
    sec = _best(lambda: steps_only(m_rk4), 2)
    _row(rows, "(d) MuJoCo mj_step alone (RK4, contact)", sec, n, group="d")
    sec = _best(with_ctrl, 3)
    with_ctrl()
    rho_end = _mj_state(d)[0]
    _row(rows, "(d) MuJoCo mj_step + Python LQR law (balance)", sec, n, group="d",
         task="balance", controller="LQR", rho_end=rho_end)
    # the MuJoCo plant in the one tick (wipservo.plants.mujoco, interpreted loop)
    from wipservo.dynamics.state import WIPState
    from wipservo.plants.mujoco import MuJoCoPlant
    from wipservo.sim import SimConfig, simulate

    cfg = SimConfig(dt=1e-3, control_dt=1e-3, duration=n * 1e-3)
    for sub in (1, 2):
        sec = _best(lambda sub=sub: simulate(MuJoCoPlant(P, substeps=sub),
                                             LQRController(P), WIPState(rho=0.05),
                                             config=cfg, engine="auto"), 2)
        _row(rows, f"(d) MuJoCo plant in the one tick (RK4, {sub} substep"
             f"{'s' if sub > 1 else ''}) + LQR (balance)", sec, n, group="d",
             task="balance", controller="LQR")
    # side by side: the same loop and controller on the analytic plant, interpreted
    # (the compiled analytic loop is row (a) "compiled balance LQR")
    sec = _best(lambda: simulate(WIPPlant(P), LQRController(P), WIPState(rho=0.05),
                                 config=cfg, engine="python"), 2)
    _row(rows, "(d) analytic plant in the one tick, interpreted + LQR (balance)", sec, n,
         group="d", task="balance", controller="LQR")
    # (e) mujoco.rollout, open loop, all cores
    from mujoco import rollout

    nthread = os.cpu_count() or 1
    nbatch, nstep = (64, 1000) if quick else (256, 2000)
    reset()
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    st = np.empty(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, st, spec)
    init = np.tile(st, (nbatch, 1))
    ctrl = np.zeros((nbatch, nstep, m.nu))
    datas = [mujoco.MjData(m) for _ in range(nthread)]
    rollout.rollout(m, datas, init[:2], ctrl[:2, :10])
    sec = _best(lambda: rollout.rollout(m, datas, init, ctrl), 2)
    _row(rows, f"(e) mujoco.rollout {nbatch} robots, {nthread} threads (open loop)", sec,
         nbatch * nstep, group="e", threads=nthread)
    return {"mujoco_version": mujoco.__version__}


def bench_batch(rows: list[dict[str, Any]], quick: bool) -> None:
    rng = np.random.default_rng(0)
    nthread = os.cpu_count() or 1
    n = 256 if quick else 2000
    cfg = SimConfig(duration=10.0)
    for name, ctrl in (("PFL", PFLController(P)), ("LQR", LQRController(P))):
        ep = pack_episode(WIPPlant(P), ctrl, (0.5, 0.2), cfg)
        S0 = np.zeros((n, 9))
        S0[:, 3] = rng.uniform(-0.1, 0.1, n)
        best = min((run_batch_packed([ep] * n, S0, list(range(n))) for _ in range(3)),
                   key=lambda r: r.wall_s)
        _row(rows, f"(e) batch kernel balance {name}, {n} robots, {nthread} threads",
             best.wall_s, float(best.n_steps.sum()), group="e", task="balance",
             controller=name, threads=nthread, statuses=best.counts())
        one = run_batch_packed([ep] * n, S0, list(range(n)), parallel=False)
        _row(rows, f"(e) batch kernel balance {name}, {n} robots, 1 thread", one.wall_s,
             float(one.n_steps.sum()), group="e", task="balance", controller=name,
             threads=1)
    na = 16 if quick else 64
    plant, c, src = _annulus(PFLController(P))
    ep = pack_episode(plant, c, src, SimConfig(duration=150))
    S0 = np.tile(S_ANN.to_array(), (na, 1))
    S0[:, 2] += rng.uniform(-0.05, 0.05, na)
    r = min((run_batch_packed([ep] * na, S0, list(range(na))) for _ in range(2)),
            key=lambda r: r.wall_s)
    _row(rows, f"(e) batch kernel annulus task PFL, {na} robots, {nthread} threads",
         r.wall_s, float(r.n_steps.sum()), group="e", task="annulus", controller="PFL",
         threads=nthread, statuses=r.counts())


def bench_study(rows: list[dict[str, Any]], quick: bool) -> dict[str, Any]:
    """(f) The realistic annulus study of the one-loop issue, wall time on all cores."""
    from wipservo.experiments.study import run_study

    n = 100 if quick else 1000
    perturb = {"gyro_std": 0.01, "gyro_bias": 0.005, "motor_tau": 0.02, "pixel_std": 0.5,
               "latency_frames": 1, "mass_rel_std": 0.1}
    jobs = os.cpu_count() or 1
    t0 = time.perf_counter()
    st = run_study("annulus", "pfl", n, seed=0, perturbations=perturb, n_jobs=jobs,
                   engine="auto", progress=False, figure=False, n_worst=0)
    wall = time.perf_counter() - t0
    engines = sorted({r["engine"] for r in st.runs})
    steps = float(sum(round(float(r["t_end"]) / 1e-3) for r in st.runs
                      if r.get("t_end") is not None))
    _row(rows, f"(f) realistic annulus study, {n} runs, {jobs} jobs, run_study", wall,
         max(steps, 1.0), group="f", task="study", runs=n, jobs=jobs, wall_s=wall,
         engines=engines, success_rate=st.success_rate)
    print(f"  (f) {n} runs in {wall:.1f} s wall ({n / wall:.1f} runs/s), engines {engines}, "
          f"success {st.success_rate:.3f}", flush=True)
    return {"study_wall_s": wall, "study_runs": n}


# --------------------------------------------------------------------------- compile time
def compile_times() -> dict[str, Any]:
    """Kernel load/compile time in fresh processes: cold (empty cache), then warm."""
    code = ("import json, time; t0 = time.perf_counter(); "
            "from wipservo.sim.compiled import warmup; w = warmup(); "
            "w['total'] = time.perf_counter() - t0; print(json.dumps(w))")
    out: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        for label in ("cold", "warm"):
            res = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                                 text=True, check=True)
            out[label] = json.loads(res.stdout.strip().splitlines()[-1])
            print(f"  compile {label}: {out[label]['total']:.2f} s "
                  f"({', '.join(f'{k} {v:.2f}' for k, v in out[label].items())})", flush=True)
    return out


#: A jitted user balance controller's first use, in a process whose loop is cached.
_USER_HOOK = """
import json, time
import numba
from wipservo import WIPParams
from wipservo._atomic import write_json
from wipservo.sim import SimConfig, WIPPlant, WIPState
from wipservo.sim.compiled import run_compiled
p = WIPParams()
@numba.njit
def ctrl(t, m, v_d, omega_d):
    u = -60.0 * m[3] - 8.0 * m[6]
    return u, u
t0 = time.perf_counter()
run_compiled(WIPPlant(p), ctrl, (0.0, 0.0), SimConfig(duration=0.05), WIPState(rho=0.01))
print(json.dumps({"user_controller_first_use_s": time.perf_counter() - t0}))
"""


def first_result_times(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Time to first result (issue 20): a fresh install's first ``wipservo run --scenario
    annulus`` (empty kernel cache, a new process: import, compile, the 68 s task), the
    same run warm, and a jitted user controller's first use once the loop is cached."""
    from wipservo.sim import _jit

    exe = [sys.executable, "-c", "from wipservo.cli.main import main; main()"]
    out: dict[str, Any] = {"kernels": sorted(_jit.KERNELS)}
    wait = ("from wipservo.sim.tiering import wait_for_background_compile as w; "
            "import sys; sys.exit(0 if w(900.0) else 1)")
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, NUMBA_CACHE_DIR=os.path.join(tmp, "cache"))
        for label in ("cold", "warm"):
            t0 = time.perf_counter()
            subprocess.run([*exe, "run", "--scenario", "annulus", "--out",
                            os.path.join(tmp, label)], env=env, capture_output=True,
                           text=True, check=False)
            out[f"run_annulus_{label}_s"] = time.perf_counter() - t0
            if label == "cold":
                # the cold run took the interpreted tick and started the compile in the
                # background; the warm run is the one after it has finished
                subprocess.run([sys.executable, "-c", wait], env=env, check=True)
                out["background_compile_done_after_s"] = time.perf_counter() - t0
        res = subprocess.run([sys.executable, "-c", _USER_HOOK], env=env,
                             capture_output=True, text=True, check=True)
        out.update(json.loads(res.stdout.strip().splitlines()[-1]))
    for key in ("run_annulus_cold_s", "background_compile_done_after_s",
                "run_annulus_warm_s", "user_controller_first_use_s"):
        rows.append({"name": f"(h) time to first result: {key[:-2]}", "seconds": out[key],
                     "group": "h", "ns_per_step": math.nan, "steps_per_s": math.nan})
        print(f"  (h) {key}: {out[key]:.1f} s", flush=True)
    print(f"  (h) kernels of the closed loop: {len(out['kernels'])} ({', '.join(out['kernels'])})")
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="shorter runs (smoke test)")
    ap.add_argument("--json", default="benchmarks/results.json", help="output file")
    ap.add_argument("--no-compile-time", action="store_true")
    ap.add_argument("--only", choices=("camera", "first-result", "loop"),
                    help="run one group only (camera: (g); first-result: (h), the compile "
                    "and first-run times; loop: (a), the compiled loop's ns/step)")
    args = ap.parse_args(argv)
    if args.only == "first-result":
        rows_h: list[dict[str, Any]] = []
        fr = first_result_times(rows_h)
        print(json.dumps(fr, indent=2))
        if os.path.exists(args.json):  # refresh the (h) rows of the saved results
            with open(args.json) as fh:
                saved = json.load(fh)
            saved["info"]["first_result"] = fr
            saved["rows"] = [r for r in saved["rows"] if r.get("group") != "h"] + rows_h
            write_json(args.json, saved, default=str)
        return 0
    if args.only == "loop":
        warmup()
        rows_a: list[dict[str, Any]] = []
        bench_compiled_and_python(rows_a, args.quick, python_rows=False)
        return 0
    if args.only == "camera":
        warmup()
        rows0: list[dict[str, Any]] = []
        extra = bench_camera(rows0, args.quick)
        print(json.dumps(extra, indent=2))
        return 0
    info: dict[str, Any] = {
        "python": platform.python_version(), "machine": platform.machine(),
        "cpu_count": os.cpu_count(), "numpy": np.__version__,
        "load_average_start": os.getloadavg() if hasattr(os, "getloadavg") else None,
    }
    import numba

    info["numba"] = numba.__version__
    rows: list[dict[str, Any]] = []
    if not args.no_compile_time:
        info["compile_s"] = compile_times()
        info["first_result"] = first_result_times(rows)
    warmup()
    print("per-step timings (best of several runs):")
    bench_compiled_and_python(rows, args.quick)
    # (j) beside (a), before any parallel kernel has started its thread pool
    from tick_profile import profile

    print("where the loop's time goes (j):")
    rows.extend(profile())
    bench_solve_ivp(rows, args.quick)
    info.update(bench_mujoco(rows, args.quick))
    bench_batch(rows, args.quick)
    info.update(bench_study(rows, args.quick))
    info.update(bench_camera(rows, args.quick))
    from envs_bench import bench_envs

    info.update(bench_envs(rows, args.quick, _row))
    info["load_average_end"] = os.getloadavg() if hasattr(os, "getloadavg") else None
    by = {r["name"]: r for r in rows}
    ref = next((r for n, r in by.items() if n.startswith("(d) MuJoCo mj_step + Python")), None)
    if ref:
        for r in rows:
            r["speedup_vs_mujoco_python_ctrl"] = ref["ns_per_step"] / r["ns_per_step"]
    rollout_row = next((r for n, r in by.items() if n.startswith("(e) mujoco.rollout")), None)
    if rollout_row:
        for r in rows:
            if r["group"] == "e":
                r["throughput_vs_mujoco_rollout"] = r["steps_per_s"] / rollout_row["steps_per_s"]
    write_json(args.json, {"info": info, "rows": rows}, default=str)
    print(f"wrote {args.json}")
    print(markdown_table(rows))
    return 0


def markdown_table(rows: list[dict[str, Any]]) -> str:
    """The Performance table of the README."""
    lines = ["| run | ns / step | steps / s | vs MuJoCo + Python ctrl | vs mujoco.rollout |",
             "|---|---:|---:|---:|---:|"]
    for r in rows:
        sp = r.get("speedup_vs_mujoco_python_ctrl")
        th = r.get("throughput_vs_mujoco_rollout")
        if "seconds" in r:  # a time-to-first-result row
            lines.append(f"| {r['name']} | {r['seconds']:.1f} s (wall) | | | |")
            continue
        lines.append(f"| {r['name']} | {r['ns_per_step']:.1f} | {r['steps_per_s']:.3g} | "
                     f"{'' if sp is None else f'{sp:.2f}x'} | "
                     f"{'' if th is None else f'{th:.2f}x'} |")
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(main())
