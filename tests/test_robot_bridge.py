"""The annulus task as two processes on ROS 2 topics (issue 22 items 2-4): the split of the
camera frame, lockstep bit-equality with the in-process run, real time with latency
figures, the watchdog, a restarted servo node, malformed messages.

Every process is started and stopped here (``python -m wipservo robot`` /
``servo-node`` on a loopback-only DDS domain of its own). Time limits are generous and
nothing asserts wall-clock durations: the figures asserted are the robot's clock.
"""

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("cyclonedds")

from wipservo.experiments.annulus import AnnulusTask, run_annulus  # noqa: E402
from wipservo.ros import dds  # noqa: E402
from wipservo.ros.bridge import BridgeError, annulus_setup  # noqa: E402
from wipservo.ros.robot import run_split_in_process  # noqa: E402
from wipservo.sim import VisionNoise  # noqa: E402
from wipservo.sim.result import SimResult  # noqa: E402

HERE = Path(__file__).parent
COLUMNS = ("t", "states", "u_cmd", "u", "ref", "measured")
# a start from which the task completes in about 27 s (the paper's takes 68 s)
QUICK = ("--set", "task.r0=3.0", "--set", "task.theta0_deg=60")
LIMIT = 300  # s: what a process may take on a loaded machine before the test gives up


def _bits_equal(a: SimResult, b: SimResult) -> list[str]:
    """The columns that differ in any bit (float64 compared as integers)."""
    bad = []
    for k in COLUMNS:
        x, y = np.asarray(getattr(a, k)), np.asarray(getattr(b, k))
        if x.shape != y.shape or not np.array_equal(x.view(np.int64), y.view(np.int64)):
            bad.append(k)
    return bad


# --------------------------------------------------------------------------- in process
def test_split_frame_keeps_the_bits_with_every_noise_drawn():
    """Robot half + host half in one process = the in-process loop, bit for bit, with
    pixel noise, dropout, range and pitch noise (the random draws' order) and latency."""
    noise = VisionNoise(pixel_std=0.3, range_std=0.01, pitch_std=0.002, dropout=0.05,
                        latency_frames=1)
    task = AnnulusTask(duration=4.0, noise=noise, lost_timeout=1.0)
    ref = run_annulus("lqr", task=task, engine="python")
    got = run_split_in_process(annulus_setup("lqr", task=task))
    assert ref.status == got.status == "timeout"  # ran the 4 s, the servo commanding
    assert np.max(np.abs(ref.ref[:, 0])) > 0.1
    assert _bits_equal(ref, got) == []
    # and a dropout of the centre ends it as the in-process rule does
    task = AnnulusTask(duration=4.0, noise=noise)
    ref = run_annulus("lqr", task=task, engine="python")
    got = run_split_in_process(annulus_setup("lqr", task=task))
    assert ref.status == got.status == "lost_landmark"
    assert got.message == ref.message and _bits_equal(ref, got) == []


def test_split_frame_ends_as_the_in_process_run():
    """A DONE judged on the robot's true state, at the same step, for the kinematic
    plant (quick: no balance): done, and off_goal."""
    task = AnnulusTask(r0=3.0, theta0=math.radians(60), duration=40.0)
    ref = run_annulus("kinematic", task=task, engine="python")
    got = run_split_in_process(annulus_setup("kinematic", task=task))
    assert ref.status == got.status == "done"
    assert _bits_equal(ref, got) == []
    # a goal tolerance the estimates cannot meet: the servo's DONE is judged off_goal
    task = AnnulusTask(r0=3.0, theta0=math.radians(60), duration=40.0, goal_tol_r=1e-6)
    ref = run_annulus("kinematic", task=task, engine="python")
    got = run_split_in_process(annulus_setup("kinematic", task=task))
    assert ref.status == got.status == "off_goal"
    assert got.message == ref.message and _bits_equal(ref, got) == []


def test_the_bridge_refuses_the_simulators_true_theta():
    with pytest.raises(BridgeError, match="theta_source = 'true'"):
        annulus_setup("pfl", task=AnnulusTask(theta_source="true"))


