"""The exact deviation solver compiled with numba (extra ``[fast]``): one problem or many.

The same algorithm, certificate, tie-breaks and tolerances as the numpy reference
:func:`comet_opt.solvers.exact.solve_reference` (SPEC §6), which it is tested against (same
modes and zones, angles within 1e-12; ``benchmarks/bench_deviation.py --agreement N``):

1. the local tolerance ``tol = TOL_REL r + TOL_ULP x`` and the goal direction (none when
   ``|g - c| <= tol``);
2. ``free`` when no zone blocks ``phi = 0``;
3. the cuts: circle against every edge, plus (path mode) the directions of the vertices
   inside the disk, in the reference's order (``+`` crossings, ``-`` crossings, vertices);
4. ``avoid``: the candidates (goal direction and cuts) in order of their angular distance to
   the goal; the first admissible one fixes the best distance, every candidate within the
   angular tolerance of it is tested too, and the SPEC §6 ties (smaller ``|phi|``, then
   ``phi > 0``, then nearest the goal, then lowest index) pick among them; exhaustive over the
   candidates that can win, so the answer is the reference's;
5. ``fallback``: the same search per candidate zone (ascending cohesion, ties lower index)
   with "inside ``Z_m`` and blocked by no other zone";
6. else ``infeasible``.

Zones whose bounding box misses the robot's disk (grown by ``tol``) can block nothing and are
skipped. Everything is decided in coordinates relative to the robot.

:func:`solve_flat` runs a batch in CSR layout (problems -> zones -> edges, no padding) in
parallel over problems (``prange``; ``threads`` sets how many), releasing the GIL. The first
call in a process loads the machine code from numba's on-disk cache (compiling once when
there is none); :func:`warm_up` does that ahead of the control path, and ``comet-opt`` calls
it at start.
"""

from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path

import numpy as np

from comet_opt.core.problem import TOL_REL, TOL_ULP

__all__ = ["cache_dir", "warm_up", "solve_packed", "solve_flat", "make_solver", "FREE",
           "AVOID", "FALLBACK", "INFEASIBLE"]

FREE, AVOID, FALLBACK, INFEASIBLE = 0, 1, 2, 3
_TWO_PI = 2.0 * math.pi
_PI = math.pi


def _writable(path: Path) -> bool:
    """True when files can be created in ``path`` (created if missing)."""
    try:
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=path):
            pass
        return True
    except OSError:
        return False


def cache_dir() -> str | None:
    """Where the compiled kernels are cached; sets numba's ``NUMBA_CACHE_DIR`` when needed.

    Numba caches beside this module (``__pycache__``) or, when that is read-only (a system
    site-packages), in the user's cache directory. When neither is writable and
    ``NUMBA_CACHE_DIR`` is unset, a per-user directory under the temporary directory is used
    so that ``cache=True`` never fails. Returns the directory set, or None when numba's own
    choice stands. Must run before numba compiles or loads the kernels.
    """
    if os.environ.get("NUMBA_CACHE_DIR"):
        return os.environ["NUMBA_CACHE_DIR"]
    if _writable(Path(__file__).resolve().parent / "__pycache__"):
        return None
    user = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "numba"
    if _writable(user):
        return None
    uid = os.getuid() if hasattr(os, "getuid") else "user"
    tmp = Path(tempfile.gettempdir()) / f"comet-opt-numba-{uid}"
    tmp.mkdir(parents=True, exist_ok=True)
    from numba.core import config

    config.CACHE_DIR = str(tmp)
    os.environ["NUMBA_CACHE_DIR"] = str(tmp)
    return str(tmp)


_CACHE_DIR = cache_dir()

import numba  # noqa: E402  (after the cache directory is settled)
from numba import njit, prange  # noqa: E402

_JIT = {"cache": True, "nogil": True, "fastmath": False, "error_model": "numpy"}


@njit(**_JIT)
def _wrap(x):
    """(x + pi) mod 2 pi - pi, as the reference (result in [-pi, pi))."""
    return (x + _PI) % _TWO_PI - _PI


