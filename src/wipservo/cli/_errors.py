"""Exit codes and error handling shared by every ``wipservo`` command.

========  ==========================================================================
exit      meaning
========  ==========================================================================
0         success
1         a run ended in a failure status (fell, lost_landmark, timeout, diverged,
          off_goal, wheel_lift, wheel_slip)
2         bad input or an output that cannot be written: one line naming the file or
          flag, the field, the value and what is allowed
3         internal error: one line, plus "run with --debug for the traceback"; or a
          worker process lost twice (e.g. to the out-of-memory killer): one line that
          says how many runs are committed and that ``--resume`` continues the study
130       interrupted (Ctrl-C); worker processes end with the parent
========  ==========================================================================

``--debug`` (before or after the command name) prints the traceback as well.

What is bad input (exit 2): :class:`wipservo.errors.InputError` (the tool's own
validation errors), click's usage errors, an output that cannot be written
(:class:`~wipservo._atomic.OutputError`, a full disk, no permission), a missing optional
package and ``--engine compiled`` with a component that cannot compile. Everything else
is an internal error (exit 3, one line naming ``--debug``): somebody else's
``ValueError`` or ``KeyError`` is no verdict on the user's input.
(:data:`LEGACY_VALUEERROR_IS_INPUT` set to true restores the earlier rule, under which any
``ValueError``, ``KeyError``, ``FileNotFoundError`` or ``OSError`` counted too.)
"""

from __future__ import annotations

import errno
import functools
import sys
import traceback
from collections.abc import Callable
from typing import Any

import click

from .._atomic import OutputError
from ..errors import InputError
from ._options import debug_option

__all__ = ["LEGACY_VALUEERROR_IS_INPUT", "EXIT_OK", "EXIT_FAILURE_STATUS", "EXIT_BAD_INPUT",
           "EXIT_INTERNAL", "EXIT_INTERRUPTED", "EXIT_CODES_EPILOG", "SUCCESS_STATUSES",
           "handle_errors", "WipservoGroup", "one_line", "worst_status", "exit_for_status"]

#: True: a plain ``ValueError``, ``KeyError``, ``FileNotFoundError`` or any ``OSError`` from
#: anywhere is bad input (exit 2), as before issue 23 item 8. False: only the tool's own
#: :class:`~wipservo.errors.InputError` (and the types listed in the module docstring) is;
#: any other exception is an internal error (exit 3). Flip it once the package's raise
#: sites raise :class:`~wipservo.errors.InputError` (done: every validation of the package
#: raises it, ``tools/strict_input_errors.py`` prints ``0 of N``).
LEGACY_VALUEERROR_IS_INPUT = False

#: ``OSError`` numbers that mean an output cannot be written (exit 2 in either setting).
_OUTPUT_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EACCES, errno.EPERM,
                            errno.EROFS, errno.ENOTDIR, errno.EISDIR, errno.EEXIST,
                            errno.ENAMETOOLONG, errno.EFBIG})

EXIT_OK = 0
EXIT_FAILURE_STATUS = 1
EXIT_BAD_INPUT = 2
EXIT_INTERNAL = 3
EXIT_INTERRUPTED = 130

#: The only statuses that count as success (``wipservo run`` exits 0).
SUCCESS_STATUSES = ("completed", "done")
#: Failure statuses from worst to least bad (``--plant both``: the worst decides).
_FAILURE_ORDER = ("diverged", "wheel_lift", "wheel_slip", "fell", "lost_landmark",
                  "off_goal", "timeout")

EXIT_CODES_EPILOG = (
    "\b\nExit codes: 0 success; 1 a run ended in a failure status (fell, lost_landmark, "
    "timeout, diverged, off_goal, wheel_lift, wheel_slip); 2 bad input or an unwritable "
    "output (one line); 3 internal error (run with --debug for the traceback); 130 "
    "interrupted (Ctrl-C)."
)


def one_line(msg: object) -> str:
    """``msg`` as a single line (newlines become ``"; "``)."""
    return "; ".join(part.strip() for part in str(msg).splitlines() if part.strip())


