"""numpy's SIMD kernels: which to turn off for the second test pass, and answers to compare.

``python tests/simd.py`` prints the dispatchable AVX2 / AVX-512 features this CPU has (space
separated, for ``NPY_DISABLE_CPU_FEATURES``; NOTES.md "Floats and CPUs"); only features that
exist are printed, since numpy may refuse to start otherwise. ``answers`` solves a fixed set of
problems with every exact path, for comparison across processes.
"""

from __future__ import annotations

import json
import sys


def features_to_disable() -> list[str]:
    """Dispatch targets of the AVX2 and AVX-512 families that this CPU has."""
    try:
        from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__
    except ImportError:                                   # numpy < 2
        try:
            from numpy.core._multiarray_umath import __cpu_dispatch__, __cpu_features__
        except ImportError:
            return []
    wanted = ("AVX2", "AVX512", "X86_V3", "X86_V4", "FMA3")
    return [f for f in __cpu_dispatch__
            if __cpu_features__.get(f) and any(f.startswith(w) for w in wanted)]


def answers(n: int = 300, seed: int = 0) -> list[list]:
    """``[mode, zone, phi]`` per problem and path (numpy reference, compiled, batched)."""
    import importlib.util

    import numpy as np
    from scenes import random_problem

    from comet_opt.solvers import batched, exact

    rng = np.random.default_rng(seed)
    probs = [random_problem(rng) for _ in range(n)]
    paths = [exact.solve_reference]
    if importlib.util.find_spec("numba") is not None:
        paths.append(exact.solve)
    out = []
    for solve in paths:
        out += [[r.mode, r.zone, r.phi] for r in map(solve, probs)]
    out += [[r.mode, r.zone, r.phi] for r in batched.solve_many(probs)]
    return out


def trial_digests(planners: list[str], peds: int = 30, seed: int = 1) -> dict[str, str]:
    """SHA-256 of each planner's corridor trial (positions, headings, speeds, commands)."""
    import hashlib

    import numpy as np

    from comet_opt.evaluation.trials import EvalConfig, TrialSpec, simulate_spec

    out = {}
    for name in planners:
        tr = simulate_spec(TrialSpec("corridor", peds, name, seed), EvalConfig())
        h = hashlib.sha256()
        for a in (tr.position, tr.heading, tr.v, tr.w, tr.command):
            h.update(np.ascontiguousarray(a, dtype=float).tobytes())
        out[name] = h.hexdigest()
    return out


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "answers":
        print(json.dumps(answers(int(sys.argv[2]), int(sys.argv[3]))))
    elif len(sys.argv) > 1 and sys.argv[1] == "trials":
        print(json.dumps(trial_digests(sys.argv[2].split(","))))
    else:
        print(" ".join(features_to_disable()))
