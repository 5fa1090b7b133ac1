"""The host side of the bridge (``wipservo servo-node``, ``docs/robot.md``).

It takes the robot's ``/camera/detections`` and ``/odom``, runs the estimation and the
switched servo (:func:`wipservo.ros.frame_split.host_frame`) on its own memory, and
answers each frame with a ``/cmd_vel`` Twist and a ``/servo/status`` naming the frame.

A detection is paired with the odometry of the same stamp (the simulated robot publishes
both at every frame); a real robot's faster odometry: the newest one at or before the
detection's stamp, once one at or after it has arrived or ``sync_s`` has passed. Frames
are answered once each, in time order (an older or repeated frame is skipped).

A servo node that starts (or restarts) mid-task starts from the servo's initial logic:
the mode (ROT first), the theta tracker (it acquires again: ``acquire`` answers, turning
toward the landmark, until theta is known), the latency ring and the lost-landmark timer
are new; nothing is kept from a previous servo node. The robot keeps its plant,
sensors and balance controller.
"""

from __future__ import annotations

import logging
import time
from typing import Any

import numpy as np

from ..sim.episode import init_state
from .bridge import TaskSetup
from .frame_split import Capture, host_frame

__all__ = ["ServoNode"]

_log = logging.getLogger("wipservo.ros")


def _stamp_ns(stamp: Any) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


