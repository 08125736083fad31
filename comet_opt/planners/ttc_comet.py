"""``ttc-comet``: the time-to-collision sampler steered by CoMet's deviation.

The deviation layer (:mod:`comet_opt.planners.steering`) turns CoMet's answer into a direction,
a relaxed group and a speed cap, exactly as for ``dwa-comet``; the sampler
(:mod:`comet_opt.planners.ttc`) does the rest, unchanged. This is how CoMet's effect is
measured on a base planner that does not collide (``docs/evaluation.md``).
"""

from __future__ import annotations

from dataclasses import dataclass

from .steering import DeviationOptions, SteeredPlanner
from .ttc import INFEASIBLE_SPEED, TTCOptions, TTCPlanner, TTCSettings

__all__ = ["CometTTCOptions", "CometTTC"]


@dataclass(frozen=True)
class CometTTCOptions(DeviationOptions):
    """The deviation layer's options (:class:`DeviationOptions`, with the sampler's
    ``infeasible_speed``, :data:`~comet_opt.planners.ttc.INFEASIBLE_SPEED`) and the sampler's
    (``ttc``)."""

    infeasible_speed: float = INFEASIBLE_SPEED
    ttc: TTCSettings = TTCSettings()


class CometTTC(SteeredPlanner):
    """TTC sampler + CoMet (module docstring)."""

    Options = CometTTCOptions
    name = "ttc-comet"
    method = "comet"

    def make_base(self) -> TTCPlanner:
        return TTCPlanner(self.context, TTCOptions(self.options.ttc))
