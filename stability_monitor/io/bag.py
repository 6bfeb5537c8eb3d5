"""Read monitor inputs from rosbag2 bags (MCAP or SQLite3); :mod:`.writer` writes bags.

An intact MCAP bag is read through its chunk indexes (:class:`_IndexedMcap`, in
``rosbags``' order, its connections from ``metadata.yaml``), any other bag by ``rosbags``'
``AnyReader``, a recording cut short by the salvage reader. The hot messages are
decoded by :mod:`.cdr`, everything else by ``rosbags``' generic deserialiser.
"""

from __future__ import annotations

import heapq
import itertools
import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, BinaryIO

from ..core.errors import StabilityMonitorError
from ..core.params import Params
from ..core.samples import JointStateSample, OdometrySample, WrenchSample
from .cdr import CdrError
from .decode import InputDecoder, typestore
from .mcap_format import (
    CHANNEL,
    CHUNK_INDEX,
    FOOTER,
    FOOTER_RECORD_SIZE,
    MAGIC,
    MESSAGE,
    MESSAGE_PREFIX,
    SCHEMA,
)

if TYPE_CHECKING:  # a reader process needs no monitor (numba, Pinocchio)
    from ..core.session import InputSession

JOINT_STATE = 'sensor_msgs/msg/JointState'
WRENCH_STAMPED = 'geometry_msgs/msg/WrenchStamped'
ODOMETRY = 'nav_msgs/msg/Odometry'
STRING = 'std_msgs/msg/String'


def __getattr__(name: str) -> Any:
    """``TYPESTORE``: ``rosbags``' Jazzy type store, made on first use.

    Importing ``rosbags`` takes 0.15 s that an intact MCAP bag's analysis does not need.
    """
    if name == 'TYPESTORE':
        return typestore()
    raise AttributeError(f'module {__name__!r} has no attribute {name!r}')


class BagError(StabilityMonitorError):
    """A bag cannot be read, or lacks a topic the parameters name."""


def absolute(topic: str) -> str:
    """Topic name resolved in the root namespace (``joint_states`` -> ``/joint_states``)."""
    return topic if topic.startswith('/') else f'/{topic}'


class InputEvent:
    """One decoded input message, in log order.

    Attributes:
        kind: ``joints``, ``odometry`` or ``wrench``.
        log_time_ns: Time the message was recorded [ns].
        sample: The decoded sample, or None when the message cannot be decoded.
        contact: For wrenches, the contact name.
        error: Why the message cannot be decoded (``sample`` is None then).
    """

    __slots__ = ('contact', 'error', 'kind', 'log_time_ns', 'sample')

    def __init__(self, kind: str, log_time_ns: int,
                 sample: JointStateSample | OdometrySample | WrenchSample | None,
                 contact: str = '', error: str = '') -> None:
        # A plain class: a frozen dataclass's __init__ costs a microsecond more, four
        # times a sample.
        self.kind = kind
        self.log_time_ns = log_time_ns
        self.sample = sample
        self.contact = contact
        self.error = error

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
    """A readable rosbag2 bag, through ``rosbags``' ``AnyReader`` (log order).

    An intact MCAP bag (its ``metadata.yaml`` lists MCAP files that are whole and
    chunk-indexed, :func:`_indexed`) is read by :class:`_IndexedMcap` alone: the same
    bytes in the same order, a few times faster, its connections as ``metadata.yaml``
    gives them (as ``rosbags`` reads them), without importing ``rosbags``. Any other bag
    is opened and read by ``rosbags``, which refuses a damaged one.
    """

    def __init__(self, bag_dir: Path) -> None:
        self.damage = ''  # only intact bags come here
        self.reader: Any = None
        self.fast = _IndexedMcap.of(bag_dir)
        if self.fast is not None:
            self.connections = self.fast.connections
            return
        from rosbags.highlevel import AnyReader

        self.reader = AnyReader([bag_dir], default_typestore=typestore())
        self.reader.open()
        self.connections = [_Connection(c.topic, c.msgtype, c.msgcount)
                            for c in self.reader.connections]

    def messages(self, topics: set[str]) -> Iterator[tuple[str, str, int, bytes]]:
        if self.fast is not None:
            yield from self.fast.messages(topics)
            return
        chosen = [c for c in self.reader.connections if c.topic in topics]
        for connection, log_time, raw in self.reader.messages(connections=chosen):
            yield connection.topic, connection.msgtype, log_time, raw

    def close(self) -> None:
        if self.reader is not None:
            self.reader.close()


