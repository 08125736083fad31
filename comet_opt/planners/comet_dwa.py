"""``dwa-comet``: DWA steered by CoMet's deviation (the paper's Table III method).

The deviation layer (:mod:`comet_opt.planners.steering`) turns CoMet's answer into a direction,
a relaxed group and a speed cap; DWA (:mod:`comet_opt.planners.dwa`) does the rest, unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass

from .dwa import DWAConfig, DWAOptions, DWAPlanner
from .steering import DeviationOptions, SteeredPlanner

__all__ = ["CometDWAOptions", "CometDWA"]


@dataclass(frozen=True)
class CometDWAOptions(DeviationOptions):
    """The deviation layer's options (:class:`DeviationOptions`) and DWA's (``dwa``)."""

    dwa: DWAConfig = DWAConfig()


class CometDWA(SteeredPlanner):
    """DWA + CoMet (module docstring)."""

    Options = CometDWAOptions
    name = "dwa-comet"
    method = "comet"

    def make_base(self) -> DWAPlanner:
        return DWAPlanner(self.context, DWAOptions(self.options.dwa))
