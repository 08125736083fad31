"""Hostile input (issue 13, items 3-5 and 7): every case ends in a one-line error or a correct
answer, never a traceback, a hang or a native abort; output is always strict JSON.

Classes: bounded JSON reading (size, depth, huge integers, bytes that are not UTF-8), range
checks and unknown keys, degenerate zones, one-line argparse errors and early argument/output
checks, atomic 0644 files, perception readers, the crash boundary and the time limits of
native solvers, typed library errors, and the linear grouping behind ``comet-opt plan``. A
seeded fuzz loop mutates valid documents (bounded: a few hundred documents).
"""

from __future__ import annotations

import copy
import json
import math
import os
import stat
import sys
import time

import numpy as np
import pytest

from comet_opt.cli import main

PROBLEM = {"robot": {"position": [0, 0], "velocity": [0.5, 0], "goal": [8, 1]},
           "horizon": 2.0,
           "zones": [{"polygon": [[0.5, -1], [1.5, -1], [1.5, 1], [0.5, 1]], "cohesion": 4.2}]}
SCENE = {"robot": {"position": [0, 0], "heading": 0.0, "velocity": [0.5, 0.0], "goal": [10, 0]},
         "people": [{"id": 1, "position": [3, 1], "velocity": [0, -1],
                     "face": {"position": [3, 1, 1.6], "orientation": [-1, 0, 0]}},
                    {"id": 2, "position": [3, 1.6], "velocity": [0, -1]}],
         "params": {"gamma": 1.5, "t_h": 1.0}}


def _reject_constant(name):
    raise ValueError(f"not strict JSON: {name}")


def strict_json(text: str):
    """Parse ``text`` as strict JSON (``NaN`` / ``Infinity`` are errors)."""
    return json.loads(text, parse_constant=_reject_constant)


def cli(capsys, argv):
    """Run the command line in this process: ``(exit status, stdout, stderr)``."""
    try:
        code = main([str(a) for a in argv])
    except SystemExit as exc:                   # argparse
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def write(tmp_path, payload, name="in.json"):
    f = tmp_path / name
    if isinstance(payload, bytes):
        f.write_bytes(payload)
    else:
        f.write_text(payload if isinstance(payload, str) else json.dumps(payload))
    return f


def assert_one_line_error(code, out, err, *fields, status=2):
    assert code == status, (code, err)
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    for f in fields:
        assert f in lines[0], (f, lines[0])


def patched(doc, path, value):
    """A deep copy of ``doc`` with ``path`` (keys and indices) set to ``value``."""
    doc = json.loads(json.dumps(doc))
    cur = doc
    for k in path[:-1]:
        cur = cur[k]
    cur[path[-1]] = value
    return doc


# -- bounded, strict JSON reading -------------------------------------------------------------
def test_dev_zero_is_refused_after_the_size_cap(capsys):
    t0 = time.perf_counter()
    assert_one_line_error(*cli(capsys, ["deviation", "/dev/zero"]), "/dev/zero", "limit")
    assert time.perf_counter() - t0 < 30


@pytest.mark.parametrize("depth", [40, 100_000])
def test_deep_nesting_is_an_input_error(capsys, tmp_path, depth):
    f = write(tmp_path, "[" * depth + "]" * depth)
    assert_one_line_error(*cli(capsys, ["deviation", f]), "nested", str(f))


def test_non_utf8_names_the_file(capsys, tmp_path):
    f = write(tmp_path, b'{"robot": "\xff\xfe"}')
    assert_one_line_error(*cli(capsys, ["plan", f]), str(f), "UTF-8")


@pytest.mark.parametrize("digits", [400, 5000])
def test_huge_integer_is_a_one_line_error(capsys, tmp_path, digits):
    text = json.dumps(PROBLEM).replace('"horizon": 2.0', '"horizon": ' + "9" * digits)
    code, out, err = cli(capsys, ["deviation", write(tmp_path, text)])
    assert_one_line_error(code, out, err)
    assert "horizon" in err or "digits" in err


@pytest.mark.parametrize("path,value,field", [
    (("robot", "velocity"), [1e308, 0], "robot.velocity"),
    (("robot", "velocity"), [11.0, 0], "robot.velocity"),
    (("robot", "velocity"), [1e-300, 0], "robot.velocity"),
    (("robot", "position"), [1e8, 0], "robot.position[0]"),
    (("robot", "goal"), [0, -1e308], "robot.goal[1]"),
    (("horizon",), 61, "horizon"),
    (("zones", 0, "polygon", 1), [1e300, 0], "zones[0].polygon[1]"),
    (("zones", 0, "cohesion"), 1e300, "zones[0].cohesion"),
    (("zones", 0, "kind"), "blob", "zones[0].kind"),
    (("zones", 0, "members"), ["a"], "zones[0].members[0]"),
])
def test_deviation_numbers_are_range_checked(capsys, tmp_path, path, value, field):
    f = write(tmp_path, patched(PROBLEM, path, value))
    assert_one_line_error(*cli(capsys, ["deviation", f]), field)


