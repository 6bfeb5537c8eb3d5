"""The launch file (for real ROS installs): it compiles and names the right things.

``launch`` and ``launch_ros`` are not available as wheels here, so the file is checked
statically; with them installed, the launch description itself is built and inspected.
"""

from __future__ import annotations

import ast
import importlib.util
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
LAUNCH = ROOT / 'launch' / 'stability_monitor.launch.py'


def test_launch_file_compiles_and_names_the_executable() -> None:
    source = LAUNCH.read_text()
    tree = ast.parse(source)
    functions = {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
    assert 'generate_launch_description' in functions
    assert "EXECUTABLE = 'stability_monitor_node'" in source
    assert "PACKAGE = 'stability_monitor'" in source
    assert "name='stability_monitor'" in source
    assert "os.path.join(share, 'config', 'sm_humanoid.yaml')" in source


def test_launch_refers_to_installed_files() -> None:
    setup = (ROOT / 'setup.py').read_text()
    assert "glob('launch/*.launch.py')" in setup
    assert "glob('config/*.yaml')" in setup
    assert re.search(r"'stability_monitor_node = stability_monitor\.ros\.node:main'", setup)
    assert (ROOT / 'config' / 'sm_humanoid.yaml').is_file()
    # The installed console script exists (pip install -e made it).
    assert (Path(sys.executable).parent / 'stability_monitor_node').exists()


@pytest.mark.skipif(importlib.util.find_spec('launch_ros') is None,
                    reason='launch_ros is not installed (no wheel on PyPI)')
def test_launch_description_builds() -> None:  # pragma: no cover - needs a ROS install
    spec = importlib.util.spec_from_file_location('launch_file', LAUNCH)
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    description = module.generate_launch_description()
    assert len(description.entities) == 4
