"""The optimal control problem behind the unicycle MPC, shared by every backend (issue 4).

Stage ``k = 0 .. N`` of the horizon has the augmented state
``X_k = (x, y, theta, v, omega, a_prev, alpha_prev)`` (the model state of
:class:`comet_opt.models.Unicycle` plus the control applied in the previous interval) and, for
``k < N``, the control ``U_k = (a, alpha)``. Carrying the previous control in the state keeps
every term stage-local, as fatrop's structure detection needs (NOTES.md, "Optimisation"):

    X_{k+1} = (F(X_k[:5], U_k), U_k)

Cost (all terms least squares except the progress reward, so RTI can use Gauss-Newton)::

    J = sum_{k=1..N} [ w_p |p_k - r_k|^2                       (track the reference path)
                     + w_h |(|e_k| cos th_k, |e_k| sin th_k) - e_k|^2   (heading along it)
                     + w_v (v_k - vref_k)^2 + w_om omega_k^2
                     + w_rev min(v_k, 0)^2                       (reverse only when needed)
                     - w_prog e_k . p_k ]                        (reward progress along e_k)
      + w_T |p_N - r_N|^2
      + sum_{k=0..N-1} [ w_a a_k^2 + w_al alpha_k^2
                       + w_j ((a_k - a_{k-1}) / dt)^2 + w_ja ((alpha_k - alpha_{k-1}) / dt)^2 ]
      + sum_{k=1..N} [ w_sz s_z,k + w_sp s_p,k + w_sq (s_z,k^2 + s_p,k^2) ]   (soft constraints)

where ``r_k`` is the reference point at stage ``k``, ``e_k`` the unit tangent of the reference
path there scaled by a taper that vanishes at the goal, and ``vref_k`` the reference speed
(see :func:`comet_opt.solvers.mpc.reference_path`). Constraints, stage-wise:
``v_min <= v_k <= max_v`` (``v_min = -max_reverse`` of the profile by default),
``|omega_k| <= max_omega`` (``k >= 1``), ``|a_k| <= max_accel``, ``|alpha_k| <= max_alpha``, the
zone constraints of the chosen formulation and the person constraints:

* ``halfspace`` (convex): for zone ``j`` at stage ``k`` one separating half-space
  ``n_jk . p_k >= c_jk`` chosen from the warm start (``comet_opt.solvers.mpc.select_halfspaces``);
* ``dual`` (exact, non-convex): hyperplane variables ``(a_jk, b_jk)`` per zone and stage with
  ``a_jk . p_k - b_jk >= margin``, ``a_jk . w - b_jk <= 0`` for every vertex ``w`` of the zone,
  ``|a_jk|^2 <= 1``: the point keeps distance ``>= margin`` from the zone iff such a hyperplane
  exists (separating-hyperplane theorem), with no choice made in advance.

Person constraints (every predicted person ``i`` at stage ``k``, centre ``q_ik``, constant
velocity): the robot keeps ``|p_k - q_ik| >= R_i = robot radius + person radius + margin``,

* ``halfspace`` (QP/RTI): the tangent half-space of that disc facing the warm-start position,
  ``n_ik . p_k >= n_ik . q_ik + R_i`` with ``n_ik`` the unit vector from ``q_ik`` to the guess
  (a subset of the disc's outside, so conservative);
* ``exact`` (NLP backends): ``sqrt(|p_k - q_ik|^2 + 1e-12) - R_i >= 0`` (non-convex).

Soft constraints (``soft_constraints=True``, the default): every zone row of stage ``k`` is
relaxed by one slack ``s_z,k >= 0`` and every person row by ``s_p,k >= 0`` (metres), charged
in the cost with the exact L1 penalty ``w_sz s_z,k`` / ``w_sp s_p,k`` (plus a quadratic
``w_sq s^2`` that keeps the QP strictly convex). An L1 penalty is exact: when the hard problem
is feasible and the weight exceeds the constraint's multiplier, the soft problem has the same
solution with zero slack; when it is not (a zone or a person walking into the robot), the
problem stays feasible and the slack measures by how much the constraint could not be met.
The person weight is three times the zone weight: contact is worse than entering a zone.
Weights (100, 300, 100) rather than 1e3-1e4: with those, qrqp failed and osqp hit its
iteration limit on 8 % of the steps of a crossing scene (badly scaled KKT systems), while the
tracking multipliers here are O(1-10), far below 100.

Parameters are packed per stage: ``REF`` (6 x N, columns ``k = 1..N``:
``r_x, r_y, e_x, e_y, |e|, vref``), ``ZP`` (rows x N; halfspace: ``n_x, n_y, c`` per zone;
dual: the zone's vertices ``w_x, w_y`` padded to ``max_vertices``) and ``PP`` (3 rows per person
slot; halfspace: ``n_x, n_y, c``; exact: ``q_x, q_y, R``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import casadi as ca
import numpy as np

from comet_opt.models.profiles import RobotProfile
from comet_opt.models.unicycle import Unicycle

__all__ = ["MPCWeights", "MPCSettings", "NX", "NU", "NREF", "NS", "FORMULATIONS",
           "PERSON_FORMS", "OCP", "StageProblem", "BackendSolution", "rollout_function",
           "BufferedFunction", "inactive_person_rows"]

NX = 7
NU = 2
NREF = 6
NS = 2          # slacks per stage: zones, people
FORMULATIONS = ("halfspace", "dual")
PERSON_FORMS = ("auto", "halfspace", "exact")
#: An unused exact person slot sits this far (m) from the robot with radius 0.
_FAR = 1.0e3


def _check_number(obj, name: str, *, positive: bool = False, minimum: float | None = None):
    val = getattr(obj, name)
    if isinstance(val, bool) or not isinstance(val, (int, float)) or not math.isfinite(val):
        raise ValueError(f"{name}: must be a finite number, got {val!r}")
    if positive and val <= 0:
        raise ValueError(f"{name}: must be > 0, got {val!r}")
    if minimum is not None and val < minimum:
        raise ValueError(f"{name}: must be >= {minimum}, got {val!r}")
    object.__setattr__(obj, name, float(val))


@dataclass(frozen=True)
class MPCWeights:
    """Cost weights of the MPC (module docstring; SI units, all >= 0).

    ``reverse`` penalises ``min(v, 0)^2`` so the robot reverses only when a constraint needs
    it; ``zone_slack`` / ``person_slack`` are the L1 exact-penalty weights per metre of
    violation and stage, ``slack_quadratic`` the small quadratic slack weight.
    """

    position: float = 1.0
    terminal: float = 5.0
    heading: float = 0.3
    speed: float = 0.5
    omega: float = 0.05
    progress: float = 0.2
    accel: float = 0.2
    alpha: float = 0.05
    jerk: float = 0.01
    jerk_angular: float = 0.005
    reverse: float = 5.0
    zone_slack: float = 100.0
    person_slack: float = 300.0
    slack_quadratic: float = 100.0

    def __post_init__(self) -> None:
        for f in fields(self):
            _check_number(self, f.name, minimum=0.0)
        if self.accel <= 0 or self.alpha <= 0:
            raise ValueError("accel/alpha weights: must be > 0 (they keep the QP strictly "
                             "convex)")


@dataclass(frozen=True)
class MPCSettings:
    """Settings of :class:`comet_opt.solvers.mpc.MPCController`, validated once.

    Attributes
    ----------
    N : int
        Horizon length (stages), default 20.
    dt : float
        Stage step (s), default 0.1: the horizon covers ``N dt = 2 s``.
    backend : str
        One of :func:`comet_opt.solvers.mpc.available_backends` (``sqpmethod`` means
        ``sqpmethod-qrqp``).
    formulation : {"halfspace", "dual"}
        Zone constraints (module docstring). RTI backends support ``halfspace`` only.
    weights : MPCWeights
    time_budget : float or None
        Largest accepted backend solve time per step (s); a slower solve is discarded and the
        safe braking command is sent instead. ``None``: ``dt``.
    tol : float
        NLP tolerance (ipopt ``tol``, fatrop ``tol``, sqpmethod ``tol_pr``/``tol_du``).
    max_iter : int
        NLP iteration limit of ipopt and fatrop.
    sqp_max_iter : int
        SQP iteration limit of sqpmethod (each iteration solves one QP; warm-started MPC steps
        need 1-5; a cap keeps a bad step from running for seconds with osqp).
    sqp_osqp_max_iter : int
        SQP iteration limit of ``sqpmethod-osqp`` (default 3: a real-time SQP; osqp's inexact
        multipliers keep sqpmethod's dual test from passing for many iterations while the
        primal iterate no longer moves; docs/mpc.md).
    sqp_accept_feasible : bool
        ``sqpmethod-osqp`` only: an SQP stopped by its iteration limit at a point that
        satisfies every constraint to ``max(1e-6, 10 eps)`` (osqp's ``eps``) is accepted with
        status ``feasible`` (not ``optimal``).
    qp_max_iter : int or None
        osqp iteration limit per QP; ``None``: 10000 for ``rti-osqp`` (one QP per step),
        1000 for ``sqpmethod-osqp`` (up to ``sqp_osqp_max_iter`` QPs per step).
    qp_eps : float or None
        osqp ``eps_abs = eps_rel``; ``None``: 1e-5 for ``rti-osqp``, 1e-4 for
        ``sqpmethod-osqp`` (whose 3 SQP steps each refine the iterate; at 1e-5 its QPs ran to
        the iteration limit and a quarter of the steps overran the 100 ms budget).
    qp_polish : bool
        osqp solution polishing.
    rti_iterations : int
        QPs per step for RTI backends (1 = real-time iteration; more = Gauss-Newton SQP).
    max_zones : int
        Zones constrained per stage (the nearest forbidden ones); fixed at compile time.
    max_vertices : int
        Vertices per zone in the ``dual`` form; larger zones are replaced by a containing
        ``max_vertices``-gon (conservative).
    zone_margin : float
        Required clearance from every forbidden zone (m) in both formulations; zones are
        already inflated by robot and person radius (SPEC §5).
    max_people : int
        Person slots per stage (the nearest people); fixed at compile time; 0 disables the
        person constraints.
    person_radius : float
        Body radius of a person (m) when the observation gives none (SPEC §5: 0.3).
    person_margin : float
        Clearance kept beyond robot radius + person radius (m).
    person_constraint : {"auto", "halfspace", "exact"}
        Person constraint form (module docstring); ``auto``: ``exact`` for the NLP backends,
        ``halfspace`` for the RTI backends.
    soft_constraints : bool
        Relax zone and person rows with L1-penalised slacks (module docstring); ``False``:
        hard constraints (an infeasible QP then ends in the braking fallback).
    slack_tolerance : float
        A solution whose slack exceeds this (m) is reported as ``relaxed``: a zone or person
        constraint could not be met.
    kick_speed : float
        RTI only: when the warm start stands still and the reference moves, linearise around
        a warm start that accelerates to this speed (m/s; 0 disables;
        :meth:`comet_opt.solvers.mpc.MPCController._standstill_kick`).
    v_min : float or None
        Smallest speed (m/s); ``None`` (default): ``-profile.max_reverse`` (a small reverse
        speed when the profile allows it); 0 forbids reversing.
    preferred_speed : float or None
        Cruise speed of the reference (m/s); ``None``: the profile's ``max_v``.
    goal_tolerance : float
        Within this distance of the goal (free mode) the reference brings the robot to rest (m).
    deviation_length : float
        Smallest length of the reference leg along the CoMet deviated direction (m).
    integrator : {"rk4", "exact"}
        Discretisation of the model inside the MPC.
    """

    N: int = 20
    dt: float = 0.1
    backend: str = "fatrop"
    formulation: str = "halfspace"
    weights: MPCWeights = field(default_factory=MPCWeights)
    time_budget: float | None = None
    tol: float = 1e-6
    max_iter: int = 100
    sqp_max_iter: int = 25
    sqp_osqp_max_iter: int = 3
    sqp_accept_feasible: bool = True
    qp_max_iter: int | None = None
    qp_eps: float | None = None
    qp_polish: bool = True
    rti_iterations: int = 1
    max_zones: int = 10
    max_vertices: int = 16
    zone_margin: float = 0.02
    max_people: int = 10
    person_radius: float = 0.3
    person_margin: float = 0.05
    person_constraint: str = "auto"
    soft_constraints: bool = True
    slack_tolerance: float = 1e-3
    kick_speed: float = 0.1
    v_min: float | None = None
    preferred_speed: float | None = None
    goal_tolerance: float = 0.1
    deviation_length: float = 1.0
    integrator: str = "rk4"

    def __post_init__(self) -> None:
        for name, lo in (("N", 1), ("max_iter", 1), ("sqp_max_iter", 1), ("rti_iterations", 1),
                         ("sqp_osqp_max_iter", 1),
                         ("max_zones", 0), ("max_vertices", 3), ("max_people", 0)):
            val = getattr(self, name)
            if isinstance(val, bool) or int(val) != val or val < lo:
                raise ValueError(f"{name}: must be an integer >= {lo}, got {val!r}")
            object.__setattr__(self, name, int(val))
        for name in ("dt", "tol", "deviation_length"):
            _check_number(self, name, positive=True)
        if self.qp_eps is not None:
            _check_number(self, "qp_eps", positive=True)
        for name in ("zone_margin", "goal_tolerance", "person_margin", "kick_speed"):
            _check_number(self, name, minimum=0.0)
        for name in ("person_radius", "slack_tolerance"):
            _check_number(self, name, positive=True)
        if self.person_constraint not in PERSON_FORMS:
            raise ValueError(f"person_constraint: must be one of {PERSON_FORMS}, "
                             f"got {self.person_constraint!r}")
        if not isinstance(self.sqp_accept_feasible, bool):
            raise ValueError("sqp_accept_feasible: must be True or False")
        if not isinstance(self.soft_constraints, bool):
            raise ValueError("soft_constraints: must be True or False")
        if self.qp_max_iter is not None:
            q = self.qp_max_iter
            if isinstance(q, bool) or int(q) != q or q < 1:
                raise ValueError(f"qp_max_iter: must be an integer >= 1 or None, got {q!r}")
            object.__setattr__(self, "qp_max_iter", int(q))
        for name in ("time_budget", "preferred_speed", "v_min"):
            if getattr(self, name) is not None:
                _check_number(self, name, positive=name != "v_min")
        if not isinstance(self.weights, MPCWeights):
            raise ValueError("weights: must be an MPCWeights")
        if self.formulation not in FORMULATIONS:
            raise ValueError(f"formulation: must be one of {FORMULATIONS}, "
                             f"got {self.formulation!r}")
        if self.integrator not in ("rk4", "exact"):
            raise ValueError(f"integrator: must be 'rk4' or 'exact', got {self.integrator!r}")
        if not isinstance(self.backend, str):
            raise ValueError("backend: must be a backend name")

    def osqp_eps(self, sqp: bool) -> float:
        """The osqp ``eps`` of ``sqpmethod-osqp`` (``sqp``) or ``rti-osqp``."""
        return self.qp_eps if self.qp_eps is not None else (1e-4 if sqp else 1e-5)

    def osqp_max_iter(self, sqp: bool) -> int:
        """The osqp iteration limit of ``sqpmethod-osqp`` (``sqp``) or ``rti-osqp``."""
        return self.qp_max_iter if self.qp_max_iter is not None else (1000 if sqp else 10000)

    @property
    def budget(self) -> float:
        """The effective time budget (s)."""
        return self.dt if self.time_budget is None else self.time_budget


@dataclass(frozen=True)
class OCP:
    """The symbolic building blocks of the problem for one profile and settings.

    ``person_form`` is the resolved person constraint form (``halfspace`` or ``exact``;
    :func:`comet_opt.solvers.mpc.make_backend` resolves ``auto`` by backend).
    """

    profile: RobotProfile
    settings: MPCSettings
    person_form: str = "halfspace"

    def __post_init__(self) -> None:
        if self.person_form not in ("halfspace", "exact"):
            raise ValueError(f"person_constraint: resolved form must be 'halfspace' or "
                             f"'exact', got {self.person_form!r}")

    @property
    def N(self) -> int:
        return self.settings.N

    @property
    def M(self) -> int:
        return self.settings.max_zones

    @property
    def P(self) -> int:
        return self.settings.max_people

    @property
    def soft(self) -> bool:
        return self.settings.soft_constraints

    @property
    def person_rows(self) -> int:
        """Rows of ``PP`` per stage (3 per person slot)."""
        return 3 * self.P

    @property
    def zone_rows(self) -> int:
        """Rows of ``ZP`` per stage."""
        if self.settings.formulation == "halfspace":
            return 3 * self.M
        return 2 * self.settings.max_vertices * self.M

    @property
    def model(self) -> Unicycle:
        return Unicycle(self.settings.dt, self.settings.integrator)

    @property
    def v_bounds(self) -> tuple[float, float]:
        """``(v_min, max_v)``: ``v_min = -max_reverse`` unless the settings fix it."""
        lo = -self.profile.max_reverse if self.settings.v_min is None else \
            max(self.settings.v_min, -self.profile.max_v)
        return (min(lo, self.profile.max_v), self.profile.max_v)

    def step(self, x, u):
        """Augmented dynamics ``X_{k+1} = (F(X_k[:5], U_k), U_k)``."""
        return ca.vertcat(self.model.step(x[:5], u), u)

    def state_terms(self, x, ref):
        """Residuals and linear term of stage ``k >= 1`` with reference column ``ref``."""
        w = self.settings.weights
        p = x[:2]
        res = ca.vertcat(
            math.sqrt(w.position) * (p - ref[0:2]),
            math.sqrt(w.heading) * (ref[4] * ca.cos(x[2]) - ref[2]),
            math.sqrt(w.heading) * (ref[4] * ca.sin(x[2]) - ref[3]),
            math.sqrt(w.speed) * (x[3] - ref[5]),
            math.sqrt(w.omega) * x[4],
            math.sqrt(w.reverse) * ca.fmin(x[3], 0),
        )
        lin = -w.progress * (ref[2] * p[0] + ref[3] * p[1])
        return res, lin

    def control_terms(self, x, u):
        """Residuals of the control of stage ``k`` (acceleration and jerk)."""
        w = self.settings.weights
        dt = self.settings.dt
        return ca.vertcat(math.sqrt(w.accel) * u[0], math.sqrt(w.alpha) * u[1],
                          math.sqrt(w.jerk) * (u[0] - x[5]) / dt,
                          math.sqrt(w.jerk_angular) * (u[1] - x[6]) / dt)

    def terminal_terms(self, x, ref):
        return math.sqrt(self.settings.weights.terminal) * (x[:2] - ref[0:2])

    def halfspace_g(self, p, zp, slots: int | None = None):
        """``n_j . p - c_j`` for every zone slot ``j`` (>= 0 required)."""
        m = self.M if slots is None else slots
        return ca.vertcat(*[zp[3 * j] * p[0] + zp[3 * j + 1] * p[1] - zp[3 * j + 2]
                            for j in range(m)])

    def person_g(self, p, pp):
        """Person rows of one stage (>= 0 required), in the resolved ``person_form``."""
        if self.person_form == "halfspace":
            return self.halfspace_g(p, pp, self.P)
        return ca.vertcat(*[ca.sqrt((p[0] - pp[3 * i]) ** 2 + (p[1] - pp[3 * i + 1]) ** 2
                                    + 1e-12) - pp[3 * i + 2] for i in range(self.P)])

    def slack_cost(self, s):
        """Exact L1 penalty plus the small quadratic of the stage slacks ``(s_z, s_p)``."""
        w = self.settings.weights
        return w.zone_slack * s[0] + w.person_slack * s[1] + \
            w.slack_quadratic * (s[0] ** 2 + s[1] ** 2)


def inactive_person_rows(ocp: OCP, x0, N: int | None = None) -> np.ndarray:
    """``PP`` (3 P, N) with every person slot unused (trivially satisfied rows)."""
    N = ocp.N if N is None else N
    if ocp.person_form == "halfspace":
        col = np.tile([0.0, 0.0, -1.0], ocp.P)
    else:
        col = np.tile([float(x0[0]) + _FAR, float(x0[1]), 0.0], ocp.P)
    return np.repeat(col[:, None], N, axis=1)


@dataclass
class StageProblem:
    """One MPC problem as handed to a backend (numeric parameters and warm start).

    ``x0`` (7,), ``REF`` (6, N), ``ZP`` (zone rows, N), ``X_guess`` (N + 1, 7),
    ``U_guess`` (N, 2) and, for the dual form, ``H_guess`` (N, 3 M): hyperplanes
    ``(a_x, a_y, b)`` per zone slot for stages ``1..N``. ``PP`` (3 P, N): person rows
    (``None``: no people); ``S_guess`` (N, 2): slack warm start (``None``: zeros).
    """

    x0: object
    REF: object
    ZP: object
    X_guess: object
    U_guess: object
    H_guess: object = None
    PP: object = None
    S_guess: object = None


@dataclass
class BackendSolution:
    """What a backend returns: the plan and an honest status.

    ``status`` is ``optimal`` (NLP converged), ``feasible`` (sqpmethod stopped on a too small
    step at a point that satisfies every constraint to 1e-6), ``solved`` (RTI: the QPs of
    this step were solved; not a converged NLP), ``iteration_limit``, ``time_limit``,
    ``infeasible``, ``numerical_error`` or ``error``; ``success`` is True only for the first three.
    ``S`` (N, 2): the slacks ``(s_z, s_p)`` per stage (zeros for hard constraints).
    """

    X: object
    U: object
    status: str
    success: bool
    solve_time: float
    iterations: int | None = None
    message: str = ""
    H: object = None
    S: object = None


def rollout_function(ocp: OCP) -> ca.Function:
    """Compiled rollout ``(X_0 (7,), U (2, N)) -> X_1..X_N (7, N)`` of the augmented model."""
    x = ca.SX.sym("x", NX)
    u = ca.SX.sym("u", NU)
    F = ca.Function("F", [x, u], [ocp.step(x, u)])
    return F.mapaccum("rollout", ocp.N).expand()


class BufferedFunction:
    """Evaluate a casadi ``Function`` on preallocated numpy buffers (no DM conversions).

    Converting casadi ``DM`` outputs to numpy costs more than evaluating the function itself
    here (hundreds of microseconds for a 240 x 40 Jacobian); ``Function.buffer()`` lets casadi
    read and write numpy memory directly. Inputs and outputs are dense, column-major.
    """

    def __init__(self, function: ca.Function) -> None:
        self.function = function
        self._buf, self._trigger = function.buffer()
        self._ins = [np.zeros(function.size1_in(i) * function.size2_in(i))
                     for i in range(function.n_in())]
        self._outs = [np.zeros(function.nnz_out(i)) for i in range(function.n_out())]
        self._shapes = [(function.size1_out(i), function.size2_out(i))
                        for i in range(function.n_out())]
        for i, a in enumerate(self._ins):
            if function.nnz_in(i) != a.size:
                raise ValueError(f"input {i} of {function.name()} must be dense")
            self._buf.set_arg(i, memoryview(a))
        for i, o in enumerate(self._outs):
            if o.size != self._shapes[i][0] * self._shapes[i][1]:
                raise ValueError(f"output {i} of {function.name()} must be dense")
            self._buf.set_res(i, memoryview(o))

    def __call__(self, *args, copy: bool = True) -> list[np.ndarray]:
        """Evaluate; ``copy=False`` returns views of the buffers (overwritten by the next
        call)."""
        for dst, a in zip(self._ins, args, strict=True):
            dst[:] = np.asarray(a, dtype=float).reshape(-1, order="F")
        self._trigger()
        outs = [o.reshape(s, order="F") for o, s in zip(self._outs, self._shapes, strict=True)]
        return [o.copy() for o in outs] if copy else outs
