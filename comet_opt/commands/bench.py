"""``comet-opt bench``: compare every deviation solver and MPC backend, with a report.

Example::

    comet-opt bench --out bench-results                  # all solvers, all profiles
    comet-opt bench --set tiny --solvers exact miqcp --profiles default
    comet-opt bench --executor dask --workers 2          # spread over a local Dask cluster

Test sets are written to ``OUT/testsets/NAME.jsonl`` on first use and read back afterwards, so
a rerun (or an interrupted run, which resumes from ``OUT/results.csv``) measures exactly the
same problems. See ``docs/bench.md``.
"""

from __future__ import annotations

import shlex
import sys
from pathlib import Path

from . import UsageError, finite_float, int_at_least

NAME = "bench"
HELP = "benchmark the deviation solvers and MPC backends (resumable CSV + Markdown report)"


def add_arguments(parser) -> None:
    parser.add_argument("--set", dest="sets", nargs="+", metavar="NAME|FILE",
                        help="test sets: tiny, deviation, verify, mpc or a .jsonl file "
                             "(default: deviation mpc)")
    parser.add_argument("--n", type=int_at_least(1), default=None,
                        help="deviation problems per family and constraint mode (default 3, "
                             "30 problems; tiny: 2)")
    parser.add_argument("--mpc-n", type=int_at_least(1), default=20,
                        help="MPC stage problems (default 20)")
    parser.add_argument("--seed", type=int_at_least(0), default=0,
                        help="generator seed (default 0)")
    parser.add_argument("--solvers", nargs="+", default=None,
                        help="deviation solvers (default: every registered, installed one)")
    parser.add_argument("--mpc-backends", nargs="+", default=None,
                        help="MPC backends (default: every available one; 'none' for none)")
    parser.add_argument("--profiles", nargs="+", default=None,
                        help="default, high_accuracy, low_accuracy (default: all three)")
    parser.add_argument("--runs", nargs="+", default=["cold", "warm"], choices=["cold", "warm"])
    parser.add_argument("--repeats", type=int_at_least(1), default=3,
                        help="timed repetitions per measurement, minimum kept (default 3)")
    parser.add_argument("--out", default="bench-results", help="output directory")
    parser.add_argument("--executor", default="local", choices=["local", "dask"],
                        help="as in 'comet-opt simulate': local (this process, one "
                             "measurement at a time) or dask (one measurement at a time per "
                             "worker)")
    parser.add_argument("--scheduler", default=None,
                        help="Dask scheduler address (default: a local cluster)")
    parser.add_argument("--workers", type=int_at_least(1), default=2,
                        help="workers of the local Dask cluster (default 2)")
    parser.add_argument("--throughput", nargs="*", type=int_at_least(1, 1 << 20),
                        default=[64, 1024],
                        metavar="B", help="batch sizes for the batched-solver throughput "
                                          "(none: skip; default 64 1024)")
    parser.add_argument("--hard-timeout", type=finite_float(0.0), default=10.0,
                        help="local executor: deviation measurements run in a child process "
                             "(a solver that crashes it is recorded as failed); kill one after "
                             "this many seconds and count it as failed (0: never; default 10)")
    parser.add_argument("--report-only", action="store_true",
                        help="only regenerate the report from OUT/results.csv")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def _load_sets(args, out: Path):
    from comet_opt.bench.testsets import (
        NAMED_SETS,
        build_mpc_set,
        build_named_set,
        load_testset,
        save_testset,
    )

    names = args.sets or ["deviation", "mpc"]
    sets = []
    for name in names:
        p = Path(name)
        if p.suffix == ".jsonl" or p.exists():
            sets.append(load_testset(p))
            continue
        if name not in NAMED_SETS and name != "mpc":
            raise UsageError(f"--set: unknown {name!r}; use tiny, deviation, verify, mpc or "
                             "a .jsonl file")
        saved = out / "testsets" / f"{name}.jsonl"
        if saved.exists():
            ts = load_testset(saved)
            want = {"seed": args.seed}
            if name == "mpc":
                want["n"] = args.mpc_n
            elif args.n is not None:
                want["n_per_family"] = args.n
            have = {k: ts.meta.get(k) for k in want}
            if name == "mpc":
                have["n"] = len(ts)
            if have != want:
                raise UsageError(f"--out: {saved} holds set {name!r} with {have}, not {want}; "
                                 "use another --out or the same parameters")
            sets.append(ts)
            continue
        if args.report_only:
            raise UsageError(f"--report-only: {saved} does not exist")
        if name == "mpc":
            if args.mpc_n < 1:
                raise UsageError("--mpc-n: must be >= 1")
            print(f"capturing {args.mpc_n} MPC problems from closed-loop corridor runs ...",
                  file=sys.stderr)
            ts = build_mpc_set(args.mpc_n, args.seed)
        else:
            if args.n is not None and args.n < 1:
                raise UsageError("--n: must be >= 1")
            ts = build_named_set(name, args.n, args.seed)
        save_testset(ts, saved)
        sets.append(ts)
    return sets


def run(args) -> int:
    from comet_opt.bench.mpc_cases import mpc_backend_names
    from comet_opt.bench.report import write_report
    from comet_opt.bench.runner import ResultsFile, deviation_solver_names, run_benchmark
    from comet_opt.bench.tolerances import PROFILES
    from comet_opt.core.contracts import load_json
    from comet_opt.core.files import check_output_dir, write_json

    out = check_output_dir(args.out, "--out")           # before any measurement
    profiles = args.profiles or list(PROFILES)
    for p in profiles:
        if p not in PROFILES:
            raise UsageError(f"--profiles: unknown {p!r}; known: {', '.join(PROFILES)}")
    available = deviation_solver_names()
    solvers = args.solvers or available
    for s in solvers:
        if s not in available:
            raise UsageError(f"--solvers: {s!r} is not available; available: "
                             f"{', '.join(available)}")
    mpc_available = mpc_backend_names()
    if args.mpc_backends == ["none"]:
        backends = []
    else:
        backends = args.mpc_backends or mpc_available
        for b in backends:
            if b not in mpc_available:
                raise UsageError(f"--mpc-backends: {b!r} is not available; available: "
                                 f"{', '.join(mpc_available) or 'none'}")
    if args.sets is None and not mpc_available:
        args.sets = ["deviation"]
    sets = _load_sets(args, out)
    results = ResultsFile(out / "results.csv")
    if not args.report_only:
        n = run_benchmark(sets, solvers, profiles, results, args.runs, args.repeats,
                          "serial" if args.executor == "local" else args.executor,
                          args.scheduler, args.workers, backends,
                          show_progress=not args.no_progress,
                          hard_timeout=args.hard_timeout or None, isolate=True)
        print(f"{n} new measurements in {results.path}", file=sys.stderr)
    tp_path = out / "throughput.json"
    throughput = load_json(tp_path) if tp_path.exists() else []
    if args.throughput and not throughput and not args.report_only:
        from comet_opt.bench.throughput import batched_throughput

        throughput = batched_throughput(args.throughput) + \
            batched_throughput(args.throughput[-1:], constraint="path")
        write_json(tp_path, throughput)
    log = out / "commands.txt"                  # every measuring run, for the report
    if not args.report_only:
        command = "comet-opt bench " + " ".join(shlex.quote(a) for a in sys.argv[2:]) \
            if len(sys.argv) > 1 and sys.argv[1] == NAME else "comet-opt bench (API)"
        with log.open("a") as fh:
            fh.write(command + "\n")
    commands = log.read_text().splitlines() if log.exists() else []
    report = write_report(results.rows(), out, sets, throughput, commands)
    print(report)
    return 0
