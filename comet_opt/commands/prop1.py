"""``comet-opt prop1``: check Proposition 1 (SPEC §6) on scenes, saving counterexamples.

Scene files always go through the scene pipeline (:func:`comet_opt.method.scene.plan`). Random
scenes go through the compiled check (:mod:`comet_opt.method.proposition1_fast`, extra
``[fast]``), which gives the pipeline's verdicts scene by scene and runs in ``--jobs`` worker
processes over chunks of the one random stream of ``--seed`` (the output does not depend on
the number of jobs); ``--reference`` (or a missing numba) runs the pipeline on them too.
"""

from __future__ import annotations

import os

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
    parser.add_argument("--jobs", type=int_at_least(1), default=os.cpu_count() or 1,
                        help="worker processes for random scenes (default: one per core; the "
                             "result does not depend on it)")
    parser.add_argument("--reference", action="store_true",
                        help="check random scenes with the scene pipeline itself (slow; the "
                             "compiled check is tested against it)")


class _Tally:
    """The counts and failure records of ``comet-opt prop1``, scene by scene."""

    def __init__(self, out_dir) -> None:
        self.out_dir = out_dir
        self.counts = {"scenes": 0, "premise": 0, "both_avoid": 0, "comet_le_phi1_fail": 0,
                       "comet_le_phi1_fail_with_premise": 0, "comparable_froz": 0,
                       "comet_le_froz_fail": 0}
        self.failures: list[dict] = []

    def add(self, name: str, chk: dict, scene_json) -> None:
        """One scene's verdicts (``Prop1Check.to_json()``); ``scene_json()`` gives the scene
        (called only for a scene that is saved)."""
        from pathlib import Path

        from comet_opt.core.files import write_json

        c = self.counts
        c["scenes"] += 1
        c["premise"] += chk["premise"]
        le1, lef = chk["comet_le_phi1"], chk["comet_le_froz"]
        if le1 is not None:
            c["both_avoid"] += 1
            if not le1:
                c["comet_le_phi1_fail"] += 1
                c["comet_le_phi1_fail_with_premise"] += chk["premise"]
        if lef is not None:
            c["comparable_froz"] += 1
            c["comet_le_froz_fail"] += not lef
        if le1 is False or lef is False:
            rec = {"scene": name, **chk}
            if self.out_dir is not None:
                path = write_json(self.out_dir / f"{Path(name).stem}.json",
                                  {**scene_json(), "proposition1": chk})
                rec["saved"] = str(path)
            self.failures.append(rec)

    def add_chunk(self, chunk, seed: int) -> None:
        """A :class:`~comet_opt.method.proposition1_fast.RandomCheck` chunk: the counts at
        once, the failures scene by scene (as :meth:`add` would)."""
        c = self.counts
        le1, lef, premise = chunk.le1, chunk.lef, chunk.premise.astype(bool)
        c["scenes"] += int(premise.shape[0])
        c["premise"] += int(premise.sum())
        c["both_avoid"] += int((le1 >= 0).sum())
        c["comet_le_phi1_fail"] += int((le1 == 0).sum())
        c["comet_le_phi1_fail_with_premise"] += int(((le1 == 0) & premise).sum())
        c["comparable_froz"] += int((lef >= 0).sum())
        c["comet_le_froz_fail"] += int((lef == 0).sum())
        import numpy as np

        from comet_opt.core.files import write_json

        for s in np.flatnonzero((le1 == 0) | (lef == 0)).tolist():
            name = f"random-{seed}-{chunk.start + s}"
            chk = _verdict_json(chunk, s)
            rec = {"scene": name, **chk}
            if self.out_dir is not None:
                rec["saved"] = str(write_json(self.out_dir / f"{name}.json",
                                              {**chunk.scenes[s], "proposition1": chk}))
            self.failures.append(rec)


def _verdict_json(v, s: int) -> dict:
    """``Prop1Check.to_json()`` of scene ``s`` of a :class:`RandomCheck` chunk."""
    import math

    def angle(x) -> float | None:
        x = float(x)
        return None if math.isnan(x) else x

    def opt(b) -> bool | None:
        return None if b < 0 else bool(b)

    premise = bool(v.premise[s])
    le1 = opt(int(v.le1[s]))
    return {"premise": premise, "comet_le_phi1": le1, "comet_le_froz": opt(int(v.lef[s])),
            "phi_com": angle(v.phi_com[s]), "phi_1": angle(v.phi_1[s]),
            "phi_froz": angle(v.phi_froz[s]), "counterexample": premise and le1 is False}


def _fast_available() -> bool:
    import importlib.util

    return importlib.util.find_spec("numba") is not None


def run(args) -> int:
    import sys
    import time

    import numpy as np

    from comet_opt.commands import UsageError
    from comet_opt.core.contracts import load_json, parse_scene
    from comet_opt.core.files import check_output_dir, json_text
    from comet_opt.method.examples import random_scene, scene_to_json
    from comet_opt.method.proposition1 import check_proposition1
    from comet_opt.method.scene import plan

    if not args.scenes and not args.random:
        raise UsageError("give scene files or --random N")
    out_dir = check_output_dir(args.out, "--out") if args.out else None
    tally = _Tally(out_dir)
    files = [(str(f), *parse_scene(load_json(f))) for f in args.scenes]

    def reference(name, robot, people, params) -> None:
        chk = check_proposition1(plan(robot, people, params)).to_json()
        tally.add(name, chk, lambda: scene_to_json(robot, people, params))

    for scene in files:
        reference(*scene)
    if args.random and (args.reference or not _fast_available()):
        rng = np.random.default_rng(args.seed)
        for i in range(args.random):
            reference(f"random-{args.seed}-{i}", *random_scene(rng))
    elif args.random:
        from comet_opt.method.proposition1_fast import check_random

        t0 = time.perf_counter()
        uncertain = 0
        for chunk in check_random(args.seed, args.random, jobs=args.jobs,
                                  want_scenes=out_dir is not None):
            uncertain += int(chunk.uncertain.sum())
            tally.add_chunk(chunk, args.seed)
        print(f"prop1: {args.random} random scenes in {time.perf_counter() - t0:.1f} s "
              f"({args.jobs} job(s)); {uncertain} near a decision threshold were checked by "
              "the scene pipeline", file=sys.stderr)
    print(json_text({"counts": tally.counts, "failures": tally.failures}))
    # a failure of the implied comparison under the premise refutes the proof's claim
    return 1 if tally.counts["comet_le_phi1_fail_with_premise"] else 0
