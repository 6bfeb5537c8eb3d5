"""Robot stacks publish one control cycle in no fixed order and at rates of their own: the
same simulated motion recorded the way different stacks publish it must give the same
numbers (SPEC "Timing: inputs are paired by stamp")."""

from __future__ import annotations

import csv
import dataclasses
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import Writer

pytest.importorskip('mujoco')

from helpers import PARAMS
from sim_runs import Run, simulate
from stability_monitor.analyze import analyze
from stability_monitor.core import load_params
from stability_monitor.io.bag import TYPESTORE
from stability_monitor.sim.record import Timing

pytestmark = pytest.mark.sim
LEGS_AND_TORSO = ('hip', 'knee', 'ankle', 'torso')


@pytest.fixture(scope='module')
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp('timing')


def _run(folder: Path, name: str, scenario: str, **kwargs: object) -> Run:
    (folder / name).mkdir()
    return simulate(folder / name, scenario, **kwargs)  # type: ignore[arg-type]


@pytest.fixture(scope='module')
def push(folder: Path) -> dict[str, Run]:
    """A 400 N push, recorded with the joint state last and first in each cycle."""
    return {order: _run(folder, f'push_{order}', 'push', push_force=400.0,
                        timing=Timing(joints_first=order == 'joints_first'))
            for order in ('joints_last', 'joints_first')}


@pytest.fixture(scope='module')
def tip(folder: Path) -> dict[str, Run]:
    """The full tip-over (single support, the stance foot rotates, the robot falls), with
    the joint state last and first, and with odometry at 200 and 100 Hz."""
    timings = {'joints_last': Timing(), 'joints_first': Timing(joints_first=True),
               'odometry_200': Timing(odometry_rate=200.0),
               'odometry_100': Timing(odometry_rate=100.0, joints_first=True)}
    return {name: _run(folder, f'tip_{name}', 'tip', timing=timing)
            for name, timing in timings.items()}


def _max_error(estimate: np.ndarray, truth: np.ndarray, keep: np.ndarray) -> float:
    error = np.linalg.norm(estimate - truth, axis=1)[keep]
    assert np.isfinite(error).sum() > 0.5 * keep.sum()
    return float(np.nanmax(error))


@pytest.mark.parametrize('scenario', ['push', 'tip'])
def test_both_publishing_orders_give_the_same_csv_and_the_true_values(
        scenario: str, request: pytest.FixtureRequest) -> None:
    """Joint state first or last in each cycle: byte-identical CSVs, and in the
    joint-state-first order (where pairing by arrival took the previous cycle's wrenches:
    15 mm of CoP error during a push) the CoP, ZRAM point and measured Hdot_G match
    MuJoCo's contact forces to the tolerances of the physics tests, push and tip
    included."""
    runs: dict[str, Run] = request.getfixturevalue(scenario)
    assert runs['joints_first'].csv_text == runs['joints_last'].csv_text
    run = runs['joints_first']
    truth = run.recording.truth
    keep = run.feet_only
    cop = _max_error(run.xy('cop'), truth['cop'], keep)
    zram = _max_error(run.xy('zram'), truth['zram'], keep)
    unpushed = keep & (run.phases != 'pushed')
    measured, expected = run.vec('hgdot_meas')[unpushed], truth['hgdot'][unpushed]
    finite = np.isfinite(measured).all(axis=1)
    error = np.linalg.norm(measured[finite] - expected[finite], axis=1)
    relative = float(np.sqrt(np.mean(error**2) / np.mean(np.sum(expected[finite]**2, axis=1))))
    print(f'{scenario}, joint state first: CoP max {cop * 1e3:.3f} mm, ZRAM max '
          f'{zram * 1e3:.3f} mm, measured Hdot_G relative RMS {relative * 100:.3f} %')
    assert cop <= 1e-3
    assert zram <= 2e-3
    assert relative <= 0.03


