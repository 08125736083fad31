"""Launch comet_planner for one TurtleBot model (ROS 2 Jazzy).

    ros2 launch comet_opt_ros comet_planner.launch.py robot:=turtlebot4
    ros2 launch comet_opt_ros comet_planner.launch.py robot:=turtlebot2 use_sim_time:=true
    ros2 launch comet_opt_ros comet_planner.launch.py params_file:=/path/to/my_robot.yaml
    ros2 launch comet_opt_ros comet_planner.launch.py rviz:=true

``robot`` picks ``config/<robot>.yaml`` from the package share directory; ``params_file``
replaces it. ``namespace`` runs the node under a namespace (TurtleBot 4 multi-robot setups).
``rviz:=true`` also starts RViz2 with ``rviz/comet.rviz`` (odometry, people, commands,
markers, tf; the same topics as the Foxglove layout ``foxglove/comet.json``).
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition, UnlessCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node

ROBOTS = ("turtlebot4", "turtlebot3_burger", "turtlebot3_waffle", "turtlebot2")


def generate_launch_description():
    share = get_package_share_directory("comet_opt_ros")
    robot = LaunchConfiguration("robot")
    params_file = LaunchConfiguration("params_file")
    use_sim_time = LaunchConfiguration("use_sim_time")
    namespace = LaunchConfiguration("namespace")
    default_config = PathJoinSubstitution([os.path.join(share, "config"),
                                           [robot, ".yaml"]])
    common = {"package": "comet_opt_ros", "executable": "comet_planner",
              "name": "comet_planner", "namespace": namespace, "output": "screen",
              "emulate_tty": True}
    return LaunchDescription([
        DeclareLaunchArgument("robot", default_value="turtlebot4",
                              choices=list(ROBOTS),
                              description="TurtleBot model: picks config/<robot>.yaml"),
        DeclareLaunchArgument("params_file", default_value="",
                              description="A parameter file to use instead of the model's"),
        DeclareLaunchArgument("use_sim_time", default_value="false",
                              description="Use /clock (Gazebo or the fake TurtleBot)"),
        DeclareLaunchArgument("namespace", default_value="",
                              description="Namespace of the node"),
        DeclareLaunchArgument("rviz", default_value="false", choices=["true", "false"],
                              description="Also start RViz2 with rviz/comet.rviz"),
        Node(**common, condition=UnlessCondition(is_set(params_file)),
             parameters=[default_config, {"use_sim_time": use_sim_time}]),
        Node(**common, condition=IfCondition(is_set(params_file)),
             parameters=[params_file, {"use_sim_time": use_sim_time}]),
        Node(package="rviz2", executable="rviz2", name="rviz2", namespace=namespace,
             arguments=["-d", os.path.join(share, "rviz", "comet.rviz")],
             parameters=[{"use_sim_time": use_sim_time}],
             condition=IfCondition(LaunchConfiguration("rviz"))),
    ])


def is_set(value):
    """``'true'`` when the launch argument ``value`` is a non-empty string, else ``'false'``."""
    from launch.substitutions import PythonExpression

    return PythonExpression(["'true' if '", value, "' else 'false'"])
