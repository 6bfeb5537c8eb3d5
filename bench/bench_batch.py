"""Benchmark ``stability-monitor batch``: 16 bags with 1 and 2 local workers, and a Dask
LocalCluster with 2 workers, in the same run.

Not a test. Writes (and caches) four recordings of the project's humanoid in MuJoCo
(stand, push, tip-over, single support) and copies each four times under other names: a
fleet of 16 bags. Each configuration runs the ``stability-monitor batch`` command line as
a user would (a fresh process: start-up included) into a fresh output folder, with the
default outputs (CSV, events, MCAP, plot). Reports the wall-clock times, the speedup of 2
workers over 1, and whether ``fleet.parquet`` and ``events.parquet`` are the same in every
configuration (the analysis-time column aside).

Run: ``python bench/bench_batch.py [--cache DIR] [--copies 4]``.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PARAMS = ROOT / 'config' / 'sm_humanoid.yaml'
SCENARIOS = {'stand': (2.0, 0.0), 'push': (3.0, 180.0), 'tip': (7.5, 0.0),
             'single_support': (6.0, 0.0)}


def recordings(cache: Path) -> list[Path]:
    from stability_monitor.core import load_params
    from stability_monitor.sim.humanoid import HumanoidSim
    from stability_monitor.sim.record import record
    from stability_monitor.sim.scenario import Scenario

    params = load_params(PARAMS)
    out = []
    for name, (seconds, force) in SCENARIOS.items():
        path = cache / name
        if not (path / 'metadata.yaml').exists():
            shutil.rmtree(path, ignore_errors=True)
            sim = HumanoidSim(Path(params.robot_description_file), params, sensor_frames={
                'left_foot': 'left_ft_sensor_link', 'right_foot': 'right_ft_sensor_link'})
            record(sim, Scenario(name, sim.joint_names, push_force=force or 180.0), path,
                   params, duration=seconds)
        out.append(path)
    return out


def fleet(sources: list[Path], folder: Path, copies: int) -> list[Path]:
    bags = []
    for k in range(copies):
        for source in sources:
            bag = folder / f'{source.name}_{k}'
            shutil.copytree(source, bag)
            bags.append(bag)
    return bags


def tables(out: Path) -> tuple[list[dict[str, object]], list[dict[str, object]]]:
    import pyarrow.parquet as pq

    rows = pq.read_table(out / 'fleet.parquet').to_pylist()
    for row in rows:
        row.pop('seconds')
    return rows, pq.read_table(out / 'events.parquet').to_pylist()


def run(bags: list[Path], out: Path, *extra: str) -> float:
    started = time.perf_counter()
    subprocess.run([sys.executable, '-m', 'stability_monitor.cli', 'batch', *map(str, bags),
                    '--params', str(PARAMS), '--out', str(out), '-q', *extra], check=True)
    return time.perf_counter() - started


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--cache', type=Path, default=Path(tempfile.gettempdir())
                        / 'stability_monitor_bench_batch')
    parser.add_argument('--copies', type=int, default=4, help='copies of each recording')
    args = parser.parse_args()
    args.cache.mkdir(parents=True, exist_ok=True)
    sources = recordings(args.cache)
    with tempfile.TemporaryDirectory() as tmp:
        bags = fleet(sources, Path(tmp) / 'bags', args.copies)
        print(f'{len(bags)} bags of {", ".join(SCENARIOS)}, default outputs (CSV, events, '
              'MCAP, plot)')
        one = run(bags, Path(tmp) / 'one', '--jobs', '1')
        print(f'  1 local worker : {one:6.1f} s')
        two = run(bags, Path(tmp) / 'two', '--jobs', '2')
        print(f'  2 local workers: {two:6.1f} s   speedup {one / two:.2f}')
        from distributed import LocalCluster

        with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                          host='127.0.0.1', dashboard_address=None) as cluster:
            dask = run(bags, Path(tmp) / 'dask', '--scheduler', cluster.scheduler_address)
        print(f'  Dask LocalCluster, 2 workers (cluster already up): {dask:6.1f} s   '
              f'speedup {one / dask:.2f}')
        reference = tables(Path(tmp) / 'one')
        same = {name: tables(Path(tmp) / name) == reference for name in ('two', 'dask')}
        print(f'  same fleet.parquet and events.parquet as 1 worker: {same}')
        return 0 if all(same.values()) else 1


if __name__ == '__main__':
    sys.exit(main())