@pytest.mark.parametrize("path,value,field", [
    (("people", 0, "velocity"), [0, -1e308], "people[0].velocity"),
    (("people", 0, "velocity"), [8, 8], "people[0].velocity"),
    (("people", 0, "position"), [1e308, 0], "people[0].position[0]"),
    (("people", 0, "id"), 10**30, "people[0].id"),
    (("people", 0, "face", "orientation"), [1e-300, 0, 0], "people[0].face.orientation"),
    (("robot", "heading"), 1e300, "robot.heading"),
    (("params",), {"inflation_sides": 65}, "params.inflation_sides"),
    (("params",), {"inflation_sides": 10**400}, "params.inflation_sides"),
    (("params",), {"gamma": 1e308}, "params.gamma"),
    (("params",), {"t_h": 1e6}, "params.t_h"),
    (("params",), {"static_speed": -0.1}, "params.static_speed"),
])
def test_scene_numbers_are_range_checked(capsys, tmp_path, path, value, field):
    f = write(tmp_path, patched(SCENE, path, value))
    assert_one_line_error(*cli(capsys, ["plan", f]), field)


def test_sizes_are_capped(capsys, tmp_path):
    zone = PROBLEM["zones"][0]
    f = write(tmp_path, dict(PROBLEM, zones=[zone] * 1001))
    assert_one_line_error(*cli(capsys, ["deviation", f]), "zones", "1000")
    ring = [[math.cos(t), math.sin(t)] for t in np.linspace(0, 6.28, 10_001)]
    f = write(tmp_path, dict(PROBLEM, zones=[{"polygon": ring, "cohesion": 1.0}]))
    assert_one_line_error(*cli(capsys, ["deviation", f]), "zones[0].polygon", "10000")
    f = write(tmp_path, dict(PROBLEM, zones=[{"polygon": ring[:9000], "cohesion": 1.0}] * 12))
    assert_one_line_error(*cli(capsys, ["deviation", f]), "zones", "100000")
    f = write(tmp_path, dict(PROBLEM, zones=[{"polygon": ring[:6000], "cohesion": 1.0}]))
    assert_one_line_error(*cli(capsys, ["deviation", f]), "zones", "edges", "5000")
    cloud = np.random.default_rng(0).uniform([0.5, -1], [1.5, 1], (9000, 2)).tolist()  # few edges
    f = write(tmp_path, dict(PROBLEM, zones=[{"polygon": cloud, "cohesion": 1.0}]))
    code, out, err = cli(capsys, ["deviation", f])
    assert code == 0 and strict_json(out)["mode"] == "avoid", err
    person = SCENE["people"][1]
    people = [dict(person, id=i) for i in range(10_001)]
    f = write(tmp_path, dict(SCENE, people=people))
    assert_one_line_error(*cli(capsys, ["plan", f]), "people", "10000")


@pytest.mark.parametrize("doc,path,key,hint", [
    (PROBLEM, (), "constrant", "constraint"),
    (PROBLEM, ("robot",), "velocty", "velocity"),
    (PROBLEM, ("zones", 0), "cohesin", "cohesion"),
    (SCENE, ("people", 0), "velocityy", "velocity"),
    (SCENE, ("people", 0, "face"), "orientaton", "orientation"),
    (SCENE, ("params",), "gama", "gamma"),
])
def test_unknown_keys_are_named_with_the_closest(capsys, tmp_path, doc, path, key, hint):
    doc = json.loads(json.dumps(doc))
    cur = doc
    for k in path:
        cur = cur[k]
    cur[key] = cur.get(hint, 1)
    cmd = "deviation" if "horizon" in doc else "plan"
    code, out, err = cli(capsys, [cmd, write(tmp_path, doc)])
    assert_one_line_error(code, out, err, key, repr(hint))


def test_misspelt_constraint_is_not_silently_ignored(capsys, tmp_path):
    path_doc = dict(PROBLEM, constraint="path")
    code, out, _ = cli(capsys, ["deviation", write(tmp_path, path_doc)])
    assert code == 0
    typo = dict(PROBLEM, constrant="path")
    assert_one_line_error(*cli(capsys, ["deviation", write(tmp_path, typo)]), "constrant")


def test_saved_scenes_and_problems_read_back(capsys, tmp_path):
    """What comet-opt writes (zone kinds and members, scene names, prop1 annotations) stays
    readable under the strict key checks."""
    from comet_opt.core.contracts import parse_deviation_problem, parse_scene
    from comet_opt.method.examples import example_scene, scene_to_json
    from comet_opt.method.scene import plan

    robot, people, params = example_scene()
    sp = plan(robot, people, params)
    back = parse_deviation_problem(json.loads(json.dumps(sp.problem.to_json())))
    assert [z.kind for z in back.zones] == [z.kind for z in sp.problem.zones]
    assert [z.members for z in back.zones] == [z.members for z in sp.problem.zones]
    doc = {**scene_to_json(robot, people, params), "name": "x", "proposition1": {}}
    back_people = parse_scene(doc)[1]
    assert [(p.id, p.position.tolist(), p.velocity.tolist()) for p in back_people] == \
        [(p.id, p.position.tolist(), p.velocity.tolist()) for p in people]


