"""``comet-opt verify``: cross-check every deviation program against the exact solver."""

from __future__ import annotations

from . import UsageError, finite_float, int_at_least

NAME = "verify"
HELP = ("cross-check the deviation programs against the exact solver on random and "
        "adversarial problems, and Proposition 1 against Frozone on random scenes")


def add_arguments(parser) -> None:
    parser.add_argument("--n", type=int_at_least(0), default=30,
                        help="deviation problems (half random, half adversarial); default 30")
    parser.add_argument("--seed", type=int_at_least(0), default=0,
                        help="random seed; default 0")
    parser.add_argument("--solvers", nargs="+", metavar="NAME",
                        help="solvers to check (default: every installed one but exact)")
    parser.add_argument("--problems", metavar="FILE",
                        help="a saved problem set (JSON) instead of generated problems")
    parser.add_argument("--scenes", type=int_at_least(0), default=None,
                        help="random scenes for Proposition 1 (default: --n)")
    parser.add_argument("--tol", type=finite_float(0.0, strict=True), default=1e-6,
                        help="objective and geometry tolerance (m, > 0); default 1e-6")
    parser.add_argument("--time-limit", type=finite_float(0.0, strict=True, high=3600.0),
                        default=10.0, metavar="S",
                        help="seconds per solve of a native solver, which runs in a worker "
                             "process (a crash or a hang is recorded, not fatal); default 10")
    parser.add_argument("--out", metavar="DIR",
                        help="write problems.json, results.json, the disagreeing problems "
                             "and the Proposition 1 counterexample scenes here")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")


def run(args) -> int:
    from pathlib import Path

    from comet_opt.bench.agreement import (
        ProblemSet,
        check_scenes,
        cross_check,
        random_scenes,
        verify_suite,
        write_json,
    )
    from comet_opt.core.errors import InputError
    from comet_opt.core.files import check_output_dir, json_text
    from comet_opt.solvers import available_solvers, solver_info
    from comet_opt.solvers.isolation import GRACE

    if args.out:
        check_output_dir(args.out, "--out")
    installed = available_solvers()
    solvers = args.solvers or [s for s in installed if s != "exact"]
    unknown = [s for s in solvers if s not in installed]
    if unknown:
        raise UsageError(f"--solvers: not installed: {', '.join(unknown)}; "
                         f"available: {', '.join(installed)}")
    if args.problems:
        try:
            problems = ProblemSet.load(args.problems)
        except InputError as exc:
            raise UsageError(f"--problems: {exc}") from None
    else:
        problems = verify_suite(args.n, args.seed)
    settings = {s: {"time_limit": args.time_limit} for s in solvers
                if solver_info(s).time_limit}
    cc = cross_check(problems, solvers, tol=args.tol, settings=settings, isolate=True,
                     timeout=args.time_limit + GRACE)
    n_scenes = args.n if args.scenes is None else args.scenes
    prop1 = check_scenes(random_scenes(n_scenes, args.seed))
    summary = {"problems": len(problems), "tol": args.tol,
               "solvers": [s.to_json() for s in cc.summaries],
               "refuted": [{"solver": r.solver, "case": r.case, "message": r.message}
                           for r in cc.refuted],
               "proposition1": prop1.to_json()}
    if args.out:
        out = Path(args.out)
        problems.save(out / "problems.json")
        write_json(out / "results.json", {**summary,
                                          "rows": [r.__dict__ for r in cc.rows]})
        by_name = {c.name: c for c in problems}
        for r in cc.rows:
            if not r.agree:
                write_json(out / "disagreements" / f"{r.solver}__{r.case}.json",
                           by_name[r.case].problem.to_json())
        for ce in prop1.counterexamples:
            write_json(out / "prop1" / f"{ce['name']}.json", ce["scene"])
    if args.json:
        print(json_text(summary))
    else:
        _print_table(cc, prop1, len(problems))
    return 1 if cc.refuted else 0


def _print_table(cc, prop1, n) -> None:
    head = (f"{'solver':<16}{'agree':>7}{'mode':>6}{'adm':>5}{'fail':>6}{'refut':>6}"
            f"{'inter':>6}{'median ms':>11}{'p90 ms':>9}{'x exact':>9}")
    print(f"{n} problems; agreement with the exact solver (variant rows: graded as a "
          "relaxation, see docs/programs.md)")
    print(head)
    for s in cc.summaries:
        name = s.solver + (" *" if s.variant else "")
        print(f"{name:<16}{s.agree:>3}/{s.n:<3}{s.agree_mode:>6}{s.admissible:>5}"
              f"{s.failures:>6}{s.refuted:>6}{s.interior:>6}{1e3 * s.median_time:>11.3f}"
              f"{1e3 * s.p90_time:>9.3f}{s.time_ratio:>9.2f}")
    for r in cc.rows:
        if not r.agree:
            print(f"  {r.solver} {r.case}: {r.status}: {r.message}")
    for r in cc.refuted:
        print(f"REFUTED {r.solver} {r.case}: claimed {r.status}: {r.message}")
    p = prop1
    print(f"Proposition 1 on {p.n} scenes: premise {p.premise}, applicable {p.applicable}, "
          f"holds {p.holds}, counterexamples {len(p.counterexamples)}; "
          f"|phi_com| > |phi_froz| in {p.comet_le_froz_false} of "
          f"{p.comet_le_froz_applicable} (not implied by the proof)")
