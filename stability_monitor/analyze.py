"""``stability-monitor analyze``: every criterion for every joint-state sample of a bag.

The same :class:`~stability_monitor.core.InputAligner` and
:class:`~stability_monitor.core.StabilityMonitor` as the live node, fed in log order.
"""

from __future__ import annotations

import sys
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from .core import (
    InputAligner,
    InputError,
    InputMismatchError,
    JointStateSample,
    OdometrySample,
    Params,
    RobotModel,
    StabilityMonitor,
    WrenchSample,
)
from .core.errors import ConfigError
from .core.monitor import ERROR
from .io.bag import InputBag, McapWriter
from .io.cdr import StampedEncoder
from .io.table import ResultTable
from .outputs import OUTPUT_TOPICS, POLYGON

NODE_NAMESPACE = '/stability_monitor'


@dataclass
class AnalysisSummary:
    """What an analysis produced.

    Attributes:
        samples: Joint-state samples read (= CSV rows).
        failed: Samples that could not be processed (rows with empty fields).
        problems: Count of each reason a sample failed or was degraded.
        table: The result table.
        csv: Path of ``stability.csv``.
        bag: Path of ``stability.mcap``, or None.
        plot: Path of ``stability.png``, or None.
        seconds: Wall time of the analysis [s].
    """

    samples: int
    failed: int
    problems: Counter[str]
    table: ResultTable
    csv: Path
    bag: Path | None
    plot: Path | None
    seconds: float


def load_robot(params: Params, urdf: str | None, bag: InputBag) -> RobotModel:
    """The robot model: ``--urdf``, else the parameters' file, else the bag's description.

    Raises:
        ConfigError: none of them gives a URDF.
    """
    source = urdf or params.robot_description_file
    if source:
        return RobotModel(Path(source))
    text = bag.robot_description()
    if text is None:
        raise ConfigError('no URDF: set robot_description_file in the parameters, pass --urdf, '
                          'or record /robot_description in the bag')
    return RobotModel(text)


def analyze(bag_path: Path, params: Params, *, out_dir: Path, urdf: str | None = None,
            write_bag: bool = True, write_plot: bool = True,
            progress: Callable[[int, int], None] | None = None) -> AnalysisSummary:
    """Analyse a bag and write ``stability.csv`` (and ``.mcap``, ``.png``) into ``out_dir``.

    Args:
        bag_path: rosbag2 directory (MCAP or SQLite3).
        params: Monitor parameters (topics, contacts, frames).
        out_dir: Output folder (created).
        urdf: URDF path overriding ``robot_description_file``.
        write_bag: Write ``stability.mcap`` with the output topics.
        write_plot: Write ``stability.png``.
        progress: Called as ``progress(done, total)`` every few thousand samples.

    Raises:
        StabilityMonitorError: unreadable bag, missing topic, bad parameters or URDF, or
            inputs that do not match the model (missing joints, unknown wrench frames).
    """
    started = time.perf_counter()
    out_dir.mkdir(parents=True, exist_ok=True)
    problems: Counter[str] = Counter()
    failed = 0
    with InputBag(bag_path, params) as bag:
        robot = load_robot(params, urdf, bag)
        monitor = StabilityMonitor(robot, params)
        aligner = InputAligner(params)
        total = bag.count(params.joint_states_topic)
        table = ResultTable(tuple(c.name for c in params.contacts), capacity=total)
        bag_out = out_dir / 'stability.mcap' if write_bag else None
        writer = McapWriter(bag_out) if bag_out is not None else None
        encoder = StampedEncoder(params.world_frame)
        h = params.ground_height
        topics = [(f'{NODE_NAMESPACE}/{t.name}', t) for t in OUTPUT_TOPICS]
        if writer is not None:
            writer.__enter__()
        try:
            for event in bag.events():
                if event.kind == 'wrench':
                    assert isinstance(event.sample, WrenchSample)
                    aligner.add_wrench(event.contact, event.sample)
                    continue
                if event.kind == 'odometry':
                    assert isinstance(event.sample, OdometrySample)
                    aligner.add_odometry(event.sample)
                    continue
                joints = event.sample
                assert isinstance(joints, JointStateSample)
                try:
                    result = monitor.update(aligner.sample(joints))
                except InputMismatchError:
                    raise
                except InputError as err:
                    problems[str(err)] += 1
                    failed += 1
                    table.add_failed(joints.stamp_ns, ERROR)
                    continue
                table.add(result)
                for _, message in result.diagnostics:
                    problems[message] += 1
                if writer is not None:
                    stamp = result.stamp_ns
                    for name, topic in topics:
                        value = topic.value(result, h)
                        if value is None:
                            continue
                        data = (encoder.polygon(stamp, value) if topic.msgtype == POLYGON
                                else encoder.triple(stamp, value))
                        writer.write(name, topic.msgtype, event.log_time_ns, data)
                if progress is not None and len(table) % 5000 == 0:
                    progress(len(table), total)
        finally:
            if writer is not None:
                writer.__exit__(*sys.exc_info())
    csv = out_dir / 'stability.csv'
    table.write_csv(csv)
    plot = None
    if write_plot and len(table):
        from .plot import plot_analysis
        plot = out_dir / 'stability.png'
        plot_analysis(table, plot, title=f'{bag_path.name}')
    return AnalysisSummary(samples=len(table), failed=failed, problems=problems, table=table,
                           csv=csv, bag=bag_out, plot=plot,
                           seconds=time.perf_counter() - started)