def test_output_is_strict_json_even_for_edge_parameters(capsys, tmp_path):
    # static_speed 0 and a group at rest: eq. 9 must not divide by zero
    scene = {"robot": SCENE["robot"], "params": {"static_speed": 0.0},
             "people": [{"id": 1, "position": [3, 0.2], "velocity": [0, 0]},
                        {"id": 2, "position": [3, -0.2], "velocity": [0, 0]}]}
    code, out, err = cli(capsys, ["plan", write(tmp_path, scene)])
    assert code == 0, err
    res = strict_json(out)
    assert res["groups"][0]["C_w"] == pytest.approx(3.0)


# -- degenerate zones (SPEC §5, §6: points and segments block nothing, never dropped) ---------
def test_zone_collinear_to_the_last_bit_is_a_segment():
    from comet_opt.core.problem import Zone

    z = Zone(np.array([[0.5, 0.0], [1.0, 0.0], [1.5, np.nextafter(0.0, 1.0)]]), 1.0)
    assert not z.has_interior and z.vertices.shape == (2, 2)
    assert z.vertices[0, 0] == 0.5 and z.vertices[1, 0] == 1.5
    assert z.shape.geom_type == "LineString"


def test_tiny_hull_edge_keeps_the_zone_blocking(capsys, tmp_path):
    kite = {"robot": {"position": [0, -1], "velocity": [0, 0.5], "goal": [0, 10]},
            "horizon": 3.0, "zones": [{"polygon": [[0, 0], [1e-300, 0], [1, 1], [-1, 1]],
                                       "cohesion": 1.0}]}
    ref = patched(kite, ("zones", 0, "polygon"), [[0, 0], [1, 1], [-1, 1]])
    a = strict_json(cli(capsys, ["deviation", write(tmp_path, kite)])[1])
    b = strict_json(cli(capsys, ["deviation", write(tmp_path, ref, "ref.json")])[1])
    assert a["mode"] == "avoid" and a == b


@pytest.mark.parametrize("polygon", [
    [[0.5, 0.0], [1.0, 0.0], [1.5, 5e-324]],          # area underflows to zero
    [[1.0, 0.0], [1.0, 0.0], [1.0, 0.0]],             # a point
    [[0.5, 0.0], [1.5, 0.0]],                         # a segment across the path
    [[0.5, -1.0], [1.0, -0.5], [1.5, 2e-16]],         # 1 ulp off collinear
])
def test_degenerate_zones_answer(capsys, tmp_path, polygon):
    doc = dict(PROBLEM, zones=[{"polygon": polygon, "cohesion": 1.0}])
    code, out, err = cli(capsys, ["deviation", write(tmp_path, doc)])
    assert code == 0, err
    assert strict_json(out)["mode"] == "free"          # a zone without interior blocks nothing


def test_inflation_zero_with_degenerate_groups(capsys, tmp_path):
    people = [{"id": i, "position": p, "velocity": [0.0, 0.0]}
              for i, p in enumerate([[1.0, 0.0], [1.5, 0.0], [2.0, 5e-324]])]
    for scene in ({"robot": SCENE["robot"], "people": people, "params": {"inflation": 0}},
                  {"robot": SCENE["robot"], "people": people[:1], "params": {"inflation": 0}}):
        code, out, err = cli(capsys, ["plan", write(tmp_path, scene)])
        assert code == 0, err
        res = strict_json(out)
        assert res["comet"]["mode"] == "free" and res["zones"]     # kept, blocks nothing


# -- command line: one-line argparse errors, checks before computing -------------------------
@pytest.mark.parametrize("argv,field", [
    (["deviation"], "problem"),
    (["nope"], "nope"),
    (["bench", "--repeats", "x"], "--repeats"),
    (["bench", "--throughput", "0"], "--throughput"),
    (["bench", "--hard-timeout", "nan"], "--hard-timeout"),
    (["verify", "--scenes", "-1"], "--scenes"),
    (["verify", "--n", "-1"], "--n"),
    (["verify", "--tol", "0"], "--tol"),
    (["perceive", "synthetic:2", "--out", "x", "--frames", "-1"], "--frames"),
    (["prop1", "--random", "-3"], "--random"),
    (["prop1", "--random", "3", "--jobs", "0"], "--jobs"),
    (["eval-groups", "--obsmat", "a", "--groups", "b", "--window", "0"], "--window"),
    (["simulate", "--preset", "bogus"], "--preset"),
    (["deviation", "p.json", "--time-limit", "-1"], "--time-limit"),
])
def test_argparse_errors_are_one_line(capsys, argv, field):
    assert_one_line_error(*cli(capsys, argv), field)


