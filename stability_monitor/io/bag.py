"""Read monitor inputs from rosbag2 bags (MCAP or SQLite3); :mod:`.writer` writes bags.

Reading goes through ``rosbags``' ``AnyReader``; the hot messages are decoded by
:mod:`.cdr`, everything else by ``rosbags``' generic deserialiser.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from ..core.errors import StabilityMonitorError
from ..core.params import Params
from ..core.samples import JointStateSample, OdometrySample, WrenchSample
from ..core.session import InputSession
from .cdr import CdrError
from .decode import InputDecoder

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

    def feed(self, session: InputSession) -> bool:
        """Give the message to ``session`` at its log time, as the node would on arrival.

        An undecodable ``joint_states`` message still counts (a failed row at its log time);
        an undecodable wrench or odometry does not: False, and ``error`` says why.
        """
        sample, now = self.sample, self.log_time_ns
        if isinstance(sample, JointStateSample):
            session.add_joint_state(sample, now)
        elif isinstance(sample, WrenchSample):
            session.add_wrench(self.contact, sample, now)
        elif isinstance(sample, OdometrySample):
            session.add_odometry(sample, now)
        elif self.kind == 'joints':
            session.add_undecodable_joint_state(self.error, now)
        else:
            return False
        return True


@dataclass(frozen=True)
class _Connection:
    topic: str
    msgtype: str
    count: int


class _Rosbags:
    """A readable rosbag2 bag, through ``rosbags``' ``AnyReader`` (log order)."""

    def __init__(self, bag_dir: Path) -> None:
        self.reader = AnyReader([bag_dir], default_typestore=TYPESTORE)
        self.reader.open()
        self.damage = ''  # rosbags reads only intact bags
        self.connections = [_Connection(c.topic, c.msgtype, c.msgcount)
                            for c in self.reader.connections]

    def messages(self, topics: set[str]) -> Iterator[tuple[str, str, int, bytes]]:
        chosen = [c for c in self.reader.connections if c.topic in topics]
        for connection, log_time, raw in self.reader.messages(connections=chosen):
            yield connection.topic, connection.msgtype, log_time, raw

    def close(self) -> None:
        self.reader.close()


class _SalvagedMcap:
    """The intact part of MCAP files whose end is missing.

    A recorder that was killed or lost power writes no summary (and maybe no
    ``metadata.yaml``), and ``rosbags`` refuses such files. The records are read in file
    order, as written (for ``ros2 bag record``: arrival order), up to the first damaged
    one; a chunk cut short is lost as a whole. One pass at opening finds the connections
    and counts the messages, :meth:`messages` makes a second.
    """

    def __init__(self, files: list[Path]) -> None:
        self.files = files
        self.damage = ''
        counts: dict[tuple[str, str], int] = {}
        for topic, msgtype, _, _ in self.messages():
            counts[topic, msgtype] = counts.get((topic, msgtype), 0) + 1
        self.connections = [_Connection(t, m, n) for (t, m), n in counts.items()]

    @staticmethod
    def readable(files: list[Path]) -> bool:
        """Whether the first file starts as an MCAP file should."""
        from mcap.stream_reader import StreamReader

        try:
            with files[0].open('rb') as stream:
                next(iter(StreamReader(stream).records))
        except Exception:  # not MCAP at all: let the caller report rosbags' error
            return False
        return True

    def messages(self, topics: set[str] | None = None
                 ) -> Iterator[tuple[str, str, int, bytes]]:
        """``(topic, type, log time, data)`` of every message on ``topics`` (all if None)."""
        from mcap.records import Channel, Message, Schema
        from mcap.stream_reader import StreamReader

        for path in self.files:
            schemas: dict[int, str] = {}
            channels: dict[int, tuple[str, str]] = {}
            with path.open('rb') as stream:
                try:
                    for record in StreamReader(stream, validate_crcs=True).records:
                        if isinstance(record, Message):
                            topic, msgtype = channels[record.channel_id]
                            if topics is None or topic in topics:
                                yield topic, msgtype, record.log_time, record.data
                        elif isinstance(record, Schema):
                            schemas[record.id] = record.name
                        elif isinstance(record, Channel):
                            channels[record.id] = (record.topic,
                                                   schemas.get(record.schema_id, ''))
                except Exception as err:  # EndOfFile, a bad CRC, a half-written record
                    reason = f'{type(err).__name__}{": " if str(err) else ""}{err}'
                    self.damage = (f'{path.name} is cut short or damaged at byte '
                                   f'{stream.tell():,} ({reason})')
                    return  # whatever follows a damaged file is out of order anyway

    def close(self) -> None:
        pass


