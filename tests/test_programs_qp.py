"""Backend pitfalls (NOTES.md) and failure statuses of the deviation programs."""

from __future__ import annotations

import itertools
import warnings

import numpy as np
import osqp
import pytest
import scipy.sparse as sp

from comet_opt.bench.agreement import random_cases
from comet_opt.solvers import DeviationProblem, solve_deviation
from comet_opt.solvers.halfspace_qp import (
    HalfspaceQpSettings,
    QpAnswer,
    QpsolversBackend,
    polygon_feasible,
    solve_stage,
    stage_qp,
)
from comet_opt.solvers.programs import run_stages, stages
from comet_opt.solvers.qp_osqp_direct import OsqpDirectBackend

SQUARE = [[0.5, -0.5], [1.5, -0.5], [1.5, 0.5], [0.5, 0.5]]


def _square_qp():
    p = DeviationProblem.build([0, 0], [1, 0], [5, 0.3], 1.0, [SQUARE], [None])
    return p, stage_qp(p, stages(p)[0], HalfspaceQpSettings())


def _stage_qps(n=40):
    """Small 2-D QPs of random stages: (StageQp, choice) pairs."""
    out = []
    for case in random_cases(n, seed=5, n_zones=3):
        qp = stage_qp(case.problem, stages(case.problem)[0], HalfspaceQpSettings())
        if qp.options and all(qp.options):
            for combo in itertools.islice(
                    itertools.product(*[range(len(o)) for o in qp.options]), 3):
                out.append((qp, dict(enumerate(combo))))
    return out


def test_osqp_default_tolerance_is_too_loose_and_tightened_polish_fixes_it():
    _, qp = _square_qp()
    ref = QpsolversBackend(qp, "daqp", {})
    loose = OsqpDirectBackend(qp, {"eps_abs": 1e-3, "eps_rel": 1e-3, "polish": False})
    tight = OsqpDirectBackend(qp)                        # eps 1e-9 + polish (the default)
    worst_loose = worst_tight = 0.0
    for j in range(len(qp.options[0])):
        x = ref({0: j}, None).x
        worst_loose = max(worst_loose, float(np.abs(loose({0: j}, None).x - x).max()))
        worst_tight = max(worst_tight, float(np.abs(tight({0: j}, None).x - x).max()))
    assert worst_loose > 1e-5                            # osqp's defaults: ~1e-4 m off
    assert worst_tight < 1e-8


def test_osqp_update_writes_into_the_setup_matrix_so_we_pass_copies():
    # the osqp fact itself (NOTES.md): update(Ax=...) changes the matrix given to setup()
    A = sp.csc_matrix(np.eye(2))
    m = osqp.OSQP()
    m.setup(P=sp.csc_matrix(2 * np.eye(2)), q=np.array([-2.0, -1.0]), A=A,
            l=np.full(2, -np.inf), u=np.array([0.5, 0.5]), verbose=False)
    m.update(Ax=np.array([2.0, 3.0]))
    assert A.data.tolist() == [2.0, 3.0]
    # our backend keeps its template intact and gives the same answers as fresh set-ups
    _, qp = _square_qp()
    b = OsqpDirectBackend(qp)
    before = b.template.data.copy()
    seq = [b({0: j}, None).x for j in (0, 1, 2, 1, 0)]
    assert np.array_equal(b.template.data, before)
    for j, x in zip((0, 1, 2, 1, 0), seq, strict=True):
        assert np.allclose(x, OsqpDirectBackend(qp)({0: j}, None).x, atol=1e-9)


