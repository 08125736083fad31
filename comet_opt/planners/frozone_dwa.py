"""``dwa-frozone``: DWA steered by Frozone's deviation (the paper's Table III baseline).

The deviation layer (:mod:`comet_opt.planners.steering`) turns Frozone's answer (eqs. 1-4) into a
direction and a speed cap; DWA (:mod:`comet_opt.planners.dwa`) does the rest, unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass

from .dwa import DWAConfig, DWAOptions, DWAPlanner
from .steering import DeviationOptions, SteeredPlanner

__all__ = ["FrozoneDWAOptions", "FrozoneDWA"]


@dataclass(frozen=True)
class FrozoneDWAOptions(DeviationOptions):
    """The deviation layer's options (:class:`DeviationOptions`) and DWA's (``dwa``)."""

    dwa: DWAConfig = DWAConfig()


class FrozoneDWA(SteeredPlanner):
    """DWA + Frozone (module docstring)."""

    Options = FrozoneDWAOptions
    name = "dwa-frozone"
    method = "frozone"

    def make_base(self) -> DWAPlanner:
        return DWAPlanner(self.context, DWAOptions(self.options.dwa))
