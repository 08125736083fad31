"""comet_opt_ros.settings, the config files, the launch file and setup.py."""

from __future__ import annotations

import ast
import sys
import types
from pathlib import Path

import pytest
import yaml

from comet_opt.core.params import CometParams
from comet_opt_ros.settings import (
    PlannerNodeSettings,
    SettingsError,
    flatten_ros_yaml,
)

ROS_DIR = Path(__file__).resolve().parents[1]
CONFIGS = sorted((ROS_DIR / "config").glob("*.yaml"))


# -- settings, configs and launch file ---------------------------------------------------------
def test_settings_from_profile_and_overrides():
    s = PlannerNodeSettings.from_parameters({"robot_profile": "turtlebot2"})
    assert s.cmd_topic == "commands/velocity" and not s.cmd_stamped
    assert (s.limits.max_v, s.limits.max_accel) == (0.7, 0.3)
    s = PlannerNodeSettings.from_parameters({"robot_profile": "turtlebot4", "max_v": 0.31,
                                             "cmd_type": "Twist", "comet.gamma": 2})
    assert s.limits.max_v == 0.31 and not s.cmd_stamped and s.comet.gamma == 2.0
    s = PlannerNodeSettings.from_parameters({"robot_profile": "", "max_v": 0.5,
                                             "max_omega": 1.0, "max_accel": 0.5,
                                             "max_alpha": 1.0, "robot_radius": 0.2})
    assert s.profile.name == "custom" and s.cmd_stamped


@pytest.mark.parametrize("values, name", [
    ({"robot_profile": "roomba"}, "robot_profile"),
    ({"robot_profile": "", "max_v": 0.5}, "max_omega"),
    ({"rate": 0.0}, "rate"),
    ({"rate": "fast"}, "rate"),
    ({"odom_timeout": -1.0}, "odom_timeout"),
    ({"cmd_type": "Twist3D"}, "cmd_type"),
    ({"people_source": "lidar"}, "people_source"),
    ({"trigger": "often"}, "trigger"),
    ({"comet.gamma": -1.0}, "comet.gamma"),
    ({"comet.constraint": "fuzzy"}, "comet.constraint"),
    ({"comet.gama": 1.0}, "comet.gama"),
    ({"tracker.gate": 0.0}, "tracker.gate"),
    ({"allow_reverse": "yes"}, "allow_reverse"),
    ({"max_v": float("nan")}, "max_v"),
])
def test_settings_errors_name_the_parameter(values, name):
    with pytest.raises(SettingsError) as info:
        PlannerNodeSettings.from_parameters(values)
    assert str(info.value).startswith(f"{name}:")


def test_every_turtlebot_has_a_config():
    assert {p.stem for p in CONFIGS} == {"turtlebot4", "turtlebot3_burger",
                                         "turtlebot3_waffle", "turtlebot2"}


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.stem)
def test_configs_load_and_validate(path):
    flat = flatten_ros_yaml(yaml.safe_load(path.read_text()))
    s = PlannerNodeSettings.from_parameters(flat)
    assert s.profile.name == flat["robot_profile"]
    assert s.cmd_stamped == (path.stem != "turtlebot2")
    # SPEC's constants, no workaround (issue 12: the inflation 0.9 / sensing_x_min 0.0 that
    # kept DWA + CoMet from stalling before DWA's navigation function are gone)
    assert s.comet == CometParams()
    from comet_opt_ros.planner_node import build_planner

    assert hasattr(build_planner(s), "step")


def test_flatten_ros_yaml_rejects_a_file_without_the_node():
    with pytest.raises(SettingsError, match="ros__parameters"):
        flatten_ros_yaml({"other_node": {"ros__parameters": {}}})
    assert flatten_ros_yaml({"/**": {"ros__parameters": {"a": {"b": 1}}}}) == {"a.b": 1}


