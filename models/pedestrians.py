"""Constant-velocity pedestrian prediction over an MPC horizon (issue 4, "Models").

Every person keeps their current ground velocity. At MPC stage ``k`` (time ``t_k = k dt``) the
predicted freezing zone of a group is the zone of eq. 14 built from the members' positions at
``lead_time + t_k``:

* CoMet (eq. 13): every member moves with the **group's mean velocity** ``v_avg``, so a group's
  zone translates rigidly by ``v_avg dt`` per stage;
* Frozone (eq. 1 with eq. 13's per-person form): every member moves with **their own**
  velocity, so the hull may change shape from stage to stage.

``lead_time`` defaults to ``params.t_h``: the stage-0 zones are then exactly the planner's PFZs
(:func:`comet_opt.method.freezing_zone.group_zone`, the PFZs of eq. 14), in the same order, so a
``DeviationResult.zone`` index names the same zone at every stage. ``lead_time=0`` gives the
zones the people occupy at ``t_k`` themselves. Inflation follows SPEC §5.

:class:`ZoneForecast` packs zones per stage into padded arrays (half-spaces ``A z <= b`` and
edges) for the vectorised geometry of the MPC; :meth:`ZoneForecast.translating` builds one from
the current zones and their velocities without re-computing hulls (fast path).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from comet_opt.core.params import CometParams
from comet_opt.core.problem import Zone, inflate
from comet_opt.core.types import Group, Person

__all__ = ["predict_positions", "predict_zones", "ZoneForecast", "METHODS"]

METHODS = ("comet", "frozone")


def _as_group(g) -> Group:
    if isinstance(g, Group):
        return g
    members = tuple(g)
    if not members or not all(isinstance(p, Person) for p in members):
        raise ValueError("groups: each group must be a Group or a non-empty list of Person")
    return Group(members)


def predict_positions(group: Group | Sequence[Person], t: float,
                      method: str = "comet") -> np.ndarray:
    """Member positions at time ``t`` (s), shape ``(n, 2)`` (eq. 13).

    ``comet``: ``p_i + v_avg t``; ``frozone``: ``p_i + v_i t``.
    """
    g = _as_group(group)
    if method == "comet":
        return g.positions + g.mean_velocity * t
    if method == "frozone":
        return g.positions + g.velocities * t
    raise ValueError(f"method: must be one of {METHODS}, got {method!r}")


def predict_zones(groups: Sequence[Group | Sequence[Person]], n_stages: int, dt: float,
                  params: CometParams | None = None, method: str = "comet",
                  cohesions: Sequence[float | None] | None = None,
                  lead_time: float | None = None) -> list[list[Zone]]:
    """Zones predicted at every stage ``k = 0 .. n_stages`` of a horizon.

    Parameters
    ----------
    groups : sequence of Group (or of lists of Person)
        The potentially freezing groups, in the order of the deviation problem's zones.
    n_stages : int
        Horizon ``N``; ``N + 1`` stages are returned (``k = 0`` is now).
    dt : float
        Stage step (s).
    params : CometParams
        Inflation (SPEC §5) and the default ``lead_time = t_h``.
    method : {"comet", "frozone"}
        Group mean velocity (CoMet) or each person's own velocity (Frozone).
    cohesions : sequence of float or None
        ``C_tot`` per group for the zones (``None``: an individual's zone).
    lead_time : float
        Prediction offset of stage 0 (s); default ``params.t_h``.

    Returns
    -------
    list of list of Zone
        ``zones[k][j]``: zone of group ``j`` at time ``k dt``.
    """
    params = CometParams() if params is None else params
    if method not in METHODS:
        raise ValueError(f"method: must be one of {METHODS}, got {method!r}")
    if int(n_stages) != n_stages or n_stages < 0:
        raise ValueError(f"n_stages: must be an integer >= 0, got {n_stages!r}")
    if not np.isfinite(dt) or dt <= 0:
        raise ValueError(f"dt: must be a finite number > 0, got {dt!r}")
    gs = [_as_group(g) for g in groups]
    cohesions = [None] * len(gs) if cohesions is None else list(cohesions)
    if len(cohesions) != len(gs):
        raise ValueError("cohesions: must have one entry per group")
    t0 = params.t_h if lead_time is None else float(lead_time)
    return [[inflate(predict_positions(g, t0 + k * dt, method), params, c)
             for g, c in zip(gs, cohesions, strict=True)] for k in range(int(n_stages) + 1)]


@dataclass(frozen=True)
class ZoneForecast:
    """Zones per stage as padded arrays (``S`` stages, ``M`` zones, ``E`` edges).

    Attributes
    ----------
    A : ndarray (S, M, E, 2)
        Unit outward normals; padding repeats the first edge.
    b : ndarray (S, M, E)
        Offsets: zone ``j`` at stage ``k`` is ``{z : A[k, j] z <= b[k, j]}``.
    V, W : ndarray (S, M, E, 2)
        Start and end vertex of every edge (padding: degenerate edges at the first vertex).
    active : ndarray (S, M) of bool
        False for zones without interior (they block nothing, SPEC §6).
    cohesion : tuple of float or None
        Per zone.
    """

    A: np.ndarray
    b: np.ndarray
    V: np.ndarray
    W: np.ndarray
    active: np.ndarray
    cohesion: tuple

    @property
    def n_stages(self) -> int:
        return self.A.shape[0]

    @property
    def n_zones(self) -> int:
        return self.A.shape[1]

    @classmethod
    def from_zones(cls, stages: Sequence[Sequence[Zone]]) -> ZoneForecast:
        """Pack ``stages[k][j]`` (every stage must list the same number of zones)."""
        S = len(stages)
        M = len(stages[0]) if S else 0
        for k, zs in enumerate(stages):
            if len(zs) != M:
                raise ValueError(f"zones[{k}]: expected {M} zones like stage 0, got {len(zs)}")
        flat = [z for zs in stages for z in zs]
        m = np.array([z.A.shape[0] if z.has_interior else 0 for z in flat], dtype=int)
        E = max(int(m.max()) if m.size else 0, 3)
        A = np.zeros((S * M, E, 2))
        b = np.full((S * M, E), -1.0)
        V = np.zeros((S * M, E, 2))
        W = np.zeros((S * M, E, 2))
        active = m > 0
        if active.any():
            # One gather for every zone: edge e of zone j is row off_j + e of the stacked
            # arrays; padding repeats edge 0 (normal, offset) and vertex 0 (degenerate edge).
            live = [z for z, a in zip(flat, active, strict=True) if a]
            mm = m[active]
            off = np.concatenate([[0], np.cumsum(mm)[:-1]])
            e = np.arange(E)[None, :]
            inside = e < mm[:, None]
            src = off[:, None] + np.where(inside, e, 0)
            nxt = off[:, None] + np.where(inside, (e + 1) % mm[:, None], 0)
            Acat = np.concatenate([z.A for z in live])
            bcat = np.concatenate([z.b for z in live])
            Vcat = np.concatenate([z.vertices for z in live])
            A[active] = Acat[src]
            b[active] = bcat[src]
            V[active] = Vcat[src]
            W[active] = Vcat[nxt]
        A = A.reshape(S, M, E, 2)
        b = b.reshape(S, M, E)
        V = V.reshape(S, M, E, 2)
        W = W.reshape(S, M, E, 2)
        active = active.reshape(S, M)
        coh = tuple(z.cohesion for z in stages[0]) if S else ()
        return cls(A, b, V, W, active, coh)

    @classmethod
    def translating(cls, zones: Sequence[Zone], velocities, n_stages: int,
                    dt: float) -> ZoneForecast:
        """Zones that move rigidly with ``velocities[j]`` (m/s): the CoMet prediction."""
        base = cls.from_zones([list(zones)])
        M = len(zones)
        vel = np.asarray(velocities, dtype=float).reshape(M, 2) if M else np.zeros((0, 2))
        if not np.all(np.isfinite(vel)):
            raise ValueError("zone_velocities: values must be finite")
        t = np.arange(int(n_stages) + 1) * float(dt)
        shift = t[:, None, None, None] * vel[None, :, None, :]          # (S, M, 1, 2)
        A = np.broadcast_to(base.A, (t.size,) + base.A.shape[1:]).copy()
        Av = base.A[0, :, :, 0] * vel[:, None, 0] + base.A[0, :, :, 1] * vel[:, None, 1]
        b = base.b + t[:, None, None] * Av[None]                      # a . (z + v t) <= b
        V = base.V + shift
        W = base.W + shift
        active = np.broadcast_to(base.active, (t.size, M)).copy()
        return cls(A, b, V, W, active, base.cohesion)

    def stage(self, k: int) -> list[Zone]:
        """Zones of stage ``k`` as :class:`Zone` objects (inactive ones as points)."""
        out = []
        for j in range(self.n_zones):
            pts = self.V[k, j] if self.active[k, j] else self.V[k, j, :1]
            out.append(Zone(pts, self.cohesion[j]))
        return out

    def signed_distance(self, k: int, points) -> np.ndarray:
        """``max_e (A z - b)`` per zone for ``points`` (P, 2) at stage ``k``: shape (P, M).

        Negative inside a zone (the depth bound), positive outside (a lower bound of the
        distance); inactive zones give ``+inf``.
        """
        P = np.asarray(points, dtype=float).reshape(-1, 2)
        s = np.einsum("mei,pi->pme", self.A[k], P) - self.b[k][None]
        d = s.max(axis=2)
        d[:, ~self.active[k]] = np.inf
        return d
