"""Benchmark ``stability-monitor analyze`` against a plain rosbags read + deserialize.

Not a test. Writes (and caches) 60 s, 1 kHz bags: the project's humanoid simulated in
MuJoCo (standing, swaying, single support), and Talos from example-robot-data when it is
installed (synthetic smooth joint motion, static double-support wrenches). For each bag it
measures, in the same run:

* baseline: ``AnyReader`` over every input message + ``deserialize_cdr`` of each;
* ``analyze`` writing the CSV only, and with the output MCAP and the plot (in this process,
  start-up paid by the first run; the files written by a second process, as by default,
  and by this one);
* ``stability-monitor analyze`` as a user runs it (all outputs, a fresh process: imports,
  model, kernel loading included), with its peak RSS;
* where the time goes: read + fast decode, per-sample measurement (Pinocchio, filters),
  the compiled criteria kernel, CSV writing, output-bag writing.

Run: ``python bench/bench_analyze.py [--seconds 60] [--cache DIR]``; with
``--against TREE [--rounds 3]`` this tree and another one (a git worktree of an older
commit, recent enough to run this file) run in turn instead: the CLI and the per-sample
stages of each, the comparison this machine's drift allows. With ``--pairs N`` the
baseline and the CLI run in turn, N times: each pair's ratio (the two a few seconds
apart, where the machine's speed changes by 2x within minutes) and their median (with
``--against TREE`` too, that tree's CLI in pairs of its own, in turn with this one's).
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer

from stability_monitor.analyze import analyze
from stability_monitor.core import InputSession, RobotModel, StabilityMonitor, load_params
from stability_monitor.core.base_state import fixed_frame_motion
from stability_monitor.core.params import Params
from stability_monitor.io import messages
from stability_monitor.io.bag import (
    JOINT_STATE,
    ODOMETRY,
    TYPESTORE,
    WRENCH_STAMPED,
    InputBag,
)
from stability_monitor.io.output_bag import OutputBag
from stability_monitor.io.table import ResultTable
from stability_monitor.io.writer import McapWriter

ROOT = Path(__file__).resolve().parent.parent


def humanoid_bag(path: Path, seconds: float) -> Path:
    from stability_monitor.sim.humanoid import HumanoidSim
    from stability_monitor.sim.record import record
    from stability_monitor.sim.scenario import Scenario

    params = load_params(ROOT / 'config' / 'sm_humanoid.yaml')
    sim = HumanoidSim(Path(params.robot_description_file), params, sensor_frames={
        'left_foot': 'left_ft_sensor_link', 'right_foot': 'right_ft_sensor_link'})
    record(sim, Scenario('single_support', sim.joint_names), path, params, duration=seconds)
    return path


def talos_urdf() -> Path | None:
    try:
        import cmeel  # noqa: F401 - installed with example-robot-data
    except ImportError:
        return None
    for entry in sys.path:
        candidate = (Path(entry) / 'cmeel.prefix' / 'share' / 'example-robot-data' / 'robots'
                     / 'talos_data' / 'robots' / 'talos_full_v2.urdf')
        if candidate.is_file():
            return candidate
    return None


def talos_bag(path: Path, urdf: Path, seconds: float) -> Path:
    """Smooth random joint motion, base fixed, each foot carrying half the weight."""
    os.environ['TALOS_URDF'] = str(urdf)
    params = load_params(ROOT / 'config' / 'talos.yaml')
    robot = RobotModel(urdf)
    model, data = robot.model, robot.model.createData()
    q = pin.neutral(model)
    pin.framesForwardKinematics(model, data, q)
    lift = -min(data.oMf[model.getFrameId(f'{s}_sole_link')].translation[2]
                for s in ('left', 'right'))
    rng = np.random.default_rng(0)
    nj = len(robot.joint_names)
    amplitude, frequency, phase = 0.05 * rng.random(nj), 0.2 + rng.random(nj), rng.random(nj)
    weight = robot.mass * 9.81
    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    with writer:
        joints = writer.add_connection('/joint_states', JOINT_STATE, typestore=TYPESTORE)
        odom = writer.add_connection('/odom', ODOMETRY, typestore=TYPESTORE)
        wrench = {s: writer.add_connection(f'/{s}_foot/wrench', WRENCH_STAMPED,
                                           typestore=TYPESTORE) for s in ('left', 'right')}
        for k in range(round(seconds * 1000)):
            t = k * 1e-3
            stamp = 1_700_000_000_000_000_000 + k * 1_000_000
            w = 2 * np.pi * frequency
            position = amplitude * np.sin(w * t + phase)
            velocity = amplitude * w * np.cos(w * t + phase)
            for side in ('left', 'right'):
                writer.write(wrench[side], stamp, messages.wrench_stamped(
                    stamp, f'leg_{side}_6_link', np.array([0.0, 0.0, weight / 2]),
                    np.zeros(3)))
            writer.write(odom, stamp, messages.odometry(
                stamp, 'world', 'base_link', np.array([0.0, 0.0, lift]),
                np.array([0.0, 0.0, 0.0, 1.0]), np.zeros(3), np.zeros(3)))
            writer.write(joints, stamp, messages.joint_state(stamp, robot.joint_names,
                                                             position, velocity))
    del params
    return path


def baseline(path: Path) -> tuple[float, int]:
    """Seconds to read and deserialize every message; number of joint-state samples."""
    start = time.perf_counter()
    samples = 0
    with AnyReader([path], default_typestore=TYPESTORE) as reader:
        for connection, _, raw in reader.messages():
            TYPESTORE.deserialize_cdr(raw, connection.msgtype)
            samples += connection.topic == '/joint_states'
    return time.perf_counter() - start, samples


@dataclass
class Measured:
    """A bag read and measured, each stage timed; ``session`` holds the measured rows."""

    read_s: float
    measure_s: float
    samples: int
    robot: RobotModel
    params: Params
    session: InputSession
    kept: list[tuple[Any, list[int]]]


def read_and_measure(path: Path, params_file: Path, urdf: Path | None,
                     prepare: Callable[[StabilityMonitor], None] | None = None) -> Measured:
    """Read + decode every input, then pair and measure them, without the criteria.

    ``prepare`` is given the monitor before the first sample (to record what it does).
    """
    params = load_params(params_file)
    start = time.perf_counter()
    with InputBag(path, params) as bag:
        events = list(bag.events())
    read_s = time.perf_counter() - start
    robot = RobotModel(urdf or Path(params.robot_description_file))
    n = sum(e.kind == 'joints' for e in events)
    kept: list[tuple[Any, list[int]]] = []
    # capacity n + 1: the kernel runs once, at the caller's flush, not inside the loop
    monitor = StabilityMonitor(robot, params)
    if prepare is not None:
        prepare(monitor)
    session = InputSession(monitor, lambda c, a: kept.append((c, a)), capacity=n + 1)
    start = time.perf_counter()
    for event in events:
        event.feed(session)
    while session.waiting:  # the last joint states, without computing the criteria
        session.poll(session.deadline_ns())
    complete = getattr(monitor, 'complete', None)  # the rows staged by measure (older
    if complete is not None:                       # trees, run by --against, have none)
        complete(session.batch)
    return Measured(read_s, time.perf_counter() - start, n, robot, params, session, kept)


def pinocchio_alone(path: Path, params_file: Path, urdf: Path | None) -> float:
    """Seconds the Pinocchio calls of ``measure`` take alone, in a plain loop.

    The states each row was measured with (recorded in a pass of their own): per row the
    centroidal call and each contact's two frame placements, and for a row whose FRI was
    reconstructed, that reconstruction's calls. The floor of a per-sample ``measure``.
    """
    rows: list[tuple[np.ndarray, np.ndarray, np.ndarray | None]] = []
    fri: list[tuple[np.ndarray, np.ndarray, np.ndarray, int]] = []
    staged_fri: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                           int]] = []

    def record(monitor: StabilityMonitor) -> None:
        centroidal, fri_wrench = monitor._centroidal, monitor._fri_wrench

        def record_row(q: np.ndarray, v: np.ndarray, a: np.ndarray | None) -> None:
            rows.append((q.copy(), v.copy(), None if a is None else a.copy()))
            centroidal(q, v, a)

        def record_fri(q: np.ndarray, v: np.ndarray, a: np.ndarray, frame: int
                       ) -> np.ndarray:
            fri.append((q.copy(), v.copy(), a.copy(), frame))
            return fri_wrench(q, v, a, frame)

        fri_staged = getattr(monitor, '_fri_staged', None)  # older trees: _fri_wrench

        def record_fri_staged(staged: Any, batch: Any, n: int) -> None:
            fri_staged(staged, batch, n)
            for s in np.flatnonzero(staged.stance[:n] >= 0).tolist():
                staged_fri.append((staged.q[s].copy(), staged.v[s].copy(),
                                   staged.a[s].copy(), staged.fixed_v[s].copy(),
                                   staged.fixed_a[s].copy(),
                                   monitor.contacts[staged.stance[s]].frame_id))

        monitor._centroidal = record_row  # type: ignore[method-assign]
        monitor._fri_wrench = record_fri  # type: ignore[method-assign,assignment]
        if fri_staged is not None:
            monitor._fri_staged = record_fri_staged  # type: ignore[method-assign]

    monitor = read_and_measure(path, params_file, urdf, record).session.monitor
    model, data, fixed = monitor.model, monitor.data, monitor.fixed_data
    frames = [f for c in monitor.contacts for f in (c.frame_id, *c.wrench_frames.values())]
    start = time.perf_counter()
    for q, v, a in rows:
        if a is None:
            pin.computeCentroidalMomentum(model, data, q, v)
        else:
            pin.computeCentroidalMomentumTimeVariation(model, data, q, v, a)
        for frame in frames:
            pin.updateFramePlacement(model, data, frame)
    for q, v, a, frame in fri:
        v_fixed, a_fixed = fixed_frame_motion(model, fixed, q, v, a, frame)
        pin.computeCentroidalMomentumTimeVariation(model, fixed, q, v_fixed, a_fixed)
    local = pin.ReferenceFrame.LOCAL
    for q, v, a, v_fixed, a_fixed, frame in staged_fri:  # the staged rows' FRI
        pin.forwardKinematics(model, fixed, q, v, a)
        pin.getFrameVelocity(model, fixed, frame, local)
        pin.getFrameAcceleration(model, fixed, frame, local)
        pin.computeCentroidalMomentumTimeVariation(model, fixed, q, v_fixed, a_fixed)
    return time.perf_counter() - start


def breakdown(path: Path, params_file: Path, urdf: Path | None) -> dict[str, float]:
    """Seconds spent in each stage of analyze, measured stage by stage."""
    measured = read_and_measure(path, params_file, urdf)
    robot, params, session, kept = (measured.robot, measured.params, measured.session,
                                    measured.kept)
    monitor, n = session.monitor, measured.samples
    out = {'read + fast decode': measured.read_s,
           'pairing + measure (per sample: mapping, base, filters, Pinocchio, FRI)':
           measured.measure_s,
           '  of which the Pinocchio calls alone (in a plain loop)':
           pinocchio_alone(path, params_file, urdf)}
    start = time.perf_counter()
    session.flush()
    criteria, log_times = kept[0]
    out['criteria (compiled kernel)'] = time.perf_counter() - start
    folder = Path(tempfile.mkdtemp())
    start = time.perf_counter()
    table = ResultTable(monitor.contact_names, capacity=n)
    table.add(criteria, monitor.contact_names)
    table.write_csv(folder / 'stability.csv')
    out['CSV'] = time.perf_counter() - start
    start = time.perf_counter()
    with McapWriter(folder / 'stability.mcap') as writer:
        OutputBag(writer, robot, params).write(criteria, log_times)
    out['output MCAP'] = time.perf_counter() - start
    shutil.rmtree(folder)
    return out


#: Runs the CLI as the console script does (``cli.console``, which exits without the
#: interpreter's clean-up after analyze; ``main`` in a tree older than it) and prints its
#: peak RSS (VmHWM: of this process image only; a forked child's ru_maxrss would also
#: count the parent's pages), then the largest of the children's (the process writing the
#: files: a fresh interpreter, so its own pages), just before the process exits.
_CLI = """import os, resource, sys
from stability_monitor import cli

