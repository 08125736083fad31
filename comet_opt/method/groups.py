"""Group classification (SPEC §2, eqs. 5-6).

A pair (i, j) is *compatible* when ``|p_i - p_j| <= gamma`` and either both are static (eq. 5
only) or both move and get no farther apart over ``lookahead`` (eq. 6). Groups are the clusters
of a complete-linkage clustering with distance ``|p_i - p_j|`` for compatible pairs and infinity
otherwise, cut at ``gamma`` (SPEC §2 [choice]): every pair inside a group then satisfies eqs. 5-6,
as the paper requires. People are sorted by id first, so the result does not depend on the
order in which they are given.

Rules (``params.rule``):

* ``paper`` — exactly eqs. 5-6.
* ``heading`` — ``paper`` plus a bound on the heading difference of moving pairs,
  ``|angle(v_i, v_j)| <= max_heading_diff``.

* ``persistent`` — needs state across frames: :class:`comet_opt.method.group_tracking.GroupTracker`
  smooths the per-frame ``heading`` decisions over a window. Called on one frame,
  :func:`classify_groups` applies its per-frame base rule, ``heading``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.cluster.hierarchy import linkage
from scipy.spatial.distance import squareform

from comet_opt.core.errors import InputError
from comet_opt.core.params import CometParams, check_params
from comet_opt.core.types import Group, Person, check_people

__all__ = ["Grouping", "EQ6_TOL", "separation_growth", "compatibility_distances",
           "compatible", "classify_groups"]


@dataclass(frozen=True)
class Grouping:
    """Groups (size >= 2, sorted by smallest member id) and individuals (sorted ids)."""

    groups: list[tuple[int, ...]]
    individuals: list[int]

    def as_groups(self, people: Sequence[Person], include_individuals: bool = False
                  ) -> list[Group]:
        """The groups as :class:`Group` objects (optionally with individuals as size 1)."""
        by_id = {p.id: p for p in people}
        out = [Group(tuple(by_id[i] for i in ids)) for ids in self.groups]
        if include_individuals:
            out += [Group((by_id[i],)) for i in self.individuals]
        return out


#: Eq. 6 tolerance, relative to the local scale ``gamma``: a moving pair is compatible when it
#: gets farther apart by at most ``EQ6_TOL * gamma`` (1.5 nm with the default gamma) over the
#: lookahead, so the last bit of a position or a velocity never decides (SPEC §2).
EQ6_TOL = 1e-9


def separation_growth(d: np.ndarray, w: np.ndarray, t: float) -> np.ndarray:
    """``|d + w t| - |d|`` (m) without cancellation: eq. 6's left minus right side.

    ``d = p_i - p_j`` and ``w = v_i - v_j`` (arrays (..., 2)); the difference of the two
    distances is ``t (2 d.w + t |w|^2) / (|d + w t| + |d|)``, exactly 0 for equal velocities
    however far from the origin the pair stands.
    """
    d = np.asarray(d, float)
    w = np.asarray(w, float)
    D = np.hypot(d[..., 0], d[..., 1])
    Dq = np.hypot(d[..., 0] + w[..., 0] * t, d[..., 1] + w[..., 1] * t)
    num = t * (2.0 * (d[..., 0] * w[..., 0] + d[..., 1] * w[..., 1])
               + t * (w[..., 0] * w[..., 0] + w[..., 1] * w[..., 1]))
    den = D + Dq
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(den > 0.0, num / np.where(den > 0.0, den, 1.0), 0.0)


def compatibility_distances(P: np.ndarray, V: np.ndarray, params: CometParams) -> np.ndarray:
    """``(n, n)`` matrix: ``|p_i - p_j|`` for compatible pairs (eqs. 5-6), ``inf`` otherwise.

    Eq. 6 (``|p_i - p_j| >= |q_i - q_j|`` with ``q = p + v * lookahead``) is tested as
    :func:`separation_growth` ``<= EQ6_TOL * gamma``. People at one spot are valid input: with
    one velocity they are compatible (two detections of one person, or people side by side).
    """
    P = np.asarray(P, float).reshape(-1, 2)
    V = np.asarray(V, float).reshape(-1, 2)
    d = P[:, None] - P[None]
    D = np.hypot(d[..., 0], d[..., 1])                                # eq. 5
    growth = separation_growth(d, V[:, None] - V[None], params.lookahead)
    speed = np.linalg.norm(V, axis=1)
    static = speed < params.static_speed
    both_static = static[:, None] & static[None]
    both_moving = ~static[:, None] & ~static[None]
    ok = D <= params.gamma
    ok &= both_static | (both_moving & (growth <= EQ6_TOL * params.gamma))   # eq. 6, SPEC §2
    if params.rule in ("heading", "persistent"):
        h = np.arctan2(V[:, 1], V[:, 0])
        dh = np.abs((h[:, None] - h[None] + np.pi) % (2 * np.pi) - np.pi)
        ok &= both_static | (dh <= params.max_heading_diff)
    out = np.where(ok, D, np.inf)
    np.fill_diagonal(out, 0.0)
    return out


def compatible(pi: Person, pj: Person, params: CometParams) -> bool:
    """True when the pair satisfies eqs. 5-6 (and the rule's extra condition)."""
    D = compatibility_distances(np.stack([pi.position, pj.position]),
                                np.stack([pi.velocity, pj.velocity]), params)
    return bool(np.isfinite(D[0, 1]))


def classify_groups(people: Sequence[Person], params: CometParams | None = None) -> Grouping:
    """Classify people into groups and individuals (SPEC §2)."""
    params = check_params(params)
    people = sorted(check_people(people), key=lambda p: p.id)
    ids = [p.id for p in people]
    if len(set(ids)) != len(ids):
        raise InputError("people: ids must be unique")
    n = len(people)
    if n < 2:
        return Grouping([], ids)
    P = np.array([p.position for p in people])
    V = np.array([p.velocity for p in people])
    clusters: list[list[int]] = []
    # People farther than gamma apart are never compatible (eq. 5), and complete linkage cut
    # at gamma never joins clusters whose every link is longer than gamma: cluster each
    # connected component of the "within gamma" graph on its own (linear in the number of
    # people for a crowd of bounded density, instead of an n x n matrix).
    for comp in _near_components(P, params.gamma):
        if comp.size == 1:
            clusters.append([ids[comp[0]]])
            continue
        D = compatibility_distances(P[comp], V[comp], params)
        if comp.size == 2:                   # one link: a pair is a group iff compatible
            together = bool(D[0, 1] <= params.gamma)
            clusters += [[ids[comp[0]], ids[comp[1]]]] if together else \
                [[ids[comp[0]]], [ids[comp[1]]]]
            continue
        big = 10.0 * params.gamma + 1.0      # any finite stand-in above gamma acts as infinity
        D = np.where(np.isfinite(D), D, big)
        Z = linkage(squareform(D, checks=False), method="complete")
        labels = _cut(Z, comp.size, params.gamma)
        by_label: dict[int, list[int]] = {}
        for k, lab in zip(comp, labels, strict=True):
            by_label.setdefault(int(lab), []).append(ids[k])
        clusters += by_label.values()
    groups = sorted((tuple(sorted(c)) for c in clusters if len(c) >= 2), key=lambda g: g[0])
    individuals = sorted(c[0] for c in clusters if len(c) == 1)
    return Grouping(groups, individuals)


def _cut(Z: np.ndarray, n: int, t: float) -> list[int]:
    """Flat clusters of a monotone linkage ``Z`` cut at height ``t``: the leaves joined by
    merges of height at most ``t`` (what ``fcluster(Z, t, "distance")`` returns, as root
    labels, without its per-call validation)."""
    parent = list(range(2 * n - 1))
    for i, (a, b, height, _) in enumerate(Z.tolist()):
        if height <= t:
            parent[int(a)] = parent[int(b)] = n + i

    def root(k: int) -> int:
        while parent[k] != k:
            k = parent[k]
        return k

    return [root(k) for k in range(n)]


def _near_components(P: np.ndarray, gamma: float) -> list[np.ndarray]:
    """Index arrays (ascending) of the connected components of the graph joining people at
    most ``gamma`` apart (a k-d tree query: no n x n matrix)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    n = P.shape[0]
    pairs = cKDTree(P).query_pairs(gamma * (1.0 + 1e-9) + 1e-12, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, labels = connected_components(graph, directed=False)
    order = np.argsort(labels, kind="stable")
    cuts = np.flatnonzero(np.diff(labels[order])) + 1
    return np.split(order, cuts)
