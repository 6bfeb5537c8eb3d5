"""``stability_monitor_node``: the live monitor, a thin rclpy shell around the core.

Inputs arrive as serialized messages (``raw=True``) and are decoded by the same decoder
as ``analyze``; each goes with its arrival time into the same
:class:`~stability_monitor.core.InputSession` as ``analyze`` uses, which pairs them by
stamp and measures the samples. Outputs are encoded straight to CDR and published as
bytes, on the topics that have a subscriber (every topic is computed: the diagnostics
and events read them all).
"""

from __future__ import annotations

import array
import functools
import gc
import json
import math
import sys
import time
import traceback
from collections.abc import Callable, Sequence
from copy import copy
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import (
    PointStamped,
    PolygonStamped,
    Vector3Stamped,
    WrenchStamped,
)
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy
from rclpy.qos_overriding_options import QoSOverridingOptions
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from ..core import (
    InputSession,
    RobotModel,
    StabilityMonitor,
    StabilityMonitorError,
)
from ..core.criteria import Criteria
from ..core.diagnostics import balance, describe
from ..core.errors import ConfigError
from ..core.events import KINDS, Event, EventBuffer, EventDetector
from ..core.flags import ERROR, OK, WARN
from ..core.params import (
    NODE_NAME,
    Params,
    as_flat,
    description,
    is_ros_parameter,
    parameter_of,
    params_from_flat,
    resolve_path,
)
from ..io.cdr import CdrError, StampedEncoder
from ..io.decode import InputDecoder
from ..io.scene import markers, markers_period_ns
from ..outputs import (
    POINT,
    POLYGON_TOPIC,
    VECTOR,
    WRENCH,
    polygon_points,
    row_values,
    streams,
)
from .qos import LATCHED_QOS, SENSOR_QOS, STREAM_QOS
from .spinner import spin_monitor
from .status import HeldStatus, diagnostics_array

#: QoS overrides (``qos_overrides./topic.publisher.reliability`` ...) apply to every
#: endpoint, as ROS users expect from a parameter file. rclpy writes an override into the
#: profile it is given: each endpoint gets its own copy of the shared profiles.
_OVERRIDABLE = QoSOverridingOptions.with_default_policies()

#: How often /diagnostics is checked for a level change to publish [s]; it is published
#: at least every second.
DIAGNOSTICS_PERIOD = 0.2

#: Most joint-state samples whose criteria are computed together when the node is behind.
MAX_BATCH = 32

#: A waiting joint state is released when the executor is idle past its deadline; when
#: callbacks run back to back (the node is behind: their messages came long ago), only
#: after this much more [s].
BACKLOG_GRACE = 0.05

#: Rows kept before the event detector sees them together (its cost is per call, about
#: 0.3 ms on Talos; the events do not depend on it), once the last of them is published:
#: that time is then taken from the wait for the next sample's inputs. At 1 kHz, five
#: times a second; the balance status's events under way are as old as that.
EVENT_ROWS = 200
#: Rows kept longer than this [s] (a slow joint_states rate) are handed over by the
#: diagnostics timer.
EVENT_WAIT = 0.5

#: Wall-clock seconds without a joint_states message after which /diagnostics says so.
INPUT_SILENCE = 1.0

#: While a joint state waits for its cycle's wrenches or odometry, the node looks for
#: them this often [s] (those inputs do not wake the executor, see ``_take_inputs``);
#: once it has waited INPUT_BACKOFF [s], at twice the time it has waited.
INPUT_POLL = 0.0001
INPUT_BACKOFF = 0.0005
#: At a joint state stamped ``t``, the node hands the pairing the other inputs' messages
#: stamped up to ``t`` plus this [s] and keeps the first later one for the next joint
#: state: a node running a backlog takes its queued messages cycle by cycle, within the
#: pairing's history of each input (64 messages). A message stamped more than
#: INPUT_JUMP later still is handed over at once (a time jump back, a bag's loop; or an
#: input whose clock leads the joint states' by that much: paired as it comes).
INPUT_AHEAD = 0.005
INPUT_JUMP = 0.1
#: The diagnostics timer takes the other inputs only when joint states have not come for
#: this long [s] (a backlog's inputs are taken cycle by cycle).
INPUT_IDLE = 0.05