def report():
    status = open('/proc/self/status').read()
    print('VmHWM', status.split('VmHWM:')[1].split()[0], file=sys.stderr)
    while True:  # the children are not waited for when they answered: their peaks count
        try:  # only once they are (the figure's, a grandchild, through the files process)
            os.waitpid(-1, 0)
        except ChildProcessError:
            break
    print('CHILD', resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss, file=sys.stderr)

exit_now = os._exit
def reported_exit(code):
    report()
    exit_now(code)
os._exit = reported_exit
if hasattr(cli, 'console'):
    cli.console()
try:
    code = cli.main(sys.argv[1:])
finally:
    report()
sys.exit(code)
"""


def cli(path: Path, params_file: Path, urdf: Path | None, tree: Path | None = None
        ) -> tuple[float, float, float]:
    """Wall time [s] and peak RSS [MiB] of ``stability-monitor analyze`` in a fresh process,
    and of its child writing the files (0 without one); ``tree``: that tree's code."""
    folder = Path(tempfile.mkdtemp())
    command = [sys.executable, '-c', _CLI, 'analyze', str(path), '--params', str(params_file),
               '--out', str(folder / 'out')]
    if urdf is not None:
        command += ['--urdf', str(urdf)]
    start = time.perf_counter()
    done = subprocess.run(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                          text=True, check=False, env=_env(tree))
    seconds = time.perf_counter() - start
    shutil.rmtree(folder)
    if done.returncode:
        raise RuntimeError(f'{" ".join(command)} exited with {done.returncode}:\n'
                           f'{done.stderr}')
    peak_kib = int(done.stderr.rsplit('VmHWM', 1)[1].split()[0])
    child_kib = int(done.stderr.rsplit('CHILD', 1)[1].split()[0])
    return seconds, peak_kib / 1024, child_kib / 1024


