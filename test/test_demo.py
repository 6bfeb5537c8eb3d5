"""``make demo``'s command headless for a few seconds, and the README's analyze example."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import pytest

from helpers import PARAMS, ROOT
from ros_helpers import new_domain, ros_env

pytestmark = [pytest.mark.ros, pytest.mark.sim]


def test_demo_runs_headless_and_writes_its_outputs(tmp_path: Path) -> None:
    out = tmp_path / 'demo_out'
    process = subprocess.run(
        [sys.executable, '-m', 'stability_monitor.cli', 'demo', '--duration', '2.0', '--out',
         str(out)], env=ros_env(new_domain()), capture_output=True, text=True, timeout=180,
        check=False)
    assert process.returncode == 0, process.stdout + process.stderr
    assert 'Traceback' not in process.stdout + process.stderr
    for name in ('demo.mcap', 'stability.csv', 'stability.png', 'stability.mcap'):
        assert (out / name).stat().st_size > 1000, name
    assert (out / 'input_bag' / 'metadata.yaml').exists()
    with (out / 'stability.csv').open() as stream:
        rows = list(csv.DictReader(stream))
    assert len(rows) == 2000
    assert 'phase: swaying' in process.stdout  # no live view without a terminal: phase lines
    assert 'demo.mcap' in process.stdout


def test_readme_analyze_example(tmp_path: Path) -> None:
    readme = (ROOT / 'examples' / 'README.md').read_text()
    command = ('stability-monitor analyze examples/demo_full --params config/sm_humanoid.yaml '
               '--out out/')
    assert command in readme
    assert command in (ROOT / 'README.md').read_text()
    bag = ROOT / 'examples' / 'demo_full'
    assert sum(f.stat().st_size for f in bag.iterdir()) < 5_000_000
    process = subprocess.run(
        [sys.executable, '-m', 'stability_monitor.cli', 'analyze', str(bag), '--params',
         str(PARAMS), '--out', str(tmp_path / 'out')], capture_output=True, text=True,
        timeout=180, check=False)
    assert process.returncode == 0, process.stderr
    assert '8000 samples' in process.stdout
    assert (tmp_path / 'out' / 'stability.png').exists()


def test_example_bag_opens_without_rosbag2(tmp_path: Path) -> None:
    """The example bag is a plain MCAP file (chunk compression, no file compression):
    the mcap library reads it as it is; its metadata offers /robot_description transient
    local, so ``ros2 bag play`` latches it again."""
    import yaml
    from mcap.reader import make_reader

    bag = ROOT / 'examples' / 'demo_full'
    (mcap,) = bag.glob('*.mcap')
    with mcap.open('rb') as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        assert summary is not None
        assert {c.compression for c in summary.chunk_indexes} == {'zstd'}
        topics = {c.topic for c in summary.channels.values()}
        assert {'/joint_states', '/odom', '/robot_description'} <= topics
        assert sum(1 for _ in reader.iter_messages(topics=['/joint_states'])) == 8000
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['compression_mode'] == ''
    qos = {t['topic_metadata']['name']: t['topic_metadata']['offered_qos_profiles']
           for t in info['topics_with_message_count']}
    assert qos['/robot_description'][0]['durability'] == 'transient_local'
    assert qos['/joint_states'][0]['durability'] == 'volatile'
