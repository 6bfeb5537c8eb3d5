"""``stability-monitor analyze`` end to end on real bags written in tmp_path."""

from __future__ import annotations

import csv
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer

from helpers import PARAMS, URDF, configuration, place_frame, standing_joints
from stability_monitor.analysis_files import AnalysisFiles, FilesProcess, FilesSpec
from stability_monitor.analyze import analyze
from stability_monitor.child import early_files_child
from stability_monitor.cli import main
from stability_monitor.core import RobotModel, load_params
from stability_monitor.core.errors import StabilityMonitorError
from stability_monitor.io import messages
from stability_monitor.io.bag import JOINT_STATE, ODOMETRY, TYPESTORE, WRENCH_STAMPED
from stability_monitor.io.writer import McapWriter
from stability_monitor.outputs import streams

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
    expected = {f'/stability_monitor/{s.topic}' for s in streams(('left_foot', 'right_foot'))
                } - {'/stability_monitor/fri', '/stability_monitor/fri/margin',
                     '/stability_monitor/fri/unbalanced_moment'}  # double support
    assert expected | {'/stability_monitor/support_polygon'} <= topics
    assert counts['/stability_monitor/cop'] == SAMPLES
    assert summary.plot is not None
    assert summary.plot.stat().st_size > 20_000
    # The bag's wrenches are quasi-static (the CoP under the CoM) while the arm swings:
    # the model ZMP and the CoP disagree by up to 3 cm. events.csv has that one event,
    # its worst the largest distance in the CSV over its span.
    with summary.events_csv.open() as stream:
        events = list(csv.DictReader(stream))
    assert [e['kind'] for e in events] == ['zmp_cop_disagree']
    (event,) = events
    t = np.array([float(r['t']) for r in rows])
    span = (t >= float(event['start'])) & (t < float(event['end']))
    distance = np.hypot(*(np.array([float(r[f'zmp_{a}'] or 'nan') - float(r[f'cop_{a}'])
                                    for r in rows]) for a in 'xy'))
    assert float(event['worst']) == pytest.approx(distance[span].max(), rel=1e-6)
    assert (distance[span] > 0.03).mean() > 0.9
    assert np.nanmax(distance[~span]) <= 0.03


def test_results_do_not_depend_on_the_batch_size(standing_bag: Path, tmp_path: Path) -> None:
    params = load_params(PARAMS)
    one = analyze(standing_bag, params, out_dir=tmp_path / 'one', batch_size=1,
                  write_bag=False, write_plot=False)
    many = analyze(standing_bag, params, out_dir=tmp_path / 'many', batch_size=97,
                   write_bag=False, write_plot=False)
    assert one.csv.read_text() == many.csv.read_text()


def test_the_collector_is_given_back(standing_bag: Path, tmp_path: Path) -> None:
    """``analyze`` keeps start-up's objects from the collector during its loop only (a
    batch runs many in one process), and leaves a caller's own freeze as it was."""
    import gc

    gc.unfreeze()  # another test's node may have frozen this process's objects
    params = load_params(PARAMS)
    analyze(standing_bag, params, out_dir=tmp_path / 'a', write_bag=False, write_plot=False)
    assert gc.get_freeze_count() == 0
    kept = [[] for _ in range(100)]  # noqa: F841 - objects of the caller's, frozen below
    gc.freeze()
    try:
        frozen = gc.get_freeze_count()
        analyze(standing_bag, params, out_dir=tmp_path / 'b', write_bag=False,
                write_plot=False)
        assert gc.get_freeze_count() >= frozen - 10  # still frozen, not given back
    finally:
        gc.unfreeze()


