"""Unicycle MPC that carries out the CoMet deviation with smooth, limit-respecting commands.

:class:`MPCController` turns an :class:`MPCObservation` (robot state, goal, the CoMet
:class:`~comet_opt.solvers.problem.DeviationResult` and the freezing zones over the horizon)
into a :class:`Command` ``(v, omega)`` with :meth:`MPCController.step`. The optimal control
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

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from comet_opt.models.pedestrians import ZoneForecast
from comet_opt.models.profiles import RobotProfile, get_profile
from comet_opt.models.unicycle import Unicycle

from .mpc_nlp import NLP_BACKENDS, NLPBackend
from .mpc_ocp import (
    NREF,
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
from .problem import DeviationResult, Zone

__all__ = [
    "MPCSettings", "MPCWeights", "MPCObservation", "Command", "MPCController", "BACKENDS",
    "available_backends", "make_backend", "reference_path", "select_halfspaces",
    "enforce_limits", "StageProblem", "BackendSolution",
]

BACKENDS = NLP_BACKENDS + RTI_BACKENDS
#: Short names accepted by :func:`make_backend`.
ALIASES = {"sqpmethod": "sqpmethod-qrqp", "rti": "rti-daqp"}
_TAPER = 0.5        # m: progress reward fades out over the last metre of the path
_CLIP_TOL = 1e-6    # a command changed by more than this is reported as clipped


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


def make_backend(name: str, profile: RobotProfile, settings: MPCSettings):
    """Compile backend ``name`` for ``profile`` and ``settings`` (seconds for NLP backends)."""
    name = ALIASES.get(name, name)
    ocp = OCP(profile, settings)
    if name in NLP_BACKENDS:
        return NLPBackend(ocp, name)
    if name in RTI_BACKENDS:
        return RTIBackend(ocp, name)
    raise ValueError(f"backend: unknown {name!r}; available: {', '.join(available_backends())}")


def _vec(value, n: int, name: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: expected {n} numbers") from exc
    if arr.shape != (n,):
        raise ValueError(f"{name}: expected {n} numbers, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: values must be finite")
    return arr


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
    """

    state: np.ndarray
    goal: np.ndarray
    deviation: DeviationResult | None = None
    zones: ZoneForecast | Sequence = ()
    zone_velocities: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.state = _vec(self.state, 5, "state")
        self.goal = _vec(self.goal, 2, "goal")
        if self.deviation is not None and not isinstance(self.deviation, DeviationResult):
            raise ValueError("deviation: expected a DeviationResult or None")