@pytest.mark.parametrize("argv", [
    ["verify", "--n", "4", "--scenes", "0", "--solvers", "batched", "--out", "{bad}"],
    ["bench", "--set", "tiny", "--solvers", "exact", "--mpc-backends", "none",
     "--throughput", "--out", "{bad}"],
    ["prop1", "--random", "2", "--out", "{bad}"],
    ["example", "--out", "{bad}"],
    ["simulate", "--preset", "smoke", "--out", "{bad}"],
    ["perceive", "synthetic:2", "--out", "{bad}"],
])
def test_unwritable_out_is_noticed_before_computing(capsys, tmp_path, argv):
    blocker = tmp_path / "file"
    blocker.write_text("")
    bad = blocker / "out"                     # a folder below a file: unwritable, even as root
    argv = [a.replace("{bad}", str(bad)) for a in argv]
    t0 = time.perf_counter()
    assert_one_line_error(*cli(capsys, argv), "--out")
    assert time.perf_counter() - t0 < 20      # before the work (a sweep, a benchmark)


@pytest.mark.parametrize("argv", [
    ["bench", "--set", "/dev/zero", "--solvers", "exact", "--mpc-backends", "none",
     "--throughput", "--out", "{tmp}/b"],
    ["verify", "--problems", "/dev/zero", "--solvers", "batched", "--scenes", "0"],
    ["bench", "--set", "{tmp}/garbage.jsonl", "--solvers", "exact", "--mpc-backends", "none",
     "--throughput", "--out", "{tmp}/b"],
])
def test_problem_set_files_are_bounded(capsys, tmp_path, argv):
    (tmp_path / "garbage.jsonl").write_bytes(b"\xff\xfe" + os.urandom(64))
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    assert_one_line_error(*cli(capsys, argv))


def test_plan_plot_path_checked_first(capsys, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    code, out, err = cli(capsys, ["plan", write(tmp_path, SCENE), "--plot", blocker / "x.png"])
    assert_one_line_error(code, out, err, "--plot")


# -- files: atomic, 0644 ------------------------------------------------------------------
@pytest.fixture
def umask022():
    old = os.umask(0o022)
    yield
    os.umask(old)


def test_writers_are_atomic_and_0644(tmp_path, umask022):
    from comet_opt.bench.agreement import verify_suite
    from comet_opt.bench.agreement import write_json as bench_write_json
    from comet_opt.core.files import atomic_write, write_json
    from comet_opt.evaluation.report import atomic_write_text, write_csv

    paths = [write_json(tmp_path / "a.json", {"x": float("nan"), "y": np.float32(1.5)}),
             atomic_write_text(tmp_path / "r.md", "# report\n"),
             write_csv([{"planner": "dwa"}], tmp_path / "t.csv")]
    bench_write_json(tmp_path / "b.json", {"k": 1})
    verify_suite(2, 0).save(tmp_path / "problems.json")
    paths += [tmp_path / "b.json", tmp_path / "problems.json"]
    for p in paths:
        assert stat.S_IMODE(p.stat().st_mode) == 0o644, p
    assert strict_json((tmp_path / "a.json").read_text()) == {"x": None, "y": 1.5}

    def failing(tmp):
        with open(tmp, "w") as fh:
            fh.write("half")
        raise OSError("disk full")

    target = tmp_path / "a.json"
    before = target.read_text()
    with pytest.raises(OSError):
        atomic_write(target, failing)
    assert target.read_text() == before                     # nothing half-written
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        ["a.json", "r.md", "t.csv", "b.json", "problems.json"])


def test_command_outputs_are_0644(capsys, tmp_path, umask022):
    code, _, err = cli(capsys, ["verify", "--n", "2", "--scenes", "0", "--solvers", "batched",
                                "--out", tmp_path / "v"])
    assert code == 0, err
    for p in (tmp_path / "v").rglob("*"):
        if p.is_file():
            assert stat.S_IMODE(p.stat().st_mode) == 0o644, p


# -- perception readers --------------------------------------------------------------------
def test_garbage_recording_is_one_line(capsys, tmp_path):
    pytest.importorskip("rosbags", reason="the rosbag2 reader needs rosbags (extra perception)")
    f = write(tmp_path, os.urandom(4096), "garbage.db3")
    assert_one_line_error(*cli(capsys, ["perceive", f, "--out", tmp_path / "o"]), str(f))


def test_garbage_onnx_model_is_one_line(capsys, tmp_path):
    pytest.importorskip("cv2", reason="perception needs opencv (extra perception)")
    f = write(tmp_path, os.urandom(4096), "garbage.onnx")
    code, out, err = cli(capsys, ["perceive", "synthetic:2", "--detector", f"yolo:{f}",
                                  "--out", tmp_path / "o", "--no-images"])
    assert_one_line_error(code, out, err, "yolo model", str(f))


@pytest.mark.parametrize("spec", ["synthetic:-1", "synthetic:abc", "synthetic:0",
                                  "synthetic:" + "9" * 5000])
def test_bad_synthetic_spec(capsys, tmp_path, spec):
    pytest.importorskip("cv2", reason="perception needs opencv (extra perception)")
    assert_one_line_error(*cli(capsys, ["perceive", spec, "--out", tmp_path / "o"]), "source")


