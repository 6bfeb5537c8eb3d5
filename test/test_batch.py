"""``batch``: many simulated bags (and two bad ones) on a local pool, in this process and
on a Dask LocalCluster; the tables against each bag's own ``analyze`` outputs."""

from __future__ import annotations

import csv
import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from helpers import PARAMS, ROOT
from stability_monitor.batch import EVENT_TABLE, batch, fleet_columns
from stability_monitor.cli import main
from stability_monitor.core.events import KINDS
from stability_monitor.quantities import POINTS

pa = pytest.importorskip('pyarrow')
pq = pytest.importorskip('pyarrow.parquet')
pytest.importorskip('mujoco')
from sim_runs import simulate  # noqa: E402

pytestmark = pytest.mark.sim


@pytest.fixture(scope='module')
def fleet(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    """Three recorded runs, a recording cut in half, and a folder that is not a bag."""
    root = tmp_path_factory.mktemp('fleet')
    bags = []
    for name, scenario, duration, force in (('stand', 'stand', 1.0, 0.0),
                                            ('push', 'push', 2.0, 80.0),
                                            ('fall', 'push', 2.5, 180.0)):
        run = simulate(root / f'sim_{name}', scenario, duration=duration, push_force=force)
        shutil.copytree(run.bag, root / name)
        bags.append(root / name)
    damaged = root / 'damaged'
    shutil.copytree(root / 'push', damaged)
    (recording,) = damaged.glob('*.mcap')
    data = recording.read_bytes()
    recording.write_bytes(data[:len(data) // 2])
    (root / 'notabag').mkdir()
    return [*bags, damaged, root / 'notabag']


def _table(path: Path) -> list[dict[str, object]]:
    rows = pq.read_table(path).to_pylist()
    for row in rows:
        row.pop('seconds', None)
    return rows


def test_batch_rows_events_errors_and_resume(fleet: list[Path], tmp_path: Path) -> None:
    out = tmp_path / 'out'
    result = batch(fleet, PARAMS, out, jobs=2, write_bag=False, write_plot=False)
    table = pq.read_table(out / 'fleet.parquet')
    assert tuple(table.column_names) == fleet_columns()
    rows = {row['bag']: row for row in table.to_pylist()}
    assert [row['bag'] for row in table.to_pylist()] == [p.name for p in fleet]
    assert {b: r['status'] for b, r in rows.items()} == {
        'stand': 'ok', 'push': 'ok', 'fall': 'ok', 'damaged': 'partial', 'notabag': 'failed'}
    assert rows['damaged']['error'].startswith('damaged: ')
    assert 'analysed up to it' in rows['damaged']['error']
    assert 'notabag' in rows['notabag']['error']
    assert result.failed == ['damaged', 'notabag']
    # Each good bag's row and events are its own analyze outputs.
    events = pq.read_table(out / 'events.parquet')
    assert tuple(events.column_names) == EVENT_TABLE
    for name in ('stand', 'push', 'fall', 'damaged'):
        with (out / name / 'stability.csv').open() as stream:
            samples = list(csv.DictReader(stream))
        with (out / name / 'events.csv').open() as stream:
            own = list(csv.DictReader(stream))
        row = rows[name]
        assert row['samples'] == len(samples)
        for point in POINTS:
            column = f'{point.csv}_margin'
            margins = [float(s[column]) for s in samples if s[column]]
            # (the FRI is undefined in double support: standing, it has no value)
            assert row[f'min_{point.name}_margin'] == (
                pytest.approx(min(margins), abs=1e-8) if margins else None)
        mine = [e for e in events.to_pylist() if e['bag'] == name]
        assert [(e['kind'], e['start_ns']) for e in mine] == [
            (e['kind'], int(e['start'].replace('.', ''))) for e in own]
        assert row['events'] == len(own)
        for kind in KINDS:
            assert row[f'{kind}_events'] == sum(e['kind'] == kind for e in own)
    assert rows['stand']['events'] == 0
    assert rows['push']['push_events'] == 1
    assert rows['push']['fall_events'] == 0
    assert rows['fall']['fall_events'] == 1
    assert rows['damaged']['samples'] < rows['push']['samples']
    # Again: the done bags are skipped (their summaries untouched), the failed one retried.
    stamps = {p.name: (out / p.name / 'summary.json').stat().st_mtime_ns for p in fleet}
    again = batch(fleet, PARAMS, out, jobs=2, write_bag=False, write_plot=False)
    assert (again.skipped, again.analysed) == (4, 1)
    assert _table(out / 'fleet.parquet') == [
        {k: v for k, v in r.items() if k != 'seconds'} for r in table.to_pylist()]
    for bag in fleet[:4]:
        assert (out / bag.name / 'summary.json').stat().st_mtime_ns == stamps[bag.name]
    # Other parameters, or another recording under the same name: analysed again.
    document = yaml.safe_load(PARAMS.read_text())
    section = document['stability_monitor']['ros__parameters']
    section['robot_description_file'] = str(PARAMS.parent / section['robot_description_file'])
    section['events'] = {'push_force': 200.0}
    changed = tmp_path / 'changed.yaml'
    changed.write_text(yaml.safe_dump(document))
    third = batch(fleet[:2], changed, out, jobs=1, write_bag=False, write_plot=False)
    assert (third.skipped, third.analysed) == (0, 2)
    assert json.loads((out / 'push' / 'summary.json').read_text())['row']['push_events'] == 0


def test_one_worker_and_a_dask_cluster_give_the_same_tables(fleet: list[Path],
                                                            tmp_path: Path) -> None:
    distributed = pytest.importorskip('distributed')
    two = tmp_path / 'two'
    batch(fleet, PARAMS, two, jobs=2, write_bag=False, write_plot=False)
    one = tmp_path / 'one'
    batch(fleet, PARAMS, one, jobs=1, write_bag=False, write_plot=False)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host='127.0.0.1', dashboard_address=None) as cluster:
        dask = tmp_path / 'dask'
        batch(fleet, PARAMS, dask, scheduler=cluster.scheduler_address, write_bag=False,
              write_plot=False)

    def same(folder: Path, name: str) -> list[dict[str, object]]:
        rows = _table(folder / name)
        for row in rows:  # each run's own folder
            if 'error' in row and isinstance(row['error'], str):
                row['error'] = row['error'].replace(str(folder), 'OUT')
        return rows
    for name in ('fleet.parquet', 'events.parquet'):
        assert same(one, name) == same(two, name) == same(dask, name)


def test_cli_and_the_readme_query(fleet: list[Path], tmp_path: Path,
                                  capsys: pytest.CaptureFixture[str]) -> None:
    """The command prints what it did and every bag that failed, exits 1 for them; the
    README's DuckDB query runs on its tables and puts the fall first."""
    duckdb = pytest.importorskip('duckdb')
    out = tmp_path / 'out'
    code = main(['batch', *map(str, fleet), '--params', str(PARAMS), '--out', str(out),
                 '--jobs', '2', '--no-bag'])
    printed = capsys.readouterr()
    assert code == 1
    assert '5 bags: 5 analysed with 2 local worker(s), 0 already done' in printed.out
    assert 'fall: 1 fall(s)' in printed.out
    assert re.search(r'batch: notabag \(failed\): cannot read bag', printed.err)
    assert 'batch: damaged (partial): damaged: ' in printed.err
    assert (out / 'fall' / 'stability.png').exists()
    assert not (out / 'fall' / 'stability.mcap').exists()
    assert main(['batch', str(fleet[0]), '--params', str(PARAMS), '--out', str(out),
                 '--jobs', '0']) == 1
    assert 'batch: error: --jobs must be at least 1, not 0' in capsys.readouterr().err
    readme = (ROOT / 'README.md').read_text()
    query = re.search(r'```sql\n(.*?)```', readme, re.DOTALL)
    assert query is not None
    found = duckdb.sql(query.group(1).replace('fleet_out/', f'{out}/')).fetchall()
    assert found
    assert found[0][0] == 'fall'
    assert all(np.isfinite(r[3]) for r in found)
