"""The planners' hot loops compiled with numba (extra ``[fast]``), bit for bit the numpy code's.

Eight kernels, each the compiled twin of numpy code that stays the reference it is tested
against (``tests/test_planner_kernels.py``: ``np.array_equal``, not a tolerance):

* :func:`track` -- :func:`comet_opt.planners.ttc.track_targets` from one start state;
* :func:`person_gaps` -- :func:`comet_opt.planners.ttc.calc_person_gap_minima`'s loop over
  the people within reach;
* :func:`wall_gaps` -- :func:`comet_opt.planners.ttc.calc_wall_gaps`;
* :func:`arrival`, :func:`first_crossing`, :func:`min_until` -- the tails of
  :func:`comet_opt.planners.ttc.calc_rollout_costs`: ``calc_arrival``, and
  ``calc_time_to_collision`` and the row minima of the gaps with what follows an arrival
  masked;
* :func:`nav_lookup` -- :class:`comet_opt.planners.navigation.NavigationFunction`'s lookup;
* :func:`grid_dijkstra` -- the 16-connected grid Dijkstra of
  :func:`comet_opt.planners.navigation.navigation_function` (scipy's ``csgraph.dijkstra``
  on the same graph). With positive weights every node's distance is the float minimum over
  its settled neighbours of ``d(u) + w``, which does not depend on the order in which a heap
  breaks ties: any correct Dijkstra returns the same bits.

Bit-identity holds because each kernel performs the numpy code's floating-point operations in
the same order (``fastmath`` off, so no fused multiply-adds or reassociation), numpy's
``minimum``/``maximum`` keep the first operand on ties as the ternaries here do, and
``math.cos``/``sin``/``sqrt`` return what numpy's ufuncs return on these machines (both call
the C library; the tests check it on the machine they run on). So a trial's rows do not depend
on whether numba is installed. Inputs must be finite (the planners' are).

The first call in a process loads the machine code from numba's on-disk cache (compiling once,
a few seconds, when there is none); :func:`warm_up` does it ahead of the control path.
"""

from __future__ import annotations

import math

import numpy as np

from comet_opt.solvers.exact_numba import cache_dir

cache_dir()          # numba's cache directory settled before the kernels load (exact_numba)

from numba import njit  # noqa: E402

__all__ = ["track", "person_gaps", "wall_gaps", "grid_dijkstra", "nav_lookup", "warm_up"]

_JIT = {"cache": True, "nogil": True, "fastmath": False, "error_model": "numpy"}
_PI = math.pi
_TWO_PI = 2.0 * math.pi


@njit(**_JIT)
def _min(a, b):
    return a if a <= b else b          # np.minimum: the first operand on ties


@njit(**_JIT)
def _max(a, b):
    return a if a >= b else b          # np.maximum: the first operand on ties