# -- the crash boundary and time limits of native solvers --------------------------------------
CRASHING = '''
import os
import time


def crash(problem, **settings):
    os.write(2, b"free(): invalid pointer\\n")
    os.abort()


def hang(problem, **settings):
    time.sleep(120)


def raises(problem, **settings):
    raise ValueError("bad setting")
'''


@pytest.fixture
def plugin_solvers(tmp_path, monkeypatch):
    """``crash`` (os.abort), ``hang`` (sleeps) and ``raises``, registered from a real module
    that a spawned worker can import."""
    from comet_opt.solvers import register_solver, unregister_solver

    (tmp_path / "comet_opt_test_native_solvers.py").write_text(CRASHING)
    monkeypatch.syspath_prepend(str(tmp_path))
    for name in ("crash", "hang", "raises"):
        register_solver(name, "comet_opt_test_native_solvers", name)
    yield
    for name in ("crash", "hang", "raises"):
        unregister_solver(name)


def blocked_problem(n_zones=1):
    from comet_opt.core.contracts import parse_deviation_problem

    return parse_deviation_problem(dict(PROBLEM, zones=PROBLEM["zones"] * n_zones))


def test_native_abort_becomes_a_result(plugin_solvers):
    from comet_opt.solvers import SolverWorker

    with SolverWorker(timeout=60) as w:
        res = w.solve(blocked_problem(), "crash")
        assert res.status == "error" and res.mode == "infeasible" and res.phi is None
        assert res.extras["crashed"] == "SIGABRT"
        assert "free(): invalid pointer" in res.extras["message"]
        assert w.solve(blocked_problem(), "exact").mode == "avoid"     # a new worker
        assert w.starts == 2
        with pytest.raises(ValueError, match="bad setting"):
            w.solve(blocked_problem(), "raises")


def test_deviation_command_survives_an_abort(capfd, plugin_solvers, tmp_path):
    f = write(tmp_path, PROBLEM)
    code = main(["deviation", str(f), "--solver", "crash"])
    out, err = capfd.readouterr()                 # file descriptors: the child's output too
    assert code == 1
    assert len(err.strip().splitlines()) == 1 and "SIGABRT" in err, err
    res = strict_json(out)
    assert res["mode"] == "infeasible" and res["phi"] is None
    assert res["solver"]["status"] == "error"


def test_plan_command_survives_an_abort(capfd, plugin_solvers, tmp_path):
    code = main(["plan", str(write(tmp_path, SCENE)), "--solver", "crash"])
    out, err = capfd.readouterr()
    assert code == 1 and out == ""
    assert len(err.strip().splitlines()) == 1 and "SIGABRT" in err, err


def test_hanging_solver_is_killed_at_the_time_limit(capsys, plugin_solvers, tmp_path):
    from comet_opt.solvers import solve_isolated

    t0 = time.perf_counter()
    res = solve_isolated(blocked_problem(), "hang", timeout=1.0)
    assert time.perf_counter() - t0 < 30
    assert res.status == "time_limit" and res.extras["killed"] and res.mode == "infeasible"


def test_verify_and_bench_survive_an_abort(capsys, plugin_solvers, tmp_path):
    code, out, err = cli(capsys, ["verify", "--n", "2", "--scenes", "0", "--solvers", "crash",
                                  "--json"])
    assert code == 0, err
    s = strict_json(out)["solvers"][0]
    assert s["solver"] == "crash" and s["failures"] == 2
    code, out, err = cli(capsys, ["bench", "--set", "tiny", "--n", "1", "--solvers", "crash",
                                  "--profiles", "default", "--runs", "cold", "--repeats", "1",
                                  "--mpc-backends", "none", "--throughput", "--hard-timeout",
                                  "0", "--no-progress", "--out", tmp_path / "b"])
    assert code == 0, err
    import csv

    rows = list(csv.DictReader(open(tmp_path / "b" / "results.csv")))
    assert rows and all(r["status"] == "error" and r["success"] == "0" for r in rows)
    assert all("SIGABRT" in r["reason"] and "free(): invalid pointer" in r["reason"]
               for r in rows), rows[0]["reason"]


def test_exact_solver_stays_in_process():
    from comet_opt.solvers import SolverWorker, solve_isolated

    with SolverWorker() as w:
        assert solve_isolated(blocked_problem(), "exact", worker=w).mode == "avoid"
        assert w.starts == 0


@pytest.mark.parametrize("solver", ["miqcp", "nlp-ipopt", "nlp-fatrop", "nlp-sqp"])
def test_native_solvers_have_their_own_time_limit(solver):
    from comet_opt.solvers import available_solvers, solve_deviation, solver_info

    if solver not in available_solvers():
        pytest.skip(f"{solver} not installed (extra {solver_info(solver).extra})")
    res = solve_deviation(blocked_problem(), solver, time_limit=1e-9)
    assert res.status == "time_limit" and res.mode == "infeasible"
    assert res.extras["stages"][0]["status"] == "time_limit"
    assert solver_info(solver).time_limit


