"""Runs as MCAP of ROS 2 messages: read back with the MCAP reader and checked against the
run's record, with independent references (scipy rotations, finite differences)."""

from __future__ import annotations

import json
import logging
import math
from collections import defaultdict

import numpy as np
import pytest
from click.testing import CliRunner

pytest.importorskip("mcap_ros2.reader")
from mcap.reader import make_reader  # noqa: E402
from mcap_ros2.decoder import DecoderFactory  # noqa: E402
from mcap_ros2.reader import read_ros2_messages  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

from wipservo.cli.main import cli  # noqa: E402
from wipservo.control.servo import MODE_NAMES  # noqa: E402
from wipservo.ros import msgs  # noqa: E402
from wipservo.ros.frames import EPOCH_NS  # noqa: E402
from wipservo.ros.mcap_io import write_mcap  # noqa: E402
from wipservo.sim.result import SimResult  # noqa: E402

FAST_KIN = ["--set", "sim.dt=0.02", "--set", "sim.control_dt=0.02",
            "--set", "task.duration=20"]


def invoke(*args: str):
    return CliRunner().invoke(cli, list(args), catch_exceptions=False)


def read(path) -> dict[str, list]:
    """topic -> [(log_time, schema name, decoded message)] in log-time order."""
    out: dict[str, list] = defaultdict(list)
    for m in read_ros2_messages(str(path)):
        out[m.channel.topic].append((m.log_time_ns, m.schema.name, m.ros_msg))
    return out


def stamp(h) -> int:
    return h.stamp.sec * 10**9 + h.stamp.nanosec


@pytest.fixture(scope="module")
def annulus(tmp_path_factory):
    d = tmp_path_factory.mktemp("annulus")
    res = invoke("run", "--scenario", "annulus", "--plant", "kinematic", "--out", str(d),
                 "--mcap", str(d / "run.mcap"), *FAST_KIN)
    assert res.exit_code in (0, 1), res.output
    return SimResult.load(d / "annulus_kinematic.npz"), d / "run.mcap", d


@pytest.fixture(scope="module")
def balance(tmp_path_factory):
    from wipservo.experiments.balance import simulate_scenario

    # pitching, driving and turning at once: yaw-pitch order and body rates matter
    res = simulate_scenario("constant_velocity", "lqr", duration=1.5, rho0=0.1)["lqr"]
    path = tmp_path_factory.mktemp("balance") / "balance.mcap"
    counts = write_mcap(res, path)
    return res, path, counts


def _check_times(topics, t):
    """Every record topic: one message per record, log time = stamp = EPOCH + t."""
    want = EPOCH_NS + np.rint(np.asarray(t) * 1e9).astype(np.int64)
    assert np.all(np.diff(want) > 0)
    for topic in ("/tf", "/imu", "/joint_states", "/odom", "/cmd_vel"):
        log = np.array([m[0] for m in topics[topic]])
        assert len(log) == len(t), topic
        assert np.array_equal(log, want), topic
        assert np.all(np.abs((log - EPOCH_NS) * 1e-9 - t) <= 1e-9), topic
    for topic in ("/imu", "/joint_states", "/odom"):
        assert [stamp(m[2].header) for m in topics[topic]] == want.tolist(), topic
    for tf in (m[2] for m in topics["/tf"]):
        assert {stamp(x.header) for x in tf.transforms} == {stamp(tf.transforms[0].header)}


