"""A running node gets a burst of bad messages on every input, then good data again: it
stays up, says what was wrong, and answers correctly afterwards."""

from __future__ import annotations

import time

import numpy as np
import pytest

pytest.importorskip('rclpy')

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, WrenchStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState

from helpers import PARAMS
from ros_helpers import Collector, new_domain, node_process
from stability_monitor.core import RobotModel, load_params
from stability_monitor.io import messages
from stability_monitor.io.bag import TYPESTORE
from stability_monitor.sim.humanoid import STANDING

pytestmark = pytest.mark.ros


def test_burst_of_bad_messages(tmp_path) -> None:
    params = load_params(PARAMS)
    robot = RobotModel(params.robot_description_file)
    names = robot.joint_names
    domain = new_domain()
    node = node_process(PARAMS, domain)
    collector = Collector(domain, {'/stability_monitor/com': PointStamped,
                                   '/diagnostics': DiagnosticArray})
    joints = collector.publisher('/joint_states', JointState)
    odom = collector.publisher('/odom', Odometry)
    wrenches = [collector.publisher(f'/{s}_foot/wrench', WrenchStamped) for s in ('left', 'right')]
    rng = np.random.default_rng(0)
    try:
        node.wait_for_line('monitoring 23 joints')
        deadline = time.monotonic() + 20
        while joints.get_subscription_count() == 0 and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(1.0)
        position = np.array([STANDING.get(n, 0.0) for n in names])
        weight = np.array([0.0, 0.0, robot.mass * 9.81 / 2])
        good = messages.joint_state(0, names, position)
        for k in range(600):  # the burst: garbage, truncation, NaN, unknown frames, absurd
            stamp = 1_000_000_000 + k * 1_000_000
            kind = k % 6
            if kind == 0:
                joints.publish(bytes(rng.integers(0, 256, size=int(rng.integers(0, 300)),
                                                  dtype=np.uint8)))
            elif kind == 1:
                joints.publish(good[:int(rng.integers(4, len(good)))])
            elif kind == 2:
                bad = position.copy()
                bad[int(rng.integers(len(bad)))] = np.nan
                joints.publish(messages.joint_state(stamp, names, bad))
            elif kind == 3:
                wrenches[0].publish(messages.wrench_stamped(stamp, 'nowhere', weight,
                                                            np.zeros(3)))
                joints.publish(messages.joint_state(stamp, names, position))
            elif kind == 4:
                wrenches[1].publish(messages.wrench_stamped(stamp, 'right_sole_link',
                                                            weight * 1e12, np.zeros(3)))
                odom.publish(bytes(rng.integers(0, 256, size=40, dtype=np.uint8)))
            else:
                joints.publish(messages.joint_state(stamp, names[:5], position[:5]))
            time.sleep(0.0005)
        time.sleep(1.0)
        assert node.popen.poll() is None, node.text
        # Good data again.
        first_good = 5_000_000_000
        for k in range(300):
            stamp = first_good + k * 1_000_000
            for publisher, frame in zip(wrenches, ('left_sole_link', 'right_sole_link'),
                                        strict=True):
                publisher.publish(messages.wrench_stamped(stamp, frame, weight, np.zeros(3)))
            odom.publish(messages.odometry(stamp, 'world', 'base_link',
                                           np.array([0.0, 0.0, 0.8]),
                                           np.array([0.0, 0.0, 0.0, 1.0]), np.zeros(3),
                                           np.zeros(3)))
            joints.publish(messages.joint_state(stamp, names, position, np.zeros(len(names))))
            time.sleep(0.001)
        time.sleep(1.5)
    finally:
        code = node.stop()
        collector.close()
    assert code == 0, node.text
    assert 'Traceback' not in node.text, node.text
    outputs = [TYPESTORE.deserialize_cdr(bytes(raw), 'geometry_msgs/msg/PointStamped')
               for raw in collector.messages['/stability_monitor/com']]
    after = [m for m in outputs
             if m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec >= first_good]
    assert len(after) >= 290
    assert all(np.isfinite([m.point.x, m.point.y, m.point.z]).all() for m in outputs)
    assert all(0.3 < m.point.z < 1.3 for m in after)
    statuses = [s for raw in collector.messages['/diagnostics']
                for s in TYPESTORE.deserialize_cdr(
                    bytes(raw), 'diagnostic_msgs/msg/DiagnosticArray').status]
    levels = {s.level[0] if isinstance(s.level, bytes) else int(s.level) for s in statuses}
    assert {1, 2} & levels, [s.message for s in statuses]  # the burst was reported
    problems = {kv.key for s in statuses for kv in s.values if kv.key.startswith('problem')}
    assert any('joint_states message dropped' in p for p in problems), problems
    assert any('left_foot wrench dropped' in p for p in problems), problems
    assert node.text.count('joint_states message dropped') <= 10  # throttled log lines
