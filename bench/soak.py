"""Soak the live node: 1 kHz input for minutes, with random faults injected.

Not a test. The driver of ``bench_node.py`` publishes the robot's inputs at 1 kHz; every
few seconds a fault is injected for a short window: NaN joint positions, a missing joint,
a truncated or corrupted message, a wrench in an unknown frame, absurd forces, a wrench
dropout longer than ``wrench_timeout``, odometry dropout, a bad quaternion, a jump back in
time. It reports the node's memory (RSS) over time, the outputs missing outside the fault
windows (drops), and every transition of the node's diagnostic level with its message.

Run: ``python bench/soak.py [--minutes 10]``.
"""

from __future__ import annotations

import argparse
import random
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_node import Driver, robot_setup
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped

from stability_monitor.io import messages

FAULTS = ('nan_joint', 'missing_joint', 'truncated', 'corrupted', 'unknown_frame',
          'absurd_force', 'wrench_dropout', 'odometry_dropout', 'bad_quaternion',
          'time_jump')


def _rss_kib(pid: int) -> int:
    for line in Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('VmRSS:'):
            return int(line.split()[1])
    return 0


class SoakDriver(Driver):
    """The benchmark driver, with faults and a diagnostics log."""

    def __init__(self, *args: object, **kwargs: object) -> None:
        super().__init__(*args, **kwargs)
        self.transitions: list[tuple[float, int, str]] = []
        self.counters: dict[str, str] = {}
        self.outputs = 0
        self.clean_at: dict[int, float] = {}  # clean stamp -> seconds since start
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._diagnostics, 10)

    def _received(self, raw: bytes) -> None:
        self.outputs += 1
        super()._received(raw)

    def _diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            self.counters = {kv.key: kv.value for kv in status.values}
            level = status.level[0] if isinstance(status.level, bytes) else int(status.level)
            if not self.transitions or self.transitions[-1][1] != level:
                self.transitions.append((time.perf_counter(), level, status.message[:90]))

    def soak(self, seconds: float, pid: int, rate: float = 1000.0
             ) -> tuple[int, int, list[tuple[float, int]], list[tuple[float, str]]]:
        names = self.robot.joint_names
        n = len(names)
        rng = np.random.default_rng(3)
        amplitude, frequency = 0.05 * rng.random(n), 0.2 + rng.random(n)
        weight = self.robot.mass * 9.81 / 2
        chooser = random.Random(5)
        period = 1.0 / rate
        start = time.perf_counter()
        count = int(rate * seconds)
        fault, fault_until, next_fault = '', -1, int(2 * rate)
        clean = 0
        memory: list[tuple[float, int]] = []
        faults: list[tuple[float, str]] = []
        stamp_offset = 0
        for k in range(count):
            deadline = start + k * period
            remaining = deadline - time.perf_counter()
            if remaining > 3e-4:
                time.sleep(remaining - 2e-4)
            while time.perf_counter() < deadline:
                pass
            if k == next_fault:
                fault = chooser.choice(FAULTS)
                fault_until = k + (60 if fault.endswith('dropout') else 5)
                next_fault = k + int(rate * chooser.uniform(2.0, 5.0))
                faults.append((k / rate, fault))
                if fault == 'time_jump':
                    stamp_offset -= 5_000_000_000
            active = fault if k < fault_until else ''
            t = k * period
            stamp = 1_700_000_000_000_000_000 + round(t * 1e9) + stamp_offset
            w = 2 * np.pi * frequency
            if active != 'wrench_dropout':
                for publisher, frame in zip(self.wrenches, self.frames, strict=True):
                    force = np.array([0.0, 0.0, weight * (1e9 if active == 'absurd_force'
                                                          else 1.0)])
                    publisher.publish(messages.wrench_stamped(
                        stamp, 'no_such_link' if active == 'unknown_frame' else frame,
                        force, np.zeros(3)))
            if active != 'odometry_dropout':
                quaternion = np.array([0.0, 0.0, 0.0, 2.0 if active == 'bad_quaternion'
                                       else 1.0])
                self.odom.publish(messages.odometry(
                    stamp, 'world', 'base_link', np.array([0.0, 0.0, self.lift]), quaternion,
                    np.zeros(3), np.zeros(3)))
            position = amplitude * np.sin(w * t)
            joint_names = names
            if active == 'nan_joint':
                position[0] = np.nan
            if active == 'missing_joint':
                joint_names, position = names[1:], position[1:]
            raw = messages.joint_state(stamp, joint_names, position,
                                       amplitude[:len(position)] * w[:len(position)]
                                       * np.cos(w[:len(position)] * t))
            if active == 'truncated':
                raw = raw[:len(raw) // 2]
            elif active == 'corrupted':
                raw = raw[:12] + bytes([255]) * 8 + raw[20:]
            if not active and k > fault_until + 100:  # clear of a fault and its aftermath
                self.sent[stamp] = time.perf_counter()
                self.clean_at[stamp] = t
                clean += 1
            self.joints.publish(raw)
            if k % int(rate) == 0:
                memory.append((t, _rss_kib(pid)))
        time.sleep(2.5)  # the last outputs, and a /diagnostics (1 Hz) after them
        return count, clean, memory, faults


def main() -> None:
    import os

    import rclpy

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--minutes', type=float, default=10.0)
    args = parser.parse_args()
    name, urdf, params, frames = robot_setup()
    sys.setswitchinterval(1e-4)
    rclpy.init()
    node = subprocess.Popen([sys.executable, '-m', 'stability_monitor.ros.node', '--ros-args',
                             '--params-file', str(params)], env=dict(os.environ),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    driver = SoakDriver(urdf, frames, '/stability_monitor/com', PointStamped)
    try:
        driver.wait_for('/stability_monitor/com')
        sent, clean, memory, faults = driver.soak(args.minutes * 60.0, node.pid)
    finally:
        node.send_signal(2)
        code = node.wait(timeout=20)
        driver.close()
        rclpy.try_shutdown()
    received = len(driver.latency)
    lost = sorted(t for stamp, t in driver.clean_at.items() if stamp in driver.sent)
    counters = driver.counters
    arrived = int(counters.get('joint_states_received', -1))
    published = int(counters.get('samples_published', -1))
    settled = [kib for t, kib in memory if t >= 30.0] or [kib for _, kib in memory]
    print(f'robot: {name}; {args.minutes:g} min at 1 kHz; {len(faults)} faults injected '
          f'({", ".join(sorted({f for _, f in faults}))})')
    print(f'node exit code after SIGINT: {code}')
    print(f'clean samples sent: {clean}, their outputs received: {received}, '
          f'drops outside fault windows: {clean - received}')
    print(f'where: joint_states published {sent}, received by the node {arrived} '
          f'(lost on the way in: {sent - arrived}); outputs published by the node '
          f'{published}, received here {driver.outputs} (lost on the way out: '
          f'{published - driver.outputs})')
    if lost:
        print('clean samples without output, at [s]:',
              ', '.join(f'{t:.3f}' for t in lost[:30]), '...' if len(lost) > 30 else '')
    print('node counters at its last diagnostics:', counters)
    print(f'memory (RSS): {memory[0][1] / 1024:.1f} MiB at start, '
          f'{settled[0] / 1024:.1f} MiB after 30 s, {memory[-1][1] / 1024:.1f} MiB at the end; '
          f'growth after warm-up {(memory[-1][1] - settled[0]) / 1024:+.2f} MiB')
    print('diagnostic level transitions (time since start [s], level, message):')
    start = driver.transitions[0][0] if driver.transitions else 0.0
    for when, level, message in driver.transitions[:60]:
        print(f'  {when - start:7.2f}  {("OK", "WARN", "ERROR", "STALE")[min(level, 3)]:5s} '
              f'{message}')
    if len(driver.transitions) > 60:
        print(f'  ... {len(driver.transitions) - 60} more')
    print('faults (time [s], kind):', ', '.join(f'{t:.1f} {f}' for t, f in faults[:40]))


if __name__ == '__main__':
    main()
