"""Benchmark test sets: named, seeded iterables of problems that are saved to files.

A test set is a list of cases; each case carries one problem, the family that generated it and
a warm start. Deviation cases (SPEC §6) are written as JSON lines, one case per line, in the
SPEC §6 problem contract, so a run can be repeated exactly on another machine::

    {"kind": "deviation", "name": "random-endpoint-0003", "family": "random",
     "problem": {...SPEC §6 JSON...}, "warm_start": 0.42}

MPC cases (captured from closed-loop simulation runs, :mod:`comet_opt.bench.mpc_cases`) are
stored the same way with ``"kind": "mpc"``.

Families of deviation problems (each in both constraint modes, 1-50 zones):

``random``
    1-10 random convex zones near the reachable circle, most of them ahead of the robot.
``dense``
    20-50 zones.
``adversarial``
    Degenerate geometry: zone edges tangent to the circle, vertices exactly on it, the goal
    straight behind or at the robot, two zones that touch so the free set is a single point,
    the goal direction on a cut.
``blocked``
    A ring of zones that covers the whole circle: the fallback (eqs. 17-18) or infeasible case.
``thin``
    Slivers 1-10 mm wide crossing the circle.

The warm start of a deviation case is the exact optimum of the same scene a control period
earlier (the robot 5 cm back along its velocity), as a robot re-solving at 20 Hz would have.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from comet_opt.core.problem import DeviationProblem, Zone

__all__ = [
    "build_mpc_set",
    "DeviationCase", "DEVIATION_FAMILIES", "TestSet", "deviation_cases", "load_testset",
    "save_testset", "NAMED_SETS", "build_named_set",
]

DEVIATION_FAMILIES = ("random", "dense", "adversarial", "blocked", "thin")
CONSTRAINTS = ("endpoint", "path")


@dataclass(frozen=True)
class DeviationCase:
    """One deviation problem of a test set.

    Attributes
    ----------
    name : str
        Unique within its test set (the key of the resumable results file).
    family : str
        Generator family (``random``, ``dense``, ...).
    problem : DeviationProblem
    warm_start : float or None
        A deviation angle (rad) near the answer, for solvers that accept a warm start.
    """

    name: str
    family: str
    problem: DeviationProblem
    warm_start: float | None = None
    kind: str = field(default="deviation", init=False)

    def to_json(self) -> dict[str, Any]:
        return {"kind": self.kind, "name": self.name, "family": self.family,
                "problem": self.problem.to_json(), "warm_start": self.warm_start}

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> DeviationCase:
        from comet_opt.core.contracts import parse_deviation_problem

        ws = data.get("warm_start")
        return cls(str(data["name"]), str(data.get("family", "")),
                   parse_deviation_problem(data["problem"]),
                   None if ws is None else float(ws))

    def fresh_problem(self) -> DeviationProblem:
        """A new problem object with no cached geometry (for cold runs)."""
        from comet_opt.core.contracts import parse_deviation_problem

        return parse_deviation_problem(self.problem.to_json())


@dataclass
class TestSet:
    """A named list of cases (deviation or MPC), iterable like qpbenchmark's test sets."""

    __test__ = False  # not a pytest class

    name: str
    cases: list[Any]
    meta: dict[str, Any] = field(default_factory=dict)

    def __iter__(self) -> Iterator[Any]:
        return iter(self.cases)

    def __len__(self) -> int:
        return len(self.cases)

    @property
    def kind(self) -> str:
        kinds = {c.kind for c in self.cases}
        return kinds.pop() if len(kinds) == 1 else "mixed"


# --------------------------------------------------------------------------- file format
def save_testset(testset: TestSet, path: str | Path) -> Path:
    """Write ``testset`` as JSON lines (first line: ``{"testset": name, "meta": ...}``).

    Written to a temporary file and renamed, so a reader never sees half a set.
    """
    from comet_opt.core.files import atomic_write, json_text

    lines = [json_text({"testset": testset.name, "meta": testset.meta})]
    lines += [json_text(case.to_json()) for case in testset.cases]
    return atomic_write(path, "\n".join(lines) + "\n")


