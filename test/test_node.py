"""The live node over real DDS on this host: a simulated bag replayed by ``play`` in one
process, the node in another, every output collected here and compared with ``analyze``."""

from __future__ import annotations

import json
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
import yaml

pytest.importorskip('rclpy')
pytest.importorskip('mujoco')

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, PolygonStamped, Vector3Stamped, WrenchStamped
from mcap.reader import make_reader

from helpers import PARAMS, URDF
from ros_helpers import Collector, new_domain, node_process, play_process
from stability_monitor.analyze import NODE_NAMESPACE, analyze
from stability_monitor.core import load_params
from stability_monitor.core.events import KINDS
from stability_monitor.io.bag import TYPESTORE
from stability_monitor.outputs import POINT, POLYGON_TOPIC, VECTOR, WRENCH, streams
from stability_monitor.sim.humanoid import HumanoidSim
from stability_monitor.sim.record import Timing, record
from stability_monitor.sim.scenario import Scenario

pytestmark = [pytest.mark.ros, pytest.mark.sim]
SECONDS = 10.0
SHORT_SECONDS = 4.0
_TYPES = {POINT: PointStamped, VECTOR: Vector3Stamped, WRENCH: WrenchStamped}
OUTPUTS = {f'{NODE_NAMESPACE}/{s.topic}': _TYPES[s.msgtype]
           for s in streams(('left_foot', 'right_foot'))}
OUTPUTS[f'{NODE_NAMESPACE}/{POLYGON_TOPIC}'] = PolygonStamped


def _by_stamp(raw_messages: list[bytes], msgtype: str) -> dict[int, object]:
    out = {}
    for raw in raw_messages:
        msg = TYPESTORE.deserialize_cdr(bytes(raw), msgtype)
        out[msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec] = msg
    return out


def _triple(msg: object) -> np.ndarray:
    """The numbers of a PointStamped, Vector3Stamped or WrenchStamped."""
    wrench = getattr(msg, 'wrench', None)
    if wrench is not None:
        return np.array([wrench.force.x, wrench.force.y, wrench.force.z, wrench.torque.x,
                         wrench.torque.y, wrench.torque.z])
    v = getattr(msg, 'point', None) or msg.vector  # type: ignore[attr-defined]
    return np.array([v.x, v.y, v.z])


def _record(folder: Path, seconds: float, timing: Timing | None = None):
    params = load_params(PARAMS)
    sim = HumanoidSim(Path(params.robot_description_file), params, sensor_frames={
        'left_foot': 'left_ft_sensor_link', 'right_foot': 'right_ft_sensor_link'})
    urdf_text = Path(params.robot_description_file).read_text()
    recording = record(sim, Scenario('single_support', sim.joint_names), folder / 'bag',
                       params, duration=seconds, robot_description=urdf_text, timing=timing)
    summary = analyze(folder / 'bag', params, out_dir=folder / 'out', write_plot=False)
    return folder, recording, summary


@pytest.fixture(scope='module')
def recorded(tmp_path_factory: pytest.TempPathFactory):
    """10 s of the simulated robot at 1 kHz, analysed offline."""
    return _record(tmp_path_factory.mktemp('live'), SECONDS)


@pytest.fixture(scope='module')
def recorded_short(tmp_path_factory: pytest.TempPathFactory):
    """4 s (standing, swaying, weight shift) for the every-topic comparison, published as
    a stack that sends each cycle's joint state before its wrenches and odometry."""
    return _record(tmp_path_factory.mktemp('live_short'), SHORT_SECONDS,
                   Timing(joints_first=True))


def _replay(folder: Path, topics: dict, rate: float, seconds: float, *node_args: str):
    """Replay the bag through a node whose URDF comes from robot_description."""
    document = yaml.safe_load(PARAMS.read_text())
    document['stability_monitor']['ros__parameters']['robot_description_file'] = ''
    node_params = folder / 'node.yaml'
    node_params.write_text(yaml.safe_dump(document))
    domain = new_domain()
    node = node_process(node_params, domain, *node_args)
    collector = Collector(domain, topics)
    try:
        node.wait_for_line('waiting for the URDF on robot_description')
        # The node's output publishers exist now: let the collector discover every one
        # before the replay starts (a reliable writer drops nothing, but only for readers
        # it has matched).
        deadline = time.monotonic() + 30
        while (any(collector.publisher_count(topic) == 0 for topic in topics)
               and time.monotonic() < deadline):
            time.sleep(0.05)
        time.sleep(0.5)  # discovered, then matched
        player = play_process(folder / 'bag', domain, '--clock', '--rate', str(rate))
        node.wait_for_line('monitoring 23 joints', timeout=30)
        deadline = time.monotonic() + seconds / rate + 30
        while player.popen.poll() is None and time.monotonic() < deadline:
            time.sleep(0.2)
        assert player.stop() == 0, player.text
        time.sleep(1.5)  # the last outputs in flight
    finally:
        code = node.stop()
        collector.close()
    assert code == 0, node.text
    assert 'Traceback' not in node.text, node.text
    return collector.messages, node


