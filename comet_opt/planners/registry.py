"""Planner registry: built-in planners by name, and :func:`register_planner` for your own.

A factory takes a :class:`~comet_opt.planners.base.PlannerContext` and returns a fresh planner
(anything with ``step(observation) -> Command``); the simulator calls it once per trial::

    from comet_opt.planners import Command, register_planner

    class Straight:
        def step(self, obs):
            return Command(0.3, 0.0)

    register_planner("straight", lambda ctx: Straight())

Parallel sweeps fork the worker processes, so planners registered before the sweep starts are
visible to them; for ``--executor dask`` (or spawned workers) register them in an importable
module and pass it with ``comet-opt simulate --plugin my_module``.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable

from comet_opt.core.errors import UnknownName, UsageError

from .base import BasePlanner, Planner, PlannerContext, PlannerOptions

__all__ = ["PlannerFactory", "register_planner", "planner_factory", "available_planners",
           "make_planner", "planner_class", "planner_options", "BUILTIN_PLANNERS"]

PlannerFactory = Callable[[PlannerContext], Planner]

#: Built-in planners, one module each, in report order: name -> "module:class". The
#: planners of the paper's Table III, the MPC, and the same deviation layers on the TTC
#: sampler (:mod:`.ttc`). A new built-in is its module plus one line.
_BUILTIN = {
    "dwa": "comet_opt.planners.dwa:DWAPlanner",
    "dwa-frozone": "comet_opt.planners.frozone_dwa:FrozoneDWA",
    "dwa-comet": "comet_opt.planners.comet_dwa:CometDWA",
    "mpc-comet": "comet_opt.planners.mpc_comet:MPCComet",
    "ttc": "comet_opt.planners.ttc:TTCPlanner",
    "ttc-frozone": "comet_opt.planners.ttc_frozone:FrozoneTTC",
    "ttc-comet": "comet_opt.planners.ttc_comet:CometTTC",
}
BUILTIN_PLANNERS = tuple(_BUILTIN)


def planner_class(name: str) -> type[BasePlanner]:
    """The class of the built-in planner ``name`` (imported on first use)."""
    try:
        module, cls = _BUILTIN[name].split(":")
    except KeyError:
        raise KeyError(f"planner {name!r} is not built in; built in: "
                       f"{', '.join(BUILTIN_PLANNERS)}") from None
    return getattr(importlib.import_module(module), cls)


def planner_options(name: str) -> type[PlannerOptions] | None:
    """The options dataclass of planner ``name`` (None for a registered factory without one:
    such a planner gets the raw options mapping in its context)."""
    if name in _REGISTRY.factories:
        return getattr(_REGISTRY.factories[name], "Options", None)
    return planner_class(name).Options if name in _BUILTIN else None


def _builtin(name: str) -> PlannerFactory:
    return planner_class(name).from_context


class _Registry:
    """Name -> factory; user entries shadow nothing (names must be new unless replace=True)."""

    def __init__(self) -> None:
        self.factories: dict[str, PlannerFactory] = {}

    def get(self, name: str) -> PlannerFactory:
        if not isinstance(name, str):
            raise UnknownName(f"planner: expected a name, got {type(name).__name__}; "
                              f"available: {', '.join(self.names())}")
        if name in self.factories:
            return self.factories[name]
        if name in BUILTIN_PLANNERS:
            return _builtin(name)
        raise UnknownName(f"planner {name!r} is not registered; available: "
                          f"{', '.join(self.names())}")

    def names(self) -> list[str]:
        return list(BUILTIN_PLANNERS) + [n for n in self.factories if n not in BUILTIN_PLANNERS]


_REGISTRY = _Registry()


def register_planner(name: str, factory: PlannerFactory | type[BasePlanner],
                     replace: bool = False) -> None:
    """Register ``factory(context) -> Planner`` under ``name``.

    ``factory`` may also be a :class:`~comet_opt.planners.base.BasePlanner` subclass: its
    ``from_context`` builds it and its ``Options`` type the options (``planner_options``).

    Raises
    ------
    ValueError
        When ``name`` is empty, not a string, already taken (unless ``replace``), or the
        factory is not callable.
    """
    if not isinstance(name, str) or not name:
        raise ValueError("name: must be a non-empty string")
    if not callable(factory):
        raise ValueError(f"factory: must be callable, got {type(factory).__name__}")
    if not replace and (name in _REGISTRY.factories or name in BUILTIN_PLANNERS):
        raise ValueError(f"name: planner {name!r} is already registered (pass replace=True)")
    if isinstance(factory, type) and issubclass(factory, BasePlanner):
        cls = factory

        def factory(context: PlannerContext, cls=cls):
            return cls.from_context(context)

        factory.Options = cls.Options          # type: ignore[attr-defined]
    _REGISTRY.factories[name] = factory


def planner_factory(name: str) -> PlannerFactory:
    """The factory registered under ``name`` (KeyError listing the known names)."""
    return _REGISTRY.get(name)


def available_planners() -> list[str]:
    """Built-in and registered planner names."""
    return _REGISTRY.names()


def make_planner(name: str, context: PlannerContext) -> Planner:
    """A fresh planner ``name`` for one trial."""
    factory = planner_factory(name)
    if not isinstance(context, PlannerContext):
        raise UsageError(f"context: expected a PlannerContext, got {type(context).__name__}")
    return factory(context)