def test_proxqp_without_duality_gap_check_is_wrong_and_ours_never_passes_a_wrong_point():
    import qpsolvers

    qps = _stage_qps()
    wrong_plain = 0
    for qp, choice in qps:
        G, h = qp.rows(choice)
        ref = qpsolvers.solve_problem(qpsolvers.Problem(qp.P, qp.q, G, h), solver="daqp")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            plain = qpsolvers.solve_problem(qpsolvers.Problem(qp.P, qp.q, G, h), solver="proxqp")
        if ref.found and plain.found and np.abs(plain.x - ref.x).max() > 1e-6:
            wrong_plain += 1
        ours = QpsolversBackend(qp, "proxqp", {})(choice, None)
        if ours.status == "solved":
            assert ref.found and np.abs(ours.x - ref.x).max() <= 1e-6
    assert wrong_plain > 0                               # the pitfall is real here


def test_polygon_clipping_decides_feasibility_exactly():
    _, qp = _square_qp()
    G, h = qp.rows({0: 0})
    assert polygon_feasible(G, h, 64, 0.0)
    # add x >= 2 (outside the disk): empty
    assert not polygon_feasible(np.vstack([G, [[-1.0, 0.0]]]), np.append(h, -2.0), 64, 0.0)


class _Raising:
    def __init__(self, qp):
        pass

    def __call__(self, choice, x0):
        raise RuntimeError("backend exploded")


class _Liar:
    """Claims every QP infeasible."""

    def __init__(self, qp):
        pass

    def __call__(self, choice, x0):
        return QpAnswer("infeasible")


class _Failing:
    def __init__(self, qp):
        pass

    def __call__(self, choice, x0):
        return QpAnswer("failed", message="numerical trouble")


@pytest.mark.parametrize("backend,status", [(_Raising, "numerical_error"),
                                            (_Liar, "numerical_error"),
                                            (_Failing, "numerical_error")])
def test_qp_backend_failures_become_statuses(backend, status):
    p, _ = _square_qp()
    s = HalfspaceQpSettings()
    r = run_stages(p, "qp-test", lambda st: solve_stage(p, st, s, backend), on_circle=False)
    assert r.mode == "infeasible" and r.status == status and r.phi is None


def test_an_exception_in_a_qpsolvers_backend_is_caught():
    p, qp = _square_qp()
    ans = QpsolversBackend(qp, "daqp", {"no_such_option": object()})({0: 0}, None)
    assert ans.status in ("failed", "solved")            # never an exception
    del p


def test_scip_time_limit_is_a_status_not_an_exception():
    cases = [c for c in random_cases(10, seed=2, n_zones=10)]
    for c in cases:
        r = solve_deviation(c.problem, "miqcp", time_limit=1e-4)
        assert r.status in ("optimal", "infeasible", "time_limit", "feasible")
        if r.status == "time_limit" and r.mode == "infeasible":
            assert r.phi is None                         # no answer, not a wrong one


def test_nlp_iteration_limit_is_never_reported_optimal():
    for c in random_cases(8, seed=4, n_zones=3):
        r = solve_deviation(c.problem, "nlp-ipopt", max_iter=1)
        assert r.status != "optimal" or r.mode == "free"


def test_bad_settings_name_the_field():
    p, _ = _square_qp()
    with pytest.raises(ValueError, match="disk_sides"):
        solve_deviation(p, "qp-daqp", disk_sides=3)
    with pytest.raises(ValueError, match="time_limit"):
        solve_deviation(p, "miqcp", time_limit=0)
    with pytest.raises(ValueError, match="method|grid"):
        solve_deviation(p, "nlp-ipopt", grid=2)


@pytest.mark.parametrize("selection", ["exhaustive", "branch", "goal"])
def test_selections_record_their_choice(selection):
    p = DeviationProblem.build([0, 0], [1, 0], [5, 0.3], 1.0,
                               [SQUARE, [[1, 0.6], [1.6, 0.6], [1.6, 1.2]]], [None, None])
    r = solve_deviation(p, "qp-daqp", selection=selection)
    assert r.mode == "avoid"
    assert r.extras["selection_method"] == selection
    assert set(r.extras["selection"]) <= {0, 1}
    assert r.status == ("feasible" if selection == "goal" else "optimal")
    ex = solve_deviation(p, "exact")
    assert r.objective <= ex.objective + 1e-6 or selection == "goal"
