"""ament_python package comet_opt_ros; plain setuptools (no ament needed at build time).

With colcon (``colcon build``) ``setup.cfg`` puts the executables in ``lib/comet_opt_ros`` so that
``ros2 run comet_opt_ros comet_planner`` finds them; with pip
(``pip install -e ros_bridge --no-deps --no-build-isolation``) they become console scripts.
"""

from glob import glob
from pathlib import Path

from setuptools import setup

PACKAGE = "comet_opt_ros"
HERE = Path(__file__).resolve().parent


def _files(pattern: str) -> list[str]:
    # Paths relative to this file, as setuptools wants for data_files.
    return sorted(str(Path(p).relative_to(HERE)) for p in glob(str(HERE / pattern)))


setup(
    name=PACKAGE,
    version="0.1.0",
    packages=[PACKAGE],
    package_dir={"": "."},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/launch", _files("launch/*.launch.py")),
        (f"share/{PACKAGE}/config", _files("config/*.yaml")),
        (f"share/{PACKAGE}/rviz", _files("rviz/*.rviz")),
        (f"share/{PACKAGE}/foxglove", _files("foxglove/*.json")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="comet-opt developers",
    maintainer_email="comet-opt@example.org",
    description="ROS 2 Jazzy bridge for comet-opt: comet_planner node, fake TurtleBot and crowd, "
                "crowd replay into the node",
    license="MIT",
    extras_require={"test": ["pytest"]},
    entry_points={
        "console_scripts": [
            f"comet_planner = {PACKAGE}.planner_node:main",
            f"fake_turtlebot = {PACKAGE}.fake_turtlebot:main",
            f"fake_crowd = {PACKAGE}.fake_crowd:main",
            f"comet_replay = {PACKAGE}.replay:main",
        ],
    },
)
