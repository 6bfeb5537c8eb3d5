"""``~/markers``: one sphere per ground point of the registry, the polygon as a closed line;
and ``/tf``: every URDF link placed from its parent."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from stability_monitor.core import RobotModel, StabilityMonitor
from stability_monitor.io.decode import typestore
from stability_monitor.io.scene import (
    MARKER_ARRAY,
    TF_MESSAGE,
    RobotTf,
    markers,
    quaternions_xyzw,
    serialize_markers,
)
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


def test_tf_messages_equal_the_generic_serialization(robot: RobotModel) -> None:
    """The templated column of /tf messages against rosbags' serializer, per message."""
    rng = np.random.default_rng(7)
    tf = RobotTf(robot, 'world')
    types = typestore().types
    qs = []
    for _ in range(20):
        q = pin.randomConfiguration(robot.model, -np.ones(robot.model.nq),
                                    np.ones(robot.model.nq))
        q[3:7] = pin.Quaternion(pin.exp3(rng.normal(size=3) * 2)).coeffs()
        qs.append(q)
    stamps = 1_700_000_000_000_000_000 + np.arange(20) * 20_000_000 - 3
    out = tf.messages(stamps, np.array(qs))
    data = robot.model.createData()
    names = robot.model.frames
    for raw, stamp, q in zip(out, stamps.tolist(), qs, strict=True):
        pin.framesForwardKinematics(robot.model, data, q)
        placements = data.oMf
        pairs = [(None, tf.root), *tf.links]
        expected = types['tf2_msgs/msg/TFMessage'](transforms=[RobotTf._transform(
            stamp, 'world' if parent is None else str(names[parent].name),
            str(names[child].name),
            placements[child] if parent is None else placements[parent].actInv(
                placements[child])) for parent, child in pairs])
        reference = bytes(typestore().serialize_cdr(expected, TF_MESSAGE))
        assert len(raw) == len(reference)
        got = typestore().deserialize_cdr(raw, TF_MESSAGE)
        for a, b in zip(got.transforms, expected.transforms, strict=True):
            assert (a.header, a.child_frame_id) == (b.header, b.child_frame_id)
            for field in ('translation', 'rotation'):
                u, v = getattr(a.transform, field), getattr(b.transform, field)
                for axis in 'xyzw'[:3 + (field == 'rotation')]:
                    assert getattr(u, axis) == pytest.approx(getattr(v, axis), abs=1e-14)
    assert tf.message(int(stamps[0]), qs[0]) == out[0]
    assert tf.messages(stamps[:0], np.array(qs)[:0]) == []


def test_quaternions_are_eigens() -> None:
    """Every branch (trace positive, each diagonal element largest) as pin.Quaternion."""
    rng = np.random.default_rng(3)
    rotations = [pin.exp3(rng.normal(size=3) * 3) for _ in range(200)]
    rotations += [pin.exp3(np.pi * axis) for axis in np.eye(3)]  # trace -1, each axis
    got = quaternions_xyzw(np.array(rotations))
    expected = np.array([pin.Quaternion(r).coeffs() for r in rotations])
    assert np.abs(got - expected).max() < 1e-15
    assert {int(np.argmax(np.diag(r))) for r in rotations if np.trace(r) <= 0} == {0, 1, 2}


def test_markers_are_the_generic_serialization(monitor: StabilityMonitor) -> None:
    """The templated MarkerArray, byte for byte, for any points defined and polygon size."""
    rng = np.random.default_rng(5)
    batch = monitor.new_batch(1)
    batch.failed(1_700_000_000_123_456_789)
    criteria = monitor.finish(batch)
    for trial in range(30):
        criteria.stamp_ns[0] = 1_700_000_000_000_000_000 + trial * 50_000_123
        criteria.ground_z[0] = rng.normal()
        for point in POINTS:
            getattr(criteria, point.source)[0] = (rng.normal(size=2) if rng.random() < 0.6
                                                  else np.nan)
        count = int(rng.integers(0, 9))
        polygon = (None if count == 0 else
                   np.column_stack([rng.normal(size=(count, 2)), np.full(count, 0.1)]))
        spheres = []
        for point in POINTS:
            xy = getattr(criteria, point.source)[0]
            spheres.append((ADD, (float(xy[0]), float(xy[1]), float(criteria.ground_z[0])))
                           if np.isfinite(xy).all() else (DELETE, (0.0, 0.0, 0.0)))
        vertices = [] if polygon is None else [*polygon.tolist(), polygon[0].tolist()]
        expected = serialize_markers(int(criteria.stamp_ns[0]), 'odom', spheres,
                                     DELETE if polygon is None else ADD, vertices)
        assert markers(criteria, 0, polygon, 'odom') == expected
