"""Crowd motion models: where every person is at the current time.

Each model has ``ids`` (all person slots of the scenario), ``observe() -> (positions,
velocities)`` (shape ``(N, 2)``, NaN rows for people not present now) and ``advance(dt,
robot_position, robot_velocity)``. Only the social-force crowd uses the robot's state: the
linear and replayed crowds do not react to the robot.
"""

from __future__ import annotations

import logging
import os
import tempfile
from pathlib import Path

import numpy as np

from .scenario import LinearCrowd, ReplayCrowd, Scenario, SocialForceCrowd

__all__ = ["LinearCrowdModel", "ReplayCrowdModel", "SocialForceCrowdModel", "build_crowd",
           "linear_state", "import_pysocialforce"]


def _reflect(y0: np.ndarray, vy: np.ndarray, t: float, lo: np.ndarray, hi: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
    """Triangle wave: ``y0 + vy t`` reflected between ``lo`` and ``hi``; returns (y, vy)."""
    L = np.maximum(hi - lo, 1e-9)
    u = np.mod(y0 + vy * t - lo, 2.0 * L)
    back = u > L
    y = np.where(back, lo + 2.0 * L - u, lo + u)
    y = np.where(hi - lo <= 1e-9, lo, y)
    v = np.where(back, -vy, vy)
    v = np.where(hi - lo <= 1e-9, 0.0, v)
    return y, v


def linear_state(crowd: LinearCrowd, t: float, person_radius: float = 0.3
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Positions and velocities of a :class:`LinearCrowd` at time ``t`` (closed form).

    Group centres wrap in x over ``x_range``; in y they reflect between the corridor bounds
    shrunk by the group's half width and a body radius (``reflect_y``) or wrap (open field).
    """
    C, Vg = crowd.centre, crowd.velocity
    G = C.shape[0]
    if G == 0:
        z = np.zeros((0, 2))
        return z, z
    x0, x1 = crowd.x_range
    cx = x0 + np.mod(C[:, 0] + Vg[:, 0] * t - x0, x1 - x0)
    vx = Vg[:, 0]
    if crowd.reflect_y:
        lo = np.full(G, crowd.y_range[0] + person_radius)
        hi = np.full(G, crowd.y_range[1] - person_radius)
        np.minimum.at(hi, crowd.group, crowd.y_range[1] - person_radius - crowd.offset[:, 1])
        np.maximum.at(lo, crowd.group, crowd.y_range[0] + person_radius - crowd.offset[:, 1])
        hi = np.maximum(hi, lo)
        cy, vy = _reflect(C[:, 1], Vg[:, 1], t, lo, hi)
    else:
        y0, y1 = crowd.y_range
        cy = y0 + np.mod(C[:, 1] + Vg[:, 1] * t - y0, y1 - y0)
        vy = Vg[:, 1]
    g = crowd.group
    P = np.stack([cx[g], cy[g]], axis=1) + crowd.offset
    V = np.stack([vx[g], vy[g]], axis=1)
    return P, V


class LinearCrowdModel:
    """Closed-form constant-velocity groups (not reacting to the robot)."""

    def __init__(self, crowd: LinearCrowd, person_radius: float = 0.3) -> None:
        self.crowd = crowd
        self.ids = crowd.ids
        self.person_radius = person_radius
        self.t = 0.0

    def observe(self) -> tuple[np.ndarray, np.ndarray]:
        return linear_state(self.crowd, self.t, self.person_radius)

    def advance(self, dt: float, robot_position=None, robot_velocity=None) -> None:
        self.t += dt


class ReplayCrowdModel:
    """Recorded people, interpolated between samples (not reacting to the robot)."""

    def __init__(self, crowd: ReplayCrowd) -> None:
        self.crowd = crowd
        self.ids = crowd.ids
        self.t = 0.0
        order = np.lexsort((crowd.time, crowd.pid))
        self._pid = crowd.pid[order]
        self._time = crowd.time[order]
        self._pos = crowd.position[order]
        self._vel = crowd.velocity[order]
        b = np.flatnonzero(np.diff(self._pid)) + 1
        self._ranges = list(zip(np.r_[0, b].tolist(), np.r_[b, self._pid.size].tolist(),
                                strict=True))

    def observe(self) -> tuple[np.ndarray, np.ndarray]:
        return self.state_at(self.t)

    def state_at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Positions and velocities at ``t``, linear between samples; NaN rows when absent.

        A person is present from their first to their last sample; at a recorded time the
        recorded values are returned exactly.
        """
        N = self.ids.size
        P = np.full((N, 2), np.nan)
        V = np.full((N, 2), np.nan)
        for k, (a, b) in enumerate(self._ranges):
            ts = self._time[a:b]
            if t < ts[0] - 1e-9 or t > ts[-1] + 1e-9:
                continue
            j = min(max(int(np.searchsorted(ts, t, side="right")) - 1, 0), ts.size - 1)
            if j == ts.size - 1 or abs(t - ts[j]) <= 1e-9:
                P[k], V[k] = self._pos[a + j], self._vel[a + j]
                continue
            s = (t - ts[j]) / (ts[j + 1] - ts[j])
            P[k] = (1 - s) * self._pos[a + j] + s * self._pos[a + j + 1]
            V[k] = (1 - s) * self._vel[a + j] + s * self._vel[a + j + 1]
        return P, V

    def advance(self, dt: float, robot_position=None, robot_velocity=None) -> None:
        self.t += dt


def import_pysocialforce():
    """Import ``pysocialforce`` without its side effects.

    On import it sets the root logger to DEBUG with a console handler and opens ``file.log`` in
    the working directory; this restores the root logger's level and handlers, closes the file
    handler (removing ``file.log`` if the import created it empty) and silences numba's
    compiler logging.
    """
    root = logging.getLogger()
    level, handlers = root.level, list(root.handlers)
    existed = Path("file.log").exists()
    disabled = logging.root.manager.disable
    logging.disable(logging.INFO)          # matplotlib logs while it imports under DEBUG
    try:
        import pysocialforce  # noqa: PLC0415
    finally:
        logging.disable(disabled)
    for h in list(root.handlers):
        if h not in handlers:
            root.removeHandler(h)
            h.close()
    root.setLevel(level)
    logging.getLogger("numba").setLevel(logging.WARNING)
    log = Path("file.log")
    if not existed and log.exists() and log.stat().st_size == 0:
        log.unlink()
    return pysocialforce


_CONFIG = """
[scene]
enable_group = true
agent_radius = {radius}
step_width = {dt}
max_speed_multiplier = 1.3
tau = 0.5
resolution = 10
"""


class SocialForceCrowdModel:
    """``pysocialforce``'s Extended Social Force model with groups; the robot is an extra agent.

    Before every step the robot agent's position and velocity are set to the robot's, with a
    goal 10 m ahead along its velocity, so pedestrians are repelled by it; its own update is
    discarded. The step width is set explicitly to the simulator's ``dt``.
    """

    def __init__(self, crowd: SocialForceCrowd, walls: np.ndarray, dt: float,
                 robot_position: np.ndarray, person_radius: float = 0.3) -> None:
        psf = import_pysocialforce()
        self.crowd = crowd
        self.ids = crowd.ids
        n = crowd.ids.size
        state = np.zeros((n + 1, 6))
        state[:n, 0:2] = crowd.position
        state[:n, 2:4] = crowd.velocity
        state[:n, 4:6] = crowd.goal
        state[n, 0:2] = robot_position
        state[n, 4:6] = robot_position
        slot = {int(i): k for k, i in enumerate(crowd.ids)}
        groups = [[slot[i] for i in g] for g in crowd.groups]
        obstacles = [(w[0, 0], w[1, 0], w[0, 1], w[1, 1]) for w in np.asarray(walls)]
        fd, path = tempfile.mkstemp(suffix=".toml")
        with os.fdopen(fd, "w") as fh:
            fh.write(_CONFIG.format(radius=person_radius, dt=dt))
        try:
            self.sim = psf.Simulator(state, groups=groups, obstacles=obstacles or None,
                                     config_file=path)
        finally:
            os.unlink(path)
        self.n = n

    def observe(self) -> tuple[np.ndarray, np.ndarray]:
        s = self.sim.peds.state
        return s[:self.n, 0:2].copy(), s[:self.n, 2:4].copy()

    def advance(self, dt: float, robot_position=None, robot_velocity=None) -> None:
        s = self.sim.peds.state
        if robot_position is not None:
            v = np.zeros(2) if robot_velocity is None else np.asarray(robot_velocity, float)
            s[self.n, 0:2] = robot_position
            s[self.n, 2:4] = v
            speed = float(np.hypot(*v))
            s[self.n, 4:6] = robot_position + (10.0 * v / speed if speed > 1e-6 else 0.0)
        with np.errstate(invalid="ignore", divide="ignore"):   # pysocialforce's 0/0 in
            self.sim.step_once()                               # single-member group terms
        # keep the history from growing over a long trial
        del self.sim.peds.ped_states[:-1]
        del self.sim.peds.group_states[:-1]


def build_crowd(scenario: Scenario, dt: float, person_radius: float = 0.3):
    """The motion model of ``scenario``'s crowd."""
    c = scenario.crowd
    if isinstance(c, LinearCrowd):
        return LinearCrowdModel(c, person_radius)
    if isinstance(c, ReplayCrowd):
        return ReplayCrowdModel(c)
    if isinstance(c, SocialForceCrowd):
        return SocialForceCrowdModel(c, scenario.walls, dt, scenario.start, person_radius)
    raise ValueError(f"scenario.crowd: unknown crowd type {type(c).__name__}")
