"""A run's record as an MCAP file of ROS 2 messages (Foxglove, ``ros2 bag``).

Topics (``ns`` is empty for one run, ``/lqr``, ``/pfl`` ... when a file holds several runs;
frame names are then prefixed ``lqr/`` ...):

==================================  ===============================  ======================
topic                               type                             rate, content
==================================  ===============================  ======================
``/tf``                             tf2_msgs/TFMessage               record: odom ->
                                                                     base_footprint (x, y,
                                                                     psi), base_footprint
                                                                     -> base_link (z = R,
                                                                     pitch rho about y)
``/tf_static``                      tf2_msgs/TFMessage               once: base_link ->
                                                                     camera_optical_frame
``/markers``                        visualization_msgs/MarkerArray   once: landmark, body,
                                                                     wheels (:mod:`.scene`)
``ns/imu``                          sensor_msgs/Imu                  record: true
                                                                     orientation, body
                                                                     rates (no
                                                                     acceleration: its
                                                                     covariance[0] = -1)
``ns/imu/measured``                 sensor_msgs/Imu                  the record's sensor
                                                                     outputs (info columns
                                                                     rho_meas, rhodot_meas,
                                                                     omega_meas; else the
                                                                     frames' rho_meas)
``ns/odom/measured``                nav_msgs/Odometry                twist of v_meas,
                                                                     omega_meas (no pose)
``ns/joint_states``                 sensor_msgs/JointState           record: wheel angles,
                                                                     rates, applied torques
``ns/odom``                         nav_msgs/Odometry                record: pose and twist
                                                                     of base_footprint
``ns/cmd_vel``                      geometry_msgs/Twist              record: (v_d, omega_d)
                                                                     in force
``ns/wheel_torque_cmd``             std_msgs/Float64MultiArray       record: commanded
                                                                     (tau_l, tau_r) [N m]
``ns/servo/mode``                   std_msgs/String                  frame: ROT, SPIRAL ...
``ns/camera/detections``            std_msgs/Float64MultiArray       frame: (5, 5) rows h,
                                                                     n, hc, nc, visible
``ns/camera/annotations``           foxglove_msgs/ImageAnnotations   frame: the detected
                                                                     dots on the image
``ns/camera/camera_info``           sensor_msgs/CameraInfo           frame
``ns/camera/image``                 sensor_msgs/Image (mono8)        frame, with
                                                                     ``images=True``
==================================  ===============================  ======================

Every message's log time and header stamp is :func:`wipservo.ros.frames.stamp_ns` of its
record's (or frame's) time. The unicycle ("kinematic") plant's input is (v, omega), not
torques: its joint states carry no effort and there is no ``wheel_torque_cmd``.
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__
from ..errors import InputError
from ..sim.result import SimResult
from . import frames as fr
from .cdr import FAST_ENCODERS
from .msgs import msgdef
from .scene import scene_markers

__all__ = ["write_mcap", "MEASURED_STATES", "DETECTION_FIELDS", "MODE_NAMES"]

#: States whose sensor outputs a record may hold as info columns ``<state>_meas``.
MEASURED_STATES = ("rho", "rhodot", "v", "omega")
#: Columns of a detections row (one row per dot).
DETECTION_FIELDS = ("h", "n", "hc", "nc", "visible")
MODE_NAMES = ("ROT", "SPIRAL", "FINAL", "DONE")
_log = logging.getLogger("wipservo")


def _header(ns: int, frame_id: str) -> dict[str, Any]:
    return {"stamp": fr.ros_time(ns), "frame_id": frame_id}


def _vec(x: float, y: float, z: float) -> dict[str, float]:
    return {"x": float(x), "y": float(y), "z": float(z)}


def _quat(q: tuple[float, float, float, float]) -> dict[str, float]:
    return {"x": q[0], "y": q[1], "z": q[2], "w": q[3]}


def _tf(ns: int, parent: str, child: str, xyz: tuple[float, float, float],
        q: tuple[float, float, float, float]) -> dict[str, Any]:
    return {"header": _header(ns, parent), "child_frame_id": child,
            "transform": {"translation": _vec(*xyz), "rotation": _quat(q)}}


def _array(data: np.ndarray, labels: tuple[str, ...]) -> dict[str, Any]:
    """A ``std_msgs/Float64MultiArray`` of a row-major array with labelled dimensions."""
    data = np.asarray(data, dtype=float)
    dims, stride = [], int(data.size)
    for label, size in zip(labels, data.shape, strict=True):
        dims.append({"label": label, "size": int(size), "stride": stride})
        stride //= max(int(size), 1)
    return {"layout": {"dim": dims, "data_offset": 0}, "data": data.ravel().tolist()}


class _Out:
    """Schemas and channels registered once; messages encoded (the fast encoders of
    :mod:`.cdr` where there is one, else ``mcap_ros2``'s) and written with log time =
    publish time = header stamp."""

    def __init__(self, writer: Any) -> None:
        self.w = writer
        self.schemas: dict[str, tuple[int, Any]] = {}
        self.channels: dict[str, int] = {}
        self.counts: dict[str, int] = {}

    def __call__(self, topic: str, datatype: str, msg: dict[str, Any], ns: int) -> None:
        entry = self.schemas.get(datatype)
        if entry is None:
            from mcap_ros2._dynamic import serialize_dynamic

            name = datatype.replace("/", "/msg/")
            text = msgdef(datatype)
            sid = self.w.register_schema(name, "ros2msg", text.encode())
            enc = FAST_ENCODERS.get(datatype) or serialize_dynamic(name, text)[name]
            entry = self.schemas[datatype] = (sid, enc)
        cid = self.channels.get(topic)
        if cid is None:
            cid = self.channels[topic] = self.w.register_channel(topic, "cdr", entry[0])
        seq = self.counts.get(topic, 0)
        self.w.add_message(cid, log_time=int(ns), data=entry[1](msg), publish_time=int(ns),
                           sequence=seq)
        self.counts[topic] = seq + 1


def _robot_geometry(res: SimResult) -> tuple[float, float]:
    robot = res.meta.get("robot") or {}
    try:
        return float(robot["wheel_radius"]), float(robot["track_width"])
    except (KeyError, TypeError, ValueError):
        raise InputError("run record: meta has no robot wheel_radius / track_width") from None


def _camera(res: SimResult) -> dict[str, Any] | None:
    cam = res.meta.get("camera")
    return dict(cam) if isinstance(cam, Mapping) else None


def _image_params(res: SimResult) -> dict[str, Any] | None:
    task = res.meta.get("task")
    img = task.get("image") if isinstance(task, Mapping) else None
    return dict(img) if isinstance(img, Mapping) and img.get("model") == "rendered" else None


def _write_records(out: _Out, res: SimResult, ns_prefix: str, fp: str, every: int) -> None:
    R, W = _robot_geometry(res)
    base_fp, base = fp + fr.BASE_FOOTPRINT, fp + fr.BASE_LINK
    odom = fr.ODOM  # the shared world frame
    torques = tuple(res.input_names) == ("tau_l", "tau_r")
    idx = np.arange(0, len(res.t), every)
    stamps = fr.stamp_ns(res.t[idx])
    s = res.states[idx]
    dl, dr = fr.wheel_rates(s[:, 4], s[:, 5], R, W)
    zero9, no_acc = [0.0] * 9, [-1.0] + [0.0] * 8
    joints = [fp + j for j in fr.WHEEL_JOINTS]
    for k, i in enumerate(idx):
        ns = int(stamps[k])
        x, y, psi, rho, v, om, rd, thl, thr = (float(c) for c in s[k])
        out("/tf", "tf2_msgs/TFMessage", {"transforms": [
            _tf(ns, odom, base_fp, (x, y, 0.0), fr.quat_yaw(psi)),
            _tf(ns, base_fp, base, (0.0, 0.0, R), fr.quat_pitch(rho))]}, ns)
        q = _quat(fr.quat_yaw_pitch(psi, rho))
        out(f"{ns_prefix}/imu", "sensor_msgs/Imu", {
            "header": _header(ns, base), "orientation": q, "orientation_covariance": zero9,
            "angular_velocity": _vec(*fr.body_rates(rho, om, rd)),
            "angular_velocity_covariance": zero9, "linear_acceleration": _vec(0, 0, 0),
            "linear_acceleration_covariance": no_acc}, ns)
        u = res.u[i]
        out(f"{ns_prefix}/joint_states", "sensor_msgs/JointState", {
            "header": _header(ns, base), "name": joints, "position": [thl, thr],
            "velocity": [float(dl[k]), float(dr[k])],
            "effort": [float(u[0]), float(u[1])] if torques else []}, ns)
        out(f"{ns_prefix}/odom", "nav_msgs/Odometry", {
            "header": _header(ns, odom), "child_frame_id": base_fp,
            "pose": {"pose": {"position": _vec(x, y, 0.0), "orientation": _quat(
                fr.quat_yaw(psi))}, "covariance": [0.0] * 36},
            "twist": {"twist": {"linear": _vec(v, 0.0, 0.0), "angular": _vec(0.0, 0.0, om)},
                      "covariance": [0.0] * 36}}, ns)
        ref = res.ref[i]
        out(f"{ns_prefix}/cmd_vel", "geometry_msgs/Twist", {
            "linear": _vec(ref[0], 0.0, 0.0), "angular": _vec(0.0, 0.0, ref[1])}, ns)
        if torques:
            out(f"{ns_prefix}/wheel_torque_cmd", "std_msgs/Float64MultiArray",
                _array(res.u_cmd[i], ("wheel",)), ns)
    _write_measured(out, res, idx, ns_prefix, fp)


def _measured(res: SimResult, idx: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """(times, {state name: measured series}) of the run's sensor outputs: the record's
    measured state (``SimResult.measured``: what the balance controller read, at the kept
    records; the first rows are nan before the first control tick), else info columns
    ``<state>_meas``, else the frames' ``rho_meas``."""
    if res.measured is not None and len(res.measured):
        names = res.state_names
        rec = {n: res.measured[idx, names.index(n)] for n in MEASURED_STATES if n in names}
        return res.t[idx], rec
    rec = {k[:-5]: res.info[k][idx] for k in res.info if k.endswith("_meas")
           and k[:-5] in MEASURED_STATES}
    if rec:
        return res.t[idx], rec
    if "rho_meas" in res.frames and len(res.frames.get("t", ())):
        return res.frames["t"], {"rho": res.frames["rho_meas"]}
    return res.t[:0], {}


def _write_measured(out: _Out, res: SimResult, idx: np.ndarray, ns_prefix: str,
                    fp: str) -> None:
    """``imu/measured`` (pitch; body rates where rhodot and omega are measured) and
    ``odom/measured`` (twist, where v and omega are measured)."""
    tt, m = _measured(res, idx)
    if not m:
        return
    base, base_fp = fp + fr.BASE_LINK, fp + fr.BASE_FOOTPRINT
    absent = [-1.0] + [0.0] * 8
    cov = [0.0] * 9
    cov[8] = 1e6  # heading not measured: yaw 0 with a huge variance
    has_rates = "rhodot" in m and "omega" in m
    for k, ns in enumerate(int(s) for s in fr.stamp_ns(tt)):
        rho = float(m["rho"][k]) if "rho" in m else None
        if rho is not None or has_rates:
            rates = (fr.body_rates(rho or 0.0, float(m["omega"][k]), float(m["rhodot"][k]))
                     if has_rates else (0.0, 0.0, 0.0))
            out(f"{ns_prefix}/imu/measured", "sensor_msgs/Imu", {
                "header": _header(ns, base),
                "orientation": _quat(fr.quat_pitch(rho if rho is not None else 0.0)),
                "orientation_covariance": cov if rho is not None else absent,
                "angular_velocity": _vec(*rates),
                "angular_velocity_covariance": [0.0] * 9 if has_rates else absent,
                "linear_acceleration": _vec(0, 0, 0),
                "linear_acceleration_covariance": absent}, ns)
        if "v" in m and "omega" in m:
            big = [0.0] * 36
            for i in range(3):  # no pose: its variance huge
                big[7 * i] = big[21 + 7 * i] = 1e6
            out(f"{ns_prefix}/odom/measured", "nav_msgs/Odometry", {
                "header": _header(ns, fr.ODOM), "child_frame_id": base_fp,
                "pose": {"pose": {"position": _vec(0, 0, 0), "orientation": _quat(
                    (0.0, 0.0, 0.0, 1.0))}, "covariance": big},
                "twist": {"twist": {"linear": _vec(float(m["v"][k]), 0, 0),
                                    "angular": _vec(0, 0, float(m["omega"][k]))},
                          "covariance": [0.0] * 36}}, ns)


def _camera_info(ns: int, frame_id: str, cam: dict[str, Any], img: dict[str, Any] | None
                 ) -> dict[str, Any]:
    lam = float(cam["focal_px"])
    w, h = int(cam["width_px"]), int(cam["height_px"])
    cx = float(cam["cx"]) if cam.get("cx") is not None else w / 2.0
    cy = float(cam["cy"]) if cam.get("cy") is not None else h / 2.0
    k1 = float(img.get("k1", 0.0)) if img else 0.0
    k2 = float(img.get("k2", 0.0)) if img else 0.0
    return {"header": _header(ns, frame_id), "height": h, "width": w,
            "distortion_model": "plumb_bob", "d": [k1, k2, 0.0, 0.0, 0.0],
            "k": [lam, 0.0, cx, 0.0, lam, cy, 0.0, 0.0, 1.0],
            "r": [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            "p": [lam, 0.0, cx, 0.0, 0.0, lam, cy, 0.0, 0.0, 0.0, 1.0, 0.0],
            "binning_x": 0, "binning_y": 0,
            "roi": {"x_offset": 0, "y_offset": 0, "height": 0, "width": 0,
                    "do_rectify": False}}


def _pixel(h: float, n: float, lam: float, cx: float, cy: float, k1: float, k2: float
           ) -> tuple[float, float]:
    """Image position (column, row) of undistorted coordinates (h, n) [px]."""
    from ..vision.render import distort_point

    xd, yd = distort_point(h / lam, n / lam, k1, k2)
    return cx + lam * xd, cy + lam * yd


def _write_frames(out: _Out, res: SimResult, ns_prefix: str, fp: str, images: bool) -> None:
    ft = res.frames.get("t")
    if ft is None or len(ft) == 0:
        return
    stamps = fr.stamp_ns(ft)
    if "mode" in res.frames:
        for ns, m in zip(stamps, res.frames["mode"], strict=True):
            name = MODE_NAMES[int(m)] if math.isfinite(m) and 0 <= m < len(MODE_NAMES) else (
                "NONE")
            out(f"{ns_prefix}/servo/mode", "std_msgs/String", {"data": name}, int(ns))
    n_dots = sum(1 for i in range(10) if f"h{i}" in res.frames)
    cam = _camera(res)
    if n_dots == 0:
        return
    det = np.empty((len(ft), n_dots, len(DETECTION_FIELDS)))
    for i in range(n_dots):
        det[:, i, 0], det[:, i, 1] = res.frames[f"h{i}"], res.frames[f"n{i}"]
        det[:, i, 2], det[:, i, 3] = res.frames[f"hc{i}"], res.frames[f"nc{i}"]
        det[:, i, 4] = np.isfinite(det[:, i, 0]) & np.isfinite(det[:, i, 1])
    optical = fp + fr.CAMERA_OPTICAL
    img = _image_params(res)
    render = None
    if images and img is not None and cam is not None:
        render = _renderer(res, cam, img)
    elif images:
        _log.info("no /camera/image: the run's camera is not rendered "
                  "(camera.image.model = points)")
    for j, ns in enumerate(int(s) for s in stamps):
        out(f"{ns_prefix}/camera/detections", "std_msgs/Float64MultiArray",
            _array(det[j], ("dot", "field")), ns)
        if cam is None:
            continue
        info = _camera_info(ns, optical, cam, img)
        out(f"{ns_prefix}/camera/camera_info", "sensor_msgs/CameraInfo", info, ns)
        lam, cx, cy = info["k"][0], info["k"][2], info["k"][5]
        circles = []
        for i in range(n_dots):
            if det[j, i, 4]:
                col, row = _pixel(det[j, i, 0], det[j, i, 1], lam, cx, cy, *info["d"][:2])
                circles.append({"timestamp": fr.ros_time(ns), "position": {"x": col, "y": row},
                                "diameter": 12.0, "thickness": 2.0,
                                "fill_color": {"r": 0.0, "g": 0.0, "b": 0.0, "a": 0.0},
                                "outline_color": {"r": 1.0, "g": 0.2, "b": 0.2, "a": 1.0}})
        out(f"{ns_prefix}/camera/annotations", "foxglove_msgs/ImageAnnotations",
            {"circles": circles, "points": [], "texts": []}, ns)
        if render is not None:
            pix = render(float(ft[j]), j)
            out(f"{ns_prefix}/camera/image", "sensor_msgs/Image", {
                "header": _header(ns, optical), "height": int(pix.shape[0]),
                "width": int(pix.shape[1]), "encoding": "mono8", "is_bigendian": 0,
                "step": int(pix.shape[1]), "data": pix.tobytes()}, ns)


def _renderer(res: SimResult, cam: dict[str, Any], img: dict[str, Any]) -> Any:
    """``render(t, j)``: the rendered camera image (uint8) at the record nearest to t."""
    from ..params import CameraParams, ImageParams, LandmarkParams, WIPParams
    from ..sim.view import render_view

    robot = WIPParams.from_dict(res.meta["robot"])
    camera = CameraParams.from_dict(cam)
    landmark = LandmarkParams.from_dict(res.meta["task"]["landmark"])
    image = ImageParams.from_dict(img)

    def render(t: float, j: int) -> np.ndarray:
        k = int(np.clip(np.searchsorted(res.t, t), 0, len(res.t) - 1))
        if k > 0 and abs(res.t[k - 1] - t) < abs(res.t[k] - t):
            k -= 1
        return render_view(res.states[k], robot=robot, camera=camera, landmark=landmark,
                           image=image, seed=j, noise=True)

    return render


def write_mcap(runs: SimResult | Mapping[str, SimResult], path: str | Path, *,
               images: bool = False, every: int = 1) -> dict[str, int]:
    """Write one run (or several, by name) as an MCAP file of ROS 2 messages.

    Parameters
    ----------
    runs : SimResult or mapping of str to SimResult
        One run, or named runs (topics ``/<name>/...``, frames ``<name>/...``).
    path : path
        The ``.mcap`` file (written atomically, zstd-compressed chunks).
    images : bool
        Also render ``/camera/image`` for each frame of a run with the rendered camera
        (slow: one full image a frame). The images are rendered again from the recorded
        state (noise from a stream seeded with the frame index), not the loop's own pixels.
    every : int
        Keep every ``every``-th record row (frames are always all kept).

    Returns
    -------
    dict of str to int
        Messages written per topic.
    """
    from mcap.writer import CompressionType, Writer

    from .._atomic import atomic_path

    if isinstance(every, bool) or not isinstance(every, int) or every < 1:
        raise InputError(f"every = {every!r}: expected an integer >= 1")
    named = {"": runs} if isinstance(runs, SimResult) else dict(runs)
    path = Path(path)
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        writer = Writer(fh, compression=CompressionType.ZSTD)
        writer.start(profile="ros2", library=f"wipservo {__version__}")
        out = _Out(writer)
        statics = []
        for name, res in named.items():
            ns_prefix, fp = (f"/{name}", f"{name}/") if name else ("", "")
            cam = _camera(res)
            if cam is not None and len(res.t):
                statics.append(_tf(int(fr.stamp_ns(res.t[0])), fp + fr.BASE_LINK,
                                   fp + fr.CAMERA_OPTICAL,
                                   (0.0, 0.0, float(cam["mount_height"])),
                                   fr.OPTICAL_IN_BASE))
        t0 = min((int(fr.stamp_ns(r.t[0])) for r in named.values() if len(r.t)),
                 default=fr.EPOCH_NS)
        if statics:
            out("/tf_static", "tf2_msgs/TFMessage", {"transforms": statics}, t0)
        markers: list[dict[str, Any]] = []
        for k, (name, res) in enumerate(named.items()):
            if "robot" in res.meta:
                markers += scene_markers(res.meta, t0, f"{name}/" if name else "",
                                         landmark=k == 0)["markers"]
        if markers:
            out("/markers", "visualization_msgs/MarkerArray", {"markers": markers}, t0)
        for name, res in named.items():
            ns_prefix, fp = (f"/{name}", f"{name}/") if name else ("", "")
            _write_records(out, res, ns_prefix, fp, every)
            _write_frames(out, res, ns_prefix, fp, images)
            writer.add_metadata(f"wipservo{ns_prefix.replace('/', '.')}", {
                "status": res.status, "message": res.message,
                "epoch_ns": str(fr.EPOCH_NS), "meta": json.dumps(res.meta, default=str)})
        writer.finish()
    return dict(out.counts)
