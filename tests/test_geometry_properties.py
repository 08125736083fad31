"""Invariances of the exact solvers (issue 13 item 2): answers do not move under a translation
by 1e6 m, a rotation, 1-ulp perturbations of non-degenerate inputs, or numpy's SIMD path.

A problem is *non-degenerate* when its mode and zone survive random perturbations of every
coordinate by 1e-6 of the radius, a million times more than the rounding tested here; on such
problems the answer must be exactly invariant in mode and zone, and in angle to rounding.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from exact_paths import EXACT_SOLVERS
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from scenes import random_problem
from simd import answers, features_to_disable, trial_digests

from comet_opt.solvers import DeviationProblem, Zone
from comet_opt.solvers.batched import solve_many

SETTINGS = settings(max_examples=40, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
seeds = st.integers(0, 2**32 - 1)
HERE = Path(__file__).resolve().parent


def mapped(p: DeviationProblem, point, vector) -> DeviationProblem:
    """``p`` with every point through ``point`` and the velocity through ``vector``."""
    zones = tuple(Zone(point(z.vertices), z.cohesion, z.kind, z.members) for z in p.zones)
    return DeviationProblem(point(p.position), vector(p.velocity), point(p.goal), p.horizon,
                            zones, p.constraint, p.fallback_max_cohesion)


def jittered(p: DeviationProblem, rng, eps: float) -> DeviationProblem:
    def point(x):
        return np.asarray(x) + rng.uniform(-eps, eps, np.shape(x))

    return mapped(p, point, lambda v: np.asarray(v) * (1 + rng.uniform(-eps, eps, 2)))


def key(r):
    return r.mode, r.zone


def non_degenerate(p: DeviationProblem, solve, rng) -> bool:
    base = key(solve(p))
    return all(key(solve(jittered(p, rng, 1e-6 * p.radius))) == base for _ in range(2))


def same_answer(a, b, phi_tol: float) -> None:
    assert key(a) == key(b)
    if a.phi is None:
        assert b.phi is None
    else:
        d = abs((a.phi - b.phi + math.pi) % (2 * math.pi) - math.pi)
        assert d <= phi_tol, (a.phi, b.phi)


@pytest.mark.parametrize("solve", EXACT_SOLVERS)
@SETTINGS
@given(seeds, st.floats(-math.pi, math.pi))
def test_translation_by_a_million_metres(solve, seed, direction):
    rng = np.random.default_rng(seed)
    p = random_problem(rng)
    assume(non_degenerate(p, solve, rng))
    shift = 1e6 * np.array([math.cos(direction), math.sin(direction)])
    q = mapped(p, lambda x: np.asarray(x) + shift, lambda v: v)
    same_answer(solve(p), solve(q), 1e-7)


@pytest.mark.parametrize("solve", EXACT_SOLVERS)
@SETTINGS
@given(seeds, st.floats(-math.pi, math.pi))
def test_rotation(solve, seed, angle):
    rng = np.random.default_rng(seed)
    p = random_problem(rng)
    assume(non_degenerate(p, solve, rng))
    R = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    q = mapped(p, lambda x: np.asarray(x) @ R.T, lambda v: R @ np.asarray(v))
    same_answer(solve(p), solve(q), 1e-9)


@pytest.mark.parametrize("solve", EXACT_SOLVERS)
@SETTINGS
@given(seeds)
def test_one_ulp_perturbations(solve, seed):
    rng = np.random.default_rng(seed)
    p = random_problem(rng)
    assume(non_degenerate(p, solve, rng))

    def ulp(x):
        x = np.asarray(x, float)
        return np.nextafter(x, np.where(rng.random(x.shape) < 0.5, -np.inf, np.inf))

    q = mapped(p, ulp, ulp)
    same_answer(solve(p), solve(q), 1e-9)


@SETTINGS
@given(seeds)
def test_batched_translation_and_rotation(seed):
    rng = np.random.default_rng(seed)
    ps = [random_problem(rng) for _ in range(8)]
    R = np.array([[0.6, -0.8], [0.8, 0.6]])
    shifted = [mapped(p, lambda x: np.asarray(x) @ R.T + 1e6, lambda v: R @ np.asarray(v))
               for p in ps]
    from comet_opt.solvers.exact import solve_reference

    for p, a, b in zip(ps, solve_many(ps), solve_many(shifted), strict=True):
        if non_degenerate(p, solve_reference, rng):
            same_answer(a, b, 1e-7)


def test_answers_do_not_depend_on_numpy_simd_kernels():
    """The same problems solved in a process with numpy's AVX2 / AVX-512 kernels turned off
    (where this CPU has them) give the same modes and zones, angles within 1e-12."""
    env = dict(os.environ, NPY_DISABLE_CPU_FEATURES=" ".join(features_to_disable()))
    proc = subprocess.run([sys.executable, str(HERE / "simd.py"), "answers", "300", "4"],
                          cwd=HERE, env=env, capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, proc.stderr[-2000:]
    theirs = json.loads(proc.stdout)
    ours = answers(300, 4)
    assert len(theirs) == len(ours)
    for (m1, z1, f1), (m2, z2, f2) in zip(ours, theirs, strict=True):
        assert (m1, z1) == (m2, z2)
        assert (f1 is None) == (f2 is None)
        if f1 is not None:
            assert abs(f1 - f2) <= 1e-12


def test_trials_do_not_depend_on_numpy_simd_kernels():
    """A 30-person corridor trial of each planner family, in a process with numpy's AVX2 /
    AVX-512 kernels off: the same trajectory and commands to the last bit (the MPC's complex
    arithmetic used numpy's SIMD ``abs`` and ``*`` and did not, before)."""
    planners = ["dwa-comet", "ttc-comet", "mpc-comet"]
    env = dict(os.environ, NPY_DISABLE_CPU_FEATURES=" ".join(features_to_disable()))
    proc = subprocess.run([sys.executable, str(HERE / "simd.py"), "trials", ",".join(planners)],
                          cwd=HERE, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert json.loads(proc.stdout.strip().splitlines()[-1]) == trial_digests(planners)


def test_zone_hull_is_shapely_s_counter_clockwise_ring_vertex_for_vertex():
    # Zone builds its hull with shapely's functions (not its classes' methods, for speed):
    # the vertices, their order and the first one must stay those of
    # orient(MultiPoint(points).convex_hull), since the solvers' tie-breaks follow them
    from shapely.geometry import MultiPoint, Polygon
    from shapely.geometry.polygon import orient

    rng = np.random.default_rng(5)
    sets = [rng.normal(size=(int(rng.integers(1, 40)), 2)) * rng.uniform(1e-6, 5)
            + rng.uniform(-20, 20, 2) for _ in range(600)]
    sets += [np.round(rng.uniform(-2, 2, (int(rng.integers(1, 30)), 2)), 1)   # collinear,
             for _ in range(400)]                                              # repeated
    checked = 0
    for pts in sets:
        hull = MultiPoint(pts).convex_hull
        z = Zone(pts)
        if not isinstance(hull, Polygon):
            assert not z.has_interior
            continue
        v = np.asarray(orient(hull, sign=1.0).exterior.coords)[:-1]
        v = v[np.any(v != np.roll(v, -1, axis=0), axis=1)]
        if z.has_interior:
            assert np.array_equal(z.vertices, v)
            checked += 1
    assert checked > 800
