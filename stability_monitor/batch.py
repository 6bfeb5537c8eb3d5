"""``stability-monitor batch``: ``analyze`` over many bags, on local cores or a Dask cluster.

Each bag's outputs go to ``OUT/<bag name>/`` with a ``summary.json`` (its fleet row, its
events, and the key of what produced them: the package version, the parameters, the
URDF, the output options and the bag's files). A bag whose ``summary.json`` carries the
same key is not analysed again, so an interrupted batch resumes where it stopped. At the
end ``OUT/fleet.parquet`` (one row per bag) and ``OUT/events.parquet`` (every event with
its bag) are written from the summaries.

A bag that cannot be analysed (not a bag, a topic missing, a worker that died) is a row
with its error; a bag damaged part-way (a killed recorder) is analysed up to the damage
and its row carries the damage as its error. Neither stops the batch.
"""

from __future__ import annotations

import hashlib
import json
import multiprocessing
import os
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from . import __version__
from .core.errors import ConfigError, describe
from .core.events import KINDS, Event, format_stamp
from .core.params import as_flat, load_params
from .quantities import POINTS

__all__ = ['BatchResult', 'batch', 'fleet_columns']

#: The summary each bag's folder holds.
SUMMARY = 'summary.json'

#: Columns of ``fleet.parquet`` besides the per-point margins and per-kind counts.
FLEET_BASE = ('bag', 'path', 'status', 'error', 'start', 'duration', 'samples', 'failed',
              'events', 'seconds')


def fleet_columns() -> tuple[str, ...]:
    """Every column of ``fleet.parquet``, in order."""
    return (*FLEET_BASE, *(f'min_{p.name}_margin' for p in POINTS),
            *(f'{kind}_events' for kind in KINDS))


#: Columns of ``events.parquet``.
EVENT_TABLE = ('bag', 'kind', 'start', 'end', 'duration', 'worst', 'point', 'contact',
               'start_ns', 'end_ns')


@dataclass
class BatchResult:
    """What a batch did.

    Attributes:
        rows: One fleet row per bag, in the order the bags were given.
        events: Every event, each with its bag.
        workers: Local worker processes used (0 on a Dask cluster).
        analysed: Bags analysed in this run.
        skipped: Bags whose outputs were already there (same key).
        failed: Bags with an error (damaged ones included).
        fleet: Path of ``fleet.parquet``.
        events_path: Path of ``events.parquet``.
        seconds: Wall time [s].
    """

    rows: list[dict[str, Any]]
    events: list[dict[str, Any]]
    workers: int = 0
    analysed: int = 0
    skipped: int = 0
    failed: list[str] = field(default_factory=list)
    fleet: Path = Path()
    events_path: Path = Path()
    seconds: float = 0.0


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _bag_fingerprint(bag: Path) -> list[tuple[str, int, int]]:
    """The bag's files with their sizes and modification times (a new recording differs)."""
    if not bag.exists():
        return []
    files = [bag] if bag.is_file() else sorted(p for p in bag.rglob('*') if p.is_file())
    return [(str(p.relative_to(bag.parent)), p.stat().st_size, p.stat().st_mtime_ns)
            for p in files]


