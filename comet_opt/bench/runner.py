"""Run the benchmark: every solver on every case, per profile, cold and warm, into a CSV.

Work is cut into *chunks*: one test set, one solver, one profile and a list of cases. A chunk
runs on one worker, one measurement at a time, so timings are not disturbed by the
benchmark's own parallelism (on a Dask cluster each task also takes a lock named after its
worker, so even a worker with several threads measures one problem at a time).

Runs
----
``cold``
    A freshly parsed problem object (no cached geometry) and no warm start.
``warm``
    The solver is first called, untimed, on the same scene one control period earlier (the
    robot 5 cm back), then timed on the problem with the case's warm start passed as
    ``warm_start=`` when the solver takes one (``warm_start_used`` says whether it did): what
    a robot re-solving at 20 Hz pays.

Each measurement is repeated ``repeats`` times and the minimum wall time is kept (the answer
of the first repetition is judged). The results file is resumable: rows whose key
(``testset, case, solver, profile, run``) is already present are skipped.
"""

from __future__ import annotations

import csv
import inspect
import io
import json
import math
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from comet_opt.bench.tolerances import WARM_START_KEYWORD, family_of, get_profile, settings_for

from .metrics import admissible_by_verify, check_deviation
from .testsets import DeviationCase, TestSet

__all__ = ["RESULT_FIELDS", "ResultsFile", "Chunk", "plan_chunks", "run_chunk",
           "run_chunk_isolated", "iter_chunk",
           "run_benchmark", "RUNS", "deviation_solver_names", "WARM_START_NAMES"]

RUNS = ("cold", "warm")
#: Keyword names under which a solver may take a warm start (first match is used).
WARM_START_NAMES = ("warm_start", "phi0", "initial_phi", "x0")

RESULT_FIELDS = [
    "testset", "kind", "case", "family", "constraint", "n_zones", "solver", "solver_family",
    "profile", "run", "warm_start_used", "status", "mode", "zone", "ref_mode", "ref_verified",
    "success",
    "reason", "variant_success", "objective", "ref_objective", "gap", "residual",
    "control_error", "time_s", "solver_time_s", "iterations", "settings",
]
KEY_FIELDS = ("testset", "case", "solver", "profile", "run")


