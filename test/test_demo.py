"""``make demo``'s command headless for a few seconds, and the README's analyze example."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import pytest

from helpers import PARAMS, ROOT
from ros_helpers import new_domain, ros_env

pytestmark = [pytest.mark.ros, pytest.mark.sim]


def test_demo_runs_headless_and_writes_its_outputs(tmp_path: Path) -> None:
    out = tmp_path / 'demo_out'
    process = subprocess.run(
        [sys.executable, '-m', 'stability_monitor.cli', 'demo', '--duration', '2.0', '--out',
         str(out)], env=ros_env(new_domain()), capture_output=True, text=True, timeout=180,
        check=False)
    assert process.returncode == 0, process.stdout + process.stderr
    assert 'Traceback' not in process.stdout + process.stderr
    for name in ('demo.mcap', 'stability.csv', 'stability.png', 'stability.mcap'):
        assert (out / name).stat().st_size > 1000, name
    assert (out / 'input_bag' / 'metadata.yaml').exists()
    with (out / 'stability.csv').open() as stream:
        rows = list(csv.DictReader(stream))
    assert len(rows) == 2000
    assert 'phase: swaying' in process.stdout  # no live view without a terminal: phase lines
    assert 'demo.mcap' in process.stdout


def test_readme_analyze_example(tmp_path: Path) -> None:
    readme = (ROOT / 'examples' / 'README.md').read_text()
    command = ('stability-monitor analyze examples/demo_full --params config/sm_humanoid.yaml '
               '--out out/')
    assert command in readme
    assert command in (ROOT / 'README.md').read_text()
    bag = ROOT / 'examples' / 'demo_full'
    assert sum(f.stat().st_size for f in bag.iterdir()) < 5_000_000
    process = subprocess.run(
        [sys.executable, '-m', 'stability_monitor.cli', 'analyze', str(bag), '--params',
         str(PARAMS), '--out', str(tmp_path / 'out')], capture_output=True, text=True,
        timeout=180, check=False)
    assert process.returncode == 0, process.stderr
    assert '8000 samples' in process.stdout
    assert (tmp_path / 'out' / 'stability.png').exists()
