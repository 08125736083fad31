"""``comet-opt plan SCENE.json [--plot out.png]``: groups, cohesion, PFZs and both deviations."""

from __future__ import annotations

NAME = "plan"
HELP = "plan one scene (SPEC §6 scene contract): groups, cohesion, PFZs, Frozone and CoMet"


def add_arguments(parser) -> None:
    parser.add_argument("scene", help="scene JSON file ('-' for standard input)")
    parser.add_argument("--plot", metavar="PNG", help="also draw the scene to this image")
    parser.add_argument("--solver", default="exact", help="deviation solver (default exact)")


def run(args) -> int:
    from comet_opt.core.contracts import load_json, parse_scene
    from comet_opt.core.files import check_output_file, json_text
    from comet_opt.method.proposition1 import check_proposition1
    from comet_opt.method.scene import plan
    from comet_opt.solvers import solver_info

    solver_info(args.solver)                           # an unknown solver: before any work
    if args.plot:
        check_output_file(args.plot, "--plot")
    robot, people, params = parse_scene(load_json(args.scene))
    scene = plan(robot, people, params, solver=args.solver)
    out = scene.to_json()
    out["proposition1"] = check_proposition1(scene).to_json()
    if args.plot:
        from comet_opt.plot import plot_scene

        out["plot"] = str(plot_scene(scene, args.plot))
    print(json_text(out))
    return 0
