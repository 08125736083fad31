"""The deviation programs (SPEC §6) on hand-made problems with known answers, every solver."""

from __future__ import annotations

import math

import numpy as np
import pytest

from comet_opt.bench.agreement import adversarial_cases, compare, cross_check
from comet_opt.solvers import DeviationProblem, available_solvers, solve_deviation
from comet_opt.solvers.exact import verify

PROGRAMS = available_solvers(kind="program")
CIRCLE = [s for s in PROGRAMS if not s.startswith("qp-")]
VARIANT = [s for s in PROGRAMS if s.startswith("qp-")]
SQUARE = [[0.5, -0.5], [1.5, -0.5], [1.5, 0.5], [0.5, 0.5]]
BIG = [[-3, -3], [3, -3], [3, 3], [-3, 3]]


def test_every_backend_is_registered():
    import qpsolvers

    # the QP backends come from one table: whatever qpsolvers can drive here
    expected = {"miqcp", "nlp-ipopt", "nlp-fatrop", "nlp-sqp", "qp-osqp-direct"} | {
        f"qp-{b}" for b in qpsolvers.available_solvers}
    assert expected <= set(PROGRAMS)
    # the [qp] extra brings these seven (CI installs it)
    assert {f"qp-{b}" for b in ("daqp", "quadprog", "osqp", "clarabel", "piqp", "proxqp",
                                "highs")} <= set(PROGRAMS)


def _p(zones, cohesions=None, goal=(5.0, 0.0), constraint="endpoint", **kw):
    return DeviationProblem.build([0, 0], [1, 0], goal, 1.0, zones, cohesions,
                                  constraint=constraint, **kw)


# (name, problem, mode, zone, phi): answers derived by hand (r = 1, heading +x); ``phi`` is
# the SPEC §6 tie-broken answer, TIES lists the other optimal angles
KNOWN = [
    # nothing on the way: free
    ("free", _p([[[2, 2], [3, 2], [3, 3]]]), "free", None, 0.0),
    # the square's edges y = +-0.5 cut the circle at +-30 deg; tie -> phi > 0 (SPEC §6)
    ("avoid-endpoint", _p([SQUARE]), "avoid", None, math.pi / 6),
    # path: the ray clears the square's corner (0.5, 0.5) from 45 deg on
    ("avoid-path", _p([SQUARE], constraint="path"), "avoid", None, math.pi / 4),
    # goal straight behind, unblocked there
    ("goal-behind", _p([SQUARE], goal=(-5.0, 0.0)), "avoid", None, math.pi),
    # one group zone covering the whole circle: fallback into it towards the goal
    ("fallback-one", _p([BIG], [2.0], goal=(5.0, 1.0)), "fallback", 0, math.atan2(1.0, 5.0)),
    # two zones cover the circle; the less cohesive (1) is tried first; outside zone 0 means
    # y <= -0.2, the nearest point to the goal (0, 5) is y = -0.2 at x > 0
    ("fallback-two", _p([[[-3, -0.2], [3, -0.2], [3, 3], [-3, 3]],
                         [[-3, -3], [3, -3], [3, 0.2], [-3, 0.2]]], [5.0, 1.0], goal=(0, 5)),
     "fallback", 1, -math.asin(0.2)),
    # an individual's zone (cohesion null) is never a fallback candidate
    ("infeasible-individual", _p([BIG], [None]), "infeasible", None, None),
    # the cap excludes the only group
    ("infeasible-cap", _p([BIG], [4.0], fallback_max_cohesion=3.0), "infeasible", None, None),
]


TIES = {"avoid-endpoint": [-math.pi / 6], "avoid-path": [-math.pi / 4],
        "fallback-two": [-(math.pi - math.asin(0.2))]}


@pytest.mark.parametrize("name,problem,mode,zone,phi", KNOWN, ids=[k[0] for k in KNOWN])
def test_exact_solver_reproduces_the_hand_answers(name, problem, mode, zone, phi):
    r = solve_deviation(problem, "exact")
    assert (r.mode, r.zone) == (mode, zone)
    if phi is not None:
        assert r.phi == pytest.approx(phi, abs=1e-9)


@pytest.mark.parametrize("solver", CIRCLE)
@pytest.mark.parametrize("name,problem,mode,zone,phi", KNOWN, ids=[k[0] for k in KNOWN])
def test_circle_programs_match_the_known_answer(solver, name, problem, mode, zone, phi):
    r = solve_deviation(problem, solver)
    assert r.solver == solver
    assert (r.mode, r.zone) == (mode, zone)
    if phi is None:
        assert r.phi is None and r.target is None
        return
    target = problem.point(phi)
    assert r.objective == pytest.approx(float(np.hypot(*(target - problem.goal))), abs=1e-6)
    assert r.residual is not None and r.residual <= 1e-6
    # programs do not apply SPEC §6's tie rule: any optimal angle is accepted
    assert min(abs(r.phi - a) for a in [phi, *TIES.get(name, [])]) <= 1e-5
    assert verify(problem, r).ok


