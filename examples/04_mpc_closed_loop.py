"""The MPC carries out CoMet's deviation on a simulated TurtleBot 4, within its limits.

A standing, talking pair (high cohesion) blocks the straight line to the goal. Each control
period: plan the scene (groups, cohesion, PFZs, CoMet deviation), give the deviation and the
zones to the MPC, apply its (v, omega) to an exact unicycle, and check the command against the
profile's limits.

    python examples/04_mpc_closed_loop.py
"""

import math

import numpy as np

from comet_opt import CometParams, Face, Person, RobotState
from comet_opt.method.scene import plan
from comet_opt.models import get_profile
from comet_opt.models.unicycle import Unicycle
from comet_opt.solvers.mpc import MPCController, MPCObservation, MPCSettings

profile = get_profile("turtlebot4")
settings = MPCSettings(backend="rti-daqp")
mpc = MPCController(profile, settings)
model = Unicycle(settings.dt, "exact")
people = [Person(1, [3.0, 0.35], [0, 0], Face([3.0, 0.35, 1.6], [0, -1, 0])),
          Person(2, [3.0, -0.85], [0, 0], Face([3.0, -0.85, 1.6], [0, 1, 0]))]
goal = np.array([6.0, 0.0])
params = CometParams(t_h=2.0)
state = np.array([0.0, 0.0, 0.0, 0.0, 0.0])                    # x, y, theta, v, omega
closest, modes, worst, elapsed = math.inf, set(), 0.0, 0.0
for _ in range(300):
    v = profile.max_v          # CoMet rotates the intended velocity: top speed along the heading
    robot = RobotState(state[:2], state[2], v * np.array([math.cos(state[2]),
                                                          math.sin(state[2])]), goal)
    scene = plan(robot, people, params)
    cmd = mpc.step(MPCObservation(state, goal, scene.comet, list(scene.zones),
                                  np.zeros((len(scene.zones), 2)), people))
    modes.add(scene.comet.mode)
    dv = abs(cmd.v - state[3]) / settings.dt
    dw = abs(cmd.omega - state[4]) / settings.dt
    worst = max(worst, cmd.v / profile.max_v, abs(cmd.omega) / profile.max_omega,
                dv / profile.max_accel, dw / profile.max_alpha)
    nxt = model.step(np.r_[state[:3], cmd.v, cmd.omega], np.zeros(2))
    state = np.r_[nxt[:3], cmd.v, cmd.omega]
    elapsed += settings.dt
    closest = min(closest, min(np.hypot(*(state[:2] - p.position)) for p in people))
    if np.hypot(*(state[:2] - goal)) < 0.3:
        break
print(f"CoMet modes seen: {sorted(modes)}; pair cohesion "
      f"{[round(r.cohesion.C_tot, 2) for r in scene.reports if r.cohesion]}")
print(f"reached the goal in {elapsed:.1f} s: {np.hypot(*(state[:2] - goal)) < 0.3}; "
      f"closest approach to a person {closest:.2f} m")
print(f"largest command / limit ratio (speed, turn rate, accelerations): {worst:.3f} "
      f"(<= 1 means within the {profile.name} limits)")
