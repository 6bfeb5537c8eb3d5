"""Stability events: the span rules on constructed rows, then each kind against MuJoCo's
truth (the foot's rotation, the push, the base reaching the ground, the sliding sole)."""

from __future__ import annotations

import csv
import dataclasses
import itertools
import re
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from helpers import PARAMS
from stability_monitor.cli import main
from stability_monitor.core import RobotModel, load_params
from stability_monitor.core.criteria import GROUND_POINTS, Criteria
from stability_monitor.core.errors import ConfigError
from stability_monitor.core.events import Event, EventBuffer, EventDetector, EventRows
from stability_monitor.core.flags import CONTACT_UNKNOWN, FAILED, FLIGHT
from stability_monitor.core.params import EventParams, as_flat, params_from_flat
from stability_monitor.io.table import EVENT_COLUMNS

MS = 1_000_000
CONTACTS = ('left_foot', 'right_foot')
WEIGHT = 500.0


def rows(n: int, *, period_ns: int = MS) -> Criteria:
    """``n`` rows of a robot standing well inside its polygon, nothing happening."""
    shapes = {'stamp_ns': (), 'flags': (), 'active': (2,), 'wrench_state': (2,),
              'margins': (len(GROUND_POINTS),), 'friction': (2, 3),
              'ground_reaction_measured': (3,), 'com_velocity': (3,), 'external_wrench': (6,),
              'zmp': (2,), 'cop': (2,)}
    values = {f.name: np.full((n, *shapes.get(f.name, (1,))), np.nan)
              for f in dataclasses.fields(Criteria)}
    values['stamp_ns'] = 1_700_000_000 * 10**9 + period_ns * np.arange(n, dtype=np.int64)
    values['flags'] = np.zeros(n, dtype=np.int64)
    values['active'] = np.ones((n, 2), dtype=bool)
    values['wrench_state'] = np.zeros((n, 2), dtype=np.int8)
    values['margins'][:] = 0.05
    values['friction'][:] = 0.5
    values['ground_reaction_measured'][:] = (0.0, 0.0, WEIGHT)
    values['com_velocity'][:] = 0.0
    values['external_wrench'][:] = 0.0
    values['zmp'][:] = 0.0
    values['cop'][:] = 0.0
    return Criteria(**values)


def subset(criteria: Criteria, start: int, stop: int) -> Criteria:
    return Criteria(**{f.name: getattr(criteria, f.name)[start:stop]
                       for f in dataclasses.fields(Criteria)})


def detect(criteria: Criteria, cuts: list[int] | None = None,
           params: EventParams | None = None) -> list[Event]:
    detector = EventDetector(params or EventParams(), CONTACTS, (True, True), WEIGHT)
    bounds = [0, *sorted(set(cuts or [])), len(criteria)]
    found = []
    for start, stop in itertools.pairwise(bounds):
        if stop > start:
            found += detector.add(subset(criteria, start, stop))
    return sorted(found + detector.finish(), key=Event.order)


FRI = GROUND_POINTS.index('fri')


def test_a_span_starts_and_ends_at_its_rows_and_keeps_its_worst() -> None:
    data = rows(100)
    data.margins[20:40, FRI] = -np.linspace(0.01, 0.03, 20)
    (event,) = detect(data)
    assert (event.kind, event.point) == ('fri_outside', 'fri')
    assert event.start_ns == data.stamp_ns[20]
    assert event.end_ns == data.stamp_ns[40]
    assert event.duration == pytest.approx(0.020)
    assert event.worst == pytest.approx(-0.03)