# --------------------------------------------------------------------------- results file
class ResultsFile:
    """A CSV of result rows that an interrupted run continues (rows are appended, flushed)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)

    def rows(self) -> list[dict[str, str]]:
        if not self.path.exists():
            return []
        text = self.path.read_text()
        if text and not text.endswith("\n"):      # cut mid-row by an interruption
            text = text[: text.rfind("\n") + 1]
        if not text:
            return []
        reader = csv.DictReader(io.StringIO(text))
        if reader.fieldnames != RESULT_FIELDS:
            from comet_opt.core.errors import UsageError

            raise UsageError(f"{self.path}: columns differ from this version's results file; "
                             "use another --out")
        return list(reader)

    def done_keys(self) -> set[tuple[str, ...]]:
        return {tuple(r[k] for k in KEY_FIELDS) for r in self.rows()}

    def append(self, rows: Iterable[dict[str, Any]]) -> None:
        rows = list(rows)
        if not rows:
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        new = not self.path.exists() or self.path.stat().st_size == 0
        if not new:
            data = self.path.read_bytes()
            if not data.endswith(b"\n"):                   # drop a half-written last row
                with self.path.open("r+b") as fh:
                    fh.truncate(data.rfind(b"\n") + 1)
            new = self.path.stat().st_size == 0
        with self.path.open("a", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=RESULT_FIELDS)
            if new:
                w.writeheader()
            for r in rows:
                w.writerow({k: _fmt(r.get(k)) for k in RESULT_FIELDS})
            fh.flush()


def _fmt(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "1" if v else "0"
    if isinstance(v, float):
        return "" if math.isnan(v) else repr(v)
    if isinstance(v, dict):
        return json.dumps(v, sort_keys=True)
    return str(v)


# --------------------------------------------------------------------------- solvers
def deviation_solver_names() -> list[str]:
    """Every registered deviation solver whose backend is installed."""
    from comet_opt.solvers import available_solvers

    return list(available_solvers())


def _deviation_function(name: str) -> Callable[..., Any]:
    """The callable behind a registered solver name (for signatures and direct calls)."""
    from comet_opt.solvers import solver_function

    return solver_function(name)


def _warm_keyword(fn: Callable[..., Any], solver: str = "") -> str | None:
    if family_of(solver) in WARM_START_KEYWORD:
        return WARM_START_KEYWORD[family_of(solver)]
    try:
        params = inspect.signature(fn).parameters
    except (TypeError, ValueError):
        return None
    for n in WARM_START_NAMES:
        if n in params:
            return n
    return None


# --------------------------------------------------------------------------- chunks
@dataclass
class Chunk:
    """One unit of work: a solver and a profile on some cases of one test set."""

    testset: str
    solver: str
    profile: str
    cases: list[dict[str, Any]]          # cases as JSON (cheap to ship to a worker)
    runs: tuple[str, ...] = RUNS
    skip: set[tuple[str, str]] = field(default_factory=set)   # (case, run) already done
    repeats: int = 3
    meta: dict[str, Any] = field(default_factory=dict)     # the test set's metadata
    no_warmup: bool = False

    @property
    def measurements(self) -> int:
        return len(self.cases) * len(self.runs) - len(self.skip)


def plan_chunks(testsets: Sequence[TestSet], solvers: Sequence[str], profiles: Sequence[str],
                runs: Sequence[str] = RUNS, done: set[tuple[str, ...]] | None = None,
                chunk_size: int = 25, repeats: int = 3,
                mpc_backends: Sequence[str] = ()) -> list[Chunk]:
    """Cut the work into chunks, leaving out measurements already in ``done``."""
    done = done or set()
    chunks = []
    for ts in testsets:
        names = list(solvers) if ts.kind == "deviation" else [f"mpc:{b}" for b in mpc_backends]
        # MPC backends compile for seconds: one chunk per backend and profile
        size = max(1, len(ts.cases)) if ts.kind == "mpc" else chunk_size
        for profile in profiles:
            for solver in names:
                for s in range(0, len(ts.cases), size):
                    part = ts.cases[s:s + size]
                    skip = {(c.name, run) for c in part for run in runs
                            if (ts.name, c.name, solver, profile, run) in done}
                    if len(skip) == len(part) * len(runs):
                        continue
                    chunks.append(Chunk(ts.name, solver, profile, [c.to_json() for c in part],
                                        tuple(runs), skip, repeats, ts.meta))
    return chunks


@dataclass
class ReferenceCache:
    """Exact answers and their verifications, shared by the chunks of one process."""

    exact: dict[str, Any] = field(default_factory=dict)
    verified: dict[tuple, bool] = field(default_factory=dict)

    def reference(self, case: DeviationCase):
        if case.name not in self.exact:
            from comet_opt.solvers.exact import solve

            self.exact[case.name] = solve(case.fresh_problem())
        return self.exact[case.name]

    def verify(self, case: DeviationCase, result, tol: float) -> bool:
        ref = self.reference(case)
        same = (result.mode == ref.mode and result.zone == ref.zone and result.phi is not None
                and ref.phi is not None and abs(float(result.phi) - float(ref.phi)) <= 1e-12)
        key = (case.name, tol) if same else (case.name, tol, result.mode, result.zone,
                                              None if result.phi is None else float(result.phi))
        if key not in self.verified:
            self.verified[key] = admissible_by_verify(case.problem, ref if same else result,
                                                      tol)
        return self.verified[key]

    def reference_verified(self, case: DeviationCase) -> bool:
        """Every check of ``verify`` on the exact answer at its default tolerance (1e-6 m)."""
        from comet_opt.solvers.exact import verify

        key = (case.name, "reference")
        if key not in self.verified:
            self.verified[key] = bool(verify(case.problem, self.reference(case)).ok)
        return self.verified[key]


def _earlier(problem):
    """The same scene one 20 Hz control period (5 cm) earlier (see the testsets module)."""
    from comet_opt.core.problem import DeviationProblem

    u = problem.velocity / np.hypot(*problem.velocity)
    return DeviationProblem(problem.position - 0.05 * u, problem.velocity, problem.goal,
                            problem.horizon, problem.zones, problem.constraint,
                            problem.fallback_max_cohesion)


def _call(fn, problem, settings):
    t0 = time.perf_counter()
    try:
        res = fn(problem, **settings)
        err = None
    except Exception as exc:  # a benchmark records a crash as a failed row, never stops
        res, err = None, f"{type(exc).__name__}: {exc}"
    return res, time.perf_counter() - t0, err


def _deviation_rows(chunk: Chunk, cache: ReferenceCache,
                    progress: Callable[[int], None] | None,
                    announce: Callable[[str, str], None] | None = None
                    ) -> Iterator[dict[str, Any]]:
    profile = get_profile(chunk.profile)
    fn = _deviation_function(chunk.solver)
    settings = settings_for(profile, chunk.solver, fn)
    warm_kw = _warm_keyword(fn, chunk.solver)
    cases = [DeviationCase.from_json(c) for c in chunk.cases]
    if cases and not chunk.no_warmup:           # load modules, build and cache functions
        if announce is not None:
            announce("", "warmup")
        _call(fn, cases[0].fresh_problem(), settings)
    for case in cases:
        ref = cache.reference(case)
        for run in chunk.runs:
            if (case.name, run) in chunk.skip:
                continue
            if announce is not None:
                announce(case.name, run)
            kw = dict(settings)
            used = False
            best, res, err = math.inf, None, None
            for rep in range(max(1, chunk.repeats)):
                if run == "cold":
                    problem = case.fresh_problem()
                else:
                    problem = case.problem
                    _call(fn, _earlier(problem), settings)
                    if warm_kw is not None and case.warm_start is not None:
                        kw[warm_kw] = case.warm_start
                        used = True
                r, dt, e = _call(fn, problem, kw)
                if rep == 0:
                    res, err = r, e
                best = min(best, dt)
                if dt > profile.time_limit:     # failed on time anyway: do not repeat
                    break
            row = _row_base(chunk, case, run, settings, used)
            row.update(ref_mode=ref.mode, ref_objective=ref.objective, time_s=best,
                       ref_verified=cache.reference_verified(case))
            if err is not None or res is None:
                row.update(status="error", success=False, reason=err or "no result")
            else:
                chk = check_deviation(case.problem, ref, res, profile.objective_tol,
                                      profile.feasibility_tol,
                                      verified=None if res.mode != ref.mode
                                      else _lazy_verify(cache, case, res, profile))
                if res.extras.get("variant"):        # a documented relaxation: its own grade
                    from comet_opt.bench.agreement import compare

                    row["variant_success"] = compare(case.problem, ref, res,
                                                     tol=profile.feasibility_tol).agree
                success, reason = chk.success, chk.reason
                if success and best > profile.time_limit:
                    success, reason = False, f"over the time limit ({best:.3g} s)"
                row.update(status=res.status, mode=res.mode, zone=res.zone,
                           success=success, reason=reason,
                           objective=res.objective, gap=chk.gap, residual=chk.residual,
                           solver_time_s=res.solve_time, iterations=res.iterations)
            if progress is not None:
                progress(1)
            yield row


def _lazy_verify(cache, case, res, profile):
    """Verify only answers that pass the cheaper checks (verify costs milliseconds)."""
    ref = cache.reference(case)
    if ref.mode == "infeasible" or res.phi is None:
        return True
    if ref.mode == "fallback" and res.zone != ref.zone:
        return True
    gap = float(case.problem.objective(float(res.phi))) - float(ref.objective)
    if abs(gap) > profile.objective_tol:
        return True                       # fails on the gap anyway
    return cache.verify(case, res, profile.feasibility_tol)


def _row_base(chunk: Chunk, case, run: str, settings: dict, used: bool) -> dict[str, Any]:
    p = getattr(case, "problem", None)
    return {
        "testset": chunk.testset, "kind": case.kind, "case": case.name, "family": case.family,
        "constraint": getattr(p, "constraint", ""), "n_zones": len(getattr(p, "zones", ())),
        "solver": chunk.solver, "solver_family": family_of(chunk.solver),
        "profile": chunk.profile, "run": run, "warm_start_used": used, "settings": settings,
    }


def iter_chunk(chunk: Chunk, cache: ReferenceCache | None = None,
               progress: Callable[[int], None] | None = None,
               announce: Callable[[str, str], None] | None = None
               ) -> Iterator[dict[str, Any]]:
    """Measure one chunk, yielding its rows one by one."""
    cache = ReferenceCache() if cache is None else cache
    if chunk.solver.startswith("mpc:"):
        from .mpc_cases import mpc_rows

        return mpc_rows(chunk, progress)
    return _deviation_rows(chunk, cache, progress, announce)


def run_chunk(chunk: Chunk, cache: ReferenceCache | None = None,
              progress: Callable[[int], None] | None = None) -> list[dict[str, Any]]:
    """Measure one chunk (on whichever process runs it) and return its rows."""
    return list(iter_chunk(chunk, cache, progress))


# --------------------------------------------------------------------------- hard timeout
def _isolated_child(chunk: Chunk, conn, log_path: str | None = None) -> None:
    """Child process: measure the chunk, announcing each measurement, sending each row.

    With ``log_path`` the child's standard output and error (native libraries' banners and
    abort messages) go to that file instead of the terminal.
    """
    if log_path is not None:
        import faulthandler
        import os

        faulthandler.disable()                   # the parent reports a crash in one line
        fd = os.open(log_path, os.O_WRONLY | os.O_APPEND)
        os.dup2(fd, 1)
        os.dup2(fd, 2)
        os.close(fd)
    try:
        for row in iter_chunk(chunk, None, None, lambda c, r: conn.send(("start", c, r))):
            conn.send(("row", row))
        conn.send(("done",))
    finally:
        conn.close()


def _killed_row(chunk: Chunk, case_json: dict[str, Any], run: str, timeout: float,
                died: bool = False, how: str = "") -> dict[str, Any]:
    case = DeviationCase.from_json(case_json)
    row = _row_base(chunk, case, run, settings_for(get_profile(chunk.profile), chunk.solver),
                    False)
    row.update(status="error" if died else "killed", success=False,
               time_s=math.nan if died else timeout,
               reason=f"the solver crashed the process{f' ({how})' if how else ''}" if died
               else f"killed after {timeout:g} s (hard timeout)")
    return row


def _crash_description(exitcode: int | None, log_path: str) -> str:
    """``SIGABRT: free(): invalid pointer``: the signal and the child's last line of output."""
    import signal

    how = ""
    if exitcode is not None and exitcode < 0:
        try:
            how = signal.Signals(-exitcode).name
        except ValueError:
            how = f"signal {-exitcode}"
    elif exitcode is not None:
        how = f"exit status {exitcode}"
    try:
        with open(log_path, "rb") as fh:
            fh.seek(0, 2)
            fh.seek(max(0, fh.tell() - 4096))
            lines = [ln.strip() for ln in fh.read().decode("utf-8", "replace").splitlines()]
    except OSError:
        lines = []
    last = next((ln for ln in reversed(lines) if ln), "")[:200]
    return f"{how}: {last}" if how and last else how or last


