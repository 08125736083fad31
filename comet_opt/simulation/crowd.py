"""Crowd motion models: where every person is at the current time.

Each model has ``ids`` (all person slots of the scenario), ``observe() -> (positions,
velocities)`` (shape ``(N, 2)``, NaN rows for people not present now) and ``advance(dt,
robot_position, robot_velocity)``, called after the robot has moved, with its new state. The
linear and replayed crowds do not react to the robot; the reactive ones (ORCA, social force)
see it with its real radius and move over each step seeing the robot's actual motion over that
step (from its previous position to the new one).
"""

from __future__ import annotations

import logging
import math
import os
import tempfile
from pathlib import Path

import numpy as np

from .scenario import LinearCrowd, OrcaCrowd, ReplayCrowd, Scenario, SocialForceCrowd

__all__ = ["LinearCrowdModel", "ReplayCrowdModel", "SocialForceCrowdModel", "OrcaCrowdModel",
           "BodySocialForceCrowdModel", "BodySocialForce", "WallForce", "build_crowd",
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


# -- reactive crowds: people walking to goals, the robot an agent they see --------------------

#: Parked (absent) agents wait this far away, ``PARK_SPACING`` apart, out of everyone's reach.
PARK_ORIGIN = np.array([1.0e4, 1.0e4])
PARK_SPACING = 25.0


def _rot(a: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 2, 2) of the angles ``a`` (rad)."""
    c, s = np.cos(a), np.sin(a)
    return np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)


class _Legs:
    """Who walks with whom and where: groups, preferred speeds, goals, arrivals, re-entry.

    Shared by the reactive crowds. Every person belongs to one group (individuals to their
    own); a group walks to the mean of its members' goals and arrives when its centroid or
    one of its members is within ``arrive_dist`` of their goal (or has passed it: the goals lie
    beyond the corridor's ends, so this happens outside it, and members never stand on their
    goals waiting for the others); then, with ``respawn``, it re-enters at ``entry`` as soon
    as nobody is near the entry places, and is absent until then. Standing people (preferred
    speed 0) never arrive.
    """

    def __init__(self, crowd: SocialForceCrowd, arrive_dist: float, respawn: bool) -> None:
        n = crowd.ids.size
        slot = {int(i): k for k, i in enumerate(crowd.ids)}
        grouped = {slot[i] for g in crowd.groups for i in g}
        self.members = [np.array([slot[i] for i in g], int) for g in crowd.groups]
        self.members += [np.array([k]) for k in range(n) if k not in grouped]
        self.speed = np.hypot(*np.asarray(crowd.velocity, float).reshape(-1, 2).T)
        self.goal = np.asarray(crowd.goal, float).reshape(-1, 2).copy()
        self.entry = None if crowd.entry is None else np.asarray(crowd.entry, float)
        self.walking = np.array([bool(np.all(self.speed[m] > 1e-9)) for m in self.members])
        self.group_goal = np.array([self.goal[m].mean(axis=0) for m in self.members]) \
            if self.members else np.zeros((0, 2))
        P0 = np.asarray(crowd.position, float).reshape(-1, 2)
        self.leg_start = np.array([P0[m].mean(axis=0) for m in self.members]) \
            if self.members else np.zeros((0, 2))
        self.present = np.ones(n, bool)
        self.arrivals = np.zeros(n, int)
        self.arrive_dist = arrive_dist
        self.respawn = respawn and self.entry is not None
        self.park = PARK_ORIGIN + PARK_SPACING * np.stack([np.arange(n), np.zeros(n)], 1)
        # each member's place in the formation, in the frame of the group's heading to its
        # goal at the start (x forward, y left)
        self.local = np.zeros((n, 2))
        for g, m in enumerate(self.members):
            if self.walking[g] and m.size > 1:
                c = P0[m].mean(axis=0)
                h = self.group_goal[g] - c
                R = _rot(np.array(-math.atan2(h[1], h[0])))
                self.local[m] = (P0[m] - c) @ R.T

    def heading(self, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Unit direction from each group's centroid to its goal and the centroids (G, 2)."""
        C = np.array([P[m].mean(axis=0) for m in self.members]).reshape(-1, 2)
        H = self.group_goal - C
        L = np.hypot(*H.T) if H.size else np.zeros(0)
        U = np.where(L[:, None] > 1e-9, H / np.maximum(L, 1e-9)[:, None], 0.0)
        return U, C

    def preferred(self, P: np.ndarray, gain: float, standing_max: float,
                  max_speed: np.ndarray) -> np.ndarray:
        """Preferred velocities (N, 2): the group's heading at the preferred speed plus a pull
        (``gain``, 1/s) towards the member's place in the formation around the members'
        centroid, turned with the heading; standing people are pulled back to their place
        (``goal``) at up to ``standing_max``. Capped at ``max_speed``; absent people 0."""
        U, C = self.heading(P)
        pref = np.zeros_like(P)
        for g, m in enumerate(self.members):
            if not self.present[m[0]]:
                continue
            if self.walking[g]:
                R = _rot(np.array(math.atan2(U[g, 1], U[g, 0])))
                place = C[g] + self.local[m] @ R.T
                pref[m] = self.speed[m, None] * U[g] + gain * (place - P[m])
            else:
                back = gain * (self.goal[m] - P[m])
                sp = np.hypot(*back.T)
                pref[m] = back * np.minimum(1.0, standing_max / np.maximum(sp, 1e-9))[:, None]
        sp = np.hypot(*pref.T)
        cap = np.minimum(1.0, max_speed / np.maximum(sp, 1e-9))
        return pref * cap[:, None]

    def arrived(self, P: np.ndarray) -> list[int]:
        """Groups present and walking whose centroid or one of whose members reached (or
        passed) their goal."""
        _, C = self.heading(P)
        out = []
        for g, m in enumerate(self.members):
            if not (self.walking[g] and self.present[m[0]]):
                continue
            leg = self.group_goal[g] - self.leg_start[g]
            to_goal = np.vstack([self.group_goal[g] - C[g], self.goal[m] - P[m]])
            if np.min(np.hypot(*to_goal.T)) <= self.arrive_dist or \
                    np.min(to_goal @ leg) <= 0.0:
                out.append(g)
        return out

    def entry_clear(self, g: int, P: np.ndarray, robot: np.ndarray | None,
                    person_clearance: float, robot_clearance: float) -> bool:
        """Is nobody present (nor the robot) too close to group ``g``'s entry places?"""
        m = self.members[g]
        E = self.entry[m]
        others = np.flatnonzero(self.present)
        others = others[~np.isin(others, m)]
        if others.size:
            d = np.hypot(*(E[:, None, :] - P[others][None]).transpose(2, 0, 1))
            if np.min(d) < person_clearance:
                return False
        if robot is not None and np.min(np.hypot(*(E - robot).T)) < robot_clearance:
            return False
        return True

    def entry_velocity(self, g: int) -> np.ndarray:
        """Members' velocities on re-entering: towards the goal at the preferred speed."""
        m = self.members[g]
        h = self.group_goal[g] - self.entry[m].mean(axis=0)
        u = h / max(float(np.hypot(*h)), 1e-9)
        return self.speed[m, None] * u[None, :]


def _wall_polygon(wall: np.ndarray, half: float = 0.005) -> list[tuple[float, float]]:
    """A wall segment as a thin rectangle, vertices counter-clockwise (RVO2's convention)."""
    a, b = np.asarray(wall, float)
    d = b - a
    n = np.array([-d[1], d[0]]) / max(float(np.hypot(*d)), 1e-12) * half
    return [tuple(map(float, v)) for v in (a - n, b - n, b + n, a + n)]


class OrcaCrowdModel:
    """ORCA (van den Berg et al. 2011) through RVO2's ``pyrvo`` binding; CrowdNav's crowd.

    One RVO2 simulator holds the people, one agent for the robot and the walls (thin
    rectangles, ORCA obstacles). People are reciprocal among themselves: each takes half of
    the avoidance of every other person (RVO2's ORCA lines).

    The robot's agent has the robot's radius (plus ``margin``, like everybody's) and, before
    each step, the robot's position at the start of the step and its velocity over the step;
    its own ORCA update is discarded. People therefore treat the robot exactly as CrowdNav's
    ORCA humans treat a visible robot: as another ORCA agent, taking half the avoidance
    towards it (RVO2 fixes the share at one half; it has no per-pair responsibility). The
    robot does not do the other half unless its planner does: a robot that stands still is
    still walked round, because every step each person re-solves ORCA from their current
    velocity and so takes another half of what remains, and the metrics' at-fault split
    tells a robot that drives into someone from a person who walks into the robot.

    Groups: every member's preferred velocity is the group's heading to its goal at the
    preferred speed plus a pull towards their place in the formation (``cohesion_gain``);
    the place moves with the members' centroid, so the front slows down for a member held
    up behind and a group that split round someone closes up again.
    """

    def __init__(self, crowd: OrcaCrowd, walls: np.ndarray, dt: float,
                 robot_position: np.ndarray, person_radius: float, robot_radius: float
                 ) -> None:
        import pyrvo  # noqa: PLC0415

        p = crowd.params
        self.crowd = crowd
        self.params = p
        self.ids = crowd.ids
        self.n = n = crowd.ids.size
        self.person_radius = person_radius
        self.robot_radius = robot_radius
        self.legs = _Legs(crowd, p.arrive_dist, p.respawn)
        self.max_speed = np.where(self.legs.speed > 1e-9, p.max_speed_factor * self.legs.speed,
                                  p.standing_max_speed)
        self.dt = dt
        self.sim = pyrvo.RVOSimulator()
        self.sim.set_time_step(dt)
        r = person_radius + p.margin
        self.sim.set_agent_defaults(p.neighbor_dist, p.max_neighbors, p.time_horizon,
                                    p.time_horizon_obst, r, 1.0)
        P0 = np.asarray(crowd.position, float).reshape(-1, 2)
        V0 = np.asarray(crowd.velocity, float).reshape(-1, 2)
        for k in range(n):
            self.sim.add_agent(tuple(P0[k]), p.neighbor_dist, p.max_neighbors,
                               p.time_horizon, p.time_horizon_obst, r,
                               float(self.max_speed[k]), tuple(V0[k]))
        self._robot = np.asarray(robot_position, float).copy()
        self.robot_agent = self.sim.add_agent(tuple(self._robot), p.neighbor_dist,
                                              p.max_neighbors, p.time_horizon,
                                              p.time_horizon_obst, robot_radius + p.margin,
                                              10.0, (0.0, 0.0))
        for w in np.asarray(walls, float).reshape(-1, 2, 2):
            self.sim.add_obstacle(_wall_polygon(w))
        self.sim.process_obstacles()
        self._P = P0.copy()
        self._V = V0.copy()

    def _read(self) -> None:
        for k in range(self.n):
            self._P[k] = self.sim.get_agent_position(k).to_tuple()
            self._V[k] = self.sim.get_agent_velocity(k).to_tuple()

    def observe(self) -> tuple[np.ndarray, np.ndarray]:
        P, V = self._P.copy(), self._V.copy()
        P[~self.legs.present] = np.nan
        V[~self.legs.present] = np.nan
        return P, V

    def advance(self, dt: float, robot_position=None, robot_velocity=None) -> None:
        if abs(dt - self.dt) > 1e-12:
            self.sim.set_time_step(dt)
            self.dt = dt
        new = self._robot if robot_position is None else np.asarray(robot_position, float)
        v_robot = (new - self._robot) / dt
        self.sim.set_agent_position(self.robot_agent, tuple(self._robot))
        self.sim.set_agent_velocity(self.robot_agent, tuple(v_robot))
        self.sim.set_agent_pref_velocity(self.robot_agent, tuple(v_robot))
        p = self.params
        pref = self.legs.preferred(self._P, p.cohesion_gain, p.standing_max_speed,
                                   self.max_speed)
        for k in range(self.n):
            self.sim.set_agent_pref_velocity(k, tuple(pref[k]))
        self.sim.do_step()
        self._robot = new.copy()
        self._read()
        self._respawn()

    def _respawn(self) -> None:
        legs = self.legs
        for g in legs.arrived(self._P):
            m = legs.members[g]
            legs.arrivals[m] += 1
            legs.present[m] = False
            for k in m:
                self._park(k)
        if not legs.respawn:
            return
        for g, m in enumerate(legs.members):
            if legs.present[m[0]] or not legs.walking[g]:
                continue
            if legs.entry_clear(g, self._P, self._robot, 2 * self.person_radius + 0.5,
                                self.person_radius + self.robot_radius + 1.0):
                V = legs.entry_velocity(g)
                for j, k in enumerate(m):
                    self.sim.set_agent_position(int(k), tuple(legs.entry[k]))
                    self.sim.set_agent_velocity(int(k), tuple(V[j]))
                legs.present[m] = True
                legs.leg_start[g] = legs.entry[m].mean(axis=0)
                self._P[m] = legs.entry[m]
                self._V[m] = V

    def _park(self, k: int) -> None:
        self.sim.set_agent_position(int(k), tuple(self.legs.park[k]))
        self.sim.set_agent_velocity(int(k), (0.0, 0.0))
        self.sim.set_agent_pref_velocity(int(k), (0.0, 0.0))
        self._P[k] = self.legs.park[k]
        self._V[k] = 0.0


def _wrap(a: np.ndarray) -> np.ndarray:
    return np.mod(a + math.pi, 2.0 * math.pi) - math.pi


class BodySocialForce:
    """Moussaïd et al. (2009)'s pedestrian interaction with body radii and a wrapped angle.

    For agents ``i`` and ``j`` with centre distance ``d``, ``e = (x_j - x_i) / d``, the
    interaction vector ``D = lambda (v_i - v_j) + e``, ``t = D / |D|``, ``B = gamma |D|`` and
    ``theta`` the angle from ``t`` to ``e`` wrapped to (-pi, pi]::

        f_ij = -A_j exp(-g / B) [exp(-(n' B theta)^2) t + sign(theta) exp(-(n B theta)^2) n_t]

    where ``n_t`` is ``t`` turned left and ``g = d - r_i - r_j`` the gap between the body
    surfaces. ``pysocialforce`` 1.1.2's ``SocialForce`` is the same formula with the centre
    distance ``d`` instead of the gap, one radius for all, and ``theta`` left unwrapped: when
    the two directions straddle +-pi the difference is near +-2 pi and that pair's force
    vanishes (and the sideways term flips), which lets people walk into each other and into
    the robot. ``A_j`` is ``A`` times ``robot_factor`` for the robot and ``A`` times
    ``within_group_social`` between members of one group (whose spacing the group forces set).

    Moussaïd's force is about the relative motion: two people whose paths pass 0.5 m apart
    (centres) feel almost nothing and walk into each other's bodies. Helbing, Farkas & Vicsek
    (2000)'s isotropic body term keeps the bodies apart, ``-A_b exp(-g / B_b) e``, and where
    discs still overlap ``-k (r_i + r_j - d) e`` pushes them out. Absent agents exert and feel
    nothing.
    """

    def __init__(self, peds, radius: np.ndarray, params, robot: int | None,
                 active: np.ndarray, groups: list[list[int]] = ()) -> None:
        self.peds = peds
        self.radius = np.asarray(radius, float)
        self.p = params
        N = self.radius.size
        A = np.full((N, N), params.social_factor)
        if robot is not None:
            A[:, robot] *= params.robot_factor
        for g in groups:
            A[np.ix_(g, g)] *= params.within_group_social
        self.A = A
        self.active = active                # (N,) bool, shared with the model

    def get_force(self) -> np.ndarray:
        p = self.p
        X = self.peds.pos()
        Vel = self.peds.vel()
        rel = X[None, :, :] - X[:, None, :]                     # x_j - x_i, (i, j, 2)
        d = np.hypot(rel[..., 0], rel[..., 1])
        np.fill_diagonal(d, np.inf)
        e = rel / np.maximum(d, 1e-9)[..., None]
        D = p.lambda_importance * (Vel[:, None, :] - Vel[None, :, :]) + e
        Dn = np.maximum(np.hypot(D[..., 0], D[..., 1]), 1e-9)
        t = D / Dn[..., None]
        B = p.gamma * Dn
        theta = _wrap(np.arctan2(e[..., 1], e[..., 0]) - np.arctan2(t[..., 1], t[..., 0]))
        gap = d - self.radius[:, None] - self.radius[None, :]
        with np.errstate(over="ignore"):
            mag = self.A * np.exp(-gap / B)
        along = np.exp(-np.square(p.n_prime * B * theta))
        side = np.sign(theta) * np.exp(-np.square(p.n * B * theta))
        n_t = np.stack([-t[..., 1], t[..., 0]], -1)
        f = -mag[..., None] * (along[..., None] * t + side[..., None] * n_t)
        with np.errstate(over="ignore"):
            body = p.body_factor * np.exp(-gap / p.body_range)
        body += p.contact_stiffness * np.maximum(-gap, 0.0)
        f -= body[..., None] * e
        pair = self.active[:, None] & self.active[None, :]
        np.fill_diagonal(pair, False)
        f[~pair] = 0.0
        return np.nan_to_num(f.sum(axis=1))


class WallForce:
    """``pysocialforce``'s ``ObstacleForce``, vectorised over the agents (the same formula).

    The walls are sampled as ``pysocialforce`` samples them (``resolution`` points per metre);
    agent ``i`` is pushed by every sample within ``threshold`` of its surface,
    ``factor * sum exp(-(|x_i - q| - r) / sigma) (x_i - q) / |x_i - q|``. The library loops over
    the agents in Python (70 % of a step's time with two corridor walls).
    """

    def __init__(self, peds, points: np.ndarray, factor: float, sigma: float,
                 threshold: float, active: np.ndarray) -> None:
        self.peds = peds
        self.points = np.asarray(points, float).reshape(-1, 2)
        self.factor, self.sigma, self.threshold = factor, sigma, threshold
        self.active = active

    def get_force(self) -> np.ndarray:
        X = self.peds.pos()
        force = np.zeros_like(X)
        if self.points.size == 0:
            return force
        r = self.peds.agent_radius
        diff = X[:, None, :] - self.points[None, :, :]
        dist = np.hypot(diff[..., 0], diff[..., 1])
        unit = diff / np.where(dist > 0, dist, 1.0)[..., None]
        dist = dist - r
        w = np.where(dist < self.threshold + r, np.exp(-dist / self.sigma), 0.0)
        force = np.einsum("ij,ijk->ik", w, unit)
        force[~self.active] = 0.0
        return force * self.factor


class BodySocialForceCrowdModel:
    """``pysocialforce`` with its group and wall forces, body radii and the robot an agent.

    The forces are ``pysocialforce``'s ``GoalAttractiveForce`` (towards the goal at the
    preferred speed, relaxation ``tau``), :class:`BodySocialForce` (people and the robot, the
    robot with its real radius and velocity), its ``ObstacleForce`` (walls; vectorised as
    :class:`WallForce`) and its group forces
    ``GroupCoherenceForceAlt``, ``GroupRepulsiveForce`` and ``GroupGazeForceAlt``. The step
    is split into ``substeps`` of ``pysocialforce``'s own update (velocity capped at
    ``max_speed_factor`` times the preferred speed); during them the robot's agent moves
    along its actual path over the step; its own update is discarded. Arrival and re-entry
    as in :class:`OrcaCrowdModel`. Standing people keep their place (``pysocialforce`` caps
    their speed at 1.3 x 0).
    """

    def __init__(self, crowd: SocialForceCrowd, walls: np.ndarray, dt: float,
                 robot_position: np.ndarray, person_radius: float, robot_radius: float
                 ) -> None:
        psf = import_pysocialforce()
        from pysocialforce.utils import Config  # noqa: PLC0415

        p = crowd.params
        self.crowd = crowd
        self.params = p
        self.ids = crowd.ids
        self.n = n = crowd.ids.size
        self.person_radius = person_radius
        self.robot_radius = robot_radius
        self.legs = _Legs(crowd, p.arrive_dist, p.respawn)
        self._robot = np.asarray(robot_position, float).copy()
        state = np.zeros((n + 1, 7))
        state[:n, 0:2] = crowd.position
        state[:n, 2:4] = crowd.velocity
        state[:n, 4:6] = crowd.goal
        state[n, 0:2] = state[n, 4:6] = self._robot
        state[:, 6] = p.tau
        slot = {int(i): k for k, i in enumerate(crowd.ids)}
        groups = [[slot[i] for i in g] for g in crowd.groups]
        obstacles = [(w[0, 0], w[1, 0], w[0, 1], w[1, 1]) for w in np.asarray(walls)]
        self.sim = psf.Simulator(state, groups=groups, obstacles=obstacles or None)
        peds = self.sim.peds
        peds.step_width = dt / p.substeps
        peds.agent_radius = person_radius
        peds.max_speed_multiplier = p.max_speed_factor
        peds.max_speeds = p.max_speed_factor * peds.initial_speeds
        cfg = Config({
            "goal_attractive_force": {"factor": 1.0},
            "obstacle_force": {"factor": p.obstacle_factor, "sigma": p.obstacle_sigma,
                               "threshold": p.obstacle_threshold},
            "group_coherence_force_alt": {"factor": p.group_coherence},
            "group_repulsive_force": {"factor": p.group_repulsion,
                                      "threshold": p.group_repulsion_threshold},
            "group_gaze_force_alt": {"factor": p.group_gaze}})
        self.active = np.ones(n + 1, bool)
        radius = np.append(np.full(n, person_radius), robot_radius)
        library = [(psf.forces.GoalAttractiveForce(), 1.0)]
        if groups:
            library += [(psf.forces.GroupCoherenceForceAlt(), p.group_coherence),
                        (psf.forces.GroupRepulsiveForce(), p.group_repulsion),
                        (psf.forces.GroupGazeForceAlt(), p.group_gaze)]
        forces = []
        for f, factor in library:
            f.init(self.sim, cfg)
            f.factor = factor                  # Config() reads a 0 as "unset"
            forces.append(f)
        forces.append(BodySocialForce(peds, radius, p, n, self.active, groups))
        points = np.vstack(self.sim.env.obstacles) if self.sim.env.obstacles else np.zeros((0, 2))
        forces.append(WallForce(peds, points, p.obstacle_factor, p.obstacle_sigma,
                                p.obstacle_threshold, self.active))
        self.forces = forces
        self.dt = dt

    def observe(self) -> tuple[np.ndarray, np.ndarray]:
        s = self.sim.peds.state
        P, V = s[:self.n, 0:2].copy(), s[:self.n, 2:4].copy()
        P[~self.legs.present] = np.nan
        V[~self.legs.present] = np.nan
        return P, V

    def advance(self, dt: float, robot_position=None, robot_velocity=None) -> None:
        p = self.params
        peds = self.sim.peds
        h = dt / p.substeps
        peds.step_width = h
        new = self._robot if robot_position is None else np.asarray(robot_position, float)
        v_robot = (new - self._robot) / dt
        for j in range(p.substeps):
            s = peds.state
            s[self.n, 0:2] = self._robot + v_robot * (j * h)
            s[self.n, 2:4] = v_robot
            s[self.n, 4:6] = s[self.n, 0:2]
            with np.errstate(invalid="ignore", divide="ignore"):   # 0/0 in the gaze force
                F = sum(f.get_force() for f in self.forces)        # at a goal
            with np.errstate(invalid="ignore", divide="ignore"):   # its 0/0 speed cap
                peds.step(np.nan_to_num(F))
            del peds.ped_states[:-1]
            del peds.group_states[:-1]
        self._robot = new.copy()
        self._respawn()

    def _respawn(self) -> None:
        legs = self.legs
        s = self.sim.peds.state
        P = s[:self.n, 0:2]
        for g in legs.arrived(P):
            m = legs.members[g]
            legs.arrivals[m] += 1
            legs.present[m] = False
            self.active[m] = False
            s[m, 0:2] = legs.park[m]
            s[m, 2:4] = 0.0
            s[m, 4:6] = legs.park[m]
        if not legs.respawn:
            return
        for g, m in enumerate(legs.members):
            if legs.present[m[0]] or not legs.walking[g]:
                continue
            if legs.entry_clear(g, P, self._robot, 2 * self.person_radius + 0.5,
                                self.person_radius + self.robot_radius + 1.0):
                s[m, 0:2] = legs.entry[m]
                s[m, 2:4] = legs.entry_velocity(g)
                s[m, 4:6] = legs.goal[m]
                legs.present[m] = True
                self.active[m] = True
                legs.leg_start[g] = legs.entry[m].mean(axis=0)


def build_crowd(scenario: Scenario, dt: float, person_radius: float = 0.3,
                robot_radius: float | None = None):
    """The motion model of ``scenario``'s crowd.

    ``robot_radius`` (m, the robot profile's) is needed by the reactive crowds, which see the
    robot with its real size; the others ignore it.
    """
    c = scenario.crowd
    if isinstance(c, LinearCrowd):
        return LinearCrowdModel(c, person_radius)
    if isinstance(c, ReplayCrowd):
        return ReplayCrowdModel(c)
    if isinstance(c, OrcaCrowd) or (isinstance(c, SocialForceCrowd) and c.params is not None):
        if robot_radius is None or not (math.isfinite(robot_radius) and robot_radius > 0):
            raise ValueError("robot_radius: the reactive crowds need the robot's radius (m)")
        cls = OrcaCrowdModel if isinstance(c, OrcaCrowd) else BodySocialForceCrowdModel
        return cls(c, scenario.walls, dt, scenario.start, person_radius, robot_radius)
    if isinstance(c, SocialForceCrowd):
        return SocialForceCrowdModel(c, scenario.walls, dt, scenario.start, person_radius)
    raise ValueError(f"scenario.crowd: unknown crowd type {type(c).__name__}")
