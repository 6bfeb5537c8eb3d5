"""Staged rows: the same rows whatever the batches, through every restart and fault.

With odometry, ``StabilityMonitor.measure`` only checks and gathers a sample; the
filters, the base, Pinocchio and the rows run later, for a whole batch (``complete``).
The rows must not depend on where the batches end: a capacity of 1 (the node, a row at a
time) and of thousands (``analyze``) give the same bits. The example bag is made messy
the way real stacks are (slow odometry, a wrench missing, one holding NaN, a corrupt
joint state, a gap in the joint states, a bag loop that jumps back in time, a parameter
changed mid-stream), and each of these is checked to happen, so the test cannot pass on
a clean stream by accident. The rows must not depend on the monitor that computes them
either: ``analyze`` measures in one process and finishes in another (``detach``).
"""

from __future__ import annotations

import dataclasses
import os
import pickle
import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest

from helpers import PARAMS, ROOT, URDF
from stability_monitor.core import InputSession, RobotModel, StabilityMonitor, load_params
from stability_monitor.core.criteria import Criteria, MeasuredBatch
from stability_monitor.core.flags import (
    ACCELERATION_UNKNOWN,
    CONTACT_UNKNOWN,
    FAILED,
    TIME_JUMP,
    WRENCH_INVALID,
)
from stability_monitor.core.monitor import DetachedRows
from stability_monitor.core.samples import JointStateSample, WrenchSample
from stability_monitor.io.bag import InputBag, InputEvent

MS = 1_000_000


