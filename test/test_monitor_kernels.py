"""The monitor's per-sample kernels against numpy, Pinocchio and hand-made cases.

``contacts_row`` replaced numpy code in ``StabilityMonitor.fill_row``; its scalar loops
must give that code's rows to round-off (1e-12 of the numbers' size; NaN where NaN), on
random placements, wrenches of every size, missing wrenches and soles in and out of the
polygon. The joints' kernel is
checked against Pinocchio's configuration (continuous joints as cos, sin) and back, the
filters' step against the numpy expressions it replaced, the pose's advance against
Pinocchio's ``exp6``.
"""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest

from stability_monitor.core import kernels
from stability_monitor.core.criteria import MeasuredBatch


def _numpy_row(batch: MeasuredBatch, i: int, placements: list[tuple[pin.SE3, pin.SE3]],
               wrenches: list[np.ndarray | None], in_polygon: list[bool],
               soles: list[np.ndarray]) -> int:
    """The former fill_row code, on Pinocchio placements (wrench frame, sole frame)."""
    for k, (wrench, (frame, sole)) in enumerate(zip(wrenches, placements, strict=True)):
        if wrench is None:
            for array in (batch.force, batch.torque, batch.origin, batch.plane_point,
                          batch.plane_normal):
                array[i, k] = np.nan
            continue
        rotation = frame.rotation
        batch.force[i, k] = rotation @ wrench[:3]
        batch.torque[i, k] = rotation @ wrench[3:]
        batch.origin[i, k] = frame.translation
        batch.plane_point[i, k] = sole.translation
        batch.plane_normal[i, k] = sole.rotation[:, 2]
    f, o = batch.force[i], batch.origin[i]
    total = batch.contact_total[i]
    total[:3] = f.sum(axis=0)
    total[3] = (o[:, 1] * f[:, 2] - o[:, 2] * f[:, 1]).sum()
    total[4] = (o[:, 2] * f[:, 0] - o[:, 0] * f[:, 2]).sum()
    total[5] = (o[:, 0] * f[:, 1] - o[:, 1] * f[:, 0]).sum()
    total[3:] += batch.torque[i].sum(axis=0)
    count = supporting = 0
    upright = True
    for (_, placement), use, sole in zip(placements, in_polygon, soles, strict=True):
        if not use:
            continue
        rotation = placement.rotation
        m = sole.shape[1]
        batch.sole_xy[i, count:count + m] = (rotation[:2, :2] @ sole).T + \
            placement.translation[:2]
        upright = upright and rotation[2, 2] > 0.0
        count += m
        supporting += 1
    batch.sole_count[i] = count
    batch.single_sole[i] = supporting == 1 and upright
    return supporting


def _kernel_row(batch: MeasuredBatch, i: int, placements: list[tuple[pin.SE3, pin.SE3]],
                wrenches: list[np.ndarray | None], in_polygon: list[bool],
                soles: list[np.ndarray]) -> int:
    """The same through the kernel, its inputs laid out as the monitor lays them."""
    c = len(placements)
    homogeneous = np.zeros((2, c, 4, 4))
    values = np.zeros((c, 6))
    for k, (frame, sole) in enumerate(placements):
        for side, placement in enumerate((frame, sole)):
            homogeneous[side, k] = placement.homogeneous
        if wrenches[k] is not None:
            values[k] = wrenches[k]
    sizes = np.array([s.shape[1] for s in soles], dtype=np.int64)
    padded = np.zeros((c, 2, sizes.max()))
    for k, sole in enumerate(soles):
        padded[k, :, :sole.shape[1]] = sole
    return kernels.contacts_row(
        i, homogeneous, values,
        np.array([w is not None for w in wrenches]), np.array(in_polygon), padded, sizes,
        batch.force, batch.torque, batch.origin, batch.contact_total, batch.plane_point,
        batch.plane_normal, batch.sole_xy, batch.sole_count, batch.single_sole)


def _assert_round_off(expected: np.ndarray, got: np.ndarray, scale: np.ndarray | float,
                      name: str) -> None:
    """Equal to round-off: NaN where NaN, else within 1e-12 of the terms' size."""
    assert np.array_equal(np.isnan(expected), np.isnan(got)), name
    both = ~np.isnan(expected)
    tolerance = 1e-12 * np.broadcast_to(scale, expected.shape)[both]
    assert np.all(np.abs(expected[both] - got[both]) <= tolerance), name


