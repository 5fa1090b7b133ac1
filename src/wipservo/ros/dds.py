"""ROS 2 message types on Cyclone DDS, without a ROS installation (issue 22, the bridge's
foundation).

A ROS 2 node using ``rmw_cyclonedds_cpp`` talks to these types and topics as to any
ROS 2 node's, because the wire names are ROS 2's (``docs/ros2.md``):

* type names ``<pkg>::msg::dds_::<Type>_`` (``geometry_msgs::msg::dds_::Twist_``), fields
  named and ordered as in the ``.msg`` files (:mod:`wipservo.ros.msgs`), final
  extensibility, plain CDR (XCDR1) representation;
* topic names ``rt/<name>`` for the ROS topic ``/<name>`` (:func:`dds_topic`), each
  remappable (``remap={"/cmd_vel": "/robot/cmd_vel"}``);
* QoS profiles as ROS 2's :func:`qos_default` (reliable, keep last 10, volatile) and
  :func:`qos_sensor_data` (best effort, keep last 5, volatile).

:func:`loopback_config` confines a domain to the loopback interface (no multicast,
unicast discovery on 127.0.0.1), for tests and single-machine use; :func:`unique_domain_id`
keeps concurrent tests apart. :func:`validate` is the gate every received message passes:
a wrong type, a non-finite number or an out-of-range value is rejected with a reason,
which :func:`accept` logs (logger ``wipservo.ros``).
"""

# no `from __future__ import annotations`: cyclonedds reads the field types at runtime
import dataclasses
import itertools
import logging
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from cyclonedds.core import Policy, Qos
from cyclonedds.domain import Domain, DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import array, float64, int32, sequence, uint8, uint32
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration

from ..errors import InputError

__all__ = ["Time", "Header", "Vector3", "Point", "Quaternion", "Pose", "PoseWithCovariance",
           "Twist", "TwistWithCovariance", "Imu", "JointState", "Odometry", "Image", "Clock",
           "ROS_TYPES", "TOPIC_TYPES", "ros_type_name", "dds_topic", "qos_default",
           "qos_sensor_data", "loopback_config", "unique_domain_id", "validate", "accept",
           "TwistLimits", "IMAGE_ENCODINGS", "Participant", "LandmarkDetections",
           "ServoStatus", "SERVO_VERDICTS", "time_msg", "Waiter"]

_log = logging.getLogger("wipservo.ros")


def _t(pkg: str, name: str) -> str:
    return f"{pkg}::msg::dds_::{name}_"


@dataclass
class Time(IdlStruct, typename=_t("builtin_interfaces", "Time")):
    """``builtin_interfaces/Time``: seconds and nanoseconds (< 1e9) since the epoch."""

    sec: int32 = 0
    nanosec: uint32 = 0


@dataclass
class Header(IdlStruct, typename=_t("std_msgs", "Header")):
    """``std_msgs/Header``."""

    stamp: Time = field(default_factory=Time)
    frame_id: str = ""


@dataclass
class Vector3(IdlStruct, typename=_t("geometry_msgs", "Vector3")):
    """``geometry_msgs/Vector3``."""

    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@dataclass
class Point(IdlStruct, typename=_t("geometry_msgs", "Point")):
    """``geometry_msgs/Point`` [m]."""

    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@dataclass
class Quaternion(IdlStruct, typename=_t("geometry_msgs", "Quaternion")):
    """``geometry_msgs/Quaternion`` (x, y, z, w)."""

    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0
    w: float64 = 1.0


@dataclass
class Pose(IdlStruct, typename=_t("geometry_msgs", "Pose")):
    """``geometry_msgs/Pose``."""

    position: Point = field(default_factory=Point)
    orientation: Quaternion = field(default_factory=Quaternion)


def _zeros(n: int) -> Any:
    return field(default_factory=lambda: [0.0] * n)


@dataclass
class PoseWithCovariance(IdlStruct, typename=_t("geometry_msgs", "PoseWithCovariance")):
    """``geometry_msgs/PoseWithCovariance``."""

    pose: Pose = field(default_factory=Pose)
    covariance: array[float64, 36] = _zeros(36)