def run_key(params_path: Path, urdf: str | None, write_bag: bool, write_plot: bool) -> str:
    """What the outputs depend on besides the bag: version, parameters, URDF, options."""
    params = load_params(params_path)
    source = urdf or params.robot_description_file
    model = _digest(Path(source)) if source and Path(source).is_file() else source or ''
    text = json.dumps({'version': __version__, 'params': as_flat(params), 'urdf': model,
                       'bag': write_bag, 'plot': write_plot}, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _folders(bags: Sequence[Path]) -> list[str]:
    """An output folder name per bag: its name, made unique with a hash of its path."""
    names = [bag.name or 'bag' for bag in bags]
    unique = []
    for bag, name in zip(bags, names, strict=True):
        suffix = hashlib.sha1(str(bag.resolve()).encode()).hexdigest()[:8]
        unique.append(f'{name}-{suffix}' if names.count(name) > 1 else name)
    return unique


def _event_record(bag: str, event: Event) -> dict[str, Any]:
    return {'bag': bag, 'kind': event.kind, 'start': float(format_stamp(event.start_ns)),
            'end': float(format_stamp(event.end_ns)), 'duration': event.duration,
            'worst': event.worst, 'point': event.point, 'contact': event.contact,
            'start_ns': event.start_ns, 'end_ns': event.end_ns}


def _row(bag: str, path: Path) -> dict[str, Any]:
    row: dict[str, Any] = dict.fromkeys(fleet_columns())
    row.update(bag=bag, path=str(path), status='failed', error='', samples=0, failed=0,
               events=0, **{f'{kind}_events': 0 for kind in KINDS})
    return row


def analyze_one(bag: Path, out_dir: Path, params_path: Path, key: str, urdf: str | None,
                write_bag: bool, write_plot: bool, files_process: bool | None = False
                ) -> dict[str, Any]:
    """Analyse one bag into ``out_dir``; its summary (row, events, key). Never raises.

    Runs in a worker (a local process or a Dask worker): everything it needs is in its
    arguments, and everything it returns is plain data. ``files_process``: see
    :func:`~stability_monitor.analyze.analyze` (the workers already use every core).
    """
    from .analyze import analyze

    name = out_dir.name
    row = _row(name, bag)
    events: list[dict[str, Any]] = []
    started = time.perf_counter()
    fingerprint = _bag_fingerprint(bag)
    try:
        summary = analyze(bag, load_params(params_path), out_dir=out_dir, urdf=urdf,
                          write_bag=write_bag, write_plot=write_plot,
                          files_process=files_process)
    except Exception as err:  # a bag's failure is its row, not the batch's
        row['error'] = describe(err)
    else:
        row.update(samples=summary.samples, failed=summary.failed, events=len(summary.events))
        if summary.first_ns is not None and summary.last_ns is not None:
            row['start'] = summary.first_ns * 1e-9
            row['duration'] = (summary.last_ns - summary.first_ns) * 1e-9
        for point in POINTS:
            row[f'min_{point.name}_margin'] = summary.min_margins[point.name]
        for event in summary.events:
            row[f'{event.kind}_events'] += 1
        events = [_event_record(name, event) for event in summary.events]
        if summary.damage:
            row['error'] = f'damaged: {summary.damage} (analysed up to it)'
        elif summary.samples and summary.failed == summary.samples:
            row['error'] = 'no sample could be analysed: ' + ', '.join(
                reason for reason, _ in summary.problems.most_common(2))
        else:
            row['status'] = 'ok'
    if row['error'] and summary_was_partial(row):
        row['status'] = 'partial'
    row['seconds'] = time.perf_counter() - started
    result = {'key': key, 'bag_files': fingerprint, 'row': row, 'events': events}
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / SUMMARY).write_text(json.dumps(result, indent=1))
    return result


def summary_was_partial(row: dict[str, Any]) -> bool:
    """A row with an error that still has analysed samples (a damaged bag)."""
    return bool(row['samples']) and row['failed'] < row['samples']


def _done(out_dir: Path, key: str, bag: Path) -> dict[str, Any] | None:
    """The summary of an earlier run with the same key on the same bag files, if any."""
    try:
        result = json.loads((out_dir / SUMMARY).read_text())
    except (OSError, ValueError):
        return None
    if result.get('key') != key or result['row'].get('status') == 'failed':
        return None
    files = [tuple(f) for f in result.get('bag_files', [])]
    return result if files == [tuple(f) for f in _bag_fingerprint(bag)] else None


Job = tuple[Path, Path]  # (bag, its output folder)


def _local(jobs: list[Job], args: tuple[Any, ...], workers: int
           ) -> Iterator[tuple[Job, dict[str, Any] | None, str]]:
    """Run on a local process pool; a worker that dies costs its bag one retry."""
    if workers == 1:
        for job in jobs:
            yield job, analyze_one(*job, *args), ''
        return
    # spawn: the caller may have threads (a progress bar); a forked lock would hang.
    context = multiprocessing.get_context('spawn')
    attempts = dict.fromkeys(jobs, 0)
    pending = list(jobs)
    while pending:
        retry: list[Job] = []
        with ProcessPoolExecutor(min(workers, len(pending)), mp_context=context) as pool:
            futures: dict[Future[dict[str, Any]], Job] = {
                pool.submit(analyze_one, *job, *args): job for job in pending}
            for future in as_completed(futures):
                job = futures[future]
                try:
                    yield job, future.result(), ''
                except BrokenProcessPool as err:
                    attempts[job] += 1
                    if attempts[job] >= 2:
                        yield job, None, f'the worker process died ({err})'
                    else:
                        retry.append(job)
        pending = retry