def test_close_spans_merge_short_ones_drop() -> None:
    data = rows(200)
    data.margins[10:20, FRI] = -0.01  # 10 ms
    data.margins[24:30, FRI] = -0.02  # 4 ms later: merged with the first
    data.margins[60:63, FRI] = -0.05  # 3 ms alone: dropped
    data.margins[100:110, FRI] = -0.01  # 5 ms after the dropped one, but alone: kept
    events = detect(data)
    assert [(e.start_ns - data.stamp_ns[0]) // MS for e in events] == [10, 100]
    assert [(e.end_ns - data.stamp_ns[0]) // MS for e in events] == [30, 110]
    assert events[0].worst == pytest.approx(-0.02)


def test_unknown_rows_keep_the_state() -> None:
    """A failed sample or a missing wrench inside a span neither ends nor splits it; the
    same rows before a span do not start one."""
    data = rows(100)
    data.margins[10:50, FRI] = -0.01
    data.flags[25:35] = FAILED
    data.margins[25:35] = np.nan
    data.flags[60:70] = CONTACT_UNKNOWN
    data.margins[60:70, FRI] = -1.0
    (event,) = detect(data)
    assert (event.start_ns - data.stamp_ns[0]) // MS == 10
    assert (event.end_ns - data.stamp_ns[0]) // MS == 50
    assert event.worst == pytest.approx(-0.01)


def test_each_kind_from_its_column() -> None:
    data = rows(400)
    data.zmp[10:30] = (0.05, 0.0)  # 5 cm from the CoP
    data.external_wrench[50:70, 1] = 0.06 * WEIGHT  # above 5 % of the weight
    data.friction[100:120, 1, 2] = -0.1  # the right foot slips
    data.friction[130:150, 0, 2] = -0.1
    data.active[130:150, 0] = False  # ... but the left foot is not in contact then
    data.flags[200:220] = FLIGHT
    data.margins[200:220] = np.nan
    data.ground_reaction_measured[200:220, 2] = 3.0
    cp = GROUND_POINTS.index('capture_point')
    data.margins[250:270, cp] = -0.02
    zram = GROUND_POINTS.index('zram')
    data.margins[280:290, zram] = -0.02
    found = {(e.kind, e.contact): e for e in detect(data)}
    assert set(found) == {('zmp_cop_disagree', ''), ('push', ''), ('slip', 'right_foot'),
                          ('flight', ''), ('capture_point_outside', ''),
                          ('zram_outside', '')}
    assert found['zmp_cop_disagree', ''].worst == pytest.approx(0.05)
    assert found['push', ''].worst == pytest.approx(30.0)
    assert found['flight', ''].worst == pytest.approx(3.0)
    # The thresholds are parameters.
    strict = EventParams(push_force=40.0, zmp_cop_distance=0.06)
    kinds = {e.kind for e in detect(data, params=strict)}
    assert not {'push', 'zmp_cop_disagree'} & kinds


def test_a_fall_ends_the_other_spans_and_starts_none() -> None:
    """The ground CoM leaves the polygon while the CoM drops: a fall, which goes on while
    the CoM is outside (and through the flight that follows) even as the descent pauses;
    the push open when it started ends there, and the impacts start nothing."""
    data = rows(300)
    gcom = GROUND_POINTS.index('gcom')
    data.external_wrench[40:300, 0] = 100.0
    data.margins[50:200, gcom] = -0.1
    data.com_velocity[60:90, 2] = -0.5
    data.margins[200:250] = np.nan
    data.flags[200:250] = FLIGHT
    data.margins[120:200, FRI] = -0.2
    events = detect(data)
    assert [(e.kind, (e.start_ns - data.stamp_ns[0]) // MS,
             (e.end_ns - data.stamp_ns[0]) // MS) for e in events] == [
        ('push', 40, 60), ('fall', 60, 250), ('push', 250, 299)]
    assert events[1].worst == pytest.approx(-0.1)
    # Falling without descending (a robot leaning on a wall) is no fall.
    data.com_velocity[:, 2] = -0.1
    assert 'fall' not in {e.kind for e in detect(data)}


@settings(max_examples=60, deadline=None)
# Two kinds starting on one row, ending in different calls (the order was the calls').
@example([(33, 5, -0.25), (38, 1, -0.015625)], [44], 0, 0)
@example([(33, 5, -0.25), (42, 1, -0.015625)], [], 0, 0)
@given(st.lists(st.tuples(st.integers(0, 399), st.integers(1, 40),
                          st.floats(-0.3, -0.001)), max_size=12),
       st.lists(st.integers(1, 399), max_size=8), st.integers(0, 399), st.integers(0, 60))
def test_the_events_do_not_depend_on_the_batches(spans: list[tuple[int, int, float]],
                                                 cuts: list[int], unknown_at: int,
                                                 unknown_for: int) -> None:
    """Rows one at a time (the node), in any batches, or all at once (analyze): the same
    events (in their one order), whatever the spans, gaps and unknown rows."""
    data = rows(400)
    for start, length, margin in spans:
        data.margins[start:start + length, FRI] = margin
        data.external_wrench[start:start + length, 0] = -1000.0 * margin
    data.flags[unknown_at:unknown_at + unknown_for] = CONTACT_UNKNOWN
    whole = detect(data)
    assert detect(data, cuts) == whole
    if not cuts:
        assert detect(data, list(range(1, 400))) == whole


def test_the_node_buffer_gives_the_rows_of_its_batches() -> None:
    """The node's buffer of batches gives the event columns the rows would give at once;
    it says when it is full and refuses a batch that does not fit."""
    rng = np.random.default_rng(3)
    data = rows(50)
    for name in ('margins', 'zmp', 'cop', 'external_wrench', 'friction',
                 'ground_reaction_measured', 'com_velocity'):
        column = getattr(data, name)
        column[:] = rng.normal(size=column.shape)
    data.flags[:] = rng.integers(0, 64, size=50)
    data.active[:] = rng.random((50, 2)) < 0.5
    buffer = EventBuffer(40)
    full = [buffer.add(subset(data, a, b)) for a, b in ((0, 1), (1, 17), (17, 40))]
    assert full == [False, False, True]
    with pytest.raises(ValueError, match='do not fit'):
        buffer.add(subset(data, 40, 41))
    gathered, expected = buffer.take(), EventRows.of(subset(data, 0, 40))
    for field in dataclasses.fields(EventRows):
        np.testing.assert_array_equal(getattr(gathered, field.name),
                                      getattr(expected, field.name), err_msg=field.name)
        assert getattr(gathered, field.name).dtype == getattr(expected, field.name).dtype
    assert buffer.size == 0
    assert not buffer.add(subset(data, 40, 50))
    assert len(buffer.take()) == 10


def test_described_rows_alike_or_with_their_own_margin() -> None:
    """/diagnostics' text of a row: the same for rows of the same flags and wrench states
    (remembered), each row's own margin where the text gives one (never remembered)."""
    from stability_monitor.core.diagnostics import describe
    from stability_monitor.core.flags import WRENCH_MISSING, ZMP_OUTSIDE

    data = rows(4)
    data.wrench_state[1:4, 0] = WRENCH_MISSING
    data.flags[2:4] = ZMP_OUTSIDE
    data.margins[2, GROUND_POINTS.index('zmp')] = -0.012
    data.margins[3, GROUND_POINTS.index('zmp')] = -0.034
    said = [describe(data, i, CONTACTS, balance_too=False) for i in (0, 1, 2, 3, 1, 0)]
    assert said[0] == said[5] == []
    assert said[1] == said[4] == [(1, 'left_foot: wrench missing or stale')]
    assert said[2] == [(1, 'left_foot: wrench missing or stale'),
                       (1, 'zmp outside the support polygon by 12 mm')]
    assert said[3] == [(1, 'left_foot: wrench missing or stale'),
                       (1, 'zmp outside the support polygon by 34 mm')]
    assert describe(data, 1, ('l', 'r'), balance_too=False) == [
        (1, 'l: wrench missing or stale')]


def test_event_parameters_are_validated() -> None:
    flat = {'contacts': ['foot'], 'foot.frame': 'sole', 'foot.wrench_topic': 'w',
            'foot.sole_vertices': [0.1, 0.05, -0.1, 0.05, -0.1, -0.05, 0.1, -0.05]}
    params = params_from_flat({**flat, 'events.min_duration': 0.01, 'events.push_force': 50.0})
    assert params.events == EventParams(min_duration=0.01, push_force=50.0)
    with pytest.raises(ConfigError, match=r"'events\.fall_speed'"):
        params_from_flat({**flat, 'events.fall_speed': 0.0})
    with pytest.raises(ConfigError, match=r"unknown parameter 'events\.min_durations'"):
        params_from_flat({**flat, 'events.min_durations': 0.01})


# --------------------------------------------------------------------------- the sim
mujoco = pytest.importorskip('mujoco')
from sim_runs import Run, simulate  # noqa: E402


def _events(run: Run) -> list[dict[str, str]]:
    with (run.summary.csv.parent / 'events.csv').open() as stream:
        reader = csv.DictReader(stream)
        assert tuple(reader.fieldnames or ()) == EVENT_COLUMNS
        return list(reader)


def _seconds(run: Run, stamp: str) -> float:
    t0 = run.recording.stamps_ns[0]
    sec, nsec = stamp.split('.')
    return (int(sec) * 10**9 + int(nsec) - t0) * 1e-9


def _time(run: Run, index: int) -> float:
    return float(run.recording.stamps_ns[index] - run.recording.stamps_ns[0]) * 1e-9


def _ground_hit(run: Run) -> float:
    """When a body other than the feet first touches the floor (MuJoCo's contacts)."""
    return _time(run, int(np.flatnonzero(run.recording.truth['other_contact_force'][:, 0]
                                         > 1e-9)[0]))


@pytest.mark.sim
def test_foot_tip_and_fall(tmp_path: Path) -> None:
    """Leaning over the stance toe: an ``fri_outside`` event starts within 30 ms of the
    stance sole starting to rotate (MuJoCo's sole angular speed above 0.05 rad/s, through
    Pinocchio at MuJoCo's q and v), and a ``fall`` event before the robot reaches the floor."""
    run = simulate(tmp_path, 'tip')
    events = _events(run)
    truth = run.recording.truth
    params = load_params(PARAMS)
    robot = RobotModel(Path(params.robot_description_file))
    data = robot.model.createData()
    sole = robot.model.getFrameId(params.contact('left_foot').frame)
    speed = []
    for q, v in zip(truth['q'], truth['v'], strict=True):
        pin.forwardKinematics(robot.model, data, q, v)
        speed.append(np.linalg.norm(pin.getFrameVelocity(
            robot.model, data, sole, pin.LOCAL_WORLD_ALIGNED).angular))
    t = np.array([_time(run, i) for i in range(len(speed))])
    tipping = np.array(run.recording.phases) == 'tipping'
    onset = t[np.flatnonzero(tipping & (np.array(speed) > 0.05))[0]]
    fri = [_seconds(run, e['start']) for e in events if e['kind'] == 'fri_outside']
    nearest = min(fri, key=lambda s: abs(s - onset))
    falls = [e for e in events if e['kind'] == 'fall']
    hit = _ground_hit(run)
    print(f'sole rotates from {onset:.3f} s, fri_outside from {nearest:.3f} s; fall from '
          f'{_seconds(run, falls[0]["start"]):.3f} s, floor reached at {hit:.3f} s')
    assert abs(nearest - onset) <= 0.030
    assert len(falls) == 1
    assert _seconds(run, falls[0]['start']) < hit
    assert float(falls[0]['worst']) < 0.0
    assert falls[0]['point'] == 'gcom'
    # Nothing while it stands and sways.
    assert not [e for e in events if _seconds(run, e['start']) < 4.0]


@pytest.mark.sim
@pytest.mark.parametrize('force', [80.0, 180.0])
def test_push(tmp_path: Path, force: float, capsys: pytest.CaptureFixture[str]) -> None:
    """A lateral push on the torso: a ``push`` event within 30 ms of its start, as large
    as the push; at 80 N the robot recovers (no fall), at 180 N it falls and the ``fall``
    event comes before it reaches the floor. ``analyze`` prints the events' table."""
    run = simulate(tmp_path, 'push', push_force=force)
    assert main(['analyze', str(run.bag), '--params', str(PARAMS), '--out',
                 str(tmp_path / 'cli'), '--no-bag']) == 0
    printed = capsys.readouterr().out
    assert f'{len(run.summary.events)} stability events:' in printed
    assert re.search(r'^ +1\.00\d +1\d\d ms  push +\d+(\.\d)? N$', printed, re.MULTILINE)
    assert (tmp_path / 'cli' / 'events.csv').read_text() == (
        run.summary.csv.parent / 'events.csv').read_text()
    assert (tmp_path / 'cli' / 'stability.png').stat().st_size > 20_000
    events = _events(run)
    truth = np.linalg.norm(run.recording.truth['external_force'], axis=1)
    start = _time(run, int(np.flatnonzero(truth > 0)[0]))
    pushes = [e for e in events if e['kind'] == 'push']
    assert len(pushes) == 1
    assert abs(_seconds(run, pushes[0]['start']) - start) <= 0.030
    assert float(pushes[0]['worst']) == pytest.approx(force, rel=0.15)
    falls = [e for e in events if e['kind'] == 'fall']
    if force < 100.0:
        assert not falls
        assert not run.recording.truth['other_contact_force'][:, 0].any()
    else:
        assert len(falls) == 1
        assert _seconds(run, falls[0]['start']) < _ground_hit(run)


@pytest.mark.sim
def test_quiet_stand_has_no_event(tmp_path: Path) -> None:
    run = simulate(tmp_path, 'stand')
    assert _events(run) == []
    assert run.summary.events == []


@pytest.mark.sim
def test_slip(tmp_path: Path) -> None:
    """On a floor with friction 0.1 and a growing forward push: each foot's ``slip`` event
    starts before its sole slides in MuJoCo (faster than 5 mm/s)."""
    flat = as_flat(load_params(PARAMS))
    flat.update({'left_foot.friction_coefficient': 0.1, 'right_foot.friction_coefficient': 0.1})
    params = params_from_flat(flat)
    run = simulate(tmp_path, 'slide', push_force=40.0, params=params,
                   sim_options={'friction': 0.1})
    events = _events(run)
    for foot in CONTACTS:
        slides = _time(run, int(np.flatnonzero(
            run.recording.truth[f'sole_speed_{foot}'][:, 0] > 0.005)[0]))
        slips = [_seconds(run, e['start']) for e in events
                 if e['kind'] == 'slip' and e['contact'] == foot]
        print(f'{foot}: slip event from {slips[0]:.3f} s, slides from {slides:.3f} s')
        assert slips[0] < slides
