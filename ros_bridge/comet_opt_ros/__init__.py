"""ROS 2 (Jazzy) bridge for comet-opt: the ``comet_planner`` node and its test doubles.

Modules
-------
conversions
    Pure functions between ROS messages and comet-opt types (tested without a graph).
tracking
    Identities and walking vectors for people received as ``geometry_msgs/PoseArray``.
safety
    Command limits, the data watchdog and the latching emergency stop (pure, no ROS).
settings
    The node's parameters as one validated dataclass (errors name the parameter).
rgbd
    People from the RGB-D topics through ``comet_opt.perception`` (when its pipeline exists).
planner_node
    The ``comet_planner`` node (console script ``comet_planner``).
executor
    The node's executor: safety callbacks in the spinning thread, perception and planning on
    worker threads.
fake_turtlebot, fake_crowd
    A unicycle TurtleBot that publishes odometry (and optionally ``/clock``) and a crowd that
    publishes ``PoseArray``, for tests and demos.
replay
    A recorded (MCAP) or ETH/UCY crowd replayed into the node on loopback, its commands
    recorded and checked (console script ``comet_replay``; ``comet-opt replay-node``).
"""

__all__ = ["__version__"]

__version__ = "0.1.0"