def _dask(jobs: list[Job], args: tuple[Any, ...], address: str
          ) -> Iterator[tuple[Job, dict[str, Any] | None, str]]:
    """Run on a Dask distributed cluster (bags and outputs on storage every worker sees)."""
    try:
        from distributed import Client
        from distributed import as_completed as completed
    except ImportError as err:
        raise ConfigError('--scheduler needs Dask distributed: pip install '
                          "'stability_monitor[fleet]'") from err
    try:
        client = Client(address, timeout='20s')
    except OSError as err:
        raise ConfigError(f'cannot reach the Dask scheduler at {address}: {err}') from err
    with client:
        futures = {client.submit(analyze_one, *job, *args, pure=False, key=f'analyze-{i}'): job
                   for i, job in enumerate(jobs)}
        for future in completed(futures):
            job = futures[future]
            try:
                yield job, future.result(), ''
            except Exception as err:  # a lost worker: the bag's row says so
                yield job, None, f'the Dask task failed: {type(err).__name__}: {err}'


def batch(bags: Sequence[Path], params_path: Path, out: Path, *, jobs: int | None = None,
          scheduler: str | None = None, urdf: str | None = None, write_bag: bool = True,
          write_plot: bool = True, progress: Callable[[int, int], None] | None = None
          ) -> BatchResult:
    """Analyse ``bags`` into ``out``; write ``fleet.parquet`` and ``events.parquet``.

    Args:
        bags: rosbag2 directories.
        params_path: The parameter file (every bag is analysed with it).
        out: Output folder; each bag's outputs in ``out/<bag name>/``.
        jobs: Local worker processes (default: the CPU count); 1 runs in this process.
        scheduler: A Dask distributed scheduler address: run there instead.
        urdf: URDF overriding ``robot_description_file``.
        write_bag: Write each bag's ``stability.mcap``.
        write_plot: Write each bag's ``stability.png``.
        progress: Called as ``progress(done, total)`` after every bag.

    Raises:
        ConfigError: bad parameters, no bag, pyarrow missing, the scheduler unreachable.
    """
    started = time.perf_counter()
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError as err:
        raise ConfigError("batch writes Parquet: pip install 'stability_monitor[fleet]' "
                          '(pyarrow)') from err
    if not bags:
        raise ConfigError('batch: no bag given')
    if jobs is not None and jobs < 1:
        raise ConfigError(f'--jobs must be at least 1, not {jobs}')
    workers = jobs or os.cpu_count() or 1
    params_path = params_path.resolve()
    key = run_key(params_path, urdf, write_bag, write_plot)
    out.mkdir(parents=True, exist_ok=True)
    bags = [Path(b).resolve() for b in bags]
    folders = [out.resolve() / name for name in _folders(bags)]
    results: dict[Path, dict[str, Any]] = {}
    todo: list[Job] = []
    for bag, folder in zip(bags, folders, strict=True):
        earlier = _done(folder, key, bag)
        if earlier is not None:
            results[folder] = earlier
        else:
            todo.append((bag, folder))
    skipped = len(results)
    if progress is not None:
        progress(skipped, len(bags))
    # One bag at a time in this process: a long one's files in a second process (two cores).
    files_process = None if workers == 1 and not scheduler else False
    args = (params_path, key, urdf, write_bag, write_plot, files_process)
    runs = _dask(todo, args, scheduler) if scheduler else _local(todo, args, workers)
    for (bag, folder), result, error in runs:
        if result is None:
            row = _row(folder.name, bag)
            row['error'] = error
        results[folder] = result or {'key': key, 'row': row, 'events': []}
        if progress is not None:
            progress(len(results), len(bags))
    rows = [results[folder]['row'] for folder in folders]
    events = [event for folder in folders for event in results[folder]['events']]
    fleet = out / 'fleet.parquet'
    events_path = out / 'events.parquet'
    pq.write_table(pa.Table.from_pylist(rows, schema=_fleet_schema(pa)), fleet)
    pq.write_table(pa.Table.from_pylist(events, schema=_events_schema(pa)), events_path)
    return BatchResult(rows=rows, events=events, workers=0 if scheduler else workers,
                       analysed=len(todo), skipped=skipped,
                       failed=[row['bag'] for row in rows if row['error']], fleet=fleet,
                       events_path=events_path, seconds=time.perf_counter() - started)


def _fleet_schema(pa: Any) -> Any:
    types = {'bag': pa.string(), 'path': pa.string(), 'status': pa.string(),
             'error': pa.string(), 'samples': pa.int64(), 'failed': pa.int64(),
             'events': pa.int64()}
    return pa.schema([(name, types.get(name, pa.int64() if name.endswith('_events')
                                       else pa.float64())) for name in fleet_columns()])


def _events_schema(pa: Any) -> Any:
    types = {'bag': pa.string(), 'kind': pa.string(), 'point': pa.string(),
             'contact': pa.string(), 'start_ns': pa.int64(), 'end_ns': pa.int64()}
    return pa.schema([(name, types.get(name, pa.float64())) for name in EVENT_TABLE])
