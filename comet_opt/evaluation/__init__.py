"""Evaluation: SPEC §7 metrics, trials and sweeps, CSV and the Markdown report.

``comet-opt simulate`` (:mod:`comet_opt.commands.simulate`) drives it; the pieces are usable on
their own: :func:`~.metrics.trial_metrics` on a trajectory, :func:`~.trials.run_sweep` over
:class:`~.trials.TrialSpec` lists, :func:`~.report.write_report` on the rows.
"""

from .metrics import METRIC_COLUMNS, trial_metrics
from .trials import CSV_COLUMNS, SIM_PARAMS, EvalConfig, TrialSpec, run_sweep, sweep_specs

__all__ = ["METRIC_COLUMNS", "trial_metrics", "CSV_COLUMNS", "SIM_PARAMS", "EvalConfig",
           "TrialSpec", "run_sweep", "sweep_specs"]