def _check_pose(topics, res):
    s = res.states
    R = res.meta["robot"]["wheel_radius"]
    # odom -> base_footprint -> base_link, composed with scipy; the reference orientation
    # is the intrinsic z-y Euler rotation (yaw psi, then pitch rho about the body's y)
    ref = Rotation.from_euler("ZY", s[:, [2, 3]])
    pos, rot = [], []
    for tf in (m[2] for m in topics["/tf"]):
        a, b = tf.transforms
        assert (a.header.frame_id, a.child_frame_id) == ("odom", "base_footprint")
        assert (b.header.frame_id, b.child_frame_id) == ("base_footprint", "base_link")
        ra = Rotation.from_quat([getattr(a.transform.rotation, k) for k in "xyzw"])
        rb = Rotation.from_quat([getattr(b.transform.rotation, k) for k in "xyzw"])
        ta = np.array([getattr(a.transform.translation, k) for k in "xyz"])
        tb = np.array([getattr(b.transform.translation, k) for k in "xyz"])
        pos.append(ta + ra.apply(tb))
        rot.append((ra * rb).as_quat())
    pos, rot = np.array(pos), Rotation.from_quat(np.array(rot))
    np.testing.assert_array_equal(pos[:, :2], s[:, :2])
    np.testing.assert_allclose(pos[:, 2], R, rtol=0, atol=1e-15)
    assert np.max((rot.inv() * ref).magnitude()) < 1e-12
    imu = Rotation.from_quat([[getattr(m[2].orientation, k) for k in "xyzw"]
                              for m in topics["/imu"]])
    assert np.max((imu.inv() * ref).magnitude()) < 1e-12
    # the yaw and the pitch read back with atan2 of the quaternions
    yaw = np.array([2 * math.atan2(tf.transforms[0].transform.rotation.z,
                                   tf.transforms[0].transform.rotation.w)
                    for tf in (m[2] for m in topics["/tf"])])
    pitch = np.array([2 * math.atan2(tf.transforms[1].transform.rotation.y,
                                     tf.transforms[1].transform.rotation.w)
                      for tf in (m[2] for m in topics["/tf"])])
    np.testing.assert_allclose(np.angle(np.exp(1j * (yaw - s[:, 2]))), 0.0, atol=1e-12)
    np.testing.assert_allclose(pitch, s[:, 3], rtol=0, atol=1e-12)
    odom = [m[2] for m in topics["/odom"]]
    np.testing.assert_array_equal([o.pose.pose.position.x for o in odom], s[:, 0])
    np.testing.assert_array_equal([o.twist.twist.linear.x for o in odom], s[:, 4])
    np.testing.assert_array_equal([o.twist.twist.angular.z for o in odom], s[:, 5])
    return imu


def _check_wheels_and_commands(topics, res):
    s = res.states
    js = [m[2] for m in topics["/joint_states"]]
    assert all(j.name == ["left_wheel_joint", "right_wheel_joint"] for j in js)
    pos = np.array([j.position for j in js])
    np.testing.assert_array_equal(pos, s[:, 7:9])
    # the rates against the wheel angles' differences (independent of v, omega): the
    # unicycle holds each step's (v, omega), which its next record shows, so the backward
    # difference is its rate; the WIP's smooth rates average over the step (trapezoid)
    vel = np.array([j.velocity for j in js])
    bd = np.diff(pos, axis=0) / np.diff(res.t)[:, None]
    if tuple(res.input_names) == ("v", "omega"):
        np.testing.assert_allclose(vel[1:], bd, rtol=1e-9, atol=1e-9)
    else:
        scale = max(1.0, float(np.max(np.abs(vel))))
        assert np.max(np.abs(0.5 * (vel[1:] + vel[:-1]) - bd)) < 1e-3 * scale
    cmd = [m[2] for m in topics["/cmd_vel"]]
    np.testing.assert_array_equal([c.linear.x for c in cmd], res.ref[:, 0])
    np.testing.assert_array_equal([c.angular.z for c in cmd], res.ref[:, 1])
    return js


def test_msgdefs_join_every_dependency_once():
    text = msgs.msgdef("nav_msgs/Odometry")
    parts = text.split("=" * 80 + "\n")
    names = [p.splitlines()[0] for p in parts[1:]]
    assert names[0] == "MSG: std_msgs/Header"
    assert len(names) == len(set(names))
    assert set(names) == {f"MSG: {n}" for n in (
        "std_msgs/Header", "builtin_interfaces/Time", "geometry_msgs/PoseWithCovariance",
        "geometry_msgs/Pose", "geometry_msgs/Point", "geometry_msgs/Quaternion",
        "geometry_msgs/TwistWithCovariance", "geometry_msgs/Twist", "geometry_msgs/Vector3")}
    with pytest.raises(KeyError, match="no message definition"):
        msgs.msgdef("nav_msgs/Path")