def test_the_files_do_not_depend_on_the_process_that_writes_them(standing_bag: Path,
                                                                 tmp_path: Path) -> None:
    """Written in a child process while the analysis goes on, or in this one: the same
    bytes in every file, the same summary. (The child also measures the rows: this
    process hands them over as staged.)"""
    params = load_params(PARAMS)
    here = analyze(standing_bag, params, out_dir=tmp_path / 'here', files_process=False,
                   batch_size=64)
    child = analyze(standing_bag, params, out_dir=tmp_path / 'child', files_process=True,
                    batch_size=64)
    for name in ('stability.csv', 'events.csv', 'stability.mcap', 'stability.png'):
        assert (tmp_path / 'here' / name).read_bytes() == \
            (tmp_path / 'child' / name).read_bytes(), name
    assert (here.samples, here.first_ns, here.last_ns, here.min_margins) == \
        (child.samples, child.first_ns, child.last_ns, child.min_margins)
    assert list(here.problems.items()) == list(child.problems.items())  # in one order
    assert here.problems  # the filters' start at least
    assert here.events == child.events
    assert here.first_ns == 10_000_000_000
    assert here.last_ns == 10_000_000_000 + (SAMPLES - 1) * 1_000_000
    assert here.table is None  # not kept unless asked
    with here.csv.open() as stream:
        margins = np.array([float(r['cop_margin']) for r in csv.DictReader(stream)])
    assert here.min_margins['cop'] == pytest.approx(margins.min(), rel=1e-8)


def test_a_files_process_started_early_is_used_or_stopped(standing_bag: Path,
                                                          tmp_path: Path) -> None:
    """The CLI starts the files' process before its imports: analyze takes it for a long
    bag (the same files), stops it for a short one and when it fails before needing it."""
    params = load_params(PARAMS)
    here = analyze(standing_bag, params, out_dir=tmp_path / 'here', files_process=False,
                   batch_size=64)
    child = early_files_child(Path('no bag'))  # no metadata: may be long
    assert child is not None  # two cores here
    used = analyze(standing_bag, params, out_dir=tmp_path / 'used', files_process=True,
                   batch_size=64, files_child=child)
    assert child.process.wait(timeout=30) == 0  # it wrote the files and exits
    for name in ('stability.csv', 'events.csv', 'stability.mcap'):
        assert (tmp_path / 'here' / name).read_bytes() == \
            (tmp_path / 'used' / name).read_bytes(), name
    assert list(used.problems.items()) == list(here.problems.items())
    for folder, kwargs in (('short', {}), ('missing', {'bag_path': tmp_path / 'none'})):
        child = early_files_child(Path('no bag'))
        assert child is not None
        arguments = {'bag_path': standing_bag, 'params': params,
                     'out_dir': tmp_path / folder, 'files_child': child, **kwargs}
        if folder == 'missing':
            with pytest.raises(StabilityMonitorError):
                analyze(**arguments)  # type: ignore[arg-type]
        else:  # 400 rows: written here
            assert analyze(**arguments).samples == SAMPLES  # type: ignore[arg-type]
        assert child.process.poll() is not None, folder  # stopped, not left running
    # Started only for a bag whose metadata counts enough messages (or has none).
    assert (standing_bag / 'metadata.yaml').is_file()
    assert early_files_child(standing_bag) is None  # 400 samples


@pytest.mark.parametrize('name', ['stability.csv', 'stability.png'])
def test_files_that_cannot_be_written_are_an_error(standing_bag: Path, tmp_path: Path,
                                                   name: str) -> None:
    """The same error whichever process writes the file (the PNG: the figure's)."""
    params = load_params(PARAMS)
    for process in (False, True):
        out = tmp_path / str(process)
        (out / name).mkdir(parents=True)  # a folder where the file goes
        with pytest.raises(StabilityMonitorError, match='cannot write the analysis files: '
                           r'\[Errno 21\] Is a directory'):
            analyze(standing_bag, params, out_dir=out, files_process=process)