@njit(**_JIT)
def _blocks(path, edges, e0, e1, bl, boff, ux, uy, r, tol):
    """Zone of edges ``e0:e1`` blocks direction ``u`` (exact.blocked_mask); ``bl[i - boff]``
    is edge ``i``'s offset from the robot."""
    if not path:
        for i in range(e0, e1):
            if r * (edges[i, 0] * ux + edges[i, 1] * uy) - bl[i - boff] >= -tol:
                return False
        return True
    lo = 0.0
    hi = r
    for i in range(e0, e1):
        den = edges[i, 0] * ux + edges[i, 1] * uy
        num = bl[i - boff] - tol
        if den > 0.0:
            q = num / den
            if q < hi:
                hi = q
        elif den < 0.0:
            q = num / den
            if q > lo:
                lo = q
        elif num <= 0.0:
            return False
        if not lo < hi:
            return False
    return lo < hi


@njit(**_JIT)
def _inside(edges, e0, e1, bl, boff, ux, uy, r, tol):
    """``c + r u`` lies in the closed zone of edges ``e0:e1`` (exact.inside_mask)."""
    for i in range(e0, e1):
        if r * (edges[i, 0] * ux + edges[i, 1] * uy) - bl[i - boff] > tol:
            return False
    return True


@njit(**_JIT)
def _any_blocks(path, edges, table, k0, k1, e_base, near, skip, bl, ux, uy, r, tol):
    """Some zone ``k0 <= k < k1`` other than ``skip`` blocks direction ``u``."""
    for k in range(k0, k1):
        if k == skip or not near[k - k0]:
            continue
        e0 = e_base + int(table[k, 0])
        if _blocks(path, edges, e0, e0 + int(table[k, 1]), bl, e_base, ux, uy, r, tol):
            return True
    return False


@njit(**_JIT)
def _search(path, edges, table, k0, k1, e_base, near, bl, phis, dist, order, ok, n_cand,
            heading, r, tol, atol, m, has_goal):
    """Index of the best candidate admissible for the stage (``m < 0``: avoid, else fallback
    into zone ``m``), or -1; SPEC §6 ties as exact._pick. In ``avoid``, ``phi = 0`` (and its
    copy when there is no goal direction) is known to be blocked and not tested again."""
    best = math.inf
    for j in range(n_cand):
        ok[j] = False
    for q in range(n_cand):
        t = order[q]
        if dist[t] > best + atol:
            break
        if m < 0 and (t == 0 or (t == 1 and not has_goal)):
            continue
        a = heading + phis[t]
        ux = math.cos(a)
        uy = math.sin(a)
        if m >= 0:
            e0 = e_base + int(table[m, 0])
            if not near[m - k0] or not _inside(edges, e0, e0 + int(table[m, 1]), bl, e_base,
                                               ux, uy, r, tol):
                continue
        if _any_blocks(path, edges, table, k0, k1, e_base, near, m, bl, ux, uy, r, tol):
            continue
        ok[t] = True
        if best == math.inf:
            best = dist[t]
    if best == math.inf:
        return -1
    mag_min = math.inf
    for t in range(n_cand):
        if ok[t] and dist[t] <= best + atol:
            w = _wrap(phis[t])
            if w == -_PI:
                w = _PI
            if abs(w) < mag_min:
                mag_min = abs(w)
    any_pos = False
    for t in range(n_cand):
        if ok[t] and dist[t] <= best + atol:
            w = _wrap(phis[t])
            if w == -_PI:
                w = _PI
            if abs(w) <= mag_min + atol:
                if w > 0.0:
                    any_pos = True
            else:
                ok[t] = False
        else:
            ok[t] = False
    pick = -1
    dbest = math.inf
    for t in range(n_cand):
        if not ok[t]:
            continue
        if any_pos:
            w = _wrap(phis[t])
            if w == -_PI:
                w = _PI
            if not w > 0.0:
                continue
        if dist[t] < dbest:
            dbest = dist[t]
            pick = t
    return pick


