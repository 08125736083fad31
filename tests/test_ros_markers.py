"""The ROS node's markers show the scene plan that drove the command (issue: one pipeline).

Before the single pipeline the node drew its markers from a second plan without the cone limit
and, on 400 random scenes at ``max_deviation = pi/2``, 2 disagreed with the command. Now the
markers are drawn from the planner's own ``scene``; this checks, for every shipped ROS config,
that what the markers show (the fallback zone drawn thick, the CoMet target) gives the
command's mode and deviation.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

pytest.importorskip("rclpy", reason="the ros-jazzy-* wheels (extra [ros]) are not installed")

from visualization_msgs.msg import Marker  # noqa: E402

from comet_opt.core.planning import Observation  # noqa: E402
from comet_opt.core.types import wrap_angle  # noqa: E402
from comet_opt.method.examples import random_scene  # noqa: E402
from comet_opt_ros import conversions as cv  # noqa: E402
from comet_opt_ros.planner_node import build_planner  # noqa: E402
from comet_opt_ros.settings import PlannerNodeSettings, flatten_ros_yaml  # noqa: E402

SCENES = 400
CONFIGS = sorted((Path(__file__).resolve().parents[1] / "ros_bridge" / "config").glob("*.yaml"))


def _shown(markers, obs):
    """(mode, phi) as the markers show them: the thick zone is the fallback one, the target
    point gives phi; no target means no deviation was found."""
    thick = any(m.ns == "pfz" and m.scale.x > 0.05 for m in markers.markers)
    target = [m for m in markers.markers if m.ns == "target"]
    if not target:
        return "infeasible", None
    p = target[0].points[0]
    phi = wrap_angle(math.atan2(p.y - obs.position[1], p.x - obs.position[0]) - obs.heading)
    return ("fallback" if thick else "avoid-or-free"), phi


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.stem)
def test_markers_and_command_agree_on_random_scenes(path):
    settings = PlannerNodeSettings.from_parameters(
        flatten_ros_yaml(yaml.safe_load(path.read_text())))
    rng = np.random.default_rng(20261218)
    modes = set()
    for _ in range(SCENES):
        robot, people, _ = random_scene(rng, params=settings.comet)
        planner = build_planner(settings)          # fresh: no fallback commitment carried
        obs = Observation.of(0.0, robot, 0.0, people, None, None, settings.period)
        cmd = planner.step(obs)
        markers = cv.scene_markers(planner.scene, None, settings.frame_id, 0.0)
        assert all(m.action == Marker.DELETEALL or m.header.frame_id == settings.frame_id
                   for m in markers.markers)
        shown_mode, shown_phi = _shown(markers, obs)
        mode = planner.scene.comet.mode
        modes.add(mode)
        assert cmd.mode in (mode, "frozen")
        if mode == "infeasible":
            assert shown_mode == "infeasible" and cmd.phi == 0.0
            continue
        assert (shown_mode == "fallback") == (mode == "fallback")
        expected = 0.0 if mode == "free" else cmd.phi
        assert math.isclose(math.cos(shown_phi - expected), 1.0, abs_tol=1e-9), \
            (mode, shown_phi, cmd.phi)
        limit = settings.max_deviation
        if limit is not None and mode in ("avoid", "fallback"):
            assert abs(cmd.phi) <= limit + 1e-9        # the cone limit the command obeys
    assert {"free", "avoid"} <= modes                  # the scenes exercise the modes