def test_annulus_run_mcap_topics_counts_times_values(annulus):
    res, path, _ = annulus
    topics = read(path)
    nf = len(res.frames["t"])
    assert nf > 100 and len(res.t) > 100
    assert set(topics) == {"/tf", "/tf_static", "/markers", "/imu", "/imu/measured",
                           "/joint_states", "/odom/measured",
                           "/odom", "/cmd_vel", "/servo/mode", "/camera/detections",
                           "/camera/camera_info", "/camera/annotations"}
    assert topics["/cmd_vel"][0][1] == "geometry_msgs/msg/Twist"
    _check_times(topics, res.t)
    _check_pose(topics, res)
    js = _check_wheels_and_commands(topics, res)
    assert all(j.effort == [] for j in js)  # the unicycle's input is (v, omega)
    for topic in ("/servo/mode", "/camera/detections", "/camera/annotations"):
        log = np.array([m[0] for m in topics[topic]])
        assert np.array_equal(log, EPOCH_NS + np.rint(res.frames["t"] * 1e9).astype(int))
    modes = [m[2].data for m in topics["/servo/mode"]]
    assert modes == [MODE_NAMES[int(k)] for k in res.frames["mode"]]
    assert {"ROT", "SPIRAL"} <= set(modes)
    det = np.array([m[2].data for m in topics["/camera/detections"]]).reshape(nf, 5, 5)
    dims = topics["/camera/detections"][0][2].layout.dim
    assert [(d.label, d.size, d.stride) for d in dims] == [("dot", 5, 25), ("field", 5, 5)]
    for i in range(5):
        np.testing.assert_array_equal(det[:, i, 0], res.frames[f"h{i}"])
        np.testing.assert_array_equal(det[:, i, 3], res.frames[f"nc{i}"])
    # the measured pitch the controllers read, at the record rate
    meas = [m[2] for m in topics["/imu/measured"]]
    np.testing.assert_allclose([2 * math.atan2(q.orientation.y, q.orientation.w)
                                for q in meas], res["rho_meas"], atol=1e-15)
    # the camera: optical axis along the body's x, image x to the right (-y), 3/4 up
    (static,) = [m[2] for m in topics["/tf_static"]]
    (cam,) = static.transforms
    rc = Rotation.from_quat([getattr(cam.transform.rotation, k) for k in "xyzw"])
    np.testing.assert_allclose(rc.apply([[0, 0, 1], [1, 0, 0], [0, 1, 0]]),
                               [[1, 0, 0], [0, -1, 0], [0, 0, -1]], atol=1e-15)
    assert cam.transform.translation.z == res.meta["camera"]["mount_height"]
    # annotations: the visible dots at principal point + (h, n) (no distortion here)
    info = topics["/camera/camera_info"][0][2]
    j = int(np.argmax(np.sum(np.isfinite(det[:, :, 0]), axis=1)))
    circles = topics["/camera/annotations"][j][2].circles
    got = sorted((c.position.x, c.position.y) for c in circles)
    want = sorted((info.k[2] + h, info.k[5] + n) for h, n in det[j, :, :2]
                  if np.isfinite(h) and np.isfinite(n))
    assert got == want and len(got) == 5


def test_balance_run_mcap(balance):
    res, path, counts = balance
    topics = read(path)
    assert set(topics) == {"/tf", "/markers", "/imu", "/joint_states", "/odom", "/cmd_vel",
                           "/wheel_torque_cmd", "/imu/measured", "/odom/measured"}
    assert counts == {k: len(v) for k, v in topics.items()}
    _check_times(topics, res.t)
    imu = _check_pose(topics, res)
    js = _check_wheels_and_commands(topics, res)
    np.testing.assert_array_equal([j.effort for j in js], res.u)
    tq = [m[2].data for m in topics["/wheel_torque_cmd"]]
    np.testing.assert_array_equal(tq, res.u_cmd)
    # the body pitches and turns: the rotation order and the rates below mean something
    assert np.ptp(res["rho"]) > 0.05 and np.ptp(res["psi"]) > 0.5
    # gyro: body rates against the orientation's finite differences
    # omega_b = log(R_k^T R_{k+1}) / dt at the midpoint
    gyro = np.array([[m[2].angular_velocity.x, m[2].angular_velocity.y,
                      m[2].angular_velocity.z] for m in topics["/imu"]])
    fd = (imu[:-1].inv() * imu[1:]).as_rotvec() / np.diff(res.t)[:, None]
    mid = 0.5 * (gyro[:-1] + gyro[1:])
    assert np.max(np.abs(fd - mid)) < 1e-3 * max(1.0, np.max(np.abs(gyro)))
    acc_cov = topics["/imu"][0][2].linear_acceleration_covariance
    assert acc_cov[0] == -1.0  # no acceleration in the record: marked unavailable


