"""The MCAP reader of ``analyze``: ``rosbags``' messages, bytes and order, whatever the file."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader
from mcap.writer import CompressionType
from mcap.writer import Writer as RawWriter
from rosbags.highlevel import AnyReader

from stability_monitor.io.bag import TYPESTORE, _Rosbags
from stability_monitor.io.cdr import StampedEncoder
from stability_monitor.io.writer import McapWriter

POINT = 'geometry_msgs/msg/PointStamped'
TOPICS = ('/a', '/b', '/c')


def _rosbags(bag: Path, topics: set[str]) -> list[tuple[str, str, int, bytes]]:
    with AnyReader([bag], default_typestore=TYPESTORE) as reader:
        chosen = [c for c in reader.connections if c.topic in topics]
        if not chosen:  # rosbags reads every topic then
            return []
        return [(c.topic, c.msgtype, t, bytes(raw))
                for c, t, raw in reader.messages(connections=chosen)]


def _ours(bag: Path, topics: set[str]) -> list[tuple[str, str, int, bytes]]:
    source = _Rosbags(bag)
    try:
        with AnyReader([bag], default_typestore=TYPESTORE) as reader:
            if reader.message_count:  # the fast path is what is tested (an empty file
                assert source.fast is not None  # has no chunk: rosbags reads it)
                assert source.reader is None  # without rosbags: connections from metadata
            assert sorted((c.topic, c.msgtype, c.count) for c in source.connections) == \
                sorted((c.topic, c.msgtype, c.msgcount) for c in reader.connections)
        return [(topic, msgtype, t, bytes(raw))
                for topic, msgtype, t, raw in source.messages(topics)]
    finally:
        source.close()


def _write(bag: Path, times: list[list[int]], chunk_size: int) -> None:
    """Each topic's messages at the given log times, topic after topic in the file (so a
    chunk's records are not in time order)."""
    encoder = StampedEncoder('world')
    with McapWriter(bag / 'bag.mcap', chunk_size=chunk_size) as writer:
        for topic, stamps in zip(TOPICS, times, strict=True):
            if stamps:
                log = np.array(stamps, dtype=np.int64)
                values = np.arange(3 * len(stamps), dtype=float).reshape(-1, 3)
                writer.write_many(topic, POINT, log, encoder.records(log, values))


def _recompress(bag: Path, compression: CompressionType, chunk_size: int) -> None:
    """The same messages, in the same file order, in chunks of another compression."""
    path = bag / 'bag.mcap'
    with path.open('rb') as stream:
        records = list(make_reader(stream).iter_messages(log_time_order=False))
    with path.open('wb') as stream:
        writer = RawWriter(stream, compression=compression, chunk_size=chunk_size)
        writer.start('ros2', 'test')
        schemas: dict[int, int] = {}
        channels: dict[int, int] = {}
        for schema, channel, message in records:
            if schema.id not in schemas:
                schemas[schema.id] = writer.register_schema(schema.name, schema.encoding,
                                                            schema.data)
            if channel.id not in channels:
                channels[channel.id] = writer.register_channel(
                    channel.topic, channel.message_encoding, schemas[schema.id],
                    channel.metadata)
            writer.add_message(channels[channel.id], message.log_time, message.data,
                               message.publish_time, message.sequence)
        writer.finish()


@settings(max_examples=40, deadline=None)
@given(st.lists(st.lists(st.integers(0, 60), max_size=120), min_size=3, max_size=3),
       st.sampled_from([300, 2000, 1 << 20]), st.sampled_from(['zstd', 'lz4', 'none']))
def test_same_messages_in_the_same_order_as_rosbags(tmp_path_factory: pytest.TempPathFactory,
                                                    times: list[list[int]], chunk_size: int,
                                                    compression: str) -> None:
    """Log times out of order, many equal ones, chunks overlapping in time or not."""
    bag = tmp_path_factory.mktemp('bag')
    _write(bag, times, chunk_size)
    if compression != 'zstd':
        _recompress(bag, CompressionType.LZ4 if compression == 'lz4' else CompressionType.NONE,
                    chunk_size)
    for topics in ({'/a', '/b', '/c'}, {'/a', '/c'}, {'/b'}, {'/missing'}):
        assert _ours(bag, topics) == _rosbags(bag, topics)


def test_a_recorded_bag_reads_as_with_rosbags(tmp_path: Path) -> None:
    """A bag written by ``rosbags`` (as the benchmark's), several topics at 1 kHz."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    from stability_monitor.io import messages

    bag = tmp_path / 'bag'
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        joints = writer.add_connection('/joint_states', 'sensor_msgs/msg/JointState',
                                       typestore=TYPESTORE)
        wrench = writer.add_connection('/wrench', 'geometry_msgs/msg/WrenchStamped',
                                       typestore=TYPESTORE)
        for k in range(3000):
            stamp = 10**18 + k * 1_000_000
            writer.write(wrench, stamp, messages.wrench_stamped(stamp, 'f', np.ones(3),
                                                                np.zeros(3)))
            writer.write(joints, stamp - (k % 3) * 1_000_000,  # reordered
                         messages.joint_state(stamp, ('a', 'b'), np.array([0.1, k * 1e-3])))
    topics = {'/joint_states', '/wrench'}
    assert _ours(bag, topics) == _rosbags(bag, topics)
    assert len(_ours(bag, topics)) == 6000


def test_an_unchunked_or_cut_mcap_file_is_read_by_rosbags(tmp_path: Path) -> None:
    """A file written without chunks keeps its messages outside any chunk index: it is
    read by ``rosbags`` (the indexed reader would find none). One whose end is missing
    is not opened as intact either (``rosbags`` refuses it: the salvage reader's)."""
    from stability_monitor.io.bag import BagError, open_bag

    _write(tmp_path, [[1, 2, 3], [2, 5], []], 1 << 20)
    path = tmp_path / 'bag.mcap'
    with path.open('rb') as stream:  # in time order, as a recorder writes them (rosbags
        records = list(make_reader(stream).iter_messages(log_time_order=True))  # needs it)
    with path.open('wb') as stream:
        writer = RawWriter(stream, use_chunking=False)
        writer.start('ros2', 'test')
        schema = writer.register_schema(records[0][0].name, records[0][0].encoding,
                                        records[0][0].data)
        channels: dict[str, int] = {}
        for _, channel, message in records:
            if channel.topic not in channels:
                channels[channel.topic] = writer.register_channel(
                    channel.topic, channel.message_encoding, schema, channel.metadata)
            writer.add_message(channels[channel.topic], message.log_time, message.data,
                               message.publish_time, message.sequence)
        writer.finish()
    source = _Rosbags(tmp_path)
    try:
        assert source.fast is None
        read = [(t, m, time, bytes(raw)) for t, m, time, raw in source.messages({'/a', '/b'})]
    finally:
        source.close()
    assert read == _rosbags(tmp_path, {'/a', '/b'})
    assert len(read) == 5
    path.write_bytes(path.read_bytes()[:-30])  # the footer's end lost
    try:
        source = open_bag(tmp_path)
    except BagError:
        return  # nothing readable before the damage: refused with a message
    try:
        assert not isinstance(source, _Rosbags)  # the salvage reader, not the fast one
    finally:
        source.close()
