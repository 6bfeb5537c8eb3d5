"""Input timing and degraded inputs through the path the node and ``analyze`` share:
:class:`InputSession` pairs the messages, :class:`StabilityMonitor` turns them into rows."""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from helpers import configuration, place_frame, standing_joints, wrench_in_frame
from results import StabilityResult
from results import result as result_of
from stability_monitor.core import (
    InputSession,
    JointStateSample,
    OdometrySample,
    RobotModel,
    StabilityMonitor,
    WrenchSample,
)
from stability_monitor.core.params import Params

MS = 1_000_000
FEET = ('left', 'right')


class Stream:
    """The humanoid standing still, weight split on both feet, as timed messages."""

    def __init__(self, robot: RobotModel) -> None:
        self.robot = robot
        q = configuration(robot, standing_joints(robot))
        place_frame(robot, q, 'left_sole_link', pin.SE3.Identity())
        self.q = q
        data = robot.model.createData()
        com = pin.centerOfMass(robot.model, data, q)
        pin.framesForwardKinematics(robot.model, data, q)
        self.cop = {}
        self.wrench_of = {}
        for side in FEET:
            sole = data.oMf[robot.model.getFrameId(f'{side}_sole_link')].translation
            self.cop[side] = np.array([com[0], sole[1]])
            force = np.array([0.0, 0.0, robot.mass * 9.81 / 2])
            self.wrench_of[side] = wrench_in_frame(
                robot, q, f'{side}_ft_sensor_link', force, np.zeros(3),
                np.array([com[0], sole[1], 0.0]))
        self.com = com

    def joints(self, stamp: int) -> JointStateSample:
        names = self.robot.joint_names
        return JointStateSample(stamp, names, self.robot.joint_positions_of(self.q),
                                np.zeros(len(names)))

    def odometry(self, stamp: int, shift: float = 0.0) -> OdometrySample:
        return OdometrySample(stamp, self.q[:3] + np.array([shift, 0.0, 0.0]), self.q[3:7].copy(),
                              np.zeros(3), np.zeros(3))

    @staticmethod
    def robot_rotation_free_shift(force_in_sensor: np.ndarray) -> np.ndarray:
        """Moment that moves a CoP 1 cm along the sensor's x (sensor axes level)."""
        return np.cross(np.array([0.01, 0.0, 0.0]), force_in_sensor)

    def wrench(self, side: str, stamp: int, scale: float = 1.0,
               torque: np.ndarray | None = None) -> WrenchSample:
        force, moment = self.wrench_of[side]
        return WrenchSample(stamp, f'{side}_ft_sensor_link', scale * force,
                            scale * moment if torque is None else torque)


@pytest.fixture
def stream(robot: RobotModel) -> Stream:
    return Stream(robot)


def _session(monitor: StabilityMonitor) -> tuple[InputSession, list[StabilityResult]]:
    """A session whose rows are collected as results."""
    results: list[StabilityResult] = []

    def sink(criteria: object, arrivals: list[int]) -> None:
        results.extend(result_of(monitor, criteria, i)  # type: ignore[arg-type]
                       for i in range(len(arrivals)))
    return InputSession(monitor, sink, keep_failed_rows=True), results


def _feed(session: InputSession, kind: str, message: object, now: int) -> None:
    if kind == 'joints':
        assert isinstance(message, JointStateSample)
        session.add_joint_state(message, now)
    elif kind == 'odometry':
        assert isinstance(message, OdometrySample)
        session.add_odometry(message, now)
    else:
        assert isinstance(message, WrenchSample)
        session.add_wrench(kind, message, now)


def _run(monitor: StabilityMonitor, events: list[tuple[str, object]],
         session: tuple[InputSession, list[StabilityResult]] | None = None
         ) -> list[StabilityResult]:
    """Feed the events, each arriving at its own stamp; every sample's result."""
    inputs, results = session or _session(monitor)
    start = len(results)
    for kind, message in events:
        _feed(inputs, kind, message, message.stamp_ns)  # type: ignore[attr-defined]
    inputs.finish()
    return results[start:]