_U16 = struct.Struct('<H')
_U32 = struct.Struct('<I')
_U64 = struct.Struct('<Q')
_FOOTER_FIELDS = struct.Struct('<QQI')
_CHUNK_INDEX_FIELDS = struct.Struct('<QQQQ')
_MESSAGE_FIELDS = struct.Struct('<HIQQ')  # channel, sequence, log time, publish time
_DATA_AT = MESSAGE_PREFIX.itemsize  # a Message record's data, from its start


class _IndexedMcap:
    """The messages of intact, chunk-indexed MCAP files, in ``rosbags``' order.

    ``rosbags`` yields the files one after the other; in a file, its chunks merged by
    log time (ties: the chunk that starts earlier in the file first) and each chunk's
    messages stably sorted by log time. This reads the same records with a few Python
    operations per message instead of ``rosbags``' objects and ``heapq.merge`` per
    message, and concatenates the chunks when their time ranges do not overlap (a merge
    then gives the same order). Anything else (per-message compression, an unindexed
    file, an unknown chunk compression) is left to ``rosbags``.
    """

    def __init__(self, files: list[Path], connections: list[_Connection],
                 summaries: list[_Summary]) -> None:
        self.files = files
        self.connections = connections  # the bag's, from ``metadata.yaml``
        self._summaries = summaries  # each file's, read once when the bag was opened

    @staticmethod
    def of(bag_dir: Path) -> _IndexedMcap | None:
        """For an MCAP bag: this reader, or None when it does not apply.

        It does not when a file is not intact and chunk-indexed (:func:`_indexed`) or
        the metadata lacks the connections: ``rosbags`` then opens and reads the bag.
        """
        try:
            import lz4.frame  # noqa: F401 - chunk decompression, installed with mcap
            import zstandard  # noqa: F401
        except ImportError:
            return None
        listed = _listed_mcap_files(bag_dir)
        if listed is None:  # no metadata, an unexpected layout: rosbags reads it
            return None
        info, files = listed
        if (info.get('storage_identifier') != 'mcap'
                or info.get('compression_mode') not in (None, '', 'none', 'NONE')):
            return None
        summaries = [_indexed(path) for path in files]
        try:
            connections = [
                _Connection(str(entry['topic_metadata']['name']),
                            str(entry['topic_metadata']['type']),
                            int(entry['message_count']))
                for entry in info['topics_with_message_count']]
        except (KeyError, TypeError, ValueError):
            return None
        indexed = [summary for summary in summaries if summary is not None]
        if len(indexed) < len(files):
            return None
        return _IndexedMcap(files, connections, indexed)

    def messages(self, topics: set[str]) -> Iterator[tuple[str, str, int, bytes]]:
        """The messages on ``topics``."""
        for path, summary in zip(self.files, self._summaries, strict=True):
            with path.open('rb') as stream:
                yield from _file_messages(stream, topics, summary)


def _indexed(path: Path) -> _Summary | None:
    """The summary of an intact, chunk-indexed MCAP file; None for any other.

    Its magic at both ends, a summary section, and chunk indexes in it: a file written
    without chunks keeps its messages outside any, where the indexed reader finds none.
    """
    try:
        with path.open('rb') as stream:
            if stream.read(len(MAGIC)) != MAGIC:
                return None
            stream.seek(0, 2)
            if stream.tell() < 2 * len(MAGIC) + FOOTER_RECORD_SIZE:
                return None
            summary = _summary(stream)
    except (OSError, BagError, struct.error, IndexError, UnicodeDecodeError):
        return None
    return summary if summary[1] else None


