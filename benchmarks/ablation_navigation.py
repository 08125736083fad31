"""Ablation of the ``ttc`` sampler's terms on the tuning seeds (issue 12, item 6).

    python benchmarks/ablation_navigation.py                 # seeds 1000-1049, 30 and 50 people
    python benchmarks/ablation_navigation.py --trials 100 --peds 50 --jobs 2
    python benchmarks/ablation_navigation.py --planner ttc-comet --variants "ttc (all terms)" \
        "hard speed cap (a deviation layer's slow-down)"

Each row is the ``ttc`` planner (``--planner``: or one of the sampler under a deviation layer,
``ttc-comet``, ``ttc-frozone``) with one term taken out or changed (``--planner-option``
values of :class:`comet_opt.planners.ttc.TTCSettings`), run on the corridor with the tuning
seeds ``1000 ..`` (never the evaluation seeds 0-99 of Table III) and judged by the
environment (``comet_opt.evaluation.metrics``). Printed: collision, at-fault collision,
success, collision-free success and halted (freezing) rates with Wilson 95 % intervals,
average deviation; written: ``--out``/ablation.csv (every trial, with a ``variant`` column)
and ``--out``/ablation.json (the table).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from comet_opt.evaluation.report import cell_stats, write_csv
from comet_opt.evaluation.trials import EvalConfig, run_sweep, sweep_specs

#: variant name -> overrides of the sampler's settings (``ttc`` options of the planner)
VARIANTS = {
    "ttc (all terms)": {},
    "horizon 2 s (DWA's former look-ahead)": {"horizon": 2.0},
    "no time-to-collision term": {"ttc_weight": 0.0},
    "no clearance term": {"clearance_weight": 0.0},
    "progress weight 1 (half)": {"progress_weight": 1.0},
    "progress weight 3": {"progress_weight": 3.0},
    "straight-line distance (no navigation function)": {"navigation": False},
    "no social margin from standing people": {"social_margin": 0.05},
    "people walk through walls (no wall-aware prediction)": {"predict_walls": False},
    "previous target not kept": {"keep_target": False},
    "no at-fault term": {"fault_weight": 0.0},
    "no braking copies of the fan": {"stop_times": ()},
    "hard speed cap (a deviation layer's slow-down)": {"cap_evasion": False},
}
RATES = ("collision", "collision_at_fault", "success", "success_collision_free", "frozen")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--peds", type=int, nargs="+", default=[30, 50])
    ap.add_argument("--trials", type=int, default=50)
    ap.add_argument("--seed", type=int, default=1000, help="first tuning seed (default 1000)")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--planner", default="ttc", choices=("ttc", "ttc-comet", "ttc-frozone"),
                    help="the sampler alone (default) or under a deviation layer")
    ap.add_argument("--variants", nargs="*", default=None,
                    help="run only these variants (names as printed)")
    ap.add_argument("--out", default="out/ablation")
    args = ap.parse_args()
    if args.seed < 100:
        ap.error("--seed: the ablation runs on tuning seeds, outside Table III's 0-99")
    names = args.variants or list(VARIANTS)
    unknown = [n for n in names if n not in VARIANTS]
    if unknown:
        ap.error(f"--variants: unknown {unknown}; choose from {list(VARIANTS)}")
    rows, table = [], []
    for name in names:
        config = EvalConfig(options={args.planner: {"ttc": VARIANTS[name]}})
        got, _ = run_sweep(sweep_specs("corridor", args.peds, [args.planner], args.trials,
                                       args.seed), config, jobs=args.jobs)
        for r in got:
            r["variant"] = name
        rows += got
        for n in args.peds:
            cell = [r for r in got if int(r["peds"]) == n]
            entry = {"variant": name, "peds": n, "trials": len(cell)}
            for m in RATES:
                entry[m] = cell_stats([float(r[m]) for r in cell], rate=True)
            entry["avg_deviation_deg"] = cell_stats([float(r["avg_deviation_deg"])
                                                     for r in cell])["mean"]
            table.append(entry)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    write_csv(rows, out / "ablation.csv")
    (out / "ablation.json").write_text(json.dumps(table, indent=1) + "\n")
    print(f"{args.planner} ablation, corridor, seeds {args.seed}-{args.seed + args.trials - 1} "
          f"(tuning seeds), Wilson 95 % intervals")
    print("| variant | people | collision | at fault | success | collision-free success "
          "| halted | deviation (deg) |")
    print("|---|---|---|---|---|---|---|---|")
    for e in table:
        cells = " | ".join(f"{e[m]['mean']:.2f} [{e[m]['lo']:.2f}, {e[m]['hi']:.2f}]"
                           for m in RATES)
        print(f"| {e['variant']} | {e['peds']} | {cells} | {e['avg_deviation_deg']:.1f} |")
    print(f"rows written to {out / 'ablation.csv'} and {out / 'ablation.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