@pytest.mark.parametrize('rate', [200, 100])
def test_slow_odometry_is_brought_to_the_joint_stamps(rate: int, tip: dict[str, Run]) -> None:
    """Odometry at 200 or 100 Hz, joints at 1 kHz, against the 1 kHz-odometry run of the
    same motion: the CoM within 1 mm all the way through the fall (until a body other than
    the feet hits the ground), the model ZMP within 1 cm RMS and the capture point within
    3 mm while the feet are flat, and no ripple at the odometry rate (the held twist,
    differentiated at the joint rate, used to put 0.2 m on the ZMP)."""
    reference, run = tip['joints_last'], tip[f'odometry_{rate}']
    truth = reference.recording.truth
    feet = reference.feet_only
    flat = feet & (truth['tilt_left_foot'][:, 0] < 0.01) & (truth['tilt_right_foot'][:, 0] < 0.01)
    com = _max_error(run.vec('com'), reference.vec('com'), feet)
    zmp = np.linalg.norm(run.xy('zmp') - reference.xy('zmp'), axis=1)[flat]
    zmp_rms = float(np.sqrt(np.nanmean(zmp**2)))
    cp = _max_error(run.xy('cp'), reference.xy('cp'), flat)
    # Ripple: the spectrum of the ZMP error at the odometry rate against its neighbours,
    # over the sway and weight shift (1 to 4.5 s).
    error = np.nan_to_num(run.xy('zmp')[1000:4500, 0] - reference.xy('zmp')[1000:4500, 0])
    spectrum = np.abs(np.fft.rfft(error - error.mean())) * 2 / len(error)
    freqs = np.fft.rfftfreq(len(error), 1e-3)
    at_rate = float(spectrum[np.argmin(np.abs(freqs - rate))])
    floor = float(np.median(spectrum[(freqs > 20) & (freqs < 480)]))
    jumps = np.abs(np.diff(run.xy('zmp')[1000:4500, 0]))
    jumps_reference = np.abs(np.diff(reference.xy('zmp')[1000:4500, 0]))
    p99, p99_reference = np.nanpercentile(jumps, 99), np.nanpercentile(jumps_reference, 99)
    print(f'odometry {rate} Hz: CoM max {com * 1e3:.3f} mm, ZMP RMS {zmp_rms * 1e3:.2f} mm, '
          f'capture point max {cp * 1e3:.2f} mm; ZMP error at {rate} Hz '
          f'{at_rate * 1e3:.4f} mm (median {floor * 1e3:.4f} mm); sample-to-sample ZMP jumps '
          f'p99 {p99 * 1e3:.2f} mm (1 kHz odometry: {p99_reference * 1e3:.2f} mm)')
    assert com <= 1e-3
    assert zmp_rms <= 0.01
    assert cp <= 3e-3
    assert at_rate <= 0.1e-3
    assert p99 <= 2 * p99_reference


def test_wrenches_offset_in_time_or_slower(folder: Path) -> None:
    """The F/T sensors sample 0.3 ms after the joints, or publish at 500 Hz. Each joint
    state uses the wrench nearest its stamp (never one of a later cycle): the CoP is
    MuJoCo's CoP at that wrench's instant (1 mm, as in the physics tests) and within
    1 mm RMS of the synchronous result while the feet are flat (MuJoCo's CoP itself moves
    up to 7 mm from one millisecond to the next when a sole edge rocks)."""
    runs = {name: _run(folder, f'wrench_{name}', 'single_support', timestep=0.0001,
                       duration=4.5, timing=timing)
            for name, timing in (('synchronous', Timing()),
                                 ('offset', Timing(wrench_offset=0.0003)),
                                 ('500_hz', Timing(wrench_rate=500.0, joints_first=True)))}
    reference = runs['synchronous']
    truth = reference.recording.truth
    flat = reference.feet_only & (truth['tilt_left_foot'][:, 0] < 0.01)
    for name in ('offset', '500_hz'):
        run = runs[name]
        recording = run.recording
        # The rule, stated independently: the nearest wrench stamped at most half a joint
        # period (0.5 ms) after the joint state.
        used = np.empty((len(recording.stamps_ns), 2))
        for i, t in enumerate(recording.stamps_ns):
            candidates = np.flatnonzero(recording.wrench_stamps_ns <= t + 500_000)
            gaps = np.abs(recording.wrench_stamps_ns[candidates] - t)
            used[i] = recording.wrench_cop[candidates[np.argmin(gaps)]] if len(gaps) \
                else np.nan
        pairing = _max_error(run.xy('cop'), used, run.feet_only)
        error = np.linalg.norm(run.xy('cop') - reference.xy('cop'), axis=1)[flat]
        rms = float(np.sqrt(np.nanmean(error**2)))
        print(f'wrenches {name}: CoP within {pairing * 1e3:.3f} mm of MuJoCo at the wrench '
              f'used; {rms * 1e3:.3f} mm RMS (max {np.nanmax(error) * 1e3:.2f} mm) from the '
              'synchronous run')
        assert pairing <= 1e-3
        assert rms <= 1e-3


