"""CSV, Markdown report (a Table III layout with the paper's numbers), plots and animations.

Cells are means over trials with 95 % confidence intervals: Student's t for means, Wilson's
score interval for rates (freezing, success, collision). Normalised path length and time to
goal are averaged over the trials that reached the goal (a robot that froze half-way has a
short path); deviation and freezing over all trials.
"""

from __future__ import annotations

import csv
import io
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from comet_opt.core.files import atomic_write

from .trials import CSV_COLUMNS

__all__ = ["PAPER_TABLE3", "PAPER_SIZES", "LABELS", "planner_colours", "write_csv",
           "read_csv", "cell_stats",
           "summarise", "table3_markdown", "write_report", "plot_metrics", "plot_trajectories",
           "write_animation", "atomic_write_text"]

PAPER_SIZES = (10, 20, 30, 40, 50)
#: The paper's Table III (corridor, 10-50 pedestrians), keyed like our planners.
PAPER_TABLE3 = {
    "avg_deviation_deg": {"dwa": (43.80, 45.25, 41.78, 43.64, 49.88),
                          "dwa-frozone": (46.41, 46.67, 42.85, 50.80, 53.22),
                          "dwa-comet": (41.07, 44.31, 41.11, 37.47, 34.19)},
    "frozen": {"dwa": (0, 0.37, 0.39, 0.36, 0.44),
               "dwa-frozone": (0, 0.29, 0.25, 0.43, 0.57),
               "dwa-comet": (0, 0, 0, 0, 0)},
    "path_length_norm": {"dwa": (1.33, 1.31, 1.42, 1.47, 1.49),
                         "dwa-frozone": (1.46, 1.45, 1.55, 1.59, 1.51),
                         "dwa-comet": (1.12, 1.29, 1.27, 1.35, 1.35)},
}
RATES = ("frozen", "success", "collision", "collision_people", "collision_wall",
         "collision_at_fault", "success_collision_free")
ON_SUCCESS = ("path_length_norm", "time_to_goal")
#: A human label for every metric a report shows (SPEC §7).
LABELS = {"avg_deviation_deg": "Avg. deviation angle (deg)",
          "frozen": "Freezing rate (halted >= 1 s)",
          "path_length_norm": "Normalized path length", "success": "Success rate",
          "success_collision_free": "Collision-free success rate",
          "collision": "Collision rate (any)", "collision_people": "Collision rate (people)",
          "collision_wall": "Collision rate (walls)",
          "collision_at_fault": "Collision rate (robot at fault)",
          "walk_ins": "Walk-ins per trial",
          "no_admissible_steps": "No-admissible steps per trial",
          "freeze_events": "Freeze events per trial",
          "crowd_overlap": "Crowd overlap (share of steps)",
          "min_distance": "Min. gap to people (m)", "time_to_goal": "Time to goal (s)",
          "intrusions_high": "Intrusions into high-cohesion groups",
          "intrusions_medium": "Intrusions into medium-cohesion groups",
          "intrusions_low": "Intrusions into low-cohesion groups",
          "rms_lin_acc": "RMS linear acceleration (m/s^2)",
          "rms_ang_acc": "RMS angular acceleration (rad/s^2)",
          "rms_lin_jerk": "RMS linear jerk (m/s^3)",
          "rms_ang_jerk": "RMS angular jerk (rad/s^3)",
          "infeasible_steps": "CoMet infeasible steps per trial",
          "fallback_steps": "CoMet fallback steps per trial", "duration": "Trial duration (s)"}
COLORS = {"dwa": "tab:red", "dwa-frozone": "tab:blue", "dwa-comet": "tab:green",
          "mpc-comet": "tab:purple", "ttc": "tab:brown", "ttc-frozone": "tab:cyan",
          "ttc-comet": "tab:olive"}
#: Colours for planners without one of their own (plug-ins), handed out in report order.
_SPARE = ("tab:orange", "tab:pink", "tab:gray", "gold", "navy", "teal", "maroon", "lime",
          "black", "indigo")


def planner_colours(planners: Sequence[str]) -> dict[str, str]:
    """A distinct colour for every planner: the built-ins keep theirs, plug-ins get the next
    unused one (cycling only after every spare colour is taken)."""
    out = {p: COLORS[p] for p in planners if p in COLORS}
    spare = [c for c in _SPARE if c not in out.values()]
    k = 0
    for p in planners:
        if p not in out:
            out[p] = spare[k % len(spare)]
            k += 1
    return out