def test_inputs_are_used_within_their_timeout_and_never_from_a_later_cycle(
        stream: Stream, monitor: StabilityMonitor, params: Params) -> None:
    """After two regular 1 kHz cycles, the inputs of the third one come with an offset. A
    wrench (20 ms timeout) or odometry (50 ms) stamped up to the timeout before the joint
    state is used, or a little after it (0.3 ms: the same cycle, arriving after the joint
    state); one stamped a cycle or more later, or beyond the timeout, is not."""
    assert params.wrench_timeout == pytest.approx(0.020)
    assert params.odometry_timeout == pytest.approx(0.050)
    t = 1_000 * MS
    cases = ((0, True), (-19_000, True), (300, True), (-21_000, False), (19_000, False),
             (-60_000_000, False), (60_000_000, False))
    for wrench_us, used in cases:
        for kind in ('left_foot', 'odometry'):
            # The odometry's timeout is 2.5 times longer.
            offset_us = wrench_us if kind == 'left_foot' or abs(wrench_us) < 1000 \
                else wrench_us * 5 // 2
            monitor.reset()
            session, results = _session(monitor)
            history = _tick(stream, t - 2 * MS) + _tick(stream, t - MS)
            for name, message in history:
                _feed(session, name, message, message.stamp_ns)  # type: ignore[attr-defined]
            force, moment = stream.wrench_of['left']
            marked = moment + stream.robot_rotation_free_shift(force)  # CoP 1 cm forward
            late = (stream.wrench('left', t + offset_us * 1000, torque=marked)
                    if kind == 'left_foot'
                    else stream.odometry(t + offset_us * 1000, shift=0.01))
            on_time = [(name, m) for name, m in _tick(stream, t, joints_first=True)
                       if name != kind]
            for name, message in [*on_time, (kind, late)]:  # all within the cycle
                _feed(session, name, message, t)
            session.finish()
            result = results[-1]
            assert result.stamp_ns == t
            if kind == 'odometry':
                assert (result.level < 2 and bool(np.isclose(
                    result.com[0], stream.com[0] + 0.01, atol=1e-9))) is used, (kind, offset_us)
            else:
                assert result.level < 2, (kind, offset_us)
                marked_cop = stream.cop['left'] + [0.01, 0.0]
                assert np.allclose(result.cop_per_contact['left_foot'], marked_cop,
                                   atol=1e-6) is used, (kind, offset_us)


def _tick(stream: Stream, stamp: int, feet: tuple[str, ...] = FEET,
          joints_first: bool = False) -> list[tuple[str, object]]:
    events: list[tuple[str, object]] = [(f'{side}_foot', stream.wrench(side, stamp))
                                        for side in feet]
    events.append(('odometry', stream.odometry(stamp)))
    joints = ('joints', stream.joints(stamp))
    return [joints, *events] if joints_first else [*events, joints]


def _messages(result: StabilityResult) -> list[str]:
    return [message for _, message in result.diagnostics]


def test_wrench_dropout_is_withheld_and_flagged_within_twice_the_timeout(
        stream: Stream, monitor: StabilityMonitor, params: Params) -> None:
    """The left sensor dies at 100 ms; joint states go on at 1 kHz. Measured outputs stay
    right for as long as the last wrench is within the timeout, then are withheld and
    flagged, and so is everything that needs the left foot's contact state (polygon,
    margins); the model points go on. When the sensor comes back, all is known again."""
    stop, back = 100, 200
    events = []
    for k in range(250):
        events += _tick(stream, k * MS, ('right',) if stop <= k < back else FEET)
    results = _run(monitor, events)
    timeout_ms = round(params.wrench_timeout * 1000)
    for k, result in enumerate(results[1:], start=1):
        stale = k - (stop - 1) > timeout_ms and k < back
        assert bool(np.isnan(result.cop).all()) == stale, k
        assert bool(np.isnan(result.zram).all()) == stale, k
        assert bool(np.isnan(result.hgdot_measured).all()) == stale, k
        assert ('left_foot: wrench missing or stale' in _messages(result)) is stale, k
        if not stale:
            expected = (stream.cop['left'] + stream.cop['right']) / 2
            assert np.allclose(result.cop, expected, atol=1e-9)
        # The model points do not need the wrench; the support polygon does.
        assert np.allclose(result.zmp, stream.com[:2], atol=1e-9)
        assert result.contacts == (('right_foot',) if stale else ('left_foot', 'right_foot'))
        assert bool(np.isnan(result.margins['zmp'])) == stale, k
        assert (len(result.support_polygon) == 0) == stale, k
        assert any(m.startswith('support contact state unknown')
                   for m in _messages(result)) == stale, k
    first_flagged = next(k for k, r in enumerate(results)
                         if 'left_foot: wrench missing or stale' in _messages(r))
    assert (first_flagged - (stop - 1)) * MS <= 2 * params.wrench_timeout * 1e9