@dataclass
class Twist(IdlStruct, typename=_t("geometry_msgs", "Twist")):
    """``geometry_msgs/Twist``: linear [m/s] and angular [rad/s] velocity."""

    linear: Vector3 = field(default_factory=Vector3)
    angular: Vector3 = field(default_factory=Vector3)


@dataclass
class TwistWithCovariance(IdlStruct, typename=_t("geometry_msgs", "TwistWithCovariance")):
    """``geometry_msgs/TwistWithCovariance``."""

    twist: Twist = field(default_factory=Twist)
    covariance: array[float64, 36] = _zeros(36)


@dataclass
class Imu(IdlStruct, typename=_t("sensor_msgs", "Imu")):
    """``sensor_msgs/Imu`` (a covariance with element 0 = -1: that quantity is absent)."""

    header: Header = field(default_factory=Header)
    orientation: Quaternion = field(default_factory=Quaternion)
    orientation_covariance: array[float64, 9] = _zeros(9)
    angular_velocity: Vector3 = field(default_factory=Vector3)
    angular_velocity_covariance: array[float64, 9] = _zeros(9)
    linear_acceleration: Vector3 = field(default_factory=Vector3)
    linear_acceleration_covariance: array[float64, 9] = _zeros(9)


@dataclass
class JointState(IdlStruct, typename=_t("sensor_msgs", "JointState")):
    """``sensor_msgs/JointState``: rad, rad/s, N m per named joint."""

    header: Header = field(default_factory=Header)
    name: sequence[str] = field(default_factory=list)
    position: sequence[float64] = field(default_factory=list)
    velocity: sequence[float64] = field(default_factory=list)
    effort: sequence[float64] = field(default_factory=list)


@dataclass
class Odometry(IdlStruct, typename=_t("nav_msgs", "Odometry")):
    """``nav_msgs/Odometry``."""

    header: Header = field(default_factory=Header)
    child_frame_id: str = ""
    pose: PoseWithCovariance = field(default_factory=PoseWithCovariance)
    twist: TwistWithCovariance = field(default_factory=TwistWithCovariance)


@dataclass
class Image(IdlStruct, typename=_t("sensor_msgs", "Image")):
    """``sensor_msgs/Image``."""

    header: Header = field(default_factory=Header)
    height: uint32 = 0
    width: uint32 = 0
    encoding: str = ""
    is_bigendian: uint8 = 0
    step: uint32 = 0
    data: sequence[uint8] = field(default_factory=list)


@dataclass
class Clock(IdlStruct, typename=_t("rosgraph_msgs", "Clock")):
    """``rosgraph_msgs/Clock`` (topic ``/clock``: the simulated time of ``use_sim_time``)."""

    clock: Time = field(default_factory=Time)


@dataclass
class LandmarkDetections(IdlStruct, typename=_t("wipservo_msgs", "LandmarkDetections")):
    """``wipservo_msgs/LandmarkDetections``: one camera frame's landmark dots, as the
    robot's camera (and its dot detector) produced them (``docs/robot.md``).

    ``time`` is the exposure time [s] on the robot's clock as float64 (the stamp exactly,
    which ``builtin_interfaces/Time``'s nanoseconds cannot hold); ``pitch`` the body pitch
    estimate at exposure [rad] that the host corrects the image with; ``range`` the
    measured range to the landmark centre [m]; ``h``, ``n`` the image coordinates of each
    dot [px] (``nan`` allowed where ``visible`` is 0); ``visible`` 1 where the dot was
    seen in the image.
    """

    header: Header = field(default_factory=Header)
    time: float64 = 0.0
    pitch: float64 = 0.0
    range: float64 = 0.0
    h: sequence[float64] = field(default_factory=list)
    n: sequence[float64] = field(default_factory=list)
    visible: sequence[uint8] = field(default_factory=list)


#: What a servo node may say about a frame (:class:`ServoStatus` ``verdict``).
SERVO_VERDICTS = ("running", "acquire", "rest", "done", "lost_landmark")


