"""The rendered camera's image of the landmark from one robot state (a convenience).

:func:`render_view` packs the camera alone (:func:`pack_view`) and runs the compiled
renderer of the closed loop (:func:`wipservo.sim.imaging.render_frame`, the same source
the loop's rendered camera uses) once; for figures, the ``detect`` command's tests and
the animations.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..errors import InputError
from ..params import CameraParams, ImageParams, LandmarkParams, WIPParams
from . import layout as lay
from .episode import init_state
from .packers import pack_context, pack_visual
from .visual import VisualServoSource

__all__ = ["pack_view", "render_view"]


def pack_view(robot: Any = None, camera: Any = None, landmark: Any = None,
              image: Any = None) -> tuple[Any, Any, Any, Any, np.ndarray, np.ndarray]:
    """The packed parameters ``P``, ``I`` of the rendered camera alone (no episode), with
    the defaults of :func:`render_view` filled in; returns (robot, camera, landmark,
    image, P, I). The package's renderer is packed whatever ``image.model`` says."""

    robot = robot if robot is not None else WIPParams.segway_rmp200()
    camera = camera if camera is not None else CameraParams.for_robot(robot)
    landmark = (landmark if landmark is not None
                else LandmarkParams(position_xy=(0.0, 0.0), facing=-math.pi / 2))
    image = image if image is not None else ImageParams(model="rendered")
    if image.model != "rendered":
        image = image.replace(model="rendered")
    src = VisualServoSource(lambda m: None, camera, landmark, robot, image=image)
    P = np.zeros(lay.p_size(0))
    I = np.zeros(lay.N_I, dtype=np.int64)
    pack_visual(src, P, I, pack_context())
    return robot, camera, landmark, image, P, I


def render_view(state: np.ndarray, *, robot: object = None, camera: object = None,
                landmark: object = None, image: object = None, seed: int = 0,
                noise: bool = True) -> np.ndarray:
    """The camera image of the landmark seen from one robot state (a convenience).

    Parameters
    ----------
    state : array_like, shape (9,)
        Robot state in the order of :data:`wipservo.dynamics.state.STATE_NAMES`
        (x, y, psi [rad], rho [rad], v [m/s], omega [rad/s], rho_dot [rad/s], wheel
        angles); the rates give the motion blur of the exposure.
    robot : WIPParams, optional
        Default :meth:`WIPParams.segway_rmp200` (its wheel radius is the axle height).
    camera : CameraParams, optional
        Default :meth:`CameraParams.for_robot`.
    landmark : LandmarkParams, optional
        Default: at the origin, facing -y.
    image : ImageParams, optional
        Default ``ImageParams(model="rendered")``.
    seed : int
        Seed of the camera's noise stream (the loop's MRG32k3a stream).
    noise : bool
        With the sensor (shot and read noise, 8 bits; ``uint8`` result) or the mean
        level in DN (``float64``, not rounded).

    Returns
    -------
    ndarray, shape (height_px, width_px)
    """
    from . import _jit

    s = np.asarray(state, dtype=float).reshape(-1)
    if s.shape != (9,) or not np.all(np.isfinite(s)):
        raise InputError(f"state = {state!r}: expected 9 finite numbers "
                         "(x, y, psi, rho, v, omega, rho_dot, phi_r, phi_l)")
    robot, camera, landmark, image, P, I = pack_view(robot, camera, landmark, image)
    X = init_state(P, I, s, int(seed))
    img = np.zeros((int(camera.height_px), int(camera.width_px)))
    _jit.render_frame_kernel(P, X, img, bool(noise))
    if noise:
        return np.clip(np.rint(img), 0, 255).astype(np.uint8)
    return img