@pytest.mark.parametrize('contacts', [1, 2, 4])
def test_contacts_row_is_the_numpy_row(contacts: int) -> None:
    rng = np.random.default_rng(contacts)
    soles = [rng.normal(size=(2, int(rng.integers(1, 6)))) * 0.1 for _ in range(contacts)]
    width = sum(s.shape[1] for s in soles)
    expected = MeasuredBatch(50, contacts, width)
    got = MeasuredBatch(50, contacts, width)
    for i in range(50):
        placements = [(pin.SE3.Random(), pin.SE3.Random()) for _ in range(contacts)]
        wrenches = [None if rng.random() < 0.2 else
                    rng.normal(size=6) * 10.0 ** rng.integers(-3, 4) for _ in range(contacts)]
        wrenches[0] = None if i % 7 == 0 else wrenches[0]
        in_polygon = [bool(rng.random() < 0.7) for _ in range(contacts)]
        if i % 5 == 0:  # a zero wrench (of negative sign)
            wrenches[-1] = np.array([-0.0, -0.0, -0.0, -0.0, 0.0, -0.0])
        a = _numpy_row(expected, i, placements, wrenches, in_polygon, soles)
        b = _kernel_row(got, i, placements, wrenches, in_polygon, soles)
        assert a == b
    # The size of the terms summed: the largest wrench component times the largest
    # lever (random placements: translations about 1).
    size = np.nanmax(np.abs(np.concatenate([expected.force, expected.torque], axis=2)),
                     axis=(1, 2), initial=1.0)[:, None, None]
    for name in ('force', 'torque', 'origin', 'plane_point', 'plane_normal', 'contact_total',
                 'sole_xy'):
        x, y = getattr(expected, name), getattr(got, name)
        scale = size.reshape((-1,) + (1,) * (x.ndim - 1)) * 10.0 if name in (
            'force', 'torque', 'contact_total') else 10.0
        _assert_round_off(x, y, scale, name)
    for name in ('sole_count', 'single_sole'):
        assert np.array_equal(getattr(expected, name), getattr(got, name)), name


def test_normal_forces_are_numpys() -> None:
    rng = np.random.default_rng(9)
    contacts = 3
    homogeneous = np.zeros((2, contacts, 4, 4))
    values = np.zeros((contacts, 6))
    for _ in range(200):
        placements = [(pin.SE3.Random(), pin.SE3.Random()) for _ in range(contacts)]
        has = rng.random(contacts) < 0.8
        expected = []
        for k, (frame, sole) in enumerate(placements):
            homogeneous[0, k] = frame.homogeneous
            homogeneous[1, k] = sole.homogeneous
            values[k] = rng.normal(size=6) * 100.0
            expected.append(float((sole.rotation.T @ frame.rotation)[2] @ values[k, :3])
                            if has[k] else np.nan)
        got = kernels.normal_forces(homogeneous, values, has, np.zeros(contacts))
        _assert_round_off(np.array(expected), got, 1e3, 'normal force')


# ----------------------------------------------------------------- per-sample kernels
_TWO_JOINTS = """<robot name="two">
  <link name="base"><inertial><mass value="1"/><inertia ixx="1" iyy="1" izz="1" ixy="0"
    ixz="0" iyz="0"/></inertial></link>
  <link name="a"><inertial><mass value="1"/><inertia ixx="1" iyy="1" izz="1" ixy="0"
    ixz="0" iyz="0"/></inertial></link>
  <link name="b"><inertial><mass value="1"/><inertia ixx="1" iyy="1" izz="1" ixy="0"
    ixz="0" iyz="0"/></inertial></link>
  <joint name="wheel" type="continuous"><parent link="base"/><child link="a"/>
    <axis xyz="0 0 1"/></joint>
  <joint name="knee" type="revolute"><parent link="a"/><child link="b"/>
    <axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="1" velocity="1"/></joint>
</robot>
"""


