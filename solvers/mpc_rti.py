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
dense active-set cost grows with the rows. The slack variables are the penalties in cost units
(``sigma = w s``: linear cost 1, row coefficient ``1 / w``), which keeps the multipliers of
``sigma >= 0`` of order 1; with ``s`` itself (multipliers ~ ``w``) osqp's ADMM needed about
five times the iterations. osqp keeps one fixed pattern. daqp also leaves out speed rows whose
bound no admissible acceleration sequence can reach (speeds are exactly linear in the
accelerations), and gives a slack only to the (stage, kind) pairs that have a row closer than
``_AT_RISK = 0.1 m`` at the linearisation point; the other rows stay hard. ``dU = 0`` with
those slacks is feasible, so the QP stays feasible; the difference from the fully soft QP is
that a row satisfied by more than 0.1 m at the warm start cannot be given up in this step
(stricter, not looser). The returned ``S`` is the violation of the returned plan (the slack it
actually needs), per stage, for zones and for people.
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
#: daqp: rows closer than this (m) at the linearisation point get their stage's slack.
_AT_RISK = 0.1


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
        # Slack variables in cost units, sigma = w s (module docstring): linear cost 1,
        # Hessian 2 w_sq / w^2, row coefficient 1 / w.
        wk = np.maximum([w.zone_slack, w.person_slack], 1.0)
        self._slack_w = np.tile(wk, N)
        self._slack_lin = np.ones(NS * N)
        self._slack_hess = 2.0 * w.slack_quadratic / self._slack_w ** 2
        self._slack_coef = 1.0 / self._slack_w
        # A stage-k position lies within k dt max|v| of the current one (RK4 steps are convex
        # combinations of speeds within the bounds): rows farther than that cannot be violated.
        self._reach = max(v_hi, -v_lo) * ocp.settings.dt * np.arange(1, N + 1) + 1e-6
        self._kind = np.concatenate([np.zeros(M, dtype=int), np.ones(P, dtype=int)])
        self._roll = BufferedFunction(rollout_function(ocp))
        self._no_people = inactive_person_rows(ocp, np.zeros(NX))   # x0-free in this form
        self._all_slacks = np.arange(self._ns)
        self._no_slacks = np.zeros(0, dtype=int)
        if self.qp == "daqp":
            import daqp

            self._daqp = daqp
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
            self._osqp.setup(Pm, q, Am, lo, hi, verbose=False, eps_abs=s.osqp_eps(False),
                             eps_rel=s.osqp_eps(False), polishing=s.qp_polish,
                             max_iter=s.osqp_max_iter(False),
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
            PP = self._no_people if problem.PP is None else problem.PP
            parts.append(np.asarray(PP, dtype=float).reshape(ocp.P, 3, N))
        if not parts:
            return np.zeros((0, 2, N)), np.zeros((0, N)), np.zeros((0, N), dtype=bool)
        C = np.concatenate(parts, axis=0) if len(parts) > 1 else parts[0]
        nrm, c = C[:, :2, :], C[:, 2, :]
        used = (nrm[:, 0, :] != 0.0) | (nrm[:, 1, :] != 0.0)
        slack0 = nrm[:, 0, :] * x0[0] + nrm[:, 1, :] * x0[1] - c           # (K, N)
        return nrm, c, used & (slack0 <= self._reach)

    def _speed_rows(self, x0: np.ndarray) -> np.ndarray:
        """Speed rows (of the 2N) whose bound some admissible control could reach.

        ``v_k = v_0 + dt sum_{i<k} a_i`` exactly (likewise ``omega``) with ``|a_i| <=
        max_accel``: a bound outside ``v_0 +- k dt max_accel`` can never be active."""
        ocp = self.ocp
        prof, N, dt = ocp.profile, ocp.N, ocp.settings.dt
        k = dt * np.arange(1, N + 1)
        v0, w0 = float(x0[3]), float(x0[4])
        v_lo, v_hi = ocp.v_bounds
        kv = (v0 + k * prof.max_accel > v_hi - 1e-9) | (v0 - k * prof.max_accel < v_lo + 1e-9)
        kw = (np.abs(w0) + k * prof.max_alpha > prof.max_omega - 1e-9)
        return np.flatnonzero(np.concatenate([kv, kw]))

    def solve(self, problem: StageProblem) -> BackendSolution:
        """Run ``rti_iterations`` linearise-and-solve rounds; never raises."""
        ocp, N, n = self.ocp, self.ocp.N, self._n
        t0 = time.perf_counter()
        U = np.array(problem.U_guess, dtype=float).reshape(-1)
        x0 = np.asarray(problem.x0, dtype=float)
        its = 0
        msg = ""
        nrm, c, live = self._rows(problem, x0)
        rk, rn = np.nonzero(live)                       # kept rows: slot, stage
        nr = rk.size
        nx_r, ny_r, c_r = nrm[rk, 0, rn], nrm[rk, 1, rn], c[rk, rn]
        key = NS * rn + self._kind[rk] if self._ns else None
        m2 = 2 * N
        daqp_qp = self.qp == "daqp"
        if daqp_qp:
            spd = self._speed_rows(x0)
            ms = spd.size
        else:
            K = nrm.shape[0]
            nz = n + self._ns
            G = np.zeros((self._m, nz))
            rows = m2 + rn * K + rk
            if self._ns:
                G[rows, n + key] = self._slack_coef[key]
            lg = np.full(self._m, -_BIG)
            ug = np.full(self._m, _BIG)
            lz = np.zeros(nz)
            uz = np.full(nz, _BIG)
            H = np.zeros((nz, nz))
            q = np.zeros(nz)
            if self._ns:
                H[np.arange(n, nz), np.arange(n, nz)] = self._slack_hess
                q[n:] = self._slack_lin
        diag_n = np.arange(n)
        for _ in range(ocp.settings.rti_iterations):
            r, Jr, glin, Y, JY = self._lin(x0, U, problem.REF, copy=False)
            r = r.reshape(-1)
            Y = Y.reshape(-1)
            Hu = Jr.T @ Jr
            Hu *= 2.0
            Hu[diag_n, diag_n] += 1e-8
            qu = 2.0 * (Jr.T @ r) + glin.reshape(-1)
            g_r = nx_r * Y[m2 + rn] + ny_r * Y[3 * N + rn] - c_r
            G_r = nx_r[:, None] * JY[m2 + rn] + ny_r[:, None] * JY[3 * N + rn]   # (R, n)
            if daqp_qp:
                # Dense: slacks only for the (stage, kind) pairs with a row closer than
                # _AT_RISK at the linearisation point; the other rows are kept hard. dU = 0
                # with those slacks is feasible, so the QP always is.
                if self._ns and nr:
                    mask = np.zeros(self._ns, dtype=bool)
                    mask[key[g_r < _AT_RISK]] = True
                    s_used = np.flatnonzero(mask)
                else:
                    s_used = self._no_slacks
                ns = s_used.size
                nz = n + ns
                H = np.zeros((nz, nz))
                H[:n, :n] = Hu
                q = np.empty(nz)
                q[:n] = qu
                G = np.zeros((ms + nr, nz))
                G[:ms, :n] = JY[spd]
                G[ms:, :n] = G_r
                bu = np.full(nz + ms + nr, _BIG)
                bl = np.full(nz + ms + nr, -_BIG)
                if ns:
                    H[np.arange(n, nz), np.arange(n, nz)] = self._slack_hess[s_used]
                    q[n:] = self._slack_lin[s_used]
                    col = np.full(self._ns, -1)
                    col[s_used] = np.arange(ns)
                    rc = col[key]
                    has = rc >= 0
                    G[ms + np.flatnonzero(has), n + rc[has]] = self._slack_coef[key[has]]
                    bl[n:nz] = 0.0
                bu[:n] = self._ubu - U
                bl[:n] = self._lbu - U
                bu[nz:nz + ms] = self._ub_speed[spd] - Y[spd]
                bl[nz:nz + ms] = self._lb_speed[spd] - Y[spd]
                bl[nz + ms:] = -g_r
                sense = np.zeros(bu.size, dtype=np.int32)
                x, _, flag, info = self._daqp.solve(H, q, G, bu, bl, sense)
                it = int(info.get("iterations", 0))
                msg = f"daqp exitflag {flag}" + (" (infeasible)" if flag == -1 else "")
                dz = np.asarray(x) if flag >= 1 else None
            else:
                H[:n, :n] = Hu
                q[:n] = qu
                G[:m2, :n] = JY[:m2]
                G[rows, :n] = G_r
                lg[:m2] = self._lb_speed - Y[:m2]
                ug[:m2] = self._ub_speed - Y[:m2]
                lg[rows] = -g_r
                lz[:n] = self._lbu - U
                uz[:n] = self._ubu - U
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
        if nr:
            viol = np.maximum(0.0, c_r - nx_r * X[1 + rn, 0] - ny_r * X[1 + rn, 1])
            np.maximum.at(S, (rn, self._kind[rk]), viol)
        elapsed = time.perf_counter() - t0
        return BackendSolution(X, U.reshape(N, NU), "solved", True, elapsed, its, msg, None, S)

    def _rollout(self, x0, U) -> np.ndarray:
        Xs = self._roll(x0, U.reshape(-1, NU).T)[0]
        return np.vstack([x0[None], Xs.T])