@dataclass
class ServoStatus(IdlStruct, typename=_t("wipservo_msgs", "ServoStatus")):
    """``wipservo_msgs/ServoStatus``: the servo node's answer to one frame.

    ``header.stamp`` is the stamp of the :class:`LandmarkDetections` answered, ``time``
    its float64 time; ``verdict`` one of :data:`SERVO_VERDICTS`; ``mode`` the switched
    controller's mode (``ROT``, ``SPIRAL``, ``FINAL``, ``DONE``, ``ACQUIRE`` or ``""``);
    ``v_d`` [m/s], ``omega_d`` [rad/s] the command published on ``/cmd_vel`` for it.
    """

    header: Header = field(default_factory=Header)
    time: float64 = 0.0
    verdict: str = ""
    mode: str = ""
    v_d: float64 = 0.0
    omega_d: float64 = 0.0


def time_msg(t: float) -> Time:
    """``builtin_interfaces/Time`` of ``t`` seconds (nanoseconds rounded; t >= 0)."""
    ns = round(float(t) * 1e9)
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


#: ROS type name (``pkg/msg/Type``) -> the IDL dataclass.
ROS_TYPES: dict[str, type] = {
    "builtin_interfaces/msg/Time": Time, "std_msgs/msg/Header": Header,
    "geometry_msgs/msg/Vector3": Vector3, "geometry_msgs/msg/Point": Point,
    "geometry_msgs/msg/Quaternion": Quaternion, "geometry_msgs/msg/Pose": Pose,
    "geometry_msgs/msg/PoseWithCovariance": PoseWithCovariance,
    "geometry_msgs/msg/Twist": Twist, "geometry_msgs/msg/TwistWithCovariance":
    TwistWithCovariance, "sensor_msgs/msg/Imu": Imu, "sensor_msgs/msg/JointState": JointState,
    "nav_msgs/msg/Odometry": Odometry, "sensor_msgs/msg/Image": Image,
    "rosgraph_msgs/msg/Clock": Clock,
    "wipservo_msgs/msg/LandmarkDetections": LandmarkDetections,
    "wipservo_msgs/msg/ServoStatus": ServoStatus,
}
#: The bridge's default ROS topics and their types.
TOPIC_TYPES: dict[str, type] = {
    "/cmd_vel": Twist, "/imu": Imu, "/joint_states": JointState, "/odom": Odometry,
    "/camera/image": Image, "/clock": Clock, "/camera/detections": LandmarkDetections,
    "/servo/status": ServoStatus,
}
IMAGE_ENCODINGS = {"mono8": 1, "mono16": 2, "rgb8": 3, "bgr8": 3}


def ros_type_name(cls: type) -> str:
    """The DDS type name of an IDL dataclass (``geometry_msgs::msg::dds_::Twist_``)."""
    return str(cls.__idl_typename__)


def dds_topic(ros_name: str, remap: Mapping[str, str] | None = None) -> str:
    """The DDS topic of a ROS topic name (after ``remap``): ``/cmd_vel`` -> ``rt/cmd_vel``.

    Relative names are taken in the root namespace. A name must be non-empty, of letters,
    digits, ``_`` and ``/`` (ROS 2's rules), no ``//`` and no trailing ``/``.
    """
    name = (remap or {}).get(ros_name, ros_name)
    body = name[1:] if name.startswith("/") else name
    ok = bool(body) and all(c.isalnum() or c in "_/" for c in body) and (
        "//" not in body and not body.endswith("/") and not body[0].isdigit())
    if not ok:
        raise InputError(f"topic name {name!r}: expected a ROS 2 name such as /cmd_vel "
                         "(letters, digits, _ and /; not starting with a digit)")
    return f"rt/{body}"


def qos_default(depth: int = 10) -> Qos:
    """ROS 2's default QoS profile: reliable, keep last ``depth`` (10), volatile; plain CDR."""
    return Qos(Policy.Reliability.Reliable(max_blocking_time=duration(milliseconds=100)),
               Policy.History.KeepLast(depth), Policy.Durability.Volatile,
               Policy.DataRepresentation(use_cdrv0_representation=True))


