"""The tool's own error types: the only exceptions the command line reports as bad input.

``wipservo`` maps :class:`InputError` (and its subclasses) to exit code 2 with its message
as one line; any other exception is an internal error (exit 3, one line naming
``--debug``). Raise :class:`InputError` where *the user's input* is wrong (a flag, a
field of a scenario file, a damaged input file), never for a broken invariant of the
code: a ``ValueError`` from deep inside a library (matplotlib's "Axis limits cannot be
NaN or Inf") is not the user's fault and must not pass as bad input.

The message names the flag or field, the value and what is allowed, on one line, e.g.
``InputError("--jobs 0: allowed an integer in [1, 1024] (worker processes)")``.

Both types are ``ValueError`` (and :class:`InputFileError` a ``FileNotFoundError``), so
code that catches those keeps working.
"""

from __future__ import annotations

__all__ = ["InputError", "InputFileError"]


class InputError(ValueError):
    """The tool's own validation errors: bad input, exit 2.

    The message is one line naming the flag, field or file, the value and what is
    allowed.
    """


class InputFileError(InputError, FileNotFoundError):
    """An input file that does not exist (or is not a file): bad input, exit 2.

    Give the message as the only argument (``InputFileError(f"{path!r}: not found")``);
    ``filename`` is not set.
    """