def _mcap_files(bag_dir: Path) -> list[Path]:
    """The bag's MCAP files in recording order (``metadata.yaml`` order, else by split index)."""
    metadata = bag_dir / 'metadata.yaml'
    if metadata.exists():
        try:
            import yaml

            info = yaml.safe_load(metadata.read_text())['rosbag2_bagfile_information']
            files = [bag_dir / name for name in info['relative_file_paths']]
            if all(f.suffix == '.mcap' and f.exists() for f in files):
                return files
        except Exception:  # a damaged metadata file: fall back to the folder listing
            pass

    def split_index(path: Path) -> tuple[int, str]:
        tail = path.stem.rsplit('_', 1)[-1]
        return (int(tail) if tail.isdigit() else -1, path.name)

    return sorted(bag_dir.glob('*.mcap'), key=split_index)


BagSource = _Rosbags | _SalvagedMcap


def open_bag(path: Path) -> BagSource:
    """Open a rosbag2 bag: a directory, or one ``.mcap`` / ``.db3`` file inside one.

    An intact bag is read by ``rosbags``; one whose MCAP files were cut short (a killed
    recorder) is read up to the damage (``damage`` says where, once it has been read).

    Raises:
        BagError: the bag is missing or unreadable.
    """
    if not path.exists():
        raise BagError(f'bag not found: {path}')
    bag_dir = path.parent if path.is_file() else path
    try:
        return _Rosbags(bag_dir)
    except Exception as err:  # rosbags raises several unrelated types
        files = [path] if path.suffix == '.mcap' else _mcap_files(bag_dir)
        if not files or not _SalvagedMcap.readable(files):
            raise BagError(f'cannot read bag {path}: {err}') from err
        source = _SalvagedMcap(files)
        if not source.connections:
            raise BagError(f'cannot read bag {path}: {err}; {source.damage}, with nothing '
                           'readable before it') from err
        return source


class InputBag:
    """The monitor's inputs in a bag, as a context manager.

    A bag whose MCAP files lack their end (the recorder was killed) is read up to the
    damage; :attr:`damage` then says where it stopped.

    Args:
        path: rosbag2 directory (or a single ``.mcap`` / ``.db3`` file inside one).
        params: Parameters naming the topics.

    Raises:
        BagError: the bag is missing or unreadable, or a required topic is absent.
    """

    def __init__(self, path: Path, params: Params) -> None:
        self.path = path
        self.params = params
        self._source: BagSource | None = None

    def __enter__(self) -> InputBag:
        self._source = open_bag(self.path)
        self._check_topics()
        return self

    def __exit__(self, *exc: object) -> None:
        if self._source is not None:
            self._source.close()

    @property
    def source(self) -> BagSource:
        """The open bag."""
        if self._source is None:
            raise RuntimeError('InputBag used outside its with-block')
        return self._source

    @property
    def damage(self) -> str:
        """Where a damaged bag stopped being readable ('' for an intact bag).

        Known once :meth:`events` has run to its end.
        """
        return self.source.damage

    def topics(self) -> dict[str, str]:
        """Topic name -> message type of every connection in the bag."""
        return {c.topic: c.msgtype for c in self.source.connections}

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
                damaged = f' (readable part only: {self.damage})' if self.damage else ''
                raise BagError(f'topic {name} ({msgtype}) is not in bag {self.path}'
                               f'{damaged} (topics: {shown})')
            if topics[name] != msgtype:
                raise BagError(f'topic {name} has type {topics[name]}, expected {msgtype}')

    def count(self, topic: str) -> int:
        """Number of messages on ``topic``."""
        name = absolute(topic)
        return sum(c.count for c in self.source.connections if c.topic == name)

    def robot_description(self) -> str | None:
        """The last ``/robot_description`` string in the bag, if it holds one."""
        text = None
        for _, msgtype, _, raw in self.source.messages({'/robot_description'}):
            if msgtype == STRING:
                text = str(TYPESTORE.deserialize_cdr(raw, msgtype).data)
        return text

    def events(self) -> Iterator[InputEvent]:
        """Every input message, decoded, in log order.

        A message that cannot be decoded at all comes as an event without a sample (and the
        reason in ``error``): one corrupt message must not cost the rest of the bag.

        Raises:
            BagError: the bag file is unreadable.
        """
        params = self.params
        joint_topic = absolute(params.joint_states_topic)
        odom_topic = absolute(params.base.odometry_topic)
        contact_of = {absolute(c.wrench_topic): c.name for c in params.contacts}
        decoder = InputDecoder()
        decode = {'joints': decoder.joints, 'odometry': decoder.odometry,
                  'wrench': decoder.wrench}
        try:
            for topic, _, log_time, raw in self.source.messages(
                    {joint_topic, odom_topic, *contact_of}):
                kind = ('joints' if topic == joint_topic else
                        'odometry' if topic == odom_topic else 'wrench')
                contact = contact_of.get(topic, '')
                try:
                    yield InputEvent(kind, log_time, decode[kind](raw), contact)
                except CdrError as err:
                    yield InputEvent(kind, log_time, None, contact, error=f'{err} (on {topic})')
        except Exception as err:  # truncated files surface as various rosbags/mcap errors
            raise BagError(f'cannot read bag {self.path}: {err}') from err


