"""Real-time-iteration backends of the MPC: one condensed QP per step (issue 4).

The problem of :mod:`comet_opt.solvers.mpc_ocp` is written in single-shooting form: the
states are the rollout ``X(U)`` of the controls from ``X_0``, so the only unknowns are the
``2N`` accelerations. Once per step the backend linearises around the warm start ``U``
(shifted previous solution) and solves one QP in ``dU`` (Gauss-Newton Hessian of the
least-squares cost, exact gradient of the whole cost)::

    min  1/2 dU' (2 Jr'Jr + eps I) dU + grad' dU + sum_k w_s' s_k + w_sq |s_k|^2
    s.t. lb_v - v(U) <= J_v(U) dU <= ub_v - v(U)             (speed bounds)
         n . (p_k(U) + J_pk(U) dU) + s_k >= c               (zone and person half-spaces)
         lb_u - U    <=     dU  <= ub_u - U,  s >= 0        (acceleration bounds, slacks)

with ``osqp`` (sparse ADMM; the matrices keep one fixed, dense pattern and are updated in place;
copies are passed to ``setup`` because ``update(Ax=...)`` writes into them, NOTES.md) or
``daqp`` (dense active-set, called directly). ``rti_iterations > 1`` repeats the
linearisation: a Gauss-Newton SQP whose fixed point is the NLP optimum with the same
half-spaces. One iteration is the real-time iteration: its first control differs from the
converged one, and the benchmark reports by how much. Only the ``halfspace`` formulation (zones
and people).

Rows that no reachable position can violate (``n . p_0 - c > k dt max|v|`` at stage ``k``) are
left out (daqp) or unbounded (osqp): they cannot be active at the rolled-out plan, and daqp's
dense active-set cost grows with the rows. daqp also gets only the slacks of stages that have
rows; osqp keeps one fixed pattern. The returned ``S`` is the violation of the returned plan
(the slack it actually needs), per stage, for zones and for people.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np
import scipy.sparse as sp

from .mpc_ocp import (
    NREF,
    NS,
    NU,
    NX,
    OCP,
    BackendSolution,
    BufferedFunction,
    StageProblem,
    inactive_person_rows,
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
        if ocp.person_form != "halfspace":
            raise ValueError("person_constraint: RTI backends support 'halfspace' only")
        self.ocp = ocp
        self.name = name
        self.qp = name.split("-", 1)[1]
        self._build()
        self._osqp = None

    def _build(self) -> None:
        ocp, N, M, P = self.ocp, self.ocp.N, self.ocp.M, self.ocp.P
        prof, w = ocp.profile, ocp.settings.weights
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
        self._lb_speed = np.concatenate([np.full(N, v_lo), np.full(N, -prof.max_omega)])
        self._ub_speed = np.concatenate([np.full(N, v_hi), np.full(N, prof.max_omega)])
        self._lbu = np.tile([-prof.max_accel, -prof.max_alpha], N)
        self._ubu = np.tile([prof.max_accel, prof.max_alpha], N)
        n = NU * N
        self._n = n
        self._ns = NS * N if ocp.soft else 0
        self._eps = 1e-8 * np.eye(n)
        self._slack_lin = np.tile([w.zone_slack, w.person_slack], N)
        self._slack_hess = 2.0 * w.slack_quadratic
        # A stage-k position lies within k dt max|v| of the current one (RK4 steps are convex
        # combinations of speeds within the bounds): rows farther than that cannot be violated.
        self._reach = max(v_hi, -v_lo) * ocp.settings.dt * np.arange(1, N + 1) + 1e-6
        self._kind = np.concatenate([np.zeros(M, dtype=int), np.ones(P, dtype=int)])
        self._roll = BufferedFunction(rollout_function(ocp))
        if self.qp == "osqp":
            nz = n + self._ns
            K = M + P
            # Fixed patterns: P upper triangle (dU block dense, slack diagonal); A = [G; I] with
            # dense dU columns and one slack entry per zone/person row.
            Pd = np.zeros((nz, nz))
            Pd[:n, :n] = 1.0
            Pd[np.arange(n, nz), np.arange(n, nz)] = 1.0
            P_pat = sp.triu(Pd, format="csc")
            self._P_pat = P_pat
            self._P_rows = P_pat.indices.copy()
            self._P_cols = np.repeat(np.arange(nz), np.diff(P_pat.indptr))
            m = 2 * N + K * N
            Ad = np.zeros((m + nz, nz))
            Ad[:m, :n] = 1.0
            if self._ns:
                kk, jj = np.meshgrid(np.arange(N), np.arange(K), indexing="ij")
                rows = 2 * N + (kk * K + jj).ravel()
                Ad[rows, n + NS * kk.ravel() + self._kind[jj.ravel()]] = 1.0
            Ad[m + np.arange(nz), np.arange(nz)] = 1.0
            A_pat = sp.csc_matrix(Ad)
            self._A_pat = A_pat
            self._A_rows = A_pat.indices.copy()
            self._A_cols = np.repeat(np.arange(nz), np.diff(A_pat.indptr))
            self._m = m

    # -- the QP ----------------------------------------------------------------------------------
    def _solve_daqp(self, H, q, G, lg, ug, lz, uz):
        import daqp

        bu = np.concatenate([uz, np.minimum(ug, _BIG)])
        bl = np.concatenate([lz, np.maximum(lg, -_BIG)])
        sense = np.zeros(bu.size, dtype=np.int32)
        x, _, flag, info = daqp.solve(np.ascontiguousarray(H), q, np.ascontiguousarray(G),
                                      bu, bl, sense)
        its = int(info.get("iterations", 0))
        if flag >= 1:
            return np.asarray(x), its, f"daqp exitflag {flag}"
        return None, its, f"daqp exitflag {flag}" + (" (infeasible)" if flag == -1 else "")

    def _solve_osqp(self, H, q, G, lg, ug, lz, uz):
        import osqp

        Px = H[self._P_rows, self._P_cols]
        A = np.vstack([G, np.eye(G.shape[1])])
        Ax = A[self._A_rows, self._A_cols]
        lo = np.concatenate([lg, lz])
        hi = np.concatenate([ug, uz])
        if self._osqp is None:
            s = self.ocp.settings
            Pm = self._P_pat.copy()
            Pm.data = Px.copy()
            Am = self._A_pat.copy()
            Am.data = Ax.copy()
            self._osqp = osqp.OSQP()
            self._osqp.setup(Pm, q, Am, lo, hi, verbose=False, eps_abs=s.qp_eps,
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

    def _rows(self, problem: StageProblem, x0: np.ndarray):
        """Zone and person rows ``n . p_k >= c`` stacked: normals (K, 2, N), offsets (K, N),
        and the mask of rows that a reachable position could violate (K, N)."""
        ocp, N = self.ocp, self.ocp.N
        parts = []
        if ocp.M:
            parts.append(np.asarray(problem.ZP, dtype=float).reshape(ocp.M, 3, N))
        if ocp.P:
            PP = inactive_person_rows(ocp, x0) if problem.PP is None else problem.PP
            parts.append(np.asarray(PP, dtype=float).reshape(ocp.P, 3, N))
        if not parts:
            return np.zeros((0, 2, N)), np.zeros((0, N)), np.zeros((0, N), dtype=bool)
        C = np.concatenate(parts, axis=0) if len(parts) > 1 else parts[0]
        nrm, c = C[:, :2, :], C[:, 2, :]
        used = (nrm[:, 0, :] != 0.0) | (nrm[:, 1, :] != 0.0)
        slack0 = nrm[:, 0, :] * x0[0] + nrm[:, 1, :] * x0[1] - c           # (K, N)
        return nrm, c, used & (slack0 <= self._reach)

    def solve(self, problem: StageProblem) -> BackendSolution:
        """Run ``rti_iterations`` linearise-and-solve rounds; never raises."""
        ocp, N, n = self.ocp, self.ocp.N, self._n
        U = np.asarray(problem.U_guess, dtype=float).reshape(-1).copy()
        x0 = np.asarray(problem.x0, dtype=float)
        t0 = time.perf_counter()
        its = 0
        msg = ""
        nrm, c, live = self._rows(problem, x0)
        rk, rn = np.nonzero(live)                       # kept rows: slot, stage
        nr = rk.size
        nrm_r = nrm[rk, :, rn]                          # (R, 2)
        c_r = c[rk, rn]
        daqp_qp = self.qp == "daqp"
        if self._ns and daqp_qp:
            # daqp is dense: only the slacks of (stage, kind) pairs that have rows.
            skey = NS * rn + self._kind[rk]
            s_used, s_col = np.unique(skey, return_inverse=True)
        elif self._ns:
            s_used = np.arange(self._ns)
            s_col = NS * rn + self._kind[rk]
        else:
            s_used = np.zeros(0, dtype=int)
            s_col = None
        ns = s_used.size
        nz = n + ns
        H = np.zeros((nz, nz))
        q = np.zeros(nz)
        if ns:
            H[np.arange(n, nz), np.arange(n, nz)] = self._slack_hess
            q[n:] = self._slack_lin[s_used]
        lz = np.concatenate([np.zeros(n), np.zeros(ns)])
        uz = np.concatenate([np.zeros(n), np.full(ns, _BIG)])
        for _ in range(ocp.settings.rti_iterations):
            r, Jr, glin, Y, JY = self._lin(x0, U, problem.REF)
            r = r.reshape(-1)
            H[:n, :n] = 2.0 * (Jr.T @ Jr) + self._eps
            q[:n] = 2.0 * (Jr.T @ r) + glin.reshape(-1)
            Y = Y.reshape(-1)
            Pk = Y[2 * N:].reshape(2, N)                            # p_x, p_y per stage
            JP = JY[2 * N:].reshape(2, N, n)
            g_r = nrm_r[:, 0] * Pk[0, rn] + nrm_r[:, 1] * Pk[1, rn] - c_r
            G_r = nrm_r[:, :1] * JP[0, rn] + nrm_r[:, 1:] * JP[1, rn]   # (R, n)
            lz[:n] = self._lbu - U
            uz[:n] = self._ubu - U
            if daqp_qp:
                G = np.zeros((2 * N + nr, nz))
                G[:2 * N, :n] = JY[:2 * N]
                G[2 * N:, :n] = G_r
                if ns:
                    G[2 * N + np.arange(nr), n + s_col] = 1.0
                lg = np.concatenate([self._lb_speed - Y[:2 * N], -g_r])
                ug = np.concatenate([self._ub_speed - Y[:2 * N], np.full(nr, _BIG)])
                dz, it, msg = self._solve_daqp(H, q, G, lg, ug, lz, uz)
            else:
                K = nrm.shape[0]
                G = np.zeros((self._m, nz))
                G[:2 * N, :n] = JY[:2 * N]
                rows = 2 * N + rn * K + rk
                G[rows, :n] = G_r
                if ns:
                    G[rows, n + s_col] = 1.0
                lg = np.full(self._m, -_BIG)
                ug = np.full(self._m, _BIG)
                lg[:2 * N] = self._lb_speed - Y[:2 * N]
                ug[:2 * N] = self._ub_speed - Y[:2 * N]
                lg[rows] = -g_r
                dz, it, msg = self._solve_osqp(H, q, G, lg, ug, lz, uz)
            its += it
            if dz is None:
                return BackendSolution(np.asarray(problem.X_guess), U.reshape(N, NU),
                                       "infeasible" if "infeas" in msg else "numerical_error",
                                       False, time.perf_counter() - t0, its, msg)
            U = np.clip(U + dz[:n], self._lbu, self._ubu)
        X = self._rollout(x0, U)
        # Slack actually needed by the returned plan: the largest violation per stage and kind.
        S = np.zeros((N, NS))
        if nrm.shape[0]:
            viol = np.maximum(0.0, c - np.einsum("kin,ni->kn", nrm, X[1:, :2]))   # (K, N)
            viol[~live] = 0.0
            for kind in (0, 1):
                sel = self._kind[:nrm.shape[0]] == kind
                if sel.any():
                    S[:, kind] = viol[sel].max(axis=0)
        elapsed = time.perf_counter() - t0
        return BackendSolution(X, U.reshape(N, NU), "solved", True, elapsed, its, msg, None, S)

    def _rollout(self, x0, U) -> np.ndarray:
        Xs = self._roll(x0, U.reshape(-1, NU).T)[0]
        return np.vstack([x0[None], Xs.T])