def test_observation_messages_carry_the_measured_state():
    """/imu, /odom, /joint_states from X_MEAS (not the plant state), against independent
    formulas: scipy's rotation for yaw then pitch, the wheel rates of a differential
    drive; the detections carry the capture's float64 values unchanged."""
    from scipy.spatial.transform import Rotation

    from wipservo.ros.bridge import observation_messages
    from wipservo.ros.frame_split import Capture
    from wipservo.sim import layout as lay

    setup = annulus_setup("pfl", task=AnnulusTask(duration=1.0))
    X = np.zeros(lay.x_size(0))
    meas = [1.5, -0.25, 2.0, 0.125, 0.4, -0.3, 0.05, 12.0, 13.0]
    X[lay.X_MEAS:lay.X_MEAS + 9] = meas
    X[lay.X_S:lay.X_S + 9] = 99.0  # the plant state must not show
    cap = Capture(0.1 + 1e-17, 4.0 / 3.0, (0.1, -1.0, 2.0, math.nan, 3.0),
                  (1 / 3, 2.0, -3.0, math.nan, 4.0), (1, 1, 1, 0, 1))
    msgs = observation_messages(20.02, X, setup.episode.P, cap, setup.robot)
    q = msgs["/imu"].orientation
    want = Rotation.from_euler("ZY", [2.0, 0.125]).as_quat()  # x, y, z, w
    assert np.allclose([q.x, q.y, q.z, q.w], want, atol=1e-15)
    assert dds.validate(msgs["/imu"], dds.Imu) is None
    assert msgs["/imu"].angular_velocity == dds.Vector3(0.0, 0.05, -0.3)
    od = msgs["/odom"]
    assert (od.pose.pose.position.x, od.pose.pose.position.y) == (1.5, -0.25)
    assert (od.twist.twist.linear.x, od.twist.twist.angular.z) == (0.4, -0.3)
    js = msgs["/joint_states"]
    R, W = setup.robot.wheel_radius, setup.robot.track_width
    assert js.position == [12.0, 13.0]
    assert np.allclose(js.velocity, [(0.4 + 0.3 * W / 2) / R, (0.4 - 0.3 * W / 2) / R])
    det = msgs["/camera/detections"]
    assert det.time == 20.02 and det.pitch == cap.pitch and det.range == cap.range
    assert dds.validate(det, dds.LandmarkDetections) is None
    assert det.header.stamp == dds.Time(20, 20_000_000) == msgs["/clock"].clock


@pytest.mark.parametrize(("args", "says"), [
    (["robot", "--scenario", "balance"], "scenario = 'balance': the robot bridge runs the "
     "annulus task"),
    (["servo-node", "--remap", "cmd_vel"], "--remap 'cmd_vel': expected FROM=TO"),
    (["robot", "--remap", "/cmd_vel=/9x"], "--remap '/cmd_vel=/9x': topic name '/9x'"),
    (["servo-node", "--set", "task.theta_source=true"], "task.theta_source = 'true'"),
    (["robot", "--set", "servo.bogus=1"], "--set servo.bogus: unknown key"),
    (["robot", "--watchdog", "0"], "Invalid value for '--watchdog'"),
])
def test_bad_input_is_one_line_and_exit_2(args, says):
    from click.testing import CliRunner

    from wipservo.cli.main import cli

    out = CliRunner().invoke(cli, args)
    assert out.exit_code == 2, out.output
    assert says in out.output and "Traceback" not in out.output


# --------------------------------------------------------------------------- processes
def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(
        [str(HERE.parent / "src")] + [p for p in [env.get("PYTHONPATH")] if p])
    env.pop("CYCLONEDDS_URI", None)
    return env


class Proc:
    """A ``wipservo`` subprocess with stdout and stderr in files."""

    def __init__(self, tmp: Path, name: str, args: list[str]) -> None:
        self.out, self.err = tmp / f"{name}.out", tmp / f"{name}.err"
        with open(self.out, "w") as o, open(self.err, "w") as e:
            self.p = subprocess.Popen([sys.executable, "-m", "wipservo", *args], env=_env(),
                                      stdout=o, stderr=e, text=True)

    def wait_for(self, text: str, timeout: float = LIMIT) -> None:
        deadline = time.monotonic() + timeout
        while text not in self.err.read_text():
            assert self.p.poll() is None, f"exited before {text!r}: {self.err.read_text()}"
            assert time.monotonic() < deadline, f"no {text!r}: {self.err.read_text()}"
            time.sleep(0.05)

    def finish(self, timeout: float = LIMIT) -> int:
        try:
            return self.p.wait(timeout=timeout)
        finally:
            self.stop()

    def stop(self) -> None:
        if self.p.poll() is None:
            self.p.kill()
            self.p.wait()

    def json(self) -> dict:
        return json.loads(self.out.read_text())


