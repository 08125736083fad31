"""NLP backends of the MPC: casadi ``Opti`` compiled once with ``to_function`` (issue 4).

``ipopt``, ``fatrop`` (``structure_detection: "auto"``) and ``sqpmethod`` with ``qrqp`` or
``osqp`` solve the problem of :mod:`comet_opt.solvers.mpc_ocp` from the warm start. Variables
are created stage by stage (``X_0, U_0, X_1, U_1, ...``; the slacks and, in the dual form, the
hyperplanes of stage ``k`` are created beside ``U_k`` and those of stage ``N`` beside
``U_{N-1}``, with the stage-``N`` zone and person constraints then written on
``F(X_{N-1}, U_{N-1})``) and every constraint touches one stage only,
so fatrop detects the structure (NOTES.md: an ``u[k] - u[k-1]`` term would break it; the
previous control lives in the state instead). Backends never raise on solver failure: the
status says what happened (``error_on_fail: False``).
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from .mpc_ocp import NREF, NS, NU, NX, OCP, BackendSolution, StageProblem, inactive_person_rows

__all__ = ["NLPBackend", "NLP_BACKENDS"]

NLP_BACKENDS = ("ipopt", "fatrop", "sqpmethod-qrqp", "sqpmethod-osqp")


def _solver_options(name: str, ocp: OCP) -> tuple[str, dict]:
    s = ocp.settings
    common = {"expand": True, "print_time": False, "error_on_fail": False}
    if name == "ipopt":
        return "ipopt", {**common, "ipopt": {
            "print_level": 0, "sb": "yes", "tol": s.tol, "max_iter": s.max_iter,
            "max_wall_time": max(s.budget, 1e-3) * 4.0, "acceptable_tol": max(1e-4, s.tol)}}
    if name == "fatrop":
        return "fatrop", {**common, "structure_detection": "auto", "debug": False,
                          "fatrop": {"print_level": 0, "tol": s.tol, "max_iter": s.max_iter}}
    if name.startswith("sqpmethod-"):
        qp = name.split("-", 1)[1]
        if qp == "qrqp":
            qp_opts = {"print_iter": False, "print_header": False, "print_info": False,
                       "error_on_fail": False}
        else:
            qp_opts = {"error_on_fail": False, "warm_start_primal": True,
                       "osqp": {"verbose": False, "eps_abs": s.osqp_eps(True),
                                "eps_rel": s.osqp_eps(True), "polish": s.qp_polish,
                                "max_iter": s.osqp_max_iter(True)}}
        sqp_iter = s.sqp_osqp_max_iter if qp == "osqp" else s.sqp_max_iter
        return "sqpmethod", {**common, "qpsol": qp, "qpsol_options": qp_opts,
                             "convexify_strategy": "eigen-clip",
                             "max_iter": min(s.max_iter, sqp_iter),
                             "tol_pr": s.tol, "tol_du": s.tol, "print_header": False,
                             "print_iteration": False, "print_status": False}
    raise ValueError(f"backend: {name!r} is not an NLP backend ({', '.join(NLP_BACKENDS)})")


def _status(name: str, stats: dict) -> tuple[str, bool]:
    if stats.get("success", False):
        return "optimal", True
    rs = str(stats.get("return_status", "")).lower()
    if "iter" in rs:
        return "iteration_limit", False
    if "time" in rs:
        return "time_limit", False
    if "infeas" in rs:
        return "infeasible", False
    if name == "fatrop" and rs:
        # fatrop reports an integer code; 1 = maximum iterations in its convention.
        return ("iteration_limit" if rs == "1" else "numerical_error"), False
    return "numerical_error", False


class NLPBackend:
    """One compiled NLP backend for a fixed :class:`OCP` (call :meth:`solve`)."""

    def __init__(self, ocp: OCP, name: str) -> None:
        self.ocp = ocp
        self.name = name
        plugin, opts = _solver_options(name, ocp)
        self._function = self._build(plugin, opts)

    def _build(self, plugin: str, opts: dict) -> ca.Function:
        ocp, s, N, M, P = self.ocp, self.ocp.settings, self.ocp.N, self.ocp.M, self.ocp.P
        w = s.weights
        self._w = np.array([max(w.zone_slack, 1.0), max(w.person_slack, 1.0)])
        dual = s.formulation == "dual"
        soft = ocp.soft
        # Stage-N constraints go on F(X_{N-1}, U_{N-1}) when stage N has its own variables.
        late = dual or soft
        nv = s.max_vertices
        opti = ca.Opti()
        x0 = opti.parameter(NX)
        REF = opti.parameter(NREF, N)
        ZP = opti.parameter(max(ocp.zone_rows, 1), N)
        PP = opti.parameter(max(ocp.person_rows, 1), N)
        X, U, H, S = [opti.variable(NX)], [], {}, {}
        for k in range(N):
            U.append(opti.variable(NU))
            if dual and k >= 1:
                H[k] = opti.variable(3 * M)
            if soft and k >= 1:
                S[k] = opti.variable(NS)
            if dual and k == N - 1:
                H[N] = opti.variable(3 * M)
            if soft and k == N - 1:
                S[N] = opti.variable(NS)
            X.append(opti.variable(NX))
        v_lo, v_hi = ocp.v_bounds
        prof = ocp.profile
        J = 0
        for k in range(N + 1):
            if k == 0:
                opti.subject_to(X[0] == x0)
            if k < N:
                opti.subject_to(X[k + 1] == ocp.step(X[k], U[k]))
            if k >= 1:
                opti.subject_to(opti.bounded(v_lo, X[k][3], v_hi))
                opti.subject_to(opti.bounded(-prof.max_omega, X[k][4], prof.max_omega))
                res, lin = ocp.state_terms(X[k], REF[:, k - 1])
                J += ca.sumsqr(res) + lin
                if k == N:
                    J += ca.sumsqr(ocp.terminal_terms(X[k], REF[:, k - 1]))
            stages = []
            if 1 <= k < N or (k == N and not late):
                stages.append((k, X[k][:2]))
            if late and k == N - 1:
                stages.append((N, ocp.step(X[N - 1], U[N - 1])[:2]))
            for kk, p in stages:
                # The slack variables are the penalties sigma = w s (cost units): the bound
                # sigma >= 0 then has a multiplier of order 1, not w (osqp, docs/mpc.md).
                sz, sp = (S[kk][0] / self._w[0], S[kk][1] / self._w[1]) if soft else (0, 0)
                if soft:
                    opti.subject_to(S[kk] >= 0)
                    J += ocp.slack_cost(ca.vertcat(sz, sp))
                if P > 0:
                    opti.subject_to(ocp.person_g(p, PP[:, kk - 1]) + sp >= 0)
                if not dual and M > 0:
                    opti.subject_to(ocp.halfspace_g(p, ZP[:, kk - 1]) + sz >= 0)
                for j in range(M if dual else 0):
                    a, b = H[kk][3 * j:3 * j + 2], H[kk][3 * j + 2]
                    opti.subject_to(ca.dot(a, p) - b + sz >= s.zone_margin)
                    verts = ca.reshape(ZP[2 * nv * j:2 * nv * (j + 1), kk - 1], 2, nv)
                    opti.subject_to(ca.mtimes(a.T, verts).T - b <= 0)
                    opti.subject_to(ca.sumsqr(a) <= 1)
            if k < N:
                opti.subject_to(opti.bounded(-prof.max_accel, U[k][0], prof.max_accel))
                opti.subject_to(opti.bounded(-prof.max_alpha, U[k][1], prof.max_alpha))
                J += ca.sumsqr(ocp.control_terms(X[k], U[k]))
        opti.minimize(J)
        opti.solver(plugin, opts)
        Xs, Us = ca.horzcat(*X), ca.horzcat(*U)
        ins, outs = [x0, REF, ZP, PP, Xs, Us], [Xs, Us]
        if dual:
            Hs = ca.horzcat(*[H[k] for k in range(1, N + 1)])
            ins.append(Hs)
            outs.append(Hs)
        if soft:
            Ss = ca.horzcat(*[S[k] for k in range(1, N + 1)])
            ins.append(Ss)
            outs.append(Ss)
        # Constraint residual of a returned point, for statuses that are not a clean success.
        # (Opti.to_function would solve the NLP again from that point: a plain function of
        # the decision vector and the parameters instead; the variables and parameters are
        # slices of opti.x / opti.p, so constant selection matrices map the stage arrays in.)
        viol = ca.fmax(ca.fmax(opti.g - opti.ubg, opti.lbg - opti.g), 0)
        self._residual_fn = ca.Function("res_" + self.name.replace("-", "_"),
                                        [opti.x, opti.p], [viol])
        x_parts = ca.vertcat(*[ca.vec(o) for o in ins[4:]])
        p_parts = ca.vertcat(*[ca.vec(o) for o in ins[:4]])
        self._sel_x = np.asarray(ca.evalf(ca.jacobian(x_parts, opti.x)))
        self._sel_p = np.asarray(ca.evalf(ca.jacobian(p_parts, opti.p)))
        return opti.to_function("mpc_" + self.name.replace("-", "_"), ins, outs)

    def _residual(self, *args) -> np.ndarray:
        """Constraint violations at the point ``args`` (the solver function's inputs)."""
        vec = [np.asarray(a, dtype=float).reshape(-1, order="F") for a in args]
        pv = self._sel_p.T @ np.concatenate(vec[:4])
        xv = self._sel_x.T @ np.concatenate(vec[4:])
        return np.asarray(self._residual_fn(xv, pv))

    def _args(self, problem: StageProblem) -> list:
        ocp = self.ocp
        ZP = problem.ZP if ocp.zone_rows else np.zeros((1, ocp.N))
        if ocp.P == 0:
            PP = np.zeros((1, ocp.N))
        elif problem.PP is None:
            PP = inactive_person_rows(ocp, problem.x0)
        else:
            PP = problem.PP
        args = [problem.x0, problem.REF, ZP, PP, np.asarray(problem.X_guess).T,
                np.asarray(problem.U_guess).T]
        if ocp.settings.formulation == "dual":
            args.append(np.asarray(problem.H_guess).T)
        if ocp.soft:
            S0 = np.zeros((ocp.N, NS)) if problem.S_guess is None else problem.S_guess
            args.append((np.asarray(S0, dtype=float) * self._w).T)
        return args

    def solve(self, problem: StageProblem) -> BackendSolution:
        """Solve one :class:`StageProblem`; never raises on solver failure."""
        args = self._args(problem)
        t0 = time.perf_counter()
        try:
            out = self._function(*args)
        except RuntimeError as exc:  # casadi raises RuntimeError on evaluation errors
            return BackendSolution(np.asarray(problem.X_guess), np.asarray(problem.U_guess),
                                   "error", False, time.perf_counter() - t0, None, str(exc))
        elapsed = time.perf_counter() - t0
        stats = self._function.stats()
        status, ok = _status(self.name, stats)
        X = np.asarray(out[0]).T
        U = np.asarray(out[1]).T
        dual = self.ocp.settings.formulation == "dual"
        Hs = np.asarray(out[2]).T if dual else None
        Ss = np.asarray(out[-1]).T / self._w if self.ocp.soft else np.zeros((self.ocp.N, NS))
        finite = bool(np.all(np.isfinite(X)) and np.all(np.isfinite(U)))
        rs = str(stats.get("return_status", "")).lower()
        inexact_stop = self.name == "sqpmethod-osqp" and status == "iteration_limit" and \
            self.ocp.settings.sqp_accept_feasible
        if not ok and finite and ("too_small" in rs or inexact_stop):
            # sqpmethod stops when the step is below min_step_size, and with osqp's inexact
            # multipliers it rarely passes its dual test (docs/mpc.md): accept the point as
            # "feasible" (not "optimal") when it satisfies every constraint to 1e-6.
            res_args = args[:4] + [X.T, U.T] + ([Hs.T] if dual else []) + \
                ([(Ss * self._w).T] if self.ocp.soft else [])
            try:
                viol = float(np.max(np.asarray(self._residual(*res_args)), initial=0.0))
            except RuntimeError:     # a non-finite residual: not accepted
                viol = np.inf
            if not np.isfinite(viol):
                viol = np.inf
            tol = max(1e-6, 10.0 * self.ocp.settings.osqp_eps(True)) if inexact_stop else 1e-6
            if viol <= tol:
                status, ok = "feasible", True
        if ok and not finite:
            status, ok = "numerical_error", False
        return BackendSolution(X, U, status, ok, elapsed, stats.get("iter_count"),
                               str(stats.get("return_status", "")), Hs, Ss)
