"""Unicycle MPC (issue 4): closed loops on a simulated unicycle, limits, zones, smooth stops,
backend agreement and failure handling.

Per-backend tolerances on the first control ``(v, omega)`` against ipopt converged to
``tol = 1e-10`` on the same problem (same half-spaces, same warm start), stated here and in
``docs/mpc.md``:

* fatrop, sqpmethod-qrqp at the default ``tol = 1e-6``: 1e-5; ipopt at ``tol = 1e-6``: 3e-5
  (its barrier keeps the slacks of the soft constraints at ~mu / w off zero);
* sqpmethod-osqp (osqp ``eps = 1e-4``, polished, 3 SQP steps, status ``feasible``
  accepted): 5e-4 (measured 1.4e-4);
* rti-daqp / rti-osqp converged (``rti_iterations = 30``): 1e-5 / 1e-4;
* rti-daqp / rti-osqp, one real-time iteration: **expected to differ**, up to 2e-2 from a cold
  start (one Gauss-Newton step); the benchmark reports the closed-loop figure.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from comet_opt.core.problem import DeviationProblem, DeviationResult, Zone
from comet_opt.models import Unicycle, get_profile
from comet_opt.solvers.exact import solve as exact_solve
from comet_opt.solvers.mpc import (
    BACKENDS,
    MPCController,
    MPCObservation,
    MPCResult,
    MPCSettings,
    available_backends,
    enforce_limits,
    reference_path,
)

DT = 0.1
EPS = 1e-9


def box(cx, cy, hx, hy):
    return np.array([[cx - hx, cy - hy], [cx + hx, cy - hy], [cx + hx, cy + hy],
                     [cx - hx, cy + hy]])


def deviation(x, goal, zones, t_h=2.0, speed=0.46):
    """CoMet's deviation for the robot state ``x`` (exact solver, path constraint)."""
    v = speed * np.array([math.cos(x[2]), math.sin(x[2])])
    return exact_solve(DeviationProblem(x[:2], v, goal, t_h, tuple(zones), constraint="path"))


def closed_loop(ctrl, zones, vels, goal, steps, start=(0.0, 0.0, 0.0, 0.0, 0.0),
                planner=True, fixed_deviation=None, people=(), people_vels=None):
    """Run the controller on a simulated unicycle; zones move with ``vels``, people (positions)
    with ``people_vels``.

    The simulator ramps the speeds linearly to each command over ``dt`` (exact integration
    in 5 sub-steps), which is what the MPC's model assumes. ``log["clear"]`` is the smallest
    distance to a person minus the safety distance (robot + person radius + margin) per step.
    """
    sim = Unicycle(DT / 5, "exact")
    x = np.array(start, dtype=float)
    vels = np.asarray(vels, dtype=float).reshape(-1, 2)
    P0 = np.asarray(people, dtype=float).reshape(-1, 2)
    PV = np.zeros_like(P0) if people_vels is None else np.asarray(people_vels, float)
    R = ctrl.profile.radius + ctrl.settings.person_radius + ctrl.settings.person_margin
    log = {"x": [x.copy()], "cmd": [], "depth": [], "clear": []}
    for i in range(steps):
        cur = [Zone(z.vertices + vels[j] * i * DT, z.cohesion) for j, z in enumerate(zones)]
        if callable(fixed_deviation):
            dev = fixed_deviation(x)
        elif fixed_deviation is not None:
            dev = fixed_deviation
        else:
            dev = deviation(x, goal, cur) if planner else None
        cmd = ctrl.step(MPCObservation(x, goal, dev, cur, vels, people=P0 + PV * i * DT,
                                       people_velocities=PV))
        a, al = (cmd.v - x[3]) / DT, (cmd.omega - x[4]) / DT
        for _ in range(5):
            x = sim.step(x, [a, al])
        x[3], x[4] = cmd.v, cmd.omega
        t = (i + 1) * DT
        log["x"].append(x.copy())
        log["cmd"].append(cmd)
        log["depth"].append([float(np.max(z.A @ x[:2] - z.b - z.A @ (vels[j] * t)))
                             for j, z in enumerate(zones)])
        if P0.size:
            log["clear"].append(float(np.min(np.hypot(*(P0 + PV * t - x[:2]).T))) - R)
        if np.hypot(*(x[:2] - goal)) < 0.15 and abs(x[3]) < 0.02:
            break
    log["x"] = np.array(log["x"])
    log["clear"] = np.array(log["clear"])
    log["depth"] = np.array(log["depth"]).reshape(len(log["cmd"]), len(zones))
    return log