def _save_figure(fig, path) -> Path:
    """Lay out, write (creating the folder) and close a figure; returns the path."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    try:
        return atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=90))
    finally:
        plt.close(fig)

def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` to a temporary file beside ``path`` and rename it into place (mode
    0644; :func:`comet_opt.core.files.atomic_write`)."""
    return atomic_write(path, text)


def _fmt(v: Any) -> str:
    if isinstance(v, bool):
        return str(int(v))
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return f"{v:.6g}"
    return str(v)


def write_csv(rows: Sequence[Mapping[str, Any]], path: str | os.PathLike) -> Path:
    """One row per trial, columns :data:`~comet_opt.evaluation.trials.CSV_COLUMNS` first."""
    extra = sorted({k for r in rows for k in r} - set(CSV_COLUMNS))
    cols = list(CSV_COLUMNS) + extra
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for r in rows:
        w.writerow([_fmt(r.get(c, "")) for c in cols])
    return atomic_write_text(path, buf.getvalue())


def read_csv(path: str | os.PathLike) -> list[dict[str, Any]]:
    """Rows of a CSV written by :func:`write_csv`, numbers parsed."""
    out = []
    with open(path, newline="") as fh:
        for r in csv.DictReader(fh):
            row: dict[str, Any] = {}
            for k, v in r.items():
                if k in ("scenario", "planner"):
                    row[k] = v
                    continue
                try:
                    f = float(v)
                    row[k] = int(f) if k in ("peds", "seed") else f
                except ValueError:
                    row[k] = v
            out.append(row)
    return out


#: Metrics that cannot be negative: their t interval is cut at 0.
NONNEGATIVE = ("walk_ins", "no_admissible_steps", "freeze_events", "crowd_overlap",
               "intrusions_low", "intrusions_medium", "intrusions_high", "infeasible_steps",
               "fallback_steps", "avg_deviation_deg", "time_to_goal", "rms_lin_acc",
               "rms_ang_acc", "rms_lin_jerk", "rms_ang_jerk", "duration")


def cell_stats(values: Sequence[float], rate: bool = False,
               nonnegative: bool = False) -> dict[str, float]:
    """Mean and 95 % confidence interval of finite values (Wilson interval for a rate; a
    Student t interval otherwise, cut at 0 for a quantity that cannot be negative)."""
    x = np.asarray([v for v in values if v is not None and np.isfinite(v)], float)
    n = x.size
    if n == 0:
        return {"n": 0, "mean": math.nan, "lo": math.nan, "hi": math.nan}
    m = float(x.mean())
    if rate:
        z = 1.959963984540054
        den = 1 + z * z / n
        c = (m + z * z / (2 * n)) / den
        h = z * math.sqrt(m * (1 - m) / n + z * z / (4 * n * n)) / den
        return {"n": n, "mean": m, "lo": max(0.0, c - h), "hi": min(1.0, c + h)}
    if n == 1:
        return {"n": 1, "mean": m, "lo": math.nan, "hi": math.nan}
    from scipy.stats import t

    h = float(t.ppf(0.975, n - 1)) * float(x.std(ddof=1)) / math.sqrt(n)
    return {"n": n, "mean": m, "lo": max(0.0, m - h) if nonnegative else m - h, "hi": m + h}


def summarise(rows: Sequence[Mapping[str, Any]], metrics: Sequence[str]
              ) -> dict[tuple[str, int, str], dict[str, float]]:
    """``{(planner, peds, metric): cell_stats}`` over the rows."""
    out = {}
    cells: dict[tuple[str, int], list[Mapping[str, Any]]] = {}
    for r in rows:
        cells.setdefault((r["planner"], int(r["peds"])), []).append(r)
    for (p, n), rs in cells.items():
        for m in metrics:
            use = [r for r in rs if bool(r["success"])] if m in ON_SUCCESS else rs
            out[(p, n, m)] = cell_stats([float(r[m]) for r in use], m in RATES,
                                        m in NONNEGATIVE)
    return out


def _cell(s: Mapping[str, float], digits: int) -> str:
    if s["n"] == 0 or math.isnan(s["mean"]):
        return "–"
    if math.isnan(s["lo"]):
        return f"{s['mean']:.{digits}f}"
    return f"{s['mean']:.{digits}f} [{s['lo']:.{digits}f}, {s['hi']:.{digits}f}]"


#: Table III's metrics, and beside them the environment's verdicts on safety (SPEC §7).
TABLE3 = (("avg_deviation_deg", 1), ("frozen", 2), ("path_length_norm", 2),
          ("collision_at_fault", 2), ("success_collision_free", 2))
