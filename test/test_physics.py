"""Physics of the core against independent computations: statics, RNEA, finite differences."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from helpers import (
    GRAVITY,
    URDF,
    configuration,
    external_wrench_from_rnea,
    frame_fixed_motion,
    ground_cop,
    place_frame,
    standing_joints,
    wrench_in_frame,
)
from results import evaluate, update
from stability_monitor.core import (
    InputError,
    JointStateSample,
    OdometrySample,
    RobotModel,
    Sample,
    StabilityMonitor,
    WrenchSample,
)

FEET = ('left', 'right')


def _standing(robot: RobotModel, rng: np.random.Generator | None = None,
              spread: float = 0.0, yaw: float = 0.0) -> np.ndarray:
    q = configuration(robot, standing_joints(robot, rng, spread))
    place_frame(robot, q, 'left_sole_link',
                pin.SE3(pin.utils.rpyToMatrix(0, 0, yaw), np.array([0.3, -0.2, 0.0])))
    return q


def _odometry(q: np.ndarray, v: np.ndarray, stamp: int) -> OdometrySample:
    return OdometrySample(stamp, q[:3].copy(), q[3:7].copy(), v[:3].copy(), v[3:6].copy())


def _wrench(robot: RobotModel, q: np.ndarray, side: str, force: np.ndarray,
            moment: np.ndarray, point: np.ndarray, stamp: int) -> WrenchSample:
    frame = f'{side}_ft_sensor_link'
    f, tau = wrench_in_frame(robot, q, frame, force, moment, point)
    return WrenchSample(stamp, frame, f, tau)


def _joint_sample(robot: RobotModel, q: np.ndarray, v: np.ndarray, stamp: int
                  ) -> JointStateSample:
    return JointStateSample(stamp, robot.joint_names, robot.joint_positions_of(q),
                            robot.joint_velocities_of(v))


def test_standing_still_all_points_coincide(robot: RobotModel, monitor: StabilityMonitor
                                            ) -> None:
    q = _standing(robot, yaw=0.4)
    v = np.zeros(robot.nv)
    data = robot.model.createData()
    com = pin.centerOfMass(robot.model, data, q)
    pin.framesForwardKinematics(robot.model, data, q)
    soles = {s: data.oMf[robot.model.getFrameId(f'{s}_sole_link')].translation for s in FEET}
    weight = np.array([0.0, 0.0, robot.mass * GRAVITY])
    # Split the weight 30/70 with the two CoPs placed so that the net CoP is under the CoM.
    share = {'left': 0.3, 'right': 0.7}
    offset = soles['left'] - soles['right']
    offset[2] = 0.0
    points = {'left': com - 0.7 * 0.4 * offset, 'right': com + 0.3 * 0.4 * offset}
    for side in FEET:
        points[side] = points[side].copy()
        points[side][2] = 0.0
    assert np.allclose(sum(share[s] * points[s] for s in FEET)[:2], com[:2])
    result = None
    for k in range(3):
        stamp = 1_000_000_000 + k * 1_000_000
        wrenches = {f'{s}_foot': _wrench(robot, q, s, share[s] * weight, np.zeros(3),
                                         points[s], stamp) for s in FEET}
        result = update(monitor, Sample(_joint_sample(robot, q, v, stamp),
                                       _odometry(q, v, stamp), wrenches))
    assert result is not None
    assert result.contacts == ('left_foot', 'right_foot')
    for name in ('cop', 'zmp', 'zram', 'zram_model'):
        assert np.allclose(getattr(result, name), com[:2], atol=1e-6), name
    assert np.allclose(result.gcom, com[:2], atol=1e-12)
    assert np.isnan(result.fri).all()  # double support: undefined
    for side in FEET:
        assert np.allclose(result.cop_per_contact[f'{side}_foot'], points[side][:2], atol=1e-9)
    assert np.allclose(result.hgdot, 0.0, atol=1e-9)
    assert np.allclose(result.hgdot_measured, 0.0, atol=1e-9)
    assert result.margins['gcom'] > 0.0


def test_standing_single_support_fri_equals_cop(robot: RobotModel,
                                                monitor: StabilityMonitor) -> None:
    """Standing on the left foot with the CoM above it: CoP = ZMP = GCoM = ZRAM = FRI."""
    angles = standing_joints(robot)
    angles['left_hip_roll'] = angles['left_ankle_roll'] = 0.0
    q = configuration(robot, angles)
    place_frame(robot, q, 'left_sole_link', pin.SE3.Identity())
    v = np.zeros(robot.nv)
    com = pin.centerOfMass(robot.model, robot.model.createData(), q)
    ground_point = np.array([com[0], com[1], 0.0])
    weight = np.array([0.0, 0.0, robot.mass * GRAVITY])
    stamp = 5_000_000_000
    result = None
    for k in range(3):
        wrenches = {'left_foot': _wrench(robot, q, 'left', weight, np.zeros(3), ground_point,
                                         stamp + k),
                    'right_foot': _wrench(robot, q, 'right', np.zeros(3), np.zeros(3),
                                          ground_point, stamp + k)}
        result = update(monitor, Sample(_joint_sample(robot, q, v, stamp + k),
                                       _odometry(q, v, stamp + k), wrenches))
    assert result is not None
    assert result.contacts == ('left_foot',)
    for name in ('cop', 'zmp', 'zram', 'fri', 'gcom'):
        assert np.allclose(getattr(result, name), com[:2], atol=1e-6), name


@pytest.mark.parametrize('seed', range(8))
def test_inverse_dynamics_single_support(robot: RobotModel, monitor: StabilityMonitor,
                                         seed: int) -> None:
    """Random motion with the left sole fixed: RNEA's ground wrench gives CoP = ZMP = FRI,
    and Hdot_G from the wrenches (Eq. 5) equals the model's."""
    rng = np.random.default_rng(seed)
    q = _standing(robot, rng, spread=0.3, yaw=rng.uniform(-3, 3))
    nj = robot.nv - 6
    qd = rng.normal(scale=1.0, size=nj)
    qdd = rng.normal(scale=5.0, size=nj)
    v, a = frame_fixed_motion(robot, q, qd, qdd, 'left_sole_link')
    force, moment, point = external_wrench_from_rnea(robot, q, v, a)
    wrenches = [_wrench(robot, q, 'left', force, moment, point, 0),
                WrenchSample(0, 'right_ft_sensor_link', np.zeros(3), np.zeros(3))]
    result = evaluate(monitor, 0, q, v, a, wrenches, [True, False])
    expected_cop = ground_cop(force, moment, point)
    assert np.allclose(result.cop, expected_cop, atol=1e-9)
    assert np.allclose(result.zmp, expected_cop, atol=1e-9)
    assert np.allclose(result.fri, expected_cop, atol=1e-9)
    assert np.allclose(result.hgdot_measured, result.hgdot, atol=1e-8)
    assert np.allclose(result.zram, result.zram_model, atol=1e-9)
    # The FRI differs from the GCoM in general: the test is not vacuous.
    assert np.linalg.norm(result.fri - result.gcom) > 1e-3


