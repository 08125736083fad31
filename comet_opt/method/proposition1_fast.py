"""Proposition 1 on many random scenes at compiled speed (``comet-opt prop1 --random N``).

The reference is the scene pipeline itself: :func:`comet_opt.method.examples.random_scene`,
:func:`comet_opt.method.scene.plan` and :func:`comet_opt.method.proposition1.check_proposition1`
(shapely hulls and buffers, scipy's linkage). This module computes the same verdicts for the
same scenes with numba, in three steps per chunk of scenes:

1. :func:`draw_scenes` draws the random numbers of :func:`random_scene` from the same
   ``numpy.random.Generator`` in the same order (numba's generator methods give numpy's bits),
   and numpy computes the trigonometry of the velocities on whole arrays (the very ufuncs the
   reference calls, so the bits agree on machines whose numpy picks other SIMD kernels);
2. :func:`check_scenes` runs grouping (eqs. 5-6, complete linkage cut at ``gamma``), cohesion
   (eqs. 7-12), Definition V.1, the PFZs (eq. 14, convex hull of the Minkowski sum), both
   deviation problems (the compiled exact kernel on the same records the reference builds, so
   the angles are the reference's bits) and the premise (a point-in-convex-polygon test
   against Frozone's PFZ grown as ``check_proposition1`` grows it);
3. every scene where some discrete decision is within a margin of its threshold (a distance
   near ``gamma``, a speed near ``static_speed``, a tie in the linkage, a point on the sensing
   box, a nearly collinear hull vertex, a vertex on the grown PFZ's boundary, ...) is marked
   *uncertain* and run through the reference instead; so the verdicts are the reference's
   scene by scene (``tests/test_prop1_fast.py`` checks this on thousands of random scenes and
   on hostile ones). Random scenes are uncertain about once in a few thousand.

Margins are far above the rounding of the computations (about 1e-15 here) and far below any
physical scale (1e-12 m, 1e-12 rad, 1e-9 relative for cohesion ties), so they move verdicts
from the fast path to the reference, never change one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from comet_opt.core.params import CometParams
from comet_opt.core.problem import inflation_polygon
from comet_opt.solvers.exact_numba import solve_record

from .cohesion import MIN_PAIR_DISTANCE
from .groups import EQ6_TOL

__all__ = ["RawScenes", "SceneBatch", "Verdicts", "draw_scenes", "scenes_of", "check_scenes",
           "params_vector", "MAX_PEOPLE", "supports", "scene_objects", "batch_of_scenes",
           "reference_verdicts", "RandomCheck",
           "check_random", "chunk_states", "CHUNK"]

_JIT = {"cache": True, "nogil": True, "fastmath": False, "error_model": "numpy"}

#: :func:`random_scene` draws 1 to 15 people.
MAX_PEOPLE = 15
_PI = math.pi
_D = math.pi / 180.0
_EPS = 1e-12            # margin (m, rad, m/s) of every fast-path decision
_EPS_REL = 1e-9         # relative margin of cohesion ties and of hull turns
_BIG = 1e300            # an incompatible pair's distance in the linkage (any value > gamma)


@dataclass
class RawScenes:
    """The random numbers of ``B`` calls of :func:`random_scene`, before trigonometry."""

    n: np.ndarray           # (B,) people per scene
    pos: np.ndarray         # (B, 15, 2) positions (cluster centre + noise)
    speed: np.ndarray       # (B, 15) the cluster's walking speed (0: standing)
    ang: np.ndarray         # (B, 15) the cluster's walking direction
    vnoise: np.ndarray      # (B, 15, 2) velocity noise (0 when standing)
    face: np.ndarray        # (B, 15) 1 when the person has a face
    orient: np.ndarray      # (B, 15, 3) the face orientation as drawn (z set to 0)
    goal_y: np.ndarray      # (B,)
    robot_speed: np.ndarray  # (B,)
    t_h: np.ndarray         # (B,)


@njit(**_JIT)
def _draw(rng, B, n, pos, speed, ang, vnoise, face, orient, goal_y, robot_speed, t_h):
    for s in range(B):
        ns = rng.integers(1, 16)
        n[s] = ns
        k = 0
        while k < ns:
            size = min(ns - k, rng.integers(1, 5))
            cx = rng.uniform(0.8, 6.0)
            cy = rng.uniform(-2.5, 2.5)
            sp = 0.0 if rng.random() < 0.25 else rng.uniform(0.3, 1.6)
            a = rng.uniform(-_PI, _PI)
            for _ in range(size):
                pos[s, k, 0] = cx + rng.normal(0.0, 0.45)
                pos[s, k, 1] = cy + rng.normal(0.0, 0.45)
                speed[s, k] = sp
                ang[s, k] = a
                if sp != 0.0:
                    vnoise[s, k, 0] = rng.normal(0.0, 0.08)
                    vnoise[s, k, 1] = rng.normal(0.0, 0.08)
                else:
                    vnoise[s, k, 0] = 0.0
                    vnoise[s, k, 1] = 0.0
                face[s, k] = 0
                if rng.random() < 0.4:
                    o0 = rng.normal(0.0, 1.0)
                    o1 = rng.normal(0.0, 1.0)
                    rng.normal(0.0, 1.0)                # o[2], set to 0 by random_scene
                    orient[s, k, 0] = o0
                    orient[s, k, 1] = o1
                    orient[s, k, 2] = 0.0
                    nrm = math.sqrt(o0 * o0 + o1 * o1)
                    # random_scene keeps the face when np.linalg.norm(o) > 1e-6: decided here
                    # unless within rounding of the threshold (marked with face = 2)
                    if abs(nrm - 1e-6) <= 1e-15:
                        face[s, k] = 2
                    elif nrm > 1e-6:
                        face[s, k] = 1
                k += 1
        goal_y[s] = rng.uniform(-1.0, 1.0)
        robot_speed[s] = rng.uniform(0.3, 1.0)
        t_h[s] = rng.uniform(1.0, 3.0)


def draw_scenes(rng: np.random.Generator, count: int) -> RawScenes:
    """The random numbers of ``count`` successive :func:`random_scene` calls on ``rng``
    (advancing it exactly as they would)."""
    B = int(count)
    raw = RawScenes(np.zeros(B, np.int64), np.zeros((B, MAX_PEOPLE, 2)),
                    np.zeros((B, MAX_PEOPLE)), np.zeros((B, MAX_PEOPLE)),
                    np.zeros((B, MAX_PEOPLE, 2)), np.zeros((B, MAX_PEOPLE), np.int64),
                    np.zeros((B, MAX_PEOPLE, 3)), np.zeros(B), np.zeros(B), np.zeros(B))
    if B:
        _draw(rng, B, raw.n, raw.pos, raw.speed, raw.ang, raw.vnoise, raw.face, raw.orient,
              raw.goal_y, raw.robot_speed, raw.t_h)
    return raw


@dataclass
class SceneBatch:
    """Scenes as flat arrays: scene ``s`` owns people ``ptr[s]:ptr[s + 1]`` (sorted by id).

    ``face_ok`` is 1 with a face, 0 without, 2 when it is not certain whether the generator
    kept the face (the scene then goes to the reference). Parameters are the defaults except
    ``t_h`` (per scene): what :func:`random_scene` makes.
    """

    ptr: np.ndarray          # (B + 1,)
    ids: np.ndarray          # (P,)
    pos: np.ndarray          # (P, 2)
    vel: np.ndarray          # (P, 2)
    face_ok: np.ndarray      # (P,)
    face_pos: np.ndarray     # (P, 3)
    face_orient: np.ndarray  # (P, 3) as given (Face normalises it)
    robot_pos: np.ndarray    # (B, 2)
    heading: np.ndarray      # (B,)
    robot_vel: np.ndarray    # (B, 2)
    goal: np.ndarray         # (B, 2)
    t_h: np.ndarray          # (B,)

    @property
    def size(self) -> int:
        return int(self.ptr.shape[0] - 1)


def scenes_of(raw: RawScenes) -> SceneBatch:
    """The scenes :func:`random_scene` builds from ``raw`` (the same numpy operations)."""
    B = raw.n.shape[0]
    mask = np.arange(MAX_PEOPLE)[None, :] < raw.n[:, None]
    ptr = np.zeros(B + 1, np.int64)
    np.cumsum(raw.n, out=ptr[1:])
    ids = (np.nonzero(mask)[1] + 1).astype(np.int64)
    pos = raw.pos[mask]
    ang = raw.ang[mask]
    # v = speed * np.array([np.cos(ang), np.sin(ang)]); vi = v + noise (0.0 when standing)
    v = raw.speed[mask][:, None] * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    vel = v + raw.vnoise[mask]
    face_ok = raw.face[mask].astype(np.int64)
    face_pos = np.concatenate([pos, np.full((pos.shape[0], 1), 1.6)], axis=1)
    goal = np.stack([np.full(B, 10.0), raw.goal_y], axis=1)
    heading = np.arctan2(goal[:, 1], goal[:, 0])
    robot_vel = raw.robot_speed[:, None] * np.stack([np.cos(heading), np.sin(heading)], axis=1)
    return SceneBatch(ptr, ids, pos, vel, face_ok, face_pos, raw.orient[mask],
                      np.zeros((B, 2)), heading, robot_vel, goal, raw.t_h.copy())


def batch_of_scenes(scenes) -> SceneBatch:
    """A :class:`SceneBatch` of ``(robot, people, params)`` scenes (people sorted by id; each
    scene's ``params.t_h`` is kept, the other parameters are given to :func:`check_scenes`)."""
    ptr = [0]
    ids, pos, vel, fok, fpos, forient = [], [], [], [], [], []
    rpos, head, rvel, goal, t_h = [], [], [], [], []
    for robot, people, params in scenes:
        for p in sorted(people, key=lambda p: p.id):
            ids.append(p.id)
            pos.append(p.position)
            vel.append(p.velocity)
            fok.append(0 if p.face is None else 1)
            fpos.append(np.full(3, np.nan) if p.face is None else p.face.position)
            forient.append(np.zeros(3) if p.face is None else p.face.orientation)
        ptr.append(len(ids))
        rpos.append(robot.position)
        head.append(robot.heading)
        rvel.append(robot.velocity)
        goal.append(robot.goal)
        t_h.append(params.t_h)

    def arr(x, shape, dtype=float):
        return np.array(x, dtype).reshape(shape)

    P = len(ids)
    B = len(ptr) - 1
    return SceneBatch(arr(ptr, (-1,), np.int64), arr(ids, (-1,), np.int64), arr(pos, (P, 2)),
                      arr(vel, (P, 2)), arr(fok, (-1,), np.int64), arr(fpos, (P, 3)),
                      arr(forient, (P, 3)), arr(rpos, (B, 2)), arr(head, (-1,)),
                      arr(rvel, (B, 2)), arr(goal, (B, 2)), arr(t_h, (-1,)))


# -- the parameters the compiled path reads ----------------------------------------------

_PRM = ("gamma", "lookahead", "static_speed", "K_p", "K_w", "K_s", "K_i", "eta",
        "sensing_x_min", "sensing_x_max", "sensing_y_max", "fallback_max_cohesion")


def supports(params: CometParams) -> bool:
    """True when the compiled path implements ``params`` (rule ``paper``, inflation > 0)."""
    return params.rule == "paper" and params.inflation > 0


def params_vector(params: CometParams) -> tuple[np.ndarray, np.ndarray, float]:
    """``(numbers, inflation polygon, path flag)`` of ``params`` for :func:`check_scenes`."""
    if not supports(params):
        raise ValueError("params: the compiled Proposition 1 check needs rule 'paper' and "
                         "inflation > 0")
    vec = np.array([float(getattr(params, k)) for k in _PRM])
    return vec, np.ascontiguousarray(inflation_polygon(params)), \
        1.0 if params.constraint == "path" else 0.0


@dataclass
class Verdicts:
    """Per scene: the premise, both comparisons (-1: not applicable) and the angles (nan:
    None); ``uncertain`` scenes must be decided by the reference (their other fields are
    meaningless)."""

    premise: np.ndarray        # (B,) int8
    le1: np.ndarray            # (B,) int8: -1, 0, 1
    lef: np.ndarray            # (B,) int8
    phi_com: np.ndarray        # (B,)
    phi_1: np.ndarray
    phi_froz: np.ndarray
    uncertain: np.ndarray      # (B,) bool


# -- compiled pieces -----------------------------------------------------------------------

@njit(**_JIT)
def _near(x, t):
    return abs(x - t) <= _EPS


@njit(**_JIT)
def _freezing(y, vx, vy, p):
    """:func:`~comet_opt.method.freezing_zone.freezing_rule` on the robot-frame ``y`` and
    velocity: ``(verdict, uncertain)``."""
    speed = math.hypot(vx, vy)
    if _near(speed, p[2]):
        return False, True
    if speed < p[2]:
        return True, False
    theta = math.atan2(vy, vx)
    unc = False
    for t in (-135 * _D, -45 * _D, 45 * _D, 135 * _D, 150 * _D, -150 * _D):
        if _near(theta, t):
            unc = True
    if _near(y, 0.0) or _near(y, 0.5) or _near(y, -0.5):
        unc = True
    if y > 0 and -135 * _D <= theta <= -45 * _D:
        return True, unc
    if y < 0 and 45 * _D <= theta <= 135 * _D:
        return True, unc
    return abs(y) < 0.5 and abs(theta) >= 150 * _D, unc


@njit(**_JIT)
def _in_box(x, y, p):
    """Inside the open sensing box: ``(verdict, uncertain)``."""
    unc = _near(x, p[8]) or _near(x, p[9]) or _near(abs(y), p[10])
    return (x > p[8]) and (x < p[9]) and (abs(y) < p[10]), unc


@njit(**_JIT)
def _cross(ox, oy, ax, ay, bx, by):
    return (ax - ox) * (by - oy) - (ay - oy) * (bx - ox)


@njit(**_JIT)
def _hull(Q, m, out):
    """Convex hull of ``Q[:m]`` into ``out`` as GEOS returns it after shapely's ``orient``:
    counter-clockwise, no collinear vertices, starting at the lowest ``y`` (ties: lowest
    ``x``). Returns ``(vertex count, uncertain)``: uncertain unless every hull turn is convex
    and every other point inside by a clear margin (then this is the exact hull)."""
    order = np.argsort(Q[:m, 0])
    for i in range(1, m):                           # ties in x: by y (insertion sort)
        j = i
        while j > 0:
            a = order[j - 1]
            b = order[j]
            if Q[a, 0] > Q[b, 0] or (Q[a, 0] == Q[b, 0] and Q[a, 1] > Q[b, 1]):
                order[j - 1] = b
                order[j] = a
                j -= 1
            else:
                break
    H = np.empty(2 * m + 1, np.int64)
    k = 0
    for i in range(m):                              # lower chain
        q = order[i]
        while k >= 2 and _cross(Q[H[k - 2], 0], Q[H[k - 2], 1], Q[H[k - 1], 0], Q[H[k - 1], 1],
                                Q[q, 0], Q[q, 1]) <= 0.0:
            k -= 1
        H[k] = q
        k += 1
    lo = k + 1
    for i in range(m - 2, -1, -1):                  # upper chain
        q = order[i]
        while k >= lo and _cross(Q[H[k - 2], 0], Q[H[k - 2], 1], Q[H[k - 1], 0],
                                 Q[H[k - 1], 1], Q[q, 0], Q[q, 1]) <= 0.0:
            k -= 1
        H[k] = q
        k += 1
    nv = k - 1
    if nv < 3:
        return nv, True
    s = 0                                           # GEOS's start: lowest y, then lowest x
    for i in range(1, nv):
        a = H[i]
        b = H[s]
        if Q[a, 1] < Q[b, 1] or (Q[a, 1] == Q[b, 1] and Q[a, 0] < Q[b, 0]):
            s = i
    scale = 0.0
    for i in range(nv):
        out[i, 0] = Q[H[(s + i) % nv], 0]
        out[i, 1] = Q[H[(s + i) % nv], 1]
        scale = max(scale, abs(out[i, 0]), abs(out[i, 1]))
    # certify: strictly convex turns, every other point strictly inside
    for i in range(nv):
        a = out[i]
        b = out[(i + 1) % nv]
        c = out[(i + 2) % nv]
        lab = math.hypot(b[0] - a[0], b[1] - a[1])
        lbc = math.hypot(c[0] - b[0], c[1] - b[1])
        if lab <= 1e-9 or _cross(a[0], a[1], b[0], b[1], c[0], c[1]) <= _EPS_REL * lab * lbc:
            return nv, True
    margin = 1e-12 * (1.0 + scale)
    for q in range(m):
        on = False
        for i in range(nv):
            if Q[q, 0] == out[i, 0] and Q[q, 1] == out[i, 1]:
                on = True
        if on:
            continue
        for i in range(nv):
            a = out[i]
            b = out[(i + 1) % nv]
            L = math.hypot(b[0] - a[0], b[1] - a[1])
            if _cross(a[0], a[1], b[0], b[1], Q[q, 0], Q[q, 1]) <= margin * L:
                return nv, True
    return nv, False


@njit(**_JIT)
def _zone(C, k, poly, Q, out):
    """The inflated hull (eq. 14) of the centres ``C[:k]``: ``(vertices, uncertain)``."""
    m = poly.shape[0]
    for i in range(k):
        for j in range(m):
            Q[i * m + j, 0] = C[i, 0] + poly[j, 0]
            Q[i * m + j, 1] = C[i, 1] + poly[j, 1]
    nv, unc = _hull(Q, k * m, out)
    return out[:nv].copy(), unc


@njit(**_JIT)
def _edges_into(V, rec, o):
    """Edge rows ``[n_x, n_y, V_x, V_y, W_x, W_y]`` of the hull ``V`` (as ``Zone`` and
    ``exact.record`` compute them) written into ``rec`` from ``o``."""
    nv = V.shape[0]
    for i in range(nv):
        j = (i + 1) % nv
        nx = V[j, 1] - V[i, 1]
        ny = -(V[j, 0] - V[i, 0])
        h = math.hypot(nx, ny)
        rec[o] = nx / h
        rec[o + 1] = ny / h
        rec[o + 2] = V[i, 0]
        rec[o + 3] = V[i, 1]
        rec[o + 4] = V[j, 0]
        rec[o + 5] = V[j, 1]
        o += 6
    return o


@njit(**_JIT)
def _solve(c, vrob, goal, t_h, cap, path, zones, nz, cohesion):
    """The exact kernel on the record the reference builds for these zones."""
    E = 0
    for k in range(nz):
        E += zones[k].shape[0]
    rec = np.empty(11 + 4 * nz + 6 * E)
    rec[0] = c[0]
    rec[1] = c[1]
    rec[2] = vrob[0]
    rec[3] = vrob[1]
    rec[4] = goal[0]
    rec[5] = goal[1]
    rec[6] = t_h
    rec[7] = cap
    rec[8] = path
    rec[9] = nz
    rec[10] = E
    o = 11 + 4 * nz
    e = 0
    for k in range(nz):
        rec[11 + 4 * k] = e
        rec[12 + 4 * k] = zones[k].shape[0]
        rec[13 + 4 * k] = cohesion[k]
        rec[14 + 4 * k] = k
        e += zones[k].shape[0]
        o = _edges_into(zones[k], rec, o)
    mode, phi, zone, _, _, _, _ = solve_record(rec, np.empty(3 * E))
    return mode, phi


@njit(**_JIT)
def _wrap_angle(a):
    """:func:`comet_opt.core.types.wrap_angle` (numpy's float modulo)."""
    mod = (a + _PI) % (2.0 * _PI)               # Python and numpy: fmod, then sign fix
    w = mod - _PI
    return _PI if w == -_PI else w


@njit(**_JIT)
def _interaction(fp, fo, members, K_i):
    """Eq. 11 over the members with faces, and whether a decision was within the margin."""
    n = members.shape[0]
    total = 0.0
    unc = False
    for ii in range(n):
        i = members[ii]
        if fp[i, 0] != fp[i, 0]:
            continue
        for jj in range(n):
            j = members[jj]
            if ii == jj or fp[j, 0] != fp[j, 0]:
                continue
            ax, ay = fo[i, 0], fo[i, 1]
            bx, by = -fo[j, 0], -fo[j, 1]
            if math.hypot(ax, ay) < 1e-12 + 1e-15 or math.hypot(bx, by) < 1e-12 + 1e-15:
                unc = True
                continue
            theta = math.atan2(ax * by - ay * bx, ax * bx + ay * by)
            if _near(abs(theta), _PI / 4):
                unc = True
            if abs(theta) > _PI / 4:
                continue
            d0 = math.sqrt((fp[i, 0] - fp[j, 0]) ** 2 + (fp[i, 1] - fp[j, 1]) ** 2
                           + (fp[i, 2] - fp[j, 2]) ** 2)
            q = fp[i] + fo[i] - fp[j] - fo[j]
            d1 = math.sqrt(q[0] ** 2 + q[1] ** 2 + q[2] ** 2)
            if _near(d0, d1):
                unc = True
            total += (1.0 if d0 > d1 else -1.0) / math.cos(theta)
    return K_i * total / n, unc


@njit(**_JIT)
def _scene(P, V, fp, fo, c, heading, vrob, goal, t_h, p, poly, path):
    """One scene: ``(premise, le1, lef, phi_com, phi_1, phi_froz, uncertain)``."""
    n = P.shape[0]
    gamma, look, ss = p[0], p[1], p[2]
    unc = False
    m = poly.shape[0]
    Q = np.empty((n * m, 2))
    out = np.empty((n * m, 2))
    # -- SPEC §2: compatible pairs (eqs. 5-6) and complete linkage cut at gamma
    speed = np.empty(n)
    for i in range(n):
        speed[i] = math.sqrt(V[i, 0] * V[i, 0] + V[i, 1] * V[i, 1])
        if _near(speed[i], ss):
            unc = True
    CD = np.full((n, n), _BIG)
    for i in range(n):
        for j in range(i + 1, n):
            dx = P[i, 0] - P[j, 0]
            dy = P[i, 1] - P[j, 1]
            D = math.hypot(dx, dy)
            if D > gamma + _EPS:
                continue
            if _near(D, gamma):
                unc = True
            si = speed[i] < ss
            sj = speed[j] < ss
            ok = si and sj
            if not si and not sj:
                wx = V[i, 0] - V[j, 0]
                wy = V[i, 1] - V[j, 1]
                Dq = math.hypot(dx + wx * look, dy + wy * look)
                num = look * (2.0 * (dx * wx + dy * wy) + look * (wx * wx + wy * wy))
                den = D + Dq
                growth = num / den if den > 0.0 else 0.0
                thr = EQ6_TOL * gamma
                if abs(growth - thr) <= 1e-3 * thr:
                    unc = True
                ok = growth <= thr
            if ok and D <= gamma:
                CD[i, j] = D
                CD[j, i] = D
    label = np.arange(n)
    alive = np.ones(n, np.bool_)
    while True:
        best = _BIG
        bi = -1
        bj = -1
        second = _BIG
        for i in range(n):
            if not alive[i]:
                continue
            for j in range(i + 1, n):
                if not alive[j]:
                    continue
                d = CD[i, j]
                if d < best:
                    second = best
                    best = d
                    bi = i
                    bj = j
                elif d < second:
                    second = d
        if bi < 0 or best > gamma:
            break
        if second <= gamma and second - best <= _EPS:
            unc = True                              # a tie in the linkage: order matters
        for k in range(n):
            if k != bi and k != bj:
                d = max(CD[bi, k], CD[bj, k])
                CD[bi, k] = d
                CD[k, bi] = d
        alive[bj] = False
        for k in range(n):
            if label[k] == bj:
                label[k] = bi
    # groups sorted by smallest member (= smallest index: people are sorted by id), then
    # individuals; each as a list of member indices in id order
    order = np.empty(n, np.int64)
    gstart = np.empty(n + 1, np.int64)
    ng = 0
    o = 0
    for single in (False, True):
        for i in range(n):
            if label[i] != i:
                continue
            cnt = 0
            for k in range(n):
                if label[k] == i:
                    cnt += 1
            if (cnt == 1) != single:
                continue
            gstart[ng] = o
            for k in range(n):
                if label[k] == i:
                    order[o] = k
                    o += 1
            ng += 1
    gstart[ng] = o
    # -- the robot frame, the frame mean speed (eq. 9)
    ch = math.cos(heading)
    sh = math.sin(heading)
    X = np.empty(n)
    Y = np.empty(n)
    inbox = np.empty(n, np.bool_)
    frame_speed = 0.0
    for i in range(n):
        x = P[i, 0] - c[0]
        y = P[i, 1] - c[1]
        X[i] = ch * x + sh * y
        Y[i] = -sh * x + ch * y
        b, u = _in_box(X[i], Y[i], p)
        inbox[i] = b
        unc = unc or u
        frame_speed += math.hypot(V[i, 0], V[i, 1])
    frame_speed /= n
    # -- SPEC §4-5: potentially freezing groups and their PFZs (CoMet)
    zones = []
    coh = np.empty(n)
    nz = 0
    C = np.empty((n, 2))
    for g in range(ng):
        mem = order[gstart[g]:gstart[g + 1]]
        k = mem.shape[0]
        anyin = False
        for i in mem:
            anyin = anyin or inbox[i]
        if not anyin:
            continue
        px = 0.0
        py = 0.0
        mvx = 0.0
        mvy = 0.0
        for i in mem:
            px += P[i, 0]
            py += P[i, 1]
            mvx += V[i, 0]
            mvy += V[i, 1]
        px = px / k - c[0]
        py = py / k - c[1]
        mvx /= k
        mvy /= k
        yc = -sh * px + ch * py
        rvx = ch * mvx + sh * mvy
        rvy = -sh * mvx + ch * mvy
        pf, u = _freezing(yc, rvx, rvy, p)
        unc = unc or u
        if not pf:
            continue
        for ii in range(k):                         # eq. 13: p + v_avg t_h
            C[ii, 0] = P[mem[ii], 0] + mvx * t_h
            C[ii, 1] = P[mem[ii], 1] + mvy * t_h
        Z, u = _zone(C, k, poly, Q, out)
        unc = unc or u
        zones.append(Z)
        if k >= 2:                                   # eq. 12
            s = 0.0
            for ii in range(k):
                for jj in range(k):
                    if ii != jj:
                        s += max(math.hypot(P[mem[ii], 0] - P[mem[jj], 0],
                                            P[mem[ii], 1] - P[mem[jj], 1]), MIN_PAIR_DISTANCE)
            C_p = p[3] * k / s
            gs = 0.0
            for i in mem:
                gs += speed[i]
            gs /= k
            if _near(gs, ss):
                unc = True
            C_w = p[4] * p[7] if (gs < ss or gs <= 0.0) else p[4] * frame_speed / gs
            C_i, u = _interaction(fp, fo, mem, p[6])
            unc = unc or u
            coh[nz] = C_p + C_w + p[5] * k + C_i
        else:
            coh[nz] = math.nan
        nz += 1
    # fallback candidates are ordered by cohesion: a near tie goes to the reference
    for a in range(nz):
        for b in range(a + 1, nz):
            if coh[a] == coh[a] and coh[b] == coh[b] and \
                    abs(coh[a] - coh[b]) <= _EPS_REL * (1.0 + abs(coh[a])):
                unc = True
    mode_com, phi_com = 0, 0.0
    if nz:
        mode_com, phi_com = _solve(c, vrob, goal, t_h, p[11], path, zones, nz, coh)
    # -- Frozone (eqs. 1-4): everyone potentially freezing on their own velocity
    npf = 0
    nearest = -1
    dmin = math.inf
    dsec = math.inf
    for i in range(n):
        if not inbox[i]:
            continue
        pf, u = _freezing(Y[i], ch * V[i, 0] + sh * V[i, 1], -sh * V[i, 0] + ch * V[i, 1], p)
        unc = unc or u
        if not pf:
            continue
        C[npf, 0] = P[i, 0] + V[i, 0] * t_h
        C[npf, 1] = P[i, 1] + V[i, 1] * t_h
        npf += 1
        d = math.hypot(P[i, 0] - c[0], P[i, 1] - c[1])
        if d < dmin:
            dsec = dmin
            dmin = d
            nearest = i
        elif d < dsec:
            dsec = d
    if npf and dsec - dmin <= _EPS:
        unc = True
    phi_1 = math.nan
    phi_froz = 0.0
    premise = nz == 0
    r = math.hypot(vrob[0], vrob[1]) * t_h
    if npf:
        FZ, u = _zone(C, npf, poly, Q, out)
        unc = unc or u
        fzl = [FZ]
        mode_f, phi_f = _solve(c, vrob, goal, t_h, math.inf, path, fzl, 1, np.full(1, math.nan))
        if mode_f != 0:
            if mode_f == 1:
                phi_1 = phi_f
            rel0 = P[nearest, 0] - c[0]
            rel1 = P[nearest, 1] - c[1]
            phi_2 = _wrap_angle(math.atan2(rel1, rel0) - math.atan2(vrob[1], vrob[0]))
            if _near(abs(phi_2), 1e-12):
                unc = True
            has2 = abs(phi_2) > 1e-12
            if phi_1 != phi_1 and not has2:
                phi_froz = math.nan
            elif not has2 or (phi_1 == phi_1 and abs(phi_1) <= abs(phi_2)):
                if has2 and _near(abs(phi_1), abs(phi_2)):
                    unc = True
                phi_froz = phi_1
            else:
                if phi_1 == phi_1 and _near(abs(phi_1), abs(phi_2)):
                    unc = True
                phi_froz = phi_2
        # the premise: every person zone inside Frozone's PFZ grown by 1e-9 max(1, r)
        grow = 1e-9 * max(1.0, r)
        nf = FZ.shape[0]
        nrm = np.empty((nf, 2))
        for i in range(nf):
            j = (i + 1) % nf
            nx = FZ[j, 1] - FZ[i, 1]
            ny = -(FZ[j, 0] - FZ[i, 0])
            h = math.hypot(nx, ny)
            nrm[i, 0] = nx / h
            nrm[i, 1] = ny / h
        premise = True
        for Z in zones:
            worst = -math.inf
            for q in range(Z.shape[0]):
                for i in range(nf):
                    s = nrm[i, 0] * (Z[q, 0] - FZ[i, 0]) + nrm[i, 1] * (Z[q, 1] - FZ[i, 1])
                    worst = max(worst, s - grow)
            if abs(worst) <= _EPS:
                unc = True
            if worst > 0.0:
                premise = False
    # -- the comparisons of check_proposition1 (tol 1e-9)
    tol = 1e-9
    le1 = -1
    if mode_com == 1 and phi_1 == phi_1:
        if _near(abs(phi_com), abs(phi_1) + tol):
            unc = True
        le1 = 1 if abs(phi_com) <= abs(phi_1) + tol else 0
    lef = -1
    found = mode_com != 3
    if found and phi_froz == phi_froz:
        if _near(abs(phi_com), abs(phi_froz) + tol):
            unc = True
        lef = 1 if abs(phi_com) <= abs(phi_froz) + tol else 0
    if not found:
        phi_com = math.nan
    return premise, le1, lef, phi_com, phi_1, phi_froz, unc


@njit(**_JIT)
def _check(ptr, pos, vel, face_ok, face_pos, face_orient, robot_pos, heading, robot_vel, goal,
           t_h, prm, poly, path, premise, le1, lef, phi_com, phi_1, phi_froz, uncertain):
    for s in range(ptr.shape[0] - 1):
        a, b = ptr[s], ptr[s + 1]
        n = b - a
        fp = np.full((n, 3), math.nan)
        fo = np.zeros((n, 3))
        unc = False
        for i in range(n):
            f = face_ok[a + i]
            if f == 2:
                unc = True
            elif f == 1:
                o = face_orient[a + i]
                no = math.sqrt(o[0] * o[0] + o[1] * o[1] + o[2] * o[2])
                for j in range(3):
                    fp[i, j] = face_pos[a + i, j]
                    fo[i, j] = o[j] / no
        res = _scene(pos[a:b], vel[a:b], fp, fo, robot_pos[s], heading[s], robot_vel[s],
                     goal[s], t_h[s], prm, poly, path)
        premise[s] = res[0]
        le1[s] = res[1]
        lef[s] = res[2]
        phi_com[s] = res[3]
        phi_1[s] = res[4]
        phi_froz[s] = res[5]
        uncertain[s] = res[6] or unc


def check_scenes(batch: SceneBatch, params: CometParams | None = None) -> Verdicts:
    """The compiled Proposition 1 check of every scene of ``batch`` (module docstring);
    ``params`` are the scenes' parameters except ``t_h`` (default: :class:`CometParams`)."""
    prm, poly, path = params_vector(CometParams() if params is None else params)
    B = batch.size
    out = Verdicts(np.empty(B, np.int8), np.empty(B, np.int8), np.empty(B, np.int8),
                   np.empty(B), np.empty(B), np.empty(B), np.empty(B, np.bool_))
    if B:
        _check(batch.ptr, batch.pos, batch.vel, batch.face_ok, batch.face_pos,
               batch.face_orient, batch.robot_pos, batch.heading, batch.robot_vel, batch.goal,
               batch.t_h, prm, poly, path, out.premise, out.le1, out.lef, out.phi_com,
               out.phi_1, out.phi_froz, out.uncertain)
    return out


# -- objects for the reference, and the driver of ``comet-opt prop1 --random`` -------------

def scene_objects(batch: SceneBatch, s: int, params: CometParams | None = None):
    """Scene ``s`` of ``batch`` as :func:`random_scene` returns it: ``(robot, people,
    params)`` (the objects the reference pipeline reads)."""
    from comet_opt.core.types import Face, Person, RobotState

    params = CometParams() if params is None else params
    people = []
    for i in range(int(batch.ptr[s]), int(batch.ptr[s + 1])):
        face = None
        if batch.face_ok[i]:
            o = batch.face_orient[i].copy()
            if batch.face_ok[i] == 1 or np.linalg.norm(o) > 1e-6:
                face = Face(batch.face_pos[i].copy(), o)
        people.append(Person(int(batch.ids[i]), batch.pos[i].copy(), batch.vel[i].copy(), face))
    robot = RobotState(batch.robot_pos[s].copy(), float(batch.heading[s]),
                       batch.robot_vel[s].copy(), batch.goal[s].copy())
    return robot, people, params.with_(t_h=float(batch.t_h[s]))


def reference_verdicts(batch: SceneBatch, s: int, params: CometParams | None = None):
    """The reference pipeline's :class:`~comet_opt.method.proposition1.Prop1Check` of scene
    ``s`` (:func:`comet_opt.method.scene.plan`, then ``check_proposition1``)."""
    from .proposition1 import check_proposition1
    from .scene import plan

    return check_proposition1(plan(*scene_objects(batch, s, params)))


#: Scenes per chunk of ``comet-opt prop1 --random``: chunk ``j`` starts at the generator
#: state after ``j * CHUNK`` scenes, so results do not depend on the number of workers.
CHUNK = 20000


def chunk_states(seed: int, count: int, chunk: int = CHUNK) -> list[tuple[int, int, dict]]:
    """``(first scene, scenes, generator state)`` of each chunk of ``count`` random scenes
    drawn from ``numpy.random.default_rng(seed)`` (the generator is run once through)."""
    rng = np.random.default_rng(seed)
    out = []
    for start in range(0, count, chunk):
        k = min(chunk, count - start)
        out.append((start, k, rng.bit_generator.state))
        draw_scenes(rng, k)
    return out


@dataclass
class RandomCheck:
    """Verdicts of a chunk of random scenes (the reference's on uncertain scenes), with the
    scene JSON (:func:`scene_to_json`) of every scene where a comparison fails."""

    start: int
    premise: np.ndarray
    le1: np.ndarray
    lef: np.ndarray
    phi_com: np.ndarray
    phi_1: np.ndarray
    phi_froz: np.ndarray
    uncertain: np.ndarray
    scenes: dict[int, dict]


def _none_nan(x) -> float:
    return math.nan if x is None else float(x)


def check_chunk(start: int, count: int, state: dict, params: CometParams | None = None,
                want_scenes: bool = True) -> RandomCheck:
    """Scenes ``start .. start + count - 1`` of a seed, the generator at ``state``."""
    from .examples import scene_to_json

    rng = np.random.default_rng()
    rng.bit_generator.state = state
    batch = scenes_of(draw_scenes(rng, count))
    v = check_scenes(batch, params)
    for s in np.flatnonzero(v.uncertain):
        chk = reference_verdicts(batch, int(s), params)
        v.premise[s] = chk.premise
        v.le1[s] = -1 if chk.comet_le_phi1 is None else int(chk.comet_le_phi1)
        v.lef[s] = -1 if chk.comet_le_froz is None else int(chk.comet_le_froz)
        v.phi_com[s] = _none_nan(chk.phi_com)
        v.phi_1[s] = _none_nan(chk.phi_1)
        v.phi_froz[s] = _none_nan(chk.phi_froz)
    scenes = {}
    if want_scenes:
        for s in np.flatnonzero((v.le1 == 0) | (v.lef == 0)):
            scenes[int(s)] = scene_to_json(*scene_objects(batch, int(s), params))
    return RandomCheck(start, v.premise, v.le1, v.lef, v.phi_com, v.phi_1, v.phi_froz,
                       v.uncertain, scenes)


def _check_chunk_job(job):
    return check_chunk(*job)


def check_random(seed: int, count: int, jobs: int = 1, chunk: int = CHUNK,
                 want_scenes: bool = True):
    """Yield :class:`RandomCheck` chunks of ``count`` random scenes of ``seed`` in order,
    computed by ``jobs`` worker processes (1: in this process); the verdicts do not depend
    on ``jobs`` or ``chunk``'s split across workers."""
    todo = [(start, k, state, None, want_scenes)
            for start, k, state in chunk_states(seed, count, chunk)]
    if jobs <= 1 or len(todo) <= 1:
        for job in todo:
            yield check_chunk(*job)
        return
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    ctx = mp.get_context("spawn")
    with ProcessPoolExecutor(max_workers=min(jobs, len(todo)), mp_context=ctx) as pool:
        yield from pool.map(_check_chunk_job, todo)