def test_a_dead_files_process_is_an_error(standing_bag: Path, tmp_path: Path,
                                          monkeypatch: pytest.MonkeyPatch) -> None:
    """The process writing the files is killed mid-analysis: analyze says so."""
    add = FilesProcess.add

    def kill_then_add(self: FilesProcess, *args: object) -> None:
        self._child.process.kill()
        self._child.process.wait()
        add(self, *args)  # type: ignore[arg-type]

    monkeypatch.setattr(FilesProcess, 'add', kill_then_add)
    with pytest.raises(StabilityMonitorError, match='the process writing the files died'):
        analyze(standing_bag, load_params(PARAMS), out_dir=tmp_path, files_process=True,
                batch_size=50)


def _filled_files(bag_dir: Path, out_dir: Path) -> AnalysisFiles:
    """The analysis files of ``bag_dir`` written in this process, every row in, not closed."""
    from stability_monitor.core import InputSession, StabilityMonitor
    from stability_monitor.io.bag import InputBag

    params = load_params(PARAMS)
    robot = RobotModel(URDF)
    out_dir.mkdir(parents=True)
    spec = FilesSpec(out_dir, params, robot.urdf, SAMPLES, robot.mass * params.gravity,
                     title=bag_dir.name)
    files = AnalysisFiles(spec, robot)  # before the monitor, as in analyze
    session = InputSession(StabilityMonitor(robot, params), files.add, capacity=64,
                           keep_failed_rows=True)
    with InputBag(bag_dir, params) as bag:
        for event in bag.events():
            event.feed(session)
    session.finish()
    return files


@pytest.mark.parametrize('figure', ['its process', 'none', 'dead'])
def test_the_figure_is_the_same_whichever_process_draws_it(
        standing_bag: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        figure: str) -> None:
    """The files' process hands the figure to the figure's process and closes its files
    meanwhile; without one (it could not start) or when it died, it draws the figure
    itself: the same PNG as an analysis in one process."""
    from stability_monitor import analysis_files, child

    params = load_params(PARAMS)
    here = analyze(standing_bag, params, out_dir=tmp_path / 'here', files_process=False,
                   batch_size=64)
    assert here.plot is not None
    if figure == 'its process':  # the whole way: the files' process starts the figure's
        there = analyze(standing_bag, params, out_dir=tmp_path / 'child', files_process=True,
                        batch_size=64)
        assert there.plot is not None
        assert there.plot.read_bytes() == here.plot.read_bytes()
    drawn_here = []
    draw = analysis_files.draw_figure

    def draw_here(summary: analysis_files.FilesSummary, spec: analysis_files.FilesSpec
                  ) -> None:
        drawn_here.append(summary.figure is not None)
        draw(summary, spec)
    monkeypatch.setattr(analysis_files, 'draw_figure', draw_here)
    # How the files' process closes (analysis_files.serve), here.
    files = _filled_files(standing_bag, tmp_path / 'there')
    drawer = None if figure == 'none' else child.early_figure_child()
    if figure == 'dead':
        assert drawer is not None
        drawer.process.kill()
        drawer.process.wait()
    summary = analysis_files._close(files, drawer)
    assert summary.plot == tmp_path / 'there' / 'stability.png'
    assert summary.plot.read_bytes() == here.plot.read_bytes()
    assert summary.figure is None
    assert drawn_here == ([] if figure == 'its process' else [True])
    assert drawer is None or drawer.process.poll() is not None  # ended, not left running


def test_the_figure_process_imports_matplotlib_at_the_lowest_priority() -> None:
    """It imports no numba and no Pinocchio (the figure's modules read criteria without
    the kernels), runs at niceness 19, and ends without drawing when the pipes close."""
    from stability_monitor.child import FIGURE_NICENESS, early_figure_child

    done = subprocess.run(
        [sys.executable, '-c', 'import sys, stability_monitor.plot; '
         'print(*(name in sys.modules for name in ("numba", "pinocchio", "matplotlib")))'],
        capture_output=True, text=True, timeout=120, check=True)
    assert done.stdout.split() == ['False', 'False', 'True']
    started = early_figure_child()
    assert started is not None
    stat = Path(f'/proc/{started.process.pid}/stat')
    niceness = None
    for _ in range(200):
        fields = stat.read_text().rsplit(')', 1)[1].split()
        niceness = int(fields[16])  # the 19th field of /proc/PID/stat
        if niceness == FIGURE_NICENESS:
            break
        time.sleep(0.05)
    assert niceness == FIGURE_NICENESS
    assert started.close() == 0  # no figure asked: it ends