@pytest.fixture
def procs():
    started: list[Proc] = []
    yield started
    for p in started:
        p.stop()


def _pair(tmp: Path, procs: list, robot_args: list[str], task: tuple[str, ...],
          host_args: tuple[str, ...] = ()) -> tuple[Proc, Proc, int]:
    domain = dds.unique_domain_id()
    common = ["--scenario", "annulus", *task, "--loopback", "--domain-id", str(domain)]
    host = Proc(tmp, "host", ["servo-node", *common, *host_args])
    robot = Proc(tmp, "robot", ["robot", *common, "--json", *robot_args])
    procs += [host, robot]
    return robot, host, domain


@pytest.mark.slow
def test_lockstep_two_processes_equal_the_in_process_run_bit_for_bit(tmp_path, procs):
    run = tmp_path / "bridged.npz"
    noisy = ("--set", "task.duration=10", "--set", "noise.pixel_std=0.3", "--set",
             "noise.range_std=0.01", "--set", "noise.latency_frames=1")
    robot, host, _ = _pair(tmp_path, procs, ["--out", str(run)], noisy)
    assert robot.finish() == 1, robot.err.read_text()  # timeout: a failure status
    assert host.finish() == 0, host.err.read_text()
    summary = robot.json()
    bridged = SimResult.load(run)
    noise = VisionNoise(pixel_std=0.3, range_std=0.01, latency_frames=1)
    ref = run_annulus("pfl", task=AnnulusTask(duration=10.0, noise=noise), engine="python")
    assert _bits_equal(ref, bridged) == []
    assert bridged.status == ref.status == summary["status"] == "timeout"
    assert summary["frames"] == summary["answered"] == 500
    assert summary["missed_frames"] == 0 and summary["watchdog"] == []
    assert summary["rejected"] == {}


@pytest.mark.slow
def test_realtime_completes_the_task_and_reports_latency(tmp_path, procs):
    remap = ("--remap", "/cmd_vel=/wip/cmd_vel", "--remap", "odom=/wip/odom")
    robot, host, _ = _pair(tmp_path, procs, ["--mode", "realtime", "--speed", "4", *remap],
                           QUICK, remap)
    assert robot.finish() == 0, robot.err.read_text()
    host.finish()
    s = robot.json()
    assert s["status"] == "done", s["message"]
    lat = s["latency_ms"]
    assert lat["n"] == s["answered"] > 0
    assert 0 < lat["median"] <= lat["p99"] <= lat["max"]
    assert s["frames"] == round(s["t_end"] / 0.02) + 1
    assert 0 <= s["missed_frames"] <= s["frames"]
    assert s["commands_applied"] >= s["answered"] - s["missed_frames"] > 0


@pytest.mark.slow
def test_watchdog_stops_the_robot_and_a_restarted_servo_node_picks_up(tmp_path, procs):
    """Kill the servo node mid-task: within the declared time (robot clock) the robot
    stops and balances in place, says so, stays up; a new servo node resumes the task
    and it completes."""
    watchdog = 0.4
    robot, host, domain = _pair(tmp_path, procs, ["--mode", "realtime", "--speed", "2",
                                                  "--watchdog", str(watchdog)],
                                QUICK, ("--progress", "1"))
    host.wait_for("t = 2.00 s")
    host.p.send_signal(signal.SIGKILL)
    host.p.wait()
    robot.wait_for("watchdog: no valid command on /cmd_vel")
    robot.wait_for("watchdog: at rest at t = ")  # before the new node
    again = Proc(tmp_path, "host2", ["servo-node", "--scenario", "annulus", *QUICK,
                                     "--loopback", "--domain-id", str(domain)])
    procs.append(again)
    assert robot.finish() == 0, robot.err.read_text()
    again.finish()
    s = robot.json()
    assert s["status"] == "done", s["message"]
    (ev,) = s["watchdog"]
    assert ev["clock"] == "robot"
    assert watchdog < ev["t_trigger"] - ev["t_last_command"] <= watchdog + 0.002
    assert ev["t_standstill"] is not None and ev["t_standstill"] < ev["t_resumed"]
    assert ev["max_abs_rho_after"] < 0.2  # up (fall limit 0.5 rad)
    log = robot.err.read_text()
    assert log.count("watchdog: no valid command") == 1
    assert "commands resumed on /cmd_vel" in log


