"""The rendered camera: an image of the landmark from the robot, its dots detected, and
the annulus task seen through rendered images instead of projected points.

Renders the five-ball landmark as the body camera sees it from 2.5 m while pitching
(motion blur, shot and read noise), writes it as a PNG, detects the dots on it with the
OpenCV reference detector and compares them with the pinhole projection of their
centres; then runs the PFL annulus task on the point model and on rendered images (the
compiled ROI detector) and prints both outcomes. The PNG also works with
``wipservo detect landmark_view.png``.

Usage::

    python examples/07_rendered_camera.py [OUTPUT_DIR]    # default ./example_output
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import cv2
import numpy as np

from wipservo.experiments.rendered import rendered_task
from wipservo.params import CameraParams, ImageParams, LandmarkParams, WIPParams
from wipservo.sim.view import render_view
from wipservo.vision import landmark_points, project_world_points
from wipservo.vision.detect import detect_dots


def main(out: Path) -> None:
    """Write ``landmark_view.png`` and print the detection and the task outcomes."""
    robot = WIPParams.segway_rmp200()
    camera = CameraParams.for_robot(robot)
    # five dark balls at the origin, the plane's normal along -y; the robot 2.5 m away
    # on that normal, looking at it, pitched 0.05 rad and pitching at 0.8 rad/s
    landmark = LandmarkParams(position_xy=(0.0, 0.0), facing=-math.pi / 2, form="spheres")
    state = np.array([0.0, -2.5, math.pi / 2, 0.05, 0.0, 0.0, 0.8, 0.0, 0.0])
    image = ImageParams(model="rendered", exposure=0.004)
    img = render_view(state, robot=robot, camera=camera, landmark=landmark, image=image,
                      seed=1)
    cv2.imwrite(str(out / "landmark_view.png"), img)
    print("wrote", out / "landmark_view.png", f"({img.shape[1]} x {img.shape[0]}, "
          f"{img.min()}-{img.max()} DN)")

    det = detect_dots(img, camera, landmark)
    truth = project_world_points(landmark_points(landmark, camera, robot), *state[:4],
                                 focal_px=camera.focal_px, axle_height=robot.wheel_radius,
                                 mount_height=camera.mount_height)
    for i in range(5):
        err = math.hypot(det["h"][i] - truth.h[i], det["n"][i] - truth.n[i])
        print(f"  dot {i}: found {bool(det['valid'][i])}, h {det['h'][i]:8.3f} n "
              f"{det['n'][i]:8.3f} px, {err:.3f} px from the projected centre")

    out_task = rendered_task(("pfl",), plate_plant=None)
    for r in out_task["rows"]:
        t = r["completion_time"]
        print(f"annulus task, PFL, {r['camera']:8s} camera: {r['status']}"
              f"{'' if t is None else f' at {t:.2f} s'}, theta estimate error RMS "
              f"{r['rms_theta_error']:.2g} rad, {r['wall_s']:.2f} s wall")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", nargs="?", default="example_output", type=Path,
                        help="output folder (default: ./example_output)")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    main(args.out)
