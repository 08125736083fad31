"""Property-based checks of the exact solver, its verifier and the batched solver."""

from __future__ import annotations

import doctest
import math

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scenes import random_problem

import comet_opt.solvers.batched as batched
from comet_opt.solvers import DeviationProblem, DeviationResult, Zone
from comet_opt.solvers.batched import (
    MODE_NAMES,
    FlatBatch,
    pack_batch,
    pack_buckets,
    pack_flat,
    solve_batch,
)
from comet_opt.solvers.exact import record, solve, solve_reference, verify

SETTINGS = settings(max_examples=60, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])
seeds = st.integers(0, 2**32 - 1)


def brute_force_best(p: DeviationProblem, n: int = 7200):
    """Best admissible objective over a fine grid, with shapely geometry only."""
    phi = np.linspace(-math.pi, math.pi, n, endpoint=False)
    pts = p.point(phi)
    blocked = np.zeros(n, bool)
    for z in p.zones:
        if not z.has_interior:
            continue
        core = z.shape.buffer(-1e-7)
        if p.constraint == "endpoint":
            blocked |= shapely.contains_xy(core, pts[:, 0], pts[:, 1])
        else:
            segs = shapely.linestrings(np.stack([np.broadcast_to(p.position, pts.shape), pts], 1))
            blocked |= shapely.intersects(core, segs)
    if not (~blocked).any():
        return None
    return float(p.objective(phi[~blocked]).min())


@SETTINGS
@given(seeds)
def test_answer_is_admissible_and_no_probe_is_better(seed):
    p = random_problem(np.random.default_rng(seed))
    r = solve(p)
    v = verify(p, r)
    assert v.ok, v.messages
    if r.mode == "avoid":
        best = brute_force_best(p)
        assert best is not None and r.objective <= best + 1e-6


@SETTINGS
@given(seeds, st.floats(0.01, 0.8), st.sampled_from([-1.0, 1.0]))
def test_verify_rejects_perturbed_answers(seed, delta, sign):
    p = random_problem(np.random.default_rng(seed))
    r = solve(p)
    if r.mode not in ("avoid", "fallback"):
        return
    phi = r.phi + sign * delta
    bad = DeviationResult(r.mode, phi, p.point(phi), r.zone, float(p.objective(phi)))
    worse = bad.objective > r.objective + 1e-5
    if worse:
        assert not verify(p, bad).ok


@SETTINGS
@given(seeds)
def test_comet_deviation_never_exceeds_frozone_phi1(seed):
    """Proposition 1 with its premise: the Frozone zone is the hull of all zones and the robot
    heads for its goal (deviations are measured from the start-goal line, as in the proof)."""
    rng = np.random.default_rng(seed)
    p = random_problem(rng, n_zones=int(rng.integers(1, 6)), toward_goal=True)
    hull = Zone(np.concatenate([z.vertices for z in p.zones]))
    froz = DeviationProblem(p.position, p.velocity, p.goal, p.horizon, (hull,), p.constraint)
    rc, rf = solve(p), solve(froz)
    if rc.mode == "avoid" and rf.mode == "avoid":
        assert abs(rc.phi) <= abs(rf.phi) + 1e-9
    if rf.mode in ("avoid", "free"):            # Frozone admissible -> CoMet admissible
        assert rc.mode in ("avoid", "free")


@SETTINGS
@given(seeds)
def test_result_does_not_depend_on_zone_order(seed):
    rng = np.random.default_rng(seed)
    p = random_problem(rng)
    perm = rng.permutation(len(p.zones))
    q = DeviationProblem(p.position, p.velocity, p.goal, p.horizon,
                         tuple(p.zones[i] for i in perm), p.constraint, p.fallback_max_cohesion)
    a, b = solve(p), solve(q)
    assert a.mode == b.mode
    if a.phi is not None:
        assert a.objective == b.objective or abs(a.objective - b.objective) <= 1e-9
    if a.mode == "fallback":
        # same cohesion order; ties could change the chosen index only if cohesions tie
        assert p.zones[a.zone].cohesion == q.zones[b.zone].cohesion


