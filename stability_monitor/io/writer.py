"""Write rosbag2 bags: one MCAP file with zstd-compressed chunks, and ``metadata.yaml``.

The MCAP records are built here rather than one ``mcap`` library call per message (about
17 µs each, most of ``analyze``'s output time): a topic column of messages becomes its
chunk records and message-index entries in a few numpy operations. The layout is the
``mcap`` library's (the same records, chunks and summary sections; see
https://mcap.dev/spec), read back by it and by ``rosbags`` in the tests.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .background import InOrder
from .decode import typestore
from .mcap_format import (
    ATTACHMENT_INDEX,
    CHANNEL,
    CHUNK,
    CHUNK_INDEX,
    DATA_END,
    FOOTER,
    HEADER,
    MAGIC,
    MESSAGE,
    MESSAGE_INDEX,
    MESSAGE_PREFIX,
    METADATA_INDEX,
    SCHEMA,
    STATISTICS,
    SUMMARY_OFFSET,
)

#: Offered QoS of a latched topic (robot_description), as rosbag2 records it, so that
#: ``ros2 bag play`` offers it transient local again.
LATCHED = {'history': 'keep_last', 'depth': 1, 'reliability': 'reliable',
           'durability': 'transient_local'}
#: Offered QoS of a stream.
STREAM = {'history': 'keep_last', 'depth': 1000, 'reliability': 'reliable',
          'durability': 'volatile'}
_INFINITE = {'sec': 9223372036, 'nsec': 854775807}

_PREFIX = MESSAGE_PREFIX.itemsize  # 31
_SINGLE = struct.Struct('<BQHIQQ')


def _qos_profile(profile: dict[str, Any]) -> dict[str, Any]:
    return {**profile, 'deadline': _INFINITE, 'lifespan': _INFINITE,
            'liveliness': 'automatic', 'liveliness_lease_duration': _INFINITE,
            'avoid_ros_namespace_conventions': False}


def _string(text: str) -> bytes:
    raw = text.encode()
    return struct.pack('<I', len(raw)) + raw


def _yaml(data: Any) -> str:
    """``yaml.safe_dump(data, sort_keys=False)``, by libyaml when PyYAML has it.

    The same text for these plain dicts, lists, strings and numbers (tested), in a sixth
    of the time.
    """
    import yaml

    dumper = getattr(yaml, 'CSafeDumper', yaml.SafeDumper)
    return str(yaml.dump(data, Dumper=dumper, sort_keys=False))


def _record(opcode: int, body: bytes) -> bytes:
    return struct.pack('<BQ', opcode, len(body)) + body


def _id_map(pairs: dict[int, int]) -> bytes:
    """A ``map<uint16, uint64>`` field."""
    body = b''.join(struct.pack('<HQ', key, value) for key, value in pairs.items())
    return struct.pack('<I', len(body)) + body


def message_records(channel: int, log_times_ns: np.ndarray,
                    data: np.ndarray | Sequence[bytes]) -> tuple[bytes, np.ndarray]:
    """MCAP Message records of one channel, back to back, and where each starts.

    Args:
        channel: Channel id.
        log_times_ns: (n,) log (= publish) times [ns].
        data: The serialized messages: an (n, size) uint8 array (one layout), or bytes.

    Returns:
        ``(records, starts)``: the records' bytes and each record's offset in them.
    """
    times = np.asarray(log_times_ns, dtype=np.uint64)
    n = len(times)
    if isinstance(data, np.ndarray):
        sizes = np.full(n, data.shape[1] if data.ndim == 2 else 0, dtype=np.int64)
    else:
        sizes = np.fromiter(map(len, data), dtype=np.int64, count=n)
    prefix = np.empty(n, dtype=MESSAGE_PREFIX)
    prefix['opcode'] = MESSAGE
    prefix['length'] = sizes + (_PREFIX - 9)
    prefix['channel'] = channel
    prefix['sequence'] = 0
    prefix['log_time'] = times
    prefix['publish_time'] = times
    starts = np.zeros(n, dtype=np.int64)
    np.cumsum(sizes[:-1] + _PREFIX, out=starts[1:])
    if isinstance(data, np.ndarray):
        out = np.empty((n, _PREFIX + data.shape[1]), dtype=np.uint8)
        out[:, :_PREFIX] = prefix.view(np.uint8).reshape(n, _PREFIX)
        out[:, _PREFIX:] = data
        return out.tobytes(), starts
    heads = prefix.tobytes()
    parts: list[bytes] = [b''] * (2 * n)
    parts[0::2] = [heads[k:k + _PREFIX] for k in range(0, n * _PREFIX, _PREFIX)]
    parts[1::2] = data
    return b''.join(parts), starts


class _Chunk:
    """The records of the chunk being filled and each channel's message-index entries."""

    def __init__(self) -> None:
        self.parts: list[bytes] = []
        self.size = 0
        self.messages = 0
        self.start = 0
        self.end = 0
        self.index: dict[int, list[tuple[np.ndarray, np.ndarray]]] = {}
        self.singles: dict[int, tuple[list[int], list[int]]] = {}

    def add(self, records: bytes) -> None:
        self.parts.append(records)
        self.size += len(records)

    def _times(self, first: int, last: int, count: int) -> None:
        self.start = first if not self.messages else min(self.start, first)
        self.end = max(self.end, last)
        self.messages += count

    def add_messages(self, channel: int, times: np.ndarray, records: bytes,
                     starts: np.ndarray) -> None:
        self._times(int(times.min()), int(times.max()), len(times))
        self.index.setdefault(channel, []).append((times, starts + self.size))
        self.add(records)

    def add_message(self, channel: int, time: int, record: bytes) -> None:
        self._times(time, time, 1)
        times, offsets = self.singles.setdefault(channel, ([], []))
        times.append(time)
        offsets.append(self.size)
        self.add(record)

    def message_index(self, channel: int) -> np.ndarray:
        """(n, 2) log times and record offsets of a channel's messages, in record order."""
        entries = self.index.get(channel, [])
        times = [t for t, _ in entries]
        offsets = [s for _, s in entries]
        single = self.singles.get(channel)
        if single is not None:
            times.append(np.array(single[0], dtype=np.uint64))
            offsets.append(np.array(single[1], dtype=np.int64))
        pairs = np.empty((sum(map(len, times)), 2), dtype='<u8')
        pairs[:, 0] = np.concatenate(times)
        pairs[:, 1] = np.concatenate(offsets)
        if single is not None and entries:
            pairs = pairs[np.argsort(pairs[:, 1], kind='stable')]
        return pairs


