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

from comet_opt.core.errors import InputError

__all__ = ["CHOICES", "choice", "compiled", "warm_up"]

_LOADED: list = []


#: The values ``COMET_OPT_KERNELS`` takes: the compiled kernels when numba is installed
#: (unset, empty, ``compiled``) or the numpy reference (``numpy``).
CHOICES = ("compiled", "numpy")


def choice(environ=os.environ) -> str:
    """``COMET_OPT_KERNELS`` read: ``compiled`` (also when unset or empty) or ``numpy``.

    Raises
    ------
    InputError
        Naming the variable, for any other value (a typo must not silently pick one).
    """
    raw = environ.get("COMET_OPT_KERNELS", "")
    value = raw.strip().lower() or "compiled"
    if value not in CHOICES:
        raise InputError(f"COMET_OPT_KERNELS: must be one of {', '.join(CHOICES)} (or unset), "
                         f"got {raw!r}")
    return value


def compiled():
    """The compiled kernels' module, or None (numba missing, broken, or
    ``COMET_OPT_KERNELS=numpy``); loaded on first use and kept."""
    if choice() == "numpy":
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
