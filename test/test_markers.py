"""``~/markers``: one sphere per ground point of the registry, the polygon as a closed line."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip('visualization_msgs')

from visualization_msgs.msg import Marker

from stability_monitor.core import StabilityMonitor
from stability_monitor.quantities import POINTS
from stability_monitor.ros.markers import markers


def test_markers_show_every_defined_point_and_the_polygon(monitor: StabilityMonitor) -> None:
    batch = monitor.new_batch(1)
    batch.failed(5)
    criteria = monitor.finish(batch)
    criteria.zmp[0] = [0.1, -0.2]  # only the ZMP is defined
    criteria.ground_z[0] = 0.05
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    polygon = np.column_stack([square, np.full(4, 0.05)])
    out = markers(criteria, 0, polygon, 'map').markers
    spheres, outline = out[:-1], out[-1]
    assert len(spheres) == len(POINTS)
    for marker, point in zip(spheres, POINTS, strict=True):
        assert marker.header.frame_id == 'map'
        if point.name == 'zmp':
            assert marker.action == Marker.ADD
            assert (marker.pose.position.x, marker.pose.position.y,
                    marker.pose.position.z) == pytest.approx((0.1, -0.2, 0.05))
            assert marker.color.r == pytest.approx(int(point.colour[1:3], 16) / 255)
        else:
            assert marker.action == Marker.DELETE
    assert outline.type == Marker.LINE_STRIP
    assert len(outline.points) == 5
    assert (outline.points[0].x, outline.points[0].y) == (outline.points[-1].x,
                                                          outline.points[-1].y)
    assert markers(criteria, 0, None, 'map').markers[-1].action == Marker.DELETE
