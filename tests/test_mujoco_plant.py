"""The MuJoCo plant (wipservo.plants.mujoco): its MJCF against WIPParams, its agreement
with the analytic model where both should agree, and honest ends where they do not."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from click.testing import CliRunner

import wipservo.plants.mujoco  # noqa: E402, F401  (sets $MUJOCO_GL before MuJoCo loads)

mujoco = pytest.importorskip("mujoco")

from wipservo import WIPParams  # noqa: E402
from wipservo.cli.main import cli  # noqa: E402
from wipservo.dynamics.state import WIPState  # noqa: E402
from wipservo.experiments.balance import make_controller  # noqa: E402
from wipservo.plants.mujoco import (  # noqa: E402
    GroundSpec,
    LateralPush,
    MuJoCoPlant,
    wheel_inertia_diameter,
)
from wipservo.sim import SimConfig, WIPPlant, simulate  # noqa: E402
from wipservo.sim.pack import NotCompilableError  # noqa: E402

P = WIPParams.pathak()  # not the default set: nothing may be hard-coded in the MJCF
CFG = SimConfig(dt=1e-3, control_dt=1e-3, duration=10.0, fall_limit=0.6)


def test_mjcf_mass_com_and_inertia_equal_wipparams():
    pl = MuJoCoPlant(P)
    m = pl.model
    bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "body")
    assert m.body_mass[bid] == pytest.approx(P.body_mass, rel=1e-12)
    np.testing.assert_allclose(m.body_ipos[bid], [0.0, 0.0, P.com_height], atol=1e-12)
    np.testing.assert_allclose(m.body_inertia[bid],
                               [P.inertia_roll, P.inertia_pitch, P.inertia_yaw], rtol=1e-12)
    np.testing.assert_allclose(np.abs(m.body_quat[bid]), [1, 0, 0, 0], atol=1e-12)
    for side, y in (("wheel_l", P.track_width / 2), ("wheel_r", -P.track_width / 2)):
        wid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, side)
        assert m.body_mass[wid] == pytest.approx(P.wheel_mass, rel=1e-12)
        np.testing.assert_allclose(m.body_pos[wid], [0.0, y, 0.0], atol=1e-12)
        # a rigid wheel needs 2 K_w >= J_w: pathak's K_w = 0.0781 < J_w / 2 = 0.07815
        kw = max(P.wheel_inertia_diameter, P.wheel_inertia_axle / 2)
        assert kw == wheel_inertia_diameter(P) == P.wheel_inertia_axle / 2
        np.testing.assert_allclose(m.body_inertia[wid], [kw, P.wheel_inertia_axle, kw],
                                   rtol=1e-12)
        gid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, side)
        assert m.geom_size[gid][0] == pytest.approx(P.wheel_radius, rel=1e-12)
    assert mujoco.mj_getTotalmass(m) == pytest.approx(P.body_mass + 2 * P.wheel_mass)
    np.testing.assert_allclose(m.opt.gravity, [0.0, 0.0, -P.gravity])
    np.testing.assert_allclose(m.actuator_ctrlrange, [[-P.torque_limit, P.torque_limit]] * 2)


@pytest.mark.parametrize("kind", ["lqr", "pfl"])
def test_no_slip_balance_agrees_with_the_analytic_plant(kind):
    """Balance from rho0 = 0.1 rad, 10 s, friction 1, flat ground; MuJoCo RK4 at 0.5 ms
    (2 substeps of the 1 ms plant step), contact time constant 2 ms. Measured: max |delta
    rho| = 2.4e-7 rad (LQR), 3.7e-7 rad (PFL); bounded here at 1e-4 rad (the issue asks
    for <= 1e-3)."""
    p = WIPParams.segway_rmp200()
    a = simulate(WIPPlant(p), make_controller(kind, p, {}), WIPState(rho=0.1), config=CFG,
                 engine="python")
    plant = MuJoCoPlant(p)
    b = simulate(plant, make_controller(kind, p, {}), WIPState(rho=0.1), config=CFG,
                 engine="auto")
    assert a.status == b.status == "completed"
    assert len(a.t) == len(b.t)
    assert np.max(np.abs(a["rho"] - b["rho"])) <= 1e-4
    assert np.max(np.abs(a["x"] - b["x"])) <= 1e-4
    assert not plant.slipped and plant.max_roll < 1e-9


def test_turning_agrees_with_a_thin_wheel_and_not_with_a_wide_one():
    """v_d = 0.5 m/s, omega_d = 1 rad/s for 4 s: the point-contact model's yaw is
    matched by a thin wheel; a 4 cm wide cylinder scrubs (its two rim contacts)."""
    p = WIPParams.segway_rmp200()
    cfg = CFG.replace(duration=4.0)
    ref = (0.5, 1.0)
    a = simulate(WIPPlant(p), make_controller("lqr", p, {}), WIPState(), ref, cfg,
                 engine="python")
    thin = simulate(MuJoCoPlant(p), make_controller("lqr", p, {}), WIPState(), ref, cfg)
    wide = simulate(MuJoCoPlant(p, wheel_width=0.04), make_controller("lqr", p, {}),
                    WIPState(), ref, cfg)
    assert np.max(np.abs(a["psi"] - thin["psi"])) < 0.01
    assert np.max(np.abs(a["psi"] - wide["psi"])) > 0.1


def test_low_friction_ends_honestly():
    """Friction 0.05 cannot carry the balance torques from rho0 = 0.1: the wheels spin
    (slip flag) and the run ends as ``fell`` or ``completed`` with finite records."""
    p = WIPParams.segway_rmp200()
    plant = MuJoCoPlant(p, ground=GroundSpec(friction=0.05))
    res = simulate(plant, make_controller("lqr", p, {}), WIPState(rho=0.1),
                   config=CFG.replace(duration=3.0))
    assert res.status in ("fell", "completed")
    assert res.status == "fell" or plant.slipped
    assert plant.slipped and plant.max_slip > 0.05
    assert np.all(np.isfinite(res.states))


@pytest.mark.parametrize("force, status", [(600.0, "completed"), (2500.0, "fell")])
def test_lateral_push_rolls_the_body_and_a_sideways_fall_is_fell(force, status):
    """A 0.1 s push across the heading at the CoM: 600 N rolls the body (0.016 rad) and
    it rights itself; 2500 N tips it over, which ends the run as ``fell``."""
    p = WIPParams.segway_rmp200()
    plant = MuJoCoPlant(p, lateral_pushes=[LateralPush(t=0.5, force=force, duration=0.1)])
    res = simulate(plant, make_controller("lqr", p, {}), WIPState(),
                   config=CFG.replace(duration=2.0))
    assert res.status == status
    assert plant.max_roll > 1e-3
    assert plant.tipped == (status == "fell")
    assert np.all(np.isfinite(res.states))
    R_cw, centre = plant.camera_pose(0.45)
    np.testing.assert_allclose(R_cw @ R_cw.T, np.eye(3), atol=1e-9)


@pytest.mark.parametrize("seed", [0, 3])
def test_a_run_on_bumps_starts_on_the_height_field_not_in_it(seed):
    """On a bump field each wheel starts just touching the ground (contact normals up,
    penetration within the soft contact's microns), never buried in the height field's
    prisms (a buried start jammed the wheels and every constant-velocity run over bumps
    of 1 cm and more "fell"); the turn over 2 cm bumps then rides them for 4 s."""
    p = WIPParams.segway_rmp200()
    plant = MuJoCoPlant(p, ground=GroundSpec(bump_height=0.02, bump_seed=seed))
    s = np.array([0.3, -0.2, 0.4, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    plant._init_from(s)
    d = plant.data
    assert d.ncon >= 1  # a wheel may float microns above (bilinear vs MuJoCo's triangles)
    for i in range(d.ncon):
        c = d.contact[i]
        assert c.frame[2] > 0.9 and -1e-4 < c.dist <= 0.0, (c.frame[:3], c.dist)
    plant = MuJoCoPlant(p, ground=GroundSpec(bump_height=0.02, bump_seed=seed))
    res = simulate(plant, make_controller("lqr", p, {}), WIPState(), (0.5, 1.0),
                   CFG.replace(duration=4.0))
    assert res.status == "completed"
    assert np.max(np.abs(res["v"][-500:] - 0.5)) < 0.1
    assert plant.max_roll < 0.05


def test_compiled_engine_names_the_plant():
    p = WIPParams.segway_rmp200()
    with pytest.raises(NotCompilableError, match="MuJoCoPlant"):
        simulate(MuJoCoPlant(p), make_controller("lqr", p, {}), WIPState(rho=0.1),
                 config=CFG.replace(duration=0.1), engine="compiled")


def test_cli_run_balance_on_mujoco():
    r = CliRunner().invoke(cli, ["run", "--scenario", "balance", "--plant", "lqr",
                                 "--set", "plant.model=mujoco", "--set", "options.duration=2",
                                 "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.output)
    assert d["results"]["lqr"]["physics"]["model"] == "mujoco"
    assert d["results"]["lqr"]["status"] == "completed"


@pytest.mark.parametrize("args, needle", [
    (["--set", "plant.model=bullet"], "plant.model = 'bullet'"),
    (["--set", "plant.bump_height=0.1"], "plant.bump_height = 0.1"),
    (["--set", "plant.model=mujoco", "--set", "plant.friction=-1"], "plant.friction = -1"),
])
def test_cli_bad_plant_values_exit_2(args, needle):
    r = CliRunner().invoke(cli, ["run", "--scenario", "balance", "--plant", "lqr",
                                 "--set", "options.duration=0.5", *args])
    assert r.exit_code == 2, r.output
    assert needle in r.output
    assert len(r.output.strip().splitlines()) == 1


def test_scenario_file_plant_table(tmp_path):
    from wipservo.experiments.scenarios import load_scenario

    f = tmp_path / "s.toml"
    f.write_text('scenario = "balance"\n[plant]\nmodel = "mujoco"\ncontroller = "pfl"\n'
                 'friction = 0.8\n[options]\nduration = 0.5\n')
    spec = load_scenario(f)
    assert spec.plant == "pfl" and spec.tables["plant"]["model"] == "mujoco"
    r = CliRunner().invoke(cli, ["run", str(f), "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.output)
    assert d["results"]["pfl"]["physics"]["friction"] == 0.8


@pytest.mark.slow
def test_annulus_completion_time_agrees():
    """The annulus task (LQR) completes on MuJoCo within 1 s of the analytic plant.
    Measured: 60.38 s against 60.42 s (PFL: 56.24 s against 56.44 s)."""
    from wipservo.experiments.annulus import run_annulus

    a = run_annulus("lqr")
    b = run_annulus("lqr", physics={"model": "mujoco"})
    assert a.status == b.status == "done"
    ta, tb = a.meta["metrics"]["completion_time"], b.meta["metrics"]["completion_time"]
    assert math.isfinite(tb) and abs(ta - tb) <= 1.0


def _gl_or_skip() -> None:
    from wipservo.plants.mujoco import GLUnavailableError, gl_backend

    try:
        gl_backend()
    except GLUnavailableError as exc:
        pytest.skip(f"no offscreen GL backend (EGL or OSMesa) on this machine: {exc}")


@pytest.mark.parametrize("roll", [0.0, 0.05])
def test_rendered_landmark_dots_sit_at_the_pinhole_projection(roll):
    """MuJoCo's offscreen image of the landmark plate: each dot's centroid lies within
    1 px of the pinhole projection of its centre from the camera's full 3-D pose (pitch
    0.06 rad, yaw 0.05 rad, and a roll), principal point at the image centre, pixel
    centres at (u + 0.5, v + 0.5)."""
    _gl_or_skip()
    from scipy import ndimage

    from wipservo.params import CameraParams, LandmarkParams
    from wipservo.plants.mujoco import GLUnavailableError, _quat_yaw_pitch_roll, render_gray
    from wipservo.vision.landmark import landmark_dots

    p = WIPParams.segway_rmp200()
    cam = CameraParams(mount_height=0.45, width_px=800, height_px=600)
    lm = LandmarkParams(position_xy=(2.5, 0.3), facing=math.pi + 0.2, size=0.3)
    plant = MuJoCoPlant(p, landmark=lm, camera=cam)
    s = np.array([0.0, 0.0, 0.05, 0.06, 0.0, 0.0, 0.0, 0.0, 0.0])
    plant._init_from(s)
    plant.data.qpos[3:7] = _quat_yaw_pitch_roll(0.05, 0.06, roll)
    plant._write_state(s)
    assert plant.roll == pytest.approx(roll, abs=1e-12)
    try:
        img = render_gray(plant, cam)
    except GLUnavailableError as exc:
        pytest.skip(f"offscreen GL did not start: {exc}")
    assert img.shape == (600, 800)
    lab, n = ndimage.label(img < 0.3)
    assert n == 5
    blobs = np.array(ndimage.center_of_mass(np.ones_like(img), lab, range(1, n + 1)))
    R_cw, centre = plant.camera_pose(cam.mount_height)
    dots = landmark_dots((*lm.position_xy, lm.resolved_height(cam, p)), lm.facing, lm.size)
    pc = (dots - centre) @ R_cw.T
    u = cam.focal_px * pc[:, 0] / pc[:, 2] + cam.cx - 0.5
    v = cam.focal_px * pc[:, 1] / pc[:, 2] + cam.cy - 0.5
    for ui, vi in zip(u, v, strict=True):
        d = np.hypot(blobs[:, 1] - ui, blobs[:, 0] - vi)
        assert d.min() <= 1.0, (ui, vi, blobs)


def test_sweep_over_plant_friction_records_the_mujoco_diagnostics(tmp_path):
    """``wipservo sweep`` with ``--set plant.model=mujoco`` and a ``plant.friction`` axis:
    each row (store, runs.csv, DataFrame) carries max slip, the slip flag, max |roll| and
    tipped; friction 0.02 spins the wheels (slip flag) and ends ``fell``. An analytic
    sweep's rows have no such columns."""
    import csv
    import sqlite3

    out = tmp_path / "mj"
    r = CliRunner().invoke(cli, ["sweep", "balance", "--plant", "lqr", "--grid",
                                 "plant.friction=0.02:1:2", "--set", "plant.model=mujoco",
                                 "--set", "options.duration=1.5", "--out", str(out),
                                 "--no-progress"])
    assert r.exit_code == 0, r.output
    header, *lines = (out / "runs.csv").read_text().splitlines()
    cols = header.split(",")
    for k in ("max_slip_m_s", "slipped", "max_abs_roll_rad", "tipped", "lifted",
              "lift_time_s", "lift_wheel", "max_lift_m"):
        assert k in cols
    rows = list(csv.DictReader([header, *lines]))
    low, high = sorted(rows, key=lambda row: float(row["plant.friction"]))
    assert low["status"] == "fell" and low["slipped"] == "True"
    assert float(low["max_slip_m_s"]) > 0.05
    assert high["status"] == "completed" and high["slipped"] == "False"
    assert high["tipped"] == "False" and float(high["max_abs_roll_rad"]) < 1e-6
    assert high["lifted"] == "False" and high["lift_wheel"] == "" and high["lift_time_s"] == ""
    con = sqlite3.connect(str(out / "runs.sqlite"))
    stored = [json.loads(x[0]) for x in con.execute("SELECT row_json FROM runs")]
    con.close()
    assert all("max_slip_m_s" in row and "tipped" in row for row in stored)
    pts = json.loads((out / "sweep.json").read_text())["points"]
    assert [p["tipped"] for p in pts] == [0, 0]
    assert pts[1]["lifted"] == 0

    out2 = tmp_path / "an"
    r = CliRunner().invoke(cli, ["sweep", "balance", "--plant", "lqr", "--grid",
                                 "options.rho0=0.05:0.1:2", "--set", "options.duration=0.5",
                                 "--engine", "python",
                                 "--out", str(out2), "--no-progress"])
    assert r.exit_code == 0, r.output
    header2 = (out2 / "runs.csv").read_text().splitlines()[0].split(",")
    assert not {"max_slip_m_s", "slipped", "max_abs_roll_rad", "tipped"} & set(header2)


