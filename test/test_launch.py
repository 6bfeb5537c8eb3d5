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
    # Optional robot_state_publisher and RViz, one namespace for the robot's nodes.
    for argument in ('robot_state_publisher', 'rviz', 'urdf', 'namespace', 'use_sim_time'):
        assert f"DeclareLaunchArgument('{argument}'" in source, argument
    assert source.count('namespace=namespace') == 3
    assert "executable='robot_state_publisher'" in source
    assert "os.path.join(share, 'viewing', 'stability_monitor.rviz')" in source


def test_launch_refers_to_installed_files() -> None:
    setup = (ROOT / 'setup.py').read_text()
    assert "glob('launch/*.launch.py')" in setup
    assert "glob('config/*.yaml')" in setup
    assert re.search(r"'stability_monitor_node = stability_monitor\.ros\.node:main'", setup)
    assert (ROOT / 'config' / 'sm_humanoid.yaml').is_file()
    assert "glob('viewing/*')" in setup
    assert (ROOT / 'viewing' / 'stability_monitor.rviz').is_file()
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
    assert len(description.entities) == 9


def test_viewing_files_show_topics_the_node_publishes() -> None:
    """The Foxglove layout and the RViz config parse, and every monitor topic they name
    is one the node publishes (a renamed output would leave them blank)."""
    import json

    import yaml

    from stability_monitor.outputs import POLYGON_TOPIC, streams

    published = {f'stability_monitor/{s.topic}' for s in streams(('left_foot', 'right_foot'))}
    published |= {f'stability_monitor/{POLYGON_TOPIC}', 'stability_monitor/markers'}
    layout = json.loads((ROOT / 'viewing' / 'stability_monitor.foxglove.json').read_text())
    named = set()
    for config in layout['configById'].values():
        named |= {t.lstrip('/') for t in config.get('topics', {})}
        named |= {p['value'].lstrip('/').split('.')[0] for p in config.get('paths', [])}
    rviz = yaml.safe_load((ROOT / 'viewing' / 'stability_monitor.rviz').read_text())
    named |= {d['Topic']['Value'] for d in rviz['Visualization Manager']['Displays']
              if 'Topic' in d}
    monitor = {n for n in named if n.startswith('stability_monitor/')}
    assert monitor
    assert monitor <= published, monitor - published
