"""Scenarios: a robot start and goal, walls, and a seeded crowd, saved and loaded as JSON.

A :class:`Scenario` is pure data. Its crowd is one of

* :class:`LinearCrowd` - groups moving at constant velocity, not reacting to the robot (the
  paper's MATLAB simulations: "the robot must take full responsibility"), wrapping around the
  ends of the area and reflecting off the corridor's walls; every member of a group moves with
  the group's velocity, in a line abreast with a spacing set by its pre-assigned cohesion;
* :class:`ReplayCrowd` - recorded samples (ETH, Hotel, zara01), interpolated linearly between
  the recorded times, each person present between their first and last sample;
* :class:`SocialForceCrowd` - people walking to goals, moved by ``pysocialforce`` (the
  Extended Social Force model with group forces; the robot is an agent the pedestrians see);
* :class:`OrcaCrowd` - the same kind of initial state, moved by ORCA (RVO2 through ``pyrvo``):
  people reciprocal among themselves, the robot an agent they see and avoid.

Generators: :func:`corridor` (Table III), :func:`open_field` (Fig. 4), :func:`reactive` (ORCA),
:func:`reactive_sfm` (social force) and :func:`replay`. The same ``(name, crowd size, seed)``
always gives the same scenario, and :func:`save_scenario` / :func:`load_scenario` round-trip it
exactly.
"""

from __future__ import annotations

import json
import math
import os
import zlib
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from comet_opt.core.params import CometParams
from comet_opt.core.planning import KnownGroup

__all__ = ["LinearCrowd", "ReplayCrowd", "SocialForceCrowd", "OrcaCrowd", "OrcaParams",
           "SocialForceParams", "Scenario", "SCENARIOS", "REPLAY_SEQUENCES", "corridor",
           "open_field", "reactive", "reactive_sfm", "replay", "make_scenario", "save_scenario",
           "load_scenario", "scenario_rng", "wall_of_people"]

SCENARIOS = ("corridor", "open", "reactive", "reactive-sfm", "replay")
#: Replay sequences and their files below the shared data directory.
REPLAY_SEQUENCES = {"eth": "eth/seq_eth", "hotel": "eth/seq_hotel", "zara01": "ucy/zara01"}
LEVELS = ("low", "medium", "high")
#: Member spacing (m) of a group's line abreast by cohesion level **[choice]**: close groups
#: are the cohesive ones (eq. 8, proximity).
SPACING = {"low": 1.45, "medium": 1.05, "high": 0.7}


def scenario_rng(name: str, size: int, seed: int) -> np.random.Generator:
    """The generator of scenario ``name`` with crowd size ``size`` and ``seed`` (stable
    across processes and platforms: ``crc32`` of the name, not Python's salted ``hash``)."""
    return np.random.default_rng([zlib.crc32(name.encode()), int(size), int(seed)])


def _arr(value, shape_tail: tuple[int, ...], name: str, dtype=float) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=dtype)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: expected an array") from exc
    if a.size == 0:
        a = a.reshape((0,) + shape_tail)
    if a.shape[1:] != shape_tail:
        raise ValueError(f"{name}: expected shape (n, {', '.join(map(str, shape_tail))}), "
                         f"got {a.shape}")
    if dtype is float and not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: values must be finite")
    return a


@dataclass(frozen=True)
class LinearCrowd:
    """Groups at constant velocity (module docstring).

    Attributes
    ----------
    ids : (N,) int
        Person ids.
    group : (N,) int
        Group index of each person.
    offset : (N, 2)
        Member offset from its group's centre (m).
    centre : (G, 2)
        Group centres at ``t = 0`` (m).
    velocity : (G, 2)
        Group velocities (m/s).
    cohesion : (G,)
        Pre-assigned ``C_tot`` (NaN for individuals).
    level : tuple of str
        Cohesion level per group (``"none"`` for individuals).
    x_range : (2,)
        Centres wrap around in x over this range (m).
    y_range : (2,)
        Centres reflect between these bounds (m), minus the group's half width and a body
        radius; for an open field (``reflect_y=False``) they wrap instead.
    reflect_y : bool
    """

    ids: np.ndarray
    group: np.ndarray
    offset: np.ndarray
    centre: np.ndarray
    velocity: np.ndarray
    cohesion: np.ndarray
    level: tuple[str, ...]
    x_range: tuple[float, float]
    y_range: tuple[float, float]
    reflect_y: bool = True
    kind: str = field(default="linear", init=False)

    def known_groups(self) -> tuple[KnownGroup, ...]:
        """The groups of two or more with their pre-assigned cohesion and level."""
        out = []
        for g in range(self.centre.shape[0]):
            ids = tuple(int(i) for i in self.ids[self.group == g])
            if len(ids) >= 2:
                coh = None if math.isnan(self.cohesion[g]) else float(self.cohesion[g])
                out.append(KnownGroup(ids, coh, self.level[g]))
        return tuple(out)

    def to_json(self) -> dict[str, Any]:
        return {"kind": self.kind, "ids": self.ids.tolist(), "group": self.group.tolist(),
                "offset": self.offset.tolist(), "centre": self.centre.tolist(),
                "velocity": self.velocity.tolist(),
                "cohesion": [None if math.isnan(c) else c for c in self.cohesion.tolist()],
                "level": list(self.level), "x_range": list(self.x_range),
                "y_range": list(self.y_range), "reflect_y": self.reflect_y}

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> LinearCrowd:
        coh = np.array([np.nan if c is None else float(c) for c in d["cohesion"]], float)
        return cls(np.asarray(d["ids"], int), np.asarray(d["group"], int),
                   _arr(d["offset"], (2,), "crowd.offset"),
                   _arr(d["centre"], (2,), "crowd.centre"),
                   _arr(d["velocity"], (2,), "crowd.velocity"), coh, tuple(d["level"]),
                   tuple(map(float, d["x_range"])), tuple(map(float, d["y_range"])),
                   bool(d.get("reflect_y", True)))


