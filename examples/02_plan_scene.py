"""Plan a crowded scene with CoMet and Frozone, print the groups and draw the picture.

    python examples/02_plan_scene.py [out.png]
"""

import math
import sys

from comet_opt import CometParams, Face, Person, RobotState
from comet_opt.method.proposition1 import check_proposition1
from comet_opt.method.scene import plan
from comet_opt.plot import plot_scene

robot = RobotState(position=[0, 0], heading=0.0, velocity=[1.0, 0.0], goal=[10, 0])
people = [
    # two friends standing and talking, face to face 1.2 m apart: high cohesion
    Person(1, [2.6, 0.8], [0, 0], Face([2.6, 0.8, 1.6], [0, -1, 0])),
    Person(2, [2.6, -0.4], [0, 0], Face([2.6, -0.4, 1.6], [0, 1, 0])),
    # a loose pair hurrying across from the left: low cohesion
    Person(3, [3.0, 1.6], [0.05, -0.9]), Person(4, [4.2, 2.2], [0.0, -1.3]),
]
scene = plan(robot, people, CometParams(t_h=2.5))
for rep in scene.reports:
    if rep.cohesion:
        print(rep.group.ids, f"C_tot={rep.cohesion.C_tot:.2f}", rep.cohesion.level,
              "potentially freezing" if rep.potentially_freezing else "")
print("CoMet", scene.comet.mode, f"{math.degrees(scene.comet.phi):+.1f} deg")
print("Frozone", scene.frozone.mode, f"{math.degrees(scene.frozone.phi):+.1f} deg")
print(check_proposition1(scene))
print("picture:", plot_scene(scene, sys.argv[1] if len(sys.argv) > 1 else "scene.png"))
