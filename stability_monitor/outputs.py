"""The output topics, and what each carries, for the node and for ``analyze``'s bag.

One table maps a :class:`~stability_monitor.core.StabilityResult` to topic values, so the
live node and the offline bag publish the same thing. Names are relative to the node's
private namespace (``~/com`` is ``com`` here).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .core.monitor import StabilityResult

POINT = 'geometry_msgs/msg/PointStamped'
VECTOR = 'geometry_msgs/msg/Vector3Stamped'
POLYGON = 'geometry_msgs/msg/PolygonStamped'

#: Margin point (CSV/core name) -> topic name of the point.
MARGIN_TOPICS = {'cop': 'cop', 'zmp': 'zmp', 'fri': 'fri', 'zram': 'zram', 'gcom': 'gcom',
                 'cp': 'capture_point'}


@dataclass(frozen=True)
class OutputTopic:
    """One output topic.

    Attributes:
        name: Topic name relative to the node namespace.
        msgtype: ROS message type.
        value: Extracts the topic's value, or None when it is undefined at this instant
            (then nothing is published). Triples for points and vectors, (N, 3) for polygons.
    """

    name: str
    msgtype: str
    value: Callable[[StabilityResult, float], np.ndarray | None]


def _defined(values: np.ndarray) -> np.ndarray | None:
    return values if np.isfinite(values).all() else None


def _ground(name: str) -> Callable[[StabilityResult, float], np.ndarray | None]:
    def value(result: StabilityResult, ground_height: float) -> np.ndarray | None:
        xy = getattr(result, name)
        return _defined(np.array([xy[0], xy[1], ground_height]))
    return value


def _vector(name: str) -> Callable[[StabilityResult, float], np.ndarray | None]:
    def value(result: StabilityResult, ground_height: float) -> np.ndarray | None:
        del ground_height
        return _defined(np.asarray(getattr(result, name), dtype=float))
    return value


def _margin(point: str) -> Callable[[StabilityResult, float], np.ndarray | None]:
    def value(result: StabilityResult, ground_height: float) -> np.ndarray | None:
        del ground_height
        vector = result.margin_vectors[point]
        return _defined(np.array([vector[0], vector[1], result.margins[point]]))
    return value


def _polygon(result: StabilityResult, ground_height: float) -> np.ndarray | None:
    polygon = result.support_polygon
    if len(polygon) == 0:
        return None
    return np.column_stack([polygon, np.full(len(polygon), ground_height)])


OUTPUT_TOPICS: tuple[OutputTopic, ...] = (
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
    OutputTopic('support_polygon', POLYGON, _polygon),
    *(OutputTopic(f'{topic}/margin', VECTOR, _margin(point))
      for point, topic in MARGIN_TOPICS.items()),
    OutputTopic('recovery/step', VECTOR, _vector('step')),
    OutputTopic('recovery/com_shift', VECTOR, _vector('com_shift')),
    OutputTopic('recovery/com_acceleration', VECTOR, _vector('com_acceleration_change')),
)