def test_launch_file_compiles_and_describes_the_node(monkeypatch, tmp_path):
    """No ``launch`` package in the wheels: run it against minimal stand-ins that record."""
    src = (ROS_DIR / "launch" / "comet_planner.launch.py").read_text()
    ast.parse(src)
    compile(src, "comet_planner.launch.py", "exec")

    class Rec:
        def __init__(self, *args, **kwargs):
            self.args, self.kwargs = args, kwargs

    mods = {
        "ament_index_python": types.ModuleType("ament_index_python"),
        "ament_index_python.packages": types.ModuleType("ament_index_python.packages"),
        "launch": types.ModuleType("launch"),
        "launch.actions": types.ModuleType("launch.actions"),
        "launch.conditions": types.ModuleType("launch.conditions"),
        "launch.substitutions": types.ModuleType("launch.substitutions"),
        "launch_ros": types.ModuleType("launch_ros"),
        "launch_ros.actions": types.ModuleType("launch_ros.actions"),
    }
    mods["ament_index_python.packages"].get_package_share_directory = lambda pkg: str(tmp_path)
    mods["launch"].LaunchDescription = lambda actions: list(actions)
    mods["launch.actions"].DeclareLaunchArgument = Rec
    for name in ("IfCondition", "UnlessCondition"):
        setattr(mods["launch.conditions"], name, Rec)
    for name in ("LaunchConfiguration", "PathJoinSubstitution", "PythonExpression"):
        setattr(mods["launch.substitutions"], name, Rec)
    mods["launch_ros.actions"].Node = Rec
    for name, mod in mods.items():
        monkeypatch.setitem(sys.modules, name, mod)
    ns: dict = {}
    exec(compile(src, "comet_planner.launch.py", "exec"), ns)
    actions = ns["generate_launch_description"]()
    args = {a.args[0]: a.kwargs for a in actions if not a.kwargs.get("executable")}
    assert set(args) == {"robot", "params_file", "use_sim_time", "namespace", "rviz"}
    assert set(args["robot"]["choices"]) == {p.stem for p in CONFIGS}
    assert args["rviz"]["default_value"] == "false"
    nodes = [a for a in actions if a.kwargs.get("executable")]
    planners = [n for n in nodes if n.kwargs["executable"] == "comet_planner"]
    assert len(planners) == 2
    for n in planners:
        assert (n.kwargs["package"], n.kwargs["name"]) == ("comet_opt_ros", "comet_planner")
    (rviz,) = [n for n in nodes if n.kwargs["executable"] == "rviz2"]
    assert rviz.kwargs["arguments"] == ["-d", str(tmp_path / "rviz" / "comet.rviz")]
    assert (ROS_DIR / "rviz" / "comet.rviz").is_file()
    setup = ast.parse((ROS_DIR / "setup.py").read_text())
    scripts = [c.value for c in ast.walk(setup) if isinstance(c, ast.Constant)
               and isinstance(c.value, str) and "planner_node:main" in c.value]
    assert scripts, "setup.py must register the comet_planner console script"
    entries = [ast.unparse(c) for c in ast.walk(setup) if isinstance(c, ast.JoinedStr)]
    assert any("comet_replay = {PACKAGE}.replay:main" in e for e in entries), \
        "setup.py must register the comet_replay console script"
    keywords = {k.arg for c in ast.walk(setup) if isinstance(c, ast.Call) for k in c.keywords}
    assert "tests_require" not in keywords          # unknown to setuptools: a warning


def test_rviz_and_foxglove_layouts_show_the_same_topics():
    rviz = yaml.safe_load((ROS_DIR / "rviz" / "comet.rviz").read_text())
    displays = rviz["Visualization Manager"]["Displays"]
    rviz_topics = {d["Topic"]["Value"] for d in displays if "Topic" in d}
    assert rviz["Visualization Manager"]["Global Options"]["Fixed Frame"] == "odom"
    assert any(d["Class"] == "rviz_default_plugins/TF" for d in displays)
    import json

    fox = json.loads((ROS_DIR / "foxglove" / "comet.json").read_text())
    fox_topics = set(fox["configById"]["3D!comet"]["topics"])
    plotted = {p["value"].split(".")[0] for p in fox["configById"]["Plot!commands"]["paths"]}
    shown = {"/odom", "/people", "/comet/markers"}
    assert shown <= rviz_topics and shown <= fox_topics and "/cmd_vel" in plotted
    # what the node publishes and subscribes by default, and what a recording holds
    defaults = PlannerNodeSettings.from_parameters({}).topics
    assert {"/" + defaults[k] for k in ("odom_topic", "people_topic", "markers_topic")} == shown
