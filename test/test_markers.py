"""``~/markers``: one sphere per ground point of the registry, the polygon as a closed line;
and ``/tf``: every URDF link placed from its parent."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from stability_monitor.core import RobotModel, StabilityMonitor
from stability_monitor.io.decode import typestore
from stability_monitor.io.scene import MARKER_ARRAY, TF_MESSAGE, RobotTf, markers
from stability_monitor.quantities import POINTS

SPHERE, LINE_STRIP, ADD, DELETE = 2, 4, 0, 2


def test_markers_show_every_defined_point_and_the_polygon(monitor: StabilityMonitor) -> None:
    batch = monitor.new_batch(1)
    batch.failed(5)
    criteria = monitor.finish(batch)
    criteria.zmp[0] = [0.1, -0.2]  # only the ZMP is defined
    criteria.ground_z[0] = 0.05
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    polygon = np.column_stack([square, np.full(4, 0.05)])
    out = typestore().deserialize_cdr(markers(criteria, 0, polygon, 'map'), MARKER_ARRAY)
    spheres, outline = out.markers[:-1], out.markers[-1]
    assert len(spheres) == len(POINTS)
    for marker, point in zip(spheres, POINTS, strict=True):
        assert marker.header.frame_id == 'map'
        assert marker.type == SPHERE
        if point.name == 'zmp':
            assert marker.action == ADD
            assert (marker.pose.position.x, marker.pose.position.y,
                    marker.pose.position.z) == pytest.approx((0.1, -0.2, 0.05))
            assert marker.color.r == pytest.approx(int(point.colour[1:3], 16) / 255)
        else:
            assert marker.action == DELETE
    assert outline.type == LINE_STRIP
    assert len(outline.points) == 5
    assert (outline.points[0].x, outline.points[0].y) == (outline.points[-1].x,
                                                          outline.points[-1].y)
    empty = typestore().deserialize_cdr(markers(criteria, 0, None, 'map'), MARKER_ARRAY)
    assert empty.markers[-1].action == DELETE


def test_tf_places_every_link_where_pinocchio_does(robot: RobotModel) -> None:
    """Composing the /tf transforms from the world gives each link's placement."""
    rng = np.random.default_rng(4)
    q = pin.randomConfiguration(robot.model, -np.ones(robot.model.nq),
                                np.ones(robot.model.nq))
    q[3:7] = pin.Quaternion(pin.exp3(rng.normal(size=3))).coeffs()
    tf = typestore().deserialize_cdr(RobotTf(robot, 'world').message(123, q), TF_MESSAGE)
    parent_of = {t.child_frame_id: (t.header.frame_id, t.transform) for t in tf.transforms}
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    links = [f for f in robot.model.frames if f.type == pin.FrameType.BODY]
    assert {f.name for f in links} == set(parent_of)

    def placement(name: str) -> pin.SE3:
        if name == 'world':
            return pin.SE3.Identity()
        parent, t = parent_of[name]
        r = t.rotation
        local = pin.SE3(pin.Quaternion(r.w, r.x, r.y, r.z).matrix(),
                        np.array([t.translation.x, t.translation.y, t.translation.z]))
        return placement(parent) * local
    for frame in links:
        expected = data.oMf[robot.model.getFrameId(frame.name)]
        assert placement(frame.name).isApprox(expected, 1e-9), frame.name
    assert all(t.header.stamp.nanosec == 123 for t in tf.transforms)