def run_chunk_isolated(chunk: Chunk, hard_timeout: float | None,
                       progress: Callable[[int], None] | None = None
                       ) -> Iterator[dict[str, Any]]:
    """Run a deviation chunk in a forked child; a measurement (its warm-up call, the warm
    run's priming call and the repeats) that takes longer than ``hard_timeout`` seconds is
    killed and recorded as a failure, and the chunk continues in a new child."""
    import dataclasses
    import multiprocessing
    import os
    import tempfile

    from comet_opt.solvers.exact import warm_up

    warm_up()              # children inherit the loaded compiled solver (no load per child)
    ctx = multiprocessing.get_context("fork")
    by_name = {c["name"]: c for c in chunk.cases}
    skip = set(chunk.skip)
    no_warmup = chunk.no_warmup
    while True:
        sub = dataclasses.replace(chunk, skip=set(skip), no_warmup=no_warmup)
        if sub.measurements <= 0:
            return
        parent, child = ctx.Pipe(duplex=False)
        fd, log_path = tempfile.mkstemp(prefix="comet-opt-bench-", suffix=".log")
        os.close(fd)
        proc = ctx.Process(target=_isolated_child, args=(sub, child, log_path), daemon=True)
        proc.start()
        child.close()
        current: tuple[str, str] | None = None
        finished = died = False
        how = ""
        try:
            while True:
                # the limit is for a measurement (from its "start"); a child starting up (a fork
                # of a large process under load can take a second) gets a generous allowance
                # (no limit at all: None, the isolation alone)
                limit = hard_timeout if hard_timeout is None or current is not None else \
                    max(hard_timeout, 30.0)
                if not parent.poll(limit):
                    break                                   # the current measurement hangs
                try:
                    msg = parent.recv()
                except EOFError:                            # the child died
                    died = True
                    break
                if msg[0] == "start":
                    current = (msg[1], msg[2])
                elif msg[0] == "row":
                    row = msg[1]
                    skip.add((row["case"], row["run"]))
                    current = None
                    if progress is not None:
                        progress(1)
                    yield row
                else:
                    finished = True
                    break
        finally:
            if proc.is_alive():
                proc.kill()
            proc.join()
            parent.close()
            if died:
                how = _crash_description(proc.exitcode, log_path)
            os.unlink(log_path)
        if finished:
            return
        if current is None or current[1] == "warmup":
            no_warmup = True                 # a hanging warm-up: measure without it
            if current is None:              # died between measurements: record the next
                pending = [(c["name"], r) for c in chunk.cases for r in chunk.runs
                           if (c["name"], r) not in skip]
                if not pending:
                    return
                current = pending[0]
            else:
                continue
        skip.add(current)
        row = _killed_row(chunk, by_name[current[0]], current[1], hard_timeout, died, how)
        if progress is not None:
            progress(1)
        yield row


