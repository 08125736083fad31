"""``comet-opt prop1``: check Proposition 1 (SPEC §6) on scenes, saving counterexamples."""

from __future__ import annotations

from . import int_at_least

NAME = "prop1"
HELP = "check Proposition 1 (phi_com <= phi_froz) on scene files or random scenes"


def add_arguments(parser) -> None:
    parser.add_argument("scenes", nargs="*", help="scene JSON files (SPEC §6 scene contract)")
    parser.add_argument("--random", type=int_at_least(0), default=0, metavar="N",
                        help="also check N random scenes")
    parser.add_argument("--seed", type=int_at_least(0), default=0,
                        help="seed of the random scenes")
    parser.add_argument("--out", metavar="DIR",
                        help="save every scene where a comparison fails to DIR as JSON")


def run(args) -> int:
    from pathlib import Path

    import numpy as np

    from comet_opt.commands import UsageError
    from comet_opt.core.contracts import load_json, parse_scene
    from comet_opt.core.files import check_output_dir, json_text, write_json
    from comet_opt.method.examples import random_scene, scene_to_json
    from comet_opt.method.proposition1 import check_proposition1
    from comet_opt.method.scene import plan

    if not args.scenes and not args.random:
        raise UsageError("give scene files or --random N")
    out_dir = check_output_dir(args.out, "--out") if args.out else None
    scenes = [(str(f), *parse_scene(load_json(f))) for f in args.scenes]
    rng = np.random.default_rng(args.seed)
    scenes += [(f"random-{args.seed}-{i}", *random_scene(rng)) for i in range(args.random)]
    counts = {"scenes": 0, "premise": 0, "both_avoid": 0, "comet_le_phi1_fail": 0,
              "comet_le_phi1_fail_with_premise": 0, "comparable_froz": 0,
              "comet_le_froz_fail": 0}
    failures = []
    for name, robot, people, params in scenes:
        scene = plan(robot, people, params)
        chk = check_proposition1(scene)
        counts["scenes"] += 1
        counts["premise"] += chk.premise
        if chk.comet_le_phi1 is not None:
            counts["both_avoid"] += 1
            if not chk.comet_le_phi1:
                counts["comet_le_phi1_fail"] += 1
                counts["comet_le_phi1_fail_with_premise"] += chk.premise
        if chk.comet_le_froz is not None:
            counts["comparable_froz"] += 1
            counts["comet_le_froz_fail"] += not chk.comet_le_froz
        if chk.comet_le_phi1 is False or chk.comet_le_froz is False:
            rec = {"scene": name, **chk.to_json()}
            if out_dir is not None:
                path = write_json(out_dir / f"{Path(name).stem}.json",
                                  {**scene_to_json(robot, people, params),
                                   "proposition1": chk.to_json()})
                rec["saved"] = str(path)
            failures.append(rec)
    print(json_text({"counts": counts, "failures": failures}))
    # a failure of the implied comparison under the premise refutes the proof's claim
    return 1 if counts["comet_le_phi1_fail_with_premise"] else 0
