"""Unicycle MPC that carries out the CoMet deviation with smooth, limit-respecting commands.

:class:`MPCController` turns an :class:`MPCObservation` (robot state, goal, the CoMet
:class:`~comet_opt.core.problem.DeviationResult` and the freezing zones over the horizon)
into an :class:`MPCResult` (the command ``(v, omega)`` and the plan) with
:meth:`MPCController.step`. The optimal control
problem (state ``(x, y, theta, v, omega)`` plus the previous control, accelerations as controls,
profile bounds, cost and zone constraints) is documented in :mod:`comet_opt.solvers.mpc_ocp`;
the backends in :mod:`comet_opt.solvers.mpc_nlp` (``ipopt``, ``fatrop``, ``sqpmethod-qrqp``,
``sqpmethod-osqp``) and :mod:`comet_opt.solvers.mpc_rti` (``rti-osqp``, ``rti-daqp``).

How the cost tracks the CoMet target (:func:`reference_path`)
---------------------------------------------------------------
The deviated velocity direction is ``heading(v_rob) + phi`` and the deviation's target is
``p(phi) = c + R(phi) v_rob t_h`` (SPEC §6, eqs. 15-18), i.e. ``result.target``. The MPC tracks
a **reference path** from the robot position ``c``:

* ``free`` (or no deviation given): the straight segment ``c -> goal``;
* ``avoid`` / ``fallback``: ``c -> w -> goal`` with ``w = c + L d``, ``d`` the unit vector of
  ``target - c`` (that is the deviated direction ``heading(v_rob) + phi``) and
  ``L = max(|target - c|, deviation_length)``, so the first leg runs along the deviated
  direction through the target even when ``|v_rob| t_h`` is tiny;
* ``infeasible``, or ``free`` within ``goal_tolerance`` of the goal: a braking reference along
  the current heading at half the profile's deceleration; the robot comes to a smooth stop.

Reference points ``r_k`` (``k = 1..N``) follow the path at a speed that starts from the current
speed, accelerates at ``max_accel / 2`` up to the preferred speed and brakes to reach the end of
the path at rest; ``vref_k`` is that speed and ``e_k`` the unit tangent at ``r_k``, tapered to 0
over the last 0.5 m (no progress reward past the goal). The cost penalises ``|p_k - r_k|``,
heading off ``e_k``, ``v_k - vref_k``, acceleration and jerk, and rewards progress
``e_k . p_k``.

Zones (:func:`select_halfspaces`)
---------------------------------
Every stage ``k`` is constrained against the zones predicted for time ``k dt``
(:mod:`comet_opt.models.pedestrians`). In ``fallback`` mode the zone ``result.zone`` is the one
the robot may enter and is left out; all other zones are forbidden. At most ``max_zones``
forbidden zones, the nearest to the robot now, are constrained.

People (:meth:`MPCController._people_parameters`)
-------------------------------------------------
Besides the zones, every person of ``MPCObservation.people`` (the nearest ``max_people``) is
an obstacle at every stage, in every mode, including the people inside the fallback zone: the
robot keeps ``|p_k - q_ik| >= robot radius + person radius + person_margin`` from the person's
position ``q_ik = q_i + v_i k dt`` (constant velocity, the person's own), as a tangent
half-space of that disc facing the warm start (QP/RTI) or exactly (NLP backends; see
:mod:`comet_opt.solvers.mpc_ocp`).

Soft constraints
----------------
Zone and person rows are relaxed with L1-penalised slacks (exact penalty,
:mod:`comet_opt.solvers.mpc_ocp`), so the problem stays feasible when a zone or a person walks
into the robot: the robot then does the best it can (it may back away at up to the profile's
``max_reverse``) and the command reports ``zone_slack``/``person_slack`` (m, the largest over
the plan); a slack above ``slack_tolerance`` sets ``status = "relaxed"`` and
``constraints_met = False`` ("the constraint could not be met"), with the first such stage in
``extras["slack_stage"]``. Braking stays the fallback for solver failures and overruns.

Safety of every command
-----------------------
On solver failure (any status but ``optimal``/``feasible``/``solved``) or a solve slower than
the time budget, the command decelerates at the profile's ``max_accel`` along the previous
plan (its curvature ``omega / v`` is kept, the turn rate limited by ``max_alpha``) and
``fallback`` is set. Every command then passes :func:`enforce_limits`: finite,
``v_min <= v <= max_v``, ``|omega| <= max_omega``, ``|v - v_now| <= max_accel dt``,
``|omega - omega_now| <= max_alpha dt``; ``clipped`` reports a change larger than 1e-6.
"""

from __future__ import annotations

import importlib.util
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from comet_opt.core.problem import DeviationResult, Zone
from comet_opt.core.types import as_vector
from comet_opt.models.pedestrians import ZoneForecast
from comet_opt.models.profiles import RobotProfile, get_profile
from comet_opt.models.unicycle import Unicycle

from .mpc_nlp import NLP_BACKENDS, NLPBackend
from .mpc_ocp import (
    _FAR,
    NREF,
    NS,
    NU,
    NX,
    OCP,
    BackendSolution,
    BufferedFunction,
    MPCSettings,
    MPCWeights,
    StageProblem,
    rollout_function,
)
from .mpc_rti import RTI_BACKENDS, RTIBackend

__all__ = [
    "MPCSettings", "MPCWeights", "MPCObservation", "MPCResult", "MPCController", "BACKENDS",
    "available_backends", "make_backend", "reference_path", "select_halfspaces",
    "enforce_limits", "StageProblem", "BackendSolution",
]

BACKENDS = NLP_BACKENDS + RTI_BACKENDS
#: Short names accepted by :func:`make_backend`.
ALIASES = {"sqpmethod": "sqpmethod-qrqp", "rti": "rti-daqp"}
_TAPER = 0.5        # m: progress reward fades out over the last metre of the path
_KERNELS: list = []


