"""One way through the code: the scene pipeline, typed planner options, the deviation layer,
the one robot model and the old import paths (kept for one release)."""

from __future__ import annotations

import logging
import math
import sys
import tomllib
import types
import warnings

import numpy as np
import pytest
from conftest import ROOT

from comet_opt.core import (
    CometParams,
    InputError,
    KnownGroup,
    Observation,
    Person,
    ProblemError,
    RobotState,
    Zone,
)
from comet_opt.method.scene import plan, plan_scene
from comet_opt.models.profiles import get_profile
from comet_opt.planners import PlannerContext, make_planner, planner_options
from comet_opt.planners.comet_dwa import CometDWAOptions
from comet_opt.planners.dwa import DWAConfig, dwa_control
from comet_opt.solvers import register_solver, solve_deviation, unregister_solver

TB2 = get_profile("turtlebot2")
WALLS = np.array([[[-5.0, -2.0], [20.0, -2.0]], [[-5.0, 2.0], [20.0, 2.0]]])
#: a pair walking head-on across the way and a standing individual
PEOPLE = (Person(1, [3.0, 0.5], [-0.6, 0.0]), Person(2, [3.0, -0.5], [-0.6, 0.0]),
          Person(3, [5.0, 1.2], [0.0, 0.0]))


def _obs(people=PEOPLE, groups=None, walls=WALLS, v=0.5, t=0.0):
    return Observation(t, [0.0, 0.0], 0.0, v, 0.0, [12.0, 0.0], people, groups, walls, 0.2)


# -- the scene pipeline ------------------------------------------------------------------------
def test_zones_are_named_and_walls_and_cone_limits_come_after_the_people():
    robot = RobotState([0, 0], 0.0, [0.7, 0.0], [12, 0])
    scene = plan_scene(robot, PEOPLE, CometParams(t_h=2.0), walls=WALLS, wall_inflation=0.2,
                       max_deviation=math.pi / 3)
    kinds = [z.kind for z in scene.zones]
    assert kinds.count("wall") == 2 and kinds.count("cone") == 2
    people_kinds = [k for k in kinds if k in ("group", "individual")]
    assert kinds[:len(people_kinds)] == people_kinds          # people first
    group = next(z for z in scene.zones if z.kind == "group")
    assert group.members == (1, 2) and group.cohesion is not None
    np.testing.assert_allclose(group.velocity, [-0.6, 0.0])  # v_avg (eq. 13)
    assert all(z.cohesion is None for z in scene.zones if z.kind != "group")
    assert scene.person_zones == tuple(z for z in scene.zones if z.kind != "wall"
                                       and z.kind != "cone")
    # comet-opt plan's problem is SPEC §6's: no walls, no limit, same people zones
    bare = plan(robot, list(PEOPLE), CometParams(t_h=2.0))
    assert [z.kind for z in bare.zones] == people_kinds


def test_zone_kind_and_cohesion_must_agree():
    sq = [[0, 0], [1, 0], [1, 1], [0, 1]]
    assert Zone(sq, 2.0).kind == "group" and Zone(sq).kind == "individual"
    with pytest.raises(ProblemError, match="cohesion"):
        Zone(sq, None, "group")
    with pytest.raises(ProblemError, match="cohesion"):
        Zone(sq, 1.0, "wall")
    with pytest.raises(ProblemError, match="kind"):
        Zone(sq, None, "shrub")


def test_known_groups_are_used_as_given_and_missing_members_become_individuals():
    robot = RobotState([0, 0], 0.0, [0.7, 0.0], [12, 0])
    known = (KnownGroup((1, 2), 7.5, "high"), KnownGroup((3, 99), None))
    scene = plan_scene(robot, PEOPLE, CometParams(t_h=2.0), known_groups=known)
    assert scene.grouping.groups == [(1, 2)] and scene.grouping.individuals == [3]
    rep = scene.reports[0]
    assert (rep.C_tot, rep.level, rep.cohesion) == (7.5, "high", None)


def test_the_scene_solves_each_method_only_when_read(monkeypatch):
    calls = []
    mod = types.ModuleType("comet_opt_test_counting_solver")

    def count(problem, **kw):
        calls.append(len(problem.zones))
        return solve_deviation(problem, "exact")

    mod.solve = count
    monkeypatch.setitem(sys.modules, mod.__name__, mod)
    register_solver("counting", mod.__name__)
    try:
        robot = RobotState([0, 0], 0.0, [0.7, 0.0], [12, 0])
        scene = plan_scene(robot, PEOPLE, CometParams(t_h=2.0), solver="counting")
        assert calls == []
        assert scene.comet.found
        assert len(calls) == 1
        assert scene.comet is scene.comet and scene.frozone.mode in ("free", "phi_1", "phi_2")
        assert len(calls) == 2                     # each once, both with the named solver
    finally:
        unregister_solver("counting")


