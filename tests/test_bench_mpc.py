"""MPC cases: captured from a closed-loop run, saved exactly, judged against converged ipopt."""

from __future__ import annotations

import numpy as np
import pytest

from comet_opt.bench.mpc_cases import mpc_backend_names
from comet_opt.bench.runner import ResultsFile, run_benchmark
from comet_opt.bench.testsets import build_mpc_set, load_testset, save_testset


@pytest.fixture(scope="module")
def mpc_set():
    if "rti-daqp" not in mpc_backend_names():
        pytest.skip("the rti-daqp MPC backend is not available (daqp not installed)")
    return build_mpc_set(2, seed=0, every=10)


def test_captured_cases_roundtrip(tmp_path, mpc_set):
    assert len(mpc_set) == 2 and mpc_set.kind == "mpc"
    back = load_testset(save_testset(mpc_set, tmp_path / "mpc.jsonl"))
    assert back.meta == mpc_set.meta
    for a, b in zip(mpc_set, back, strict=True):
        assert a.name == b.name
        np.testing.assert_array_equal(a.ZP, b.ZP)
        np.testing.assert_array_equal(a.X_guess, b.X_guess)
        assert a.x0.shape == (7,) and a.REF.shape[1] == mpc_set.meta["mpc_settings"]["N"]


def test_mpc_rows_judge_first_control(tmp_path, mpc_set):
    rf = ResultsFile(tmp_path / "r.csv")
    n = run_benchmark([mpc_set], [], ["default"], rf, repeats=1, mpc_backends=["rti-daqp"],
                      show_progress=False)
    assert n == 4
    for r in rf.rows():
        assert r["solver"] == "mpc:rti-daqp" and r["kind"] == "mpc"
        err = float(r["control_error"])
        # success exactly when the backend succeeded and the first command is within 1e-3
        assert (r["success"] == "1") == (r["status"] == "solved" and err <= 1e-3)
        assert float(r["residual"]) >= 0.0