def _kernels():
    """:mod:`comet_opt.solvers.mpc_numba` when numba is installed (loaded once), else None:
    the numpy code below is then the path, and the reference the kernels are tested
    against."""
    if not _KERNELS:
        mod = None
        if importlib.util.find_spec("numba") is not None:
            try:
                from . import mpc_numba

                mpc_numba.warm_up()
                mod = mpc_numba
            except Exception:            # a broken numba install: numpy runs (same rows)
                mod = None
        _KERNELS.append(mod)
    return _KERNELS[0]
_CLIP_TOL = 1e-6    # a command changed by more than this is reported as clipped


# Complex arithmetic in real operations. numpy's complex ``abs`` and ``*`` have SIMD kernels
# (AVX2 / AVX-512, with fused multiply-adds) whose last bits differ from its scalar loops, so
# the MPC's trials depended on the CPU they ran on; real multiplies, adds and the C library's
# ``hypot`` give the same bits everywhere (tests/test_geometry_properties.py runs a trial with
# numpy's SIMD kernels off and compares it bit for bit).
def _cabs(z: np.ndarray) -> np.ndarray:
    """``|z|``."""
    return np.hypot(z.real, z.imag)


def _cdot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``Re(conj(a) b)``: the dot product of the vectors ``a`` and ``b``."""
    return a.real * b.real + a.imag * b.imag


def _cmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a b``."""
    re = a.real * b.real - a.imag * b.imag
    im = a.real * b.imag + a.imag * b.real
    out = np.empty(re.shape, complex)
    out.real = re
    out.imag = im
    return out


def _module_ok(name: str) -> bool:
    try:
        __import__(name)
    except ImportError:
        return False
    return True


def available_backends() -> list[str]:
    """Names of the MPC backends whose solvers load here, in :data:`BACKENDS` order."""
    checks = {
        "ipopt": lambda: ca.has_nlpsol("ipopt"),
        "fatrop": lambda: ca.has_nlpsol("fatrop"),
        "sqpmethod-qrqp": lambda: ca.has_nlpsol("sqpmethod") and ca.has_conic("qrqp"),
        "sqpmethod-osqp": lambda: ca.has_nlpsol("sqpmethod") and ca.has_conic("osqp"),
        "rti-osqp": lambda: _module_ok("osqp"),
        "rti-daqp": lambda: _module_ok("daqp"),
    }
    out = []
    for name in BACKENDS:
        try:
            if checks[name]():
                out.append(name)
        except Exception:  # noqa: BLE001 - a plugin that fails to load is "not available"
            pass
    return out


def person_form(name: str, settings: MPCSettings) -> str:
    """The person constraint form backend ``name`` uses (``auto`` resolved)."""
    name = ALIASES.get(name, name)
    if settings.person_constraint != "auto":
        return settings.person_constraint
    return "exact" if name in NLP_BACKENDS else "halfspace"


def make_backend(name: str, profile: RobotProfile, settings: MPCSettings):
    """Compile backend ``name`` for ``profile`` and ``settings`` (seconds for NLP backends)."""
    name = ALIASES.get(name, name)
    if name not in BACKENDS:
        raise ValueError(f"backend: unknown {name!r}; available: "
                         f"{', '.join(available_backends())}")
    ocp = OCP(profile, settings, person_form(name, settings))
    if name in NLP_BACKENDS:
        return NLPBackend(ocp, name)
    if name in RTI_BACKENDS:
        return RTIBackend(ocp, name)
    raise ValueError(f"backend: unknown {name!r}; available: {', '.join(available_backends())}")


def _vec(value, n: int, name: str) -> np.ndarray:
    """A finite float vector of length ``n`` (a writable copy; errors name ``name``)."""
    return as_vector(value, n, name).copy()


@dataclass
class MPCObservation:
    """What the controller sees at one step.

    Attributes
    ----------
    state : array_like (5,)
        Measured ``(x, y, theta, v, omega)`` (m, m, rad, m/s, rad/s), world frame.
    goal : array_like (2,)
        Goal position (m).
    deviation : DeviationResult or None
        The CoMet answer for this step (mode ``free``/``avoid``/``fallback``/``infeasible``,
        ``phi``, ``target``, ``zone``); ``None`` is treated as ``free``.
    zones : ZoneForecast, or sequence of Zone, or sequence of sequences of Zone
        The zones in the order of the deviation problem (so ``deviation.zone`` indexes them):
        a :class:`ZoneForecast`; or ``zones[k][j]`` per stage ``k = 0..N``; or the current
        zones, moved with ``zone_velocities`` (static without).
    zone_velocities : array_like (M, 2) or None
        Velocity of every current zone (m/s), e.g. its group's mean velocity (CoMet).
    people : sequence of Person, or array_like (P, 2)
        Every person near the robot (objects with ``position`` and ``velocity``, e.g.
        :class:`comet_opt.core.types.Person`, or positions); each one is an obstacle (module
        docstring). Stored as positions, shape (P, 2).
    people_velocities : array_like (P, 2) or None
        Velocities (m/s); default: from the Person objects, zeros for bare positions.
    people_radii : float or array_like (P,) or None
        Body radii (m); ``None``: ``MPCSettings.person_radius``.
    """

    state: np.ndarray
    goal: np.ndarray
    deviation: DeviationResult | None = None
    zones: ZoneForecast | Sequence = ()
    zone_velocities: np.ndarray | None = None
    people: Sequence | np.ndarray = ()
    people_velocities: np.ndarray | None = None
    people_radii: np.ndarray | float | None = None

    def __post_init__(self) -> None:
        self.state = _vec(self.state, 5, "state")
        self.goal = _vec(self.goal, 2, "goal")
        if self.deviation is not None and not isinstance(self.deviation, DeviationResult):
            raise ValueError("deviation: expected a DeviationResult or None")
        ppl = self.people
        vel = self.people_velocities
        if isinstance(ppl, np.ndarray):
            pos = ppl
        else:
            ppl = list(ppl)
            if ppl and hasattr(ppl[0], "position"):
                pos = [p.position for p in ppl]
                if vel is None:
                    vel = [p.velocity for p in ppl]
            else:
                pos = ppl
        try:
            pos = np.asarray(pos, dtype=float).reshape(-1, 2)
        except (TypeError, ValueError) as exc:
            raise ValueError("people: expected Person objects or (P, 2) positions") from exc
        if not np.all(np.isfinite(pos)):
            raise ValueError("people: positions must be finite")
        n = pos.shape[0]
        if vel is None:
            vel = np.zeros((n, 2))
        try:
            vel = np.asarray(vel, dtype=float).reshape(n, 2)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"people_velocities: expected ({n}, 2) values") from exc
        if not np.all(np.isfinite(vel)):
            raise ValueError("people_velocities: values must be finite")
        if self.people_radii is not None:
            r = np.broadcast_to(np.asarray(self.people_radii, dtype=float), (n,)).copy() \
                if np.ndim(self.people_radii) == 0 else \
                np.asarray(self.people_radii, dtype=float).reshape(-1)
            if r.shape != (n,) or not np.all(np.isfinite(r)) or np.any(r < 0):
                raise ValueError(f"people_radii: expected {n} finite radii >= 0")
            self.people_radii = r
        self.people, self.people_velocities = pos, vel