def qos_sensor_data(depth: int = 5) -> Qos:
    """ROS 2's sensor-data profile: best effort, keep last ``depth`` (5), volatile."""
    return Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(depth),
               Policy.Durability.Volatile,
               Policy.DataRepresentation(use_cdrv0_representation=True))


def loopback_config(domain_id: int = 0) -> str:
    """A Cyclone DDS configuration (``CYCLONEDDS_URI`` or :class:`cyclonedds.domain.Domain`)
    confining ``domain_id`` to the loopback interface: no multicast, discovery by unicast
    to 127.0.0.1 (up to 32 participants on the machine)."""
    return ("<CycloneDDS><Domain Id=\"" + str(int(domain_id)) + "\"><General>"
            "<Interfaces><NetworkInterface address=\"127.0.0.1\"/></Interfaces>"
            "<AllowMulticast>false</AllowMulticast></General><Discovery>"
            "<ParticipantIndex>auto</ParticipantIndex>"
            "<MaxAutoParticipantIndex>32</MaxAutoParticipantIndex>"
            "<Peers><Peer Address=\"127.0.0.1\"/></Peers></Discovery></Domain></CycloneDDS>")


_counter = itertools.count()


def unique_domain_id(low: int = 100, high: int = 230) -> int:
    """A domain id in [low, high) that differs between processes and calls (pid and a
    counter), so that concurrent tests do not hear each other. Cyclone's port mapping
    allows ids up to 232."""
    return low + (os.getpid() * 7 + next(_counter)) % (high - low)


@dataclass(frozen=True)
class TwistLimits:
    """Bounds of an accepted velocity command: |v| <= v_max [m/s], |omega| <= omega_max
    [rad/s]; the other four components are ignored (a differential drive)."""

    v_max: float = 2.0
    omega_max: float = 4.0


def _non_finite(obj: Any, path: str = "") -> str | None:
    """The dotted path of the first non-finite float in a message, else None."""
    if isinstance(obj, float):
        return None if math.isfinite(obj) else path or "value"
    if dataclasses.is_dataclass(obj):
        for f in dataclasses.fields(obj):
            bad = _non_finite(getattr(obj, f.name), f"{path}.{f.name}" if path else f.name)
            if bad:
                return bad
    elif isinstance(obj, list | tuple):
        for i, v in enumerate(obj):
            if isinstance(v, float) and not math.isfinite(v):
                return f"{path}[{i}]"
            if dataclasses.is_dataclass(v):
                bad = _non_finite(v, f"{path}[{i}]")
                if bad:
                    return bad
    return None


def _stamp(h: Header) -> str | None:
    if not 0 <= h.stamp.nanosec < 1_000_000_000:
        return f"header.stamp.nanosec = {h.stamp.nanosec}: must be below 1e9"
    return None