@njit(**_JIT)
def track(x, y, heading, v, omega, hp, inv, u, steps, max_v, max_reverse, max_omega,
          max_accel, max_alpha, inv_tau, stop):
    """``track_targets`` from one start state; ``hp`` the distinct target headings, ``inv``
    each rollout's index into them, ``u`` the cruise speeds, ``stop`` the step from which each
    rollout's cruise speed is 0. Returns ``X, Y, TH, V, W``."""
    H = hp.shape[0]
    K = steps.shape[0]
    S = u.shape[0]
    THh = np.empty((H, K + 1))
    Wh = np.empty((H, K + 1))
    COS = np.empty((H, K))
    for i in range(H):                              # heading, step by step
        th = heading
        ww = omega
        THh[i, 0] = th
        Wh[i, 0] = ww
        for k in range(K):
            h = steps[k]
            e = (hp[i] - th + _PI) % _TWO_PI - _PI
            ae = abs(e)
            w_des = math.copysign(_min(_min(ae * inv_tau, max_omega),
                                       math.sqrt((2.0 * max_alpha) * ae)), e)
            ww_new = _min(_max(w_des, ww - max_alpha * h), ww + max_alpha * h)
            COS[i, k] = _max(math.cos(e), 0.0)
            th = th + (0.5 * h) * (ww + ww_new)
            ww = ww_new
            THh[i, k + 1] = th
            Wh[i, k + 1] = ww
    # cos and sin of the heading at every sample and mid-step (Simpson's rule)
    C = np.empty((H, K + 1))
    SN = np.empty((H, K + 1))
    CM = np.empty((H, K))
    SM = np.empty((H, K))
    for i in range(H):
        for k in range(K + 1):
            C[i, k] = math.cos(THh[i, k])
            SN[i, k] = math.sin(THh[i, k])
        for k in range(K):
            mid = THh[i, k] + (0.125 * steps[k]) * (3.0 * Wh[i, k] + Wh[i, k + 1])
            CM[i, k] = math.cos(mid)
            SM[i, k] = math.sin(mid)
    X = np.empty((S, K + 1))
    Y = np.empty((S, K + 1))
    TH = np.empty((S, K + 1))
    V = np.empty((S, K + 1))
    W = np.empty((S, K + 1))
    for s in range(S):                              # speed and position, step by step
        i = inv[s]
        vv = v
        V[s, 0] = vv
        for k in range(K):
            h = steps[k]
            us = u[s] if k < stop[s] else 0.0
            v_des = _min(_max(us * COS[i, k], -max_reverse), max_v)
            vv = _min(_max(v_des, vv - max_accel * h), vv + max_accel * h)
            V[s, k + 1] = vv
        X[s, 0] = x
        Y[s, 0] = y
        ax = 0.0
        ay = 0.0
        for k in range(K):
            h6 = steps[k] / 6.0
            v0 = V[s, k]
            v1 = V[s, k + 1]
            vm = 0.5 * (v0 + v1)
            dx = h6 * (v0 * C[i, k] + 4.0 * vm * CM[i, k] + v1 * C[i, k + 1])
            dy = h6 * (v0 * SN[i, k] + 4.0 * vm * SM[i, k] + v1 * SN[i, k + 1])
            ax = dx if k == 0 else ax + dx          # np.cumsum: sequential
            ay = dy if k == 0 else ay + dy
            X[s, k + 1] = x + ax
            Y[s, k + 1] = y + ay
        for k in range(K + 1):
            TH[s, k] = THh[i, k]
            W[s, k] = Wh[i, k]
    return X, Y, TH, V, W


@njit(**_JIT)
def person_gaps(X, Y, PX, PY, thr, contact, keep, relevant, same, VC, VS, moving,
                with_motion):
    """``calc_person_gap_minima``'s loop: ``PX, PY`` the predicted positions ``(K + 1, N)``,
    ``relevant`` the people within reach. Returns ``G``, the clearance before its
    ``clearance_margin`` cut (``C``, or the squared distances ``C2`` when ``same``) and ``F``
    (all ``inf`` without ``with_motion``)."""
    S, K1 = X.shape
    G = np.full((S, K1), np.inf)
    CC = np.full((S, K1), np.inf)        # C2 when every contact is equal, else C
    F = np.full((S, K1), np.inf)
    for jj in range(relevant.shape[0]):
        j = relevant[jj]
        t = thr[j]
        tt = t * t
        half = 0.5 / t
        cj = contact[j]
        met = False
        for s in range(S):
            for k in range(K1):
                dx = X[s, k] - PX[k, j]
                dy = Y[s, k] - PY[k, j]
                d2 = dx * dx + dy * dy
                g = (d2 - tt) * half
                if g < G[s, k]:
                    G[s, k] = g
                if g < 0.0:
                    met = True
                if keep[j]:
                    c = d2 if same else math.sqrt(d2) - cj
                    if c < CC[s, k]:
                        CC[s, k] = c
        if with_motion and met:          # only people some rollout meets count
            for s in range(S):
                for k in range(K1):
                    dx = X[s, k] - PX[k, j]
                    dy = Y[s, k] - PY[k, j]
                    if moving[s, k] and (VC[s, k] * dx + VS[s, k] * dy) < 0.0:
                        d2 = dx * dx + dy * dy
                        g = (d2 - tt) * half
                        if g < F[s, k]:
                            F[s, k] = g
    return G, CC, F


