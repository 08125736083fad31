"""The library's one error root and its typed subclasses (in the style of qpsolvers).

Every error comet-opt raises on purpose is a :class:`CometOptError`. Bad input of any kind (a
JSON field, a parameter, a command-line argument, a malformed problem) is an
:class:`InputError`, which is also a ``ValueError`` so that callers catching the standard
exception keep working; its message starts with the name of the offending field. Failures of a
backend at run time are :class:`SolverError`; an unknown or uninstalled backend is
:class:`SolverNotFound` (also a ``KeyError``).
"""

from __future__ import annotations

__all__ = ["CometOptError", "InputError", "ProblemError", "ParamsError", "UsageError",
           "UnknownName", "SolverError", "SolverNotFound"]


class CometOptError(Exception):
    """Base class of the library's own errors."""


class InputError(CometOptError, ValueError):
    """Bad input (a file, a field, an argument); the message names the field."""


class ProblemError(InputError):
    """A deviation problem is malformed; the message names the offending field."""


class ParamsError(InputError):
    """A parameter is missing, of the wrong type or out of range; the message names it."""


class UsageError(InputError):
    """Bad input on the command line or in an input file; the message names the field."""


class UnknownName(InputError, KeyError):
    """An unknown registry name (a planner, a robot profile); also a ``KeyError``."""

    def __str__(self) -> str:  # KeyError quotes its message; keep it readable.
        return str(self.args[0]) if self.args else ""


class SolverError(CometOptError):
    """A backend failed in a way that cannot be reported as a result status."""


class SolverNotFound(CometOptError, KeyError):
    """The requested solver is unknown or its backend is not installed."""

    def __str__(self) -> str:  # KeyError quotes its message; keep it readable.
        return str(self.args[0]) if self.args else ""
