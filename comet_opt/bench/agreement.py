"""Cross-checking the deviation programs against the exact solver, and Proposition 1.

Three parts, reusable by the benchmarks:

* **test sets** (in the style of qpbenchmark): :class:`ProblemSet` is an iterable of named
  :class:`ProblemCase` objects that round-trips through JSON (``save`` / ``load``). Generators:
  :func:`random_cases` (zones near the circle, a fixed or random zone count) and
  :func:`adversarial_cases` (categories ``sparse``, ``dense``, ``blocked`` (the circle fully
  covered: fallback or infeasible), ``thin`` (slivers), ``behind`` (goal behind the robot),
  ``tangent`` (edges tangent to the circle and vertices on it); both constraint modes);
* **comparison**: :func:`compare` grades one program's result against the exact one
  (SPEC §6): the paper's programs must match mode, zone and objective and pass
  :func:`comet_opt.solvers.exact.verify`; the half-space QP variant (``extras["variant"]``)
  is graded as a relaxation (see :func:`compare`). A result is **refuted** when it claims a
  proof (status ``optimal``, or ``infeasible`` = proven) that the exact solver contradicts;
* **Proposition 1** on random scenes against the Frozone baseline (:func:`random_scenes`,
  :func:`check_scenes`), with counterexamples kept as scene JSON (SPEC §6 contract).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import shapely

from comet_opt.core import files
from comet_opt.core.contracts import parse_deviation_problem
from comet_opt.core.errors import InputError
from comet_opt.core.params import CometParams
from comet_opt.core.types import Person, RobotState
from comet_opt.solvers import DeviationProblem, DeviationResult, Zone, solve_deviation
from comet_opt.solvers.exact import verify
from comet_opt.solvers.programs import FAILURE_STATUSES

__all__ = ["ProblemCase", "ProblemSet", "random_cases", "adversarial_cases", "verify_suite",
           "CATEGORIES", "Agreement", "compare", "SolverSummary", "CrossCheck", "cross_check",
           "SceneCase", "random_scenes", "Prop1Summary", "check_scenes", "write_json"]

CATEGORIES = ("sparse", "dense", "blocked", "thin", "behind", "tangent")


def write_json(path: str | Path, data: Any) -> None:
    """Write strict JSON atomically, mode 0644 (:func:`comet_opt.core.files.write_json`)."""
    files.write_json(path, data, indent=1)


# -- test sets ----------------------------------------------------------------------------
@dataclass(frozen=True)
class ProblemCase:
    """A named deviation problem of a test set."""

    name: str
    category: str
    problem: DeviationProblem

    def to_json(self) -> dict[str, Any]:
        return {"name": self.name, "category": self.category, "problem": self.problem.to_json()}

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> ProblemCase:
        return cls(str(data["name"]), str(data["category"]),
                   parse_deviation_problem(data["problem"]))


@dataclass(frozen=True)
class ProblemSet:
    """An iterable, JSON-serialisable test set of deviation problems."""

    name: str
    cases: tuple[ProblemCase, ...]

    def __iter__(self) -> Iterator[ProblemCase]:
        return iter(self.cases)

    def __len__(self) -> int:
        return len(self.cases)

    def __add__(self, other: ProblemSet) -> ProblemSet:
        return ProblemSet(f"{self.name}+{other.name}", self.cases + other.cases)

    def to_json(self) -> dict[str, Any]:
        return {"name": self.name, "cases": [c.to_json() for c in self.cases]}

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> ProblemSet:
        return cls(str(data["name"]), tuple(ProblemCase.from_json(c) for c in data["cases"]))

    def save(self, path: str | Path) -> None:
        write_json(path, self.to_json())

    @classmethod
    def load(cls, path: str | Path) -> ProblemSet:
        from comet_opt.core.contracts import LIMITS, load_json

        data = load_json(path, dataclasses.replace(LIMITS, max_bytes=256 * 2**20))
        try:
            return cls.from_json(data)
        except (KeyError, TypeError, AttributeError) as exc:
            raise InputError(f"{path}: not a problem set (missing or bad {exc})") from None


def _robot(rng: np.random.Generator):
    c = rng.uniform(-1.0, 1.0, 2)
    heading = rng.uniform(-math.pi, math.pi)
    speed = rng.uniform(0.3, 1.2)
    t_h = rng.uniform(1.0, 3.0)
    v = speed * np.array([math.cos(heading), math.sin(heading)])
    return c, v, t_h, speed * t_h, heading


def _goal(rng: np.random.Generator, c, heading, behind=False):
    a = heading + (math.pi + rng.uniform(-0.5, 0.5) if behind else rng.uniform(-1.0, 1.0))
    return c + rng.uniform(3.0, 10.0) * np.array([math.cos(a), math.sin(a)])


def _blob(rng: np.random.Generator, center, size, k=None):
    k = int(rng.integers(3, 8)) if k is None else k
    return center + rng.normal(0.0, size, (k, 2))


def _cohesion(rng: np.random.Generator):
    return None if rng.random() < 0.25 else float(np.round(rng.uniform(0.0, 10.0), 3))


def _near_circle(rng: np.random.Generator, c, r, heading, spread=math.pi):
    a = heading + rng.uniform(-spread, spread)
    d = r * rng.uniform(0.7, 1.3)
    return c + d * np.array([math.cos(a), math.sin(a)])


def _case(rng, category, k, c, v, g, t_h, polys, cohesions, constraint, cap=math.inf):
    zones = tuple(Zone(np.asarray(p, float), coh) for p, coh in zip(polys, cohesions,
                                                                    strict=True))
    return ProblemCase(f"{category}-{k:04d}", category,
                       DeviationProblem(c, v, g, t_h, zones, constraint, cap))


def random_cases(n: int, seed: int = 0, n_zones: int | None = None,
                 constraint: str | None = None) -> ProblemSet:
    """``n`` random problems with zones near the circle (``n_zones`` each, or 0-8).

    The zone centres lie within 30 % of the radius from the circle, ahead of the robot more
    often than not, so most problems need a deviation. Alternating constraint modes unless
    ``constraint`` is given.
    """
    rng = np.random.default_rng(seed)
    cases = []
    for k in range(n):
        c, v, t_h, r, heading = _robot(rng)
        nz = int(rng.integers(0, 9)) if n_zones is None else n_zones
        polys = [_blob(rng, _near_circle(rng, c, r, heading,
                                         0.15 if j == 0 and rng.random() < 0.75 else 1.9),
                       0.25 * r) for j in range(nz)]
        cohs = [_cohesion(rng) for _ in range(nz)]
        mode = constraint or ("endpoint" if k % 2 == 0 else "path")
        cap = float(rng.uniform(3, 9)) if rng.random() < 0.2 else math.inf
        cases.append(_case(rng, f"random{'' if n_zones is None else n_zones}", k, c, v,
                           _goal(rng, c, heading), t_h, polys, cohs, mode, cap))
    return ProblemSet(f"random(n={n}, seed={seed}, zones={n_zones})", tuple(cases))


def _ring(rng: np.random.Generator, c, r, heading, m):
    """``m`` overlapping convex quadrilaterals that cover the whole circle.

    Zone ``j`` spans the angles ``(a0, a1)`` (width ``1.3 * 2 pi / m``) between radii ``r_i < r``
    and ``r_o``; its outer chord stays beyond the circle when ``r_o cos(half width) > r``, so the
    open arc ``(a0, a1)`` of the circle lies in its interior and neighbours overlap.
    """
    polys = []
    width = 2 * math.pi / m
    half = 0.65 * width
    for j in range(m):
        a0 = heading + j * width - 0.15 * width + rng.uniform(-0.05, 0.05) * width
        a1 = a0 + 2 * half
        inner = r * rng.uniform(0.2, 0.6)
        outer = r * rng.uniform(1.05, 1.4) / math.cos(half)
        polys.append(np.asarray([c + rad * np.array([math.cos(a), math.sin(a)])
                                 for a, rad in ((a0, inner), (a1, inner), (a1, outer),
                                                (a0, outer))]))
    return polys


def adversarial_cases(n: int, seed: int = 0) -> ProblemSet:
    """``n`` problems cycling through :data:`CATEGORIES` and both constraint modes."""
    rng = np.random.default_rng(seed)
    cases = []
    for k in range(n):
        cat = CATEGORIES[k % len(CATEGORIES)]
        mode = "endpoint" if (k // len(CATEGORIES)) % 2 == 0 else "path"
        c, v, t_h, r, heading = _robot(rng)
        g = _goal(rng, c, heading, behind=(cat == "behind"))
        cap = math.inf
        if cat == "sparse":
            nz = int(rng.integers(1, 3))
            polys = [_blob(rng, _near_circle(rng, c, r, heading, 0.2), 0.3 * r)
                     for _ in range(nz)]
        elif cat == "dense":
            nz = int(rng.integers(8, 13))
            polys = [_blob(rng, _near_circle(rng, c, r, heading, 0.1 if j < 2 else math.pi),
                           0.15 * r, 4) for j in range(nz)]
        elif cat == "blocked":
            nz = int(rng.integers(4, 8))
            polys = _ring(rng, c, r, heading, nz)
            if rng.random() < 0.3:
                cap = -1.0                              # no fallback candidate: infeasible
        elif cat == "thin":
            nz = int(rng.integers(2, 6))
            polys = []
            for j in range(nz):
                a = heading + (rng.uniform(-0.02, 0.02) if j == 0 else rng.uniform(-1.5, 1.5))
                u = np.array([math.cos(a), math.sin(a)])
                t = np.array([-u[1], u[0]]) * r * rng.uniform(0.002, 0.03)
                p0 = c + u * r * rng.uniform(0.3, 0.8)
                p1 = c + u * r * rng.uniform(1.1, 1.6)
                polys.append(np.array([p0 - t, p1 - t, p1 + t, p0 + t]))
        elif cat == "behind":
            nz = int(rng.integers(2, 6))
            polys = [_blob(rng, _near_circle(rng, c, r, heading, 0.15 if j == 0 else math.pi),
                           0.3 * r) for j in range(nz)]
        else:                                           # tangent
            nz = 3
            u = np.array([math.cos(heading), math.sin(heading)])
            t = np.array([-u[1], u[0]])
            w = 0.3 * r
            # a square whose near edge touches the circle at phi = 0 (boundary: not blocked)
            sq = [c + u * r + t * w, c + u * (r + 2 * w) + t * w,
                  c + u * (r + 2 * w) - t * w, c + u * r - t * w]
            if rng.random() < 0.5:                      # push the square in: phi = 0 blocked
                sq = [q - u * 0.05 * r for q in sq]
            # a triangle with a vertex exactly on the circle, and one crossing it
            a = heading + rng.uniform(0.3, 1.2)
            e = np.array([math.cos(a), math.sin(a)])
            f = np.array([-e[1], e[0]])
            tri = [c + e * r, c + e * (r + w) + f * w, c + e * (r + w) - f * w]
            blob = _blob(rng, c + r * np.array([math.cos(heading - 0.5),
                                                math.sin(heading - 0.5)]), 0.3 * r)
            polys = [np.asarray(sq), np.asarray(tri), blob]
            if rng.random() < 0.5:
                g = c + u * rng.uniform(3.0, 8.0)       # goal straight ahead, past the square
        cohs = [_cohesion(rng) for _ in range(len(polys))]
        cases.append(_case(rng, cat, k, c, v, g, t_h, polys, cohs, mode, cap))
    return ProblemSet(f"adversarial(n={n}, seed={seed})", tuple(cases))


def verify_suite(n: int, seed: int = 0) -> ProblemSet:
    """The set ``comet-opt verify`` uses: half random, half adversarial problems."""
    half = n // 2
    return random_cases(n - half, seed) + adversarial_cases(half, seed + 1)


# -- comparison -----------------------------------------------------------------------------
_RANK = {"free": 0, "avoid": 1, "fallback": 2, "infeasible": 3}


def _rank(problem: DeviationProblem, result: DeviationResult) -> tuple[int, int]:
    order = problem.fallback_order()
    pos = order.index(result.zone) if result.mode == "fallback" and result.zone in order else 0
    return _RANK.get(result.mode, 9), pos


def _variant_admissible(problem: DeviationProblem, result: DeviationResult,
                        tol: float) -> tuple[bool, str]:
    """Shapely check of a half-space QP target: in the (outer) disk, outside the zones."""
    if not result.found or result.target is None:
        return True, ""
    p = np.asarray(result.target, float)
    sides = int(result.extras.get("disk_sides", 64))
    reach = problem.radius / math.cos(math.pi / sides)
    if float(np.hypot(*(p - problem.position))) > reach + tol:
        return False, "target outside the disk"
    geom = (shapely.Point(p) if problem.constraint == "endpoint"
            else shapely.LineString([problem.position, p]))
    for k, z in enumerate(problem.zones):
        if not z.has_interior or k == result.zone:
            continue
        core = z.shape.buffer(-tol, join_style="mitre")
        if not core.is_empty and core.intersects(geom):
            return False, f"zone {k} blocks the target"
    if result.mode == "fallback":
        grown = problem.zones[result.zone].shape.buffer(tol, join_style="mitre")
        if not grown.contains(shapely.Point(p)):
            return False, "target is not in the fallback zone"
    return True, ""


@dataclass
class Agreement:
    """One program result graded against the exact one."""

    solver: str
    case: str
    category: str
    constraint: str
    exact_mode: str
    mode: str
    status: str
    exact_objective: float | None
    objective: float | None
    agree_mode: bool
    agree_objective: bool
    admissible: bool
    agree: bool
    refuted: bool
    failure: bool
    variant: bool
    interior: bool
    time: float
    exact_time: float
    message: str = ""


def compare(problem: DeviationProblem, exact: DeviationResult, result: DeviationResult,
            tol: float = 1e-6, case: str = "", category: str = "") -> Agreement:
    """Grade ``result`` against the exact solver's ``exact`` (SPEC §6).

    The paper's programs (``miqcp``, ``nlp-*``) agree when mode and fallback zone match, the
    objectives match to ``tol`` (m) and :func:`~comet_opt.solvers.exact.verify` accepts the
    result (admissible and optimal). The half-space QP variant relaxes the circle to a disk
    (``extras["variant"]``): it agrees when its target is admissible in the disk, its mode is
    not later than the exact one in the SPEC §6 order (avoid before fallback, fallback zones in
    candidate order) and, in the same mode and zone, its objective is at most the exact one
    (+ ``tol``; with the outer disk polygon the variant's feasible set contains the circle's).
    ``refuted`` is True when the result claims a proof (status ``optimal``, or ``infeasible``)
    and does not agree. ``failure`` marks results that ended in a failure status.
    """
    variant = bool(result.extras.get("variant"))
    failure = result.status in FAILURE_STATUSES
    msg = ""
    if variant:
        admissible, msg = _variant_admissible(problem, result, tol)
        agree_mode = result.mode == exact.mode and result.zone == exact.zone
        order_ok = _rank(problem, result) <= _rank(problem, exact)
        if not order_ok:
            msg = msg or f"mode {result.mode} later than exact {exact.mode}"
        agree_obj = True
        if agree_mode and exact.objective is not None and result.objective is not None and \
                result.extras.get("disk", "outer") == "outer":
            agree_obj = result.objective <= exact.objective + tol
            if not agree_obj:
                msg = msg or (f"objective {result.objective:.9g} above the exact "
                              f"{exact.objective:.9g} (the variant is a relaxation)")
        agree = admissible and order_ok and agree_obj
    else:
        agree_mode = result.mode == exact.mode and result.zone == exact.zone
        if exact.objective is None or result.objective is None:
            agree_obj = exact.objective is None and result.objective is None
        else:
            agree_obj = abs(result.objective - exact.objective) <= tol
        admissible = True
        verified = True
        if result.found:
            v = verify(problem, result, tol=tol)
            admissible = all(ok for name, ok in v.checks.items()
                             if "admissible" in name or "inside" in name)
            verified = v.ok
            if not v.ok:
                msg = "; ".join(v.messages[:2])
        if not agree_mode:
            msg = msg or f"mode {result.mode}/{result.zone} != exact {exact.mode}/{exact.zone}"
        elif not agree_obj:
            msg = msg or f"objective {result.objective} != exact {exact.objective}"
        agree = agree_mode and agree_obj and verified
    refuted = result.status in ("optimal", "infeasible") and not agree
    return Agreement(result.solver, case, category, problem.constraint, exact.mode,
                     result.mode, result.status, exact.objective, result.objective,
                     agree_mode, agree_obj, admissible, agree, refuted, failure, variant,
                     bool(result.extras.get("interior", False)), result.solve_time,
                     exact.solve_time, msg)


@dataclass
class SolverSummary:
    """Per-solver counts and times of a cross-check."""

    solver: str
    n: int
    agree: int
    agree_mode: int
    admissible: int
    failures: int
    refuted: int
    interior: int
    variant: bool
    median_time: float
    p90_time: float
    exact_median_time: float

    @property
    def agreement_rate(self) -> float:
        return self.agree / self.n if self.n else math.nan

    @property
    def time_ratio(self) -> float:
        """Median time over the exact solver's median time on the same problems."""
        return self.median_time / self.exact_median_time if self.exact_median_time else math.nan

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["agreement_rate"] = self.agreement_rate
        d["time_ratio"] = self.time_ratio
        return d