def test_bag_loop_does_not_use_wrenches_from_the_end_of_the_previous_pass(
        stream: Stream, monitor: StabilityMonitor, params: Params) -> None:
    """A bag replayed in a loop: stamps jump back from 49 ms to 0 and, this time, the joint
    state comes after the odometry but before the wrenches. The wrenches of the previous
    pass (the old time line) are never used for the joint state stamped 0: it waits for
    the new pass's wrenches (marked here: their CoP is 1 cm forward) and uses them when
    they come within sync_timeout; when they come later, the contact state is unknown, so
    no CoP, support polygon or margin is claimed."""
    events = []
    for k in range(50):
        events += _tick(stream, k * MS)
    first_pass = _run(monitor, events)
    marked = {side: stream.wrench(side, 0, torque=stream.wrench_of[side][1]
                                  + stream.robot_rotation_free_shift(stream.wrench_of[side][0]))
              for side in FEET}
    marked_cop = (stream.cop['left'] + stream.cop['right']) / 2 + [0.01, 0.0]
    for arrival, in_time in ((MS, True), (3 * MS, False)):  # sync_timeout: 2 ms
        session, results = _session(monitor)
        for kind, message in events:
            _feed(session, kind, message, message.stamp_ns)
        _feed(session, 'odometry', stream.odometry(0), 0)
        _feed(session, 'joints', stream.joints(0), 0)
        for side in FEET:
            _feed(session, f'{side}_foot', marked[side], arrival)
        for kind, message in _tick(stream, MS) + _tick(stream, 2 * MS):
            _feed(session, kind, message, arrival + message.stamp_ns)
        session.finish()
        restart = results[50]
        assert 'time jumped backwards: filters reset' in _messages(restart)
        if in_time:
            assert np.allclose(restart.cop, marked_cop, atol=1e-9)
            assert restart.contacts == ('left_foot', 'right_foot')
            continue
        assert np.isnan(restart.cop).all()
        assert np.isnan(list(restart.margins.values())).all()
        assert len(restart.support_polygon) == 0
        assert any(m.startswith('support contact state unknown') for m in _messages(restart))
        # One joint state later the wrenches of the new pass are there: all is known again.
        assert np.allclose(results[51].cop, first_pass[1].cop, atol=1e-12)
        assert results[51].contacts == ('left_foot', 'right_foot')
        assert np.isfinite(results[52].margins['zmp'])


def test_a_foot_in_the_air_has_no_cop(stream: Stream, monitor: StabilityMonitor,
                                      params: Params) -> None:
    """The left foot lifted: its sensor reads noise (2 N, a small torque) or exactly zero.
    Its own CoP is undefined (not f/~0), the total CoP is the right foot's."""
    session = _session(monitor)
    for k, (scale, torque) in enumerate([(1.0, None), (0.02, np.array([0.3, -0.2, 0.01])),
                                         (0.0, np.zeros(3)), (0.0, np.zeros(3))]):
        events = [('left_foot', stream.wrench('left', k * MS, scale, torque)),
                  ('right_foot', stream.wrench('right', k * MS, 1.0 if scale == 1.0 else 2.0)),
                  ('odometry', stream.odometry(k * MS)), ('joints', stream.joints(k * MS))]
        result = _run(monitor, events, session)[0]
    assert result.contacts == ('right_foot',)
    assert np.isnan(result.cop_per_contact['left_foot']).all()
    assert np.allclose(result.cop_per_contact['right_foot'], stream.cop['right'], atol=1e-9)
    assert np.allclose(result.cop, stream.cop['right'], atol=1e-9)
    for name, value in result.margins.items():
        assert not np.isinf(value), name


@pytest.mark.parametrize('field', ['frame_id', 'child_frame_id'])
def test_odometry_in_other_frames_is_refused_naming_both(
        field: str, stream: Stream, monitor: StabilityMonitor) -> None:
    """Odometry of another frame (``odom`` instead of the world, or of the IMU link
    instead of ``base.frame``) is never used silently: it is dropped with one diagnostic
    naming both frames; the last good odometry serves for its timeout (50 ms), then the
    samples are skipped for lack of odometry. Empty frame names are accepted."""
    reports: list[tuple[str, str, int]] = []
    results: list[StabilityResult] = []
    session = InputSession(monitor, lambda c, a: results.extend(
        result_of(monitor, c, i) for i in range(len(a))), report=lambda *r: reports.append(r),
        keep_failed_rows=True)
    wrong = {'frame_id': 'odom', 'child_frame_id': 'imu_link'}[field]
    for k in range(60):
        for kind, message in _tick(stream, k * MS):
            fed = message
            if kind == 'odometry' and k:  # moved 1 cm: it would show if it were used
                fed = dataclasses.replace(stream.odometry(k * MS, shift=0.01),
                                          **{field: wrong})
            elif kind == 'odometry':
                fed = dataclasses.replace(message, **{field: ''})
            _feed(session, kind, fed, k * MS)
    session.finish()
    assert [r.level < 2 for r in results] == [k <= 50 for k in range(60)]
    assert all(np.isclose(r.com[0], stream.com[0]) for r in results[:51])
    expected = {'frame_id': "odometry frame_id 'odom' is not world_frame 'world'",
                'child_frame_id': "odometry child_frame_id 'imu_link' is not base.frame "
                                  "'base_link'"}[field]
    dropped = [r for r in reports if r[0] == 'odometry dropped']
    assert [r[1] for r in dropped] == [expected] * 59
    assert all(r[0] != 'odometry dropped' or r[2] == 1 for r in reports)
