"""The ``comet-opt`` command line: discovers the modules of :mod:`comet_opt.commands`.

Every failure ends in one line on stderr and a non-zero status, never a traceback: bad input
(arguments, files, fields) exits 2 with ``comet-opt CMD: error: ...``; a failure at run time
(a solver, a device, a native program that aborted in its worker) exits 1 with
``comet-opt CMD: failed: ...``; anything unexpected exits 1 with ``internal error`` (set
``COMET_OPT_DEBUG=1`` for the traceback).
"""

from __future__ import annotations

import argparse
import importlib
import os
import pkgutil
import sys

from comet_opt.core.errors import CometOptError, InputError, SolverNotFound

from . import commands
from .commands import UsageError

__all__ = ["main", "build_parser", "UsageError"]


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line (no usage block)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        text = " ".join(str(message).split())
        self.exit(2, f"{self.prog}: error: {text} (see '{self.prog} --help')\n")


def _command_modules():
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda i: i.name):
        if info.name.startswith("_"):
            continue
        yield importlib.import_module(f"{commands.__name__}.{info.name}")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="comet-opt",
        description="CoMet: cohesion-aware crowd navigation with verifiable deviation solvers.")
    from . import __version__

    parser.add_argument("--version", action="version", version=f"comet-opt {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for mod in _command_modules():
        p = sub.add_parser(mod.NAME, help=mod.HELP, description=mod.HELP)
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def _one_line(exc: BaseException, limit: int = 400) -> str:
    msg = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
    text = " ".join(str(msg).split()) or type(exc).__name__
    return text if len(text) <= limit else text[:limit - 3] + "..."


#: Commands that never solve a deviation problem (no warm-up of the compiled solver).
_NO_DEVIATION = frozenset({"solvers", "eval-groups"})


def _warm_up(command: str) -> None:
    """Load the compiled exact solver and planner kernels before the command runs, so that no
    solve or control tick pays for it (issues 12 and 15; ``COMET_OPT_WARMUP=0`` skips it).
    Without numba, nothing."""
    if command in _NO_DEVIATION or os.environ.get("COMET_OPT_WARMUP", "1") == "0":
        return
    from comet_opt.planners.kernels import warm_up as warm_up_planners
    from comet_opt.solvers.exact import warm_up

    warm_up()
    warm_up_planners()


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit status (2 for bad input, naming the field; 1 for a
    failure at run time)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    name = f"comet-opt {args.command}"
    debug = os.environ.get("COMET_OPT_DEBUG", "") not in ("", "0")
    try:
        _warm_up(args.command)
        return int(args._run(args) or 0)
    except (InputError, SolverNotFound, ValueError, KeyError, OSError) as exc:
        if debug:
            raise
        print(f"{name}: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except (CometOptError, RuntimeError) as exc:   # a device or solver failed at run time
        if debug:
            raise
        print(f"{name}: failed: {_one_line(exc)}", file=sys.stderr)
        return 1
    except MemoryError:
        print(f"{name}: failed: out of memory", file=sys.stderr)
        return 1
    except Exception as exc:  # noqa: BLE001 - one line, never a traceback (module docstring)
        if debug:
            raise
        print(f"{name}: internal error: {type(exc).__name__}: {_one_line(exc)} "
              "(COMET_OPT_DEBUG=1 shows the traceback)", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
