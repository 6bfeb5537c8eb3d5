"""``stability-monitor play``: replay a bag's messages with their recorded timing.

For machines without ``ros2 bag``. Messages are published as the serialized bytes stored in
the bag (no decode/encode), on their recorded topics and types, paced by their log times
(scaled by ``rate``); ``/clock`` carries the log time for nodes with ``use_sim_time``.
Latched topics (``/robot_description``, ``/tf_static``) are published once, first, with
transient-local durability.
"""

from __future__ import annotations

import importlib
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from rclpy.duration import Duration
from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from ..core.errors import StabilityMonitorError
from ..io.bag import open_bag
from .qos import LATCHED_QOS, STREAM_QOS

#: Topics a late subscriber expects to find (``robot_state_publisher`` latches these).
LATCHED_TOPICS = ('/robot_description', '/tf_static')


class PlayError(StabilityMonitorError):
    """The bag cannot be replayed (unreadable, unknown message type)."""


def message_class(msgtype: str) -> Any:
    """The rclpy message class of ``pkg/msg/Name``.

    Raises:
        PlayError: the message package is not installed.
    """
    package, _, name = msgtype.split('/')
    try:
        return getattr(importlib.import_module(f'{package}.msg'), name)
    except (ImportError, AttributeError) as err:
        raise PlayError(f'cannot publish {msgtype}: message package {package} is not '
                        'installed') from err


def _sleep_until(deadline: float) -> None:
    """Sleep until ``deadline`` (``perf_counter`` time).

    No busy-waiting: a replay usually shares the machine with the node it feeds. The
    schedule is absolute, so a sleep that overruns (typically by 0.05-0.1 ms) delays the
    next messages by that much without accumulating.
    """
    remaining = deadline - time.perf_counter()
    if remaining > 0.0:
        time.sleep(remaining)


def play(bag: Path, *, rate: float = 1.0, clock: bool = False,
         wait_for: str | None = None, wait_timeout: float = 10.0,
         node: Node | None = None, on_start: Callable[[], None] | None = None
         ) -> tuple[int, str]:
    """Publish every message of ``bag`` in log order, paced by the log times.

    A bag cut short (a killed recorder) is replayed up to the damage.

    Args:
        bag: rosbag2 directory.
        rate: Speed factor (2.0 = twice as fast).
        clock: Also publish ``/clock`` with each message's log time.
        wait_for: Before starting, wait (up to ``wait_timeout`` s) until this topic has a
            subscriber.
        wait_timeout: See ``wait_for``.
        node: Node to publish from (default: a new ``stability_monitor_play`` node; rclpy
            must be initialised).
        on_start: Called once the publishers exist, just before the first message.

    Returns:
        ``(messages published, damage)``: where a damaged bag stopped being readable, ''
        for an intact bag.

    Raises:
        BagError: the bag cannot be read.
        PlayError: a type cannot be published.
    """
    if not rate > 0.0:
        raise PlayError(f'--rate must be positive, got {rate}')
    own = node is None
    node = node or Node('stability_monitor_play')
    try:
        source = open_bag(bag)
        try:
            publishers = {}
            for connection in source.connections:
                if connection.topic not in publishers:
                    qos = LATCHED_QOS if connection.topic in LATCHED_TOPICS else STREAM_QOS
                    publishers[connection.topic] = node.create_publisher(
                        message_class(connection.msgtype), connection.topic, qos)
            clock_pub = node.create_publisher(Clock, '/clock', 10) if clock else None
            # Latched topics go out first: a node may need the robot description before
            # it subscribes to anything (and so before --wait-for can succeed).
            count = 0
            for topic, _, _, raw in source.messages(set(LATCHED_TOPICS)):
                publishers[topic].publish(bytes(raw))
                count += 1
            if wait_for is not None:
                deadline = time.monotonic() + wait_timeout
                while node.count_subscribers(wait_for) == 0 and time.monotonic() < deadline:
                    time.sleep(0.01)
                time.sleep(0.5)  # let the remaining topics match too
            if on_start is not None:
                on_start()
            start_wall = time.perf_counter()
            first: int | None = None
            last_clock = -1
            streamed = set(publishers) - set(LATCHED_TOPICS)
            for topic, _, log_time, raw in source.messages(streamed):
                if first is None:
                    first = log_time
                _sleep_until(start_wall + (log_time - first) * 1e-9 / rate)
                if clock_pub is not None and log_time != last_clock:
                    message = Clock()
                    message.clock.sec, message.clock.nanosec = divmod(log_time, 1_000_000_000)
                    clock_pub.publish(message)
                    last_clock = log_time
                publishers[topic].publish(bytes(raw))
                count += 1
            # Let the last messages reach their readers before the publishers go away:
            # reliable readers acknowledge; best-effort ones get a moment for the send.
            for publisher in publishers.values():
                publisher.wait_for_all_acked(Duration(seconds=1.0))
            time.sleep(0.2)
            return count, source.damage
        finally:
            source.close()
    finally:
        if own:
            node.destroy_node()
