"""``comet-opt deviation PROBLEM.json [--solver NAME]``: one deviation problem (SPEC §6).

A native solver (every one but ``exact`` and ``batched``) runs in a worker process under
``--time-limit``: its own time limit where it has one, and the worker is killed
:data:`~comet_opt.solvers.isolation.GRACE` seconds later if it has not answered. A solver that
fails, times out or crashes its worker is reported as such: the output is the safe fallback
(mode ``infeasible``, ``phi`` null: stop), the solver status says what happened, one line on
stderr says it too, and the exit status is 1.
"""

from __future__ import annotations

from . import finite_float

NAME = "deviation"
HELP = "solve one deviation problem (SPEC §6 JSON contract) and print the answer as JSON"


def add_arguments(parser) -> None:
    parser.add_argument("problem", help="problem JSON file ('-' for standard input)")
    parser.add_argument("--solver", default="exact",
                        help="registered solver name (see 'comet-opt solvers'); default exact")
    parser.add_argument("--certificate", action="store_true",
                        help="add the exact solver's certificate (cuts, free/blocked intervals)")
    parser.add_argument("--time-limit", type=finite_float(0.0, strict=True, high=3600.0),
                        default=10.0, metavar="S",
                        help="seconds for a native solver (default 10)")


def run(args) -> int:
    import sys

    from comet_opt.core.contracts import load_json, parse_deviation_problem
    from comet_opt.core.files import json_text
    from comet_opt.solvers import solver_info
    from comet_opt.solvers.isolation import GRACE, solve_isolated
    from comet_opt.solvers.programs import FAILURE_STATUSES

    info = solver_info(args.solver)                       # unknown solver: before any work
    problem = parse_deviation_problem(load_json(args.problem))
    settings = {"time_limit": args.time_limit} if info.time_limit else {}
    result = solve_isolated(problem, args.solver, timeout=args.time_limit + GRACE, **settings)
    out = result.to_json()
    if args.certificate and hasattr(result.certificate, "to_json"):
        out["certificate"] = result.certificate.to_json()
    if args.solver != "exact":
        out["solver"] = {"name": result.solver, "status": result.status,
                         "solve_time": result.solve_time, "iterations": result.iterations,
                         "residual": result.residual}
        if result.status in FAILURE_STATUSES:
            out["solver"]["message"] = str(result.extras.get("message", ""))
    print(json_text(out))
    if result.status in FAILURE_STATUSES:
        msg = " ".join(str(result.extras.get("message", "")).split()) or "no message"
        what = ("the output is the best admissible answer found before that" if result.found
                else "the output is the safe fallback (mode infeasible: stop)")
        print(f"comet-opt deviation: failed: solver {args.solver!r} ended with status "
              f"{result.status} ({msg}); {what}", file=sys.stderr)
        return 1
    return 0