@pytest.mark.parametrize('seed', range(6))
def test_inverse_dynamics_double_support(robot: RobotModel, monitor: StabilityMonitor,
                                         seed: int) -> None:
    """The ground wrench split arbitrarily between both feet: CoP = ZMP, Hdot_G agree."""
    rng = np.random.default_rng(100 + seed)
    q = _standing(robot, rng, spread=0.1)
    v = rng.normal(scale=0.5, size=robot.nv)
    a = rng.normal(scale=3.0, size=robot.nv)
    force, moment, point = external_wrench_from_rnea(robot, q, v, a)
    share = rng.uniform(0.2, 0.8)
    extra = rng.normal(size=3)  # internal wrench: adds on one foot, removed on the other
    wrenches = [_wrench(robot, q, 'left', share * force + extra, share * moment, point, 0),
                _wrench(robot, q, 'right', (1 - share) * force - extra, (1 - share) * moment,
                        point, 0)]
    result = evaluate(monitor, 0, q, v, a, wrenches, [True, True])
    # The soles are not coplanar here: the points lie on the support plane the monitor
    # chose (at the height of the two feet's CoPs, weighted by their vertical forces).
    expected_cop = ground_cop(force, moment, point, result.ground_height)
    assert np.allclose(result.cop, expected_cop, atol=1e-9)
    assert np.allclose(result.zmp, expected_cop, atol=1e-9)
    assert np.allclose(result.hgdot_measured, result.hgdot, atol=1e-8)
    assert np.isnan(result.fri).all()


