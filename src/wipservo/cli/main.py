"""The ``wipservo`` command (SPEC.md 3): the group and its commands.

Each command lives in its own module (``<name>_cmd.py``) and is registered below with
one ``cli.add_command`` line; the options several commands share are defined once in
:mod:`wipservo.cli._options`, the exit codes in :mod:`wipservo.cli._errors`.

Exit codes (:mod:`wipservo.cli._errors`): 0 success, 1 a run ended in a failure status
(fell, lost_landmark, timeout, diverged, off_goal, wheel_lift, wheel_slip; with
``--plant both`` the worst decides), 2 bad
input or an unwritable output (one line naming the file or flag, the field, the value and
what is allowed; never a traceback), 3 internal error (one line; ``--debug`` shows the
traceback), 130 interrupted.
"""

from __future__ import annotations

import click

from .. import __version__
from ._errors import EXIT_BAD_INPUT, EXIT_CODES_EPILOG, EXIT_FAILURE_STATUS, WipservoGroup
from ._options import DEBUG_HELP
from .animate_cmd import animate
from .characterize_cmd import characterize
from .compile_cmd import compile_kernels
from .detect_cmd import detect
from .mcap_cmd import mcap
from .params_cmd import load_robot_toml, params
from .reproduce_cmd import reproduce
from .robot_cmd import robot, servo_node
from .run_cmd import run
from .scenarios_cmd import scenarios
from .study_cmd import study
from .sweep_cmd import sweep

__all__ = ["cli", "main", "EXIT_BAD_INPUT", "EXIT_FAILURE_STATUS", "load_robot_toml"]


@click.group(cls=WipservoGroup, context_settings={"help_option_names": ["-h", "--help"]},
             epilog=EXIT_CODES_EPILOG)
@click.version_option(__version__, prog_name="wipservo")
@click.option("--debug", is_flag=True, help=DEBUG_HELP)
@click.pass_context
def cli(ctx: click.Context, debug: bool) -> None:
    """Visual-servo velocity and pose control of a wheeled inverted pendulum."""
    ctx.obj = {"debug": debug}


# one line per command (keep them sorted)
cli.add_command(animate)
cli.add_command(characterize)
cli.add_command(compile_kernels)
cli.add_command(detect)
cli.add_command(mcap)
cli.add_command(params)
cli.add_command(reproduce)
cli.add_command(robot)
cli.add_command(run)
cli.add_command(scenarios)
cli.add_command(servo_node)
cli.add_command(study)
cli.add_command(sweep)


def _log_to_stderr() -> None:
    """The package's log lines (e.g. why ``--engine auto`` runs a component interpreted)
    as one ``wipservo: ...`` line each on stderr."""
    import logging

    log = logging.getLogger("wipservo")
    if not log.handlers:
        handler = logging.StreamHandler()
        handler.setFormatter(logging.Formatter("wipservo: %(message)s"))
        log.addHandler(handler)
        log.setLevel(logging.INFO)
        log.propagate = False


def main() -> None:
    """Console-script entry point."""
    _log_to_stderr()
    cli(prog_name="wipservo")


if __name__ == "__main__":  # pragma: no cover
    main()
