"""``analyze``'s output bag: the node's topics, the robot's ``/tf``, markers, the URDF."""

from __future__ import annotations

import numpy as np

from ..core import Params, RobotModel
from ..core.criteria import Criteria
from ..outputs import POLYGON, POLYGON_TOPIC, polygon_points, stream_values, streams
from .cdr import StampedEncoder
from .scene import MARKER_ARRAY, STRING, TF_MESSAGE, RobotTf, markers, string
from .writer import McapWriter

#: The node's default namespace: the output topics' prefix in the bag.
NODE_NAMESPACE = '/stability_monitor'

#: Period of ``/tf`` in the output bag [ns] (50 Hz: smooth in Foxglove, a small bag).
TF_PERIOD_NS = 20_000_000


class OutputBag:
    """What ``analyze`` writes into its output bag, batch by batch.

    The output topics (as the node publishes them), ``/tf`` of the robot from the analysed
    configurations (every URDF link; 50 Hz), ``~/markers`` at ``markers_rate`` and, once,
    ``/robot_description``: Foxglove's 3D panel then shows the robot, its support polygon
    and the points together.
    """

    def __init__(self, writer: McapWriter, robot: RobotModel, params: Params) -> None:
        self.writer = writer
        self.params = params
        self.encoder = StampedEncoder(params.world_frame)
        self.tf = RobotTf(robot, params.world_frame)
        self.robot = robot
        self.contacts = [c.name for c in params.contacts]
        self.markers_period = round(1e9 / params.markers_rate) if params.markers_rate else 0
        self._last_tf = -TF_PERIOD_NS
        self._last_markers = -self.markers_period
        self._description = False

    def write(self, criteria: Criteria, log_times: list[int]) -> None:
        """Write every defined output of a batch, topic by topic."""
        writer, encoder = self.writer, self.encoder
        if not self._description and log_times:
            writer.write('/robot_description', STRING, log_times[0], string(self.robot.urdf))
            self._description = True
        stamps = criteria.stamp_ns.tolist()
        times = np.asarray(log_times, dtype=np.int64)
        for stream in streams(self.contacts):
            values = stream_values(criteria, stream)
            defined = np.isfinite(values).all(axis=1)
            data = encoder.many(criteria.stamp_ns[defined], values[defined])
            writer.write_many(f'{NODE_NAMESPACE}/{stream.topic}', stream.msgtype,
                              times[defined].tolist(), data)
        polygon_topic = f'{NODE_NAMESPACE}/{POLYGON_TOPIC}'
        markers_topic = f'{NODE_NAMESPACE}/markers'
        for i, (stamp, log_time) in enumerate(zip(stamps, log_times, strict=True)):
            points = polygon_points(criteria, i)
            if points is not None:
                writer.write(polygon_topic, POLYGON, log_time, encoder.polygon(stamp, points))
            q = criteria.q[i]
            if stamp - self._last_tf >= TF_PERIOD_NS and np.isfinite(q).all():
                self._last_tf = stamp
                writer.write('/tf', TF_MESSAGE, log_time, self.tf.message(stamp, q))
            if self.markers_period and stamp - self._last_markers >= self.markers_period:
                self._last_markers = stamp
                writer.write(markers_topic, MARKER_ARRAY, log_time,
                             markers(criteria, i, points, self.params.world_frame))