def test_the_figure_process_ends_with_the_process_that_started_it() -> None:
    """Its files' process killed (by the analysis, on an error before the hand-over): the
    figure's process ends at once, not after its imports (child.die_with_parent)."""
    parent = subprocess.Popen(
        [sys.executable, '-c',
         'import subprocess, sys, time\n'
         'child = subprocess.Popen([sys.executable, "-c", "import time; '
         'from stability_monitor.child import die_with_parent; '
         'print(die_with_parent(), flush=True); time.sleep(60)"])\n'
         'print(child.pid, flush=True)\n'
         'time.sleep(60)\n'],
        stdout=subprocess.PIPE, text=True)
    assert parent.stdout is not None
    lines = sorted(parent.stdout.readline().strip() for _ in range(2))  # either order
    assert lines[1] == 'True'  # set while its parent lives
    pid = int(lines[0])
    stat = Path(f'/proc/{pid}/stat')
    parent.kill()
    parent.wait()
    for _ in range(100):  # 5 s at most; its sleep is 60 s
        if not stat.exists() or stat.read_text().rsplit(')', 1)[1].split()[0] == 'Z':
            break
        time.sleep(0.05)
    else:
        pytest.fail('the child outlived its parent')


def test_a_script_without_a_main_guard_can_analyze(standing_bag: Path, tmp_path: Path) -> None:
    """The files' process is a fresh interpreter, not multiprocessing's spawn (which would
    run this script again in the child)."""
    script = tmp_path / 'script.py'
    script.write_text(
        'from pathlib import Path\n'
        'from stability_monitor.analyze import analyze\n'
        'from stability_monitor.core import load_params\n'
        f'summary = analyze(Path({str(standing_bag)!r}), load_params(Path({str(PARAMS)!r})), '
        f'out_dir=Path({str(tmp_path / "out")!r}), files_process=True)\n'
        'print("rows", summary.samples)\n')
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                          timeout=300, check=False)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ['rows', str(SAMPLES)]


