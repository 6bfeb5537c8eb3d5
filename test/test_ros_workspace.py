"""What a ROS 2 user does on day one: parameters by file and ``-p``, rclpy's own parameters,
QoS overrides, runtime changes, ``~/reset``, and ``/diagnostics`` that does not flap."""

from __future__ import annotations

import itertools
import os
from pathlib import Path

import numpy as np
import pytest
import yaml

pytest.importorskip('rclpy')

from helpers import PARAMS
from ros_helpers import FakeClock, new_domain, node_process, ros_env
from stability_monitor.core import load_params
from stability_monitor.io import messages
from stability_monitor.sim.humanoid import STANDING

pytestmark = pytest.mark.ros


class _Recorder:
    """Stands in for a publisher."""

    def __init__(self) -> None:
        self.published: list[object] = []

    def publish(self, message: object) -> None:
        self.published.append(message)

    @staticmethod
    def get_subscription_count() -> int:
        return 1  # a subscriber: the node publishes only to topics that have one


@pytest.fixture
def make_node():
    import rclpy

    from stability_monitor.ros.node import StabilityMonitorNode

    domain = new_domain()
    os.environ.update({k: v for k, v in ros_env(domain).items() if k.startswith('ROS_')})
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    nodes = []

    def make(*args: str) -> StabilityMonitorNode:
        node = StabilityMonitorNode(context=context, cli_args=['--ros-args', *args])
        node.clock = FakeClock()
        nodes.append(node)
        return node
    yield make
    # The node's callbacks say a bug's exception instead of raising it: none may have
    # happened unless the test made it (and cleared ``_bugs``).
    bugs = {key: n for node in nodes for key, n in node._bugs.items()}
    for node in nodes:
        node.destroy_node()
    rclpy.try_shutdown(context=context)
    assert not bugs, f'internal errors in the node: {bugs}'


def _cycle(node, k: int, *, friction: float = 0.0, both: bool = False,
           left_frame: str = 'left_sole_link') -> None:
    """One standing cycle through the node's handlers: a tangential force ``friction``
    times the normal force on the left foot (``both``: on both feet); a left wrench in
    ``left_frame`` ('' is dropped on arrival)."""
    robot = node.monitor.robot
    stamp = 1_000_000_000 + k * 1_000_000
    names = robot.joint_names
    normal = robot.mass * 9.81 / 2
    for side, frame, tangential in (('left', left_frame, friction * normal),
                                    ('right', 'right_sole_link',
                                     friction * normal if both else 0.0)):
        node._on_wrench(f'{side}_foot', _wrench(stamp, frame, normal, tangential))
    node._on_odometry(_odometry(stamp))
    node._on_joints(messages.joint_state(stamp, names,
                                         np.array([STANDING.get(n, 0.0) for n in names]),
                                         np.zeros(len(names))))
    node.flush()


def _wrench(stamp: int, frame: str, normal: float, tangential: float = 0.0) -> bytes:
    """A foot's wrench: ``normal`` up, ``tangential`` forward [N]."""
    return messages.wrench_stamped(stamp, frame, np.array([tangential, 0.0, normal]),
                                   np.zeros(3))


def _odometry(stamp: int) -> bytes:
    """The standing robot's base, at rest."""
    return messages.odometry(stamp, 'world', 'base_link', np.array([0.0, 0.0, 0.8]),
                             np.array([0.0, 0.0, 0.0, 1.0]), np.zeros(3), np.zeros(3))


