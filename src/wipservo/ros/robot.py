"""The simulated robot of the bridge (``wipservo robot``, ``docs/robot.md``).

The robot process runs the closed loop's tick (:func:`wipservo.sim.episode.tick`,
interpreted) of the assembled annulus run with its own reference source: at each camera
frame it captures the frame (:func:`wipservo.ros.frame_split.capture`), publishes the
frame's observation (``/clock``, ``/imu``, ``/joint_states``, ``/odom``,
``/camera/detections``) and applies the servo node's ``/cmd_vel`` Twist. The plant, the
sensors and the balance controller at its own rate stay on the robot.

Modes:

* ``lockstep``: the simulated clock (published on ``/clock``, as ROS's ``use_sim_time``)
  waits at each frame for the servo node's answer to it (a ``/servo/status`` naming the
  frame and a ``/cmd_vel`` Twist with the same command), so the bridged run computes the
  bits of the in-process run;
* ``realtime``: the clock follows the wall clock (times ``speed``); a Twist applies when
  it arrives and is held; a frame whose answer has not come by the next frame is
  *missed*; command latency is the wall time from writing a frame's detections to
  taking its answer.

Safety: a watchdog (no valid Twist for ``watchdog_s`` of wall time: the reference
becomes (0, 0), the balance controller stops the robot and balances it in place, one log
line; commands that return resume the task, in lockstep from the next frame); every
received message passes :func:`wipservo.ros.dds.validate` and a rejected one is logged
and never acted on.
"""

from __future__ import annotations

import logging
import math
import statistics
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import InputError
from ..sim import layout as lay
from ..sim.episode import end_message, init_state, new_records, tick
from ..sim.result import SimResult
from ..sim.simulator import result_from_arrays
from ..sim.stages import frame_row, judge_goal
from .bridge import OBSERVATION_TOPICS, TaskSetup, observation_messages
from .frame_split import Capture, capture, host_frame

__all__ = ["RobotOptions", "RobotLoop", "run_split_in_process", "STANDSTILL"]

_log = logging.getLogger("wipservo.ros")
MODES = ("lockstep", "realtime")
#: |v| [m/s] and |omega| [rad/s] below which the robot counts as stopped (the default
#: goal judge's rest bounds).
STANDSTILL = (0.02, 0.04)


@dataclass(frozen=True)
class RobotOptions:
    """How the robot process runs.

    Parameters
    ----------
    mode : {"lockstep", "realtime"}
    watchdog_s : float
        Wall seconds without a valid command after which the robot stops and balances.
    speed : float
        Simulated seconds per wall second in real-time mode (and while the watchdog
        holds the robot in lockstep mode).
    wait_host_s : float
        Wall seconds to wait for a servo node's first answer before giving up.
    v_max, omega_max : float
        The largest accepted |linear.x| [m/s] and |angular.z| [rad/s].
    """

    mode: str = "lockstep"
    watchdog_s: float = 0.5
    speed: float = 1.0
    wait_host_s: float = 120.0
    v_max: float = 2.0
    omega_max: float = 4.0

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise InputError(f"mode = {self.mode!r}: allowed {', '.join(MODES)}")
        for name in ("watchdog_s", "speed", "wait_host_s", "v_max", "omega_max"):
            val = getattr(self, name)
            if not (isinstance(val, int | float) and math.isfinite(val) and val > 0):
                raise InputError(f"{name} = {val!r}: allowed a number > 0")


def _new_run(setup: TaskSetup) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    ep = setup.episode
    X = init_state(ep.P, ep.I, setup.state0, setup.config.seed)
    rec, frames = new_records(ep.P, ep.I)
    rng = np.random.default_rng(setup.config.seed)
    for obj in (setup.plant, setup.controller):
        if hasattr(obj, "reset"):
            obj.reset()
    setup.source.reset(rng)
    return X, rec, frames


def _result(setup: TaskSetup, X: np.ndarray, rec: np.ndarray, frames: np.ndarray,
            extra: dict[str, Any]) -> SimResult:
    ep = setup.episode
    Xm = X.copy()
    Xm[lay.X_FMEAS + 4] = 0.0  # the theta estimate is the servo node's: no remark on it
    msg = end_message(ep.P, ep.I, Xm, setup.config.duration, ep.input_names)
    meta = dict(setup.meta, **extra)
    res = result_from_arrays(ep, X, rec, frames, setup.config, meta, setup.plant,
                             message=msg)
    res.meta.setdefault("engine", "python")
    return res


