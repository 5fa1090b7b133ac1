"""The WIP as a MuJoCo multibody: contact, wheel slip, roll, uneven ground, and its camera.

:func:`wip_mjcf` builds the MJCF from :class:`~wipservo.params.WIPParams` (the one builder;
``benchmarks/run.py`` uses it too):

* the body on a free joint, its mass ``body_mass`` at ``com_height`` above the axle with
  the principal inertias (``inertia_roll``, ``inertia_pitch``, ``inertia_yaw``) about its
  centre of mass;
* two cylinder wheels (radius ``wheel_radius``) on hinge joints about the axle (body +y,
  left), ``track_width`` apart, each with ``wheel_mass`` and the inertias
  ``wheel_inertia_diameter`` (about x and z; at least ``wheel_inertia_axle / 2``, see
  :func:`wheel_inertia_diameter`) and ``wheel_inertia_axle`` (about y);
* torque motors on the hinges (gear ``motor_gain``; the reaction acts on the body, as in
  equations.md 1.4), ``motor_damping`` as hinge damping (torque -b_m phi_dot on the
  wheel, +b_m phi_dot on the body, equations.md 1.7); ``ground_damping`` b_g as a torque
  -b_g theta_dot on each wheel about the axle applied from outside (the ground);
* wheel-ground contact with the friction coefficients ``friction`` (sliding), and
  optionally ``torsional`` and ``rolling`` (MuJoCo's condim 3, 4 or 6), an elliptic
  friction cone, and the contact time constant ``solref_timeconst``;
* optionally a ground slope (gravity tilted: the ground rises by ``slope`` towards the
  world azimuth ``slope_heading``) and a height field of random bumps (``bump_height``,
  ``bump_spacing``, ``bump_seed``);
* optionally the landmark as a white plate with five black discs (equations.md 5.1) and
  a camera on the body at ``mount_height`` for offscreen rendering (:func:`render_gray`).

:class:`MuJoCoPlant` is a plant hook of the one tick (``wipservo.sim.pack.PlantHook``):
its :meth:`~MuJoCoPlant.step` applies the held wheel torques and pushes, steps MuJoCo
``substeps`` times per plant step, and writes the 9-entry state back (pitch, pitch rate,
wheel angles relative to the non-pitching frame, base velocity and yaw rate from the free
joint). The body's full 3-D pose, roll included, is kept as :attr:`MuJoCoPlant.position`,
:attr:`MuJoCoPlant.rotation` and :attr:`MuJoCoPlant.roll`. Each wheel's contact is watched
every MuJoCo step by its *load*, the contact normal force low-passed over ``load_window``
(MuJoCo's soft contact chatters: a wheel near the limit, or a fast-sliding one, touches
and leaves the ground within milliseconds while carrying its share of the weight on
average). A wheel whose load falls below ``lift_load`` of its static share
(M_b + 2 M_w) g / 2 has *lifted* (:attr:`MuJoCoPlant.lifted`, :attr:`~MuJoCoPlant.lift_time`,
:attr:`~MuJoCoPlant.lift_wheel`, :attr:`~MuJoCoPlant.max_lift`, its largest clearance); a
wheel in contact carrying at least ``slip_load`` of its share whose rim slides over the
ground *slips* (:attr:`MuJoCoPlant.max_slip`). A wheel being unloaded slides as its
friction limit mu N falls to zero, a lifted one spins freely and lands sliding: that is
the lift, not counted as slip.

Defaults (the no-slip agreement of tests/test_mujoco_plant.py): RK4 integrator, MuJoCo
timestep dt/2 (0.5 ms at the 1 ms plant step), friction 1.0 (sliding only), an elliptic
cone with ``impratio`` 10, contact time constant 2 ms (critically damped).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import InputError
from ..params import WIPParams
from ..params._validate import check_real

__all__ = ["wip_mjcf", "wheel_inertia_diameter", "MuJoCoPlant", "GroundSpec", "LateralPush",
           "require_mujoco", "compile_model", "render_gray", "gl_backend", "GLUnavailableError"]

_INTEGRATORS = ("RK4", "implicitfast", "implicit", "Euler")


def _default_gl() -> str | None:
    """Set ``$MUJOCO_GL`` to egl (else osmesa) when unset and the library exists.

    MuJoCo picks its OpenGL backend when it is imported (glfw, which needs a display,
    by default), so this runs before :func:`require_mujoco` imports it.
    """
    import ctypes.util
    import os

    if os.environ.get("MUJOCO_GL"):
        return os.environ["MUJOCO_GL"]
    for name, lib in (("egl", "EGL"), ("osmesa", "OSMesa")):
        if ctypes.util.find_library(lib):
            os.environ["MUJOCO_GL"] = name
            return name
    return None


_default_gl()


def require_mujoco() -> Any:
    """Import and return the ``mujoco`` module, or raise
    :class:`~wipservo._optional.MissingDependencyError` (an ``ImportError``, one line)."""
    from .._optional import require

    return require("mujoco", "plant.model = 'mujoco' (or use plant.model = 'analytic')")


@dataclass(frozen=True)
class GroundSpec:
    """Ground and contact of the MuJoCo plant.

    Parameters
    ----------
    friction : float
        Sliding friction coefficient of the wheel-ground contact (> 0).
    torsional, rolling : float
        Torsional [m] and rolling [m] friction coefficients (>= 0; 0 leaves them out:
        condim 3, else 4 or 6).
    slope : float
        Ground slope [rad] in [-0.5, 0.5], rising towards ``slope_heading``.
    slope_heading : float
        World azimuth [rad] of the uphill direction.
    bump_height : float
        Peak-to-peak height of the random bumps [m] (0: a flat plane).
    bump_spacing : float
        Correlation length of the bumps [m] (> 0).
    bump_seed : int
        Seed of the bump field.
    extent : float
        Half side of the height field [m] (the robot must stay inside it).
    solref_timeconst : float
        Contact time constant [s] (MuJoCo's solref[0], critically damped; > 0).
    hfield_cell : float
        Largest grid cell of the bump height field [m] (the cell is at most a quarter of
        ``bump_spacing`` and the grid at most 1001 x 1001; a different grid is a different
        random field of the same statistics).
    """

    friction: float = 1.0
    torsional: float = 0.0
    rolling: float = 0.0
    slope: float = 0.0
    slope_heading: float = 0.0
    bump_height: float = 0.0
    bump_spacing: float = 0.3
    bump_seed: int = 0
    extent: float = 12.0
    solref_timeconst: float = 0.002
    hfield_cell: float = 0.05

    def __post_init__(self) -> None:
        o = "GroundSpec"
        set_ = object.__setattr__
        set_(self, "friction", check_real(o, "friction", self.friction, low=0.0, high=100.0))
        set_(self, "torsional", check_real(o, "torsional", self.torsional, low=0.0,
                                           low_inclusive=True, high=10.0))
        set_(self, "rolling", check_real(o, "rolling", self.rolling, low=0.0,
                                         low_inclusive=True, high=10.0))
        set_(self, "slope", check_real(o, "slope", self.slope, low=-0.5, high=0.5))
        set_(self, "slope_heading", check_real(o, "slope_heading", self.slope_heading))
        set_(self, "bump_height", check_real(o, "bump_height", self.bump_height, low=0.0,
                                             low_inclusive=True, high=1.0))
        set_(self, "bump_spacing", check_real(o, "bump_spacing", self.bump_spacing,
                                              low=0.01, high=100.0))
        set_(self, "extent", check_real(o, "extent", self.extent, low=0.5, high=1000.0))
        set_(self, "solref_timeconst", check_real(o, "solref_timeconst",
                                                  self.solref_timeconst, low=0.0,
                                                  high=1.0))
        set_(self, "hfield_cell", check_real(o, "hfield_cell", self.hfield_cell, low=0.0,
                                             high=1.0))


@dataclass(frozen=True)
class LateralPush:
    """A horizontal force across the heading (+ to the left, +y_b) on the body.

    Parameters
    ----------
    t, force, duration : float
        Start [s], force [N] and length [s] (the impulse is ``force * duration``).
    height : float, optional
        Application point along the body above the axle [m] (default: ``com_height``).
    """

    t: float
    force: float
    duration: float = 0.1
    height: float | None = None

    def mean_force(self, t0: float, dt: float) -> float:
        """The force averaged over [t0, t0 + dt] [N]."""
        overlap = min(t0 + dt, self.t + self.duration) - max(t0, self.t)
        return self.force * overlap / dt if overlap > 0.0 else 0.0


def _bump_field(g: GroundSpec, n: int) -> np.ndarray:
    """Height field in [0, 1] (row-major, y rows): smoothed seeded noise."""
    from scipy.ndimage import gaussian_filter

    rng = np.random.default_rng(g.bump_seed)
    cell = 2.0 * g.extent / (n - 1)
    z = gaussian_filter(rng.standard_normal((n, n)), sigma=max(g.bump_spacing / cell, 0.5),
                        mode="wrap")
    z -= z.min()
    return z / z.max()


def _hfield_n(g: GroundSpec) -> int:
    cell = min(g.hfield_cell, g.bump_spacing / 4)
    return int(min(1001, max(64, math.ceil(2.0 * g.extent / cell))))


def wheel_inertia_diameter(p: WIPParams) -> float:
    """The wheel's inertia about a diameter in the MJCF: ``max(K_w, J_w / 2)``.

    A rigid body's principal inertias obey the triangle inequality (K_w + K_w >= J_w;
    a thin disc has K_w = J_w / 2 exactly), which MuJoCo enforces; parameter sets that
    round K_w below J_w / 2 (``WIPParams.pathak``: 0.0781 < 0.1563 / 2) get J_w / 2.
    """
    return max(p.wheel_inertia_diameter, 0.5 * p.wheel_inertia_axle)


def wip_mjcf(p: WIPParams, *, timestep: float = 2.5e-4, integrator: str = "RK4",
             ground: GroundSpec | None = None, landmark: Any = None, camera: Any = None,
             wheel_half_width: float = 1e-4) -> str:
    """MJCF of the WIP built from ``p`` (the module docstring lists what it holds).

    Parameters
    ----------
    p : WIPParams
    timestep : float
        MuJoCo's timestep [s] (:class:`MuJoCoPlant` sets it to dt / substeps).
    integrator : {"RK4", "implicitfast", "implicit", "Euler"}
    ground : GroundSpec, optional
        Friction, slope, bumps (default: flat, friction 1).
    landmark : LandmarkParams, optional
        Adds the landmark plate (needs ``camera`` for its default height).
    camera : CameraParams, optional
        Adds the body camera ``"cam"`` at ``camera.mount_height`` and sizes the offscreen
        buffer to the image.
    wheel_half_width : float
        Half width of the cylinder wheels [m] (contact only; the inertias are ``p``'s).
        MuJoCo's cylinder-plane contact puts points at both rims: a wide wheel scrubs
        when the robot turns (a 4 cm wide wheel turns 28 % slower than the point-contact
        model at omega_d = 1 rad/s), so the default is a thin disc (0.2 mm).

    Returns
    -------
    str
        The MJCF document. A height field's data are filled by :func:`compile_model`.
    """
    if integrator not in _INTEGRATORS:
        raise InputError(f"integrator = {integrator!r}: allowed {', '.join(_INTEGRATORS)}")
    g = ground or GroundSpec()
    R, W, L = p.wheel_radius, p.track_width, p.com_height
    sl, hd = g.slope, g.slope_heading
    grav = (-p.gravity * math.sin(sl) * math.cos(hd), -p.gravity * math.sin(sl) * math.sin(hd),
            -p.gravity * math.cos(sl))
    condim = 6 if g.rolling > 0.0 else 4 if g.torsional > 0.0 else 3
    fr = f"{g.friction} {g.torsional} {g.rolling}"
    sol = f'solref="{g.solref_timeconst} 1" priority="1"'
    visual = ['<headlight ambient="1 1 1" diffuse="0 0 0" specular="0 0 0"/>',
              '<quality shadowsize="0"/>']
    if camera is not None:
        visual.append(f'<global offwidth="{camera.width_px}" offheight="{camera.height_px}"/>')
    assets = ['<texture name="sky" type="skybox" builtin="flat" rgb1="0.6 0.6 0.6" '
              'rgb2="0.6 0.6 0.6" width="8" height="8"/>']
    if g.bump_height > 0.0:
        n = _hfield_n(g)
        assets.append(f'<hfield name="bumps" nrow="{n}" ncol="{n}" '
                      f'size="{g.extent} {g.extent} {g.bump_height} 0.1"/>')
        floor = (f'<geom name="floor" type="hfield" hfield="bumps" friction="{fr}" '
                 f'condim="{condim}" {sol} rgba="0.5 0.5 0.5 1"/>')
    else:
        floor = (f'<geom name="floor" type="plane" size="0 0 0.1" friction="{fr}" '
                 f'condim="{condim}" {sol} rgba="0.5 0.5 0.5 1"/>')
    world = [floor]
    if landmark is not None:
        world.append(_landmark_mjcf(landmark, camera, p))
    cam = ""
    if camera is not None:
        fovy = math.degrees(2.0 * math.atan(0.5 * camera.height_px / camera.focal_px))
        cam = (f'<camera name="cam" pos="0 0 {camera.mount_height}" '
               f'xyaxes="0 -1 0 0 0 1" fovy="{fovy!r}"/>')
    kw = wheel_inertia_diameter(p)
    wheels = []
    for side, y in (("l", W / 2), ("r", -W / 2)):
        wheels.append(f"""
      <body name="wheel_{side}" pos="0 {y!r} 0">
        <joint name="hinge_{side}" type="hinge" axis="0 1 0" damping="{p.motor_damping!r}"/>
        <inertial pos="0 0 0" mass="{p.wheel_mass!r}"
                  diaginertia="{kw!r} {p.wheel_inertia_axle!r} {kw!r}"/>
        <geom name="wheel_{side}" type="cylinder" size="{R!r} {wheel_half_width!r}"
              euler="90 0 0" mass="0" friction="{fr}" condim="{condim}" {sol}
              rgba="0.1 0.1 0.1 1"/>
      </body>""")
    lim = p.torque_limit
    return f"""
<mujoco model="wip">
  <option timestep="{timestep!r}" integrator="{integrator}" cone="elliptic" impratio="10"
          gravity="{grav[0]!r} {grav[1]!r} {grav[2]!r}"/>
  <visual>{''.join(visual)}</visual>
  <asset>{''.join(assets)}</asset>
  <worldbody>
    {''.join(world)}
    <body name="body" pos="0 0 {R!r}">
      <freejoint name="base"/>
      <inertial pos="0 0 {L!r}" mass="{p.body_mass!r}"
                diaginertia="{p.inertia_roll!r} {p.inertia_pitch!r} {p.inertia_yaw!r}"/>
      <geom type="box" size="0.1 0.2 {p.body_height / 2!r}" pos="0 0 {p.body_height / 2!r}"
            mass="0" contype="0" conaffinity="0" group="3"/>
      {cam}{''.join(wheels)}
    </body>
  </worldbody>
  <actuator>
    <motor name="tau_l" joint="hinge_l" gear="{p.motor_gain!r}" ctrllimited="true"
           ctrlrange="{-lim!r} {lim!r}"/>
    <motor name="tau_r" joint="hinge_r" gear="{p.motor_gain!r}" ctrllimited="true"
           ctrlrange="{-lim!r} {lim!r}"/>
  </actuator>
</mujoco>"""


def _landmark_mjcf(landmark: Any, camera: Any, p: WIPParams) -> str:
    """The landmark: a white plate facing ``facing`` with five black discs of
    ``dot_radius`` printed on its front (``form = "plate"``; from behind, its blank back),
    or five black balls of ``dot_radius`` (``form = "spheres"``, seen from every side)."""
    from ..vision.landmark import landmark_dots

    hz = landmark.resolved_height(camera, p)
    cx, cy = landmark.position_xy
    f = landmark.facing
    b = landmark.size
    dots = landmark_dots((cx, cy, hz), f, b)
    rdot = float(getattr(landmark, "dot_radius", b / 12.0))
    nx, ny = math.cos(f), math.sin(f)
    if getattr(landmark, "form", "plate") == "spheres":
        return "".join(
            f'<geom name="dot{i}" type="sphere" size="{rdot!r}" '
            f'pos="{float(d[0])!r} {float(d[1])!r} {float(d[2])!r}" rgba="0 0 0 1" '
            f'contype="0" conaffinity="0"/>' for i, d in enumerate(dots))
    half = 0.5 * float(getattr(landmark, "resolved_plate_size", 1.6 * b))
    # plate frame: x = normal (facing), z up; a thin box behind the dots
    plate = (f'<geom name="plate" type="box" size="0.002 {half!r} {half!r}" '
             f'pos="{cx - 0.003 * nx!r} {cy - 0.003 * ny!r} {hz!r}" '
             f'euler="0 0 {math.degrees(f)!r}" rgba="1 1 1 1" contype="0" conaffinity="0"/>')
    discs = []
    for i, d in enumerate(dots):
        # a disc: a cylinder whose axis is the plate normal
        px, py, pz = (float(c) for c in d)
        discs.append(f'<geom name="dot{i}" type="cylinder" size="{rdot!r} 0.0005" '
                     f'pos="{px!r} {py!r} {pz!r}" zaxis="{nx!r} {ny!r} 0" '
                     f'rgba="0 0 0 1" contype="0" conaffinity="0"/>')
    return plate + "".join(discs)


def compile_model(xml: str, ground: GroundSpec | None = None) -> Any:
    """``MjModel`` of :func:`wip_mjcf`'s document, with the bump field filled in."""
    mujoco = require_mujoco()
    m = mujoco.MjModel.from_xml_string(xml)
    g = ground or GroundSpec()
    if g.bump_height > 0.0:
        n = _hfield_n(g)
        m.hfield_data[:] = _bump_field(g, n).ravel()
    return m


def _quat_yaw_pitch_roll(psi: float, rho: float, phi: float = 0.0) -> np.ndarray:
    """Quaternion (w, x, y, z) of Rz(psi) Ry(rho) Rx(phi)."""
    cy, sy = math.cos(psi / 2), math.sin(psi / 2)
    cp, sp = math.cos(rho / 2), math.sin(rho / 2)
    cr, sr = math.cos(phi / 2), math.sin(phi / 2)
    return np.array([cy * cp * cr + sy * sp * sr, cy * cp * sr - sy * sp * cr,
                     cy * sp * cr + sy * cp * sr, sy * cp * cr - cy * sp * sr])


def _quat_mat(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


class MuJoCoPlant:
    """The WIP simulated by MuJoCo, as a plant hook of the one tick.

    Parameters
    ----------
    params : WIPParams
        Robot parameters (the MJCF is built from them).
    ground : GroundSpec, optional
        Friction, slope and bumps (default: flat ground, friction 1).
    pushes : sequence of Push, optional
        Horizontal forces along the heading (:class:`wipservo.sim.Push`).
    lateral_pushes : sequence of LateralPush, optional
        Horizontal forces across the heading (they roll the body).
    integrator : {"RK4", "implicitfast", "implicit", "Euler"}
    substeps : int
        MuJoCo steps per plant step (MuJoCo's timestep = dt / substeps).
    slip_tol : float
        Slip speed [m/s] above which :attr:`slipped` is set.
    load_window : float
        Time constant [s] of the first-order low-pass that gives each wheel's load from
        its contact normal force (default 0.01 s, five contact time constants).
    lift_load, slip_load : float
        Fractions of a wheel's static share of the weight: below ``lift_load`` (0.05) the
        wheel has lifted; its slip counts only while its load is at least ``slip_load``
        (0.25).
    wheel_width : float
        Width of the cylinder wheels' contact [m] (see :func:`wip_mjcf`).
    roll_limit : float
        |roll| [rad] past which the robot has fallen sideways: :attr:`tipped` is set and
        the state's pitch reports the body's total tilt from vertical, so the loop's fall
        rule ends the run as ``fell`` (the analytic model has no roll to fall over).
    landmark, camera : optional
        Add the landmark plate and the body camera (for :func:`render_gray`).

    Attributes
    ----------
    position : ndarray, shape (3,)
        World position of the axle midpoint [m] after the last step.
    rotation : ndarray, shape (3, 3)
        World-from-body rotation (columns x_b, y_b, z_b of the pitching, rolling body).
    roll : float
        Body roll [rad] (ZYX Euler angle about x; > 0 tilts the top to the right).
    max_slip : float
        Largest slip speed of a wheel's contact (|ground speed of the wheel centre -
        R theta_dot| along the heading) seen in the run while that wheel was in contact
        and loaded (``slip_load``) [m/s].
    slipped : bool
        ``max_slip > slip_tol``.
    lifted : bool
        A wheel's load fell below ``lift_load`` of its static share at some MuJoCo step.
    lift_time : float or None
        The first such instant [s, from the run's start].
    lift_wheel : {"left", "right"} or None
        The wheel that lifted first.
    max_lift : float
        Largest clearance between a lifted wheel and the ground seen in the run [m]
        (``mj_geomDistance``; 0 while the wheels touch).
    normal_forces : tuple of float
        The left and right wheel's contact normal forces after the last MuJoCo step [N].
    loads : tuple of float
        The left and right wheel's loads (low-passed normal forces) [N].
    max_roll : float
        Largest |roll| seen in the run [rad].
    tipped : bool
        The body rolled past ``roll_limit`` (a sideways fall).
    """

    name = "mujoco"
    input_names = ("tau_l", "tau_r")
    needs_controller = True

    def __init__(self, params: WIPParams, *, ground: GroundSpec | None = None,
                 pushes: Sequence[Any] = (), lateral_pushes: Sequence[LateralPush] = (),
                 integrator: str = "RK4", substeps: int = 2, slip_tol: float = 0.05,
                 load_window: float = 0.01, lift_load: float = 0.05,
                 slip_load: float = 0.25,
                 wheel_width: float = 2e-4, roll_limit: float = 0.6, landmark: Any = None,
                 camera: Any = None) -> None:
        self.mujoco = require_mujoco()
        if not isinstance(substeps, int) or isinstance(substeps, bool) or substeps < 1:
            raise InputError(f"substeps = {substeps!r}: allowed an integer >= 1")
        self.params = params
        self.limit = params.torque_limit
        self.ground = ground or GroundSpec()
        self.pushes = tuple(pushes)
        self.lateral_pushes = tuple(lateral_pushes)
        self.integrator = integrator
        self.substeps = substeps
        self.slip_tol = float(slip_tol)
        self.load_window = check_real("MuJoCoPlant", "load_window", load_window, low=0.0,
                                      high=10.0)
        self.lift_load = check_real("MuJoCoPlant", "lift_load", lift_load, low=0.0, high=1.0)
        self.slip_load = check_real("MuJoCoPlant", "slip_load", slip_load, low=0.0, high=1.0)
        self._static_load = 0.5 * (params.body_mass + 2.0 * params.wheel_mass) * params.gravity
        self.roll_limit = check_real("MuJoCoPlant", "roll_limit", roll_limit, low=0.0,
                                     high=math.pi)
        self.wheel_width = check_real("MuJoCoPlant", "wheel_width", wheel_width, low=0.0,
                                      high=1.0)
        self.xml = wip_mjcf(params, integrator=integrator, ground=self.ground,
                            landmark=landmark, camera=camera,
                            wheel_half_width=0.5 * self.wheel_width)
        self.model = compile_model(self.xml, self.ground)
        self.data = self.mujoco.MjData(self.model)
        mj = self.mujoco
        self._body = mj.mj_name2id(self.model, mj.mjtObj.mjOBJ_BODY, "body")
        self._wheels = (mj.mj_name2id(self.model, mj.mjtObj.mjOBJ_BODY, "wheel_l"),
                        mj.mj_name2id(self.model, mj.mjtObj.mjOBJ_BODY, "wheel_r"))
        self._wheel_geoms = (mj.mj_name2id(self.model, mj.mjtObj.mjOBJ_GEOM, "wheel_l"),
                             mj.mj_name2id(self.model, mj.mjtObj.mjOBJ_GEOM, "wheel_r"))
        self._floor = mj.mj_name2id(self.model, mj.mjtObj.mjOBJ_GEOM, "floor")
        self._force6 = np.zeros(6)
        self._z_rest = self._rest_height()
        self.reset()

    # ------------------------------------------------------------------ set-up
    def __repr__(self) -> str:
        g = self.ground
        return (f"MuJoCoPlant(friction={g.friction:g}, slope={g.slope:g}, "
                f"bump_height={g.bump_height:g}, integrator={self.integrator!r}, "
                f"substeps={self.substeps})")

    def reset(self) -> None:
        """Forget the run: the next :meth:`step` starts MuJoCo from its state ``s``."""
        self._need_init = True
        self._t = 0.0
        self._last = np.full(9, np.nan)
        self.max_slip = 0.0
        self.slipped = False
        self.lifted = False
        self.lift_time: float | None = None
        self.lift_wheel: str | None = None
        self.max_lift = 0.0
        self.normal_forces = (math.nan, math.nan)
        self.loads = (self._static_load, self._static_load)
        self.position = np.zeros(3)
        self.rotation = np.eye(3)
        self.roll = 0.0
        self.max_roll = 0.0
        self.tipped = False

    def _rest_height(self) -> float:
        """Axle height above flat ground at which the soft contact carries the robot's
        weight at rest, minus the wheel radius (the sink, a few microns below zero).

        Found on flat ground (a bump field's copy without the bumps): over a height field
        the bisection at the origin would start the wheels buried in it.
        """
        mj = self.mujoco
        m = self.model
        if self.ground.bump_height > 0.0:
            import dataclasses

            flat = dataclasses.replace(self.ground, bump_height=0.0)
            m = compile_model(wip_mjcf(self.params, integrator=self.integrator, ground=flat,
                                       wheel_half_width=0.5 * self.wheel_width), flat)
        d = mj.MjData(m)
        R = self.params.wheel_radius
        lo, hi = R - 0.02, R + 1e-4
        for _ in range(50):
            z = 0.5 * (lo + hi)
            mj.mj_resetData(m, d)
            d.qpos[2] = z
            mj.mj_forward(m, d)
            if d.qacc[2] > 0.0:  # pushed up: too deep
                lo = z
            else:
                hi = z
        return 0.5 * (lo + hi) - R

    def wheel_touch_height(self, x: float, y: float, psi: float) -> float:
        """Lowest height [m] of a wheel centre at world (x, y), rolling along ``psi``, that
        keeps the wheel's circle out of the bump field, minus the radius (0 when flat).

        The circle of radius R in the vertical plane along the heading touches the ground
        where ``ground_height(x + a cos psi, y + a sin psi) + sqrt(R^2 - a^2)`` is largest
        (sampled every 2 mm of ``a`` in [-R, R]).
        """
        if self.ground.bump_height <= 0.0:
            return 0.0
        R = self.params.wheel_radius
        c, s_ = math.cos(psi), math.sin(psi)
        best = -math.inf
        for a in np.linspace(-R, R, int(2 * R / 0.002) + 1):
            zc = self.ground_height(x + a * c, y + a * s_) + math.sqrt(max(R * R - a * a, 0.0))
            best = max(best, zc)
        return best - R

    def ground_height(self, x: float, y: float) -> float:
        """Height of the bump field at world (x, y) [m] (0 on flat ground)."""
        g = self.ground
        if g.bump_height <= 0.0:
            return 0.0
        m = self.model
        n = int(m.hfield_nrow[0])
        z = m.hfield_data.reshape(n, n)
        u = (x + g.extent) / (2 * g.extent) * (n - 1)
        v = (y + g.extent) / (2 * g.extent) * (n - 1)
        i0, j0 = int(np.clip(math.floor(v), 0, n - 2)), int(np.clip(math.floor(u), 0, n - 2))
        fv, fu = v - i0, u - j0
        h = ((1 - fv) * ((1 - fu) * z[i0, j0] + fu * z[i0, j0 + 1])
             + fv * ((1 - fu) * z[i0 + 1, j0] + fu * z[i0 + 1, j0 + 1]))
        return float(h) * g.bump_height

    def _init_from(self, s: np.ndarray) -> None:
        mj, m, d = self.mujoco, self.model, self.data
        p = self.params
        x, y, psi, rho, v, om, rhod, thl, thr = (float(a) for a in s)
        mj.mj_resetData(m, d)
        W, R = p.track_width, p.wheel_radius
        # on bumps: each wheel just touching the height field, the body rolled to match
        zl = self.wheel_touch_height(x - 0.5 * W * math.sin(psi), y + 0.5 * W * math.cos(psi),
                                     psi)
        zr = self.wheel_touch_height(x + 0.5 * W * math.sin(psi), y - 0.5 * W * math.cos(psi),
                                     psi)
        phi = math.atan2(zl - zr, W)
        d.qpos[0:3] = (x, y, R + self._z_rest + 0.5 * (zl + zr))
        d.qpos[3:7] = _quat_yaw_pitch_roll(psi, rho, phi)
        d.qpos[7], d.qpos[8] = thl - rho, thr - rho
        d.qvel[0:3] = (v * math.cos(psi), v * math.sin(psi), 0.0)
        d.qvel[3:6] = (-om * math.sin(rho), rhod, om * math.cos(rho))
        d.qvel[6] = (v - 0.5 * W * om) / R - rhod
        d.qvel[7] = (v + 0.5 * W * om) / R - rhod
        mj.mj_forward(m, d)
        self._psi = psi
        self._turns = (thl - rho - d.qpos[7], thr - rho - d.qpos[8])
        self._need_init = False

    # ------------------------------------------------------------------ the step
    def step(self, s: np.ndarray, u: np.ndarray, dt: float) -> None:
        """Advance ``s`` in place by ``dt`` with the wheel torques ``u`` held.

        MuJoCo starts from ``s`` on the first step after :meth:`reset` (and whenever
        ``s`` is not the state this plant wrote last).
        """
        mj, m, d = self.mujoco, self.model, self.data
        if self._need_init or not np.array_equal(s, self._last):
            self._init_from(s)
        h = dt / self.substeps
        if m.opt.timestep != h:
            m.opt.timestep = h
        d.ctrl[0], d.ctrl[1] = float(u[0]), float(u[1])
        for _ in range(self.substeps):
            self._apply_forces(h)
            mj.mj_step(m, d)
            self._t += h
            self._slip(h)
        self._write_state(s)
        self._last = s.copy()

    def _apply_forces(self, h: float) -> None:
        """Pushes and ground damping into ``xfrc_applied`` for the next MuJoCo step."""
        d, p = self.data, self.params
        d.xfrc_applied[:] = 0.0
        Rm = _quat_mat(d.qpos[3:7])
        if self.pushes or self.lateral_pushes:
            heading = np.array([Rm[0, 0], Rm[1, 0], 0.0])
            heading /= max(np.linalg.norm(heading), 1e-12)
            left = np.array([-heading[1], heading[0], 0.0])
            F = np.zeros(3)
            torque = np.zeros(3)
            com = d.qpos[0:3] + Rm[:, 2] * p.com_height
            for pushes, direction in ((self.pushes, heading), (self.lateral_pushes, left)):
                for pu in pushes:
                    f = pu.mean_force(self._t, h)
                    if f == 0.0:
                        continue
                    hgt = p.com_height if pu.height is None else pu.height
                    point = d.qpos[0:3] + Rm[:, 2] * hgt
                    Fi = f * direction
                    F += Fi
                    torque += np.cross(point - com, Fi)
            d.xfrc_applied[self._body, 0:3] = F
            d.xfrc_applied[self._body, 3:6] = torque
        bg = p.ground_damping
        if bg > 0.0:
            axle = Rm[:, 1]
            wb = Rm @ d.qvel[3:6]  # body angular velocity in world
            for i, wid in enumerate(self._wheels):
                w_abs = float(axle @ wb) + d.qvel[6 + i]
                d.xfrc_applied[wid, 3:6] = -bg * w_abs * axle

    def _wheel_normal_forces(self) -> tuple[float, float]:
        """Sum of the contact normal forces on each wheel geom [N] (0: no contact)."""
        mj, m, d = self.mujoco, self.model, self.data
        gl, gr = self._wheel_geoms
        n = [0.0, 0.0]
        for i in range(d.ncon):
            c = d.contact[i]
            side = 0 if gl in (c.geom1, c.geom2) else 1 if gr in (c.geom1, c.geom2) else -1
            if side < 0:
                continue
            mj.mj_contactForce(m, d, i, self._force6)
            n[side] += float(self._force6[0])
        return n[0], n[1]

    def _slip(self, h: float) -> None:
        """Loads, lift and slip of the wheels after a MuJoCo step of ``h``."""
        d, p = self.data, self.params
        nf = self._wheel_normal_forces()
        self.normal_forces = nf
        k = min(1.0, h / self.load_window)
        self.loads = (self.loads[0] + k * (nf[0] - self.loads[0]),
                      self.loads[1] + k * (nf[1] - self.loads[1]))
        counts = [False, False]
        for i in (0, 1):
            if self.loads[i] < self.lift_load * self._static_load:
                if not self.lifted:
                    self.lifted = True
                    self.lift_time = self._t
                    self.lift_wheel = ("left", "right")[i]
                if nf[i] <= 0.0:
                    gap = self.mujoco.mj_geomDistance(self.model, d, self._floor,
                                                      self._wheel_geoms[i], 1.0, None)
                    self.max_lift = max(self.max_lift, float(gap))
            counts[i] = nf[i] > 0.0 and self.loads[i] >= self.slip_load * self._static_load
        Rm = _quat_mat(d.qpos[3:7])
        heading = np.array([Rm[0, 0], Rm[1, 0], 0.0])
        heading /= max(np.linalg.norm(heading), 1e-12)
        wb = Rm @ d.qvel[3:6]
        v = float(heading @ d.qvel[0:3])
        yaw_rate = float(wb[2])
        rhod = float(Rm[:, 1] @ wb)
        W, R = p.track_width, p.wheel_radius
        for i, side, j in ((0, +1.0, 6), (1, -1.0, 7)):
            if not counts[i]:
                continue  # no contact, or unloaded: a lifting or landing wheel's sliding
            v_centre = v - side * 0.5 * W * yaw_rate
            slip = abs(v_centre - R * (d.qvel[j] + rhod))
            if slip > self.max_slip:
                self.max_slip = slip
        if self.max_slip > self.slip_tol:
            self.slipped = True

    def _write_state(self, s: np.ndarray) -> None:
        d = self.data
        Rm = _quat_mat(d.qpos[3:7])
        rho = math.asin(max(-1.0, min(1.0, -Rm[2, 0])))
        phi = math.atan2(Rm[2, 1], Rm[2, 2])
        psi_w = math.atan2(Rm[1, 0], Rm[0, 0])
        psi = self._psi + (psi_w - self._psi + math.pi) % (2 * math.pi) - math.pi
        self._psi = psi
        wx, wy, wz = d.qvel[3:6]
        cphi, sphi = math.cos(phi), math.sin(phi)
        rhod = cphi * wy - sphi * wz
        crho = math.cos(rho)
        psid = (sphi * wy + cphi * wz) / crho if abs(crho) > 1e-9 else math.nan
        vx, vy = d.qvel[0], d.qvel[1]
        s[0], s[1], s[2], s[3] = d.qpos[0], d.qpos[1], psi, rho
        s[4] = math.cos(psi) * vx + math.sin(psi) * vy
        s[5], s[6] = psid, rhod
        s[7] = d.qpos[7] + rho + self._turns[0]
        s[8] = d.qpos[8] + rho + self._turns[1]
        self.position = np.array(d.qpos[0:3])
        self.rotation = Rm
        self.roll = phi
        if abs(phi) > self.max_roll:
            self.max_roll = abs(phi)
        if abs(phi) > self.roll_limit:
            # a sideways fall: report the body's total tilt from vertical as the pitch, so
            # that the loop's fall rule (|rho| > fall_limit) ends the run as "fell"
            self.tipped = True
            tilt = math.acos(max(-1.0, min(1.0, Rm[2, 2])))
            s[3] = math.copysign(tilt, rho if rho != 0.0 else 1.0)

    # ------------------------------------------------------------------ rules of the loop
    def saturate(self, u: np.ndarray) -> np.ndarray:
        """Clip the torques to the motor limit."""
        return np.clip(u, -self.limit, self.limit)

    def fell(self, s: np.ndarray, fall_limit: float) -> bool:
        """True when the body is past the fall limit (pitch)."""
        return abs(s[3]) > fall_limit

    def camera_pose(self, mount_height: float) -> tuple[np.ndarray, np.ndarray]:
        """(R_cw, centre) of a camera ``mount_height`` up the body, roll included.

        Same convention as :func:`wipservo.vision.camera.camera_pose` (rows x_c = -y_b,
        y_c = -z_b, z_c = x_b of the body's full 3-D rotation).
        """
        Rm = self.rotation
        R_cw = np.stack([-Rm[:, 1], -Rm[:, 2], Rm[:, 0]])
        return R_cw, self.position + mount_height * Rm[:, 2]


# --------------------------------------------------------------------------- rendering
class GLUnavailableError(RuntimeError):
    """No offscreen OpenGL backend (EGL or OSMesa) could be started."""


def gl_backend() -> str:
    """The offscreen GL backend in use: ``$MUJOCO_GL`` or the first of egl, osmesa that
    loads; raises :class:`GLUnavailableError` (one line) when none does."""
    name = _default_gl()
    if name:
        return name
    raise GLUnavailableError("offscreen rendering needs EGL (libegl1) or OSMesa (libosmesa6); "
                             "neither was found; allowed: install one, or MUJOCO_GL=...")


def render_gray(plant: MuJoCoPlant, camera: Any, renderer: Any = None) -> np.ndarray:
    """Grayscale image [0, 1] of the body camera after the last step, shape (H, W).

    ``plant`` must be built with ``landmark`` and ``camera``; the image is what MuJoCo's
    renderer sees from the camera ``"cam"`` (body pose incl. roll). About 50 ms a frame
    at 800 x 600 on 2 cores (EGL): for single runs and figures, not studies. Pass a
    ``mujoco.Renderer`` to reuse it between frames.
    """
    gl_backend()
    mj = plant.mujoco
    if abs(camera.cx - camera.width_px / 2) > 1e-9 or abs(camera.cy - camera.height_px / 2) > 1e-9:
        raise InputError(f"camera.cx, cy = {camera.cx:g}, {camera.cy:g}: the MuJoCo renderer "
                         "needs the principal point at the image centre; allowed "
                         f"{camera.width_px / 2:g}, {camera.height_px / 2:g}")
    try:
        r = renderer or mj.Renderer(plant.model, camera.height_px, camera.width_px)
    except Exception as exc:  # noqa: BLE001 - GL start-up fails in many ways
        raise GLUnavailableError(f"offscreen rendering failed to start ({exc}); allowed: "
                                 "MUJOCO_GL=egl or osmesa with its library") from None
    mj.mj_forward(plant.model, plant.data)
    r.update_scene(plant.data, camera="cam")
    rgb = r.render()
    if renderer is None:
        r.close()
    return (rgb.astype(float) @ np.array([0.299, 0.587, 0.114])) / 255.0