def load_testset(path: str | Path) -> TestSet:
    """Read a test set written by :func:`save_testset`; errors name the line."""
    from comet_opt.core.errors import InputError, UsageError
    from comet_opt.core.files import read_bounded

    path = Path(path)
    try:
        lines = read_bounded(path, 256 * 2**20).decode("utf-8").splitlines()
    except InputError as exc:
        raise UsageError(str(exc)) from None
    except UnicodeDecodeError as exc:
        raise UsageError(f"{path}: not UTF-8 text (invalid byte at offset {exc.start})") from None
    if not lines:
        raise UsageError(f"{path}: empty test set file")
    try:
        head = json.loads(lines[0])
        name, meta = str(head["testset"]), dict(head.get("meta", {}))
    except (json.JSONDecodeError, KeyError, TypeError, ValueError, AttributeError,
            RecursionError):
        raise UsageError(f"{path}:1: expected {{\"testset\": name, \"meta\": {{...}}}}") from None
    cases: list[Any] = []
    for i, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        try:
            data = json.loads(line)
            kind = data.get("kind", "deviation")
            if kind == "deviation":
                cases.append(DeviationCase.from_json(data))
            elif kind == "mpc":
                from .mpc_cases import MPCCase

                cases.append(MPCCase.from_json(data))
            else:
                raise UsageError(f"{path}:{i}: kind: unknown {kind!r}")
        except (json.JSONDecodeError, KeyError, TypeError, ValueError, AttributeError,
                RecursionError) as exc:
            raise UsageError(f"{path}:{i}: {' '.join(str(exc).split())[:200]}") from None
    names = [c.name for c in cases]
    if len(set(names)) != len(names):
        raise UsageError(f"{path}: case names must be unique")
    return TestSet(name, cases, meta)


def build_mpc_set(n: int, seed: int = 0, peds: int = 20, every: int = 5,
                  name: str = "mpc"):
    """The named ``mpc`` test set: ``n`` stage problems captured from simulation runs."""
    from .mpc_cases import capture_mpc_cases

    cases, dropped, meta = capture_mpc_cases(n, seed, peds, every)
    return TestSet(name, cases, {"generator": "comet_opt.bench.mpc_cases", **meta,
                                 "scenario": "corridor", "peds": peds, "seed": seed,
                                 "every": every, "dropped_without_reference": dropped})


# --------------------------------------------------------------------------- generators
def _rot(a: float) -> np.ndarray:
    return np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])


def _blob(rng: np.random.Generator, centre: np.ndarray, size: float) -> np.ndarray:
    """A random convex polygon (hull of 4-9 points) of diameter about ``size``."""
    k = int(rng.integers(4, 10))
    ang = np.sort(rng.uniform(0, 2 * math.pi, k))
    rad = size * rng.uniform(0.3, 0.6, k)
    return centre + np.stack([rad * np.cos(ang), rad * np.sin(ang)], axis=1)


def _cohesion(rng: np.random.Generator) -> float | None:
    return None if rng.random() < 0.3 else round(float(rng.uniform(0.5, 10.0)), 3)


def _robot(rng: np.random.Generator):
    c = rng.uniform(-2, 2, 2)
    heading = float(rng.uniform(-math.pi, math.pi))
    speed = float(rng.uniform(0.3, 1.2))
    t_h = float(rng.uniform(0.8, 3.0))
    v = speed * np.array([math.cos(heading), math.sin(heading)])
    return c, heading, v, t_h


def _goal(rng: np.random.Generator, c, heading, spread=1.2) -> np.ndarray:
    a = heading + float(rng.normal(0.0, spread))
    return c + float(rng.uniform(1.0, 10.0)) * np.array([math.cos(a), math.sin(a)])


def _zones_near_circle(rng, c, heading, r, n, ahead=True):
    zones = []
    for k in range(n):
        if ahead and k == 0:
            a, d = heading + float(rng.normal(0, 0.2)), r * float(rng.uniform(0.8, 1.2))
        else:
            a, d = heading + float(rng.normal(0, 1.3)), r * float(rng.uniform(0.3, 1.6))
        centre = c + d * np.array([math.cos(a), math.sin(a)])
        zones.append(Zone(_blob(rng, centre, r * float(rng.uniform(0.2, 1.0))),
                          _cohesion(rng)))
    return zones


def _cap(rng) -> float:
    return math.inf if rng.random() < 0.8 else round(float(rng.uniform(2, 10)), 3)


def _random(rng, constraint, nmin=1, nmax=10) -> DeviationProblem:
    c, heading, v, t_h = _robot(rng)
    r = float(np.hypot(*v)) * t_h
    n = int(rng.integers(nmin, nmax + 1))
    return DeviationProblem(c, v, _goal(rng, c, heading), t_h,
                            tuple(_zones_near_circle(rng, c, heading, r, n)), constraint,
                            _cap(rng))


