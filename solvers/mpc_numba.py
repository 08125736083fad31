"""Compiled parts of :meth:`comet_opt.solvers.mpc.MPCController.step` (extra ``[fast]``).

The controller's own work around the backend solve is numpy on arrays of a few dozen entries,
so numpy's per-call overhead, not arithmetic, is its cost (issue 15: the step's Python
overhead). Two parts are compiled here, each the same arithmetic as its numpy reference in
:mod:`comet_opt.solvers.mpc`, which stays the path without numba and is tested against these:

* :func:`translating_rows`: the half-space rows of zones that move rigidly
  (``MPCController._translating_halfspaces`` with
  :func:`~comet_opt.solvers.mpc.select_halfspaces`): candidate zones within reach, the nearest
  ``max_zones`` (ties by index), and per stage the separating half-space chosen from the
  warm-start position in the zone's own frame, shifted back;
* :func:`reference_profile`: the speed profile and interpolation of
  :func:`~comet_opt.solvers.mpc.reference_path` along a polyline.

Zones come as their normals and vertices concatenated (:class:`~comet_opt.core.problem.Zone`
``A`` and ``vertices``), with ``counts`` edges per zone.
"""

from __future__ import annotations

import math

import numpy as np

from .exact_numba import _JIT, njit

__all__ = ["translating_rows", "reference_profile", "warm_up"]


@njit(**_JIT)
def _halfspace(px, py, A, V, e0, e1):
    """:func:`select_halfspaces` for one point and one zone (edges ``e0:e1`` of ``A``, ``V``;
    edge ``e`` ends at the zone's next vertex): ``(n_x, n_y, c0)`` (no margin)."""
    smax = -math.inf
    iface = e0
    dmin = math.inf
    ex_n = 0.0
    ey_n = 0.0
    for e in range(e0, e1):
        ax = A[e, 0]
        ay = A[e, 1]
        vx = V[e, 0]
        vy = V[e, 1]
        b = ax * vx + ay * vy
        s = ax * px + ay * py - b
        if s > smax:
            smax = s
            iface = e
        w = e + 1 if e + 1 < e1 else e0
        dx = V[w, 0] - vx
        dy = V[w, 1] - vy
        dd = max(dx * dx + dy * dy, 1e-18)
        rx = px - vx
        ry = py - vy
        t = min(max((dx * rx + dy * ry) / dd, 0.0), 1.0)
        ex = rx - t * dx
        ey = ry - t * dy
        d2 = ex * ex + ey * ey
        if d2 < dmin:
            dmin = d2
            ex_n = ex
            ey_n = ey
    dist = math.sqrt(dmin)
    if smax > 0.0 and dist > 1e-9:
        nx = ex_n / dist
        ny = ey_n / dist
        qx = px - ex_n
        qy = py - ey_n
        return nx, ny, nx * qx + ny * qy
    ax = A[iface, 0]
    ay = A[iface, 1]
    return ax, ay, ax * V[iface, 0] + ay * V[iface, 1]