def assert_within_limits(log, profile):
    X = log["x"]
    v, w = X[:, 3], X[:, 4]
    assert np.all(np.isfinite(X))
    assert np.all(v <= profile.max_v + EPS) and np.all(v >= -profile.max_reverse - EPS)
    assert np.all(np.abs(w) <= profile.max_omega + EPS)
    assert np.all(np.abs(np.diff(v)) <= profile.max_accel * DT + EPS)
    assert np.all(np.abs(np.diff(w)) <= profile.max_alpha * DT + EPS)


@pytest.fixture(scope="module")
def static_scene():
    zones = [Zone(box(1.5, 0.2, 0.4, 0.5), 4.0), Zone(box(3.0, -0.6, 0.4, 0.5), 2.0)]
    return zones, np.zeros((2, 2)), np.array([5.0, 0.0])


def test_all_backends_available():
    assert available_backends() == list(BACKENDS)


@pytest.mark.parametrize("backend", ["rti-daqp", "fatrop"])
def test_closed_loop_static_scene_reaches_goal_safely(static_scene, backend):
    zones, vels, goal = static_scene
    prof = get_profile("turtlebot4")
    ctrl = MPCController(prof, MPCSettings(backend=backend, time_budget=1.0))
    log = closed_loop(ctrl, zones, vels, goal, 200)
    assert np.hypot(*(log["x"][-1, :2] - goal)) < 0.15, "goal not reached in 20 s"
    assert_within_limits(log, prof)
    assert log["depth"].min() >= 0.0, "entered a forbidden zone"
    assert not any(c.fallback for c in log["cmd"])


def test_closed_loop_moving_group_on_burger():
    # A group crossing the robot's path from the left, and a standing one near the goal.
    zones = [Zone(box(1.6, 1.6, 0.5, 0.4), 3.0), Zone(box(2.6, -0.7, 0.3, 0.3), 2.0)]
    vels = np.array([[0.0, -0.4], [0.0, 0.0]])
    goal = np.array([3.5, 0.0])
    prof = get_profile("turtlebot3_burger")
    ctrl = MPCController(prof, MPCSettings(backend="rti-daqp", time_budget=1.0))
    log = closed_loop(ctrl, zones, vels, goal, 260)
    assert np.hypot(*(log["x"][-1, :2] - goal)) < 0.15
    assert_within_limits(log, prof)
    assert log["depth"].min() >= 0.0


def test_fallback_zone_may_be_entered_others_not():
    # Zone 0 lies across the straight path; the CoMet answer says "fallback into zone 0".
    zones = [Zone(box(1.5, 0.0, 0.4, 0.8), 1.0), Zone(box(1.5, 1.6, 0.4, 0.6), 6.0)]
    goal = np.array([3.0, 0.0])

    def fb(x):  # CoMet's answer, re-issued every step from where the robot is
        return DeviationResult("fallback", 0.0, x[:2] + [0.92, 0.0], 0, None)

    prof = get_profile("turtlebot4")
    ctrl = MPCController(prof, MPCSettings(backend="rti-daqp", time_budget=1.0))
    log = closed_loop(ctrl, zones, np.zeros((2, 2)), goal, 120, fixed_deviation=fb)
    assert log["depth"][:, 0].min() < -0.3, "the fallback zone should be crossed"
    assert log["depth"][:, 1].min() >= 0.0
    # The same scene in avoid mode: zone 0 is forbidden and never entered.

    def av(x):
        return DeviationResult("avoid", -0.6, x[:2] + [0.76, -0.52], None, None)
    ctrl.reset()
    log = closed_loop(ctrl, zones, np.zeros((2, 2)), goal, 120, fixed_deviation=av)
    assert log["depth"].min() >= 0.0
    assert_within_limits(log, prof)


