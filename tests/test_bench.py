"""The solver benchmark: end to end, wrong solvers fail, resuming skips finished rows."""

from __future__ import annotations

import math
import sys
import types
from collections import Counter

import numpy as np
import pytest

from comet_opt import solvers
from comet_opt.bench.metrics import (
    check_deviation,
    performance_profile,
    primal_residual,
    shifted_geometric_mean,
    time_stats,
)
from comet_opt.bench.runner import KEY_FIELDS, ResultsFile, run_benchmark
from comet_opt.bench.testsets import build_named_set, load_testset, save_testset
from comet_opt.bench.tolerances import PROFILES, family_of, settings_for
from comet_opt.cli import main
from comet_opt.solvers import DeviationProblem, DeviationResult, register_solver
from comet_opt.solvers.exact import solve as exact_solve


def _wrong(problem: DeviationProblem, **settings) -> DeviationResult:
    """Claims optimality but is wrong on every problem: the angle is off by 0.2 rad, a free
    trajectory is reported as a deviation, an infeasible problem as free."""
    r = exact_solve(problem)
    if r.mode == "infeasible":
        phi, mode = 0.0, "free"
    elif r.mode == "free":
        phi, mode = 0.3, "avoid"
    else:
        phi, mode = r.phi + 0.2, r.mode
    return DeviationResult(mode, phi, problem.point(phi), r.zone,
                           float(problem.objective(phi)), solver="wrong", status="optimal")


@pytest.fixture
def wrong_solver(monkeypatch):
    """Register ``wrong`` (only for this test) from a throw-away module."""
    mod = types.ModuleType("comet_opt_test_wrong_solver")
    mod.solve = _wrong
    monkeypatch.setitem(sys.modules, mod.__name__, mod)
    register_solver("wrong", mod.__name__, "solve")
    yield "wrong"
    solvers.unregister_solver("wrong")


@pytest.fixture(scope="module")
def tiny():
    return build_named_set("tiny", seed=3)


def _success(rows, solver):
    ok = [r["success"] == "1" for r in rows if r["solver"] == solver]
    return len(ok), float(np.mean(ok))


def test_end_to_end_cli_and_wrong_solver_fails(tmp_path, wrong_solver, capsys):
    out = tmp_path / "bench"
    status = main(["bench", "--set", "tiny", "--solvers", "exact", wrong_solver,
                   "--mpc-backends", "none", "--profiles", "default", "low_accuracy",
                   "--repeats", "1", "--out", str(out), "--throughput", "16",
                   "--no-progress"])
    assert status == 0
    rows = ResultsFile(out / "results.csv").rows()
    # 20 cases x 2 solvers x 2 profiles x 2 runs
    assert len(rows) == 160
    assert _success(rows, "exact") == (80, 1.0)
    assert _success(rows, "wrong") == (80, 0.0)
    reasons = Counter(r["reason"].split(" ")[0] for r in rows if r["solver"] == "wrong")
    assert set(reasons) <= {"mode", "optimality", "rejected"}
    report = (out / "report.md").read_text()
    assert "| exact | 20 | 100.0 %" in report and "| wrong | 20 | 0.0 %" in report
    assert "## Machine" in report and "## Profile `low_accuracy`" in report
    assert (out / "perf_deviation_default_cold.png").stat().st_size > 1000
    assert "Batched exact solver throughput" in report
    # the test set was saved and is read back on a rerun: nothing new is measured
    saved = load_testset(out / "testsets" / "tiny.jsonl")
    assert [c.name for c in saved] == [c.name for c in build_named_set("tiny")]
    assert main(["bench", "--set", "tiny", "--solvers", "exact", wrong_solver,
                 "--mpc-backends", "none", "--profiles", "default", "low_accuracy",
                 "--repeats", "1", "--out", str(out), "--throughput", "--no-progress"]) == 0
    assert "0 new measurements" in capsys.readouterr().err
    assert len(ResultsFile(out / "results.csv").rows()) == 160