def _blocked(rng, constraint) -> DeviationProblem:
    """A ring of overlapping zones around the circle (plus a few random ones)."""
    c, heading, v, t_h = _robot(rng)
    r = float(np.hypot(*v)) * t_h
    m = int(rng.integers(4, 12))
    zones = []
    all_individuals = rng.random() < 0.2          # then nothing is a fallback candidate
    for j in range(m):
        a0 = heading + 2 * math.pi * j / m
        a1 = heading + 2 * math.pi * (j + 1.15) / m
        inner, outer = r * float(rng.uniform(0.2, 0.7)), r * float(rng.uniform(1.3, 2.0))
        pts = [c + rr * np.array([math.cos(a), math.sin(a)])
               for a in (a0, a1) for rr in (inner, outer)]
        coh = None if all_individuals else _cohesion(rng)
        zones.append(Zone(np.asarray(pts), coh))
    zones += _zones_near_circle(rng, c, heading, r, int(rng.integers(0, 4)), ahead=False)
    order = rng.permutation(len(zones))
    return DeviationProblem(c, v, _goal(rng, c, heading, spread=2.0), t_h,
                            tuple(zones[i] for i in order), constraint, _cap(rng))


def _thin(rng, constraint) -> DeviationProblem:
    c, heading, v, t_h = _robot(rng)
    r = float(np.hypot(*v)) * t_h
    zones = []
    for k in range(int(rng.integers(1, 8))):
        a = heading + float(rng.normal(0, 0.05 if k == 0 else 0.8))   # the first one ahead
        mid = c + r * float(rng.uniform(0.9, 1.1)) * np.array([math.cos(a), math.sin(a)])
        along = a + float(rng.uniform(0.3, math.pi - 0.3))             # crossing the circle
        u = np.array([math.cos(along), math.sin(along)])
        w = np.array([-u[1], u[0]]) * float(rng.uniform(1e-3, 1e-2)) / 2
        half = r * float(rng.uniform(0.3, 1.5))
        pts = [mid - half * u - w, mid + half * u - w, mid + half * u + w, mid - half * u + w]
        zones.append(Zone(np.asarray(pts), _cohesion(rng)))
    return DeviationProblem(c, v, _goal(rng, c, heading), t_h, tuple(zones), constraint,
                            _cap(rng))


def _adversarial(rng, constraint, variant: int) -> DeviationProblem:
    """Degenerate geometry; ``variant`` cycles through the cases listed in the module doc."""
    c, heading, v, t_h = _robot(rng)
    r = float(np.hypot(*v)) * t_h
    R = _rot(heading)
    def world(pts):
        return c + np.asarray(pts, float) @ R.T
    goal = _goal(rng, c, heading)
    zones: list[Zone] = []
    kind = variant % 6
    if kind == 0:       # an edge tangent to the circle, zone outside; plus a blocker ahead
        zones.append(Zone(world([[r, -0.3 * r], [1.5 * r, -0.3 * r], [1.5 * r, 0.3 * r],
                                 [r, 0.3 * r]]), _cohesion(rng)))
        zones.append(Zone(world([[0.7 * r, -0.5 * r], [1.2 * r, -0.5 * r], [1.2 * r, 0.2 * r],
                                 [0.7 * r, 0.2 * r]]), _cohesion(rng)))
    elif kind == 1:     # a vertex exactly on the circle, at phi = 0
        zones.append(Zone(world([[r, 0.0], [1.6 * r, -0.4 * r], [1.6 * r, 0.4 * r]]),
                          _cohesion(rng)))
        zones.append(Zone(world([[0.8 * r, -0.2 * r], [1.3 * r, -0.2 * r], [1.3 * r, 0.6 * r]]),
                          _cohesion(rng)))
    elif kind == 2:     # goal straight behind the robot, zone ahead
        goal = c - float(rng.uniform(1, 8)) * v / np.hypot(*v)
        zones.append(Zone(world([[0.8 * r, -0.4 * r], [1.3 * r, -0.4 * r], [1.3 * r, 0.4 * r],
                                 [0.8 * r, 0.4 * r]]), _cohesion(rng)))
    elif kind == 3:     # goal at the robot: every admissible angle is equally good
        goal = c.copy()
        zones.append(Zone(world([[0.8 * r, -0.4 * r], [1.3 * r, -0.4 * r], [1.3 * r, 0.4 * r],
                                 [0.8 * r, 0.4 * r]]), _cohesion(rng)))
    elif kind == 4:     # two zones that touch: only the shared edge's crossing is free ahead
        zones.append(Zone(world([[0.5 * r, -1.5 * r], [1.5 * r, -1.5 * r], [1.5 * r, 0.0],
                                 [0.5 * r, 0.0]]), _cohesion(rng)))
        zones.append(Zone(world([[0.5 * r, 0.0], [1.5 * r, 0.0], [1.5 * r, 1.5 * r],
                                 [0.5 * r, 1.5 * r]]), _cohesion(rng)))
    else:               # the goal direction exactly on a cut (zone edge through the goal ray)
        a = float(rng.uniform(0.3, 1.0))
        goal = c + 6.0 * np.array([math.cos(heading + a), math.sin(heading + a)])
        ray = np.array([math.cos(a), math.sin(a)])
        zones.append(Zone(world([[0.0 + 0.5 * r, -0.5 * r], [1.5 * r, -0.5 * r],
                                 list(1.5 * r * ray), list(0.5 * r * ray)]), _cohesion(rng)))
    return DeviationProblem(c, v, goal, t_h, tuple(zones), constraint, _cap(rng))