#: How often the node looks which output topics have a subscriber [s]: 25 publishers
#: at ~1 us each. A topic without one is neither encoded nor published (a volatile
#: topic's message would reach no one): a new subscriber's first message comes at most
#: this much after its matching.
SUBSCRIBER_CHECK_PERIOD = 0.02


#: The problem category of an exception of the node's own (a bug: ``internal_error``).
INTERNAL_ERROR = 'internal error'

#: The shortest queue of a taken input that rides out a backlog the pairing can hold.
TAKEN_DEPTH = 64
INPUT_AHEAD_NS = round(INPUT_AHEAD * 1e9)
INPUT_JUMP_NS = round(INPUT_JUMP * 1e9)


@dataclass
class _Input:
    """A wrench or odometry input: how its messages are used, and its subscription."""

    decode: Callable[[bytes], Any]  # raw message -> sample (raises CdrError)
    add: Callable[[Any, int], None]  # (sample, arrival [ns]) into the pairing
    category: str  # what an undecodable message counts as
    subscription: Any = None
    held: Any = None  # taken, decoded, stamped after the last limit (`_take_inputs`)


def keeping_up(handed: tuple[int, int] | None, newest: tuple[int, int]) -> bool:
    """Whether a node keeps up, from the newest row and the last one it handed over.

    Each row is ``(stamp, arrival)``: its joint state's stamp and when its callback ran
    (monotonic) [ns]. A node that keeps up runs the joint states' callbacks about as fast
    as their stamps advance; one that is behind runs queued callbacks back to back, so
    they come faster than that: in less than three quarters of the stamps' time (a node
    catching up at 1.33 times real time or faster). A stamp that went back (a bag loop)
    or stood still counts as keeping up.
    """
    if handed is None:
        return True
    return 4 * (newest[1] - handed[1]) >= 3 * (newest[0] - handed[0])


def _plain(value: Any) -> Any:
    """Parameter values as plain Python (rclpy gives array.array for numeric arrays)."""
    if isinstance(value, array.array):
        return list(value)
    return value


def _guarded(callback: Callable[..., Any]) -> Callable[..., Any]:
    """A callback of the executor that says a bug's exception itself (``internal_error``).

    rclpy's events executor would log it (FATAL, every time) and drop the rest of the
    events it was running, leaving queued messages behind for good.
    """
    @functools.wraps(callback)
    def guarded(self: StabilityMonitorNode, *args: Any) -> Any:
        try:
            return callback(self, *args)
        except Exception as err:  # a bug must not stop the monitor: said, it goes on
            self.internal_error(err)
            return None

    return guarded