# --------------------------------------------------------------------------- executors
def _dask_chunk(chunk: Chunk) -> list[dict[str, Any]]:
    """Run a chunk on a Dask worker, holding that worker's measurement lock."""
    from distributed import Lock, get_worker

    with Lock(f"comet-opt-bench-{get_worker().address}"):
        return run_chunk(chunk)


def _execute(chunks: list[Chunk], executor: str, scheduler: str | None, workers: int,
             on_rows: Callable[[list[dict[str, Any]]], None],
             progress: Callable[[int], None] | None, hard_timeout: float | None = None,
             isolate: bool = False) -> None:
    if executor == "serial":
        cache = ReferenceCache()
        for ch in chunks:
            if (hard_timeout is not None or isolate) and not ch.solver.startswith("mpc:"):
                for row in run_chunk_isolated(ch, hard_timeout, progress):
                    on_rows([row])                  # appended as they come: resumable
            else:
                on_rows(run_chunk(ch, cache, progress))
        return
    if executor != "dask":
        raise ValueError(f"executor: unknown {executor!r}; known: serial, dask")
    from distributed import Client, LocalCluster, as_completed

    cluster = None
    if scheduler is None:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=None)
        client = Client(cluster)
    else:
        client = Client(scheduler)
    try:
        futures = [client.submit(_dask_chunk, ch, pure=False) for ch in chunks]
        sizes = {f.key: ch.measurements for f, ch in zip(futures, chunks, strict=True)}
        for fut in as_completed(futures):
            on_rows(fut.result())
            if progress is not None:
                progress(sizes[fut.key])
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def run_benchmark(testsets: Sequence[TestSet], solvers: Sequence[str], profiles: Sequence[str],
                  results: ResultsFile, runs: Sequence[str] = RUNS, repeats: int = 3,
                  executor: str = "serial", scheduler: str | None = None, workers: int = 2,
                  mpc_backends: Sequence[str] = (), show_progress: bool = True,
                  chunk_size: int = 25, hard_timeout: float | None = None,
                  isolate: bool = False) -> int:
    """Run what ``results`` does not hold yet; returns the number of new rows.

    ``hard_timeout`` (serial executor, deviation solvers): kill a measurement that takes
    longer than this many seconds and record it as a failure (see
    :func:`run_chunk_isolated`). ``isolate`` runs deviation chunks in a child process even
    without a time limit, so that a solver that crashes it is recorded as failed.
    """
    for p in profiles:
        get_profile(p)
    for r in runs:
        if r not in RUNS:
            raise ValueError(f"runs: unknown {r!r}; known: {', '.join(RUNS)}")
    chunks = plan_chunks(testsets, solvers, profiles, runs, results.done_keys(), chunk_size,
                         repeats, mpc_backends)
    total = sum(ch.measurements for ch in chunks)
    count = 0
    bar = None
    if show_progress and total:
        from tqdm import tqdm

        bar = tqdm(total=total, unit="run", desc="bench", dynamic_ncols=True)

    def on_rows(rows):
        nonlocal count
        results.append(rows)
        count += len(rows)

    progress = None if bar is None else bar.update
    try:
        _execute(chunks, executor, scheduler, workers, on_rows, progress, hard_timeout, isolate)
    finally:
        if bar is not None:
            bar.close()
    return count
