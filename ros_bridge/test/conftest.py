"""Fixtures of the package's own tests (``colcon test``; also plain pytest).

Network rule: ROS discovery stays on this machine (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``)
on a random domain, and each test gets a fresh ``rclpy.Context``.
"""

from __future__ import annotations

import random

import pytest
import rclpy
from rclpy.context import Context


@pytest.fixture
def ctx(monkeypatch):
    domain = random.SystemRandom().randrange(1, 101)
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    monkeypatch.delenv("ROS_STATIC_PEERS", raising=False)
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    yield context
    rclpy.try_shutdown(context=context)