def _string_at(buf: bytes, pos: int) -> tuple[str, int]:
    (length,) = _U32.unpack_from(buf, pos)
    return buf[pos + 4:pos + 4 + length].decode(), pos + 4 + length


#: An MCAP file's channels (id -> topic, schema name) and chunk indexes.
_Summary = tuple[dict[int, tuple[str, str]], list[tuple[Any, ...]]]


def _summary(stream: BinaryIO) -> _Summary:
    """Channels (id -> topic, schema name) and chunk indexes of one MCAP file."""
    stream.seek(0, 2)
    size = stream.tell()
    footer_at = size - len(MAGIC) - FOOTER_RECORD_SIZE
    stream.seek(footer_at)
    tail = stream.read(FOOTER_RECORD_SIZE + len(MAGIC))
    if tail[-len(MAGIC):] != MAGIC or tail[0] != FOOTER:
        raise BagError('not an intact MCAP file')
    summary_start, _, _ = _FOOTER_FIELDS.unpack_from(tail, 9)
    if not summary_start:
        raise BagError('MCAP file without a summary')
    stream.seek(summary_start)
    buf = stream.read(footer_at - summary_start)
    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, int]] = {}
    chunks = []
    pos = 0
    while pos < len(buf):
        op = buf[pos]
        (length,) = _U64.unpack_from(buf, pos + 1)
        body = pos + 9
        if op == SCHEMA:  # id, name, ...
            (sid,) = _U16.unpack_from(buf, body)
            schemas[sid], _ = _string_at(buf, body + 2)
        elif op == CHANNEL:  # id, schema id, topic, ...
            cid, sid = struct.unpack_from('<HH', buf, body)
            topic, _ = _string_at(buf, body + 4)
            channels[cid] = (topic, sid)
        elif op == CHUNK_INDEX:
            start, end, offset, _ = _CHUNK_INDEX_FIELDS.unpack_from(buf, body)
            (map_length,) = _U32.unpack_from(buf, body + 32)
            entries = buf[body + 36:body + 36 + map_length]
            ids = {_U16.unpack_from(entries, k)[0] for k in range(0, map_length, 10)}
            compression, after = _string_at(buf, body + 36 + map_length + 8)
            compressed, uncompressed = struct.unpack_from('<QQ', buf, after)
            chunks.append((start, end, offset, ids, compression, compressed, uncompressed))
        pos = body + length
    return ({cid: (topic, schemas.get(sid, '')) for cid, (topic, sid) in channels.items()},
            chunks)


def _decompress(data: bytes, compression: str, size: int) -> bytes:
    if compression == '':
        return data
    if compression == 'zstd':
        import zstandard

        return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    if compression == 'lz4':
        import lz4.frame

        return bytes(lz4.frame.decompress(data))
    raise BagError(f'unknown MCAP chunk compression {compression!r}')


def _chunk_messages(stream: BinaryIO, chunk: tuple[Any, ...],
                    wanted: dict[int, tuple[str, str]]) -> list[tuple[int, str, str, bytes]]:
    """A chunk's wanted messages, stably sorted by log time."""
    _, _, offset, _, compression, compressed, uncompressed = chunk
    stream.seek(offset + 9 + 24)
    head = stream.read(4 + 4 + len(compression) + 8)
    (crc,) = _U32.unpack_from(head)
    raw = _decompress(stream.read(compressed), compression, uncompressed)
    if len(raw) != uncompressed or (crc and zlib.crc32(raw) != crc):
        raise BagError(f'MCAP chunk at byte {offset:,} is damaged (size or CRC)')
    found = []
    pos, end = 0, len(raw)
    unpack = _MESSAGE_FIELDS.unpack_from
    length_of = _U64.unpack_from
    while pos < end:
        (length,) = length_of(raw, pos + 1)
        if raw[pos] == MESSAGE:
            channel, _, log_time, _ = unpack(raw, pos + 9)
            known = wanted.get(channel)
            if known is not None:
                found.append((log_time, known[0], known[1],
                              raw[pos + _DATA_AT:pos + 9 + length]))
        pos += 9 + length
    found.sort(key=_log_time)
    return found