def _counters(messages: dict, node) -> dict[str, str]:
    """The node's counters: those it logged when it stopped (final), else those of its
    last ``/diagnostics`` inputs status (up to a second old), else {}."""
    marker = 'stopped; counters: '
    for line in reversed(node.output):
        if marker in line:
            return {k: str(v) for k, v in json.loads(line.split(marker, 1)[1]).items()}
    counters = [{kv.key: kv.value for kv in st.values} for raw in messages['/diagnostics']
                for st in TYPESTORE.deserialize_cdr(
                    bytes(raw), 'diagnostic_msgs/msg/DiagnosticArray').status
                if st.name.endswith(': inputs')]
    return counters[-1] if counters else {}


def _report(messages: dict, node) -> None:
    """Print what the node said of its inputs: its counters and warnings."""
    print('node counters:', _counters(messages, node))
    print('\n'.join(line for line in node.output
                    if 'skipped' in line or 'dropped' in line or 'WARN' in line))


@pytest.fixture(scope='module')
def live_run(recorded_short):
    """Every output topic, at quarter speed: a Python collector of 20 topics at 1 kHz does
    not fit beside the node on two cores.

    sync_timeout 50 ms: on this shared 2-core machine the player's messages of one cycle
    at times reach the node more than the default 2 ms apart; the node then (rightly)
    stops waiting and its numbers differ from analyze's, which saw them 0.2 ms apart; or
    one input's messages stall for longer than its timeout (odometry: 50 ms of stamps,
    0.2 s at this speed; seen once, 22 samples) and the node (rightly) skips the samples
    without it. A replay in which the node says it stopped waiting (its sync_timeouts
    counter) or skipped a sample is printed and run again, up to three times; the tests
    use the last.
    """
    folder, recording, summary = recorded_short
    for attempt in range(1, 4):
        messages, node = _replay(folder, {**OUTPUTS, '/diagnostics': DiagnosticArray},
                                 0.25, SHORT_SECONDS, '-p', 'use_sim_time:=true',
                                 '-p', 'sync_timeout:=0.05')
        counters = _counters(messages, node)
        assert 'sync_timeouts' in counters, node.text  # the node said how it went
        timeouts = int(counters['sync_timeouts'])
        skipped = int(counters.get('problem: sample skipped', 0))
        print(f'quarter-speed attempt {attempt}: {timeouts} sync timeouts, '
              f'{skipped} samples skipped')
        if not timeouts and not skipped:
            break
        _report(messages, node)
    if attempt > 1:  # in the summary of the run, not only in its captured output
        warnings.warn(f'the quarter-speed live run took {attempt} replays (sync timeouts: '
                      'the messages of a cycle reached the node more than 50 ms apart; '
                      'or samples skipped: an input stalled beyond its timeout)',
                      stacklevel=1)
    return recording, summary, messages, node


@pytest.fixture(scope='module')
def full_rate_run(recorded):
    """At the recorded 1 kHz, collecting one output topic and the diagnostics.

    Up to three attempts: the node needs most of a core at 1 kHz, and these shared
    machines run at times twice as slow, long enough to overflow its input queue. Every
    attempt is printed; the test fails when all three lose samples.
    """
    folder, recording, _ = recorded
    expected = set(recording.stamps_ns.tolist())
    for attempt in range(1, 4):
        messages, _ = _replay(folder, {f'{NODE_NAMESPACE}/com': PointStamped,
                                       '/diagnostics': DiagnosticArray}, 1.0, SECONDS)
        received = set(_by_stamp(messages[f'{NODE_NAMESPACE}/com'],
                                 'geometry_msgs/msg/PointStamped'))
        print(f'1 kHz attempt {attempt}: {len(received & expected)} of {len(expected)}')
        if received == expected:
            break
    return recording, messages


@pytest.mark.parametrize('run', ['live_run', 'full_rate_run'])
def test_every_sample_processed_without_loss(run: str, request: pytest.FixtureRequest) -> None:
    result = request.getfixturevalue(run)
    recording, messages = result[0], result[-2] if run == 'live_run' else result[-1]
    received = _by_stamp(messages[f'{NODE_NAMESPACE}/com'], 'geometry_msgs/msg/PointStamped')
    expected = set(recording.stamps_ns.tolist())
    print(f'{len(received)} of {len(expected)} samples received')
    missing = sorted(expected - set(received))
    if missing:
        print(f'missing from {(missing[0] - min(expected)) * 1e-9:.3f} s to '
              f'{(missing[-1] - min(expected)) * 1e-9:.3f} s')
        if run == 'live_run':
            _report(messages, result[-1])
    assert set(received) == expected


