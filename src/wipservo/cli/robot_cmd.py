"""``wipservo robot`` and ``wipservo servo-node``: the annulus task as two processes on
ROS 2 topics over DDS (issue 22, ``docs/robot.md``).

Both take the scenario as ``wipservo run`` does (an annulus scenario file or
``--scenario annulus``, ``--plant``, ``--set``) and must be given the same one.
"""

from __future__ import annotations

import json
import logging
import sys
from typing import Any

import click

from ..errors import InputError
from ._errors import EXIT_CODES_EPILOG, EXIT_FAILURE_STATUS, exit_for_status, handle_errors
from ._options import (
    Number,
    option,
    out_file_option,
    parse_set,
    plant_option,
    resolve_scenario,
    scenario_arguments,
)

__all__ = ["robot", "servo_node"]


def _remaps(items: tuple[str, ...]) -> dict[str, str]:
    from ..ros.dds import dds_topic

    out = {}
    for item in items:
        src, sep, dst = item.partition("=")
        if not sep:
            raise InputError(f"--remap {item!r}: expected FROM=TO, e.g. "
                             "/cmd_vel=/robot/cmd_vel")
        for name in (src, dst):
            try:
                dds_topic(name)
            except ValueError as exc:
                raise InputError(f"--remap {item!r}: {exc}") from None
        out[src if src.startswith("/") else "/" + src] = dst
    return out


def _need_dds() -> None:
    """A one-line error (exit 2) naming the extra when cyclonedds is missing."""
    from .._optional import require

    require("cyclonedds", "the robot bridge")


def _participant(domain_id: int, loopback: bool, remap: dict[str, str]) -> Any:
    from ..ros import dds

    config = dds.loopback_config(domain_id) if loopback else None
    return dds.Participant(domain_id, config=config, remap=remap)


def _setup(scenario_arg: str | None, scenario_opt: str | None, plant: str | None,
           sets: tuple[str, ...]) -> Any:
    from ..ros.bridge import setup_from_scenario

    if scenario_arg is None and scenario_opt is None:
        scenario_opt = "annulus"  # the bridge runs the annulus task
    scenario_file, name = resolve_scenario(scenario_arg, scenario_opt, ("annulus",))
    return setup_from_scenario(scenario_file, name, plant, parse_set(sets, "annulus"))


def _positive(what: str) -> Number:
    return Number(float, 0.0, None, low_open=True, what=what)


def _common(fn: Any) -> Any:
    opts = [
        scenario_arguments,
        plant_option(),
        option("--set"),
        click.option("--domain-id", default=0, show_default=True,
                     type=Number(int, 0, 232, what="DDS domain, ROS_DOMAIN_ID"),
                     help="DDS domain (ROS_DOMAIN_ID)."),
        click.option("--loopback", is_flag=True, help="Confine DDS to the loopback "
                     "interface (127.0.0.1, no multicast); else CYCLONEDDS_URI or "
                     "Cyclone's defaults apply."),
        click.option("--remap", "remaps", multiple=True, metavar="FROM=TO",
                     help="Remap a ROS topic, e.g. /cmd_vel=/robot/cmd_vel (repeatable)."),
        option("--json"),
    ]
    for opt in reversed(opts):
        fn = opt(fn)
    return fn


@click.command(epilog=EXIT_CODES_EPILOG)
@_common
@click.option("--mode", type=click.Choice(["lockstep", "realtime"]), default="lockstep",
              show_default=True, help="lockstep: the simulated clock waits for each "
              "frame's command; realtime: it follows the wall clock.")
@click.option("--watchdog", "watchdog_s", default=0.5, show_default=True,
              type=_positive("s"),
              help="Seconds without a valid command after which the robot stops and "
              "balances in place.")
@click.option("--speed", default=1.0, show_default=True,
              type=_positive("simulated s per wall s"),
              help="realtime: simulated seconds per wall second.")
@click.option("--wait-host", "wait_host_s", default=120.0, show_default=True,
              type=_positive("s"),
              help="Seconds to wait for a servo node to appear.")
@click.option("--v-max", default=2.0, show_default=True,
              type=_positive("m/s"),
              help="Largest accepted |linear.x| of /cmd_vel [m/s].")
@click.option("--omega-max", default=4.0, show_default=True,
              type=_positive("rad/s"),
              help="Largest accepted |angular.z| of /cmd_vel [rad/s].")
