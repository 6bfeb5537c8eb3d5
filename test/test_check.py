"""``stability-monitor check`` on the sim's bags: silent on a clean recording, and each fault
a real stack or sensor brings named in one line."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import Writer

pytest.importorskip('mujoco')

from helpers import PARAMS
from sim_runs import simulate
from stability_monitor.check import check
from stability_monitor.cli import main
from stability_monitor.core import load_params
from stability_monitor.io import messages
from stability_monitor.io.bag import TYPESTORE
from stability_monitor.io.decode import InputDecoder
from stability_monitor.sim.record import Timing

pytestmark = pytest.mark.sim
FOOT_MASS = 1.5  # [kg] below each sensor, uncompensated


@pytest.fixture(scope='module')
def clean(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two seconds of the humanoid standing, recorded as the project's stack publishes."""
    return simulate(tmp_path_factory.mktemp('clean'), 'stand').bag


def _rewrite(source: Path, target: Path, topic: str, change: Callable[[bytes], bytes | None]
             ) -> Path:
    """``source`` with every message of ``topic`` changed (None: dropped)."""
    with AnyReader([source], default_typestore=TYPESTORE) as reader, \
            Writer(target, version=9) as writer:
        conns = {c.topic: writer.add_connection(c.topic, c.msgtype, typestore=TYPESTORE)
                 for c in reader.connections}
        for connection, log_time, raw in reader.messages():
            data = change(bytes(raw)) if connection.topic in (topic, '*') else bytes(raw)
            if data is not None:
                writer.write(conns[connection.topic], log_time, data)
    return target


def _wrench(change: Callable[[object], tuple[str, np.ndarray, np.ndarray]]
            ) -> Callable[[bytes], bytes]:
    def rewrite(raw: bytes) -> bytes:
        wrench = InputDecoder().wrench(raw)
        frame, force, torque = change(wrench)
        return messages.wrench_stamped(wrench.stamp_ns, frame, force, torque)
    return rewrite


def _both_feet(source: Path, target: Path, change: Callable[[bytes], bytes]) -> Path:
    middle = _rewrite(source, target.with_name(target.name + '_half'), '/left_foot/wrench',
                      change)
    return _rewrite(middle, target, '/right_foot/wrench', change)


def test_a_clean_recording_has_no_finding(clean: Path) -> None:
    assert check(clean, load_params(PARAMS)) == []
    assert main(['check', str(clean), '--params', str(PARAMS)]) == 0


def _findings(bag: Path) -> str:
    return '\n'.join(check(bag, load_params(PARAMS)))


def test_flipped_wrench_sign(clean: Path, tmp_path: Path) -> None:
    bag = _both_feet(clean, tmp_path / 'flipped', _wrench(
        lambda w: (w.frame, -w.force_in_frame, -w.torque_in_frame)))
    found = _findings(bag)
    assert 'the wrench sign is flipped' in found, found


def test_wrench_in_the_wrong_frame(clean: Path, tmp_path: Path) -> None:
    """The left sensor's data labelled with the pelvis frame: the CoP and the model ZMP
    part ways."""
    bag = _rewrite(clean, tmp_path / 'frame', '/left_foot/wrench', _wrench(
        lambda w: ('base_link', w.force_in_frame, w.torque_in_frame)))
    found = _findings(bag)
    assert 'the measured CoP and the model ZMP differ by' in found, found


def test_missing_mass_compensation(clean: Path, tmp_path: Path) -> None:
    """Each ankle sensor reports the force on the sensor, the 1.5 kg foot below it not
    compensated (the sensors are level while standing: along their z)."""
    bag = _both_feet(clean, tmp_path / 'uncompensated', _wrench(
        lambda w: (w.frame, w.force_in_frame - [0.0, 0.0, FOOT_MASS * 9.81],
                   w.torque_in_frame)))
    found = _findings(bag)
    assert 'the mass below the sensors is not compensated' in found, found
    assert '3.0' in found.split('kg unaccounted')[0][-6:], found


def test_joint_states_published_first(tmp_path: Path) -> None:
    bag = simulate(tmp_path, 'stand', duration=1.0, timing=Timing(joints_first=True)).bag
    found = _findings(bag)
    assert 'joint_states are published before the wrenches of their cycle' in found, found


def test_slow_odometry(tmp_path: Path) -> None:
    bag = simulate(tmp_path, 'stand', duration=1.0, timing=Timing(odometry_rate=100.0)).bag
    found = _findings(bag)
    assert 'odometry at 100 Hz, joint_states at 1000 Hz' in found, found


def test_a_missing_joint(clean: Path, tmp_path: Path) -> None:
    def drop_elbow(raw: bytes) -> bytes:
        joints = InputDecoder().joints(raw)
        keep = [i for i, n in enumerate(joints.names) if n != 'left_elbow']
        velocity = None if joints.velocity is None else joints.velocity[keep]
        return messages.joint_state(joints.stamp_ns, tuple(joints.names[i] for i in keep),
                                    joints.position[keep], velocity)
    bag = _rewrite(clean, tmp_path / 'no_elbow', '/joint_states', drop_elbow)
    found = _findings(bag)
    assert 'joint_states never carry 1 model joint(s) (left_elbow)' in found, found
    assert main(['check', str(bag), '--params', str(PARAMS)]) == 1


def test_split_joint_states_miss_no_joint(clean: Path, tmp_path: Path) -> None:
    """A stack that publishes each cycle's joints in two messages (legs, then the rest) carries
    every joint: no joint is reported missing, and the rest of the recording stays clean."""
    target = tmp_path / 'split'
    with AnyReader([clean], default_typestore=TYPESTORE) as reader, \
            Writer(target, version=9) as writer:
        conns = {c.topic: writer.add_connection(c.topic, c.msgtype, typestore=TYPESTORE)
                 for c in reader.connections}
        for connection, log_time, raw in reader.messages():
            if connection.topic != '/joint_states':
                writer.write(conns[connection.topic], log_time, bytes(raw))
                continue
            joints = InputDecoder().joints(bytes(raw))
            half = len(joints.names) // 2
            for part in (slice(0, half), slice(half, None)):
                velocity = None if joints.velocity is None else joints.velocity[part]
                writer.write(conns[connection.topic], log_time, messages.joint_state(
                    joints.stamp_ns, joints.names[part], joints.position[part], velocity))
    found = _findings(target)
    assert found == '', found
