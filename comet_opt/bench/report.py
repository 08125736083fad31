"""The Markdown report of a benchmark run: machine, versions, settings, tables, plots.

Everything in the report is computed from the results CSV (and ``throughput.json`` when the
torch/numpy throughput was measured), so ``comet-opt bench --report-only`` regenerates it
without running anything.
"""

from __future__ import annotations

import datetime as _dt
import json
import math
import os
import platform
from collections import Counter, defaultdict
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from comet_opt.bench.tolerances import PROFILES, family_of, get_profile
from comet_opt.core.files import atomic_write

from .metrics import SHIFT, performance_profile, time_stats

__all__ = ["machine_info", "summarise", "write_report", "SolverSummary"]



def _packages() -> list[str]:
    """comet-opt and every dependency it declares (core and extras: the solver backends among
    them), read from the installed distribution's metadata (one list: pyproject.toml)."""
    import re

    try:
        reqs = metadata.requires("comet-opt") or []
    except metadata.PackageNotFoundError:
        reqs = []
    names = ["comet-opt"]
    for r in reqs:
        m = re.match(r"[A-Za-z0-9_.\-]+", r)
        if m and m.group(0) not in names:
            names.append(m.group(0))
    return names


def machine_info() -> dict[str, Any]:
    """CPU, cores, OS, Python, GPU and the versions of the solver packages."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    versions = {}
    for p in _packages():
        try:
            versions[p] = metadata.version(p)
        except metadata.PackageNotFoundError:
            pass
    gpu = "none"
    try:
        import torch

        if torch.cuda.is_available():
            gpu = torch.cuda.get_device_name(0)
    except ImportError:
        gpu = "torch not installed"
    return {"cpu": cpu, "cores": os.cpu_count(), "os": platform.platform(),
            "python": platform.python_version(), "gpu": gpu, "versions": versions,
            "load_average": (os.getloadavg() if hasattr(os, "getloadavg") else None)}


def _f(row: dict[str, str], key: str) -> float:
    v = row.get(key, "")
    try:
        return float(v) if v != "" else math.nan
    except ValueError:
        return math.nan


@dataclass
class SolverSummary:
    solver: str
    n: int
    success_rate: float
    median: float
    p90: float
    sgm: float
    max_residual: float
    median_abs_gap: float
    max_control_error: float
    warm_start_used: bool
    failures: Counter
    max_abs_gap: float = math.nan
    variant_rate: float = math.nan      # success graded as the documented relaxation


def summarise(rows: Sequence[dict[str, str]], kind: str, profile: str, run: str
              ) -> list[SolverSummary]:
    """Per-solver statistics of the rows of one (kind, profile, run)."""
    groups: dict[str, list[dict[str, str]]] = defaultdict(list)
    for r in rows:
        if r["kind"] == kind and r["profile"] == profile and r["run"] == run:
            groups[r["solver"]].append(r)
    out = []
    limit = get_profile(profile).time_limit if profile in PROFILES else 1.0
    for solver, rs in groups.items():
        t = [_f(r, "time_s") for r in rs]
        ok = [r["success"] == "1" for r in rs]
        st = time_stats(t, ok, limit)
        res = [x for x in (_f(r, "residual") for r in rs) if math.isfinite(x)]
        gaps = [abs(x) for x in (_f(r, "gap") for r in rs) if math.isfinite(x)]
        ce = [x for x in (_f(r, "control_error") for r in rs) if not math.isnan(x)]
        fails = Counter(_reason_class(r["reason"]) for r, s in zip(rs, ok, strict=True)
                        if not s)
        out.append(SolverSummary(solver, len(rs), float(np.mean(ok)), st["median"], st["p90"],
                                 st["sgm"], max(res) if res else math.nan,
                                 float(np.median(gaps)) if gaps else math.nan,
                                 max(ce) if ce else math.nan,
                                 any(r["warm_start_used"] == "1" for r in rs), fails,
                                 max(gaps) if gaps else math.nan, _variant_rate(rs)))
    out.sort(key=lambda s: (-s.success_rate, s.sgm))
    return out


def _variant_rate(rs) -> float:
    v = [r.get("variant_success", "") for r in rs]
    v = [x == "1" for x in v if x != ""]
    return float(np.mean(v)) if v else math.nan


def _reason_class(reason: str) -> str:
    for key in ("mode", "optimality gap", "verify", "fallback zone", "no angle", "status",
                "first control", "reference", "time limit", "hard timeout", "crashed",
                "Error", "error"):
        if key in reason:
            return key
    return reason[:40] or "?"


def _us(x: float) -> str:
    if not math.isfinite(x):
        return "-"
    us = x * 1e6
    return f"{us:,.0f}" if us >= 100 else f"{us:.1f}"


def _g(x: float) -> str:
    return "-" if not math.isfinite(x) else f"{x:.1e}"


def _table(summaries: list[SolverSummary], kind: str) -> list[str]:
    if not summaries:
        return ["(no rows)", ""]
    best = min((s.sgm for s in summaries if math.isfinite(s.sgm)), default=math.nan)
    if kind == "deviation":
        head = ("| solver | n | success | median (us) | p90 (us) | SGM (us) | SGM / best | "
                "max residual (m) | median abs gap (m) | warm start | failures |")
    else:
        head = ("| backend | n | success | median (us) | p90 (us) | SGM (us) | SGM / best | "
                "max residual | max first-control error | max plan error | warm start | "
                "failures |")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for s in summaries:
        ratio = s.sgm / best if math.isfinite(best) and best > 0 else math.nan
        extra = _g(s.median_abs_gap) if kind == "deviation" else \
            f"{_g(s.max_control_error)} | {_g(s.max_abs_gap)}"
        fails = ", ".join(f"{k} {v}" for k, v in s.failures.most_common(3)) or "-"
        ws = "yes" if s.warm_start_used else ("from rest" if kind == "mpc" else "no (repeat)")
        succ = f"{100 * s.success_rate:.1f} %"
        if math.isfinite(s.variant_rate):
            succ += f" (as relaxation: {100 * s.variant_rate:.0f} %)"
        lines.append(f"| {s.solver} | {s.n} | {succ} | {_us(s.median)} "
                     f"| {_us(s.p90)} | {_us(s.sgm)} | {ratio:.1f} | {_g(s.max_residual)} "
                     f"| {extra} | {ws} | {fails} |")
    lines.append("")
    return lines


def _family_table(rows, profile: str, run: str) -> list[str]:
    cells: dict[tuple[str, str], list[bool]] = defaultdict(list)
    fams, solvers = set(), set()
    for r in rows:
        if r["kind"] == "deviation" and r["profile"] == profile and r["run"] == run:
            key = f"{r['family']}/{r['constraint']}"
            cells[(r["solver"], key)].append(r["success"] == "1")
            fams.add(key)
            solvers.add(r["solver"])
    if not cells:
        return []
    fams_s = sorted(fams)
    lines = ["| solver | " + " | ".join(fams_s) + " |", "|---|" + "---|" * len(fams_s)]
    for s in sorted(solvers):
        vals = [cells.get((s, f)) for f in fams_s]
        lines.append(f"| {s} | " + " | ".join(
            "-" if not v else f"{100 * np.mean(v):.0f} %" for v in vals) + " |")
    lines.append("")
    return lines


def _profile_plot(rows, kind: str, profile: str, run: str, path: Path) -> bool:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sel = [r for r in rows if r["kind"] == kind and r["profile"] == profile and r["run"] == run]
    if not sel:
        return False
    solvers = sorted({r["solver"] for r in sel})
    cases = sorted({(r["testset"], r["case"]) for r in sel})
    ci = {c: i for i, c in enumerate(cases)}
    si = {s: j for j, s in enumerate(solvers)}
    T = np.full((len(cases), len(solvers)), np.inf)
    S = np.zeros_like(T, dtype=bool)
    for r in sel:
        i, j = ci[(r["testset"], r["case"])], si[r["solver"]]
        T[i, j] = _f(r, "time_s")
        S[i, j] = r["success"] == "1"
    taus, rho = performance_profile(T, S)
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    colours = plt.get_cmap("tab20").colors
    styles = ("-", "--", "-.", ":")
    for j, s in enumerate(solvers):
        ax.step(taus, rho[:, j], where="post", label=s, color=colours[j % len(colours)],
                linestyle=styles[(j // len(colours)) % len(styles)] if j >= len(colours)
                else styles[j % 2], linewidth=1.6)
    ax.set_xscale("log")
    ax.set_ylim(0, 1.02)
    ax.set_xlabel("tau: time / best time on the problem")
    ax.set_ylabel("fraction of problems solved within tau")
    ax.set_title(f"Dolan-More performance profile: {kind}, {profile}, {run}")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True


def _throughput_lines(tp: list[dict[str, Any]]) -> list[str]:
    if not tp:
        return []
    lines = ["## Batched exact solver throughput (problems per second)", "",
             "Same problems (the `random` family, 1-10 zones) side by side in one run; "
             "packing (`pack_batch`, Python) is shared by both batched solvers and listed "
             "apart. `agree`: torch and numpy gave the same modes, zones and angles "
             "(to 1e-12 rad) on the whole batch.", "",
             "| B | mode | exact, one at a time | numpy batched | torch batched | "
             "torch, 1 thread | pack_batch | device | agree |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in tp:
        def n(k, r=r):
            v = r.get(k)
            return "-" if v is None else f"{v:,.0f}"
        lines.append(f"| {r['B']} | {r.get('constraint', '')} | {n('exact_per_s')} | "
                     f"{n('numpy_per_s')} | {n('torch_per_s')} | {n('torch_1thread_per_s')} | "
                     f"{n('pack_per_s')} | {r.get('device', '-')} | {r.get('agree', '-')} |")
    lines.append("")
    return lines


def write_report(rows: Sequence[dict[str, str]], out_dir: str | Path,
                 testsets: Sequence[Any] = (), throughput: list[dict[str, Any]] | None = None,
                 command: str | Sequence[str] = "", machine: dict[str, Any] | None = None
                 ) -> Path:
    """Write ``report.md`` and the performance-profile PNGs into ``out_dir``.

    ``command``: the command line(s) that produced the results (several for a results file
    filled by several runs).
    """
    commands = [command] if isinstance(command, str) else list(command)
    commands = list(dict.fromkeys(c for c in commands if c))     # in order, once each
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    m = machine or machine_info()
    kinds = [k for k in ("deviation", "mpc") if any(r["kind"] == k for r in rows)]
    profiles = [p for p in PROFILES if any(r["profile"] == p for r in rows)]
    runs = [r for r in ("cold", "warm") if any(x["run"] == r for x in rows)]
    L = ["# comet-opt solver benchmark", "",
         f"Generated {_dt.datetime.now(_dt.UTC):%Y-%m-%d %H:%M UTC}"
         + (" from the results of " + "; ".join(f"`{c}`" for c in commands)
            if commands else "") + ".", "",
         "Success = found **and** correct: same mode as the exact solver (and the same "
         "fallback zone), objective within the profile's tolerance of the exact optimum, and "
         "admissible by the shapely checks of the independent checker `verify` at the "
         "profile's feasibility tolerance (deviation); backend success and first "
         "command within the profile's tolerance of converged ipopt (MPC). Times are wall "
         "times of the solver call (minimum over repeats), in microseconds; SGM = shifted "
         f"geometric mean with a {SHIFT * 1e6:.0f} us shift, failures counted at the "
         "profile's time limit (as in qpbenchmark); a run slower than the time limit fails. "
         "The half-space QPs (`qp-*`) solve a documented relaxation (the target may lie "
         "inside the disk: the robot slows down instead of turning): their success is "
         "graded on the paper's problem, and in brackets as the relaxation they are "
         "(`comet_opt.bench.agreement.compare`).", "",
         "## Machine", "",
         f"- CPU: {m['cpu']} ({m['cores']} logical cores); GPU: {m['gpu']}",
         f"- OS: {m['os']}; Python {m['python']}",
         f"- load average when the report was written: {m.get('load_average')}",
         "- versions: " + ", ".join(f"{k} {v}" for k, v in m["versions"].items()), ""]
    if testsets:
        L += ["## Test sets", "", "| name | kind | cases | families | exact modes / notes |",
              "|---|---|---|---|---|"]
        for ts in testsets:
            fam = Counter(getattr(c, "family", "") for c in ts.cases)
            if ts.kind == "deviation":
                modes = Counter(r["ref_mode"] for r in rows if r["testset"] == ts.name
                                and r["solver"] == "exact" and r["profile"] == profiles[0]
                                and r["run"] == runs[0]) if profiles and runs else Counter()
                note = ", ".join(f"{k} {v}" for k, v in sorted(modes.items()))
            else:
                note = ", ".join(f"{k}={v}" for k, v in ts.meta.items()
                                 if k in ("scenario", "peds", "every", "robot",
                                          "dropped_without_reference"))
            L.append(f"| {ts.name} | {ts.kind} | {len(ts)} | "
                     + ", ".join(f"{k} {v}" for k, v in sorted(fam.items())) + f" | {note} |")
        L.append("")
    L += ["## Profiles", "",
          "| profile | objective tol (m) | feasibility tol (m) | control tol | time limit (s) |",
          "|---|---|---|---|---|"]
    for p in profiles:
        pr = PROFILES[p]
        L.append(f"| {p} | {pr.objective_tol:g} | {pr.feasibility_tol:g} | "
                 f"{pr.control_tol:g} | {pr.time_limit:g} |")
    L += ["", "Settings passed to each solver (`{}` = the solver's own defaults):", ""]
    seen: dict[tuple[str, str], str] = {}
    for r in rows:
        seen.setdefault((r["profile"], r["solver"]), r["settings"] or "{}")
    for p in profiles:
        per = sorted((s, v) for (pp, s), v in seen.items() if pp == p)
        L.append(f"- **{p}**: " + "; ".join(f"{s} `{v}`" for s, v in per))
    L.append("")
    for p in profiles:
        L += [f"## Profile `{p}`", ""]
        for kind in kinds:
            for run in runs:
                L += [f"### {kind}, {run}", ""]
                L += _table(summarise(rows, kind, p, run), kind)
                png = f"perf_{kind}_{p}_{run}.png"
                if _profile_plot(rows, kind, p, run, out / png):
                    L += [f"![performance profile {kind} {p} {run}]({png})", ""]
            if kind == "deviation":
                refs = {(r["testset"], r["case"]): r.get("ref_verified") for r in rows
                        if r["kind"] == "deviation" and r["profile"] == p}
                ok = sum(v == "1" for v in refs.values())
                L += [f"Exact references accepted by every check of `verify` (1e-6 m): "
                      f"{ok} / {len(refs)}.", ""]
                L += [f"Success by family and constraint mode ({p}, cold):", ""]
                L += _family_table(rows, p, "cold")
    L += _throughput_lines(throughput or [])
    solvers = sorted({r["solver"] for r in rows})
    L += ["## Solver families", "",
          ", ".join(f"{s}: {family_of(s)}" for s in solvers), ""]
    text = "\n".join(L) + "\n"
    path = atomic_write(out / "report.md", text)
    atomic_write(out / "machine.json", json.dumps(m, indent=1, default=str) + "\n")
    return path
