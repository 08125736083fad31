"""Real-time-iteration backends of the MPC: one condensed QP per step (issue 4).

The problem of :mod:`comet_opt.solvers.mpc_ocp` is written in single-shooting form: the
states are the rollout ``X(U)`` of the controls from ``X_0``, so the only unknowns are the
``2N`` accelerations. Once per step the backend linearises around the warm start ``U``
(shifted previous solution) and solves one QP in ``dU`` (Gauss-Newton Hessian of the
least-squares cost, exact gradient of the whole cost)::

    min  1/2 dU' (2 Jr'Jr + eps I) dU + grad' dU
    s.t. lb_g - g(U) <= G(U) dU <= ub_g - g(U)        (speed bounds, zone half-spaces)
         lb_u - U    <=     dU  <= ub_u - U           (acceleration bounds)

with ``osqp`` (sparse ADMM; the matrices keep one fixed, dense pattern and are updated in place;
copies are passed to ``setup`` because ``update(Ax=...)`` writes into them, NOTES.md) or
``daqp`` (dense active-set, called directly). ``rti_iterations > 1`` repeats the
linearisation: a Gauss-Newton SQP whose fixed point is the NLP optimum with the same
half-spaces. One iteration is the real-time iteration: its first control differs from the
converged one, and the benchmark reports by how much. Only the ``halfspace`` formulation.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np
import scipy.sparse as sp

from .mpc_ocp import (
    NREF,
    NU,
    NX,
    OCP,
    BackendSolution,
    BufferedFunction,
    StageProblem,
    rollout_function,
)

__all__ = ["RTIBackend", "RTI_BACKENDS"]

RTI_BACKENDS = ("rti-osqp", "rti-daqp")
_BIG = 1e20


class RTIBackend:
    """One condensed RTI backend for a fixed :class:`OCP` (call :meth:`solve`)."""

    def __init__(self, ocp: OCP, name: str) -> None:
        if name not in RTI_BACKENDS:
            raise ValueError(f"backend: {name!r} is not an RTI backend ({RTI_BACKENDS})")
        if ocp.settings.formulation != "halfspace":
            raise ValueError("formulation: RTI backends support 'halfspace' only")
        self.ocp = ocp
        self.name = name
        self.qp = name.split("-", 1)[1]
        self._build()
        self._osqp = None

    def _build(self) -> None:
        ocp, N, M = self.ocp, self.ocp.N, self.ocp.M
        prof = ocp.profile
        x0 = ca.SX.sym("x0", NX)
        Uf = ca.SX.sym("U", NU * N)
        REF = ca.SX.sym("REF", NREF, N)
        xs = [x0]
        res, lin = [], 0
        for k in range(N):
            u = Uf[NU * k:NU * (k + 1)]
            res.append(ocp.control_terms(xs[k], u))
            xs.append(ocp.step(xs[k], u))
            r, lk = ocp.state_terms(xs[k + 1], REF[:, k])
            res.append(r)
            lin += lk
        res.append(ocp.terminal_terms(xs[N], REF[:, N - 1]))
        r = ca.vertcat(*res)
        X = ca.horzcat(*xs[1:])
        Y = ca.vertcat(X[3, :].T, X[4, :].T, X[0, :].T, X[1, :].T)     # v, omega, p_x, p_y
        # Only first derivatives in casadi; products (Gauss-Newton Hessian, zone rows) in numpy.
        self._lin = BufferedFunction(ca.Function(
            "mpc_rti_lin", [x0, Uf, REF],
            [r, ca.densify(ca.jacobian(r, Uf)), ca.densify(ca.gradient(lin, Uf)), Y,
             ca.densify(ca.jacobian(Y, Uf))]))
        v_lo, v_hi = ocp.v_bounds
        self._lbg = np.concatenate([np.full(N, v_lo), np.full(N, -prof.max_omega),
                                    np.zeros(M * N)])
        self._ubg = np.concatenate([np.full(N, v_hi), np.full(N, prof.max_omega),
                                    np.full(M * N, _BIG)])
        self._lbu = np.tile([-prof.max_accel, -prof.max_alpha], N)
        self._ubu = np.tile([prof.max_accel, prof.max_alpha], N)
        n = NU * N
        self._eps = 1e-8 * np.eye(n)
        # Fixed dense patterns for osqp: P upper triangle, A = [G; I].
        P_pat = sp.triu(np.ones((n, n)), format="csc")
        self._P_pat = P_pat
        self._P_rows = P_pat.indices.copy()
        self._P_cols = np.repeat(np.arange(n), np.diff(P_pat.indptr))
        m = 2 * N + M * N
        self._A_pat = sp.csc_matrix(np.vstack([np.ones((m, n)), np.eye(n)]))
        self._m = m
        self._n = n
        self._roll = BufferedFunction(rollout_function(ocp))

    def _solve_qp(self, H, q, G, lg, ug, lu, uu):
        """One QP; returns (dU or None, iterations, message)."""
        if self.qp == "daqp":
            import daqp

            A = np.ascontiguousarray(G)
            bu = np.concatenate([uu, np.minimum(ug, _BIG)])
            bl = np.concatenate([lu, np.maximum(lg, -_BIG)])
            sense = np.zeros(bu.size, dtype=np.int32)
            x, _, flag, info = daqp.solve(np.ascontiguousarray(H), q, A, bu, bl, sense)
            if flag >= 1:
                return np.asarray(x), int(info.get("iterations", 0)), f"daqp exitflag {flag}"
            return None, int(info.get("iterations", 0)), f"daqp exitflag {flag}"
        import osqp

        Px = H[self._P_rows, self._P_cols]
        Ax = np.vstack([G, np.ones((1, self._n))]).T.ravel()
        lo = np.concatenate([lg, lu])
        hi = np.concatenate([ug, uu])
        if self._osqp is None:
            s = self.ocp.settings
            P = self._P_pat.copy()
            P.data = Px.copy()
            A = self._A_pat.copy()
            A.data = Ax.copy()
            self._osqp = osqp.OSQP()
            self._osqp.setup(P, q, A, lo, hi, verbose=False, eps_abs=s.qp_eps,
                             eps_rel=s.qp_eps, polishing=s.qp_polish, max_iter=10000,
                             warm_starting=True)
        else:
            self._osqp.update(q=q, l=lo, u=hi, Px=Px, Ax=Ax)
        r = self._osqp.solve(raise_error=False)
        status = str(r.info.status)
        if status in ("solved", "solved inaccurate") and r.x is not None and \
                np.all(np.isfinite(r.x)):
            return np.asarray(r.x), int(r.info.iter), f"osqp {status}"
        return None, int(r.info.iter), f"osqp {status}"

    def solve(self, problem: StageProblem) -> BackendSolution:
        """Run ``rti_iterations`` linearise-and-solve rounds; never raises."""
        N = self.ocp.N
        U = np.asarray(problem.U_guess, dtype=float).reshape(-1).copy()
        x0 = np.asarray(problem.x0, dtype=float)
        t0 = time.perf_counter()
        its = 0
        msg = ""
        zp = np.asarray(problem.ZP, dtype=float).reshape(self.ocp.M, 3, N)
        nrm, cz = zp[:, :2, :], zp[:, 2, :]                     # (M, 2, N), (M, N)
        for _ in range(self.ocp.settings.rti_iterations):
            r, Jr, glin, Y, JY = self._lin(x0, U, problem.REF)
            r = r.reshape(-1)
            H = 2.0 * (Jr.T @ Jr) + self._eps
            q = 2.0 * (Jr.T @ r) + glin.reshape(-1)
            Y = Y.reshape(-1)
            P = Y[2 * N:].reshape(2, N)                          # p_x, p_y per stage
            JP = JY[2 * N:].reshape(2, N, -1)
            gz = np.einsum("min,in->mn", nrm, P) - cz            # (M, N)
            Gz = np.einsum("min,inj->nmj", nrm, JP).reshape(N * self.ocp.M, -1)
            G = np.vstack([JY[:2 * N], Gz])
            g = np.concatenate([Y[:2 * N], gz.T.reshape(-1)])
            dU, it, msg = self._solve_qp(H, q, G, self._lbg - g, self._ubg - g,
                                         self._lbu - U, self._ubu - U)
            its += it
            if dU is None:
                return BackendSolution(np.asarray(problem.X_guess), U.reshape(N, NU),
                                       "numerical_error" if "infeas" not in msg
                                       else "infeasible", False,
                                       time.perf_counter() - t0, its, msg)
            U = np.clip(U + dU, self._lbu, self._ubu)
        X = self._rollout(x0, U)
        elapsed = time.perf_counter() - t0
        return BackendSolution(X, U.reshape(N, NU), "solved", True, elapsed, its, msg)

    def _rollout(self, x0, U) -> np.ndarray:
        Xs = self._roll(x0, U.reshape(-1, NU).T)[0]
        return np.vstack([x0[None], Xs.T])