@pytest.mark.parametrize("backend", ["rti-daqp", "sqpmethod-qrqp"])
def test_infeasible_brings_robot_to_smooth_stop(backend):
    prof = get_profile("turtlebot4")
    ctrl = MPCController(prof, MPCSettings(backend=backend, time_budget=1.0))
    inf = DeviationResult("infeasible", None, None, None, None)
    log = closed_loop(ctrl, [], [], np.array([5.0, 0.0]), 30, start=(0, 0, 0, 0.4, 0.0),
                      fixed_deviation=inf)
    v = log["x"][:, 3]
    assert v[-1] < 0.01, "did not stop within 3 s"
    # Reversing is allowed (profile max_reverse), but with nothing to back away from the stop
    # is monotone up to creeping of < 0.1 mm/s around the stop point.
    assert np.all(np.diff(v) <= 1e-4), "speed must not increase while stopping"
    assert v.min() >= -1e-3
    assert_within_limits(log, prof)
    a = np.diff(v) / DT
    assert np.abs(np.diff(a)).max() / DT < 10.0, "jerky stop"
    assert all(c.mode == "infeasible" for c in log["cmd"])


# -- backend agreement -------------------------------------------------------------------------
AGREE_TOL = {"ipopt": 3e-5, "fatrop": 1e-5, "sqpmethod-qrqp": 1e-5, "sqpmethod-osqp": 5e-4,
             "rti-daqp": 1e-5, "rti-osqp": 1e-4}
RTI_ONE_STEP_TOL = 2e-2


@pytest.fixture(scope="module")
def agreement_problem():
    zones = [Zone(box(1.2, 0.1, 0.3, 0.4), 3.0), Zone(box(1.0, -1.0, 0.3, 0.3), 2.0)]
    vels = np.array([[0.0, -0.3], [0.1, 0.2]])
    state = np.array([0.0, 0.0, 0.1, 0.3, 0.2])
    goal = np.array([5.0, 0.0])
    dev = deviation(state, goal, zones)
    assert dev.mode == "avoid"
    # One standing person whose disc the unconstrained plan would cut (active constraint) and
    # one walking person far away (inactive).
    return MPCObservation(state, goal, dev, zones, vels, people=[[0.6, 0.55], [3.0, -2.0]],
                          people_velocities=[[0.0, 0.0], [0.0, 0.3]])


@pytest.fixture(scope="module")
def ipopt_reference(agreement_problem):
    out = {}
    for form, people in (("halfspace", "halfspace"), ("dual", "exact"),
                         ("halfspace", "exact")):
        # the problem has two people: two person slots keep the compile short
        ref = MPCController("turtlebot4", MPCSettings(backend="ipopt", tol=1e-10, max_iter=500,
                                                      formulation=form, time_budget=10.0,
                                                      person_constraint=people, max_people=2))
        cmd = ref.step(agreement_problem)
        assert cmd.status == "optimal" and cmd.slack == 0.0
        out[form, people] = cmd
    return out


def test_person_constraint_is_active_in_agreement_problem(agreement_problem, ipopt_reference):
    free = MPCController("turtlebot4", MPCSettings(backend="ipopt", tol=1e-10, max_people=0,
                                                   time_budget=10.0)).step(agreement_problem)
    for key, cmd in ipopt_reference.items():
        assert abs(cmd.omega - free.omega) > 1e-2, f"{key}: the person changes nothing"
        d = np.hypot(*(cmd.trajectory[1:, :2] - [0.6, 0.55]).T) - (0.1715 + 0.35)
        assert d.min() >= -1e-6
        assert d.min() <= 2e-2


@pytest.mark.parametrize("backend", BACKENDS)
def test_backends_agree_on_first_control(backend, agreement_problem, ipopt_reference):
    ref = ipopt_reference["halfspace", "halfspace"]
    rti = backend.startswith("rti")
    s = MPCSettings(backend=backend, time_budget=10.0, rti_iterations=30 if rti else 1,
                    person_constraint="halfspace", max_people=2)
    cmd = MPCController("turtlebot4", s).step(agreement_problem)
    # sqpmethod-osqp stops after 3 SQP steps at a feasible point ("feasible", docs/mpc.md)
    ok = ("optimal", "solved", "feasible") if backend == "sqpmethod-osqp" else \
        ("optimal", "solved")
    assert not cmd.fallback and cmd.status in ok
    assert cmd.constraints_met
    err = max(abs(cmd.v - ref.v), abs(cmd.omega - ref.omega))
    assert err <= AGREE_TOL[backend], f"{backend}: first control off by {err:.2e}"
    if rti:  # one real-time iteration: differs by design, bounded
        one = MPCController("turtlebot4", MPCSettings(backend=backend, time_budget=10.0,
                                                      person_constraint="halfspace",
                                                      max_people=2))
        c1 = one.step(agreement_problem)
        err1 = max(abs(c1.v - ref.v), abs(c1.omega - ref.omega))
        assert err1 <= RTI_ONE_STEP_TOL


