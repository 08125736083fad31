"""The exact deviation solver for many problems at once.

Same algorithm, certificate rules, tie-breaks and tolerances as
:mod:`comet_opt.solvers.exact` (SPEC §6): cut angles in closed form, admissibility tested at
``phi = 0``, at the goal direction and at every cut, the best admissible candidate kept (ties:
smaller ``|phi|``, then ``phi > 0``), modes tried in order.

Two layouts:

* :class:`FlatBatch` (the CPU path): every problem's record
  (:func:`comet_opt.solvers.exact.record`: header, zone rows, edge rows) concatenated, no
  padding, so a 1-zone problem costs what it costs beside a 50-zone one. :func:`pack_flat`
  concatenates the records of problems solved before, or gathers the fields and zones of
  new ones in one pass over the batch (no record built per problem), and :func:`solve_flat`
  solves them in parallel with the compiled kernel (``prange``; ``threads`` sets how many),
  or with the numpy reference in a loop when numba is missing. :meth:`FlatBatch.from_arrays`
  builds a batch from arrays without any Python object per problem.
* :class:`PackedBatch` (padded, for the torch solver on a GPU): ``Z`` zone slots of ``E``
  edges per problem (shorter zones repeat their last half-space, which changes nothing;
  missing zones are masked). :func:`pack_buckets` groups problems by size first, so each
  bucket is padded to its own largest problem, not the batch's.

>>> import numpy as np
>>> from comet_opt.solvers import DeviationProblem, Zone
>>> p = DeviationProblem([0, 0], [0.5, 0], [8, 1], 2.0,
...                      (Zone([[0.5, -3], [3, -3], [3, 3], [0.5, 3]], 4.2),))
>>> out = solve_batch(pack_batch([p]))
>>> MODE_NAMES[out.mode[0]], round(float(np.degrees(out.phi[0])), 6)
('avoid', 60.0)
"""

from __future__ import annotations

import importlib.util
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from comet_opt.core.problem import DeviationProblem, DeviationResult

from .exact import RECORD_EDGE, RECORD_HEAD, RECORD_ZONE, edge_ends, solve_reference

__all__ = ["MODE_NAMES", "FlatBatch", "PackedBatch", "BatchResult", "pack_flat", "solve_flat",
           "pack_batch", "pack_buckets", "solve_batch", "solve_many", "solve"]

#: Mode codes of :class:`BatchResult`.
MODE_NAMES = ("free", "avoid", "fallback", "infeasible")
_FREE, _AVOID, _FALLBACK, _INFEASIBLE = range(4)


@dataclass(frozen=True)
class BatchResult:
    """Per-problem answers: ``mode`` codes (see :data:`MODE_NAMES`), ``phi`` (nan when
    infeasible), ``objective``, ``zone`` (-1 unless fallback)."""

    mode: np.ndarray
    phi: np.ndarray
    objective: np.ndarray
    zone: np.ndarray


