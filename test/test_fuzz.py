"""Hostile input through the node's own message handlers: never an exception, never a
non-finite output, and correct results again once good data comes back."""

from __future__ import annotations

import itertools
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

pytest.importorskip('rclpy')

from helpers import PARAMS
from ros_helpers import FakeClock, new_domain, ros_env
from stability_monitor.io import messages
from stability_monitor.sim.humanoid import STANDING

pytestmark = pytest.mark.ros


def _publish_diagnostics(node) -> None:
    """The diagnostics timer once its pacing interval has passed."""
    node.clock.advance(0.25)
    node._on_diagnostics_timer()


class _Sink:
    """Stands in for a publisher: keeps what would have been published."""

    def __init__(self) -> None:
        self.data: list[bytes] = []

    def publish(self, data: object) -> None:
        if isinstance(data, bytes | bytearray):
            self.data.append(bytes(data))

    @staticmethod
    def get_subscription_count() -> int:
        return 1  # a subscriber: the node publishes only to topics that have one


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
    node.clock = FakeClock()  # the diagnostics' time: advanced by the tests
    yield node, sinks
    bugs = dict(node._bugs)
    node.destroy_node()
    rclpy.try_shutdown(context=context)
    # The callbacks say a bug's exception instead of raising it: bad input must not be one.
    assert not bugs, f'internal errors in the node: {bugs}'


def _good(node, k: int, stamp: int | None = None) -> list[tuple[str, bytes]]:
    """A consistent sample: standing posture, weight on both feet (stamped ``stamp``, by
    default ``k`` ms after 1 s)."""
    robot = node.monitor.robot
    stamp = 1_000_000_000 + k * 1_000_000 if stamp is None else stamp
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


def _deliver(node, kind: str, raw: bytes) -> None:
    """The message to the node's callback for its input."""
    if kind == 'joints':
        node._on_joints(raw)
    elif kind == 'odom':
        node._on_odometry(raw)
    else:
        node._on_wrench(f'{kind}_foot', raw)


def _feed(node, kind: str, raw: bytes) -> None:
    """The message delivered, then what the spin loop does when idle."""
    _deliver(node, kind, raw)
    if kind == 'joints' and node.session.waiting:  # lacking joints: waits for another
        time.sleep(node.params.sync_timeout)  # publisher
        node.poll()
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
    assert not monitor_node._bugs  # (the callbacks say an exception instead of raising)
    for sink in sinks:
        for data in sink.data[-3:]:
            assert np.isfinite(np.frombuffer(data[-24:], dtype='<f8')).all()


_EXAMPLE_START = itertools.count(100_000_000_000, 100_000_000_000)  # [ns], 100 s apart


@settings(max_examples=100, deadline=None)
@given(st.lists(st.sampled_from(['nan_joint', 'huge_joint', 'short', 'extra_joint',
                                 'unknown_frame', 'absurd_force', 'bad_quaternion',
                                 'backwards']), min_size=1, max_size=6))
