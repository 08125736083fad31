"""The batched exact deviation solver in torch (extra ``[torch]``): GPU when present, else CPU.

The same algorithm, padding and tolerances as the numpy version
:func:`comet_opt.solvers.batched.solve_batch` (SPEC §6): for every problem of the batch the
cut angles of the circle ``p(phi) = c + R(phi) v_rob t_h`` against every zone edge are computed
in closed form, admissibility is tested at ``phi = 0``, at the goal direction and at every cut,
and the best admissible candidate is kept (ties: smaller ``|phi|``, then ``phi > 0``), with the
modes ``free``, ``avoid`` (eqs. 15-16), ``fallback`` (eqs. 17-18, candidates in ascending
cohesion) and ``infeasible`` tried in order. Everything runs in float64 so the answers agree
with numpy's to rounding; :func:`compare_with_numpy` measures that agreement.

Batches are packed by :func:`comet_opt.solvers.batched.pack_batch` (numpy) and moved to the
device once; :func:`solve_batch_torch` then runs without Python loops over problems.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from comet_opt.core.problem import DeviationProblem, DeviationResult

from .batched import MODE_NAMES, BatchResult, PackedBatch, pack_batch

__all__ = ["default_device", "solve_batch_torch", "solve_many_torch", "solve",
           "compare_with_numpy", "Agreement"]

_FREE, _AVOID, _FALLBACK, _INFEASIBLE = range(4)


def default_device() -> torch.device:
    """``cuda`` when a GPU is visible to torch, else ``cpu``."""
    return torch.device("cuda" if torch.cuda.is_available() else "cpu")


def _wrap(a: torch.Tensor) -> torch.Tensor:
    """Wrap to (-pi, pi] (SPEC §1)."""
    w = torch.remainder(a + torch.pi, 2 * torch.pi) - torch.pi
    return torch.where(w == -torch.pi, torch.full_like(w, torch.pi), w)


def _pick(phis, ok, phi_g, has_goal):
    """Best admissible column per row: nearest the goal direction, then smaller ``|phi|``,
    then ``phi > 0`` (SPEC §6). Returns (found, index)."""
    dist = torch.where(has_goal[:, None], torch.abs(_wrap(phis - phi_g[:, None])),
                       torch.zeros_like(phis))
    inf = torch.full_like(dist, torch.inf)
    dist = torch.where(ok, dist, inf)
    best = dist.min(dim=1).values
    near = ok & (dist <= best[:, None] + 1e-12)
    key = torch.where(near, torch.round(torch.abs(phis), decimals=12)
                      - 1e-13 * (phis > 0).to(phis.dtype), inf)
    return torch.isfinite(best), torch.argmin(key, dim=1)


def _tensors(batch: PackedBatch, device: torch.device) -> dict[str, torch.Tensor]:
    f = {"dtype": torch.float64, "device": device}
    return {
        "c": torch.as_tensor(batch.c, **f), "v": torch.as_tensor(batch.v, **f),
        "g": torch.as_tensor(batch.g, **f), "h": torch.as_tensor(batch.h, **f),
        "A": torch.as_tensor(batch.A, **f), "b": torch.as_tensor(batch.b, **f),
        "V": torch.as_tensor(batch.V, **f), "W": torch.as_tensor(batch.W, **f),
        "valid": torch.as_tensor(batch.valid, device=device),
        "cohesion": torch.as_tensor(batch.cohesion, **f), "cap": torch.as_tensor(batch.cap, **f),
        "scale": torch.as_tensor(batch.scale, **f),
    }


@torch.no_grad()
def solve_batch_torch(batch: PackedBatch, device: torch.device | str | None = None
                      ) -> BatchResult:
    """Solve every problem of ``batch`` exactly on ``device`` (default :func:`default_device`).

    Returns the numpy :class:`~comet_opt.solvers.batched.BatchResult` (on the host).
    """
    dev = default_device() if device is None else torch.device(device)
    T_ = _tensors(batch, dev)
    c, v, g = T_["c"], T_["v"], T_["g"]
    valid = T_["valid"]
    B = c.shape[0]
    r = torch.hypot(v[:, 0], v[:, 1]) * T_["h"]                          # (B,) radius
    alpha0 = torch.atan2(v[:, 1], v[:, 0])                               # heading of v_rob
    dg = g - c
    has_goal = torch.hypot(dg[:, 0], dg[:, 1]) > 1e-12
    phi_g = _wrap(torch.atan2(dg[:, 1], dg[:, 0]) - alpha0)
    tol = 1e-9 * T_["scale"]
    # cut angles: the circle against every edge, |rel + t e|^2 = r^2 for t in [0, 1]
    rel = T_["V"] - c[:, None, None, :]
    e = T_["W"] - T_["V"]
    qa = torch.einsum("bzek,bzek->bze", e, e)
    qb = torch.einsum("bzek,bzek->bze", e, rel)
    d2 = torch.einsum("bzek,bzek->bze", rel, rel)
    r2 = (r * r)[:, None, None]
    qc = d2 - r2
    disc = qb * qb - qa * qc
    sq = torch.sqrt(torch.clamp(disc, min=0.0))
    ok = (disc >= -1e-12 * qa * r2) & valid[..., None]
    nan = torch.tensor(torch.nan, dtype=torch.float64, device=dev)
    parts = []
    for sign in (-1.0, 1.0):
        t = (-qb + sign * sq) / torch.where(qa > 0, qa, torch.ones_like(qa))
        m = ok & (t >= -1e-12) & (t <= 1 + 1e-12)
        P = rel + t[..., None] * e
        parts.append(torch.where(m, torch.atan2(P[..., 1], P[..., 0]), nan).reshape(B, -1))
    if batch.path:                         # path mode: vertices inside the disk bound shadows
        m = valid[..., None] & (d2 <= r2 * (1 + 1e-12)) & (d2 > 1e-24)
        parts.append(torch.where(m, torch.atan2(rel[..., 1], rel[..., 0]), nan).reshape(B, -1))
    cuts = torch.cat(parts, dim=1)
    # compact: the real cuts to the front, drop the columns no problem of the batch uses
    valid_cut = torch.isfinite(cuts)
    k_max = int(valid_cut.sum(dim=1).max()) if cuts.numel() else 0
    if k_max < cuts.shape[1]:
        order = torch.sort((~valid_cut).to(torch.int8), dim=1, stable=True).indices[:, :k_max]
        cuts = torch.gather(cuts, 1, order)
    cuts = _wrap(cuts - alpha0[:, None])
    phis = torch.cat([torch.zeros((B, 1), dtype=torch.float64, device=dev),
                      torch.where(has_goal, phi_g, torch.zeros_like(phi_g))[:, None], cuts],
                     dim=1)                                              # (B, T) candidates
    finite = torch.isfinite(phis)
    phis = torch.where(finite, phis, torch.zeros_like(phis))
    a = alpha0[:, None] + phis
    U = torch.stack([torch.cos(a), torch.sin(a)], dim=-1)                # (B, T, 2)
    A = T_["A"]
    Px = (c[:, 0:1] + r[:, None] * U[..., 0])[:, None, None, :]          # (B, 1, 1, T)
    Py = (c[:, 1:2] + r[:, None] * U[..., 1])[:, None, None, :]
    S = A[..., 0, None] * Px
    S += A[..., 1, None] * Py
    S -= T_["b"][..., None]
    Smax = S.max(dim=2).values                                           # (B, Z, T)
    tz = tol[:, None, None]
    inside = (Smax <= tz) & valid[..., None]
    if not batch.path:
        blocked = (Smax < -tz) & valid[..., None]                        # open interior
    else:                      # the segment [c, p] meets the open zone: clip s in [0, r]
        num = (T_["b"] - torch.einsum("bzek,bk->bze", A, c))[..., None]
        den = A[..., 0, None] * U[:, None, None, :, 0]
        den += A[..., 1, None] * U[:, None, None, :, 1]
        ratio = num / den
        inf = torch.full_like(ratio, torch.inf)
        up = torch.where(den > 1e-15, ratio, inf).min(dim=2).values
        lo = torch.where(den < -1e-15, ratio, -inf).max(dim=2).values
        bad = ((torch.abs(den) <= 1e-15) & (num <= tol[:, None, None, None])).any(dim=2)
        Uc = torch.minimum(up, r[:, None, None])
        Lc = torch.clamp(lo, min=0.0)
        blocked = (Uc - Lc > tz) & ~bad & valid[..., None]
    nblocked = blocked.sum(dim=1)                                         # (B, T)
    mode = torch.full((B,), _INFEASIBLE, dtype=torch.int64, device=dev)
    pick = torch.zeros(B, dtype=torch.int64, device=dev)
    zone = torch.full((B,), -1, dtype=torch.int64, device=dev)
    free0 = nblocked[:, 0] == 0
    mode[free0] = _FREE
    found, idx = _pick(phis, (nblocked == 0) & finite, phi_g, has_goal)
    sel = ~free0 & found
    mode[sel] = _AVOID
    pick[sel] = idx[sel]
    pending = ~free0 & ~found
    if bool(pending.any()):
        coh = T_["cohesion"]
        cand_ok = valid & (coh <= T_["cap"][:, None])                      # nan compares False
        key = torch.where(cand_ok, coh, torch.full_like(coh, torch.inf))
        order = torch.sort(key, dim=1, stable=True).indices               # ties: lower index
        rows = torch.arange(B, device=dev)
        for j in range(order.shape[1]):
            m = order[:, j]
            cand = pending & torch.isfinite(key[rows, m])
            if not bool(cand.any()):
                continue
            others = (nblocked - blocked[rows, m, :].to(nblocked.dtype)) > 0
            feas = inside[rows, m, :] & ~others & finite & cand[:, None]
            f, ix = _pick(phis, feas, phi_g, has_goal)
            sel = cand & f
            mode[sel] = _FALLBACK
            pick[sel] = ix[sel]
            zone[sel] = m[sel]
            pending &= ~sel
    phi = phis[torch.arange(B, device=dev), pick]
    phi = torch.where(mode == _INFEASIBLE, nan, phi)
    phi = torch.where(mode == _FREE, torch.zeros_like(phi), phi)
    ang = alpha0 + phi
    tgt = c + r[:, None] * torch.stack([torch.cos(ang), torch.sin(ang)], dim=1)
    obj = torch.hypot(tgt[:, 0] - g[:, 0], tgt[:, 1] - g[:, 1])
    return BatchResult(mode.cpu().numpy(), phi.cpu().numpy(), obj.cpu().numpy(),
                       zone.cpu().numpy())


def _to_results(problems: Sequence[DeviationProblem], res: BatchResult, dt: float,
                name: str = "torch-batched") -> list[DeviationResult]:
    out = []
    for j, p in enumerate(problems):
        m = MODE_NAMES[int(res.mode[j])]
        if m == "infeasible":
            out.append(DeviationResult(m, None, None, None, None, None, solver=name,
                                       status="infeasible", solve_time=dt))
            continue
        phi = float(res.phi[j])
        out.append(DeviationResult(m, phi, p.point(phi),
                                   int(res.zone[j]) if m == "fallback" else None,
                                   float(res.objective[j]), None, solver=name, solve_time=dt))
    return out


def solve_many_torch(problems: Sequence[DeviationProblem], chunk: int = 4096,
                     device: torch.device | str | None = None) -> list[DeviationResult]:
    """Solve a list of problems in batches (one per constraint mode and chunk)."""
    results: list[DeviationResult | None] = [None] * len(problems)
    groups: dict[str, list[int]] = {}
    for i, p in enumerate(problems):
        groups.setdefault(p.constraint, []).append(i)
    for idxs in groups.values():
        for s in range(0, len(idxs), chunk):
            part = idxs[s:s + chunk]
            probs = [problems[i] for i in part]
            t0 = time.perf_counter()
            res = solve_batch_torch(pack_batch(probs), device)
            dt = (time.perf_counter() - t0) / len(part)
            for i, r in zip(part, _to_results(probs, res, dt), strict=True):
                results[i] = r
    return [r for r in results if r is not None]


def solve(problem: DeviationProblem, device: torch.device | str | None = None
          ) -> DeviationResult:
    """One problem as a batch of one (registered as ``torch-batched``; slow per call: the
    point of this solver is throughput on batches, see :func:`solve_many_torch`)."""
    return solve_many_torch([problem], device=device)[0]


@dataclass(frozen=True)
class Agreement:
    """Agreement of the torch and numpy batched solvers on a list of problems."""

    n: int
    same_mode: int
    same_zone: int
    max_phi_diff: float        # rad, over problems with an angle in both
    max_objective_diff: float  # m

    @property
    def all_agree(self) -> bool:
        return self.same_mode == self.n and self.same_zone == self.n


def compare_with_numpy(problems: Sequence[DeviationProblem],
                       device: torch.device | str | None = None) -> Agreement:
    """Solve ``problems`` with both batched solvers and measure the differences."""
    from .batched import solve_batch

    n = sm = sz = 0
    dphi = dobj = 0.0
    groups: dict[str, list[DeviationProblem]] = {}
    for p in problems:
        groups.setdefault(p.constraint, []).append(p)
    for probs in groups.values():
        batch = pack_batch(probs)
        a, b = solve_batch(batch), solve_batch_torch(batch, device)
        n += len(probs)
        sm += int(np.sum(a.mode == b.mode))
        sz += int(np.sum((a.mode == b.mode) & (a.zone == b.zone)))
        both = np.isfinite(a.phi) & np.isfinite(b.phi)
        if both.any():
            dphi = max(dphi, float(np.max(np.abs(a.phi[both] - b.phi[both]))))
            dobj = max(dobj, float(np.max(np.abs(a.objective[both] - b.objective[both]))))
    return Agreement(n, sm, sz, dphi, dobj)


