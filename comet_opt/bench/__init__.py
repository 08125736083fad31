"""The solver benchmark behind ``comet-opt bench`` (see ``docs/bench.md``).

* :mod:`~comet_opt.bench.testsets`: deviation test sets (families, JSON lines files);
* :mod:`~comet_opt.bench.mpc_cases`: MPC stage problems captured from closed-loop runs;
* :mod:`~comet_opt.bench.tolerances`: ``default``, ``high_accuracy``, ``low_accuracy``;
* :mod:`~comet_opt.bench.metrics`: success, residual, gap, SGM, performance profiles;
* :mod:`~comet_opt.bench.runner`: chunks, executors, the resumable results file;
* :mod:`~comet_opt.bench.report`: the Markdown report and plots;
* :mod:`~comet_opt.bench.throughput`: exact vs numpy vs torch batched throughput.
"""

from comet_opt.bench.tolerances import PROFILES, Profile

from .runner import RESULT_FIELDS, ResultsFile, run_benchmark
from .testsets import DeviationCase, TestSet, build_named_set, load_testset, save_testset

__all__ = ["PROFILES", "Profile", "RESULT_FIELDS", "ResultsFile", "run_benchmark",
           "DeviationCase", "TestSet", "build_named_set", "load_testset", "save_testset"]
