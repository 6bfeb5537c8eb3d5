"""Spinning: the monitor node's loop, and any node in a background thread."""

from __future__ import annotations

import threading
from typing import Any

from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node


class BackgroundSpinner:
    """Run ``spin_once`` for ``node`` in a daemon thread until :meth:`close`.

    A ``spin_once`` loop because ``EventsExecutor.spin()`` is broken in rclpy 7.1.6.

    Args:
        node: The node whose callbacks run in the thread.
    """

    def __init__(self, node: Node) -> None:
        self.executor = EventsExecutor(context=node.context)
        self.executor.add_node(node)
        self._running = True
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while self._running and self.executor.context.ok():
            self.executor.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        """Stop the thread and the executor."""
        self._running = False
        self._thread.join(timeout=5)
        self.executor.shutdown()


def spin_monitor(node: Any) -> None:
    """Spin with the events executor until the context shuts down, batching when behind.

    A ``spin_once`` loop (``EventsExecutor.spin()`` is broken in rclpy 7.1.6). Each joint
    state is measured once the inputs of its cycle have come, or when the executor is
    idle past its ``sync_timeout``. A node that keeps up computes and publishes each
    sample in the callback that released it (``StabilityMonitorNode._hand_over``); one
    that falls behind leaves them, and this loop computes the samples measured meanwhile
    together as soon as no input is waiting (up to the node's batch; the results do not
    depend on the grouping).
    """
    executor = EventsExecutor(context=node.context)
    executor.add_node(node)
    try:
        while node.context.ok():
            node.activity = False
            try:
                executor.spin_once(timeout_sec=node.wait_time())
                if not node.activity:  # idle: what still waits has waited its time
                    node.poll()
                if node.pending and not node.activity:
                    node.flush()
            except (KeyboardInterrupt, ExternalShutdownException):
                raise
            except Exception as err:  # a bug must not stop the monitor: said, it goes on
                node.internal_error(err)
    finally:
        executor.shutdown()
