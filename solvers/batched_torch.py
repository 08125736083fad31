"""The batched exact deviation solver in torch (extra ``[torch]``): GPU when present, else CPU.

The same algorithm, tie-breaks and tolerances as the exact solver
:mod:`comet_opt.solvers.exact` and the CPU batched solver
:func:`comet_opt.solvers.batched.solve_batch` (SPEC §6): for every problem of the batch the
cut angles of the circle ``p(phi) = c + R(phi) v_rob t_h`` against every zone edge are computed
in closed form, admissibility is tested at ``phi = 0``, at the goal direction and at every cut,
and the best admissible candidate is kept (ties: smaller ``|phi|``, then ``phi > 0``), with the
modes ``free``, ``avoid`` (eqs. 15-16), ``fallback`` (eqs. 17-18, candidates in ascending
cohesion) and ``infeasible`` tried in order. Everything runs in float64 so the answers agree
with numpy's to rounding; :func:`compare_with_numpy` measures that agreement.

Batches are packed by :func:`comet_opt.solvers.batched.pack_buckets` (vectorised, grouped by
size so that each bucket is padded to its own largest problem) and moved to the device once;
:func:`solve_batch_torch` then runs without Python loops over problems.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from comet_opt.core.problem import TOL_REL, TOL_ULP, DeviationProblem, DeviationResult

from .batched import MODE_NAMES, BatchResult, PackedBatch, pack_buckets, solve_batch

__all__ = ["default_device", "solve_batch_torch", "solve_many_torch", "solve",
           "compare_with_numpy", "Agreement"]

_FREE, _AVOID, _FALLBACK, _INFEASIBLE = range(4)


def default_device() -> torch.device:
    """``cuda`` when a GPU is visible to torch, else ``cpu``."""
    return torch.device("cuda" if torch.cuda.is_available() else "cpu")


def _wrap(a: torch.Tensor) -> torch.Tensor:
    """(a + pi) mod 2 pi - pi, in [-pi, pi) (as the reference's cut angles)."""
    return torch.remainder(a + torch.pi, 2 * torch.pi) - torch.pi


def _wrap_pi(a: torch.Tensor) -> torch.Tensor:
    """Wrap to (-pi, pi] (SPEC §1)."""
    w = _wrap(a)
    return torch.where(w == -torch.pi, torch.full_like(w, torch.pi), w)


def _tensors(batch: PackedBatch, device: torch.device) -> dict[str, torch.Tensor]:
    f = {"dtype": torch.float64, "device": device}
    return {
        "c": torch.as_tensor(batch.c, **f), "v": torch.as_tensor(batch.v, **f),
        "g": torch.as_tensor(batch.g, **f), "h": torch.as_tensor(batch.h, **f),
        "A": torch.as_tensor(batch.A, **f), "V": torch.as_tensor(batch.V, **f),
        "W": torch.as_tensor(batch.W, **f),
        "valid": torch.as_tensor(batch.valid, device=device),
        "edge_valid": torch.as_tensor(batch.edge_valid, device=device),
        "cohesion": torch.as_tensor(batch.cohesion, **f), "cap": torch.as_tensor(batch.cap, **f),
        "index": torch.as_tensor(batch.index, device=device),
        "path": torch.as_tensor(batch.path, device=device),
    }


def _geometry(T: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """Radius, heading, the local tolerance (exact.local_tolerance), the goal direction and the
    edge offsets relative to the robot."""
    c, v, V = T["c"], T["v"], T["V"]
    r = torch.hypot(v[:, 0], v[:, 1]) * T["h"]                            # (B,)
    heading = torch.atan2(v[:, 1], v[:, 0])
    big = torch.full_like(V[..., 0], torch.inf)
    vz = T["valid"][..., None]
    lo = torch.where(vz[..., None], V, big[..., None]).amin(dim=2)        # (B, Z, 2)
    hi = torch.where(vz[..., None], V, -big[..., None]).amax(dim=2)
    rr = r[:, None, None]
    meets = T["valid"] & (lo <= c[:, None] + rr).all(-1) & (hi >= c[:, None] - rr).all(-1)
    amax = torch.where(vz, V.abs().amax(dim=-1), torch.zeros_like(big)).amax(dim=2)   # (B, Z)
    x = torch.maximum(c.abs().amax(dim=1) + r,
                      torch.where(meets, amax, torch.zeros_like(amax)).amax(dim=1))
    tol = TOL_REL * r + TOL_ULP * x
    dg = T["g"] - c
    has_goal = torch.hypot(dg[:, 0], dg[:, 1]) > tol
    phi_g = torch.where(has_goal, _wrap_pi(torch.atan2(dg[:, 1], dg[:, 0]) - heading),
                        torch.zeros_like(r))
    rel = V - c[:, None, None, :]
    bl = torch.einsum("bzek,bzek->bze", T["A"], rel)                     # n . (V - c)
    return {"r": r, "heading": heading, "tol": tol, "atol": tol / r, "has_goal": has_goal,
            "phi_g": phi_g, "rel": rel, "bl": bl}


def _cuts(T: dict[str, torch.Tensor], G: dict[str, torch.Tensor]) -> torch.Tensor:
    """``(B, C)`` candidate deviations: 0, the goal direction, then the cuts in the reference's
    order (exact.cut_angles: + crossings, - crossings, path-mode vertex directions); nan pads."""
    A, r, tol, rel = T["A"], G["r"], G["tol"], G["rel"]
    B = r.shape[0]
    rr, tt = r[:, None, None], tol[:, None, None]
    s = G["bl"] / rr
    real = T["edge_valid"]
    hit = real & (s.abs() <= 1.0 + tt / rr)
    ac = torch.arccos(torch.clamp(s, -1.0, 1.0))
    w = rr * torch.sqrt(torch.clamp(1.0 - s * s, min=0.0))
    tc = A[..., 1] * rel[..., 0] - A[..., 0] * rel[..., 1]               # -T . (V - c)
    L = torch.hypot(T["W"][..., 0] - T["V"][..., 0], T["W"][..., 1] - T["V"][..., 1])
    beta = torch.atan2(A[..., 1], A[..., 0])
    nan = torch.full_like(s, torch.nan)
    parts = []
    for sign in (1.0, -1.0):
        t_ = tc + sign * w
        ok = hit & (t_ >= -tt) & (t_ <= L + tt)
        parts.append(torch.where(ok, beta + sign * ac, nan).reshape(B, -1))
    d2 = rel[..., 0] ** 2 + rel[..., 1] ** 2
    vert = real & T["path"][:, None, None] & (d2 <= (rr + tt) ** 2) & (d2 > tt * tt)
    parts.append(torch.where(vert, torch.atan2(rel[..., 1], rel[..., 0]), nan).reshape(B, -1))
    cuts = torch.cat(parts, dim=1)
    valid_cut = torch.isfinite(cuts)              # the real cuts to the front, order kept
    k_max = int(valid_cut.sum(dim=1).max()) if cuts.numel() else 0
    order = torch.sort((~valid_cut).to(torch.int8), dim=1, stable=True).indices[:, :k_max]
    cuts = torch.gather(cuts, 1, order)
    cuts = _wrap(cuts - G["heading"][:, None])
    zeros = torch.zeros((B, 1), dtype=torch.float64, device=r.device)
    return torch.cat([zeros, G["phi_g"][:, None], cuts], dim=1)


def _membership(T: dict[str, torch.Tensor], G: dict[str, torch.Tensor], phis: torch.Tensor
                ) -> tuple[torch.Tensor, torch.Tensor]:
    """``(B, Z, C)`` blocked (in each problem's mode) and closed-inside flags, as
    exact.blocked_mask and exact.inside_mask."""
    A, r, tol, bl = T["A"], G["r"], G["tol"], G["bl"]
    a = G["heading"][:, None] + phis
    den = A[..., 0, None] * torch.cos(a)[:, None, None, :] + \
        A[..., 1, None] * torch.sin(a)[:, None, None, :]                 # (B, Z, E, C)
    S = (r[:, None, None, None] * den - bl[..., None]).amax(dim=2)        # (B, Z, C)
    tz = tol[:, None, None]
    valid = T["valid"][..., None]
    inside = (S <= tz) & valid
    end_blocked = S < -tz
    num = (bl - tol[:, None, None])[..., None]                            # (B, Z, E, 1)
    ratio = num / den
    inf = torch.full_like(ratio, torch.inf)
    hi = torch.minimum(torch.where(den > 0, ratio, inf).amin(dim=2), r[:, None, None])
    lo = torch.clamp(torch.where(den < 0, ratio, -inf).amax(dim=2), min=0.0)
    bad = ((den == 0) & (num <= 0)).any(dim=2)
    path_blocked = (lo < hi) & ~bad
    blocked = torch.where(T["path"][:, None, None], path_blocked, end_blocked) & valid
    return blocked, inside


def _pick(phis, ok, G):
    """Best admissible column per row with SPEC §6 ties within the angular tolerance (as
    exact._pick). Returns (found, index)."""
    atol = G["atol"][:, None]
    dist = torch.where(G["has_goal"][:, None], torch.abs(_wrap(phis - G["phi_g"][:, None])),
                       torch.zeros_like(phis))
    inf = torch.full_like(dist, torch.inf)
    dist = torch.where(ok, dist, inf)
    best = dist.min(dim=1).values
    near = ok & (dist <= best[:, None] + atol)
    w = _wrap_pi(phis)
    mag = torch.where(near, w.abs(), inf)
    near &= w.abs() <= mag.min(dim=1).values[:, None] + atol
    pos = near & (w > 0)
    near = torch.where(pos.any(dim=1, keepdim=True), pos, near)
    return torch.isfinite(best), torch.argmin(torch.where(near, dist, inf), dim=1)


def _modes(T, G, phis, finite, blocked, inside):
    """Modes tried in order: free, avoid, fallback (ascending cohesion, ties lower index)."""
    B = phis.shape[0]
    dev = phis.device
    nblocked = blocked.sum(dim=1)                                         # (B, C)
    mode = torch.full((B,), _INFEASIBLE, dtype=torch.int64, device=dev)
    pick = torch.zeros(B, dtype=torch.int64, device=dev)
    zone = torch.full((B,), -1, dtype=torch.int64, device=dev)
    free0 = nblocked[:, 0] == 0
    mode[free0] = _FREE
    found, idx = _pick(phis, (nblocked == 0) & finite, G)
    sel = ~free0 & found
    mode[sel] = _AVOID
    pick[sel] = idx[sel]
    pending = ~free0 & ~found
    if bool(pending.any()):
        coh = T["cohesion"]
        cand_ok = T["valid"] & (coh <= T["cap"][:, None])                # nan compares False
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
            f, ix = _pick(phis, feas, G)
            sel = cand & f
            mode[sel] = _FALLBACK
            pick[sel] = ix[sel]
            zone[sel] = T["index"][rows, m][sel]
            pending &= ~sel
    return mode, pick, zone


@torch.no_grad()
def solve_batch_torch(batch: PackedBatch, device: torch.device | str | None = None
                      ) -> BatchResult:
    """Solve every problem of ``batch`` exactly on ``device`` (default :func:`default_device`).

    Steps: tensors on the device, the local geometry and tolerance, the candidate angles
    (cuts), blocked and inside flags per zone and candidate, the modes in order, the targets.
    Returns the numpy :class:`~comet_opt.solvers.batched.BatchResult` (on the host).
    """
    dev = default_device() if device is None else torch.device(device)
    T = _tensors(batch, dev)
    G = _geometry(T)
    phis = _cuts(T, G)
    finite = torch.isfinite(phis)
    phis = torch.where(finite, phis, torch.zeros_like(phis))
    finite[:, 1] &= G["has_goal"]                   # no goal direction: candidate 1 unused
    blocked, inside = _membership(T, G, phis)
    mode, pick, zone = _modes(T, G, phis, finite, blocked, inside)
    B = phis.shape[0]
    phi = phis[torch.arange(B, device=dev), pick]
    phi = torch.where(mode == _INFEASIBLE, torch.full_like(phi, torch.nan), phi)
    phi = torch.where(mode == _FREE, torch.zeros_like(phi), phi)
    phi = torch.where(phi <= -torch.pi, torch.full_like(phi, torch.pi), phi)
    ang = G["heading"] + phi
    c, g, r = T["c"], T["g"], G["r"]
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
    """Solve a list of problems in batches bucketed by size (:func:`pack_buckets`: each
    bucket padded to its own largest problem), at most ``chunk`` problems per batch."""
    results: list[DeviationResult | None] = [None] * len(problems)
    for idx, batch in pack_buckets(problems, chunk):
        probs = [problems[i] for i in idx]
        t0 = time.perf_counter()
        res = solve_batch_torch(batch, device)
        dt = (time.perf_counter() - t0) / len(idx)
        for i, r in zip(idx, _to_results(probs, res, dt), strict=True):
            results[int(i)] = r
    return [r for r in results if r is not None]


def solve(problem: DeviationProblem, device: torch.device | str | None = None
          ) -> DeviationResult:
    """One problem as a batch of one (registered as ``torch-batched``; slow per call: the
    point of this solver is throughput on batches, see :func:`solve_many_torch`)."""
    return solve_many_torch([problem], device=device)[0]


@dataclass(frozen=True)
class Agreement:
    """Agreement of the torch and the CPU batched solvers on a list of problems."""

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
    """Solve ``problems`` with the torch solver and the CPU batched solver
    (:func:`~comet_opt.solvers.batched.solve_batch`: the compiled kernel, or the numpy
    reference without numba) and measure the differences."""
    n = sm = sz = 0
    dphi = dobj = 0.0
    for _, batch in pack_buckets(problems):
        a, b = solve_batch(batch), solve_batch_torch(batch, device)
        n += batch.size
        sm += int(np.sum(a.mode == b.mode))
        sz += int(np.sum((a.mode == b.mode) & (a.zone == b.zone)))
        both = np.isfinite(a.phi) & np.isfinite(b.phi)
        if both.any():
            dphi = max(dphi, float(np.max(np.abs(a.phi[both] - b.phi[both]))))
            dobj = max(dobj, float(np.max(np.abs(a.objective[both] - b.objective[both]))))
    return Agreement(n, sm, sz, dphi, dobj)