def test_saved_npz_converts_and_matches_run_mcap(annulus, tmp_path, caplog):
    res, run_mcap, d = annulus
    out = tmp_path / "conv.mcap"
    r = invoke("mcap", str(d / "annulus_kinematic.npz"), "--out", str(out))
    assert r.exit_code == 0, r.output
    assert "messages on 13 topics" in r.output
    with caplog.at_level(logging.INFO, logger="wipservo"):
        r = invoke("mcap", str(d / "annulus_kinematic.npz"), "--out", str(out), "--images")
    assert r.exit_code == 0 and "/camera/image" not in read(out)
    assert "no /camera/image: the run's camera is not rendered" in caplog.text
    a, b = read(run_mcap), read(out)
    assert {k: len(v) for k, v in a.items()} == {k: len(v) for k, v in b.items()}
    assert [m[2].position for m in a["/joint_states"]] == [
        m[2].position for m in b["/joint_states"]]
    every = invoke("mcap", str(d / "annulus_kinematic.npz"), "--out", str(out),
                   "--every", "10")
    assert every.exit_code == 0
    assert len(read(out)["/tf"]) == len(range(0, len(res.t), 10))
    with open(out, "rb") as fh:  # the plain MCAP reader and the ROS 2 decoder
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        assert meta["wipservo"]["epoch_ns"] == str(EPOCH_NS)
        assert json.loads(meta["wipservo"]["meta"])["scenario"] == "annulus"


def test_run_plant_both_namespaces(tmp_path):
    out = tmp_path / "both.mcap"
    r = invoke("run", "--scenario", "balance", "--plant", "both", "--set",
               "options.duration=0.3", "--mcap", str(out))
    assert r.exit_code == 0, r.output
    topics = read(out)
    assert {"/lqr/imu", "/pfl/imu", "/lqr/joint_states", "/pfl/cmd_vel"} <= set(topics)
    children = {x.child_frame_id for x in topics["/tf"][0][2].transforms}
    assert children == {"lqr/base_footprint", "lqr/base_link"} or children == {
        "pfl/base_footprint", "pfl/base_link"}
    assert len(topics["/tf"]) == len(topics["/lqr/imu"]) + len(topics["/pfl/imu"])


def test_bad_input_exit_2(tmp_path):
    r = invoke("mcap", str(tmp_path / "missing.npz"))
    assert r.exit_code == 2 and "no such file" in r.output
    (tmp_path / "x.npz").write_bytes(b"not a zip")
    r = invoke("mcap", str(tmp_path / "x.npz"))
    assert r.exit_code == 2 and "not a run saved" in r.output
    r = invoke("run", "--scenario", "balance", "--mcap-images")
    assert r.exit_code == 2 and "--mcap-images" in r.output
    r = invoke("run", "--scenario", "balance", "--mcap", str(tmp_path / "x.npz" / "x.mcap"))
    assert r.exit_code == 2 and "--mcap" in r.output
    r = invoke("run", "--scenario", "pitch_correction", "--mcap", str(tmp_path / "p.mcap"))
    assert r.exit_code == 2 and "records no run" in r.output
    assert not (tmp_path / "p.mcap").exists()
    with pytest.raises(ValueError, match="every"):
        write_mcap(SimResult.load, tmp_path / "y.mcap", every=0)