def test_live_events_equal_analyze(recorded, full_rate_run) -> None:
    """At 1 kHz, the node's ``/diagnostics`` balance status counts the stability events
    analyze found (those over before the bag ended: the node never sees the end), and
    names the last."""
    summary = recorded[2]
    _, messages = full_rate_run
    balance = [status for raw in messages['/diagnostics'] for status in
               TYPESTORE.deserialize_cdr(bytes(raw), 'diagnostic_msgs/msg/DiagnosticArray'
                                         ).status if status.name.endswith(': balance')]
    values = {kv.key: kv.value for kv in balance[-1].values}
    wait = round(load_params(PARAMS).events.min_duration * 1e9)
    ended = [e for e in summary.events if e.end_ns + wait <= summary.last_ns]
    print('analyze:', *(e.describe() for e in summary.events), sep='\n  ')
    print('node:', values)
    assert ended
    assert {k: int(v) for k, v in values.items() if k.startswith('events: ')} == {
        f'events: {kind}': sum(e.kind == kind for e in ended) for kind in KINDS}
    assert values['last event'] == max(ended, key=lambda e: e.end_ns).describe()


def test_live_outputs_equal_analyze(live_run) -> None:
    """Every message of every output topic equals analyze's output bag (to 1e-9), and a
    topic is silent exactly where analyze found the quantity undefined."""
    _, summary, messages, node = live_run
    offline: dict[str, dict[int, object]] = {}
    with summary.bag.open('rb') as stream:
        for schema, channel, message in make_reader(stream).iter_messages(
                topics=list(OUTPUTS)):
            msg = TYPESTORE.deserialize_cdr(message.data, schema.name)
            stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            offline.setdefault(channel.topic, {})[stamp] = msg
    checked = 0
    wrong: list[str] = []  # every difference, so that a failure says where and how big
    for topic, msg_class in OUTPUTS.items():
        msgtype = f'geometry_msgs/msg/{msg_class.__name__}'
        live = _by_stamp(messages[topic], msgtype)
        reference = offline.get(topic, {})
        if set(live) != set(reference):
            wrong.append(f'{topic}: {len(set(reference) - set(live))} stamps missing, '
                         f'{len(set(live) - set(reference))} not in the analyze bag')
        for stamp in sorted(set(live) & set(reference)):
            msg, expected = live[stamp], reference[stamp]
            if msgtype.endswith('PolygonStamped'):
                got = np.array([[p.x, p.y, p.z] for p in msg.polygon.points])
                want = np.array([[p.x, p.y, p.z] for p in expected.polygon.points])
            else:
                got, want = _triple(msg), _triple(expected)
            if got.shape != want.shape or not np.allclose(got, want, atol=1e-9, rtol=0):
                error = np.max(np.abs(got - want)) if got.shape == want.shape else 'shape'
                wrong.append(f'{topic} at {(stamp - min(reference)) * 1e-9:.3f} s: {error}')
            assert msg.header.frame_id == 'world'
            checked += 1
    if wrong:
        print(f'{len(wrong)} differences:', *wrong[:40], sep='\n  ')
        _report(messages, node)
    assert not wrong
    print(f'{checked} live messages on {len(OUTPUTS)} topics equal the analyze bag')
    assert checked > 10 * SHORT_SECONDS * 1000


def test_urdf_from_topic_and_sim_time(live_run) -> None:
    recording, _, messages, node = live_run
    assert 'waiting for the URDF on robot_description' in node.text
    diagnostics = [TYPESTORE.deserialize_cdr(bytes(raw), 'diagnostic_msgs/msg/DiagnosticArray')
                   for raw in messages['/diagnostics']]
    assert diagnostics
    stamps = [d.header.stamp.sec + d.header.stamp.nanosec * 1e-9 for d in diagnostics]
    first, last = recording.stamps_ns[0] * 1e-9, recording.stamps_ns[-1] * 1e-9
    # use_sim_time: the node's clock follows /clock (the bag's time, years before now).
    in_bag_time = [s for s in stamps if first - 1.0 <= s <= last + 1.0]
    assert len(in_bag_time) >= 0.5 * len(stamps), stamps
    names = {s.name for d in diagnostics for s in d.status}
    assert names == {'stability_monitor: inputs', 'stability_monitor: balance'}


