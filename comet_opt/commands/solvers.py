"""``comet-opt solvers``: the registered deviation solvers, installed or not."""

from __future__ import annotations

import json

NAME = "solvers"
HELP = "list the deviation solvers: installed ones and the pip extra for missing ones"


def add_arguments(parser) -> None:
    parser.add_argument("--json", action="store_true", help="print a JSON list")


def run(args) -> int:
    from comet_opt.solvers import available_solvers, registered_solvers

    installed = set(available_solvers())
    rows = [{"name": n, "kind": info.kind, "installed": n in installed, "extra": info.extra,
             "formulation": info.description} for n, info in registered_solvers().items()]
    if args.json:
        print(json.dumps(rows))
        return 0
    for r in rows:
        state = "installed" if r["installed"] else (
            f"missing: pip install 'comet-opt[{r['extra']}]'" if r["extra"] else "missing")
        print(f"{r['name']:<16}{r['kind']:<9}{state:<40}{r['formulation']}")
    return 0
