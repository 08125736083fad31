"""Old module paths of 0.1.0, kept importable for one release (CHANGELOG, 0.2.0).

``import comet_opt.planner`` and the like still work: a meta path finder maps each moved
module to its new home (the same module object, so ``isinstance`` checks and monkeypatching
agree) and warns once with a :class:`DeprecationWarning`. Nothing inside the project imports
an old path (the import contract would not see these as edges: the map holds names only).
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys
import warnings

__all__ = ["MOVED", "install"]

#: old module -> new module
MOVED = {
    "comet_opt.types": "comet_opt.core.types",
    "comet_opt.params": "comet_opt.core.params",
    "comet_opt.io": "comet_opt.core.contracts",
    "comet_opt.solvers.problem": "comet_opt.core.problem",
    "comet_opt.groups": "comet_opt.method.groups",
    "comet_opt.cohesion": "comet_opt.method.cohesion",
    "comet_opt.freezing_zone": "comet_opt.method.freezing_zone",
    "comet_opt.group_tracking": "comet_opt.method.group_tracking",
    "comet_opt.planner": "comet_opt.method.scene",
    "comet_opt.scenes": "comet_opt.method.examples",
    "comet_opt.group_eval": "comet_opt.evaluation.groups",
    "comet_opt.verification": "comet_opt.bench.agreement",
    "comet_opt.bench.profiles": "comet_opt.bench.tolerances",
    "comet_opt.solvers.qp_osqp_": "comet_opt.solvers.qp_osqp_direct",
}


class _Alias(importlib.abc.Loader):
    def __init__(self, new: str) -> None:
        self.new = new

    def create_module(self, spec):
        warnings.warn(f"{spec.name} moved to {self.new} in comet-opt 0.2; the old path is "
                      "removed in the next release", DeprecationWarning, stacklevel=2)
        module = importlib.import_module(self.new)
        self._spec = module.__spec__
        return module

    def exec_module(self, module) -> None:
        module.__spec__ = self._spec      # the import system set the alias spec; restore it


class _MovedFinder(importlib.abc.MetaPathFinder):
    def find_spec(self, fullname, path=None, target=None):
        new = MOVED.get(fullname)
        if new is None:
            return None
        return importlib.machinery.ModuleSpec(fullname, _Alias(new))


def install() -> None:
    """Add the finder to ``sys.meta_path`` once."""
    if not any(isinstance(f, _MovedFinder) for f in sys.meta_path):
        sys.meta_path.append(_MovedFinder())
