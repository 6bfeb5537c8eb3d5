"""``stability_monitor_node``: the live monitor, a thin rclpy shell around the core.

Inputs arrive as serialized messages (``raw=True``) and are decoded by the same decoder
as ``analyze``; each goes with its arrival time into the same
:class:`~stability_monitor.core.InputSession` as ``analyze`` uses, which pairs them by
stamp and measures the samples. Outputs are encoded straight to CDR and published as
bytes.
"""

from __future__ import annotations

import array
import math
import sys
import time
import traceback
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import (
    PointStamped,
    PolygonStamped,
    Vector3Stamped,
    WrenchStamped,
)
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from visualization_msgs.msg import MarkerArray

from ..core import (
    InputSession,
    RobotModel,
    StabilityMonitor,
    StabilityMonitorError,
)
from ..core.criteria import Criteria
from ..core.diagnostics import describe
from ..core.flags import ERROR, OK, WARN
from ..core.params import NODE_NAME, Params, as_flat, description, params_from_flat, resolve_path
from ..io.cdr import CdrError, StampedEncoder
from ..io.decode import InputDecoder
from ..outputs import (
    POINT,
    POLYGON_TOPIC,
    VECTOR,
    WRENCH,
    polygon_points,
    stream_values,
    streams,
)
from .markers import markers
from .qos import LATCHED_QOS, SENSOR_QOS, STREAM_QOS

#: rclpy's own parameters, not ours.
_ROS_PARAMETERS = ('use_sim_time', 'start_type_description_service')

#: Most joint-state samples whose criteria are computed together when the node is behind.
MAX_BATCH = 32

#: A waiting joint state is released when the executor is idle past its deadline; when
#: callbacks run back to back (the node is behind: their messages came long ago), only
#: after this much more [s].
BACKLOG_GRACE = 0.05

#: Wall-clock seconds without a joint_states message after which /diagnostics says so.
INPUT_SILENCE = 1.0


def _plain(value: Any) -> Any:
    """Parameter values as plain Python (rclpy gives array.array for numeric arrays)."""
    if isinstance(value, array.array):
        return list(value)
    return value


