"""Both implementations of the exact solver, for tests that must hold for each (import).

``numpy`` is the reference (:func:`comet_opt.solvers.exact.solve_reference`); ``numba`` the
compiled kernel that :func:`comet_opt.solvers.exact.solve` runs when numba is installed.
"""

from __future__ import annotations

import importlib.util

import pytest

from comet_opt.solvers import exact

HAS_NUMBA = importlib.util.find_spec("numba") is not None
NO_NUMBA = "numba not installed (extra [fast]): the compiled exact solver is untested"


def compiled_solve(problem):
    """The compiled kernel's solve (numba must be installed)."""
    if exact._kernel() is None:
        pytest.skip(NO_NUMBA)
    return exact.solve(problem)


EXACT_SOLVERS = [
    pytest.param(exact.solve_reference, id="numpy"),
    pytest.param(compiled_solve, id="numba",
                 marks=pytest.mark.skipif(not HAS_NUMBA, reason=NO_NUMBA)),
]