@pytest.mark.parametrize("name,problem,mode,zone,phi", KNOWN, ids=[k[0] for k in KNOWN])
def test_miqcp_proves_its_answers(name, problem, mode, zone, phi):
    r = solve_deviation(problem, "miqcp")
    assert r.status == ("infeasible" if mode == "infeasible" else "optimal")
    if mode in ("avoid", "fallback"):
        assert r.extras["gap"] == pytest.approx(0.0, abs=1e-6)
        assert r.iterations is not None


@pytest.mark.parametrize("solver", [s for s in CIRCLE if s.startswith("nlp-")])
def test_local_programs_never_claim_global_optimality(solver):
    for _, problem, mode, _, _ in KNOWN:
        r = solve_deviation(problem, solver)
        if mode in ("avoid", "fallback"):
            assert r.status == "feasible"          # a local optimum, honestly labelled
        if mode == "infeasible":
            # the angular bound proves these (the zone covers the circle)
            assert r.status == "infeasible"


@pytest.mark.parametrize("solver", VARIANT)
@pytest.mark.parametrize("name,problem,mode,zone,phi", KNOWN, ids=[k[0] for k in KNOWN])
def test_halfspace_qp_variant_is_a_relaxation(solver, name, problem, mode, zone, phi):
    r = solve_deviation(problem, solver)
    ex = solve_deviation(problem, "exact")
    assert r.extras["variant"] is True
    g = compare(problem, ex, r)
    assert g.admissible, g.message
    if r.status not in ("optimal", "infeasible"):
        # ProxQP: refuted infeasibility claims make the answer unproven, and it says so
        assert r.status in ("feasible", "numerical_error")
        assert r.extras["stages"][-1]["qp_failures"] > 0
        return
    assert g.agree, g.message
    if mode in ("free", "avoid", "fallback") and r.mode == mode:
        assert r.objective <= ex.objective + 1e-6
        assert r.extras["speed_scale"] <= 1 / math.cos(math.pi / 64) + 1e-9
    if r.mode in ("avoid", "fallback"):
        assert "selection" in r.extras                # which half-space per zone


@pytest.mark.parametrize("solver", VARIANT)
def test_variant_slows_down_where_the_circle_is_blocked(solver):
    # the individual's zone covers the circle but not the robot: the variant stops inside
    # the disk (interior target, mode avoid) where the paper's problem is infeasible
    ring = [[-3, -3], [3, -3], [3, 3], [-3, 3]], [[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5]]
    problem = _p([[[0.6, -3], [3, -3], [3, 3], [0.6, 3]], [[-3, -3], [0.7, -3], [0.7, -0.6],
                                                           [-3, -0.6]],
                  [[-3, 0.6], [0.7, 0.6], [0.7, 3], [-3, 3]],
                  [[-3, -3], [-0.6, -3], [-0.6, 3], [-3, 3]]], [None] * 4)
    del ring
    ex = solve_deviation(problem, "exact")
    r = solve_deviation(problem, solver)
    assert ex.mode == "infeasible"
    assert r.mode == "avoid" and r.extras["interior"] is True
    assert r.extras["speed_scale"] < 0.85
    assert float(np.hypot(*r.target)) == pytest.approx(r.extras["speed_scale"], abs=1e-9)


def test_global_program_matches_exact_on_adversarial_set():
    cc = cross_check(adversarial_cases(24, seed=3), ["miqcp"])
    bad = [(r.case, r.message) for r in cc.rows if not r.agree]
    assert not bad
    assert {r.category for r in cc.rows} >= {"blocked", "thin", "tangent", "behind"}
    assert {r.exact_mode for r in cc.rows} >= {"free", "avoid", "fallback"}


def test_deviation_cli_uses_any_solver(tmp_path, capsys):
    import json

    from comet_opt.cli import main

    f = tmp_path / "p.json"
    f.write_text(json.dumps(KNOWN[5][1].to_json()))
    assert main(["deviation", str(f)]) == 0
    exact = json.loads(capsys.readouterr().out)
    for solver in ("miqcp", "nlp-ipopt", "qp-daqp"):
        assert main(["deviation", str(f), "--solver", solver]) == 0
        out = json.loads(capsys.readouterr().out)
        assert out["mode"] == exact["mode"] == "fallback"
        assert out["solver"]["name"] == solver
        if solver != "qp-daqp":
            assert out["objective"] == pytest.approx(exact["objective"], abs=1e-6)


@pytest.mark.parametrize("solver", CIRCLE)
@pytest.mark.parametrize("constraint", ["endpoint", "path"])
def test_programs_apply_the_spec_tie_break(solver, constraint):
    """A wall symmetric about the goal direction: +phi and -phi are equally good, and SPEC §6
    asks for the smaller |phi|, then phi > 0."""
    wall = [[0.6, -0.5], [1.5, -0.5], [1.5, 0.5], [0.6, 0.5]]
    p = DeviationProblem.build([0, 0], [1, 0], [10, 0], 1.0, [wall], constraint=constraint)
    exact = solve_deviation(p, "exact")
    r = solve_deviation(p, solver)
    assert exact.mode == r.mode == "avoid" and exact.phi > 0
    assert r.phi == pytest.approx(exact.phi, abs=1e-5)
