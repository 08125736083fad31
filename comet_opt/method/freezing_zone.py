"""Potentially freezing people and groups, prediction and freezing zones (SPEC §4-5).

Frozone's rules are applied in the robot frame (x forward, y left): a person (or a group's
centroid with its mean velocity) inside the sensing box ``x_min < x < x_max``, ``|y| < y_max`` is
potentially freezing when it crosses from the left (``y > 0``, ``theta in [-135, -45] deg``), from
the right (``y < 0``, ``theta in [45, 135] deg``), comes head-on (``|y| < 0.5``,
``|theta| >= 150 deg``) or stands still (SPEC §4 [choice]).

Zones are inflated by ``inflation`` as the Minkowski sum with a regular ``inflation_sides``-gon
that circumscribes the circle of that radius, vertices at ``(2k+1) pi / m`` (SPEC §5).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from comet_opt.core.errors import InputError
from comet_opt.core.params import CometParams, check_params
from comet_opt.core.problem import Zone, inflate, inflation_polygon
from comet_opt.core.types import Group, Person, RobotState, check_people, check_robot

__all__ = ["to_robot_frame", "rotate_to_robot_frame", "freezing_rule", "in_sensing_box",
           "potentially_freezing_people", "group_is_potentially_freezing",
           "predict_group", "predict_people", "inflation_polygon", "inflate", "group_zone",
           "frozone_zone"]

_D = math.pi / 180.0


def rotate_to_robot_frame(vectors: np.ndarray, heading: float) -> np.ndarray:
    """Rotate world-frame vectors by ``-heading`` (no translation)."""
    V = np.asarray(vectors, float).reshape(-1, 2)
    c, s = math.cos(heading), math.sin(heading)
    return np.stack([c * V[:, 0] + s * V[:, 1], -s * V[:, 0] + c * V[:, 1]], axis=1)


def to_robot_frame(points: np.ndarray, robot: RobotState) -> np.ndarray:
    """World points to the robot frame (x forward along the heading, y left)."""
    return rotate_to_robot_frame(np.asarray(points, float).reshape(-1, 2) - robot.position,
                                 robot.heading)


def in_sensing_box(xy: np.ndarray, params: CometParams) -> np.ndarray:
    """Boolean per robot-frame point: inside the open sensing box (SPEC §4)."""
    xy = np.asarray(xy, float).reshape(-1, 2)
    return (xy[:, 0] > params.sensing_x_min) & (xy[:, 0] < params.sensing_x_max) & \
        (np.abs(xy[:, 1]) < params.sensing_y_max)


def freezing_rule(y: float, theta: float, speed: float, params: CometParams) -> bool:
    """Frozone's direction rules plus the static rule (SPEC §4), robot frame.

    ``theta`` is the walking direction in the robot frame (rad), ``speed`` in m/s.
    """
    if speed < params.static_speed:
        return True
    if y > 0 and -135 * _D <= theta <= -45 * _D:
        return True
    if y < 0 and 45 * _D <= theta <= 135 * _D:
        return True
    return abs(y) < 0.5 and abs(theta) >= 150 * _D


def potentially_freezing_people(robot: RobotState, people: Sequence[Person],
                                params: CometParams) -> list[Person]:
    """People inside the sensing box who satisfy a freezing rule (Frozone)."""
    robot, people, params = check_robot(robot), check_people(people), check_params(params)
    if not people:
        return []
    P = to_robot_frame(np.array([p.position for p in people]), robot)
    V = rotate_to_robot_frame(np.array([p.velocity for p in people]), robot.heading)
    inside = in_sensing_box(P, params)
    out = []
    for k, person in enumerate(people):
        if not inside[k]:
            continue
        theta = math.atan2(V[k, 1], V[k, 0])
        if freezing_rule(P[k, 1], theta, float(np.hypot(*V[k])), params):
            out.append(person)
    return out


def group_is_potentially_freezing(robot: RobotState, group: Group, params: CometParams) -> bool:
    """CoMet Definition V.1: the rules on the centroid's ``y`` and the mean velocity, with at
    least one member inside the sensing box (SPEC §4).
    """
    P = to_robot_frame(group.positions, robot)
    if not in_sensing_box(P, params).any():
        return False
    y = float(to_robot_frame(group.centroid, robot)[0, 1])
    v = rotate_to_robot_frame(group.mean_velocity, robot.heading)[0]
    return freezing_rule(y, math.atan2(v[1], v[0]), float(np.hypot(*v)), params)


def predict_group(group: Group, t_h: float) -> np.ndarray:
    """Eq. 13 (CoMet): every member moves with the group's mean velocity for ``t_h``."""
    return group.positions + group.mean_velocity * t_h


def predict_people(people: Sequence[Person], t_h: float) -> np.ndarray:
    """Frozone: each person moves with their own velocity for ``t_h``."""
    return np.array([p.position + p.velocity * t_h for p in people]).reshape(-1, 2)


def group_zone(group: Group, params: CometParams, cohesion: float | None = None) -> Zone:
    """Eq. 14: the inflated convex hull of the group's predicted member positions.

    A group (two or more members) with a cohesion is a ``group`` zone, anyone else an
    ``individual`` zone; the zone moves with the group's mean velocity ``v_avg`` (eq. 13).
    """
    if not isinstance(group, Group):
        raise InputError(f"group: expected a Group, got {type(group).__name__}")
    params = check_params(params)
    kind = "group" if cohesion is not None else "individual"
    return inflate(predict_group(group, params.t_h), params, cohesion, kind, group.ids,
                   group.mean_velocity)


def frozone_zone(pf_people: Sequence[Person], params: CometParams) -> Zone | None:
    """Eq. 1: the inflated hull of all potentially freezing people's predicted positions."""
    if not pf_people:
        return None
    return inflate(predict_people(pf_people, params.t_h), params, None, "frozone",
                   [p.id for p in pf_people])
