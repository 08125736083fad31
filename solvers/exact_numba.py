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

:func:`solve_records` runs a batch of records (problems -> zones -> edges, no padding) in
parallel over problems (``prange``; ``threads`` sets how many), releasing the GIL; the
threading layer is a fork-safe one (tbb, else workqueue) unless ``NUMBA_THREADING_LAYER`` says
otherwise, and parallel calls from several Python threads take turns. The first
call in a process loads the machine code from numba's on-disk cache (compiling once when
there is none); :func:`warm_up` does that ahead of the control path, and ``comet-opt`` calls
it at start.
"""

from __future__ import annotations

import math
import os
import tempfile
import threading
from pathlib import Path

import numpy as np

from comet_opt.core.problem import TOL_REL, TOL_ULP

__all__ = ["cache_dir", "choose_cache_dir", "warm_up", "solve_record", "solve_scratch",
           "scratch_size", "record_solver", "solve_records", "pack_records", "pack_arrays",
           "tolerance_of", "max_threads", "FREE", "AVOID", "FALLBACK", "INFEASIBLE"]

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


def choose_cache_dir(module_dir: Path, environ=os.environ) -> str | None:
    """Where numba should cache, or None when its own choice works.

    Numba caches beside the module (``__pycache__``) or, when that is read-only (a system
    site-packages, an installed wheel), in the user's cache directory. When neither is writable
    and ``NUMBA_CACHE_DIR`` is unset, a per-user directory under the temporary directory is
    returned, so that ``cache=True`` never fails.
    """
    if environ.get("NUMBA_CACHE_DIR"):
        return environ["NUMBA_CACHE_DIR"]
    if _writable(module_dir / "__pycache__"):
        return None
    home = environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    if _writable(Path(home) / "numba"):
        return None
    uid = os.getuid() if hasattr(os, "getuid") else "user"
    tmp = Path(tempfile.gettempdir()) / f"comet-opt-numba-{uid}"
    tmp.mkdir(parents=True, exist_ok=True)
    return str(tmp)


def cache_dir() -> str | None:
    """Settle numba's cache directory for this module (:func:`choose_cache_dir`), setting
    ``NUMBA_CACHE_DIR`` when a fallback is needed; must run before numba loads the kernels."""
    chosen = choose_cache_dir(Path(__file__).resolve().parent)
    if chosen is not None and not os.environ.get("NUMBA_CACHE_DIR"):
        from numba.core import config

        config.CACHE_DIR = chosen
        os.environ["NUMBA_CACHE_DIR"] = chosen
    return chosen


_CACHE_DIR = cache_dir()

import numba  # noqa: E402  (after the cache directory is settled)
from numba import njit, prange, types  # noqa: E402
from numba.core import cgutils  # noqa: E402
from numba.extending import intrinsic  # noqa: E402
from numba.np.arrayobj import make_array, populate_array  # noqa: E402

if not os.environ.get("NUMBA_THREADING_LAYER"):
    # GNU OpenMP aborts a forked child that runs a parallel kernel after its parent did (the
    # benchmark runner and process pools fork): take a fork-safe layer (tbb, else workqueue).
    numba.config.THREADING_LAYER = "forksafe"

_JIT = {"cache": True, "nogil": True, "fastmath": False, "error_model": "numpy"}
# The blocking search, the avoid stage and its ties are inlined into their callers (numba IR,
# ``inline="always"``): a call passes each array as seven or nine words on the stack, plus a
# reference count call each way, per candidate tested; the compile time is unchanged.


@njit(**_JIT)
def _mod2pi(a):
    """``a % (2 pi)``, Python's (and numba's) float modulo bit for bit, without a call to
    ``fmod`` when ``-2 pi < a < 4 pi`` (every angle the kernel wraps): there ``fmod(a, 2 pi)``
    is ``a`` or ``a - 2 pi``, the latter exact (Sterbenz: ``2 pi <= a < 4 pi``), and a
    negative remainder gets ``2 pi`` added, as ``float_rem`` does; a zero is ``+0.0``.
    The three cases are selects, not branches (which one applies is the angle's luck)."""
    if not -_TWO_PI < a < 2.0 * _TWO_PI:            # far angles and nan (rare)
        return a % _TWO_PI
    w = a - _TWO_PI if a >= _TWO_PI else a + 0.0     # -0.0 -> +0.0, as copysign(0, 2 pi)
    return a + _TWO_PI if a < 0.0 else w


@njit(**_JIT)
def _wrap(x):
    """(x + pi) mod 2 pi - pi, as the reference (result in [-pi, pi))."""
    return _mod2pi(x + _PI) - _PI


@njit(**_JIT)
def _wrap_pi(x):
    """Wrap to (-pi, pi] (SPEC §1)."""
    w = _mod2pi(x + _PI) - _PI
    return _PI if w == -_PI else w


@njit(**_JIT)
def _blocks(path, edges, e0, e1, bl, ux, uy, r, tol):
    """The zone of edges ``e0:e1`` blocks direction ``u`` (exact.blocked_mask); ``bl[i]`` is
    edge ``i``'s offset from the robot."""
    if not path:
        for i in range(e0, e1):
            if r * (edges[i, 0] * ux + edges[i, 1] * uy) - bl[i] >= -tol:
                return False
        return True
    # the interval lo < s < hi of the segment inside the shrunk zone, 0 <= lo < hi at the top
    # of every step. Branch-free in the sign of den (it flips along the polygon in a pattern
    # the predictor cannot learn: a mispredicted branch cost more than the division, now
    # always taken). Each step decides as the case analysis did:
    # - den > 0: q is an upper bound; num <= 0 gives q <= 0 (a signed zero at worst) <= lo,
    #   which empties the interval as the early return did;
    # - den < 0: q is a lower bound; num >= 0 gives q <= 0 <= lo, no change, as before;
    # - den == 0 (or nan): no bound; num <= 0 means the line misses the open half-plane.
    lo = 0.0
    hi = r
    for i in range(e0, e1):
        den = edges[i, 0] * ux + edges[i, 1] * uy
        num = bl[i] - tol
        q = num / den
        hi = q if (den > 0.0) & (q < hi) else hi
        lo = q if (den < 0.0) & (q > lo) else lo
        if (not den > 0.0) & (not den < 0.0) & (num <= 0.0):
            return False
        if not lo < hi:
            return False
    return lo < hi


@njit(**_JIT)
def _inside(edges, e0, e1, bl, ux, uy, r, tol):
    """``c + r u`` lies in the closed zone of edges ``e0:e1`` (exact.inside_mask)."""
    for i in range(e0, e1):
        if r * (edges[i, 0] * ux + edges[i, 1] * uy) - bl[i] > tol:
            return False
    return True


@njit(**_JIT)
def _zone_blocks(path, edges, table, k, bl, ux, uy, r, tol):
    e0 = int(table[k, 0])
    return _blocks(path, edges, e0, e0 + int(table[k, 1]), bl, ux, uy, r, tol)


@njit(**_JIT)
def _may_block(path, circ, k, ux, uy, r):
    """False when zone row ``k`` cannot block direction ``u``: the target (endpoint mode) or
    the segment to it (path mode) misses the zone's bounding circle ``circ[k]`` (centre
    relative to the robot, radius grown by half the tolerance). Blocking needs a point deeper
    than ``tol`` inside the zone, so this never rejects a zone :func:`_blocks` would accept."""
    mx = circ[k, 0]
    my = circ[k, 1]
    rho = circ[k, 2]
    if path:
        t = mx * ux + my * uy
        t = 0.0 if t < 0.0 else (r if t > r else t)
    else:
        t = r
    dx = t * ux - mx
    dy = t * uy - my
    return dx * dx + dy * dy <= rho * rho


@njit(inline="always", **_JIT)
def _first_blocker(path, edges, table, near, circ, skip, hint, bl, ux, uy, r, tol):
    """A zone row other than ``skip`` that blocks direction ``u`` (-1: none), trying row
    ``hint`` (the last blocker found) first; zones whose bounding circle the target or path
    misses are rejected before the exact test (:func:`_may_block`)."""
    if hint >= 0 and hint != skip and near[hint] and _may_block(path, circ, hint, ux, uy, r) \
            and _zone_blocks(path, edges, table, hint, bl, ux, uy, r, tol):
        return hint
    for k in range(table.shape[0]):
        if k == skip or k == hint or not near[k]:
            continue
        if _may_block(path, circ, k, ux, uy, r) and \
                _zone_blocks(path, edges, table, k, bl, ux, uy, r, tol):
            return k
    return -1


# -- candidates in order of distance to the goal: a lazily popped binary heap ---------------
@njit(**_JIT)
def _sift(heap, i, n, dist):
    """Sift ``heap[i]`` down (a min-heap of candidates by ``dist``). The element moves into a
    hole (its distance kept in a register, its slot written once) and the smaller child is a
    select: the same comparisons, so the same heap as swapping, with one branch per level
    instead of two and no reloads of ``dist`` through the stores."""
    x = heap[i]
    dx = dist[x]
    while True:
        c = 2 * i + 1
        if c >= n:
            break
        c1 = c + 1 if c + 1 < n else c           # (no read past the heap)
        hc = heap[c]
        hc1 = heap[c1]
        dc = dist[hc]
        dc1 = dist[hc1]
        if dc1 < dc:
            c = c1
            hc = hc1
            dc = dc1
        if not dc < dx:
            break
        heap[i] = hc
        i = c
    heap[i] = x


@njit(**_JIT)
def _nth(q, order, heap, st, dist):
    """The ``q``-th nearest candidate (popping the heap as far as needed), or -1."""
    while st[0] <= q:
        if st[1] == 0:
            return -1
        order[st[0]] = heap[0]
        st[0] += 1
        st[1] -= 1
        heap[0] = heap[st[1]]
        _sift(heap, 0, st[1], dist)
    return order[q]


@njit(inline="always", **_JIT)
def _direction(t, heading, phis, ux, uy):
    """The direction of candidate ``t`` into ``ux[t], uy[t]``, computed on first use (nan:
    not yet); inlined, so no call passes the arrays."""
    if math.isnan(ux[t]):
        a = heading + phis[t]
        ux[t] = math.cos(a)
        uy[t] = math.sin(a)


@njit(inline="always", **_JIT)
def _ties(ok, phis, dist, n_cand, best, atol):
    """SPEC §6 ties among the admissible candidates within ``atol`` of the nearest (as
    exact._pick): the smaller ``|phi|`` (within ``atol``), then ``phi > 0``, then the nearest
    the goal, then the lowest index."""
    mag_min = math.inf
    for t in range(n_cand):
        if ok[t]:
            if dist[t] <= best + atol:
                mag_min = min(mag_min, abs(_wrap_pi(phis[t])))
            else:
                ok[t] = False
    any_pos = False
    for t in range(n_cand):
        if ok[t]:
            w = _wrap_pi(phis[t])
            if abs(w) <= mag_min + atol:
                any_pos = any_pos or w > 0.0
            else:
                ok[t] = False
    pick = -1
    dbest = math.inf
    for t in range(n_cand):
        if ok[t] and (not any_pos or _wrap_pi(phis[t]) > 0.0) and dist[t] < dbest:
            dbest = dist[t]
            pick = t
    return pick


@njit(inline="always", **_JIT)
def _avoid(path, edges, table, near, circ, bl, phis, dist, order, heap, st, ok, ux, uy, first,
           n_cand, heading, r, tol, atol, has_goal):
    """The best candidate no zone blocks, or -1. ``first[t]`` records a blocker of each
    candidate tested (-1: none); ``phi = 0`` (and its copy without a goal direction) is known
    to be blocked."""
    best = math.inf
    hint_lo = -1                    # the last blocker on either side of the goal
    hint_hi = -1
    phi_g = phis[1]
    q = 0
    # the heap's counters in registers (st shares its buffer with order and heap, so every
    # store to those reloaded them); written back below, for the fallback's _nth
    popped = st[0]
    left = st[1]
    while True:
        # the q-th nearest candidate (:func:`_nth` written out, its counters in registers:
        # a call passing arrays costs reference counts, atomic operations, per candidate)
        while popped <= q and left > 0:
            order[popped] = heap[0]
            popped += 1
            left -= 1
            heap[0] = heap[left]
            _sift(heap, 0, left, dist)
        if popped <= q:
            break
        t = order[q]
        q += 1
        if dist[t] > best + atol:
            break
        if t == 0 or (t == 1 and not has_goal):
            continue
        _direction(t, heading, phis, ux, uy)
        hi = _wrap(phis[t] - phi_g) > 0.0
        k = _first_blocker(path, edges, table, near, circ, -1, hint_hi if hi else hint_lo, bl,
                           ux[t], uy[t], r, tol)
        first[t] = k
        if k >= 0:
            if hi:
                hint_hi = k
            else:
                hint_lo = k
            continue
        ok[t] = True
        if best == math.inf:
            best = dist[t]
    st[0] = popped
    st[1] = left
    if best == math.inf:
        return -1
    return _ties(ok, phis, dist, n_cand, best, atol)


@njit(**_JIT)
def _fallback(path, edges, table, near, circ, bl, phis, dist, order, ok, ux, uy, first,
              n_cand, heading, r, tol, atol, m, bq, boff):
    """The best candidate inside zone row ``m`` and blocked by no other zone, or -1.
    ``first[t]`` is a blocker the avoid stage found (-2: not tested): one other than ``m``
    settles it; else the other zones are tested (only for candidates inside ``m``).

    Only the candidates that can qualify are visited, in order of distance to the goal:
    ``bq[boff[0]:boff[1]]`` (positions in ``order`` of the candidates with no blocker found)
    merged with ``bq[boff[m + 1]:boff[m + 2]]`` (those whose blocker was ``m``); every other
    candidate is settled by its blocker. ``ok`` is all False on entry (no stage before left
    an admissible candidate behind), and stays so when nothing qualifies."""
    if not near[m]:
        return -1
    e0 = int(table[m, 0])
    e1 = e0 + int(table[m, 1])
    best = math.inf
    hint = -1
    i, i1 = boff[0], boff[1]
    j, j1 = boff[m + 1], boff[m + 2]
    while i < i1 or j < j1:
        if j >= j1 or (i < i1 and bq[i] < bq[j]):
            t = order[bq[i]]
            i += 1
        else:
            t = order[bq[j]]
            j += 1
        if dist[t] > best + atol:
            break
        _direction(t, heading, phis, ux, uy)
        if not _inside(edges, e0, e1, bl, ux[t], uy[t], r, tol):
            continue
        k = _first_blocker(path, edges, table, near, circ, m, hint, bl, ux[t], uy[t], r, tol)
        if k >= 0:
            hint = k
            continue
        ok[t] = True
        if best == math.inf:
            best = dist[t]
    if best == math.inf:
        return -1
    return _ties(ok, phis, dist, n_cand, best, atol)


@njit(**_JIT)
def _decide(head, table, edges, cuts, phis, dist, ux, uy, bl, key, order, heap, first, ok,
            near, cand, st, circ, boff, bcur):
    """One problem: ``head`` the record's first fields, ``table`` its zone rows, ``edges`` its
    edge rows (views of the record); the rest is scratch (:func:`_carve`), at least as long
    as this problem needs.

    Returns ``(mode, phi, zone row or -1, n_cuts, tolerance, r, heading, cos, sin)``;
    ``cuts[:n_cuts]`` holds the raw cut deviations afterwards (none in mode free). ``cos`` and
    ``sin`` are those of ``heading + phi`` when a stage already computed them (the answer's
    direction, tested: the same expression, so the same bits), else nan.
    """
    cx, cy, vx, vy, gx, gy, h, cap = head[0], head[1], head[2], head[3], head[4], head[5], \
        head[6], head[7]
    path = head[8] != 0.0
    nk = table.shape[0]
    ne = edges.shape[0]
    r = math.hypot(vx, vy) * h
    heading = math.atan2(vy, vx)
    # 1. the local tolerance, which zones can meet the disk at all, the offsets from c
    x = max(abs(cx), abs(cy)) + r
    for k in range(nk):
        e0 = int(table[k, 0])
        xlo = math.inf
        xhi = -math.inf
        ylo = math.inf
        yhi = -math.inf
        for i in range(e0, e0 + int(table[k, 1])):
            px = edges[i, 2]
            py = edges[i, 3]
            xlo = min(xlo, px)
            xhi = max(xhi, px)
            ylo = min(ylo, py)
            yhi = max(yhi, py)
            bl[i] = edges[i, 0] * (px - cx) + edges[i, 1] * (py - cy)
        if xlo <= cx + r and xhi >= cx - r and ylo <= cy + r and yhi >= cy - r:
            # the largest vertex coordinate, from the box (not a third chain of maxima
            # through the loop, which bounded its speed)
            x = max(x, abs(xlo), abs(xhi), abs(ylo), abs(yhi))
        # bounding circle (centre relative to c): the bounding box's half diagonal (sqrt, not
        # the slower hypot: within an ulp, and the radius is grown below; an overflow to inf
        # rejects nothing, an underflow leaves a zone too thin to block)
        circ[k, 0] = 0.5 * (xlo + xhi) - cx
        circ[k, 1] = 0.5 * (ylo + yhi) - cy
        wx = xhi - xlo
        wy = yhi - ylo
        circ[k, 2] = 0.5 * math.sqrt(wx * wx + wy * wy)
        # a zone off the disk grown by r (> tol) blocks nothing and holds no target
        near[k] = xlo <= cx + 2.0 * r and xhi >= cx - 2.0 * r and \
            ylo <= cy + 2.0 * r and yhi >= cy - 2.0 * r
    tol = TOL_REL * r + TOL_ULP * x
    if not tol < r:
        for k in range(nk):
            near[k] = True
    for k in range(nk):          # radius grown: rounding of the centre and of the distance
        circ[k, 2] = circ[k, 2] * (1.0 + 1e-12) + 0.5 * tol
    # 2. free
    # (the direction of heading + 0.0, as _finish takes it: the same as heading's but for the
    # sign of a zero sine, which no test can see: a signed zero only ever meets a comparison)
    a0 = heading + 0.0
    c0 = math.cos(a0)
    s0 = math.sin(a0)
    if _first_blocker(path, edges, table, near, circ, -1, -1, bl, c0, s0, r, tol) < 0:
        return FREE, 0.0, -1, 0, tol, r, heading, c0, s0
    # the goal direction, which only the stages after free use (a hypot and an atan2 saved
    # when free)
    atol = tol / r
    dx = gx - cx
    dy = gy - cy
    has_goal = math.hypot(dx, dy) > tol
    phi_g = _wrap_pi(math.atan2(dy, dx) - heading) if has_goal else 0.0
    # 3. cuts, in the reference's order: + crossings, - crossings, vertex directions
    n_p = 0
    n_m = 0
    n_v = 0
    off = heading - _PI
    lim = 1.0 + tol / r
    # |bl| > blim puts |bl / r| above lim even after rounding (the margin is 1e-12, the
    # roundings a few ulp): an edge whose line misses the circle is known before the division
    blim = lim * r * (1.0 + 1e-12)
    r2 = (r + tol) * (r + tol)
    # a zone whose bounding circle lies outside the circle of radius r + M, or inside r - M,
    # has no edge crossing the circle (and, outside, no vertex in the disk): M exceeds the
    # rounding of a crossing's edge parameter near tangency (~1.5e-8 r) plus the tolerances
    M = 1e-6 * r + 4.0 * tol
    for k in range(nk):
        if not near[k]:
            continue
        dc = math.sqrt(circ[k, 0] * circ[k, 0] + circ[k, 1] * circ[k, 1])     # M >> an ulp
        if dc - circ[k, 2] > r + M:
            continue
        inner = dc + circ[k, 2] < r - M
        if inner and not path:
            continue
        e0 = int(table[k, 0])
        for i in range(e0, e0 + int(table[k, 1])):
            rx = edges[i, 2] - cx
            ry = edges[i, 3] - cy
            if path:
                d2 = rx * rx + ry * ry
                if d2 <= r2 and d2 > tol * tol:
                    cuts[2 * ne + n_v] = _mod2pi(math.atan2(ry, rx) - off) - _PI
                    n_v += 1
                if inner:
                    continue
            if abs(bl[i]) > blim:
                continue
            s = bl[i] / r
            if not abs(s) <= lim:
                continue
            nx = edges[i, 0]
            ny = edges[i, 1]
            w = r * math.sqrt(max(1.0 - s * s, 0.0))
            tc = ny * rx - nx * ry
            tp = tc + w
            tn = tc - w
            ex = edges[i, 4] - edges[i, 2]
            ey = edges[i, 5] - edges[i, 3]
            # neither crossing on the edge: both before it (tn <= tp < -tol) or both beyond it
            # (tp >= tn > L + tol, L <= |ex| + |ey|); one branch for the two (unpredictable)
            if (tp < -tol) | (tn > 1.0000001 * (abs(ex) + abs(ey)) + tol):
                continue
            # L + tol bracketed without the call to hypot: sqrt of the rounded squares is
            # within 2 ulp of the true length (no under- or overflow in the range tested) and
            # hypot within 1 ulp of it, so llo <= fl(L + tol) <= lhi (rounding is monotone);
            # a bound that falls between them is decided by hypot, as before
            S = math.sqrt(ex * ex + ey * ey)
            llo = S * (1.0 - 4e-15) + tol
            lhi = S * (1.0 + 4e-15) + tol
            if 1e-140 < S < 1e140 and (tp <= llo or tp > lhi) and (tn <= llo or tn > lhi):
                lim_t = llo
            else:
                lim_t = math.hypot(ex, ey) + tol
            okp = tp >= -tol and tp <= lim_t
            okn = tn >= -tol and tn <= lim_t
            if okp or okn:
                ac = math.acos(min(max(s, -1.0), 1.0))
                beta = math.atan2(ny, nx)
                if okp:
                    cuts[n_p] = _mod2pi(beta + ac - off) - _PI
                    n_p += 1
                if okn:
                    cuts[ne + n_m] = _mod2pi(beta - ac - off) - _PI
                    n_m += 1
    for j in range(n_m):
        cuts[n_p + j] = cuts[ne + j]
    for j in range(n_v):
        cuts[n_p + n_m + j] = cuts[2 * ne + j]
    n = n_p + n_m + n_v
    # 4. avoid: candidates 0, the goal direction, the cuts, nearest the goal first
    n_cand = n + 2
    phis[0] = 0.0
    phis[1] = phi_g
    for j in range(n):
        phis[j + 2] = cuts[j]
    for t in range(n_cand):
        dist[t] = abs(_wrap(phis[t] - phi_g)) if has_goal else 0.0
        heap[t] = t
        ux[t] = math.nan
        first[t] = -2
        ok[t] = False
    for i in range(n_cand // 2 - 1, -1, -1):
        _sift(heap, i, n_cand, dist)
    st[0] = 0
    st[1] = n_cand
    # path mode: a zone holding the robot (deeper than tol) blocks every direction
    holder = -1
    if path:
        for k in range(nk):
            # c outside the zone's bounding circle is not deeper than tol inside it (the
            # premise of _may_block, at the segment's start): no need to scan the edges
            if circ[k, 0] * circ[k, 0] + circ[k, 1] * circ[k, 1] > circ[k, 2] * circ[k, 2]:
                continue
            e0 = int(table[k, 0])
            held = True
            for i in range(e0, e0 + int(table[k, 1])):
                if not bl[i] - tol > 0.0:
                    held = False
                    break
            if held:
                holder = k
                break
    if holder >= 0:
        for t in range(n_cand):
            first[t] = holder
        _nth(n_cand - 1, order, heap, st, dist)
        best = -1
    else:
        best = _avoid(path, edges, table, near, circ, bl, phis, dist, order, heap, st, ok, ux, uy,
                      first, n_cand, heading, r, tol, atol, has_goal)
    if best >= 0:
        return AVOID, phis[best], -1, n, tol, r, heading, ux[best], uy[best]
    # 5. fallback: group zones under the cap, ascending cohesion, ties lower index
    nc = 0
    for k in range(nk):
        coh = table[k, 2]
        if not math.isnan(coh) and coh <= cap:
            cand[nc] = k
            key[nc] = coh
            nc += 1
    if nc:
        _nth(n_cand - 1, order, heap, st, dist)                 # the full order
        # candidates bucketed by the blocker found (slot 0: none), in order; the heap is
        # free now and holds the buckets (positions in order)
        for s in range(nk + 2):
            boff[s] = 0
        for q in range(n_cand):
            f = first[order[q]]
            boff[(f + 1 if f >= 0 else 0) + 1] += 1
        for s in range(nk + 1):
            boff[s + 1] += boff[s]
            bcur[s] = boff[s]
        for q in range(n_cand):
            f = first[order[q]]
            slot = f + 1 if f >= 0 else 0
            heap[bcur[slot]] = q
            bcur[slot] += 1
        _sort_candidates(cand, key, nc)
        for j in range(nc):
            m = cand[j]
            best = _fallback(path, edges, table, near, circ, bl, phis, dist, order, ok, ux,
                             uy, first, n_cand, heading, r, tol, atol, m, heap, boff)
            if best >= 0:
                return FALLBACK, phis[best], m, n, tol, r, heading, ux[best], uy[best]
    return INFEASIBLE, math.nan, -1, n, tol, r, heading, math.nan, math.nan


# -- views without reference counts -----------------------------------------------------------
# A view numba makes of an array shares its owner's reference count, and creating, passing and
# dropping views costs atomic increments and decrements (a fifth of a small problem's time went
# to them and to reshaping). The views below carry no owner: whoever calls ``_solve_core``
# holds the record and the scratch buffer (its arguments) while it runs, which is all these
# views need.
def _raw_view(ndim, as_int):
    """An intrinsic ``view(arr, start, shape)``: the C-contiguous ``shape`` block of ``arr``'s
    elements from flat index ``start`` (float64, or the same bytes as int64 with ``as_int``),
    with no owner (``meminfo`` null)."""
    @intrinsic
    def view(typingctx, arr, start, shape):
        dtype = types.int64 if as_int else arr.dtype
        retty = types.Array(dtype, ndim, "C")

        def codegen(context, builder, sig, args):
            src = make_array(sig.args[0])(context, builder, args[0])
            dst = make_array(retty)(context, builder)
            data = builder.bitcast(builder.gep(src.data, [args[1]]), dst.data.type)
            item = context.get_abi_sizeof(context.get_data_type(dtype))
            dims = cgutils.unpack_tuple(builder, args[2], ndim) if ndim > 1 else [args[2]]
            strides = []
            step = context.get_constant(types.intp, item)
            for d in reversed(dims):
                strides.insert(0, step)
                step = builder.mul(step, d)
            populate_array(dst, data=data, shape=cgutils.pack_array(builder, dims),
                           strides=cgutils.pack_array(builder, strides),
                           itemsize=context.get_constant(types.intp, item), meminfo=None)
            return dst._getvalue()

        return retty(arr, start, shape), codegen
    return view


_f1 = _raw_view(1, False)
_i1 = _raw_view(1, True)
_f2 = _raw_view(2, False)


@njit(**_JIT)
def _sort_candidates(cand, key, nc):
    """``cand[:nc]`` (zone rows in ascending order) sorted by ``key[:nc]`` in place, stably
    (ties: lower row first, as a stable argsort): insertion sort for the usual handful, no
    allocation; a mergesort argsort beyond 32."""
    if nc > 32:
        srt = np.argsort(key[:nc], kind="mergesort")
        c = cand[:nc][srt]
        k = key[:nc][srt]
        cand[:nc] = c
        key[:nc] = k
        return
    for j in range(1, nc):
        cj = cand[j]
        kj = key[j]
        i = j
        while i > 0 and key[i - 1] > kj:
            cand[i] = cand[i - 1]
            key[i] = key[i - 1]
            i -= 1
        cand[i] = cj
        key[i] = kj


@njit(**_JIT)
def scratch_size(K, E):
    """float64 entries of the scratch for problems of up to ``K`` zones and ``E`` edges
    (:func:`_carve`)."""
    nt = 3 * E + 2
    return (3 * E + 4 * nt + E + K + 3 * K) + (4 * nt + 2 * K + 2 + 2 * (K + 2))


@njit(**_JIT)
def _carve(buf, K, E):
    """The scratch of :func:`_decide` for ``K`` zones and ``E`` edges as owner-less views of
    one float64 buffer (:func:`scratch_size` entries at least; the integer part is the same
    bytes viewed as int64). The caller keeps ``buf`` alive while they are used."""
    nt = 3 * E + 2
    a = 3 * E
    b = a + 4 * nt
    c = b + E
    n = c + 4 * K                                      # the int64 part
    return (_f1(buf, 0, a), _f1(buf, a, nt), _f1(buf, a + nt, nt), _f1(buf, a + 2 * nt, nt),
            _f1(buf, a + 3 * nt, nt), _f1(buf, b, E), _f1(buf, c, K), _i1(buf, n, nt),
            _i1(buf, n + nt, nt), _i1(buf, n + 2 * nt, nt), _i1(buf, n + 3 * nt, nt),
            _i1(buf, n + 4 * nt, K), _i1(buf, n + 4 * nt + K, K),
            _i1(buf, n + 4 * nt + 2 * K, 2), _f2(buf, c + K, (K, 3)),
            _i1(buf, n + 4 * nt + 2 * K + 2, K + 2), _i1(buf, n + 4 * nt + 3 * K + 4, K + 2))


@njit(**_JIT)
def _views(rec, o):
    """``(head, table, edges)``: owner-less views of the record at ``rec[o:]``
    (exact.RECORD_HEAD)."""
    K = int(rec[o + 9])
    E = int(rec[o + 10])
    if K < 0 or E < 0 or o + 11 + 4 * K + 6 * E > rec.size:   # the views are unchecked
        raise ValueError("record: its zone and edge counts overrun the buffer")
    return _f1(rec, o, 11), _f2(rec, o + 11, (K, 4)), _f2(rec, o + 11 + 4 * K, (E, 6))


@njit(**_JIT)
def _finish(head, table, mode, phi, row, r, heading, cu, su):
    """``(phi, zone index, target x, target y, objective)`` of a core answer (``r``,
    ``heading`` and the direction ``(cu, su)`` of ``heading + phi``, nan when not known, as the
    core computed them)."""
    if mode == INFEASIBLE:
        return math.nan, -1, math.nan, math.nan, math.nan
    if phi <= -_PI or math.isnan(cu):            # phi -pi is reported as pi: its own direction
        if phi <= -_PI:
            phi = _PI
        a = heading + phi
        cu = math.cos(a)
        su = math.sin(a)
    zone = int(table[row, 3]) if row >= 0 else -1
    tx = head[0] + r * cu
    ty = head[1] + r * su
    return phi, zone, tx, ty, math.hypot(tx - head[4], ty - head[5])


@njit(**_JIT)
def _solve_core(rec, o, cuts, buf):
    """The record at ``rec[o:]`` decided in scratch ``buf`` (:func:`scratch_size` entries),
    the raw cuts written to ``cuts`` (``3 E`` entries; it may be ``buf``'s first ``3 E``):
    ``(mode code, phi, zone index or -1, n_cuts, target x, target y, objective, tolerance)``.
    ``rec``, ``cuts`` and ``buf`` are arguments, held by the caller while the views of them
    are used."""
    head, table, edges = _views(rec, o)
    (_, phis, dist, ux, uy, bl, key, order, heap, first, ok, near, cand, st, circ, boff,
     bcur) = _carve(buf, table.shape[0], edges.shape[0])
    mode, phi, row, n, tol, r, heading, cu, su = _decide(head, table, edges, cuts, phis, dist,
                                                         ux, uy, bl, key, order, heap, first, ok,
                                                         near, cand, st, circ, boff, bcur)
    phi, zone, tx, ty, obj = _finish(head, table, mode, phi, row, r, heading, cu, su)
    return mode, phi, zone, n, tx, ty, obj, tol


@njit(**_JIT)
def _solve_record(rec, cuts):
    return _solve_core(rec, 0, cuts, np.empty(scratch_size(int(rec[9]), int(rec[10]))))


@njit(**_JIT)
def solve_record(rec, cuts):
    """One problem's record (:func:`comet_opt.solvers.exact.record`): ``(mode code, phi, zone
    index or -1, n_cuts, target x, target y, objective)``; ``cuts[:n_cuts]`` receives the raw
    cut deviations (``cuts`` needs ``3 E`` entries)."""
    if cuts.size < 3 * int(rec[10]):
        raise ValueError("cuts: needs 3 entries per edge of the record")
    mode, phi, zone, n, tx, ty, obj, _ = _solve_record(rec, cuts)
    return mode, phi, zone, n, tx, ty, obj


@njit(**_JIT)
def solve_scratch(rec, buf):
    """:func:`solve_record` in the caller's scratch ``buf`` (float64; a fresh one is taken when
    it has fewer than :func:`scratch_size` entries): the same answer, without allocating. The
    cuts are not kept (:func:`solve_record` gives them again)."""
    need = scratch_size(int(rec[9]), int(rec[10]))
    if buf.shape[0] < need:
        buf = np.empty(need)
    mode, phi, zone, n, tx, ty, obj, _ = _solve_core(rec, 0, buf, buf)
    return mode, phi, zone, n, tx, ty, obj


def record_solver(rec: np.ndarray, cuts: np.ndarray, kernel=None):
    """``kernel`` (default :func:`solve_record`; also :func:`solve_scratch`) for arguments typed
    like ``rec`` and ``cuts``, as the compiled entry point itself when numba exposes it (it
    skips the per-call type dispatch, about a third of a microsecond; the caller guarantees the
    types: read-only C-contiguous float64 records and writable float64 buffers), else the
    dispatcher."""
    kernel = solve_record if kernel is None else kernel
    kernel(rec, cuts)
    try:
        sig = (numba.typeof(rec), numba.typeof(cuts))
        for key, res in kernel.overloads.items():
            if tuple(key) == sig:
                return res.entry_point
    except (AttributeError, TypeError):              # another numba: keep the dispatcher
        pass
    return kernel


def tolerance_of(rec: np.ndarray) -> float:
    """The tolerance the kernel decides one record with (tests compare it with
    :attr:`~comet_opt.core.problem.DeviationProblem.tolerance`)."""
    return float(_solve_record(rec, np.empty(3 * int(rec[10])))[7])


@njit(**_JIT)
def _solve_range(buf, offsets, b0, b1, mode, phi, zone, objective):
    """Records ``b0 <= b < b1`` on the calling thread, in one scratch buffer."""
    K = 0
    E = 0
    for b in range(b0, b1):
        K = max(K, int(buf[offsets[b] + 9]))
        E = max(E, int(buf[offsets[b] + 10]))
    scratch = np.empty(scratch_size(K, E))
    for b in range(b0, b1):
        md, ph, zn, _, _, _, obj, _ = _solve_core(buf, offsets[b], scratch, scratch)
        mode[b] = md
        phi[b] = ph
        zone[b] = zn
        objective[b] = obj


@njit(parallel=True, **_JIT)
def _solve_records(buf, offsets, chunks, mode, phi, zone, objective):
    """Every record ``buf[offsets[b]:offsets[b + 1]]``, in parallel over chunks of
    problems (``chunks[j]:chunks[j + 1]``)."""
    for j in prange(chunks.shape[0] - 1):
        _solve_range(buf, offsets, chunks[j], chunks[j + 1], mode, phi, zone, objective)


@njit(**_JIT)
def pack_records(head, zone_ptr, rows, edge_ptr, edges, offsets, buf):
    """Write records into ``buf`` (at ``offsets``) from per-problem ``head`` rows ``(B, 11)``,
    zone rows ``(K, 4)`` and edge rows ``(E, 6)``, problem ``b`` owning zones
    ``zone_ptr[b]:zone_ptr[b + 1]`` and edges ``edge_ptr[b]:edge_ptr[b + 1]``
    (:meth:`comet_opt.solvers.batched.FlatBatch.from_arrays`)."""
    for b in range(head.shape[0]):
        o = offsets[b]
        for j in range(11):
            buf[o + j] = head[b, j]
        o += 11
        for k in range(zone_ptr[b], zone_ptr[b + 1]):
            for j in range(4):
                buf[o + j] = rows[k, j]
            o += 4
        for i in range(edge_ptr[b], edge_ptr[b + 1]):
            for j in range(6):
                buf[o + j] = edges[i, j]
            o += 6


@njit(**_JIT)
def pack_arrays(head, zfirst, ecum, cohesion, zindex, eprob, normals, starts, ends, offsets,
                buf):
    """Write records into ``buf`` (at ``offsets``) straight from per-problem ``head`` rows
    ``(B, 11)``, per-zone first edges ``ecum``, ``cohesion`` and index in the problem
    ``zindex``, and per-edge ``normals``,
    ``starts`` and ``ends`` ``(E, 2)``, problem ``b`` owning zones ``zfirst[b]:zfirst[b + 1]``
    and edges ``eprob[b]:eprob[b + 1]`` (:meth:`comet_opt.solvers.batched.FlatBatch.from_arrays`:
    the same records as :func:`pack_records`, in one pass without the intermediate rows)."""
    for b in range(head.shape[0]):
        o = offsets[b]
        for j in range(11):
            buf[o + j] = head[b, j]
        o += 11
        z0 = zfirst[b]
        for k in range(z0, zfirst[b + 1]):
            buf[o] = ecum[k] - eprob[b]
            buf[o + 1] = ecum[k + 1] - ecum[k]
            buf[o + 2] = cohesion[k]
            buf[o + 3] = zindex[k]
            o += 4
        for i in range(eprob[b], eprob[b + 1]):
            buf[o] = normals[i, 0]
            buf[o + 1] = normals[i, 1]
            buf[o + 2] = starts[i, 0]
            buf[o + 3] = starts[i, 1]
            buf[o + 4] = ends[i, 0]
            buf[o + 5] = ends[i, 1]
            o += 6


#: Batches smaller than this run on the calling thread (no thread pool start-up).
PARALLEL_MIN = 256
_PARALLEL_LOCK = threading.Lock()


def solve_records(buf: np.ndarray, offsets: np.ndarray, threads: int | None = None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Records concatenated in ``buf``, record ``b`` at ``offsets[b]:offsets[b + 1]``:
    ``(mode, phi, zone, objective)`` arrays (``zone``: problem zone index, -1 unless fallback;
    ``phi`` and ``objective`` nan when infeasible). ``threads`` (default: numba's, one per
    core) sets the parallelism; the GIL is released while the kernel runs."""
    B = offsets.shape[0] - 1
    mode = np.empty(B, dtype=np.int64)
    phi = np.empty(B)
    zone = np.empty(B, dtype=np.int64)
    obj = np.empty(B)
    if B <= 0:
        return mode, phi, zone, obj
    n = max_threads() if threads is None else max(1, min(int(threads), max_threads()))
    if n == 1 or B < PARALLEL_MIN:
        _solve_range(buf, offsets, 0, B, mode, phi, zone, obj)
        return mode, phi, zone, obj
    # chunks of about equal work (record sizes), several per thread for balance
    work = np.cumsum(np.diff(offsets))
    cuts = np.searchsorted(work, np.linspace(0, work[-1], 8 * n + 1)[1:-1])
    chunks = np.unique(np.concatenate([[0], cuts, [B]])).astype(np.int64)
    with _PARALLEL_LOCK:                       # the fork-safe layer is not thread-safe
        prev = numba.get_num_threads()
        numba.set_num_threads(n)
        try:
            _solve_records(buf, offsets, chunks, mode, phi, zone, obj)
        finally:
            numba.set_num_threads(prev)
    return mode, phi, zone, obj


def max_threads() -> int:
    """How many threads :func:`solve_records` may use (numba's ``NUMBA_NUM_THREADS``)."""
    return int(numba.config.NUMBA_NUM_THREADS)


def warm_up(batched: bool = False) -> float:
    """Load (or, the first time on a machine, compile) the kernel of the control path (one
    problem), and with ``batched`` the batch kernels too (batches on the calling thread,
    packing; otherwise they load on the first batch, a compile of about 8 s the first time on
    a machine); returns seconds taken."""
    import time

    t0 = time.perf_counter()
    edges = np.array([[1.0, 0.0, 4.5, -2.0, 4.5, 2.0], [0.0, 1.0, 4.5, 2.0, 0.5, 2.0],
                      [-1.0, 0.0, 0.5, 2.0, 0.5, -2.0], [0.0, -1.0, 0.5, -2.0, 4.5, -2.0]])
    head = [0.0, 0.0, 1.0, 0.0, 8.0, 0.5, 2.0, math.inf, 0.0, 1.0, 4.0]
    rec = np.concatenate([head, [0.0, 4.0, 1.0, 0.0], edges.ravel()])
    rec.setflags(write=False)                    # records are read-only (exact.record)
    solve_record(rec, np.empty(12))
    solve_scratch(rec, np.empty(scratch_size(1, 4)))
    if not batched:
        return time.perf_counter() - t0
    path = rec.copy()
    path[8] = 1.0
    buf = np.concatenate([rec, path])
    offsets = np.array([0, rec.size, 2 * rec.size])
    out = (np.empty(2, np.int64), np.empty(2), np.empty(2, np.int64), np.empty(2))
    _solve_range(buf, offsets, 0, 2, *out)
    # the parallel kernel loads on the first batch that uses threads: loading it starts the
    # threading layer's workers, and a process with threads pays for them in every malloc
    packed = np.empty(rec.size)
    pack_records(np.array([rec[:11]]), np.array([0, 1]), np.array([rec[11:15]]),
                 np.array([0, 4]), edges, np.array([0, rec.size]), packed)
    pack_arrays(np.array([rec[:11]]), np.array([0, 1]), np.array([0, 4]),
                np.array([1.0]), np.array([0], np.int64), np.array([0, 4]),
                np.ascontiguousarray(edges[:, 0:2]),
                np.ascontiguousarray(edges[:, 2:4]), np.ascontiguousarray(edges[:, 4:6]),
                np.array([0, rec.size]), packed)
    return time.perf_counter() - t0
