"""The files of an analysis, written batch by batch (``stability.csv``, ``.mcap``, ``.png``).

:class:`AnalysisFiles` takes each batch of criteria as the session hands it over, writes
its CSV rows and output-bag messages at once, finds the events in it
(:class:`~.core.events.EventDetector`), and keeps what the figure needs
(:class:`~stability_monitor.figure.FigureData`): nothing grows with the bag's length but
the events. ``events.csv`` and the figure are written at :meth:`AnalysisFiles.close`.

:class:`FilesProcess` does the same in a child process, so that on a machine with two
cores the files are written while the next batches are measured: each batch goes through
a pipe (pickled; :class:`.child.Child`), sent by a thread so that the analysis does not
wait for the child, and the child sends back what :meth:`~AnalysisFiles.close` returns or
the error that stopped it. The figure is drawn by a third process, which the child
started (:func:`.child.serve_files`) and which has imported matplotlib meanwhile on the
CPU time the two others leave (:func:`.child.serve_figure`): the child hands it the
figure's data when the last row is in, closes its files while it draws, and answers
when the figure is written; without that process (it could not start, or died), the
child draws it. With :attr:`FilesSpec.finish_rows` the
batches come as the session measured them (:class:`~.core.monitor.DetachedRows`, about
1 kB a Talos row) and the child's own monitor computes them (the staged rows, then the
criteria): that work moves to the second core, which writing the files alone left half
idle.
"""

from __future__ import annotations

import contextlib
import gc
import io
import queue
import signal
import threading
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass, field, replace
from multiprocessing.connection import Connection
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .child import PROCESS_MIN_ROWS, Child, files_child, may_start, recv, send
from .core.criteria import Criteria
from .core.diagnostics import summarize
from .core.errors import StabilityMonitorError, describe
from .core.events import Event, EventDetector
from .core.params import Params
from .figure import FigureData
from .io.table import CsvWriter, csv_columns, table_rows, write_events
from .quantities import POINTS

if TYPE_CHECKING:  # the monitor (Pinocchio) only where rows are finished
    from .core.monitor import DetachedRows, StabilityMonitor

__all__ = ['AnalysisFiles', 'FilesError', 'FilesProcess', 'FilesSpec', 'FilesSummary',
           'open_files', 'use_process']


@dataclass
class FilesSummary:
    """What the files hold.

    Attributes:
        rows: CSV rows.
        first_ns, last_ns: Header stamps of the first and last rows (None: no row).
        min_margins: Each ground point's smallest finite margin [m] (None: never defined).
        bag: Path of ``stability.mcap``, or None.
        plot: Path of ``stability.png``, or None.
        events: The events, in :meth:`.Event.order`.
        events_csv: Path of ``events.csv`` (None until written).
        problems: How many rows each diagnostic flags (:func:`.diagnostics.summarize`).
        figure: The figure's data, when :meth:`AnalysisFiles.close` left the drawing to
            the caller (the files process does when another process draws it).
    """

    rows: int = 0
    first_ns: int | None = None
    last_ns: int | None = None
    min_margins: dict[str, float | None] = field(default_factory=dict)
    bag: Path | None = None
    plot: Path | None = None
    events: list[Event] = field(default_factory=list)
    events_csv: Path | None = None
    problems: Counter[str] = field(default_factory=Counter)
    figure: FigureData | None = None


@dataclass(frozen=True)
class FilesSpec:
    """What a :class:`AnalysisFiles` is made from (picklable, for the child process).

    Attributes:
        out_dir: Output folder (exists).
        params: Monitor parameters.
        urdf: The robot's URDF text (for the output bag's ``/tf`` and description).
        expected_rows: Rows at most (the bag's joint-state messages): the figure's buckets.
        weight: The robot's weight ``m g`` [N] (the events' thresholds scale with it).
        write_bag: Write ``stability.mcap``.
        write_plot: Write ``stability.png``.
        title: The figure's title.
        finish_rows: The batches come detached (:meth:`.StabilityMonitor.detach`): a
            monitor made here from ``urdf`` and ``params`` computes them.
    """

    out_dir: Path
    params: Params
    urdf: str
    expected_rows: int
    weight: float
    write_bag: bool = True
    write_plot: bool = True
    title: str = ''
    finish_rows: bool = False

    @property
    def contacts(self) -> tuple[str, ...]:
        """Contact names, in the parameters' (= the monitor's) order."""
        return tuple(c.name for c in self.params.contacts)


class FilesError(StabilityMonitorError):
    """The analysis files cannot be written (a full disk, a folder in the way)."""


@contextlib.contextmanager
def _writing() -> Iterator[None]:
    try:
        yield
    except OSError as err:
        raise FilesError(f'cannot write the analysis files: {err}') from err