def _node(domain: int) -> dds.Participant:
    return dds.Participant(domain, config=dds.loopback_config(domain))


def _until(cond, timeout: float = LIMIT) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < deadline
        time.sleep(0.05)


@pytest.mark.slow
def test_robot_rejects_malformed_commands_and_never_acts_on_them(tmp_path, procs):
    """The test is the servo node: bad Twists and a bad status are logged with their
    reason and never applied; the one valid Twist is."""
    domain = dds.unique_domain_id()
    run = tmp_path / "robot.npz"
    robot = Proc(tmp_path, "robot", [
        "robot", "--scenario", "annulus", "--set", "task.duration=3", "--loopback",
        "--domain-id", str(domain), "--mode", "realtime", "--speed", "2", "--watchdog",
        "0.5", "--json", "--out", str(run)])
    procs.append(robot)
    node = _node(domain)
    qos = dds.qos_default(depth=50)
    det = node.subscriber("/camera/detections", qos=qos)
    cmd = node.publisher("/cmd_vel", qos=qos)
    status = node.publisher("/servo/status", qos=qos)
    _until(lambda: cmd.get_matched_subscriptions() and status.get_matched_subscriptions())
    V = dds.Vector3
    for bad in (dds.Twist(linear=V(x=math.nan)), dds.Twist(angular=V(z=40.0)),
                dds.Twist(linear=V(x=-9.0)), dds.Twist(linear=V(x=0.1, y=math.inf))):
        cmd.write(bad)
    status.write(dds.ServoStatus(time=0.0, verdict="bogus"))
    _until(lambda: "rejected a message on /servo/status" in robot.err.read_text())
    _until(lambda: det.take(N=100) and "watchdog" in robot.err.read_text())
    cmd.write(dds.Twist(linear=V(x=0.125)))  # valid: applied (a real robot would move)
    assert robot.finish() == 1, robot.err.read_text()  # timeout
    s = robot.json()
    log = robot.err.read_text()
    assert s["rejected"] == {"/cmd_vel": 4, "/servo/status": 1}
    for reason in ("rejected a message on /cmd_vel: linear.x = nan: not finite",
                   "rejected a message on /cmd_vel: angular.z = 40.0 rad/s: allowed |omega| "
                   "<= 4.0", "rejected a message on /cmd_vel: linear.x = -9.0 m/s",
                   "rejected a message on /cmd_vel: linear.y = inf: not finite",
                   "rejected a message on /servo/status: verdict = 'bogus'"):
        assert reason in log
    assert s["commands_applied"] == 1
    res = SimResult.load(run)
    applied = np.unique(res.ref[:, 0])
    assert set(applied) == {0.0, 0.125}  # nothing but the valid command ever reached it