@pytest.mark.parametrize("backend", ["fatrop", "sqpmethod-qrqp"])
def test_exact_person_constraint_agrees(backend, agreement_problem, ipopt_reference):
    # person_constraint "auto" is "exact" for the NLP backends
    ref = ipopt_reference["halfspace", "exact"]
    cmd = MPCController("turtlebot4", MPCSettings(backend=backend, time_budget=10.0,
                                                  max_people=2)).step(agreement_problem)
    assert cmd.status == "optimal"
    assert max(abs(cmd.v - ref.v), abs(cmd.omega - ref.omega)) <= 1e-5
    d = np.hypot(*(cmd.trajectory[1:, :2] - [0.6, 0.55]).T) - (0.1715 + 0.35)
    assert d.min() >= -1e-6


@pytest.mark.parametrize("backend", ["fatrop", "sqpmethod-qrqp"])
def test_dual_formulation_agrees_and_keeps_out(backend, agreement_problem, ipopt_reference):
    ref = ipopt_reference["dual", "exact"]
    ctrl = MPCController("turtlebot4", MPCSettings(backend=backend, formulation="dual",
                                                   time_budget=10.0, max_people=2))
    cmd = ctrl.step(agreement_problem)
    assert cmd.status == "optimal"
    assert max(abs(cmd.v - ref.v), abs(cmd.omega - ref.omega)) <= 1e-5
    # Every planned stage keeps the margin from every zone at its own time.
    zones, vels = agreement_problem.zones, agreement_problem.zone_velocities
    for k in range(1, ctrl.settings.N + 1):
        p = cmd.trajectory[k, :2]
        for z, v in zip(zones, vels, strict=True):
            assert np.max(z.A @ p - z.b - z.A @ (v * k * DT)) >= ctrl.settings.zone_margin - 1e-6


# -- failures and limits -----------------------------------------------------------------------
def _assert_safe_braking(cmd: MPCResult, v_now: float, omega_now: float, profile):
    assert cmd.fallback
    assert np.isfinite(cmd.v) and np.isfinite(cmd.omega)
    assert cmd.v <= v_now + EPS
    assert abs(cmd.v - max(0.0, v_now - profile.max_accel * DT)) < 1e-9
    assert abs(cmd.omega - omega_now) <= profile.max_alpha * DT + EPS
    assert abs(cmd.omega) <= profile.max_omega + EPS
    assert cmd.trajectory.shape == (21, 5) and np.all(np.isfinite(cmd.trajectory))
    assert np.all(np.diff(cmd.trajectory[:, 3]) <= EPS)


def test_iteration_limit_gives_safe_braking_along_previous_plan():
    prof = get_profile("turtlebot4")
    good = MPCController(prof, MPCSettings(backend="ipopt", time_budget=1.0))
    x = np.array([0.0, 0.0, 0.0, 0.3, 0.0])
    goal = np.array([2.0, 2.0])
    first = good.step(MPCObservation(x, goal))
    assert not first.fallback and first.omega > 0
    # A controller limited to one iteration, given the same previous plan.
    bad = MPCController(prof, MPCSettings(backend="ipopt", max_iter=1, time_budget=1.0))
    bad._X, bad._U = good._X, good._U
    x1 = np.array([*first.trajectory[1, :3], first.v, first.omega])
    cmd = bad.step(MPCObservation(x1, goal))
    assert cmd.status == "iteration_limit"
    _assert_safe_braking(cmd, x1[3], x1[4], prof)
    # It keeps turning the way the previous plan did (curvature kept).
    assert cmd.omega > 0


