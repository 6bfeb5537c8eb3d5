"""``stability-monitor``: the command-line front end (subcommands below)."""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING

from .core.errors import StabilityMonitorError

if TYPE_CHECKING:
    from .analyze import AnalysisSummary

PROG = 'stability-monitor'


@contextmanager
def _progress(label: str, unit: str, quiet: bool) -> Iterator[Callable[[int, int], None]]:
    """A progress bar as the ``progress(done, total)`` callback of ``analyze`` and ``batch``.

    Shown on a terminal only: not when quiet, not in CI.
    """
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    with Progress(TextColumn(label), BarColumn(), TextColumn('{task.completed}/{task.total} '
                  f'{unit}'), TimeRemainingColumn(), disable=quiet or not sys.stderr.isatty(),
                  transient=True) as bar:
        task = bar.add_task(label, total=None)

        def progress(done: int, total: int) -> None:
            bar.update(task, completed=done, total=total)

        yield progress


def _analysis_options(parser: argparse.ArgumentParser, params_help: str) -> None:
    """The options ``analyze`` and ``batch`` share."""
    parser.add_argument('--params', type=Path, required=True, help=params_help)
    parser.add_argument('--urdf', help='URDF file (overrides robot_description_file)')
    parser.add_argument('--no-bag', action='store_true', help='do not write stability.mcap')
    parser.add_argument('--no-plot', action='store_true', help='do not write stability.png')
    parser.add_argument('-q', '--quiet', action='store_true', help='print errors only')


#: Events listed at the end of ``analyze`` (the rest are in events.csv).
EVENTS_SHOWN = 12


def events_table(summary: AnalysisSummary) -> list[str]:
    """The stability events of an analysis as a short table (time from the first sample)."""
    events = summary.events
    if not events:
        return ['no stability event']
    first = summary.first_ns or 0
    lines = [f'{len(events)} stability event{"s" * (len(events) != 1)}:',
             f'  {"t [s]":>9} {"duration":>9}  {"kind":<22} {"worst":>12}  about']
    for e in events[:EVENTS_SHOWN]:
        lines.append(f'  {(e.start_ns - first) * 1e-9:9.3f} {e.duration * 1000:7.0f} ms  '
                     f'{e.kind:<22} {e.worst_text:>12}  {e.point or e.contact}'.rstrip())
    if len(events) > EVENTS_SHOWN:
        lines.append(f'  ... {len(events) - EVENTS_SHOWN} more in events.csv')
    return lines


def _analyze(args: argparse.Namespace) -> int:
    from .child import early_files_child

    # Before the imports: the files' process does its own meanwhile (a second each), and
    # the figure's, which it starts, imports matplotlib on the time the two leave.
    files_child = early_files_child(args.bag, figure=not args.no_plot)
    from .analyze import analyze
    from .core.params import load_params

    params = load_params(args.params)
    with _progress('analyzing', 'samples', args.quiet) as progress:
        summary = analyze(args.bag, params, out_dir=args.out, urdf=args.urdf,
                          write_bag=not args.no_bag, write_plot=not args.no_plot,
                          progress=progress, files_child=files_child)
    if not args.quiet:
        rate = summary.samples / summary.seconds if summary.seconds > 0 else 0.0
        print(f'{summary.samples} samples in {summary.seconds:.2f} s ({rate:,.0f}/s); '
              f'{summary.failed} could not be processed')
        for reason, count in summary.problems.most_common(6):
            print(f'  {count:7d} x {reason}')
        for line in events_table(summary):
            print(line)
        for path in (summary.csv, summary.events_csv, summary.bag, summary.plot):
            if path is not None:
                print(f'wrote {path}')
    if summary.damage:
        end = (f' (up to t = {summary.last_ns * 1e-9:.3f} s)' if summary.last_ns is not None
               else '')
        print(f'{PROG} analyze: error: bag {args.bag} is damaged: {summary.damage}; the '
              f'outputs cover the {summary.samples} joint_states samples before it{end}',
              file=sys.stderr)
        return 1
    if summary.samples and summary.failed == summary.samples:
        reason, _ = summary.problems.most_common(1)[0]
        print(f'{PROG} analyze: error: none of the {summary.samples} joint_states samples '
              f'could be analysed ({reason}); the CSV has their empty rows', file=sys.stderr)
        return 1
    return 0


