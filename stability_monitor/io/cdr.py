"""Fast decoders and encoders for the few CDR messages on the hot path.

A generic deserialiser builds a Python object per field; the monitor needs a handful of
arrays per message, so these read them straight from the buffer with ``struct`` and
``np.frombuffer`` (about ten times faster than ``rosbags``' ``deserialize_cdr``, which the
tests use as the reference). Only little-endian plain CDR (the ROS 2 default) takes the fast
path; anything else raises :class:`CdrError` and the caller falls back to the generic one.

Layout reminders (XCDR1): a 4-byte encapsulation header, then fields aligned to their size
relative to the end of that header; strings are ``uint32`` length (with the NUL) + bytes;
sequences are ``uint32`` count + elements.

A stream repeats its layout: the same frame names (and joint names), so the same bytes
between the stamp and the numbers, at the same offsets. The decoders of a stream
(:class:`WrenchDecoder`, :class:`OdometryDecoder`, :class:`JointStateDecoder`) remember
the layouts they have seen, a few per message length: a message of that length whose
bytes from the stamp to the numbers are a remembered layout's is read by one ``struct``
call at its offsets (the same values as the field-by-field reading, which every other
message takes and which then remembers its layout).
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..core.samples import JointStateSample, OdometrySample, WrenchSample

_HEADER_LE = (b'\x00\x01\x00\x00', b'\x00\x01\x00\x01', b'\x00\x01\x00\x02', b'\x00\x01\x00\x03')
_HEADERS = frozenset(_HEADER_LE)
_U32 = struct.Struct('<I')
_STAMP = struct.Struct('<iI')
_HEAD = struct.Struct('<4siI')  # encapsulation, stamp
_F64x3 = struct.Struct('<3d')
_F64x6 = struct.Struct('<6d')
_F64x7 = struct.Struct('<7d')
_EMPTY = np.zeros(0)
_F8 = np.dtype('<f8')  # positional, a dtype object: a third of the call by keywords


#: Layouts remembered for one message length: decoders are shared by streams (the feet's
#: wrench topics, whose frames' names may give one length; split joint states); beyond,
#: the least recent is forgotten.
LAYOUTS_PER_LENGTH = 4


class _Layouts:
    """The layouts a decoder has seen: per message length, the most recent first.

    Each is a tuple whose first item is the message's bytes from the stamp's end to the
    numbers.
    """

    __slots__ = ('_by_length',)

    def __init__(self) -> None:
        self._by_length: dict[int, list[tuple[Any, ...]]] = {}

    def find(self, buf: bytes | memoryview) -> tuple[Any, ...] | None:
        for layout in self._by_length.get(len(buf), ()):
            middle = layout[0]
            if buf[12:12 + len(middle)] == middle:
                return layout
        return None

    def remember(self, length: int, layout: tuple[Any, ...]) -> None:
        known = [old for old in self._by_length.get(length, ()) if old[0] != layout[0]]
        self._by_length[length] = [layout, *known][:LAYOUTS_PER_LENGTH]


class CdrError(ValueError):
    """The buffer is not a well-formed little-endian CDR message of the expected type."""


def _check(buf: bytes | memoryview) -> None:
    if len(buf) < 12 or bytes(buf[:4]) not in _HEADER_LE:
        raise CdrError('not a little-endian CDR message')


def _align(pos: int, size: int) -> int:
    return pos + (-(pos - 4) % size)


def _string(buf: bytes | memoryview, pos: int) -> tuple[str, int]:
    pos = _align(pos, 4)
    (length,) = _U32.unpack_from(buf, pos)
    pos += 4
    end = pos + length
    if length == 0 or end > len(buf):
        raise CdrError('truncated or malformed string')
    return bytes(buf[pos:end - 1]).decode('utf-8', 'replace'), end


def _header(buf: bytes | memoryview) -> tuple[int, str, int]:
    sec, nanosec = _STAMP.unpack_from(buf, 4)
    frame, pos = _string(buf, 12)
    return sec * 1_000_000_000 + nanosec, frame, pos


def _doubles(buf: bytes | memoryview, pos: int) -> tuple[np.ndarray, int]:
    pos = _align(pos, 4)
    (count,) = _U32.unpack_from(buf, pos)
    pos += 4
    if count == 0:
        return _EMPTY, pos
    pos = _align(pos, 8)
    end = pos + 8 * count
    if end > len(buf):
        raise CdrError('truncated float64 sequence')
    return np.frombuffer(buf, _F8, count, pos), end


def stamp_of(buf: bytes | memoryview) -> int:
    """The header stamp of a message that starts with a std_msgs/Header [ns]."""
    _check(buf)
    sec, nanosec = _STAMP.unpack_from(buf, 4)
    return int(sec) * 1_000_000_000 + int(nanosec)


def decode_triple(buf: bytes | memoryview, count: int = 3) -> np.ndarray:
    """The last ``count`` float64 of a message.

    x, y, z of a ``PointStamped`` or ``Vector3Stamped``; with ``count=6``, force and
    torque of a ``WrenchStamped``.
    """
    _check(buf)
    return np.frombuffer(buf, dtype='<f8', count=count, offset=len(buf) - 8 * count).copy()


class JointStateDecoder:
    """Decode ``sensor_msgs/msg/JointState``; names and layout cached while they repeat."""

    def __init__(self) -> None:
        self._names_bytes = b''
        self._names: tuple[str, ...] = ()
        # (the bytes from the stamp's end to the positions' count, the names, the struct
        # of header and counts, positions' count and offset, velocities' likewise)
        self._layouts = _Layouts()

    def __call__(self, buf: bytes | memoryview) -> JointStateSample:
        """Decode one message.

        Raises:
            CdrError: malformed, truncated, or not little-endian.
        """
        layout = self._layouts.find(buf)
        if layout is not None:
            _, names, fixed, positions, at, velocities, vat = layout
            head, sec, nanosec, n, m = fixed.unpack_from(buf)
            if head in _HEADERS and n == positions and m == velocities:
                return JointStateSample(
                    sec * 1_000_000_000 + nanosec, names,
                    np.frombuffer(buf, _F8, n, at) if n else _EMPTY,
                    np.frombuffer(buf, _F8, m, vat) if m else None)
        _check(buf)
        try:
            stamp, _, pos = _header(buf)
            start = _align(pos, 4)
            cached = self._names_bytes
            if cached and bytes(buf[start:start + len(cached)]) == cached:
                names = self._names
                pos = start + len(cached)
            else:
                (count,) = _U32.unpack_from(buf, start)
                pos = start + 4
                if count > (len(buf) - pos) // 5:  # each name takes at least 5 bytes
                    raise CdrError(f'JointState claims {count} names in {len(buf)} bytes')
                decoded = []
                for _ in range(count):
                    name, pos = _string(buf, pos)
                    decoded.append(name)
                names = tuple(decoded)
                self._names_bytes = bytes(buf[start:pos])
                self._names = names
            position_count = _align(pos, 4)
            position, pos = _doubles(buf, pos)
            velocity_count = _align(pos, 4)
            velocity, pos = _doubles(buf, pos)
        except struct.error as err:
            raise CdrError(f'truncated JointState: {err}') from err
        n, m = len(position), len(velocity)
        self._layouts.remember(len(buf), (
            bytes(buf[12:position_count]), names,
            struct.Struct(f'<4siI{position_count - 12}xI{velocity_count - position_count - 4}xI'),
            n, _align(position_count + 4, 8) if n else 0,
            m, _align(velocity_count + 4, 8) if m else 0))
        return JointStateSample(stamp, names, position, velocity if m else None)


def decode_wrench_stamped(buf: bytes | memoryview) -> WrenchSample:
    """Decode ``geometry_msgs/msg/WrenchStamped``.

    Raises:
        CdrError: malformed, truncated, or not little-endian.
    """
    _check(buf)
    try:
        stamp, frame, pos = _header(buf)
        values = _F64x6.unpack_from(buf, _align(pos, 8))
    except struct.error as err:
        raise CdrError(f'truncated WrenchStamped: {err}') from err
    both = np.array(values)
    return WrenchSample(stamp, frame, both[:3], both[3:])


def decode_odometry(buf: bytes | memoryview) -> tuple[OdometrySample, str, str]:
    """Decode ``nav_msgs/msg/Odometry``.

    Returns:
        ``(sample, frame_id, child_frame_id)``.

    Raises:
        CdrError: malformed, truncated, or not little-endian.
    """
    _check(buf)
    try:
        stamp, frame, pos = _header(buf)
        child, pos = _string(buf, pos)
        pos = _align(pos, 8)
        # pose (7), its covariance (36), then the twist (6)
        values = np.array(_F64x7.unpack_from(buf, pos) + _F64x6.unpack_from(buf, pos + 8 * 43))
    except struct.error as err:
        raise CdrError(f'truncated Odometry: {err}') from err
    sample = OdometrySample(stamp, values[:3], values[3:7], values[7:10], values[10:], frame,
                            child)
    return sample, frame, child


class WrenchDecoder:
    """Decode ``geometry_msgs/msg/WrenchStamped``; the layout cached while it repeats.

    The field-by-field reading is :func:`decode_wrench_stamped`.
    """

    def __init__(self) -> None:
        # (the frame's bytes, the frame, where the wrench's six float64 start)
        self._layouts = _Layouts()

    def __call__(self, buf: bytes | memoryview) -> WrenchSample:
        """Decode one message.

        Raises:
            CdrError: malformed, truncated, or not little-endian.
        """
        layout = self._layouts.find(buf)
        if layout is not None:
            _, frame, values_at = layout
            head, sec, nanosec = _HEAD.unpack_from(buf)
            if head in _HEADERS:
                # Views of the message's bytes (read-only, as the joint states' arrays).
                return WrenchSample(sec * 1_000_000_000 + nanosec, frame,
                                    np.frombuffer(buf, _F8, 3, values_at),
                                    np.frombuffer(buf, _F8, 3, values_at + 24))
        sample = decode_wrench_stamped(buf)
        _, end = _string(buf, 12)
        self._layouts.remember(len(buf), (bytes(buf[12:end]), sample.frame, _align(end, 8)))
        return sample


class OdometryDecoder:
    """Decode ``nav_msgs/msg/Odometry``; the layout cached while it repeats.

    The field-by-field reading is :func:`decode_odometry`.
    """

    def __init__(self) -> None:
        # (frame's and child's bytes, frame, child, struct of header, pose and twist)
        self._layouts = _Layouts()

    def __call__(self, buf: bytes | memoryview) -> OdometrySample:
        """Decode one message.

        Raises:
            CdrError: malformed, truncated, or not little-endian.
        """
        layout = self._layouts.find(buf)
        if layout is not None:
            _, frame, child, fixed = layout
            head, sec, nanosec, *numbers = fixed.unpack_from(buf)
            if head in _HEADERS:
                values = np.array(numbers)
                return OdometrySample(sec * 1_000_000_000 + nanosec, values[:3], values[3:7],
                                      values[7:10], values[10:], frame, child)
        sample, frame, child = decode_odometry(buf)
        _, pos = _string(buf, 12)
        _, pos = _string(buf, pos)
        pose_at = _align(pos, 8)
        self._layouts.remember(len(buf), (bytes(buf[12:pos]), frame, child,
                                          struct.Struct(f'<4siI{pose_at - 12}x7d288x6d')))
        return sample


class StampedEncoder:
    """Encode messages of one ``frame_id`` whose body follows a std_msgs/Header.

    ``PointStamped``, ``Vector3Stamped`` and ``WrenchStamped`` share one layout (header,
    three or six float64); ``PolygonStamped`` is a header and a sequence of float32
    triples.
    """

    def __init__(self, frame_id: str) -> None:
        name = frame_id.encode() + b'\x00'
        self._frame = _U32.pack(len(name)) + name
        after_header = 4 + 8 + len(self._frame)
        self._pad8 = b'\x00' * (-(after_header - 4) % 8)
        self._pad4 = b'\x00' * (-(after_header - 4) % 4)
        self._layouts: dict[tuple[str, int], np.dtype[Any]] = {}

    def _layout(self, kind: str, count: int) -> np.dtype[Any]:
        """The record layout of ``count`` float64 values (``f8``) or float32 points."""
        layout = self._layouts.get((kind, count))
        if layout is None:
            fields: list[tuple[Any, ...]] = [
                ('encapsulation', 'V4'), ('sec', '<i4'), ('nanosec', '<u4'),
                ('frame', f'V{len(self._frame)}')]
            if kind == 'f8':
                fields += [('pad', f'V{len(self._pad8)}'), ('values', '<f8', (count,))]
            else:
                fields += [('pad', f'V{len(self._pad4)}'), ('count', '<u4'),
                           ('points', '<f4', (count, 3))]
            layout = self._layouts[kind, count] = np.dtype(fields)
        return layout

    def head(self, stamp_ns: int) -> bytes:
        """What a :meth:`triple` or ``WrenchStamped`` message of ``stamp_ns`` starts with."""
        return self._header(stamp_ns) + self._pad8

    def body(self, values: Sequence[float]) -> bytes:
        """What follows :meth:`head`: three (or six, a wrench) float64."""
        return (_F64x3 if len(values) == 3 else _F64x6).pack(*values)

    def _header(self, stamp_ns: int) -> bytes:
        sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
        return b'\x00\x01\x00\x00' + _STAMP.pack(sec, nanosec) + self._frame

    def triple(self, stamp_ns: int, values: np.ndarray) -> bytes:
        """A ``PointStamped`` or ``Vector3Stamped`` [m or the vector's unit]."""
        return (self._header(stamp_ns) + self._pad8
                + struct.pack('<3d', float(values[0]), float(values[1]), float(values[2])))

    def records(self, stamps_ns: np.ndarray, values: np.ndarray) -> np.ndarray:
        """Many messages at once, as the rows of an (n, size) uint8 array.

        (n,) stamps, (n, k) values: ``k = 3``, :meth:`triple` messages; ``k = 6``,
        ``WrenchStamped`` (force, torque).
        """
        n = len(stamps_ns)
        layout = self._layout('f8', values.shape[1])
        records = np.zeros(n, dtype=layout)
        records['encapsulation'] = np.void(b'\x00\x01\x00\x00')
        sec, nanosec = np.divmod(np.asarray(stamps_ns, dtype=np.int64), 1_000_000_000)
        records['sec'] = sec
        records['nanosec'] = nanosec
        records['frame'] = np.void(self._frame)
        records['values'] = values
        return records.view(np.uint8).reshape(n, layout.itemsize)

    def polygon(self, stamp_ns: int, points: np.ndarray) -> bytes:
        """A ``PolygonStamped`` from an (N, 3) array [m]."""
        body = np.ascontiguousarray(points, dtype='<f4').tobytes()
        return self._header(stamp_ns) + self._pad4 + _U32.pack(len(points)) + body

    def polygons(self, stamps_ns: np.ndarray, vertices: np.ndarray, counts: np.ndarray,
                 heights: np.ndarray) -> list[bytes]:
        """Many :meth:`polygon` messages: row ``i`` the first ``counts[i]`` of its vertices.

        Args:
            stamps_ns: (n,) stamps [ns].
            vertices: (n, H, 2) x, y of each row's vertices [m].
            counts: (n,) vertices of each row (at least 1).
            heights: (n,) z of each row's vertices [m].
        """
        out: list[bytes] = [b''] * len(stamps_ns)
        sec, nanosec = np.divmod(np.asarray(stamps_ns, dtype=np.int64), 1_000_000_000)
        for count in np.unique(counts).tolist():
            rows = np.flatnonzero(counts == count)
            layout = self._layout('f4', count)
            records = np.zeros(len(rows), dtype=layout)
            records['encapsulation'] = np.void(b'\x00\x01\x00\x00')
            records['sec'] = sec[rows]
            records['nanosec'] = nanosec[rows]
            records['frame'] = np.void(self._frame)
            records['count'] = count
            points = np.empty((len(rows), count, 3))
            points[:, :, :2] = vertices[rows, :count]
            points[:, :, 2] = np.asarray(heights)[rows, None]
            records['points'] = points
            buffer = records.tobytes()
            size = layout.itemsize
            for k, row in enumerate(rows.tolist()):
                out[row] = buffer[k * size:(k + 1) * size]
        return out


class _Buffer:
    """A little-endian CDR buffer: fields aligned relative to the end of the 4-byte header."""

    def __init__(self) -> None:
        self.data = bytearray(b'\x00\x01\x00\x00')

    def align(self, size: int) -> None:
        self.data += b'\x00' * (-(len(self.data) - 4) % size)

    def u32(self, value: int) -> None:
        self.align(4)
        self.data += _U32.pack(value)

    def string(self, text: str) -> None:
        raw = text.encode() + b'\x00'
        self.u32(len(raw))
        self.data += raw

    def header(self, stamp_ns: int, frame_id: str) -> None:
        sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
        self.data += _STAMP.pack(sec, nanosec)
        self.string(frame_id)

    def doubles(self, values: np.ndarray, *, sequence: bool) -> None:
        if sequence:
            self.u32(len(values))
            if not len(values):
                return
        self.align(8)
        self.data += np.ascontiguousarray(values, dtype='<f8').tobytes()


class JointStateEncoder:
    """Encode ``sensor_msgs/msg/JointState`` (empty frame_id, no effort).

    The name list is serialized once per distinct list.
    """

    def __init__(self) -> None:
        self._names: tuple[str, ...] | None = None
        self._prefix = b''

    def __call__(self, stamp_ns: int, names: tuple[str, ...], position: np.ndarray,
                 velocity: np.ndarray | None = None) -> bytes:
        """The serialized message."""
        buffer = _Buffer()
        buffer.header(stamp_ns, '')
        buffer.align(4)
        if names != self._names:
            start = len(buffer.data)
            buffer.u32(len(names))
            for name in names:
                buffer.string(name)
            self._names, self._prefix = names, bytes(buffer.data[start:])
        else:
            buffer.data += self._prefix
        buffer.doubles(position, sequence=True)
        buffer.doubles(np.zeros(0) if velocity is None else velocity, sequence=True)
        buffer.u32(0)  # effort
        return bytes(buffer.data)


def encode_wrench_stamped(stamp_ns: int, frame_id: str, force: np.ndarray,
                          torque: np.ndarray) -> bytes:
    """Serialized ``geometry_msgs/msg/WrenchStamped``."""
    buffer = _Buffer()
    buffer.header(stamp_ns, frame_id)
    buffer.doubles(np.concatenate([force, torque]), sequence=False)
    return bytes(buffer.data)


def encode_odometry(stamp_ns: int, frame_id: str, child_frame_id: str, position: np.ndarray,
                    orientation_xyzw: np.ndarray, linear: np.ndarray,
                    angular: np.ndarray) -> bytes:
    """Serialized ``nav_msgs/msg/Odometry`` with zero covariances."""
    buffer = _Buffer()
    buffer.header(stamp_ns, frame_id)
    buffer.string(child_frame_id)
    buffer.doubles(np.concatenate([position, orientation_xyzw, np.zeros(36), linear, angular,
                                   np.zeros(36)]), sequence=False)
    return bytes(buffer.data)