@njit(**_JIT)
def _solve_core(cx, cy, vx, vy, gx, gy, h, path, cap, edges, table, k0, k1, e_base, n_edges,
                cuts, bl, near, phis, dist, order, ok, tol_out):
    """One problem: zones ``table[k0:k1]`` (first edge relative to ``e_base``) of the
    ``n_edges`` edges from ``e_base`` on; ``bl`` is scratch indexed from ``e_base``.

    Returns ``(mode, phi, zone, n_cuts)``: ``zone`` is the fallback zone's row offset from
    ``k0`` (-1 otherwise); the first ``n_cuts`` entries of ``cuts`` are the raw cut deviations
    (none in mode free). ``tol_out[0]`` receives the tolerance.
    """
    r = math.hypot(vx, vy) * h
    heading = math.atan2(vy, vx)
    nk = k1 - k0
    # 1. the local tolerance, and which zones can meet the disk at all
    x = max(abs(cx), abs(cy)) + r
    for k in range(k0, k1):
        e0 = e_base + int(table[k, 0])
        e1 = e0 + int(table[k, 1])
        xlo = math.inf
        xhi = -math.inf
        ylo = math.inf
        yhi = -math.inf
        amax = 0.0
        for i in range(e0, e1):
            px = edges[i, 2]
            py = edges[i, 3]
            xlo = min(xlo, px)
            xhi = max(xhi, px)
            ylo = min(ylo, py)
            yhi = max(yhi, py)
            amax = max(amax, abs(px), abs(py))
        if xlo <= cx + r and xhi >= cx - r and ylo <= cy + r and yhi >= cy - r:
            x = max(x, amax)
        # a zone off the disk grown by r (> tol) blocks nothing and holds no target
        near[k - k0] = xlo <= cx + 2.0 * r and xhi >= cx - 2.0 * r and \
            ylo <= cy + 2.0 * r and yhi >= cy - 2.0 * r
    tol = TOL_REL * r + TOL_ULP * x
    if not tol < r:
        for k in range(nk):
            near[k] = True
    tol_out[0] = tol
    atol = tol / r
    dx = gx - cx
    dy = gy - cy
    has_goal = math.hypot(dx, dy) > tol
    phi_g = 0.0
    if has_goal:
        phi_g = _wrap(math.atan2(dy, dx) - heading)
        if phi_g == -_PI:
            phi_g = _PI
    for k in range(k0, k1):
        e0 = e_base + int(table[k, 0])
        for i in range(e0, e0 + int(table[k, 1])):
            bl[i - e_base] = edges[i, 0] * (edges[i, 2] - cx) + edges[i, 1] * (edges[i, 3] - cy)
    # 2. free
    ux0 = math.cos(heading)
    uy0 = math.sin(heading)
    if not _any_blocks(path, edges, table, k0, k1, e_base, near, -1, bl, ux0, uy0, r, tol):
        return FREE, 0.0, -1, 0
    # 3. cuts, in the reference's order
    n = 0
    e_lo = e_base
    e_hi = e_base + n_edges
    off = heading - _PI
    lim = 1.0 + tol / r
    for sgn in range(2):
        for i in range(e_lo, e_hi):
            s = bl[i - e_base] / r
            if not abs(s) <= lim:
                continue
            nx = edges[i, 0]
            ny = edges[i, 1]
            w = r * math.sqrt(max(1.0 - s * s, 0.0))
            tc = -(-ny * (edges[i, 2] - cx) + nx * (edges[i, 3] - cy))
            L = math.hypot(edges[i, 4] - edges[i, 2], edges[i, 5] - edges[i, 3])
            tt = tc + w if sgn == 0 else tc - w
            if tt >= -tol and tt <= L + tol:
                ac = math.acos(min(max(s, -1.0), 1.0))
                beta = math.atan2(ny, nx)
                ang = beta + ac if sgn == 0 else beta - ac
                cuts[n] = (ang - off) % _TWO_PI - _PI
                n += 1
    if path:
        r2 = (r + tol) * (r + tol)
        for i in range(e_lo, e_hi):
            rx = edges[i, 2] - cx
            ry = edges[i, 3] - cy
            d2 = rx * rx + ry * ry
            if d2 <= r2 and d2 > tol * tol:
                cuts[n] = (math.atan2(ry, rx) - off) % _TWO_PI - _PI
                n += 1
    # 4. candidates: 0, the goal direction, the cuts
    n_cand = n + 2
    phis[0] = 0.0
    phis[1] = phi_g if has_goal else 0.0
    for j in range(n):
        phis[j + 2] = cuts[j]
    for t in range(n_cand):
        dist[t] = abs(_wrap(phis[t] - phi_g)) if has_goal else 0.0
    srt = np.argsort(dist[:n_cand], kind="mergesort")
    for t in range(n_cand):
        order[t] = srt[t]
    best = _search(path, edges, table, k0, k1, e_base, near, bl, phis, dist, order, ok,
                   n_cand, heading, r, tol, atol, -1, has_goal)
    if best >= 0:
        return AVOID, phis[best], -1, n
    # 5. fallback candidates: group zones under the cap, ascending cohesion, ties lower index
    nc = 0
    cand = np.empty(nk, dtype=np.int64)
    for k in range(k0, k1):
        coh = table[k, 2]
        if not math.isnan(coh) and coh <= cap:
            cand[nc] = k
            nc += 1
    if nc:
        key = np.empty(nc)
        for j in range(nc):
            key[j] = table[cand[j], 2]
        srt_c = np.argsort(key, kind="mergesort")
        for j in range(nc):
            m = cand[srt_c[j]]
            best = _search(path, edges, table, k0, k1, e_base, near, bl, phis, dist, order,
                           ok, n_cand, heading, r, tol, atol, m, has_goal)
            if best >= 0:
                return FALLBACK, phis[best], m - k0, n
    return INFEASIBLE, math.nan, -1, n


