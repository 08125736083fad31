"""Throughput of the exact deviation solver: one at a time, numpy batched, torch batched.

Problems per second for batch sizes ``B``, measured side by side in one run on the same
problems (the ``random`` family, 1-10 zones, repeated to fill the batch): the scalar
:func:`comet_opt.solvers.exact.solve` in a loop, :func:`comet_opt.solvers.batched.solve_batch`
and :func:`comet_opt.solvers.batched_torch.solve_batch_torch` on the default device (GPU when
present). Packing (:func:`~comet_opt.solvers.batched.pack_batch`, Python) is timed separately
because it is shared by both batched solvers. The torch answers are compared with numpy's on
every batch.
"""

from __future__ import annotations

import platform
import time
from collections.abc import Sequence
from typing import Any

__all__ = ["batched_throughput"]


def _best(repeats: int, fn, *args) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn(*args)
        best = min(best, time.perf_counter() - t0)
    return best


def batched_throughput(sizes: Sequence[int] = (64, 1024), seed: int = 0, repeats: int = 3,
                       constraint: str = "endpoint") -> list[dict[str, Any]]:
    """Rows ``{B, device, exact_per_s, numpy_per_s, torch_per_s, pack_per_s, agree}`` (and
    ``torch_1thread_per_s`` on a multi-threaded CPU: torch's intra-op threads wait for cores
    that other processes hold on a shared machine)."""
    import numpy as np

    from comet_opt.solvers.batched import pack_batch, solve_batch
    from comet_opt.solvers.exact import solve

    from .testsets import deviation_cases

    try:
        import torch

        from comet_opt.solvers.batched_torch import default_device, solve_batch_torch
    except ImportError:
        torch = None
    base = [c.problem for c in deviation_cases(64, seed, families=["random"],
                                               constraints=[constraint])]
    rows = []
    for B in sizes:
        probs = [base[i % len(base)] for i in range(B)]
        t_pack = _best(repeats, pack_batch, probs)
        batch = pack_batch(probs)
        n_scalar = min(B, 256)
        t_exact = _best(repeats, lambda ps: [solve(p) for p in ps], probs[:n_scalar]) \
            / n_scalar * B
        t_np = _best(repeats, solve_batch, batch)
        row: dict[str, Any] = {"B": B, "constraint": constraint,
                               "exact_per_s": B / t_exact, "pack_per_s": B / t_pack,
                               "numpy_per_s": B / t_np}
        if torch is not None:
            dev = default_device()
            threads = torch.get_num_threads()
            solve_batch_torch(batch, dev)                       # warm up (kernels, allocator)
            t_t = _best(repeats, solve_batch_torch, batch, dev)
            if dev.type == "cpu" and threads > 1:               # intra-op threads vs a busy host
                torch.set_num_threads(1)
                try:
                    solve_batch_torch(batch, dev)
                    row["torch_1thread_per_s"] = B / _best(repeats, solve_batch_torch,
                                                           batch, dev)
                finally:
                    torch.set_num_threads(threads)
            a, b = solve_batch(batch), solve_batch_torch(batch, dev)
            same = bool(np.all(a.mode == b.mode) and np.all(a.zone == b.zone) and np.allclose(
                np.nan_to_num(a.phi, nan=9.0), np.nan_to_num(b.phi, nan=9.0), atol=1e-12,
                rtol=0))
            name = torch.cuda.get_device_name(0) if dev.type == "cuda" else \
                (platform.processor() or "cpu")
            row.update(device=f"{dev.type} ({name}, {threads} threads)",
                       torch_per_s=B / t_t, agree=same)
        rows.append(row)
    return rows