def test_twist_in_world_axes(folder: Path) -> None:
    """A bridge publishing the odometry twist in world axes, with ``base.twist_frame:
    world``, gives the capture point (and everything else) of the child-frame twist."""
    params = load_params(PARAMS)
    world = dataclasses.replace(params, base=dataclasses.replace(params.base,
                                                                 twist_frame='world'))
    child = _run(folder, 'twist_child', 'sway', duration=2.0)
    in_world = _run(folder, 'twist_world', 'sway', duration=2.0, params=world,
                    timing=Timing(twist_in_world=True))
    assert np.allclose(in_world.xy('cp'), child.xy('cp'), atol=1e-9, equal_nan=True)
    assert np.allclose(in_world.xy('zmp'), child.xy('zmp'), atol=1e-7, equal_nan=True)
    misread = _run(folder, 'twist_misread', 'sway', duration=2.0,
                   timing=Timing(twist_in_world=True))  # the world twist taken as child
    assert not np.allclose(misread.xy('cp'), child.xy('cp'), atol=1e-6, equal_nan=True)


@pytest.mark.parametrize('order', ['legs_first', 'arms_first'])
def test_joint_states_from_two_publishers(order: str, folder: Path,
                                          push: dict[str, Run]) -> None:
    """Legs and torso in one message, arms and head in another, in either order: the same
    CSV as one message carrying every joint."""
    groups = (LEGS_AND_TORSO, ()) if order == 'legs_first' else (
        ('shoulder', 'elbow', 'neck'), ())
    run = _run(folder, f'split_{order}', 'push', push_force=400.0,
               timing=Timing(joint_groups=groups))
    assert run.summary.samples == len(run.recording.stamps_ns)
    assert run.csv_text == push['joints_last'].csv_text


def _rewrite(source: Path, target: Path, passes: list[tuple[int, int]]) -> None:
    """Write the messages of ``source`` logged in each ``[start, end)`` window, in turn."""
    with AnyReader([source], default_typestore=TYPESTORE) as reader, \
            Writer(target, version=9) as writer:
        conns = {c.topic: writer.add_connection(c.topic, c.msgtype, typestore=TYPESTORE)
                 for c in reader.connections}
        offset = 0
        for start, end in passes:
            last = 0
            for connection, log_time, raw in reader.messages(start=start, stop=end):
                writer.write(conns[connection.topic], log_time + offset, raw)
                last = log_time + offset
            offset = last + 1_000_000 - start  # log time goes on; stamps jump back


@pytest.mark.parametrize('velocity_source', ['message', 'differentiate'])
def test_clean_start_and_restart(velocity_source: str, folder: Path) -> None:
    """A recording that starts in the middle of a motion, and one that jumps back in time
    (a bag loop): nothing that needs an unknown velocity or acceleration is published
    (model ZMP, FRI, model Hdot_G; with differentiated velocities also H_G and the capture
    point), the first published ZMP is within 1 cm of what a monitor running all along
    gives, and after the jump the rows are those of a fresh start."""
    params = load_params(PARAMS)
    params = dataclasses.replace(params, velocity_source=velocity_source)
    whole = _run(folder, f'start_{velocity_source}', 'single_support', duration=5.0,
                 params=params, timing=Timing(joints_first=True))
    stamps = whole.recording.stamps_ns
    cut = int(stamps[1500])  # 1.5 s: swaying
    late = folder / f'start_{velocity_source}' / 'late'
    looped = folder / f'start_{velocity_source}' / 'looped'
    _rewrite(whole.bag, late, [(cut, int(stamps[-1]) + 1)])
    _rewrite(whole.bag, looped, [(0, int(stamps[-1]) + 1), (cut, int(stamps[-1]) + 1)])
    started = analyze(late, params, out_dir=late.parent / 'late_out', write_bag=False,
                      write_plot=False)
    restarted = analyze(looped, params, out_dir=late.parent / 'looped_out', write_bag=False,
                        write_plot=False)
    rows = started.csv.read_text().splitlines()
    assert restarted.csv.read_text().splitlines()[len(stamps) + 1:] == rows[1:]
    with started.csv.open() as stream:
        table = list(csv.DictReader(stream))
    unknown = 2 if velocity_source == 'differentiate' else 1  # samples without acceleration
    for row in table[:unknown]:
        for column in ('zmp_x', 'fri_x', 'hgdot_x', 'zmp_margin', 'zram_model_x'):
            assert row[column] == '', column
        assert (row['cp_x'] == '') is (velocity_source == 'differentiate' and row is table[0])
        assert (row['hg_x'] == '') is (velocity_source == 'differentiate' and row is table[0])
    first = table[unknown]
    assert first['zmp_x'] != ''
    steady = whole.xy('zmp')[1500 + unknown]
    gap = float(np.hypot(float(first['zmp_x']) - steady[0], float(first['zmp_y']) - steady[1]))
    print(f'{velocity_source}: first ZMP after {unknown} samples, {gap * 1e3:.2f} mm from the '
          'steady value')
    assert gap <= 0.01
