"""``comet-opt example``: the worked example: plan one built-in crowded scene."""

from __future__ import annotations

import math

NAME = "example"
HELP = "plan the built-in crowded scene; print groups, cohesion, both deviations and a picture"


def add_arguments(parser) -> None:
    parser.add_argument("--out", default="out/example", metavar="DIR",
                        help="where to write scene.json and scene.png (default out/example)")


def run(args) -> int:
    from comet_opt.core.files import check_output_dir, write_json
    from comet_opt.method.examples import example_scene, scene_to_json
    from comet_opt.method.proposition1 import check_proposition1
    from comet_opt.method.scene import plan
    from comet_opt.plot import plot_scene

    out = check_output_dir(args.out, "--out")
    robot, people, params = example_scene()
    scene = plan(robot, people, params)
    write_json(out / "scene.json", scene_to_json(robot, people, params))
    png = plot_scene(scene, out / "scene.png")
    print(f"Scene: {len(people)} people, robot at {robot.position.tolist()} heading for "
          f"{robot.goal.tolist()}, t_h = {params.t_h} s")
    print(f"{'group':<12}{'C_p':>7}{'C_w':>7}{'C_s':>7}{'C_i':>7}{'C_tot':>8}  level   PFZ")
    for rep in scene.reports:
        if rep.cohesion is None:
            continue
        c = rep.cohesion
        print(f"{str(list(rep.group.ids)):<12}{c.C_p:7.2f}{c.C_w:7.2f}{c.C_s:7.2f}{c.C_i:7.2f}"
              f"{c.C_tot:8.2f}  {c.level:<7} {'yes' if rep.potentially_freezing else 'no'}")
    print(f"individuals: {scene.grouping.individuals}")

    def deg(x):
        return "undefined" if x is None else f"{math.degrees(x):+.1f} deg"

    f = scene.frozone
    print(f"Frozone: mode {f.mode}, phi_froz {deg(f.phi)} (phi_1 {deg(f.phi_1)}, "
          f"phi_2 {deg(f.phi_2)})")
    c = scene.comet
    zone = f", through zone {c.zone}" if c.zone is not None else ""
    print(f"CoMet:   mode {c.mode}, phi_com {deg(c.phi)}{zone}")
    chk = check_proposition1(scene)
    print(f"Proposition 1: premise {chk.premise}, |phi_com| <= |phi_1|: {chk.comet_le_phi1}, "
          f"|phi_com| <= |phi_froz|: {chk.comet_le_froz}")
    print(f"Picture: {png}")
    return 0