class _InputWriter:
    """Publishes a standing cycle's wrenches and odometry to ``node`` over DDS (a node of
    its context), once the node's subscriptions have matched."""

    def __init__(self, node) -> None:
        import time

        import rclpy
        from geometry_msgs.msg import WrenchStamped
        from nav_msgs.msg import Odometry

        from stability_monitor.ros.qos import STREAM_QOS

        self.node = rclpy.create_node('writer', context=node.context)
        self.normal = node.monitor.robot.mass * 9.81 / 2
        self.wrenches = {side: self.node.create_publisher(
            WrenchStamped, f'/{side}_foot/wrench', STREAM_QOS) for side in ('left', 'right')}
        self.odometry = self.node.create_publisher(Odometry, '/odom', STREAM_QOS)
        publishers = [*self.wrenches.values(), self.odometry]
        deadline = time.monotonic() + 10
        while (any(p.get_subscription_count() == 0 for p in publishers)
               and time.monotonic() < deadline):
            time.sleep(0.01)

    def cycle(self, stamp: int, sides: tuple[str, ...] = ('left', 'right'),
              odometry: bool = True) -> None:
        for side in sides:
            self.wrenches[side].publish(_wrench(stamp, f'{side}_sole_link', self.normal))
        if odometry:
            self.odometry.publish(_odometry(stamp))

    def close(self) -> None:
        self.node.destroy_node()


def _published_friction(node, recorder: _Recorder) -> float:
    """The friction margin of the left foot in the last published friction message."""
    from stability_monitor.io.cdr import decode_triple

    return float(decode_triple(recorder.published[-1])[2])


def test_parameters_from_the_command_line_and_rclpy_own(make_node, tmp_path: Path) -> None:
    """``-p markers_rate:=5.0`` is accepted; a parameter file with ``use_sim_time`` and
    ``qos_overrides`` is accepted by the node (the override applies to its publisher) and
    by ``analyze``'s loader (which ignores both)."""
    node = make_node('--params-file', str(PARAMS), '-p', 'markers_rate:=5.0')
    assert node.params.markers_rate == 5.0
    assert node.markers_period_ns == 200_000_000
    document = yaml.safe_load(PARAMS.read_text())
    section = document['stability_monitor']['ros__parameters']
    section['robot_description_file'] = str(Path(load_params(PARAMS).robot_description_file))
    section['use_sim_time'] = True
    section['qos_overrides'] = {'/stability_monitor/com': {'publisher': {
        'reliability': 'best_effort', 'depth': 7}}}
    path = tmp_path / 'ros_user.yaml'
    path.write_text(yaml.safe_dump(document))
    assert load_params(path).wrench_timeout == load_params(PARAMS).wrench_timeout
    node = make_node('--params-file', str(path))
    from rclpy.qos import ReliabilityPolicy

    com = next(pub for stream, pub in node._outputs if stream.topic == 'com')
    zmp = next(pub for stream, pub in node._outputs if stream.topic == 'zmp')
    assert com.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT
    assert com.qos_profile.depth == 7
    assert zmp.qos_profile.reliability == ReliabilityPolicy.RELIABLE
    assert node.get_parameter('use_sim_time').value is True


def test_runtime_parameters(make_node) -> None:
    """A threshold changed while running changes the next outputs; a bad value is refused
    with the reason the start-up check gives; a model-defining parameter is refused."""
    from rclpy.parameter import Parameter

    node = make_node('--params-file', str(PARAMS))
    recorder = _Recorder()
    node._outputs = [(stream, recorder if stream.topic == 'left_foot/friction' else pub)
                     for stream, pub in node._outputs]
    for k in range(3):
        _cycle(node, k, friction=0.1)
    assert _published_friction(node, recorder) == pytest.approx(0.7 - 0.1)
    result = node.set_parameters([Parameter('left_foot.friction_coefficient',
                                            Parameter.Type.DOUBLE, 0.25)])[0]
    assert result.successful, result.reason
    _cycle(node, 3, friction=0.1)
    assert _published_friction(node, recorder) == pytest.approx(0.25 - 0.1)
    bad = node.set_parameters([Parameter('wrench_timeout', Parameter.Type.DOUBLE, -1.0)])[0]
    assert not bad.successful
    assert "parameter 'wrench_timeout' must be positive" in bad.reason
    assert node.params.wrench_timeout == pytest.approx(0.02)
    # The event thresholds too: the detector takes them, a bad one is refused.
    events = node.set_parameters([Parameter('events.push_force', Parameter.Type.DOUBLE, 12.5),
                                  Parameter('events.min_duration', Parameter.Type.DOUBLE,
                                            0.02)])[0]
    assert events.successful, events.reason
    assert node.events.push_force == pytest.approx(12.5)
    assert node.events.min_duration_ns == 20_000_000
    bad = node.set_parameters([Parameter('events.fall_speed', Parameter.Type.DOUBLE, 0.0)])[0]
    assert not bad.successful
    assert "'events.fall_speed'" in bad.reason
    assert node.events.params.fall_speed == pytest.approx(0.3)
    model = node.set_parameters([Parameter('left_foot.frame', Parameter.Type.STRING,
                                           'left_foot_link')])[0]
    assert not model.successful
    assert node.get_parameter('left_foot.frame').value == 'left_sole_link'
    described = node.describe_parameter('left_foot.frame')
    assert described.read_only
    assert not node.describe_parameter('sync_timeout').read_only


