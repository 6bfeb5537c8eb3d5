"""``~/markers``: the ground points and the support polygon for RViz and Foxglove."""

from __future__ import annotations

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from ..core.criteria import Criteria
from ..quantities import POINTS


def _rgba(colour: str) -> ColorRGBA:
    """``#rrggbb`` as an opaque ColorRGBA."""
    r, g, b = (int(colour[k:k + 2], 16) / 255.0 for k in (1, 3, 5))
    return ColorRGBA(r=r, g=g, b=b, a=1.0)


def markers(criteria: Criteria, row: int, polygon: np.ndarray | None,
            world_frame: str) -> MarkerArray:
    """Row ``row`` as RViz / Foxglove markers: a sphere per ground point, the polygon."""
    array = MarkerArray()
    stamp = _stamp(int(criteria.stamp_ns[row]))
    for k, point in enumerate(POINTS):
        marker = Marker()
        marker.header.frame_id = world_frame
        marker.header.stamp = stamp
        marker.ns = 'stability_points'
        marker.id = k
        marker.type = Marker.SPHERE
        xy = getattr(criteria, point.source)[row]
        if not np.isfinite(xy).all():
            marker.action = Marker.DELETE
        else:
            marker.pose.position.x, marker.pose.position.y = float(xy[0]), float(xy[1])
            marker.pose.position.z = float(criteria.ground_z[row])
            marker.pose.orientation.w = 1.0
            marker.scale.x = marker.scale.y = marker.scale.z = 0.03
            marker.color = _rgba(point.colour)
        array.markers.append(marker)
    outline = Marker()
    outline.header.frame_id = world_frame
    outline.header.stamp = stamp
    outline.ns = 'support_polygon'
    outline.type = Marker.LINE_STRIP
    outline.scale.x = 0.005
    outline.pose.orientation.w = 1.0
    outline.color = ColorRGBA(r=0.2, g=0.2, b=0.2, a=1.0)
    if polygon is None:
        outline.action = Marker.DELETE
    else:
        outline.points = [Point(x=float(p[0]), y=float(p[1]), z=float(p[2]))
                          for p in [*polygon, polygon[0]]]
    array.markers.append(outline)
    return array

def _stamp(stamp_ns: int) -> Time:
    return Time(sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000)
