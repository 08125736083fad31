"""``comet-opt deviation PROBLEM.json [--solver NAME]``: one deviation problem (SPEC §6)."""

from __future__ import annotations

import json

NAME = "deviation"
HELP = "solve one deviation problem (SPEC §6 JSON contract) and print the answer as JSON"


def add_arguments(parser) -> None:
    parser.add_argument("problem", help="problem JSON file ('-' for standard input)")
    parser.add_argument("--solver", default="exact",
                        help="registered solver name (see 'comet-opt solvers'); default exact")
    parser.add_argument("--certificate", action="store_true",
                        help="add the exact solver's certificate (cuts, free/blocked intervals)")


def run(args) -> int:
    from comet_opt.core.contracts import load_json, parse_deviation_problem
    from comet_opt.solvers import solve_deviation

    problem = parse_deviation_problem(load_json(args.problem))
    result = solve_deviation(problem, args.solver)
    out = result.to_json()
    if args.certificate and hasattr(result.certificate, "to_json"):
        out["certificate"] = result.certificate.to_json()
    if args.solver != "exact":
        out["solver"] = {"name": result.solver, "status": result.status,
                         "solve_time": result.solve_time, "iterations": result.iterations,
                         "residual": result.residual}
    print(json.dumps(out))
    return 0
