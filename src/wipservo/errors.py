"""The tool's own error types.

:class:`InputError` is raised for bad input only: a value out of its declared range, an
unknown key, a file that is not what it should be. The command line turns it into exit
code 2 with its one-line message; any other exception is an internal error (exit 3).
Both subclass the built-in types a Python caller would catch (``ValueError``,
``FileNotFoundError``).
"""

from __future__ import annotations

__all__ = ["InputError", "InputFileError"]


class InputError(ValueError):
    """Bad input: the message names the field (or file), the value and what is allowed."""


class InputFileError(InputError, FileNotFoundError):
    """A named input file that does not exist or is not a file."""