@dataclass
class CrossCheck:
    """All gradings of a run and the per-solver summaries."""

    rows: list[Agreement]
    summaries: list[SolverSummary]
    problems: ProblemSet
    exact: dict[str, DeviationResult] = field(default_factory=dict, repr=False)

    @property
    def refuted(self) -> list[Agreement]:
        return [r for r in self.rows if r.refuted]


def _summaries(rows: Sequence[Agreement], solvers: Sequence[str]) -> list[SolverSummary]:
    out = []
    for s in solvers:
        rs = [r for r in rows if r.solver == s]
        if not rs:
            continue
        t = np.array([r.time for r in rs])
        te = np.array([r.exact_time for r in rs])
        out.append(SolverSummary(
            s, len(rs), sum(r.agree for r in rs), sum(r.agree_mode for r in rs),
            sum(r.admissible for r in rs), sum(r.failure for r in rs),
            sum(r.refuted for r in rs), sum(r.interior for r in rs), rs[0].variant,
            float(np.median(t)), float(np.percentile(t, 90)), float(np.median(te))))
    return out


def cross_check(problems: Iterable[ProblemCase], solvers: Sequence[str], tol: float = 1e-6,
                settings: dict[str, dict[str, Any]] | None = None, *, isolate: bool = False,
                timeout: float | None = 60.0) -> CrossCheck:
    """Solve every case with the exact solver and each of ``solvers``; grade each result.

    ``settings`` maps a solver name to keyword arguments for it. A solver that raises (it
    should not: failures are statuses) is recorded as status ``error``. With ``isolate``,
    native solvers run in one worker process (:class:`~comet_opt.solvers.SolverWorker`) that
    a crash or a call longer than ``timeout`` seconds cannot take down with this process:
    the case is recorded with status ``error`` or ``time_limit`` and the next one gets a new
    worker.
    """
    from comet_opt.solvers import SolverWorker, solve_isolated

    cases = problems if isinstance(problems, ProblemSet) else ProblemSet("cases",
                                                                         tuple(problems))
    settings = settings or {}
    rows: list[Agreement] = []
    exact_results: dict[str, DeviationResult] = {}
    worker = SolverWorker(timeout) if isolate else None
    try:
        for case in cases:
            ex = solve_deviation(case.problem, "exact")
            exact_results[case.name] = ex
            for s in solvers:
                t0 = time.perf_counter()
                try:
                    if worker is not None:
                        res = solve_isolated(case.problem, s, timeout=timeout, worker=worker,
                                             **settings.get(s, {}))
                    else:
                        res = solve_deviation(case.problem, s, **settings.get(s, {}))
                except Exception as exc:  # noqa: BLE001 - recorded, never hidden
                    res = DeviationResult("infeasible", None, None, None, None, None, s,
                                          "error", time.perf_counter() - t0, None, None,
                                          {"message": f"{type(exc).__name__}: {exc}"})
                rows.append(compare(case.problem, ex, res, tol, case.name, case.category))
    finally:
        if worker is not None:
            worker.close()
    return CrossCheck(rows, _summaries(rows, solvers), cases, exact_results)


