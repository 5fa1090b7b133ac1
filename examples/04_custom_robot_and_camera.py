"""Swap in another robot and another camera, from a TOML file, and run the annulus task.

The script writes ``my_robot.toml`` (the Pathak-model robot with a lower torque limit and
a wide-angle 640x480 camera mounted lower on the body), loads it back with
``WIPParams.from_toml`` / ``CameraParams.from_toml`` - edit that file to try your own
robot - and runs the visual-servo task with the PFL balance controller.

Usage::

    python examples/04_custom_robot_and_camera.py [OUTPUT_DIR]    # default ./example_output
"""

from __future__ import annotations

import argparse
from pathlib import Path

from wipservo import CameraParams, WIPParams
from wipservo.experiments.annulus import AnnulusTask, run_annulus
from wipservo.viz.annulus_plots import plot_annulus_run

TOML = """\
# Robot: start from a preset and override fields (SI units; see WIPParams).
[robot]
preset = "pathak"
torque_limit = 60.0

# Camera: pinhole in pixels, mounted mount_height metres up the body from the axle.
[camera]
focal_px = 420.0
width_px = 640
height_px = 480
mount_height = 0.35
"""


def main(out: Path) -> None:
    """Write and load the TOML file, run the task, save ``custom_robot_annulus.png``."""
    path = out / "my_robot.toml"
    path.write_text(TOML)
    robot = WIPParams.from_toml(path, table="robot")
    camera = CameraParams.from_toml(path)  # reads the [camera] table
    # equivalently in code: WIPParams.pathak().replace(torque_limit=60.0)
    print(f"robot: body {robot.body_mass:g} kg, wheel radius {robot.wheel_radius:g} m, "
          f"torque limit {robot.torque_limit:g} N m")
    print(f"camera: {camera.width_px}x{camera.height_px} px, focal {camera.focal_px:g} px, "
          f"half FOV {camera.half_fov_h:.3f} rad, mounted {camera.mount_height:g} m up")
    task = AnnulusTask(r0=3.5)
    res = run_annulus("pfl", robot=robot, camera=camera, task=task)
    m = res.meta["metrics"]
    done = m["completion_time"]
    print(f"PFL: status {res.status}, completion {'-' if done is None else f'{done:.2f} s'}, "
          f"max |rho| {m['max_abs_rho']:.3f} rad, max |beta| {m['max_abs_beta']:.3f} rad")
    fig = plot_annulus_run(res, title="Annulus task: Pathak robot, wide-angle camera")
    fig.savefig(out / "custom_robot_annulus.png", dpi=110)
    print("wrote", out / "custom_robot_annulus.png")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", nargs="?", default="example_output", type=Path,
                        help="output folder (default: ./example_output)")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    main(args.out)
