"""The output topics, and what each carries, for the node and for ``analyze``'s bag.

One table maps :class:`~stability_monitor.core.criteria.Criteria` (a batch of instants) to
per-topic arrays, so the live node (batches of one) and the offline bag publish the same
values. Names are relative to the node's private namespace (``~/com`` is ``com`` here).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .core.criteria import MARGIN_POINTS, Criteria

POINT = 'geometry_msgs/msg/PointStamped'
VECTOR = 'geometry_msgs/msg/Vector3Stamped'
POLYGON = 'geometry_msgs/msg/PolygonStamped'

#: Margin point (CSV/core name) -> topic name of the point.
MARGIN_TOPICS = {'cop': 'cop', 'zmp': 'zmp', 'fri': 'fri', 'zram': 'zram', 'gcom': 'gcom',
                 'cp': 'capture_point'}


@dataclass(frozen=True)
class OutputTopic:
    """One output topic carrying a triple (PointStamped or Vector3Stamped).

    Attributes:
        name: Topic name relative to the node namespace.
        msgtype: ROS message type.
        values: ``values(criteria, ground_height)`` -> (n, 3); a row with NaN is undefined
            at that instant and is not published.
    """

    name: str
    msgtype: str
    values: Callable[[Criteria, float], np.ndarray]


def _ground(name: str) -> Callable[[Criteria, float], np.ndarray]:
    def values(criteria: Criteria, ground_height: float) -> np.ndarray:
        xy = getattr(criteria, name)
        return np.column_stack([xy, np.full(len(xy), ground_height)])
    return values


def _vector(name: str) -> Callable[[Criteria, float], np.ndarray]:
    def values(criteria: Criteria, ground_height: float) -> np.ndarray:
        del ground_height
        return np.asarray(getattr(criteria, name), dtype=float)
    return values


def _margin(point: str) -> Callable[[Criteria, float], np.ndarray]:
    k = MARGIN_POINTS.index(point)

    def values(criteria: Criteria, ground_height: float) -> np.ndarray:
        del ground_height
        return np.column_stack([criteria.margin_vectors[:, k], criteria.margins[:, k]])
    return values


TRIPLE_TOPICS: tuple[OutputTopic, ...] = (
    OutputTopic('com', POINT, _vector('com')),
    OutputTopic('gcom', POINT, _ground('gcom')),
    OutputTopic('cop', POINT, _ground('cop')),
    OutputTopic('zmp', POINT, _ground('zmp')),
    OutputTopic('fri', POINT, _ground('fri')),
    OutputTopic('zram', POINT, _ground('zram')),
    OutputTopic('capture_point', POINT, _ground('capture_point')),
    OutputTopic('angular_momentum', VECTOR, _vector('hg')),
    OutputTopic('angular_momentum_rate', VECTOR, _vector('hgdot')),
    OutputTopic('angular_momentum_rate/measured', VECTOR, _vector('hgdot_measured')),
    *(OutputTopic(f'{topic}/margin', VECTOR, _margin(point))
      for point, topic in MARGIN_TOPICS.items()),
    OutputTopic('recovery/step', VECTOR, _vector('step')),
    OutputTopic('recovery/com_shift', VECTOR, _vector('com_shift')),
    OutputTopic('recovery/com_acceleration', VECTOR, _vector('com_acceleration_change')),
)
POLYGON_TOPIC = 'support_polygon'


def polygon_points(criteria: Criteria, i: int, ground_height: float) -> np.ndarray | None:
    """Support polygon of row ``i`` as (H, 3) points on the ground, or None when empty."""
    count = int(criteria.polygon_count[i])
    if count == 0:
        return None
    return np.column_stack([criteria.polygon[i, :count], np.full(count, ground_height)])
