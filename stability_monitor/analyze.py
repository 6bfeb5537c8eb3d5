"""``stability-monitor analyze``: every criterion for every joint-state sample of a bag.

The live node's :class:`~stability_monitor.core.InputSession` and
:class:`~stability_monitor.core.StabilityMonitor`, fed in log order with the log times as
arrival times.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable
from contextlib import nullcontext
from dataclasses import dataclass
from pathlib import Path

from .core import (
    InputSession,
    Params,
    RobotModel,
    StabilityMonitor,
)
from .core.criteria import Criteria
from .core.diagnostics import summarize
from .core.errors import ConfigError
from .core.events import Event, EventDetector
from .io.bag import InputBag
from .io.output_bag import NODE_NAMESPACE, OutputBag
from .io.table import ResultTable, write_events
from .io.writer import McapWriter

__all__ = ['NODE_NAMESPACE', 'AnalysisSummary', 'analyze', 'load_robot']


@dataclass
class AnalysisSummary:
    """What an analysis produced.

    Attributes:
        samples: Joint-state samples read (= CSV rows).
        failed: Samples that could not be processed (rows with empty fields).
        problems: Count of each reason a sample failed or was degraded.
        table: The result table.
        csv: Path of ``stability.csv``.
        events: The stability events, in start order (also in ``events.csv``).
        events_csv: Path of ``events.csv``.
        bag: Path of ``stability.mcap``, or None.
        plot: Path of ``stability.png``, or None.
        seconds: Wall time of the analysis [s].
        damage: For a bag cut short (a killed recorder), where it became unreadable; the
            outputs then cover the part before it. Empty for an intact bag.
    """

    samples: int
    failed: int
    problems: Counter[str]
    table: ResultTable
    csv: Path
    events: list[Event]
    events_csv: Path
    bag: Path | None
    plot: Path | None
    seconds: float
    damage: str = ''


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
            progress: Callable[[int, int], None] | None = None,
            batch_size: int = 2048) -> AnalysisSummary:
    """Analyse a bag; write ``stability.csv``, ``events.csv`` (and ``.mcap``, ``.png``).

    Args:
        bag_path: rosbag2 directory (MCAP or SQLite3).
        params: Monitor parameters (topics, contacts, frames).
        out_dir: Output folder (created).
        urdf: URDF path overriding ``robot_description_file``.
        write_bag: Write ``stability.mcap`` with the output topics.
        write_plot: Write ``stability.png``.
        progress: Called as ``progress(done, total)`` after every batch.
        batch_size: Samples whose criteria are computed together (results do not depend
            on it).

    Raises:
        StabilityMonitorError: unreadable or truncated bag, missing topic, bad parameters
            or URDF. Inputs that do not fit (missing joints, a wrench in an unknown frame,
            an undecodable message) do not raise: every joint-state message still gets
            its row (empty where undefined) and the reason is counted in ``problems``.
    """
    started = time.perf_counter()
    out_dir.mkdir(parents=True, exist_ok=True)
    problems: Counter[str] = Counter()
    with InputBag(bag_path, params) as bag:
        robot = load_robot(params, urdf, bag)
        monitor = StabilityMonitor(robot, params)
        total = bag.count(params.joint_states_topic)
        table = ResultTable(monitor.contact_names, capacity=total)
        writer = McapWriter(out_dir / 'stability.mcap') if write_bag else None
        output = OutputBag(writer, robot, params) if writer is not None else None
        detector = EventDetector(params.events, monitor.contact_names, monitor.support,
                                 monitor.mass * monitor.gravity)
        events: list[Event] = []

        def sink(criteria: Criteria, log_times: list[int]) -> None:
            table.add(criteria, monitor.contact_names)
            events.extend(detector.add(criteria))
            problems.update(summarize(criteria, monitor.contact_names))
            if output is not None:
                output.write(criteria, log_times)
            if progress is not None:
                progress(len(table), total)

        def report(category: str, detail: str, level: int) -> None:
            problems[detail if category == 'sample skipped' else f'{category}: {detail}'] += 1

        # The node's session on the log-time axis: what the node would have done had it
        # received the messages when they were recorded.
        session = InputSession(monitor, sink, report=report, capacity=batch_size,
                               keep_failed_rows=True)
        with writer if writer is not None else nullcontext():
            for event in bag.events():
                if not event.feed(session):
                    problems[event.error] += 1
            session.finish()
        events.extend(detector.finish())
        failed = session.skipped
        damage = bag.damage
    csv = out_dir / 'stability.csv'
    table.write_csv(csv)
    events.sort(key=Event.order)  # one order, whatever the batches
    events_csv = out_dir / 'events.csv'
    write_events(events_csv, events)
    plot = None
    if write_plot and len(table):
        from .plot import plot_analysis
        plot = out_dir / 'stability.png'
        plot_analysis(table, plot, title=f'{bag_path.name}', events=events)
    return AnalysisSummary(samples=len(table), failed=failed, problems=problems, table=table,
                           csv=csv, events=events, events_csv=events_csv,
                           bag=writer.path if writer is not None else None, plot=plot,
                           seconds=time.perf_counter() - started, damage=damage)