def _batch(args: argparse.Namespace) -> int:
    from .batch import batch

    with _progress('batch', 'bags', args.quiet) as progress:
        result = batch(args.bags, args.params, args.out, jobs=args.jobs,
                       scheduler=args.scheduler, urdf=args.urdf, write_bag=not args.no_bag,
                       write_plot=not args.no_plot, progress=progress)
    if not args.quiet:
        where = f'on {args.scheduler}' if args.scheduler else \
            f'with {result.workers} local worker(s)'
        print(f'{len(result.rows)} bags: {result.analysed} analysed {where}, '
              f'{result.skipped} already done, in {result.seconds:.1f} s; '
              f'{sum(r["events"] for r in result.rows)} events')
        for row in sorted(result.rows, key=lambda r: -r['fall_events'])[:5]:
            if row['fall_events']:
                print(f'  {row["bag"]}: {row["fall_events"]} fall(s), '
                      f'{row["fri_outside_events"]} fri_outside, {row["push_events"]} push')
        print(f'wrote {result.fleet} and {result.events_path}')
    for row in result.rows:
        if row['error']:
            print(f'{PROG} batch: {row["bag"]} ({row["status"]}): {row["error"]}',
                  file=sys.stderr)
    if result.failed:
        print(f'{PROG} batch: error: {len(result.failed)} of {len(result.rows)} bags did not '
              'analyse cleanly (their rows in fleet.parquet say why)', file=sys.stderr)
        return 1
    return 0


def _check(args: argparse.Namespace) -> int:
    from .check import check
    from .core.params import load_params

    findings = check(args.bag, load_params(args.params), urdf=args.urdf)
    for finding in findings:
        print(f'{PROG} check: {finding}')
    if not findings and not args.quiet:
        print(f'{PROG} check: {args.bag}: nothing found')
    return 1 if findings else 0


def _init(args: argparse.Namespace) -> int:
    from .init import guess, parameter_file, summary

    if args.out is not None and args.out.exists() and not args.force:
        print(f'{PROG} init: error: {args.out} exists; pass --force to replace it',
              file=sys.stderr)
        return 1
    found = guess(args.urdf)
    text = parameter_file(found)
    if args.out is None:
        sys.stdout.write(text)
    else:
        try:
            args.out.write_text(text)
        except OSError as err:
            print(f'{PROG} init: error: cannot write {args.out}: {err.strerror}',
                  file=sys.stderr)
            return 1
    for line in summary(found):
        print(f'{PROG} init: {line}', file=sys.stderr if args.out is None else sys.stdout)
    if args.out is not None:
        print(f'{PROG} init: wrote {args.out}; next: edit the CONFIRM lines, then '
              f'`{PROG} check BAG --params {args.out}` on a recording of the robot standing')
    return 0


def _demo(args: argparse.Namespace) -> int:
    from .demo import run_demo

    return run_demo(args.out, scenario_name=args.scenario, duration=args.duration,
                    factor=args.rate, viewer=args.viewer,
                    live=False if args.no_live_view else None)


