"""Input timing and degraded inputs through the path the node and ``analyze`` share:
:class:`InputAligner` pairs the messages, :class:`StabilityMonitor` turns them into rows."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from helpers import configuration, place_frame, standing_joints, wrench_in_frame
from stability_monitor.core import (
    InputAligner,
    JointStateSample,
    OdometrySample,
    RobotModel,
    StabilityMonitor,
    StabilityResult,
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

    def odometry(self, stamp: int) -> OdometrySample:
        return OdometrySample(stamp, self.q[:3].copy(), self.q[3:7].copy(), np.zeros(3),
                              np.zeros(3))

    def wrench(self, side: str, stamp: int, scale: float = 1.0,
               torque: np.ndarray | None = None) -> WrenchSample:
        force, moment = self.wrench_of[side]
        return WrenchSample(stamp, f'{side}_ft_sensor_link', scale * force,
                            scale * moment if torque is None else torque)


@pytest.fixture
def stream(robot: RobotModel) -> Stream:
    return Stream(robot)


def test_aligner_uses_stamps_within_the_timeout_on_either_side(stream: Stream,
                                                               params: Params) -> None:
    """A wrench (20 ms timeout) or odometry (50 ms) stamped a little before or after the
    joint state is used; one further away on either side is not."""
    assert params.wrench_timeout == pytest.approx(0.020)
    assert params.odometry_timeout == pytest.approx(0.050)
    t = 1_000 * MS
    for offset_ms, used in ((0, True), (-19, True), (19, True), (-21, False), (21, False),
                            (-60_000, False), (60_000, False)):
        aligner = InputAligner(params)
        aligner.add_wrench('left_foot', stream.wrench('left', t + offset_ms * MS))
        aligner.add_odometry(stream.odometry(t + offset_ms * 5 // 2 * MS))
        sample = aligner.sample(stream.joints(t))
        assert (sample.wrenches['left_foot'] is not None) is used, offset_ms
        assert (sample.odometry is not None) is used, offset_ms
        assert sample.wrenches['right_foot'] is None  # never received


def _run(monitor: StabilityMonitor, aligner: InputAligner,
         events: list[tuple[str, object]]) -> list[StabilityResult]:
    results = []
    for kind, message in events:
        if kind == 'joints':
            assert isinstance(message, JointStateSample)
            results.append(monitor.update(aligner.sample(message)))
        elif kind == 'odometry':
            assert isinstance(message, OdometrySample)
            aligner.add_odometry(message)
        else:
            assert isinstance(message, WrenchSample)
            monitor.check_wrench(kind, message)
            aligner.add_wrench(kind, message)
    return results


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
    results = _run(monitor, InputAligner(params), events)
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
    """A bag replayed in a loop: stamps jump back from 50 ms to 0 and, this time, the joint
    state comes before the wrenches. The wrenches stamped 50 ms are not used for the
    joint state stamped 0 (they are 50 ms in its future); until a wrench arrives the
    contact state is unknown, so no support polygon and no margin are claimed."""
    events = []
    for k in range(50):
        events += _tick(stream, k * MS)
    first_pass = _run(monitor, InputAligner(params), events)
    aligner = InputAligner(params)
    looped = _run(monitor, aligner, events + _tick(stream, 0, joints_first=True)
                  + _tick(stream, MS, joints_first=True) + _tick(stream, 2 * MS))
    restart = looped[50]
    assert 'time jumped backwards: filters reset' in _messages(restart)
    assert np.isnan(restart.cop).all()
    assert np.isnan(list(restart.margins.values())).all()
    assert len(restart.support_polygon) == 0
    assert any(m.startswith('support contact state unknown') for m in _messages(restart))
    # One joint state later the wrenches of the new pass are there: all is known again.
    assert np.allclose(looped[51].cop, first_pass[1].cop, atol=1e-12)
    assert looped[51].contacts == ('left_foot', 'right_foot')
    assert np.isfinite(looped[52].margins['zmp'])


def test_a_foot_in_the_air_has_no_cop(stream: Stream, monitor: StabilityMonitor,
                                      params: Params) -> None:
    """The left foot lifted: its sensor reads noise (2 N, a small torque) or exactly zero.
    Its own CoP is undefined (not f/~0), the total CoP is the right foot's."""
    aligner = InputAligner(params)
    for k, (scale, torque) in enumerate([(1.0, None), (0.02, np.array([0.3, -0.2, 0.01])),
                                         (0.0, np.zeros(3)), (0.0, np.zeros(3))]):
        events = [('left_foot', stream.wrench('left', k * MS, scale, torque)),
                  ('right_foot', stream.wrench('right', k * MS, 1.0 if scale == 1.0 else 2.0)),
                  ('odometry', stream.odometry(k * MS)), ('joints', stream.joints(k * MS))]
        result = _run(monitor, aligner, events)[0]
    assert result.contacts == ('right_foot',)
    assert np.isnan(result.cop_per_contact['left_foot']).all()
    assert np.allclose(result.cop_per_contact['right_foot'], stream.cop['right'], atol=1e-9)
    assert np.allclose(result.cop, stream.cop['right'], atol=1e-9)
    for name, value in result.margins.items():
        assert not np.isinf(value), name
