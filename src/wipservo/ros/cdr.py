"""Fast ROS 2 CDR encoders of the high-rate messages of a run's MCAP file.

ROS 2 serializes a message as plain CDR (XCDR1), little endian: a 4-byte encapsulation
header ``00 01 00 00``, then the fields in ``.msg`` order, each primitive aligned to its
size (measured from the end of the header); a string is a uint32 length (counting its
terminating NUL), the bytes and the NUL; a sequence is a uint32 count and the elements; a
fixed array only the elements. These hand-written encoders of the record-rate types take
the same dicts as the general encoder of ``mcap_ros2`` and produce the same bytes
(``tests/test_mcap.py`` compares them); they are about ten times faster.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from typing import Any

__all__ = ["FAST_ENCODERS", "Cdr"]

_HEAD = b"\x00\x01\x00\x00"


class Cdr:
    """An XCDR1 little-endian buffer."""

    __slots__ = ("buf",)

    def __init__(self) -> None:
        self.buf = bytearray(_HEAD)

    def _align(self, n: int) -> None:
        pad = -(len(self.buf) - 4) % n
        if pad:
            self.buf += b"\x00" * pad

    def u32(self, v: int) -> None:
        """uint32."""
        self._align(4)
        self.buf += struct.pack("<I", v)

    def i32(self, v: int) -> None:
        """int32."""
        self._align(4)
        self.buf += struct.pack("<i", v)

    def f64s(self, *vals: float) -> None:
        """Consecutive float64 (a fixed array or adjacent fields)."""
        self._align(8)
        self.buf += struct.pack(f"<{len(vals)}d", *vals)

    def seq_f64(self, vals: Any) -> None:
        """float64[] (sequence)."""
        self.u32(len(vals))
        if len(vals):
            self.f64s(*vals)

    def string(self, s: str) -> None:
        """string."""
        b = s.encode()
        self.u32(len(b) + 1)
        self.buf += b + b"\x00"

    def header(self, h: dict[str, Any]) -> None:
        """std_msgs/Header."""
        self.i32(h["stamp"]["sec"])
        self.u32(h["stamp"]["nanosec"])
        self.string(h["frame_id"])

    def vec(self, v: dict[str, float]) -> None:
        """geometry_msgs/Vector3 or Point."""
        self.f64s(v["x"], v["y"], v["z"])

    def quat(self, q: dict[str, float]) -> None:
        """geometry_msgs/Quaternion."""
        self.f64s(q["x"], q["y"], q["z"], q["w"])


def _tf(m: dict[str, Any]) -> bytes:
    c = Cdr()
    c.u32(len(m["transforms"]))
    for t in m["transforms"]:
        c.header(t["header"])
        c.string(t["child_frame_id"])
        c.vec(t["transform"]["translation"])
        c.quat(t["transform"]["rotation"])
    return bytes(c.buf)


def _imu(m: dict[str, Any]) -> bytes:
    c = Cdr()
    c.header(m["header"])
    c.quat(m["orientation"])
    c.f64s(*m["orientation_covariance"])
    c.vec(m["angular_velocity"])
    c.f64s(*m["angular_velocity_covariance"])
    c.vec(m["linear_acceleration"])
    c.f64s(*m["linear_acceleration_covariance"])
    return bytes(c.buf)


def _joint_state(m: dict[str, Any]) -> bytes:
    c = Cdr()
    c.header(m["header"])
    c.u32(len(m["name"]))
    for n in m["name"]:
        c.string(n)
    for key in ("position", "velocity", "effort"):
        c.seq_f64(m[key])
    return bytes(c.buf)


def _odometry(m: dict[str, Any]) -> bytes:
    c = Cdr()
    c.header(m["header"])
    c.string(m["child_frame_id"])
    c.vec(m["pose"]["pose"]["position"])
    c.quat(m["pose"]["pose"]["orientation"])
    c.f64s(*m["pose"]["covariance"])
    c.vec(m["twist"]["twist"]["linear"])
    c.vec(m["twist"]["twist"]["angular"])
    c.f64s(*m["twist"]["covariance"])
    return bytes(c.buf)


def _twist(m: dict[str, Any]) -> bytes:
    c = Cdr()
    c.vec(m["linear"])
    c.vec(m["angular"])
    return bytes(c.buf)


def _f64_array(m: dict[str, Any]) -> bytes:
    c = Cdr()
    dims = m["layout"]["dim"]
    c.u32(len(dims))
    for d in dims:
        c.string(d["label"])
        c.u32(d["size"])
        c.u32(d["stride"])
    c.u32(m["layout"]["data_offset"])
    c.seq_f64(m["data"])
    return bytes(c.buf)


def _string(m: dict[str, Any]) -> bytes:
    c = Cdr()
    c.string(m["data"])
    return bytes(c.buf)


#: ``pkg/Type`` -> encoder of its dict.
FAST_ENCODERS: dict[str, Callable[[dict[str, Any]], bytes]] = {
    "tf2_msgs/TFMessage": _tf, "sensor_msgs/Imu": _imu,
    "sensor_msgs/JointState": _joint_state, "nav_msgs/Odometry": _odometry,
    "geometry_msgs/Twist": _twist, "std_msgs/Float64MultiArray": _f64_array,
    "std_msgs/String": _string,
}