class AnalysisFiles:
    """Write an analysis's files as its batches come (in this process).

    ``robot``: the analysis's model, for the output bag's ``/tf`` (None: one is made from
    the spec's URDF). A monitor that finishes detached rows has its own model.

    Raises:
        FilesError: a file cannot be written.
        StabilityMonitorError: the output bag cannot be made (a bad URDF).
    """

    def __init__(self, spec: FilesSpec, robot: Any = None) -> None:
        with _writing():
            self._open(spec, robot)

    def _open(self, spec: FilesSpec, robot: Any) -> None:
        self.spec = spec
        self.columns = csv_columns(spec.contacts)
        self.csv = CsvWriter(spec.out_dir / 'stability.csv', self.columns, spec.contacts)
        self.figure = None
        if spec.write_plot:  # matplotlib when the figure is drawn (draw_figure)
            self.figure = FigureData(spec.contacts, self.columns, spec.expected_rows)
        self.summary = FilesSummary(min_margins={p.name: None for p in POINTS})
        self._ended = False  # end_events() was called
        self.detector = EventDetector(spec.params.events, spec.contacts,
                                      [c.support for c in spec.params.contacts], spec.weight)
        self._margin_columns = [self.columns.index(f'{p.csv}_margin') - 2 for p in POINTS]
        self.writer = None
        self.output = None
        own = robot is None
        if spec.write_bag or spec.finish_rows:
            from .core import RobotModel

            if own:
                with contextlib.redirect_stderr(io.StringIO()):  # its warnings were shown
                    robot = RobotModel(spec.urdf)
        if spec.write_bag:
            from .io.output_bag import OutputBag
            from .io.writer import McapWriter

            self.writer = McapWriter(spec.out_dir / 'stability.mcap')
            self.writer.__enter__()
            self.output = OutputBag(self.writer, robot, spec.params)
            self.summary.bag = self.writer.path
        self.monitor: StabilityMonitor | None = None
        if spec.finish_rows:
            from .core import StabilityMonitor

            if not own:  # the monitor adds its sole frames to its model
                with contextlib.redirect_stderr(io.StringIO()):
                    robot = RobotModel(spec.urdf)
            # After the output bag, as in the analysis's process (its frames then).
            self.monitor = StabilityMonitor(robot, spec.params, preload='finishing')

    def add(self, rows: Criteria | DetachedRows, log_times: list[int]) -> None:
        """A batch of rows and the log time of each row's joint state.

        ``rows``: their criteria, or with :attr:`FilesSpec.finish_rows` the rows as
        detached.
        """
        if isinstance(rows, Criteria):
            criteria = rows
        else:
            assert self.monitor is not None, 'detached rows need FilesSpec.finish_rows'
            criteria = self.monitor.finish_detached(rows)
        with _writing():
            self._add(criteria, log_times)

    def _add(self, criteria: Criteria, log_times: list[int]) -> None:
        n = len(criteria)
        if not n:
            return
        self.summary.problems.update(summarize(criteria, self.spec.contacts))
        self.summary.events.extend(self.detector.add(criteria))
        rows = table_rows(criteria)
        self.csv.write(criteria.stamp_ns, criteria.active, rows)
        summary = self.summary
        if summary.first_ns is None:
            summary.first_ns = int(criteria.stamp_ns[0])
        summary.last_ns = int(criteria.stamp_ns[-1])
        summary.rows += n
        for point, index in zip(POINTS, self._margin_columns, strict=True):
            column = rows[:, index]
            finite = column[np.isfinite(column)]
            if finite.size:
                low = float(finite.min())
                known = summary.min_margins[point.name]
                summary.min_margins[point.name] = low if known is None else min(known, low)
        if self.figure is not None:
            self.figure.add(criteria, rows)
        if self.output is not None:
            self.output.write(criteria, log_times)

    def close(self, draw: bool = True) -> FilesSummary:
        """Finish the files.

        The events still going on end (:meth:`end_events`); ``events.csv`` is written,
        and the figure if there is a row: drawn, or with ``draw=False`` its data left in
        the summary, for :func:`draw_figure`.
        """
        summary = self.end_events()
        with _writing():
            self.abort()
            summary.events_csv = self.spec.out_dir / 'events.csv'
            write_events(summary.events_csv, summary.events)
            if draw:
                draw_figure(summary, self.spec)
        return summary

    def end_events(self) -> FilesSummary:
        """End the events still going on; the figure's data (if a row) into the summary.

        After the last row: what the figure needs, before the files are closed.
        """
        summary = self.summary
        if not self._ended:
            self._ended = True
            summary.events.extend(self.detector.finish())
            summary.events.sort(key=Event.order)  # one order, whatever the batches
            if self.figure is not None and summary.rows:
                summary.figure = self.figure
        return summary

    def abort(self) -> None:
        """Close the files as they are (after an error: no figure)."""
        self.csv.close()
        if self.writer is not None:
            writer, self.writer = self.writer, None
            writer.__exit__(None, None, None)