def _env(tree: Path | None) -> dict[str, str]:
    """The environment of a process running ``tree``'s code (None: this one's, installed
    editable). PYTHONSAFEPATH: ``python -c`` would otherwise put the working directory
    first on ``sys.path``, and run from a project root, that tree's code (this one's)
    instead of ``tree``'s."""
    env = {**os.environ, 'PYTHONSAFEPATH': '1'}
    if tree is not None:
        env['PYTHONPATH'] = str(tree)
    return env


def stages(path: Path, params_file: Path, urdf: Path | None, tree: Path) -> tuple[float, float]:
    """(read + decode, pairing + measure) in µs a sample, each the fastest of three passes,
    with ``tree``'s code (this file run by it: a tree recent enough for its imports)."""
    done = subprocess.run([sys.executable, __file__, '--stages', str(path), str(params_file),
                           str(urdf or '')], capture_output=True, text=True, check=True,
                          env=_env(tree))
    read, measure = map(float, done.stdout.split())
    return read, measure


def _print_stages(path: Path, params_file: Path, urdf: Path | None) -> None:
    runs = [read_and_measure(path, params_file, urdf) for _ in range(3)]
    n = runs[0].samples
    print(min(r.read_s for r in runs) / n * 1e6, min(r.measure_s for r in runs) / n * 1e6)