@njit(**_JIT)
def translating_rows(X, A, V, counts, vel, cand, x0, dt, margin, reach, max_zones):
    """Zone rows ``ZP (3 max_zones, N)`` and the chosen zone indices.

    ``X (N, 2)``: warm-start positions of stages ``1..N``; ``A``, ``V (E, 2)``: the zones'
    normals and vertices (:class:`~comet_opt.core.problem.Zone` ``A`` and ``vertices``)
    concatenated, ``counts[j]`` of them for zone ``j`` (0: no interior); ``cand (M,)``: zones
    that may be constrained (not the fallback zone); ``reach``: how far the robot can get over
    the horizon (plus the margin). Unused slots are the row ``(0, 0, -1)``.
    """
    N = X.shape[0]
    M = counts.shape[0]
    T = N * dt
    first = np.zeros(M + 1, np.int64)
    for j in range(M):
        first[j + 1] = first[j] + counts[j]
    d0 = np.empty(M)
    idx = np.empty(M, np.int64)
    n = 0
    for j in range(M):
        if not cand[j] or counts[j] == 0:
            continue
        s = -math.inf
        for e in range(first[j], first[j + 1]):
            ax = A[e, 0]
            ay = A[e, 1]
            s = max(s, ax * x0[0] + ay * x0[1] - (ax * V[e, 0] + ay * V[e, 1]))
        if s <= reach + T * math.hypot(vel[j, 0], vel[j, 1]) + 1e-6:
            d0[n] = s
            idx[n] = j
            n += 1
    order = np.argsort(d0[:n], kind="mergesort")
    m = min(n, max_zones)
    chosen = np.empty(m, np.int64)
    for i in range(m):
        chosen[i] = idx[order[i]]
    zp = np.empty((3 * max_zones, N))
    for i in range(max_zones):
        for k in range(N):
            zp[3 * i, k] = 0.0
            zp[3 * i + 1, k] = 0.0
            zp[3 * i + 2, k] = -1.0
    for i in range(m):
        j = chosen[i]
        for k in range(N):
            sx = dt * (k + 1) * vel[j, 0]
            sy = dt * (k + 1) * vel[j, 1]
            nx, ny, c0 = _halfspace(X[k, 0] - sx, X[k, 1] - sy, A, V, first[j], first[j + 1])
            zp[3 * i, k] = nx
            zp[3 * i + 1, k] = ny
            zp[3 * i + 2, k] = c0 + margin + nx * sx + ny * sy
    return zp, chosen


@njit(**_JIT)
def reference_profile(P, v0, v_pref, a_ref, dt, N, taper_len):
    """Rows ``r_x, r_y, e_x, e_y, |e|, vref`` (6, N) along the polyline ``P`` (n, 2) of
    segments longer than 1e-9 m (:func:`~comet_opt.solvers.mpc.reference_path`)."""
    ns = P.shape[0] - 1
    cum = np.empty(ns + 1)
    cum[0] = 0.0
    for i in range(ns):
        cum[i + 1] = cum[i] + math.hypot(P[i + 1, 0] - P[i, 0], P[i + 1, 1] - P[i, 1])
    L = cum[ns]
    REF = np.zeros((6, N))
    s = 0.0
    v = v0
    two_a = 2.0 * a_ref
    dv = a_ref * dt
    seg = 0
    for k in range(N):
        rest = L - s
        v = min(v_pref, v + dv, math.sqrt(two_a * rest) if rest > 0.0 else 0.0)
        s = min(L, s + v * dt)
        # np.interp(s, cum, P) and the segment searchsorted(cum, s, "right") - 1, clipped
        while seg < ns - 1 and cum[seg + 1] <= s:
            seg += 1
        if s >= L:
            rx, ry = P[ns, 0], P[ns, 1]
        else:                                   # numpy's interp: slope * (s - x_j) + y_j
            j = 0
            while j < ns - 1 and cum[j + 1] <= s:
                j += 1
            h = cum[j + 1] - cum[j]
            rx = (P[j + 1, 0] - P[j, 0]) / h * (s - cum[j]) + P[j, 0]
            ry = (P[j + 1, 1] - P[j, 1]) / h * (s - cum[j]) + P[j, 1]
        taper = min(max((L - s) / taper_len, 0.0), 1.0)
        sl = cum[seg + 1] - cum[seg]
        REF[0, k] = rx
        REF[1, k] = ry
        REF[2, k] = (P[seg + 1, 0] - P[seg, 0]) / sl * taper
        REF[3, k] = (P[seg + 1, 1] - P[seg, 1]) / sl * taper
        REF[4, k] = taper
        REF[5, k] = v
    return REF


def warm_up() -> None:
    """Load (or compile once) the kernels."""
    A = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])
    V = np.array([[1.0, -1.0], [1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0]])
    translating_rows(np.zeros((3, 2)), A, V, np.array([4]), np.zeros((1, 2)),
                     np.array([True]), np.zeros(2), 0.1, 0.02, 1.0, 2)
    reference_profile(np.array([[0.0, 0.0], [1.0, 0.0]]), 0.0, 0.3, 0.5, 0.1, 3, 0.5)
