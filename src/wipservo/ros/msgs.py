"""ROS 2 message definitions (``.msg`` text) of the types wipservo writes.

The definitions are those of ROS 2 (Humble and later; comments and default values
dropped, constants kept where a field's meaning needs them). :func:`msgdef` joins a type
with every type it depends on the way ``ros2 bag record`` stores a schema in MCAP: the
type's own text, then for each dependency a line of 80 ``=``, a line ``MSG: pkg/Type``
and that type's text. Every field type outside the primitives is written fully
qualified (``geometry_msgs/Vector3``), so no lookup depends on the enclosing package.
"""

from __future__ import annotations

import re

from ..errors import InputError

__all__ = ["MSG_DEFINITIONS", "msgdef", "dependencies", "PRIMITIVES"]

PRIMITIVES = frozenset({
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
    "int32", "uint32", "int64", "uint64", "string", "wstring",
})

#: ``pkg/Type`` -> its ``.msg`` text (one field or constant per line).
MSG_DEFINITIONS: dict[str, str] = {
    "builtin_interfaces/Time": "int32 sec\nuint32 nanosec\n",
    "std_msgs/Header": "builtin_interfaces/Time stamp\nstring frame_id\n",
    "std_msgs/String": "string data\n",
    "std_msgs/MultiArrayDimension": "string label\nuint32 size\nuint32 stride\n",
    "std_msgs/MultiArrayLayout": ("std_msgs/MultiArrayDimension[] dim\n"
                                  "uint32 data_offset\n"),
    "std_msgs/Float64MultiArray": "std_msgs/MultiArrayLayout layout\nfloat64[] data\n",
    "geometry_msgs/Vector3": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/Point": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/Quaternion": "float64 x\nfloat64 y\nfloat64 z\nfloat64 w\n",
    "geometry_msgs/Pose": "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n",
    "geometry_msgs/PoseWithCovariance": "geometry_msgs/Pose pose\nfloat64[36] covariance\n",
    "geometry_msgs/Twist": "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular\n",
    "geometry_msgs/TwistWithCovariance": "geometry_msgs/Twist twist\nfloat64[36] covariance\n",
    "geometry_msgs/Transform": ("geometry_msgs/Vector3 translation\n"
                                "geometry_msgs/Quaternion rotation\n"),
    "geometry_msgs/TransformStamped": ("std_msgs/Header header\nstring child_frame_id\n"
                                       "geometry_msgs/Transform transform\n"),
    "tf2_msgs/TFMessage": "geometry_msgs/TransformStamped[] transforms\n",
    "nav_msgs/Odometry": ("std_msgs/Header header\nstring child_frame_id\n"
                          "geometry_msgs/PoseWithCovariance pose\n"
                          "geometry_msgs/TwistWithCovariance twist\n"),
    "sensor_msgs/Imu": ("std_msgs/Header header\n"
                        "geometry_msgs/Quaternion orientation\n"
                        "float64[9] orientation_covariance\n"
                        "geometry_msgs/Vector3 angular_velocity\n"
                        "float64[9] angular_velocity_covariance\n"
                        "geometry_msgs/Vector3 linear_acceleration\n"
                        "float64[9] linear_acceleration_covariance\n"),
    "sensor_msgs/JointState": ("std_msgs/Header header\nstring[] name\nfloat64[] position\n"
                               "float64[] velocity\nfloat64[] effort\n"),
    "sensor_msgs/Image": ("std_msgs/Header header\nuint32 height\nuint32 width\n"
                          "string encoding\nuint8 is_bigendian\nuint32 step\nuint8[] data\n"),
    "sensor_msgs/RegionOfInterest": ("uint32 x_offset\nuint32 y_offset\nuint32 height\n"
                                     "uint32 width\nbool do_rectify\n"),
    "sensor_msgs/CameraInfo": ("std_msgs/Header header\nuint32 height\nuint32 width\n"
                               "string distortion_model\nfloat64[] d\nfloat64[9] k\n"
                               "float64[9] r\nfloat64[12] p\nuint32 binning_x\n"
                               "uint32 binning_y\nsensor_msgs/RegionOfInterest roi\n"),
    "rosgraph_msgs/Clock": "builtin_interfaces/Time clock\n",
    # the bridge's own two types (docs/robot.md)
    "wipservo_msgs/LandmarkDetections": ("std_msgs/Header header\nfloat64 time\n"
                                         "float64 pitch\nfloat64 range\nfloat64[] h\n"
                                         "float64[] n\nuint8[] visible\n"),
    "wipservo_msgs/ServoStatus": ("std_msgs/Header header\nfloat64 time\nstring verdict\n"
                                  "string mode\nfloat64 v_d\nfloat64 omega_d\n"),
    "builtin_interfaces/Duration": "int32 sec\nuint32 nanosec\n",
    "std_msgs/ColorRGBA": "float32 r\nfloat32 g\nfloat32 b\nfloat32 a\n",
    # visualization_msgs/Marker as in ROS 2 Humble (Iron added texture and mesh_file)
    "visualization_msgs/Marker": (
        "int32 ARROW=0\nint32 CUBE=1\nint32 SPHERE=2\nint32 CYLINDER=3\nint32 LINE_STRIP=4\n"
        "int32 LINE_LIST=5\nint32 CUBE_LIST=6\nint32 SPHERE_LIST=7\nint32 POINTS=8\n"
        "int32 TEXT_VIEW_FACING=9\nint32 MESH_RESOURCE=10\nint32 TRIANGLE_LIST=11\n"
        "int32 ADD=0\nint32 MODIFY=0\nint32 DELETE=2\nint32 DELETEALL=3\n"
        "std_msgs/Header header\nstring ns\nint32 id\nint32 type\nint32 action\n"
        "geometry_msgs/Pose pose\ngeometry_msgs/Vector3 scale\nstd_msgs/ColorRGBA color\n"
        "builtin_interfaces/Duration lifetime\nbool frame_locked\n"
        "geometry_msgs/Point[] points\nstd_msgs/ColorRGBA[] colors\nstring text\n"
        "string mesh_resource\nbool mesh_use_embedded_materials\n"),
    "visualization_msgs/MarkerArray": "visualization_msgs/Marker[] markers\n",
    # Foxglove's image overlay (foxglove_msgs, ROS 2 package of foxglove/schemas)
    "foxglove_msgs/Point2": "float64 x\nfloat64 y\n",
    "foxglove_msgs/Color": "float64 r\nfloat64 g\nfloat64 b\nfloat64 a\n",
    "foxglove_msgs/CircleAnnotation": ("builtin_interfaces/Time timestamp\n"
                                       "foxglove_msgs/Point2 position\nfloat64 diameter\n"
                                       "float64 thickness\nfoxglove_msgs/Color fill_color\n"
                                       "foxglove_msgs/Color outline_color\n"),
    "foxglove_msgs/PointsAnnotation": ("uint8 UNKNOWN=0\nuint8 POINTS=1\nuint8 LINE_LOOP=2\n"
                                       "uint8 LINE_STRIP=3\nuint8 LINE_LIST=4\n"
                                       "builtin_interfaces/Time timestamp\nuint8 type\n"
                                       "foxglove_msgs/Point2[] points\n"
                                       "foxglove_msgs/Color outline_color\n"
                                       "foxglove_msgs/Color[] outline_colors\n"
                                       "foxglove_msgs/Color fill_color\nfloat64 thickness\n"),
    "foxglove_msgs/TextAnnotation": ("builtin_interfaces/Time timestamp\n"
                                     "foxglove_msgs/Point2 position\nstring text\n"
                                     "float64 font_size\nfoxglove_msgs/Color text_color\n"
                                     "foxglove_msgs/Color background_color\n"),
    "foxglove_msgs/ImageAnnotations": ("foxglove_msgs/CircleAnnotation[] circles\n"
                                       "foxglove_msgs/PointsAnnotation[] points\n"
                                       "foxglove_msgs/TextAnnotation[] texts\n"),
}

