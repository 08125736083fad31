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
from dataclasses import dataclass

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

__all__ = ["RTIBackend", "RTI_BACKENDS", "RTI_QPS"]

_BIG = 1e20
#: daqp: rows closer than this (m) at the linearisation point get their stage's slack.
_AT_RISK = 0.1


@dataclass
class _Rows:
    """The zone and person rows ``n . p_k >= c`` kept for one step (those a reachable
    position could violate): slot ``rk`` and stage ``rn`` of each, its normal and offset, and
    its slack column ``key`` (stage and kind), when the constraints are soft."""

    rk: np.ndarray
    rn: np.ndarray
    nx: np.ndarray
    ny: np.ndarray
    c: np.ndarray
    key: np.ndarray | None

    @property
    def size(self) -> int:
        return int(self.rk.size)


@dataclass
class _Linearisation:
    """One Gauss-Newton linearisation at ``U``: cost Hessian ``Hu`` and gradient ``qu`` in
    ``dU``, the speeds/positions ``Y`` and their Jacobian ``JY``, and the kept rows' values
    ``g_r`` and Jacobians ``G_r``."""

    Hu: np.ndarray
    qu: np.ndarray
    Y: np.ndarray
    JY: np.ndarray
    g_r: np.ndarray
    G_r: np.ndarray


class _DaqpQP:
    """Dense active-set QP (daqp, called directly). Slacks only for the (stage, kind) pairs
    with a row closer than ``_AT_RISK`` at the linearisation point; the other rows are kept
    hard. ``dU = 0`` with those slacks is feasible, so the QP always is. Speed rows that no
    admissible acceleration sequence can reach are left out."""

    def __init__(self, rti: RTIBackend) -> None:
        import daqp

        self.rti = rti
        self.daqp = daqp

    def start(self, rows: _Rows, x0: np.ndarray) -> None:
        self.spd = self.rti.speed_rows(x0)

    def solve(self, lin: _Linearisation, rows: _Rows, U: np.ndarray):
        rti = self.rti
        n, spd = rti._n, self.spd
        ms, nr = spd.size, rows.size
        if rti._ns and nr:
            mask = np.zeros(rti._ns, dtype=bool)
            mask[rows.key[lin.g_r < _AT_RISK]] = True
            s_used = np.flatnonzero(mask)
        else:
            s_used = rti._no_slacks
        ns = s_used.size
        nz = n + ns
        H = np.zeros((nz, nz))
        H[:n, :n] = lin.Hu
        q = np.empty(nz)
        q[:n] = lin.qu
        G = np.zeros((ms + nr, nz))
        G[:ms, :n] = lin.JY[spd]
        G[ms:, :n] = lin.G_r
        bu = np.full(nz + ms + nr, _BIG)
        bl = np.full(nz + ms + nr, -_BIG)
        if ns:
            H[np.arange(n, nz), np.arange(n, nz)] = rti._slack_hess[s_used]
            q[n:] = rti._slack_lin[s_used]
            col = np.full(rti._ns, -1)
            col[s_used] = np.arange(ns)
            rc = col[rows.key]
            has = rc >= 0
            G[ms + np.flatnonzero(has), n + rc[has]] = rti._slack_coef[rows.key[has]]
            bl[n:nz] = 0.0
        bu[:n] = rti._ubu - U
        bl[:n] = rti._lbu - U
        bu[nz:nz + ms] = rti._ub_speed[spd] - lin.Y[spd]
        bl[nz:nz + ms] = rti._lb_speed[spd] - lin.Y[spd]
        bl[nz + ms:] = -lin.g_r
        sense = np.zeros(bu.size, dtype=np.int32)
        x, _, flag, info = self.daqp.solve(H, q, G, bu, bl, sense)
        it = int(info.get("iterations", 0))
        msg = f"daqp exitflag {flag}" + (" (infeasible)" if flag == -1 else "")
        return (np.asarray(x) if flag >= 1 else None), it, msg


