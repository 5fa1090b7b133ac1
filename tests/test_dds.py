"""ROS 2 types over Cyclone DDS: ROS 2 naming, CDR bytes equal to an independent ROS 2
encoder (mcap_ros2's, which ros2 bag / Foxglove use), two processes on loopback, and the
validation gate."""

import importlib.util
import json
import logging
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("cyclonedds")
pytest.importorskip("mcap_ros2")
from cyclonedds.core import Policy  # noqa: E402
from mcap_ros2._dynamic import serialize_dynamic  # noqa: E402

from wipservo.ros import dds  # noqa: E402
from wipservo.ros.msgs import msgdef  # noqa: E402

HERE = Path(__file__).parent
_spec = importlib.util.spec_from_file_location("dds_peer", HERE / "dds_peer.py")
peer = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(peer)


def test_ros2_type_and_topic_names():
    assert dds.ros_type_name(dds.Twist) == "geometry_msgs::msg::dds_::Twist_"
    assert dds.ros_type_name(dds.Imu) == "sensor_msgs::msg::dds_::Imu_"
    assert dds.ros_type_name(dds.Clock) == "rosgraph_msgs::msg::dds_::Clock_"
    for name, cls in dds.ROS_TYPES.items():
        pkg, _, typ = name.split("/")
        assert dds.ros_type_name(cls) == f"{pkg}::msg::dds_::{typ}_"
    assert dds.dds_topic("/cmd_vel") == "rt/cmd_vel"
    assert dds.dds_topic("imu") == "rt/imu"
    assert dds.dds_topic("/cmd_vel", {"/cmd_vel": "/robot/cmd_vel"}) == "rt/robot/cmd_vel"
    for bad in ("", "/", "/a//b", "/cmd vel", "/9x", "/imu/"):
        with pytest.raises(ValueError, match="topic name"):
            dds.dds_topic(bad)


def _as_dict(obj):
    import dataclasses

    if dataclasses.is_dataclass(obj):
        return {f.name: _as_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, list):
        return [_as_dict(v) for v in obj]
    return obj


SAMPLES = [
    ("geometry_msgs/Twist", dds.Twist(linear=dds.Vector3(1 / 3, -0.0, 5e-324),
                                      angular=dds.Vector3(0.1, 0.2, -7.5))),
    ("sensor_msgs/Imu", peer.messages()[1][1]),
    ("sensor_msgs/JointState", dds.JointState(
        header=dds.Header(dds.Time(5, 7), "base_link"), name=["left_wheel_joint", "r"],
        position=[0.25, -1e-9], velocity=[3.0, 4.0], effort=[])),
    ("nav_msgs/Odometry", dds.Odometry(
        header=dds.Header(dds.Time(1, 2), "odom"), child_frame_id="base_footprint",
        pose=dds.PoseWithCovariance(dds.Pose(dds.Point(1, 2, 3), dds.Quaternion(0, 0, 0.6,
                                                                                 0.8)),
                                    [float(i) for i in range(36)]))),
    ("sensor_msgs/Image", dds.Image(header=dds.Header(frame_id="cam"), height=2, width=3,
                                    encoding="mono8", step=3, data=[0, 1, 2, 253, 254, 255])),
    ("rosgraph_msgs/Clock", dds.Clock(dds.Time(946684800, 123))),
    ("wipservo_msgs/LandmarkDetections", dds.LandmarkDetections(
        header=dds.Header(dds.Time(3, 20_000_000), "camera_optical_frame"), time=3.02,
        pitch=-1 / 3, range=4.25, h=[0.1, -33.5, float("nan"), 7e-300, 1.0],
        n=[-0.0, 2.0, float("nan"), 4.0, 5.5], visible=[1, 1, 0, 1, 1])),
    ("wipservo_msgs/ServoStatus", dds.ServoStatus(
        header=dds.Header(dds.Time(1, 5)), time=1.000000005, verdict="running",
        mode="SPIRAL", v_d=0.3, omega_d=-1 / 7)),
]