def test_resume_skips_finished_rows(tmp_path, tiny):
    path = tmp_path / "results.csv"
    rf = ResultsFile(path)
    assert run_benchmark([tiny], ["exact"], ["default"], rf, repeats=1,
                         show_progress=False) == 40
    full = rf.rows()
    # interrupt: keep the header and 25 rows, and half of the 26th
    lines = path.read_text().splitlines(keepends=True)
    path.write_text("".join(lines[:26]) + lines[26][: len(lines[26]) // 2])
    assert len(rf.rows()) == 25
    assert run_benchmark([tiny], ["exact"], ["default"], rf, repeats=1,
                         show_progress=False) == 15
    rows = rf.rows()
    keys = [tuple(r[k] for k in KEY_FIELDS) for r in rows]
    assert len(keys) == len(set(keys)) == 40
    assert set(keys) == {tuple(r[k] for k in KEY_FIELDS) for r in full}
    assert rows[:25] == full[:25]                   # finished rows were not measured again
    assert run_benchmark([tiny], ["exact"], ["default"], rf, show_progress=False) == 0


def test_dask_executor_matches_serial(tmp_path, tiny):
    pytest.importorskip("distributed", reason="the [dask] extra is not installed")
    sub = type(tiny)("tiny", tiny.cases[:4], tiny.meta)
    rf = ResultsFile(tmp_path / "dask.csv")
    n = run_benchmark([sub], ["exact"], ["default"], rf, repeats=1, executor="dask",
                      workers=1, show_progress=False)
    assert n == 8
    rows = rf.rows()
    assert all(r["success"] == "1" for r in rows)
    assert {r["case"] for r in rows} == {c.name for c in sub.cases}


def test_testset_roundtrip_is_exact(tmp_path, tiny):
    path = save_testset(tiny, tmp_path / "t.jsonl")
    back = load_testset(path)
    assert back.name == "tiny" and back.meta == tiny.meta and len(back) == len(tiny)
    for a, b in zip(tiny, back, strict=True):
        assert a.to_json() == b.to_json()
        ra, rb = exact_solve(a.problem), exact_solve(b.problem)
        assert (ra.mode, ra.phi, ra.zone) == (rb.mode, rb.phi, rb.zone)


def test_families_cover_every_mode_and_both_constraints():
    ts = build_named_set("deviation", n=6, seed=0)
    modes = Counter(exact_solve(c.problem).mode for c in ts)
    assert set(modes) == {"free", "avoid", "fallback", "infeasible"}
    assert {c.problem.constraint for c in ts} == {"endpoint", "path"}
    sizes = [len(c.problem.zones) for c in ts]
    assert min(sizes) == 1 and max(sizes) >= 20


def test_check_deviation_judges_answers(tiny):
    case = next(c for c in tiny if exact_solve(c.problem).mode == "avoid"
                and abs(exact_solve(c.problem).phi - c.problem.goal_phi) > 1e-2)
    p, ref = case.problem, exact_solve(case.problem)
    good = check_deviation(p, ref, ref, 1e-6, 1e-6)
    assert good.success and abs(good.gap) <= 1e-12 and good.residual <= 1e-9
    bad = check_deviation(p, ref, _wrong(p), 1e-6, 1e-6)
    assert not bad.success and bad.gap > 0
    # the unconstrained optimum (straight at the goal) beats the exact objective but is blocked
    phi_g = p.goal_phi
    cheat = DeviationResult("avoid", phi_g, p.point(phi_g), None, float(p.objective(phi_g)))
    chk = check_deviation(p, ref, cheat, 10.0, 1e-6)
    assert not chk.success and chk.reason == "rejected by verify"
    assert primal_residual(p, cheat) > 1e-3


def test_time_statistics_and_performance_profile():
    assert shifted_geometric_mean([5e-6] * 4) == pytest.approx(5e-6)
    # exp(mean(log(t + s))) - s with s = 10 us, by hand for two values
    want = math.sqrt((10e-6 + 10e-6) * (30e-6 + 10e-6)) - 10e-6
    assert shifted_geometric_mean([10e-6, 30e-6]) == pytest.approx(want)
    st = time_stats([1e-6, 2e-6, 3e-6], [True, True, False], time_limit=1.0)
    assert st["median"] == pytest.approx(2e-6)
    # the failure counts as the time limit (1 s)
    assert st["sgm"] == pytest.approx((11e-6 * 12e-6 * 1.00001) ** (1 / 3) - 10e-6)
    T = np.array([[1.0, 2.0], [4.0, 2.0], [1.0, 9.0]])
    S = np.array([[True, True], [True, True], [True, False]])
    taus, rho = performance_profile(T, S, np.array([1.0, 2.0, 10.0]))
    np.testing.assert_allclose(rho, [[2 / 3, 1 / 3], [1.0, 2 / 3], [1.0, 2 / 3]])


def test_profiles_map_settings_per_family():
    assert family_of("exact") == "exact" and family_of("miqcp") == "global"
    assert family_of("mpc:fatrop") == "mpc" and family_of("torch-batched") == "batched"
    assert family_of("qp-osqp") == "qp" and family_of("nlp-sqp") == "nlp"
    # declared, not matched by substring: an unknown 'qp-scip' is not the global SCIP program
    assert family_of("qp-scip") == "other" and family_of("no-such-solver") == "other"
    assert settings_for(PROFILES["default"], "miqcp") == {}

    def takes_gap(problem, gap=0.0):
        return None

    hi = settings_for(PROFILES["high_accuracy"], "miqcp", takes_gap)
    assert hi == {"gap": PROFILES["high_accuracy"].settings["global"]["gap"]}


def test_cli_rejects_unknown_solver(tmp_path, capsys):
    assert main(["bench", "--set", "tiny", "--solvers", "no-such-solver",
                 "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "--solvers" in err and "no-such-solver" in err
    assert not (tmp_path / "results.csv").exists()


def _hangs_on_dense(problem: DeviationProblem, **settings) -> DeviationResult:
    if len(problem.zones) >= 20:
        import time

        time.sleep(60)
    return exact_solve(problem)


def test_hard_timeout_kills_a_hanging_solver(tmp_path, monkeypatch, tiny):
    mod = types.ModuleType("comet_opt_test_hanging_solver")
    mod.solve = _hangs_on_dense
    monkeypatch.setitem(sys.modules, mod.__name__, mod)
    register_solver("hangs", mod.__name__, "solve")
    try:
        sub = type(tiny)("tiny", [c for c in tiny.cases if c.family in ("dense", "random")],
                         tiny.meta)
        rf = ResultsFile(tmp_path / "r.csv")
        assert run_benchmark([sub], ["hangs"], ["default"], rf, runs=["cold"], repeats=1,
                             show_progress=False, hard_timeout=4.0) == len(sub)
        for r in rf.rows():
            dense = r["family"] == "dense"
            assert (r["status"] == "killed") == dense
            assert (r["success"] == "1") == (not dense)
    finally:
        solvers.unregister_solver("hangs")
