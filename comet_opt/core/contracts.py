"""Readers for the JSON contracts of SPEC §6: strict, bounded, every error names the field.

Input is read with a size cap and a nesting cap (:func:`load_json`); every object's keys are
checked (an unknown key is an error naming it and the closest valid key: a misspelt
``"constrant"`` is never silently ignored); every number must be finite and within the
physical bounds of :data:`LIMITS` (documented in docs/method.md, "Input limits"). Errors are
:class:`~comet_opt.core.errors.InputError` with a one-line message that starts with the field.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .errors import InputError, ParamsError, ProblemError
from .files import read_bounded
from .params import CONSTRAINT_MODES, CometParams, _show, _show_key, did_you_mean
from .problem import ZONE_KINDS, DeviationProblem, Zone
from .types import Face, Person, RobotState

__all__ = ["InputError", "Limits", "LIMITS", "load_json", "loads_json",
           "parse_deviation_problem", "parse_scene"]


@dataclass(frozen=True)
class Limits:
    """Bounds on the JSON inputs (SPEC §6 contracts); each is checked with the field named.

    Attributes
    ----------
    max_bytes : int
        Size of an input file (16 MiB).
    max_depth : int
        Nesting depth of arrays and objects (the contracts need 5).
    max_coordinate : float
        ``|x|``, ``|y|`` (and a face's ``z``) of every position, goal and vertex (m).
    max_speed : float
        Speed of the robot and of every person (m/s).
    min_robot_speed : float
        The robot's speed must be at least this (m/s): its circle has a radius.
    max_horizon : float
        ``horizon`` (s).
    max_zones, max_vertices, max_total_vertices : int
        Zones per problem, points per polygon, points per problem (as given).
    max_total_edges : int
        Edges of the zones' convex hulls in all: the exact solver's work and memory grow with
        edges times cut angles (about 4 s and 0.8 GB at the limit, path mode, 2 busy cores).
    max_people : int
        People per scene.
    max_cohesion : float
        ``|cohesion|``.
    max_id : int
        ``|id|`` of a person (a 64-bit integer).
    """

    max_bytes: int = 16 * 2**20
    max_depth: int = 32
    max_coordinate: float = 1e7
    max_speed: float = 10.0
    min_robot_speed: float = 1e-6
    max_horizon: float = 60.0
    max_zones: int = 1_000
    max_vertices: int = 10_000
    max_total_vertices: int = 100_000
    max_total_edges: int = 5_000
    max_people: int = 10_000
    max_cohesion: float = 1e6
    max_id: int = 2**63 - 1


LIMITS = Limits()

PROBLEM_KEYS = ("robot", "horizon", "zones", "constraint", "fallback_max_cohesion")
PROBLEM_ROBOT_KEYS = ("position", "velocity", "goal")
ZONE_KEYS = ("polygon", "cohesion", "kind", "members")
#: ``name`` and ``proposition1`` are annotations that ``comet-opt verify`` and ``prop1`` write
#: into the scenes they save; they are read and ignored.
SCENE_KEYS = ("robot", "people", "params", "name", "proposition1")
SCENE_ROBOT_KEYS = ("position", "heading", "velocity", "goal")
PERSON_KEYS = ("id", "position", "velocity", "face")
FACE_KEYS = ("position", "orientation")


# -- reading ---------------------------------------------------------------------------------
def _depth_ok(data: Any, limit: int) -> bool:
    """True when ``data`` nests at most ``limit`` arrays/objects deep (iterative)."""
    stack = [(data, 1)]
    while stack:
        obj, d = stack.pop()
        if isinstance(obj, dict):
            children = obj.values()
        elif isinstance(obj, list):
            children = obj
        else:
            continue
        if d > limit:
            return False
        stack.extend((c, d + 1) for c in children if isinstance(c, (dict, list)))
    return True


def loads_json(data: bytes | str, source: str = "input", limits: Limits = LIMITS) -> Any:
    """Parse JSON text (bytes must be UTF-8) under the nesting cap; errors name ``source``."""
    if isinstance(data, bytes):
        try:
            text = data.decode("utf-8-sig")
        except UnicodeDecodeError as exc:
            raise InputError(f"{source}: not UTF-8 text (invalid byte at offset "
                             f"{exc.start})") from None
    else:
        text = data
    try:
        value = json.loads(text, parse_constant=float)
    except json.JSONDecodeError as exc:
        raise InputError(f"{source}: not valid JSON ({exc.msg} at line {exc.lineno} "
                         f"column {exc.colno})") from None
    except RecursionError:
        raise InputError(f"{source}: nested more than {limits.max_depth} levels deep") from None
    except ValueError as exc:          # an integer beyond Python's digit limit
        raise InputError(f"{source}: not valid JSON ({_first_line(exc)})") from None
    if not _depth_ok(value, limits.max_depth):
        raise InputError(f"{source}: nested more than {limits.max_depth} levels deep")
    return value


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0][:120] if text else type(exc).__name__


def load_json(path: str | Path, limits: Limits = LIMITS) -> Any:
    """Read a JSON file (``-`` for standard input) of at most ``limits.max_bytes``."""
    return loads_json(read_bounded(path, limits.max_bytes), str(path), limits)


# -- field checks ----------------------------------------------------------------------------
def _field(prefix: str, key: str) -> str:
    return f"{prefix}.{key}" if prefix else key


def _obj(data: Any, name: str, allowed: Sequence[str]) -> dict:
    """``data`` as an object whose keys are all in ``allowed``."""
    if not isinstance(data, dict):
        raise InputError(f"{name}: expected an object, got {_kind(data)}")
    prefix = "" if name in ("problem", "scene") else name
    for key in data:
        if key not in allowed:
            raise InputError(f"{_field(prefix, _show_key(key))}: unknown field"
                             f"{did_you_mean(key, allowed)}")
    return data


def _kind(value: Any) -> str:
    return {dict: "an object", list: "a list", str: "a string", bool: "a boolean",
            type(None): "null"}.get(type(value), "a number")


def _real(v: Any, name: str) -> float:
    """A JSON number as a finite float (never bool, never a too-large integer)."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise InputError(f"{name}: expected a number, got {_show(v)}")
    try:
        x = float(v)
    except OverflowError:
        raise InputError(f"{name}: out of range, got an integer of {len(str(abs(v)))} "
                         "digits") from None
    if not math.isfinite(x):
        raise InputError(f"{name}: expected a finite number, got {_show(v)}")
    return x


def _num(data: dict, key: str, name: str, lo: float, hi: float, default: Any = ...,
         open_lo: bool = False) -> float:
    if key not in data or (data[key] is None and default is not ...):
        if default is ...:
            raise InputError(f"{name}: missing")
        return default
    x = _real(data[key], name)
    if (x <= lo if open_lo else x < lo) or x > hi:
        raise InputError(f"{name}: must be in {'(' if open_lo else '['}{lo:g}, {hi:g}], "
                         f"got {_show(data[key])}")
    return x


def _vec(data: dict, key: str, name: str, size: int = 2,
         bound: float = LIMITS.max_coordinate) -> np.ndarray:
    if key not in data:
        raise InputError(f"{name}: missing")
    v = data[key]
    if not isinstance(v, list) or len(v) != size:
        raise InputError(f"{name}: expected {size} numbers")
    if all(type(x) is float and -bound <= x <= bound for x in v):   # the common case, fast
        return np.array(v)
    out = np.empty(size)
    for i, x in enumerate(v):
        out[i] = _real(x, f"{name}[{i}]")
        if abs(out[i]) > bound:
            raise InputError(f"{name}[{i}]: must be within +-{bound:g}, got {_show(x)}")
    return out


def _speed(v: np.ndarray, name: str, limits: Limits, robot: bool = False) -> np.ndarray:
    s = float(np.hypot(v[0], v[1]))
    if robot and s == 0.0:
        raise InputError(f"{name}: must be non-zero")
    if robot and s < limits.min_robot_speed:
        raise InputError(f"{name}: speed {s:g} m/s is below the limit of "
                         f"{limits.min_robot_speed:g} m/s")
    if s > limits.max_speed:
        raise InputError(f"{name}: speed {s:.6g} m/s is above the limit of "
                         f"{limits.max_speed:g} m/s")
    return v


def _list(data: dict, key: str, name: str, limit: int, what: str) -> list:
    v = data.get(key, [])
    if v is None:
        v = []
    if not isinstance(v, list):
        raise InputError(f"{name}: expected a list, got {_kind(v)}")
    if len(v) > limit:
        raise InputError(f"{name}: {len(v)} {what}, more than the limit of {limit}")
    return v


def _integer(v: Any, name: str, limit: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise InputError(f"{name}: expected an integer, got {_show(v)}")
    if abs(v) > limit:
        raise InputError(f"{name}: must be within +-{limit}, got {_show(v)}")
    return v


def _polygon(poly: Any, name: str, limits: Limits) -> np.ndarray:
    if not isinstance(poly, list) or len(poly) < 1:
        raise InputError(f"{name}: expected a list of at least one [x, y]")
    if len(poly) > limits.max_vertices:
        raise InputError(f"{name}: {len(poly)} vertices, more than the limit of "
                         f"{limits.max_vertices}")
    out = np.empty((len(poly), 2))
    m = limits.max_coordinate
    for i, pt in enumerate(poly):
        if not isinstance(pt, list) or len(pt) != 2:
            raise InputError(f"{name}[{i}]: expected two finite numbers")
        for j in (0, 1):
            x = pt[j]
            if type(x) is float and -m <= x <= m:        # the common case, fast
                out[i, j] = x
                continue
            if isinstance(x, bool) or not isinstance(x, (int, float)):
                raise InputError(f"{name}[{i}]: expected two finite numbers")
            out[i, j] = _real(x, f"{name}[{i}]")
            if abs(out[i, j]) > m:
                raise InputError(f"{name}[{i}]: must be within +-{m:g}, got {_show(x)}")
    return out


def _zone(zr: Any, k: int, limits: Limits) -> Zone:
    name = f"zones[{k}]"
    zr = _obj(zr, name, ZONE_KEYS)
    poly = _polygon(zr.get("polygon"), f"{name}.polygon", limits)
    coh = zr.get("cohesion")
    if coh is not None:
        if isinstance(coh, bool) or not isinstance(coh, (int, float)):
            raise InputError(f"{name}.cohesion: expected a finite number or null")
        coh = _num(zr, "cohesion", f"{name}.cohesion", -limits.max_cohesion,
                   limits.max_cohesion)
    kind = zr.get("kind")
    if kind is not None and kind not in ZONE_KINDS:
        raise InputError(f"{name}.kind: must be one of {', '.join(ZONE_KINDS)}, "
                         f"got {_show(kind)}")
    members = zr.get("members")
    if members is None:
        members = []
    if not isinstance(members, list) or len(members) > limits.max_people:
        raise InputError(f"{name}.members: expected a list of at most {limits.max_people} ids")
    ids = tuple(_integer(m, f"{name}.members[{i}]", limits.max_id)
                for i, m in enumerate(members))
    try:
        return Zone(poly, coh, kind or "", ids)
    except ProblemError as exc:
        raise InputError(f"{name}.{exc}") from None


# -- the contracts ---------------------------------------------------------------------------
def parse_deviation_problem(data: Any, limits: Limits = LIMITS) -> DeviationProblem:
    """``{"robot": {...}, "horizon": .., "zones": [...], "constraint"?, ...}`` (SPEC §6)."""
    data = _obj(data, "problem", PROBLEM_KEYS)
    if "robot" not in data:
        raise InputError("robot: missing")
    robot = _obj(data["robot"], "robot", PROBLEM_ROBOT_KEYS)
    c = _vec(robot, "position", "robot.position")
    v = _speed(_vec(robot, "velocity", "robot.velocity", bound=math.inf), "robot.velocity",
               limits, True)
    g = _vec(robot, "goal", "robot.goal")
    h = _num(data, "horizon", "horizon", 0.0, limits.max_horizon, open_lo=True)
    zones_raw = _list(data, "zones", "zones", limits.max_zones, "zones")
    total = sum(len(z["polygon"]) for z in zones_raw
                if isinstance(z, dict) and isinstance(z.get("polygon"), list))
    if total > limits.max_total_vertices:
        raise InputError(f"zones: {total} vertices in all, more than the limit of "
                         f"{limits.max_total_vertices}")
    zones = [_zone(zr, k, limits) for k, zr in enumerate(zones_raw)]
    edges = sum(z.A.shape[0] for z in zones)
    if edges > limits.max_total_edges:
        raise InputError(f"zones: {edges} edges of convex hulls in all, more than the limit of "
                         f"{limits.max_total_edges}")
    constraint = data.get("constraint")
    if constraint is None:
        constraint = "endpoint"
    if constraint not in CONSTRAINT_MODES:
        raise InputError(f"constraint: must be 'endpoint' or 'path', got {_show(constraint)}")
    cap = data.get("fallback_max_cohesion")
    if cap is None:
        cap = math.inf
    elif isinstance(cap, bool) or not isinstance(cap, (int, float)):
        raise InputError("fallback_max_cohesion: expected a number or null")
    else:
        try:
            cap = float(cap)
        except OverflowError:
            cap = math.inf if cap > 0 else -math.inf     # an integer beyond every cohesion
        if math.isnan(cap):
            raise InputError("fallback_max_cohesion: expected a number or null")
    try:
        return DeviationProblem(c, v, g, h, tuple(zones), constraint, cap)
    except ProblemError as exc:
        raise InputError(str(exc)) from None


def _person(pr: Any, k: int, limits: Limits) -> Person:
    name = f"people[{k}]"
    pr = _obj(pr, name, PERSON_KEYS)
    if "id" not in pr:
        raise InputError(f"{name}.id: missing")
    pid = _integer(pr["id"], f"{name}.id", limits.max_id)
    p = _vec(pr, "position", f"{name}.position")
    v = _speed(_vec(pr, "velocity", f"{name}.velocity", bound=math.inf), f"{name}.velocity",
               limits)
    face = None
    if pr.get("face") is not None:
        fr = _obj(pr["face"], f"{name}.face", FACE_KEYS)
        fp = _vec(fr, "position", f"{name}.face.position", 3)
        fo = _vec(fr, "orientation", f"{name}.face.orientation", 3)
        if float(np.max(np.abs(fo))) < 1e-9:
            raise InputError(f"{name}.face.orientation: must be non-zero")
        face = Face(fp, fo)
    return Person(pid, p, v, face)


def parse_scene(data: Any, limits: Limits = LIMITS
                ) -> tuple[RobotState, list[Person], CometParams]:
    """The scene contract of SPEC §6: robot, people (with optional faces), params."""
    data = _obj(data, "scene", SCENE_KEYS)
    if "robot" not in data:
        raise InputError("robot: missing")
    robot = _obj(data["robot"], "robot", SCENE_ROBOT_KEYS)
    pos = _vec(robot, "position", "robot.position")
    heading = _num(robot, "heading", "robot.heading", -1e6, 1e6, None)
    vel = _speed(_vec(robot, "velocity", "robot.velocity", bound=math.inf), "robot.velocity",
                 limits, True)
    goal = _vec(robot, "goal", "robot.goal")
    if heading is None:
        heading = math.atan2(vel[1], vel[0])
    people_raw = _list(data, "people", "people", limits.max_people, "people")
    people, seen = [], set()
    for k, pr in enumerate(people_raw):
        person = _person(pr, k, limits)
        if person.id in seen:
            raise InputError(f"people[{k}].id: duplicate id {person.id}")
        seen.add(person.id)
        people.append(person)
    try:
        params = CometParams.from_mapping(data.get("params"))
    except ParamsError as exc:
        raise InputError(str(exc)) from None
    return RobotState(pos, heading, vel, goal), people, params
