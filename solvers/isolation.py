"""A crash boundary for native deviation solvers: a worker process with a time limit.

SCIP, casadi's plugins, torch and the QP backends are native code. On hostile input they can
abort the process (``free(): invalid pointer``, SIGABRT), corrupt its heap and hang, or run
past any useful time without a limit of their own (fatrop has none). :class:`SolverWorker`
runs such a solver in a child process (``multiprocessing`` *spawn*: a fresh interpreter, no
state or threads forked from the caller) that is kept for later calls; the problem is pickled
to it and the :class:`~comet_opt.core.problem.DeviationResult` pickled back. Then

* a child that dies (a signal, a native abort) gives a result with status ``error``, mode
  ``infeasible`` (``phi`` undefined: the planner stops, the safe reading of SPEC §6) and
  ``extras["crashed"]`` holding the signal and the child's last line of output;
* a call that takes longer than its time limit is killed: status ``time_limit``, mode
  ``infeasible``, ``extras["killed"] = True``;

and the next call starts a new child. The child's standard output and error go to a private
file (native libraries print banners and abort messages there), never to the caller's.

The pure-Python solvers (``exact``, ``batched``; :attr:`SolverInfo.native` False) never need
this: :func:`solve_isolated` runs them in the calling process, with no overhead.
"""

from __future__ import annotations

import importlib
import math
import os
import signal
import tempfile
import time
import weakref
from typing import Any

from comet_opt.core.errors import SolverError
from comet_opt.core.problem import DeviationProblem, DeviationResult

__all__ = ["SolverWorker", "solve_isolated", "worker_main", "GRACE"]

#: Seconds a worker gets beyond a solver's own ``time_limit`` before it is killed.
GRACE = 5.0


def worker_main(conn, log_path: str) -> None:
    """The child: redirect output to ``log_path``, then serve solve requests until EOF."""
    import faulthandler

    faulthandler.disable()                  # the parent reports a crash in one line
    fd = os.open(log_path, os.O_WRONLY | os.O_APPEND)
    os.dup2(fd, 1)
    os.dup2(fd, 2)
    os.close(fd)
    signal.signal(signal.SIGINT, signal.SIG_IGN)        # the parent decides when to stop
    while True:
        try:
            request = conn.recv()
        except (EOFError, OSError):
            return
        if request is None:
            return
        module, function, args, kwargs = request
        try:
            fn = getattr(importlib.import_module(module), function)
            reply: tuple[str, Any] = ("ok", fn(*args, **kwargs))
        except BaseException as exc:  # noqa: BLE001 - everything goes back to the caller
            reply = ("raise", exc)
        try:
            conn.send(reply)
        except Exception as exc:  # noqa: BLE001 - an unpicklable result or exception
            conn.send(("raise", SolverError(f"{module}.{function}: cannot send the answer "
                                            f"back ({type(exc).__name__}: {exc})")))


def _signal_name(code: int | None) -> str:
    if code is None:
        return "still running"
    if code < 0:
        try:
            return signal.Signals(-code).name
        except ValueError:
            return f"signal {-code}"
    return f"exit status {code}"


def _failed(problem: DeviationProblem, solver: str, status: str, seconds: float,
            extras: dict[str, Any]) -> DeviationResult:
    return DeviationResult("infeasible", None, None, None, None, None, solver, status,
                           seconds, None, None, extras)


