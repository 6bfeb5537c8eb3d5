"""Read monitor inputs from rosbag2 bags (MCAP or SQLite3) and write output bags (MCAP).

Reading goes through ``rosbags``' ``AnyReader``; the hot messages are decoded by
:mod:`.cdr`, everything else by ``rosbags``' generic deserialiser.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from ..core.errors import StabilityMonitorError
from ..core.params import Params
from ..core.samples import JointStateSample, OdometrySample, WrenchSample
from .cdr import CdrError, JointStateDecoder, decode_odometry, decode_wrench_stamped

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
JOINT_STATE = 'sensor_msgs/msg/JointState'
WRENCH_STAMPED = 'geometry_msgs/msg/WrenchStamped'
ODOMETRY = 'nav_msgs/msg/Odometry'
STRING = 'std_msgs/msg/String'


class BagError(StabilityMonitorError):
    """A bag cannot be read, or lacks a topic the parameters name."""


def absolute(topic: str) -> str:
    """Topic name resolved in the root namespace (``joint_states`` -> ``/joint_states``)."""
    return topic if topic.startswith('/') else f'/{topic}'


@dataclass(frozen=True)
class InputEvent:
    """One decoded input message, in log order.

    Attributes:
        kind: ``joints``, ``odometry`` or ``wrench``.
        log_time_ns: Time the message was recorded [ns].
        sample: The decoded sample, or None when the message cannot be decoded.
        contact: For wrenches, the contact name.
        error: Why the message cannot be decoded (``sample`` is None then).
    """

    kind: str
    log_time_ns: int
    sample: JointStateSample | OdometrySample | WrenchSample | None
    contact: str = ''
    error: str = ''


class InputBag:
    """The monitor's inputs in a bag, as a context manager.

    Args:
        path: rosbag2 directory (or a single ``.mcap`` / ``.db3`` file inside one).
        params: Parameters naming the topics.

    Raises:
        BagError: the bag is missing or unreadable, or a required topic is absent.
    """

    def __init__(self, path: Path, params: Params) -> None:
        self.path = path
        self.params = params
        self._reader: AnyReader | None = None

    def __enter__(self) -> InputBag:
        if not self.path.exists():
            raise BagError(f'bag not found: {self.path}')
        bag_dir = self.path.parent if self.path.is_file() else self.path
        try:
            self._reader = AnyReader([bag_dir], default_typestore=TYPESTORE)
            self._reader.open()
        except Exception as err:  # rosbags raises several unrelated types
            raise BagError(f'cannot read bag {self.path}: {err}') from err
        self._check_topics()
        return self

    def __exit__(self, *exc: object) -> None:
        if self._reader is not None:
            self._reader.close()

    @property
    def reader(self) -> AnyReader:
        """The open reader."""
        if self._reader is None:
            raise RuntimeError('InputBag used outside its with-block')
        return self._reader

    def topics(self) -> dict[str, str]:
        """Topic name -> message type of every connection in the bag."""
        return {c.topic: c.msgtype for c in self.reader.connections}

    def _check_topics(self) -> None:
        topics = self.topics()
        required = [(self.params.joint_states_topic, JOINT_STATE)]
        if self.params.base.source == 'odometry':
            required.append((self.params.base.odometry_topic, ODOMETRY))
        required += [(c.wrench_topic, WRENCH_STAMPED) for c in self.params.contacts]
        for topic, msgtype in required:
            name = absolute(topic)
            if name not in topics:
                shown = ', '.join(sorted(topics)) or 'none'
                raise BagError(f'topic {name} ({msgtype}) is not in bag {self.path} '
                               f'(topics: {shown})')
            if topics[name] != msgtype:
                raise BagError(f'topic {name} has type {topics[name]}, expected {msgtype}')

    def count(self, topic: str) -> int:
        """Number of messages on ``topic``."""
        name = absolute(topic)
        return sum(c.msgcount for c in self.reader.connections if c.topic == name)

    def robot_description(self) -> str | None:
        """The last ``/robot_description`` string in the bag, if it holds one."""
        connections = [c for c in self.reader.connections
                       if c.topic == '/robot_description' and c.msgtype == STRING]
        text = None
        for connection, _, raw in self.reader.messages(connections=connections):
            text = str(self.reader.deserialize(raw, connection.msgtype).data)
        return text

    def events(self) -> Iterator[InputEvent]:
        """Every input message, decoded, in log order.

        A message that cannot be decoded at all comes as an event without a sample (and the
        reason in ``error``): one corrupt message must not cost the rest of the bag.

        Raises:
            BagError: the bag file is truncated or otherwise unreadable.
        """
        params = self.params
        joint_topic = absolute(params.joint_states_topic)
        odom_topic = absolute(params.base.odometry_topic)
        contact_of = {absolute(c.wrench_topic): c.name for c in params.contacts}
        wanted = {joint_topic, odom_topic, *contact_of}
        connections = [c for c in self.reader.connections if c.topic in wanted]
        decode_joints = JointStateDecoder()
        reader = self.reader
        try:
            for connection, log_time, raw in reader.messages(connections=connections):
                topic = connection.topic
                try:
                    if topic == joint_topic:
                        yield InputEvent('joints', log_time, decode_joints(raw))
                    elif topic == odom_topic:
                        yield InputEvent('odometry', log_time, decode_odometry(raw)[0])
                    else:
                        yield InputEvent('wrench', log_time, decode_wrench_stamped(raw),
                                         contact_of[topic])
                except CdrError:
                    yield self._generic(connection.msgtype, topic, log_time, raw, contact_of,
                                        joint_topic, odom_topic)
        except BagError:
            raise
        except Exception as err:  # truncated files surface as various rosbags/mcap errors
            raise BagError(f'cannot read bag {self.path}: {err}') from err

    def _generic(self, msgtype: str, topic: str, log_time: int, raw: bytes,
                 contact_of: dict[str, str], joint_topic: str, odom_topic: str) -> InputEvent:
        try:
            msg: Any = self.reader.deserialize(raw, msgtype)
        except Exception as err:  # rosbags raises several unrelated types
            kind = ('joints' if topic == joint_topic else
                    'odometry' if topic == odom_topic else 'wrench')
            return InputEvent(kind, log_time, None, contact_of.get(topic, ''),
                              error=f'cannot decode a {msgtype} message on {topic}: {err}')
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        if msgtype == JOINT_STATE:
            velocity = np.asarray(msg.velocity, dtype=float)
            return InputEvent('joints', log_time, JointStateSample(
                stamp, tuple(msg.name), np.asarray(msg.position, dtype=float),
                velocity if len(velocity) else None))
        if msgtype == ODOMETRY:
            p, o = msg.pose.pose.position, msg.pose.pose.orientation
            t = msg.twist.twist
            return InputEvent('odometry', log_time, OdometrySample(
                stamp, np.array([p.x, p.y, p.z]), np.array([o.x, o.y, o.z, o.w]),
                np.array([t.linear.x, t.linear.y, t.linear.z]),
                np.array([t.angular.x, t.angular.y, t.angular.z])))
        w = msg.wrench
        return InputEvent('wrench', log_time, WrenchSample(
            stamp, msg.header.frame_id, np.array([w.force.x, w.force.y, w.force.z]),
            np.array([w.torque.x, w.torque.y, w.torque.z])), contact_of[topic])


class McapWriter:
    """Write a rosbag2-profile MCAP file (one file, as Foxglove and ``ros2 bag`` open it).

    Uses the ``mcap`` library directly (about three times faster per message than a
    ``rosbags`` bag writer): ``ros2msg`` schemas generated by ``rosbags``, ``cdr`` messages,
    zstd-compressed chunks.

    Args:
        path: Output ``.mcap`` file.
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self._stream: Any = None
        self._writer: Any = None
        self._channels: dict[str, int] = {}
        self._schemas: dict[str, int] = {}

    def __enter__(self) -> McapWriter:
        from mcap.writer import Writer as _Writer

        self._stream = self.path.open('wb')
        self._writer = _Writer(self._stream)
        self._writer.start(profile='ros2', library='stability_monitor')
        return self

    def channel(self, topic: str, msgtype: str) -> int:
        """The channel id of ``topic`` (registered on first use)."""
        channel = self._channels.get(topic)
        if channel is None:
            schema = self._schemas.get(msgtype)
            if schema is None:
                text, _ = TYPESTORE.generate_msgdef(msgtype, ros_version=2)
                schema = self._writer.register_schema(msgtype, 'ros2msg', text.encode())
                self._schemas[msgtype] = schema
            channel = self._writer.register_channel(topic, 'cdr', schema)
            self._channels[topic] = channel
        return channel

    def write(self, topic: str, msgtype: str, log_time_ns: int, data: bytes) -> None:
        """Write one serialized message."""
        self._writer.add_message(self.channel(topic, msgtype), log_time_ns, data, log_time_ns)

    def write_many(self, topic: str, msgtype: str, log_times_ns: list[int],
                   data: list[bytes]) -> None:
        """Write serialized messages of one topic."""
        channel = self.channel(topic, msgtype)
        add = self._writer.add_message
        for log_time, message in zip(log_times_ns, data, strict=True):
            add(channel, log_time, message, log_time)

    def __exit__(self, *exc: object) -> None:
        if self._writer is not None:
            self._writer.finish()
        if self._stream is not None:
            self._stream.close()