@pytest.mark.parametrize('seed', range(6))
def test_fri_satisfies_eq6_with_rnea_ankle_wrench(robot: RobotModel,
                                                   monitor: StabilityMonitor, seed: int) -> None:
    """With the base moving freely (foot not at rest), the FRI point is where the wrench the
    leg exerts on the foot, plus the foot's weight, has no tangential moment (Eq. 6); the
    ankle wrench comes from RNEA of the foot-fixed motion with the ground wrench applied."""
    rng = np.random.default_rng(200 + seed)
    model = robot.model
    q = _standing(robot, rng, spread=0.3)
    nj = robot.nv - 6
    v = rng.normal(scale=0.5, size=robot.nv)
    a = rng.normal(scale=3.0, size=robot.nv)
    fri = evaluate(monitor, 0, q, v, a, [None, None], [True, False]).fri
    assert np.isfinite(fri).all()

    # Independent: the foot-fixed motion, the ground wrench it needs, the ankle wrench.
    v_r, a_r = frame_fixed_motion(robot, q, v[6:], a[6:], 'left_sole_link')
    force, moment, point = external_wrench_from_rnea(robot, q, v_r, a_r)
    data = model.createData()
    ankle = model.getJointId('left_ankle_roll')
    pin.forwardKinematics(model, data, q)
    ground = pin.Force(force, moment + np.cross(point, force))  # world frame, about origin
    fext = [pin.Force.Zero() for _ in range(model.njoints)]
    fext[ankle] = data.oMi[ankle].actInv(ground)
    tau = pin.rnea(model, data, q, v_r, a_r, fext)
    assert np.allclose(tau[:6], 0.0, atol=1e-8)  # the ground wrench carries everything
    parent_on_foot = data.oMi[ankle].act(data.f[ankle])  # world frame, about origin
    o1 = data.oMi[ankle].translation
    r1 = -parent_on_foot.linear
    tau1 = -(parent_on_foot.angular - np.cross(o1, parent_on_foot.linear))  # about O1
    foot = model.inertias[ankle]
    g1 = data.oMi[ankle].act(foot.lever)
    f3 = np.array([fri[0], fri[1], 0.0])
    weight = np.array([0.0, 0.0, -foot.mass * GRAVITY])
    residual = tau1 + np.cross(o1 - f3, r1) - np.cross(g1 - f3, weight)
    assert np.allclose(residual[:2], 0.0, atol=1e-8)
    assert nj == 23


def test_hgdot_matches_finite_differences(robot: RobotModel) -> None:
    """Pinocchio's dhg (as the monitor reads it) against central differences of H_G."""
    model = robot.model
    data = model.createData()
    rng = np.random.default_rng(7)
    q0 = _standing(robot, rng, spread=0.3)
    v0 = rng.normal(size=model.nv)
    a = rng.normal(size=model.nv)
    h = 1e-5

    def state(t: float) -> tuple[np.ndarray, np.ndarray]:
        return pin.integrate(model, q0, v0 * t + 0.5 * a * t * t), v0 + a * t

    # Along q(t) = q0 (+) (v0 t + a t²/2) the velocity is v0 + a t only to first order in the
    # Lie group; use the exact derivative of the chosen curve instead.
    def momentum(t: float) -> np.ndarray:
        qt, _ = state(t)
        dq = pin.dIntegrate(model, q0, v0 * t + 0.5 * a * t * t, pin.ArgumentPosition.ARG1)
        vt = dq @ (v0 + a * t)
        pin.computeCentroidalMomentum(model, data, qt, vt)
        return data.hg.angular.copy(), qt, vt

    hp, _, _ = momentum(h)
    hm, _, _ = momentum(-h)
    _, qc, vc = momentum(0.0)
    dq_p = momentum(h)[2]
    dq_m = momentum(-h)[2]
    ac = (dq_p - dq_m) / (2 * h)
    pin.computeCentroidalMomentumTimeVariation(model, data, qc, vc, ac)
    assert np.allclose((hp - hm) / (2 * h), data.dhg.angular, rtol=1e-5, atol=1e-5)
    # And the linear part is m * a_com (no gravity in dhg).
    com_p = pin.centerOfMass(model, model.createData(), state(h)[0])
    com_m = pin.centerOfMass(model, model.createData(), state(-h)[0])
    com_c = pin.centerOfMass(model, model.createData(), qc)
    a_com = (com_p - 2 * com_c + com_m) / h**2
    assert np.allclose(data.dhg.linear, robot.mass * a_com, rtol=1e-3, atol=1e-3)