def _log_time(message: tuple[int, str, str, bytes]) -> int:
    return message[0]


def _file_messages(stream: BinaryIO, topics: set[str], summary: _Summary
                   ) -> Iterator[tuple[str, str, int, bytes]]:
    channels, chunks = summary
    wanted = {cid: c for cid, c in channels.items() if c[0] in topics}
    chunks = [c for c in chunks if c[3] & wanted.keys()]
    if not chunks:
        return
    # rosbags' merge order: by start time, then file position.
    chunks.sort(key=lambda c: (c[0], c[2]))
    disjoint = all(a[1] < b[0] or (a[1] == b[0] and a[2] < b[2])
                   for a, b in itertools.pairwise(chunks))
    if disjoint:  # each chunk's messages all come before the next chunk's
        for chunk in chunks:
            for log_time, topic, msgtype, data in _chunk_messages(stream, chunk, wanted):
                yield topic, msgtype, log_time, data
        return

    def source(chunk: tuple[Any, ...]) -> Iterator[tuple[int, int, int, str, str, bytes]]:
        offset = chunk[2]
        for k, (log_time, topic, msgtype, data) in enumerate(
                _chunk_messages(stream, chunk, wanted)):
            yield log_time, offset, k, topic, msgtype, data

    # Lazily, as rosbags: a chunk is read when the merge reaches its start time.
    def lazy(chunk: tuple[Any, ...]) -> Iterator[tuple[int, int, int, str, str, bytes]]:
        yield chunk[0], 0, 0, '', '', b''  # a marker at the chunk's start
        yield from source(chunk)

    for log_time, offset, _, topic, msgtype, data in heapq.merge(*map(lazy, chunks)):
        if offset:
            yield topic, msgtype, log_time, data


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


def _listed_mcap_files(bag_dir: Path) -> tuple[dict[str, Any], list[Path]] | None:
    """``metadata.yaml``'s bag information and the files it lists.

    None without a readable metadata file, or when a listed file is missing or not MCAP.
    """
    try:
        import yaml

        text = (bag_dir / 'metadata.yaml').read_text()
        info = yaml.safe_load(text)['rosbag2_bagfile_information']
        files = [bag_dir / name for name in info['relative_file_paths']]
    except Exception:  # missing or damaged
        return None
    if not all(f.suffix == '.mcap' and f.is_file() for f in files):
        return None
    return info, files


def _mcap_files(bag_dir: Path) -> list[Path]:
    """The bag's MCAP files in recording order (``metadata.yaml`` order, else by split index)."""
    listed = _listed_mcap_files(bag_dir)
    if listed is not None:
        return listed[1]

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
                text = str(typestore().deserialize_cdr(raw, msgtype).data)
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
        # topic -> (kind, decoder, contact); the joint states' entry last: it wins when
        # one topic is named twice, as the checks above saw it.
        route = {topic: ('wrench', decoder.wrench, contact)
                 for topic, contact in contact_of.items()}
        route[odom_topic] = ('odometry', decoder.odometry, '')
        route[joint_topic] = ('joints', decoder.joints, '')
        try:
            for topic, _, log_time, raw in self.source.messages(set(route)):
                kind, decode, contact = route[topic]
                try:
                    yield InputEvent(kind, log_time, decode(raw), contact)
                except CdrError as err:
                    yield InputEvent(kind, log_time, None, contact, error=f'{err} (on {topic})')
        except Exception as err:  # truncated files surface as various rosbags/mcap errors
            raise BagError(f'cannot read bag {self.path}: {err}') from err
