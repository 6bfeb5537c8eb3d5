"""A helper process: a fresh interpreter running one function on two pipes.

``analyze`` writes its files in such a process while it measures
(:mod:`.analysis_files`, :func:`serve_files`), which has its figure drawn by another
(:func:`serve_figure`). A fresh interpreter (``python -c``), not
``multiprocessing``: its spawn runs the caller's main module again, so a script calling
``analyze`` without an ``if __name__ == '__main__'`` guard would start analyses
recursively.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import pickle
import signal
import struct
import subprocess
import sys
import threading
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

#: The files' process of ``analyze``: :func:`serve_files`.
FILES = ('stability_monitor.child', 'serve_files')

#: The argument of :func:`serve_files` that has it start the figure's process.
WITH_FIGURE = 'figure'

#: The figure's process of ``analyze``: :func:`serve_figure`.
FIGURE = ('stability_monitor.child', 'serve_figure')

#: The figure process's niceness: it imports matplotlib on the CPU time the analysis's
#: two processes leave (see :func:`serve_figure`).
FIGURE_NICENESS = 19

#: Rows from which ``analyze`` writes its files in that process (its start-up, about a
#: second, pays off) [rows]; a shorter bag's are written in the analysis's process.
PROCESS_MIN_ROWS = 20_000

#: The child's program: ``module.function(inbox, outbox, *args)`` on the two descriptors,
#: then an exit without the interpreter's clean-up once the function has returned (it has
#: closed its files and answered): tearing down what it loaded (numba, Pinocchio,
#: matplotlib) took 0.25-0.4 s that the parent waited for. An exception still exits the
#: usual way.
_PROGRAM = ('import importlib, os, sys; from multiprocessing.connection import Connection; '
            'getattr(importlib.import_module(sys.argv[1]), sys.argv[2])('
            'Connection(int(sys.argv[3]), writable=False), '
            'Connection(int(sys.argv[4]), readable=False), *sys.argv[5:]); '
            'sys.stdout.flush(); sys.stderr.flush(); os._exit(0)')


class Child:
    """Start ``module.function(inbox, outbox, *args)`` in a new interpreter; talk to it.

    The child receives what :meth:`send` sends on its ``inbox`` and answers on its
    ``outbox`` (:func:`send`, :func:`recv`); when this process goes away, its
    ``recv(inbox)`` raises ``EOFError``.

    Raises:
        OSError: the interpreter cannot be started.
    """

    def __init__(self, module: str, function: str, *args: str) -> None:
        to_child, inbox = os.pipe()
        outbox, from_child = os.pipe()
        package_root = str(Path(__file__).resolve().parent.parent)
        env = dict(os.environ)
        env['PYTHONPATH'] = os.pathsep.join(
            p for p in (package_root, env.get('PYTHONPATH', '')) if p)
        # `python -c` puts the working directory first on sys.path: run from a source
        # checkout (a colcon workspace's src/), the child would import that copy of the
        # package, not this process's (PYTHONSAFEPATH: Python 3.11+; earlier ones ignore
        # it, and a working directory without the package is harmless).
        env['PYTHONSAFEPATH'] = '1'
        try:
            self.process = subprocess.Popen(
                [sys.executable, '-c', _PROGRAM, module, function, str(to_child),
                 str(from_child), *args],
                pass_fds=(to_child, from_child), stdin=subprocess.DEVNULL, env=env)
        except OSError:
            os.close(inbox)
            os.close(outbox)
            raise
        finally:
            os.close(to_child)
            os.close(from_child)
        self._outbox = Connection(inbox, readable=False)
        self._inbox = Connection(outbox, writable=False)

    def send(self, message: Any) -> None:
        """Pickle ``message`` to the child (blocks while it is a pipe's worth behind).

        Raises:
            OSError: the child is gone (``BrokenPipeError``).
        """
        send(self._outbox, message)

    def recv(self) -> Any:
        """The child's next message.

        Raises:
            EOFError: the child is gone.
        """
        return recv(self._inbox)

    def stop(self) -> None:
        """Kill the child (not needed after all) and close the pipes.

        Once stopped or closed, a no-op. What the child started itself ends with it (the
        figure's process: :func:`die_with_parent`).
        """
        self.process.kill()
        self.process.wait()
        self._outbox.close()
        self._inbox.close()

    def close(self, timeout: float = 30.0, *, wait: bool = True) -> int:
        """Close the pipes and wait for the child (killed after ``timeout``); its exit code.

        ``wait=False``: a thread waits for it instead (it exits of itself: it answered, or
        finds its pipe closed); 0.
        """
        self._outbox.close()
        self._inbox.close()
        if not wait:
            threading.Thread(target=self.process.wait, name='child-exit', daemon=True).start()
            return 0
        try:
            return self.process.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.process.kill()
            return self.process.wait()


def send(connection: Connection, message: Any) -> None:
    """Pickle ``message`` to ``connection``, its arrays' memory written as it is.

    Pickle protocol 5 with the arrays out of band: a batch's arrays (2.2 MB for 2048 Talos
    rows) go from their own memory into the pipe, not copied into a pickle first (that
    copy cost the analysis 5 us a row, a seventh of its work). The frame: the number of
    parts and their sizes (little-endian u64), then the pickle and each array's bytes,
    all in as few ``writev`` calls as the pipe takes: a sender thread that came back to
    Python after each part waited for the analysis's thread to hand over the
    interpreter (up to 5 ms a time, a batch has 35 parts), and the files process with
    it. :func:`recv` reads it.

    Raises:
        OSError: the other end is gone (``BrokenPipeError``).
    """
    buffers: list[pickle.PickleBuffer] = []
    data = pickle.dumps(message, protocol=5, buffer_callback=buffers.append)
    parts = [memoryview(data), *(buffer.raw() for buffer in buffers)]
    header = struct.pack(f'<Q{len(parts)}Q', len(parts), *(part.nbytes for part in parts))
    _write(connection.fileno(), [memoryview(header), *parts])


def recv(connection: Connection) -> Any:
    """A message :func:`send` wrote: its arrays in buffers of their own, writable.

    The parts are read from the pipe straight into their buffers (``Connection``'s own
    reading copies a message twice more, through 64 kB pieces).

    Raises:
        EOFError: the other end is gone.
    """
    fd = connection.fileno()
    (count,) = _U64.unpack(_read(fd, [bytearray(8)])[0])
    sizes = struct.unpack(f'<{count}Q', _read(fd, [bytearray(8 * count)])[0])
    data, *buffers = _read(fd, [bytearray(size) for size in sizes])
    return pickle.loads(data, buffers=buffers)


_U64 = struct.Struct('<Q')

#: Buffers a ``writev`` or ``readv`` call takes at most.
_IOV_MAX = 1024


def _write(fd: int, parts: list[memoryview]) -> None:
    views = [part.cast('B') for part in parts if part.nbytes]
    while views:
        _advance(views, os.writev(fd, views[:_IOV_MAX]))


def _read(fd: int, buffers: list[bytearray]) -> list[bytearray]:
    views = [memoryview(buffer) for buffer in buffers if buffer]
    while views:
        got = os.readv(fd, views[:_IOV_MAX])
        if not got:
            raise EOFError('the other end of the pipe is gone')
        _advance(views, got)
    return buffers


def _advance(views: list[memoryview], done: int) -> None:
    """Drop from ``views`` the ``done`` bytes a ``writev``/``readv`` call went through."""
    while views and done >= views[0].nbytes:
        done -= views.pop(0).nbytes
    if done:
        views[0] = views[0][done:]


def may_start() -> bool:
    """Whether a helper process would run beside this one.

    With two cores or more, when this process may start one (a daemonic process, such as
    a worker of a pool, may not).
    """
    cores = (len(os.sched_getaffinity(0)) if hasattr(os, 'sched_getaffinity')
             else os.cpu_count() or 1)
    return cores >= 2 and not multiprocessing.current_process().daemon


def early_files_child(bag_dir: Path, figure: bool = True) -> Child | None:
    """``analyze``'s files process started now, before this process's own imports.

    The child imports its libraries and loads its kernels (about a second) while this
    process does the same, instead of after: for a command about to analyse ``bag_dir``,
    to be handed to :func:`.analyze.analyze` (which stops it if the bag turns out too
    short for one). ``figure``: it starts the figure's process (:func:`serve_files`).
    None when no helper would run (:func:`may_start`), when no topic of the bag's
    ``metadata.yaml`` counts :data:`PROCESS_MIN_ROWS` messages (so neither do its joint
    states), or when it cannot start.
    """
    if not may_start() or _most_messages(bag_dir) < PROCESS_MIN_ROWS:
        return None
    try:
        return files_child(figure)
    except OSError:
        return None


def files_child(figure: bool) -> Child:
    """``analyze``'s files process (:func:`serve_files`), with the figure's if ``figure``.

    Raises:
        OSError: it cannot be started.
    """
    return Child(*FILES, *((WITH_FIGURE,) if figure else ()))


def serve_files(inbox: Connection, outbox: Connection, figure: str = '') -> None:
    """The files' process: :func:`.analysis_files.serve`, the figure's process started first.

    With ``figure`` :data:`WITH_FIGURE`, before this process imports its libraries. This
    process hands the figure's data to that one (:func:`serve_figure`) as soon as the
    last row is in, before it closes its files, and waits for the figure: the data does
    not go through the analysis's process.
    """
    drawer = early_figure_child() if figure == WITH_FIGURE else None
    from .analysis_files import serve

    serve(inbox, outbox, drawer)


def _most_messages(bag_dir: Path) -> int:
    """The messages of a rosbag2 bag's busiest topic, by its ``metadata.yaml``.

    Unreadable: as many as :data:`PROCESS_MIN_ROWS` (a bag that may be long).
    """
    try:
        import yaml

        info = yaml.load((bag_dir / 'metadata.yaml').read_text(),  # a safe loader, in C
                         Loader=getattr(yaml, 'CSafeLoader', yaml.SafeLoader))
        topics = info['rosbag2_bagfile_information']['topics_with_message_count']
        return max(int(topic['message_count']) for topic in topics)
    except Exception:  # no metadata (a recording cut short), another layout
        return PROCESS_MIN_ROWS


def early_figure_child() -> Child | None:
    """The figure's process (:func:`serve_figure`), started now; None if it cannot."""
    try:
        return Child(*FIGURE)
    except OSError:
        return None


def die_with_parent() -> bool:
    """Have the kernel kill this process when the one that started it ends (Linux).

    The figure's process would otherwise outlive a files' process that the analysis
    killed (an error before the hand-over) until its imports end, seconds at its
    niceness, holding the terminal's or a pipe's stderr. Elsewhere, or if ``prctl``
    fails, nothing changes: the process ends when it finds its pipe closed.

    Returns:
        False when the parent ended while this was being set (this process was adopted:
        the signal would not come).
    """
    parent = os.getppid()
    with contextlib.suppress(Exception):  # not Linux, no C library: as before
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL))
    return os.getppid() == parent


