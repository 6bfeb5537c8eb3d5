"""``stability-monitor init`` on real humanoids (example-robot-data): the file it writes is one
the monitor accepts, its soles lie on the bottom of the feet' collision geometry and the
ground-projected CoM at the neutral pose is inside their support polygon.

The sole heights are checked with Coal's own distance query between each collision geometry
and the ground half-space, not with the vertices ``init`` reads."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from stability_monitor.cli import main
from stability_monitor.core import load_params
from stability_monitor.core.errors import ModelError
from stability_monitor.core.model import RobotModel
from stability_monitor.core.monitor import StabilityMonitor
from stability_monitor.init import guess

coal = pytest.importorskip('coal')


def _robots() -> Path | None:
    for entry in map(Path, sys.path):
        share = entry / 'cmeel.prefix/share/example-robot-data/robots'
        if share.is_dir():
            return share
    return None


ROBOTS = _robots()
URDFS = {
    'talos': 'talos_data/robots/talos_full_v2.urdf',
    'g1_with_hands': 'g1_description/urdf/g1_29dof_with_hand_rev_1_0.urdf',
    'romeo': 'romeo_description/urdf/romeo.urdf',
    'icub': 'icub_description/robots/icub.urdf',
}
needs_robots = pytest.mark.skipif(ROBOTS is None, reason='example-robot-data is not installed')


def _ground_gap(urdf: Path, link: str, height: float) -> float:
    """Signed distance [m] from the plane z = ``height`` to the lowest point of ``link``'s
    collision geometry at the neutral pose (negative: the geometry goes below it)."""
    model = pin.buildModelFromUrdf(str(urdf), pin.JointModelFreeFlyer())
    geometry = pin.buildGeomFromUrdf(model, str(urdf), pin.COLLISION,
                                     package_dirs=[str(p) for p in urdf.parents])
    data, gdata = model.createData(), geometry.createData()
    pin.framesForwardKinematics(model, data, pin.neutral(model))
    pin.updateGeometryPlacements(model, data, geometry, gdata)
    frame = model.getFrameId(link)
    ground = coal.Halfspace(np.array([0.0, 0.0, 1.0]), height)  # the half-space z <= height
    gaps = []
    for index, obj in enumerate(geometry.geometryObjects):
        if obj.parentFrame != frame:
            continue
        result = coal.DistanceResult()
        placement = gdata.oMg[index]
        coal.distance(obj.geometry, coal.Transform3s(placement.rotation, placement.translation),
                      ground, coal.Transform3s(), coal.DistanceRequest(), result)
        gaps.append(result.min_distance)
    return min(gaps)


@needs_robots
@pytest.mark.parametrize('robot', sorted(URDFS))
def test_init_on_a_real_humanoid(robot: str, tmp_path: Path) -> None:
    assert ROBOTS is not None
    urdf = ROBOTS / URDFS[robot]
    out = tmp_path / f'{robot}.yaml'
    assert main(['init', str(urdf), '--out', str(out)]) == 0
    params = load_params(out)  # the file the node reads, through the node's own checks
    robot_model = RobotModel(Path(params.robot_description_file))
    StabilityMonitor(robot_model, params)
    model, data = robot_model.model, robot_model.model.createData()
    q = pin.neutral(model)
    pin.framesForwardKinematics(model, data, q)
    corners = []
    for contact in params.contacts:
        sole = data.oMf[model.getFrameId(contact.frame)] * pin.SE3(
            pin.rpy.rpyToMatrix(*contact.sole_offset[3:]), np.array(contact.sole_offset[:3]))
        assert np.allclose(sole.rotation[:, 2], [0.0, 0.0, 1.0], atol=1e-4)  # z up
        gap = _ground_gap(urdf, contact.frame, sole.translation[2])
        assert abs(gap) < 0.005, (contact.name, gap)  # on the bottom of the foot
        for x, y in contact.sole_vertices:
            corners.append((sole * np.array([x, y, 0.0]))[:2])
    assert params.contacts[0].frame != params.contacts[1].frame
    from scipy.spatial import Delaunay
    com = pin.centerOfMass(model, data, q)
    assert Delaunay(np.array(corners)).find_simplex(com[:2]) >= 0, 'GCoM outside the polygon'


@needs_robots
def test_left_and_right_follow_the_link_names() -> None:
    """iCub's root link has +y on the robot's right: the names decide, not the sign of y."""
    assert ROBOTS is not None
    found = guess(ROBOTS / URDFS['icub'])
    assert (found.left.link, found.right.link) == ('l_foot', 'r_foot')
    assert found.left.sole_in_world[1] < 0.0 < found.right.sole_in_world[1]


def test_init_on_the_project_robot_matches_its_hand_written_file(tmp_path: Path) -> None:
    """urdf/sm_humanoid.urdf has box feet: the guessed soles are the boxes' bottoms, the same
    polygon as config/sm_humanoid.yaml's (written by hand) and on the same plane."""
    from helpers import PARAMS

    written = load_params(PARAMS)
    found = guess(Path(written.robot_description_file))
    robot_model = RobotModel(Path(written.robot_description_file))
    model, data = robot_model.model, robot_model.model.createData()
    pin.framesForwardKinematics(model, data, pin.neutral(model))
    for contact, foot in zip(written.contacts, (found.left, found.right), strict=True):
        by_hand = data.oMf[model.getFrameId(contact.frame)]
        guessed = data.oMf[model.getFrameId(foot.link)] * pin.SE3(
            pin.rpy.rpyToMatrix(*foot.sole_offset[3:]), np.array(foot.sole_offset[:3]))
        hand = {tuple(np.round((by_hand * np.array([x, y, 0.0]))[:2], 6))
                for x, y in contact.sole_vertices}
        guess_ = {tuple(np.round((guessed * np.array([x, y, 0.0]))[:2], 6))
                  for x, y in foot.vertices}
        assert hand == guess_, contact.name
        assert guessed.translation[2] == pytest.approx(by_hand.translation[2], abs=1e-9)