@pytest.mark.parametrize('seed', range(5))
def test_zram_relation_ap_cross_r(robot: RobotModel, monitor: StabilityMonitor,
                                  seed: int) -> None:
    """AP × R = Hdot_G (tangentially; the normal part is the free ground moment)."""
    rng = np.random.default_rng(300 + seed)
    q = _standing(robot, rng, spread=0.2)
    v = rng.normal(scale=0.5, size=robot.nv)
    a = rng.normal(scale=3.0, size=robot.nv)
    force, moment, point = external_wrench_from_rnea(robot, q, v, a)
    wrenches = [_wrench(robot, q, 'left', 0.5 * force, 0.5 * moment, point, 0),
                _wrench(robot, q, 'right', 0.5 * force, 0.5 * moment, point, 0)]
    result = evaluate(monitor, 0, q, v, a, wrenches, [True, True])
    ap = np.array([*(result.cop - result.zram), 0.0])
    lhs = np.cross(ap, result.ground_reaction_measured)
    assert np.allclose(lhs[:2], result.hgdot_measured[:2], atol=1e-8)
    assert np.linalg.norm(result.hgdot_measured[:2]) > 1e-2


def test_odometry_of_a_frame_other_than_the_root(robot: RobotModel, params) -> None:
    """Odometry of imu_link (rigid on base_link, offset 2 cm) gives the same base state as
    odometry of base_link: pose composed with the offset, twist moved by the adjoint."""
    from dataclasses import replace

    from stability_monitor.core.params import BaseParams

    rng = np.random.default_rng(11)
    q = _standing(robot, rng, spread=0.2, yaw=0.7)
    v = rng.normal(size=robot.nv)
    model, data = robot.model, robot.model.createData()
    pin.forwardKinematics(model, data, q, v)
    imu = model.getFrameId('imu_link')
    placement = pin.updateFramePlacement(model, data, imu)
    twist = pin.getFrameVelocity(model, data, imu, pin.ReferenceFrame.LOCAL)
    quat = pin.Quaternion(placement.rotation)
    imu_odometry = OdometrySample(0, placement.translation.copy(),
                                  np.array([quat.x, quat.y, quat.z, quat.w]),
                                  twist.linear.copy(), twist.angular.copy())
    results = []
    for frame, odometry in (('base_link', _odometry(q, v, 0)), ('imu_link', imu_odometry)):
        monitor = StabilityMonitor(RobotModel(URDF),
                                   replace(params, base=BaseParams(frame=frame)))
        for k in range(2):
            sample = Sample(_joint_sample(robot, q, v, k), OdometrySample(
                k, odometry.position_in_world, odometry.orientation_in_world,
                odometry.linear_velocity_in_base, odometry.angular_velocity_in_base), {})
            results.append(update(monitor, sample))
    base, imu_based = results[1], results[3]
    assert np.allclose(base.com, imu_based.com, atol=1e-12)
    assert np.allclose(base.com_velocity, imu_based.com_velocity, atol=1e-12)
    assert np.allclose(base.hg, imu_based.hg, atol=1e-12)
    # And the CoM velocity is Pinocchio's for the true v (the twist conversion is right).
    pin.centerOfMass(model, data, q, v)
    assert np.allclose(base.com_velocity, data.vcom[0], atol=1e-12)


def test_time_jump_backwards_resets_the_filters(robot: RobotModel,
                                                monitor: StabilityMonitor) -> None:
    q = _standing(robot)
    v = np.zeros(robot.nv)
    stamps = [5_000_000, 6_000_000, 7_000_000, 1_000_000 - 10**9, 2_000_000 - 10**9]
    results = [update(monitor, Sample(_joint_sample(robot, q, v, s), _odometry(q, v, s), {}))
               for s in stamps]
    assert np.isnan(results[0].zmp).all()
    assert np.isfinite(results[2].zmp).all()
    messages = [m for _, m in results[3].diagnostics]
    assert 'time jumped backwards: filters reset' in messages
    assert np.isnan(results[3].zmp).all()  # accelerations unknown again after the reset
    assert np.isfinite(results[4].zmp).all()
    assert monitor.time_jumps == 1


