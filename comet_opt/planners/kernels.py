"""Which implementation of the planners' hot loops runs: compiled (numba) or numpy.

The numpy functions (``track_targets_numpy``, ``calc_person_gap_minima``'s loop,
``calc_wall_gaps_numpy`` and the scipy Dijkstra of the navigation function) are the reference;
:mod:`comet_opt.planners.kernels_numba` holds their compiled twins, which return the same bits
(``tests/test_planner_kernels.py``). The compiled ones run when numba is installed (extra
``[fast]``) unless ``COMET_OPT_KERNELS=numpy`` is set, which the benchmarks use to measure both
side by side.
"""

from __future__ import annotations

import importlib.util
import os
import warnings

__all__ = ["compiled", "warm_up"]

_LOADED: list = []


def compiled():
    """The compiled kernels' module, or None (numba missing, broken, or
    ``COMET_OPT_KERNELS=numpy``); loaded on first use and kept."""
    if os.environ.get("COMET_OPT_KERNELS", "").strip().lower() == "numpy":
        return None
    if not _LOADED:
        mod = None
        if importlib.util.find_spec("numba") is not None:
            try:
                from . import kernels_numba

                kernels_numba.warm_up()
                mod = kernels_numba
            except Exception as exc:       # a broken numba install: numpy runs
                warnings.warn(f"compiled planner kernels unavailable, using numpy: {exc}",
                              RuntimeWarning, stacklevel=2)
        _LOADED.append(mod)
    return _LOADED[0]


def warm_up() -> bool:
    """Load (or compile once) the kernels now; True when the compiled ones will run."""
    return compiled() is not None