@dataclass
class MPCResult:
    """The controller's output for one step: the command ``(v, omega)`` and the plan behind it.

    Attributes
    ----------
    v, omega : float
        Commanded speed (m/s) and turn rate (rad/s) for the next ``dt``.
    trajectory : ndarray (N + 1, 5)
        Predicted states ``(x, y, theta, v, omega)`` from now.
    controls : ndarray (N, 2)
        Planned accelerations ``(a, alpha)``.
    status : str
        Backend status (``optimal``, ``feasible`` (sqpmethod, small step), ``solved`` for RTI,
        ``iteration_limit``, ``infeasible``, ``time_limit``, ``numerical_error``, ``error``),
        ``time_budget`` (solved too late) or ``relaxed`` (solved, but a zone or person
        constraint could not be met: slack above ``slack_tolerance``; the backend's own status
        is in ``extras["backend_status"]``).
    solver : str
        Backend name.
    solve_time : float
        Seconds in the backend; ``step_time`` the whole :meth:`MPCController.step`.
    clipped : bool
        The command had to be changed to respect a limit.
    fallback : bool
        The command is the braking fallback, not the solver's.
    message : str
    mode : str
        The deviation mode acted upon.
    iterations : int or None
    extras : dict
        ``zones``/``people``: the constrained zone and person indices; ``backend_status``;
        ``slack_stage``: first stage with slack above the tolerance (or None).
    zone_slack, person_slack : float
        Largest slack (m) of the zone / person constraints over the plan (0 when met).
    constraints_met : bool
        Both slacks are within ``slack_tolerance`` (always True for the braking fallback,
        which is not checked against the constraints).
    """

    v: float
    omega: float
    trajectory: np.ndarray
    controls: np.ndarray
    status: str
    solver: str
    solve_time: float
    step_time: float = 0.0
    clipped: bool = False
    fallback: bool = False
    message: str = ""
    mode: str = "free"
    iterations: int | None = None
    extras: dict = field(default_factory=dict)
    zone_slack: float = 0.0
    person_slack: float = 0.0
    constraints_met: bool = True

    @property
    def slack(self) -> float:
        """The larger of ``zone_slack`` and ``person_slack`` (m)."""
        return max(self.zone_slack, self.person_slack)


def enforce_limits(v: float, omega: float, v_now: float, omega_now: float,
                   profile: RobotProfile, dt: float,
                   v_min: float = 0.0) -> tuple[float, float, bool]:
    """Clip a command to the profile's limits; return ``(v, omega, clipped)``.

    A non-finite value is replaced by braking (``v`` towards 0 at ``max_accel``, ``omega``
    towards 0 at ``max_alpha``). The acceleration window ``[now - max dt, now + max dt]`` is
    applied first, the speed limits last, so the speed limits hold even when the measured
    speeds were already outside them.
    """
    v_lo = max(v_min, -profile.max_v)
    dv, dw = profile.max_accel * dt, profile.max_alpha * dt
    v_now = min(max(float(v_now), v_lo - dv), profile.max_v + dv) if math.isfinite(v_now) \
        else 0.0
    omega_now = float(omega_now) if math.isfinite(omega_now) else 0.0
    v_in, w_in = float(v), float(omega)
    if not math.isfinite(v_in):
        v_in = v_now - math.copysign(min(abs(v_now), dv), v_now)
    if not math.isfinite(w_in):
        w_in = omega_now - math.copysign(min(abs(omega_now), dw), omega_now)
    v_out = min(max(v_in, v_now - dv), v_now + dv)
    v_out = min(max(v_out, v_lo), profile.max_v)
    w_out = min(max(w_in, omega_now - dw), omega_now + dw)
    w_out = min(max(w_out, -profile.max_omega), profile.max_omega)
    clipped = (not math.isfinite(float(v)) or not math.isfinite(float(omega))
               or abs(v_out - float(v)) > _CLIP_TOL or abs(w_out - float(omega)) > _CLIP_TOL)
    return v_out, w_out, clipped


