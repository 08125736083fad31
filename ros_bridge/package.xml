<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>comet_opt_ros</name>
  <version>0.1.0</version>
  <description>
    ROS 2 (Jazzy) bridge for comet-opt: the comet_planner node drives a TurtleBot with
    cohesion-aware CoMet deviations, with a watchdog, speed and acceleration limits and a
    latching emergency stop. Also a fake TurtleBot and a fake crowd for tests and demos, and
    comet_replay, which replays a recorded crowd (MCAP) into the node on loopback.
  </description>
  <maintainer email="comet-opt@example.org">comet-opt developers</maintainer>
  <license>MIT</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- comet-opt itself is a pip package: pip install 'comet-opt[ros]' in the environment
       that colcon builds with (docs/ros.md); comet_replay also needs 'comet-opt[mcap]'. -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
