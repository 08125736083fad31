"""MPC test cases captured from closed-loop simulation runs, and their measurement.

Capture (:func:`capture_mpc_cases`): corridor scenarios
(:func:`comet_opt.simulation.scenario.corridor`, constant-velocity groups) are run by the
simulation (:func:`comet_opt.simulation.simulator.run_trial`) with its ``mpc-comet`` planner:
each control period the CoMet deviation and the freezing zones (moved with their group's mean
velocity over the horizon, eq. 13) go to :class:`~comet_opt.solvers.mpc.MPCController`, and the
simulator integrates the command. Every ``every``-th step the
:class:`~comet_opt.solvers.mpc_ocp.StageProblem` handed to the backend is stored: the state
``x0``, the reference ``REF``, the selected zone half-spaces ``ZP`` for every stage, and the
warm start (the shifted previous solution ``X_guess``, ``U_guess``).

Measurement: every MPC backend is compiled once per profile with the capture's settings
(horizon, step, zones, formulation) and the profile's tolerances, then solves each stage
problem

* ``warm``: from the captured warm start;
* ``cold``: from rest (zero accelerations rolled out from ``x0``).

The reference is ipopt at ``tol = 1e-10`` from the warm start. Success: the backend reports
success and its first command ``(v_1, omega_1)`` is within the profile's ``control_tol`` of the
reference's (infinity norm, m/s and rad/s); the ``gap`` column holds the same distance over
the whole planned speed profile (stages 1..N). The primal residual is the largest violation of
the zone half-spaces, the speed bounds and the dynamics (re-integrated from the returned
controls) along the returned trajectory.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

__all__ = ["MPCCase", "capture_mpc_cases", "mpc_backend_names", "mpc_rows",
           "CAPTURE_SETTINGS"]

#: MPC settings shared by the capture and every measured backend (compile-time shape).
CAPTURE_SETTINGS: dict[str, Any] = {"N": 20, "dt": 0.1, "formulation": "halfspace",
                                    "max_zones": 10}


@dataclass(frozen=True)
class MPCCase:
    """One captured MPC stage problem (arrays as in ``StageProblem``)."""

    name: str
    family: str
    x0: np.ndarray
    REF: np.ndarray
    ZP: np.ndarray
    X_guess: np.ndarray
    U_guess: np.ndarray
    kind: str = field(default="mpc", init=False)

    def to_json(self) -> dict[str, Any]:
        return {"kind": "mpc", "name": self.name, "family": self.family,
                **{f.name: np.asarray(getattr(self, f.name)).tolist()
                   for f in fields(self) if f.name in ("x0", "REF", "ZP", "X_guess", "U_guess")}}

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> MPCCase:
        arr = {k: np.asarray(d[k], dtype=float) for k in ("x0", "REF", "ZP", "X_guess",
                                                          "U_guess")}
        for k, a in arr.items():
            if not np.all(np.isfinite(a)):
                raise ValueError(f"{k}: values must be finite")
        return cls(str(d["name"]), str(d.get("family", "")), **arr)

    def stage_problem(self, cold: bool = False, rollout=None):
        from comet_opt.solvers.mpc_ocp import StageProblem

        if not cold:
            return StageProblem(self.x0.copy(), self.REF, self.ZP, self.X_guess.copy(),
                                self.U_guess.copy())
        U = np.zeros_like(self.U_guess)
        X = np.vstack([self.x0[None], np.asarray(rollout(self.x0, U.T)).T])
        return StageProblem(self.x0.copy(), self.REF, self.ZP, X, U)


def mpc_backend_names() -> list[str]:
    """Every MPC backend available here (empty when the MPC module is missing)."""
    try:
        from comet_opt.solvers.mpc import available_backends
    except ImportError:
        return []
    return list(available_backends())


def _constrained_zones(ZP: np.ndarray) -> int:
    """Zone slots of ``ZP`` (rows ``n_x, n_y, c`` per slot) used at some stage."""
    ZP = np.asarray(ZP, float)
    return int(np.sum(np.any((ZP[0::3] != 0.0) | (ZP[1::3] != 0.0), axis=1)))


class _RecordingPlanner:
    """Wraps the simulation's ``mpc-comet`` planner and keeps every ``every``-th stage problem
    its controller hands to the backend (one ``step`` verb, as every planner)."""

    def __init__(self, inner, every: int, sink: list) -> None:
        self.inner, self.every, self.sink, self.k = inner, every, sink, 0

    def step(self, observation):
        cmd = self.inner.step(observation)
        self.k += 1
        lp = self.inner.controller.last_problem
        if self.k % self.every == 0 and lp is not None and _constrained_zones(lp.ZP) > 0:
            self.sink.append((self.k, lp))
        return cmd


def capture_mpc_cases(n_cases: int, seed: int = 0, peds: int = 20, every: int = 5,
                      robot: str = "turtlebot4", horizon: int = 20, dt: float = 0.1,
                      max_trials: int = 40) -> tuple[list[MPCCase], int, dict[str, Any]]:
    """Run corridor trials of the simulation closed loop and keep stage problems.

    The simulation (:func:`comet_opt.simulation.simulator.run_trial`) drives its ``mpc-comet``
    planner (:class:`comet_opt.planners.mpc_comet.MPCComet`, horizon ``horizon``, step
    ``dt``) through corridor scenarios with ``peds`` pedestrians; every ``every``-th stage
    problem that constrains a zone is kept when the converged reference (ipopt,
    ``tol = 1e-10``) solves it. Returns the cases, the number dropped for want of a reference,
    and the metadata needed to rebuild the same OCP (robot profile and MPC settings).
    """
    from dataclasses import asdict

    from comet_opt.models.profiles import get_profile as robot_profile
    from comet_opt.planners.base import PlannerContext
    from comet_opt.planners.registry import make_planner
    from comet_opt.simulation.scenario import corridor
    from comet_opt.simulation.simulator import SimConfig, run_trial
    from comet_opt.solvers.mpc import make_backend

    limits = robot_profile(robot)
    cfg = SimConfig(dt=dt)
    cases: list[MPCCase] = []
    dropped = 0
    meta: dict[str, Any] = {}
    reference = None
    for trial in range(max_trials):
        if len(cases) >= n_cases:
            break
        ctx = PlannerContext(limits, dt, seed=seed + trial, options={"horizon": horizon})
        inner = make_planner("mpc-comet", ctx)
        sink: list = []
        run_trial(corridor(peds, seed + trial), _RecordingPlanner(inner, every, sink), limits,
                  cfg, "mpc-comet")
        ctrl = inner.controller
        if reference is None:
            st = ctrl.settings
            meta = {"robot_profile": asdict(ctrl.profile), "planner": "mpc-comet",
                    "planner_backend": st.backend,
                    "mpc_settings": {"N": st.N, "dt": st.dt, "formulation": st.formulation,
                                     "max_zones": st.max_zones}}
            reference = make_backend("ipopt", ctrl.profile, _settings(
                meta["mpc_settings"], backend="ipopt", tol=1e-10, max_iter=3000))
        for k, lp in sink:
            if len(cases) >= n_cases:
                break
            if not reference.solve(lp).success:          # no converged reference: no case
                dropped += 1
                continue
            cases.append(MPCCase(f"corridor{peds}-s{seed + trial}-t{k:04d}", "corridor",
                                 np.asarray(lp.x0, float), np.asarray(lp.REF, float),
                                 np.asarray(lp.ZP, float), np.asarray(lp.X_guess, float),
                                 np.asarray(lp.U_guess, float)))
    return cases, dropped, meta


def _settings(shape: dict[str, Any], **kw):
    from comet_opt.solvers.mpc import MPCSettings

    return MPCSettings(**shape, **kw)


def _robot_profile(meta: dict[str, Any]):
    from comet_opt.models.profiles import RobotProfile
    from comet_opt.models.profiles import get_profile as robot_profile

    if "robot_profile" in meta:
        return RobotProfile(**meta["robot_profile"])
    return robot_profile(meta.get("robot", "turtlebot4"))


def mpc_settings(profile_name: str, backend: str, meta: dict[str, Any]):
    """``MPCSettings`` of a backend under a benchmark profile (capture shape + tolerances)."""
    from comet_opt.bench.tolerances import get_profile, settings_for
    from comet_opt.solvers.mpc import MPCSettings

    shape = dict(meta.get("mpc_settings", CAPTURE_SETTINGS))
    tol = settings_for(get_profile(profile_name), "mpc:" + backend)
    return MPCSettings(backend=backend, time_budget=10.0, **shape, **tol), tol


def _residual(case: MPCCase, sol, ocp, rollout) -> float:
    X = np.asarray(sol.X, float)
    U = np.asarray(sol.U, float)
    if not (np.all(np.isfinite(X)) and np.all(np.isfinite(U))):
        return math.inf
    viol = 0.0
    Xr = np.asarray(rollout(case.x0, U.T)).T                       # (N, NX)
    viol = max(viol, float(np.max(np.abs(Xr[:, :5] - X[1:, :5]))))  # dynamics
    M = case.ZP.shape[0] // 3
    for j in range(M):
        n, c0 = case.ZP[3 * j:3 * j + 2], case.ZP[3 * j + 2]      # (2, N), (N,)
        g = np.einsum("in,ni->n", n, X[1:, :2]) - c0
        viol = max(viol, float(np.max(-g)))
    lo, hi = ocp.v_bounds
    viol = max(viol, float(np.max(X[1:, 3] - hi)), float(np.max(lo - X[1:, 3])),
               float(np.max(np.abs(X[1:, 4]) - ocp.profile.max_omega)))
    return max(viol, 0.0)


def mpc_rows(chunk, progress: Callable[[int], None] | None = None
             ) -> Iterator[dict[str, Any]]:
    """Measure one MPC chunk (``chunk.solver`` is ``mpc:<backend>``)."""
    from comet_opt.bench.tolerances import family_of, get_profile
    from comet_opt.solvers.mpc import make_backend
    from comet_opt.solvers.mpc_ocp import OCP, rollout_function

    backend = chunk.solver.split(":", 1)[1]
    meta = chunk.meta
    prof = _robot_profile(meta)
    settings, tol = mpc_settings(chunk.profile, backend, meta)
    bench_profile = get_profile(chunk.profile)
    ocp = OCP(prof, settings)
    rollout = rollout_function(ocp)
    ref_settings, _ = mpc_settings("default", "ipopt", meta)
    from dataclasses import replace

    ref_backend = make_backend("ipopt", prof, replace(ref_settings, tol=1e-10, max_iter=3000))
    solver = make_backend(backend, prof, settings)
    cases = [MPCCase.from_json(c) for c in chunk.cases]
    if cases:
        solver.solve(cases[0].stage_problem())                      # warm up
    for case in cases:
        ref = ref_backend.solve(case.stage_problem())
        for run in chunk.runs:
            if (case.name, run) in chunk.skip:
                continue
            best, sol = math.inf, None
            for rep in range(max(1, chunk.repeats)):
                prob = case.stage_problem(cold=run == "cold", rollout=rollout)
                t0 = time.perf_counter()
                s = solver.solve(prob)
                dt = time.perf_counter() - t0
                if rep == 0:
                    sol = s
                best = min(best, dt)
            row = {"testset": chunk.testset, "kind": "mpc", "case": case.name,
                   "family": case.family, "constraint": settings.formulation,
                   "n_zones": _constrained_zones(case.ZP),
                   "solver": chunk.solver, "solver_family": family_of(chunk.solver),
                   "profile": chunk.profile, "run": run, "warm_start_used": run == "warm",
                   "settings": tol, "status": sol.status, "time_s": best,
                   "solver_time_s": sol.solve_time, "iterations": sol.iterations,
                   "ref_mode": ref.status}
            if not ref.success:
                row.update(success=False, reason=f"reference failed ({ref.status})")
            else:
                X, Xref = np.asarray(sol.X, float), np.asarray(ref.X, float)
                u, u_ref = X[1, 3:5], Xref[1, 3:5]
                err = float(np.max(np.abs(u - u_ref))) if np.all(np.isfinite(u)) else math.inf
                # the whole planned (v, omega) profile against the reference
                row["gap"] = float(np.max(np.abs(X[1:, 3:5] - Xref[1:, 3:5]))) \
                    if np.all(np.isfinite(X)) else math.inf
                ok = bool(sol.success and err <= bench_profile.control_tol)
                reason = "" if ok else (f"status {sol.status}" if not sol.success
                                        else f"first control off by {err:.3g}")
                row.update(success=ok, reason=reason, control_error=err,
                           residual=_residual(case, sol, ocp, rollout))
            if progress is not None:
                progress(1)
            yield row