@njit(**_JIT)
def _solve_one(prob, edges, table, cuts, tol_out):
    """One packed problem: ``prob = [cx, cy, vx, vy, gx, gy, h, cap, path]``."""
    ne = edges.shape[0]
    nk = table.shape[0]
    bl = np.empty(ne)
    near = np.empty(nk, dtype=np.bool_)
    nt = cuts.shape[0] + 2
    phis = np.empty(nt)
    dist = np.empty(nt)
    order = np.empty(nt, dtype=np.int64)
    ok = np.empty(nt, dtype=np.bool_)
    return _solve_core(prob[0], prob[1], prob[2], prob[3], prob[4], prob[5], prob[6],
                       prob[8] != 0.0, prob[7], edges, table, 0, nk, 0, ne, cuts, bl, near,
                       phis, dist, order, ok, tol_out)


@njit(parallel=True, **_JIT)
def _solve_flat(probs, zone_ptr, table, edges, edge_ptr, mode, phi, zone, objective):
    """Every problem of a CSR batch, in parallel; zones' first edges are relative to their
    problem's ``edge_ptr``."""
    B = probs.shape[0]
    for b in prange(B):
        k0 = zone_ptr[b]
        k1 = zone_ptr[b + 1]
        e0 = edge_ptr[b]
        ne = edge_ptr[b + 1] - e0
        bl = np.empty(ne)
        near = np.empty(k1 - k0, dtype=np.bool_)
        nt = 3 * ne + 2
        cuts = np.empty(3 * ne)
        phis = np.empty(nt)
        dist = np.empty(nt)
        order = np.empty(nt, dtype=np.int64)
        ok = np.empty(nt, dtype=np.bool_)
        tol_out = np.empty(1)
        p = probs[b]
        md, ph, zn, _ = _solve_core(p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[8] != 0.0,
                                    p[7], edges, table, k0, k1, e0, ne, cuts, bl, near,
                                    phis, dist, order, ok, tol_out)
        if md == FREE:
            ph = 0.0
        elif md != INFEASIBLE and ph <= -math.pi:
            ph = math.pi
        mode[b] = md
        phi[b] = ph
        zone[b] = zn
        if md == INFEASIBLE:
            objective[b] = math.nan
        else:
            r = math.hypot(p[2], p[3]) * p[6]
            a = math.atan2(p[3], p[2]) + ph
            tx = p[0] + r * math.cos(a)
            ty = p[1] + r * math.sin(a)
            objective[b] = math.hypot(tx - p[4], ty - p[5])