@dataclass(frozen=True)
class FlatBatch:
    """``B`` problem records concatenated: record ``b`` is ``buf[offsets[b]:offsets[b + 1]]``
    (layout :data:`comet_opt.solvers.exact.RECORD_HEAD`)."""

    buf: np.ndarray        # float64, all records
    offsets: np.ndarray    # (B + 1,) int64

    @property
    def size(self) -> int:
        return self.offsets.shape[0] - 1

    @classmethod
    def from_arrays(cls, position, velocity, goal, horizon, zone_counts, edge_counts,
                    normals, starts, ends, cohesion=None, path=False,
                    fallback_max_cohesion=math.inf, zone_index=None) -> FlatBatch:
        """A batch straight from arrays (no :class:`DeviationProblem` objects).

        Parameters
        ----------
        position : array_like (B, 2)
            Robot positions ``c`` (m).
        velocity : array_like (B, 2)
            Robot velocities ``v_rob`` (m/s), non-zero.
        goal : array_like (B, 2)
            Goals ``g`` (m).
        horizon : array_like (B,) or float
            ``t_h`` (s), > 0.
        zone_counts : array_like (B,) int
            Zones (with interior) of each problem, in order.
        edge_counts : array_like (K,) int
            Edges of each zone (>= 3), zones of problem 0 first.
        normals, starts, ends : array_like (E, 2)
            Per edge: unit outward normal, start and end vertex, counter-clockwise per zone
            (as :class:`~comet_opt.core.problem.Zone` stores them: ``A``, ``vertices`` and
            the next vertex).
        cohesion : array_like (K,), optional
            Zone cohesions, nan for individuals (default: all individuals).
        path : bool or array_like (B,)
            Constraint mode per problem (True: ``path``).
        fallback_max_cohesion : float or array_like (B,)
            Cap on the cohesion of fallback candidates.
        zone_index : array_like (K,) int, optional
            Each zone's index in its problem, as a fallback answer reports it (default: its
            position among the problem's zones; :func:`pack_flat` passes the index in
            ``problem.zones``, which counts the zones without interior too).
        """
        c = np.asarray(position, float).reshape(-1, 2)
        B = c.shape[0]
        nz = np.asarray(zone_counts, np.int64).reshape(B)
        ne = np.asarray(edge_counts, np.int64).reshape(-1)
        K = ne.shape[0]
        if int(nz.sum()) != K:
            raise ValueError("zone_counts: must add up to the number of zones")
        if K and int(ne.min()) < 3:
            raise ValueError("edge_counts: a zone with interior has at least 3 edges")
        E = int(ne.sum())
        coh = np.full(K, np.nan) if cohesion is None else np.asarray(cohesion, float)
        zone_of = np.repeat(np.arange(B), nz)                       # problem of each zone
        zfirst = np.zeros(B + 1, np.int64)                          # first zone per problem
        np.cumsum(nz, out=zfirst[1:])
        ecum = np.zeros(K + 1, np.int64)                            # first edge per zone
        np.cumsum(ne, out=ecum[1:])
        efirst_z = ecum[:-1]
        eprob = ecum[zfirst]                                        # first edge per problem
        head = np.empty((B, RECORD_HEAD))
        head[:, 0:2] = c
        head[:, 2:4] = np.asarray(velocity, float).reshape(B, 2)
        head[:, 4:6] = np.asarray(goal, float).reshape(B, 2)
        head[:, 6] = np.broadcast_to(np.asarray(horizon, float), B)
        head[:, 7] = np.broadcast_to(np.asarray(fallback_max_cohesion, float), B)
        head[:, 8] = np.broadcast_to(np.asarray(path, bool), B).astype(float)
        head[:, 9] = nz
        head[:, 10] = eprob[1:] - eprob[:-1]
        size = RECORD_HEAD + RECORD_ZONE * nz + RECORD_EDGE * head[:, 10].astype(np.int64)
        offsets = np.concatenate([[0], np.cumsum(size)]).astype(np.int64)
        buf = np.empty(int(offsets[-1]))

        def edge_array(x, name):
            x = np.ascontiguousarray(np.asarray(x, float))
            if x.size != 2 * E:
                raise ValueError(f"{name}: expected {E} rows of 2 numbers (one per edge)")
            return x.reshape(E, 2)

        normals, starts, ends = (edge_array(x, n) for x, n in
                                 ((normals, "normals"), (starts, "starts"), (ends, "ends")))
        if coh.size != K:
            raise ValueError(f"cohesion: expected {K} numbers (one per zone)")
        coh = np.ascontiguousarray(coh.reshape(K))
        if zone_index is None:
            zidx = np.arange(K) - zfirst[zone_of]
        else:
            zidx = np.asarray(zone_index, np.int64).reshape(-1)
            if zidx.size != K:
                raise ValueError(f"zone_index: expected {K} integers (one per zone)")
        zidx = np.ascontiguousarray(zidx, np.int64)
        if _has_kernel():                      # compiled, one pass straight into buf
            from .exact_numba import pack_arrays

            pack_arrays(head, zfirst, ecum, coh, zidx, eprob, normals, starts, ends, offsets,
                        buf)
            return cls(buf, offsets)
        rows = np.empty((K, RECORD_ZONE))
        rows[:, 0] = efirst_z - eprob[zone_of]
        rows[:, 1] = ne
        rows[:, 2] = coh
        rows[:, 3] = zidx
        edges = np.empty((E, RECORD_EDGE))
        edges[:, 0:2] = normals
        edges[:, 2:4] = starts
        edges[:, 4:6] = ends
        # scatter: head, then zone rows, then edge rows of each problem
        idx_h = offsets[:-1, None] + np.arange(RECORD_HEAD)
        buf[idx_h] = head
        z0 = offsets[zone_of] + RECORD_HEAD + RECORD_ZONE * (np.arange(K) - zfirst[zone_of])
        buf[z0[:, None] + np.arange(RECORD_ZONE)] = rows
        edge_prob = np.repeat(np.arange(B), head[:, 10].astype(np.int64))
        e_local = np.arange(E) - eprob[edge_prob]
        e0 = offsets[edge_prob] + RECORD_HEAD + RECORD_ZONE * nz[edge_prob] + \
            RECORD_EDGE * e_local
        buf[e0[:, None] + np.arange(RECORD_EDGE)] = edges
        return cls(buf, offsets)