def test_a_late_message_is_skipped(robot: RobotModel, monitor: StabilityMonitor) -> None:
    """A joint state a little older than the previous one (reordered in transport) is
    skipped with the reason; the filters go on as if it had never come."""
    rng = np.random.default_rng(8)
    q0 = _standing(robot)
    accel = np.zeros(robot.nv)
    accel[6:] = 0.4 * rng.normal(size=robot.nv - 6)

    def sample(stamp: int) -> Sample:
        t = stamp * 1e-9
        q = pin.integrate(robot.model, q0, 0.5 * accel * t * t)
        v = accel * t
        v[:6] = 0.0
        return Sample(_joint_sample(robot, q, v, stamp), _odometry(q, v, stamp), {})

    stamps = [k * 1_000_000 for k in range(1, 8)]
    reference = StabilityMonitor(robot, monitor.params)
    expected = [update(reference, sample(s)) for s in stamps]
    results = [update(monitor, sample(s)) for s in stamps[:4]]
    with pytest.raises(InputError, match=r'stamped 1\.5 ms before the previous one: out '
                                         r'of order, skipped'):
        update(monitor, sample(stamps[3] - 1_500_000))
    results += [update(monitor, sample(s)) for s in stamps[4:]]
    for got, want in zip(results, expected, strict=True):
        assert np.array_equal(got.hgdot, want.hgdot, equal_nan=True)
        assert np.array_equal(got.zmp, want.zmp, equal_nan=True)
    assert monitor.time_jumps == 0


def test_duplicate_and_irregular_stamps(robot: RobotModel, monitor: StabilityMonitor) -> None:
    """A repeated stamp is processed without disturbing the filters; irregular intervals
    are differentiated with their own dt (a constant-acceleration swing stays exact)."""
    rng = np.random.default_rng(5)
    q0 = _standing(robot)
    accel = np.zeros(robot.nv)
    accel[6:] = 0.5 * rng.normal(size=robot.nv - 6)
    stamps = np.cumsum(rng.integers(300_000, 2_500_000, size=40))  # 0.3 to 2.5 ms apart
    stamps = np.insert(stamps, 20, stamps[19])  # one duplicate
    results = []
    for stamp in stamps:
        t = stamp * 1e-9
        q = pin.integrate(robot.model, q0, 0.5 * accel * t * t)
        v = accel * t
        v[:6] = 0.0
        results.append(update(monitor, Sample(_joint_sample(robot, q, v, int(stamp)),
                                             _odometry(q, v, int(stamp)), {})))
    assert all(np.isfinite(r.zmp).all() for r in results[1:])
    assert not any('time jumped' in m for r in results for _, m in r.diagnostics)
    # Joint accelerations are constant: the differentiated model Hdot_G matches the exact
    # one at the last sample, irregular dt and the duplicate notwithstanding.
    last = results[-1]
    t = stamps[-1] * 1e-9
    q = pin.integrate(robot.model, q0, 0.5 * accel * t * t)
    v = accel * t
    v[:6] = 0.0
    exact = evaluate(monitor, int(stamps[-1]), q, v, accel, [None, None], [True, True])
    assert np.allclose(last.hgdot, exact.hgdot, rtol=1e-6, atol=1e-6)


def _talos_urdf() -> str | None:
    import sys
    from pathlib import Path

    for entry in map(Path, sys.path):
        urdf = (entry / 'cmeel.prefix/share/example-robot-data/robots/talos_data/robots/'
                'talos_full_v2.urdf')
        if urdf.is_file():
            return str(urdf)
    return None


def _robot(robot_name: str) -> RobotModel:
    """The project humanoid, or Talos (skipped without example-robot-data)."""
    if robot_name != 'talos':
        return RobotModel(URDF)
    urdf = _talos_urdf()
    if urdf is None:
        pytest.skip('example-robot-data is not installed')
    return RobotModel(urdf)