class _OsqpQP:
    """Sparse ADMM QP (osqp) with one fixed, dense pattern updated in place (copies are
    passed to ``setup`` because ``update(Ax=...)`` writes into them, NOTES.md); rows that no
    reachable position can violate are unbounded rather than left out."""

    def __init__(self, rti: RTIBackend) -> None:
        self.rti = rti
        self.solver = None
        ocp, N, n = rti.ocp, rti.ocp.N, rti._n
        nz = n + rti._ns
        K = ocp.M + ocp.P
        # Fixed patterns: P upper triangle (dU block dense, slack diagonal); A = [G; I] with
        # dense dU columns and one slack entry per zone/person row.
        Pd = np.zeros((nz, nz))
        Pd[:n, :n] = 1.0
        Pd[np.arange(n, nz), np.arange(n, nz)] = 1.0
        P_pat = sp.triu(Pd, format="csc")
        self.P_pat = P_pat
        self.P_rows = P_pat.indices.copy()
        self.P_cols = np.repeat(np.arange(nz), np.diff(P_pat.indptr))
        m = 2 * N + K * N
        Ad = np.zeros((m + nz, nz))
        Ad[:m, :n] = 1.0
        if rti._ns:
            kk, jj = np.meshgrid(np.arange(N), np.arange(K), indexing="ij")
            r = 2 * N + (kk * K + jj).ravel()
            Ad[r, n + NS * kk.ravel() + rti._kind[jj.ravel()]] = 1.0
        Ad[m + np.arange(nz), np.arange(nz)] = 1.0
        A_pat = sp.csc_matrix(Ad)
        self.A_pat = A_pat
        self.A_rows = A_pat.indices.copy()
        self.A_cols = np.repeat(np.arange(nz), np.diff(A_pat.indptr))
        self.m = m
        self.K = K

    def start(self, rows: _Rows, x0: np.ndarray) -> None:
        rti = self.rti
        n, N = rti._n, rti.ocp.N
        m2 = 2 * N
        nz = n + rti._ns
        self.G = np.zeros((self.m, nz))
        self.rows = m2 + rows.rn * self.K + rows.rk
        if rti._ns:
            self.G[self.rows, n + rows.key] = rti._slack_coef[rows.key]
        self.lg = np.full(self.m, -_BIG)
        self.ug = np.full(self.m, _BIG)
        self.lz = np.zeros(nz)
        self.uz = np.full(nz, _BIG)
        self.H = np.zeros((nz, nz))
        self.q = np.zeros(nz)
        if rti._ns:
            self.H[np.arange(n, nz), np.arange(n, nz)] = rti._slack_hess
            self.q[n:] = rti._slack_lin

    def solve(self, lin: _Linearisation, rows: _Rows, U: np.ndarray):
        rti = self.rti
        n, m2 = rti._n, 2 * rti.ocp.N
        self.H[:n, :n] = lin.Hu
        self.q[:n] = lin.qu
        self.G[:m2, :n] = lin.JY[:m2]
        self.G[self.rows, :n] = lin.G_r
        self.lg[:m2] = rti._lb_speed - lin.Y[:m2]
        self.ug[:m2] = rti._ub_speed - lin.Y[:m2]
        self.lg[self.rows] = -lin.g_r
        self.lz[:n] = rti._lbu - U
        self.uz[:n] = rti._ubu - U
        return self._osqp(self.H, self.q, self.G, self.lg, self.ug, self.lz, self.uz)

    def _osqp(self, H, q, G, lg, ug, lz, uz):
        import osqp

        Px = H[self.P_rows, self.P_cols]
        A = np.vstack([G, np.eye(G.shape[1])])
        Ax = A[self.A_rows, self.A_cols]
        lo = np.concatenate([lg, lz])
        hi = np.concatenate([ug, uz])
        if self.solver is None:
            s = self.rti.ocp.settings
            Pm = self.P_pat.copy()
            Pm.data = Px.copy()
            Am = self.A_pat.copy()
            Am.data = Ax.copy()
            self.solver = osqp.OSQP()
            self.solver.setup(Pm, q, Am, lo, hi, verbose=False, eps_abs=s.osqp_eps(False),
                              eps_rel=s.osqp_eps(False), polishing=s.qp_polish,
                              max_iter=s.osqp_max_iter(False), warm_starting=True)
        else:
            self.solver.update(q=q, l=lo, u=hi, Px=Px, Ax=Ax)
        r = self.solver.solve(raise_error=False)
        status = str(r.info.status)
        if status in ("solved", "solved inaccurate") and r.x is not None and \
                np.all(np.isfinite(r.x)):
            return np.asarray(r.x), int(r.info.iter), f"osqp {status}"
        return None, int(r.info.iter), f"osqp {status}"