# -- Proposition 1 on random scenes ---------------------------------------------------------
@dataclass(frozen=True)
class SceneCase:
    """A scene for :func:`comet_opt.method.scene.plan`, serialisable as SPEC §6's scene JSON."""

    name: str
    robot: RobotState
    people: tuple[Person, ...]
    params: CometParams

    def to_json(self) -> dict[str, Any]:
        people = []
        for p in self.people:
            d: dict[str, Any] = {"id": int(p.id), "position": p.position.tolist(),
                                 "velocity": p.velocity.tolist()}
            if p.face is not None:
                d["face"] = {"position": p.face.position.tolist(),
                             "orientation": p.face.orientation.tolist()}
            people.append(d)
        params = {k: v for k, v in self.params.to_dict().items()
                  if not (isinstance(v, float) and math.isinf(v))}
        return {"name": self.name,
                "robot": {"position": self.robot.position.tolist(),
                          "heading": float(self.robot.heading),
                          "velocity": self.robot.velocity.tolist(),
                          "goal": self.robot.goal.tolist()},
                "people": people, "params": params}

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> SceneCase:
        from comet_opt.core.contracts import parse_scene

        robot, people, params = parse_scene(data)
        return cls(str(data.get("name", "scene")), robot, tuple(people), params)


def random_scenes(n: int, seed: int = 0) -> list[SceneCase]:
    """Random crowds in front of the robot: groups walking together, crossers, standers.

    The robot sits at the origin heading along +x at 0.4-1.0 m/s towards a goal 6-12 m ahead;
    2-4 clusters of 1-4 people inside the sensing box walk across (either side), head-on, or
    stand; cluster members share a velocity up to small noise so that they form groups (SPEC
    §2). Horizons of 1-3 s and both constraint modes.
    """
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        speed = rng.uniform(0.4, 1.0)
        robot = RobotState(np.zeros(2), 0.0, np.array([speed, 0.0]),
                           np.array([rng.uniform(6, 12), rng.uniform(-2, 2)]))
        people, pid = [], 0
        t_h = float(rng.choice([1.0, 2.0, 3.0]))
        r = speed * t_h
        for j in range(int(rng.integers(2, 5))):
            ctr = np.array([rng.uniform(1.0, 4.5), rng.uniform(-1.8, 1.8)])
            if j == 0:                                  # one cluster on the robot's way
                ctr = np.array([max(1.0, r + rng.uniform(-0.3, 0.8)), rng.uniform(-0.5, 0.5)])
            kind = rng.choice(["left", "right", "headon", "static"])
            s = rng.uniform(0.5, 1.4)
            v = {"left": [0.0, -s], "right": [0.0, s], "headon": [-s, 0.0],
                 "static": [0.0, 0.0]}[kind]
            for _ in range(int(rng.integers(1, 5))):
                pos = ctr + rng.normal(0, 0.35, 2)
                vel = np.asarray(v) + (rng.normal(0, 0.05, 2) if kind != "static" else 0.0)
                people.append(Person(pid, pos, vel))
                pid += 1
        params = CometParams(t_h=t_h,
                             constraint=str(rng.choice(["endpoint", "path"])))
        out.append(SceneCase(f"scene-{k:04d}", robot, tuple(people), params))
    return out