def alternate(name: str, path: Path, params_file: Path, urdf: Path | None, other: Path,
              rounds: int, cli_only: bool = False) -> None:
    """This tree and ``other`` in turn, ``rounds`` times: the CLI and the per-sample stages
    (the machine's drift over minutes, 20-40 % here, hits both alike); with ``cli_only``
    the CLI alone (pairs closer in time), then each tree's median and fastest."""
    print(f'\n## {name}: this tree against {other}, alternated')
    print('| tree | CLI, all outputs [s] | read + decode [µs] | pairing + measure [µs] |\n'
          '|---|---|---|---|')
    times: dict[str, list[float]] = {}
    for _ in range(rounds):
        for label, tree in (('this tree', ROOT), (str(other), other.resolve())):
            seconds = cli(path, params_file, urdf, tree)[0]
            times.setdefault(label, []).append(seconds)
            read, measure = (float('nan'),) * 2 if cli_only else stages(path, params_file,
                                                                        urdf, tree)
            print(f'| {label} | {seconds:.2f} | {read:.1f} | {measure:.1f} |', flush=True)
    for label, values in times.items():
        print(f'{label}: CLI median {statistics.median(values):.2f} s, '
              f'fastest {min(values):.2f} s')


def pairs(name: str, path: Path, params_file: Path, urdf: Path | None, count: int,
          other: Path | None = None) -> None:
    """The baseline and the CLI in turn, ``count`` times: each pair's ratio, the median.

    With ``other`` (a tree), its CLI too, each in a pair of its own, in turn with ours.
    """
    print(f'\n## {name}: the baseline and the CLI in turn')
    print('| pair | tree | baseline [s] | CLI, all outputs [s] | ratio |\n'
          '|---|---|---|---|---|')
    trees: dict[str, Path | None] = {'this tree': None}
    if other is not None:
        trees[str(other)] = other.resolve()
    ratios: dict[str, list[float]] = {label: [] for label in trees}
    for k in range(count):
        for label, tree in trees.items():
            base_s = baseline(path)[0]
            cli_s = cli(path, params_file, urdf, tree)[0]
            ratios[label].append(cli_s / base_s)
            print(f'| {k + 1} | {label} | {base_s:.2f} | {cli_s:.2f} | '
                  f'{ratios[label][-1]:.2f} |', flush=True)
    for label, values in ratios.items():
        print(f'{label}: median ratio {statistics.median(values):.2f} (from '
              f'{min(values):.2f} to {max(values):.2f})')