def worst_status(statuses: list[str]) -> str:
    """The worst of several run statuses (a failure beats a success)."""
    for s in _FAILURE_ORDER:
        if s in statuses:
            return s
    for s in statuses:
        if s not in SUCCESS_STATUSES:
            return s
    return statuses[0] if statuses else "completed"


def exit_for_status(status: str) -> int:
    """Exit code for a run's status: 0 for completed/done, else 1."""
    return EXIT_OK if status in SUCCESS_STATUSES else EXIT_FAILURE_STATUS


def _debug_requested(kwargs: dict[str, Any]) -> bool:
    debug = bool(kwargs.pop("debug", False))
    ctx = click.get_current_context(silent=True)
    if ctx is not None:
        root = ctx.find_root()
        debug = debug or bool((root.obj or {}).get("debug"))
    return debug


def _bad_input(exc: BaseException, legacy: bool | None = None) -> str | None:
    """The one-line message of a user error, or ``None`` for an internal error.

    ``legacy``: :data:`LEGACY_VALUEERROR_IS_INPUT` when ``None`` (read at each call).
    """
    from .._optional import MissingDependencyError
    from ..sim.compiled import NotCompilableError

    if legacy is None:
        legacy = LEGACY_VALUEERROR_IS_INPUT
    if isinstance(exc, InputError | OutputError | MissingDependencyError):
        return str(exc)
    if isinstance(exc, NotCompilableError):
        return f"--engine compiled: {exc} (use --engine auto or python)"
    if legacy:
        if isinstance(exc, KeyError):
            return str(exc.args[0]) if exc.args else "missing key"
        if isinstance(exc, FileNotFoundError | ValueError):
            return str(exc)
    if isinstance(exc, OSError) and (legacy or exc.errno in _OUTPUT_ERRNOS):
        name = f" {exc.filename!r}" if exc.filename else ""
        return f"cannot write{name}: {exc.strerror or exc}"
    return None


def handle_errors(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Add ``--debug`` to a command and map its errors to the exit codes above."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        debug = _debug_requested(kwargs)
        try:
            return fn(*args, **kwargs)
        except (SystemExit, click.exceptions.Exit, click.ClickException):
            raise
        except KeyboardInterrupt:
            sys.stderr.flush()
            sys.exit(EXIT_INTERRUPTED)
        except Exception as exc:
            from ..experiments.execute import WorkerLostError

            if debug:
                traceback.print_exc()
            if isinstance(exc, WorkerLostError):  # not the user's input, not our bug
                click.echo(f"wipservo: error: {one_line(exc)}", err=True)
                sys.exit(EXIT_INTERNAL)
            msg = _bad_input(exc)
            if msg is not None:
                click.echo(f"wipservo: error: {one_line(msg)}", err=True)
                sys.exit(EXIT_BAD_INPUT)
            click.echo(f"wipservo: internal error: {type(exc).__name__}: {one_line(exc)} "
                       "(run with --debug for the traceback)", err=True)
            sys.exit(EXIT_INTERNAL)

    return debug_option(wrapper)


class WipservoGroup(click.Group):
    """A group whose usage errors are one line (exit 2) and whose Ctrl-C exits 130."""

    def main(self, args: Any = None, prog_name: str | None = None,
             complete_var: str | None = None, standalone_mode: bool = True,
             **extra: Any) -> Any:
        """Run the command line (as :meth:`click.Group.main`, with the exit codes above)."""
        try:
            rv = super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        except click.exceptions.Abort:  # Ctrl-C outside a command body
            rv = EXIT_INTERRUPTED
        except click.ClickException as exc:
            hint = ""
            if isinstance(exc, click.UsageError) and exc.ctx is not None:
                hint = f" (see {exc.ctx.command_path} --help)"
            click.echo(f"wipservo: error: {one_line(exc.format_message())}{hint}", err=True)
            rv = EXIT_BAD_INPUT
        except KeyboardInterrupt:
            rv = EXIT_INTERRUPTED
        if not standalone_mode:
            return rv
        sys.exit(rv if isinstance(rv, int) else EXIT_OK)