@pytest.mark.slow
def test_rendered_camera_images(tmp_path):
    out = tmp_path / "img.mcap"
    r = invoke("run", "--scenario", "annulus", "--plant", "kinematic", "--out", str(tmp_path),
               "--mcap", str(out), "--mcap-images", "--set", "camera.image.model=rendered",
               "--set", "landmark.form=spheres",
               *FAST_KIN[:4], "--set", "task.duration=0.5")
    assert r.exit_code in (0, 1), r.output
    res = SimResult.load(tmp_path / "annulus_kinematic.npz")
    topics = read(out)
    images, notes = topics["/camera/image"], topics["/camera/annotations"]
    assert len(images) == len(res.frames["t"]) == len(notes) > 10
    assert [m[0] for m in images] == [m[0] for m in notes]
    cam = res.meta["camera"]
    for (_, _, img), (_, _, note) in zip(images, notes, strict=True):
        assert (img.encoding, img.height, img.width, img.step) == (
            "mono8", cam["height_px"], cam["width_px"], cam["width_px"])
        assert img.header.frame_id == "camera_optical_frame"
        pix = np.frombuffer(bytes(img.data), dtype=np.uint8).reshape(img.height, img.width)
        # the detected dots (the loop's own detections) sit on dark blobs of the image
        # rendered again from the recorded state
        bg = np.median(pix)
        assert note.circles
        for c in note.circles:
            i, j = int(c.position.y), int(c.position.x)
            assert pix[i - 1:i + 2, j - 1:j + 2].min() < 0.5 * bg


def _tf_matrix(tf) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = Rotation.from_quat([getattr(tf.transform.rotation, k) for k in "xyzw"]
                                   ).as_matrix()
    m[:3, 3] = [getattr(tf.transform.translation, k) for k in "xyz"]
    return m


def test_landmark_markers_project_onto_the_recorded_dots(annulus):
    """What Foxglove does to overlay the 3D scene on the camera: the landmark marker's
    points through the tf chain odom -> base_footprint -> base_link -> camera_optical_frame
    and the CameraInfo K land on the run's recorded (noise-free) dot coordinates."""
    res, path, _ = annulus
    topics = read(path)
    (markers,) = [m[2] for m in topics["/markers"]]
    by_key = {(m.ns, m.id): m for m in markers.markers}
    dots = by_key[("landmark", 0)]
    assert dots.header.frame_id == "odom" and dots.type == 7 and len(dots.points) == 5
    assert by_key[("robot", 0)].header.frame_id == "base_link"
    assert {by_key[("robot", i)].header.frame_id for i in (1, 2)} == {"base_footprint"}
    pts = np.array([[p.x, p.y, p.z, 1.0] for p in dots.points])
    (cam,) = topics["/tf_static"][0][2].transforms
    T_cam = _tf_matrix(cam)
    K = np.array(topics["/camera/camera_info"][0][2].k).reshape(3, 3)
    tf_at = {m[0]: m[2] for m in topics["/tf"]}
    checked = 0
    for j, (ns, _, _) in enumerate(topics["/camera/detections"]):
        a, b = tf_at[ns].transforms
        T = _tf_matrix(a) @ _tf_matrix(b) @ T_cam  # camera pose in odom
        pc = (np.linalg.inv(T) @ pts.T)[:3]
        uv = (K @ pc)[:2] / pc[2]
        h = np.array([res.frames[f"h{i}"][j] for i in range(5)])
        n = np.array([res.frames[f"n{i}"][j] for i in range(5)])
        seen = np.isfinite(h)
        np.testing.assert_allclose(uv[0][seen] - K[0, 2], h[seen], rtol=0, atol=1e-6)
        np.testing.assert_allclose(uv[1][seen] - K[1, 2], n[seen], rtol=0, atol=1e-6)
        checked += int(seen.sum())
    assert checked > 100


