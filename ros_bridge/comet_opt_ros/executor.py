"""The node's executor: its safety callbacks in the spinning thread, slow groups on workers.

rclpy's ``MultiThreadedExecutor`` hands every callback to a thread pool and starves under
load: a callback submitted but not yet started by a worker (waiting for the GIL, or for a core
on a busy machine) counts as pending work, so the next ``spin_once`` yields and submits it
again instead of waiting, and each pass rebuilds the wait set in Python and scans the growing
list of futures. On a 2-core machine with a 10,000-pose flood this loop took about 60 % of the
node's samples, and the command timer went up to a second without running (``docs/ros.md``).

:class:`GroupExecutor` runs callbacks in the thread that spins, as the single-threaded
executor does, except those of the callback groups it is given, which each run on a worker
thread of their own, one callback at a time in order of arrival. A callback yielded again
while it waits for its worker is not submitted twice. The safety callbacks (e-stop, watchdog,
command tick) thus never wait for a thread hand-off, and planning or perception never delays
them by more than the GIL's switch interval.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Mapping
from concurrent.futures import ThreadPoolExecutor
from typing import Any

from rclpy.executors import (
    ConditionReachedException,
    Executor,
    ExternalShutdownException,
    ShutdownException,
    TimeoutException,
)

__all__ = ["GroupExecutor"]


class GroupExecutor(Executor):
    """Callbacks inline, except those of ``offload``'s groups: ``{name: callback group}``, each
    group on one worker thread named after it (module docstring).

    An exception raised by an offloaded callback is raised by the next :meth:`spin_once`, as
    ``MultiThreadedExecutor`` does; :meth:`drop_queued` discards the offloaded callbacks not
    started yet (at shutdown) without waiting for a running one.
    """

    def __init__(self, offload: Mapping[str, Any], *, context=None) -> None:
        super().__init__(context=context)
        self._workers = {group: ThreadPoolExecutor(1, thread_name_prefix=f"comet_{name}")
                         for name, group in offload.items()}
        self._queued: set = set()           # offloaded handlers submitted and not finished
        self._lock = threading.Lock()
        self._errors: list[BaseException] = []

    def _spin_once_impl(self, timeout_sec=None,
                        wait_condition: Callable[[], bool] = lambda: False) -> None:
        with self._lock:
            if self._errors:
                raise self._errors.pop(0)
        try:
            handler, entity, _node = self.wait_for_ready_callbacks(timeout_sec, None,
                                                                   wait_condition)
        except (ExternalShutdownException, ShutdownException, TimeoutException,
                ConditionReachedException):
            return
        worker = self._workers.get(getattr(entity, "callback_group", None))
        if worker is None:
            handler()
            handler.result()                 # raises the callback's exception
            return
        with self._lock:
            if handler in self._queued:      # yielded again while it waits for its worker
                return
            self._queued.add(handler)
        worker.submit(self._run, handler)

    def _run(self, handler) -> None:
        try:
            handler()
            exc = handler.exception()
        finally:
            with self._lock:
                self._queued.discard(handler)
        if exc is not None:
            with self._lock:
                self._errors.append(exc)

    def spin_once(self, timeout_sec: float | None = None) -> None:
        self._spin_once_impl(timeout_sec)

    def spin_once_until_future_complete(self, future, timeout_sec: float | None = None) -> None:
        future.add_done_callback(lambda _f: self.wake())
        self._spin_once_impl(timeout_sec, future.done)

    def drop_queued(self) -> None:
        """Discard the offloaded callbacks not started yet; a running one is not waited for."""
        for worker in self._workers.values():
            worker.shutdown(wait=False, cancel_futures=True)
