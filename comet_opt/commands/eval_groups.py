"""``comet-opt eval-groups``: score a group rule against labelled groups (ETH/UCY format)."""

from __future__ import annotations

import argparse

from . import finite_float, int_at_least

NAME = "eval-groups"
HELP = "score a group rule against labelled groups of an ETH/UCY sequence (obsmat + groups.txt)"

#: The rule that scored best on ETH, Hotel and zara01 (docs/groups-eval.md).
DEFAULT_RULE = "persistent"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from comet_opt.core.params import GROUP_RULES

    parser.add_argument("--obsmat", required=True, help="obsmat.txt (plain or gzip)")
    parser.add_argument("--groups", required=True, help="groups.txt (one group of IDs per line)")
    parser.add_argument("--rule", choices=GROUP_RULES, default=DEFAULT_RULE,
                        help=f"group rule (default {DEFAULT_RULE}; 'paper' is eqs. 5-6)")
    parser.add_argument("--gamma", type=finite_float(0.0, strict=True), default=None,
                        help="Gamma of eqs. 5-6 (m)")
    parser.add_argument("--max-heading-diff", type=finite_float(0.0, high=180.0), default=None,
                        help="heading bound of the heading/persistent rules (degrees)")
    parser.add_argument("--window", type=int_at_least(1), default=15,
                        help="frames per evaluation window (default 15)")
    parser.add_argument("--dt", type=finite_float(0.0, strict=True), default=0.4,
                        help="time between obsmat samples (s, default 0.4)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def run(args: argparse.Namespace) -> int:
    import math

    from comet_opt.core.files import json_text
    from comet_opt.core.params import CometParams
    from comet_opt.evaluation.groups import evaluate

    from ..datasets import read_groups, read_obsmat

    changes: dict = {"rule": args.rule}
    if args.gamma is not None:
        changes["gamma"] = args.gamma
    if args.max_heading_diff is not None:
        changes["max_heading_diff"] = math.radians(args.max_heading_diff)
    params = CometParams(**changes)
    trajectories = read_obsmat(args.obsmat, dt=args.dt)
    truth = read_groups(args.groups)
    result = evaluate(trajectories, truth, params, window=args.window)
    out = result.to_json()
    if args.json:
        print(json_text(out))
        return 0
    print(f"rule {out['rule']}: {out['frames']} frames, {out['people']} people, "
          f"{out['true_groups']} labelled groups")
    print(f"{'measure':<22}{'whole P':>9}{'R':>7}{'F1':>7}   "
          f"{str(args.window) + '-frame P':>11}{'R':>7}{'F1':>7}")
    for key, label in (("pairwise", "pairwise"), ("group_correctness", "group correct. (T=1)"),
                       ("gmitre", "G-MITRE")):
        w, v = out["whole"][key], out["windowed"][key]
        print(f"{label:<22}{w['precision']:>9.3f}{w['recall']:>7.3f}{w['f1']:>7.3f}   "
              f"{v['precision']:>11.3f}{v['recall']:>7.3f}{v['f1']:>7.3f}")
    return 0
