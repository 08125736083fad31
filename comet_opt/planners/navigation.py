"""A navigation function: the length (m) of the shortest path to the goal round static obstacles.

The progress term of the local planners (:mod:`~comet_opt.planners.dwa`,
:mod:`~comet_opt.planners.ttc`) measures how much closer to the goal a rollout gets. With the
straight-line distance, a robot in front of a group standing across its way has no rollout
that gets closer: standing still and turning aside score the same, and a robot with a short
horizon (TurtleBot 3/4: 2 s at 0.2-0.5 m/s) stays there, a local minimum. The distance along
the free space instead, NF1 of Latombe (1991) as the global dynamic window approach uses it
(Brock and Khatib 1999), decreases along the way round the group, so stepping aside is
progress.

Static obstacles are the people standing still (their discs inflated by the robot's radius
and a margin) and the walls; people walking are left to the time-to-collision terms. The
function is Dijkstra's distance on a 16-connected grid (``scipy.sparse.csgraph``; at most
2.7 % longer than the Euclidean distance in free space), read off with bilinear interpolation;
cells inside an obstacle take the value of the nearest free cell plus the distance to it, so
the function is finite everywhere. Where no one stands, it is the straight-line distance.
:class:`NavigationCache` recomputes it only when the goal, the standing people or the walls
change, or the robot leaves the grid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["NavigationFunction", "NavigationCache", "navigation_function", "grid_distances",
           "grid_distances_scipy", "STEPS_16"]

#: Grid moves of the 16-connected neighbourhood (one of each pair of opposite moves).
STEPS_16 = ((0, 1), (1, 0), (1, 1), (1, -1), (1, 2), (2, 1), (1, -2), (2, -1))


@dataclass(frozen=True)
class NavigationFunction:
    """Path length to ``goal`` on a grid (m); evaluate with ``nf(X, Y)``.

    Attributes
    ----------
    goal : ndarray, shape (2,)
        Goal (m).
    origin : ndarray, shape (2,)
        World position of cell ``(0, 0)``'s centre (m); rows are x, columns y.
    resolution : float
        Cell size (m).
    values : ndarray, shape (H, W) or None
        Path length to the goal from each cell centre (m); None: the straight-line distance.
    """

    goal: np.ndarray
    origin: np.ndarray = field(default_factory=lambda: np.zeros(2))
    resolution: float = 0.1
    values: np.ndarray | None = None

    def __call__(self, X: np.ndarray, Y: np.ndarray) -> np.ndarray:
        """Path length to the goal (m) at the points ``(X, Y)`` (any shape)."""
        X = np.asarray(X, float)
        Y = np.asarray(Y, float)
        if self.values is not None:
            from .kernels import compiled

            kern = compiled()
            if kern is not None and X.shape == Y.shape:      # the same bits, compiled
                out = kern.nav_lookup(np.ascontiguousarray(X).ravel(),
                                      np.ascontiguousarray(Y).ravel(), float(self.goal[0]),
                                      float(self.goal[1]), float(self.origin[0]),
                                      float(self.origin[1]), float(self.resolution),
                                      np.ascontiguousarray(self.values, float))
                return out.reshape(X.shape)
        euclid = np.hypot(self.goal[0] - X, self.goal[1] - Y)
        if self.values is None:
            return euclid
        H, W = self.values.shape
        fx = (X - self.origin[0]) / self.resolution
        fy = (Y - self.origin[1]) / self.resolution
        inside = (fx >= 0) & (fx <= H - 1) & (fy >= 0) & (fy <= W - 1)
        i = np.clip(np.floor(fx).astype(int), 0, H - 2)
        j = np.clip(np.floor(fy).astype(int), 0, W - 2)
        a = np.clip(fx - i, 0.0, 1.0)
        b = np.clip(fy - j, 0.0, 1.0)
        v = self.values
        val = ((1 - a) * (1 - b) * v[i, j] + a * (1 - b) * v[i + 1, j]
               + (1 - a) * b * v[i, j + 1] + a * b * v[i + 1, j + 1])
        # outside the grid: the straight line to the goal (the grid covers the way there)
        return np.where(inside, val, euclid)

    def bounds(self) -> tuple[float, float, float, float]:
        """``(x_lo, x_hi, y_lo, y_hi)`` of the grid (m), everything for a straight line."""
        if self.values is None:
            return (-math.inf, math.inf, -math.inf, math.inf)
        H, W = self.values.shape
        return (float(self.origin[0]), float(self.origin[0] + (H - 1) * self.resolution),
                float(self.origin[1]), float(self.origin[1] + (W - 1) * self.resolution))


def navigation_function(goal: np.ndarray, robot: np.ndarray, centres: np.ndarray,
                        radii: np.ndarray, walls: np.ndarray, wall_clearance: float,
                        resolution: float = 0.1, pad: float = 3.0) -> NavigationFunction:
    """The navigation function round discs ``(centres, radii)`` (m) and ``walls`` (m).

    The grid covers the box round the ``robot`` and the ``goal`` (and the discs), ``pad`` (m)
    wider on every side; a cell is blocked inside a disc or within ``wall_clearance`` (m) of a
    wall. Without discs it is the straight-line distance (no grid).
    """
    from scipy.ndimage import distance_transform_edt

    goal = np.asarray(goal, float)
    C = np.asarray(centres, float).reshape(-1, 2)
    if C.shape[0] == 0:
        return NavigationFunction(goal)
    R = np.asarray(radii, float).reshape(-1)
    pts = np.vstack([goal, np.asarray(robot, float).reshape(1, 2), C])
    lo = pts.min(axis=0) - pad
    hi = pts.max(axis=0) + pad
    H = int(math.ceil((hi[0] - lo[0]) / resolution)) + 1
    W = int(math.ceil((hi[1] - lo[1]) / resolution)) + 1
    gx = lo[0] + resolution * np.arange(H)
    gy = lo[1] + resolution * np.arange(W)
    GX, GY = np.meshgrid(gx, gy, indexing="ij")
    blocked = np.zeros((H, W), bool)
    for (cx, cy), r in zip(C, R, strict=True):
        # only the cells of the disc's bounding box can be inside it: the box is taken a cell
        # wider on each side than the rounding of the grid coordinates could need, and the
        # same test on the same coordinates gives the same cells as over the whole grid
        i0, i1 = _span(cx, r, lo[0], resolution, H)
        j0, j1 = _span(cy, r, lo[1], resolution, W)
        if i0 < i1 and j0 < j1:
            blocked[i0:i1, j0:j1] |= (gx[i0:i1, None] - cx) ** 2 + \
                (gy[None, j0:j1] - cy) ** 2 < r * r
    for (ax, ay), (bx, by) in np.asarray(walls, float).reshape(-1, 2, 2):
        ux, uy = bx - ax, by - ay
        t = np.clip(((GX - ax) * ux + (GY - ay) * uy) / max(ux * ux + uy * uy, 1e-12), 0, 1)
        blocked |= np.hypot(GX - ax - t * ux, GY - ay - t * uy) < wall_clearance
    gi = int(round((goal[0] - lo[0]) / resolution))
    gj = int(round((goal[1] - lo[1]) / resolution))
    blocked[gi, gj] = False
    dist = grid_distances(blocked, (gi, gj), resolution)
    # blocked (and unreachable) cells: the nearest reachable cell's value plus the way to it
    bad = ~np.isfinite(dist)
    if bad.any() and (~bad).any():
        d_near, (ni, nj) = distance_transform_edt(bad, return_indices=True)
        dist = np.where(bad, dist[ni, nj] + resolution * d_near, dist)
    return NavigationFunction(goal, np.array([lo[0], lo[1]]), resolution, dist)


def _span(c: float, r: float, lo: float, resolution: float, n: int) -> tuple[int, int]:
    """Grid indices ``[i0, i1)`` (of ``n``) holding every cell centre within ``r`` of ``c``
    along one axis, with a cell to spare on each side (whole grid when ``r`` is not finite)."""
    if not math.isfinite(r):
        return 0, n
    return (max(int(math.floor((c - r - lo) / resolution)) - 1, 0),
            min(int(math.ceil((c + r - lo) / resolution)) + 2, n))


def grid_distances(blocked: np.ndarray, source: tuple[int, int], resolution: float
                   ) -> np.ndarray:
    """Dijkstra's path length (m) from cell ``source`` over the free cells of ``blocked``
    ``(H, W)`` on the 16-connected grid (:data:`STEPS_16` both ways, ``resolution`` (m) per
    unit step), ``inf`` where unreachable; compiled when numba is installed
    (:mod:`comet_opt.planners.kernels`), else :func:`grid_distances_scipy`: the same bits."""
    from .kernels import compiled

    kern = compiled()
    if kern is None:
        return grid_distances_scipy(blocked, source, resolution)
    steps = np.array(STEPS_16 + tuple((-a, -b) for a, b in STEPS_16), np.int64)
    w = np.array([resolution * math.hypot(int(a), int(b)) for a, b in steps])
    return kern.grid_dijkstra(np.ascontiguousarray(blocked, bool),
                              np.array(source, np.int64), steps[:, 0].copy(),
                              steps[:, 1].copy(), w)


def grid_distances_scipy(blocked: np.ndarray, source: tuple[int, int], resolution: float
                         ) -> np.ndarray:
    """:func:`grid_distances` with ``scipy.sparse.csgraph.dijkstra`` (the reference)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    H, W = blocked.shape
    gi, gj = source
    idx = np.arange(H * W).reshape(H, W)
    rows, cols, wts = [], [], []
    for di, dj in STEPS_16:
        a = idx[max(0, -di):H - max(0, di), max(0, -dj):W - max(0, dj)]
        b = idx[max(0, di):H + min(0, di), max(0, dj):W + min(0, dj)]     # cell + (di, dj)
        ok = ~blocked.ravel()[a.ravel()] & ~blocked.ravel()[b.ravel()]
        rows.append(a.ravel()[ok])
        cols.append(b.ravel()[ok])
        wts.append(np.full(int(ok.sum()), resolution * math.hypot(di, dj)))
    graph = coo_matrix((np.concatenate(wts), (np.concatenate(rows), np.concatenate(cols))),
                       shape=(H * W, H * W)).tocsr()
    return dijkstra(graph, directed=False, indices=int(idx[gi, gj])).reshape(H, W)