@pytest.mark.parametrize("backend", ["fatrop", "rti-daqp", "sqpmethod-osqp"])
def test_impossible_constraint_gives_safe_braking(backend):
    # The robot is deep inside a forbidden zone larger than anything reachable in 2 s, and the
    # constraints are hard: the problem is infeasible.
    prof = get_profile("turtlebot4")
    ctrl = MPCController(prof, MPCSettings(backend=backend, time_budget=1.0,
                                           soft_constraints=False))
    zone = Zone(box(0.0, 0.0, 3.0, 3.0), 5.0)
    dev = DeviationResult("avoid", 0.3, np.array([0.5, 0.2]), None, 1.0)
    obs = MPCObservation([0.0, 0.0, 0.0, 0.25, 0.4], [5.0, 0.0], dev, [zone])
    cmd = ctrl.step(obs)
    assert cmd.status not in ("optimal", "solved")
    _assert_safe_braking(cmd, 0.25, 0.4, prof)
    # Repeated failure keeps decelerating to rest, never NaN, never over a limit.
    x = obs.state.copy()
    for _ in range(5):
        x[3], x[4] = cmd.v, cmd.omega
        cmd = ctrl.step(MPCObservation(x, [5.0, 0.0], dev, [zone]))
        assert cmd.fallback and np.isfinite(cmd.v)
    assert cmd.v == 0.0


def test_time_budget_overrun_is_flagged():
    prof = get_profile("turtlebot4")
    ctrl = MPCController(prof, MPCSettings(backend="rti-daqp", time_budget=1e-7))
    cmd = ctrl.step(MPCObservation([0.0, 0.0, 0.0, 0.2, 0.0], [3.0, 0.0]))
    assert cmd.status == "time_budget" and cmd.fallback
    _assert_safe_braking(cmd, 0.2, 0.0, prof)


def test_enforce_limits_clips_and_reports():
    prof = get_profile("turtlebot4")
    v, w, c = enforce_limits(0.3, 0.1, 0.28, 0.05, prof, DT)
    assert (v, w, c) == (0.3, 0.1, False)
    v, w, c = enforce_limits(5.0, -9.0, 0.4, 0.0, prof, DT)
    assert c and v == prof.max_v and w == pytest.approx(-prof.max_alpha * DT)
    v, w, c = enforce_limits(float("nan"), float("inf"), 0.3, 0.5, prof, DT)
    assert c and v == pytest.approx(0.3 - prof.max_accel * DT) and \
        w == pytest.approx(0.5 - prof.max_alpha * DT)
    # measured speed already over the limit: the speed limit wins
    v, _, c = enforce_limits(0.6, 0.0, 0.7, 0.0, prof, DT)
    assert c and v == prof.max_v


def test_reference_tracks_deviated_direction_then_goal():
    s, prof = MPCSettings(), get_profile("turtlebot4")
    x = np.array([0.0, 0.0, 0.0, 0.4, 0.0])
    dev = DeviationResult("avoid", 0.5, 0.8 * np.array([math.cos(0.5), math.sin(0.5)]),
                          None, 1.0)
    REF = reference_path(x, [5.0, 0.0], dev, s, prof)
    d = REF[:2, 0] / np.hypot(*REF[:2, 0])
    np.testing.assert_allclose(d, [math.cos(0.5), math.sin(0.5)], atol=1e-12)
    np.testing.assert_allclose(REF[2:4, 0], [math.cos(0.5), math.sin(0.5)], atol=1e-12)
    assert np.all(REF[5] <= prof.max_v + EPS)
    free = reference_path(x, [5.0, 0.0], None, s, prof)
    np.testing.assert_allclose(free[1], 0.0)
    stop = reference_path(x, [5.0, 0.0], DeviationResult("infeasible", None, None, None, None),
                          s, prof)
    assert stop[5, -1] == 0.0 and np.all(stop[2:5] == 0.0)


