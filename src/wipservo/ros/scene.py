"""The scene of a run as ``visualization_msgs/MarkerArray``: the landmark in ``odom`` and the
robot's body and wheels attached to its frames (Foxglove's 3D panel, RViz).

Markers (namespace, id): ``landmark`` 0, the five dots (a sphere list at the dots' world
positions, diameter 2 x dot radius); ``landmark`` 1, the plate (a thin box through the
centre dot, facing the landmark's normal; only for ``landmark.form = "plate"``);
``robot`` 0, the body (a box up the body axis from the axle, in ``base_link``, so it
pitches); ``robot`` 1 and 2, the left and right wheels (cylinders of radius R about the
axle, in ``base_footprint``). Each is ``frame_locked`` with an unlimited lifetime, sent
once at the run's first stamp.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from . import frames as fr

__all__ = ["scene_markers", "SPHERE_LIST", "CUBE", "CYLINDER"]

CUBE, CYLINDER, SPHERE_LIST = 1, 3, 7
_GREY = {"r": 0.55, "g": 0.57, "b": 0.6, "a": 1.0}
_DARK = {"r": 0.08, "g": 0.08, "b": 0.08, "a": 1.0}
_WHITE = {"r": 0.95, "g": 0.95, "b": 0.95, "a": 1.0}


def _marker(ns_time: int, frame: str, ns: str, mid: int, kind: int,
            xyz: tuple[float, float, float], q: tuple[float, float, float, float],
            scale: tuple[float, float, float], color: dict[str, float],
            points: list[dict[str, float]] | None = None) -> dict[str, Any]:
    return {"header": {"stamp": fr.ros_time(ns_time), "frame_id": frame}, "ns": ns,
            "id": mid, "type": kind, "action": 0,
            "pose": {"position": {"x": xyz[0], "y": xyz[1], "z": xyz[2]},
                     "orientation": {"x": q[0], "y": q[1], "z": q[2], "w": q[3]}},
            "scale": {"x": scale[0], "y": scale[1], "z": scale[2]}, "color": color,
            "lifetime": {"sec": 0, "nanosec": 0}, "frame_locked": True,
            "points": points or [], "colors": [], "text": "", "mesh_resource": "",
            "mesh_use_embedded_materials": False}


def _landmark(meta: Mapping[str, Any]) -> tuple[Any, Any] | None:
    """(LandmarkParams, dots (5, 3)) of a run's meta, or None without a landmark."""
    from ..params import CameraParams, LandmarkParams, WIPParams
    from ..vision.landmark import landmark_points

    task = meta.get("task")
    lm = task.get("landmark") if isinstance(task, Mapping) else meta.get("landmark")
    if not isinstance(lm, Mapping):
        return None
    landmark = LandmarkParams.from_dict(dict(lm))
    cam = meta.get("camera")
    camera = CameraParams.from_dict(dict(cam)) if isinstance(cam, Mapping) else None
    robot = WIPParams.from_dict(dict(meta["robot"])) if "robot" in meta else None
    return landmark, landmark_points(landmark, camera, robot)


def scene_markers(meta: Mapping[str, Any], ns_time: int, prefix: str = "",
                  landmark: bool = True) -> dict[str, Any]:
    """The ``visualization_msgs/MarkerArray`` of a run's scene (module docstring).

    Parameters
    ----------
    meta : mapping
        The run's ``SimResult.meta`` (``robot``; ``landmark`` / ``task.landmark``,
        ``camera`` where the run has them).
    ns_time : int
        Stamp [ns].
    prefix : str
        Frame prefix of the robot (``"lqr/"`` in a file of several runs).
    landmark : bool
        Include the landmark (once in a file of several runs).
    """
    robot = meta.get("robot") or {}
    R, W = float(robot["wheel_radius"]), float(robot["track_width"])
    body_h = float(robot.get("body_height", 2.0 * float(robot.get("com_height", 0.3))))
    markers = [
        _marker(ns_time, prefix + fr.BASE_LINK, f"{prefix}robot", 0, CUBE,
                (0.0, 0.0, 0.5 * body_h), (0.0, 0.0, 0.0, 1.0), (0.12, 0.6 * W, body_h),
                _GREY),
    ]
    axle = (math.sin(math.pi / 4), 0.0, 0.0, math.cos(math.pi / 4))  # cylinder z -> y
    for i, side in enumerate((1.0, -1.0)):
        markers.append(_marker(ns_time, prefix + fr.BASE_FOOTPRINT, f"{prefix}robot", 1 + i,
                               CYLINDER, (0.0, side * 0.5 * W, R), axle,
                               (2.0 * R, 2.0 * R, 0.06), _DARK))
    found = _landmark(meta) if landmark else None
    if found is not None:
        lm, dots = found
        d = 2.0 * lm.dot_radius
        pts = [{"x": float(p[0]), "y": float(p[1]), "z": float(p[2])} for p in dots]
        markers.append(_marker(ns_time, fr.ODOM, "landmark", 0, SPHERE_LIST,
                               (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0), (d, d, d), _DARK, pts))
        if lm.form == "plate":
            side = lm.resolved_plate_size
            c = dots[0]
            markers.append(_marker(ns_time, fr.ODOM, "landmark", 1, CUBE,
                                   (float(c[0]), float(c[1]), float(c[2])),
                                   fr.quat_yaw(lm.facing), (0.004, side, side),
                                   _WHITE))
    return {"markers": markers}