class ServoNode:
    """The servo node on DDS.

    Parameters
    ----------
    setup : TaskSetup
        The same assembled run as the robot's (its estimation and servo parameters).
    node : wipservo.ros.dds.Participant
    sync_s : float
        Wall seconds a detection waits for odometry at or after its stamp.
    progress_s : float
        Log a progress line every this many seconds of the robot's clock (0: never).
    """

    def __init__(self, setup: TaskSetup, node: Any, *, sync_s: float = 0.05,
                 progress_s: float = 5.0) -> None:
        from . import dds

        self.dds = dds
        self.setup = setup
        ep = setup.episode
        self.P, self.I = ep.P, ep.I
        self.X = init_state(self.P, self.I, np.zeros(9), setup.config.seed)
        self.sync_s, self.progress_s = sync_s, progress_s
        qos = dds.qos_default(depth=50)
        self.det_reader = node.subscriber("/camera/detections", qos=qos)
        self.odom_reader = node.subscriber("/odom", qos=qos)
        self.cmd_writer = node.publisher("/cmd_vel", qos=qos)
        self.status_writer = node.publisher("/servo/status", qos=qos)
        self.waiter = dds.Waiter(node, [self.det_reader, self.odom_reader])
        self.odom: dict[int, tuple[float, float]] = {}
        self.pending: list[tuple[Any, float]] = []
        self.last_time = -np.inf
        self.answered = 0
        self.rejected: dict[str, int] = {}
        self.next_progress = 0.0

    def _take(self, reader: Any, topic: str, cls: type) -> list[Any]:
        out = []
        for m in reader.take(N=200):
            if self.dds.is_lifecycle(m):
                continue
            reason = self.dds.validate(m, cls)
            if reason is not None:
                self.rejected[topic] = self.rejected.get(topic, 0) + 1
                _log.warning("rejected a message on %s: %s", topic, reason)
                continue
            out.append(m)
        return out

    def _odom_for(self, det: Any, waited: float) -> tuple[float, float] | None:
        """(v, omega) for a detection: the same stamp, else the newest one before it once
        a newer one came or ``sync_s`` passed; ``None``: wait."""
        ns = _stamp_ns(det.header.stamp)
        if ns in self.odom:
            return self.odom[ns]
        before = [k for k in self.odom if k <= ns]
        newer = any(k > ns for k in self.odom)
        if before and (newer or waited > self.sync_s):
            return self.odom[max(before)]
        return None

    def step(self) -> str | None:
        """Take what arrived and answer the frames that can be; the last verdict that
        ends the task (``done``, ``lost_landmark``) or ``None``."""
        now = time.monotonic()
        for od in self._take(self.odom_reader, "/odom", self.dds.Odometry):
            tw = od.twist.twist
            self.odom[_stamp_ns(od.header.stamp)] = (tw.linear.x, tw.angular.z)
        if len(self.odom) > 400:
            for k in sorted(self.odom)[:-200]:
                del self.odom[k]
        for det in self._take(self.det_reader, "/camera/detections",
                              self.dds.LandmarkDetections):
            if len(det.h) != 5:
                self.rejected["/camera/detections"] = self.rejected.get(
                    "/camera/detections", 0) + 1
                _log.warning("rejected a message on /camera/detections: %d dots, the "
                             "landmark has 5", len(det.h))
                continue
            self.pending.append((det, now))
        self.pending.sort(key=lambda p: p[0].time)
        end = None
        keep = []
        for det, since in self.pending:
            if det.time <= self.last_time:
                continue  # answered already (a repeat), or older than the last answer
            vw = self._odom_for(det, now - since)
            if vw is None:
                keep.append((det, since))
                continue
            verdict = self._answer(det, *vw)
            if verdict in ("done", "lost_landmark"):
                end = verdict
        self.pending = keep
        return end

    def _answer(self, det: Any, v_meas: float, omega_meas: float) -> str:
        cap = Capture(det.pitch, det.range, tuple(det.h), tuple(det.n),
                      tuple(int(x) for x in det.visible))
        ans = host_frame(self.P, self.I, self.X, det.time, cap, v_meas, omega_meas)
        d = self.dds
        self.cmd_writer.write(d.Twist(linear=d.Vector3(x=ans.v_d),
                                      angular=d.Vector3(z=ans.omega_d)))
        self.status_writer.write(d.ServoStatus(
            header=d.Header(det.header.stamp, "base_link"), time=det.time,
            verdict=ans.verdict, mode=ans.mode, v_d=ans.v_d, omega_d=ans.omega_d))
        self.last_time = det.time
        self.answered += 1
        if self.answered == 1:
            _log.info("servo-node: first frame answered (t = %.3f s, %s)", det.time,
                      ans.verdict)
        if self.progress_s > 0 and det.time >= self.next_progress:
            _log.info("servo-node: t = %.2f s, %s %s", det.time, ans.verdict, ans.mode)
            self.next_progress = (det.time // self.progress_s + 1) * self.progress_s
        return ans.verdict

    def run(self, *, wait_robot_s: float = 120.0, idle_s: float = 5.0) -> dict[str, Any]:
        """Answer frames until the servo ends the task (done, lost_landmark) or the robot
        goes away (its detections writer unmatched, or no frame for ``idle_s`` after the
        first); a summary."""
        deadline = time.monotonic() + wait_robot_s
        while not self.det_reader.get_matched_publications():
            if time.monotonic() > deadline:
                raise TimeoutError(f"no robot publishing /camera/detections within "
                                   f"{wait_robot_s:g} s")
            time.sleep(0.05)
        end = None
        why = ""
        last_frame = time.monotonic()
        while end is None:
            n = self.answered
            end = self.step()
            now = time.monotonic()
            if self.answered != n:
                last_frame = now
                continue
            if not self.det_reader.get_matched_publications():
                why = "the robot went away"
                break
            if self.answered and now - last_frame > idle_s:
                why = f"no frame for {idle_s:g} s"
                break
            self.waiter.wait(0.002 if self.pending else 0.05)
        if end is not None:
            why = f"the servo ended the task: {end}"
            self.cmd_writer.wait_for_acks(2_000_000_000)
            self.status_writer.wait_for_acks(2_000_000_000)
        _log.info("servo-node: stopped, %s (%d frames answered)", why, self.answered)
        return {"answered": self.answered, "last_time": float(self.last_time),
                "end": end, "why": why, "rejected": dict(self.rejected)}
