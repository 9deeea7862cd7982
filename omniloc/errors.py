"""The exceptions that mean "the input was wrong", as opposed to a bug.

Every public function and command raises ``InputError`` (a ``ValueError``) for a
bad value and ``InputTypeError`` (a ``TypeError``) for an argument of the wrong
type; the message names the parameter, file or option, the value received and
what is allowed. The command line turns either into exit status 2 and one line
on stderr; any other exception is a bug (exit status 3). More specific classes
(``WorldError``, ``ImageFileError``, ``CLIError``, ``DegenerateGeometryError``)
derive from ``InputError``.
"""

from __future__ import annotations

__all__ = ["InputError", "InputTypeError"]


class InputError(ValueError):
    """An input value (argument, option, file content) is invalid; the message says which, the value and what is allowed."""


class InputTypeError(TypeError):
    """An argument has the wrong type; the message names the parameter, the type received and the types allowed."""