def test_joint_vectors_are_pinocchios_configuration(tmp_path) -> None:
    """A continuous joint's angle goes in as (cos, sin): q is Pinocchio's ``integrate`` of
    the angles from the neutral configuration; rates land at the joints' ``idx_v``."""
    from stability_monitor.core import RobotModel

    urdf = tmp_path / 'two.urdf'
    urdf.write_text(_TWO_JOINTS)
    robot = RobotModel(urdf)
    model = robot.model
    names = ('knee', 'other', 'wheel')  # message order differs from the model's
    mapping = robot.joint_map(names)
    rng = np.random.default_rng(3)
    for _ in range(50):
        angles = rng.uniform(-7.0, 7.0, size=3)
        rates = rng.normal(size=3)
        q, v = robot.neutral(), np.zeros(model.nv)
        largest_q, largest_v = robot.joint_vectors(mapping, angles, rates, q, v)
        step = np.zeros(model.nv)
        for name, angle, rate in zip(names, angles, rates, strict=True):
            if name != 'other':
                joint = model.joints[model.getJointId(name)]
                step[joint.idx_v] = angle
                assert v[joint.idx_v] == rate
        expected = pin.integrate(model, pin.neutral(model), step)
        np.testing.assert_allclose(q, expected, atol=1e-12)
        # Back to angles (kernels.joint_angles): the knee's as given, the wheel's wrapped,
        # bit for bit the C library's atan2 (numpy's arctan2, the expression it replaced,
        # may differ from it by an ulp: its AVX-512 version does).
        back = robot.joint_positions_of(q)
        knee, wheel = robot.joint_names.index('knee'), robot.joint_names.index('wheel')
        assert back[knee] == angles[0]
        k = robot.idx_q[wheel]
        assert back[wheel] == math.atan2(q[k + 1], q[k])
        np.testing.assert_array_max_ulp(back[wheel], np.arctan2(q[k + 1], q[k]), maxulp=1)
        assert abs(np.angle(np.exp(1j * (back[wheel] - angles[2])))) < 1e-12
        assert largest_q == np.abs(q[7:]).max()
        assert largest_v == max(abs(rates[0]), abs(rates[2]))
    q, v = robot.neutral(), np.zeros(model.nv)
    assert robot.joint_vectors(mapping, np.zeros(3), None, q, v) == (1.0, 0.0)
    assert not v.any()  # no velocities: v untouched
    for position, velocity in ((np.array([np.nan, 0.0, 0.0]), np.zeros(3)),
                               (np.zeros(3), np.array([0.0, 0.0, np.nan]))):
        q, v = robot.neutral(), np.zeros(model.nv)
        largest = robot.joint_vectors(mapping, position, velocity, q, v)
        assert np.isnan(largest[0]) == bool(np.isnan(position).any())
        assert np.isnan(largest[1]) == bool(np.isnan(velocity).any())
    # the unused message entry ('other') is never read, NaN or not
    q, v = robot.neutral(), np.zeros(model.nv)
    assert robot.joint_vectors(mapping, np.array([0.5, np.nan, 0.0]),
                               np.array([0.0, np.nan, 0.0]), q, v) == (1.0, 0.0)


def test_wrench_states() -> None:
    from stability_monitor.core.flags import WRENCH_INVALID, WRENCH_MISSING, WRENCH_OK

    values = np.array([[1.0, -2.0, 300.0, 0.1, 0.2, -0.3],  # fine
                       [0.0, 0.0, 100.0, 0.0, 0.0, 0.0],  # not there
                       [0.0, np.nan, 100.0, 0.0, 0.0, 0.0],
                       [0.0, 0.0, np.inf, 0.0, 0.0, 0.0],
                       [0.0, 0.0, -1001.0, 0.0, 0.0, 0.0],  # force beyond 1000
                       [0.0, 0.0, 100.0, 0.0, 51.0, 0.0],  # moment beyond 50
                       [1000.0, 0.0, 0.0, 0.0, 0.0, -50.0]])  # at the limits: fine
    has = np.array([True, False, True, True, True, True, True])
    states = np.zeros(len(has), dtype=np.int8)
    kernels.wrench_states(values, has, 1000.0, 50.0, states)
    assert states.tolist() == [WRENCH_OK, WRENCH_MISSING, WRENCH_INVALID, WRENCH_INVALID,
                               WRENCH_INVALID, WRENCH_INVALID, WRENCH_OK]
    assert has.tolist() == [True, False, False, False, False, False, True]