@njit(**_JIT)
def arrival(X, Y, gx, gy, tol):
    """``calc_arrival``: the first sample of each rollout within ``tol`` of ``(gx, gy)``,
    ``K + 1`` when none."""
    S, K1 = X.shape
    out = np.full(S, K1, np.int64)
    for s in range(S):
        for k in range(K1):
            if math.hypot(gx - X[s, k], gy - Y[s, k]) <= tol:
                out[s] = k
                break
    return out


@njit(**_JIT)
def first_crossing(gaps, arrival, times, offset):
    """``calc_time_to_collision`` of ``gaps - offset`` with every sample after a rollout's
    ``arrival`` taken as ``inf`` (the trial is over there)."""
    S, K1 = gaps.shape
    out = np.full(S, np.inf)
    for s in range(S):
        last = arrival[s] if arrival[s] < K1 else K1 - 1
        for k in range(last + 1):
            g1 = gaps[s, k] - offset
            if g1 < 0.0:
                if k == 0:
                    out[s] = 0.0
                else:
                    g0 = gaps[s, k - 1] - offset
                    frac = g0 / _max(g0 - g1, 1e-12) if math.isfinite(g0) else 1.0
                    out[s] = times[k - 1] + frac * (times[k] - times[k - 1])
                break
    return out


@njit(**_JIT)
def min_until(A, arrival):
    """Each row's smallest entry up to and including its ``arrival`` sample (``inf`` when
    empty): ``np.where(after, inf, A).min(axis=1)``."""
    S, K1 = A.shape
    out = np.full(S, np.inf)
    for s in range(S):
        last = arrival[s] if arrival[s] < K1 else K1 - 1
        m = np.inf
        for k in range(last + 1):
            a = A[s, k]
            if a < m or a != a:             # np.min: a NaN wins
                m = a
                if a != a:
                    break
        out[s] = m
    return out


@njit(**_JIT)
def wall_gaps(X, Y, walls, radius):
    """``calc_wall_gaps`` on ``walls`` ``(M, 2, 2)`` (at least one)."""
    S, K1 = X.shape
    out = np.full((S, K1), np.inf)
    for m in range(walls.shape[0]):
        ax = walls[m, 0, 0]
        ay = walls[m, 0, 1]
        ux = walls[m, 1, 0] - ax
        uy = walls[m, 1, 1] - ay
        L2 = _max(ux * ux + uy * uy, 1e-12)
        for s in range(S):
            for k in range(K1):
                px = X[s, k] - ax
                py = Y[s, k] - ay
                t = _min(_max((px * ux + py * uy) / L2, 0.0), 1.0)
                dx = px - t * ux
                dy = py - t * uy
                d2 = dx * dx + dy * dy
                if d2 < out[s, k]:
                    out[s, k] = d2
    for s in range(S):
        for k in range(K1):
            out[s, k] = math.sqrt(out[s, k]) - radius
    return out