def pack_flat(problems: Sequence[DeviationProblem]) -> FlatBatch:
    """The problems' records concatenated (any constraint modes, any sizes, no padding).

    Problems solved before carry their record (:func:`comet_opt.solvers.exact.record`), and
    a batch of them is one concatenation. Otherwise their fields and zones are gathered in
    one pass, with one concatenation per kind of array over the whole batch, and packed by
    :meth:`FlatBatch.from_arrays`: the same records, bit for bit, without building one per
    problem (a dozen small numpy calls each).
    """
    recs = [p.__dict__.get("_record") for p in problems]
    if not recs or any(r is None for r in recs):
        return _gather(problems)
    sizes = np.fromiter((r.shape[0] for r in recs), np.int64, len(recs))
    offsets = np.zeros(len(recs) + 1, np.int64)
    np.cumsum(sizes, out=offsets[1:])
    return FlatBatch(np.concatenate(recs), offsets)


def _gather(problems: Sequence[DeviationProblem]) -> FlatBatch:
    """:func:`pack_flat` from the problems' fields: the zones with interior in order, each
    with its index in ``problem.zones`` (as :func:`~comet_opt.solvers.exact.record`). Few
    Python objects per zone (no tuples): a batch of 50,000 zones otherwise spent most of its
    time in the garbage collector's passes over them."""
    B = len(problems)
    if B == 0:
        return FlatBatch(np.zeros(0), np.zeros(1, np.int64))
    counts = np.fromiter((len(p.zones) for p in problems), np.int64, B)
    zones = [z for p in problems for z in p.zones]
    m = np.fromiter((z.A.shape[0] for z in zones), np.int64, len(zones))
    owner = np.repeat(np.arange(B), counts)                  # problem of each zone
    index = np.arange(len(zones)) - (np.cumsum(counts) - counts)[owner]
    keep = m >= 3                                            # zones with interior
    if not keep.all():
        zones = [z for z, k in zip(zones, keep.tolist(), strict=True) if k]
        m, owner, index = m[keep], owner[keep], index[keep]
    if zones:
        A = np.concatenate([z.A for z in zones])
        V = np.concatenate([z.vertices for z in zones])
        W = edge_ends(V, m)
    else:
        A = V = W = np.zeros((0, 2))
    nan = math.nan
    return FlatBatch.from_arrays(
        np.concatenate([p.position for p in problems]),
        np.concatenate([p.velocity for p in problems]),
        np.concatenate([p.goal for p in problems]),
        np.fromiter((p.horizon for p in problems), float, B),
        np.bincount(owner, minlength=B), m, A, V, W,
        np.fromiter((nan if z.cohesion is None else z.cohesion for z in zones), float,
                    len(zones)),
        np.fromiter((p.constraint == "path" for p in problems), bool, B),
        np.fromiter((p.fallback_max_cohesion for p in problems), float, B), index)


def _has_kernel() -> bool:
    return importlib.util.find_spec("numba") is not None


def solve_flat(batch: FlatBatch, threads: int | None = None) -> BatchResult:
    """Solve every problem of ``batch`` (compiled, parallel over problems; ``threads`` caps
    the threads, default one per core). Without numba, the numpy reference in a loop."""
    if _has_kernel():
        from .exact_numba import solve_records

        mode, phi, zone, obj = solve_records(batch.buf, batch.offsets, threads)
        return BatchResult(mode, phi, obj, zone)
    return _solve_flat_reference(batch)