def reference_path(state: np.ndarray, goal: np.ndarray, deviation: DeviationResult | None,
                   settings: MPCSettings, profile: RobotProfile) -> np.ndarray:
    """The reference ``REF`` (6 x N) tracked by the cost (module docstring).

    Rows: ``r_x, r_y`` (reference point at stage ``k = 1..N``), ``e_x, e_y`` (tapered unit
    tangent), ``|e|`` and ``vref`` (m/s).
    """
    N, dt = settings.N, settings.dt
    cx, cy = float(state[0]), float(state[1])
    th, v0 = float(state[2]), max(float(state[3]), 0.0)
    gx, gy = float(goal[0]), float(goal[1])
    v_pref = profile.max_v if settings.preferred_speed is None else \
        min(settings.preferred_speed, profile.max_v)
    a_ref = 0.5 * profile.max_accel
    mode = "free" if deviation is None else deviation.mode
    REF = np.zeros((NREF, N))
    if mode == "infeasible" or (mode == "free" and
                                math.hypot(gx - cx, gy - cy) <= settings.goal_tolerance):
        t = dt * np.arange(1, N + 1)
        tt = np.minimum(t, v0 / a_ref)
        s = v0 * tt - 0.5 * a_ref * tt * tt
        REF[0] = cx + s * math.cos(th)
        REF[1] = cy + s * math.sin(th)
        REF[5] = np.maximum(0.0, v0 - a_ref * t)
        return REF
    pts = [(cx, cy)]
    if mode in ("avoid", "fallback") and deviation.phi is not None:
        d = None
        if deviation.target is not None:
            dx, dy = float(deviation.target[0]) - cx, float(deviation.target[1]) - cy
            L1 = math.hypot(dx, dy)
            d = (dx / L1, dy / L1) if L1 > 1e-9 else None
        if d is None:  # no usable target: the deviated direction from the robot's heading
            L1 = 0.0
            d = (math.cos(th + deviation.phi), math.sin(th + deviation.phi))
        Ld = max(L1, settings.deviation_length)
        pts.append((cx + Ld * d[0], cy + Ld * d[1]))
    pts.append((gx, gy))
    # the polyline without segments of 1e-9 m or less
    kept = [pts[0]] + [q for p, q in zip(pts, pts[1:], strict=False)
                       if math.hypot(q[0] - p[0], q[1] - p[1]) > 1e-9]
    if len(kept) == 1:
        REF[0], REF[1] = cx, cy
        return REF
    P = np.array(kept)
    kernels = _kernels()
    if kernels is not None:                   # compiled: the same profile (mpc_numba)
        return kernels.reference_profile(P, v0, v_pref, a_ref, dt, N, _TAPER)
    seg = np.diff(P, axis=0)
    seg_len = np.hypot(seg[:, 0], seg[:, 1])
    cum = np.concatenate([[0.0], np.cumsum(seg_len)])
    L = float(cum[-1])
    s_list, v_list = [], []
    s, v = 0.0, v0
    two_a = 2.0 * a_ref
    dv = a_ref * dt
    sqrt = math.sqrt
    for _ in range(N):           # floats: ~10x faster than numpy scalars for N = 20
        rest = L - s
        v = min(v_pref, v + dv, sqrt(two_a * rest) if rest > 0.0 else 0.0)
        s = min(L, s + v * dt)
        s_list.append(s)
        v_list.append(v)
    s_k = np.array(s_list)
    v_k = np.array(v_list)
    REF[0] = np.interp(s_k, cum, P[:, 0])
    REF[1] = np.interp(s_k, cum, P[:, 1])
    idx = np.clip(np.searchsorted(cum, s_k, side="right") - 1, 0, seg.shape[0] - 1)
    taper = np.clip((L - s_k) / _TAPER, 0.0, 1.0)
    e = seg[idx] / seg_len[idx, None] * taper[:, None]
    REF[2], REF[3] = e[:, 0], e[:, 1]
    REF[4] = taper
    REF[5] = v_k
    return REF


def select_halfspaces(points: np.ndarray, A: np.ndarray, b: np.ndarray, V: np.ndarray,
                      W: np.ndarray, margin: float) -> tuple[np.ndarray, np.ndarray]:
    """One separating half-space ``n . p >= c`` per zone and stage, from guessed positions.

    Parameters
    ----------
    points : ndarray (K, 2) or (K, M, 2)
        Warm-start positions ``p_k`` (the same for every zone, or one per zone and stage).
    A, b, V, W : ndarray (K, M, E, ...) or (M, E, ...)
        Zone half-spaces and edges at the same stages (:class:`ZoneForecast` layout), or the
        same zones at every stage.
    margin : float
        Clearance added to ``c`` (m).

    Returns
    -------
    n : ndarray (K, M, 2)
        Unit normals. Outside a zone: ``n = (p - q) / |p - q|`` with ``q`` the zone point
        nearest to ``p`` (the projection theorem makes ``n . z <= n . q`` on the whole zone).
        Inside (or on the boundary): the normal of the least violated edge, the nearest exit.
    c0 : ndarray (K, M)
        ``n . q`` (outside) or the edge offset (inside); the constraint is ``n . p >= c0 +
        margin``.

    Notes
    -----
    Vectors are complex numbers ``x + i y`` here (``a . p = Re(conj(a) p)``): half the numpy
    calls of the component form, which is what this function's cost is made of.
    """
    P = np.asarray(points, dtype=float)
    Pc = P[..., 0] + 1j * P[..., 1]
    Pc = Pc[:, None, None] if Pc.ndim == 1 else Pc[:, :, None]          # (K, 1|M, 1)
    Ac = A[..., 0] + 1j * A[..., 1]
    Vc = V[..., 0] + 1j * V[..., 1]
    Dc = (W[..., 0] + 1j * W[..., 1]) - Vc
    dd = np.maximum(Dc.real ** 2 + Dc.imag ** 2, 1e-18)
    s = _cdot(Ac, Pc) - b                                              # (K, M, E)
    K, M, E = s.shape
    rel = Pc - Vc
    t = np.clip(_cdot(Dc, rel) / dd, 0.0, 1.0)
    ex = rel - t * Dc                                                  # p - q per edge
    d2 = ex.real ** 2 + ex.imag ** 2
    rows = np.arange(K * M) * E
    iface = rows + s.reshape(-1, E).argmax(axis=1)
    ie = rows + d2.reshape(-1, E).argmin(axis=1)
    smax = s.reshape(-1)[iface]
    dist = np.sqrt(d2.reshape(-1)[ie])
    e_near = ex.reshape(-1)[ie]
    q = np.broadcast_to(Pc, s.shape).reshape(-1)[ie] - e_near
    outside = (smax > 0.0) & (dist > 1e-9)
    n_face = np.broadcast_to(Ac, s.shape).reshape(-1)[iface]
    b_face = np.broadcast_to(b, s.shape).reshape(-1)[iface]
    nc = np.where(outside, e_near / np.where(outside, dist, 1.0), n_face)
    c0 = np.where(outside, _cdot(nc, q), b_face)
    n = np.stack([nc.real, nc.imag], axis=-1).reshape(K, M, 2)
    return n, c0.reshape(K, M) + margin