@dataclass
class Prop1Summary:
    """Proposition 1 counts over scenes (SPEC §6), with the counterexamples."""

    n: int
    premise: int
    applicable: int
    holds: int
    counterexamples: list[dict[str, Any]]
    comet_le_froz_false: int
    comet_le_froz_applicable: int

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["counterexamples"] = [c["name"] for c in self.counterexamples]
        return d


def check_scenes(scenes: Iterable[SceneCase], solver: str = "exact") -> Prop1Summary:
    """Run CoMet and Frozone on each scene and check Proposition 1.

    ``applicable`` counts scenes where the premise holds and both CoMet and Frozone's
    ``phi_1`` are in avoid mode; ``holds`` those where ``|phi_com| <= |phi_1|``. A
    counterexample keeps the scene JSON and the check.
    """
    from comet_opt.method.proposition1 import check_proposition1
    from comet_opt.method.scene import plan

    n = premise = applicable = holds = lef_false = lef_app = 0
    counter = []
    for sc in scenes:
        n += 1
        sp = plan(sc.robot, list(sc.people), sc.params, solver=solver)
        chk = check_proposition1(sp)
        premise += chk.premise
        if chk.premise and chk.comet_le_phi1 is not None:
            applicable += 1
            holds += bool(chk.comet_le_phi1)
        if chk.comet_le_froz is not None:
            lef_app += 1
            lef_false += not chk.comet_le_froz
        if chk.counterexample:
            counter.append({"name": sc.name, "scene": sc.to_json(), "check": chk.to_json()})
    return Prop1Summary(n, premise, applicable, holds, counter, lef_false, lef_app)