@pytest.mark.slow
def test_servo_node_rejects_malformed_observations(tmp_path, procs):
    """The test is the robot: malformed detections and odometry are logged with their
    reason and get no answer; the valid frame gets exactly one."""
    domain = dds.unique_domain_id()
    host = Proc(tmp_path, "host", ["servo-node", "--scenario", "annulus", "--loopback",
                                   "--domain-id", str(domain), "--json"])
    procs.append(host)
    def session() -> tuple[list, list]:
        node = _node(domain)
        qos = dds.qos_default(depth=50)
        det = node.publisher("/camera/detections", qos=qos)
        odom = node.publisher("/odom", qos=qos)
        answers = node.subscriber("/servo/status", qos=qos)
        twists = node.subscriber("/cmd_vel", qos=qos)
        _until(lambda: det.get_matched_subscriptions() and odom.get_matched_subscriptions()
               and answers.get_matched_publications())
        h = [0.0, -40.0, 40.0, 40.0, -40.0]
        n = [0.0, 40.0, 40.0, -40.0, -40.0]

        def frame(t, **kw):
            fields = dict(header=dds.Header(dds.time_msg(t), "cam"), time=t, pitch=0.01,
                          range=4.0, h=list(h), n=list(n), visible=[1] * 5)
            fields.update(kw)
            return dds.LandmarkDetections(**fields)

        bad = [frame(0.02, h=[math.nan] + h[1:]), frame(0.04, pitch=2.0),
               frame(0.06, visible=[1] * 4), frame(0.08, range=-1.0),
               frame(0.10, h=h[:4], n=n[:4], visible=[1] * 4), frame(0.12, visible=[2] * 5)]
        odom.write(dds.Odometry(header=dds.Header(dds.time_msg(0.0))))
        odom.write(dds.Odometry(header=dds.Header(dds.time_msg(0.0)),
                                twist=dds.TwistWithCovariance(dds.Twist(dds.Vector3(math.nan)))))
        for b in bad:
            det.write(b)
        det.write(frame(0.0))
        _until(lambda: "first frame answered" in host.err.read_text())
        got: list = []
        _until(lambda: got.extend(m for m in answers.take(N=10) if not dds.is_lifecycle(m))
               or got)
        time.sleep(0.5)  # anything else it would answer
        got += [m for m in answers.take(N=10) if not dds.is_lifecycle(m)]
        cmds = [m for m in twists.take(N=10) if not dds.is_lifecycle(m)]
        return got, cmds

    got, cmds = session()  # its entities gone: the "robot" went away
    assert host.finish() == 0, host.err.read_text()
    assert [m.time for m in got] == [0.0]
    assert len(cmds) == 1
    s = host.json()
    assert s["answered"] == 1
    assert s["rejected"] == {"/camera/detections": 6, "/odom": 1}
    log = host.err.read_text()
    for reason in ("h[0] = nan: not finite for a visible dot", "pitch = 2.0 rad",
                   "h, n, visible: 5, 5 and 4 values", "range = -1.0 m",
                   "4 dots, the landmark has 5", "visible[0] = 2: allowed 0 or 1",
                   "rejected a message on /odom: twist.twist.linear.x = nan: not finite"):
        assert reason in log


@pytest.mark.slow
def test_lockstep_recovers_from_a_servo_node_restart(tmp_path, procs):
    """Lockstep: the clock waits for the killed node's answer until the watchdog (wall
    seconds), then follows the wall clock balancing in place; the robot republishes, a
    new node answers and lockstep resumes, the servo commanding again."""
    run = tmp_path / "robot.npz"
    task = (*QUICK, "--set", "task.duration=10")
    robot, host, domain = _pair(tmp_path, procs, ["--watchdog", "0.5", "--out", str(run)],
                                task, ("--progress", "1"))
    host.wait_for("t = 2.00 s")
    host.p.send_signal(signal.SIGKILL)
    host.p.wait()
    robot.wait_for("watchdog: no valid command on /cmd_vel")
    again = Proc(tmp_path, "host2", ["servo-node", "--scenario", "annulus", *task,
                                     "--loopback", "--domain-id", str(domain)])
    procs.append(again)
    assert robot.finish() == 1, robot.err.read_text()  # timeout after 10 s
    again.finish()
    s = robot.json()
    (ev,) = s["watchdog"]
    assert ev["clock"] == "wall" and ev["since_command_s"] > 0.5
    assert ev["t_resumed"] is not None and ev["max_abs_rho_after"] < 0.2
    assert s["missed_frames"] >= 1 and s["answered"] >= s["frames"] - s["missed_frames"]
    res = SimResult.load(run)
    stopped = (res.t > ev["t_trigger"]) & (res.t < ev["t_resumed"])
    assert not np.any(res.ref[stopped])  # balancing in place
    assert np.any(res.ref[res.t > ev["t_resumed"]] != 0.0)  # the new node commands
    assert "commands resumed on /cmd_vel" in robot.err.read_text()
