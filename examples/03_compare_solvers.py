"""Every installed deviation solver on one crowded problem, checked against the exact answer.

    python examples/03_compare_solvers.py
"""

import math

from comet_opt.method.examples import example_scene
from comet_opt.method.scene import plan
from comet_opt.solvers import available_solvers, solve_deviation, solver_info
from comet_opt.solvers.exact import verify

robot, people, params = example_scene()
problem = plan(robot, people, params).problem          # the CoMet problem of the scene
reference = solve_deviation(problem, "exact")
print(f"{len(problem.zones)} zones; exact: {reference.mode}, "
      f"phi {math.degrees(reference.phi):+.3f} deg, objective {reference.objective:.4f} m")
print(f"{'solver':<16}{'status':<18}{'mode':<10}{'phi (deg)':>10}{'d objective':>13}"
      f"{'ms':>8}  verified")
for name in available_solvers():
    r = solve_deviation(problem, name)
    variant = solver_info(name).description.startswith("half-space")
    phi = "-" if r.phi is None else f"{math.degrees(r.phi):+.3f}"
    dobj = "-" if r.objective is None else f"{r.objective - reference.objective:+.2e}"
    # the half-space QPs solve a documented relaxation (target inside the disk): not verified
    ok = "variant" if variant else ("yes" if verify(problem, r).ok else "NO")
    print(f"{name:<16}{r.status:<18}{r.mode:<10}{phi:>10}{dobj:>13}"
          f"{r.solve_time * 1e3:>8.2f}  {ok}")