@pytest.mark.slow
def test_fatrop_on_many_zones_is_stopped(capsys, tmp_path):
    """The issue's file: nlp-fatrop ran past 60 s on 1,000 zones (fatrop cannot be stopped
    from inside: the worker is killed at the time limit plus the grace)."""
    from comet_opt.solvers import available_solvers

    if "nlp-fatrop" not in available_solvers():
        pytest.skip("nlp-fatrop not installed (casadi)")
    # 1,000 distinct zones (copies of one zone would be merged into one, issue 15)
    z = PROBLEM["zones"][0]
    zones = [dict(z, polygon=[[x + 0.001 * k, y] for x, y in z["polygon"]]) for k in range(1000)]
    f = write(tmp_path, dict(PROBLEM, zones=zones))
    t0 = time.perf_counter()
    code, out, err = cli(capsys, ["deviation", f, "--solver", "nlp-fatrop", "--time-limit", "1"])
    assert time.perf_counter() - t0 < 45
    assert code == 1 and len(err.strip().splitlines()) == 1
    assert strict_json(out)["solver"]["status"] == "time_limit"


# -- library errors (one root, typed, numpy scalars) ------------------------------------------
WRONG = [None, "abc", 1, 1.5, True, [1], [1, 2, 3], {"a": 1}, object(), np.float32(1.0),
         np.array([np.nan, 1.0]), [1e308, 1e308], -1, float("nan"), [[1, 2]]]


def _library_calls():
    from comet_opt.core.contracts import parse_deviation_problem, parse_scene
    from comet_opt.core.params import CometParams
    from comet_opt.core.problem import DeviationProblem, Zone
    from comet_opt.core.types import Face, Group, Person, RobotState
    from comet_opt.method.cohesion import group_cohesion
    from comet_opt.method.freezing_zone import group_zone, potentially_freezing_people
    from comet_opt.method.frozone import frozone_deviation
    from comet_opt.method.groups import classify_groups
    from comet_opt.method.scene import plan, plan_scene
    from comet_opt.solvers import solve_deviation, solve_isolated
    from comet_opt.solvers.exact import verify

    robot = RobotState([0, 0], 0.0, [0.5, 0], [10, 0])
    people = [Person(1, [3, 0.2], [0, 0]), Person(2, [3, -0.2], [0, 0])]
    params = CometParams()
    problem = blocked_problem()
    result = solve_deviation(problem)
    return {
        "Person": (Person, [1, [0, 0], [0, 0]]),
        "Face": (Face, [[0, 0, 1], [1, 0, 0]]),
        "RobotState": (RobotState, [[0, 0], 0.0, [0.5, 0], [10, 0]]),
        "Group": (Group, [tuple(people)]),
        "Zone": (Zone, [np.array([[0, 0], [1, 0], [0, 1]]), 1.0]),
        "DeviationProblem": (DeviationProblem, [[0, 0], [0.5, 0], [8, 1], 2.0, ()]),
        "solve_deviation": (solve_deviation, [problem, "exact"]),
        "solve_isolated": (solve_isolated, [problem, "exact"]),
        "verify": (verify, [problem, result, 1e-6]),
        "plan_scene": (plan_scene, [robot, people, params]),
        "plan": (plan, [robot, people, params]),
        "classify_groups": (classify_groups, [people, params]),
        "group_cohesion": (group_cohesion, [Group(tuple(people)), people, params]),
        "frozone_deviation": (frozone_deviation, [robot, people, params]),
        "group_zone": (group_zone, [Group(tuple(people)), params]),
        "potentially_freezing_people": (potentially_freezing_people, [robot, people, params]),
        "parse_scene": (parse_scene, [{"robot": {"position": [0, 0], "velocity": [1, 0],
                                                 "goal": [1, 1]}}]),
        "parse_deviation_problem": (parse_deviation_problem, [
            {"robot": {"position": [0, 0], "velocity": [1, 0], "goal": [1, 1]},
             "horizon": 1}]),
    }


def test_public_api_raises_only_its_own_errors():
    from comet_opt.core.errors import CometOptError

    leaks = []
    for name, (fn, args) in _library_calls().items():
        fn(*args)                                             # the valid call works
        for i in range(len(args)):
            for wrong in WRONG:
                a = list(args)
                a[i] = wrong
                try:
                    fn(*a)
                except CometOptError:
                    pass
                except Exception as exc:  # noqa: BLE001 - collected and reported below
                    leaks.append(f"{name} arg {i} = {wrong!r:.30}: {type(exc).__name__}: "
                                 f"{exc}"[:160])
    assert not leaks, "\n".join(leaks[:20])