def draw_figure(summary: FilesSummary, spec: FilesSpec) -> None:
    """Draw ``stability.png`` from the summary's figure data (then dropped)."""
    if summary.figure is None:
        return
    from .plot import plot_analysis

    plot = spec.out_dir / 'stability.png'
    with _writing():
        plot_analysis(summary.figure, plot, title=spec.title, events=summary.events)
    summary.plot = plot
    summary.figure = None


def load_kernels(preload: str = 'finishing') -> None:
    """Import what the files of an analysis need; load the kernels; make the serializers.

    The output bag's serializers: :func:`.io.output_bag.warm_up`.

    The kernels' types do not depend on the robot: the stock humanoid's monitor loads
    those a monitor that finishes detached rows calls (``preload``, see
    :class:`.core.monitor.StabilityMonitor`), and any robot's such monitor is then made in
    milliseconds. The files process does this before its spec comes, while the analysis
    starts. Not matplotlib: the figure is drawn by another process. ``make``'s warm-up
    compiles every kernel so once at install (``preload='all'``).
    """
    from .core import RobotModel, StabilityMonitor, load_params
    from .io import output_bag, writer  # noqa: F401
    from .io.csv_format import RowFormatter
    from .resources import share_path

    StabilityMonitor(RobotModel(share_path('urdf', 'sm_humanoid.urdf')),
                     load_params(share_path('config', 'sm_humanoid.yaml')), preload=preload)
    RowFormatter(('a',), 1).format(np.zeros(1, dtype=np.int64), np.ones((1, 1), dtype=bool),
                                   np.ones((1, 1)))
    output_bag.warm_up()