def _outer_polygon(V: np.ndarray, m: int) -> np.ndarray:
    """Vertices (..., m, 2) of the ``m``-gon with fixed normals containing points ``V``."""
    ang = 2.0 * np.pi * np.arange(m) / m
    nrm = np.stack([np.cos(ang), np.sin(ang)], axis=1)               # (m, 2)
    h = np.einsum("...ei,ji->...je", V, nrm).max(axis=-1)            # (..., m)
    h2 = np.roll(h, -1, axis=-1)
    n1, n2 = nrm, np.roll(nrm, -1, axis=0)
    det = n1[:, 0] * n2[:, 1] - n1[:, 1] * n2[:, 0]
    x = (h * n2[:, 1] - h2 * n1[:, 1]) / det
    y = (n1[:, 0] * h2 - n2[:, 0] * h) / det
    return np.stack([x, y], axis=-1)


class MPCController:
    """Receding-horizon unicycle controller; call :meth:`step` once per ``dt``.

    Parameters
    ----------
    profile : RobotProfile or str
        The robot's limits (a :data:`comet_opt.models.PROFILES` name or a profile).
    settings : MPCSettings
        Horizon, weights, backend and tolerances; the backend is compiled here, once.

    Examples
    --------
    >>> ctrl = MPCController("turtlebot4", MPCSettings(backend="rti-daqp"))
    >>> cmd = ctrl.step(MPCObservation([0, 0, 0, 0, 0], goal=[3, 0]))
    >>> 0 < cmd.v <= 0.1 + 1e-9 and not cmd.fallback
    True
    """

    def __init__(self, profile: RobotProfile | str = "turtlebot4",
                 settings: MPCSettings | None = None) -> None:
        self.profile = get_profile(profile) if isinstance(profile, str) else profile
        if not isinstance(self.profile, RobotProfile):
            raise ValueError("profile: expected a RobotProfile or a profile name")
        self.settings = MPCSettings() if settings is None else settings
        self.backend_name = ALIASES.get(self.settings.backend, self.settings.backend)
        self.backend = make_backend(self.backend_name, self.profile, self.settings)
        self.ocp = self.backend.ocp
        self._roll = BufferedFunction(rollout_function(self.ocp))
        self._model = Unicycle(self.settings.dt, self.settings.integrator)
        # Unused zone slots hold a tiny triangle far behind the robot (dual form only).
        tri = Zone(0.05 * np.array([[1.0, 0.0], [-0.5, 0.87], [-0.5, -0.87]]))
        self._dummy = (tri.A, tri.b, tri.vertices, np.roll(tri.vertices, -1, axis=0))
        #: The last problem handed to the backend (for comparisons against other backends).
        self.last_problem: StageProblem | None = None
        _kernels()                  # compiled step helpers loaded now, not on the first step
        self.reset()

    def reset(self) -> None:
        """Forget the previous plan and control (next step starts cold)."""
        self._X: np.ndarray | None = None
        self._U: np.ndarray | None = None
        self._S: np.ndarray | None = None
        self._u_prev = np.zeros(NU)

    # -- parts of a step ----------------------------------------------------------------------
    def _forecast(self, obs: MPCObservation):
        """The zones over the horizon: a :class:`ZoneForecast`, or ``(base, velocities)``
        for current zones that translate (the CoMet case; the half-space form then works in
        each zone's own frame instead of building every stage), or ``None``."""
        N, dt = self.settings.N, self.settings.dt
        z = obs.zones
        if isinstance(z, ZoneForecast):
            f = z
        else:
            z = list(z)
            if not z:
                return None
            if isinstance(z[0], Zone):
                vel = np.zeros((len(z), 2)) if obs.zone_velocities is None \
                    else np.asarray(obs.zone_velocities, dtype=float).reshape(len(z), 2)
                if not np.all(np.isfinite(vel)):
                    raise ValueError("zone_velocities: values must be finite")
                if self.settings.formulation == "halfspace":
                    return z, vel                    # translating zones, current positions
                return ZoneForecast.translating(z, vel, N, dt)
            f = ZoneForecast.from_zones(z)
        if f.n_zones == 0:
            return None
        if f.n_stages < N + 1:  # hold the last stage
            idx = np.minimum(np.arange(N + 1), f.n_stages - 1)
            f = ZoneForecast(f.A[idx], f.b[idx], f.V[idx], f.W[idx], f.active[idx],
                             f.cohesion)
        return f

    def _zone_parameters(self, f: ZoneForecast | None, X_guess: np.ndarray,
                         allowed: int | None, x0: np.ndarray):
        """``ZP`` (rows, N), ``H_guess`` (N, 3M; ``None`` for the half-space form) and the
        constrained zone indices (the nearest ``max_zones`` forbidden ones, ties by index)."""
        s, N, M = self.settings, self.settings.N, self.settings.max_zones
        dual = s.formulation == "dual"
        nv = s.max_vertices
        if isinstance(f, tuple):          # translating zones, half-space form
            return self._translating_halfspaces(f[0], f[1], X_guess, allowed, x0)
        back = x0[:2] - 100.0 * np.array([math.cos(x0[2]), math.sin(x0[2])])
        chosen: list[int] = []
        if f is not None and M > 0:
            cand = f.active[1:].any(axis=0)
            if allowed is not None and 0 <= allowed < cand.size:
                cand[allowed] = False
            if cand.any():
                d0 = f.signed_distance(0, x0[None, :2])[0]
                d0 = np.where(np.isfinite(d0), d0, 1e9)
                idx = np.nonzero(cand)[0]
                chosen = idx[np.argsort(d0[idx], kind="stable")][:M].tolist()
        if not dual:
            # Half-spaces of the chosen zones only; unused slots are the row (0, 0, -1).
            zp = np.zeros((N, M, 3))
            zp[..., 2] = -1.0
            if chosen:
                m = len(chosen)
                n, c0 = select_halfspaces(X_guess[1:, :2], f.A[1:, chosen], f.b[1:, chosen],
                                          f.V[1:, chosen], f.W[1:, chosen], s.zone_margin)
                act = f.active[1:, chosen]
                zp[:, :m, :2] = np.where(act[..., None], n, 0.0)
                zp[:, :m, 2] = np.where(act, c0, -1.0)
            return zp.reshape(N, 3 * M).T.copy(), None, chosen
        E = f.A.shape[2] if f is not None else 3
        A = np.zeros((N, M, E, 2))
        b = np.zeros((N, M, E))
        V = np.zeros((N, M, E, 2))
        W = np.zeros((N, M, E, 2))
        used = np.zeros((N, M), dtype=bool)
        tA, tb, tV, tW = self._dummy
        idx = [0, 1, 2] + [0] * (E - 3)
        A[:], b[:] = tA[idx], (tb + tA @ back)[idx]
        V[:], W[:] = tV[idx] + back, tW[idx] + back
        for slot, j in enumerate(chosen):
            act = f.active[1:, j]
            A[act, slot], b[act, slot] = f.A[1:, j][act], f.b[1:, j][act]
            V[act, slot], W[act, slot] = f.V[1:, j][act], f.W[1:, j][act]
            used[:, slot] = act
        n, c0 = select_halfspaces(X_guess[1:, :2], A, b, V, W, 0.0)
        H_guess = np.concatenate([n, c0[..., None]], axis=2).reshape(N, 3 * M)
        if E > nv:
            verts = _outer_polygon(V, nv)
        else:
            verts = np.concatenate([V, np.repeat(V[:, :, :1], nv - E, axis=2)], axis=2)
        return verts.reshape(N, 2 * nv * M).T.copy(), H_guess, chosen

    def _translating_halfspaces(self, zones: list[Zone], vel: np.ndarray, X_guess: np.ndarray,
                                allowed: int | None, x0: np.ndarray):
        """Half-space rows for zones that move rigidly with ``vel`` (eq. 13): the guess
        ``p_k`` is taken into zone ``j``'s frame at stage ``k`` (``p_k - v_j k dt``), the
        half-space chosen there against the current zone and shifted back
        (``c += n . v_j k dt``): the same rows as on the translated zones, without them.
        Zones that neither the robot (``N dt max|v|``) nor they themselves (``N dt |v_j|``)
        can close the distance to within the horizon are left out: none of their rows could
        be active."""
        s, N, M = self.settings, self.settings.N, self.settings.max_zones
        T = N * s.dt
        reach = T * max(self.ocp.v_bounds[1], -self.ocp.v_bounds[0]) + s.zone_margin
        kernels = _kernels()
        if kernels is not None and M > 0:     # compiled: the same rows (mpc_numba)
            live = [z for z in zones if z.has_interior]
            counts = np.fromiter((z.A.shape[0] if z.has_interior else 0 for z in zones),
                                 np.int64, len(zones))
            A = np.concatenate([z.A for z in live]) if live else np.zeros((0, 2))
            V = np.concatenate([z.vertices for z in live]) if live else np.zeros((0, 2))
            cand = counts > 0
            if allowed is not None and 0 <= allowed < cand.size:
                cand[allowed] = False
            zp, chosen = kernels.translating_rows(
                np.ascontiguousarray(X_guess[1:, :2]), A, V, counts,
                np.ascontiguousarray(vel, dtype=float), cand, np.ascontiguousarray(x0[:2]),
                float(s.dt), float(s.zone_margin), float(reach), int(M))
            return zp, None, chosen.tolist()
        base = ZoneForecast.from_zones([zones])
        zp = np.zeros((N, M, 3))
        zp[..., 2] = -1.0
        cand = base.active[0].copy()
        if allowed is not None and 0 <= allowed < cand.size:
            cand[allowed] = False
        chosen: list[int] = []
        if M > 0 and cand.any():
            d0 = base.signed_distance(0, x0[None, :2])[0]      # a lower bound on distance
            cand &= d0 <= reach + T * np.hypot(vel[:, 0], vel[:, 1]) + 1e-6
            idx = np.flatnonzero(cand)
            chosen = idx[np.argsort(d0[idx], kind="stable")][:M].tolist()
        if chosen:
            m = len(chosen)
            shift = (s.dt * np.arange(1, N + 1))[:, None, None] * vel[chosen][None]   # N,m,2
            n, c0 = select_halfspaces(X_guess[1:, None, :2] - shift, base.A[0, chosen],
                                      base.b[0, chosen], base.V[0, chosen], base.W[0, chosen],
                                      s.zone_margin)
            zp[:, :m, :2] = n
            zp[:, :m, 2] = c0 + n[..., 0] * shift[..., 0] + n[..., 1] * shift[..., 1]
        return zp.reshape(N, 3 * M).T.copy(), None, chosen

    def _people_parameters(self, obs: MPCObservation, X_guess: np.ndarray, x0: np.ndarray,
                           REF: np.ndarray):
        """``PP`` (3 P, N) for the nearest ``max_people`` people, and their indices.

        Person ``i`` at stage ``k`` is at ``q_ik = q_i + v_i k dt``; the disc radius is
        ``R_i = robot radius + r_i + person_margin``. Exact form: rows ``(q_ik, R_i)``.

        Half-space form: any unit ``n`` gives a half-space ``n . p >= n . q_ik + R_i`` outside
        the disc. The natural choice, ``n = (g_k - q_ik) / |g_k - q_ik|`` with ``g_k`` the
        warm-start position, blocks a robot that walks up to a person head-on: its plane is
        perpendicular to the travel direction ``e_k`` and the tracking cost holds the robot
        against it (a fixed point where RTI cannot turn from standstill). So when ``n . e_k <
        0`` (approaching), ``n`` is turned towards the passing side (the side of the travel
        line through ``q_ik`` that ``g_k`` is on; dead ahead: the robot keeps right) by up to
        ``0.9 gamma``, ``cos gamma = R_i / |g_k - q_ik|``, never past perpendicular to
        ``e_k`` [choice]: ``g_k`` stays strictly inside the half-space, and far from the
        person the plane becomes a lane boundary beside the person instead of a wall in front.
        ``e_k`` is the reference tangent, or the warm-start heading where the reference stops.
        """
        ocp, s = self.ocp, self.settings
        P, N, dt = ocp.P, s.N, s.dt
        pos = obs.people
        if P == 0 or pos.shape[0] == 0:
            return None, []
        rad = np.full(pos.shape[0], s.person_radius) if obs.people_radii is None \
            else obs.people_radii
        R_all = self.profile.radius + rad + s.person_margin
        d0 = np.hypot(pos[:, 0] - x0[0], pos[:, 1] - x0[1]) - R_all
        # people the robot and they cannot bring within reach over the horizon are left out
        T = N * dt
        reach = T * (max(self.ocp.v_bounds[1], -self.ocp.v_bounds[0]) +
                     np.hypot(obs.people_velocities[:, 0], obs.people_velocities[:, 1]))
        near = np.flatnonzero(d0 <= reach + 1e-6)
        chosen = near[np.argsort(d0[near], kind="stable")][:P]
        if chosen.size == 0:
            return None, []
        nc = chosen.size
        R = R_all[chosen]
        t = dt * np.arange(1, N + 1)
        vel = obs.people_velocities[chosen]
        # complex positions x + i y: Q (N, c) predicted centres
        Q = (pos[chosen, 0] + 1j * pos[chosen, 1])[None] + t[:, None] * \
            (vel[:, 0] + 1j * vel[:, 1])[None]
        rows = np.empty((N, P, 3))
        if ocp.person_form == "exact":
            rows[:] = (x0[0] + _FAR, x0[1], 0.0)
            rows[:, :nc, 0] = Q.real
            rows[:, :nc, 1] = Q.imag
            rows[:, :nc, 2] = R
        else:
            rows[:] = (0.0, 0.0, -1.0)
            D = (X_guess[1:, 0] + 1j * X_guess[1:, 1])[:, None] - Q
            dist = _cabs(D)
            small = dist <= 1e-9
            if small.any():     # guess on a centre: from the robot, else against the heading
                D0 = (x0[0] + 1j * x0[1]) - Q
                D = np.where(small, np.where(_cabs(D0) > 1e-9, D0,
                                             -np.exp(1j * x0[2]) * 1e-9), D)
                dist = _cabs(D)
            n = D / dist
            e = REF[2] + 1j * REF[3]                                       # (N,)
            weak = _cabs(e) < 0.1
            if weak.any():
                e = np.where(weak, np.exp(1j * X_guess[1:, 2]), e)
            e = e / _cabs(e)
            z = _cmul(n, np.conj(e)[:, None])    # n in the frame of e: (n . e, e x n)
            side = np.where(z.imag > 0.0, 1.0, -1.0)                       # tie: keep right
            # angle from n to the lane normal side * perp(e), and the largest allowed turn
            to_lane = np.arccos(np.clip(side * z.imag, -1.0, 1.0))
            gamma = np.arccos(np.clip(R[None] / dist, 0.0, 1.0))
            beta = -side * np.where(z.real < 0.0, np.minimum(to_lane, 0.9 * gamma), 0.0)
            n = _cmul(n, np.exp(1j * beta))
            rows[:, :nc, 0] = n.real
            rows[:, :nc, 1] = n.imag
            rows[:, :nc, 2] = _cdot(n, Q) + R
        return rows.reshape(N, 3 * P).T.copy(), chosen.tolist()

    def _standstill_kick(self, U_guess: np.ndarray, X_guess: np.ndarray,
                         REF: np.ndarray) -> np.ndarray:
        """RTI linearisation point when the warm start stands still but the reference moves.

        At ``v = 0`` over the whole warm start the positions do not depend on the angular
        accelerations to first order, so one QP cannot plan "turn, then drive" and a robot
        held by a half-space in front of it never turns away. The RTI backends then
        linearise around a warm start that ramps the speed to ``kick_speed`` over the first
        stages (the zone and person half-spaces are still chosen from the standing warm
        start). Other backends, and moving warm starts, are unchanged.
        """
        s = self.settings
        if not self.backend_name.startswith("rti") or s.kick_speed <= 0.0:
            return U_guess
        if np.abs(X_guess[:, 3]).max() > 0.02 or REF[5].max() < 0.05:
            return U_guess
        U = U_guess.copy()
        a = 0.5 * self.profile.max_accel
        n = max(1, int(math.ceil(s.kick_speed / (a * s.dt))))
        U[:n, 0] += min(a, s.kick_speed / (n * s.dt))
        return U

    def _braking(self, x0: np.ndarray, state: np.ndarray):
        """Decelerate at ``max_accel`` along the previous plan's curvature (``fallback``)."""
        prof, N, dt = self.profile, self.settings.N, self.settings.dt
        v_lo = self.ocp.v_bounds[0]
        X = self._X
        traj = np.empty((N + 1, 5))
        traj[0] = np.asarray(state, dtype=float)
        traj[0, 3] = x0[3]
        traj[0, 4] = x0[4]
        controls = np.empty((N, 2))
        for k in range(N):
            v, w = traj[k, 3], traj[k, 4]
            if X is not None:
                ref = X[min(k + 2, X.shape[0] - 1)]
                kappa = ref[4] / ref[3] if abs(ref[3]) > 1e-3 else 0.0
            else:
                kappa = 0.0
            dv = prof.max_accel * dt
            v_n = v - math.copysign(min(abs(v), dv), v)
            v_n = min(max(v_n, v_lo), prof.max_v)
            w_t = kappa * v_n
            w_n = min(max(w_t, w - prof.max_alpha * dt), w + prof.max_alpha * dt)
            w_n = min(max(w_n, -prof.max_omega), prof.max_omega)
            controls[k] = ((v_n - v) / dt, (w_n - w) / dt)
            traj[k + 1] = self._model.step(traj[k], controls[k])
            traj[k + 1, 3], traj[k + 1, 4] = v_n, w_n
        return float(traj[1, 3]), float(traj[1, 4]), traj, controls

    def step(self, observation: MPCObservation) -> MPCResult:
        """One control step: observe, solve, check, command (module docstring)."""
        t_start = time.perf_counter()
        s, prof, N, dt = self.settings, self.profile, self.settings.N, self.settings.dt
        obs = observation
        state = obs.state
        v_lo, v_hi = self.ocp.v_bounds
        x0 = np.empty(NX)
        x0[:5] = state
        x0[3] = min(max(state[3], v_lo), v_hi)
        x0[4] = min(max(state[4], -prof.max_omega), prof.max_omega)
        x0[5:] = self._u_prev
        dev = obs.deviation
        mode = "free" if dev is None else dev.mode
        allowed = dev.zone if (dev is not None and mode == "fallback") else None
        U_guess = np.zeros((N, NU))
        if self._U is not None:
            U_guess[:-1] = self._U[1:]                       # shifted previous plan
        X_guess = np.empty((N + 1, NX))
        X_guess[0] = x0
        X_guess[1:] = self._roll(x0, U_guess.T, copy=False)[0].T
        REF = reference_path(state, obs.goal, dev, s, prof)
        forecast = self._forecast(obs)
        ZP, H_guess, chosen = self._zone_parameters(forecast, X_guess, allowed, x0)
        PP, people = self._people_parameters(obs, X_guess, x0, REF)
        S_guess = None
        if self._S is not None:
            S_guess = np.empty_like(self._S)
            S_guess[:-1] = self._S[1:]
            S_guess[-1] = self._S[-1]
        U_lin = self._standstill_kick(U_guess, X_guess, REF)
        problem = StageProblem(x0, REF, ZP, X_guess, U_lin, H_guess, PP, S_guess)
        self.last_problem = problem
        sol = self.backend.solve(problem)
        over = sol.solve_time > s.budget
        zs = ps = 0.0
        slack_stage = None
        if sol.success and not over:
            v_cmd, w_cmd = float(sol.X[1, 3]), float(sol.X[1, 4])
            traj, controls = sol.X[:, :5].copy(), sol.U.copy()
            fallback, status, msg = False, sol.status, sol.message
            self._X, self._U = sol.X, sol.U
            S = np.zeros((N, NS)) if sol.S is None else np.maximum(np.asarray(sol.S), 0.0)
            self._S = S
            Smax = S.max(axis=0)
            zs, ps = float(Smax[0]), float(Smax[1])
            if max(zs, ps) > s.slack_tolerance:
                slack_stage = int(np.argmax(S.max(axis=1) > s.slack_tolerance)) + 1
                status = "relaxed"
                msg = (f"constraint could not be met: zone slack {zs:.3f} m, person slack "
                       f"{ps:.3f} m (first at stage {slack_stage}); {sol.message}")
        else:
            status = "time_budget" if sol.success else sol.status
            msg = (f"solve took {sol.solve_time * 1e3:.1f} ms > budget "
                   f"{s.budget * 1e3:.1f} ms" if sol.success else sol.message)
            v_cmd, w_cmd, traj, controls = self._braking(x0, state)
            fallback = True
            self._S = None
            if self._X is not None:  # keep following the previous plan on later failures
                self._X = np.vstack([self._X[1:], self._X[-1:]])
                self._U = np.vstack([self._U[1:], np.zeros((1, NU))])
        v_cmd, w_cmd, clipped = enforce_limits(v_cmd, w_cmd, float(state[3]), float(state[4]),
                                               prof, dt, v_lo)
        v0, w0 = float(x0[3]), float(x0[4])
        self._u_prev = np.array([
            min(max((v_cmd - v0) / dt, -prof.max_accel), prof.max_accel),
            min(max((w_cmd - w0) / dt, -prof.max_alpha), prof.max_alpha)])
        extras = {"zones": chosen, "people": people, "backend_status": sol.status,
                  "slack_stage": slack_stage}
        return MPCResult(v_cmd, w_cmd, traj, controls, status, self.backend_name,
                       sol.solve_time, time.perf_counter() - t_start, clipped, fallback, msg,
                       mode, sol.iterations, extras, zs, ps, slack_stage is None)


def __getattr__(name: str):
    if name == "Command":
        import warnings

        warnings.warn("comet_opt.solvers.mpc.Command is renamed MPCResult (0.2; the planners' "
                      "Command is comet_opt.core.planning.Command)", DeprecationWarning,
                      stacklevel=2)
        return MPCResult
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
