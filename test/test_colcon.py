"""The package as a ROS 2 user installs it: ``colcon build`` in a workspace (no symlink
install), then the *installed* node with the *installed* configuration, found through
``ament_index``, until it subscribes to its inputs."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip('rclpy')
pytest.importorskip('ament_index_python')

from helpers import ROOT
from ros_helpers import Collector, Process, new_domain, ros_env

pytestmark = pytest.mark.ros
COLCON = shutil.which('colcon') or str(Path(sys.executable).parent / 'colcon')


@pytest.mark.skipif(not Path(COLCON).exists(), reason='colcon is not installed')
def test_installed_node_starts_from_the_installed_config(tmp_path: Path) -> None:
    workspace = tmp_path / 'ws'
    (workspace / 'src').mkdir(parents=True)
    (workspace / 'src' / 'stability_monitor').symlink_to(ROOT, target_is_directory=True)
    env = {**os.environ, 'PATH': f'{Path(sys.executable).parent}:{os.environ["PATH"]}'}
    build = subprocess.run([COLCON, 'build', '--base-paths', 'src', '--build-base', 'build',
                            '--install-base', 'install'], cwd=workspace, env=env,
                           capture_output=True, text=True, timeout=600, check=False)
    assert build.returncode == 0, build.stdout + build.stderr
    prefix = workspace / 'install' / 'stability_monitor'
    share = prefix / 'share' / 'stability_monitor'
    for installed in ('config/sm_humanoid.yaml', 'urdf/sm_humanoid.urdf', 'package.xml',
                      'launch/stability_monitor.launch.py', 'viewing/stability_monitor.rviz'):
        assert (share / installed).is_file(), installed
    executable = prefix / 'lib' / 'stability_monitor' / 'stability_monitor_node'
    assert executable.is_file()
    site = next((prefix / 'lib').glob('python3*/site-packages'))
    domain = new_domain()
    run_env = {**ros_env(domain), 'AMENT_PREFIX_PATH': str(prefix),
               'PYTHONPATH': f'{site}{os.pathsep}{os.environ.get("PYTHONPATH", "")}'}
    # The installed config names its URDF relative to itself (../urdf): the node finds
    # it in the installed share folder, from an unrelated working folder.
    node = Process([sys.executable, str(executable), '--ros-args', '--params-file',
                    str(share / 'config' / 'sm_humanoid.yaml')], run_env)
    collector = Collector(domain, {})
    try:
        node.wait_for_line('monitoring 23 joints', timeout=120)
        deadline = time.monotonic() + 30
        while (collector.node.count_subscribers('/joint_states') == 0
               and time.monotonic() < deadline):
            time.sleep(0.1)
        assert collector.node.count_subscribers('/joint_states') >= 1
        assert collector.node.count_subscribers('/left_foot/wrench') >= 1
    finally:
        code = node.stop()
        collector.close()
    assert code == 0, node.text
    assert 'Traceback' not in node.text, node.text
    # And it was the installed copy that ran, not the checkout.
    where = subprocess.run([sys.executable, '-c', 'import stability_monitor, sys; '
                            'sys.stdout.write(stability_monitor.__file__)'], env=run_env,
                           capture_output=True, text=True, check=True, cwd=tmp_path).stdout
    assert Path(where).resolve().is_relative_to(site.resolve()), where