@dataclass
class Command:
    """The controller's output for one step.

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
        ``iteration_limit``, ``infeasible``, ``time_limit``, ``numerical_error``, ``error``)
        or ``time_budget`` (solved too late).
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
    v_now = float(np.clip(v_now, v_lo - dv, profile.max_v + dv)) if math.isfinite(v_now) else 0.0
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
    c = np.asarray(state[:2], dtype=float)
    th, v0 = float(state[2]), max(float(state[3]), 0.0)
    goal = np.asarray(goal, dtype=float)
    v_pref = profile.max_v if settings.preferred_speed is None else \
        min(settings.preferred_speed, profile.max_v)
    a_ref = 0.5 * profile.max_accel
    mode = "free" if deviation is None else deviation.mode
    REF = np.zeros((NREF, N))
    if mode == "infeasible" or (mode == "free" and
                                float(np.hypot(*(goal - c))) <= settings.goal_tolerance):
        t = dt * np.arange(1, N + 1)
        tt = np.minimum(t, v0 / a_ref)
        s = v0 * tt - 0.5 * a_ref * tt * tt
        REF[0] = c[0] + s * math.cos(th)
        REF[1] = c[1] + s * math.sin(th)
        REF[5] = np.maximum(0.0, v0 - a_ref * t)
        return REF
    pts = [c]
    if mode in ("avoid", "fallback") and deviation.phi is not None:
        d = None
        if deviation.target is not None:
            d = np.asarray(deviation.target, dtype=float) - c
            L1 = float(np.hypot(*d))
            d = d / L1 if L1 > 1e-9 else None
        if d is None:  # no usable target: the deviated direction from the robot's heading
            L1 = 0.0
            d = np.array([math.cos(th + deviation.phi), math.sin(th + deviation.phi)])
        pts.append(c + max(L1, settings.deviation_length) * d)
    pts.append(goal)
    P = np.array(pts)
    seg = np.diff(P, axis=0)
    seg_len = np.hypot(seg[:, 0], seg[:, 1])
    keep = seg_len > 1e-9
    if not keep.any():
        REF[0], REF[1] = c[0], c[1]
        return REF
    P = np.vstack([P[:1], P[1:][keep]])
    seg, seg_len = seg[keep], seg_len[keep]
    cum = np.concatenate([[0.0], np.cumsum(seg_len)])
    L = float(cum[-1])
    s_k = np.empty(N)
    v_k = np.empty(N)
    s, v = 0.0, v0
    for k in range(N):
        v = min(v_pref, v + a_ref * dt, math.sqrt(max(0.0, 2.0 * a_ref * (L - s))))
        s = min(L, s + v * dt)
        s_k[k], v_k[k] = s, v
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
    points : ndarray (K, 2)
        Warm-start positions ``p_k``.
    A, b, V, W : ndarray (K, M, E, ...)
        Zone half-spaces and edges at the same stages (:class:`ZoneForecast` layout).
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
    """
    P = np.asarray(points, dtype=float)
    s = np.einsum("kmei,ki->kme", A, P) - b
    iface = s.argmax(axis=2)
    smax = np.take_along_axis(s, iface[..., None], axis=2)[..., 0]
    D = W - V
    rel = P[:, None, None, :] - V
    dd = np.einsum("kmei,kmei->kme", D, D)
    t = np.clip(np.einsum("kmei,kmei->kme", rel, D) / np.maximum(dd, 1e-18), 0.0, 1.0)
    Q = V + t[..., None] * D
    d2 = np.einsum("kmei,kmei->kme", P[:, None, None, :] - Q, P[:, None, None, :] - Q)
    ie = d2.argmin(axis=2)
    q = np.take_along_axis(Q, ie[..., None, None], axis=2)[:, :, 0, :]
    dist = np.sqrt(np.take_along_axis(d2, ie[..., None], axis=2)[..., 0])
    outside = (smax > 0.0) & (dist > 1e-9)
    n_face = np.take_along_axis(A, iface[..., None, None], axis=2)[:, :, 0, :]
    b_face = np.take_along_axis(b, iface[..., None], axis=2)[..., 0]
    with np.errstate(invalid="ignore", divide="ignore"):
        n_out = (P[:, None, :] - q) / dist[..., None]
    n = np.where(outside[..., None], n_out, n_face)
    c0 = np.where(outside, np.einsum("kmi,kmi->km", n_out, q), b_face)
    return n, c0 + margin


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
        self.ocp = OCP(self.profile, self.settings)
        self.backend = make_backend(self.backend_name, self.profile, self.settings)
        self._roll = BufferedFunction(rollout_function(self.ocp))
        self._model = Unicycle(self.settings.dt, self.settings.integrator)
        # Unused zone slots hold a tiny triangle far behind the robot (dual form only).
        tri = Zone(0.05 * np.array([[1.0, 0.0], [-0.5, 0.87], [-0.5, -0.87]]))
        self._dummy = (tri.A, tri.b, tri.vertices, np.roll(tri.vertices, -1, axis=0))
        #: The last problem handed to the backend (for comparisons against other backends).
        self.last_problem: StageProblem | None = None
        self.reset()

    def reset(self) -> None:
        """Forget the previous plan and control (next step starts cold)."""
        self._X: np.ndarray | None = None
        self._U: np.ndarray | None = None
        self._u_prev = np.zeros(NU)

    # -- parts of a step ----------------------------------------------------------------------
    def _forecast(self, obs: MPCObservation) -> ZoneForecast | None:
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
                    else obs.zone_velocities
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
        """``ZP`` (rows, N), ``H_guess`` (N, 3M) and the constrained zone indices."""
        s, N, M = self.settings, self.settings.N, self.settings.max_zones
        dual = s.formulation == "dual"
        nv = s.max_vertices
        back = x0[:2] - 100.0 * np.array([math.cos(x0[2]), math.sin(x0[2])])
        chosen: list[int] = []
        if f is not None and M > 0:
            cand = [j for j in range(f.n_zones) if j != allowed and f.active[1:, j].any()]
            if cand:
                d0 = f.signed_distance(0, x0[None, :2])[0]
                d0 = np.where(np.isfinite(d0), d0, 1e9)
                chosen = sorted(cand, key=lambda j: (d0[j], j))[:M]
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
        if not dual:
            zp = np.concatenate([n, (c0 + s.zone_margin)[..., None]], axis=2)  # (N, M, 3)
            zp[~used] = (0.0, 0.0, -1.0)
            return zp.reshape(N, 3 * M).T.copy(), H_guess, chosen
        if E > nv:
            verts = _outer_polygon(V, nv)
        else:
            verts = np.concatenate([V, np.repeat(V[:, :, :1], nv - E, axis=2)], axis=2)
        return verts.reshape(N, 2 * nv * M).T.copy(), H_guess, chosen

    def _braking(self, x0: np.ndarray, state: np.ndarray):
        """Decelerate at ``max_accel`` along the previous plan's curvature (``fallback``)."""
        prof, N, dt = self.profile, self.settings.N, self.settings.dt
        v_lo = max(self.settings.v_min, -prof.max_v)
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

    def step(self, observation: MPCObservation) -> Command:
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
        if self._U is not None:
            U_guess = np.vstack([self._U[1:], np.zeros((1, NU))])
        else:
            U_guess = np.zeros((N, NU))
        X_guess = np.vstack([x0[None], self._roll(x0, U_guess.T)[0].T])
        REF = reference_path(state, obs.goal, dev, s, prof)
        forecast = self._forecast(obs)
        ZP, H_guess, chosen = self._zone_parameters(forecast, X_guess, allowed, x0)
        problem = StageProblem(x0, REF, ZP, X_guess, U_guess, H_guess)
        self.last_problem = problem
        sol = self.backend.solve(problem)
        over = sol.solve_time > s.budget
        if sol.success and not over:
            v_cmd, w_cmd = float(sol.X[1, 3]), float(sol.X[1, 4])
            traj, controls = sol.X[:, :5].copy(), sol.U.copy()
            fallback, status, msg = False, sol.status, sol.message
            self._X, self._U = sol.X, sol.U
        else:
            status = "time_budget" if sol.success else sol.status
            msg = (f"solve took {sol.solve_time * 1e3:.1f} ms > budget "
                   f"{s.budget * 1e3:.1f} ms" if sol.success else sol.message)
            v_cmd, w_cmd, traj, controls = self._braking(x0, state)
            fallback = True
            if self._X is not None:  # keep following the previous plan on later failures
                self._X = np.vstack([self._X[1:], self._X[-1:]])
                self._U = np.vstack([self._U[1:], np.zeros((1, NU))])
        v_cmd, w_cmd, clipped = enforce_limits(v_cmd, w_cmd, float(state[3]), float(state[4]),
                                               prof, dt, v_lo)
        self._u_prev = np.array([
            min(max((v_cmd - x0[3]) / dt, -prof.max_accel), prof.max_accel),
            min(max((w_cmd - x0[4]) / dt, -prof.max_alpha), prof.max_alpha)])
        return Command(v_cmd, w_cmd, traj, controls, status, self.backend_name,
                       sol.solve_time, time.perf_counter() - t_start, clipped, fallback, msg,
                       mode, sol.iterations, {"zones": chosen})