@pytest.mark.parametrize(("name", "msg"), SAMPLES, ids=[s[0] for s in SAMPLES])
def test_cdr_bytes_equal_an_independent_ros2_encoder(name, msg):
    """The bytes on the wire are those of ROS 2's CDR (as rosbag2 records them)."""
    encode = serialize_dynamic(name, msgdef(name))[name]
    data = _as_dict(msg)
    if name == "sensor_msgs/Image":
        data["data"] = bytes(data["data"])
    if name == "wipservo_msgs/LandmarkDetections":
        data["visible"] = bytes(data["visible"])
    assert msg.serialize() == encode(data)
    back = type(msg).deserialize(msg.serialize())
    if name == "wipservo_msgs/LandmarkDetections":  # nan != nan: compare the bits
        assert peer.floats(back) == peer.floats(msg) and back.visible == msg.visible
    else:
        assert back == msg


def _env(domain: int) -> dict[str, str]:
    env = dict(os.environ)
    env["CYCLONEDDS_URI"] = dds.loopback_config(domain)
    env["PYTHONPATH"] = os.pathsep.join(
        [str(HERE.parent / "src")] + [p for p in [env.get("PYTHONPATH")] if p])
    return env


def _run_pair(domain: int, n: int, remap: list[str]) -> tuple[list[dict], str]:
    cmd = [sys.executable, str(HERE / "dds_peer.py")]
    env = _env(domain)
    listener = subprocess.Popen([*cmd, "listener", str(domain), str(n), *remap], env=env,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    talker = subprocess.Popen([*cmd, "talker", str(domain), *remap], env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        out, err = listener.communicate(timeout=300)
        t_out, t_err = talker.communicate(timeout=300)
    finally:
        for p in (listener, talker):
            if p.poll() is None:
                p.kill()
                p.wait()
    assert talker.returncode == 0, t_err
    assert listener.returncode == 0, err
    lines = out.splitlines()
    assert lines[-1] == "done"
    return [json.loads(s) for s in lines[:-1]], err


def test_two_processes_exchange_twist_and_imu_exactly_over_loopback():
    sent = peer.messages()
    domain = dds.unique_domain_id()
    remap = ["--remap", "/cmd_vel=/robot/cmd_vel"]
    got, log = _run_pair(domain, len(sent), remap)
    assert len(got) == len(sent)
    for topic in ("/cmd_vel", "/imu"):
        want = [m for t, m in sent if t == topic]
        recv = [g for g in got if g["topic"] == topic]
        assert len(recv) == len(want)
        for g, m in zip(recv, want, strict=True):
            # float64 bit equality (float.hex is exact, and tells -0.0 from 0.0)
            assert g["floats"] == peer.floats(m)
            assert g["ok"] == (dds.validate(m, type(m)) is None)
    rejected = [g["reason"] for g in got if not g["ok"]]
    assert len(rejected) == 4
    assert "linear.x = nan: not finite" in rejected
    assert any("angular.z = 40.0 rad/s" in r for r in rejected)
    assert any("unit quaternion" in r for r in rejected)
    assert "angular_velocity.y = inf: not finite" in rejected
    # each rejection logged with its topic and reason
    assert log.count("wipservo.ros: rejected a message on ") == 4
    assert "rejected a message on /cmd_vel: linear.x = nan: not finite" in log


def test_validation_rejects_with_reasons(caplog):
    assert dds.validate(dds.Twist(), dds.Twist) is None
    assert "expected geometry_msgs::msg::dds_::Twist_, got sensor_msgs::msg::dds_::Imu_" == (
        dds.validate(dds.Imu(), dds.Twist))
    assert "got dict" in dds.validate({"linear": {}}, dds.Twist)
    lim = dds.TwistLimits(v_max=0.5, omega_max=1.0)
    assert dds.validate(dds.Twist(linear=dds.Vector3(x=0.5)), dds.Twist, lim) is None
    assert "allowed |v| <= 0.5" in dds.validate(dds.Twist(linear=dds.Vector3(x=-0.51)),
                                                dds.Twist, lim)
    assert "nanosec" in dds.validate(dds.Imu(header=dds.Header(dds.Time(0, 10**9))), dds.Imu)
    assert "orientation_covariance[4] = nan" in dds.validate(
        dds.Imu(orientation_covariance=[0.0] * 4 + [float("nan")] + [0.0] * 4), dds.Imu)
    absent = dds.Imu(orientation=dds.Quaternion(0, 0, 0, 0), orientation_covariance=[-1.0] * 9)
    assert dds.validate(absent, dds.Imu) is None
    assert "2 values for 1 joints" in dds.validate(
        dds.JointState(name=["a"], position=[1.0, 2.0]), dds.JointState)
    assert "5 bytes" in dds.validate(dds.Image(height=2, width=3, step=3, encoding="mono8",
                                               data=[0] * 5), dds.Image)
    assert "encoding = 'yuv'" in dds.validate(dds.Image(encoding="yuv"), dds.Image)
    with caplog.at_level(logging.WARNING, logger="wipservo.ros"):
        assert not dds.accept("/cmd_vel", dds.Imu(), dds.Twist)
        assert dds.accept("/cmd_vel", dds.Twist(), dds.Twist)
    assert [r.getMessage() for r in caplog.records] == [
        "rejected a message on /cmd_vel: expected geometry_msgs::msg::dds_::Twist_, got "
        "sensor_msgs::msg::dds_::Imu_"]


def test_qos_profiles_match_ros2_defaults():
    from cyclonedds.core import Policy
    from cyclonedds.util import duration

    q = dds.qos_default()
    assert q[Policy.Reliability] == Policy.Reliability.Reliable(
        max_blocking_time=duration(milliseconds=100))
    assert q[Policy.History] == Policy.History.KeepLast(10)
    assert q[Policy.Durability] == Policy.Durability.Volatile
    s = dds.qos_sensor_data()
    assert s[Policy.Reliability] == Policy.Reliability.BestEffort
    assert s[Policy.History] == Policy.History.KeepLast(5)
    assert "127.0.0.1" in dds.loopback_config(7) and "<AllowMulticast>false" in (
        dds.loopback_config(7))
    assert len({dds.unique_domain_id() for _ in range(20)}) == 20


def test_participant_in_process_with_a_loopback_domain(caplog):
    domain = dds.unique_domain_id()
    node = dds.Participant(domain, config=dds.loopback_config(domain),
                           remap={"/cmd_vel": "/wip/cmd_vel"})
    w = node.publisher("/cmd_vel")
    r = node.subscriber("/cmd_vel")
    assert w.topic.name == r.topic.name == "rt/wip/cmd_vel"
    assert node.subscriber("/camera/image").get_qos()[Policy.Reliability] == (
        Policy.Reliability.BestEffort)
    with pytest.raises(ValueError, match="already geometry_msgs::msg::dds_::Twist_"):
        node.publisher("/cmd_vel", dds.Imu)
    with pytest.raises(ValueError, match="give its message type"):
        node.publisher("/unknown")
    import time

    for _ in range(200):  # the reader matched (its own participant: immediate, but wait)
        if w.get_matched_subscriptions():
            break
        time.sleep(0.05)
    good = dds.Twist(linear=dds.Vector3(x=0.25), angular=dds.Vector3(z=-1 / 3))
    w.write(good)
    w.write(dds.Twist(linear=dds.Vector3(x=9.0)))
    got: list = []
    with caplog.at_level(logging.WARNING, logger="wipservo.ros"):
        for _ in range(200):
            got += node.take_valid(r, "/cmd_vel", n=10)
            if len(got) >= 1 and "rejected" in caplog.text:
                break
            time.sleep(0.05)
    assert got == [good]
    assert "rejected a message on /cmd_vel: linear.x = 9.0 m/s" in caplog.text
