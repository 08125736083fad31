"""The perception pipeline: detect, track, locate, filter, faces, then groups and cohesion.

``PerceptionPipeline.step(frame) -> Perception`` for each :class:`RGBDFrame` (paper §IV-A):

1. people boxes from the detector (or given detections);
2. SORT tracking for stable IDs (:mod:`.tracking`);
3. robot-frame positions from the depth at the box centre (:mod:`.localisation`), then the
   world frame through the frame's odometry (the robot frame when there is none);
4. walking vectors by a constant-velocity Kalman filter per track in the world frame
   (:mod:`.kalman`);
5. face position and orientation (:mod:`.faces`), converted optical -> robot -> world, when a
   face estimator is configured; no face -> ``C_i = 0``;
6. groups by the rule ``params.rule`` (:class:`comet_opt.method.group_tracking.GroupTracker`) and
   cohesion per group (:func:`comet_opt.method.cohesion.group_cohesion`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from comet_opt.core.params import CometParams
from comet_opt.core.planning import KnownGroup
from comet_opt.core.types import Face, Person
from comet_opt.method.cohesion import Cohesion, group_cohesion, mean_speed
from comet_opt.method.group_tracking import GroupTracker
from comet_opt.method.groups import Grouping

from .detection import Detection, Detector
from .faces import FaceEstimator
from .frames import CameraMount, RGBDFrame
from .kalman import WalkingFilterSettings, WalkingVectors
from .localisation import LocalisationSettings, locate
from .tracking import SortSettings, SortTracker

__all__ = ["PipelineSettings", "Perception", "PerceptionPipeline"]


@dataclass(frozen=True)
class PipelineSettings:
    """Settings of every stage (each validated by its own dataclass)."""

    localisation: LocalisationSettings = field(default_factory=LocalisationSettings)
    tracker: SortSettings = field(default_factory=SortSettings)
    walking: WalkingFilterSettings = field(default_factory=WalkingFilterSettings)
    mount: CameraMount = field(default_factory=CameraMount)


@dataclass(frozen=True)
class Perception:
    """One frame's output: people (world frame), their boxes, groups and cohesion."""

    timestamp: float
    people: list[Person]
    boxes: dict[int, np.ndarray]
    robot_positions: dict[int, np.ndarray]
    grouping: Grouping
    cohesion: list[Cohesion]
    timings: dict[str, float]

    @property
    def known_groups(self) -> tuple[KnownGroup, ...]:
        """The tracked groups with their cohesion, as a planner's observation carries them
        (:attr:`comet_opt.core.planning.Observation.groups`), so that perception's tracked
        groups feed the planner (grouping ``auto``)."""
        return tuple(KnownGroup(tuple(g), c.C_tot, c.level)
                     for g, c in zip(self.grouping.groups, self.cohesion, strict=True))

    def to_json(self) -> dict:
        people = []
        for p in self.people:
            d = {"id": p.id, "position": p.position.tolist(), "velocity": p.velocity.tolist(),
                 "robot_position": self.robot_positions[p.id].tolist(),
                 "box": self.boxes[p.id].tolist()}
            if p.face is not None:
                d["face"] = {"position": p.face.position.tolist(),
                             "orientation": p.face.orientation.tolist()}
            people.append(d)
        groups = [{"members": list(g), **c.to_json()}
                  for g, c in zip(self.grouping.groups, self.cohesion, strict=True)]
        return {"timestamp": self.timestamp, "people": people, "groups": groups,
                "individuals": list(self.grouping.individuals), "timings_ms": self.timings}


class PerceptionPipeline:
    """``step(frame, detections=None, faces=None) -> Perception``.

    Parameters
    ----------
    detector : Detector or None
        Used when ``step`` gets no detections (``None``: detections must be given).
    faces : FaceEstimator or None
        Face estimator (``None``: no faces, ``C_i = 0``).
    params : CometParams
        Group rule and cohesion constants.
    settings : PipelineSettings
        Stage settings.
    """

    def __init__(self, detector: Detector | None = None, faces: FaceEstimator | None = None,
                 params: CometParams | None = None, settings: PipelineSettings | None = None
                 ) -> None:
        self.detector = detector
        self.faces = faces
        self.params = CometParams() if params is None else params
        self.settings = PipelineSettings() if settings is None else settings
        self.tracker = SortTracker(self.settings.tracker)
        self.walking = WalkingVectors(self.settings.walking)
        self.groups = GroupTracker(self.params)

    def step(self, frame: RGBDFrame, detections: list[Detection] | None = None,
             faces: FaceEstimator | None = None) -> Perception:
        timings: dict[str, float] = {}
        t0 = time.perf_counter()
        if detections is None:
            if self.detector is None:
                raise ValueError("pipeline: no detector configured and no detections given")
            detections = self.detector.detect(frame.color)
        t1 = time.perf_counter()
        timings["detect"] = (t1 - t0) * 1e3
        tracks = self.tracker.step(detections)
        s, K, mount = self.settings, frame.intrinsics, self.settings.mount
        robot_pos: dict[int, np.ndarray] = {}
        boxes: dict[int, np.ndarray] = {}
        for tr in tracks:
            loc = locate(tr.detection.box, frame.depth, K, s.localisation, mount)
            if loc is not None:
                robot_pos[tr.id] = loc.position
                boxes[tr.id] = tr.detection.box
        odo = frame.odometry
        ids = sorted(robot_pos)
        if ids:
            P = np.array([robot_pos[i] for i in ids])
            W = odo.to_world(P) if odo is not None else P
            world = dict(zip(ids, W, strict=True))
        else:
            world = {}
        states = self.walking.step(frame.timestamp, world)
        t2 = time.perf_counter()
        timings["track_locate_filter"] = (t2 - t1) * 1e3
        estimator = faces if faces is not None else self.faces
        people = []
        for i in ids:
            face = None
            if estimator is not None:
                pose = estimator.estimate(frame.color, frame.depth, boxes[i], K, i)
                if pose is not None:
                    fp = mount.optical_to_robot(pose.position)
                    fo = mount.optical_direction_to_robot(pose.direction)
                    if odo is not None:
                        fp = np.column_stack([odo.to_world(fp[:, :2]), fp[:, 2]])
                        fo = odo.rotate(fo)
                    face = Face(fp[0], fo[0])
            pos, vel = states[i]
            people.append(Person(i, pos, vel, face))
        t3 = time.perf_counter()
        timings["faces"] = (t3 - t2) * 1e3
        grouping = self.groups.step(people)
        by_id = {p.id: p for p in people}
        speed = mean_speed(people)
        cohesion = [group_cohesion(g, people, self.params, frame_mean_speed=speed)
                    for g in grouping.as_groups(people)] if by_id else []
        timings["groups_cohesion"] = (time.perf_counter() - t3) * 1e3
        return Perception(frame.timestamp, people, boxes, robot_pos, grouping, cohesion, timings)
