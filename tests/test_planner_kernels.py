"""The planners' compiled kernels return the numpy reference's bits (issue 12: sweep cost).

Each kernel of :mod:`comet_opt.planners.kernels_numba` is compared with ``np.array_equal`` (no
tolerance) against the numpy or scipy code it replaces, on random inputs, and whole trials are
compared with ``COMET_OPT_KERNELS=numpy``: a trial's rows must not depend on whether numba is
installed. numba is part of ``make test``'s extras (``[fast]``).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("numba", reason="the compiled kernels need numba (extra [fast])")

from comet_opt.evaluation.trials import EvalConfig, TrialSpec, simulate_spec  # noqa: E402
from comet_opt.planners import (
    kernels,  # noqa: E402
    ttc,  # noqa: E402
)
from comet_opt.planners import navigation as nav  # noqa: E402

TB2 = dict(max_v=0.7, max_reverse=0.2, max_omega=3.5, max_accel=0.3, max_alpha=3.5)


@pytest.fixture
def numpy_kernels(monkeypatch):
    """A context in which the numpy reference runs."""
    def run(fn, *args, **kw):
        with monkeypatch.context() as m:
            m.setenv("COMET_OPT_KERNELS", "numpy")
            assert kernels.compiled() is None
            return fn(*args, **kw)
    return run


def _equal(a, b) -> bool:
    if a is None or b is None:
        return a is None and b is None
    return all(np.array_equal(p, q) for p, q in zip(a, b, strict=True)) \
        if isinstance(a, tuple) else np.array_equal(a, b)


def test_the_compiled_kernels_load():
    assert kernels.compiled() is not None and kernels.warm_up()


def _rollouts(rng, reverse: bool = True):
    s = ttc.TTCSettings(reverse=reverse)
    psi, u = ttc.sample_targets(rng.uniform(-4, 4), rng.uniform(-4, 4), TB2["max_v"],
                                TB2["max_reverse"], s)
    K = int(rng.integers(1, 25))
    steps = np.full(K, 0.2)
    steps[0] = rng.uniform(0.05, 0.2)
    start = (rng.uniform(-9, 9), rng.uniform(-3, 3), rng.uniform(-4, 4),
             rng.uniform(-0.2, 0.7), rng.uniform(-3.5, 3.5))
    return start + (psi, u, steps, TB2["max_v"], TB2["max_reverse"], TB2["max_omega"],
                    TB2["max_accel"], TB2["max_alpha"], rng.uniform(0.1, 0.5))


def test_tracked_rollouts_are_the_numpy_ones_bit_for_bit(numpy_kernels):
    rng = np.random.default_rng(7)
    for _ in range(150):
        args = _rollouts(rng, reverse=bool(rng.integers(2)))
        got = ttc.track_targets(*args)
        ref = ttc.track_targets_numpy(*args)
        assert _equal(got, ref)
        assert _equal(numpy_kernels(ttc.track_targets, *args), ref)
        K = args[7].size                       # rollouts that brake from a step on
        stop = rng.integers(0, K + 2, args[5].size)
        ref = ttc.track_targets_numpy(*args, stop)
        assert _equal(ttc.track_targets(*args, stop), ref)
        assert _equal(numpy_kernels(ttc.track_targets, *args, stop), ref)


def test_person_gaps_are_the_numpy_ones_bit_for_bit(numpy_kernels):
    rng = np.random.default_rng(11)
    for case in range(120):
        X, Y, TH, V, _ = ttc.track_targets(*_rollouts(rng))
        K1 = X.shape[1]
        N = int(rng.integers(0, 25))
        P = np.c_[rng.uniform(-9, 9, N), rng.uniform(-3, 3, N)] + [X[0, 0], Y[0, 0]]
        Vp = rng.uniform(-1.5, 1.5, (N, 2))
        pred = ttc.predict_people_along(P, Vp, np.linspace(0, 4, K1))
        contact = 0.2 + (np.full(N, 0.3) if case % 2 else rng.uniform(0.2, 0.4, N))
        thr = contact + rng.uniform(0.0, 0.3, N)
        keep = rng.random(N) < 0.8
        motion = None if case % 3 == 0 else (V * np.cos(TH), V * np.sin(TH), np.abs(V) > 0.05)
        args = (X, Y, pred, thr, contact, keep, 0.3, motion)
        got = ttc.calc_person_gap_minima(*args)
        ref = numpy_kernels(ttc.calc_person_gap_minima, *args)
        assert all(_equal(a, b) for a, b in zip(got, ref, strict=True)), case


def test_wall_gaps_are_the_numpy_ones_bit_for_bit():
    rng = np.random.default_rng(3)
    for _ in range(60):
        X, Y, *_ = ttc.track_targets(*_rollouts(rng))
        walls = rng.uniform(-10, 10, (int(rng.integers(1, 6)), 2, 2))
        walls[0, 1] = walls[0, 0]                       # a degenerate segment too
        assert _equal(ttc.calc_wall_gaps(X, Y, walls, 0.2),
                      ttc.calc_wall_gaps_numpy(X, Y, walls, 0.2))


def test_rollout_tails_are_the_numpy_ones_bit_for_bit(numpy_kernels):
    """The costs' tails (arrival at the goal, the times to collision and to an at-fault
    contact, the clearance, the wall gaps, hard and soft walls) on random rollouts and people,
    some of them arriving, some touching at the start: ``calc_rollout_costs`` both ways."""
    rng = np.random.default_rng(13)
    for case in range(80):
        args = _rollouts(rng)
        X, Y, TH, V, _ = ttc.track_targets(*args)
        K1 = X.shape[1]
        times = np.concatenate([[0.0], np.cumsum(args[7])])
        x, y = X[0, 0], Y[0, 0]
        N = int(rng.integers(0, 20))
        P = np.c_[rng.uniform(-4, 4, N), rng.uniform(-2, 2, N)] + [x, y]
        Vp = rng.uniform(-1.3, 1.3, (N, 2)) * (rng.random((N, 1)) < 0.8)   # some standing
        walls = np.array([[[x - 20, y - 2.0], [x + 20, y - 2.0]],
                          [[x - 20, y + 2.0], [x + 20, y + 2.0]]])[: int(rng.integers(0, 3))]
        goal = np.array([x, y]) + rng.uniform(-2.5, 2.5, 2)   # often within reach: arrivals
        s = ttc.TTCSettings(walls_hard=bool(case % 3), fault_weight=float(case % 2) * 3.0)
        relaxed = rng.random(N) < 0.2 if case % 4 == 0 else None
        scene = ttc.PredictedScene.build(P, Vp, np.full(N, 0.3), 0.2, walls.reshape(-1, 2, 2),
                                         times, relaxed, bool(case % 2))
        call = (X, Y, x, y, goal, None if case % 5 else 0.3, times, scene, 0.7,
                float(times[-1]), s, None, TH, V)
        got = ttc.calc_rollout_costs(*call)
        ref = numpy_kernels(ttc.calc_rollout_costs, *call)
        assert all(_equal(a, b) for a, b in zip(got, ref, strict=True)), case
        arr = ttc.calc_arrival(X, Y, goal, 0.3)
        assert _equal(arr, numpy_kernels(ttc.calc_arrival, X, Y, goal, 0.3))
        assert K1 == X.shape[1]


def test_grid_dijkstra_is_scipys_bit_for_bit():
    """Random obstacles, with walled-off pockets (unreachable cells stay inf)."""
    rng = np.random.default_rng(5)
    for case in range(30):
        H, W = int(rng.integers(2, 90)), int(rng.integers(2, 60))
        blocked = rng.random((H, W)) < rng.uniform(0.0, 0.45)
        pocket = case % 5 == 0 and H > 8 and W > 8
        if pocket:            # a 5 x 5 block with a free centre: no 16-connected move gets in
            blocked[1:6, 1:6] = True
            blocked[3, 3] = False
        src = (int(rng.integers(6, H)), int(rng.integers(W))) if pocket else \
            (int(rng.integers(H)), int(rng.integers(W)))
        blocked[src] = False
        res = float(rng.choice([0.05, 0.1, 0.25]))
        got = nav.grid_distances(blocked, src, res)
        ref = nav.grid_distances_scipy(blocked, src, res)
        assert np.array_equal(got, ref), case
        if pocket:
            assert math.isinf(got[3, 3])


def _trajectory_arrays(tr):
    return [tr.t, tr.position, tr.heading, tr.v, tr.w, tr.command, tr.phi, tr.admissible,
            np.array(tr.mode)]


@pytest.mark.parametrize("planner", ["ttc-comet", "dwa-comet"])
def test_a_trial_is_the_same_with_and_without_the_kernels(planner, numpy_kernels):
    """A whole 30-person corridor trial: every sample of the robot's trajectory, its commands
    and modes are the same bits whether the compiled kernels or numpy run."""
    spec = TrialSpec("corridor", 30, planner, 2)
    got = simulate_spec(spec, EvalConfig())
    ref = numpy_kernels(simulate_spec, spec, EvalConfig())
    assert len(got.t) > 50
    for a, b in zip(_trajectory_arrays(got), _trajectory_arrays(ref), strict=True):
        assert np.array_equal(a, b)


def test_navigation_lookup_is_the_numpy_one_bit_for_bit(numpy_kernels):
    """Inside the grid, on its border and outside it (the straight line)."""
    rng = np.random.default_rng(9)
    for case in range(20):
        C = rng.uniform([0, -2], [12, 2], (int(rng.integers(1, 6)), 2))
        walls = np.array([[[-5, -2.5], [25, -2.5]], [[-5, 2.5], [25, 2.5]]])
        nf = nav.navigation_function(np.array([13.0, 0.0]), np.array([0.0, 0.0]), C,
                                     np.full(C.shape[0], 0.8), walls, 0.3)
        x_lo, x_hi, y_lo, y_hi = nf.bounds()
        X = rng.uniform(x_lo - 2, x_hi + 2, (40, 7))
        Y = rng.uniform(y_lo - 2, y_hi + 2, (40, 7))
        X[0, :3], Y[0, :3] = [x_lo, x_hi, x_hi], [y_lo, y_hi, y_lo]
        assert np.array_equal(nf(X, Y), numpy_kernels(nf, X, Y)), case


def test_the_kernel_choice_is_checked(monkeypatch):
    assert kernels.choice({}) == "compiled"
    assert kernels.choice({"COMET_OPT_KERNELS": " NumPy "}) == "numpy"
    with pytest.raises(ValueError, match="COMET_OPT_KERNELS: must be one of compiled, numpy"):
        kernels.choice({"COMET_OPT_KERNELS": "nmupy"})


def test_a_mistyped_kernel_choice_stops_the_command_line(tmp_path):
    """Exit 2, one line naming the variable, nothing written."""
    import os
    import subprocess
    import sys

    env = dict(os.environ, COMET_OPT_KERNELS="nmupy")
    out = tmp_path / "sim"
    proc = subprocess.run([sys.executable, "-m", "comet_opt.cli", "simulate", "--preset",
                           "smoke", "--out", str(out)], capture_output=True, text=True,
                          env=env, timeout=120)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "COMET_OPT_KERNELS: must be one of" in lines[0], lines
    assert proc.stdout == "" and not out.exists()


def test_without_numba_the_numpy_code_runs(monkeypatch):
    """numba missing (find_spec None): no kernels, the planners still plan."""
    import importlib.util

    from comet_opt.core.planning import Observation
    from comet_opt.core.types import Person, RobotState
    from comet_opt.models.profiles import get_profile
    from comet_opt.planners import PlannerContext, make_planner

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "numba" else real(name, *a))
    monkeypatch.setattr(kernels, "_LOADED", [])
    assert kernels.compiled() is None and not kernels.warm_up()
    obs = Observation.of(0.0, RobotState([0.0, 0.0], 0.0, [0.3, 0.0], [8.0, 0.0]), 0.0,
                         (Person(1, [2.0, 0.1], [-1.0, 0.0]),), None,
                         np.zeros((0, 2, 2)), 0.2)
    cmd = make_planner("ttc-comet", PlannerContext(get_profile("turtlebot2"), 0.2)).step(obs)
    assert math.isfinite(cmd.v) and math.isfinite(cmd.omega)