def test_planner_api_raises_only_its_own_errors():
    from comet_opt.core.errors import CometOptError
    from comet_opt.core.planning import Observation
    from comet_opt.core.types import Person
    from comet_opt.models.profiles import get_profile
    from comet_opt.planners import make_planner
    from comet_opt.planners.base import PlannerContext

    ctx = PlannerContext(get_profile("turtlebot2"), 0.1)
    calls = {"make_planner": (make_planner, ["dwa-comet", ctx]),
             "get_profile": (get_profile, ["turtlebot2"]),
             "Observation": (Observation, [0.0, [0, 0], 0.0, 0.3, 0.0, [10, 0], ()])}
    for name in ("dwa", "dwa-frozone", "dwa-comet", "mpc-comet"):
        obs = Observation(0.0, [0, 0], 0.0, 0.3, 0.0, [10, 0], (Person(1, [2, 0], [0, 0]),))
        calls[f"{name}.step"] = (make_planner(name, ctx).step, [obs])
    leaks = []
    for name, (fn, args) in calls.items():
        fn(*args)
        for i in range(len(args)):
            for wrong in WRONG:
                a = list(args)
                a[i] = wrong
                try:
                    fn(*a)
                except CometOptError:
                    pass
                except Exception as exc:  # noqa: BLE001 - collected and reported below
                    leaks.append(f"{name} arg {i} = {wrong!r:.30}: {type(exc).__name__}")
    assert not leaks, "\n".join(leaks[:20])


def test_numpy_scalars_are_accepted():
    from comet_opt.core.params import CometParams
    from comet_opt.core.problem import DeviationProblem
    from comet_opt.core.types import Person, RobotState
    from comet_opt.method.scene import plan

    params = CometParams(gamma=np.float32(1.25), inflation_sides=np.int64(8),
                         t_h=np.float64(2.0), static_speed=np.float16(0.1))
    assert params.inflation_sides == 8 and isinstance(params.inflation_sides, int)
    assert isinstance(params.gamma, float) and params.gamma == 1.25
    robot = RobotState(np.zeros(2, np.float32), np.float32(0.0), [np.float32(0.5), 0], [10, 0])
    people = [Person(np.int64(1), [3, 0.2], [0, 0]), Person(np.int32(2), [3, -0.2], [0, 0])]
    assert json.dumps(plan(robot, people, params).to_json())
    assert DeviationProblem([0, 0], [1, 0], [1, 1], np.float32(1.5)).horizon == 1.5


def test_settings_and_params_errors_are_typed():
    from comet_opt.core.errors import ParamsError, ProblemError
    from comet_opt.core.params import CometParams
    from comet_opt.solvers import available_solvers, solve_deviation

    with pytest.raises(ParamsError, match="did you mean 'gamma'"):
        CometParams().with_(gama=1.0)
    with pytest.raises(ProblemError, match="foo"):
        solve_deviation(blocked_problem(), "exact", foo=1)
    if "miqcp" in available_solvers():
        with pytest.raises(ProblemError, match="did you mean 'gap'"):
            solve_deviation(blocked_problem(), "miqcp", gapp=0.1)


@pytest.mark.parametrize("tol", [0, 0.0, -1e-6, float("nan"), float("inf"), "x", None])
def test_verify_refuses_a_tolerance_that_is_not_positive(tol):
    from comet_opt.core.errors import ProblemError
    from comet_opt.solvers import solve_deviation
    from comet_opt.solvers.exact import verify

    p = blocked_problem()
    with pytest.raises(ProblemError, match="tol"):
        verify(p, solve_deviation(p), tol=tol)


# -- plan: grouping per connected component, speeds once -------------------------------------
def _dense_groups(people, params):
    from scipy.cluster.hierarchy import fcluster, linkage
    from scipy.spatial.distance import squareform

    from comet_opt.method.groups import compatibility_distances

    people = sorted(people, key=lambda p: p.id)
    D = compatibility_distances(np.array([p.position for p in people]),
                                np.array([p.velocity for p in people]), params)
    D = np.where(np.isfinite(D), D, 10 * params.gamma + 1)
    lab = fcluster(linkage(squareform(D, checks=False), "complete"), params.gamma, "distance")
    groups: dict[int, list[int]] = {}
    for p, k in zip(people, lab, strict=True):
        groups.setdefault(int(k), []).append(p.id)
    return sorted((tuple(sorted(g)) for g in groups.values() if len(g) > 1), key=lambda g: g[0])


@pytest.mark.parametrize("seed", range(6))
def test_component_grouping_equals_one_dense_clustering(seed):
    from comet_opt.core.params import CometParams
    from comet_opt.core.types import Person
    from comet_opt.method.groups import classify_groups

    rng = np.random.default_rng(seed)
    params = CometParams(rule=["paper", "heading"][seed % 2])
    people = []
    for _ in range(60):
        c = rng.uniform(-8, 8, 2)
        v = rng.normal(0, 0.7, 2) if rng.random() < 0.7 else np.zeros(2)
        for _ in range(int(rng.integers(1, 5))):
            people.append(Person(len(people), c + rng.normal(0, 0.5, 2),
                                 v + rng.normal(0, 0.05, 2)))
    # pairs at exactly gamma apart (the closed bound of eq. 5)
    people += [Person(1000, [20.0, 0.0], [0, 0]), Person(1001, [21.5, 0.0], [0, 0])]
    rng.shuffle(people)
    g = classify_groups(people, params)
    assert g.groups == _dense_groups(people, params)
    assert (1000, 1001) in g.groups


