"""Group detection measured against human labels (ETH/UCY ``groups.txt``).

Protocol (``docs/groups-eval.md``):

1. The rule runs frame by frame on the recorded positions and velocities
   (:class:`comet_opt.method.group_tracking.GroupTracker`, one ``step`` per annotated frame).
2. An evaluation *window* is either the whole sequence or a run of ``window`` consecutive
   annotated frames (15 by default, the scene length of the T-DANTE protocol). The people of a
   window are those seen in at least one of its frames. Truth: the labelled groups restricted to
   those people (a group with fewer than two members present is no group there). Prediction: a
   pair is linked when the rule grouped it in at least half of the window's frames in which both
   were present (majority vote), and the predicted groups are the connected components of the
   links.
3. Measures per window, with the group-detection literature's definitions:

   * **pairwise** precision/recall over the pairs co-present in at least one frame of the window
     (a true positive is a linked pair from the same labelled group); counts are summed over the
     windows before P/R/F1 are formed.
   * **group correctness** at threshold ``T = 1`` (Choi et al. 2014, as implemented by DANTE,
     Swofford et al. 2020, and used by T-DANTE): a predicted group of two or more matches a true
     group of two or more when ``|guess & truth| / max(|guess|, |truth|) >= T``, so ``T = 1``
     means exactly the same members. Singletons are not groups. ``P = TP / #predicted groups``,
     ``R = TP / #true groups``; a window with no group on either side scores ``P = R = 1``.
   * **G-MITRE** (Solera et al., TPAMI 2016): the MITRE link-based measure after giving every
     singleton a fake partner and every grouped person a fake singleton, so that individuals
     count. ``R = sum_S (|S| - |p(S)|) / sum_S (|S| - 1)`` over true sets ``S``, with ``p(S)`` the
     partition of ``S`` by the predicted sets; ``P`` is the same with roles swapped.

   For group correctness and G-MITRE, P and R are averaged over the windows and F1 is formed
   from the averages (DANTE's ``F1_calc``); with one window (the whole sequence) every
   convention agrees.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, field

import numpy as np

from comet_opt.core.params import CometParams
from comet_opt.datasets import Trajectories
from comet_opt.method.group_tracking import GroupTracker, PersistenceSettings, components

__all__ = [
    "PRF",
    "pairwise_counts",
    "group_correctness",
    "gmitre",
    "GroupScores",
    "GroupEvaluation",
    "predict_frames",
    "score_window",
    "evaluate",
]

Pair = tuple[int, int]


@dataclass(frozen=True)
class PRF:
    """Precision, recall and their harmonic mean F1."""

    precision: float
    recall: float
    f1: float = field(init=False)

    def __post_init__(self) -> None:
        p, r = float(self.precision), float(self.recall)
        object.__setattr__(self, "precision", p)
        object.__setattr__(self, "recall", r)
        object.__setattr__(self, "f1", 0.0 if p + r == 0 else 2 * p * r / (p + r))

    @classmethod
    def from_counts(cls, tp: int, fp: int, fn: int) -> PRF:
        """``P = tp / (tp + fp)``, ``R = tp / (tp + fn)``, 1 when the denominator is 0."""
        return cls(tp / (tp + fp) if tp + fp else 1.0, tp / (tp + fn) if tp + fn else 1.0)


def _pairs(groups: Iterable[Sequence[int]]) -> set[Pair]:
    out: set[Pair] = set()
    for g in groups:
        g = sorted(g)
        out.update((a, b) for k, a in enumerate(g) for b in g[k + 1:])
    return out


def pairwise_counts(predicted: Iterable[Sequence[int]], truth: Iterable[Sequence[int]],
                    candidates: set[Pair]) -> tuple[int, int, int]:
    """``(tp, fp, fn)`` of same-group pairs among ``candidates`` (sorted id pairs)."""
    p = _pairs(predicted) & candidates
    t = _pairs(truth) & candidates
    return len(p & t), len(p - t), len(t - p)


def group_correctness(predicted: Sequence[Sequence[int]], truth: Sequence[Sequence[int]],
                      threshold: float = 1.0) -> PRF:
    """Group-correctness precision/recall at ``threshold`` T (singletons are not groups).

    A predicted group matches a true group when ``|guess & truth| / max(|guess|, |truth|) >= T``
    (DANTE's ``group_correctness``). With no group on either side, ``P = R = 1``.

    >>> group_correctness([(1, 2), (3, 4, 5)], [(1, 2), (3, 4)]).precision
    0.5
    """
    guesses = [set(g) for g in predicted if len(set(g)) >= 2]
    truths = [set(g) for g in truth if len(set(g)) >= 2]
    if not guesses and not truths:
        return PRF(1.0, 1.0)
    tp = sum(1 for t in truths for g in guesses
             if len(g & t) / max(len(g), len(t)) >= threshold)
    if not truths:
        return PRF(0.0, 1.0)
    if not guesses:
        return PRF(1.0, 0.0)
    return PRF(min(tp, len(guesses)) / len(guesses), min(tp, len(truths)) / len(truths))


def _augmented(groups: Sequence[Sequence[int]], people: Iterable[int]) -> list[set]:
    """Solera et al.'s augmentation: singleton ``i`` -> ``{i, i'}``, member ``i`` adds ``{i'}``."""
    out: list[set] = []
    seen: set[int] = set()
    for g in groups:
        g = set(g)
        seen |= g
        if len(g) == 1:
            (i,) = g
            out.append({("p", i), ("f", i)})
        else:
            out.append({("p", i) for i in g})
            out.extend({("f", i)} for i in g)
    for i in people:
        if i not in seen:
            out.append({("p", i), ("f", i)})
    return out


def _mitre_recall(key: list[set], response: list[set]) -> float:
    where = {}
    for k, s in enumerate(response):
        for e in s:
            where[e] = k
    num = den = 0
    for s in key:
        parts = {where.get(e, ("alone", e)) for e in s}
        num += len(s) - len(parts)
        den += len(s) - 1
    return num / den if den else 1.0


def gmitre(predicted: Sequence[Sequence[int]], truth: Sequence[Sequence[int]],
           people: Iterable[int]) -> PRF:
    """G-MITRE precision/recall (Solera et al. 2016) of a partition of ``people``.

    ``predicted`` and ``truth`` list groups (singletons optional); anyone in ``people`` not
    listed is an individual.

    >>> gmitre([(1, 2)], [(1, 2)], [1, 2, 3]).f1
    1.0
    """
    people = list(people)
    key = _augmented(truth, people)
    response = _augmented(predicted, people)
    return PRF(_mitre_recall(response, key), _mitre_recall(key, response))


@dataclass(frozen=True)
class GroupScores:
    """Pairwise, group-correctness (T = 1) and G-MITRE scores over a set of windows."""

    pairwise: PRF
    group_correctness: PRF
    gmitre: PRF
    windows: int

    def to_json(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class GroupEvaluation:
    """Scores of one rule on one sequence, whole sequence and windows."""

    rule: str
    whole: GroupScores
    windowed: GroupScores
    window: int
    frames: int
    people: int
    true_groups: int

    def to_json(self) -> dict:
        """The ``eval-groups --json`` object (whole-sequence F1 at the top level)."""
        w = self.whole
        return {
            "rule": self.rule,
            "pairwise_precision": w.pairwise.precision,
            "pairwise_recall": w.pairwise.recall,
            "pairwise_f1": w.pairwise.f1,
            "group_correctness_precision": w.group_correctness.precision,
            "group_correctness_recall": w.group_correctness.recall,
            "group_correctness_f1": w.group_correctness.f1,
            "group_correctness_threshold": 1.0,
            "gmitre_precision": w.gmitre.precision,
            "gmitre_recall": w.gmitre.recall,
            "gmitre_f1": w.gmitre.f1,
            "whole": w.to_json(),
            "windowed": self.windowed.to_json(),
            "window_frames": self.window,
            "frames": self.frames,
            "people": self.people,
            "true_groups": self.true_groups,
        }


def predict_frames(trajectories: Trajectories, params: CometParams,
                   persistence: PersistenceSettings | None = None) -> list[set[Pair]]:
    """Run the rule ``params.rule`` over every annotated frame; the linked pairs per frame."""
    tracker = GroupTracker(params, persistence)
    return [_pairs(tracker.step(people).groups) for _, _, people in
            trajectories.iter_frames()]


def score_window(frame_ids: Sequence[np.ndarray], frame_links: Sequence[set[Pair]],
                 truth: Sequence[Sequence[int]]) -> tuple[tuple[int, int, int], PRF, PRF]:
    """Score one window: pairwise counts, group correctness (T = 1) and G-MITRE.

    ``frame_ids[k]`` are the people of frame ``k`` and ``frame_links[k]`` the pairs the rule
    linked there; the window prediction is the majority vote described in the module docstring.
    """
    present: set[int] = set()
    together: dict[Pair, int] = {}
    votes: dict[Pair, int] = {}
    for ids, links in zip(frame_ids, frame_links, strict=True):
        ids = sorted(int(i) for i in ids)
        present.update(ids)
        for k, a in enumerate(ids):
            for b in ids[k + 1:]:
                together[(a, b)] = together.get((a, b), 0) + 1
        for pair in links:
            votes[pair] = votes.get(pair, 0) + 1
    linked = [pair for pair, n in votes.items() if 2 * n >= together[pair]]
    people = sorted(present)
    predicted = components(people, linked).groups
    truth_here = [tuple(i for i in g if i in present) for g in truth]
    truth_here = [g for g in truth_here if len(g) >= 2]
    counts = pairwise_counts(predicted, truth_here, set(together))
    return (counts, group_correctness(predicted, truth_here, 1.0),
            gmitre(predicted, truth_here, people))


def _scores(results: list[tuple[tuple[int, int, int], PRF, PRF]]) -> GroupScores:
    tp = sum(r[0][0] for r in results)
    fp = sum(r[0][1] for r in results)
    fn = sum(r[0][2] for r in results)
    gc_p = float(np.mean([r[1].precision for r in results]))
    gc_r = float(np.mean([r[1].recall for r in results]))
    gm_p = float(np.mean([r[2].precision for r in results]))
    gm_r = float(np.mean([r[2].recall for r in results]))
    return GroupScores(PRF.from_counts(tp, fp, fn), PRF(gc_p, gc_r), PRF(gm_p, gm_r),
                       len(results))


def evaluate(trajectories: Trajectories, truth: Sequence[Sequence[int]],
             params: CometParams | None = None, window: int = 15,
             persistence: PersistenceSettings | None = None) -> GroupEvaluation:
    """Evaluate the rule ``params.rule`` on a labelled sequence (module docstring protocol).

    Parameters
    ----------
    trajectories : Trajectories
        The sequence (:func:`comet_opt.datasets.read_obsmat`).
    truth : sequence of sequences of int
        The labelled groups (:func:`comet_opt.datasets.read_groups`).
    params : CometParams
        ``rule`` selects the rule; ``gamma``, ``lookahead``, ``static_speed`` and
        ``max_heading_diff`` are used.
    window : int
        Frames per evaluation window (>= 1); the last, shorter window is dropped unless it is
        the only one.
    persistence : PersistenceSettings
        Settings of the ``persistent`` rule.
    """
    params = CometParams() if params is None else params
    if int(window) != window or window < 1:
        raise ValueError(f"window: must be an integer >= 1, got {window!r}")
    links = predict_frames(trajectories, params, persistence)
    ids = [trajectories.ids_at(k) for k in range(len(trajectories))]
    whole = _scores([score_window(ids, links, truth)])
    n = len(ids)
    starts = list(range(0, max(n - window, 0) + 1, window)) if n >= window else [0]
    windowed = _scores([score_window(ids[s:s + window], links[s:s + window], truth)
                        for s in starts])
    return GroupEvaluation(
        rule=params.rule,
        whole=whole,
        windowed=windowed,
        window=int(window),
        frames=n,
        people=int(trajectories.ids.size),
        true_groups=len([g for g in truth if len(g) >= 2]),
    )