class McapWriter:
    """Write a rosbag2 bag: one MCAP file with zstd-compressed chunks, and metadata.

    The bag opens in Foxglove, ``ros2 bag`` and ``rosbags``: ``ros2msg`` schemas generated
    by ``rosbags``, ``cdr`` messages, chunk compression (not rosbag2's file compression,
    which Foxglove cannot open), message and chunk indexes, statistics and the summary the
    ``mcap`` library writes. ``metadata.yaml`` goes beside the file, with each topic's
    offered QoS (latched topics: transient local).

    Args:
        path: Output ``.mcap`` file; its folder becomes the bag.
        chunk_size: Bytes of records after which a chunk is compressed and written.
        latched: Topics recorded as latched (transient local).
        metadata: Write ``metadata.yaml`` (false: a lone MCAP file, as Foxglove reads).

    A full chunk is compressed and written by a thread while the next one fills (zstd and
    the file's writes release the GIL: on two cores the compression takes time the
    caller does not wait for; the bytes are the same). At most one chunk is in flight;
    an error writing it is raised by the next write or by the exit.
    """

    def __init__(self, path: Path, *, chunk_size: int = 1024 * 1024,
                 latched: tuple[str, ...] = ('/robot_description',),
                 metadata: bool = True) -> None:
        self.path = path
        self.metadata = metadata
        self.chunk_size = chunk_size
        self.latched = latched
        self._stream: Any = None
        self._compress: Any = None
        self._chunk = _Chunk()
        self._thread: InOrder | None = None
        self._channels: dict[str, int] = {}
        self._channel_records: list[bytes] = []
        self._schemas: dict[str, int] = {}
        self._schema_records: list[bytes] = []
        self._types: dict[str, str] = {}
        self._counts: dict[str, int] = {}
        self._channel_counts: dict[int, int] = {}
        self._qos_text: dict[bool, str] = {}  # latched or not: the channels' QoS YAML
        self._chunk_indexes: list[bytes] = []
        self._first: int | None = None
        self._last = 0

    def __enter__(self) -> McapWriter:
        import zstandard

        # Level 1: half the time of the default level 3 on the output topics' chunks
        # (1.8 against 3.2 ns a byte), for a file 2 % larger (ratio 3.57 against 3.65).
        self._compress = zstandard.ZstdCompressor(level=1).compress
        self._thread = InOrder('mcap-chunks')
        self._stream = self.path.open('wb')
        self._stream.write(MAGIC + _record(HEADER, _string('ros2')
                                            + _string('stability_monitor')))
        return self

    def channel(self, topic: str, msgtype: str) -> int:
        """The channel id of ``topic`` (registered on first use)."""
        channel = self._channels.get(topic)
        if channel is None:
            schema = self._schemas.get(msgtype)
            if schema is None:
                text, _ = typestore().generate_msgdef(msgtype, ros_version=2)
                schema = self._schemas[msgtype] = len(self._schemas) + 1
                raw = text.encode()
                record = _record(SCHEMA, struct.pack('<H', schema) + _string(msgtype)
                                 + _string('ros2msg') + struct.pack('<I', len(raw)) + raw)
                self._schema_records.append(record)
                self._chunk.add(record)
            # rosbag2 keeps the offered QoS in the channel too (rosbags matches the two).
            latched = topic in self.latched
            qos = self._qos_text.get(latched)
            if qos is None:
                qos = self._qos_text[latched] = _yaml(self._profiles(topic))
            channel = self._channels[topic] = len(self._channels) + 1
            meta = _string('offered_qos_profiles') + _string(qos)
            record = _record(CHANNEL, struct.pack('<HH', channel, schema) + _string(topic)
                             + _string('cdr') + struct.pack('<I', len(meta)) + meta)
            self._channel_records.append(record)
            self._chunk.add(record)
            self._types[topic] = msgtype
            self._counts[topic] = 0
            self._channel_counts[channel] = 0
        return channel

    def write(self, topic: str, msgtype: str, log_time_ns: int, data: bytes) -> None:
        """Write one serialized message."""
        channel = self.channel(topic, msgtype)
        self._chunk.add_message(channel, log_time_ns, _SINGLE.pack(
            MESSAGE, _PREFIX - 9 + len(data), channel, 0, log_time_ns, log_time_ns) + data)
        self._count(topic, channel, log_time_ns, log_time_ns, 1)

    def write_many(self, topic: str, msgtype: str, log_times_ns: Sequence[int] | np.ndarray,
                   data: np.ndarray | Sequence[bytes]) -> None:
        """Write serialized messages of one topic, in order.

        Args:
            topic: The topic.
            msgtype: Its message type.
            log_times_ns: (n,) log times [ns].
            data: (n, size) uint8 messages of one layout, or a sequence of bytes.
        """
        times = np.asarray(log_times_ns, dtype=np.uint64)
        if len(times) != len(data):
            raise ValueError(f'{len(times)} log times for {len(data)} messages')
        channel = self.channel(topic, msgtype)  # registered even without messages
        if not len(times):
            return
        records, starts = message_records(channel, times, data)
        self._chunk.add_messages(channel, times, records, starts)
        self._count(topic, channel, int(times.min()), int(times.max()), len(times))

    def _count(self, topic: str, channel: int, first: int, last: int, count: int) -> None:
        self._first = first if self._first is None else min(self._first, first)
        self._last = max(self._last, last)
        self._counts[topic] += count
        self._channel_counts[channel] += count
        if self._chunk.size > self.chunk_size:
            self._write_chunk()

    def _write_chunk(self) -> None:
        """Hand the chunk being filled to the thread (after the one before it)."""
        chunk, self._chunk = self._chunk, _Chunk()
        assert self._thread is not None, 'McapWriter is used as a context manager'
        if chunk.messages:
            self._thread.submit(self._compress_and_write, chunk)

    def _compress_and_write(self, chunk: _Chunk) -> None:
        """Compress a chunk, write it and its message indexes (in the thread)."""
        data = b''.join(chunk.parts)
        compressed = self._compress(data)
        stream = self._stream
        offset = stream.tell()
        head = (struct.pack('<QQQI', chunk.start, chunk.end, len(data), zlib.crc32(data))
                + _string('zstd') + struct.pack('<Q', len(compressed)))
        stream.write(struct.pack('<BQ', CHUNK, len(head) + len(compressed)) + head)
        stream.write(compressed)
        length = stream.tell() - offset
        index_start = stream.tell()
        offsets: dict[int, int] = {}
        indexes = []
        position = index_start
        for channel in sorted({*chunk.index, *chunk.singles}):
            pairs = chunk.message_index(channel)
            body = struct.pack('<HI', channel, pairs.nbytes) + pairs.tobytes()
            offsets[channel] = position
            indexes.append(_record(MESSAGE_INDEX, body))
            position += len(indexes[-1])
        stream.write(b''.join(indexes))
        self._chunk_indexes.append(_record(CHUNK_INDEX, struct.pack(
            '<QQQQ', chunk.start, chunk.end, offset, length) + _id_map(offsets)
            + struct.pack('<Q', position - index_start) + _string('zstd')
            + struct.pack('<QQ', len(compressed), len(data))))

    def __exit__(self, *exc: object) -> None:
        if self._stream is None:
            return
        try:
            self._finish()
        finally:
            if self._thread is not None:
                self._thread.close()
            self._stream.close()
        if self.metadata:
            self._write_metadata()

    def _finish(self) -> None:
        """The last chunk, the data end, the summary (as the ``mcap`` library writes it)."""
        self._write_chunk()
        assert self._thread is not None
        self._thread.wait()
        stream = self._stream
        stream.write(_record(DATA_END, struct.pack('<I', 0)))
        summary_start = stream.tell()
        messages = sum(self._channel_counts.values())
        statistics = _record(STATISTICS, struct.pack(
            '<QHIIIIQQ', messages, len(self._schemas), len(self._channels), 0, 0,
            len(self._chunk_indexes), self._first or 0, self._last)
            + _id_map({c: n for c, n in self._channel_counts.items() if n}))
        groups = [(SCHEMA, b''.join(self._schema_records)),
                  (CHANNEL, b''.join(self._channel_records)),
                  (STATISTICS, statistics),
                  (CHUNK_INDEX, b''.join(self._chunk_indexes)),
                  (ATTACHMENT_INDEX, b''), (METADATA_INDEX, b'')]
        summary = b''
        offsets = b''
        for opcode, records in groups:
            offsets += _record(SUMMARY_OFFSET, struct.pack(
                '<BQQ', opcode, summary_start + len(summary), len(records)))
            summary += records
        summary_offset_start = summary_start + len(summary)
        summary += offsets
        crc = zlib.crc32(struct.pack('<BQQQ', FOOTER, 20, summary_start,
                                     summary_offset_start), zlib.crc32(summary))
        stream.write(summary + _record(FOOTER, struct.pack(
            '<QQI', summary_start, summary_offset_start, crc)) + MAGIC)

    def _profiles(self, topic: str) -> list[dict[str, Any]]:
        return [_qos_profile(LATCHED if topic in self.latched else STREAM)]

    def _write_metadata(self) -> None:
        """``metadata.yaml`` (rosbag2 version 9) beside the MCAP file."""
        first = self._first or 0
        duration = max(self._last - first, 0)
        total = sum(self._counts.values())
        topics = [{
            'topic_metadata': {
                'name': topic, 'type': self._types[topic], 'serialization_format': 'cdr',
                'offered_qos_profiles': self._profiles(topic),
                'type_description_hash': ''},
            'message_count': count} for topic, count in self._counts.items()]
        info = {'rosbag2_bagfile_information': {
            'version': 9, 'storage_identifier': 'mcap',
            'duration': {'nanoseconds': duration},
            'starting_time': {'nanoseconds_since_epoch': first},
            'message_count': total, 'topics_with_message_count': topics,
            'compression_format': '', 'compression_mode': '',
            'relative_file_paths': [self.path.name],
            'files': [{'path': self.path.name,
                       'starting_time': {'nanoseconds_since_epoch': first},
                       'duration': {'nanoseconds': duration}, 'message_count': total}],
            'custom_data': {}, 'ros_distro': 'jazzy'}}
        (self.path.parent / 'metadata.yaml').write_text(_yaml(info))