class StabilityMonitorNode(Node):
    """The monitor as a ROS 2 node (node name ``stability_monitor``).

    Raises:
        StabilityMonitorError: bad parameters or URDF (the message names the key).
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        overrides = {name: _plain(p.value) for name, p in self._parameter_overrides.items()
                     if not is_ros_parameter(name)}
        self.params: Params = params_from_flat(overrides)
        for name, value in as_flat(self.params).items():
            entry = parameter_of(name)
            runtime = entry is not None and entry.runtime
            descriptor = ParameterDescriptor(
                description=description(name) + ('' if runtime else
                                                  ' (defines the model: restart to change)'),
                read_only=not runtime)
            self.declare_parameter(name, value, descriptor, ignore_override=True)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.markers_period_ns = markers_period_ns(self.params.markers_rate)
        self.clock = time.monotonic  # of the diagnostics (replaceable in tests)
        self.monitor: StabilityMonitor | None = None
        self.session: InputSession | None = None
        self._decoder = InputDecoder()
        self._wrench_inputs: dict[str, _Input] = {}  # by contact
        self._odometry_input: _Input | None = None
        self._taken: list[_Input] = []  # those whose messages the node takes itself
        self._encoder = StampedEncoder(self.params.world_frame)
        self._arrived = 0  # joint_states messages received
        self._rows = 0  # measured rows handed over by the session
        self._published = 0  # of those, published (publish_every)
        self._handed: tuple[int, int] | None = None  # last row handed over: stamp, arrival
        self.activity = False
        self._errors: dict[str, int] = {}
        self._bugs: dict[tuple[str, str, int], int] = {}  # by type and place
        self.inputs_status = HeldStatus(WARN, 'waiting for the robot description')
        self.balance_status = HeldStatus(OK, 'unknown: no sample yet', merge=False)
        self.events: EventDetector | None = None
        self.event_counts = dict.fromkeys(KINDS, 0)  # events that ended, by kind
        self.last_event = ''
        self._event_rows: EventBuffer | None = None  # rows not yet seen by the detector
        self._event_rows_since = 0.0  # self.clock() when the first of those came
        self._ongoing: list[Event] = []  # events under way after the detector's last run
        self._last_diagnostics = -math.inf
        self._last_markers = 0
        self._last_log: dict[str, float] = {}
        params = self.params

        types = {POINT: PointStamped, VECTOR: Vector3Stamped, WRENCH: WrenchStamped}
        self._outputs = [(stream, self.create_publisher(
            types[stream.msgtype], f'~/{stream.topic}', copy(STREAM_QOS),
            qos_overriding_options=_OVERRIDABLE))
            for stream in streams([c.name for c in params.contacts])]
        self._polygon_pub = self.create_publisher(PolygonStamped, f'~/{POLYGON_TOPIC}',
                                                  copy(STREAM_QOS),
                                                  qos_overriding_options=_OVERRIDABLE)
        self.create_service(Trigger, '~/reset', self._on_reset)
        self._markers_pub = self.create_publisher(MarkerArray, '~/markers', 10)
        # The outputs that have a subscriber, looked up every SUBSCRIBER_CHECK_PERIOD
        # while samples are published.
        self._live: list[Any] = []
        self._live_streams: list[Any] = []  # row_values' order
        self._polygon_live = self._markers_live = False
        self._next_check_ns = 0
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)

        if params.robot_description_file:
            self._start(RobotModel(self._urdf_path(params.robot_description_file)))
        else:
            self.create_subscription(String, 'robot_description', self._on_description,
                                     LATCHED_QOS)
            self.get_logger().info('waiting for the URDF on robot_description')
        self._last_arrival: float | None = None  # time.monotonic() of the last joint state
        self.create_timer(DIAGNOSTICS_PERIOD, self._on_diagnostics_timer)

    # ------------------------------------------------------------------ set-up
    @staticmethod
    def _urdf_path(value: str) -> Path:
        """A relative path is tried against the working folder, then the package config."""
        path = resolve_path(value)
        if path.is_absolute() or path.exists():
            return path
        from ..resources import share_path
        try:
            return resolve_path(value, relative_to=share_path('config'))
        except FileNotFoundError as err:
            raise ConfigError(f'robot_description_file {value!r} not found (relative paths '
                              "are tried against the working folder and the package's "
                              f'config folder): {err}') from err

    def _start(self, robot: RobotModel) -> None:
        """Build the monitor, then subscribe to the inputs.

        Subscribing last means a publisher that waits for subscribers (``play --wait-for``)
        starts when the node can use its data.
        """
        if self.monitor is not None:
            self.get_logger().warning('robot_description received again: ignored (restart '
                                      'the node to change the robot)')
            return
        params = self.params
        started = time.monotonic()
        self.monitor = StabilityMonitor(robot, params)
        if self.monitor.compiled_kernel:
            self.get_logger().info(
                f'compiled the kernels in {time.monotonic() - started:.1f} s (first '
                'start after installing; numba caches it for the next starts)')
        self.events = EventDetector(params.events, self.monitor.contact_names,
                                    self.monitor.support, robot.mass * params.gravity)
        self._event_rows = EventBuffer(EVENT_ROWS)
        self.session = InputSession(self.monitor, self._on_rows, report=self._problem,
                                    capacity=MAX_BATCH, backlog_grace=BACKLOG_GRACE)
        # What start-up made (modules, the model, the kernels) lives as long as the node:
        # out of the collector's sight, so that its full collections stay short.
        gc.collect()
        gc.freeze()
        session = self.session
        if params.base.source == 'odometry':
            self._odometry_input = self._taken_input(
                Odometry, params.base.odometry_topic,
                _Input(self._decoder.odometry, session.add_odometry,
                       'odometry message dropped'))
        for contact in params.contacts:
            self._wrench_inputs[contact.name] = self._taken_input(
                WrenchStamped, contact.wrench_topic, _Input(
                    self._decoder.wrench,
                    lambda wrench, now, name=contact.name: session.add_wrench(name, wrench,
                                                                              now),
                    f'{contact.name} wrench message dropped'))
        # joint_states last: once it is matched, everything a sample needs is.
        self.create_subscription(JointState, params.joint_states_topic, self._on_joints,
                                 copy(SENSOR_QOS), raw=True,
                                 qos_overriding_options=_OVERRIDABLE)
        self.inputs_status.level = WARN  # not held: a start, not a problem
        self.inputs_status.message = f'waiting for {params.joint_states_topic}'
        self.get_logger().info(
            f'monitoring {len(robot.joint_names)} joints, {robot.mass:.1f} kg, contacts '
            f'{", ".join(self.monitor.contact_names)}')

    @_guarded
    def _on_description(self, msg: String) -> None:
        try:
            self._start(RobotModel(msg.data))
        except StabilityMonitorError as err:
            self.inputs_status.set(ERROR, f'robot_description rejected: {err}', self.clock())
            self.get_logger().error(self.inputs_status.message)

    # ------------------------------------------------------------------ inputs
    def _taken_input(self, msg_type: type, topic: str, entry: _Input) -> _Input:
        """Subscribe to an input the node takes itself (:meth:`_take_inputs`); ``entry``.

        The executor is not told of it: each message it tells of wakes the node (some
        25 µs of CPU), and a control cycle's wrenches and odometry come with its joint
        state. The subscription is the node's as any other (its QoS overrides, remaps and
        graph entry); it is destroyed with the node. Its messages are taken at each joint
        state, by :meth:`poll` (which the node's loop, :func:`.spinner.spin_monitor`,
        calls when :meth:`wait_time` has passed while a joint state waits) and by the
        diagnostics timer.
        """
        subscription = entry.subscription = self.create_subscription(
            msg_type, topic, lambda raw: self._on_input(entry, raw), copy(SENSOR_QOS),
            raw=True, qos_overriding_options=_OVERRIDABLE)
        # Out of the executor's sight (rclpy's list of the node's subscriptions); an rclpy
        # that keeps them elsewhere leaves the executor to wake for it, as for any other.
        owned = getattr(self, '_subscriptions', [])
        if subscription in owned and hasattr(subscription.handle, 'take_message'):
            owned.remove(subscription)
            self._taken.append(entry)
            qos = subscription.qos_profile
            if qos.history == HistoryPolicy.KEEP_LAST and qos.depth < TAKEN_DEPTH:
                self.get_logger().warning(
                    f'{subscription.topic_name}: queue depth {qos.depth} (a QoS override): '
                    'the node takes these messages when a joint state comes, so a node '
                    f'that falls behind loses them from a queue shorter than {TAKEN_DEPTH}')
        return entry

    def _take_inputs(self, until_ns: int | None = None) -> None:
        """Hand the pairing the wrench and odometry messages that have come.

        With ``until_ns``, only those stamped up to it (and those a time jump later);
        the first later one of each input is kept for the next call.
        """
        now = time.monotonic_ns()
        added = False
        for entry in self._taken:
            held, entry.held = entry.held, None  # so that an error below cannot add it twice
            handle = entry.subscription.handle
            with handle:
                while True:
                    if held is None:
                        taken = handle.take_message(entry.subscription.msg_type, True)
                        if taken is None:
                            break
                        held = self._decoded(entry.decode, taken[0], entry.category)
                        if held is None:
                            continue
                    if (until_ns is not None
                            and until_ns < held.stamp_ns < until_ns + INPUT_JUMP_NS):
                        break  # a later cycle's: for the joint state it belongs to
                    try:
                        entry.add(held, now)
                        added = True
                    except Exception as err:  # a bug: said; this message dropped
                        self.internal_error(err)
                    held = None
            entry.held = held
        if added:
            self._hand_over()

    def destroy_node(self) -> None:
        """Destroy the node, with the input subscriptions it takes itself."""
        if self._taken:  # back in rclpy's list: destroyed with their event handlers
            self._subscriptions.extend(entry.subscription for entry in self._taken)
            self._taken.clear()
        super().destroy_node()

    def _throttled(self, key: str, text: str, period: float = 2.0) -> None:
        now = time.monotonic()
        if now - self._last_log.get(key, -math.inf) >= period:
            self._last_log[key] = now
            self.get_logger().warning(text)

    def _problem(self, category: str, detail: object, level: int = WARN) -> None:
        """Count and log (throttled per category) a dropped input or skipped sample.

        The status says so (at ``level``, unless it is already worse) until the next
        published sample; the counters (one per category, so varying details cannot grow
        them) go out with /diagnostics.
        """
        self._errors[category] = self._errors.get(category, 0) + 1
        self._throttled(category, f'{category}: {detail} ({self._errors[category]} so far)')
        self.inputs_status.set(level, f'{category}: {detail}', self.clock())

    def internal_error(self, error: Exception) -> str:
        """Say that ``error`` (a bug) happened; the node goes on; the line that says it.

        The line is returned for a caller to be answered with (``~/reset``, a parameter
        change). Logged with its traceback (the first three of each kind and place, then every
        thousandth), counted under ``problem: internal error`` in /diagnostics, and the
        inputs status ERROR until the next published sample. One while a taken input or
        a decoded message is handled drops what it was handling: that message (or a
        joint state that message completed), not the cycle's joint state with it.
        """
        self._errors[INTERNAL_ERROR] = self._errors.get(INTERNAL_ERROR, 0) + 1
        frames = traceback.extract_tb(error.__traceback__)  # where it was raised
        place = (frames[-1].filename, frames[-1].lineno or 0) if frames else ('', 0)
        key = (type(error).__name__, *place)
        seen = self._bugs[key] = self._bugs.get(key, 0) + 1
        if seen <= 3 or seen % 1000 == 0:
            text = ''.join(traceback.format_exception(error))
            self.get_logger().error(f'internal error ({seen} of this kind):\n{text}')
        said = f'{INTERNAL_ERROR}: {type(error).__name__}: {error}'
        self.inputs_status.set(ERROR, said, self.clock())
        return said

    def _decoded(self, decode: Any, raw: bytes, category: str) -> Any:
        """``decode(raw)``, or None (counted under ``category``) when it cannot be read."""
        self.activity = True
        if self.session is None:
            return None
        try:
            return decode(raw)
        except CdrError as err:
            self._problem(category, err)
        except Exception as err:  # a bug in a decoder: said; this message dropped
            self.internal_error(err)
        return None

    @_guarded
    def _on_input(self, entry: _Input, raw: bytes) -> None:
        sample = self._decoded(entry.decode, raw, entry.category)
        if sample is not None:
            entry.add(sample, time.monotonic_ns())
            self._hand_over()

    def _on_odometry(self, raw: bytes) -> None:
        assert self._odometry_input is not None
        self._on_input(self._odometry_input, raw)

    def _on_wrench(self, contact: str, raw: bytes) -> None:
        self._on_input(self._wrench_inputs[contact], raw)

    @_guarded
    def _on_joints(self, raw: bytes) -> None:
        if self.session is not None:
            self._arrived += 1
            self._last_arrival = time.monotonic()
        joints = self._decoded(self._decoder.joints, raw, 'joint_states message dropped')
        if joints is not None:
            # The cycle's wrenches and odometry first, those that have come.
            self._take_inputs(joints.stamp_ns + INPUT_AHEAD_NS)
            self.session.add_joint_state(joints, time.monotonic_ns())
            self._hand_over()

    def _hand_over(self) -> None:
        """Publish the rows an input has just released, unless the node is catching up.

        A node that keeps up publishes them at once: leaving them for the spin loop's idle
        check would cost that check (an empty ``spin_once``: ~40 us of CPU, ~90 us of
        latency) at every sample. One that is behind leaves them for the loop, which
        computes them together once the executor is idle (:func:`.spinner.spin_monitor`).
        Which rows are computed together never changes the results.
        """
        session = self.session
        assert session is not None
        newest = session.newest_row
        if newest is not None and keeping_up(self._handed, newest):
            session.flush()

    @property
    def pending(self) -> int:
        """Samples measured but not yet published."""
        return 0 if self.session is None else self.session.rows

    def wait_time(self) -> float:
        """How long the executor may wait for input before :meth:`poll` is due [s]."""
        session = self.session
        if session is None:
            return 0.2
        if session.rows:
            return 0.0
        deadline = session.deadline_ns()
        if deadline is None:
            return 0.2
        # Look for the waiting joint state's inputs every INPUT_POLL, after INPUT_BACKOFF
        # at twice the time it has waited (a dropped wrench: a few looks, not one a poll).
        now = time.monotonic_ns()
        waited = (now - deadline) * 1e-9 + self.params.sync_timeout
        poll = INPUT_POLL if waited < INPUT_BACKOFF else waited
        return max(0.0, min(poll, (deadline - now) * 1e-9))

    def poll(self) -> None:
        """Take the inputs that have come; measure the joint states past their wait."""
        self._take_inputs()
        if self.session is not None and self.session.waiting:
            self.session.poll(time.monotonic_ns())

    def flush(self) -> None:
        """Compute the criteria of the measured samples together and publish them."""
        if self.session is not None:
            self.session.flush()

    def _on_rows(self, criteria: Criteria, arrivals: list[int]) -> None:
        monitor = self.monitor
        assert monitor is not None
        n = len(arrivals)  # the rows
        self._handed = (int(criteria.stamp_ns[-1]), arrivals[-1])
        first = self._rows
        self._rows += n
        rows = self._event_rows
        assert rows is not None
        if rows.size + n > rows.capacity:
            self._find_events()
        if not rows.size:
            self._event_rows_since = self.clock()
        full = rows.add(criteria)
        every = self.params.publish_every
        keep = list(range(n)) if every == 1 else [i for i in range(n)
                                                   if (first + i) % every == 0]
        if keep:
            self._publish(criteria, keep)
            self._published += len(keep)
            row = keep[-1]
            now = self.clock()
            diagnostics = describe(criteria, row, monitor.contact_names, balance_too=False)
            if diagnostics:
                self.inputs_status.set(max(level for level, _ in diagnostics),
                                       '; '.join(message for _, message in diagnostics), now)
            else:
                self.inputs_status.set(OK, 'running', now)
            state = balance(criteria, row)
            if state is not None:
                level, message = state
                ongoing = self._ongoing
                if ongoing:  # confirmed events under way
                    message += '; under way: ' + ', '.join(
                        f'{e.kind}{f" ({e.contact})" if e.contact else ""} for '
                        f'{e.duration * 1000:.0f} ms' for e in ongoing)
                    level = max(level, ERROR if ongoing[0].kind == 'fall' else WARN)
                self.balance_status.set(level, message, now)
        if full:  # after the outputs: the next sample's inputs are still to come
            self._find_events()

    def _find_events(self) -> None:
        """Hand the rows kept to the event detector."""
        rows = self._event_rows
        if self.events is not None and rows is not None and rows.size:
            self._ended(self.events.add(rows.take()))
            self._ongoing = self.events.ongoing()

    def _ended(self, events: list[Event]) -> None:
        """Count and log events that ended; /diagnostics carries the counts and the last."""
        for event in events:
            self.event_counts[event.kind] += 1
            self.last_event = event.describe()
            log = self.get_logger()
            (log.warning if event.kind == 'fall' else log.info)(f'event: {self.last_event}')

    # ------------------------------------------------------------------ outputs
    def _check_subscribers(self) -> None:
        """Find the outputs that have a subscriber (matched reader) now.

        The others are volatile (their durability cannot be overridden): a message
        published there would reach no one, now or later.
        """
        self._live = [(stream, publisher) for stream, publisher in self._outputs
                      if publisher.get_subscription_count()]
        self._live_streams = [stream for stream, _ in self._live]
        self._polygon_live = self._polygon_pub.get_subscription_count() > 0
        self._markers_live = self._markers_pub.get_subscription_count() > 0

    def _publish(self, criteria: Criteria, rows: list[int]) -> None:
        now = time.monotonic_ns()
        if now >= self._next_check_ns:
            self._next_check_ns = now + round(SUBSCRIBER_CHECK_PERIOD * 1e9)
            self._check_subscribers()
        live, live_streams = self._live, self._live_streams
        markers_period = self.markers_period_ns if self._markers_live else 0
        if not (live or self._polygon_live or markers_period):
            return  # no one listens
        stamps = criteria.stamp_ns.tolist()
        encoder = self._encoder
        if live:
            for row in rows:
                head = encoder.head(stamps[row])
                for values, (_, publisher) in zip(row_values(criteria, row, live_streams),
                                                  live, strict=True):
                    if values is not None:
                        publisher.publish(head + encoder.body(values))
        if not (self._polygon_live or markers_period):
            return
        for row in rows:
            stamp = stamps[row]
            points = polygon_points(criteria, row)
            if points is not None and self._polygon_live:
                self._polygon_pub.publish(encoder.polygon(stamp, points))
            if markers_period and stamp - self._last_markers >= markers_period:
                self._last_markers = stamp
                self._markers_pub.publish(markers(criteria, row, points,
                                                  self.params.world_frame))

    # ------------------------------------------------------------------ services
    def _on_reset(self, request: Trigger.Request, response: Trigger.Response
                  ) -> Trigger.Response:
        """``~/reset``: forget filters, contact states and input histories."""
        try:
            return self._reset(response)
        except Exception as err:  # a bug: said, and the caller told
            response.success = False
            response.message = self.internal_error(err)
            return response

    def _reset(self, response: Trigger.Response) -> Trigger.Response:
        if self.session is None:
            response.success = False
            response.message = 'no robot model yet (waiting for robot_description)'
            return response
        self.session.flush()
        self.session.reset()
        self._find_events()
        if self.events is not None:
            self._ended(self.events.finish())
            self._ongoing = []
        response.success = True
        response.message = 'filters, contact states and input histories cleared'
        self.get_logger().info(f'~/reset: {response.message}')
        return response

    def _on_set_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        try:
            return self._set_parameters(parameters)
        except Exception as err:  # a bug: said, and the caller told
            return SetParametersResult(successful=False, reason=self.internal_error(err))

    def _set_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        """Runtime changes, validated by the rules of the start (the reason on refusal)."""
        flat = as_flat(self.params)
        for parameter in parameters:
            if is_ros_parameter(parameter.name):
                continue
            entry = parameter_of(parameter.name)
            if parameter.name not in flat or entry is None:
                return SetParametersResult(successful=False,
                                           reason=f'unknown parameter {parameter.name!r}')
            if not entry.runtime:
                return SetParametersResult(
                    successful=False, reason=f'parameter {parameter.name!r} defines the '
                    'model: restart the node to change it')
            flat[parameter.name] = _plain(parameter.value)
        try:
            params = params_from_flat(flat)
        except ConfigError as err:
            return SetParametersResult(successful=False, reason=str(err))
        self.params = params
        self.markers_period_ns = markers_period_ns(params.markers_rate)
        if self.session is not None:
            self.session.flush()
            self.session.set_params(params)
        if self.events is not None:
            self._find_events()  # the rows so far under the thresholds they came with
            self.events.set_params(params.events)
        return SetParametersResult(successful=True)

    # ------------------------------------------------------------------ diagnostics
    @_guarded
    def _on_diagnostics_timer(self) -> None:
        """Publish when a level changed (paced) or once a second.

        Also say so when joint states stopped coming (the last status would be stale).
        """
        if self._last_arrival is None or time.monotonic() - self._last_arrival > INPUT_IDLE:
            self._take_inputs()  # joint states stopped: the others may still come
        now = self.clock()
        if now - self._event_rows_since >= EVENT_WAIT:
            self._find_events()
        if self._last_arrival is not None:
            silent = time.monotonic() - self._last_arrival
            if silent > INPUT_SILENCE:
                self.inputs_status.set(WARN, f'no joint_states for {silent:.1f} s: nothing '
                                       'to monitor (outputs stopped)', now)
        statuses = (self.inputs_status, self.balance_status)
        if any(s.due(now) for s in statuses) or now - self._last_diagnostics >= 1.0:
            self._publish_diagnostics(now)

    def counters(self) -> dict[str, int]:
        """The inputs status's counters: messages, samples, sync timeouts, problems.

        The ten most frequent kinds of problem, an internal error (a bug) always among
        them.
        """
        session = self.session
        problems = sorted(self._errors.items(),
                          key=lambda kv: (kv[0] != INTERNAL_ERROR, -kv[1]))[:10]
        return {'joint_states_received': self._arrived,
                'samples_measured': 0 if session is None else session.measured,
                'samples_published': self._published,
                'sync_timeouts': 0 if session is None else session.timed_out,
                **{f'problem: {k}': v for k, v in problems}}

    def _publish_diagnostics(self, now: float) -> None:
        counters = self.counters()
        events = {**{f'events: {k}': v for k, v in self.event_counts.items()},
                  'last event': self.last_event or 'none'}
        message = diagnostics_array(self.get_name(), self.inputs_status,
                                    self.balance_status, counters, events)
        message.header.stamp = self.get_clock().now().to_msg()
        self._diagnostics_pub.publish(message)
        for status in (self.inputs_status, self.balance_status):
            status.published(now)
        self._last_diagnostics = now


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``stability_monitor_node`` (and ``stability-monitor run``)."""
    rclpy.init(args=args)
    node = None
    try:
        node = StabilityMonitorNode()
        spin_monitor(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except StabilityMonitorError as err:
        print(f'{NODE_NAME}: error: {err}', file=sys.stderr)
        return 1
    finally:
        if node is not None:
            # What /diagnostics last said may be a second old (or, with sim time, as old
            # as the clock's last message): the final counts, for a log or a test.
            node.get_logger().info(f'stopped; counters: {json.dumps(node.counters())}')
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


__all__ = ['StabilityMonitorNode', 'main']


if __name__ == '__main__':
    sys.exit(main())
