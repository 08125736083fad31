"""Trials and sweeps: every (scenario, crowd size, planner, seed) once, in parallel if asked.

A sweep is a list of :class:`TrialSpec`; :func:`run_trial_spec` builds the scenario from the
spec's seed (the same crowd for every planner, as in the paper: "on the same scenarios"), runs
the planner and returns one row of metrics. :func:`run_sweep` maps it over the specs serially,
on a ``multiprocessing`` pool (``jobs``), or on a Dask cluster (``executor="dask"``: a
``dask.distributed.LocalCluster`` unless a scheduler address is given), and returns the rows
sorted by (scenario, peds, planner, seed), so the CSV does not depend on the executor or on
the order in which trials finish.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

from comet_opt.core.params import CometParams

from .metrics import METRIC_COLUMNS, trial_metrics

__all__ = ["EvalConfig", "TrialSpec", "sweep_specs", "run_trial_spec", "run_sweep",
           "CSV_COLUMNS", "SIM_PARAMS", "import_plugin", "recording_name"]

#: CometParams used by the simulations **[choice, SPEC §4 allows other values with results]**:
#: ``t_h = 3 s`` (with the TurtleBot 2's 0.7 m/s the circle ``p(phi)`` is 2.1 m; at 1 s it is
#: 0.7 m and zones block it only just before contact) and the ``path`` constraint (with a 2 m
#: circle the paper's ``endpoint`` rule jumps over a one-person-deep group).
SIM_PARAMS = {"t_h": 3.0, "constraint": "path"}

CSV_COLUMNS = ("scenario", "peds", "planner", "seed") + METRIC_COLUMNS


@dataclass(frozen=True)
class EvalConfig:
    """Settings shared by every trial of a sweep (picklable, sent to the workers).

    Attributes
    ----------
    robot : str
        Robot profile name (:func:`comet_opt.models.profiles.get_profile`).
    dt : float
        Control period (s).
    params : dict
        Overrides of :class:`CometParams` (default :data:`SIM_PARAMS`).
    options : dict
        Planner options per planner name: ``{name: {key: value}}``, parsed by each planner's
        options dataclass (:func:`comet_opt.planners.planner_options`; an unknown key is an
        error).
    data_dir : str or None
        Shared data directory (replay scenario).
    sequence : str
        Replay sequence.
    plugins : tuple of str
        Modules or ``.py`` files (absolute paths) imported in each worker before running
        (they register planners; :func:`import_plugin`).
    record_dir : str or None
        When set, each trial is also written as an MCAP recording into this directory, by the
        worker that runs it (:mod:`comet_opt.evaluation.recording`; ``simulate --mcap-all``).
    """

    robot: str = "turtlebot2"
    dt: float = 0.2
    params: dict = field(default_factory=lambda: dict(SIM_PARAMS))
    options: dict = field(default_factory=dict)
    data_dir: str | None = None
    sequence: str = "eth"
    plugins: tuple[str, ...] = ()
    record_dir: str | None = None

    def comet_params(self) -> CometParams:
        return CometParams.from_mapping(self.params)


@dataclass(frozen=True, order=True)
class TrialSpec:
    """One trial: scenario name, crowd size, planner and seed."""

    scenario: str
    peds: int
    planner: str
    seed: int


def sweep_specs(scenario: str, sizes: Sequence[int], planners: Sequence[str], trials: int,
                seed: int = 0) -> list[TrialSpec]:
    """All specs of a sweep: ``trials`` seeds ``seed .. seed + trials - 1`` per cell."""
    return [TrialSpec(scenario, int(n), p, seed + k)
            for n in sizes for p in planners for k in range(trials)]


def _limits(config: EvalConfig):
    from comet_opt.models.profiles import get_profile

    return get_profile(config.robot)


def import_plugin(plugin: str):
    """Import a plug-in given as a module name (``my_pkg.planners``) or a file path
    (``./my_planner.py``: no ``PYTHONPATH`` needed). A file is imported once per process
    under a name derived from its absolute path, so worker processes (``--jobs``, Dask) that
    import the same path register its planners exactly once."""
    import hashlib
    import importlib
    import importlib.util
    import sys
    from pathlib import Path

    path = Path(plugin)
    if plugin.endswith(".py") or path.is_file():
        path = path.resolve()
        name = f"comet_opt_plugin_{path.stem}_{hashlib.sha1(str(path).encode()).hexdigest()[:8]}"
        if name in sys.modules:
            return sys.modules[name]
        if not path.is_file():
            raise ImportError(f"no such file: {path}")
        spec = importlib.util.spec_from_file_location(name, path)
        if spec is None or spec.loader is None:
            raise ImportError(f"cannot import {path}")
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        try:
            spec.loader.exec_module(module)
        except BaseException:
            sys.modules.pop(name, None)
            raise
        return module
    return importlib.import_module(plugin)


def _import_plugins(plugins: Iterable[str]) -> None:
    for plugin in plugins:
        import_plugin(plugin)


def build_scenario(spec: TrialSpec, config: EvalConfig):
    """The scenario of ``spec`` (same for every planner)."""
    from comet_opt.simulation.scenario import make_scenario

    return make_scenario(spec.scenario, spec.peds, spec.seed, config.comet_params(),
                         config.data_dir, config.sequence)


def recording_name(spec: TrialSpec) -> str:
    """The file name of a trial's MCAP recording."""
    return f"{spec.scenario}_{spec.peds}_{spec.planner}_{spec.seed}.mcap"


