"""``stability-monitor analyze`` end to end on real bags written in tmp_path."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml
from mcap.reader import make_reader
from rosbags.rosbag2 import StoragePlugin, Writer

from helpers import PARAMS, URDF, configuration, place_frame, standing_joints
from stability_monitor.analyze import analyze
from stability_monitor.cli import main
from stability_monitor.core import RobotModel, load_params
from stability_monitor.io import messages
from stability_monitor.io.bag import JOINT_STATE, ODOMETRY, TYPESTORE, WRENCH_STAMPED
from stability_monitor.outputs import TRIPLE_TOPICS

SAMPLES = 400


def write_standing_bag(path: Path, *, joints: tuple[str, ...] | None = None,
                       wrench_frame: str = 'left_ft_sensor_link', topics: tuple[str, ...] = (
                           'joint_states', 'odom', 'left_foot/wrench', 'right_foot/wrench'),
                       storage: StoragePlugin = StoragePlugin.MCAP, sway: float = 0.0) -> None:
    """The humanoid standing (optionally swaying its arms), weight split on both feet."""
    robot = RobotModel(URDF)
    model, data = robot.model, robot.model.createData()
    angles = standing_joints(robot)
    writer = Writer(path, version=9, storage_plugin=storage)
    with writer:
        conns = {}
        for topic, msgtype in (('joint_states', JOINT_STATE), ('odom', ODOMETRY),
                               ('left_foot/wrench', WRENCH_STAMPED),
                               ('right_foot/wrench', WRENCH_STAMPED)):
            if topic in topics:
                conns[topic] = writer.add_connection(f'/{topic}', msgtype, typestore=TYPESTORE)
        for k in range(SAMPLES):
            stamp = 10_000_000_000 + k * 1_000_000
            angles['left_shoulder_pitch'] = sway * np.sin(k * 0.01)
            q = configuration(robot, angles)
            place_frame(robot, q, 'left_sole_link', pin.SE3.Identity())
            com = pin.centerOfMass(model, data, q)
            pin.framesForwardKinematics(model, data, q)
            for side, frame in (('left', wrench_frame), ('right', 'right_ft_sensor_link')):
                placement = data.oMf[model.getFrameId(frame)] if model.existFrame(frame) \
                    else pin.SE3.Identity()
                force = np.array([0.0, 0.0, robot.mass * 9.81 / 2])
                sole = data.oMf[model.getFrameId(f'{side}_sole_link')].translation
                point = np.array([sole[0] * 0 + com[0], sole[1], 0.0])
                moment = np.cross(point - placement.translation, force)
                if f'{side}_foot/wrench' in conns:
                    writer.write(conns[f'{side}_foot/wrench'], stamp, messages.wrench_stamped(
                        stamp, frame if side == 'left' else 'right_ft_sensor_link',
                        placement.rotation.T @ force, placement.rotation.T @ moment))
            if 'odom' in conns:
                writer.write(conns['odom'], stamp, messages.odometry(
                    stamp, 'world', 'base_link', q[:3], q[3:7], np.zeros(3), np.zeros(3)))
            names = joints if joints is not None else robot.joint_names
            positions = np.array([angles.get(n, 0.0) for n in names])
            writer.write(conns['joint_states'], stamp,
                         messages.joint_state(stamp, names, positions))


@pytest.fixture(scope='module')
def standing_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp('bags') / 'standing'
    write_standing_bag(path, sway=0.3)
    return path


def test_analyze_writes_csv_bag_and_plot(standing_bag: Path, tmp_path: Path) -> None:
    summary = analyze(standing_bag, load_params(PARAMS), out_dir=tmp_path)
    assert summary.samples == SAMPLES
    with summary.csv.open() as stream:
        rows = list(csv.DictReader(stream))
    assert len(rows) == SAMPLES
    spec = ['t', 'contacts', 'com_x', 'com_y', 'com_z', 'gcom_x', 'gcom_y', 'cop_x', 'cop_y',
            'zmp_x', 'zmp_y', 'fri_x', 'fri_y', 'zram_x', 'zram_y', 'cp_x', 'cp_y', 'hg_x',
            'hg_y', 'hg_z', 'hgdot_x', 'hgdot_y', 'hgdot_z', 'hgdot_meas_x', 'hgdot_meas_y',
            'hgdot_meas_z', 'cop_margin', 'zmp_margin', 'fri_margin', 'zram_margin',
            'gcom_margin', 'cp_margin']
    assert list(rows[0])[:len(spec)] == spec
    assert rows[10]['contacts'] == 'left_foot+right_foot'
    assert rows[10]['fri_x'] == ''  # double support: undefined, empty field
    assert rows[0]['zmp_x'] == ''  # first sample: no acceleration yet
    assert float(rows[10]['t']) == pytest.approx(10.010, abs=1e-9)
    # The output bag holds every SPEC topic, readable as ROS 2 CDR.
    assert summary.bag is not None
    with summary.bag.open('rb') as stream:
        reader = make_reader(stream)
        summary_info = reader.get_summary()
        assert summary_info is not None
        topics = {c.topic for c in summary_info.channels.values()}
        counts = {summary_info.channels[cid].topic: n for cid, n in
                  summary_info.statistics.channel_message_counts.items()}
        stream.seek(0)
        for schema, _, message in make_reader(stream).iter_messages(
                topics=['/stability_monitor/cop']):
            decoded = TYPESTORE.deserialize_cdr(message.data, schema.name)
            assert decoded.header.frame_id == 'world'
            break
    expected = {f'/stability_monitor/{t.name}' for t in TRIPLE_TOPICS} - {
        '/stability_monitor/fri', '/stability_monitor/fri/margin'}
    assert expected | {'/stability_monitor/support_polygon'} <= topics
    assert counts['/stability_monitor/cop'] == SAMPLES
    assert summary.plot is not None
    assert summary.plot.stat().st_size > 20_000


def test_results_do_not_depend_on_the_batch_size(standing_bag: Path, tmp_path: Path) -> None:
    params = load_params(PARAMS)
    one = analyze(standing_bag, params, out_dir=tmp_path / 'one', batch_size=1,
                  write_bag=False, write_plot=False)
    many = analyze(standing_bag, params, out_dir=tmp_path / 'many', batch_size=97,
                   write_bag=False, write_plot=False)
    assert one.csv.read_text() == many.csv.read_text()


def test_sqlite_bag_and_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = tmp_path / 'sqlite'
    write_standing_bag(bag, storage=StoragePlugin.SQLITE3)
    code = main(['analyze', str(bag), '--params', str(PARAMS), '--out', str(tmp_path / 'o'),
                 '--no-plot'])
    assert code == 0
    out = capsys.readouterr().out
    assert f'{SAMPLES} samples' in out
    assert (tmp_path / 'o' / 'stability.csv').exists()


def _error_line(args: list[str]) -> tuple[int, str]:
    process = subprocess.run([sys.executable, '-m', 'stability_monitor.cli', *args],
                             capture_output=True, text=True, timeout=120, check=False)
    lines = [line for line in process.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, process.stderr
    return process.returncode, lines[0]


def test_error_missing_topic(tmp_path: Path) -> None:
    bag = tmp_path / 'no_odom'
    write_standing_bag(bag, topics=('joint_states', 'left_foot/wrench', 'right_foot/wrench'))
    code, line = _error_line(['analyze', str(bag), '--params', str(PARAMS)])
    assert code == 1
    assert 'topic /odom (nav_msgs/msg/Odometry) is not in bag' in line


def test_error_missing_joint(tmp_path: Path) -> None:
    bag = tmp_path / 'few_joints'
    robot = RobotModel(URDF)
    write_standing_bag(bag, joints=robot.joint_names[:-2])
    code, line = _error_line(['analyze', str(bag), '--params', str(PARAMS),
                              '--out', str(tmp_path / 'o')])
    assert code == 1
    assert 'joint_states lacks 2 model joint(s): right_shoulder_yaw, right_elbow' in line


def test_error_unknown_wrench_frame(tmp_path: Path) -> None:
    bag = tmp_path / 'bad_frame'
    write_standing_bag(bag, wrench_frame='left_ankle_sensor')
    code, line = _error_line(['analyze', str(bag), '--params', str(PARAMS),
                              '--out', str(tmp_path / 'o')])
    assert code == 1
    assert "in frame 'left_ankle_sensor', which is not in the URDF" in line


def test_error_bad_parameters_and_missing_bag(tmp_path: Path, standing_bag: Path) -> None:
    document = yaml.safe_load(PARAMS.read_text())
    document['stability_monitor']['ros__parameters']['wrench_timout'] = 0.1
    document['stability_monitor']['ros__parameters']['robot_description_file'] = str(URDF)
    bad = tmp_path / 'bad.yaml'
    bad.write_text(yaml.safe_dump(document))
    code, line = _error_line(['analyze', str(standing_bag), '--params', str(bad)])
    assert code == 1
    assert "unknown parameter 'wrench_timout' (did you mean 'wrench_timeout'?)" in line
    code, line = _error_line(['analyze', str(tmp_path / 'nope'), '--params', str(PARAMS)])
    assert code == 1
    assert 'bag not found' in line
    truncated = tmp_path / 'truncated'
    truncated.mkdir()
    for item in standing_bag.iterdir():
        data = item.read_bytes()
        (truncated / item.name).write_bytes(data[:len(data) // 2] if item.suffix == '.mcap'
                                            else data)
    code, line = _error_line(['analyze', str(truncated), '--params', str(PARAMS),
                              '--out', str(tmp_path / 'o')])
    assert code == 1
    assert 'cannot read bag' in line
