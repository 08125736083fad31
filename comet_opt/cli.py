"""The ``comet-opt`` command line: discovers the modules of :mod:`comet_opt.commands`."""

from __future__ import annotations

import argparse
import importlib
import json
import os
import pkgutil
import sys

from comet_opt.core.problem import CometOptError

from . import commands
from .commands import UsageError

__all__ = ["main", "build_parser", "UsageError"]


def _command_modules():
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda i: i.name):
        if info.name.startswith("_"):
            continue
        yield importlib.import_module(f"{commands.__name__}.{info.name}")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="comet-opt",
        description="CoMet: cohesion-aware crowd navigation with verifiable deviation solvers.")
    from . import __version__

    parser.add_argument("--version", action="version", version=f"comet-opt {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for mod in _command_modules():
        p = sub.add_parser(mod.NAME, help=mod.HELP, description=mod.HELP)
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


#: Commands that never solve a deviation problem (no warm-up of the compiled solver).
_NO_DEVIATION = frozenset({"solvers", "eval-groups"})


def _warm_up(command: str) -> None:
    """Load the compiled exact solver before the command runs, so that no solve on a control
    path pays for it (issue 15; ``COMET_OPT_WARMUP=0`` skips it). Without numba, nothing."""
    if command in _NO_DEVIATION or os.environ.get("COMET_OPT_WARMUP", "1") == "0":
        return
    from comet_opt.solvers.exact import warm_up

    warm_up()


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit status (2 for bad input, naming the field)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    _warm_up(args.command)
    try:
        return int(args._run(args) or 0)
    except (UsageError, ValueError, KeyError, json.JSONDecodeError, OSError) as exc:
        msg = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
        print(f"comet-opt {args.command}: error: {msg}", file=sys.stderr)
        return 2
    except (CometOptError, RuntimeError) as exc:   # a device or solver failed at run time
        print(f"comet-opt {args.command}: failed: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
