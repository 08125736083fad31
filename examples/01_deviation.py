"""Solve one deviation problem exactly, read its certificate, and verify the answer.

    python examples/01_deviation.py
"""

import math

from comet_opt.solvers import DeviationProblem, Zone
from comet_opt.solvers.exact import solve, verify

# A wall of one group in front of the robot (cohesion 4.2) and a looser group on the left.
problem = DeviationProblem(
    position=[0, 0], velocity=[0.5, 0], goal=[8, 1], horizon=2.0,
    zones=(Zone([[0.5, -3], [3, -3], [3, 0.4], [0.5, 0.4]], cohesion=4.2),
           Zone([[0.3, 0.3], [3, 0.3], [3, 3], [0.3, 3]], cohesion=1.5)))
result = solve(problem)
print(f"mode {result.mode}, phi {math.degrees(result.phi):.2f} deg, zone {result.zone}, "
      f"target {result.target.round(3).tolist()}, objective {result.objective:.3f} m")
cert = result.certificate
print("cuts (deg):", [round(math.degrees(c), 2) for c in cert.cuts])
for k, ivs in enumerate(cert.blocked_intervals()):
    print(f"zone {k} blocks", [tuple(round(math.degrees(x), 2) for x in iv) for iv in ivs])
print("free intervals:", [tuple(round(math.degrees(x), 2) for x in iv)
                          for iv in cert.free_intervals()])
check = verify(problem, result)
print("verified:", check.ok, sorted(k for k, ok in check.checks.items() if ok))
