"""``stability-monitor analyze``: every criterion for every joint-state sample of a bag.

The live node's :class:`~stability_monitor.core.InputSession` and
:class:`~stability_monitor.core.StabilityMonitor`, fed in log order with the log times as
arrival times. With a files process (a long bag, two cores), this process reads, pairs
and measures the samples, and hands each batch over detached: the files process's monitor
computes it (:meth:`~stability_monitor.core.StabilityMonitor.detach`) and writes it.
"""

from __future__ import annotations

import gc
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .analysis_files import FilesProcess, FilesSpec, open_files, use_process
from .child import Child
from .core import (
    InputSession,
    Params,
    RobotModel,
    StabilityMonitor,
)
from .core.errors import ConfigError
from .core.events import Event
from .io.bag import InputBag
from .io.output_bag import NODE_NAMESPACE
from .io.table import ResultTable

__all__ = ['NODE_NAMESPACE', 'AnalysisSummary', 'analyze', 'load_robot']


@dataclass
class AnalysisSummary:
    """What an analysis produced.

    Attributes:
        samples: Joint-state samples read (= CSV rows).
        failed: Samples that could not be processed (rows with empty fields).
        problems: Count of each reason a sample failed or was degraded (most first;
            equal counts in alphabetical order).
        table: The whole result table, with ``keep_table`` (else None: the rows are in
            ``stability.csv`` only).
        csv: Path of ``stability.csv``.
        events: The stability events, in start order (also in ``events.csv``).
        events_csv: Path of ``events.csv``.
        bag: Path of ``stability.mcap``, or None.
        plot: Path of ``stability.png``, or None.
        seconds: Wall time of the analysis [s].
        damage: For a bag cut short (a killed recorder), where it became unreadable; the
            outputs then cover the part before it. Empty for an intact bag.
        first_ns, last_ns: Header stamps of the first and last rows (None: no row).
        min_margins: Each ground point's smallest finite margin [m] (None: never defined).
    """

    samples: int
    failed: int
    problems: Counter[str]
    table: ResultTable | None
    csv: Path
    events: list[Event]
    events_csv: Path
    bag: Path | None
    plot: Path | None
    seconds: float
    damage: str = ''
    first_ns: int | None = None
    last_ns: int | None = None
    min_margins: dict[str, float | None] = field(default_factory=dict)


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
            batch_size: int = 2048, keep_table: bool = False,
            files_process: bool | None = None,
            files_child: Child | None = None) -> AnalysisSummary:
    """Analyse a bag; write ``stability.csv``, ``events.csv`` (and ``.mcap``, ``.png``).

    The files are written batch by batch as the analysis goes (memory does not grow with
    the bag), in a second process for a long bag when the machine has two cores
    (:mod:`.analysis_files`).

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
        keep_table: Keep the whole table in memory (:attr:`AnalysisSummary.table`).
        files_process: Write the files in a child process (None: for a long bag, when
            two cores are available and this process may start one; see
            :func:`.analysis_files.use_process`).
        files_child: That process, started beforehand (:func:`.child.early_files_child`,
            as the CLI does before its imports, with the figure's process if a figure is
            written); stopped if not used.

    Raises:
        StabilityMonitorError: unreadable or truncated bag, missing topic, bad parameters
            or URDF, files that cannot be written. Inputs that do not fit (missing joints,
            a wrench in an unknown frame, an undecodable message) do not raise: every
            joint-state message still gets its row (empty where undefined) and the reason
            is counted in ``problems``.
    """
    try:
        return _analyze(bag_path, params, out_dir, urdf, write_bag, write_plot, progress,
                        batch_size, keep_table, files_process, files_child)
    except BaseException:
        if files_child is not None and files_child.process.poll() is None:
            files_child.stop()  # not handed over: the error came first
        raise


def _analyze(bag_path: Path, params: Params, out_dir: Path, urdf: str | None,
             write_bag: bool, write_plot: bool, progress: Callable[[int, int], None] | None,
             batch_size: int, keep_table: bool, files_process: bool | None,
             files_child: Child | None) -> AnalysisSummary:
    started = time.perf_counter()
    out_dir.mkdir(parents=True, exist_ok=True)
    problems: Counter[str] = Counter()
    with InputBag(bag_path, params) as bag:
        robot = load_robot(params, urdf, bag)
        total = bag.count(params.joint_states_topic)
        process = use_process(files_process, total)
        # The files' process first: it starts while the monitor loads its kernels. It
        # computes the rows too, unless the table is kept here.
        spec = FilesSpec(out_dir, params, robot.urdf, total, robot.mass * params.gravity,
                         write_bag=write_bag, write_plot=write_plot, title=bag_path.name,
                         finish_rows=process and not keep_table)
        files = open_files(spec, process=process, robot=robot,
                           fallback=files_process is None, child=files_child)
        detach = spec.finish_rows and isinstance(files, FilesProcess)
        try:
            monitor = StabilityMonitor(robot, params,
                                       preload='staging' if detach else 'all')
            contacts = monitor.contact_names
            assert contacts == spec.contacts  # the files' columns
            table = ResultTable(contacts, capacity=total) if keep_table else None
            done = 0

            def sink(rows: Any, log_times: list[int]) -> None:
                """The criteria of a batch (detached rows with ``detach``), to the files."""
                nonlocal done
                if table is not None:
                    table.add(rows, contacts)
                files.add(rows, log_times)
                done += len(rows)
                if progress is not None:
                    progress(done, total)

            def report(category: str, detail: str, level: int) -> None:
                problems[detail if category == 'sample skipped' else f'{category}: {detail}'] += 1

            # The node's session on the log-time axis: what the node would have done had it
            # received the messages when they were recorded.
            session = InputSession(monitor, sink, report=report, capacity=batch_size,
                                   keep_failed_rows=True,
                                   finish=monitor.detach if detach else None)
            # What start-up made (modules, the model, the kernels: most objects there
            # are) lives through the loop: out of the collector's sight, its full
            # collections scan only what the loop made (as the node's). Given back after
            # (a batch analyses many bags in one process), unless the caller had frozen
            # objects of its own: then left as it is.
            freeze = gc.get_freeze_count() == 0
            if freeze:
                gc.freeze()
            try:
                for event in bag.events():
                    if not event.feed(session):
                        problems[event.error] += 1
                session.finish()
            finally:
                if freeze:
                    gc.unfreeze()
        except BaseException:
            files.abort()
            raise
        failed = session.skipped
        damage = bag.damage
    written = files.close()
    assert written.events_csv is not None
    problems.update(written.problems)  # what the rows say, counted where they were computed
    # One order, wherever the rows were computed: most first, then by reason.
    problems = Counter(dict(sorted(problems.items(), key=lambda item: (-item[1], item[0]))))
    return AnalysisSummary(samples=written.rows, failed=failed, problems=problems, table=table,
                           csv=out_dir / 'stability.csv', events=written.events,
                           events_csv=written.events_csv, bag=written.bag, plot=written.plot,
                           seconds=time.perf_counter() - started, damage=damage,
                           first_ns=written.first_ns, last_ns=written.last_ns,
                           min_margins=written.min_margins)