def _generate(family: str, rng: np.random.Generator, constraint: str, i: int):
    if family == "random":
        return _random(rng, constraint, 1, 10)
    if family == "dense":
        return _random(rng, constraint, 20, 50)
    if family == "adversarial":
        return _adversarial(rng, constraint, i)
    if family == "blocked":
        return _blocked(rng, constraint)
    if family == "thin":
        return _thin(rng, constraint)
    raise ValueError(f"family: unknown {family!r}; known: {', '.join(DEVIATION_FAMILIES)}")


def _warm_start(problem: DeviationProblem) -> float | None:
    """Exact optimum of the scene one 20 Hz control period (5 cm) earlier."""
    from comet_opt.solvers.exact import solve

    u = problem.velocity / np.hypot(*problem.velocity)
    earlier = DeviationProblem(problem.position - 0.05 * u, problem.velocity, problem.goal,
                               problem.horizon, problem.zones, problem.constraint,
                               problem.fallback_max_cohesion)
    res = solve(earlier)
    return None if res.phi is None else float(res.phi)


def deviation_cases(n_per_family: int, seed: int = 0,
                    families: Sequence[str] = DEVIATION_FAMILIES,
                    constraints: Sequence[str] = CONSTRAINTS) -> Iterator[DeviationCase]:
    """Yield ``n_per_family`` cases per (family, constraint), reproducibly from ``seed``."""
    for fi, family in enumerate(families):
        for ci, constraint in enumerate(constraints):
            rng = np.random.default_rng([seed, fi, ci])
            for i in range(n_per_family):
                p = _generate(family, rng, constraint, i)
                yield DeviationCase(f"{family}-{constraint}-{i:04d}", family, p, _warm_start(p))


#: Named test sets: name -> (description, problems per family and constraint mode).
NAMED_SETS: dict[str, tuple[str, int]] = {
    "tiny": ("2 deviation problems per family and mode (20 in all), for tests", 2),
    "deviation": ("deviation problems, N per family and mode (--n, default 3)", 3),
    "verify": ("the problems of 'comet-opt verify' (comet_opt.bench.agreement.verify_suite: "
               "half random, half adversarial), 10 N in all", 3),
}


def build_named_set(name: str, n: int | None = None, seed: int = 0) -> TestSet:
    """Generate a named deviation test set (see :data:`NAMED_SETS`)."""
    if name not in NAMED_SETS:
        raise ValueError(f"testset: unknown {name!r}; known: {', '.join(NAMED_SETS)}, mpc")
    per = NAMED_SETS[name][1] if n is None else int(n)
    if per < 1:
        raise ValueError("n: must be >= 1")
    if name == "verify":        # reuse the verifier's generators (one set of generators)
        from comet_opt.bench.agreement import verify_suite

        cases = [DeviationCase(c.name, c.category, c.problem, _warm_start(c.problem))
                 for c in verify_suite(10 * per, seed)]
        return TestSet(name, cases, {"generator": "comet_opt.bench.agreement.verify_suite",
                                     "n_per_family": per, "n": 10 * per, "seed": seed})
    cases = list(deviation_cases(per, seed))
    return TestSet(name, cases, {"generator": "comet_opt.bench.testsets", "n_per_family": per,
                                 "seed": seed, "families": list(DEVIATION_FAMILIES),
                                 "constraints": list(CONSTRAINTS)})


def iter_problems(cases: Iterable[Any]) -> Iterator[DeviationProblem]:
    """The problems of deviation cases (for reuse by other verifiers)."""
    for c in cases:
        if c.kind == "deviation":
            yield c.problem
