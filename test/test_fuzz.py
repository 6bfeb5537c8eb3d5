"""Hostile input through the node's own message handlers: never an exception, never a
non-finite output, and correct results again once good data comes back."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

pytest.importorskip('rclpy')

from helpers import PARAMS
from ros_helpers import new_domain, ros_env
from stability_monitor.io import messages
from stability_monitor.sim.humanoid import STANDING

pytestmark = pytest.mark.ros


class _Sink:
    """Stands in for a publisher: keeps what would have been published."""

    def __init__(self) -> None:
        self.data: list[bytes] = []

    def publish(self, data: object) -> None:
        if isinstance(data, bytes | bytearray):
            self.data.append(bytes(data))


@pytest.fixture(scope='module')
def node():
    import os

    import rclpy

    from stability_monitor.ros.node import StabilityMonitorNode

    domain = new_domain()
    os.environ.update({k: v for k, v in ros_env(domain).items() if k.startswith('ROS_')})
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    node = StabilityMonitorNode(context=context,
                                cli_args=['--ros-args', '--params-file', str(PARAMS)])
    sinks = [_Sink() for _ in node._outputs]
    node._outputs = [(topic, sink) for (topic, _), sink in zip(node._outputs, sinks,
                                                                strict=True)]
    node.markers_period_ns = 0
    yield node, sinks
    node.destroy_node()
    rclpy.try_shutdown(context=context)


def _good(node, k: int) -> list[tuple[str, bytes]]:
    """A consistent sample: standing posture, weight on both feet."""
    robot = node.monitor.robot
    stamp = 1_000_000_000 + k * 1_000_000
    names = robot.joint_names
    position = np.array([STANDING.get(n, 0.0) for n in names])
    force = np.array([0.0, 0.0, robot.mass * 9.81 / 2])
    return [
        ('left', messages.wrench_stamped(stamp, 'left_sole_link', force, np.zeros(3))),
        ('right', messages.wrench_stamped(stamp, 'right_sole_link', force, np.zeros(3))),
        ('odom', messages.odometry(stamp, 'world', 'base_link', np.array([0.0, 0.0, 0.8]),
                                   np.array([0.0, 0.0, 0.0, 1.0]), np.zeros(3), np.zeros(3))),
        ('joints', messages.joint_state(stamp, names, position, np.zeros(len(names)))),
    ]


def _feed(node, kind: str, raw: bytes) -> None:
    if kind == 'joints':
        node._on_joints(raw)
    elif kind == 'odom':
        node._on_odometry(raw)
    else:
        node._on_wrench(f'{kind}_foot', raw)
    node.flush()


def _corrupt(raw: bytes, how: str, position: int, byte: int) -> bytes:
    i = position % max(len(raw), 1)
    if how == 'truncate':
        return raw[:i]
    if how == 'flip':
        return raw[:i] + bytes([raw[i] ^ (byte or 1)]) + raw[i + 1:]
    if how == 'nan':
        return raw[:i] + b'\x00\x00\x00\x00\x00\x00\xf8\x7f' + raw[i + 8:]
    return bytes([byte]) * (i + 1)  # garbage


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 3), st.sampled_from(['truncate', 'flip', 'nan', 'garbage']),
       st.integers(0, 10_000), st.integers(0, 255), st.integers(0, 50))
def test_corrupted_messages_never_raise(node, which: int, how: str, position: int, byte: int,
                                        k: int) -> None:
    monitor_node, sinks = node
    for kind, raw in _good(monitor_node, k):
        _feed(monitor_node, kind, raw)
    kind, raw = _good(monitor_node, k + 1)[which]
    _feed(monitor_node, kind, _corrupt(raw, how, position, byte))
    for sink in sinks:
        for data in sink.data[-3:]:
            assert np.isfinite(np.frombuffer(data[-24:], dtype='<f8')).all()


@settings(max_examples=100, deadline=None)
@given(st.lists(st.sampled_from(['nan_joint', 'huge_joint', 'short', 'extra_joint',
                                 'unknown_frame', 'absurd_force', 'bad_quaternion',
                                 'backwards']), min_size=1, max_size=6))
def test_malformed_content_is_reported_and_recovered_from(node, faults: list[str]) -> None:
    monitor_node, sinks = node
    robot = monitor_node.monitor.robot
    names = robot.joint_names
    base = 2_000_000_000
    for step, fault in enumerate(faults):
        stamp = base + step * 1_000_000
        position = np.array([STANDING.get(n, 0.0) for n in names])
        joint_names = names
        if fault == 'nan_joint':
            position[3] = np.nan
        elif fault == 'huge_joint':
            position[0] = 1e12
        elif fault == 'short':
            joint_names = names[:-1]
            position = position[:-1]
        elif fault == 'extra_joint':
            joint_names = (*names, 'gripper')
            position = np.append(position, 0.1)
        elif fault == 'backwards':
            stamp = base - 10_000_000_000
        force = np.array([0.0, 0.0, robot.mass * 9.81 / 2])
        frame = 'no_such_frame' if fault == 'unknown_frame' else 'left_sole_link'
        if fault == 'absurd_force':
            force = force * 1e9
        quaternion = np.array([0.0, 0.0, 0.0, 3.0 if fault == 'bad_quaternion' else 1.0])
        _feed(monitor_node, 'left', messages.wrench_stamped(stamp, frame, force, np.zeros(3)))
        _feed(monitor_node, 'odom', messages.odometry(
            stamp, 'world', 'base_link', np.array([0.0, 0.0, 0.8]), quaternion, np.zeros(3),
            np.zeros(3)))
        _feed(monitor_node, 'joints', messages.joint_state(stamp, joint_names, position))
    # Good data again: the node answers with correct, finite outputs.
    before = len(sinks[0].data)
    for k in range(5):
        for kind, raw in _good(monitor_node, 10_000 + k):
            _feed(monitor_node, kind, raw)
    assert len(sinks[0].data) >= before + 4
    com = np.frombuffer(sinks[0].data[-1][-24:], dtype='<f8')
    assert np.isfinite(com).all()
    assert 0.3 < com[2] < 1.2
