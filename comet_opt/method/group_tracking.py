"""Group rules that need state across frames: persistence over a time window (SPEC §2 variants).

The per-frame rules (``paper``: eqs. 5-6; ``heading``: plus a heading bound) live in
:mod:`comet_opt.method.groups`. A single frame of noisy positions and velocities links pairs
that merely pass each other and splits real groups for a frame when one member swerves. The
``persistent`` rule smooths the per-frame pair decisions over a sliding window: a pair is
linked at time ``t`` when the per-frame rule linked it in at least ``min_fraction`` of the last
``window`` frames in which both were seen (the current frame included). Groups are then the
connected components of the linked pairs among the people present now.

:class:`GroupTracker` gives every rule the same ``step(people) -> Grouping`` interface, so that the
evaluation (:mod:`comet_opt.evaluation.groups`) and the perception pipeline treat stateless and
stateful rules alike.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

from comet_opt.core.params import CometParams
from comet_opt.core.types import Person

from .groups import Grouping, classify_groups

__all__ = ["PersistenceSettings", "GroupTracker", "components"]


@dataclass(frozen=True)
class PersistenceSettings:
    """Settings of the ``persistent`` rule.

    Attributes
    ----------
    base_rule : str
        The per-frame rule whose pair decisions are smoothed (``paper`` or ``heading``).
    window : int
        Number of most recent co-observations of a pair that are kept (frames; 10 = 4 s at the
        ETH/UCY 0.4 s sampling).
    min_fraction : float
        A pair is linked when the per-frame rule linked it in at least this fraction of the kept
        co-observations, in (0, 1]. Eq. 6 ("not getting farther apart") is close to a coin toss
        for two people walking side by side with noisy velocities, so a true pair passes it in
        roughly half of the frames; 0.3 keeps those pairs while passers-by, close for a frame
        or two, stay apart. Defaults chosen on ETH, Hotel and zara01 (``docs/groups-eval.md``).
    forget_after : int
        Pair histories of people unseen for this many steps are dropped (memory bound).
    """

    base_rule: str = "heading"
    window: int = 10
    min_fraction: float = 0.3
    forget_after: int = 25

    def __post_init__(self) -> None:
        if self.base_rule not in ("paper", "heading"):
            raise ValueError(
                f"persistence.base_rule: must be 'paper' or 'heading', got {self.base_rule!r}")
        if int(self.window) != self.window or self.window < 1:
            raise ValueError(f"persistence.window: must be an integer >= 1, got {self.window!r}")
        if not 0.0 < float(self.min_fraction) <= 1.0:
            raise ValueError(
                f"persistence.min_fraction: must be in (0, 1], got {self.min_fraction!r}")
        if int(self.forget_after) != self.forget_after or self.forget_after < 1:
            raise ValueError(
                f"persistence.forget_after: must be an integer >= 1, got {self.forget_after!r}")


def components(ids: Sequence[int], links: Sequence[tuple[int, int]]) -> Grouping:
    """Connected components of ``links`` over ``ids`` as a :class:`Grouping`."""
    parent = {i: i for i in ids}

    def find(a: int) -> int:
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    for a, b in links:
        ra, rb = find(a), find(b)
        if ra != rb:
            parent[max(ra, rb)] = min(ra, rb)
    comp: dict[int, list[int]] = {}
    for i in ids:
        comp.setdefault(find(i), []).append(i)
    groups = sorted((tuple(sorted(c)) for c in comp.values() if len(c) >= 2), key=lambda g: g[0])
    individuals = sorted(c[0] for c in comp.values() if len(c) == 1)
    return Grouping(groups, individuals)


class GroupTracker:
    """The group rule ``params.rule`` as a stepper: ``step(people) -> Grouping``.

    ``paper`` and ``heading`` are stateless and call
    :func:`comet_opt.method.groups.classify_groups` each frame. ``persistent`` calls it with
    ``settings.base_rule`` and smooths its pair decisions over the last ``settings.window``
    co-observations (module docstring).
    """

    def __init__(self, params: CometParams, settings: PersistenceSettings | None = None) -> None:
        self.params = params
        self.settings = PersistenceSettings() if settings is None else settings
        self._frame_params = (params.with_(rule=self.settings.base_rule)
                              if params.rule == "persistent" else params)
        self._history: dict[tuple[int, int], deque[bool]] = {}
        self._last_seen: dict[int, int] = {}
        self._k = 0

    def step(self, people: Sequence[Person]) -> Grouping:
        """Classify the people of the next frame."""
        frame = classify_groups(people, self._frame_params)
        if self.params.rule != "persistent":
            return frame
        self._k += 1
        ids = sorted(p.id for p in people)
        for i in ids:
            self._last_seen[i] = self._k
        linked_now = {(a, b) for g in frame.groups for ai, a in enumerate(g) for b in g[ai + 1:]}
        s = self.settings
        links = []
        for ai, a in enumerate(ids):
            for b in ids[ai + 1:]:
                h = self._history.get((a, b))
                if h is None:
                    h = self._history[(a, b)] = deque(maxlen=int(s.window))
                h.append((a, b) in linked_now)
                if sum(h) >= s.min_fraction * len(h):
                    links.append((a, b))
        if self._k % s.forget_after == 0:
            stale = {i for i, k in self._last_seen.items() if self._k - k >= s.forget_after}
            if stale:
                self._history = {pair: h for pair, h in self._history.items()
                                 if pair[0] not in stale and pair[1] not in stale}
                for i in stale:
                    del self._last_seen[i]
        return components(ids, links)