_SEPARATOR = "=" * 80
_FIELD = re.compile(r"^\s*([A-Za-z0-9_]+(?:/[A-Za-z0-9_]+)?)(\[[0-9]*\])?\s+[A-Za-z0-9_]+\s*$")


def _field_types(text: str) -> list[str]:
    """Non-primitive field types of one ``.msg`` text, in order (constants skipped)."""
    out = []
    for line in text.splitlines():
        if "=" in line or not line.strip():
            continue
        m = _FIELD.match(line)
        if m is None:
            raise InputError(f"malformed .msg line {line!r}")
        if m.group(1) not in PRIMITIVES:
            out.append(m.group(1))
    return out


def dependencies(name: str) -> list[str]:
    """Every type ``name`` depends on, depth-first, each once (``name`` excluded)."""
    if name not in MSG_DEFINITIONS:
        raise KeyError(f"{name!r}: no message definition (known: {sorted(MSG_DEFINITIONS)})")
    seen: list[str] = []

    def visit(t: str) -> None:
        for dep in _field_types(MSG_DEFINITIONS[t]):
            if dep not in MSG_DEFINITIONS:
                raise KeyError(f"{t}: field type {dep!r} has no definition")
            if dep not in seen and dep != name:
                seen.append(dep)
                visit(dep)

    visit(name)
    return seen


def msgdef(name: str) -> str:
    """The concatenated definition of ``pkg/Type`` as ``ros2 bag`` stores it in MCAP."""
    parts = [MSG_DEFINITIONS[name] if name in MSG_DEFINITIONS else _missing(name)]
    for dep in dependencies(name):
        parts.append(f"{_SEPARATOR}\nMSG: {dep}\n{MSG_DEFINITIONS[dep]}")
    return "".join(parts)


def _missing(name: str) -> str:
    raise KeyError(f"{name!r}: no message definition (known: {sorted(MSG_DEFINITIONS)})")
