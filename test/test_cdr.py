"""The hand-written CDR decoders/encoders against rosbags' generic (de)serializer."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stability_monitor.io import messages
from stability_monitor.io.bag import TYPESTORE
from stability_monitor.io.cdr import (
    CdrError,
    JointStateDecoder,
    StampedEncoder,
    decode_odometry,
    decode_wrench_stamped,
)

_T = TYPESTORE.types


def _header(stamp_ns: int, frame_id: str) -> Any:
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    return _T['std_msgs/msg/Header'](stamp=_T['builtin_interfaces/msg/Time'](
        sec=sec, nanosec=nanosec), frame_id=frame_id)

def joint_state_generic(stamp_ns: int, names: tuple[str, ...], position: np.ndarray,
                        velocity: np.ndarray | None = None) -> bytes:
    """Serialized ``sensor_msgs/msg/JointState`` by ``rosbags`` (the tests' reference)."""
    empty = np.zeros(0)
    msg = _T['sensor_msgs/msg/JointState'](
        header=_header(stamp_ns, ''), name=list(names),
        position=np.asarray(position, dtype=np.float64),
        velocity=empty if velocity is None else np.asarray(velocity, dtype=np.float64),
        effort=empty)
    return bytes(TYPESTORE.serialize_cdr(msg, 'sensor_msgs/msg/JointState'))

def wrench_stamped_generic(stamp_ns: int, frame_id: str, force: np.ndarray,
                           torque: np.ndarray) -> bytes:
    """Serialized ``geometry_msgs/msg/WrenchStamped`` by ``rosbags``."""
    msg = _T['geometry_msgs/msg/WrenchStamped'](
        header=_header(stamp_ns, frame_id),
        wrench=_T['geometry_msgs/msg/Wrench'](force=_vector(force), torque=_vector(torque)))
    return bytes(TYPESTORE.serialize_cdr(msg, 'geometry_msgs/msg/WrenchStamped'))

def _vector(values: np.ndarray) -> Any:
    return _T['geometry_msgs/msg/Vector3'](x=float(values[0]), y=float(values[1]),
                                           z=float(values[2]))

def odometry_generic(stamp_ns: int, frame_id: str, child_frame_id: str, position: np.ndarray,
                     orientation_xyzw: np.ndarray, linear_in_child: np.ndarray,
                     angular_in_child: np.ndarray) -> bytes:
    """Serialized ``nav_msgs/msg/Odometry`` by ``rosbags`` (the reference for the tests)."""
    pose = _T['geometry_msgs/msg/Pose'](
        position=_T['geometry_msgs/msg/Point'](x=float(position[0]), y=float(position[1]),
                                               z=float(position[2])),
        orientation=_T['geometry_msgs/msg/Quaternion'](
            x=float(orientation_xyzw[0]), y=float(orientation_xyzw[1]),
            z=float(orientation_xyzw[2]), w=float(orientation_xyzw[3])))
    twist = _T['geometry_msgs/msg/Twist'](linear=_vector(linear_in_child),
                                          angular=_vector(angular_in_child))
    msg = _T['nav_msgs/msg/Odometry'](
        header=_header(stamp_ns, frame_id), child_frame_id=child_frame_id,
        pose=_T['geometry_msgs/msg/PoseWithCovariance'](pose=pose,
                                                        covariance=np.zeros(36)),
        twist=_T['geometry_msgs/msg/TwistWithCovariance'](twist=twist,
                                                          covariance=np.zeros(36)))
    return bytes(TYPESTORE.serialize_cdr(msg, 'nav_msgs/msg/Odometry'))


names = st.lists(st.text(alphabet='abcdefghijklmnopqrstuvwxyz_0123456789', min_size=1,
                         max_size=24), min_size=0, max_size=40, unique=True)
finite = st.floats(-1e6, 1e6, allow_nan=False, width=64)
stamps = st.integers(0, 2**31 - 1).map(lambda s: s * 1_000_000_000 + 123)
frames = st.text(alphabet='abcdefghijklmnopqrstuvwxyz_/', min_size=0, max_size=30)


@settings(max_examples=150, deadline=None)
@given(names, stamps, st.booleans(), st.data())
def test_joint_state_decoder(joint_names: list[str], stamp: int, with_velocity: bool,
                             data: st.DataObject) -> None:
    n = len(joint_names)
    position = np.array(data.draw(st.lists(finite, min_size=n, max_size=n)))
    velocity = np.array(data.draw(st.lists(finite, min_size=n, max_size=n)))
    raw = messages.joint_state(stamp, tuple(joint_names), position,
                               velocity if with_velocity else None)
    decoder = JointStateDecoder()
    for _ in range(2):  # the second decode takes the cached-names path
        sample = decoder(raw)
        reference = TYPESTORE.deserialize_cdr(raw, 'sensor_msgs/msg/JointState')
        assert sample.stamp_ns == reference.header.stamp.sec * 1_000_000_000 + \
            reference.header.stamp.nanosec
        assert sample.names == tuple(reference.name)
        assert np.array_equal(sample.position, reference.position)
        if with_velocity and n:
            assert sample.velocity is not None
            assert np.array_equal(sample.velocity, reference.velocity)
        else:
            assert sample.velocity is None


def test_joint_state_names_change_between_messages() -> None:
    decoder = JointStateDecoder()
    first = decoder(messages.joint_state(0, ('a', 'b'), np.array([1.0, 2.0])))
    second = decoder(messages.joint_state(0, ('a', 'c'), np.array([1.0, 2.0])))
    assert first.names == ('a', 'b')
    assert second.names == ('a', 'c')


@settings(max_examples=150, deadline=None)
@given(stamps, frames, st.lists(finite, min_size=6, max_size=6))
def test_wrench_decoder(stamp: int, frame: str, values: list[float]) -> None:
    raw = messages.wrench_stamped(stamp, frame, np.array(values[:3]), np.array(values[3:]))
    sample = decode_wrench_stamped(raw)
    assert sample.stamp_ns == stamp
    assert sample.frame == frame
    assert np.array_equal(sample.force_in_frame, values[:3])
    assert np.array_equal(sample.torque_in_frame, values[3:])


@settings(max_examples=150, deadline=None)
@given(stamps, frames, frames, st.lists(finite, min_size=13, max_size=13))
def test_odometry_decoder(stamp: int, frame: str, child: str, values: list[float]) -> None:
    raw = messages.odometry(stamp, frame, child, np.array(values[:3]), np.array(values[3:7]),
                            np.array(values[7:10]), np.array(values[10:]))
    sample, frame_id, child_id = decode_odometry(raw)
    assert (frame_id, child_id) == (frame, child)
    assert sample.stamp_ns == stamp
    assert np.array_equal(sample.position_in_world, values[:3])
    assert np.array_equal(sample.orientation_in_world, values[3:7])
    assert np.array_equal(sample.linear_velocity_in_base, values[7:10])
    assert np.array_equal(sample.angular_velocity_in_base, values[10:])


@settings(max_examples=100, deadline=None)
@given(stamps, frames, st.lists(finite, min_size=3, max_size=3),
       st.integers(0, 12))
def test_encoders_round_trip(stamp: int, frame: str, values: list[float], count: int) -> None:
    encoder = StampedEncoder(frame)
    for msgtype, field in (('geometry_msgs/msg/PointStamped', 'point'),
                           ('geometry_msgs/msg/Vector3Stamped', 'vector')):
        msg = TYPESTORE.deserialize_cdr(encoder.triple(stamp, np.array(values)), msgtype)
        assert msg.header.frame_id == frame
        assert msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec == stamp
        out = getattr(msg, field)
        assert [out.x, out.y, out.z] == values
    batch = [r.tobytes() for r in encoder.records(np.array([stamp, stamp + 7]),
                                                  np.array([values, values[::-1]]))]
    assert encoder.head(stamp) + encoder.body(values) == encoder.triple(stamp, np.array(values))
    wrench = [*values, *values[::-1]]
    assert encoder.head(stamp) + encoder.body(wrench) == encoder.records(
        np.array([stamp]), np.array([wrench]))[0].tobytes()
    assert batch == [encoder.triple(stamp, np.array(values)),
                     encoder.triple(stamp + 7, np.array(values[::-1]))]
    points = np.arange(3 * count, dtype=float).reshape(count, 3)
    polygon = TYPESTORE.deserialize_cdr(encoder.polygon(stamp, points),
                                        'geometry_msgs/msg/PolygonStamped')
    assert [[p.x, p.y, p.z] for p in polygon.polygon.points] == points.tolist()


@settings(max_examples=50, deadline=None)
@given(stamps, frames, st.lists(st.integers(1, 9), min_size=1, max_size=12), st.data())
def test_polygons_are_each_rows_polygon(stamp: int, frame: str, counts: list[int],
                                        data: st.DataObject) -> None:
    """The column encoder gives each row's :meth:`polygon` message, byte for byte."""
    encoder = StampedEncoder(frame)
    n = len(counts)
    vertices = np.array(data.draw(st.lists(finite, min_size=n * 18, max_size=n * 18))
                        ).reshape(n, 9, 2)
    heights = np.array(data.draw(st.lists(finite, min_size=n, max_size=n)))
    stamps_ns = stamp + 1000 * np.arange(n)
    out = encoder.polygons(stamps_ns, vertices, np.array(counts), heights)
    assert out == [encoder.polygon(int(s), np.column_stack([v[:c], np.full(c, h)]))
                   for s, v, c, h in zip(stamps_ns, vertices, counts, heights, strict=True)]
    values = vertices[:, :3, 0]
    assert encoder.records(stamps_ns, values).tobytes() == b''.join(
        encoder.triple(int(s), v) for s, v in zip(stamps_ns, values, strict=True))


def test_truncated_and_foreign_buffers_are_refused() -> None:
    raw = messages.joint_state(5, ('a', 'b'), np.array([1.0, 2.0]))
    with pytest.raises(CdrError):
        JointStateDecoder()(raw[:20])
    with pytest.raises(CdrError):
        decode_wrench_stamped(b'\x00\x00\x00\x00' + bytes(60))  # big-endian header
    with pytest.raises(CdrError):
        decode_odometry(messages.wrench_stamped(0, 'x', np.zeros(3), np.zeros(3)))


@settings(max_examples=150, deadline=None)
@given(names, stamps, st.booleans(), frames, st.data())
def test_input_encoders_match_rosbags(joint_names: list[str], stamp: int, with_velocity: bool,
                                      frame: str, data: st.DataObject) -> None:
    n = len(joint_names)
    position = np.array(data.draw(st.lists(finite, min_size=n, max_size=n)))
    velocity = np.array(data.draw(st.lists(finite, min_size=n, max_size=n)))
    six = np.array(data.draw(st.lists(finite, min_size=13, max_size=13)))
    encode = messages.JointStateEncoder()
    for _ in range(2):  # second call: cached names
        assert encode(stamp, tuple(joint_names), position,
                      velocity if with_velocity else None) == joint_state_generic(
            stamp, tuple(joint_names), position, velocity if with_velocity else None)
    assert messages.wrench_stamped(stamp, frame, six[:3], six[3:6]) == \
        wrench_stamped_generic(stamp, frame, six[:3], six[3:6])
    assert messages.odometry(stamp, frame, 'base', six[:3], six[3:7], six[7:10], six[10:]) == \
        odometry_generic(stamp, frame, 'base', six[:3], six[3:7], six[7:10], six[10:])


def _outcome(decode: Any, raw: bytes) -> Any:
    """A decoded sample as comparable fields (arrays as lists), or the error's type."""
    try:
        sample = decode(raw)
    except CdrError:
        return CdrError
    return {name: value.tolist() if isinstance(value, np.ndarray) else value
            for name, value in ((n, getattr(sample, n)) for n in sample.__slots__)}


def _variant(raw: bytes, how: int) -> bytes:
    """The message itself, or one of the same length that must not pass for its layout:
    big-endian encapsulation (same bytes), a sequence count or a string byte changed."""
    changed = bytearray(raw)
    if how == 1:
        changed[1] = 0x00  # CDR_BE
    elif how == 2:
        changed[-9] ^= 0x01  # a value's byte (taken as it is)
    elif how == 3 and len(raw) > 20:
        changed[16] ^= 0x20  # in the frame's string, or its length
    return bytes(changed)


@settings(max_examples=60, deadline=None)
@given(st.lists(names, min_size=1, max_size=3), st.lists(frames, min_size=1, max_size=3),
       st.lists(st.tuples(st.integers(0, 2), st.integers(0, 2), st.booleans(),
                          st.integers(0, 3), stamps, finite), min_size=1, max_size=40))
def test_stream_decoders_equal_a_fresh_decode_of_every_message(
        joint_names: list[list[str]], frame_ids: list[str],
        stream: list[tuple[int, int, bool, int, int, float]]) -> None:
    """The stream's decoders remember each length's layout; whatever the order of the
    layouts (split joint states, frames that change, lengths that collide) and whatever
    a message of a known length holds instead (another encapsulation, other counts or
    names), each message decodes as a decoder that has seen nothing decodes it."""
    from stability_monitor.io.decode import InputDecoder

    stream_decoder = InputDecoder()
    for which, frame_at, with_velocity, how, stamp, value in stream:
        chosen = tuple(joint_names[which % len(joint_names)])
        frame = frame_ids[frame_at % len(frame_ids)]
        values = np.full(len(chosen), value)
        raws = [
            (lambda d: d.joints, joint_state_generic(stamp, chosen, values,
                                                     values * 2 if with_velocity else None)),
            (lambda d: d.wrench, wrench_stamped_generic(stamp, frame, np.full(3, value),
                                                        np.full(3, -value))),
            (lambda d: d.odometry, odometry_generic(stamp, frame, frame[::-1], np.full(3, value),
                                                    np.array([0.0, 0.0, 0.0, 1.0]),
                                                    np.full(3, value), np.full(3, value))),
        ]
        for method, message in raws:
            raw = _variant(message, how)
            assert _outcome(method(stream_decoder), raw) == \
                _outcome(method(InputDecoder()), raw)


def test_the_stream_decoders_take_their_remembered_layouts() -> None:
    """Once seen, a layout is read by the remembered one (the field-by-field path is not
    called), with the message's own stamp and values; so are layouts that alternate at
    one length (two feet's frames, split joint states)."""
    from stability_monitor.io import cdr

    decoders = (cdr.JointStateDecoder(), cdr.WrenchDecoder(), cdr.OdometryDecoder())

    def messages_at(stamp: int, side: int) -> list[bytes]:
        sole, joints = ('left_sole', ('a', 'bb')) if side else ('rightsole', ('cc', 'd'))
        return [joint_state_generic(stamp, joints, np.array([stamp, 1.0]), np.ones(2)),
                wrench_stamped_generic(stamp, sole, np.full(3, stamp), np.zeros(3)),
                odometry_generic(stamp, 'odom', 'base', np.full(3, stamp),
                                 np.array([0, 0, 0, 1.0]), np.zeros(3), np.zeros(3))]
    for side in (0, 1):
        for decoder, raw in zip(decoders, messages_at(7, side), strict=True):
            decoder(raw)
    original = cdr._header
    cdr._header = None  # type: ignore[assignment]
    try:
        decoded = [[decoder(raw) for decoder, raw
                    in zip(decoders, messages_at(9 + side, side), strict=True)]
                   for side in (0, 1, 0, 1)]
    finally:
        cdr._header = original
    for side, (joints, wrench, odometry) in zip((0, 1, 0, 1), decoded, strict=True):
        stamp = 9 + side
        assert (joints.stamp_ns, joints.position.tolist()) == (stamp, [stamp, 1])
        assert joints.names == (('a', 'bb') if side else ('cc', 'd'))
        assert (wrench.stamp_ns, wrench.force_in_frame.tolist()) == (stamp, [stamp] * 3)
        assert wrench.frame == ('left_sole' if side else 'rightsole')
        assert (odometry.stamp_ns, odometry.frame_id, odometry.child_frame_id) == \
            (stamp, 'odom', 'base')
        assert odometry.position_in_world.tolist() == [stamp] * 3
