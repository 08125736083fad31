"""The compiled exact solver (solvers/exact_numba.py): its tolerance is the problem's, its
cache works where site-packages is read-only, comet-opt --help does not load it."""

from __future__ import annotations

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