def simulate_spec(spec: TrialSpec, config: EvalConfig, record=None):
    """Run one trial and return its :class:`~comet_opt.simulation.Trajectory` (``record``: the
    simulator's per-step hook, e.g. a :class:`~comet_opt.evaluation.recording.StepRecorder`)."""
    from comet_opt.planners import PlannerContext, make_planner
    from comet_opt.simulation.simulator import SimConfig, run_trial

    _import_plugins(config.plugins)
    limits = _limits(config)
    ctx = PlannerContext(limits, config.dt, config.comet_params(), seed=spec.seed,
                         options=dict(config.options.get(spec.planner, {})))
    planner = make_planner(spec.planner, ctx)
    return run_trial(build_scenario(spec, config), planner, limits, SimConfig(dt=config.dt),
                     spec.planner, record=record)


def run_trial_spec(spec: TrialSpec, config: EvalConfig) -> dict[str, Any]:
    """One CSV row: the spec's fields and every metric (SPEC §7) of the trial.

    The row holds no timing, so the same spec always gives the same row.
    """
    recorder = None
    if config.record_dir is not None:
        from .recording import StepRecorder

        recorder = StepRecorder()
    tr = simulate_spec(spec, config, record=recorder)
    if recorder is not None:
        recorder.write(tr, os.path.join(config.record_dir, recording_name(spec)))
    row: dict[str, Any] = asdict(spec)
    row.update(trial_metrics(tr, config.comet_params().static_speed))
    row["crowd_people"] = int(tr.people_ids.size)      # replay: distinct people in the window
    return row


def _run_pair(args: tuple[TrialSpec, EvalConfig]
              ) -> tuple[TrialSpec, dict[str, Any], float, float]:
    spec, config = args
    t0, c0 = time.perf_counter(), time.process_time()
    row = run_trial_spec(spec, config)
    return spec, row, time.perf_counter() - t0, time.process_time() - c0


def run_sweep(specs: Sequence[TrialSpec], config: EvalConfig, jobs: int = 1,
              executor: str = "local", scheduler: str | None = None,
              progress: Callable[[int, int], None] | None = None,
              dask_processes: bool = True
              ) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """Run every spec and return ``(rows, timing)``.

    Parameters
    ----------
    specs : sequence of TrialSpec
        The trials.
    config : EvalConfig
        Settings shared by every trial.
    jobs : int
        Worker processes (``local``) or Dask workers (``dask``); 1 runs serially in-process.
    executor : {"local", "dask"}
        Where the trials run.
    scheduler : str, optional
        Address of a running Dask scheduler; without it a ``LocalCluster`` with ``jobs``
        single-threaded worker processes is started and closed.
    progress : callable, optional
        Called as ``progress(done, total)`` after each trial.
    dask_processes : bool
        LocalCluster workers as processes (True) or threads in this process (False).

    Returns
    -------
    rows : list of dict
        Sorted by (scenario, peds, planner, seed).
    timing : dict
        ``wall_s`` (whole sweep), ``trial_s`` (sum of per-trial wall times), ``trial_cpu_s``
        (sum of per-trial CPU times of the worker processes: what the sweep costs on idle
        cores, whatever else runs on the machine), ``trials``, ``jobs``, ``executor``.
    """
    if executor not in ("local", "dask"):
        raise ValueError(f"executor: must be 'local' or 'dask', got {executor!r}")
    if jobs < 1:
        raise ValueError("jobs: must be >= 1")
    t0 = time.perf_counter()
    work = [(s, config) for s in specs]
    results: list[tuple[TrialSpec, dict[str, Any], float, float]] = []
    total = len(work)

    def done(r) -> None:
        results.append(r)
        if progress is not None:
            progress(len(results), total)

    if executor == "dask":
        from dask.distributed import Client, LocalCluster, as_completed

        cluster = None
        if scheduler is None:
            cluster = LocalCluster(n_workers=jobs, threads_per_worker=1,
                                   processes=dask_processes, dashboard_address=None)
            client = Client(cluster)
        else:
            client = Client(scheduler)
        try:
            futures = client.map(_run_pair, work, pure=False)
            for fut in as_completed(futures):
                done(fut.result())
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    elif jobs == 1:
        for w in work:
            done(_run_pair(w))
    else:
        import multiprocessing as mp

        ctx = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")
        chunk = max(1, min(8, total // (4 * jobs) or 1))
        with ctx.Pool(jobs) as pool:
            for r in pool.imap_unordered(_run_pair, work, chunksize=chunk):
                done(r)
    results.sort(key=lambda r: r[0])
    rows = [r[1] for r in results]
    timing = {"wall_s": time.perf_counter() - t0, "trial_s": float(sum(r[2] for r in results)),
              "trial_cpu_s": float(sum(r[3] for r in results)),
              "trials": total, "jobs": jobs, "executor": executor,
              "cpus": os.cpu_count() or 1}
    return rows, timing


def mean_or_nan(values: Iterable[float]) -> float:
    v = [x for x in values if x is not None and math.isfinite(x)]
    return sum(v) / len(v) if v else math.nan