class SolverWorker:
    """One worker process for native deviation solvers (module docstring).

    Parameters
    ----------
    timeout : float or None
        Default wall-clock limit (s) of one call; None: no limit.

    Use as a context manager, or call :meth:`close`; an unclosed worker is killed when the
    object is collected or the interpreter exits.
    """

    def __init__(self, timeout: float | None = 60.0) -> None:
        if timeout is not None and not (timeout > 0 and math.isfinite(timeout)):
            raise ValueError(f"timeout: must be a finite number > 0 or None, got {timeout!r}")
        self.timeout = timeout
        self._proc = None
        self._conn = None
        self._log: str | None = None
        self._finalizer = None
        self.starts = 0                 # children started (a crash or a kill starts another)

    # -- process management ----------------------------------------------------------------
    def _start(self) -> None:
        import multiprocessing

        ctx = multiprocessing.get_context("spawn")
        fd, self._log = tempfile.mkstemp(prefix="comet-opt-solver-", suffix=".log")
        os.close(fd)
        parent, child = ctx.Pipe(duplex=True)
        proc = ctx.Process(target=worker_main, args=(child, self._log), daemon=True,
                           name="comet-opt-solver")
        proc.start()
        child.close()
        self._proc, self._conn = proc, parent
        self.starts += 1
        self._finalizer = weakref.finalize(self, _stop, proc, parent, self._log)

    def _discard(self) -> None:
        if self._finalizer is not None:
            self._finalizer()                        # kills the child, removes the log
        self._proc = self._conn = self._log = self._finalizer = None

    def close(self) -> None:
        """Stop the child (if any)."""
        self._discard()

    def __enter__(self) -> SolverWorker:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _last_output(self) -> str:
        try:
            with open(self._log, "rb") as fh:
                fh.seek(0, os.SEEK_END)
                fh.seek(max(0, fh.tell() - 4096))
                lines = [ln.strip() for ln in fh.read().decode("utf-8", "replace").splitlines()]
        except (OSError, TypeError):
            return ""
        lines = [ln for ln in lines if ln]
        return lines[-1][:200] if lines else ""

    # -- calling ---------------------------------------------------------------------------
    def _roundtrip(self, request: tuple, limit: float | None) -> tuple:
        """Send ``request`` and wait: ``("ok", value)``, ``("raise", exc)``,
        ``("timeout", seconds)`` or ``("crashed", seconds, how, last_output)``."""
        if self._proc is None or not self._proc.is_alive():
            self._discard()
            self._start()
        t0 = time.perf_counter()
        try:
            self._conn.send(request)
        except (BrokenPipeError, EOFError, OSError):
            pass                                    # the child died: reported below
        try:
            ready = self._conn.poll(limit)
        except (EOFError, OSError):
            ready = True
        seconds = time.perf_counter() - t0
        if not ready:
            self._discard()
            return ("timeout", seconds)
        try:
            return self._conn.recv()
        except (EOFError, OSError):
            self._proc.join(5.0)
            how = _signal_name(self._proc.exitcode)
            last = self._last_output()
            self._discard()
            return ("crashed", seconds, how, last)

    def call(self, module: str, function: str, *args, timeout: float | None = ...,
             **kwargs) -> Any:  # type: ignore[assignment]
        """``module.function(*args, **kwargs)`` in the worker process (arguments and result
        pickled); a crash or a call longer than ``timeout`` (s; default: the worker's) is a
        :class:`~comet_opt.core.errors.SolverError` naming it, exceptions of the function are
        raised here."""
        limit = self.timeout if timeout is ... else timeout
        reply = self._roundtrip((module, function, args, kwargs), limit)
        if reply[0] == "ok":
            return reply[1]
        if reply[0] == "raise":
            raise reply[1]
        if reply[0] == "timeout":
            raise SolverError(f"{module}.{function} killed after {limit:g} s (worker time "
                              "limit)")
        _, _, how, last = reply
        raise SolverError(f"{module}.{function} crashed its worker process ({how}"
                          + (f": {last})" if last else ")"))

    def solve(self, problem: DeviationProblem, solver: str = "exact", *,
              timeout: float | None = ..., **settings) -> DeviationResult:  # type: ignore[assignment]
        """Solve ``problem`` with the registered ``solver`` in the worker process.

        ``timeout`` (s; default: the worker's) bounds the call; ``settings`` go to the
        solver. Exceptions the solver raises (bad settings) are raised here; a crash or a
        kill is a result (module docstring).
        """
        from . import solver_info

        if not isinstance(problem, DeviationProblem):
            from comet_opt.core.errors import ProblemError

            raise ProblemError(f"problem: expected a DeviationProblem, got "
                               f"{type(problem).__name__}")
        info = solver_info(solver)
        limit = self.timeout if timeout is ... else timeout
        kwargs = {**dict(info.settings), **settings}          # e.g. qp-<backend>'s backend
        reply = self._roundtrip((info.module, info.function, (problem,), kwargs), limit)
        if reply[0] == "ok":
            return reply[1]
        if reply[0] == "raise":
            raise reply[1]
        if reply[0] == "timeout":
            return _failed(problem, solver, "time_limit", reply[1],
                           {"killed": True,
                            "message": f"solver {solver!r} killed after {limit:g} s "
                                       "(worker time limit)"})
        _, seconds, how, last = reply
        message = f"solver {solver!r} crashed its worker process ({how}" + \
            (f": {last})" if last else ")")
        return _failed(problem, solver, "error", seconds,
                       {"crashed": how, "output": last, "message": message})


def _stop(proc, conn, log: str | None) -> None:
    try:
        if proc.is_alive():
            try:
                conn.send(None)
            except (OSError, EOFError, BrokenPipeError):
                pass
            proc.join(0.5)
        if proc.is_alive():
            proc.kill()
            proc.join(5.0)
    finally:
        conn.close()
        if log:
            try:
                os.unlink(log)
            except OSError:
                pass


def solve_isolated(problem: DeviationProblem, solver: str = "exact", *,
                   timeout: float | None = 60.0, worker: SolverWorker | None = None,
                   **settings) -> DeviationResult:
    """:func:`~comet_opt.solvers.solve_deviation` behind the crash boundary.

    Pure-Python solvers run here, in the calling process; native ones in ``worker`` (a new
    one, closed afterwards, when None) with the wall-clock limit ``timeout`` (s).
    """
    from . import solve_deviation, solver_info

    if not solver_info(solver).native:
        return solve_deviation(problem, solver, **settings)
    if worker is not None:
        return worker.solve(problem, solver, timeout=timeout, **settings)
    with SolverWorker(timeout) as w:
        return w.solve(problem, solver, **settings)
