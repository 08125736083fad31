"""Sub-commands of the ``comet-opt`` command line, one module each.

A command module defines ``NAME`` (the sub-command), ``HELP`` (one line),
``add_arguments(parser)`` and ``run(args) -> int``. Heavy imports stay inside ``run`` so that
``comet-opt --help`` is fast. Every command checks its arguments and its output folder before
it computes: numeric arguments use the argparse types below (a bad value is a one-line
argparse error, exit 2), output folders :func:`comet_opt.core.files.check_output_dir`. Input
errors are raised as :class:`UsageError` (or any ``ValueError`` naming the field); the entry
point prints them as one line and exits 2.
"""

from __future__ import annotations

import argparse
import math

from comet_opt.core.errors import UsageError

__all__ = ["UsageError", "int_at_least", "finite_float"]


def int_at_least(low: int, high: int | None = None):
    """An argparse ``type``: an integer ``>= low`` (and ``<= high``)."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text[:40]!r}") from None
        if value < low or (high is not None and value > high):
            bound = f">= {low}" if high is None else f"in [{low}, {high}]"
            raise argparse.ArgumentTypeError(f"must be {bound}, got {value}")
        return value

    parse.__name__ = f"integer >= {low}"
    return parse


def finite_float(low: float | None = None, *, strict: bool = False, high: float | None = None):
    """An argparse ``type``: a finite float ``>= low`` (``> low`` when ``strict``)."""
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text[:40]!r}") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"must be finite, got {text[:40]}")
        if low is not None and (value <= low if strict else value < low):
            raise argparse.ArgumentTypeError(f"must be {'>' if strict else '>='} {low:g}, "
                                             f"got {value:g}")
        if high is not None and value > high:
            raise argparse.ArgumentTypeError(f"must be <= {high:g}, got {value:g}")
        return value

    parse.__name__ = "number"
    return parse