class StabilityMonitorNode(Node):
    """The monitor as a ROS 2 node (node name ``stability_monitor``).

    Raises:
        StabilityMonitorError: bad parameters or URDF (the message names the key).
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        overrides = {name: _plain(p.value) for name, p in self._parameter_overrides.items()
                     if name not in _ROS_PARAMETERS and not name.startswith('qos_overrides.')}
        self.params: Params = params_from_flat(overrides)
        for name, value in as_flat(self.params).items():
            descriptor = ParameterDescriptor(description=description(name), read_only=True)
            self.declare_parameter(name, value, descriptor, ignore_override=True)
        markers_rate = self.params.markers_rate
        self.markers_period_ns = round(1e9 / markers_rate) if markers_rate > 0 else 0
        self.monitor: StabilityMonitor | None = None
        self.session: InputSession | None = None
        self._decoder = InputDecoder()
        self._encoder = StampedEncoder(self.params.world_frame)
        self._arrived = 0  # joint_states messages received
        self._rows = 0  # measured rows handed over by the session
        self._published = 0  # of those, published (publish_every)
        self.activity = False
        self._errors: dict[str, int] = {}
        self._status: tuple[int, str] = (WARN, 'waiting for the robot description')
        self._last_markers = 0
        self._last_log: dict[str, float] = {}
        params = self.params

        types = {POINT: PointStamped, VECTOR: Vector3Stamped, WRENCH: WrenchStamped}
        self._outputs = [(stream, self.create_publisher(types[stream.msgtype],
                                                        f'~/{stream.topic}', STREAM_QOS))
                         for stream in streams([c.name for c in params.contacts])]
        self._polygon_pub = self.create_publisher(PolygonStamped, f'~/{POLYGON_TOPIC}',
                                                  STREAM_QOS)
        self._markers_pub = self.create_publisher(MarkerArray, '~/markers', 10)
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)

        if params.robot_description_file:
            self._start(RobotModel(self._urdf_path(params.robot_description_file)))
        else:
            self.create_subscription(String, 'robot_description', self._on_description,
                                     LATCHED_QOS)
            self.get_logger().info('waiting for the URDF on robot_description')
        self._last_arrival: float | None = None  # time.monotonic() of the last joint state
        self.create_timer(1.0, self._on_diagnostics_timer)

    # ------------------------------------------------------------------ set-up
    @staticmethod
    def _urdf_path(value: str) -> Path:
        """A relative path is tried against the working folder, then the package config."""
        path = resolve_path(value)
        if path.is_absolute() or path.exists():
            return path
        from ..resources import share_path
        return resolve_path(value, relative_to=share_path('config'))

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
                f'compiled the criteria kernel in {time.monotonic() - started:.1f} s (first '
                'start after installing; numba caches it for the next starts)')
        self.session = InputSession(self.monitor, self._on_rows, report=self._problem,
                                    capacity=MAX_BATCH, backlog_grace=BACKLOG_GRACE)
        if params.base.source == 'odometry':
            self.create_subscription(Odometry, params.base.odometry_topic, self._on_odometry,
                                     SENSOR_QOS, raw=True)
        for contact in params.contacts:
            self.create_subscription(
                WrenchStamped, contact.wrench_topic,
                lambda raw, name=contact.name: self._on_wrench(name, raw), SENSOR_QOS,
                raw=True)
        # joint_states last: once it is matched, everything a sample needs is.
        self.create_subscription(JointState, params.joint_states_topic, self._on_joints,
                                 SENSOR_QOS, raw=True)
        self._status = (WARN, f'waiting for {params.joint_states_topic}')
        self.get_logger().info(
            f'monitoring {len(robot.joint_names)} joints, {robot.mass:.1f} kg, contacts '
            f'{", ".join(self.monitor.contact_names)}')

    def _on_description(self, msg: String) -> None:
        try:
            self._start(RobotModel(msg.data))
        except StabilityMonitorError as err:
            self._status = (ERROR, f'robot_description rejected: {err}')
            self.get_logger().error(self._status[1])

    # ------------------------------------------------------------------ inputs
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
        if self._status[0] <= level:
            self._set_status((level, f'{category}: {detail}'))

    def _decoded(self, decode: Any, raw: bytes, category: str) -> Any:
        """``decode(raw)``, or None (counted under ``category``) when it cannot be read."""
        self.activity = True
        if self.session is None:
            return None
        try:
            return decode(raw)
        except CdrError as err:
            self._problem(category, err)
            return None

    def _on_odometry(self, raw: bytes) -> None:
        odometry = self._decoded(self._decoder.odometry, raw, 'odometry message dropped')
        if odometry is not None:
            self.session.add_odometry(odometry, time.monotonic_ns())

    def _on_wrench(self, contact: str, raw: bytes) -> None:
        wrench = self._decoded(self._decoder.wrench, raw, f'{contact} wrench message dropped')
        if wrench is not None:
            self.session.add_wrench(contact, wrench, time.monotonic_ns())

    def _on_joints(self, raw: bytes) -> None:
        if self.session is not None:
            self._arrived += 1
            self._last_arrival = time.monotonic()
        joints = self._decoded(self._decoder.joints, raw, 'joint_states message dropped')
        if joints is not None:
            self.session.add_joint_state(joints, time.monotonic_ns())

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
        return max(0.0, (deadline - time.monotonic_ns()) * 1e-9)

    def poll(self) -> None:
        """Measure the joint states that have waited ``sync_timeout`` for their inputs."""
        if self.session is not None and self.session.waiting:
            self.session.poll(time.monotonic_ns())

    def flush(self) -> None:
        """Compute the criteria of the measured samples together and publish them."""
        if self.session is not None:
            self.session.flush()

    def _on_rows(self, criteria: Criteria, arrivals: list[int]) -> None:
        monitor = self.monitor
        assert monitor is not None
        first = self._rows
        self._rows += len(criteria)
        keep = [i for i in range(len(criteria)) if (first + i) % self.params.publish_every == 0]
        if keep:
            self._publish(criteria, keep)
            self._published += len(keep)
            diagnostics = describe(criteria, keep[-1], monitor.contact_names)
            level = max((lvl for lvl, _ in diagnostics), default=OK)
            self._set_status((level, '; '.join(m for _, m in diagnostics) or 'running'))

    # ------------------------------------------------------------------ outputs
    def _publish(self, criteria: Criteria, rows: list[int]) -> None:
        stamps = criteria.stamp_ns[rows]
        for stream, publisher in self._outputs:
            values = stream_values(criteria, stream)[rows]
            defined = np.isfinite(values).all(axis=1)
            if not defined.any():
                continue
            for data in self._encoder.many(stamps[defined], values[defined]):
                publisher.publish(data)
        for row, stamp in zip(rows, stamps.tolist(), strict=True):
            points = polygon_points(criteria, row)
            if points is not None:
                self._polygon_pub.publish(self._encoder.polygon(stamp, points))
            if self.markers_period_ns and stamp - self._last_markers >= self.markers_period_ns:
                self._last_markers = stamp
                self._markers_pub.publish(markers(criteria, row, points,
                                                  self.params.world_frame))

    def _set_status(self, status: tuple[int, str]) -> None:
        changed = status[0] != self._status[0]
        self._status = status
        if changed:
            self._publish_diagnostics()

    def _on_diagnostics_timer(self) -> None:
        """1 Hz: say so when joint states stopped coming (the last status would be stale)."""
        if self._last_arrival is not None:
            silent = time.monotonic() - self._last_arrival
            if silent > INPUT_SILENCE:
                self._status = (WARN, f'no joint_states for {silent:.1f} s: nothing to '
                                'monitor (outputs stopped)')
        self._publish_diagnostics()

    def _publish_diagnostics(self) -> None:
        level, message = self._status
        status = DiagnosticStatus(
            level=bytes([level]), name=f'{self.get_name()}: stability',
            message=message[:500], hardware_id=self.get_name())
        status.values = [
            KeyValue(key='joint_states_received', value=str(self._arrived)),
            KeyValue(key='samples_measured',
                     value=str(0 if self.session is None else self.session.measured)),
            KeyValue(key='samples_published', value=str(self._published)),
            KeyValue(key='sync_timeouts',
                     value=str(0 if self.session is None else self.session.timed_out)),
            *(KeyValue(key=f'problem: {k}', value=str(v))
              for k, v in sorted(self._errors.items(), key=lambda kv: -kv[1])[:10]),
        ]
        array_msg = DiagnosticArray(status=[status])
        array_msg.header.stamp = self.get_clock().now().to_msg()
        self._diagnostics_pub.publish(array_msg)


def spin(node: StabilityMonitorNode) -> None:
    """Spin with the events executor until the context shuts down, batching when behind.

    A ``spin_once`` loop (``EventsExecutor.spin()`` is broken in rclpy 7.1.6). Each joint
    state is measured once the inputs of its cycle have come, or when the executor is
    idle past its ``sync_timeout``; the criteria of the measured samples are computed and
    published as soon as no input is waiting, so a node that keeps up publishes every
    sample alone, and one that falls behind catches up by computing several together
    (up to :data:`MAX_BATCH`; the results do not depend on the grouping).
    """
    from rclpy.experimental import EventsExecutor

    executor = EventsExecutor(context=node.context)
    executor.add_node(node)
    failures = 0
    try:
        while node.context.ok():
            node.activity = False
            try:
                executor.spin_once(timeout_sec=node.wait_time())
                if not node.activity:  # idle: what still waits has waited its time
                    node.poll()
                if node.pending and not node.activity:
                    node.flush()
            except (KeyboardInterrupt, ExternalShutdownException):
                raise
            except Exception:  # a bug must not stop the monitor: report it and go on
                failures += 1
                if failures <= 3 or failures % 1000 == 0:
                    node.get_logger().error(f'internal error #{failures}:\n'
                                            f'{traceback.format_exc()}')
    finally:
        executor.shutdown()


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``stability_monitor_node`` (and ``stability-monitor run``)."""
    rclpy.init(args=args)
    node = None
    try:
        node = StabilityMonitorNode()
        spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except StabilityMonitorError as err:
        print(f'{NODE_NAME}: error: {err}', file=sys.stderr)
        return 1
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


__all__ = ['StabilityMonitorNode', 'main', 'spin']


if __name__ == '__main__':
    sys.exit(main())
