"""Readers for the JSON contracts of SPEC §6; every error names the offending field."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from .errors import InputError, ParamsError, ProblemError
from .params import CometParams
from .problem import DeviationProblem, Zone
from .types import Face, Person, RobotState

__all__ = ["InputError", "load_json", "parse_deviation_problem", "parse_scene"]


def load_json(path: str | Path) -> Any:
    """Read a JSON file (``-`` for standard input)."""
    import sys

    try:
        text = sys.stdin.read() if str(path) == "-" else Path(path).read_text()
    except OSError as exc:
        raise InputError(f"{path}: cannot read ({exc.strerror})") from None
    try:
        return json.loads(text, parse_constant=lambda c: float(c))
    except json.JSONDecodeError as exc:
        raise InputError(f"{path}: not valid JSON ({exc.msg} at line {exc.lineno})") from None


def _obj(data: Any, name: str) -> dict:
    if not isinstance(data, dict):
        raise InputError(f"{name}: expected an object")
    return data


def _num(data: dict, key: str, name: str, default: Any = ...) -> float:
    if key not in data:
        if default is ...:
            raise InputError(f"{name}: missing")
        return default
    v = data[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise InputError(f"{name}: expected a finite number, got {v!r}")
    return float(v)


def _vec(data: dict, key: str, name: str, size: int = 2) -> np.ndarray:
    if key not in data:
        raise InputError(f"{name}: missing")
    v = data[key]
    if not isinstance(v, list) or len(v) != size or any(
            isinstance(x, bool) or not isinstance(x, (int, float)) for x in v):
        raise InputError(f"{name}: expected {size} numbers")
    a = np.asarray(v, dtype=float)
    if not np.all(np.isfinite(a)):
        raise InputError(f"{name}: values must be finite")
    return a


def parse_deviation_problem(data: Any) -> DeviationProblem:
    """``{"robot": {...}, "horizon": .., "zones": [...], "constraint"?, ...}`` (SPEC §6)."""
    data = _obj(data, "problem")
    robot = _obj(data.get("robot"), "robot")
    c = _vec(robot, "position", "robot.position")
    v = _vec(robot, "velocity", "robot.velocity")
    if float(np.hypot(*v)) == 0.0:
        raise InputError("robot.velocity: must be non-zero")
    g = _vec(robot, "goal", "robot.goal")
    h = _num(data, "horizon", "horizon")
    if h <= 0:
        raise InputError("horizon: must be > 0")
    zones_raw = data.get("zones", [])
    if not isinstance(zones_raw, list):
        raise InputError("zones: expected a list")
    zones = []
    for k, zr in enumerate(zones_raw):
        zr = _obj(zr, f"zones[{k}]")
        poly = zr.get("polygon")
        if not isinstance(poly, list) or len(poly) < 1:
            raise InputError(f"zones[{k}].polygon: expected a list of at least one [x, y]")
        for i, pt in enumerate(poly):
            if not isinstance(pt, list) or len(pt) != 2 or any(
                    isinstance(x, bool) or not isinstance(x, (int, float))
                    or not math.isfinite(x) for x in pt):
                raise InputError(f"zones[{k}].polygon[{i}]: expected two finite numbers")
        coh = zr.get("cohesion")
        if coh is not None and (isinstance(coh, bool) or not isinstance(coh, (int, float))
                                or not math.isfinite(coh)):
            raise InputError(f"zones[{k}].cohesion: expected a finite number or null")
        zones.append(Zone(np.asarray(poly, float), coh))
    constraint = data.get("constraint")
    if constraint is None:
        constraint = "endpoint"
    if constraint not in ("endpoint", "path"):
        raise InputError(f"constraint: must be 'endpoint' or 'path', got {constraint!r}")
    cap = data.get("fallback_max_cohesion")
    if cap is None:
        cap = math.inf
    elif isinstance(cap, bool) or not isinstance(cap, (int, float)) or math.isnan(cap):
        raise InputError("fallback_max_cohesion: expected a number or null")
    try:
        return DeviationProblem(c, v, g, h, tuple(zones), constraint, float(cap))
    except ProblemError as exc:
        raise InputError(str(exc)) from None


def parse_scene(data: Any) -> tuple[RobotState, list[Person], CometParams]:
    """The scene contract of SPEC §6: robot, people (with optional faces), params."""
    data = _obj(data, "scene")
    robot = _obj(data.get("robot"), "robot")
    pos = _vec(robot, "position", "robot.position")
    heading = _num(robot, "heading", "robot.heading", None)
    vel = _vec(robot, "velocity", "robot.velocity")
    if float(np.hypot(*vel)) == 0.0:
        raise InputError("robot.velocity: must be non-zero")
    goal = _vec(robot, "goal", "robot.goal")
    if heading is None:
        heading = math.atan2(vel[1], vel[0])
    people_raw = data.get("people", [])
    if not isinstance(people_raw, list):
        raise InputError("people: expected a list")
    people, seen = [], set()
    for k, pr in enumerate(people_raw):
        pr = _obj(pr, f"people[{k}]")
        pid = pr.get("id")
        if isinstance(pid, bool) or not isinstance(pid, int):
            raise InputError(f"people[{k}].id: expected an integer")
        if pid in seen:
            raise InputError(f"people[{k}].id: duplicate id {pid}")
        seen.add(pid)
        p = _vec(pr, "position", f"people[{k}].position")
        v = _vec(pr, "velocity", f"people[{k}].velocity")
        face = None
        if pr.get("face") is not None:
            fr = _obj(pr["face"], f"people[{k}].face")
            fp = _vec(fr, "position", f"people[{k}].face.position", 3)
            fo = _vec(fr, "orientation", f"people[{k}].face.orientation", 3)
            if float(np.linalg.norm(fo)) == 0.0:
                raise InputError(f"people[{k}].face.orientation: must be non-zero")
            face = Face(fp, fo)
        people.append(Person(pid, p, v, face))
    try:
        params = CometParams.from_mapping(data.get("params"))
    except ParamsError as exc:
        raise InputError(str(exc)) from None
    return RobotState(pos, heading, vel, goal), people, params