def test_reset_service_restarts_the_filters(make_node) -> None:
    from std_srvs.srv import Trigger

    node = make_node('--params-file', str(PARAMS))
    for k in range(3):
        _cycle(node, k)
    assert node.inputs_status.level == 0
    response = node._on_reset(Trigger.Request(), Trigger.Response())
    assert response.success
    node.clock.now += 1.0
    _cycle(node, 3)
    assert 'accelerations not known yet' in node.inputs_status.message


def test_two_statuses_that_do_not_flap(make_node) -> None:
    """/diagnostics carries the node's inputs and the robot's balance as two statuses; a
    fault flapping at the sample rate (a wrench dropped every other sample) gives at most
    five level changes a second, and the balance status says why the robot is at risk
    and which events are under way."""
    node = make_node('--params-file', str(PARAMS))
    recorder = _Recorder()
    node._diagnostics_pub = recorder
    for k in range(2000):  # 2 s at 1 kHz
        node.clock.now += 0.001
        # From 1 s, the ground pushes forward (a quarter of the normal force): the ZRAM
        # point leaves the polygon behind the heels. Every other left wrench is dropped.
        _cycle(node, 1000 + k, friction=0.25 if k >= 1000 else 0.0, both=True,
               left_frame='left_sole_link' if k % 2 else '')
        if k % 50 == 0:
            node._on_diagnostics_timer()
    levels = [(m.status[0].level[0], m.status[1].level[0]) for m in recorder.published]
    names_seen = {s.name for m in recorder.published for s in m.status}
    assert names_seen == {'stability_monitor: inputs', 'stability_monitor: balance'}
    changes = sum(1 for a, b in itertools.pairwise(levels) if a != b)
    print(f'{len(recorder.published)} diagnostics in 2 s, {changes} level changes')
    assert changes <= 5 * 2
    assert len(recorder.published) <= 5 * 2 + 2
    assert recorder.published[-1].status[0].level[0] == 1  # the dropped wrench, held
    balance = recorder.published[-1].status[1]
    assert balance.level[0] == 1
    assert balance.message.startswith('at risk: zram outside the support polygon by')
    # The events under way, once confirmed (the detector sees 200 rows at a time): in the
    # status the next /diagnostics carries.
    assert '; under way: zram_outside for ' in node.balance_status.message


class _Counting:
    """A real publisher whose publications are counted."""

    def __init__(self, publisher: object) -> None:
        self.publisher = publisher
        self.count = 0

    def get_subscription_count(self) -> int:
        return int(self.publisher.get_subscription_count())  # type: ignore[attr-defined]

    def publish(self, message: object) -> None:
        self.count += 1
        self.publisher.publish(message)  # type: ignore[attr-defined]