def test_init_refuses_a_robot_without_two_legs(tmp_path: Path, capsys: pytest.CaptureFixture
                                               ) -> None:
    urdf = tmp_path / 'arm.urdf'
    urdf.write_text("""<robot name="arm">
  <link name="base"><collision><geometry><box size="0.2 0.2 0.1"/></geometry></collision>
    <inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0"
      iyz="0"/></inertial></link>
  <link name="upper"><collision><origin xyz="0 0 0.2"/><geometry><box size="0.05 0.05 0.4"/>
    </geometry></collision><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01"
      izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="shoulder" type="revolute"><parent link="base"/><child link="upper"/>
    <origin xyz="0 0 0.05"/><axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="1"
      velocity="1"/></joint>
</robot>""")
    with pytest.raises(ModelError, match='not two legs at the neutral pose: base reaches '
                                         'lowest; init needs two feet'):
        guess(urdf)
    assert main(['init', str(urdf)]) == 1
    assert 'not two legs' in capsys.readouterr().err


def _biped(path: Path, foot: str) -> Path:
    """A base and two legs (hip pitch at y = ±0.1 m) ending in ``foot``'s collision XML, its
    centre 0.5 m below the hip."""
    inertial = ('<inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" '
                'ixy="0" ixz="0" iyz="0"/></inertial>')
    legs = ''.join(f"""
  <link name="{side}_leg"><collision><origin xyz="0 0 -0.5"/><geometry>{foot}</geometry>
    </collision>{inertial}</link>
  <joint name="{side}_hip" type="revolute"><parent link="pelvis"/><child link="{side}_leg"/>
    <origin xyz="0 {y} 0"/><axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="1"
      velocity="1"/></joint>""" for side, y in (('left', 0.1), ('right', -0.1)))
    path.write_text(f'<robot name="biped"><link name="pelvis">{inertial}</link>{legs}'
                    '</robot>')
    return path


def test_cylinder_feet_give_their_rim(tmp_path: Path) -> None:
    found = guess(_biped(tmp_path / 'cylinders.urdf',
                         '<cylinder radius="0.05" length="0.04"/>'))
    assert (found.base_frame, found.left.link, found.right.link) == \
        ('pelvis', 'left_leg', 'right_leg')
    for foot in (found.left, found.right):
        assert foot.sole_offset == pytest.approx((0.0, 0.0, -0.52, 0.0, 0.0, 0.0), abs=1e-12)
        assert np.hypot(*foot.vertices.T) == pytest.approx(0.05, abs=1e-12)
        assert len(foot.vertices) == 32


def test_point_feet_are_refused(tmp_path: Path) -> None:
    urdf = _biped(tmp_path / 'spheres.urdf', '<sphere radius="0.03"/>')
    with pytest.raises(ModelError, match=r'the bottom of (left|right)_leg is not a sole'):
        guess(urdf)
    with pytest.raises(ModelError, match='no such file'):
        guess(tmp_path / 'missing.urdf')


def test_init_will_not_overwrite_nor_crash_on_a_bad_out(tmp_path: Path,
                                                        capsys: pytest.CaptureFixture) -> None:
    urdf = _biped(tmp_path / 'cylinders.urdf', '<cylinder radius="0.05" length="0.04"/>')
    out = tmp_path / 'biped.yaml'
    assert main(['init', str(urdf), '--out', str(out)]) == 0
    assert load_params(out).contacts[0].frame == 'left_leg'
    assert main(['init', str(urdf), '--out', str(out)]) == 1
    assert 'exists; pass --force' in capsys.readouterr().err
    assert main(['init', str(urdf), '--out', str(out), '--force']) == 0
    assert main(['init', str(urdf), '--out', str(tmp_path / 'no' / 'dir.yaml')]) == 1
    assert 'cannot write' in capsys.readouterr().err