def test_settings_and_observation_validate():
    with pytest.raises(ValueError, match="N"):
        MPCSettings(N=0)
    with pytest.raises(ValueError, match="formulation"):
        MPCSettings(formulation="soft")
    with pytest.raises(ValueError, match="backend"):
        MPCController("turtlebot4", MPCSettings(backend="cplex"))
    with pytest.raises(ValueError, match="formulation"):
        MPCController("turtlebot4", MPCSettings(backend="rti-osqp", formulation="dual"))
    with pytest.raises(ValueError, match="person_constraint"):
        MPCController("turtlebot4", MPCSettings(backend="rti-daqp", person_constraint="exact"))
    with pytest.raises(ValueError, match="person_constraint"):
        MPCSettings(person_constraint="disc")
    with pytest.raises(ValueError, match="soft_constraints"):
        MPCSettings(soft_constraints=1)
    with pytest.raises(ValueError, match="state"):
        MPCObservation([0, 0, float("nan"), 0, 0], [1, 0])
    with pytest.raises(ValueError, match="goal"):
        MPCObservation([0, 0, 0, 0, 0], [1, 0, 3])


@pytest.mark.parametrize("backend", ["rti-daqp", "fatrop"])
def test_impossible_constraint_is_relaxed_and_reported(backend):
    # Same scene with soft constraints (the default): the solver answers, leaves the zone by
    # the nearest edge as fast as it can, and says that the constraint could not be met.
    prof = get_profile("turtlebot4")
    ctrl = MPCController(prof, MPCSettings(backend=backend, time_budget=1.0))
    zone = Zone(box(0.0, 0.0, 3.0, 3.0), 5.0)
    dev = DeviationResult("avoid", 0.3, np.array([0.5, 0.2]), None, 1.0)
    cmd = ctrl.step(MPCObservation([0.0, 0.0, 0.0, 0.25, 0.4], [5.0, 0.0], dev, [zone]))
    assert not cmd.fallback and cmd.status == "relaxed" and not cmd.constraints_met
    assert cmd.extras["backend_status"] in ("optimal", "solved")
    assert cmd.zone_slack > 2.0 and cmd.person_slack <= 1e-6
    assert cmd.extras["slack_stage"] == 1
    assert np.isfinite(cmd.v) and abs(cmd.v - 0.25) <= prof.max_accel * DT + EPS


# -- people ------------------------------------------------------------------------------------
CROSSING = ([[2.0, 2.0], [3.4, -0.7], [4.2, 1.6]], [[0.0, -0.4], [0.0, 0.0], [-0.1, -0.35]])
#: Sampled clearance tolerance (m): the constraints hold at the stages, which are the sampling
#: instants; the half-space form is conservative, the soft form may give way by its slack.
CLEAR_TOL = 2e-3


@pytest.mark.parametrize("backend", ["rti-daqp", "fatrop"])
def test_people_crossing_keeps_the_safety_distance(backend):
    # No zones: three people (two walking across the path, one standing beside it) and only
    # the person constraints between the robot and them.
    prof = get_profile("turtlebot4")
    ctrl = MPCController(prof, MPCSettings(backend=backend, time_budget=1.0))
    goal = np.array([5.0, 0.0])
    log = closed_loop(ctrl, [], [], goal, 200, planner=False, people=CROSSING[0],
                      people_vels=CROSSING[1])
    assert np.hypot(*(log["x"][-1, :2] - goal)) < 0.15
    assert_within_limits(log, prof)
    assert log["clear"].min() >= -CLEAR_TOL, "came within the person safety distance"
    assert not any(c.fallback for c in log["cmd"])
    # Without the person constraints the same run goes through the people.
    bare = MPCController(prof, MPCSettings(backend=backend, time_budget=1.0, max_people=0))
    log0 = closed_loop(bare, [], [], goal, 200, planner=False, people=CROSSING[0],
                       people_vels=CROSSING[1])
    assert log0["clear"].min() < -0.1


def test_fallback_zone_is_entered_but_people_inside_are_avoided():
    # The fallback zone 0 holds a person close to the straight path; CoMet says "fallback into
    # zone 0" (re-issued every step, so the robot drives on past the goal): the robot crosses
    # the zone but goes round the person; zone 1 stays forbidden. (A person dead ahead on the
    # reference line is a local minimum of the tracking cost: the robot stops in front of them,
    # safe but frozen; docs/mpc.md.)
    person = np.array([[1.5, 0.3]])
    zones = [Zone(box(1.5, 0.0, 0.4, 1.1), 1.0), Zone(box(1.5, 1.9, 0.4, 0.5), 6.0)]
    goal = np.array([3.0, 0.0])

    def fb(x):
        return DeviationResult("fallback", 0.0, x[:2] + [0.92, 0.0], 0, None)

    prof = get_profile("turtlebot4")
    ctrl = MPCController(prof, MPCSettings(backend="rti-daqp", time_budget=1.0))
    log = closed_loop(ctrl, zones, np.zeros((2, 2)), goal, 80, fixed_deviation=fb,
                      people=person)
    assert log["x"][-1, 0] > 2.5, "did not get past the person"
    assert log["depth"][:, 0].min() < -0.3, "the fallback zone should be crossed"
    assert log["depth"][:, 1].min() >= 0.0
    assert log["clear"].min() >= -CLEAR_TOL
    assert_within_limits(log, prof)


