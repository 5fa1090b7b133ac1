"""Validation, copies and TOML loading of WIPParams and CameraParams."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from wipservo import CameraParams, WIPParams
from wipservo.params import PARAM_FIELDS

EXPECTED_FIELDS = (
    "body_mass", "wheel_mass", "com_height", "wheel_radius", "track_width", "inertia_roll",
    "inertia_pitch", "inertia_yaw", "wheel_inertia_axle", "wheel_inertia_diameter", "gravity",
    "motor_gain", "ground_damping", "motor_damping", "torque_limit", "body_height",
)
ZERO_ALLOWED = {"ground_damping", "motor_damping"}
BAD_ALWAYS = [-1.0, -1e-9, math.nan, math.inf, -math.inf, True, False, "1.0", None, 1 + 0j]


def test_field_list() -> None:
    assert PARAM_FIELDS == EXPECTED_FIELDS


@pytest.mark.parametrize("field", EXPECTED_FIELDS)
@pytest.mark.parametrize("bad", BAD_ALWAYS, ids=repr)
def test_invalid_value_rejected_naming_field(field: str, bad: object) -> None:
    with pytest.raises(ValueError, match=field):
        WIPParams(**{field: bad})
    with pytest.raises(ValueError, match=field):
        WIPParams.segway_rmp200().replace(**{field: bad})


@pytest.mark.parametrize("field", EXPECTED_FIELDS)
def test_zero(field: str) -> None:
    if field in ZERO_ALLOWED:
        assert getattr(WIPParams(**{field: 0.0}), field) == 0.0
        assert getattr(WIPParams(**{field: 0}), field) == 0.0
    else:
        with pytest.raises(ValueError, match=field):
            WIPParams(**{field: 0.0})
        with pytest.raises(ValueError, match=field):
            WIPParams(**{field: 0})


@pytest.mark.parametrize("field", EXPECTED_FIELDS)
def test_valid_values_accepted_and_stored_as_float(field: str) -> None:
    base = WIPParams()
    # an int of the same value and a slightly larger float are both fine
    value = getattr(base, field)
    bumped = value * 1.01 if value else 0.5
    if field == "com_height":
        bumped = 0.31  # must stay below body_height
    p = base.replace(**{field: bumped})
    assert getattr(p, field) == pytest.approx(bumped, rel=0, abs=0)
    assert isinstance(getattr(p, field), float)
    p2 = WIPParams(**{field: 2}) if field not in ("com_height", "body_height") else None
    if p2 is not None:
        assert type(getattr(p2, field)) is float and getattr(p2, field) == 2.0


@pytest.mark.parametrize("com, body", [(0.6, 0.6), (0.7, 0.6), (0.3, 0.29)])
def test_body_height_must_exceed_com_height(com: float, body: float) -> None:
    with pytest.raises(ValueError, match="body_height"):
        WIPParams(com_height=com, body_height=body)


def test_body_height_just_above_com_height_ok() -> None:
    p = WIPParams(com_height=0.3, body_height=0.3000001)
    assert p.body_height > p.com_height


def test_frozen() -> None:
    p = WIPParams()
    with pytest.raises(AttributeError):
        p.body_mass = 3.0  # type: ignore[misc]


def test_replace() -> None:
    p = WIPParams.segway_rmp200()
    q = p.replace(body_mass=60.0, ground_damping=2.0)
    assert q.body_mass == 60.0 and q.ground_damping == 2.0
    assert p.body_mass == 80.0 and p.ground_damping == 0.0  # original unchanged
    for f in EXPECTED_FIELDS:
        if f not in ("body_mass", "ground_damping"):
            assert getattr(q, f) == getattr(p, f)
    # derived constants follow the change: m_x = M_b + 2 M_w + 2 J_w / R^2
    assert q.m_x == pytest.approx(60.0 + 10.0 + 2 * 0.144 / 0.24**2, rel=1e-15)
    with pytest.raises(ValueError, match="bogus_field"):
        p.replace(bogus_field=1.0)
    with pytest.raises(ValueError, match="body_mass"):
        p.replace(body_mass=-1.0)


@pytest.mark.parametrize("preset", ["segway_rmp200", "pathak"])
def test_dict_round_trip(preset: str) -> None:
    p = WIPParams.preset(preset)
    d = p.to_dict()
    assert tuple(d) == EXPECTED_FIELDS
    assert all(type(v) is float for v in d.values())
    q = WIPParams.from_dict(d)
    assert q == p
    assert (q.as_array() == p.as_array()).all()


def test_presets_values() -> None:
    """Spot values of equations.md 2 (the default and the alternative set)."""
    s = WIPParams.segway_rmp200()
    assert (s.body_mass, s.wheel_radius, s.track_width, s.com_height) == (80.0, 0.24, 0.545, 0.3)
    assert s == WIPParams()
    p = WIPParams.pathak()
    assert (p.body_mass, p.wheel_radius, p.track_width, p.com_height) == (35.0, 0.25, 0.4, 0.25)
    assert (p.inertia_roll, p.inertia_pitch, p.inertia_yaw) == (2.1073, 1.8299, 0.6490)
    assert (p.wheel_inertia_axle, p.wheel_inertia_diameter) == (0.1563, 0.0781)
    with pytest.raises(ValueError, match="nonexistent"):
        WIPParams.preset("nonexistent")


def test_array_read_only() -> None:
    a = WIPParams().as_array()
    with pytest.raises(ValueError):
        a[0] = 1.0


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "robot.toml"
    path.write_text(text, encoding="utf-8")
    return path


def test_toml_preset_with_overrides(tmp_path: Path) -> None:
    path = _write(tmp_path, 'preset = "pathak"\nbody_mass = 40\nground_damping = 1.5\n')
    p = WIPParams.from_toml(path)
    assert p == WIPParams.pathak().replace(body_mass=40.0, ground_damping=1.5)
    assert type(p.body_mass) is float


def test_toml_plain_and_table(tmp_path: Path) -> None:
    path = _write(tmp_path, "[robot]\nwheel_radius = 0.3\n\n[camera]\nfocal_px = 500.0\n")
    p = WIPParams.from_toml(path, table="robot")
    assert p == WIPParams().replace(wheel_radius=0.3)
    with pytest.raises(ValueError, match="nope"):
        WIPParams.from_toml(path, table="nope")
    cam = CameraParams.from_toml(path)
    assert cam.focal_px == 500.0 and cam.width_px == 800


def test_toml_unknown_keys_named(tmp_path: Path) -> None:
    path = _write(tmp_path, 'preset = "pathak"\nbody_mas = 40.0\nwheel_size = 3\n')
    with pytest.raises(ValueError, match="body_mas") as exc:
        WIPParams.from_toml(path)
    assert "wheel_size" in str(exc.value)


def test_toml_invalid_values(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="track_width"):
        WIPParams.from_toml(_write(tmp_path, "track_width = -0.5\n"))
    with pytest.raises(ValueError, match="gravity"):
        WIPParams.from_toml(_write(tmp_path, 'gravity = "9.81"\n'))
    with pytest.raises(ValueError, match="motor_gain"):
        WIPParams.from_toml(_write(tmp_path, "motor_gain = nan\n"))
    with pytest.raises(ValueError, match="torque_limit"):
        WIPParams.from_toml(_write(tmp_path, "torque_limit = inf\n"))
    with pytest.raises(ValueError, match="wheel_mass"):
        WIPParams.from_toml(_write(tmp_path, "wheel_mass = true\n"))
    with pytest.raises(ValueError, match="preset"):
        WIPParams.from_toml(_write(tmp_path, 'preset = "segway"\n'))


# ---------------------------------------------------------------------- camera
@pytest.mark.parametrize("bad", [0.0, -600.0, math.nan, math.inf, True, "600", None])
def test_camera_focal_rejected(bad: object) -> None:
    with pytest.raises(ValueError, match="focal_px"):
        CameraParams(focal_px=bad)  # type: ignore[arg-type]


@pytest.mark.parametrize("field", ["width_px", "height_px"])
@pytest.mark.parametrize("bad", [0, -1, 800.0, 640.5, True, "800", math.nan, None])
def test_camera_size_rejected(field: str, bad: object) -> None:
    with pytest.raises(ValueError, match=field):
        CameraParams(**{field: bad})


@pytest.mark.parametrize("field", ["cx", "cy"])
@pytest.mark.parametrize("bad", [-1.0, 5000.0, math.nan, math.inf, "1"])
def test_camera_principal_point_rejected(field: str, bad: object) -> None:
    with pytest.raises(ValueError, match=field):
        CameraParams(**{field: bad})


@pytest.mark.parametrize("bad", [0.0, -0.45, math.nan, math.inf, False])
def test_camera_mount_height_rejected(bad: object) -> None:
    with pytest.raises(ValueError, match="mount_height"):
        CameraParams(mount_height=bad)  # type: ignore[arg-type]


def test_camera_defaults_and_fov() -> None:
    c = CameraParams()
    assert (c.focal_px, c.width_px, c.height_px, c.cx, c.cy) == (600.0, 800, 600, 400.0, 300.0)
    assert c.half_fov_h == pytest.approx(math.atan(400.0 / 600.0), rel=1e-15)
    assert c.half_fov_v == pytest.approx(math.atan(300.0 / 600.0), rel=1e-15)
    assert c.h_limits == (-400.0, 400.0) and c.n_limits == (-300.0, 300.0)
    c2 = CameraParams(width_px=1, height_px=1)
    assert (c2.cx, c2.cy) == (0.5, 0.5)


def test_camera_replace_dict_round_trip() -> None:
    c = CameraParams(focal_px=512.0, width_px=640, height_px=480, cx=300.0, mount_height=0.3)
    assert CameraParams.from_dict(c.to_dict()) == c
    c2 = c.replace(focal_px=700.0)
    assert c2.focal_px == 700.0 and c.focal_px == 512.0 and c2.width_px == 640
    with pytest.raises(ValueError, match="focal"):
        c.replace(focal_px=-1.0)
    with pytest.raises(ValueError, match="zoom"):
        c.replace(zoom=2.0)
    with pytest.raises(ValueError, match="zoom"):
        CameraParams.from_dict({"focal_px": 500.0, "zoom": 2.0})


def test_camera_for_robot() -> None:
    robot = WIPParams().replace(body_height=0.8)
    c = CameraParams.for_robot(robot)
    assert c.mount_height == pytest.approx(0.6, rel=1e-15)
    with pytest.raises(ValueError, match="fraction"):
        CameraParams.for_robot(robot, fraction=1.5)