@njit(**_JIT)
def grid_dijkstra(blocked, source, di, dj, w):
    """Path length from cell ``source`` ``(i, j)`` over the free cells of ``blocked``
    ``(H, W)``, moving by ``(di[m], dj[m])`` at cost ``w[m]`` (both directions); ``inf`` where
    unreachable (and on blocked cells)."""
    H, Wd = blocked.shape
    n = H * Wd
    dist = np.full(n, np.inf)
    done = np.zeros(n, np.bool_)
    heap_d = np.empty(16 * n + 1)           # a binary heap of (distance, cell), lazy deletion
    heap_c = np.empty(16 * n + 1, np.int64)
    src = source[0] * Wd + source[1]
    dist[src] = 0.0
    heap_d[0] = 0.0
    heap_c[0] = src
    size = 1
    M = di.shape[0]
    while size > 0:
        d = heap_d[0]
        c = heap_c[0]
        size -= 1
        if size > 0:                         # pop: the last element sifts down from the root
            ld = heap_d[size]
            lc = heap_c[size]
            p = 0
            while True:
                q = 2 * p + 1
                if q >= size:
                    break
                if q + 1 < size and heap_d[q + 1] < heap_d[q]:
                    q += 1
                if heap_d[q] < ld:
                    heap_d[p] = heap_d[q]
                    heap_c[p] = heap_c[q]
                    p = q
                else:
                    break
            heap_d[p] = ld
            heap_c[p] = lc
        if done[c]:
            continue
        done[c] = True
        ci = c // Wd
        cj = c - ci * Wd
        for m in range(M):
            ni = ci + di[m]
            nj = cj + dj[m]
            if ni < 0 or ni >= H or nj < 0 or nj >= Wd or blocked[ni, nj]:
                continue
            nc = ni * Wd + nj
            if done[nc]:
                continue
            nd = d + w[m]
            if nd < dist[nc]:
                dist[nc] = nd
                p = size                     # push: sift up
                size += 1
                while p > 0:
                    q = (p - 1) // 2
                    if heap_d[q] > nd:
                        heap_d[p] = heap_d[q]
                        heap_c[p] = heap_c[q]
                        p = q
                    else:
                        break
                heap_d[p] = nd
                heap_c[p] = nc
    return dist.reshape(H, Wd)


@njit(**_JIT)
def nav_lookup(X, Y, gx, gy, ox, oy, resolution, values):
    """``NavigationFunction.__call__`` on flat ``X, Y``: bilinear on ``values`` inside the
    grid, the straight line to ``(gx, gy)`` outside."""
    H, Wd = values.shape
    n = X.shape[0]
    out = np.empty(n)
    for m in range(n):
        x = X[m]
        y = Y[m]
        fx = (x - ox) / resolution
        fy = (y - oy) / resolution
        if not (fx >= 0 and fx <= H - 1 and fy >= 0 and fy <= Wd - 1):
            out[m] = math.hypot(gx - x, gy - y)
            continue
        i = min(max(int(math.floor(fx)), 0), H - 2)
        j = min(max(int(math.floor(fy)), 0), Wd - 2)
        a = _min(_max(fx - i, 0.0), 1.0)
        b = _min(_max(fy - j, 0.0), 1.0)
        out[m] = ((1 - a) * (1 - b) * values[i, j] + a * (1 - b) * values[i + 1, j]
                  + (1 - a) * b * values[i, j + 1] + a * b * values[i + 1, j + 1])
    return out


def warm_up() -> None:
    """Load (or compile once) every kernel on tiny inputs."""
    z = np.zeros((1, 2))
    track(0.0, 0.0, 0.0, 0.0, 0.0, np.zeros(1), np.zeros(1, np.int64), np.zeros(1),
          np.full(1, 0.2), 0.7, 0.0, 1.0, 0.3, 1.0, 1.0, np.ones(1, np.int64))
    person_gaps(z, z, z, z, np.ones(1), np.ones(1), np.ones(1, np.bool_),
                np.zeros(1, np.int64), True, z, z, np.zeros((1, 2), np.bool_), True)
    wall_gaps(z, z, np.zeros((1, 2, 2)), 0.1)
    arrival(z, z, 0.0, 0.0, 0.1)
    first_crossing(z, np.zeros(1, np.int64), np.zeros(2), 0.0)
    min_until(z, np.zeros(1, np.int64))
    grid_dijkstra(np.zeros((2, 2), np.bool_), np.zeros(2, np.int64), np.ones(1, np.int64),
                  np.zeros(1, np.int64), np.ones(1))
    nav_lookup(np.zeros(1), np.zeros(1), 1.0, 0.0, 0.0, 0.0, 0.1, np.zeros((2, 2)))