@dataclass(frozen=True)
class ReplayCrowd:
    """Recorded samples of a real crowd, shifted so that the scenario starts at ``t = 0``.

    Attributes
    ----------
    sequence : str
        ``eth``, ``hotel`` or ``zara01``.
    t0 : float
        Recorded time (s) that maps to ``t = 0``.
    time, pid : (M,)
        Sample times (s, already shifted) and pedestrian ids.
    position, velocity : (M, 2)
        Recorded positions (m) and velocities (m/s).
    groups : tuple of tuple of int
        The annotated groups (``groups.txt``) among these people.
    """

    sequence: str
    t0: float
    time: np.ndarray
    pid: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    groups: tuple[tuple[int, ...], ...]
    kind: str = field(default="replay", init=False)

    def known_groups(self) -> tuple[KnownGroup, ...]:
        """The annotated groups (membership only: planners compute their cohesion)."""
        return tuple(KnownGroup(g, None, None) for g in self.groups)

    @property
    def ids(self) -> np.ndarray:
        return np.unique(self.pid)

    def to_json(self) -> dict[str, Any]:
        return {"kind": self.kind, "sequence": self.sequence, "t0": self.t0,
                "time": self.time.tolist(), "pid": self.pid.tolist(),
                "position": self.position.tolist(), "velocity": self.velocity.tolist(),
                "groups": [list(g) for g in self.groups]}

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> ReplayCrowd:
        return cls(str(d["sequence"]), float(d["t0"]), np.asarray(d["time"], float),
                   np.asarray(d["pid"], int), _arr(d["position"], (2,), "crowd.position"),
                   _arr(d["velocity"], (2,), "crowd.velocity"),
                   tuple(tuple(int(i) for i in g) for g in d["groups"]))


def _settings_from_json(cls, d: Any, where: str):
    """A settings dataclass from its JSON object (unknown keys and bad values name the field)."""
    if not isinstance(d, dict):
        raise ValueError(f"{where}: expected a JSON object")
    known = {f.name: f for f in fields(cls)}
    for key in d:
        if key not in known:
            raise ValueError(f"{where}.{key}: unknown setting")
    out: dict[str, Any] = {}
    for key, value in d.items():
        default = known[key].default
        if isinstance(default, bool):
            ok = isinstance(value, bool)
        elif isinstance(default, int):
            ok = isinstance(value, int) and not isinstance(value, bool)
        else:
            ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        if not ok:
            raise ValueError(f"{where}.{key}: expected a {type(default).__name__}, "
                             f"got {value!r}")
        out[key] = float(value) if isinstance(default, float) else value
    return cls(**out)


def _check_settings(obj: Any, where: str, non_negative: tuple[str, ...] = ()) -> None:
    for f in fields(obj):
        value = getattr(obj, f.name)
        if isinstance(value, bool):
            continue
        if not math.isfinite(value) or value < 0 or (value == 0 and f.name not in non_negative):
            rel = ">= 0" if f.name in non_negative else "> 0"
            raise ValueError(f"{where}.{f.name}: must be a finite number {rel}, got {value!r}")