def validate(msg: Any, expected: type, limits: TwistLimits | None = None) -> str | None:
    """Why ``msg`` must not be acted on as an ``expected`` message; ``None`` if it may.

    Checks: the type; every float finite (``nan``/``inf`` anywhere rejects); a stamp's
    nanoseconds below 1e9; per type: a :class:`Twist` within ``limits``; an :class:`Imu`
    orientation of unit norm (1e-6) unless marked absent (covariance[0] = -1); a
    :class:`JointState`'s arrays empty or one entry per name; an :class:`Image`'s data of
    ``step * height`` bytes, ``step >= width * bytes per pixel``, a known encoding.
    """
    if type(msg) is not expected:
        got = (ros_type_name(type(msg)) if hasattr(msg, "__idl_typename__")
               else type(msg).__name__)
        return f"expected {ros_type_name(expected)}, got {got}"
    if isinstance(msg, LandmarkDetections):
        return _detections(msg)
    bad = _non_finite(msg)
    if bad:
        return f"{bad} = {_get(msg, bad)!r}: not finite"
    header = getattr(msg, "header", None)
    if isinstance(header, Header) and _stamp(header):
        return _stamp(header)
    if isinstance(msg, Twist):
        lim = limits or TwistLimits()
        if abs(msg.linear.x) > lim.v_max:
            return f"linear.x = {msg.linear.x!r} m/s: allowed |v| <= {lim.v_max}"
        if abs(msg.angular.z) > lim.omega_max:
            return f"angular.z = {msg.angular.z!r} rad/s: allowed |omega| <= {lim.omega_max}"
    elif isinstance(msg, Imu) and msg.orientation_covariance[0] != -1.0:
        q = msg.orientation
        norm = math.sqrt(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w)
        if abs(norm - 1.0) > 1e-6:
            return f"orientation: |q| = {norm!r}, expected a unit quaternion"
    elif isinstance(msg, JointState):
        for name in ("position", "velocity", "effort"):
            n = len(getattr(msg, name))
            if n not in (0, len(msg.name)):
                return f"{name}: {n} values for {len(msg.name)} joints"
    elif isinstance(msg, ServoStatus) and msg.verdict not in SERVO_VERDICTS:
        return f"verdict = {msg.verdict!r}: allowed {', '.join(SERVO_VERDICTS)}"
    elif isinstance(msg, Image):
        bpp = IMAGE_ENCODINGS.get(msg.encoding)
        if bpp is None:
            return f"encoding = {msg.encoding!r}: allowed {', '.join(IMAGE_ENCODINGS)}"
        if msg.step < msg.width * bpp or len(msg.data) != msg.step * msg.height:
            return (f"data: {len(msg.data)} bytes for height {msg.height}, step {msg.step}, "
                    f"width {msg.width} ({msg.encoding})")
    return None


def _detections(msg: LandmarkDetections) -> str | None:
    """Why a :class:`LandmarkDetections` must not be used (``nan`` h, n only where the dot
    is not visible)."""
    if _stamp(msg.header):
        return _stamp(msg.header)
    for name in ("time", "pitch", "range"):
        val = getattr(msg, name)
        if not math.isfinite(val):
            return f"{name} = {val!r}: not finite"
    if msg.time < 0.0:
        return f"time = {msg.time!r} s: must be >= 0"
    if msg.range < 0.0:
        return f"range = {msg.range!r} m: must be >= 0"
    if abs(msg.pitch) >= math.pi / 2:
        return f"pitch = {msg.pitch!r} rad: allowed |pitch| < pi/2"
    if not len(msg.h) == len(msg.n) == len(msg.visible):
        return (f"h, n, visible: {len(msg.h)}, {len(msg.n)} and {len(msg.visible)} values, "
                "expected one each per dot")
    for i, (h, n, vis) in enumerate(zip(msg.h, msg.n, msg.visible, strict=True)):
        if vis not in (0, 1):
            return f"visible[{i}] = {vis}: allowed 0 or 1"
        for name, val in (("h", h), ("n", n)):
            if math.isinf(val) or (vis and not math.isfinite(val)):
                return f"{name}[{i}] = {val!r}: not finite" + (" for a visible dot" if vis
                                                               else "")
    return None


def _get(msg: Any, path: str) -> Any:
    obj = msg
    for part in path.replace("[", ".[").split("."):
        obj = obj[int(part[1:-1])] if part.startswith("[") else getattr(obj, part)
    return obj


def accept(topic: str, msg: Any, expected: type, limits: TwistLimits | None = None) -> bool:
    """:func:`validate`; a rejection is logged (``wipservo.ros``, warning) with the topic
    and the reason. True when the message may be acted on."""
    reason = validate(msg, expected, limits)
    if reason is not None:
        _log.warning("rejected a message on %s: %s", topic, reason)
        return False
    return True