def test_outputs_published_to_subscribed_topics_only(make_node) -> None:
    """A topic is encoded and published while it has a subscriber (over DDS, in this
    process): from at most SUBSCRIBER_CHECK_PERIOD after a subscriber matched until it
    left; the topics no one reads cost nothing."""
    import time

    import rclpy
    from geometry_msgs.msg import PointStamped, PolygonStamped

    from stability_monitor.ros.node import SUBSCRIBER_CHECK_PERIOD
    from stability_monitor.ros.qos import STREAM_QOS

    node = make_node('--params-file', str(PARAMS))
    node._outputs = [(stream, _Counting(pub)) for stream, pub in node._outputs]
    node._polygon_pub = _Counting(node._polygon_pub)
    counted = {f'/stability_monitor/{stream.topic}': pub for stream, pub in node._outputs}
    counted['/stability_monitor/support_polygon'] = node._polygon_pub
    reader = rclpy.create_node('reader', context=node.context)

    def matched(topic: str, count: int) -> None:
        deadline = time.monotonic() + 10
        while (counted[topic].get_subscription_count() != count
               and time.monotonic() < deadline):
            time.sleep(0.01)
        assert counted[topic].get_subscription_count() == count
        time.sleep(SUBSCRIBER_CHECK_PERIOD)  # the node's next look sees it

    def published(first: int, cycles: int) -> dict[str, int]:
        before = {topic: pub.count for topic, pub in counted.items()}
        for k in range(first, first + cycles):
            _cycle(node, k)
        return {topic: pub.count - before[topic] for topic, pub in counted.items()
                if pub.count > before[topic]}

    try:
        assert published(0, 5) == {}  # no subscriber yet
        zmp = reader.create_subscription(PointStamped, '/stability_monitor/zmp',
                                         lambda _: None, STREAM_QOS)
        matched('/stability_monitor/zmp', 1)
        assert published(5, 5) == {'/stability_monitor/zmp': 5}
        reader.create_subscription(PolygonStamped, '/stability_monitor/support_polygon',
                                   lambda _: None, STREAM_QOS)
        matched('/stability_monitor/support_polygon', 1)
        assert published(10, 5) == {'/stability_monitor/zmp': 5,
                                    '/stability_monitor/support_polygon': 5}
        reader.destroy_subscription(zmp)
        matched('/stability_monitor/zmp', 0)
        assert published(15, 5) == {'/stability_monitor/support_polygon': 5}
    finally:
        reader.destroy_node()


def test_wrenches_and_odometry_taken_by_the_node(make_node) -> None:
    """The wrench and odometry subscriptions do not wake the executor (it does not know
    them): the node takes what came over DDS when the joint state comes, so the sample
    has its cycle's wrenches; without a joint state the diagnostics timer takes them."""
    import time

    node = make_node('--params-file', str(PARAMS))
    assert len(node._taken) == 3  # odometry, then the contacts
    taken = [entry.subscription for entry in node._taken]
    assert not set(taken) & set(node.subscriptions)
    names = node.monitor.robot.joint_names
    writer = _InputWriter(node)
    try:
        for k in range(5):
            stamp = 1_000_000_000 + k * 1_000_000
            writer.cycle(stamp)
            time.sleep(0.05)  # delivered to the node's subscriptions, not yet taken
            node._on_joints(messages.joint_state(
                stamp, names, np.array([STANDING.get(n, 0.0) for n in names]),
                np.zeros(len(names))))
            node.flush()
        assert node.session.measured == 5
        assert node.session.timed_out == 0  # every input of each cycle was there
        assert node.inputs_status.level == 0, node.inputs_status.message
        writer.cycle(1_000_000_000 + 5 * 1_000_000, sides=('left',), odometry=False)
        time.sleep(0.1)  # joint states silent: the timer takes the inputs
        node._on_diagnostics_timer()
        left = taken[1]
        with left.handle:
            assert left.handle.take_message(left.msg_type, True) is None  # taken
        node.destroy_node()  # its inputs' readers go with it
        deadline = time.monotonic() + 10
        while (writer.node.count_subscribers('/left_foot/wrench')
               and time.monotonic() < deadline):
            time.sleep(0.02)
        assert writer.node.count_subscribers('/left_foot/wrench') == 0
    finally:
        writer.close()


