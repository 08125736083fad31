"""The compiled exact solver (solvers/exact_numba.py): its tolerance is the problem's, its
cache works where site-packages is read-only, comet-opt --help does not load it."""

from __future__ import annotations

import math
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from exact_paths import HAS_NUMBA, NO_NUMBA
from scenes import random_problem

from comet_opt.solvers import exact

pytestmark = pytest.mark.skipif(not HAS_NUMBA, reason=NO_NUMBA)


def test_kernel_tolerance_is_the_problems():
    from comet_opt.solvers.exact_numba import tolerance_of

    rng = np.random.default_rng(9)
    for _ in range(200):
        p = random_problem(rng)
        assert tolerance_of(exact.record(p)) == pytest.approx(p.tolerance, rel=1e-12)


def test_cache_falls_back_when_site_packages_and_home_are_read_only(monkeypatch, tmp_path):
    from comet_opt.solvers import exact_numba

    ro = tmp_path / "site-packages" / "solvers"
    monkeypatch.setattr(exact_numba, "_writable", lambda path: False)
    env = {"XDG_CACHE_HOME": str(tmp_path / "ro-home")}
    chosen = exact_numba.choose_cache_dir(ro, env)
    assert chosen is not None and Path(chosen).is_dir() and "comet-opt-numba" in chosen
    assert exact_numba.choose_cache_dir(ro, {"NUMBA_CACHE_DIR": "/x"}) == "/x"
    monkeypatch.setattr(exact_numba, "_writable", lambda path: True)
    assert exact_numba.choose_cache_dir(ro, env) is None        # numba's own choice works


@pytest.mark.slow
def test_kernel_compiles_once_into_an_empty_cache_then_loads(tmp_path):
    """A process with an empty NUMBA_CACHE_DIR compiles and caches; the next one loads."""
    code = ("import time; t = time.perf_counter(); from comet_opt.solvers import exact; "
            "exact.warm_up(); print(time.perf_counter() - t)")
    env = {"NUMBA_CACHE_DIR": str(tmp_path), "PATH": "/usr/bin:/bin"}
    first = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                           text=True, timeout=900)
    assert first.returncode == 0, first.stderr[-2000:]
    assert any(tmp_path.rglob("*.nbi"))                    # the index files were written
    second = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                            text=True, timeout=900)
    assert second.returncode == 0, second.stderr[-2000:]
    assert float(second.stdout) < float(first.stdout)