#: ``prctl``'s option: the signal a process gets when its parent ends (Linux).
_PR_SET_PDEATHSIG = 1


def serve_figure(inbox: Connection, outbox: Connection) -> None:
    """The figure's process: matplotlib imported at the lowest priority, then the figure.

    The figure needs every row, so it is drawn at the end; importing matplotlib (a third
    of a second or more) is not: this process does it at the start, at niceness
    :data:`FIGURE_NICENESS`, so it runs on what CPU time the analysis and the files'
    process leave (the one waiting for the other, their start-ups) instead of after the
    last row. It imports no numba and no Pinocchio. Then it receives
    ``(path, figure data, title, events)``, draws, and answers ``('done', None)`` or
    ``('error', what)``; it ends without drawing when the files' process closes the pipe,
    and at once when that process is killed (:func:`die_with_parent`). (The drawing too
    runs at that niceness: by then the others only wait for it.)
    """
    if not die_with_parent():
        return  # the files' process is gone already
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C: the analysis stops the child
    with contextlib.suppress(OSError):
        os.nice(FIGURE_NICENESS)
    from .core.errors import describe
    from .plot import plot_analysis

    try:
        path, figure, title, events = recv(inbox)
    except EOFError:
        return
    try:
        plot_analysis(figure, path, title=title, events=events)
    except OSError as err:  # the file: said as the files' process says it
        send(outbox, ('error', str(err)))
    except Exception as err:
        send(outbox, ('error', describe(err)))
    else:
        send(outbox, ('done', None))