def test_malformed_content_is_reported_and_recovered_from(node, faults: list[str]) -> None:
    monitor_node, sinks = node
    robot = monitor_node.monitor.robot
    names = robot.joint_names
    base = next(_EXAMPLE_START)  # each example later than the last one's good data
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
        for kind, raw in _good(monitor_node, (base - 1_000_000_000) // 1_000_000 + 50 + k):
            _feed(monitor_node, kind, raw)
    assert len(sinks[0].data) >= before + 4
    com = np.frombuffer(sinks[0].data[-1][-24:], dtype='<f8')
    assert np.isfinite(com).all()
    assert 0.3 < com[2] < 1.2


class _Diagnostics:
    """Stands in for the /diagnostics publisher: keeps (level, message, values)."""

    def __init__(self) -> None:
        self.published: list[tuple[int, str, dict[str, str]]] = []

    def publish(self, array) -> None:
        status = array.status[0]
        self.published.append((status.level[0], status.message,
                               {v.key: v.value for v in status.values}))


def _fault(node, kind: str, stamp: int) -> list[tuple[str, bytes]]:
    """The messages of one instant with one fault of ``kind``."""
    robot = node.monitor.robot
    names = robot.joint_names
    position = np.array([STANDING.get(n, 0.0) for n in names])
    velocity: np.ndarray | None = np.zeros(len(names))
    frame, force = 'left_sole_link', np.array([0.0, 0.0, robot.mass * 9.81 / 2])
    quaternion = np.array([0.0, 0.0, 0.0, 1.0])
    joint_names = names
    if kind == 'missing_joint':
        joint_names, position, velocity = names[2:], position[2:], velocity[2:]
    elif kind == 'empty':
        joint_names, position, velocity = (), np.zeros(0), np.zeros(0)
    elif kind == 'length_mismatch':
        position = position[:-3]
    elif kind == 'velocity_mismatch':
        velocity = velocity[:4]
    elif kind == 'nan_joint':
        position[5] = np.nan
    elif kind == 'inf_velocity':
        velocity[1] = np.inf
    elif kind == 'huge_joint':
        position[0] = 1e9
    elif kind == 'empty_frame':
        frame = ''
    elif kind == 'unknown_frame':
        frame = 'left_ankle_sensor'
    elif kind == 'nan_wrench':
        force = np.array([np.nan, 0.0, 1.0])
    elif kind == 'absurd_force':
        force = force * 1e6
    elif kind == 'bad_quaternion':
        quaternion = np.array([0.0, 0.3, 0.0, 0.2])
    elif kind == 'nan_odometry':
        quaternion = np.array([0.0, 0.0, np.nan, 1.0])
    messages_of = [
        ('left', messages.wrench_stamped(stamp, frame, force, np.zeros(3))),
        ('right', messages.wrench_stamped(stamp, 'right_sole_link',
                                          np.array([0.0, 0.0, robot.mass * 9.81 / 2]),
                                          np.zeros(3))),
        ('odom', messages.odometry(stamp, 'world', 'base_link', np.array([0.0, 0.0, 0.8]),
                                   quaternion, np.zeros(3), np.zeros(3))),
        ('joints', messages.joint_state(stamp, joint_names, position, velocity)),
    ]
    if kind == 'odometry_dropout':
        messages_of = [m for m in messages_of if m[0] != 'odom']
    return messages_of


#: Fault -> (level it raises, text /diagnostics must carry, problem counter it raises).
FAULTS = {
    'missing_joint': (2, 'joint_states lacks 2 model joint(s): left_hip_yaw, left_hip_roll',
                      'sample skipped'),
    'empty': (2, 'joint_states lacks 23 model joint(s)', 'sample skipped'),
    'length_mismatch': (2, 'joint_states has 23 names but 20 positions', 'sample skipped'),
    'velocity_mismatch': (2, 'joint_states has 23 names but 4 velocities', 'sample skipped'),
    'nan_joint': (2, 'joint_states positions holds NaN or Inf', 'sample skipped'),
    'inf_velocity': (2, 'joint_states velocities holds NaN or Inf', 'sample skipped'),
    'huge_joint': (2, 'joint_states positions beyond 10000: implausible', 'sample skipped'),
    'empty_frame': (1, "wrench of 'left_foot' has an empty frame_id", 'left_foot wrench dropped'),
    'unknown_frame': (1, "frame 'left_ankle_sensor', which is not in the URDF",
                      'left_foot wrench dropped'),
    'nan_wrench': (1, 'left_foot: wrench holds NaN/Inf or absurd values', None),
    'absurd_force': (1, 'left_foot: wrench holds NaN/Inf or absurd values', None),
    'bad_quaternion': (2, 'odometry orientation is not a unit quaternion', 'sample skipped'),
    'nan_odometry': (2, 'odometry holds NaN or Inf', 'sample skipped'),
    'odometry_dropout': (2, 'no odometry within odometry_timeout', 'sample skipped'),
}


@pytest.mark.parametrize('kind', list(FAULTS))
def test_each_fault_is_named_in_diagnostics_then_cleared(node, kind: str) -> None:
    """Good data, a fault, good data: /diagnostics goes to the fault's level naming its
    cause (and counts it), nothing non-finite is published, and it is back to OK after."""
    monitor_node, sinks = node
    diagnostics = _Diagnostics()
    saved = monitor_node._diagnostics_pub
    monitor_node._diagnostics_pub = diagnostics
    try:
        base = 50_000_000_000 + list(FAULTS).index(kind) * 1_000_000_000
        stamp = base
        for _ in range(3):
            stamp += 1_000_000
            for which, raw in _fault(monitor_node, 'none', stamp):
                _feed(monitor_node, which, raw)
            monitor_node.clock.advance(1.0)  # past the hold of the filters' restart WARN
        level_before = monitor_node.inputs_status.level
        counted = dict(monitor_node._errors)
        stamp += 100_000_000  # 100 ms on: the last odometry is stale for the dropout case
        published = [len(s.data) for s in sinks]
        for which, raw in _fault(monitor_node, kind, stamp):
            _feed(monitor_node, which, raw)
        _publish_diagnostics(monitor_node)
        level, text, category = FAULTS[kind]
        raised = [d for d in diagnostics.published if d[0] == level]
        assert raised, (kind, diagnostics.published)
        assert any(text in message for _, message, _ in raised), (kind, diagnostics.published)
        if category is not None:
            assert monitor_node._errors.get(category, 0) == counted.get(category, 0) + 1
            assert int(raised[-1][2][f'problem: {category}']) >= 1
        for sink, before in zip(sinks, published, strict=True):
            for data in sink.data[before:]:
                assert np.isfinite(np.frombuffer(data[-24:], dtype='<f8')).all(), kind
        monitor_node.clock.advance(1.0)  # the fault's level is held for 0.5 s
        for _ in range(3):
            stamp += 1_000_000
            for which, raw in _fault(monitor_node, 'none', stamp):
                _feed(monitor_node, which, raw)
        _publish_diagnostics(monitor_node)
        assert monitor_node.inputs_status.level == level_before == 0, \
            monitor_node.inputs_status.message
        assert diagnostics.published[-1][0] == 0
    finally:
        monitor_node._diagnostics_pub = saved


def test_silence_is_reported_then_cleared(node) -> None:
    """When joint states stop, /diagnostics no longer repeats the last (stale) status: it
    says for how long nothing came; the next good sample clears it."""
    monitor_node, _ = node
    diagnostics = _Diagnostics()
    saved = monitor_node._diagnostics_pub
    monitor_node._diagnostics_pub = diagnostics
    try:
        stamp = next(_EXAMPLE_START)
        for which, raw in _fault(monitor_node, 'none', stamp):  # the filters restart
            _feed(monitor_node, which, raw)
        monitor_node.clock.advance(1.0)
        for which, raw in _fault(monitor_node, 'none', stamp + 1_000_000):
            _feed(monitor_node, which, raw)
        _publish_diagnostics(monitor_node)
        assert diagnostics.published[-1][:2] == (0, 'running')
        monitor_node._last_arrival -= 2.5  # as if the last joint state came 2.5 s ago
        _publish_diagnostics(monitor_node)
        level, message, _ = diagnostics.published[-1]
        assert level == 1
        assert message.startswith('no joint_states for 2.5 s: nothing to monitor')
        monitor_node.clock.advance(1.0)
        for which, raw in _fault(monitor_node, 'none', stamp + 2_000_000):
            _feed(monitor_node, which, raw)
        _publish_diagnostics(monitor_node)
        assert diagnostics.published[-1][:2] == (0, 'running')
    finally:
        monitor_node._diagnostics_pub = saved


def test_published_in_the_callback_while_keeping_up_together_when_behind(node) -> None:
    """A node fed at its inputs' pace publishes each sample in the callback that released
    it; fed a backlog (the same cycles back to back) it leaves the rows for one flush.
    Either way every topic gets the same bytes."""
    monitor_node, sinks = node
    session = monitor_node.session
    period = 10_000_000  # 100 Hz: a backlog's callbacks come far faster than its stamps
    start = next(_EXAMPLE_START)

    def cycles() -> list[list[tuple[str, bytes]]]:
        return [_good(monitor_node, 0, start + k * period) for k in range(12)]

    def published() -> list[list[bytes]]:
        return [list(sink.data) for sink in sinks]

    runs = []
    for live in (True, False):
        session.flush()
        session.reset()
        for sink in sinks:
            sink.data.clear()
        for k, cycle in enumerate(cycles()):
            if live:
                time.sleep(period * 1e-9)
            for kind, raw in cycle:
                _deliver(monitor_node, kind, raw)
            if k == 0:
                # The first row's stamp is far from the last test's (100 s later, or
                # back): whatever was decided, the spin loop's idle flush publishes it.
                monitor_node.flush()
            elif live:
                assert monitor_node.pending == 0, k  # published at once
        if not live:
            assert monitor_node.pending == 11  # left for the loop: computed together
            monitor_node.flush()
        runs.append(published())
    assert runs[0] == runs[1]
    assert all(len(topic) == 12 for topic in runs[0][:3])  # CoM, its velocity, ...