def test_help_does_not_load_the_kernel():
    code = "import sys; from comet_opt import cli; cli.build_parser(); " \
           "print('numba' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert out.stdout.strip() == "False", out.stderr[-2000:]
    proc = subprocess.run([sys.executable, "-m", "comet_opt.cli", "--help"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and "prop1" in proc.stdout


def _same(a, b):
    if (a.mode, a.zone) != (b.mode, b.zone):
        return False
    return a.phi is None and b.phi is None or abs(a.phi - b.phi) <= 1e-12


def _regular(centre, radius, sides, phase):
    a = phase + 2 * np.pi * np.arange(sides) / sides
    return np.stack([centre[0] + radius * np.cos(a), centre[1] + radius * np.sin(a)], axis=1)


@pytest.mark.parametrize("constraint", ["endpoint", "path"])
def test_pruned_kernel_matches_the_reference_where_the_pruning_decides(constraint):
    """The kernel skips zones whose bounding circle misses the target or the path, and zones
    inside the disk or beyond the circle when it looks for crossings, and visits only the
    fallback candidates a zone can take: zones placed just at those margins (tangent to the
    circle from either side within 1e-15 to 1e-6 r, grazing the path, far from the origin,
    many zones with cohesions so that the fallback stage runs) give the reference's answers."""
    from comet_opt.core.problem import DeviationProblem, Zone

    rng = np.random.default_rng(21)
    bad = []
    for trial in range(1500):
        off = rng.choice([0.0, 1e3, 5e6]) * rng.uniform(-1, 1, 2)
        r = float(rng.uniform(0.5, 3.0))
        zones = []
        for _ in range(int(rng.integers(1, 30))):
            rho = float(rng.uniform(0.05, 1.0))
            kind = rng.integers(0, 3)
            ang = rng.uniform(-np.pi, np.pi)
            u = np.array([np.cos(ang), np.sin(ang)])
            eps = float(rng.choice([0.0, 1e-15, 1e-12, 1e-9, 1e-6])) * rng.choice([-1, 1]) * r
            if kind == 0:       # a polygon whose circumscribed circle touches the circle
                d = r + rho + eps if rng.random() < 0.5 else r - rho + eps
            elif kind == 1:     # a vertex exactly on the circle
                d = r + eps
            else:
                d = float(rng.uniform(0.0, 2.5 * r))
            sides = int(rng.integers(3, 9))
            centre = d * u if kind != 1 else (d + rho) * u
            pts = _regular(centre, rho, sides, float(rng.uniform(0, 2 * np.pi)))
            if kind == 1:
                pts[0] = d * u
            zones.append(Zone(pts + off, None if rng.random() < 0.2
                              else float(rng.integers(0, 5))))
        g = rng.uniform(-8, 8, 2) + off
        p = DeviationProblem(off, [r / 2.0, 0.0], g, 2.0, tuple(zones), constraint,
                             float(rng.choice([np.inf, 2.0])))
        a, b = exact.solve_reference(p), exact.solve(p)
        if not _same(a, b):
            bad.append((trial, a.mode, b.mode, a.phi, b.phi))
    assert not bad, bad[:5]


def _bits(x: float) -> bytes:
    return struct.pack("<d", x)


def test_mod2pi_is_the_float_modulo_bit_for_bit():
    """The kernel's ``_mod2pi`` skips ``fmod`` where the remainder is exact (issue 15): it must
    be Python's and numba's ``a % (2 pi)`` to the last bit (sign of zero, ends of each branch,
    non-finite values, far outside the fast range)."""
    from numba import njit

    from comet_opt.solvers.exact_numba import _TWO_PI, _mod2pi

    @njit
    def modulo(a):
        return a % _TWO_PI

    rng = np.random.default_rng(3)
    ends = [0.0, -0.0, _TWO_PI, -_TWO_PI, 2 * _TWO_PI, -2 * _TWO_PI, math.pi, -math.pi,
            5e-324, -5e-324, 1e-300, -1e-300, 1e300, -1e300, math.inf, -math.inf, math.nan]
    vals = ends + [math.nextafter(e, d) for e in ends[:8] for d in (-math.inf, math.inf)]
    vals += list(rng.uniform(-3 * _TWO_PI, 3 * _TWO_PI, 20000))
    vals += list(rng.uniform(-1e-12, 1e-12, 1000)) + list(rng.normal(0, 1e6, 1000))
    for a in vals:
        want = modulo(a)
        got = _mod2pi(a)
        assert _bits(got) == _bits(want) or (math.isnan(got) and math.isnan(want)), a
        if math.isfinite(a):
            assert _bits(got) == _bits(a % _TWO_PI), a


def test_scratch_kernel_is_the_allocating_kernel():
    """``solve_scratch`` (the scalar path's kernel, caller's scratch) gives ``solve_record``'s
    answer bit for bit, with a buffer large enough and with one too small (then it allocates
    its own); the scratch left over from another problem changes nothing."""
    from comet_opt.solvers.exact_numba import scratch_size, solve_record, solve_scratch

    rng = np.random.default_rng(12)
    big = np.full(scratch_size(40, 400), np.nan)
    for _ in range(300):
        p = random_problem(rng)
        rec = exact.record(p)
        a = solve_record(rec, np.empty(3 * int(rec[10])))
        for buf in (big, np.empty(1)):
            b = solve_scratch(rec, buf)
            assert _bits(a[1]) == _bits(b[1]) and a[0] == b[0] and a[2] == b[2], (a, b)
            assert [_bits(x) for x in a[3:]] == [_bits(x) for x in b[3:]]


def test_lazy_certificate_has_the_kernels_cuts():
    """:func:`exact.solve` keeps no cut buffer: the certificate runs the kernel again on first
    access, which gives the cuts the answer was decided with (and the reference's, within
    1e-12)."""
    from comet_opt.solvers.exact_numba import solve_record

    rng = np.random.default_rng(13)
    for _ in range(200):
        p = random_problem(rng)
        res = exact.solve(p)
        cert = res.certificate
        assert cert.raw_cuts is None
        rec = exact.record(p)
        cuts = np.empty(3 * int(rec[10]))
        n = solve_record(rec, cuts)[3]
        if res.mode == "free":
            assert cert.n_cuts is None                     # the reference's cuts, computed
        else:
            assert cert.n_cuts == n
            assert np.array_equal(cert.cuts, exact.merge_cuts(cuts[:n], p.angle_tolerance))
        ref = exact.solve_reference(p).certificate.cuts
        assert cert.cuts.shape == ref.shape and np.allclose(cert.cuts, ref, rtol=0, atol=1e-12)
        assert cert.free_intervals() == exact.solve_reference(p).certificate.free_intervals() \
            or np.allclose(np.ravel(cert.free_intervals()),
                           np.ravel(exact.solve_reference(p).certificate.free_intervals()),
                           rtol=0, atol=1e-12)


def test_result_fields_read_on_demand_are_the_eager_results():
    """:func:`exact.solve` builds ``target``, ``certificate`` and ``extras`` on first read:
    each read gives what the eager reference result holds (a fresh float64 target of its own,
    ``None`` fields when infeasible), a field set before its first read keeps the set value,
    and ``dataclasses.replace``, ``==``, ``repr`` and pickling see every field."""
    import dataclasses
    import pickle

    from comet_opt.core.problem import DeviationResult

    rng = np.random.default_rng(14)
    modes = set()
    for _ in range(300):
        p = random_problem(rng)
        res, ref = exact.solve(p), exact.solve_reference(p)
        modes.add(res.mode)
        assert isinstance(res, DeviationResult) and res.solver == "exact"
        assert (res.mode, res.zone, res.status) == (ref.mode, ref.zone, ref.status)
        if ref.phi is None:
            assert res.phi is res.target is res.objective is None
        else:
            assert res.phi == pytest.approx(ref.phi, abs=1e-12)
            assert res.objective == pytest.approx(ref.objective, abs=1e-9)
            assert res.target.dtype == np.float64 and res.target.shape == (2,)
            assert np.allclose(res.target, ref.target, rtol=0, atol=1e-9)
            again = exact.solve(p).target
            again[0] += 1.0                                  # each result owns its target
            assert not np.array_equal(again, res.target)
        assert res.extras == {} and res.extras is res.extras
        assert isinstance(res.certificate, exact.Certificate)
        assert res.certificate is res.certificate and res.certificate.problem is p
        copy = pickle.loads(pickle.dumps(res))
        assert repr(copy) == repr(res)
        moved = dataclasses.replace(res, phi=1.0)
        assert moved.phi == 1.0 and moved.mode == res.mode and moved.certificate is res.certificate
    assert {"free", "avoid", "fallback", "infeasible"} <= modes
    rng = np.random.default_rng(15)
    p = next(q for q in iter(lambda: random_problem(rng), None) if exact.solve(q).mode == "avoid")
    res, ref = exact.solve(p), exact.solve(p)
    res.target = None
    res.extras = {"note": 1}
    assert res.target is None and res.extras == {"note": 1}
    ref.phi, ref.mode = None, "free"                 # the lazy fields are the kernel's
    assert np.array_equal(ref.target, exact.solve(p).target)
    assert ref.certificate.n_cuts == exact.solve(p).certificate.n_cuts is not None


def test_fallback_order_is_a_stable_sort():
    """The fallback candidates are ordered in place (insertion sort up to 32, argsort beyond):
    ascending cohesion, ties lower row first, as ``np.argsort(kind="mergesort")``."""
    from comet_opt.solvers.exact_numba import _sort_candidates

    rng = np.random.default_rng(14)
    for nc in (0, 1, 2, 5, 31, 32, 33, 80):
        for _ in range(20):
            key = rng.integers(0, 4, nc).astype(float) + rng.choice([0.0, 0.5], nc)
            cand = np.sort(rng.choice(200, nc, replace=False)).astype(np.int64)
            want = cand[np.argsort(key, kind="mergesort")]
            k, c = np.concatenate([key, [9.0]]), np.concatenate([cand, [-7]])
            _sort_candidates(c, k, nc)
            assert np.array_equal(c[:nc], want) and c[nc] == -7 and k[nc] == 9.0
            assert np.array_equal(k[:nc], np.sort(key))


@pytest.mark.skipif(not HAS_NUMBA, reason="numba (extra [fast]) is not installed")
def test_a_record_that_overruns_its_buffer_is_refused_not_read():
    """The kernel reads a record through unchecked views: a record whose zone or edge counts
    overrun it, or a cuts buffer too short, is a ValueError naming it (not a stray read)."""
    from comet_opt.solvers.exact_numba import solve_record, solve_scratch

    rng = np.random.default_rng(3)
    rec = exact.record(random_problem(rng))
    while int(rec[10]) == 0:
        rec = exact.record(random_problem(rng))
    E = int(rec[10])
    short = rec[:-1].copy()
    for bad in (short, np.r_[rec[:10], -1.0, rec[11:]]):
        with pytest.raises(ValueError, match="record"):
            solve_record(bad, np.empty(3 * E + 3))
        with pytest.raises(ValueError, match="record"):
            solve_scratch(bad, np.empty(1))
    with pytest.raises(ValueError, match="cuts"):
        solve_record(rec, np.empty(3 * E - 1))
    assert solve_record(rec, np.empty(3 * E))[0] in (0, 1, 2, 3)