def test_batched_solver_matches_exact():
    rng = np.random.default_rng(7)
    probs = [random_problem(rng) for _ in range(800)]        # both modes in one batch
    for threads in (1, 2):
        out = solve_batch(pack_batch(probs), threads=threads)
        for i, p in enumerate(probs):
            r = solve_reference(p)
            assert MODE_NAMES[out.mode[i]] == r.mode
            if r.phi is None:
                assert np.isnan(out.phi[i]) and out.zone[i] == -1
            else:
                assert abs(out.phi[i] - r.phi) <= 1e-12
                assert abs(out.objective[i] - r.objective) <= 1e-12
                assert out.zone[i] == (-1 if r.zone is None else r.zone)


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled-pack", "numpy-scatter"])
def test_flat_batch_from_arrays_is_the_packed_batch(monkeypatch, compiled):
    """Problems given as arrays pack to the very records of the same problems as objects,
    with the compiled one-pass packing and with the numpy scatter (no numba)."""
    if compiled and not batched._has_kernel():
        pytest.skip("numba not installed (extra [fast])")
    monkeypatch.setattr(batched, "_has_kernel", lambda: compiled)
    rng = np.random.default_rng(3)
    probs = [random_problem(rng) for _ in range(60)]
    probs = [p for p in probs if all(z.has_interior for z in p.zones)]
    zones = [z for p in probs for z in p.zones]
    flat = FlatBatch.from_arrays(
        [p.position for p in probs], [p.velocity for p in probs], [p.goal for p in probs],
        [p.horizon for p in probs], [len(p.zones) for p in probs], [len(z.A) for z in zones],
        np.concatenate([z.A for z in zones]), np.concatenate([z.vertices for z in zones]),
        np.concatenate([np.roll(z.vertices, -1, axis=0) for z in zones]),
        [np.nan if z.cohesion is None else z.cohesion for z in zones],
        [p.constraint == "path" for p in probs], [p.fallback_max_cohesion for p in probs])
    recs = [record(p) for p in probs]
    np.testing.assert_array_equal(flat.offsets, np.cumsum([0] + [r.size for r in recs]))
    np.testing.assert_array_equal(flat.buf, np.concatenate(recs))


def _fresh(p: DeviationProblem) -> DeviationProblem:
    """The same problem as a new object (no record cached on it)."""
    return DeviationProblem(p.position, p.velocity, p.goal, p.horizon, p.zones, p.constraint,
                            p.fallback_max_cohesion)


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled-pack", "numpy-scatter"])
def test_packing_problem_objects_gives_their_records_bit_for_bit(monkeypatch, compiled):
    """pack_flat gathers new problems without building a record each: the batch is their
    records concatenated, bit for bit, with zones without interior in between (the zone
    index counts them), problems without zones, and some records already cached."""
    if compiled and not batched._has_kernel():
        pytest.skip("numba not installed (extra [fast])")
    monkeypatch.setattr(batched, "_has_kernel", lambda: compiled)
    rng = np.random.default_rng(8)
    probs = [random_problem(rng) for _ in range(80)]
    for _ in range(10):
        zs = [Zone([[1.0, 0.0]]), Zone([[1.0, 0.0], [2.0, 1.0]]),
              Zone(rng.normal(size=(5, 2)) + [2.0, 0.0], float(rng.uniform(0, 5))),
              Zone(rng.normal(size=(6, 2)) + [1.0, 1.0])]
        order = rng.permutation(len(zs))
        probs.append(DeviationProblem([0.0, 0.0], [1.0, 0.0], [5.0, 0.0], 2.0,
                                      tuple(zs[i] for i in order), "path", 2.5))
    probs.append(DeviationProblem([0.0, 0.0], [1.0, 0.0], [5.0, 0.0], 2.0, ()))
    ref = np.concatenate([record(_fresh(p)) for p in probs])
    new = [_fresh(p) for p in probs]
    flat = pack_flat(new)
    assert all("_record" not in p.__dict__ for p in new)        # none built on the way
    np.testing.assert_array_equal(flat.buf, ref)
    some = [_fresh(p) for p in probs]
    for p in some[::3]:
        record(p)
    mixed = pack_flat(some)
    np.testing.assert_array_equal(mixed.buf, ref)
    np.testing.assert_array_equal(mixed.offsets, flat.offsets)
    assert pack_flat([]).size == 0


def test_flat_batch_from_arrays_names_a_wrong_sized_field():
    ones = np.ones((3, 2))
    args = dict(position=[[0.0, 0.0]], velocity=[[1.0, 0.0]], goal=[[5.0, 0.0]], horizon=2.0,
                zone_counts=[1], edge_counts=[3], normals=ones, starts=ones, ends=ones)
    with pytest.raises(ValueError, match="starts"):
        FlatBatch.from_arrays(**{**args, "starts": np.ones((4, 2))})
    with pytest.raises(ValueError, match="cohesion"):
        FlatBatch.from_arrays(**args, cohesion=[1.0, 2.0])
    with pytest.raises(ValueError, match="zone_index"):
        FlatBatch.from_arrays(**args, zone_index=[0, 1])


def test_buckets_pad_each_size_class_to_its_own_largest():
    rng = np.random.default_rng(4)
    probs = [random_problem(rng, n_zones=n) for n in (1, 1, 2, 7, 7, 0, 3)]
    buckets = pack_buckets(probs)
    seen = np.sort(np.concatenate([idx for idx, _ in buckets]))
    np.testing.assert_array_equal(seen, np.arange(len(probs)))
    for idx, batch in buckets:
        zones = [sum(z.has_interior for z in probs[i].zones) for i in idx]
        assert batch.valid.shape[1] == max(1, max(zones))
        out = solve_batch(batch)
        for j, i in enumerate(idx):
            assert MODE_NAMES[out.mode[j]] == solve_reference(probs[i]).mode


def test_batched_doctest():
    assert doctest.testmod(batched).failed == 0
