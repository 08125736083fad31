"""``comet-opt plan SCENE.json [--plot out.png]``: groups, cohesion, PFZs and both deviations.

With a native ``--solver`` (every one but ``exact`` and ``batched``) the scene is planned in a
worker process (:mod:`comet_opt.solvers.isolation`) under ``--time-limit``, so that a solver
that aborts or hangs ends the command with one line (exit 1) instead of taking it down.
"""

from __future__ import annotations

from . import finite_float

NAME = "plan"
HELP = "plan one scene (SPEC §6 scene contract): groups, cohesion, PFZs, Frozone and CoMet"


def add_arguments(parser) -> None:
    parser.add_argument("scene", help="scene JSON file ('-' for standard input)")
    parser.add_argument("--plot", metavar="PNG", help="also draw the scene to this image")
    parser.add_argument("--solver", default="exact", help="deviation solver (default exact)")
    parser.add_argument("--time-limit", type=finite_float(0.0, strict=True, high=3600.0),
                        default=10.0, metavar="S",
                        help="seconds per deviation problem for a native solver (default 10)")


def compute(robot, people, params, solver: str = "exact", plot: str | None = None,
            settings: dict | None = None, entry=None) -> dict:
    """The command's output for one scene (run here or in a worker process, where ``entry``,
    the solver's registry entry, registers a solver that only the caller knew)."""
    from comet_opt.method.proposition1 import check_proposition1
    from comet_opt.method.scene import plan
    from comet_opt.solvers import register_solver, registered_solvers

    if entry is not None and registered_solvers().get(solver) != entry:
        register_solver(solver, entry.module, entry.function, entry.extra, entry.kind,
                        entry.requires, entry.description, entry.family, entry.native,
                        entry.time_limit)

    scene = plan(robot, people, params, solver=solver, **(settings or {}))
    out = scene.to_json()
    out["proposition1"] = check_proposition1(scene).to_json()
    if plot:
        from comet_opt.plot import plot_scene

        out["plot"] = str(plot_scene(scene, plot))
    return out


def run(args) -> int:
    from comet_opt.core.contracts import load_json, parse_scene
    from comet_opt.core.files import check_output_file, json_text
    from comet_opt.solvers import SolverWorker, solver_info
    from comet_opt.solvers.isolation import GRACE

    info = solver_info(args.solver)                    # an unknown solver: before any work
    if args.plot:
        check_output_file(args.plot, "--plot")
    robot, people, params = parse_scene(load_json(args.scene))
    if not info.native:
        out = compute(robot, people, params, args.solver, args.plot)
    else:
        settings = {"time_limit": args.time_limit} if info.time_limit else {}
        with SolverWorker() as worker:                  # CoMet and Frozone: two problems
            out = worker.call(__name__, "compute", robot, people, params, args.solver,
                              args.plot, settings, info, timeout=2 * args.time_limit + GRACE)
    print(json_text(out))
    return 0