def _play(args: argparse.Namespace) -> int:
    import rclpy
    from rclpy.executors import ExternalShutdownException

    from .ros.play import play

    rclpy.init(args=args.ros_args)
    try:
        count, damage = play(args.bag, rate=args.rate, clock=args.clock,
                             wait_for=args.wait_for, wait_timeout=args.wait_timeout)
        if not args.quiet:
            print(f'published {count} messages from {args.bag}')
        if damage:
            print(f'{PROG} play: error: bag {args.bag} is damaged: {damage}; replayed the '
                  f'{count} messages before it', file=sys.stderr)
            return 1
    except (KeyboardInterrupt, ExternalShutdownException):
        return 130
    finally:
        rclpy.try_shutdown()
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand."""
    parser = argparse.ArgumentParser(
        prog=PROG, description='Postural stability monitor for bipeds and humanoids.')
    sub = parser.add_subparsers(dest='command', required=True, metavar='COMMAND')

    analyze = sub.add_parser(
        'analyze', help='compute every criterion for a recorded bag',
        description='Read a rosbag2 (MCAP or SQLite3) with joint_states, odometry and foot '
                    'wrenches; write stability.csv, stability.mcap and stability.png.')
    analyze.add_argument('bag', type=Path, help='rosbag2 directory')
    _analysis_options(analyze, 'ROS 2 parameter file (the one the node uses)')
    analyze.add_argument('--out', type=Path, default=Path('stability_out'),
                         help='output folder (default: %(default)s)')
    analyze.set_defaults(run=_analyze)

    fleet = sub.add_parser(
        'batch', help='analyse many bags in parallel (local cores or a Dask cluster)',
        description='Run analyze on every bag (outputs in OUT/<bag name>/), in parallel, '
                    'then write OUT/fleet.parquet (one row per bag) and OUT/events.parquet '
                    '(every stability event). Bags already analysed with the same '
                    'parameters and version are skipped; a bag that fails is a row with '
                    'its error.')
    fleet.add_argument('bags', type=Path, nargs='+', metavar='BAG', help='rosbag2 directories')
    _analysis_options(fleet, 'ROS 2 parameter file (one for every bag)')
    fleet.add_argument('--out', type=Path, required=True, help='output folder')
    fleet.add_argument('--jobs', type=int, default=None,
                       help='local worker processes (default: the CPU count)')
    fleet.add_argument('--scheduler', metavar='ADDRESS',
                       help='Dask distributed scheduler (tcp://host:8786); bags and --out '
                            'must be on storage every worker sees')
    fleet.set_defaults(run=_batch)

    init = sub.add_parser(
        'init', help='write a first parameter file for a biped or humanoid URDF',
        description='Find the two feet (the lowest links of two legs at the neutral pose), '
                    'their sole frames and polygons (from the collision geometry) and the '
                    'root link; write a commented parameter file; say what to confirm.')
    init.add_argument('urdf', type=Path, help='URDF file (package:// meshes are looked up in '
                      'the folders above it)')
    init.add_argument('--out', type=Path, help='parameter file to write (default: stdout)')
    init.add_argument('--force', action='store_true', help='replace --out if it exists')
    init.set_defaults(run=_init)

    doctor = sub.add_parser(
        'check', help='find what is wrong with a recording before trusting its numbers',
        description='Check a rosbag2 recording against the parameters: inputs present, '
                    'rates, stamps, publishing order, frames, joint coverage, and while the '
                    'robot stands still the normal force, its sign, the CoP and the model '
                    'ZMP. One line per finding; exit 1 when something is found.')
    doctor.add_argument('bag', type=Path, help='rosbag2 directory')
    doctor.add_argument('--params', type=Path, required=True,
                        help='ROS 2 parameter file (the one the node uses)')
    doctor.add_argument('--urdf', help='URDF file (overrides robot_description_file)')
    doctor.add_argument('-q', '--quiet', action='store_true', help='print findings only')
    doctor.set_defaults(run=_check)

    run = sub.add_parser(
        'run', help='run the live node (same as stability_monitor_node)',
        description='Run the stability monitor node; arguments after "run" go to ROS, e.g. '
                    '--ros-args --params-file config/sm_humanoid.yaml')
    run.set_defaults(run=None)

    play = sub.add_parser(
        'play', help="replay a bag's messages with their recorded timing",
        description="Publish a bag's messages on their topics with the recorded timing, for "
                    'machines without ros2 bag.')
    play.add_argument('bag', type=Path, help='rosbag2 directory (MCAP or SQLite3)')
    play.add_argument('--rate', type=float, default=1.0, help='speed factor (default 1.0)')
    play.add_argument('--clock', action='store_true', help='also publish /clock')
    play.add_argument('--wait-for', metavar='TOPIC',
                      help='wait until TOPIC has a subscriber before starting')
    play.add_argument('--wait-timeout', type=float, default=10.0,
                      help='seconds to wait for --wait-for (default 10)')
    play.add_argument('-q', '--quiet', action='store_true', help='print errors only')
    play.set_defaults(run=_play)

    demo = sub.add_parser(
        'demo', help='the simulated humanoid through the live monitor',
        description='Run the project humanoid in MuJoCo (the sim extra), publish its '
                    'joint states, odometry and foot wrenches over ROS 2 on this host at '
                    '1 kHz, run the monitor node beside it with a live view, then analyse '
                    'the recording into --out.')
    demo.add_argument('--scenario', default='full',
                      choices=('stand', 'sway', 'single_support', 'tip', 'push', 'full'),
                      help='motion script (default: %(default)s)')
    demo.add_argument('--duration', type=float, default=None,
                      help='seconds to simulate (default: the scenario length)')
    demo.add_argument('--out', type=Path, default=Path('demo_out'),
                      help='output folder (default: %(default)s)')
    demo.add_argument('--rate', type=float, default=1.0,
                      help='real-time factor (default 1.0; 0.5 = half speed)')
    demo.add_argument('--viewer', action='store_true',
                      help="open MuJoCo's viewer (needs a display)")
    demo.add_argument('--no-live-view', action='store_true',
                      help='print phase changes instead of the live terminal view')
    demo.set_defaults(run=_demo)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``stability-monitor`` console script."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ['run'] and not set(argv[1:2]) & {'-h', '--help'}:
        from .ros.node import main as node_main
        return node_main(['stability_monitor', *argv[1:]])
    ros_args: list[str] = []
    if '--ros-args' in argv:
        index = argv.index('--ros-args')
        argv, ros_args = argv[:index], argv[index:]
    parser = build_parser()
    args = parser.parse_args(argv)
    args.ros_args = ['stability-monitor', *ros_args]
    try:
        return int(args.run(args))
    except StabilityMonitorError as err:
        print(f'{PROG} {args.command}: error: {err}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f'{PROG} {args.command}: interrupted', file=sys.stderr)
        return 130


def console() -> None:
    """The ``stability-monitor`` console script: :func:`main`, then the exit.

    After ``analyze`` the interpreter exits without its clean-up: every file it wrote is
    closed by then, and tearing down what it loaded (numba, Pinocchio, matplotlib) took
    0.25-0.3 s of a run of a few seconds. Other commands (the node's rclpy among them)
    exit the usual way.
    """
    argv = sys.argv[1:]
    code = main(argv)
    if argv[:1] == ['analyze']:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    sys.exit(code)


if __name__ == '__main__':
    console()
