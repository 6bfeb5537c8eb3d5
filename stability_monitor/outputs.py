"""The output topics, and what each carries, for the node and for ``analyze``'s bag.

:func:`triple_values` maps :class:`~stability_monitor.core.criteria.Criteria` (a batch of
instants) to every triple topic's values at once, so the live node (small batches) and the
offline bag (large batches) publish the same numbers. Names are relative to the node's
private namespace (``~/com`` is ``com`` here).
"""

from __future__ import annotations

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
    """

    name: str
    msgtype: str


#: Triple topics, in the order of the second axis of :func:`triple_values`.
TRIPLE_TOPICS: tuple[OutputTopic, ...] = (
    OutputTopic('com', POINT),
    OutputTopic('gcom', POINT),
    OutputTopic('cop', POINT),
    OutputTopic('zmp', POINT),
    OutputTopic('fri', POINT),
    OutputTopic('zram', POINT),
    OutputTopic('capture_point', POINT),
    OutputTopic('angular_momentum', VECTOR),
    OutputTopic('angular_momentum_rate', VECTOR),
    OutputTopic('angular_momentum_rate/measured', VECTOR),
    *(OutputTopic(f'{topic}/margin', VECTOR) for topic in MARGIN_TOPICS.values()),
    OutputTopic('recovery/step', VECTOR),
    OutputTopic('recovery/com_shift', VECTOR),
    OutputTopic('recovery/com_acceleration', VECTOR),
)
POLYGON_TOPIC = 'support_polygon'


def triple_values(criteria: Criteria, ground_height: float) -> np.ndarray:
    """Every triple topic's values: (n, len(TRIPLE_TOPICS), 3).

    A row holding NaN is undefined at that instant and is not published. Points lie on
    the ground (z = ``ground_height``), except the CoM; margins carry the vector to the
    nearest boundary point in x, y and the signed distance in z.
    """
    n = len(criteria)
    out = np.empty((n, len(TRIPLE_TOPICS), 3))
    out[:, 0] = criteria.com
    for k, points in enumerate((criteria.gcom, criteria.cop, criteria.zmp, criteria.fri,
                                criteria.zram, criteria.capture_point), start=1):
        out[:, k, :2] = points
    out[:, 1:7, 2] = ground_height
    out[:, 7] = criteria.hg
    out[:, 8] = criteria.hgdot
    out[:, 9] = criteria.hgdot_measured
    margins = 10 + np.arange(len(MARGIN_TOPICS))
    order = [MARGIN_POINTS.index(p) for p in MARGIN_TOPICS]
    out[:, margins, :2] = criteria.margin_vectors[:, order]
    out[:, margins, 2] = criteria.margins[:, order]
    out[:, 16] = criteria.step
    out[:, 17] = criteria.com_shift
    out[:, 18] = criteria.com_acceleration_change
    return out


def polygon_points(criteria: Criteria, i: int, ground_height: float) -> np.ndarray | None:
    """Support polygon of row ``i`` as (H, 3) points on the ground, or None when empty."""
    count = int(criteria.polygon_count[i])
    if count == 0:
        return None
    return np.column_stack([criteria.polygon[i, :count], np.full(count, ground_height)])