def test_fast_encoders_give_mcap_ros2_bytes(balance, annulus):
    """The hand-written CDR encoders against mcap_ros2's general encoder, on every 7th
    message of both runs' files (decoded, re-encoded both ways)."""
    from mcap_ros2._dynamic import serialize_dynamic

    from wipservo.ros.cdr import FAST_ENCODERS

    seen = set()
    for path in (balance[1], annulus[1]):
        with open(path, "rb") as fh:
            for schema, _, message in make_reader(fh).iter_messages():
                short = schema.name.replace("/msg/", "/")
                if short not in FAST_ENCODERS or message.sequence % 7:
                    continue
                general = serialize_dynamic(schema.name, schema.data.decode())[schema.name]
                msg = DecoderFactory().decoder_for("cdr", schema)(message.data)
                as_dict = _to_dict(msg)
                assert FAST_ENCODERS[short](as_dict) == general(as_dict) == message.data
                seen.add(short)
    assert seen == set(FAST_ENCODERS)


def _to_dict(obj):
    if hasattr(obj, "__slots__") and not isinstance(obj, str | bytes):
        return {k: _to_dict(getattr(obj, k)) for k in obj.__slots__}
    if isinstance(obj, list):
        return [_to_dict(v) for v in obj]
    return obj


def test_measured_record_columns(balance, tmp_path):
    """The record's measured state (what the controllers read) reaches imu/measured and
    odom/measured at the record rate."""
    import dataclasses

    res = balance[0]
    rng = np.random.default_rng(1)
    measured = res.states + 0.01 * rng.standard_normal(res.states.shape)
    meas = {f"{k}_meas": measured[:, res.state_names.index(k)]
            for k in ("rho", "rhodot", "v", "omega")}
    noisy = dataclasses.replace(res, measured=measured)
    write_mcap(noisy, tmp_path / "m.mcap")
    topics = read(tmp_path / "m.mcap")
    imu = [m[2] for m in topics["/imu/measured"]]
    odom = [m[2] for m in topics["/odom/measured"]]
    assert len(imu) == len(odom) == len(res.t)
    assert [m[0] for m in topics["/imu/measured"]] == [m[0] for m in topics["/imu"]]
    pitch = [2 * math.atan2(q.orientation.y, q.orientation.w) for q in imu]
    np.testing.assert_allclose(pitch, meas["rho_meas"], rtol=0, atol=1e-12)
    np.testing.assert_array_equal([q.angular_velocity.y for q in imu], meas["rhodot_meas"])
    np.testing.assert_allclose([q.angular_velocity.z for q in imu],
                               meas["omega_meas"] * np.cos(meas["rho_meas"]), atol=1e-15)
    np.testing.assert_array_equal([o.twist.twist.linear.x for o in odom], meas["v_meas"])
    np.testing.assert_array_equal([o.twist.twist.angular.z for o in odom],
                                  meas["omega_meas"])
    assert imu[0].orientation_covariance[8] == 1e6
    assert odom[0].pose.covariance[0] == 1e6


def test_several_saved_runs_into_one_file(annulus, balance, tmp_path):
    res_b = balance[0]
    b = res_b.save(tmp_path / "2-wip.npz")
    a = annulus[2] / "annulus_kinematic.npz"
    out = tmp_path / "both.mcap"
    r = invoke("mcap", str(a), str(b), "--out", str(out))
    assert r.exit_code == 0, r.output
    topics = read(out)
    assert len(topics["/annulus_kinematic/imu"]) == len(annulus[0].t)
    assert len(topics["/run_2_wip/joint_states"]) == len(res_b.t)
    np.testing.assert_array_equal([m[2].position for m in topics["/run_2_wip/joint_states"]],
                                  res_b.states[:, 7:9])
    frames = {x.child_frame_id for m in topics["/tf"] for x in m[2].transforms}
    assert frames == {"annulus_kinematic/base_footprint", "annulus_kinematic/base_link",
                      "run_2_wip/base_footprint", "run_2_wip/base_link"}
    (markers,) = [m[2] for m in topics["/markers"]]
    assert [(m.ns, m.id) for m in markers.markers if m.ns == "landmark"] == [
        ("landmark", 0), ("landmark", 1)]  # dots and plate, once
    r = invoke("mcap", str(a), str(b))
    assert r.exit_code == 2 and "--out: required" in r.output
    r = invoke("mcap", str(a), str(a), "--out", str(out))
    assert r.exit_code == 2 and "same namespace" in r.output
