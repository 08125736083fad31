"""One entry-point body for the test-double nodes (``ros2 run``-style console scripts)."""

from __future__ import annotations

import sys
from collections.abc import Callable

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node


def spin_node(factory: Callable[[], Node], args: list[str] | None = None) -> int:
    """Initialise rclpy, spin the node made by ``factory`` until interrupted, shut down."""
    rclpy.init(args=sys.argv if args is None else args)
    node = factory()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0