def test_bad_parameters_or_urdf_refuse_to_start(tmp_path: Path) -> None:
    """Each mistake stops the node at start with exit 1 and one line naming it (all the
    nodes start together: they never get as far as the graph)."""
    broken = tmp_path / 'broken.urdf'
    broken.write_text('<robot name="x"><link name="a"></robot>')
    cases = {
        'typo': ({'left_foot': {'contact_force_treshold': 5.0}},
                 "stability_monitor: error: unknown parameter "
                 "'left_foot.contact_force_treshold' (did you mean "
                 "'left_foot.contact_force_threshold'?)"),
        'no_file': ({'robot_description_file': str(tmp_path / 'absent.urdf')},
                    'robot description file not found'),
        'malformed': ({'robot_description_file': str(broken)}, 'cannot load URDF'),
        'frame': ({'right_foot': {'frame': 'right_sole'}},
                  "'right_foot.frame' 'right_sole' is not a frame"),
    }
    nodes = {}
    for name, (change, _) in cases.items():
        document = yaml.safe_load(PARAMS.read_text())
        section = document['stability_monitor']['ros__parameters']
        section['robot_description_file'] = str(URDF)  # the file is written elsewhere
        for key, value in change.items():
            if isinstance(value, dict):
                section[key].update(value)
            else:
                section[key] = value
        bad = tmp_path / f'{name}.yaml'
        bad.write_text(yaml.safe_dump(document))
        nodes[name] = node_process(bad, new_domain())
    deadline = time.monotonic() + 60
    for name, (_, expected) in cases.items():
        node = nodes[name]
        while node.popen.poll() is None and time.monotonic() < deadline:
            time.sleep(0.1)
        code = node.stop()
        lines = [line for line in node.output if line.strip()]
        assert code == 1, (name, node.text)
        assert len(lines) == 1, (name, node.text)
        assert lines[0].startswith('stability_monitor: error: '), (name, node.text)
        assert expected in lines[0], (name, node.text)


def test_play_replays_a_killed_recording_up_to_the_damage(tmp_path: Path) -> None:
    """``play`` reads a bag cut short as ``analyze`` does: every message before the damage
    reaches a subscriber, then one line says where the bag ends and the exit code is 1."""
    from sensor_msgs.msg import JointState
    from test_analyze import _killed_recording, write_standing_bag

    from stability_monitor.io.bag import open_bag

    whole = tmp_path / 'whole'
    write_standing_bag(whole)
    killed = _killed_recording(whole, tmp_path / 'killed', keep=0.6)
    salvaged = open_bag(killed)
    joints = sum(c.count for c in salvaged.connections if c.topic == '/joint_states')
    total = sum(c.count for c in salvaged.connections)
    assert 100 < joints < 400
    domain = new_domain()
    collector = Collector(domain, {'/joint_states': JointState})
    try:
        player = play_process(killed, domain, '--rate', '4')
        deadline = time.monotonic() + 60
        while player.popen.poll() is None and time.monotonic() < deadline:
            time.sleep(0.1)
        code = player.stop()
        time.sleep(0.5)
        received = len(collector.messages['/joint_states'])
    finally:
        collector.close()
    assert code == 1, player.text
    assert f'published {total} messages from {killed}' in player.text
    assert (f'stability-monitor play: error: bag {killed} is damaged: killed_0.mcap is cut '
            'short or damaged at byte') in player.text
    assert f'replayed the {total} messages before it' in player.text
    assert received == joints


def test_keeping_up_tells_a_backlog_from_a_live_stream() -> None:
    """The node publishes in the callback while its joint states' callbacks run about as
    fast as their stamps advance, and leaves the rows for one computation together when
    it runs a backlog. Rows are (stamp, arrival of the joint state's callback)."""
    from stability_monitor.ros.node import keeping_up

    ms = 1_000_000
    assert keeping_up(None, (5 * ms, 0))  # nothing handed over yet
    handed = (100 * ms, 1_000 * ms)  # row stamped 100 ms, its callback at 1 s (monotonic)
    assert keeping_up(handed, (101 * ms, 1_001 * ms))  # the next period, a period later
    assert keeping_up(handed, (101 * ms, 1_000 * ms + 3 * ms // 4))  # a quarter early
    assert not keeping_up(handed, (101 * ms, 1_000 * ms + ms // 2))  # back to back
    assert not keeping_up(handed, (150 * ms, 1_035 * ms))  # 50 ms of stamps in 35 ms
    assert keeping_up(handed, (150 * ms, 1_040 * ms))  # caught up
    assert keeping_up(handed, (100 * ms, 1_000 * ms))  # the same stamp
    assert keeping_up(handed, (3 * ms, 1_000 * ms))  # time went back (a bag loop)
