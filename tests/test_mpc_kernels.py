"""The compiled MPC step helpers (solvers/mpc_numba.py) against their numpy reference in
solvers/mpc.py: the same zone rows, reference path and commands (issue 15, step overhead)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from exact_paths import HAS_NUMBA, NO_NUMBA

import comet_opt.solvers.mpc as mpc
from comet_opt.core.problem import DeviationResult, Zone
from comet_opt.solvers.mpc import MPCController, MPCObservation, MPCSettings, reference_path

pytestmark = pytest.mark.skipif(not HAS_NUMBA, reason=NO_NUMBA)


@pytest.fixture
def numpy_only(monkeypatch):
    """Run the numpy reference path (as without numba)."""
    def use(flag: bool):
        monkeypatch.setattr(mpc, "_KERNELS", [None] if flag else [])
    return use


def random_zones(rng, n):
    zones = []
    for _ in range(n):
        c = rng.uniform([0.5, -3.0], [6.0, 3.0])
        pts = c + rng.normal(0, 0.4, (int(rng.integers(3, 9)), 2))
        zones.append(Zone(pts, float(rng.uniform(1, 6))))
    if n > 2:
        zones[1] = Zone([[2.0, 2.0]])                    # no interior: never constrained
    return zones


@pytest.mark.parametrize("seed", range(6))
def test_translating_rows_match_numpy(seed, numpy_only):
    rng = np.random.default_rng(seed)
    ctrl = MPCController("turtlebot4", MPCSettings(backend="rti-daqp", max_zones=4))
    zones = random_zones(rng, int(rng.integers(1, 12)))
    vel = rng.normal(0, 0.4, (len(zones), 2))
    N = ctrl.settings.N
    X = np.zeros((N + 1, 7))
    X[:, 0] = np.linspace(0, 3, N + 1)
    X[:, 1] = rng.normal(0, 0.5) * np.linspace(0, 1, N + 1)
    x0 = X[0].copy()
    allowed = int(rng.integers(-1, len(zones)))
    allowed = None if allowed < 0 else allowed
    numpy_only(False)
    zp_k, _, ch_k = ctrl._translating_halfspaces(zones, vel, X, allowed, x0)
    numpy_only(True)
    zp_n, _, ch_n = ctrl._translating_halfspaces(zones, vel, X, allowed, x0)
    assert ch_k == ch_n
    np.testing.assert_allclose(zp_k, zp_n, rtol=0, atol=1e-12)


@pytest.mark.parametrize("mode", ["free", "avoid", "fallback", "infeasible"])
def test_reference_path_matches_numpy(mode, numpy_only):
    rng = np.random.default_rng(1)
    s = MPCSettings(backend="rti-daqp")
    prof = MPCController("turtlebot4", s).profile
    for _ in range(20):
        state = np.array([*rng.uniform(-1, 1, 2), rng.uniform(-math.pi, math.pi),
                          rng.uniform(0, 0.4), 0.0])
        goal = rng.uniform(-6, 6, 2)
        phi = float(rng.uniform(-1, 1))
        target = state[:2] + 0.8 * np.array([math.cos(state[2] + phi),
                                             math.sin(state[2] + phi)])
        dev = DeviationResult(mode, None if mode == "infeasible" else phi,
                              None if mode == "infeasible" else target, None, 1.0)
        numpy_only(False)
        a = reference_path(state, goal, dev, s, prof)
        numpy_only(True)
        b = reference_path(state, goal, dev, s, prof)
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)


def test_closed_loop_commands_match_numpy(numpy_only):
    """Twenty steps through the same moving zones: the same commands with either path."""
    rng = np.random.default_rng(2)
    zones = random_zones(rng, 8)
    vel = rng.normal(0, 0.2, (8, 2))
    out = []
    for flag in (False, True):
        numpy_only(flag)
        ctrl = MPCController("turtlebot4", MPCSettings(backend="rti-daqp"))
        x = np.zeros(5)
        cmds = []
        for i in range(20):
            cur = [Zone(z.vertices + vel[j] * i * 0.1, z.cohesion) if z.has_interior else z
                   for j, z in enumerate(zones)]
            dev = DeviationResult("avoid", 0.2, x[:2] + [0.8, 0.16], None, 1.0)
            cmd = ctrl.step(MPCObservation(x, [6.0, 0.5], dev, cur, vel))
            cmds.append((cmd.v, cmd.omega))
            x = np.array([x[0] + 0.1 * cmd.v, x[1], x[2] + 0.1 * cmd.omega, cmd.v, cmd.omega])
        out.append(np.array(cmds))
    np.testing.assert_allclose(out[0], out[1], rtol=0, atol=1e-9)