def serve(inbox: Connection, outbox: Connection, figure: Child | None = None) -> None:
    """The child process: a :class:`FilesSpec`, then :class:`AnalysisFiles` fed from ``inbox``.

    ``figure``: the process that draws the figure (:func:`.child.serve_figure`), if
    started; stopped when the spec asks for no figure, and whenever this one ends without
    the figure drawn.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C: the analysis stops the child
    with contextlib.suppress(Exception):  # else the spec's own monitor loads them
        load_kernels()
    try:
        _serve(inbox, outbox, figure)
    finally:
        if figure is not None:
            figure.stop()  # a no-op once stopped or closed (no figure asked, _close)


def _serve(inbox: Connection, outbox: Connection, figure: Child | None) -> None:
    files: AnalysisFiles | None = None
    error = ''
    try:
        spec = recv(inbox)
        if figure is not None and not spec.write_plot:
            figure.stop()
        files = AnalysisFiles(spec)
        gc.freeze()  # start-up's objects live to the end of this process (see analyze)
    except EOFError:
        return
    except Exception as err:
        error = _describe(err)
    while True:
        try:
            message = recv(inbox)
        except EOFError:  # the analysis died: leave the files as they are
            if files is not None:
                files.abort()
            return
        kind = message[0]
        if kind == 'add':
            if not error and files is not None:
                try:
                    files.add(message[1], message[2])
                except Exception as err:
                    error = _describe(err)
                    files.abort()
            continue
        result: Any = None
        if files is not None and not error:
            try:
                result = _close(files, figure) if kind == 'close' else files.abort()
            except Exception as err:
                error = _describe(err)
        send(outbox, ('error', error) if error else ('done', result))
        return


def _close(files: AnalysisFiles, figure: Child | None) -> FilesSummary:
    """Close ``files``, the figure drawn by ``figure`` meanwhile (or here, without it).

    The figure's process gets the figure's data as soon as the events have ended, and
    draws while the files are closed. Without that process, or when it died before it
    answered, the figure is drawn here: the same PNG. ``figure`` is stopped or closed
    whatever happens.

    Raises:
        FilesError: a file, the figure too, cannot be written.
    """
    summary = files.end_events()
    spec = files.spec
    plot = spec.out_dir / 'stability.png'
    drawer = None
    if figure is not None and summary.figure is not None:
        try:
            figure.send((plot, summary.figure, spec.title, summary.events))
            drawer = figure
        except OSError:  # it died (a broken matplotlib there?): drawn here
            pass
    if figure is not None and drawer is None:
        figure.stop()
    try:
        files.close(draw=drawer is None)
    except BaseException:
        if drawer is not None:
            drawer.stop()
        raise
    if drawer is None:
        return summary
    answer = None
    try:
        answer = drawer.recv()
    except (EOFError, OSError):  # it died while drawing: drawn here
        pass
    finally:
        drawer.close()
    if answer is None:
        draw_figure(summary, spec)
    elif answer[0] == 'error':
        raise FilesError(f'cannot write the analysis files: {answer[1]}')
    else:
        summary.plot = plot
        summary.figure = None
    return summary


def _describe(err: Exception) -> str:
    if isinstance(err, FilesError):  # FilesProcess adds the prefix again
        return str(err).removeprefix('cannot write the analysis files: ')
    return describe(err)


class FilesProcess:
    """:class:`AnalysisFiles` in a child process (same methods; :class:`.child.Child`).

    Raises:
        OSError: the child cannot be started.
        FilesError: from :meth:`close`, when the child could not write the files (its
            error), or died.
    """

    def __init__(self, spec: FilesSpec, child: Child | None = None) -> None:
        self._child = files_child(spec.write_plot) if child is None else child
        self._spec = spec
        self._failed = ''
        # A thread sends the messages, so that this process goes on measuring while the
        # child is busy: a batch (1-2 MB) is far more than a pipe's worth, so a
        # send waits until the child has read all of it, and the child starts late (its
        # imports, the URDF: about a second) and falls behind at times. At most
        # QUEUED_BATCHES wait, which bounds the memory.
        self._queue: queue.Queue[Any] = queue.Queue(maxsize=QUEUED_BATCHES)
        self._sender = threading.Thread(target=self._send_all, name='files-sender',
                                        daemon=True)
        self._sender.start()
        self._queue.put(spec)

    def _send_all(self) -> None:
        while True:
            message = self._queue.get()
            if not self._failed:
                try:
                    self._child.send(message)
                except OSError as err:  # BrokenPipeError: the child died
                    self._failed = f'the process writing the files died ({err})'
                except Exception as err:  # said by close(), not lost in this thread
                    self._failed = f'cannot send a batch to the files process: {describe(err)}'
            if isinstance(message, tuple) and message[0] in ('close', 'abort'):
                return

    def add(self, rows: Criteria | DetachedRows, log_times: list[int]) -> None:
        """Hand a batch to the child (waits while QUEUED_BATCHES wait to be sent)."""
        self._queue.put(('add', rows, log_times))

    def close(self) -> FilesSummary:
        """Finish the files and the figure in the child (see :func:`serve`)."""
        summary: FilesSummary = self._finish(('close',))
        return summary

    def abort(self) -> None:
        """Stop the child, leaving the files as they are."""
        with contextlib.suppress(StabilityMonitorError):
            self._finish(('abort',))

    def _finish(self, message: tuple[Any, ...]) -> Any:
        value = None
        self._queue.put(message)
        self._sender.join()
        try:
            if not self._failed:
                kind, value = self._child.recv()
                if kind == 'error':
                    self._failed = value
        except (EOFError, OSError) as err:
            self._failed = f'the process writing the files died ({err or type(err).__name__})'
        finally:
            # Its answer is all it had to give: not waited for as it exits (30 ms, the
            # kernel unmapping its memory), unless its exit code says what went wrong.
            code = self._child.close(wait=bool(self._failed))
        if self._failed:
            if code:
                self._failed += f' (exit code {code})'
            raise FilesError(f'cannot write the analysis files: {self._failed}')
        return value


#: Batches handed to the files' process that may wait to be sent (about 2 MB each).
QUEUED_BATCHES = 4


def use_process(requested: bool | None, rows: int) -> bool:
    """Whether to write the files of an analysis of ``rows`` rows in a child process.

    None (automatic): for at least :data:`PROCESS_MIN_ROWS` rows, when a helper process
    would run beside this one (:func:`.child.may_start`: two cores, not a daemon).
    """
    if requested is not None:
        return requested
    return rows >= PROCESS_MIN_ROWS and may_start()


def open_files(spec: FilesSpec, *, process: bool, robot: Any = None, fallback: bool = True,
               child: Child | None = None) -> AnalysisFiles | FilesProcess:
    """:class:`FilesProcess` if ``process``, else :class:`AnalysisFiles` (with ``robot``).

    ``child``: a files process started already (:func:`.child.early_files_child`), used
    if ``process``, else stopped. A child that cannot be started (no ``sys.executable``,
    no processes left) falls back to this process with ``fallback``, else raises
    :class:`FilesError`.
    """
    if not process and child is not None:
        child.stop()
    if process:
        try:
            return FilesProcess(spec, child)
        except OSError as err:
            if not fallback:
                raise FilesError(f'cannot start the process writing the files ({err}); '
                                 'files_process=False writes them in this one') from err
            spec = replace(spec, finish_rows=False)  # this process finishes its rows
    return AnalysisFiles(spec, robot)
