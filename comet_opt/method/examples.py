"""Built-in and random crowd scenes (robot + people), for examples, checks and tests."""

from __future__ import annotations

import json
from importlib import resources

import numpy as np

from comet_opt.core.params import CometParams
from comet_opt.core.types import Face, Person, RobotState

__all__ = ["example_scene", "random_scene", "scene_to_json"]


def example_scene() -> tuple[RobotState, list[Person], CometParams]:
    """The built-in worked example (``comet_opt/data/example_scene.json``)."""
    from comet_opt.core.contracts import parse_scene

    text = resources.files("comet_opt").joinpath("data/example_scene.json").read_text()
    return parse_scene(json.loads(text))


def random_scene(rng: np.random.Generator, n_people: int | None = None,
                 params: CometParams | None = None
                 ) -> tuple[RobotState, list[Person], CometParams]:
    """A random crowd in front of a robot at the origin heading for a goal on the x axis.

    People come in clusters of 1-4 with shared walking vectors (plus noise), some standing,
    some with faces, so that groups of every cohesion level and all Frozone rules occur.
    """
    params = CometParams() if params is None else params
    n = int(rng.integers(1, 16)) if n_people is None else n_people
    people: list[Person] = []
    pid = 1
    while len(people) < n:
        size = int(min(n - len(people), rng.integers(1, 5)))
        ctr = np.array([rng.uniform(0.8, 6.0), rng.uniform(-2.5, 2.5)])
        speed = 0.0 if rng.random() < 0.25 else rng.uniform(0.3, 1.6)
        ang = rng.uniform(-np.pi, np.pi)
        v = speed * np.array([np.cos(ang), np.sin(ang)])
        for _ in range(size):
            p = ctr + rng.normal(0, 0.45, 2)
            vi = v + (rng.normal(0, 0.08, 2) if speed else 0.0)
            face = None
            if rng.random() < 0.4:
                o = rng.normal(0, 1, 3)
                o[2] = 0.0
                if np.linalg.norm(o) > 1e-6:
                    face = Face([p[0], p[1], 1.6], o)
            people.append(Person(pid, p, vi, face))
            pid += 1
    goal = np.array([10.0, rng.uniform(-1, 1)])
    speed = rng.uniform(0.3, 1.0)
    heading = float(np.arctan2(goal[1], goal[0]))
    robot = RobotState([0.0, 0.0], heading, speed * np.array([np.cos(heading), np.sin(heading)]),
                       goal)
    return robot, people, params.with_(t_h=float(rng.uniform(1.0, 3.0)))


def scene_to_json(robot: RobotState, people: list[Person], params: CometParams) -> dict:
    """The scene contract of SPEC §6 (readable by ``comet-opt plan``)."""
    out = []
    for p in people:
        d = {"id": p.id, "position": p.position.tolist(), "velocity": p.velocity.tolist()}
        if p.face is not None:
            d["face"] = {"position": p.face.position.tolist(),
                         "orientation": p.face.orientation.tolist()}
        out.append(d)
    prm = {k: v for k, v in params.to_dict().items()
           if v != getattr(CometParams(), k) and not (isinstance(v, float) and np.isinf(v))}
    return {"robot": {"position": robot.position.tolist(), "heading": robot.heading,
                      "velocity": robot.velocity.tolist(), "goal": robot.goal.tolist()},
            "people": out, "params": prm}