def _verdict_code(P: np.ndarray, X: np.ndarray, verdict: str) -> int:
    """The run's status code after the servo's verdict on a frame (the robot judges a
    DONE on its true state, as the in-process end rule does)."""
    if verdict == "done":
        return judge_goal(P, X)
    if verdict == "lost_landmark":
        X[lay.X_DVALUE] = X[lay.X_FMEAS + 1]
        return lay.ST_LOST
    return lay.ST_RUNNING


def _tick_loop(setup: TaskSetup, X: np.ndarray, rec: np.ndarray, frames: np.ndarray,
               hooks: list[Any], before_tick: Any = None, after_tick: Any = None) -> int:
    ep = setup.episode
    code = lay.ST_RUNNING
    while code == lay.ST_RUNNING:
        if before_tick is not None:
            before_tick()
        nfr = int(X[lay.X_NFR])
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            code = tick(ep.P, ep.I, X, rec, frames, True, *hooks)
        if int(X[lay.X_NFR]) != nfr:
            frame_row(X, frames[nfr], frames[nfr, 0], -2)
        if after_tick is not None:
            after_tick()
    return code


def run_split_in_process(setup: TaskSetup) -> SimResult:
    """The split loop without DDS: the robot's half and the servo node's half
    (:mod:`wipservo.ros.frame_split`) called in turn in one process (a reference for the
    bridge, and the check that the split itself keeps the bits)."""
    X, rec, frames = _new_run(setup)
    ep = setup.episode
    P, I = ep.P, ep.I
    HX = init_state(P, I, np.zeros(9), setup.config.seed)  # the host's own memory

    def frame(t: float, X: np.ndarray) -> tuple[float, float, int]:
        cap = capture(P, I, X, t, ep.hooks[5])
        ans = host_frame(P, I, HX, t, cap, float(X[lay.X_MEAS + 4]),
                         float(X[lay.X_MEAS + 5]))
        X[lay.X_REF], X[lay.X_REF + 1] = ans.v_d, ans.omega_d
        return ans.v_d, ans.omega_d, _verdict_code(P, X, ans.verdict)

    hooks = list(ep.hooks)
    hooks[2] = frame
    _tick_loop(setup, X, rec, frames, hooks)
    return _result(setup, X, rec, frames, {"bridge": "in-process split"})


@dataclass
class _Stats:
    frames: int = 0
    answered: int = 0
    missed: int = 0
    applied: int = 0
    latencies: list[float] = field(default_factory=list)
    rejected: dict[str, int] = field(default_factory=dict)
    max_lag: float = 0.0
    watchdog: list[dict[str, Any]] = field(default_factory=list)