#: The QP solvers of the RTI backends, one level of dispatch (``rti-<name>``).
RTI_QPS = {"osqp": _OsqpQP, "daqp": _DaqpQP}
RTI_BACKENDS = tuple(f"rti-{name}" for name in RTI_QPS)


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
        self._build()
        self._qp = RTI_QPS[name.split("-", 1)[1]](self)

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
        self._no_slacks = np.zeros(0, dtype=int)

    # -- the steps of one solve ------------------------------------------------------------
    def kept_rows(self, problem: StageProblem, x0: np.ndarray) -> _Rows:
        """The zone and person rows of ``problem`` that a reachable position could violate."""
        ocp, N = self.ocp, self.ocp.N
        parts = []
        if ocp.M:
            parts.append(np.asarray(problem.ZP, dtype=float).reshape(ocp.M, 3, N))
        if ocp.P:
            PP = self._no_people if problem.PP is None else problem.PP
            parts.append(np.asarray(PP, dtype=float).reshape(ocp.P, 3, N))
        if not parts:
            nrm, c = np.zeros((0, 2, N)), np.zeros((0, N))
            live = np.zeros((0, N), dtype=bool)
        else:
            C = np.concatenate(parts, axis=0) if len(parts) > 1 else parts[0]
            nrm, c = C[:, :2, :], C[:, 2, :]
            used = (nrm[:, 0, :] != 0.0) | (nrm[:, 1, :] != 0.0)
            slack0 = nrm[:, 0, :] * x0[0] + nrm[:, 1, :] * x0[1] - c           # (K, N)
            live = used & (slack0 <= self._reach)
        rk, rn = np.nonzero(live)                       # kept rows: slot, stage
        key = NS * rn + self._kind[rk] if self._ns else None
        return _Rows(rk, rn, nrm[rk, 0, rn], nrm[rk, 1, rn], c[rk, rn], key)

    def speed_rows(self, x0: np.ndarray) -> np.ndarray:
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

    def linearise(self, x0: np.ndarray, U: np.ndarray, REF, rows: _Rows) -> _Linearisation:
        """The Gauss-Newton QP data at ``U`` (module docstring)."""
        N = self.ocp.N
        m2 = 2 * N
        r, Jr, glin, Y, JY = self._lin(x0, U, REF, copy=False)
        r = r.reshape(-1)
        Y = Y.reshape(-1)
        Hu = Jr.T @ Jr
        Hu *= 2.0
        d = np.arange(self._n)
        Hu[d, d] += 1e-8
        qu = 2.0 * (Jr.T @ r) + glin.reshape(-1)
        rn = rows.rn
        g_r = rows.nx * Y[m2 + rn] + rows.ny * Y[3 * N + rn] - rows.c
        G_r = rows.nx[:, None] * JY[m2 + rn] + rows.ny[:, None] * JY[3 * N + rn]   # (R, n)
        return _Linearisation(Hu, qu, Y, JY, g_r, G_r)

    def needed_slack(self, X: np.ndarray, rows: _Rows) -> np.ndarray:
        """Slack the returned plan actually needs: the largest violation per stage and kind,
        shape ``(N, NS)``."""
        S = np.zeros((self.ocp.N, NS))
        if rows.size:
            rn = rows.rn
            viol = np.maximum(0.0, rows.c - rows.nx * X[1 + rn, 0] - rows.ny * X[1 + rn, 1])
            np.maximum.at(S, (rn, self._kind[rows.rk]), viol)
        return S

    def solve(self, problem: StageProblem) -> BackendSolution:
        """Run ``rti_iterations`` linearise-and-solve rounds; never raises."""
        N = self.ocp.N
        t0 = time.perf_counter()
        U = np.array(problem.U_guess, dtype=float).reshape(-1)
        x0 = np.asarray(problem.x0, dtype=float)
        rows = self.kept_rows(problem, x0)
        self._qp.start(rows, x0)
        its, msg = 0, ""
        for _ in range(self.ocp.settings.rti_iterations):
            lin = self.linearise(x0, U, problem.REF, rows)
            dz, it, msg = self._qp.solve(lin, rows, U)
            its += it
            if dz is None:
                return BackendSolution(np.asarray(problem.X_guess), U.reshape(N, NU),
                                       "infeasible" if "infeas" in msg else "numerical_error",
                                       False, time.perf_counter() - t0, its, msg)
            U = np.clip(U + dz[:self._n], self._lbu, self._ubu)
        X = self._rollout(x0, U)
        S = self.needed_slack(X, rows)
        elapsed = time.perf_counter() - t0
        return BackendSolution(X, U.reshape(N, NU), "solved", True, elapsed, its, msg, None, S)

    def _rollout(self, x0, U) -> np.ndarray:
        Xs = self._roll(x0, U.reshape(-1, NU).T)[0]
        return np.vstack([x0[None], Xs.T])