#: The other metrics of a report, with their digits.
BEYOND = (("success", 2), ("collision", 2), ("collision_people", 2), ("collision_wall", 2),
          ("walk_ins", 2), ("no_admissible_steps", 1), ("freeze_events", 2),
          ("crowd_overlap", 4), ("min_distance", 2), ("time_to_goal", 1),
          ("intrusions_low", 2), ("intrusions_medium", 2), ("intrusions_high", 2),
          ("rms_ang_jerk", 1))


def table3_markdown(rows: Sequence[Mapping[str, Any]], planners: Sequence[str],
                    sizes: Sequence[int], scenario: str = "corridor") -> str:
    """The Table III layout: metric x planner rows, crowd sizes as columns, paper in italics.

    Freezing is the halted rate; the at-fault collision rate and the collision-free success
    stand beside Table III's three metrics. Every cell is a mean with its 95 % interval.
    """
    present = {k for r in rows for k in r}
    beyond = tuple((m, d) for m, d in BEYOND if m in present)
    stats = summarise(rows, tuple(m for m, _ in TABLE3 + beyond if m in present))
    head = " | ".join(f"{n} peds" if n > 0 else "all" for n in sizes)
    lines = ["| Metric | Planner | " + head + " |",
             "|---|---|" + "---|" * len(sizes)]
    digits = dict(TABLE3)
    metrics = tuple(m for m, _ in TABLE3 if m in present)
    for m in metrics:
        for p in planners:
            cells = []
            for n in sizes:
                c = _cell(stats.get((p, n, m), {"n": 0, "mean": math.nan}), digits[m])
                paper = PAPER_TABLE3.get(m, {}).get(p)
                if paper is not None and n in PAPER_SIZES and scenario == "corridor":
                    c += f" (*{paper[PAPER_SIZES.index(n)]:g}*)"
                cells.append(c)
            lines.append(f"| {LABELS[m]} | {p} | " + " | ".join(cells) + " |")
    lines += ["", "Beyond Table III (same trials):", "",
              "| Metric | Planner | " + head + " |",
              "|---|---|" + "---|" * len(sizes)]
    for m, d in beyond:
        for p in planners:
            cells = [_cell(stats.get((p, n, m), {"n": 0, "mean": math.nan}), d)
                     for n in sizes]
            lines.append(f"| {LABELS[m]} | {p} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def plot_metrics(rows: Sequence[Mapping[str, Any]], planners: Sequence[str],
                 sizes: Sequence[int], path: str | os.PathLike, scenario: str = "") -> Path:
    """Each metric against crowd size, one line per planner with its 95 % interval."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    metrics = ("avg_deviation_deg", "frozen", "path_length_norm", "success_collision_free",
               "collision_at_fault", "collision")
    present = {k for r in rows for k in r}
    metrics = tuple(m for m in metrics if m in present) or ("avg_deviation_deg",)
    stats = summarise(rows, metrics)
    colours = planner_colours(planners)
    fig, axes = plt.subplots(2, 3, figsize=(13, 7))
    for ax in axes.ravel()[len(metrics):]:
        ax.axis("off")
    for ax, m in zip(axes.ravel(), metrics, strict=False):
        for p in planners:
            s = [stats.get((p, n, m), {"n": 0, "mean": math.nan, "lo": math.nan,
                                       "hi": math.nan}) for n in sizes]
            y = np.array([c["mean"] for c in s])
            lo = np.array([c["lo"] for c in s])
            hi = np.array([c["hi"] for c in s])
            ax.plot(sizes, y, "o-", color=colours[p], label=p)
            ok = np.isfinite(lo) & np.isfinite(hi)
            if ok.any():
                ax.fill_between(np.asarray(sizes)[ok], lo[ok], hi[ok], alpha=0.15,
                                color=colours[p])
            paper = PAPER_TABLE3.get(m, {}).get(p)
            if paper is not None and scenario == "corridor":
                ax.plot(PAPER_SIZES, paper, "x--", color=colours[p], alpha=0.5)
        ax.set_title(LABELS[m])
        ax.set_xlabel("crowd size")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(f"{scenario}: mean and 95 % CI per crowd size (x--: the paper's Table III)")
    return _save_figure(fig, path)


def _draw_scene(ax, trajectories, upto: int | None = None) -> None:
    first = trajectories[0]
    sc = first.scenario
    for w in sc.walls:
        ax.plot(w[:, 0], w[:, 1], "k-", lw=2)
    P = first.people_position if upto is None else first.people_position[:upto + 1]
    P = P.copy()
    if P.shape[0] > 1:                     # break the traces where people wrap around
        jump = np.hypot(*(P[1:] - P[:-1]).transpose(2, 0, 1)) > 1.0
        P[1:][jump] = np.nan
    for i in range(P.shape[1]):
        ax.plot(P[:, i, 0], P[:, i, 1], "-", color="0.8", lw=0.6)
    if upto is not None:
        k = min(upto, first.people_position.shape[0] - 1)
        ax.plot(first.people_position[k, :, 0], first.people_position[k, :, 1], "o",
                color="0.4", ms=4)
    colours = planner_colours([tr.planner for tr in trajectories])
    for tr in trajectories:
        X = tr.position if upto is None else tr.position[:upto + 1]
        ax.plot(X[:, 0], X[:, 1], "-", color=colours[tr.planner], lw=2, label=tr.planner)
        ax.plot(X[-1, 0], X[-1, 1], "s", color=colours[tr.planner], ms=5)
    ax.plot(*sc.start, "k^", ms=8)
    ax.plot(*sc.goal, "k*", ms=12)
    ax.set_aspect("equal")


def plot_trajectories(trajectories: Sequence, path: str | os.PathLike, title: str = "") -> Path:
    """Several planners on the same crowd (like the paper's Fig. 4)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sc = trajectories[0].scenario
    span = np.ptp(np.vstack([sc.start, sc.goal]), axis=0)
    fig, ax = plt.subplots(figsize=(12, max(3.5, 12 * (span[1] + 8) / (span[0] + 8) * 0.6)))
    _draw_scene(ax, trajectories)
    lo = np.minimum(sc.start, sc.goal) - 4
    hi = np.maximum(sc.start, sc.goal) + 4
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title(title or f"{sc.name}, {sc.peds} peds, seed {sc.seed}")
    return _save_figure(fig, path)


def write_animation(trajectories: Sequence, path: str | os.PathLike, every: int = 2,
                    fps: int = 10) -> Path:
    """A GIF of one crowd with the robot(s) moving, one frame every ``every`` steps."""
    import imageio.v2 as imageio
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sc = trajectories[0].scenario
    T = max(len(tr.t) for tr in trajectories)
    lo = np.minimum(sc.start, sc.goal) - 4
    hi = np.maximum(sc.start, sc.goal) + 4
    frames = []
    fig, ax = plt.subplots(figsize=(8, 4))
    for k in range(0, T, every):
        ax.clear()
        _draw_scene(ax, trajectories, upto=k)
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        t = k * trajectories[0].dt
        ax.set_title(f"{sc.name} {sc.peds} peds seed {sc.seed}  t = {t:.1f} s")
        fig.canvas.draw()
        frames.append(np.asarray(fig.canvas.buffer_rgba())[..., :3].copy())
    plt.close(fig)
    return atomic_write(path, lambda tmp: imageio.mimsave(tmp, frames, duration=1.0 / fps,
                                                          loop=0))


def write_report(rows: Sequence[Mapping[str, Any]], out: str | os.PathLike,
                 planners: Sequence[str], sizes: Sequence[int], scenario: str,
                 timing: Mapping[str, Any], figures: Sequence[str] = (),
                 command: str = "", notes: str = "") -> Path:
    """``report.md`` in ``out``: settings, timing, the Table III layout and the figures."""
    out = Path(out)
    n_trials = len(rows)
    per_cell = n_trials // max(1, len(planners) * len(sizes))
    lines = [f"# comet-opt simulate: {scenario}", "",
             f"Command: `{command}`" if command else "",
             "",
             f"{n_trials} trials ({per_cell} per cell), {timing.get('jobs', 1)} job(s) on "
             f"{timing.get('executor', 'local')}; wall time **{timing.get('wall_s', 0):.1f} s** "
             f"(sum of trial times {timing.get('trial_s', 0):.1f} s, CPU "
             f"{timing.get('trial_cpu_s', 0):.1f} s: "
             f"{timing.get('trial_cpu_s', 0) / max(1, timing.get('jobs', 1)):.1f} s on "
             f"{timing.get('jobs', 1)} idle core(s)).", "",
             "Cells: mean [95 % CI]; the paper's Table III value in italics in parentheses "
             "(corridor only). Rates use Wilson intervals; path length and time to goal are "
             "over successful trials only. Outcomes are judged by the environment from the "
             "trajectories (SPEC §7): freezing = halted for at least 1 s away from the goal; a "
             "collision is at fault when the robot moved faster than 0.05 m/s towards the "
             "person or wall at the first instant of contact, else a walk-in.", "",
             table3_markdown(rows, planners, sizes, scenario), ""]
    if notes:
        lines += [notes, ""]
    for f in figures:
        lines += [f"![{f}]({f})", ""]
    return atomic_write_text(out / "report.md", "\n".join(lines))
