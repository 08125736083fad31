"""The command line contracts of SPEC §6 (deviation, plan) and their bad-input handling."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest

from comet_opt.cli import main

PROBLEM = {"robot": {"position": [0, 0], "velocity": [0.5, 0], "goal": [8, 1]},
           "horizon": 2.0,
           "zones": [{"polygon": [[2, -1], [3, -1], [3, 1], [2, 1]], "cohesion": 4.2}],
           "constraint": "endpoint", "fallback_max_cohesion": 6.0}
SCENE = {"robot": {"position": [0, 0], "heading": 0.0, "velocity": [0.5, 0.0], "goal": [10, 0]},
         "people": [{"id": 1, "position": [3, 1], "velocity": [0, -1],
                     "face": {"position": [3, 1, 1.6], "orientation": [-1, 0, 0]}}],
         "params": {"gamma": 1.5, "t_h": 1.0}}


def run_cli(capsys, tmp_path, args, payload=None):
    if payload is not None:
        f = tmp_path / "in.json"
        f.write_text(payload if isinstance(payload, str) else json.dumps(payload))
        args = [args[0], str(f), *args[1:]]
    code = main(args)
    out, err = capsys.readouterr()
    return code, out, err


def test_deviation_contract(capsys, tmp_path):
    code, out, err = run_cli(capsys, tmp_path, ["deviation"], PROBLEM)
    assert code == 0 and err == ""
    res = json.loads(out)
    assert set(res) == {"mode", "phi", "target", "zone", "objective"}
    assert res["mode"] == "free" and res["phi"] == 0.0 and res["zone"] is None
    assert res["target"] == pytest.approx([1.0, 0.0])
    assert res["objective"] == pytest.approx(math.hypot(7, 1))


def test_deviation_avoid_fallback_and_null_cohesion(capsys, tmp_path):
    wall = {"polygon": [[0.5, -3], [3, -3], [3, 3], [0.5, 3]], "cohesion": None}
    p = dict(PROBLEM, zones=[wall])
    res = json.loads(run_cli(capsys, tmp_path, ["deviation"], p)[1])
    assert res["mode"] == "avoid" and res["phi"] == pytest.approx(math.pi / 3)
    ring = [[[0.5, -2], [2, -2], [2, 2], [0.5, 2]], [[-2, 0.5], [2, 0.5], [2, 2], [-2, 2]],
            [[-2, -2], [-0.5, -2], [-0.5, 2], [-2, 2]], [[-2, -2], [2, -2], [2, -0.5], [-2, -0.5]]]
    zones = [{"polygon": z, "cohesion": c} for z, c in zip(ring, [5, 2, None, 7], strict=True)]
    res = json.loads(run_cli(capsys, tmp_path, ["deviation"], dict(PROBLEM, zones=zones))[1])
    assert res["mode"] == "fallback" and res["zone"] == 1
    res = json.loads(run_cli(capsys, tmp_path, ["deviation"],
                             dict(PROBLEM, zones=zones, fallback_max_cohesion=1.0))[1])
    assert res == {"mode": "infeasible", "phi": None, "target": None, "zone": None,
                   "objective": None}


def test_polygon_vertices_in_any_order(capsys, tmp_path):
    z = {"polygon": [[3, 3], [0.5, -3], [0.5, 3], [3, -3], [1, 0]], "cohesion": 1.0}
    res = json.loads(run_cli(capsys, tmp_path, ["deviation"], dict(PROBLEM, zones=[z]))[1])
    assert res["phi"] == pytest.approx(math.pi / 3)


def bad(problem_patch=None, robot_patch=None, drop=None):
    p = json.loads(json.dumps(PROBLEM))
    p.update(problem_patch or {})
    p["robot"].update(robot_patch or {})
    if drop:
        where, key = drop
        (p if where is None else p[where]).pop(key)
    return p


@pytest.mark.parametrize("payload,field", [
    (bad(drop=("robot", "position")), "robot.position"),
    (bad(drop=(None, "horizon")), "horizon"),
    (bad(robot_patch={"velocity": [0, 0]}), "robot.velocity"),
    (bad(robot_patch={"goal": [1]}), "robot.goal"),
    (bad({"horizon": 0}), "horizon"),
    (bad({"horizon": -1}), "horizon"),
    (bad({"zones": [{"polygon": []}]}), "zones[0].polygon"),
    (bad({"zones": [{"polygon": [[0, "a"]]}]}), "zones[0].polygon[0]"),
    (bad({"zones": [{"polygon": [[0, 0]], "cohesion": "high"}]}), "zones[0].cohesion"),
    (bad({"constraint": "segment"}), "constraint"),
    (bad({"fallback_max_cohesion": "x"}), "fallback_max_cohesion"),
    ('{"robot": {"position": [0, 0], "velocity": [NaN, 0], "goal": [1, 1]}, "horizon": 1}',
     "robot.velocity"),
    ('{"robot": {"position": [0, 0], "velocity": [1, 0], "goal": [1, 1]}, "horizon": Infinity}',
     "horizon"),
    ("not json", "not valid JSON"),
    ("[1, 2]", "problem"),
])
def test_deviation_bad_input(capsys, tmp_path, payload, field):
    code, out, err = run_cli(capsys, tmp_path, ["deviation"], payload)
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and field in err


def test_missing_file(capsys, tmp_path):
    code, out, err = run_cli(capsys, tmp_path, ["deviation", str(tmp_path / "nope.json")])
    assert code == 2 and out == "" and "cannot read" in err


def test_plan_contract_and_plot(capsys, tmp_path):
    png = tmp_path / "scene.png"
    code, out, err = run_cli(capsys, tmp_path, ["plan", "--plot", str(png)], SCENE)
    assert code == 0, err
    res = json.loads(out)
    for key in ("groups", "individuals", "frozone", "comet"):
        assert key in res
    assert res["individuals"] == [1] and res["groups"] == []
    assert set(res["frozone"]) >= {"mode", "phi", "phi_1", "phi_2"}
    assert set(res["comet"]) == {"mode", "phi", "target", "zone", "objective"}
    assert png.stat().st_size > 1000


def test_plan_groups_sorted_with_components(capsys, tmp_path):
    people = [{"id": 9, "position": [3, 0.5], "velocity": [0, 0]},
              {"id": 4, "position": [3, -0.5], "velocity": [0, 0]},
              {"id": 2, "position": [5, 3], "velocity": [0, 0]},
              {"id": 7, "position": [5, 2.2], "velocity": [0, 0]}]
    res = json.loads(run_cli(capsys, tmp_path, ["plan"], dict(SCENE, people=people))[1])
    assert [g["members"] for g in res["groups"]] == [[2, 7], [4, 9]]
    g = res["groups"][1]
    assert g["C_p"] == pytest.approx(1.0) and g["C_s"] == pytest.approx(1.0)
    assert g["C_tot"] == pytest.approx(g["C_p"] + g["C_w"] + g["C_s"] + g["C_i"])
    assert g["potentially_freezing"] is True and g["level"] in ("low", "medium", "high")


@pytest.mark.parametrize("patch,field", [
    ({"people": [{"id": 1, "position": [3, 1]}]}, "people[0].velocity"),
    ({"people": [{"id": "a", "position": [3, 1], "velocity": [0, 0]}]}, "people[0].id"),
    ({"people": [{"id": 1, "position": [3, 1], "velocity": [0, 0]},
                 {"id": 1, "position": [4, 1], "velocity": [0, 0]}]}, "people[1].id"),
    ({"people": [{"id": 1, "position": [3, 1], "velocity": [0, 0],
                  "face": {"position": [3, 1], "orientation": [1, 0, 0]}}]},
     "people[0].face.position"),
    ({"params": {"gamma": -1}}, "params.gamma"),
    ({"params": {"unknown": 1}}, "params.unknown"),
    ({"robot": {"position": [0, 0], "velocity": [0, 0], "goal": [1, 0]}}, "robot.velocity"),
])
def test_plan_bad_input(capsys, tmp_path, patch, field):
    code, out, err = run_cli(capsys, tmp_path, ["plan"], dict(SCENE, **patch))
    assert code == 2 and out == "" and field in err


def test_installed_entry_point_and_example(tmp_path):
    f = tmp_path / "p.json"
    f.write_text(json.dumps(PROBLEM))
    proc = subprocess.run([sys.executable, "-m", "comet_opt.cli", "deviation", str(f)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and json.loads(proc.stdout)["mode"] == "free"
    proc = subprocess.run([sys.executable, "-m", "comet_opt.cli", "example", "--out",
                           str(tmp_path / "ex")], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "CoMet:" in proc.stdout and (tmp_path / "ex" / "scene.png").exists()


def test_prop1_command_counts_and_saves(capsys, tmp_path):
    code, out, _ = run_cli(capsys, tmp_path, ["prop1", "--random", "60", "--seed", "0",
                                              "--out", str(tmp_path / "cx")])
    res = json.loads(out)
    assert res["counts"]["scenes"] == 60
    assert res["counts"]["comet_le_phi1_fail_with_premise"] == 0 and code == 0
    for f in res["failures"]:
        saved = json.loads(open(f["saved"]).read())
        assert "robot" in saved and "proposition1" in saved