def run(name: str, path: Path, params_file: Path, urdf: Path | None) -> None:
    base_s, samples = baseline(path)
    params = load_params(params_file)
    timings = {}
    for label, bag, plot, process in (
            ('analyze(), CSV only', False, False, None),
            ('analyze(), CSV + MCAP + plot', True, True, None),
            ('analyze(), CSV + MCAP + plot, files in this process', True, True, False)):
        folder = Path(tempfile.mkdtemp())
        start = time.perf_counter()
        analyze(path, params, out_dir=folder, urdf=str(urdf) if urdf else None,
                write_bag=bag, write_plot=plot, files_process=process)
        timings[label] = time.perf_counter() - start
        shutil.rmtree(folder)
    cli_s, rss, child_rss = cli(path, params_file, urdf)
    timings['stability-monitor analyze (CLI, all outputs, start-up included)'] = cli_s
    print(f'\n## {name}: {samples} joint-state samples ({samples / 1000:.0f} s at 1 kHz)')
    print('| run | seconds | samples/s | ratio to baseline |\n|---|---|---|---|')
    print(f'| baseline: rosbags read + deserialize_cdr | {base_s:.2f} | '
          f'{samples / base_s:,.0f} | 1.00 |')
    for label, seconds in timings.items():
        print(f'| {label} | {seconds:.2f} | {samples / seconds:,.0f} | '
              f'{seconds / base_s:.2f} |')
    print(f'\npeak RSS of the CLI run: {rss:.0f} MiB (its largest child, the files process: '
          f'{child_rss:.0f} MiB)')
    print('\nwhere the time goes (stage by stage, µs per sample):')
    for stage, seconds in breakdown(path, params_file, urdf).items():
        print(f'  {stage:62s} {seconds / samples * 1e6:7.1f}')


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=60.0)
    parser.add_argument('--cache', type=Path, default=ROOT / 'bench' / '.cache')
    parser.add_argument('--against', type=Path, metavar='TREE',
                        help='another tree of the project (git worktree or archive): it and '
                        'this one run in turn, --rounds times, instead')
    parser.add_argument('--rounds', type=int, default=3)
    parser.add_argument('--pairs', type=int, metavar='N',
                        help='the baseline and the CLI in turn, N times, instead')
    parser.add_argument('--cli-only', action='store_true',
                        help='with --against: time the CLI alone (no per-sample stages)')
    parser.add_argument('--stages', nargs=3, metavar=('BAG', 'PARAMS', 'URDF'),
                        help=argparse.SUPPRESS)  # stages() of another tree
    args = parser.parse_args()
    if args.stages is not None:
        bag, params_file, urdf = args.stages
        _print_stages(Path(bag), Path(params_file), Path(urdf) if urdf else None)
        return
    report = run if args.against is None else (
        lambda *bag: alternate(*bag, args.against, args.rounds, args.cli_only))
    if args.pairs:
        report = lambda *bag: pairs(*bag, args.pairs, args.against)  # noqa: E731
    args.cache.mkdir(parents=True, exist_ok=True)
    ours = args.cache / f'sm_humanoid_{args.seconds:.0f}s'
    if not ours.exists():
        print(f'simulating {args.seconds:.0f} s of the humanoid into {ours} ...')
        humanoid_bag(ours, args.seconds)
    report('sm_humanoid (23 joints)', ours, ROOT / 'config' / 'sm_humanoid.yaml', None)
    urdf = talos_urdf()
    if urdf is None:
        print('\n(Talos skipped: pip install example-robot-data)')
        return
    talos = args.cache / f'talos_{args.seconds:.0f}s'
    if not talos.exists():
        talos_bag(talos, urdf, args.seconds)
    os.environ['TALOS_URDF'] = str(urdf)
    report('Talos (44 joints)', talos, ROOT / 'config' / 'talos.yaml', urdf)


if __name__ == '__main__':
    main()
