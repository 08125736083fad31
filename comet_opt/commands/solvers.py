"""``comet-opt solvers``: the registered deviation solvers, installed or not."""

from __future__ import annotations

import json

NAME = "solvers"
HELP = "list the deviation solvers: installed ones and the pip extra for missing ones"

_FORMULATION = {"exact": "closed form (SPEC §6)", "miqcp": "global MIQCP (SCIP)",
                "nlp": "dual separating-hyperplane NLP (casadi, local, multi-start)",
                "qp": "half-space QP variant (target in the disk)"}


def add_arguments(parser) -> None:
    parser.add_argument("--json", action="store_true", help="print a JSON list")


def _formulation(name: str) -> str:
    for key, text in _FORMULATION.items():
        if name == key or name.startswith(key + "-"):
            return text
    return ""


def run(args) -> int:
    from comet_opt.solvers import SOLVER_EXTRAS, available_solvers

    installed = available_solvers()
    rows = [{"name": n, "installed": True, "extra": SOLVER_EXTRAS.get(n),
             "formulation": _formulation(n)} for n in installed]
    rows += [{"name": n, "installed": False, "extra": e, "formulation": _formulation(n)}
             for n, e in SOLVER_EXTRAS.items() if n not in installed]
    if args.json:
        print(json.dumps(rows))
        return 0
    for r in rows:
        state = "installed" if r["installed"] else (
            f"missing: pip install 'comet-opt[{r['extra']}]'" if r["extra"] else "missing")
        print(f"{r['name']:<16}{state:<40}{r['formulation']}")
    return 0
