"""``ttc-frozone``: the time-to-collision sampler steered by Frozone's deviation.

The deviation layer (:mod:`comet_opt.planners.steering`) turns Frozone's answer (eqs. 1-4) into
a direction and a speed cap, exactly as for ``dwa-frozone``; the sampler
(:mod:`comet_opt.planners.ttc`) does the rest, unchanged. It is the baseline CoMet is
compared with on the same base planner (``docs/evaluation.md``).
"""

from __future__ import annotations

from dataclasses import dataclass

from .steering import DeviationOptions, SteeredPlanner
from .ttc import INFEASIBLE_SPEED, TTCOptions, TTCPlanner, TTCSettings

__all__ = ["FrozoneTTCOptions", "FrozoneTTC"]


@dataclass(frozen=True)
class FrozoneTTCOptions(DeviationOptions):
    """The deviation layer's options (:class:`DeviationOptions`, with the sampler's
    ``infeasible_speed``, :data:`~comet_opt.planners.ttc.INFEASIBLE_SPEED`) and the sampler's
    (``ttc``)."""

    infeasible_speed: float = INFEASIBLE_SPEED
    ttc: TTCSettings = TTCSettings()


class FrozoneTTC(SteeredPlanner):
    """TTC sampler + Frozone (module docstring)."""

    Options = FrozoneTTCOptions
    name = "ttc-frozone"
    method = "frozone"

    def make_base(self) -> TTCPlanner:
        return TTCPlanner(self.context, TTCOptions(self.options.ttc))
