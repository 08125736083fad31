"""The node's executor (comet_opt_ros.executor): safety callbacks are never held up by a slow
group, an offloaded callback runs once per trigger, its exceptions surface."""

from __future__ import annotations

import threading
import time
from contextlib import contextmanager

import pytest
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup

from comet_opt_ros.executor import GroupExecutor


def _spin(executor, seconds: float, until=lambda: False) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end and not until():
        executor.spin_once(timeout_sec=0.01)


@contextmanager
def _probe(ctx, name: str):
    """``(node, group, executor)``: a node spun by a GroupExecutor that offloads ``group``
    (as "planning"); everything torn down afterwards."""
    import rclpy

    node = rclpy.create_node(name, context=ctx)
    group = MutuallyExclusiveCallbackGroup()
    executor = GroupExecutor({"planning": group}, context=ctx)
    executor.add_node(node)
    try:
        yield node, group, executor
    finally:
        executor.shutdown(timeout_sec=1.0)
        executor.drop_queued()
        node.destroy_node()


def test_a_timer_keeps_its_rate_while_an_offloaded_callback_blocks(ctx):
    release = threading.Event()
    runs: list[str] = []
    ticks: list[float] = []

    def blocking() -> None:
        runs.append(threading.current_thread().name)
        release.wait(5.0)                   # a plan that takes far longer than a period

    with _probe(ctx, "executor_probe") as (node, slow, executor):
        guard = node.create_guard_condition(blocking, callback_group=slow)
        node.create_timer(0.02, lambda: ticks.append(time.monotonic()))
        try:
            guard.trigger()
            _spin(executor, 1.0)
            # the blocked callback ran once, on its worker; the timer went on in this thread
            assert runs and all(name.startswith("comet_planning") for name in runs)
            assert len(runs) == 1
            assert len(ticks) >= 25, f"{len(ticks)} timer callbacks in 1 s at 50 Hz"
            gaps = [b - a for a, b in zip(ticks, ticks[1:], strict=False)]
            assert max(gaps) < 0.25
            release.set()
            guard.trigger()                 # the group is free again: the next trigger runs
            _spin(executor, 2.0, until=lambda: len(runs) == 2)
            assert len(runs) == 2
        finally:
            release.set()


def test_an_offloaded_callbacks_exception_is_raised_by_the_next_spin(ctx):
    def failing() -> None:
        raise RuntimeError("planner exploded")

    with _probe(ctx, "executor_failing") as (node, group, executor):
        guard = node.create_guard_condition(failing, callback_group=group)
        guard.trigger()
        with pytest.raises(RuntimeError, match="planner exploded"):
            _spin(executor, 2.0)


def test_spin_until_future_complete_returns_when_the_future_is_done(ctx):
    """rclpy's helpers work on it: a future completed by an offloaded timer."""
    from rclpy.task import Future

    future = Future()
    with _probe(ctx, "executor_future") as (node, group, executor):
        node.create_timer(0.05, lambda: None if future.done() else future.set_result(7),
                          callback_group=group)
        executor.spin_until_future_complete(future, timeout_sec=5.0)
        assert future.done() and future.result() == 7