def test_mujoco_camera_images_drive_the_annulus_servo():
    """``camera.image.model = "mujoco"``: each frame is MuJoCo's image of its plant at the
    full 3-D pose, detected by OpenCV. A 1.5 s annulus run (interpreted) with the plate
    facing the start: every frame has all 5 dots, within 1.5 px of the point model's
    projection at the recorded state (measured: 0.14 px at most over 3 s; about 64 ms a
    frame at 800 x 600 on 2 cores, EGL: for single runs and figures, not studies)."""
    _gl_or_skip()
    from wipservo.experiments.annulus import AnnulusTask, run_annulus
    from wipservo.params import CameraParams, ImageParams
    from wipservo.vision.camera import project_points
    from wipservo.vision.landmark import landmark_points

    p = WIPParams.segway_rmp200()
    cam = CameraParams.for_robot(p)
    t0 = AnnulusTask()
    lm = t0.landmark.replace(facing=t0.theta0)  # the start in front of the plate
    task = t0.replace(duration=1.5, landmark=lm, image=ImageParams(model="mujoco"))
    res = run_annulus("pfl", task=task, physics={"model": "mujoco"}, engine="python")
    fr = res.frames
    assert len(fr["t"]) >= 70
    assert np.all(fr["n_visible"] == 5)
    idx = np.searchsorted(res.t, fr["t"] - 1e-9)
    proj = project_points(landmark_points(lm, cam, p), res.states[idx], cam, p)
    for i in range(5):
        assert np.max(np.abs(fr[f"h{i}"] - proj.h[:, i])) < 1.5
        assert np.max(np.abs(fr[f"n{i}"] - proj.n[:, i])) < 1.5


def test_mujoco_camera_needs_the_mujoco_plant():
    r = CliRunner().invoke(cli, ["run", "--scenario", "annulus", "--set",
                                 "camera.image.model=mujoco", "--set", "task.duration=0.1"])
    assert r.exit_code == 2, r.output
    assert "plant.model = 'mujoco'" in r.output and len(r.output.strip().splitlines()) == 1