def test_a_bug_in_an_input_loses_only_its_message(make_node) -> None:
    """An exception (a bug) while a taken wrench or a decoded message is handled is said
    (counted, the inputs status ERROR) and stops that message only: the cycle's joint
    state and the other inputs go on, and the next cycles are measured as usual."""
    import time

    from stability_monitor.core.flags import ERROR

    node = make_node('--params-file', str(PARAMS))
    names = node.monitor.robot.joint_names
    session = node.session
    add_wrench, calls = session.add_wrench, []

    def failing_once(contact, wrench, now):
        calls.append(contact)
        if len(calls) == 1:
            raise RuntimeError('a bug')
        add_wrench(contact, wrench, now)

    session.add_wrench = failing_once
    writer = _InputWriter(node)
    position = np.array([STANDING.get(n, 0.0) for n in names])
    try:
        for k in range(4):
            stamp = 1_000_000_000 + k * 1_000_000
            writer.cycle(stamp)
            time.sleep(0.05)  # delivered, not yet taken
            node._on_joints(messages.joint_state(stamp, names, position,
                                                 np.zeros(len(names))))
            if k == 0:
                assert session.waiting + session.measured == 1  # the joint state came in
                assert calls == ['left_foot', 'right_foot']  # the other wrench went on
                assert session._odometry.last == stamp  # and the odometry
                assert node.inputs_status.level == ERROR
                assert node.inputs_status.message == 'internal error: RuntimeError: a bug'
        decoder = node._decoder.joints
        node._decoder.joints = lambda raw: 1 / 0  # a decoder's bug: that message only
        node._on_joints(messages.joint_state(1_000_000_000 + 4 * 1_000_000, names, position,
                                             np.zeros(len(names))))
        node._decoder.joints = decoder
        session.finish()
        assert len(calls) == 8  # every wrench taken, the failing one too
        assert session.measured == 4
        assert node._errors == {'internal error': 2}
        assert node.inputs_status.level == ERROR
        assert node.inputs_status.message.endswith(
            'internal error: ZeroDivisionError: division by zero')
        assert sorted(kind for kind, _, _ in node._bugs) == ['RuntimeError',
                                                             'ZeroDivisionError']
        node._bugs.clear()  # made here
    finally:
        writer.close()


def test_a_bug_in_computing_a_batch_loses_that_batch_only(make_node) -> None:
    """An exception (a bug) while a batch's criteria are computed loses that batch; the
    next samples are computed and published as usual (the batch does not stay behind to
    fail again, and the callback that hit it does not stop the node)."""
    node = make_node('--params-file', str(PARAMS))
    session = node.session
    finish, calls = session._finish, []

    def failing_once(batch):
        calls.append(batch.size)
        if len(calls) == 1:
            raise RuntimeError('a bug in the criteria')
        return finish(batch)

    session._finish = failing_once
    for k in range(5):
        _cycle(node, k)
    assert calls == [1, 1, 1, 1, 1]
    assert node._published == 4  # the failing batch's sample lost, every other published
    assert node._errors == {'internal error': 1}
    node._bugs.clear()  # made here


def test_the_node_loop_says_an_internal_error_and_goes_on(make_node) -> None:
    """An exception escaping a callback or the loop's own steps (a bug) does not stop the
    node's loop: it is counted and said in the inputs status, and the loop goes on."""
    from stability_monitor.core.flags import ERROR
    from stability_monitor.ros.spinner import spin_monitor

    node = make_node('--params-file', str(PARAMS))
    calls = []

    def poll() -> None:
        calls.append(1)
        if len(calls) == 1:
            raise RuntimeError('a bug in the loop')
        if len(calls) == 3:
            raise KeyboardInterrupt  # Ctrl-C: the loop ends

    node.poll = poll
    node.wait_time = lambda: 0.001
    with pytest.raises(KeyboardInterrupt):
        spin_monitor(node)
    assert len(calls) == 3  # it went on after the error
    assert node._errors == {'internal error': 1}
    assert node.inputs_status.level == ERROR
    assert node.inputs_status.message.endswith('internal error: RuntimeError: a bug in the loop')
    node._bugs.clear()  # made here


def test_a_bug_in_a_service_or_parameter_call_is_said_to_its_caller(make_node) -> None:
    """``~/reset`` and a parameter change that hit a bug answer their caller with it (and
    count it) instead of raising into rclpy."""
    from rclpy.parameter import Parameter
    from std_srvs.srv import Trigger

    node = make_node('--params-file', str(PARAMS))

    def failing(*_: object) -> None:
        raise RuntimeError('a bug')

    node.session.reset = failing
    response = node._on_reset(Trigger.Request(), Trigger.Response())
    assert not response.success
    assert response.message == 'internal error: RuntimeError: a bug'
    node.session.set_params = failing
    result = node.set_parameters([Parameter('wrench_timeout', Parameter.Type.DOUBLE,
                                            0.05)])[0]
    assert not result.successful
    assert result.reason == 'internal error: RuntimeError: a bug'
    assert node._errors == {'internal error': 2}
    node._bugs.clear()  # made here