@pytest.mark.parametrize('robot_name', ['project humanoid', 'talos'])
def test_fixed_frame_motion_keeps_the_frame_at_rest(robot_name: str) -> None:
    """The base motion that keeps a sole at rest (one kinematics pass, the base at rest):
    the sole's twist and spatial acceleration vanish in it, and it equals the solution of
    ``J v = 0``, ``J a + Jdot v = 0`` by the frame Jacobian, for random configurations,
    joint rates and accelerations."""
    from stability_monitor.core.base_state import fixed_frame_motion

    robot = _robot(robot_name)
    frames = ('left_sole_link', 'right_sole_link')
    model = robot.model
    assert all(model.existFrame(frame) for frame in frames)
    data = model.createData()
    rng = np.random.default_rng(11)
    for trial in range(20):
        q = pin.randomConfiguration(model, -np.ones(model.nq) * 3, np.ones(model.nq) * 3)
        qd = rng.normal(0.0, 2.0, model.nv - 6)
        qdd = rng.normal(0.0, 20.0, model.nv - 6)
        frame = frames[trial % 2]
        fid = model.getFrameId(frame)
        v, a = fixed_frame_motion(model, data, q, qd, qdd, fid)
        check = model.createData()
        pin.forwardKinematics(model, check, q, v, a)
        local = pin.ReferenceFrame.LOCAL
        assert np.abs(pin.getFrameVelocity(model, check, fid, local).vector).max() < 1e-9
        assert np.abs(pin.getFrameAcceleration(model, check, fid, local).vector).max() < 1e-7
        v_ref, a_ref = frame_fixed_motion(robot, q, qd, qdd, frame)
        np.testing.assert_allclose(v, v_ref, rtol=0, atol=1e-9 * (1 + np.abs(v_ref).max()))
        np.testing.assert_allclose(a, a_ref, rtol=0, atol=1e-9 * (1 + np.abs(a_ref).max()))


@pytest.mark.parametrize('robot_name', ['project humanoid', 'talos'])
def test_stance_fixed_rows_from_the_measured_sole_motion(robot_name: str) -> None:
    """The stance-fixed motion the staged rows build from the sole's motion in the
    measured motion (any base twist and acceleration) is :func:`fixed_frame_motion`'s,
    which builds it from the base-at-rest motion: the same joint motion, a base motion
    that keeps the sole at rest. Rows without a stance are left alone."""
    from stability_monitor.core import kernels
    from stability_monitor.core.base_state import fixed_frame_motion

    robot = _robot(robot_name)
    model = robot.model
    frames = [model.getFrameId(name) for name in ('left_sole_link', 'right_sole_link')]
    data, reference = model.createData(), model.createData()
    rng = np.random.default_rng(5)
    n = 24
    stance = np.array([trial % 3 - 1 for trial in range(n)], dtype=np.int64)  # -1, 0, 1
    q = np.stack([pin.randomConfiguration(model, -np.ones(model.nq) * 3,
                                          np.ones(model.nq) * 3) for _ in range(n)])
    v = rng.normal(0.0, 2.0, (n, model.nv))
    a = rng.normal(0.0, 20.0, (n, model.nv))
    placements = np.full((n, 2, 2, 4, 4), np.nan)
    sole_motion = np.full((n, 2, 6), np.nan)
    local = pin.ReferenceFrame.LOCAL
    for i in range(n):
        pin.forwardKinematics(model, data, q[i], v[i], a[i])
        for k, fid in enumerate(frames):
            placements[i, 1, k] = pin.updateFramePlacement(model, data, fid).homogeneous
        if stance[i] >= 0:
            fid = frames[stance[i]]
            sole_motion[i, 0] = pin.getFrameVelocity(model, data, fid, local).vector
            sole_motion[i, 1] = pin.getFrameAcceleration(model, data, fid, local).vector
    out_v, out_a = np.full((n, model.nv), -7.0), np.full((n, model.nv), -7.0)
    kernels.stance_fixed_rows(n, stance, q, v, a, placements, sole_motion, out_v, out_a)
    for i in range(n):
        if stance[i] < 0:
            assert (out_v[i] == -7.0).all()
            assert (out_a[i] == -7.0).all()
            continue
        v_ref, a_ref = fixed_frame_motion(model, reference, q[i], v[i, 6:], a[i, 6:],
                                          frames[stance[i]])
        np.testing.assert_allclose(out_v[i], v_ref, rtol=0,
                                   atol=1e-10 * (1 + np.abs(v_ref).max()))
        np.testing.assert_allclose(out_a[i], a_ref, rtol=0,
                                   atol=1e-10 * (1 + np.abs(a_ref).max()))
