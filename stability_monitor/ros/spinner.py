"""Spin a node's events executor in a background thread."""

from __future__ import annotations

import threading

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
