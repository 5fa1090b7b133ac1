"""One side of the two-process DDS test (tests/test_dds.py starts and stops it).

``python dds_peer.py talker DOMAIN`` publishes the messages of :func:`messages` on
``rt/cmd_vel`` (Twist, ROS 2 default QoS) and ``rt/imu`` (Imu) once a listener matched;
``python dds_peer.py listener DOMAIN N`` takes N messages, passes each through
:func:`wipservo.ros.dds.accept` and prints one JSON line per message: topic, accepted,
the floats as ``float.hex`` (exact), then ``done``. The domain is confined to loopback
by ``CYCLONEDDS_URI`` (set by the test). Topic names are remapped through argv
(``--remap /cmd_vel=/robot/cmd_vel``) to exercise the mapping.
"""

import json
import logging
import sys
import time

from wipservo.ros import dds

TRICKY = (1.0 / 3.0, -0.0, 5e-324, 2.2250738585072014e-308, 1.7976931348623157e308,
          -2.5e-17, 3.141592653589793, 0.1 + 0.2)


def messages() -> list[tuple[str, object]]:
    """(topic, message): good ones with awkward float64 values, then malformed ones."""
    out: list[tuple[str, object]] = []
    for i, a in enumerate(TRICKY):
        v = max(-1.5, min(1.5, a))
        out.append(("/cmd_vel", dds.Twist(linear=dds.Vector3(x=v, y=a, z=-a),
                                          angular=dds.Vector3(x=a, y=a / 7.0, z=v / 3.0))))
        out.append(("/imu", dds.Imu(
            header=dds.Header(stamp=dds.Time(sec=946684800 + i, nanosec=999_999_999 - i),
                              frame_id="base_link"),
            orientation=dds.Quaternion(x=0.0, y=0.6, z=0.0, w=0.8),
            angular_velocity=dds.Vector3(x=a, y=-a, z=1e-300 * (i + 1)),
            linear_acceleration_covariance=[-1.0] + [0.0] * 8)))
    out.append(("/cmd_vel", dds.Twist(linear=dds.Vector3(x=float("nan")))))
    out.append(("/cmd_vel", dds.Twist(angular=dds.Vector3(z=40.0))))
    out.append(("/imu", dds.Imu(orientation=dds.Quaternion(x=0.0, y=0.0, z=0.0, w=2.0))))
    out.append(("/imu", dds.Imu(angular_velocity=dds.Vector3(y=float("inf")))))
    return out


def floats(msg: object) -> list[str]:
    """Every float of a message in field order, as float.hex."""
    import dataclasses

    vals: list[str] = []

    def walk(o: object) -> None:
        if isinstance(o, float):
            vals.append(o.hex())
        elif dataclasses.is_dataclass(o):
            for f in dataclasses.fields(o):
                walk(getattr(o, f.name))
        elif isinstance(o, list):
            for v in o:
                walk(v)

    walk(msg)
    return vals


def _remap(argv: list[str]) -> dict[str, str]:
    return dict(a.split("=", 1) for a in argv[argv.index("--remap") + 1:]) if (
        "--remap" in argv) else {}


def main(argv: list[str]) -> int:
    role, domain = argv[0], int(argv[1])
    remap = _remap(argv)
    node = dds.Participant(domain, remap=remap)  # CYCLONEDDS_URI: loopback
    types = {"/cmd_vel": dds.Twist, "/imu": dds.Imu}
    qos = dds.qos_default(depth=100)
    deadline = time.monotonic() + 120.0
    if role == "talker":
        writers = {k: node.publisher(k, qos=qos) for k in types}
        while any(not w.get_matched_subscriptions() for w in writers.values()):
            if time.monotonic() > deadline:
                print("talker: no listener matched", file=sys.stderr)
                return 1
            time.sleep(0.05)
        for topic, msg in messages():
            writers[topic].write(msg)
        for w in writers.values():
            w.wait_for_acks(10**11)  # 100 s in ns
        print("sent", flush=True)
        return 0
    n = int(argv[2])
    logging.basicConfig(level=logging.WARNING, stream=sys.stderr,
                        format="%(name)s: %(message)s")
    readers = {k: node.subscriber(k, qos=qos) for k in types}
    got = 0
    while got < n and time.monotonic() < deadline:
        idle = True
        for topic, r in readers.items():
            for msg in r.take(N=100):
                idle = False
                if dds.is_lifecycle(msg):  # the peer went away: no message
                    continue
                got += 1
                ok = dds.accept(topic, msg, types[topic])
                print(json.dumps({"topic": topic, "ok": ok, "floats": floats(msg),
                                  "reason": dds.validate(msg, types[topic])}), flush=True)
        if idle:
            time.sleep(0.01)
    print("done", flush=True)
    return 0 if got == n else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