def _solve_flat_reference(batch: FlatBatch) -> BatchResult:
    B = batch.size
    mode = np.empty(B, np.int64)
    phi = np.full(B, np.nan)
    obj = np.full(B, np.nan)
    zone = np.full(B, -1, np.int64)
    for b, p in enumerate(_problems_of(batch)):
        r = solve_reference(p)
        mode[b] = MODE_NAMES.index(r.mode)
        if r.phi is not None:
            phi[b], obj[b] = r.phi, r.objective
        if r.zone is not None:
            zone[b] = r.zone
    return BatchResult(mode, phi, obj, zone)


def _problems_of(batch: FlatBatch):
    """The records of a batch as problems again (the reference path without numba)."""
    from comet_opt.core.problem import Zone

    for b in range(batch.size):
        rec = batch.buf[batch.offsets[b]:batch.offsets[b + 1]]
        K, E = int(rec[9]), int(rec[10])
        rows = rec[RECORD_HEAD:RECORD_HEAD + RECORD_ZONE * K].reshape(K, RECORD_ZONE)
        edges = rec[RECORD_HEAD + RECORD_ZONE * K:].reshape(E, RECORD_EDGE)
        n = int(rows[:, 3].max()) + 1 if K else 0
        zones = [Zone([[0.0, 0.0]])] * n                          # no interior: blocks nothing
        for first, cnt, coh, k in rows:
            V = edges[int(first):int(first + cnt), 2:4]
            zones[int(k)] = Zone(V, None if math.isnan(coh) else float(coh))
        yield DeviationProblem(rec[0:2], rec[2:4], rec[4:6], float(rec[6]), tuple(zones),
                               "path" if rec[8] else "endpoint", float(rec[7]))


@dataclass(frozen=True)
class PackedBatch:
    """``B`` problems as padded arrays (see the module docstring), for the torch solver."""

    c: np.ndarray          # (B, 2)
    v: np.ndarray          # (B, 2)
    g: np.ndarray          # (B, 2)
    h: np.ndarray          # (B,)
    A: np.ndarray          # (B, Z, E, 2)
    V: np.ndarray          # (B, Z, E, 2) edge starts
    W: np.ndarray          # (B, Z, E, 2) edge ends
    valid: np.ndarray      # (B, Z) the slot holds a zone with interior
    edge_valid: np.ndarray  # (B, Z, E) the slot holds a real edge (not a repeat)
    cohesion: np.ndarray   # (B, Z) nan for individuals and empty slots
    index: np.ndarray      # (B, Z) zone index in the problem (-1: empty slot)
    cap: np.ndarray        # (B,) fallback_max_cohesion
    path: np.ndarray       # (B,) bool, constraint mode per problem
    flat: FlatBatch = field(repr=False)

    @property
    def size(self) -> int:
        return self.c.shape[0]

    @property
    def b(self) -> np.ndarray:
        """``(B, Z, E)`` offsets ``A . V`` (padding repeats the last half-space)."""
        return np.einsum("bzek,bzek->bze", self.A, self.V)


def _pad(flat: FlatBatch) -> PackedBatch:
    """The padded layout of a flat batch (vectorised scatter, no loop over problems)."""
    buf, off = flat.buf, flat.offsets
    B = flat.size
    nz = buf[off[:-1] + 9].astype(np.int64)
    Z = max(1, int(nz.max()) if B else 1)
    zone_of = np.repeat(np.arange(B), nz)
    slot = np.arange(zone_of.size) - np.concatenate([[0], np.cumsum(nz)])[zone_of]
    zrow = off[zone_of] + RECORD_HEAD + RECORD_ZONE * slot
    first = buf[zrow].astype(np.int64)
    cnt = buf[zrow + 1].astype(np.int64)
    E = max(3, int(cnt.max()) if cnt.size else 3)
    ebase = off[zone_of] + RECORD_HEAD + RECORD_ZONE * nz[zone_of]
    j = np.minimum(np.arange(E)[None, :], cnt[:, None] - 1)              # (K, E) repeat last
    eidx = ebase[:, None] + RECORD_EDGE * (first[:, None] + j)           # (K, E)
    rows = buf[eidx[..., None] + np.arange(RECORD_EDGE)]                 # (K, E, 6)
    A = np.zeros((B, Z, E, 2))
    V = np.zeros((B, Z, E, 2))
    W = np.zeros((B, Z, E, 2))
    A[zone_of, slot] = rows[..., 0:2]
    V[zone_of, slot] = rows[..., 2:4]
    W[zone_of, slot] = rows[..., 4:6]
    valid = np.zeros((B, Z), bool)
    valid[zone_of, slot] = True
    edge_valid = np.zeros((B, Z, E), bool)
    edge_valid[zone_of, slot] = np.arange(E)[None, :] < cnt[:, None]
    coh = np.full((B, Z), np.nan)
    coh[zone_of, slot] = buf[zrow + 2]
    index = np.full((B, Z), -1, np.int64)
    index[zone_of, slot] = buf[zrow + 3].astype(np.int64)
    head = buf[off[:-1, None] + np.arange(RECORD_HEAD)] if B else np.zeros((0, RECORD_HEAD))
    return PackedBatch(head[:, 0:2].copy(), head[:, 2:4].copy(), head[:, 4:6].copy(),
                       head[:, 6].copy(), A, V, W, valid, edge_valid, coh, index,
                       head[:, 7].copy(),
                       head[:, 8] != 0.0, flat)