class RobotLoop:
    """The robot process on DDS (see the module docstring).

    Parameters
    ----------
    setup : TaskSetup
        The assembled run (:func:`wipservo.ros.bridge.setup_from_scenario`).
    node : wipservo.ros.dds.Participant
        The DDS participant (domain, configuration, remapping).
    options : RobotOptions
    """

    def __init__(self, setup: TaskSetup, node: Any, options: RobotOptions) -> None:
        from . import dds

        self.dds = dds
        self.setup, self.node, self.opt = setup, node, options
        self.limits = dds.TwistLimits(options.v_max, options.omega_max)
        qos = dds.qos_default(depth=50)
        self.writers = {tp: node.publisher(tp, qos=qos) for tp in OBSERVATION_TOPICS}
        self.cmd_reader = node.subscriber("/cmd_vel", qos=qos)
        self.status_reader = node.subscriber("/servo/status", qos=qos)
        self.waiter = dds.Waiter(node, [self.cmd_reader, self.status_reader])
        self.stats = _Stats()
        self.held = (0.0, 0.0)
        self.watchdog_on = False
        self.twists: list[tuple[float, float]] = []   # accepted (v, w), newest last
        self.answers: dict[float, Any] = {}           # frame time -> ServoStatus
        self.published: dict[float, float] = {}       # frame time -> wall time written
        self.answered: set[float] = set()
        self.verdict: str | None = None
        self.last_frame_t: float | None = None

    def _now_t(self) -> float:
        return float(self.X[lay.X_K] * self.setup.episode.P[lay.P_DT])

    # ------------------------------------------------------------------ messages
    def _take(self, reader: Any, topic: str, cls: type, limits: Any = None) -> list[Any]:
        out = []
        for m in reader.take(N=200):
            if self.dds.is_lifecycle(m):
                continue
            reason = self.dds.validate(m, cls, limits)
            if reason is not None:
                self.stats.rejected[topic] = self.stats.rejected.get(topic, 0) + 1
                _log.warning("rejected a message on %s: %s", topic, reason)
                continue
            out.append(m)
        return out

    def _poll(self, now: float) -> None:
        """Take the commands and answers that arrived; in real-time mode a new command
        applies at once; a command ends a watchdog stop."""
        new = self._take(self.cmd_reader, "/cmd_vel", self.dds.Twist, self.limits)
        if new:
            self.twists.extend((tw.linear.x, tw.angular.z) for tw in new)
            del self.twists[:-100]
            self.last_cmd_wall = now
            if self.watchdog_on:
                self._resume()
            if self.opt.mode == "realtime":
                self.held = self.twists[-1]
                self.X[lay.X_REF], self.X[lay.X_REF + 1] = self.held
                self.t_last_cmd = self._now_t()
                self.stats.applied += len(new)
        for stt in self._take(self.status_reader, "/servo/status", self.dds.ServoStatus):
            sent = self.published.get(stt.time)
            if sent is None or stt.time in self.answered:
                continue  # not a frame of this run, or answered twice
            self.answered.add(stt.time)
            self.answers[stt.time] = stt
            self.stats.answered += 1
            self.stats.latencies.append(now - sent)
            if self.opt.mode == "realtime" and stt.verdict in ("done", "lost_landmark"):
                self.verdict = stt.verdict

    def _check_watchdog(self, now: float) -> None:
        """Real time: ``watchdog_s`` of the robot's clock since the last command;
        lockstep (the clock waits): wall seconds."""
        if self.watchdog_on:
            return
        t = self._now_t()
        since = (t - self.t_last_cmd if self.opt.mode == "realtime"
                 else now - self.last_cmd_wall)
        if since <= self.opt.watchdog_s:
            return
        X = self.X
        self.watchdog_on = True
        self.held = (0.0, 0.0)
        X[lay.X_REF], X[lay.X_REF + 1] = 0.0, 0.0
        if self.opt.mode == "lockstep":
            self._anchor(now)  # from here the clock follows the wall clock
        self.stats.watchdog.append({
            "t_trigger": t, "t_last_command": self.t_last_cmd,
            "since_command_s": since, "clock": "robot" if self.opt.mode == "realtime"
            else "wall", "t_standstill": None,
            "max_abs_rho_after": abs(float(X[lay.X_S + 3])), "t_resumed": None})
        _log.warning("watchdog: no valid command on /cmd_vel for %.3f s (t = %.3f s): "
                     "stopping, balancing in place", since, t)

    def _resume(self) -> None:
        t = self._now_t()
        self.watchdog_on = False
        self.stats.watchdog[-1]["t_resumed"] = t
        _log.warning("commands resumed on /cmd_vel at t = %.3f s", t)

    def _anchor(self, now: float) -> None:
        self.wall0 = now
        self.t0 = self._now_t()

    # ------------------------------------------------------------------ the frame
    def _publish(self, t: float, cap: Capture) -> None:
        msgs = observation_messages(t, self.X, self.setup.episode.P, cap, self.setup.robot)
        for topic in OBSERVATION_TOPICS[:-1]:
            self.writers[topic].write(msgs[topic])
        self.published[t] = time.monotonic()  # the latency counts from here
        self.writers["/camera/detections"].write(msgs["/camera/detections"])  # the trigger
        if len(self.published) > 500:
            for old in list(self.published)[:-400]:
                self.published.pop(old)
                self.answered.discard(old)
        self._last_msgs = msgs

    def _republish(self) -> None:
        for topic in OBSERVATION_TOPICS:
            self.writers[topic].write(self._last_msgs[topic])

    def _frame(self, t: float, X: np.ndarray) -> tuple[float, float, int]:
        ep = self.setup.episode
        st = self.stats
        if self.last_frame_t is not None and self.last_frame_t not in self.answered:
            st.missed += 1  # its answer did not come before this frame
        cap = capture(ep.P, ep.I, X, t, ep.hooks[5])
        self._publish(t, cap)
        st.frames += 1
        self.last_frame_t = t
        if self.opt.mode == "lockstep":
            if self.watchdog_on:
                self._poll(time.monotonic())
            if not self.watchdog_on:
                v, w, verdict = self._await(t)
                if verdict is not None:
                    self.held = (v, w)
                    X[lay.X_REF], X[lay.X_REF + 1] = v, w
                    return v, w, _verdict_code(ep.P, X, verdict)
            return 0.0, 0.0, lay.ST_RUNNING
        v, w = self.held
        code = _verdict_code(ep.P, X, self.verdict) if self.verdict else lay.ST_RUNNING
        return v, w, code

    def _await(self, t: float) -> tuple[float, float, str | None]:
        """Lockstep: wait for the answer to frame ``t`` (its status and a Twist with its
        command); (0, 0, None) when the watchdog fires instead."""
        last_send = time.monotonic()
        while True:
            now = time.monotonic()
            self._poll(now)
            ans = self.answers.get(t)
            if ans is not None:
                for i in range(len(self.twists) - 1, -1, -1):
                    v, w = self.twists[i]
                    if v == ans.v_d and w == ans.omega_d:
                        del self.twists[:i + 1]
                        self.answers.clear()
                        self.t_last_cmd = t
                        self.stats.applied += 1
                        return v, w, ans.verdict
            self._check_watchdog(now)
            if self.watchdog_on:
                return 0.0, 0.0, None
            if now - last_send > min(0.25, self.opt.watchdog_s / 2):
                self._republish()  # for a servo node that (re)started since
                last_send = now
            self.waiter.wait(0.01)

    # ------------------------------------------------------------------ running
    def _wait_host(self) -> None:
        """Until a servo node's reader and writer are matched (discovery)."""
        deadline = time.monotonic() + self.opt.wait_host_s
        det = self.writers["/camera/detections"]
        while not (det.get_matched_subscriptions()
                   and self.cmd_reader.get_matched_publications()):
            if time.monotonic() > deadline:
                raise TimeoutError(f"no servo node matched /camera/detections and /cmd_vel "
                                   f"within {self.opt.wait_host_s:g} s")
            time.sleep(0.05)

    def _before_tick(self) -> None:
        """Real time (and a watchdog stop in lockstep): poll, and wait for the tick's
        wall time."""
        if self.opt.mode == "lockstep" and not self.watchdog_on:
            return
        t = self._now_t()
        while True:
            now = time.monotonic()
            self._poll(now)
            self._check_watchdog(now)
            if self.opt.mode == "lockstep" and not self.watchdog_on:
                return
            due = self.wall0 + (t - self.t0) / self.opt.speed
            if now >= due:
                self.stats.max_lag = max(self.stats.max_lag, now - due)
                return
            self.waiter.wait(min(due - now, 0.005))  # woken by a command

    def _after_tick(self) -> None:
        wd = self.stats.watchdog
        if not wd or wd[-1]["t_resumed"] is not None:
            return
        X = self.X
        ev = wd[-1]
        ev["max_abs_rho_after"] = max(ev["max_abs_rho_after"], abs(float(X[lay.X_S + 3])))
        if ev["t_standstill"] is None and abs(X[lay.X_S + 4]) < STANDSTILL[0] and \
                abs(X[lay.X_S + 5]) < STANDSTILL[1]:
            ev["t_standstill"] = self._now_t()
            _log.warning("watchdog: at rest at t = %.3f s, balancing in place (|rho| at "
                         "most %.3f rad since the stop)", ev["t_standstill"],
                         ev["max_abs_rho_after"])

    def run(self) -> tuple[SimResult, dict[str, Any]]:
        """Wait for a servo node, run the task to its end; the result and the run's
        bridge summary (:meth:`summary` plus status, message, t_end)."""
        setup = self.setup
        self.X, rec, frames = _new_run(setup)
        self._wait_host()
        now = time.monotonic()
        self.last_cmd_wall = now  # the watchdog counts from the start
        self.t_last_cmd = 0.0
        self._anchor(now)
        hooks = list(setup.episode.hooks)
        hooks[2] = self._frame
        _tick_loop(setup, self.X, rec, frames, hooks, self._before_tick, self._after_tick)
        summary = self.summary()
        res = _result(setup, self.X, rec, frames, {"bridge": summary})
        summary.update(status=res.status, message=res.message, t_end=res.t_end)
        return res, summary

    def summary(self) -> dict[str, Any]:
        """Frames, answers, missed frames, latency (ms: median, p99, max), rejections,
        watchdog events."""
        st = self.stats
        lat = sorted(1e3 * x for x in st.latencies)
        lat_d: dict[str, Any] = {"n": len(lat)}
        if lat:
            p99 = lat[min(len(lat) - 1, math.ceil(0.99 * len(lat)) - 1)]
            lat_d.update(median=statistics.median(lat), p99=p99, max=lat[-1])
        return {"mode": self.opt.mode, "speed": self.opt.speed,
                "watchdog_s": self.opt.watchdog_s, "frames": st.frames,
                "answered": st.answered, "missed_frames": st.missed,
                "commands_applied": st.applied, "latency_ms": lat_d,
                "max_lag_ms": 1e3 * st.max_lag, "rejected": dict(st.rejected),
                "watchdog": list(st.watchdog)}
