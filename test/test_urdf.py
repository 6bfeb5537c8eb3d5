"""The project's humanoid: generated file up to date, physically valid, frames in place."""

from __future__ import annotations

import importlib.util
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest

from helpers import URDF, configuration, place_frame, standing_joints
from stability_monitor.core import ModelError, RobotModel


def test_committed_urdf_is_the_generator_output() -> None:
    spec = importlib.util.spec_from_file_location('gen', URDF.parent / 'generate_sm_humanoid.py')
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert module.build() == URDF.read_text(), 'run python urdf/generate_sm_humanoid.py'


def test_inertias_are_physical() -> None:
    root = ET.parse(URDF).getroot()
    for link in root.iter('link'):
        inertial = link.find('inertial')
        if inertial is None:
            continue
        mass = float(inertial.find('mass').get('value'))
        i = inertial.find('inertia')
        tensor = np.array([[float(i.get('ixx')), float(i.get('ixy')), float(i.get('ixz'))],
                           [float(i.get('ixy')), float(i.get('iyy')), float(i.get('iyz'))],
                           [float(i.get('ixz')), float(i.get('iyz')), float(i.get('izz'))]])
        principal = np.linalg.eigvalsh(tensor)
        assert mass > 0, link.get('name')
        assert principal.min() > 0, link.get('name')
        a, b, c = principal
        assert a + b >= c, link.get('name')  # eigvalsh sorts: a <= b <= c


def test_robot_size_and_frames() -> None:
    robot = RobotModel(URDF)
    assert 30.0 <= robot.mass <= 80.0
    assert len(robot.joint_names) >= 20
    legs = [n for n in robot.joint_names if n.startswith('left_') and 'shoulder' not in n
            and 'elbow' not in n]
    assert len(legs) >= 6
    model, data = robot.model, robot.model.createData()
    q = configuration(robot, standing_joints(robot))
    place_frame(robot, q, 'left_sole_link', pin.SE3.Identity())
    pin.framesForwardKinematics(model, data, q)
    for side in ('left', 'right'):
        sole = data.oMf[model.getFrameId(f'{side}_sole_link')]
        sensor = data.oMf[model.getFrameId(f'{side}_ft_sensor_link')]
        assert abs(sole.translation[2]) < 1e-9  # both soles on the ground when standing
        assert np.allclose(sole.rotation, np.eye(3), atol=1e-9)
        assert sensor.translation[2] > sole.translation[2] + 0.03


def test_broken_urdfs_are_refused(tmp_path, capfd: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(ModelError, match='robot description file not found'):
        RobotModel(tmp_path / 'missing.urdf')
    with pytest.raises(ModelError, match=r'cannot load URDF.*parser: .*MISMATCHED_ELEMENT'):
        RobotModel('<robot name="x"><link name="a"></robot>')
    dangling = tmp_path / 'dangling.urdf'
    dangling.write_text('<robot name="x"><link name="a"/><joint name="j" type="revolute">'
                        '<parent link="a"/><child link="nowhere"/><axis xyz="0 0 1"/>'
                        '<limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>')
    with pytest.raises(ModelError, match='cannot load URDF'):
        RobotModel(dangling)
    # What the C++ parser prints is folded into the message, not left on stderr.
    assert capfd.readouterr().err == ''