def solve_packed(prob: np.ndarray, edges: np.ndarray, table: np.ndarray
                 ) -> tuple[int, float, int, np.ndarray, float]:
    """One problem: ``(mode code, phi, zone row or -1, raw cuts, tolerance)``.

    ``prob = [cx, cy, vx, vy, gx, gy, h, cap, path (1.0 or 0.0)]``; ``edges (E, 6)`` rows
    ``[n_x, n_y, V_x, V_y, W_x, W_y]``; ``table (K, 3)`` rows ``[first edge, edges,
    cohesion or nan]`` (:class:`comet_opt.solvers.exact.PackedZones`).
    """
    cuts = np.empty(3 * edges.shape[0])
    tol = np.empty(1)
    mode, phi, zone, n = _solve_one(prob, edges, table, cuts, tol)
    return int(mode), float(phi), int(zone), cuts[:n], float(tol[0])


def solve_flat(probs: np.ndarray, zone_ptr: np.ndarray, table: np.ndarray, edges: np.ndarray,
               edge_ptr: np.ndarray, threads: int | None = None
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A CSR batch (:class:`comet_opt.solvers.batched.FlatBatch`): ``(mode, phi, zone,
    objective)`` arrays; ``zone`` is the row offset within the problem's zones (-1 unless
    fallback). ``threads`` (default: numba's, one per core) sets the parallelism."""
    B = probs.shape[0]
    mode = np.empty(B, dtype=np.int64)
    phi = np.empty(B)
    zone = np.empty(B, dtype=np.int64)
    obj = np.empty(B)
    if B == 0:
        return mode, phi, zone, obj
    prev = numba.get_num_threads()
    if threads is not None:
        numba.set_num_threads(max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS)))
    try:
        _solve_flat(probs, zone_ptr, table, edges, edge_ptr, mode, phi, zone, obj)
    finally:
        if threads is not None:
            numba.set_num_threads(prev)
    return mode, phi, zone, obj


def make_solver(packed_of, certificate, result):
    """``solve(problem) -> DeviationResult`` with the kernel, built from
    :mod:`comet_opt.solvers.exact`'s packing, certificate and result helpers (passed in, so
    this module does not import that one)."""
    import time

    def solve(problem):
        t0 = time.perf_counter()
        pz = packed_of(problem)
        prob = problem.__dict__.get("_kernel_prob")
        if prob is None:
            prob = np.array([problem.position[0], problem.position[1], problem.velocity[0],
                             problem.velocity[1], problem.goal[0], problem.goal[1],
                             problem.horizon, problem.fallback_max_cohesion,
                             1.0 if problem.constraint == "path" else 0.0])
            problem.__dict__["_kernel_prob"] = prob
        cuts = np.empty(3 * pz.edges.shape[0])
        tol = np.empty(1)
        mode, phi, zone, n = _solve_one(prob, pz.edges, pz.table, cuts, tol)
        if mode == FREE:
            return result(problem, "free", 0.0, None, certificate(problem), t0)
        cert = certificate(problem, cuts[:n])
        if mode == AVOID:
            return result(problem, "avoid", phi, None, cert, t0)
        if mode == FALLBACK:
            return result(problem, "fallback", phi, int(pz.index[zone]), cert, t0)
        return result(problem, "infeasible", None, None, cert, t0)

    return solve


def warm_up() -> float:
    """Load (or, the first time on a machine, compile) every kernel; returns seconds taken."""
    import time

    t0 = time.perf_counter()
    sq = np.array([[1.0, 0.0, 1.0, -1.0, 1.0, 1.0], [0.0, 1.0, 1.0, 1.0, -1.0, 1.0],
                   [-1.0, 0.0, -1.0, 1.0, -1.0, -1.0], [0.0, -1.0, -1.0, -1.0, 1.0, -1.0]])
    edges = sq.copy()
    edges[:, 2:] = sq[:, 2:] * 2.0 + np.array([2.5, 0.0, 2.5, 0.0])
    table = np.array([[0.0, 4.0, 1.0]])
    prob = np.array([0.0, 0.0, 1.0, 0.0, 8.0, 0.5, 2.0, math.inf, 0.0])
    solve_packed(prob, edges, table)
    probs = np.array([prob, prob])
    probs[1, 8] = 1.0
    solve_flat(probs, np.array([0, 1, 2]), np.array([[0.0, 4.0, 1.0], [0.0, 4.0, 1.0]]),
               np.concatenate([edges, edges]), np.array([0, 4, 8]))
    return time.perf_counter() - t0