def pack_batch(problems: Sequence[DeviationProblem]) -> PackedBatch:
    """Pack problems into one padded batch (every problem padded to the largest)."""
    if not problems:
        raise ValueError("problems: empty batch")
    return _pad(pack_flat(problems))


def _bucket(n: np.ndarray) -> np.ndarray:
    """Size class: the next power of two (1, 2, 4, 8, ...)."""
    return np.where(n <= 1, 0, np.ceil(np.log2(np.maximum(n, 1)))).astype(np.int64)


def pack_buckets(problems: Sequence[DeviationProblem], max_batch: int = 4096
                 ) -> list[tuple[np.ndarray, PackedBatch]]:
    """Problems grouped by size class (zones, then edges per zone, each to the next power of
    two) and padded per group: ``[(indices into problems, batch), ...]``, at most
    ``max_batch`` problems per batch."""
    if not problems:
        return []
    flat = pack_flat(problems)
    buf, off = flat.buf, flat.offsets
    nz = buf[off[:-1] + 9].astype(np.int64)
    ne = buf[off[:-1] + 10].astype(np.int64)
    per_zone = np.where(nz > 0, -(-ne // np.maximum(nz, 1)), 0)
    keys = _bucket(nz) * 64 + _bucket(per_zone)
    out = []
    for k in np.unique(keys):
        idx = np.flatnonzero(keys == k)
        for s in range(0, idx.size, max_batch):
            part = idx[s:s + max_batch]
            out.append((part, pack_batch([problems[i] for i in part])))
    return out


def solve_batch(batch: PackedBatch | FlatBatch, threads: int | None = None) -> BatchResult:
    """Solve every problem of ``batch`` exactly (the compiled kernel on its flat records)."""
    return solve_flat(batch.flat if isinstance(batch, PackedBatch) else batch, threads)


def _result(p: DeviationProblem, res: BatchResult, j: int, name: str,
            dt: float) -> DeviationResult:
    m = MODE_NAMES[int(res.mode[j])]
    if m == "infeasible":
        return DeviationResult(m, None, None, None, None, None, solver=name,
                               status="infeasible", solve_time=dt)
    phi = float(res.phi[j])
    return DeviationResult(m, phi, p.point(phi), int(res.zone[j]) if m == "fallback" else None,
                           float(res.objective[j]), None, solver=name, solve_time=dt)


def solve_many(problems: Sequence[DeviationProblem], chunk: int = 65536,
               threads: int | None = None) -> list[DeviationResult]:
    """Solve a list of problems (any modes and sizes) in chunks; results as
    :class:`DeviationResult` objects (``solve_time`` is the chunk's time per problem)."""
    out: list[DeviationResult] = []
    for s in range(0, len(problems), chunk):
        part = problems[s:s + chunk]
        t0 = time.perf_counter()
        res = solve_flat(pack_flat(part), threads)
        dt = (time.perf_counter() - t0) / max(1, len(part))
        out += [_result(p, res, j, "batched", dt) for j, p in enumerate(part)]
    return out


def solve(problem: DeviationProblem) -> DeviationResult:
    """One problem through the batched code path (registered as ``batched``)."""
    t0 = time.perf_counter()
    res = solve_many([problem], threads=1)[0]
    res.solve_time = time.perf_counter() - t0
    return res
