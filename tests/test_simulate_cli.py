"""comet-opt simulate as a user drives it: plug-in files, typed planner options, atomic
outputs, resuming, and a report that labels every metric (the environment's verdicts)."""

from __future__ import annotations

import csv
import re
import textwrap

import pytest

from comet_opt.cli import main
from comet_opt.evaluation import report as report_mod
from comet_opt.evaluation.metrics import METRIC_COLUMNS
from comet_opt.evaluation.report import LABELS, planner_colours

PLUGIN = textwrap.dedent('''
    from dataclasses import dataclass

    from comet_opt.core.planning import Command
    from comet_opt.planners import BasePlanner, PlannerOptions, register_planner


    @dataclass(frozen=True)
    class CrawlOptions(PlannerOptions):
        speed: float = 0.3


    class Crawl(BasePlanner):
        Options = CrawlOptions
        name = "crawl"

        def step(self, obs):
            return Command(self.options.speed, 0.0, mode="free")


    register_planner("crawl", Crawl, replace=True)
''')


def _args(out, *extra):
    return ["simulate", "--peds", "0", "--trials", "2", "--no-progress", "--no-figures",
            "--out", str(out), *extra]


@pytest.fixture
def plugin(tmp_path):
    path = tmp_path / "crawl_plugin.py"
    path.write_text(PLUGIN)
    return path


def test_a_plugin_file_runs_in_worker_processes_without_pythonpath(tmp_path, plugin, capsys):
    out = tmp_path / "run"
    assert main(_args(out, "--plugin", str(plugin), "--planners", "crawl", "dwa",
                      "--jobs", "2", "--planner-option", "crawl.speed=0.5")) == 0
    rows = list(csv.DictReader((out / "trials.csv").open()))
    assert {r["planner"] for r in rows} == {"crawl", "dwa"} and len(rows) == 4
    crawl = [r for r in rows if r["planner"] == "crawl"]
    # 18 m at 0.5 m/s (the option reached the workers) = 36 s; at the default 0.3, 60 s
    assert all(float(r["time_to_goal"]) < 40 for r in crawl)
    printed = capsys.readouterr().out
    assert "2 job(s)" in printed and "on 2 idle core(s)" in printed


def test_planner_options_are_typed_and_an_unknown_key_is_one_line(tmp_path, capsys):
    assert main(_args(tmp_path / "a", "--planners", "dwa-comet",
                      "--planner-option", "dwa-comet.max_deviaton=0.5")) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "max_deviaton" in err and "max_deviation" in err
    assert main(_args(tmp_path / "b", "--planners", "dwa-comet",
                      "--planner-option", "dwa-comet.max_deviation=wide")) == 2
    assert main(_args(tmp_path / "c", "--planners", "dwa",
                      "--planner-option", "mpc-comet.horizon=12")) == 2
    assert main(_args(tmp_path / "d", "--planners", "dwa", "--planner-option", "dwa")) == 2
    assert not any((tmp_path / n).exists() for n in "abcd")
    assert main(_args(tmp_path / "e", "--planners", "dwa-comet",
                      "--planner-option", "dwa-comet.dwa.predict_time=2.4")) == 0


def test_an_existing_out_is_refused_unless_overwrite_or_resume(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(_args(out, "--planners", "dwa")) == 0
    first = (out / "trials.csv").read_text()
    assert main(_args(out, "--planners", "dwa")) == 2
    assert "--overwrite" in capsys.readouterr().err
    assert (out / "trials.csv").read_text() == first
    # resume: the two trials are kept, two new seeds run
    assert main(["simulate", "--peds", "0", "--trials", "4", "--no-progress", "--no-figures",
                 "--planners", "dwa", "--out", str(out), "--resume"]) == 0
    assert "2 run (2 kept from before)" in capsys.readouterr().out
    rows = list(csv.DictReader((out / "trials.csv").open()))
    assert [int(r["seed"]) for r in rows] == [0, 1, 2, 3]
    assert main(_args(out, "--planners", "dwa", "--overwrite")) == 0
    assert len(list(csv.DictReader((out / "trials.csv").open()))) == 2
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]   # no leftovers


def test_an_interrupted_run_leaves_the_previous_outputs_alone(tmp_path, monkeypatch):
    out = tmp_path / "run"
    assert main(["simulate", "--peds", "0", "5", "--trials", "1", "--no-progress",
                 "--planners", "dwa", "--out", str(out)]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(report_mod, "plot_trajectories", interrupted)
    with pytest.raises(KeyboardInterrupt):
        main(["simulate", "--peds", "0", "5", "--trials", "2", "--no-progress",
              "--planners", "dwa", "--out", str(out), "--overwrite"])
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_the_report_labels_every_metric_and_plugins_get_their_own_colours(tmp_path, plugin):
    assert set(METRIC_COLUMNS) <= set(LABELS)
    out = tmp_path / "run"
    assert main(["simulate", "--peds", "0", "5", "--trials", "1", "--no-progress",
                 "--planners", "dwa", "crawl", "--plugin", str(plugin), "--out",
                 str(out)]) == 0
    text = (out / "report.md").read_text()
    for raw in METRIC_COLUMNS:              # no raw column name as a row label
        assert not re.search(rf"^\| {raw} \|", text, re.M), raw
    for label in ("Freezing rate (halted >= 1 s)", "Collision rate (robot at fault)",
                  "Collision-free success rate", "Walk-ins per trial",
                  "No-admissible steps per trial", "Intrusions into medium-cohesion groups"):
        assert label in text
    colours = planner_colours(["dwa", "crawl", "mine", "dwa-comet"])
    assert len(set(colours.values())) == 4 and colours["dwa"] == "tab:red"


def test_paper_numbers_only_beside_the_corridor_and_counts_never_below_zero():
    from comet_opt.evaluation.report import cell_stats, table3_markdown

    rows = [{"planner": "dwa-comet", "peds": 20, "success": 1.0, "avg_deviation_deg": 10.0 + k,
             "frozen": 0.0, "path_length_norm": 1.1, "collision_at_fault": 0.0,
             "success_collision_free": 1.0, "walk_ins": float(k == 0)} for k in range(5)]
    assert "(*44.31*)" in table3_markdown(rows, ["dwa-comet"], [20], "corridor")
    assert "(*" not in table3_markdown(rows, ["dwa-comet"], [20], "reactive")
    assert cell_stats([0, 0, 0, 0, 1], nonnegative=True)["lo"] == 0.0
    assert cell_stats([0, 0, 0, 0, 1])["lo"] < 0.0