def test_odometry_values() -> None:
    out = np.empty(13)
    turn = np.array([0.0, 0.0, np.sin(0.2), np.cos(0.2)])
    status, norm = kernels.odometry_values(np.array([1.0, 2.0, 3.0]), 1.0005 * turn,
                                           np.array([0.1, 0.2, 0.3]),
                                           np.array([-0.1, -0.2, -0.3]), 1e3, out)
    assert status == 0
    assert norm == pytest.approx(1.0005)
    np.testing.assert_allclose(out, [1, 2, 3, *turn, 0.1, 0.2, 0.3, -0.1, -0.2, -0.3],
                               rtol=0, atol=1e-15)
    position, quaternion, zero = np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]), np.zeros(3)
    assert kernels.odometry_values(np.array([0.0, np.nan, 0.0]), quaternion, zero, zero,
                                   1e3, out)[0] == 1
    assert kernels.odometry_values(position, quaternion, np.array([0.0, 0.0, np.inf]),
                                   zero, 1e3, out)[0] == 1
    assert kernels.odometry_values(position, quaternion, zero, np.array([0.0, 0.0, 1001.0]),
                                   1e3, out)[0] == 2
    status, norm = kernels.odometry_values(position, 1.01 * quaternion, zero, zero, 1e3, out)
    assert status == 3
    assert norm == pytest.approx(1.01)


@pytest.mark.parametrize('differentiate', [True, False])
def test_first_order_step_is_the_numpy_expression_bit_for_bit(differentiate: bool) -> None:
    rng = np.random.default_rng(5)
    tau = 1.0 / (2.0 * np.pi * 50.0)
    for _ in range(100):
        x, last, estimate = rng.normal(size=(3, 7)) * 10.0
        dt = float(rng.uniform(1e-4, 1e-2))
        u = (x - last) / dt if differentiate else 0.5 * (x + last)
        expected = estimate + dt / (tau + dt) * (u - estimate)
        kernels.first_order_step(x, dt, tau, last, estimate, differentiate)
        assert estimate.tobytes() == expected.tobytes()
        assert last.tobytes() == x.tobytes()


def test_advance_pose_is_pinocchios_exp6() -> None:
    """``oMr · exp6(twist dt)`` as Pinocchio computes it, quaternion sign included, for
    rotations from 1e-6 rad (the Taylor series) to beyond 120 degrees (Eigen's branch
    with a negative trace)."""
    rng = np.random.default_rng(11)
    out = np.empty(7)
    worst = 0.0
    for k in range(2000):
        quaternion = rng.normal(size=4)
        quaternion /= np.linalg.norm(quaternion)
        pose = np.concatenate([rng.normal(size=3), quaternion])
        twist = rng.normal(size=6) * [1e-6, 1e-3, 0.1, 1.0, 10.0][k % 5]
        dt = [1e-3, 4e-3, -3e-3, 0.3][k % 4]
        kernels.advance_pose(pose, twist, dt, out)
        expected = pin.SE3ToXYZQUAT(pin.XYZQUATToSE3(pose) * pin.exp6(pin.Motion(twist * dt)))
        worst = max(worst, float(np.abs(out - expected).max()))
    assert worst < 1e-13


def test_the_kernels_load_without_scipys_blas_and_numba_keeps_it() -> None:
    """numba's BLAS probe (importing ``scipy.linalg``, a fifth of a start-up) is skipped:
    no kernel of ours needs BLAS. A function compiled later with ``np.dot`` still gets it
    (numba imports scipy's BLAS for it), and computes the product."""
    program = (
        'import sys\n'
        'import numpy as np\n'
        'from stability_monitor.core.monitor import StabilityMonitor\n'
        'from stability_monitor.core import RobotModel, load_params\n'
        'from stability_monitor.resources import share_path\n'
        'StabilityMonitor(RobotModel(share_path("urdf", "sm_humanoid.urdf")),\n'
        '                 load_params(share_path("config", "sm_humanoid.yaml")))\n'
        'print("scipy.linalg" in sys.modules)\n'
        'import numba\n'
        'product = numba.njit(lambda a, b: np.dot(a, b))\n'
        'print(product(np.arange(4.0).reshape(2, 2), np.array([1.0, 2.0])).tolist())\n')
    done = subprocess.run([sys.executable, '-c', program], capture_output=True, text=True,
                          timeout=300, check=False)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split('\n')[:2] == ['False', '[2.0, 8.0]']