@dataclass(frozen=True)
class OrcaParams:
    """Settings of the ORCA crowd (:class:`OrcaCrowd`), RVO2's names and SI units.

    Attributes
    ----------
    neighbor_dist : float
        Agents farther than this (m, centre to centre) are not considered (CrowdNav: 10).
    max_neighbors : int
        Nearest neighbours considered (CrowdNav: 10, for five humans; here 20). With 10, in a
        50-person corridor the robot may not be among a person's 10 nearest until 1.4 m away:
        a robot standing there 60 s was touched in 0.10-0.40 of 20 trials (margin 0.05-0.01),
        with 20 in none.
    time_horizon : float
        ORCA's horizon against other agents, people and the robot (s; CrowdNav: 5).
    time_horizon_obst : float
        ORCA's horizon against the walls (s; CrowdNav: 5).
    margin : float
        Added to every body radius, people's and the robot's, inside ORCA only (m; CrowdNav
        adds 0.01): where ORCA's linear program is infeasible (a jam) RVO2 minimises the
        largest penetration of the ORCA discs, and this keeps the real discs apart then. With
        0.01, at 50 people, two people were 1-3 cm into each other near a standing robot in
        up to 3 % of a trial's samples (0.2-0.3 % on average over 20 trials), with 0.05 never.
    max_speed_factor : float
        Top speed of a walker = this times their preferred speed (room to catch up with the
        group or to step round someone).
    standing_max_speed : float
        Top speed of a standing person (m/s): they step aside and return to their place.
    cohesion_gain : float
        Gain (1/s) of the pull of each group member towards their place in the group's
        formation (around the members' centroid, turned with the group's heading).
    arrive_dist : float
        A group has arrived when its centroid, or one of its members, is this close to the
        goal (m).
    respawn : bool
        An arrived group re-enters at the other end of the corridor (``entry``) as soon as
        that place is clear, so that the crowd's density stays the same for the whole trial
        (the linear corridor wraps round for the same reason); absent (NaN) while waiting.
        Without it an arrived group leaves the scene (absent from then on).
    """

    neighbor_dist: float = 10.0
    max_neighbors: int = 20
    time_horizon: float = 5.0
    time_horizon_obst: float = 5.0
    margin: float = 0.05
    max_speed_factor: float = 1.3
    standing_max_speed: float = 1.0
    cohesion_gain: float = 0.5
    arrive_dist: float = 0.5
    respawn: bool = True

    def __post_init__(self) -> None:
        _check_settings(self, "crowd.params", non_negative=("margin", "cohesion_gain"))
        if self.max_speed_factor < 1.0:
            raise ValueError("crowd.params.max_speed_factor: must be >= 1")

    def to_json(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_json(cls, d: Any) -> OrcaParams:
        return _settings_from_json(cls, d, "crowd.params")


@dataclass(frozen=True)
class SocialForceParams:
    """Settings of the social-force crowd (:class:`SocialForceCrowd` with ``params``).

    The pedestrian interaction is Moussaïd et al. (2009)'s, as in ``pysocialforce``'s
    ``SocialForce`` (the same ``A``, ``lambda``, ``gamma``, ``n``, ``n'``) with two corrections
    (see :class:`comet_opt.simulation.crowd.BodySocialForce`): the angle ``theta`` is wrapped
    to (-pi, pi] and the distance is measured between body surfaces, so the robot's real
    radius counts. The group and wall forces are ``pysocialforce``'s own.

    Attributes
    ----------
    substeps : int
        Social-force steps per simulator step (``pysocialforce``'s explicit update is stable
        for these forces at 0.05 s, not at 0.2 s).
    tau : float
        Relaxation time of the goal-attractive force (s; Helbing 0.5).
    max_speed_factor : float
        Top speed = this times the preferred speed (``pysocialforce``: 1.3).
    social_factor : float
        ``A`` of the pedestrian interaction (m/s^2; ``pysocialforce`` 5.1, Moussaïd 4.5).
    lambda_importance, gamma, n, n_prime : float
        Moussaïd's interaction constants (2.0, 0.35, 2, 3).
    robot_factor : float
        Scale of the robot's interaction force on people (1: people treat it like a person).
    within_group_social : float
        Scale of the interaction force between members of one group (``pysocialforce``: 1).
        0: inside a group the group forces set the spacing; with 1 the strangers' repulsion
        pushed members to 1.9 times their initial distance from the group's centroid.
    body_factor, body_range : float
        Helbing, Farkas & Vicsek (2000)'s isotropic body repulsion ``A_b exp(-gap / B_b)``
        (their 2000 N over 80 kg = 25 m/s^2, and 0.08 m).
    contact_stiffness : float
        Body force ``k (r_i + r_j - d_ij)`` along the centre line when discs overlap
        (1/s^2; Helbing et al.'s ``k``/mass is 1500, too stiff for an explicit 0.05 s step;
        this value is stable at it).
    obstacle_factor, obstacle_sigma, obstacle_threshold : float
        ``pysocialforce``'s wall force (10, 0.2 m, 3 m).
    group_coherence, group_repulsion, group_repulsion_threshold, group_gaze : float
        ``pysocialforce``'s group forces (``GroupCoherenceForceAlt``, ``GroupRepulsiveForce``,
        ``GroupGazeForceAlt``). Coherence 3: the value of its default configuration's
        ``group_coherence_force``, which its ``...Alt`` class never reads (its configuration
        key is the class name) and so runs at 1. The repulsion threshold (m, centre
        distance) must exceed two body radii (``pysocialforce``'s 0.55 m is below 0.6 m).
    arrive_dist : float
        As :class:`OrcaParams`.
    respawn : bool
        As :class:`OrcaParams`.
    """

    substeps: int = 4
    tau: float = 0.5
    max_speed_factor: float = 1.3
    social_factor: float = 5.1
    lambda_importance: float = 2.0
    gamma: float = 0.35
    n: float = 2.0
    n_prime: float = 3.0
    robot_factor: float = 1.0
    within_group_social: float = 0.0
    body_factor: float = 25.0
    body_range: float = 0.08
    contact_stiffness: float = 50.0
    obstacle_factor: float = 10.0
    obstacle_sigma: float = 0.2
    obstacle_threshold: float = 3.0
    group_coherence: float = 3.0
    group_repulsion: float = 1.0
    group_repulsion_threshold: float = 0.8
    group_gaze: float = 1.0
    arrive_dist: float = 0.5
    respawn: bool = True

    def __post_init__(self) -> None:
        _check_settings(self, "crowd.params",
                        non_negative=("contact_stiffness", "robot_factor", "group_coherence",
                                      "body_factor", "within_group_social",
                                      "group_repulsion", "group_gaze", "obstacle_factor"))
        if self.max_speed_factor < 1.0:
            raise ValueError("crowd.params.max_speed_factor: must be >= 1")

    def to_json(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_json(cls, d: Any) -> SocialForceParams:
        return _settings_from_json(cls, d, "crowd.params")


@dataclass(frozen=True)
class SocialForceCrowd:
    """People walking to goals, moved by ``pysocialforce`` (module docstring).

    Attributes
    ----------
    ids : (N,) int
    position, velocity, goal : (N, 2)
        Initial positions (m), velocities (m/s; the norm is the preferred speed) and goals.
    groups : tuple of tuple of int
        Groups of two or more (ids); everybody else walks alone.
    cohesion, level : tuple
        Pre-assigned ``C_tot`` and level per group.
    entry : (N, 2) or None
        Where each person re-enters after their group arrived (``params.respawn``).
    params : SocialForceParams or None
        None: the first version's setting (``pysocialforce``'s default forces, its
        ``DesiredForce`` at 1.3 times the initial speed, 0.2 s steps, the robot a 0.3 m
        person), kept so that saved scenarios replay as before and for comparison.
    """

    ids: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    goal: np.ndarray
    groups: tuple[tuple[int, ...], ...]      # ids
    cohesion: tuple[float, ...]              # per group
    level: tuple[str, ...]
    entry: np.ndarray | None = None
    params: SocialForceParams | None = None
    kind: str = field(default="social_force", init=False)

    _PARAMS = SocialForceParams

    def known_groups(self) -> tuple[KnownGroup, ...]:
        """The groups with their pre-assigned cohesion and level."""
        return tuple(KnownGroup(g, coh, lev)
                     for g, coh, lev in zip(self.groups, self.cohesion, self.level, strict=True))

    def to_json(self) -> dict[str, Any]:
        d = {"kind": self.kind, "ids": self.ids.tolist(), "position": self.position.tolist(),
             "velocity": self.velocity.tolist(), "goal": self.goal.tolist(),
             "groups": [list(g) for g in self.groups], "cohesion": list(self.cohesion),
             "level": list(self.level)}
        if self.entry is not None:
            d["entry"] = self.entry.tolist()
        if self.params is not None:
            d["params"] = self.params.to_json()
        return d

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> SocialForceCrowd:
        extra: dict[str, Any] = {}
        if d.get("entry") is not None:
            extra["entry"] = _arr(d["entry"], (2,), "crowd.entry")
        if d.get("params") is not None:
            extra["params"] = cls._PARAMS.from_json(d["params"])
        return cls(np.asarray(d["ids"], int), _arr(d["position"], (2,), "crowd.position"),
                   _arr(d["velocity"], (2,), "crowd.velocity"),
                   _arr(d["goal"], (2,), "crowd.goal"),
                   tuple(tuple(int(i) for i in g) for g in d["groups"]),
                   tuple(float(c) for c in d["cohesion"]), tuple(d["level"]), **extra)


@dataclass(frozen=True)
class OrcaCrowd(SocialForceCrowd):
    """People walking to goals, moved by ORCA (RVO2): the same initial state (and JSON
    layout) as :class:`SocialForceCrowd`, with :class:`OrcaParams` instead."""

    params: OrcaParams = field(default_factory=OrcaParams)
    kind: str = field(default="orca", init=False)

    _PARAMS = OrcaParams


_CROWDS = {"linear": LinearCrowd, "replay": ReplayCrowd, "social_force": SocialForceCrowd,
           "orca": OrcaCrowd}


@dataclass(frozen=True)
class Scenario:
    """One reproducible trial setting (module docstring).

    ``peds`` is the crowd-size label of the reports: people for the corridor and reactive
    scenarios, groups for the open field, distinct people in the window for a replay.
    """

    name: str
    seed: int
    peds: int
    start: np.ndarray
    goal: np.ndarray
    heading: float
    walls: np.ndarray
    time_limit: float
    crowd: LinearCrowd | ReplayCrowd | SocialForceCrowd | OrcaCrowd

    def __post_init__(self) -> None:
        object.__setattr__(self, "start", _arr([self.start], (2,), "scenario.start")[0])
        object.__setattr__(self, "goal", _arr([self.goal], (2,), "scenario.goal")[0])
        object.__setattr__(self, "walls", _arr(self.walls, (2, 2), "scenario.walls"))
        if not (math.isfinite(self.time_limit) and self.time_limit > 0):
            raise ValueError("scenario.time_limit: must be a finite number > 0")
        if not math.isfinite(self.heading):
            raise ValueError("scenario.heading: must be finite")

    @property
    def distance(self) -> float:
        """Straight start-goal distance (m)."""
        return float(np.hypot(*(self.goal - self.start)))

    def to_json(self) -> dict[str, Any]:
        return {"format": "comet-opt-scenario/1", "name": self.name, "seed": self.seed,
                "peds": self.peds, "start": self.start.tolist(), "goal": self.goal.tolist(),
                "heading": self.heading, "walls": self.walls.tolist(),
                "time_limit": self.time_limit, "crowd": self.crowd.to_json()}

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> Scenario:
        if not isinstance(d, dict):
            raise ValueError("scenario: expected a JSON object")
        for key in ("name", "seed", "peds", "start", "goal", "heading", "walls", "time_limit",
                    "crowd"):
            if key not in d:
                raise ValueError(f"scenario.{key}: missing")
        kind = d["crowd"].get("kind") if isinstance(d["crowd"], dict) else None
        if kind not in _CROWDS:
            raise ValueError(f"scenario.crowd.kind: must be one of {sorted(_CROWDS)}, "
                             f"got {kind!r}")
        try:
            crowd = _CROWDS[kind].from_json(d["crowd"])
        except KeyError as exc:
            raise ValueError(f"scenario.crowd.{exc.args[0]}: missing") from None
        return cls(str(d["name"]), int(d["seed"]), int(d["peds"]), d["start"], d["goal"],
                   float(d["heading"]), np.asarray(d["walls"], float).reshape(-1, 2, 2),
                   float(d["time_limit"]), crowd)


def save_scenario(scenario: Scenario, path: str | os.PathLike) -> Path:
    """Write the scenario as JSON (atomically: a temporary file renamed into place)."""
    from comet_opt.core.files import write_json

    return write_json(path, scenario.to_json(), indent=None)


def load_scenario(path: str | os.PathLike) -> Scenario:
    """Read a scenario written by :func:`save_scenario` (errors name the field)."""
    with open(path) as fh:
        return Scenario.from_json(json.load(fh))


# -- generators -------------------------------------------------------------------------------

def _cohesion_for(level: str, params: CometParams, rng: np.random.Generator) -> float:
    lo, hi = {"low": (1.0, params.tau_low), "medium": (params.tau_low, params.tau_high),
              "high": (params.tau_high, params.tau_high + 3.0)}[level]
    return float(rng.uniform(lo, hi))


def _group_sizes(n: int, rng: np.random.Generator, lo: int = 1, hi: int = 5) -> list[int]:
    sizes: list[int] = []
    while sum(sizes) < n:
        sizes.append(int(rng.integers(lo, hi + 1)))
    if sizes:
        sizes[-1] -= sum(sizes) - n
    return [s for s in sizes if s > 0]


def _line_abreast(size: int, spacing: float, direction: np.ndarray) -> np.ndarray:
    """Offsets of ``size`` members side by side, perpendicular to ``direction``."""
    n = np.array([-direction[1], direction[0]])
    k = np.arange(size) - (size - 1) / 2.0
    return k[:, None] * spacing * n[None, :]


def _formation(size: int, spacing: float, direction: np.ndarray) -> np.ndarray:
    """Walking formation: up to three abreast, the rest in a second row ``spacing`` behind."""
    if size <= 3:
        return _line_abreast(size, spacing, direction)
    front = _line_abreast(3, spacing, direction)
    back = _line_abreast(size - 3, spacing, direction) - spacing * np.asarray(direction)
    off = np.concatenate([front, back])
    return off - off.mean(axis=0)


def _linear_groups(sizes: list[int], rng: np.random.Generator, params: CometParams,
                   place, heading_of, static_fraction: float, x_range, y_range,
                   reflect_y: bool, speed_range: tuple[float, float] = (0.6, 1.3),
                   speed_of=None) -> LinearCrowd:
    group, offset, centre, velocity, cohesion, level = [], [], [], [], [], []
    placed: list[np.ndarray] = []
    for g, size in enumerate(sizes):
        static = rng.random() < static_fraction
        ang = heading_of(rng)
        rng_range = speed_range if speed_of is None else speed_of(ang)
        speed = 0.0 if static else float(rng.uniform(*rng_range))
        d = np.array([math.cos(ang), math.sin(ang)])
        if size >= 2:
            lev = LEVELS[int(rng.integers(0, 3))]
            coh = _cohesion_for(lev, params, rng)
            spacing = SPACING[lev] * float(rng.uniform(0.92, 1.08))
        else:
            lev, coh, spacing = "none", math.nan, 0.0
        off = _formation(size, spacing, d)
        for _ in range(30):                         # keep bodies apart at t = 0
            c = place(rng, off)
            pts = c + off
            if not placed or np.min(np.linalg.norm(
                    np.concatenate(placed)[:, None] - pts[None], axis=-1)) > 0.7:
                break
        placed.append(c + off)
        group += [g] * size
        offset.append(off)
        centre.append(c)
        velocity.append(speed * d)
        cohesion.append(coh)
        level.append(lev)
    n = sum(sizes)
    return LinearCrowd(np.arange(1, n + 1), np.asarray(group, int), np.concatenate(offset),
                       np.asarray(centre), np.asarray(velocity), np.asarray(cohesion, float),
                       tuple(level), tuple(x_range), tuple(y_range), reflect_y)


def corridor(peds: int, seed: int, params: CometParams | None = None, length: float = 20.0,
             width: float = 8.0, time_limit: float = 60.0,
             speed_range: tuple[float, float] = (0.6, 1.3),
             with_speed_range: tuple[float, float] | None = (0.3, 0.7)) -> Scenario:
    """The paper's second experiment (Table III): a corridor with ``peds`` pedestrians.

    The robot crosses from ``(1, 0)`` to ``(length - 1, 0)`` along a corridor of ``width``
    (walls at ``y = +-width/2``). Pedestrians come in groups of 1-5 members (sizes uniform) with
    random positions, a pre-assigned cohesion level (uniform over low/medium/high, ``C_tot``
    drawn inside the level's range of ``params``) and a velocity: 45 % walk towards the robot,
    35 % with it, 10 % cross diagonally (30-60 deg), 10 % stand; speeds uniform in
    ``speed_range`` (default 0.6-1.3 m/s), except that the groups walking with the robot draw
    theirs from ``with_speed_range`` (default 0.3-0.7 m/s, at most the TurtleBot 2's top
    speed; None: ``speed_range`` too) **[choice]**: a non-reacting walker who is faster than
    the robot overtakes it by walking through it whatever the planner does, which measures the
    crowd model rather than the planner (in the first version, with 0.6-1.3 m/s for everyone,
    most first contacts came from behind). Centres wrap around over
    ``x in [-3, length + 3]``; nobody starts within 2.5 m of the robot.
    """
    params = CometParams() if params is None else params
    if peds < 0:
        raise ValueError("peds: must be >= 0")
    rng = scenario_rng("corridor", peds, seed)
    half = width / 2.0
    x_range = (-3.0, length + 3.0)

    def heading_of(r: np.random.Generator) -> float:
        u = r.random()
        if u < 0.5:
            return math.pi + float(r.normal(0, 0.1))
        if u < 0.89:
            return float(r.normal(0, 0.1))
        side = 1.0 if r.random() < 0.5 else -1.0
        base = 0.0 if r.random() < 0.5 else math.pi
        return base + side * float(r.uniform(math.radians(30), math.radians(60)))

    def place(r: np.random.Generator, off: np.ndarray) -> np.ndarray:
        wy = float(np.max(np.abs(off[:, 1]))) + 0.35
        lim = max(0.0, half - wy)
        while True:
            x = float(r.uniform(*x_range))
            if abs(x - 1.0) > 2.5 + float(np.max(np.abs(off[:, 0]))):
                return np.array([x, float(r.uniform(-lim, lim))])

    def speed_of(ang: float) -> tuple[float, float]:
        with_robot = with_speed_range is not None and math.cos(ang) > math.cos(math.radians(25))
        return with_speed_range if with_robot else speed_range

    sizes = _group_sizes(peds, rng)
    crowd = _linear_groups(sizes, rng, params, place, heading_of, 0.10, x_range,
                           (-half, half), True, speed_range, speed_of) \
        if peds else _empty_linear(x_range, half)
    walls = np.array([[[x_range[0], -half], [x_range[1], -half]],
                      [[x_range[0], half], [x_range[1], half]]])
    return Scenario("corridor", seed, peds, [1.0, 0.0], [length - 1.0, 0.0], 0.0, walls,
                    time_limit, crowd)


def _empty_linear(x_range, half) -> LinearCrowd:
    z = np.zeros((0, 2))
    return LinearCrowd(np.zeros(0, int), np.zeros(0, int), z, z, z, np.zeros(0), (),
                       tuple(x_range), (-half, half), True)


def open_field(groups: int, seed: int, params: CometParams | None = None,
               size: float = 40.0, time_limit: float = 80.0) -> Scenario:
    """The paper's first experiment (Fig. 4): ``groups`` moving groups of 2-5 members.

    An open square of side ``size`` (wrapping around in both axes); the robot crosses it
    from ``(-12, 0)`` to ``(12, 0)``; groups walk in uniformly random directions at
    0.6-1.3 m/s. ``peds`` (the report's crowd size) is the number of groups, as in the paper.
    """
    params = CometParams() if params is None else params
    rng = scenario_rng("open", groups, seed)
    h = size / 2.0
    start = np.array([-12.0, 0.0])

    def place(r: np.random.Generator, off: np.ndarray) -> np.ndarray:
        while True:
            c = r.uniform(-h, h, 2)
            if np.min(np.linalg.norm(c + off - start, axis=1)) > 2.5:
                return c

    sizes = [int(rng.integers(2, 6)) for _ in range(groups)]
    crowd = _linear_groups(sizes, rng, params, place,
                           lambda r: float(r.uniform(-math.pi, math.pi)), 0.0, (-h, h),
                           (-h, h), False)
    return Scenario("open", seed, groups, start, [12.0, 0.0], 0.0, np.zeros((0, 2, 2)),
                    time_limit, crowd)


def wall_of_people(members: int = 4, spacing: float = 1.3, x: float = 7.0,
                   cohesion: float = 1.5, walking: float = 0.0, length: float = 14.0,
                   width: float = 5.0, time_limit: float = 40.0) -> Scenario:
    """A corridor blocked by one group standing (or walking at ``walking`` m/s towards the
    robot) side by side across it: the sanity case of a wall of people.

    With the default spacing the gaps between members are wide enough for the robot's body but
    not for DWA's social margin.
    """
    off = _line_abreast(members, spacing, np.array([-1.0, 0.0]))
    half = width / 2.0
    level = "low" if cohesion < CometParams().tau_low else "high"
    crowd = LinearCrowd(np.arange(1, members + 1), np.zeros(members, int), off,
                        np.array([[x, 0.0]]), np.array([[-walking, 0.0]]),
                        np.array([cohesion]), (level,), (-1e3, 1e3), (-half, half), True)
    walls = np.array([[[-3.0, -half], [length + 3, -half]],
                      [[-3.0, half], [length + 3, half]]])
    return Scenario("wall", 0, members, [1.0, 0.0], [length - 1.0, 0.0], 0.0, walls,
                    time_limit, crowd)


#: Goals of the reactive crowds lie this far beyond the corridor's ends (m), re-entry points
#: one metre farther out, so that people re-entering do not appear among the arrivals.
GOAL_BEYOND = 4.0


def _walkers(peds: int, seed: int, params: CometParams | None, length: float, width: float,
             time_limit: float) -> tuple[Scenario, dict[str, Any]]:
    """The corridor's crowd as people walking to goals (the reactive scenarios' start).

    Each group walks to the far end of the corridor in its initial direction (goals
    ``GOAL_BEYOND`` beyond the end, at each member's lateral position, kept 0.5 m off the
    walls); standing people stay where they are. A group re-enters (``entry``) one metre
    beyond the other end, in its initial formation and lateral place.
    """
    base = corridor(peds, seed, params, length, width, time_limit)
    lc = base.crowd
    P = lc.centre[lc.group] + lc.offset
    V = lc.velocity[lc.group]
    goal = P.copy()
    entry = P.copy()
    groups, coh, lev = [], [], []
    for g in range(lc.centre.shape[0]):
        m = lc.group == g
        ids = tuple(int(i) for i in lc.ids[m])
        if len(ids) >= 2:
            groups.append(ids)
            coh.append(float(lc.cohesion[g]))
            lev.append(lc.level[g])
        vx, vy = lc.velocity[g]
        if abs(vx) < 1e-9 and abs(vy) < 1e-9:
            continue                                  # standing people stay (goal = place)
        forward = vx >= 0
        gx = length + GOAL_BEYOND if forward else -GOAL_BEYOND
        goal[m, 0] = gx
        goal[m, 1] = np.clip(P[m, 1], -width / 2 + 0.5, width / 2 - 0.5)
        ex = -GOAL_BEYOND - 1.0 if forward else length + GOAL_BEYOND + 1.0
        entry[m, 0] = P[m, 0] + ex - float(P[m, 0].mean())
    data = {"ids": lc.ids.copy(), "position": P, "velocity": V, "goal": goal,
            "groups": tuple(groups), "cohesion": tuple(coh), "level": tuple(lev),
            "entry": entry}
    return base, data


def reactive(peds: int, seed: int, params: CometParams | None = None, length: float = 20.0,
             width: float = 8.0, time_limit: float = 60.0, orca: OrcaParams | None = None
             ) -> Scenario:
    """The corridor crowd moved by ORCA (RVO2 through ``pyrvo``; CrowdNav's crowd model).

    People are reciprocal among themselves and see the robot as an agent with its real radius
    and velocity; groups keep their formation; the walls are ORCA obstacles (see
    :class:`comet_opt.simulation.crowd.OrcaCrowdModel`). Each group walks to the far end of the
    corridor in its initial direction and, with ``orca.respawn``, re-enters at the other end.
    """
    base, data = _walkers(peds, seed, params, length, width, time_limit)
    crowd = OrcaCrowd(**data, params=OrcaParams() if orca is None else orca)
    return Scenario("reactive", seed, peds, base.start, base.goal, 0.0, base.walls,
                    time_limit, crowd)


def reactive_sfm(peds: int, seed: int, params: CometParams | None = None,
                 length: float = 20.0, width: float = 8.0, time_limit: float = 60.0,
                 social_force: SocialForceParams | None = None) -> Scenario:
    """The corridor crowd moved by ``pysocialforce`` with its group and wall forces and the
    robot as an agent with its real radius and velocity, set so that people do not overlap
    (:class:`SocialForceParams`, :class:`comet_opt.simulation.crowd.BodySocialForceCrowdModel`).
    Goals and re-entry as in :func:`reactive`."""
    base, data = _walkers(peds, seed, params, length, width, time_limit)
    sp = SocialForceParams() if social_force is None else social_force
    crowd = SocialForceCrowd(**data, params=sp)
    return Scenario("reactive-sfm", seed, peds, base.start, base.goal, 0.0, base.walls,
                    time_limit, crowd)


def replay(sequence: str, seed: int, data_dir: str | os.PathLike, duration: float = 60.0
           ) -> Scenario:
    """A recorded crowd (``eth``, ``hotel`` or ``zara01``) and a robot crossing the scene.

    The start time is the busiest of 16 candidate times drawn with ``seed``; the robot
    crosses the area the people walk in along its longer side, from a margin of 1 m inside
    one end to 1 m inside the other, at a lateral offset drawn within the middle 40 %; the
    direction is drawn too. Groups are the annotated ones (``groups.txt``).
    """
    from comet_opt.datasets import read_groups, read_obsmat

    if sequence not in REPLAY_SEQUENCES:
        raise ValueError(f"sequence: must be one of {sorted(REPLAY_SEQUENCES)}, "
                         f"got {sequence!r}")
    folder = Path(data_dir) / REPLAY_SEQUENCES[sequence]
    tr = read_obsmat(folder / "obsmat.txt")
    groups = read_groups(folder / "groups.txt")
    rng = scenario_rng(f"replay-{sequence}", 0, seed)
    t_all = tr.times[np.searchsorted(tr.frames, tr.frame)]
    lo, hi = float(tr.times[0]), float(tr.times[-1]) - duration
    cands = np.sort(rng.uniform(lo, max(lo, hi), 16))
    counts = [np.count_nonzero(np.abs(t_all - c) < 0.21) for c in cands]
    t0 = float(cands[int(np.argmax(counts))])
    sel = (t_all >= t0 - 0.8) & (t_all <= t0 + duration + 0.8)
    pos = tr.position[sel]
    q_lo, q_hi = np.percentile(tr.position, 2, axis=0), np.percentile(tr.position, 98, axis=0)
    axis = int(np.argmax(q_hi - q_lo))
    other = 1 - axis
    lateral = q_lo[other] + (q_hi[other] - q_lo[other]) * float(rng.uniform(0.3, 0.7))
    a, b = q_lo[axis] + 1.0, q_hi[axis] - 1.0
    if rng.random() < 0.5:
        a, b = b, a
    start, goal = np.zeros(2), np.zeros(2)
    start[axis], goal[axis] = a, b
    start[other] = goal[other] = lateral
    heading = math.atan2(*(goal - start)[::-1])
    ids = set(np.unique(tr.pid[sel]).tolist())
    crowd = ReplayCrowd(sequence, t0, t_all[sel] - t0, tr.pid[sel].copy(), pos.copy(),
                        tr.velocity[sel].copy(),
                        tuple(g for g in groups if sum(i in ids for i in g) >= 2))
    return Scenario("replay", seed, len(ids), start, goal, heading, np.zeros((0, 2, 2)),
                    duration, crowd)


def make_scenario(name: str, size: int, seed: int, params: CometParams | None = None,
                  data_dir: str | os.PathLike | None = None, sequence: str = "eth"
                  ) -> Scenario:
    """Scenario ``name`` (one of :data:`SCENARIOS`) with crowd size ``size`` and ``seed``.

    For ``replay`` the crowd size is ignored (the recording decides) and ``sequence`` and
    ``data_dir`` select the data.
    """
    if name == "corridor":
        return corridor(size, seed, params)
    if name == "open":
        return open_field(size, seed, params)
    if name == "reactive":
        return reactive(size, seed, params)
    if name == "reactive-sfm":
        return reactive_sfm(size, seed, params)
    if name == "replay":
        if data_dir is None:
            raise ValueError("data_dir: the replay scenario needs the data directory")
        return replay(sequence, seed, data_dir)
    raise ValueError(f"scenario: must be one of {SCENARIOS}, got {name!r}")