# -- planners: options, grouping, solver option, walls -----------------------------------------
def test_options_are_typed_and_unknown_keys_name_the_closest_valid_one():
    o = CometDWAOptions.from_mapping({"max_deviation": "0.5", "dwa.predict_time": "3.5",
                                      "grouping": "perceived"}, where="dwa-comet")
    assert o.max_deviation == 0.5 and o.dwa.predict_time == 3.5 and o.grouping == "perceived"
    assert CometDWAOptions.from_mapping({"max_deviation": "none"}).max_deviation is None
    assert CometDWAOptions.from_mapping({"dwa": {"n_v": 9}}).dwa == DWAConfig(n_v=9)
    with pytest.raises(InputError, match=r"dwa-comet\.max_deviaton: unknown option .*"
                                         r"'max_deviation'"):
        CometDWAOptions.from_mapping({"max_deviaton": 1.0}, where="dwa-comet")
    with pytest.raises(InputError, match=r"dwa-comet\.dwa\.predict_tme: unknown option"):
        CometDWAOptions.from_mapping({"dwa.predict_tme": 1.0}, where="dwa-comet")
    with pytest.raises(InputError, match="grouping"):
        CometDWAOptions.from_mapping({"grouping": "telepathy"})
    with pytest.raises(InputError, match="max_deviation"):
        CometDWAOptions.from_mapping({"max_deviation": "wide"})
    with pytest.raises(InputError, match="unknown option"):   # plain DWA has no deviation
        make_planner("dwa", PlannerContext(TB2, 0.2, options={"grouping": "perceived"}))


def test_infeasible_mode_slows_to_the_options_fraction_of_the_top_speed():
    # SPEC §6: with no deviation the robot slows down; the layer caps the speed at
    # infeasible_speed (half under DWA, 0.75 under the time-to-collision sampler)
    none = types.SimpleNamespace(mode="infeasible", phi=None)
    fake = types.SimpleNamespace(comet=none, frozone=none, relaxed_ids=frozenset())
    for name, options, frac in (("dwa-comet", {}, 0.5), ("ttc-comet", {}, 0.75),
                                ("ttc-frozone", {}, 0.75),
                                ("ttc-comet", {"infeasible_speed": 1.0}, None)):
        planner = make_planner(name, PlannerContext(TB2, 0.2, options=options))
        planner.layer.scene = lambda obs: fake
        steer, _ = planner.layer.steer(_obs([]))
        assert steer.mode == "infeasible" and steer.direction is None, name
        assert steer.speed_cap == (None if frac is None else pytest.approx(frac * TB2.max_v))
    for bad in (0.0, 1.5, "fast", True):
        with pytest.raises(InputError, match="infeasible_speed"):
            CometDWAOptions.from_mapping({"infeasible_speed": bad})


def test_one_set_of_defaults_for_simulator_cli_and_ros():
    from comet_opt.planners.steering import DeviationOptions

    for name in ("dwa-comet", "dwa-frozone", "mpc-comet"):
        assert planner_options(name)().max_deviation == DeviationOptions().max_deviation
    pytest.importorskip("rclpy", reason="the ros-jazzy-* wheels (extra [ros]) are not installed")
    from comet_opt_ros.settings import DEFAULTS

    assert DEFAULTS["max_deviation"] == DeviationOptions().max_deviation


def test_without_known_groups_the_planner_classifies_them_and_says_so_once(caplog):
    planner = make_planner("dwa-comet", PlannerContext(TB2, 0.2, CometParams(t_h=2.0)))
    with caplog.at_level(logging.WARNING, logger="comet_opt.planners.steering"):
        for k in range(3):
            planner.step(_obs(t=0.2 * k))
    said = [r for r in caplog.records if "carry no groups" in r.getMessage()]
    assert len(said) == 1
    assert planner.scene.grouping.groups == [(1, 2)]          # classified (SPEC §2)
    # with the observation's known groups (even none), the oracle is used
    planner = make_planner("dwa-comet", PlannerContext(TB2, 0.2, CometParams(t_h=2.0)))
    planner.step(_obs(groups=()))
    assert planner.scene.grouping.groups == []


@pytest.mark.parametrize("name", ["dwa-comet", "dwa-frozone", "mpc-comet"])
def test_every_deviation_planner_honours_the_solver_option_and_sees_the_walls(name,
                                                                                monkeypatch):
    calls = []
    mod = types.ModuleType("comet_opt_test_spy_solver")

    def spy(problem, **kw):
        calls.append({z.kind for z in problem.zones})
        return solve_deviation(problem, "exact")

    mod.solve = spy
    monkeypatch.setitem(sys.modules, mod.__name__, mod)
    register_solver("spy", mod.__name__)
    try:
        ctx = PlannerContext(TB2, 0.2, CometParams(t_h=2.0), options={"solver": "spy"})
        planner = make_planner(name, ctx)
        cmd = planner.step(_obs())
        assert calls and any("wall" in kinds for kinds in calls)
        assert planner.scene is not None and math.isfinite(cmd.v) and math.isfinite(cmd.omega)
    finally:
        unregister_solver("spy")


