"""What to draw for one planning step, free of ROS: the one marker builder.

:func:`scene_markers` turns the :class:`~comet_opt.method.scene.ScenePlan` a planner acted on
(``planner.scene``, never a plan recomputed for drawing) into plain :class:`MarkerSpec`
records. Two writers turn the same records into messages: the ROS node
(``comet_opt_ros.conversions.marker_array``, rclpy ``visualization_msgs/MarkerArray``) and the
MCAP recorder (:mod:`comet_opt.evaluation.recording`, the same message as a dict), so what RViz,
Foxglove and a recording show is the same picture of the same plan.

Namespaces (``ns``), all points in the world (``odom``) frame:

- ``groups``: each group's members as spheres, coloured by cohesion level (SPEC §3; green low,
  amber medium, red high, grey an individual);
- ``pfz``: every zone of the deviation problem as a closed line strip: a group's zone in its
  level's colour (the fallback zone thicker), an individual's grey, walls dark grey and thin
  (the two ``cone`` zones of the deviation limit are not drawn);
- ``frozone``: Frozone's PFZ (eq. 1), only for a Frozone planner;
- ``target``: the chosen target ``p(phi)`` (SPEC §6) as a sphere, and ``deviation``: an arrow
  from the robot to it (not drawn when the method is ``infeasible``);
- ``trajectory``: the planned or predicted path (:func:`command_arc`: the arc of the command);
- ``walls``: the scene's static wall segments, when given.

:func:`marker_messages` writes the records as ``visualization_msgs/Marker`` fields (plain
dicts with the message's field names), the one mapping both writers use.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from comet_opt.method.scene import ScenePlan

__all__ = ["MarkerSpec", "LEVEL_COLOURS", "MARKER_KINDS", "MARKER_TYPES", "ADD", "DELETEALL",
           "scene_markers", "deviation_target", "command_arc", "marker_messages", "ros_time"]

#: RGBA per cohesion level (SPEC §3): low green (passable), medium amber, high red;
#: ``None`` (an individual) grey.
LEVEL_COLOURS: Mapping[str | None, tuple[float, float, float, float]] = MappingProxyType({
    "low": (0.1, 0.8, 0.2, 0.9),
    "medium": (1.0, 0.65, 0.0, 0.9),
    "high": (0.9, 0.1, 0.1, 0.9),
    None: (0.6, 0.6, 0.6, 0.9),
})
_STATIC_COLOUR = (0.35, 0.35, 0.35, 0.7)        # walls and the deviation cone's limits
_FROZONE_COLOUR = (0.6, 0.2, 0.8, 0.9)
_PATH_COLOUR = (0.1, 0.4, 1.0, 1.0)
#: The marker shapes used and their ``visualization_msgs/Marker`` type constants.
MARKER_TYPES: Mapping[str, int] = MappingProxyType({"arrow": 0, "line_strip": 4,
                                                   "sphere_list": 7})
MARKER_KINDS = tuple(MARKER_TYPES)
#: ``visualization_msgs/Marker`` actions.
ADD, DELETEALL = 0, 3


@dataclass(frozen=True)
class MarkerSpec:
    """One marker, independent of any message library.

    Attributes
    ----------
    ns, id : str, int
        Namespace and id (a marker is replaced by the next one with the same pair).
    kind : str
        One of :data:`MARKER_KINDS`.
    points : ndarray (k, 2)
        World-frame points (m): the spheres, the strip's vertices, or the arrow's tail and head.
    scale : float
        Sphere diameter or line width (m); an arrow's shaft diameter.
    rgba : tuple of 4 floats
        Colour in [0, 1].
    """

    ns: str
    id: int
    kind: str
    points: np.ndarray
    scale: float
    rgba: tuple[float, float, float, float]

    def __post_init__(self) -> None:
        if self.kind not in MARKER_KINDS:
            raise ValueError(f"kind: must be one of {', '.join(MARKER_KINDS)}, got {self.kind!r}")
        pts = np.asarray(self.points, dtype=float).reshape(-1, 2)
        pts.setflags(write=False)
        object.__setattr__(self, "points", pts)


def deviation_target(scene: ScenePlan, method: str = "comet") -> np.ndarray | None:
    """The target ``p(phi) = c + R(phi) v_rob t_h`` (SPEC §6) of the method's deviation, or
    None when it has none (``infeasible``)."""
    if method == "frozone":
        phi = scene.frozone.phi
        if phi is None:
            return None
        c, s = math.cos(phi), math.sin(phi)
        v = np.asarray(scene.robot.velocity, float)
        return scene.robot.position + scene.params.t_h * np.array([c * v[0] - s * v[1],
                                                                    s * v[0] + c * v[1]])
    res = scene.comet
    return None if res.target is None else np.asarray(res.target, float)


def command_arc(x: float, y: float, heading: float, v: float, omega: float,
                horizon: float = 2.0, dt: float = 0.1) -> np.ndarray:
    """The arc a unicycle follows under a constant ``(v, omega)`` for ``horizon`` s, ``(k, 2)``."""
    t = np.arange(0.0, horizon + 1e-9, dt)
    if abs(omega) < 1e-9:
        return np.stack([x + v * t * math.cos(heading), y + v * t * math.sin(heading)], axis=1)
    th = heading + omega * t
    return np.stack([x + v / omega * (np.sin(th) - math.sin(heading)),
                     y - v / omega * (np.cos(th) - math.cos(heading))], axis=1)


def _ring(vertices: np.ndarray) -> np.ndarray:
    return np.vstack([vertices, vertices[:1]])


def scene_markers(scene: ScenePlan | None, trajectory: Sequence | np.ndarray | None = None,
                  method: str = "comet", walls: np.ndarray | None = None) -> list[MarkerSpec]:
    """The markers of one planning step (module docstring).

    Parameters
    ----------
    scene : ScenePlan or None
        The plan the planner acted on (None for planners without a deviation layer: then only
        the trajectory is drawn).
    trajectory : array_like (k, 2), optional
        The planned or predicted path.
    method : {"comet", "frozone"}
        Whose deviation drove the command (the target, the fallback zone, Frozone's PFZ).
    walls : ndarray (K, 2, 2), optional
        Static wall segments (``ns="walls"``).
    """
    if method not in ("comet", "frozone"):
        raise ValueError(f"method: must be 'comet' or 'frozone', got {method!r}")
    out: list[MarkerSpec] = []
    if scene is not None:
        zone_level: dict[int, str | None] = {}
        for k, rep in enumerate(scene.reports):
            level = rep.level if rep.is_group else None
            out.append(MarkerSpec("groups", k, "sphere_list", rep.group.positions, 0.3,
                                  LEVEL_COLOURS[level]))
            if rep.zone_index is not None:
                zone_level[rep.zone_index] = level
        fallback = scene.comet.zone \
            if method == "comet" and scene.comet.mode == "fallback" else None
        for k, zone in enumerate(scene.zones):
            if zone.kind == "cone":                 # the deviation limit: not drawn
                continue
            if zone.kind == "wall":
                width, rgba = 0.02, _STATIC_COLOUR
            else:
                width = 0.08 if k == fallback else 0.03
                rgba = LEVEL_COLOURS[zone_level.get(k)]
            out.append(MarkerSpec("pfz", k, "line_strip", _ring(zone.vertices), width, rgba))
        if method == "frozone" and scene.frozone.zone is not None:
            out.append(MarkerSpec("frozone", 0, "line_strip",
                                  _ring(scene.frozone.zone.vertices), 0.05, _FROZONE_COLOUR))
        target = deviation_target(scene, method)
        if target is not None:
            out.append(MarkerSpec("target", 0, "sphere_list", [target], 0.15, _PATH_COLOUR))
            out.append(MarkerSpec("deviation", 0, "arrow", [scene.robot.position, target],
                                  0.04, _PATH_COLOUR))
    if trajectory is not None and len(trajectory) >= 2:
        out.append(MarkerSpec("trajectory", 0, "line_strip",
                              np.asarray(trajectory, float)[:, :2], 0.04, _PATH_COLOUR))
    if walls is not None:
        for k, seg in enumerate(np.asarray(walls, float).reshape(-1, 2, 2)):
            out.append(MarkerSpec("walls", k, "line_strip", seg, 0.05, _STATIC_COLOUR))
    return out


def ros_time(t: float) -> dict[str, int]:
    """Seconds (>= 0) as ``builtin_interfaces/Time`` (or ``Duration``) fields, rounded to the
    nanosecond."""
    ns = int(round(float(t) * 1e9))
    if ns < 0:
        raise ValueError(f"t: time must be >= 0, got {t!r}")
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def marker_messages(specs: Sequence[MarkerSpec], frame_id: str, stamp: float,
                    lifetime: float = 0.5) -> list[dict]:
    """``visualization_msgs/Marker`` fields for each spec, after a ``DELETEALL`` (so markers of
    groups that disappeared are removed). Points lie 5 cm above the ground; an arrow's head is
    twice its shaft wide and three times long. ``lifetime`` (s) drops markers not refreshed."""
    header = {"stamp": ros_time(stamp), "frame_id": frame_id}
    out: list[dict] = [{"header": header, "action": DELETEALL}]
    life = ros_time(lifetime)
    for m in specs:
        s = float(m.scale)
        scale = {"x": s, "y": 2.0 * s, "z": 3.0 * s} if m.kind == "arrow" else \
            {"x": s, "y": s, "z": s}
        out.append({
            "header": header, "ns": m.ns, "id": int(m.id), "type": MARKER_TYPES[m.kind],
            "action": ADD, "pose": {"position": {"x": 0.0, "y": 0.0, "z": 0.0},
                                    "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}},
            "scale": scale,
            "color": dict(zip("rgba", (float(c) for c in m.rgba), strict=True)),
            "lifetime": life,
            "points": [{"x": float(x), "y": float(y), "z": 0.05} for x, y in m.points]})
    return out