def test_cohesion_with_the_frame_speed_computed_once():
    from comet_opt.core.params import CometParams
    from comet_opt.core.types import Group, Person
    from comet_opt.method.cohesion import group_cohesion, mean_speed

    rng = np.random.default_rng(3)
    people = [Person(i, rng.uniform(0, 5, 2), rng.normal(0, 1, 2)) for i in range(40)]
    g = Group(tuple(people[:3]))
    params = CometParams()
    assert group_cohesion(g, people, params) == group_cohesion(
        g, people, params, frame_mean_speed=mean_speed(people))


def test_plan_reads_speeds_once_per_frame(monkeypatch):
    """The walking feature of every group must not recompute every person's speed: counting
    calls of Person.speed over a scene with many groups (the quadratic path of issue 13)."""
    from comet_opt.core.types import Person, RobotState
    from comet_opt.method.scene import plan

    rng = np.random.default_rng(0)
    people = []
    for _ in range(150):
        c = rng.uniform(-30, 30, 2)
        v = rng.normal(0, 0.8, 2)
        people += [Person(len(people), c, v), Person(len(people) + 1, c + [0.4, 0], v)]
    calls = 0
    speed = Person.speed

    def counted(self):
        nonlocal calls
        calls += 1
        return speed.fget(self)

    monkeypatch.setattr(Person, "speed", property(counted))
    sp = plan(RobotState([0, 0], 0.0, [0.5, 0], [10, 0]), people)
    assert len([r for r in sp.reports if r.is_group]) >= 100
    assert calls <= 2 * len(people)


def _crowd(n, seed=0):
    from comet_opt.core.types import Person

    rng = np.random.default_rng(seed)
    side = float(np.sqrt(n / 0.3))                  # constant density: 0.3 people per m^2
    people = []
    while len(people) < n:
        c = rng.uniform(-side / 2, side / 2, 2)
        v = rng.normal(0, 0.8, 2) if rng.random() < 0.8 else np.zeros(2)
        for _ in range(min(int(rng.integers(1, 4)), n - len(people))):
            people.append(Person(len(people), c + rng.normal(0, 0.4, 2),
                                 v + rng.normal(0, 0.03, 2)))
    return people


def test_plan_work_grows_linearly_with_the_crowd():
    """Function calls (a deterministic count, not a timing) of plan + to_json for a crowd and
    one four times larger at the same density: about 4x when linear, 16x when quadratic."""
    import cProfile
    import pstats

    from comet_opt.core.types import RobotState
    from comet_opt.method.scene import plan

    robot = RobotState([0, 0], 0.0, [0.5, 0], [10, 0])
    calls = []
    for n in (300, 1200):
        people = _crowd(n)
        prof = cProfile.Profile()
        prof.enable()
        plan(robot, people).to_json()
        prof.disable()
        calls.append(pstats.Stats(prof).total_calls)
    assert calls[1] / calls[0] < 6, calls


# -- fuzz: mutated valid documents ------------------------------------------------------------
HOSTILE = [1e308, -1e308, 10**400, "x" * 1000, None, [], {}, True, float("nan"), -1, 0,
           1e-300, [1e308, 1e308], [[0, 0]] * 3, "\u0000", {"x": 1}]


def _leaves(doc, path=()):
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from _leaves(v, (*path, k))
    elif isinstance(doc, list) and doc and not all(isinstance(x, (int, float)) for x in doc):
        for i, v in enumerate(doc):
            yield from _leaves(v, (*path, i))
    yield path


@pytest.mark.parametrize("cmd,doc", [("deviation", PROBLEM), ("plan", SCENE)])
def test_fuzzed_documents_end_in_an_answer_or_one_line(capsys, tmp_path, cmd, doc):
    rng = np.random.default_rng(13)
    paths = [p for p in _leaves(doc) if p]
    f = tmp_path / "fuzz.json"
    for _ in range(150):
        mutated = json.loads(json.dumps(doc))
        for _ in range(int(rng.integers(1, 4))):
            path = paths[int(rng.integers(len(paths)))]
            cur = mutated
            try:
                for k in path[:-1]:
                    cur = cur[k]
                how = rng.integers(3)
                if how == 0:
                    cur[path[-1]] = copy.deepcopy(HOSTILE[int(rng.integers(len(HOSTILE)))])
                elif how == 1 and isinstance(cur, dict):
                    cur.pop(path[-1], None)
                elif isinstance(cur, dict):
                    cur[str(path[-1]) + "_"] = 1
            except (KeyError, IndexError, TypeError):
                continue
        f.write_text(json.dumps(mutated))
        code, out, err = cli(capsys, [cmd, f])
        if code == 0:
            strict_json(out)
            assert err == ""
        else:
            assert code == 2 and out == "", (mutated, err)
            assert len(err.strip().splitlines()) == 1 and "internal error" not in err, err


def test_cli_entry_point_prints_no_traceback(tmp_path):
    """The installed entry point as a user runs it (a separate interpreter)."""
    import subprocess

    f = write(tmp_path, "[" * 100_000 + "]" * 100_000)
    proc = subprocess.run([sys.executable, "-m", "comet_opt.cli", "deviation", str(f)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1