def test_dwa_uses_each_persons_own_radius():
    obs_small = _obs(people=(Person(1, [1.2, 0.0], [0.0, 0.0], radius=0.1),), walls=())
    obs_big = _obs(people=(Person(1, [1.2, 0.0], [0.0, 0.0], radius=0.6),), walls=())
    _, small = dwa_control(obs_small, TB2, DWAConfig(), 0.3)
    _, big = dwa_control(obs_big, TB2, DWAConfig(), 0.3)
    assert big["admissible"] < small["admissible"]           # a wider body leaves less room


def test_observation_carries_the_speed_once_and_validates():
    obs = _obs(v=0.4)
    np.testing.assert_allclose(obs.robot.velocity, [0.4, 0.0])
    assert obs.v == 0.4 and obs.robot.goal.tolist() == [12.0, 0.0]
    with pytest.raises(InputError, match="observation.people"):
        Observation(0.0, [0, 0], 0.0, 0.0, 0.0, [1, 0], ("not a person",))
    with pytest.raises(InputError, match="observation.v"):
        Observation(0.0, [0, 0], 0.0, float("nan"), 0.0, [1, 0])


# -- packaging of the planners ---------------------------------------------------------------
def test_every_planners_default_backend_comes_with_the_extra_that_brings_it():
    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"][
        "optional-dependencies"]
    assert any(dep.startswith("daqp") for dep in extras["sim"])    # mpc-comet's rti-daqp
    assert planner_options("mpc-comet")().backend == "rti-daqp"


# -- the old import paths (one release) ---------------------------------------------------------
@pytest.mark.parametrize("old, new, name", [
    ("comet_opt.planner", "comet_opt.method.scene", "plan"),
    ("comet_opt.types", "comet_opt.core.types", "Person"),
    ("comet_opt.params", "comet_opt.core.params", "CometParams"),
    ("comet_opt.solvers.problem", "comet_opt.core.problem", "DeviationProblem"),
    ("comet_opt.freezing_zone", "comet_opt.method.freezing_zone", "group_zone"),
    ("comet_opt.verification", "comet_opt.bench.agreement", "cross_check"),
])
def test_old_module_paths_still_import_with_a_deprecation_warning(old, new, name):
    import importlib

    sys.modules.pop(old, None)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        mod = importlib.import_module(old)
    assert any(issubclass(w.category, DeprecationWarning) and new in str(w.message)
               for w in caught)
    assert getattr(mod, name) is getattr(importlib.import_module(new), name)
    assert importlib.import_module(new).__spec__.name == new     # the real module untouched


def test_mpc_comet_keeps_people_out_where_they_will_be_along_its_3_s_horizon():
    # a person crossing the robot's way from the right at 0.8 m/s: at t ~ 2 s they are where
    # a straight plan would be, so the plan must bend round their *predicted* positions
    ctx = PlannerContext(TB2, 0.2, CometParams(t_h=3.0, constraint="path"))
    planner = make_planner("mpc-comet", ctx)
    assert planner.options.horizon * ctx.dt >= 3.0
    walker = Person(1, [1.6, -1.6], [0.0, 0.8])
    for k in range(3):                            # a few steps: the warm start settles
        planner.step(Observation(0.2 * k, [0.1 * k, 0.0], 0.0, 0.5, 0.0, [8.0, 0.0],
                                 (Person(1, walker.position + walker.velocity * 0.2 * k,
                                         walker.velocity),), (), None, 0.2))
    plan = planner.last_result.trajectory                  # (N + 1, 5): stage 0 = now
    N = planner.options.horizon
    t = 0.2 * np.arange(1, N + 1)
    now = walker.position + walker.velocity * 0.4
    predicted = now[None] + walker.velocity[None] * t[:, None]
    clear = np.hypot(*(plan[1:, :2] - predicted).T) - (TB2.radius + 0.3)
    assert clear.min() > -0.02                     # the plan keeps clear of the predicted path
    # ... and it is shaped by it: somewhere beyond the first second the constraint is tight
    # against the predicted position, where the person's *current* position is far away
    k = int(np.argmin(clear))
    assert t[k] >= 1.0 and clear[k] < 0.15
    assert np.hypot(*(plan[k + 1, :2] - now)) - (TB2.radius + 0.3) > 0.5