def _messy_events() -> list[InputEvent]:
    params = load_params(PARAMS)
    with InputBag(ROOT / 'examples' / 'demo_full', params) as bag:
        events = list(bag.events())
    start = events[0].log_time_ns
    kept: list[InputEvent] = []
    for event in events:
        t = event.log_time_ns - start
        sample = event.sample
        if event.kind == 'odometry' and 1000 * MS <= t < 3000 * MS and (t // MS) % 10:
            continue  # 100 Hz odometry for two seconds
        if event.contact == 'left_foot' and 3200 * MS <= t < 3300 * MS:
            continue  # the left wrench missing for 100 ms
        if isinstance(sample, WrenchSample) and 3500 * MS <= t < 3520 * MS:
            sample = WrenchSample(sample.stamp_ns, sample.frame,
                                  np.array([0.0, np.nan, 300.0]), sample.torque_in_frame)
        if isinstance(sample, JointStateSample) and 4000 * MS <= t < 4003 * MS:
            position = sample.position.copy()
            position[2] = np.nan
            sample = JointStateSample(sample.stamp_ns, sample.names, position,
                                      sample.velocity)
        if event.kind == 'joints' and 5000 * MS <= t < 5150 * MS:
            continue  # the joint states stop for 150 ms (joint_state_timeout 100 ms)
        kept.append(InputEvent(event.kind, event.log_time_ns, sample, event.contact))
    # A bag loop: the first 600 ms again, logged after the end (stamps jump back).
    end = events[-1].log_time_ns + MS
    kept += [InputEvent(e.kind, end + e.log_time_ns - start, e.sample, e.contact)
             for e in events if e.log_time_ns - start < 600 * MS]
    return kept


@pytest.fixture(scope='module')
def messy() -> list[InputEvent]:
    return _messy_events()


def _run(events: list[InputEvent], capacity: int, change_at: int | None,
         source: str = 'odometry', detached: bool = False,
         forms: list[tuple[bool, int]] | None = None) -> dict[str, np.ndarray]:
    """Every field of every row, in order, with a runtime parameter changed mid-stream.

    ``detached``: each batch detached, pickled (as to the files' process) and finished by
    a second monitor; into ``forms``, per batch, whether its rows were left out (every
    row staged or failed) and how many failed.
    """
    params = load_params(PARAMS)
    params = dataclasses.replace(params, base=dataclasses.replace(params.base, source=source))
    monitor = StabilityMonitor(RobotModel(URDF), params,
                               preload='staging' if detached else 'all')
    parts: list[Criteria] = []
    if detached:
        finishing = StabilityMonitor(RobotModel(URDF), params, preload='finishing')

        def finish(rows: DetachedRows, arrivals: list[int]) -> None:
            if forms is not None:
                forms.append((rows.batch is None, _failed(rows)))
            parts.append(finishing.finish_detached(pickle.loads(pickle.dumps(rows))))
        session = InputSession(monitor, finish, capacity=capacity, keep_failed_rows=True,
                               finish=monitor.detach)
    else:
        session = InputSession(monitor, lambda criteria, arrivals: parts.append(criteria),
                               capacity=capacity, keep_failed_rows=True)
    for k, event in enumerate(events):
        if k == change_at:
            session.set_params(dataclasses.replace(params, contact_release_ratio=0.3))
        event.feed(session)
    session.finish()
    rows = {f.name: _rows([getattr(c, f.name) for c in parts])
            for f in dataclasses.fields(Criteria)
            if isinstance(getattr(parts[0], f.name), np.ndarray)}
    # The polygon's padding (its first vertex repeated) is as wide as a batch's widest.
    polygon = rows['polygon']
    polygon[np.arange(polygon.shape[1]) >= rows['polygon_count'][:, None]] = np.nan
    return rows


def _failed(rows: DetachedRows) -> int:
    """How many of the detached rows failed (as the detaching monitor knows)."""
    if rows.batch is not None:
        return int(((rows.batch.flags[:rows.size] & FAILED) != 0).sum())
    assert rows.failed is not None
    return rows.failed.shape[1]


def _rows(parts: list[np.ndarray]) -> np.ndarray:
    """The batches' rows together; padded ones (the polygon) padded further with NaN."""
    width = max(p.shape[1] for p in parts) if parts[0].ndim > 1 else 0
    padded = []
    for part in parts:
        if part.ndim > 1 and part.shape[1] < width:
            fill = np.full((part.shape[0], width - part.shape[1], *part.shape[2:]), np.nan)
            padded.append(np.concatenate([part, fill], axis=1))
        else:
            padded.append(part)
    return np.concatenate(padded)


@pytest.mark.parametrize('source', ['odometry', 'stance_foot'])
def test_rows_do_not_depend_on_the_batches(messy: list[InputEvent], source: str) -> None:
    """Staged rows (odometry) and rows measured at once (the stance foot) alike."""
    change_at = len(messy) // 2
    one = _run(messy, 1, change_at, source)
    flags = one['flags']
    # Every situation happened: the test is not on a clean stream.
    assert ((flags & TIME_JUMP) != 0).sum() == 1
    assert ((flags & FAILED) != 0).sum() == 3  # the corrupt joint states, rows of their own
    assert (flags & CONTACT_UNKNOWN).any()
    assert (one['wrench_state'] == WRENCH_INVALID).any()
    gap = np.flatnonzero(np.diff(one['stamp_ns']) > 100 * MS)
    assert len(gap) == 1
    assert flags[gap[0] + 1] & ACCELERATION_UNKNOWN  # the filters restarted after it
    assert not flags[gap[0]] & ACCELERATION_UNKNOWN
    assert np.isfinite(one['fri']).any()
    assert np.isfinite(one['zmp']).any()
    for capacity in (7, 64, 100_000):
        many = _run(messy, capacity, change_at, source)
        assert many.keys() == one.keys()
        for name, values in one.items():
            assert values.tobytes() == many[name].tobytes(), (capacity, name)


@pytest.mark.parametrize('source', ['odometry', 'stance_foot'])
def test_rows_do_not_depend_on_the_monitor_that_finishes_them(messy: list[InputEvent],
                                                              source: str) -> None:
    """Detached batches finished by another monitor: the rows of one monitor, bit for bit
    (its filters, base and contact states carried on by the finishing one)."""
    here = _run(messy, 64, None, source)
    assert ((here['flags'] & TIME_JUMP) != 0).sum() == 1
    for capacity in (7, 64):
        forms: list[tuple[bool, int]] = []
        there = _run(messy, capacity, None, source, detached=True, forms=forms)
        assert there.keys() == here.keys()
        for name, values in here.items():
            assert values.tobytes() == there[name].tobytes(), (capacity, name)
        # With odometry the rows travel as their stamps and failures only (failures
        # among them); the stance-foot base measures them here: they travel whole.
        left_out = {slim for slim, _ in forms}
        assert left_out == ({True} if source == 'odometry' else {False}), capacity
        assert sum(failed for _, failed in forms) == ((here['flags'] & FAILED) != 0).sum() > 0


#: In a fresh interpreter (this one has loaded every kernel), for a base source: the
#: kernels that the monitor staging and detaching the example bag's rows loads when it is
#: made, then while it stages; then those the monitor finishing the rows loads when it is
#: made, then while it finishes them (the stance-foot base: the first measures them).
_LOADS = """
import pickle, sys
from dataclasses import replace
from stability_monitor.core import InputSession, RobotModel, StabilityMonitor, load_params
from stability_monitor.core import kernels
from stability_monitor.io.bag import InputBag
from helpers import PARAMS, ROOT, URDF

def loaded():
    return {name for name, kernel in vars(kernels).items()
            if hasattr(kernel, 'overloads') and kernel.overloads}

params = load_params(PARAMS)
params = replace(params, base=replace(params.base, source=sys.argv[1]))
sets = [loaded()]
monitor = StabilityMonitor(RobotModel(URDF), params, preload='staging')
sets.append(loaded())
batches = []
session = InputSession(monitor, lambda rows, arrivals: batches.append(pickle.dumps(rows)),
                       capacity=256, keep_failed_rows=True, finish=monitor.detach)
with InputBag(ROOT / 'examples' / 'demo_full', params) as bag:
    for event in bag.events():
        event.feed(session)
session.finish()
sets.append(loaded())
finishing = StabilityMonitor(RobotModel(URDF), params, preload='finishing')
sets.append(loaded())
rows = sum(len(finishing.finish_detached(pickle.loads(b))) for b in batches)
sets.append(loaded())
print(rows, *(' '.join(sorted(b - a)) for a, b in zip(sets, sets[1:])), sep='|')
"""


@pytest.mark.parametrize('source', ['odometry', 'stance_foot'])
def test_monitors_load_the_kernels_they_call_when_made(source: str) -> None:
    """``analyze``'s reading process stages and detaches its rows, its files process
    finishes them: each monitor loads, when it is made, the kernels it calls, and no other
    while it goes through a bag (with odometry, the first only the two that staging
    calls, the second neither of those)."""
    done = subprocess.run([sys.executable, '-c', _LOADS, source], capture_output=True,
                          text=True, timeout=300, check=True,
                          env={**os.environ, 'PYTHONPATH': os.pathsep.join(
                              [str(ROOT / 'test'), str(ROOT)])})
    rows, staging, staged, finishing, finished = done.stdout.strip().splitlines()[-1].split('|')
    assert int(rows) > 1000
    assert staged == finished == ''  # nothing loaded while going through the bag
    if source == 'odometry':
        assert staging.split() == ['joint_vectors', 'odometry_values']
        assert {'base_rows', 'contact_rows', 'criteria_rows'} <= set(finishing.split())
        per_sample = {'measured_row', 'contact_states', 'wrench_states', 'differentiate_step',
                      'low_pass_step', 'joint_angles'}  # loaded by neither monitor
        assert not per_sample & (set(staging.split()) | set(finishing.split()))
    else:  # every sample measured by the first: the second computes the criteria
        assert {'measured_row', 'joint_vectors'} <= set(staging.split())
        assert 'criteria_rows' not in staging.split()
        assert 'criteria_rows' in finishing.split()


def test_a_monitor_that_detaches_cannot_reset(messy: list[InputEvent]) -> None:
    """The monitor finishing the batches would not know: refused, not silently wrong."""
    params = load_params(PARAMS)
    monitor = StabilityMonitor(RobotModel(URDF), params, preload='staging')
    session = InputSession(monitor, lambda rows, arrivals: None, capacity=16,
                           finish=monitor.detach)
    for event in messy[:400]:
        event.feed(session)
    session.flush()
    with pytest.raises(RuntimeError, match='detaches its batches'):
        session.reset()
    with pytest.raises(RuntimeError, match='detaches its batches'):
        session.set_params(dataclasses.replace(params, acceleration_cutoff=10.0))


def test_a_reset_or_new_parameters_apply_from_the_next_sample(messy: list[InputEvent]) -> None:
    """Rows staged before ``reset`` or ``set_params`` are measured with the state they were
    staged with: a batch of 100,000 gives what rows measured one at a time give."""
    events = messy[:8000]
    one, many = (_zmp(events, capacity) for capacity in (1, 100_000))
    assert one.tobytes() == many.tobytes()
    assert np.isfinite(one).sum() > 1500


def _zmp(events: list[InputEvent], capacity: int) -> np.ndarray:
    params = load_params(PARAMS)
    monitor = StabilityMonitor(RobotModel(URDF), params)
    parts: list[Criteria] = []
    session = InputSession(monitor, lambda criteria, arrivals: parts.append(criteria),
                           capacity=capacity)
    for k, event in enumerate(events):
        if k == 3000:
            session.reset()
        if k == 5000:
            session.set_params(dataclasses.replace(params, acceleration_cutoff=10.0))
        event.feed(session)
    session.finish()
    return np.concatenate([c.zmp for c in parts])


def test_staged_contact_frames_are_pinocchios(messy: list[InputEvent]) -> None:
    """The staged rows read each sole's placement from Pinocchio and compose a wrench frame
    on the sole's body from it (``oMW = oMS SMW``), a read less a row; a wrench frame on
    another body is read. Both against Pinocchio's placements of the row's configuration:
    the left wrench in its F/T sensor's frame (4.5 cm above the sole, on the foot), the
    right one in the shin's, every wrench the same values in its frame."""
    force, torque = np.array([3.0, -2.0, 300.0]), np.array([0.4, -0.7, 0.2])
    frames = {'left_foot': 'left_ft_sensor_link', 'right_foot': 'right_shin_link'}
    events = [InputEvent(e.kind, e.log_time_ns,
                         WrenchSample(e.sample.stamp_ns, frames[e.contact], force, torque)
                         if isinstance(e.sample, WrenchSample) else e.sample, e.contact)
              for e in messy[:6000]]
    params = load_params(PARAMS)
    robot = RobotModel(URDF)
    monitor = StabilityMonitor(robot, params)
    batches = []

    def measured(batch: MeasuredBatch) -> None:
        monitor.complete(batch)
        batches.append(batch.head())

    session = InputSession(monitor, lambda rows, arrivals: None, capacity=256,
                           finish=measured)
    for event in events:
        event.feed(session)
    session.finish()
    model, data = robot.model, robot.model.createData()
    rows = 0
    for batch in batches:
        for i in np.flatnonzero(~(batch.flags & FAILED).astype(bool)):
            pin.forwardKinematics(model, data, batch.q[i])
            for k, contact in enumerate(monitor.contact_names):
                wrench = pin.updateFramePlacement(model, data,
                                                  model.getFrameId(frames[contact]))
                sole = pin.updateFramePlacement(model, data, monitor.contacts[k].frame_id)
                np.testing.assert_allclose(batch.force[i, k], wrench.rotation @ force,
                                           rtol=0, atol=1e-12)
                np.testing.assert_allclose(batch.torque[i, k], wrench.rotation @ torque,
                                           rtol=0, atol=1e-12)
                np.testing.assert_allclose(batch.origin[i, k], wrench.translation,
                                           rtol=0, atol=1e-14)
                np.testing.assert_allclose(batch.plane_point[i, k], sole.translation,
                                           rtol=0, atol=1e-14)
                np.testing.assert_allclose(batch.plane_normal[i, k], sole.rotation[:, 2],
                                           rtol=0, atol=1e-14)
            rows += 1
    assert rows > 1000