@out_file_option("the run's time series (.npz, as wipservo run --out writes)")
@handle_errors
def robot(scenario_arg: str | None, scenario_opt: str | None, plant: str | None,
          sets: tuple[str, ...], domain_id: int, loopback: bool, remaps: tuple[str, ...],
          as_json: bool, mode: str, watchdog_s: float, speed: float, wait_host_s: float,
          v_max: float, omega_max: float, out_path: str | None) -> None:
    """The simulated robot: plant, sensors, camera and balance controller, publishing
    /clock, /imu, /joint_states, /odom and /camera/detections at each camera frame and
    taking geometry_msgs/Twist on /cmd_vel.

    Exit code 1 when the run ends in a failure status (or no servo node appeared).
    """
    from .._atomic import ensure_writable_file

    _need_dds()
    from ..ros.robot import RobotLoop, RobotOptions

    if out_path is not None:
        ensure_writable_file(out_path, "--out")
    options = RobotOptions(mode=mode, watchdog_s=watchdog_s, speed=speed,
                           wait_host_s=wait_host_s, v_max=v_max, omega_max=omega_max)
    setup = _setup(scenario_arg, scenario_opt, plant, sets)
    node = _participant(domain_id, loopback, _remaps(remaps))
    loop = RobotLoop(setup, node, options)
    try:
        res, summary = loop.run()
    except TimeoutError as exc:
        click.echo(f"wipservo robot: {exc}", err=True)
        sys.exit(EXIT_FAILURE_STATUS)
    if out_path is not None:
        res.save(out_path)
    if as_json:
        click.echo(json.dumps(summary, indent=2, default=float))
    else:
        lat = summary["latency_ms"]
        click.echo(f"robot [{setup.plant_kind}, {mode}]: {res.status}  {res.message}")
        click.echo(f"  frames {summary['frames']}, answered {summary['answered']}, "
                   f"missed {summary['missed_frames']}")
        if lat["n"]:
            click.echo(f"  command latency ms: median {lat['median']:.2f}, p99 "
                       f"{lat['p99']:.2f}, max {lat['max']:.2f}")
        for ev in summary["watchdog"]:
            click.echo(f"  watchdog at t = {ev['t_trigger']:.3f} s (last command "
                       f"t = {ev['t_last_command']:.3f} s); standstill "
                       f"t = {ev['t_standstill']}; resumed t = {ev['t_resumed']}")
    sys.stdout.flush()
    sys.exit(exit_for_status(res.status))


@click.command("servo-node", epilog=EXIT_CODES_EPILOG)
@_common
@click.option("--wait-robot", "wait_robot_s", default=120.0, show_default=True,
              type=_positive("s"),
              help="Seconds to wait for a robot to appear.")
@click.option("--progress", "progress_s", default=5.0, show_default=True,
              type=Number(float, 0.0, None, what="s of robot time"),
              help="Log a progress line every this many seconds of robot time (0: never).")
@handle_errors
def servo_node(scenario_arg: str | None, scenario_opt: str | None, plant: str | None,
               sets: tuple[str, ...], domain_id: int, loopback: bool,
               remaps: tuple[str, ...], as_json: bool, wait_robot_s: float,
               progress_s: float) -> None:
    """The host side: detection pairing, estimation and the switched servo, taking
    /camera/detections and /odom and publishing /cmd_vel and /servo/status.

    Exits 0 when the servo ends the task or the robot goes away; 1 when no robot appeared.
    """
    _need_dds()
    from ..ros.servo_node import ServoNode

    setup = _setup(scenario_arg, scenario_opt, plant, sets)
    node = _participant(domain_id, loopback, _remaps(remaps))
    host = ServoNode(setup, node, progress_s=progress_s)
    logging.getLogger("wipservo.ros").info("servo-node: ready on domain %d", domain_id)
    try:
        summary = host.run(wait_robot_s=wait_robot_s)
    except TimeoutError as exc:
        click.echo(f"wipservo servo-node: {exc}", err=True)
        sys.exit(EXIT_FAILURE_STATUS)
    if as_json:
        click.echo(json.dumps(summary, indent=2))
    else:
        click.echo(f"servo-node: {summary['why']} ({summary['answered']} frames answered)")
