"""``analyze``'s output bag: the node's topics, the robot's ``/tf``, markers, the URDF."""

from __future__ import annotations

import numpy as np

from ..core import Params, RobotModel
from ..core.criteria import Criteria
from ..outputs import POLYGON, POLYGON_TOPIC, polygon_points, stream_values, streams
from ..quantities import POINTS
from .cdr import StampedEncoder
from .decode import typestore
from .scene import (
    MARKER_ARRAY,
    STRING,
    TF_MESSAGE,
    RobotTf,
    markers,
    markers_period_ns,
    serialize_markers,
    string,
)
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
        self.markers_period = markers_period_ns(params.markers_rate)
        self._last_tf = -TF_PERIOD_NS
        self._last_markers = -self.markers_period
        self._description = False

    def write(self, criteria: Criteria, log_times: list[int]) -> None:
        """Write every defined output of a batch, topic by topic (each a column at once)."""
        writer, encoder = self.writer, self.encoder
        if not self._description and log_times:
            writer.write('/robot_description', STRING, log_times[0], string(self.robot.urdf))
            self._description = True
        times = np.asarray(log_times, dtype=np.int64)
        for stream in streams(self.contacts):
            values = stream_values(criteria, stream)
            defined = np.isfinite(values).all(axis=1)
            writer.write_many(f'{NODE_NAMESPACE}/{stream.topic}', stream.msgtype,
                              times[defined],
                              encoder.records(criteria.stamp_ns[defined], values[defined]))
        # Written as the node publishes them: a topic appears with its first message.
        shown = criteria.polygon_count > 0
        if shown.any():
            writer.write_many(f'{NODE_NAMESPACE}/{POLYGON_TOPIC}', POLYGON, times[shown],
                              encoder.polygons(criteria.stamp_ns[shown],
                                               criteria.polygon[shown],
                                               criteria.polygon_count[shown],
                                               criteria.ground_z[shown]))
        tf_rows, marker_rows = self._paced_rows(criteria)
        if tf_rows:
            writer.write_many('/tf', TF_MESSAGE, times[tf_rows],
                              self.tf.messages(criteria.stamp_ns[tf_rows],
                                               criteria.q[tf_rows]))
        if marker_rows:
            writer.write_many(f'{NODE_NAMESPACE}/markers', MARKER_ARRAY, times[marker_rows],
                              [markers(criteria, i, polygon_points(criteria, i),
                                       self.params.world_frame) for i in marker_rows])

    def _paced_rows(self, criteria: Criteria) -> tuple[list[int], list[int]]:
        """The rows of ``/tf`` (50 Hz, defined configurations) and of the markers."""
        tf_rows: list[int] = []
        marker_rows: list[int] = []
        known = np.isfinite(criteria.q).all(axis=1).tolist()
        period = self.markers_period
        for i, stamp in enumerate(criteria.stamp_ns.tolist()):
            if stamp - self._last_tf >= TF_PERIOD_NS and known[i]:
                self._last_tf = stamp
                tf_rows.append(i)
            if period and stamp - self._last_markers >= period:
                self._last_markers = stamp
                marker_rows.append(i)
        return tf_rows, marker_rows


def warm_up() -> None:
    """Make now what the output bag's first batch would make (a tenth of a second).

    ``rosbags``' type store and its serializers of the messages built through it (the
    robot's description, the markers' and ``/tf``'s templates), which it keeps. (Not the
    schemas' texts: it makes those anew for each call, a millisecond.) The files process
    does this while it waits for its spec.
    """
    store = typestore()
    string('')
    serialize_markers(0, 'world', [(0, (0.0, 0.0, 0.0))] * len(POINTS), 0, [])
    store.serialize_cdr(store.types[TF_MESSAGE](transforms=[]), TF_MESSAGE)
