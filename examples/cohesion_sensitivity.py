"""Cohesion of the human-labelled groups of ETH, Hotel and zara01, and its sensitivity.

For every frame and every labelled group with at least two members visible, computes C_tot with
the default constants and with each constant halved and doubled, and prints the share of
low / medium / high group-frames. This is the table in docs/method.md ("Cohesion defaults").

    python examples/cohesion_sensitivity.py [--data ../shared/data] [--every 5]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from comet_opt import CometParams, Group
from comet_opt.datasets import read_groups, read_obsmat
from comet_opt.method.cohesion import group_cohesion

SEQUENCES = {"ETH": "eth/seq_eth", "Hotel": "eth/seq_hotel", "zara01": "ucy/zara01"}


def group_frames(data: Path, every: int):
    """Yield (people, group) for labelled groups with >= 2 members in a frame."""
    for name, rel in SEQUENCES.items():
        traj = read_obsmat(data / rel / "obsmat.txt")
        groups = read_groups(data / rel / "groups.txt")
        for k in range(0, len(traj), every):
            people = traj.people(k)
            by_id = {p.id: p for p in people}
            for g in groups:
                members = [by_id[i] for i in g if i in by_id]
                if len(members) >= 2:
                    yield name, people, Group(tuple(members))


def shares(samples, params):
    levels = [group_cohesion(g, people, params).level for _, people, g in samples]
    n = len(levels)
    return {lv: levels.count(lv) / n for lv in ("low", "medium", "high")}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(Path(__file__).resolve().parents[1].parent
                                          / "shared" / "data"))
    ap.add_argument("--every", type=int, default=5, help="use every k-th frame")
    args = ap.parse_args(argv)
    samples = list(group_frames(Path(args.data), args.every))
    base = CometParams()
    tot = np.array([group_cohesion(g, p, base).C_tot for _, p, g in samples])
    print(f"{len(samples)} group-frames; C_tot quartiles "
          f"{np.round(np.percentile(tot, [25, 50, 75]), 2).tolist()}")
    print(f"{'setting':<18}{'low':>7}{'medium':>8}{'high':>7}")
    rows = [("defaults", base)]
    for k in ("K_p", "K_w", "K_s", "eta", "tau_low", "tau_high"):
        for f in (0.5, 2.0):
            v = getattr(base, k) * f
            try:
                rows.append((f"{k} x{f:g}", base.with_(**{k: v})))
            except ValueError:
                continue
    for name, prm in rows:
        s = shares(samples, prm)
        print(f"{name:<18}{s['low']:7.2f}{s['medium']:8.2f}{s['high']:7.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
