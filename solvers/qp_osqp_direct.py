"""osqp driven directly for the half-space QPs (``qp-osqp-direct``): set up once, then update.

Every QP of one stage of :mod:`.halfspace_qp` has the same two variables and the same row
blocks (disk polygon, fallback zone, one block per zone sized for its largest option), so the
stage sets up one ``osqp.OSQP`` with a fixed, fully dense two-column sparsity pattern (explicit
zeros stored) and each QP only calls ``update(Ax=..., u=...)``: rows of zones without a chosen
option, and padding rows, get ``u = +inf``. Branch-and-bound children are warm-started from
their parent's point.

Two osqp 1.1.3 facts this module depends on (NOTES.md, tested in
``tests/test_programs_qp.py``): ``update(Ax=...)`` writes into the scipy matrix that was
passed to ``setup()``, so ``setup`` gets a private copy; and the default ``eps_abs = eps_rel =
1e-3`` is far too loose for metre-scale geometry, so :data:`OSQP_SETTINGS` tightens it to 1e-9
and polishes (override with ``options``, and the residual check of the caller then decides).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import osqp
import scipy.sparse as sp

from .halfspace_qp import HalfspaceQpSettings, QpAnswer, StageQp, solve, unconstrained_feasible

__all__ = ["OSQP_SETTINGS", "OsqpDirectBackend", "solve_osqp_direct"]

#: Accuracy settings used unless overridden.
OSQP_SETTINGS: dict[str, Any] = {"eps_abs": 1e-9, "eps_rel": 1e-9, "polish": True,
                                 "max_iter": 20000, "verbose": False}

_SOLVED = (osqp.constant("OSQP_SOLVED"), osqp.constant("OSQP_SOLVED_INACCURATE"))
_INFEASIBLE = (osqp.constant("OSQP_PRIMAL_INFEASIBLE"),
               osqp.constant("OSQP_PRIMAL_INFEASIBLE_INACCURATE"))


class OsqpDirectBackend:
    """One osqp workspace per stage; ``__call__(choice, x0)`` solves one QP by updating it."""

    def __init__(self, qp: StageQp, options: dict[str, Any] | None = None):
        self.qp = qp
        n0 = qp.G0.shape[0]
        sizes = [max((o.G.shape[0] for o in opts), default=0) for opts in qp.options]
        self.offsets = np.concatenate([[n0], n0 + np.cumsum(sizes)]).astype(int)
        self.rows = int(self.offsets[-1])
        G, u = self._fill({})
        # fixed dense pattern, explicit zeros kept: column j holds rows 0..M-1
        M = self.rows
        indices = np.tile(np.arange(M), 2)
        indptr = np.array([0, M, 2 * M])
        self.template = sp.csc_matrix((G.T.ravel().copy(), indices, indptr), shape=(M, 2))
        P = sp.csc_matrix(np.triu(qp.P))
        self.settings = {**OSQP_SETTINGS, **(options or {})}
        self._polish = bool(self.settings.get("polish"))
        self.workspace = osqp.OSQP()
        # osqp writes later updates into the matrix given to setup(): hand it a copy
        self.workspace.setup(P=P, q=qp.q.copy(), A=self.template.copy(),
                             l=np.full(M, -np.inf), u=u, **self.settings)

    def _fill(self, choice: dict[int, int]) -> tuple[np.ndarray, np.ndarray]:
        G = np.zeros((self.rows, 2))
        u = np.full(self.rows, np.inf)
        n0 = self.qp.G0.shape[0]
        G[:n0] = self.qp.G0
        u[:n0] = self.qp.h0
        for pos, j in choice.items():
            o = self.qp.options[pos][j]
            a = int(self.offsets[pos])
            G[a:a + o.G.shape[0]] = o.G
            u[a:a + o.G.shape[0]] = o.h
        return G, u

    def __call__(self, choice: dict[int, int], x0: np.ndarray | None) -> QpAnswer:
        G, u = self._fill(choice)
        t0 = time.perf_counter()
        # osqp's polish prints "Polishing not needed" on stdout when no row is active
        polish = bool(self.settings.get("polish")) and \
            not unconstrained_feasible(self.qp, G, np.where(np.isinf(u), 1e300, u))
        try:
            if polish != self._polish:
                self.workspace.update_settings(polish=polish)
                self._polish = polish
            self.workspace.update(Ax=G.T.ravel().copy(), u=u)
            if x0 is not None:
                self.workspace.warm_start(x=np.asarray(x0, float))
            res = self.workspace.solve()
        except Exception as exc:  # noqa: BLE001 - backend errors become a status
            return QpAnswer("failed", None, None, time.perf_counter() - t0, f"osqp: {exc}")
        dt = time.perf_counter() - t0
        status = int(res.info.status_val)
        it = int(res.info.iter)
        if status in _SOLVED and res.x is not None and np.all(np.isfinite(res.x)):
            return QpAnswer("solved", np.array(res.x, float), it, dt)
        if status in _INFEASIBLE:
            return QpAnswer("infeasible", None, it, dt)
        return QpAnswer("failed", None, it, dt, f"osqp: {res.info.status}")


def _factory(settings: HalfspaceQpSettings):
    return lambda qp: OsqpDirectBackend(qp, settings.options)


def solve_osqp_direct(problem, **settings):
    """:func:`.halfspace_qp.solve` with the direct osqp backend."""
    return solve(problem, backend_factory=_factory, **{**settings, "backend": "osqp-direct"})


