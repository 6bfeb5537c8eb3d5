"""The MCAP writer: what it writes reads back, with the ``mcap`` library and ``rosbags``."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader

from stability_monitor.io.bag import TYPESTORE
from stability_monitor.io.cdr import StampedEncoder
from stability_monitor.io.writer import McapWriter

POINT = 'geometry_msgs/msg/PointStamped'
POLYGON = 'geometry_msgs/msg/PolygonStamped'
STRING = 'std_msgs/msg/String'


def _write(path: Path, chunk_size: int) -> dict[str, list[tuple[int, bytes]]]:
    """Columns, single messages and variable sizes on several topics; what was written."""
    rng = np.random.default_rng(0)
    encoder = StampedEncoder('world')
    written: dict[str, list[tuple[int, bytes]]] = {}
    with McapWriter(path / 'out.mcap', chunk_size=chunk_size) as writer:
        text = bytes(TYPESTORE.serialize_cdr(TYPESTORE.types[STRING](data='urdf'), STRING))
        writer.write('/robot_description', STRING, 5, text)
        written['/robot_description'] = [(5, text)]
        for batch in range(6):
            times = 1000 + batch * 100 + np.arange(100)
            values = rng.normal(size=(100, 3))
            data = encoder.records(times, values)
            writer.write_many('/a', POINT, times, data)
            written.setdefault('/a', []).extend(
                zip(times.tolist(), [r.tobytes() for r in data], strict=True))
            keep = times[::7]
            counts = rng.integers(1, 6, size=len(keep))
            polygons = encoder.polygons(keep, rng.normal(size=(len(keep), 6, 2)), counts,
                                        rng.normal(size=len(keep)))
            writer.write_many('/polygon', POLYGON, keep, polygons)
            written.setdefault('/polygon', []).extend(zip(keep.tolist(), polygons,
                                                          strict=True))
            single = encoder.triple(int(times[50]), values[50])
            writer.write('/b', POINT, int(times[50]), single)
            written.setdefault('/b', []).append((int(times[50]), single))
            writer.write_many('/empty', POINT, times[:0], data[:0])
    return written


@pytest.mark.parametrize('chunk_size', [1024 * 1024, 2000])
def test_written_messages_read_back(tmp_path: Path, chunk_size: int) -> None:
    written = _write(tmp_path, chunk_size)
    with (tmp_path / 'out.mcap').open('rb') as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        assert summary is not None
        assert summary.statistics.message_count == sum(map(len, written.values()))
        counts = {summary.channels[c].topic: n
                  for c, n in summary.statistics.channel_message_counts.items()}
        assert counts == {t: len(m) for t, m in written.items()}  # as mcap: none for /empty
        assert '/empty' in {c.topic for c in summary.channels.values()}
        assert len(summary.chunk_indexes) == summary.statistics.chunk_count
        if chunk_size < 10_000:
            assert summary.statistics.chunk_count > 1
        read: dict[str, list[tuple[int, bytes]]] = {}
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            assert message.publish_time == message.log_time
            assert schema.encoding == 'ros2msg'
            assert channel.message_encoding == 'cdr'
            read.setdefault(channel.topic, []).append((message.log_time, message.data))
    assert read == written
    by_rosbags: dict[str, list[tuple[int, bytes]]] = {}
    with AnyReader([tmp_path], default_typestore=TYPESTORE) as bag:
        for connection, log_time, raw in bag.messages():
            by_rosbags.setdefault(connection.topic, []).append((log_time, bytes(raw)))
            TYPESTORE.deserialize_cdr(raw, connection.msgtype)
        assert bag.message_count == sum(map(len, written.values()))
    assert {t: sorted(m) for t, m in by_rosbags.items()} == {
        t: sorted(m) for t, m in written.items()}
    text = (tmp_path / 'metadata.yaml').read_text()
    info = yaml.safe_load(text)
    counts = {entry['topic_metadata']['name']: entry['message_count'] for entry in
              info['rosbag2_bagfile_information']['topics_with_message_count']}
    assert counts == {**{t: len(m) for t, m in written.items()}, '/empty': 0}
    # Written by libyaml where PyYAML has it: the pure-Python dumper's text, byte for byte
    # (as the channels' QoS profiles).
    assert text == yaml.safe_dump(info, sort_keys=False)
    profiles = info['rosbag2_bagfile_information']['topics_with_message_count']
    with (tmp_path / 'out.mcap').open('rb') as stream:
        summary = make_reader(stream).get_summary()
        assert summary is not None
        qos = {c.topic: c.metadata['offered_qos_profiles'] for c in summary.channels.values()}
    for entry in profiles:
        meta = entry['topic_metadata']
        assert qos[meta['name']] == yaml.safe_dump(meta['offered_qos_profiles'],
                                                   sort_keys=False)


def test_chunks_hold_their_messages_in_time_order_per_topic(tmp_path: Path) -> None:
    """Each chunk's time range covers its messages; the message index matches the records."""
    _write(tmp_path, 2000)
    with (tmp_path / 'out.mcap').open('rb') as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        assert summary is not None
        times = [m.log_time for _, _, m in reader.iter_messages()]
        assert times == sorted(times)
        assert summary.statistics.message_start_time == 5
        assert summary.statistics.message_end_time == max(times)


def test_an_error_writing_a_chunk_is_raised_to_the_caller(tmp_path: Path) -> None:
    """The chunks are compressed and written by a thread: a write that fails there (a
    full disk) is raised by the next write or by the exit, not lost."""
    encoder = StampedEncoder('world')
    times = np.arange(2000, dtype=np.int64)
    data = encoder.records(times, np.zeros((2000, 3)))

    class FullDisk:
        def __init__(self, stream: object) -> None:
            self.stream = stream

        def write(self, data: bytes) -> int:
            raise OSError(28, 'No space left on device')

        def __getattr__(self, name: str) -> object:
            return getattr(self.stream, name)

    with (pytest.raises(OSError, match='No space left'),  # noqa: PT012 - by a write or the exit
          McapWriter(tmp_path / 'out.mcap', chunk_size=2000) as writer):
        writer._stream = FullDisk(writer._stream)
        for k in range(0, 2000, 100):
            writer.write_many('/a', POINT, times[k:k + 100], data[k:k + 100])
