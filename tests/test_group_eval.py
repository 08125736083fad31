"""Group-detection measures, the persistent rule and the eval-groups command."""

from __future__ import annotations

import json

import numpy as np
import pytest

from comet_opt.cli import main
from comet_opt.core.params import CometParams
from comet_opt.core.types import Person
from comet_opt.datasets import read_groups, read_obsmat
from comet_opt.evaluation.groups import PRF, evaluate, gmitre, group_correctness, pairwise_counts
from comet_opt.method.group_tracking import GroupTracker, PersistenceSettings


def test_pairwise_counts():
    cand = {(1, 2), (1, 3), (2, 3), (3, 4)}
    assert pairwise_counts([(1, 2, 3)], [(1, 2), (3, 4)], cand) == (1, 2, 1)


def test_group_correctness_threshold_one_needs_exact_members():
    truth = [(1, 2), (3, 4, 5)]
    gc = group_correctness([(1, 2), (3, 4)], truth)
    assert (gc.precision, gc.recall) == (0.5, 0.5)
    # at T = 2/3 the partial group counts
    assert group_correctness([(1, 2), (3, 4)], truth, threshold=2 / 3).f1 == 1.0
    # singletons are not groups; nothing on either side scores 1
    assert group_correctness([(1,)], [(2,)]).f1 == 1.0
    assert group_correctness([], truth).recall == 0.0
    assert group_correctness([(1, 2)], []).precision == 0.0


def test_gmitre_perfect_and_singleton_aware():
    people = [1, 2, 3, 4]
    assert gmitre([(1, 2)], [(1, 2)], people).f1 == 1.0
    # all individuals predicted where everyone is alone in truth: perfect, unlike plain MITRE
    assert gmitre([], [], people).f1 == 1.0
    # one missed pair, by hand: key sets {1,2} {1'} {2'} {3,3'} {4,4'} against response
    # {1,1'} {2,2'} {3,3'} {4,4'}: R = (0 + 1 + 1) / 3; P = (0 + 0 + 1 + 1) / 4
    m = gmitre([], [(1, 2)], people)
    assert m.recall == pytest.approx(2 / 3) and m.precision == pytest.approx(1 / 2)
    # merging everyone also breaks the singletons' links to their fake partners, by hand:
    # R = (1 + 0 + 0) / 3 over {1,2} {3,3'} {4,4'}; P = (4 - 3) / 3 over {1,2,3,4}
    merged = gmitre([(1, 2, 3, 4)], [(1, 2)], people)
    assert merged.recall == pytest.approx(1 / 3) and merged.precision == pytest.approx(1 / 3)


def test_prf_from_counts():
    assert PRF.from_counts(2, 2, 0).f1 == pytest.approx(2 * 0.5 / 1.5)
    assert PRF.from_counts(0, 0, 0).f1 == 1.0


def _walkers(t, noise, rng):
    """People 1 and 2 walk side by side; 3 crosses them once."""
    v = np.array([1.0, 0.0])
    p1 = np.array([t, 0.0]) + rng.normal(0, noise, 2)
    p2 = np.array([t, 0.8]) + rng.normal(0, noise, 2)
    p3 = np.array([10.0 - t, 0.4])
    out = [Person(1, p1, v + rng.normal(0, 0.3, 2)), Person(2, p2, v + rng.normal(0, 0.3, 2)),
           Person(3, p3, -v)]
    return out


def test_persistent_rule_keeps_a_noisy_pair_together():
    rng = np.random.default_rng(0)
    frames = [_walkers(0.4 * k, 0.05, rng) for k in range(40)]
    paper = GroupTracker(CometParams(rule="paper"))
    persistent = GroupTracker(CometParams(rule="persistent"))
    together_paper = sum((1, 2) in paper.step(f).groups for f in frames)
    together_persistent = sum((1, 2) in persistent.step(f).groups for f in frames)
    assert together_persistent > together_paper
    assert together_persistent >= 1.5 * together_paper


def test_persistent_rule_never_links_pairs_the_base_rule_never_linked():
    rng = np.random.default_rng(1)
    tracker = GroupTracker(CometParams(rule="persistent"))
    for k in range(30):
        g = tracker.step(_walkers(0.4 * k, 0.0, rng))
        assert all(3 not in members for members in g.groups)


def test_persistence_settings_are_validated():
    with pytest.raises(ValueError, match="persistence.window"):
        PersistenceSettings(window=0)
    with pytest.raises(ValueError, match="persistence.min_fraction"):
        PersistenceSettings(min_fraction=1.5)
    with pytest.raises(ValueError, match="persistence.base_rule"):
        PersistenceSettings(base_rule="persistent")


def test_persistent_rule_beats_paper_on_zara01(data_dir):
    seq = data_dir / "ucy" / "zara01"
    tr, truth = read_obsmat(seq / "obsmat.txt"), read_groups(seq / "groups.txt")
    paper = evaluate(tr, truth, CometParams(rule="paper"))
    persistent = evaluate(tr, truth, CometParams(rule="persistent"))
    assert persistent.whole.pairwise.f1 > paper.whole.pairwise.f1
    assert persistent.whole.gmitre.f1 > paper.whole.gmitre.f1
    assert persistent.windowed.windows == len(tr) // 15


def test_oracle_rule_scores_one(tmp_path):
    """Labels that are exactly what the paper rule sees give F1 = 1 on every measure."""
    rows = []
    for f in range(30):
        t = 0.4 * f
        rows += [(f * 10, 1, t, 0.0, 1.0, 0.0), (f * 10, 2, t, 0.5, 1.0, 0.0),
                 (f * 10, 3, t, 8.0, 1.0, 0.0)]
    (tmp_path / "obsmat.txt").write_text("".join(
        f"{f} {i} {x} 0 {y} {vx} 0 {vy}\n" for f, i, x, y, vx, vy in rows))
    (tmp_path / "groups.txt").write_text("1 2\n")
    for rule in ("paper", "heading", "persistent"):
        e = evaluate(read_obsmat(tmp_path / "obsmat.txt"), read_groups(tmp_path / "groups.txt"),
                     CometParams(rule=rule))
        for s in (e.whole, e.windowed):
            assert s.pairwise.f1 == s.group_correctness.f1 == s.gmitre.f1 == 1.0


def test_eval_groups_json(data_dir, tmp_path, capsys):
    seq = data_dir / "eth" / "seq_hotel"
    code = main(["eval-groups", "--obsmat", str(seq / "obsmat.txt"),
                 "--groups", str(seq / "groups.txt"), "--rule", "paper", "--json"])
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("rule", "pairwise_f1", "group_correctness_f1", "gmitre_f1"):
        assert key in out
    assert out["rule"] == "paper"
    assert 0.0 <= out["pairwise_f1"] <= 1.0
    assert out["windowed"]["windows"] == 1168 // 15


@pytest.mark.parametrize("obsmat, groups, fragment", [
    ("1 2 3\n", "1 2\n", "expected 8 columns"),
    ("1 2 3 0 4 5 0 6\n", "1 b\n", "expected pedestrian IDs"),
])
def test_eval_groups_bad_input_exits_2(tmp_path, capsys, obsmat, groups, fragment):
    (tmp_path / "o.txt").write_text(obsmat)
    (tmp_path / "g.txt").write_text(groups)
    code = main(["eval-groups", "--obsmat", str(tmp_path / "o.txt"),
                 "--groups", str(tmp_path / "g.txt"), "--json"])
    captured = capsys.readouterr()
    assert code == 2
    assert captured.out == ""
    assert fragment in captured.err and len(captured.err.strip().splitlines()) == 1
