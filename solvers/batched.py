"""The exact deviation solver for many problems at once, vectorised with numpy.

Same algorithm as :mod:`comet_opt.solvers.exact` (SPEC §6): cut angles in closed form,
admissibility tested at ``phi = 0``, at the goal direction and at every cut, the best admissible
candidate kept (ties: smaller ``|phi|``, then ``phi > 0``), modes tried in order. Problems are
packed into fixed-size arrays: every problem in a batch has ``Z`` zone slots of ``E`` edges
(shorter zones repeat their last half-space, which changes nothing; missing zones are masked).

>>> import numpy as np
>>> from comet_opt.solvers import DeviationProblem, Zone
>>> p = DeviationProblem([0, 0], [0.5, 0], [8, 1], 2.0,
...                      (Zone([[0.5, -3], [3, -3], [3, 3], [0.5, 3]], 4.2),))
>>> out = solve_batch(pack_batch([p]))
>>> MODE_NAMES[out.mode[0]], round(float(np.degrees(out.phi[0])), 6)
('avoid', 60.0)
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from comet_opt.core.problem import DeviationProblem, DeviationResult

__all__ = ["MODE_NAMES", "PackedBatch", "BatchResult", "pack_batch", "solve_batch",
           "solve_many", "solve"]

#: Mode codes of :class:`BatchResult`.
MODE_NAMES = ("free", "avoid", "fallback", "infeasible")
_FREE, _AVOID, _FALLBACK, _INFEASIBLE = range(4)


@dataclass(frozen=True)
class PackedBatch:
    """``B`` problems as arrays (see the module docstring for the padding)."""

    c: np.ndarray          # (B, 2)
    v: np.ndarray          # (B, 2)
    g: np.ndarray          # (B, 2)
    h: np.ndarray          # (B,)
    A: np.ndarray          # (B, Z, E, 2)
    b: np.ndarray          # (B, Z, E)
    V: np.ndarray          # (B, Z, E, 2) edge starts
    W: np.ndarray          # (B, Z, E, 2) edge ends
    valid: np.ndarray      # (B, Z) the slot holds a zone with interior
    cohesion: np.ndarray   # (B, Z) nan for individuals and empty slots
    cap: np.ndarray        # (B,) fallback_max_cohesion
    path: bool             # constraint mode of the whole batch
    scale: np.ndarray      # (B,) length scale for tolerances

    @property
    def size(self) -> int:
        return self.c.shape[0]


@dataclass(frozen=True)
class BatchResult:
    """Per-problem answers: ``mode`` codes (see :data:`MODE_NAMES`), ``phi`` (nan when
    infeasible), ``objective``, ``zone`` (-1 unless fallback)."""

    mode: np.ndarray
    phi: np.ndarray
    objective: np.ndarray
    zone: np.ndarray


def pack_batch(problems: Sequence[DeviationProblem]) -> PackedBatch:
    """Pack problems of one constraint mode into arrays."""
    if not problems:
        raise ValueError("problems: empty batch")
    modes = {p.constraint for p in problems}
    if len(modes) != 1:
        raise ValueError("problems: a batch must share one constraint mode")
    B = len(problems)
    Z = max(1, max(len(p.zones) for p in problems))
    E = max([3] + [z.A.shape[0] for p in problems for z in p.zones])
    A = np.zeros((B, Z, E, 2))
    b = np.ones((B, Z, E))
    V = np.zeros((B, Z, E, 2))
    W = np.zeros((B, Z, E, 2))
    valid = np.zeros((B, Z), bool)
    coh = np.full((B, Z), np.nan)
    for i, p in enumerate(problems):
        for k, z in enumerate(p.zones):
            if not z.has_interior:
                continue
            n = z.A.shape[0]
            idx = np.minimum(np.arange(E), n - 1)
            A[i, k] = z.A[idx]
            b[i, k] = z.b[idx]
            V[i, k] = z.vertices[idx]
            W[i, k] = np.roll(z.vertices, -1, axis=0)[idx]
            valid[i, k] = True
            if z.cohesion is not None:
                coh[i, k] = z.cohesion
    return PackedBatch(
        np.array([p.position for p in problems]), np.array([p.velocity for p in problems]),
        np.array([p.goal for p in problems]), np.array([p.horizon for p in problems]),
        A, b, V, W, valid, coh, np.array([p.fallback_max_cohesion for p in problems]),
        modes.pop() == "path", np.array([p.scale for p in problems]))


def _wrap(a):
    w = np.mod(a + np.pi, 2 * np.pi) - np.pi
    return np.where(w == -np.pi, np.pi, w)


def _pick(phis, ok, phi_g, has_goal):
    """Best admissible column per row; returns (found, index)."""
    dist = np.where(has_goal[:, None], np.abs(_wrap(phis - phi_g[:, None])), 0.0)
    dist = np.where(ok, dist, np.inf)
    best = dist.min(axis=1)
    near = ok & (dist <= best[:, None] + 1e-12)
    key = np.where(near, np.round(np.abs(phis), 12) - 1e-13 * (phis > 0), np.inf)
    return np.isfinite(best), np.argmin(key, axis=1)


def _membership(A, b, c, r, U, path, tol):
    """Blocked (in the batch's mode) and closed-inside flags, ``(B, Z, T)``, of the targets in
    directions ``U`` (B, T, 2) for zones ``A`` (B, Z, E, 2), ``b`` (B, Z, E)."""
    Px = (c[:, 0:1] + r[:, None] * U[..., 0])[:, None, None, :]       # (B, 1, 1, T)
    Py = (c[:, 1:2] + r[:, None] * U[..., 1])[:, None, None, :]
    S = A[..., 0, None] * Px
    S += A[..., 1, None] * Py
    S -= b[..., None]
    Smax = S.max(axis=2)                                              # (B, Z, T)
    inside = Smax <= tol[:, None, None]
    if not path:
        return Smax < -tol[:, None, None], inside
    num = (b - np.einsum("bzek,bk->bze", A, c))[..., None]           # (B, Z, E, 1)
    den = A[..., 0, None] * U[:, None, None, :, 0]
    den += A[..., 1, None] * U[:, None, None, :, 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = num / den
    up = np.where(den > 1e-15, ratio, np.inf).min(axis=2)
    lo = np.where(den < -1e-15, ratio, -np.inf).max(axis=2)
    bad = ((np.abs(den) <= 1e-15) & (num <= tol[:, None, None, None])).any(axis=2)
    Uc = np.minimum(up, r[:, None, None])
    Lc = np.maximum(lo, 0.0)
    return (Uc - Lc > tol[:, None, None]) & ~bad, inside


def solve_batch(batch: PackedBatch) -> BatchResult:
    """Solve every problem of ``batch`` exactly (vectorised over problems)."""
    c, v, g = batch.c, batch.v, batch.g
    B = batch.size
    r = np.hypot(v[:, 0], v[:, 1]) * batch.h                          # (B,)
    alpha0 = np.arctan2(v[:, 1], v[:, 0])
    dg = g - c
    has_goal = np.hypot(dg[:, 0], dg[:, 1]) > 1e-12
    phi_g = _wrap(np.arctan2(dg[:, 1], dg[:, 0]) - alpha0)
    tol = 1e-9 * batch.scale
    # cuts: circle against every edge (a quadratic in the edge parameter)
    rel = batch.V - c[:, None, None, :]
    e = batch.W - batch.V
    qa = np.einsum("bzek,bzek->bze", e, e)
    qb = np.einsum("bzek,bzek->bze", e, rel)
    d2 = np.einsum("bzek,bzek->bze", rel, rel)
    qc = d2 - (r * r)[:, None, None]
    disc = qb * qb - qa * qc
    sq = np.sqrt(np.maximum(disc, 0.0))
    ok = (disc >= -1e-12 * qa * (r * r)[:, None, None]) & batch.valid[..., None]
    parts = []
    has_cut = np.zeros(batch.valid.shape, bool)                       # (B, Z)
    for sign in (-1.0, 1.0):
        t = (-qb + sign * sq) / np.where(qa > 0, qa, 1.0)
        m = ok & (t >= -1e-12) & (t <= 1 + 1e-12)
        has_cut |= m.any(axis=2)
        P = rel + t[..., None] * e
        parts.append(np.where(m, np.arctan2(P[..., 1], P[..., 0]), np.nan).reshape(B, -1))
    if batch.path:
        m = batch.valid[..., None] & (d2 <= (r * r)[:, None, None] * (1 + 1e-12)) & (d2 > 1e-24)
        has_cut |= m.any(axis=2)
        parts.append(np.where(m, np.arctan2(rel[..., 1], rel[..., 0]), np.nan).reshape(B, -1))
    cuts = np.concatenate(parts, axis=1)
    # compact: move the real cuts to the front and drop the columns no problem uses
    valid_cut = np.isfinite(cuts)
    k_max = int(valid_cut.sum(axis=1).max()) if cuts.size else 0
    if k_max < cuts.shape[1]:
        order = np.argsort(~valid_cut, axis=1, kind="stable")[:, :k_max]
        cuts = np.take_along_axis(cuts, order, axis=1)
    cuts = _wrap(cuts - alpha0[:, None])
    phis = np.concatenate([np.zeros((B, 1)), np.where(has_goal, phi_g, 0.0)[:, None], cuts],
                          axis=1)                                     # (B, T)
    finite = np.isfinite(phis)
    phis = np.where(finite, phis, 0.0)
    a = alpha0[:, None] + phis
    U = np.stack([np.cos(a), np.sin(a)], axis=-1)                     # (B, T, 2)
    # A zone without cuts is in one state on the whole circle: test it at phi = 0 only, and
    # give the full (zone x edge x test point) evaluation to the zones with cuts.
    blocked0, inside0 = _membership(batch.A, batch.b, c, r, U[:, :1], batch.path, tol)
    blocked = np.repeat(blocked0 & batch.valid[..., None], phis.shape[1], axis=2)
    inside = np.repeat(inside0 & batch.valid[..., None], phis.shape[1], axis=2)
    z_cut = int(has_cut.sum(axis=1).max()) if has_cut.size else 0
    if z_cut:
        zsel = np.argsort(~has_cut, axis=1, kind="stable")[:, :z_cut]   # (B, Zc)
        A_c = np.take_along_axis(batch.A, zsel[:, :, None, None], axis=1)
        b_c = np.take_along_axis(batch.b, zsel[:, :, None], axis=1)
        bl_c, in_c = _membership(A_c, b_c, c, r, U, batch.path, tol)
        ok_c = np.take_along_axis(batch.valid, zsel, axis=1)[..., None]
        np.put_along_axis(blocked, zsel[:, :, None], bl_c & ok_c, axis=1)
        np.put_along_axis(inside, zsel[:, :, None], in_c & ok_c, axis=1)
    nblocked = blocked.sum(axis=1)                                    # (B, T)
    mode = np.full(B, _INFEASIBLE)
    pick = np.zeros(B, int)
    zone = np.full(B, -1)
    free0 = nblocked[:, 0] == 0
    mode[free0] = _FREE
    found, idx = _pick(phis, (nblocked == 0) & finite, phi_g, has_goal)
    sel = ~free0 & found
    mode[sel] = _AVOID
    pick[sel] = idx[sel]
    pending = ~free0 & ~found
    if pending.any():
        coh = np.where(batch.valid & (batch.cohesion <= batch.cap[:, None]), batch.cohesion,
                       np.nan)
        key = np.where(np.isnan(coh), np.inf, coh)
        order = np.argsort(key, axis=1, kind="stable")                # ties: lower index
        rows = np.arange(B)
        for j in range(order.shape[1]):
            m = order[:, j]
            cand = pending & np.isfinite(key[rows, m])
            if not cand.any():
                continue
            others = nblocked - blocked[rows, m, :] > 0
            feas = inside[rows, m, :] & ~others & finite & cand[:, None]
            f, ix = _pick(phis, feas, phi_g, has_goal)
            sel = cand & f
            mode[sel] = _FALLBACK
            pick[sel] = ix[sel]
            zone[sel] = m[sel]
            pending &= ~sel
    phi = np.where(mode == _INFEASIBLE, np.nan, phis[np.arange(B), pick])
    phi = np.where(mode == _FREE, 0.0, phi)
    ang = alpha0 + phi
    tgt = c + r[:, None] * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    obj = np.hypot(*(tgt - g).T)
    return BatchResult(mode, phi, obj, zone)


def solve_many(problems: Sequence[DeviationProblem], chunk: int = 512
               ) -> list[DeviationResult]:
    """Solve a list of problems in chunks; results as :class:`DeviationResult` objects."""
    groups: dict[str, list[int]] = {}
    for i, p in enumerate(problems):
        groups.setdefault(p.constraint, []).append(i)
    results: list[DeviationResult | None] = [None] * len(problems)
    for idxs in groups.values():
        for s in range(0, len(idxs), chunk):
            part = idxs[s:s + chunk]
            res = solve_batch(pack_batch([problems[i] for i in part]))
            for j, i in enumerate(part):
                m = MODE_NAMES[int(res.mode[j])]
                if m == "infeasible":
                    results[i] = DeviationResult(m, None, None, None, None, None,
                                                 solver="batched", status="infeasible")
                    continue
                phi = float(res.phi[j])
                results[i] = DeviationResult(
                    m, phi, problems[i].point(phi), int(res.zone[j]) if m == "fallback"
                    else None, float(res.objective[j]), None, solver="batched")
    return [r for r in results if r is not None]


def solve(problem: DeviationProblem) -> DeviationResult:
    """One problem through the batched code path (registered as ``batched``)."""
    import time

    t0 = time.perf_counter()
    res = solve_many([problem])[0]
    res.solve_time = time.perf_counter() - t0
    return res