def test_a_backlog_takes_its_inputs_cycle_by_cycle(make_node) -> None:
    """A node that fell 150 cycles behind (its queued joint states' callbacks run back to
    back) pairs each with its own cycle's wrenches and odometry, though the pairing keeps
    64 messages an input: it takes them from their queues cycle by cycle."""
    import time

    node = make_node('--params-file', str(PARAMS))
    names = node.monitor.robot.joint_names
    writer = _InputWriter(node)
    try:
        stamps = [1_000_000_000 + k * 1_000_000 for k in range(150)]
        for stamp in stamps:
            writer.cycle(stamp)
        time.sleep(0.5)  # all in the node's queues
        position = np.array([STANDING.get(n, 0.0) for n in names])
        for stamp in stamps:
            node._on_joints(messages.joint_state(stamp, names, position,
                                                 np.zeros(len(names))))
        # Then a later cycle's inputs, and the bag loops back to its start: the later
        # ones do not hold up the new pass's.
        for stamp in (stamps[-1] + 50_000_000, stamps[0]):
            writer.cycle(stamp)
        time.sleep(0.3)
        node._on_joints(messages.joint_state(stamps[0], names, position,
                                             np.zeros(len(names))))
        node.session.finish()
        assert node.session.measured == 151
        assert node.session.timed_out == 0
        assert node._errors == {}
    finally:
        writer.close()


def test_a_waiting_joint_state_is_looked_after_often_then_less(make_node) -> None:
    """A joint state waiting for its cycle's wrenches: the node's loop looks for them every
    0.1 ms at first, then ever less often (a dropped wrench costs a few wake-ups, not one
    every 0.1 ms for the whole ``sync_timeout``), never past the joint state's wait."""
    import time

    from stability_monitor.ros.node import INPUT_BACKOFF, INPUT_POLL

    node = make_node('--params-file', str(PARAMS), '-p', 'sync_timeout:=0.05')
    names = node.monitor.robot.joint_names
    came = time.monotonic()
    node._on_joints(messages.joint_state(1_000_000_000, names, np.zeros(len(names)),
                                         np.zeros(len(names))))
    assert node.session.waiting == 1  # no wrench nor odometry yet
    first = node.wait_time()
    if time.monotonic() - came < INPUT_BACKOFF:  # (unless this machine stalled)
        assert first == pytest.approx(INPUT_POLL)
    time.sleep(2 * INPUT_BACKOFF)
    later, waited = node.wait_time(), time.monotonic() - came
    assert later == pytest.approx(min(waited, 0.05 - waited), abs=0.0005)
    assert later > INPUT_POLL
    time.sleep(max(0.0, 0.05 - (time.monotonic() - came)) + 0.001)
    assert node.wait_time() == 0.0  # its wait is over: the loop measures it now
    node.poll()
    assert node.session.waiting == 0
    assert node.session.timed_out == 1


def test_a_short_input_queue_is_warned_of(tmp_path: Path) -> None:
    """A QoS override that makes a taken input's queue shorter than the pairing's history
    starts the node with a warning naming the topic (its messages wait in that queue)."""
    document = yaml.safe_load(PARAMS.read_text())
    section = document['stability_monitor']['ros__parameters']
    section['robot_description_file'] = str(Path(load_params(PARAMS).robot_description_file))
    section['qos_overrides'] = {'/left_foot/wrench': {'subscription': {'depth': 1}}}
    path = tmp_path / 'short_queue.yaml'
    path.write_text(yaml.safe_dump(document))
    node = node_process(path, new_domain())
    try:
        node.wait_for_line('monitoring 23 joints')
    finally:
        node.stop()
    assert '/left_foot/wrench: queue depth 1 (a QoS override)' in node.text, node.text
    assert '/right_foot/wrench: queue depth' not in node.text