def test_zone_walking_into_stopped_robot_backs_away():
    # CoMet says "infeasible" (stop) and a zone walks head-on into the robot at 0.3 m/s.
    # Soft constraints and the profile's reverse speed: the robot backs away at up to
    # max_reverse and reports the slack it cannot avoid (the zone is faster); no braking
    # fallback. Hard constraints without reverse (the old behaviour): braking fallback.
    prof = get_profile("turtlebot4")
    zones = [Zone(box(1.3, 0.0, 0.3, 0.5), 2.0)]
    vels = np.array([[-0.3, 0.0]])
    inf = DeviationResult("infeasible", None, None, None, None)
    ctrl = MPCController(prof, MPCSettings(backend="rti-daqp", time_budget=1.0))
    log = closed_loop(ctrl, zones, vels, np.array([5.0, 0.0]), 30, fixed_deviation=inf)
    v = log["x"][:, 3]
    assert v.min() <= -0.9 * prof.max_reverse, "did not back away"
    assert_within_limits(log, prof)
    assert not any(c.fallback for c in log["cmd"])
    relaxed = [c for c in log["cmd"] if c.status == "relaxed"]
    assert relaxed and all(c.zone_slack > ctrl.settings.slack_tolerance for c in relaxed)
    hard = MPCController(prof, MPCSettings(backend="rti-daqp", time_budget=1.0, v_min=0.0,
                                           soft_constraints=False))
    log_h = closed_loop(hard, zones, vels, np.array([5.0, 0.0]), 30, fixed_deviation=inf)
    assert log_h["x"][:, 3].min() >= 0.0
    assert any(c.fallback for c in log_h["cmd"])
    # backing away keeps more distance from the zone than standing
    assert log["depth"][-1, 0] > log_h["depth"][-1, 0] + 0.1


def test_observation_accepts_person_objects():
    from comet_opt.core.types import Person

    obs = MPCObservation([0, 0, 0, 0, 0], [1, 0], people=[Person(1, [1.0, 2.0], [0.1, 0.0]),
                                                            Person(2, [3.0, 1.0], [0.0, 0.0])])
    np.testing.assert_array_equal(obs.people, [[1.0, 2.0], [3.0, 1.0]])
    np.testing.assert_array_equal(obs.people_velocities, [[0.1, 0.0], [0.0, 0.0]])
    with pytest.raises(ValueError, match="people_radii"):
        MPCObservation([0, 0, 0, 0, 0], [1, 0], people=[[1.0, 2.0]], people_radii=[-1.0])
    with pytest.raises(ValueError, match="people_velocities"):
        MPCObservation([0, 0, 0, 0, 0], [1, 0], people=[[1.0, 2.0]],
                       people_velocities=[[0.0, 0.0], [1.0, 1.0]])


def test_nlp_residual_is_evaluated_at_the_given_point(agreement_problem):
    # The "feasible" acceptance checks the returned point itself (not a re-solve from it).
    ctrl = MPCController("turtlebot4", MPCSettings(backend="ipopt", time_budget=10.0))
    ctrl.step(agreement_problem)
    be, pb = ctrl.backend, ctrl.last_problem
    sol = be.solve(pb)
    args = be._args(pb)
    point = args[:4] + [sol.X.T, sol.U.T, (sol.S * be._w).T]
    assert float(np.max(be._residual(*point))) <= 1e-6
    X = sol.X.copy()
    X[5, 0] += 0.1                       # breaks the dynamics at stage 5 by 0.1 m
    point[4] = X.T
    assert float(np.max(be._residual(*point))) == pytest.approx(0.1, abs=1e-6)
