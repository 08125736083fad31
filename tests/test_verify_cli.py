"""``comet-opt verify`` and ``comet-opt solvers``; the problem sets behind them."""

from __future__ import annotations

import json

import numpy as np

from comet_opt.bench.agreement import (
    CATEGORIES,
    ProblemSet,
    SceneCase,
    adversarial_cases,
    check_scenes,
    random_cases,
    random_scenes,
)
from comet_opt.cli import main
from comet_opt.solvers import DeviationResult, solve_deviation


def test_problem_sets_round_trip_through_json(tmp_path):
    ps = random_cases(5, seed=1) + adversarial_cases(12, seed=2)
    ps.save(tmp_path / "set.json")
    back = ProblemSet.load(tmp_path / "set.json")
    assert [c.name for c in back] == [c.name for c in ps]
    for a, b in zip(ps, back, strict=True):
        ra, rb = solve_deviation(a.problem, "exact"), solve_deviation(b.problem, "exact")
        assert (ra.mode, ra.zone) == (rb.mode, rb.zone)
        assert ra.objective == rb.objective or abs(ra.objective - rb.objective) < 1e-12
    assert {c.category for c in adversarial_cases(12, seed=2)} == set(CATEGORIES)


def test_generators_are_deterministic_and_cover_the_modes():
    a = [c.problem.to_json() for c in adversarial_cases(18, seed=7)]
    b = [c.problem.to_json() for c in adversarial_cases(18, seed=7)]
    assert a == b
    modes = {solve_deviation(c.problem, "exact").mode for c in adversarial_cases(36, seed=7)}
    assert modes == {"free", "avoid", "fallback", "infeasible"}
    assert {c.problem.constraint for c in adversarial_cases(12, seed=7)} == {"endpoint", "path"}


def test_blocked_category_covers_the_whole_circle():
    for c in adversarial_cases(30, seed=4):
        if c.category == "blocked":
            assert solve_deviation(c.problem, "exact").mode in ("fallback", "infeasible")


def test_verify_command_writes_reports_and_exits_zero(tmp_path, capsys):
    out = tmp_path / "out"
    rc = main(["verify", "--n", "8", "--scenes", "8", "--solvers", "miqcp", "qp-daqp",
               "--out", str(out), "--json"])
    summary = json.loads(capsys.readouterr().out)
    assert rc == 0
    names = {s["solver"] for s in summary["solvers"]}
    assert names == {"miqcp", "qp-daqp"}
    miqcp = next(s for s in summary["solvers"] if s["solver"] == "miqcp")
    assert miqcp["agree"] == miqcp["n"] == 8 and miqcp["refuted"] == 0
    assert summary["proposition1"]["n"] == 8
    assert ProblemSet.load(out / "problems.json")
    results = json.loads((out / "results.json").read_text())
    assert len(results["rows"]) == 16
    # the saved set can be checked again
    assert main(["verify", "--problems", str(out / "problems.json"), "--scenes", "0",
                 "--solvers", "nlp-sqp"]) == 0
    assert "nlp-sqp" in capsys.readouterr().out


def _liar(problem, **settings):
    """Claims phi = 0 is optimal, whatever the problem."""
    t = problem.point(0.0)
    return DeviationResult("avoid", 0.0, t, None, float(np.hypot(*(t - problem.goal))),
                           solver="liar", status="optimal")


def test_verify_exits_nonzero_when_a_claimed_optimum_is_refuted(monkeypatch, capsys, tmp_path):
    from comet_opt import solvers

    monkeypatch.setattr(solvers, "_USER", dict(solvers._USER))   # undone after the test
    solvers.register_solver("liar", __name__, "_liar")
    rc = main(["verify", "--n", "6", "--scenes", "0", "--solvers", "liar",
               "--out", str(tmp_path)])
    text = capsys.readouterr().out
    assert rc == 1
    assert "REFUTED liar" in text
    assert list((tmp_path / "disagreements").glob("liar__*.json"))
    # a saved disagreement is a valid deviation problem for the CLI
    f = next((tmp_path / "disagreements").glob("liar__*.json"))
    assert main(["deviation", str(f), "--solver", "miqcp"]) == 0


def test_verify_rejects_unknown_solvers(capsys):
    assert main(["verify", "--solvers", "no-such-solver"]) == 2
    assert "no-such-solver" in capsys.readouterr().err


def test_solvers_command_lists_installed_and_extras(capsys):
    assert main(["solvers", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    by = {r["name"]: r for r in rows}
    assert by["miqcp"]["installed"] and by["miqcp"]["extra"] == "global"
    assert by["qp-daqp"]["extra"] == "qp"
    assert all(r["installed"] for r in rows)             # everything is in the venv
    assert main(["solvers"]) == 0
    assert "qp-osqp-direct" in capsys.readouterr().out


def test_proposition1_scenes_round_trip_and_are_checked():
    scenes = random_scenes(12, seed=3)
    back = [SceneCase.from_json(json.loads(json.dumps(s.to_json()))) for s in scenes]
    assert [len(s.people) for s in back] == [len(s.people) for s in scenes]
    summary = check_scenes(back)
    assert summary.n == 12
    assert summary.applicable <= summary.premise <= 12
    assert summary.holds + len(summary.counterexamples) == summary.applicable
