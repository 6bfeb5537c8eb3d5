"""Run ROS 2 processes for the tests: isolated DDS domains on this host only."""

from __future__ import annotations

import itertools
import os
import signal
import subprocess
import sys
import threading
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

_DOMAINS = itertools.count((os.getpid() % 50) * 4 + 20)


def ros_env(domain: int) -> dict[str, str]:
    """Environment of a test-unique domain that never leaves this host."""
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['RMW_IMPLEMENTATION'] = 'rmw_fastrtps_cpp'
    env['PYTHONUNBUFFERED'] = '1'
    return env


def new_domain() -> int:
    """A domain id no other test of this run uses (0-232 are valid)."""
    return next(_DOMAINS) % 200 + 10


class Process:
    """A child process whose output is kept, stopped with SIGINT (like Ctrl-C)."""

    def __init__(self, args: list[str], env: dict[str, str]) -> None:
        self.output: list[str] = []
        self.popen = subprocess.Popen(args, env=env, stdout=subprocess.PIPE,
                                      stderr=subprocess.STDOUT, text=True)
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.popen.stdout is not None
        for line in self.popen.stdout:
            self.output.append(line.rstrip())

    def wait_for_line(self, text: str, timeout: float = 30.0) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if any(text in line for line in self.output):
                return
            if self.popen.poll() is not None:
                break
            time.sleep(0.05)
        raise AssertionError(f'no {text!r} in output:\n' + '\n'.join(self.output))

    def stop(self, timeout: float = 15.0) -> int:
        if self.popen.poll() is None:
            self.popen.send_signal(signal.SIGINT)
            try:
                self.popen.wait(timeout)
            except subprocess.TimeoutExpired:
                self.popen.kill()
                self.popen.wait()
        self._reader.join(timeout=5)
        return int(self.popen.returncode)

    @property
    def text(self) -> str:
        return '\n'.join(self.output)


def node_process(params: Path, domain: int, *extra: str) -> Process:
    return Process([sys.executable, '-m', 'stability_monitor.ros.node', '--ros-args',
                    '--params-file', str(params), *extra], ros_env(domain))


def play_process(bag: Path, domain: int, *extra: str) -> Process:
    return Process([sys.executable, '-m', 'stability_monitor.cli', 'play', str(bag),
                    '--wait-for', '/joint_states', *extra], ros_env(domain))


class Collector:
    """Subscribe (reliable, deep queue, raw bytes) to topics in its own rclpy context."""

    def __init__(self, domain: int, topics: dict[str, Any]) -> None:
        import rclpy
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

        from stability_monitor.ros.spinner import BackgroundSpinner

        os.environ.update({k: v for k, v in ros_env(domain).items()
                           if k.startswith(('ROS_', 'RMW_'))})
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node('test_collector', context=self.context)
        self.messages: dict[str, list[bytes]] = defaultdict(list)
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5000,
                         reliability=ReliabilityPolicy.RELIABLE)
        for topic, msg_type in topics.items():
            self.node.create_subscription(
                msg_type, topic, lambda raw, t=topic: self.messages[t].append(raw), qos,
                raw=True)
        self.spinner = BackgroundSpinner(self.node)

    def publisher(self, topic: str, msg_type: Any) -> Any:
        """A reliable publisher on ``topic`` in the collector's context."""
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                         reliability=ReliabilityPolicy.RELIABLE)
        return self.node.create_publisher(msg_type, topic, qos)

    def publisher_count(self, topic: str) -> int:
        return int(self.node.count_publishers(topic))

    def close(self) -> None:
        import rclpy
        self.spinner.close()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


class FakeClock:
    """A monotonic clock that moves only when told (the node's ``clock`` in tests)."""

    def __init__(self) -> None:
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now

    def advance(self, seconds: float) -> None:
        self.now += seconds