def test_the_files_process_runs_this_processs_package(standing_bag: Path, tmp_path: Path,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    """Started from a folder holding another copy of the package (a source checkout),
    the files' process still imports the one this process runs, not the folder's."""
    decoy = tmp_path / 'stability_monitor'
    decoy.mkdir()
    (decoy / '__init__.py').write_text("raise ImportError('the copy in the working directory')\n")
    monkeypatch.chdir(tmp_path)
    summary = analyze(standing_bag, load_params(PARAMS), out_dir=tmp_path / 'out',
                      files_process=True, write_bag=False, write_plot=False)
    assert summary.samples == SAMPLES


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


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open() as stream:
        return list(csv.DictReader(stream))


def test_missing_joints_give_empty_rows_and_an_error(tmp_path: Path) -> None:
    bag = tmp_path / 'few_joints'
    robot = RobotModel(URDF)
    write_standing_bag(bag, joints=robot.joint_names[:-2])
    out = tmp_path / 'o'
    code, line = _error_line(['analyze', str(bag), '--params', str(PARAMS), '--out', str(out)])
    assert code == 1
    assert f'none of the {SAMPLES} joint_states samples could be analysed' in line
    assert 'joint_states lacks 2 model joint(s): right_shoulder_yaw, right_elbow' in line
    rows = _rows(out / 'stability.csv')
    assert len(rows) == SAMPLES  # no data lost: one (empty) row per sample
    assert {row['level'] for row in rows} == {'2'}
    assert {row['com_x'] for row in rows} == {''}
    assert float(rows[5]['t']) == pytest.approx(10.005, abs=1e-9)


def test_unknown_wrench_frame_withholds_what_needs_that_wrench(tmp_path: Path) -> None:
    """Like the node: the wrench is dropped on arrival, the foot's contact state is unknown,
    so the support polygon, every margin, the FRI and the measured points are withheld;
    the model quantities remain."""
    bag = tmp_path / 'bad_frame'
    write_standing_bag(bag, wrench_frame='left_ankle_sensor')
    summary = analyze(bag, load_params(PARAMS), out_dir=tmp_path / 'o', write_plot=False)
    assert summary.samples == SAMPLES
    assert summary.failed == 0
    dropped = ("left_foot wrench dropped: wrench of 'left_foot' is in frame "
               "'left_ankle_sensor', which is not in the URDF")
    assert summary.problems[dropped] == SAMPLES
    rows = _rows(summary.csv)
    assert len(rows) == SAMPLES
    row = rows[100]
    assert row['com_x']
    assert row['zmp_x']
    assert row['cp_x']
    for empty in ('cop_x', 'zram_x', 'fri_x', 'hgdot_meas_x', 'zmp_margin', 'cp_margin',
                  'gcom_margin', 'cop_left_foot_x'):
        assert row[empty] == '', empty
    assert row['cop_right_foot_x'] != ''
    assert row['level'] == '1'
    assert summary.bag is not None
    with summary.bag.open('rb') as stream:
        info = make_reader(stream).get_summary()
    assert info is not None
    counts = {info.channels[cid].topic: n
              for cid, n in info.statistics.channel_message_counts.items()}
    assert counts['/stability_monitor/zmp'] == SAMPLES - 2  # velocities differentiated
    assert '/stability_monitor/support_polygon' not in counts
    assert '/stability_monitor/cop' not in counts


def test_undecodable_messages_cost_only_themselves(tmp_path: Path) -> None:
    """A corrupt joint_states message is an empty row at its log time; a corrupt wrench is
    skipped; the rest of the bag is analysed as if they were not there."""
    good = tmp_path / 'good'
    write_standing_bag(good)
    bad = tmp_path / 'bad'
    corrupt_at = {'/joint_states': {150}, '/left_foot/wrench': {200}}
    seen: dict[str, int] = {}
    with AnyReader([good], default_typestore=TYPESTORE) as reader, \
            Writer(bad, version=9) as writer:
        conns = {c.topic: writer.add_connection(c.topic, c.msgtype, typestore=TYPESTORE)
                 for c in reader.connections}
        for connection, log_time, raw in reader.messages():
            k = seen.get(connection.topic, 0)
            seen[connection.topic] = k + 1
            cut = k in corrupt_at.get(connection.topic, ())
            writer.write(conns[connection.topic], log_time,
                         raw[:9] if cut else raw)  # cut: a name count, then nothing
    params = load_params(PARAMS)
    reference = analyze(good, params, out_dir=tmp_path / 'ref', write_bag=False,
                        write_plot=False)
    summary = analyze(bad, params, out_dir=tmp_path / 'o', write_bag=False, write_plot=False)
    assert summary.samples == SAMPLES
    assert summary.failed == 1
    assert sum(n for reason, n in summary.problems.items()
               if reason.startswith('cannot decode a ')) == 2
    rows, expected = _rows(summary.csv), _rows(reference.csv)
    assert rows[150]['level'] == '2'
    assert rows[150]['com_x'] == ''
    assert float(rows[150]['t']) == pytest.approx(10.150, abs=1e-9)  # its log time
    assert rows[140] == expected[140]
    # The left wrench of sample 200 was lost: sample 200 uses the one of 199 (1 ms old).
    assert rows[199] == expected[199]
    assert float(rows[300]['cop_x']) == pytest.approx(float(expected[300]['cop_x']), abs=1e-9)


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


def _killed_recording(source: Path, target: Path, keep: float) -> Path:
    """``source`` as a killed recorder leaves it: small chunks (as ``ros2 bag record``
    writes them), no metadata.yaml, the file cut at ``keep`` of its length."""
    target.mkdir()
    mcap = target / f'{target.name}_0.mcap'
    with AnyReader([source], default_typestore=TYPESTORE) as reader, \
            McapWriter(mcap, chunk_size=16_384) as writer:
        for connection, log_time, raw in reader.messages():
            writer.write(connection.topic, connection.msgtype, log_time, raw)
    data = mcap.read_bytes()
    mcap.write_bytes(data[:int(len(data) * keep)])
    return target


def test_a_killed_recording_is_analysed_up_to_the_damage(standing_bag: Path,
                                                         tmp_path: Path) -> None:
    """The part before the cut gives the rows the intact bag gives; the CLI says where the
    bag ends and exits 1."""
    params = load_params(PARAMS)
    reference = _rows(analyze(standing_bag, params, out_dir=tmp_path / 'ref',
                              write_bag=False, write_plot=False).csv)
    bag = _killed_recording(standing_bag, tmp_path / 'killed', keep=0.6)
    summary = analyze(bag, params, out_dir=tmp_path / 'o', write_bag=False, write_plot=False)
    assert 'killed_0.mcap is cut short or damaged at byte' in summary.damage
    rows = _rows(summary.csv)
    assert 100 < len(rows) < SAMPLES  # whole chunks up to the cut
    assert rows == reference[:len(rows)]
    out = tmp_path / 'cli'
    code, line = _error_line(['analyze', str(bag), '--params', str(PARAMS), '--out', str(out),
                              '--no-plot'])
    assert code == 1
    assert 'is damaged: killed_0.mcap is cut short or damaged at byte' in line
    assert f'the outputs cover the {len(rows)} joint_states samples before it (up to t = ' \
        in line
    assert len(_rows(out / 'stability.csv')) == len(rows)
    # Cut inside the first chunk: nothing to analyse, one line.
    early = _killed_recording(standing_bag, tmp_path / 'early', keep=0.01)
    code, line = _error_line(['analyze', str(early), '--params', str(PARAMS),
                              '--out', str(tmp_path / 'o2')])
    assert code == 1
    assert 'cannot read bag' in line
    assert 'with nothing readable before it' in line


def test_output_folder_is_a_bag_with_the_robot(standing_bag: Path, tmp_path: Path) -> None:
    """``analyze``'s output folder is a rosbag2 bag (metadata.yaml + MCAP with compressed
    chunks): it reads back with rosbags and holds /tf with every URDF link (for the 3D
    panel), /robot_description offered transient local, and the markers."""
    import pinocchio as pin

    out = tmp_path / 'out'
    summary = analyze(standing_bag, load_params(PARAMS), out_dir=out, write_plot=False)
    assert summary.bag is not None
    assert (out / 'metadata.yaml').exists()
    links = {f.name for f in RobotModel(URDF).model.frames if f.type == pin.FrameType.BODY}
    children: set[str] = set()
    with AnyReader([out], default_typestore=TYPESTORE) as reader:
        topics = {c.topic: c for c in reader.connections}
        assert '/robot_description' in topics
        assert '/stability_monitor/markers' in topics
        assert '/stability_monitor/external_wrench' in topics
        qos = topics['/robot_description'].ext.offered_qos_profiles
        assert qos[0].durability.name.lower() == 'transient_local', qos
        for connection, _, raw in reader.messages(connections=[topics['/tf']]):
            msg = reader.deserialize(raw, connection.msgtype)
            children |= {t.child_frame_id for t in msg.transforms}
    assert children == links
    with (out / 'stability.mcap').open('rb') as stream:
        chunks = make_reader(stream).get_summary().chunk_indexes
    assert chunks
    assert {c.compression for c in chunks} == {'zstd'}


def test_the_files_process_is_for_long_bags_on_two_cores() -> None:
    from stability_monitor.analysis_files import PROCESS_MIN_ROWS, use_process

    cores = len(os.sched_getaffinity(0))
    assert use_process(None, PROCESS_MIN_ROWS) == (cores >= 2)
    assert not use_process(None, PROCESS_MIN_ROWS - 1)  # its start-up would cost more
    assert use_process(True, 10)
    assert not use_process(False, 10**6)


def test_the_figure_keeps_a_bounded_sample_not_views_of_the_batches(standing_bag: Path) -> None:
    """What the figure keeps of a bag is bounded by its buckets and trajectory points,
    whatever the bag's length; nothing it keeps holds a batch alive (a strided view would
    keep every row)."""
    from stability_monitor.core import InputSession, StabilityMonitor
    from stability_monitor.figure import FigureData
    from stability_monitor.io.bag import InputBag
    from stability_monitor.io.table import csv_columns, table_rows

    params = load_params(PARAMS)
    monitor = StabilityMonitor(RobotModel(URDF), params)
    contacts = monitor.contact_names
    figure = FigureData(contacts, csv_columns(contacts), SAMPLES, buckets=20, path_points=50)

    def sink(criteria: object, arrivals: list[int]) -> None:
        figure.add(criteria, table_rows(criteria))  # type: ignore[arg-type]

    session = InputSession(monitor, sink, capacity=37, keep_failed_rows=True)
    with InputBag(standing_bag, params) as bag:
        for event in bag.events():
            event.feed(session)
    session.finish()
    assert figure.rows == SAMPLES
    assert figure.stride == 8
    batches = -(-SAMPLES // 37)
    for name in ('cop', 'zmp'):
        path = figure.path(name)
        assert len(path) <= 50 + batches  # every stride-th row: one more per batch at most
        assert np.isfinite(path).any()
    kept = [a for parts in figure._paths.values() for a in parts] + \
        [a for parts in figure._samples.values() for a in parts]
    assert all(a.base is None for a in kept)  # copies, not views of a batch
    assert all(len(e.points()[0]) <= 2 * 20 for e in figure.series.values())


def test_a_files_process_that_cannot_start(standing_bag: Path, tmp_path: Path,
                                           monkeypatch: pytest.MonkeyPatch) -> None:
    """No interpreter to start: automatic falls back to this process, asked for raises."""
    monkeypatch.setattr(sys, 'executable', str(tmp_path / 'no-python'))
    monkeypatch.setattr('stability_monitor.analysis_files.PROCESS_MIN_ROWS', 1)
    params = load_params(PARAMS)
    summary = analyze(standing_bag, params, out_dir=tmp_path / 'auto', write_bag=False,
                      write_plot=False)
    assert summary.samples == SAMPLES
    with pytest.raises(StabilityMonitorError, match=r'cannot start the process writing the '
                       r'files .*files_process=False'):
        analyze(standing_bag, params, out_dir=tmp_path / 'asked', files_process=True)


def test_messages_to_a_helper_process_keep_their_arrays() -> None:
    """A batch goes through the pipe with its arrays out of band (pickle protocol 5):
    they come back equal and writable (the files process writes the rows into them),
    empty and strided ones too; the other end gone is EOFError."""
    import multiprocessing
    import threading

    from stability_monitor.child import recv, send

    reading, writing = multiprocessing.Pipe(duplex=False)
    message = ('add', {'q': np.arange(600_000.0).reshape(-1, 6), 'empty': np.zeros((0, 3)),
                       'strided': np.arange(20.0)[::3], 'flags': np.ones(7, dtype=bool)},
               [1, 2, 3])
    sender = threading.Thread(target=send, args=(writing, message))
    sender.start()  # 4.8 MB: more than the pipe holds
    kind, arrays, times = recv(reading)
    sender.join()
    assert (kind, times) == ('add', [1, 2, 3])
    for name, sent in message[1].items():
        got = arrays[name]
        assert got.dtype == sent.dtype, name
        assert np.array_equal(got, sent), name
        assert got.flags.writeable, name
    arrays['q'][0, 0] = -1.0
    writing.close()
    with pytest.raises(EOFError):
        recv(reading)