class NavigationCache:
    """Keeps one :func:`navigation_function` until the goal, the obstacles or the walls change
    or the robot leaves its grid (a planner owns one per trial).

    Parameters
    ----------
    resolution : float
        Grid cell (m).
    pad : float
        Margin of the grid round robot, goal and obstacles (m).
    """

    def __init__(self, resolution: float = 0.1, pad: float = 3.0) -> None:
        self.resolution = resolution
        self.pad = pad
        self._key: tuple | None = None
        self._nf: NavigationFunction | None = None
        self.computed = 0

    def get(self, goal: np.ndarray, robot: np.ndarray, centres: np.ndarray, radii: np.ndarray,
            walls: np.ndarray, wall_clearance: float) -> NavigationFunction:
        """The navigation function for these obstacles (recomputed only when needed)."""
        C = np.asarray(centres, float).reshape(-1, 2)
        key = (tuple(np.round(np.asarray(goal, float), 3)),
               tuple(np.round(C, 2).ravel()), tuple(np.round(np.asarray(radii, float), 3)),
               tuple(np.round(np.asarray(walls, float), 3).ravel()), round(wall_clearance, 3))
        nf = self._nf
        if nf is not None and key == self._key:
            x_lo, x_hi, y_lo, y_hi = nf.bounds()
            m = 1.0                                   # keep a metre of grid round the robot
            if x_lo + m <= robot[0] <= x_hi - m and y_lo + m <= robot[1] <= y_hi - m:
                return nf
        self._nf = navigation_function(goal, robot, C, radii, walls, wall_clearance,
                                       self.resolution, self.pad)
        self._key = key
        self.computed += 1
        return self._nf
