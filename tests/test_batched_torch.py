"""The torch batched exact solver agrees with the numpy batched solver and the exact one."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from comet_opt.bench.testsets import DEVIATION_FAMILIES, deviation_cases
from comet_opt.solvers import DeviationProblem, available_solvers, solve_deviation
from comet_opt.solvers.batched import MODE_NAMES, pack_batch
from comet_opt.solvers.batched_torch import (
    compare_with_numpy,
    default_device,
    solve_batch_torch,
    solve_many_torch,
)
from comet_opt.solvers.exact import solve as exact_solve


@pytest.mark.parametrize("family", DEVIATION_FAMILIES)
def test_agrees_with_numpy_batched(family):
    problems = [c.problem for c in deviation_cases(6, seed=11, families=[family])]
    agreement = compare_with_numpy(problems, device="cpu")
    assert agreement.n == len(problems) == 12
    assert agreement.all_agree, agreement
    assert agreement.max_phi_diff <= 1e-12
    assert agreement.max_objective_diff <= 1e-12


@pytest.mark.parametrize("family", DEVIATION_FAMILIES)
def test_agrees_with_exact_solver(family):
    problems = [c.problem for c in deviation_cases(4, seed=5, families=[family])]
    for p, r in zip(problems, solve_many_torch(problems, device="cpu"), strict=True):
        e = exact_solve(p)
        assert (r.mode, r.zone) == (e.mode, e.zone)
        if e.phi is None:
            assert r.phi is None
        else:
            assert r.phi == pytest.approx(e.phi, abs=1e-9)
            np.testing.assert_allclose(r.target, p.point(e.phi), atol=1e-9)


def test_known_answer_and_modes():
    wall = [[0.5, -3], [3, -3], [3, 3], [0.5, 3]]
    avoid = DeviationProblem.build([0, 0], [0.5, 0], [8, 1], 2.0, [wall], [4.2])
    ring = [[[math.cos(a) * s, math.sin(a) * s] for a in np.linspace(0, 2 * math.pi, 16,
                                                                    endpoint=False)
             for s in (0.2, 3.0)]]
    fallback = DeviationProblem.build([0, 0], [0.5, 0], [8, 1], 2.0, ring, [1.0])
    infeasible = DeviationProblem.build([0, 0], [0.5, 0], [8, 1], 2.0, ring, [None])
    res = solve_batch_torch(pack_batch([avoid, fallback, infeasible]), "cpu")
    assert [MODE_NAMES[m] for m in res.mode] == ["avoid", "fallback", "infeasible"]
    assert math.degrees(res.phi[0]) == pytest.approx(60.0, abs=1e-9)
    assert res.zone[1] == 0 and math.isnan(res.phi[2])


def test_registered_and_device():
    assert default_device().type == ("cuda" if torch.cuda.is_available() else "cpu")
    assert "torch-batched" in available_solvers()
    p = DeviationProblem.build([0, 0], [0.5, 0], [8, 1], 2.0,
                               [[[0.5, -3], [3, -3], [3, 3], [0.5, 3]]], [4.2])
    r = solve_deviation(p, "torch-batched")
    assert r.solver == "torch-batched" and r.mode == "avoid"
    assert r.phi == pytest.approx(exact_solve(p).phi, abs=1e-12)