class Participant:
    """A DDS participant that speaks ROS 2 topics (the bridge's building block).

    Parameters
    ----------
    domain_id : int
        DDS domain (ROS's ``ROS_DOMAIN_ID``).
    config : str, optional
        Cyclone DDS configuration XML for this domain, e.g. :func:`loopback_config`;
        default: ``CYCLONEDDS_URI`` or Cyclone's defaults.
    remap : mapping of str to str, optional
        ROS topic remapping (``{"/cmd_vel": "/robot/cmd_vel"}``), applied to every name.

    Publishers and subscribers take ROS topic names; the type defaults to
    :data:`TOPIC_TYPES` and the QoS to :func:`qos_default` (``/camera/image``:
    :func:`qos_sensor_data`).
    """

    def __init__(self, domain_id: int = 0, *, config: str | None = None,
                 remap: Mapping[str, str] | None = None) -> None:
        self.domain_id = int(domain_id)
        self._domain = Domain(self.domain_id, config) if config is not None else None
        self.dp = DomainParticipant(self.domain_id)
        self.remap = dict(remap or {})
        self._topics: dict[str, tuple[Topic, type]] = {}

    def _resolve(self, ros_name: str, cls: type | None) -> tuple[Topic, type]:
        cls = cls or TOPIC_TYPES.get(ros_name)
        if cls is None:
            raise InputError(f"topic {ros_name!r}: give its message type (known by default: "
                             f"{', '.join(TOPIC_TYPES)})")
        name = dds_topic(ros_name, self.remap)
        if name in self._topics:
            topic, known = self._topics[name]
            if known is not cls:
                raise InputError(f"topic {ros_name!r}: already {ros_type_name(known)}, "
                                 f"not {ros_type_name(cls)}")
            return topic, cls
        topic = Topic(self.dp, name, cls)
        self._topics[name] = (topic, cls)
        return topic, cls

    @staticmethod
    def _qos(ros_name: str, qos: Qos | None) -> Qos:
        if qos is not None:
            return qos
        return qos_sensor_data() if ros_name == "/camera/image" else qos_default()

    def publisher(self, ros_name: str, cls: type | None = None,
                  qos: Qos | None = None) -> DataWriter:
        """A writer of ``cls`` messages on the ROS topic ``ros_name``."""
        topic, _ = self._resolve(ros_name, cls)
        return DataWriter(self.dp, topic, qos=self._qos(ros_name, qos))

    def subscriber(self, ros_name: str, cls: type | None = None,
                   qos: Qos | None = None) -> DataReader:
        """A reader of ``cls`` messages on the ROS topic ``ros_name``."""
        topic, _ = self._resolve(ros_name, cls)
        return DataReader(self.dp, topic, qos=self._qos(ros_name, qos))

    def take_valid(self, reader: DataReader, ros_name: str, cls: type | None = None,
                   limits: TwistLimits | None = None, n: int = 100) -> list[Any]:
        """Up to ``n`` received messages that pass :func:`accept` (the others are logged
        and dropped)."""
        cls = cls or TOPIC_TYPES[ros_name]
        return [m for m in reader.take(N=n)
                if not is_lifecycle(m) and accept(ros_name, m, cls, limits)]


class Waiter:
    """Block until one of ``readers`` has a sample not yet taken, or a timeout (a DDS
    wait set: no polling)."""

    def __init__(self, participant: Participant, readers: list[DataReader]) -> None:
        from cyclonedds.core import ReadCondition, SampleState, WaitSet

        self._ws = WaitSet(participant.dp)
        self._conds = [ReadCondition(r, SampleState.NotRead | _ANY_VIEW | _ANY_INSTANCE)
                       for r in readers]
        for c in self._conds:
            self._ws.attach(c)

    def wait(self, timeout_s: float) -> bool:
        """True when a reader has data; False after ``timeout_s`` seconds."""
        return self._ws.wait(max(0, int(timeout_s * 1e9))) > 0


def _any_states() -> tuple[int, int]:
    from cyclonedds.core import InstanceState, ViewState

    return ViewState.Any, InstanceState.Any


_ANY_VIEW, _ANY_INSTANCE = _any_states()


def is_lifecycle(sample: Any) -> bool:
    """True for a DDS instance-state notification (Cyclone's ``InvalidSample``: a writer
    that went away or disposed its instance), which carries no message to validate."""
    return type(sample).__name__ == "InvalidSample"
