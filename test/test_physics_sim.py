"""PHYSICS.md's corrections and SPEC.md's further outputs against the MuJoCo simulator:
hands in the ground points, each contact on its own plane, pushes, slip, and the FRI's
unbalanced moment (tolerances in each test; the numbers are printed)."""

from __future__ import annotations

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
from stability_monitor.core.params import Params, as_flat, params_from_flat
from stability_monitor.io.bag import TYPESTORE

pytestmark = pytest.mark.sim
MS = 1_000_000


def _params(**changes: object) -> Params:
    flat = as_flat(load_params(PARAMS))
    flat.update(changes)
    return params_from_flat(flat)


def _with_hand() -> Params:
    """The humanoid with a force/torque sensor at its right forearm: a hand contact."""
    return _params(**{'contacts': ['left_foot', 'right_foot', 'right_hand'],
                      'right_hand.frame': 'right_forearm_link',
                      'right_hand.wrench_topic': 'right_hand/wrench',
                      'right_hand.sole_vertices': [0.02, 0.02, -0.02, 0.02, -0.02, -0.02,
                                                   0.02, -0.02],
                      'right_hand.support': False,
                      'right_hand.contact_force_threshold': 5.0})


def _time(run: Run) -> np.ndarray:
    return (run.recording.stamps_ns - run.recording.stamps_ns[0]) * 1e-9


@pytest.fixture(scope='module')
def hand(tmp_path_factory: pytest.TempPathFactory) -> Run:
    """Single support on the left foot; 80 N upward on the right forearm during the hold."""
    return simulate(tmp_path_factory.mktemp('hand'), 'single_support', params=_with_hand(),
                    hand_force=80.0, sim_options={'hand': 'right_hand'})


def test_a_hand_push_does_not_move_the_model_zmp_or_the_fri(hand: Run,
                                                            tmp_path: Path) -> None:
    """While the hand is pushed and the stance foot is flat, the model ZMP and the FRI
    (ground part: the measured hand wrench removed) stay on the stance foot's measured
    CoP; without the hand in the parameters the ZMP is off by centimetres. The FRI is
    looser than the ZMP: MuJoCo's stance sole vibrates in its soft contact (angular
    accelerations of tens of rad/s^2 as the leg lifts), which the FRI, a foot-at-rest
    reconstruction, is sensitive to."""
    truth = hand.recording.truth
    pushed = (hand.phases == 'hand push') & (truth['tilt_left_foot'][:, 0] < 0.01)
    assert pushed.sum() > 500
    stance_cop = hand.xy('cop_left_foot')[pushed]
    zmp = np.linalg.norm(hand.xy('zmp')[pushed] - stance_cop, axis=1)
    fri = np.linalg.norm(hand.xy('fri')[pushed] - stance_cop, axis=1)
    assert np.isfinite(zmp).all()
    assert np.isfinite(fri).all()
    ignored = analyze(hand.bag, load_params(PARAMS), out_dir=tmp_path / 'no_hand',
                      write_bag=False, write_plot=False, keep_table=True).table
    assert ignored is not None
    zmp_ignoring = np.linalg.norm(np.column_stack([ignored.column('zmp_x'),
                                                   ignored.column('zmp_y')])[pushed]
                                  - stance_cop, axis=1)
    rms = lambda e: float(np.sqrt(np.mean(e**2)))  # noqa: E731
    print(f'80 N on the hand: model ZMP - stance CoP RMS {rms(zmp) * 1e3:.2f} mm (max '
          f'{zmp.max() * 1e3:.2f}), FRI RMS {rms(fri) * 1e3:.2f} mm (max '
          f'{fri.max() * 1e3:.2f}); the hand left out of the parameters: ZMP max '
          f'{zmp_ignoring.max() * 1e3:.1f} mm')
    assert rms(zmp) <= 2e-3
    assert zmp.max() <= 3e-3
    assert rms(fri) <= 5e-3
    assert fri.max() <= 15e-3
    assert zmp_ignoring.max() >= 0.03


def _without(bag: Path, target: Path, topic: str, start_ns: int, end_ns: int) -> None:
    """``bag`` without the messages of ``topic`` logged in ``[start, end)``."""
    with AnyReader([bag], default_typestore=TYPESTORE) as reader, \
            Writer(target, version=9) as writer:
        conns = {c.topic: writer.add_connection(c.topic, c.msgtype, typestore=TYPESTORE)
                 for c in reader.connections}
        for connection, log_time, raw in reader.messages():
            if connection.topic == topic and start_ns <= log_time < end_ns:
                continue
            writer.write(conns[connection.topic], log_time, raw)


def test_a_stale_hand_wrench_costs_only_what_needs_it(hand: Run, tmp_path: Path) -> None:
    """The hand's sensor is silent for 200 ms during the push: the CoP, the ZRAM point,
    the support polygon and their margins go on (they need the feet only); the model ZMP
    and the FRI (the hand must be removed from them), the measured Hdot_G and the
    external wrench (every contact) are withheld and the diagnostics say why."""
    stamps = hand.recording.stamps_ns
    start = int(stamps[np.flatnonzero(hand.phases == 'hand push')[100]])
    stale = tmp_path / 'stale'
    _without(hand.bag, stale, '/right_hand/wrench', start, start + 200 * MS)
    summary = analyze(stale, _with_hand(), out_dir=tmp_path / 'out', write_bag=False,
                      write_plot=False, keep_table=True)
    table = summary.table
    assert table is not None
    t = table.stamps_ns
    silent = (t > start + 25 * MS) & (t < start + 200 * MS)  # beyond wrench_timeout (20 ms)
    assert silent.sum() > 150
    for column in ('cop_x', 'zram_x', 'cop_margin', 'zram_margin', 'gcom_margin', 'cp_x'):
        assert np.isfinite(table.column(column)[silent]).all(), column
    for column in ('zmp_x', 'fri_x', 'hgdot_meas_x', 'ext_force_x'):
        assert np.isnan(table.column(column)[silent]).all(), column
    assert summary.problems['a hand/tool wrench is missing: model ZMP and FRI undefined'] \
        >= silent.sum()
    after = t > start + 230 * MS
    assert np.isfinite(table.column('zmp_x')[after]).mean() > 0.99


def test_each_contact_cop_lies_on_its_own_sole(tmp_path: Path) -> None:
    """The robot sways on a platform 15 cm high (ground_height stays 0): each foot's CoP
    on its sole plane matches MuJoCo's contact-force centre; the robot's ground points
    lie on the support plane found from the contacts (moving the CoPs along the force
    line to z = 0 instead would err by ``dz f_t / f_n``)."""
    run = simulate(tmp_path, 'sway', sim_options={'platform': 0.15})
    truth = run.recording.truth
    for foot in ('left_foot', 'right_foot'):
        error = np.linalg.norm(run.xy(f'cop_{foot}') - truth[f'cop_{foot}'], axis=1)
        assert np.isfinite(error).sum() > 0.9 * len(error)
        print(f'{foot} on the platform: CoP within {np.nanmax(error) * 1e3:.4f} mm')
        assert np.nanmax(error) <= 1e-3
    for point, key in (('cop', 'cop'), ('zram', 'zram'), ('cp', 'capture_point')):
        error = np.linalg.norm(run.xy(point) - truth[key], axis=1)
        assert np.nanmax(error) <= 1e-3, point
    # What the old projection to the ground plane would have given: the force's slope.
    table = run.summary.table
    assert table is not None
    slope = np.hypot(truth['ground_force'][:, 0], truth['ground_force'][:, 1]) \
        / truth['ground_force'][:, 2]
    assert np.max(0.15 * slope) > 2e-3  # the error avoided, at its largest
    assert np.nanmax(np.abs(table.column('cop_x') - truth['cop'][:, 0])) <= 1e-3


@pytest.mark.parametrize('force', [150.0, 400.0])
def test_a_push_shows_in_the_external_wrench(force: float, tmp_path: Path) -> None:
    """A 0.15 s lateral push on the torso: in its middle (after the filter's few
    milliseconds) the estimated external force is within 20 % of the push and its torque
    about the CoM within 25 %; while nobody pushes, below 20 N RMS. The contacts' sum is
    delayed like the model's accelerations: without that, the robot's vertical bouncing
    on one foot shows as +-100 N."""
    run = simulate(tmp_path, 'push', push_force=force)
    truth = run.recording.truth
    t = _time(run)
    force_est, torque_est = run.vec('ext_force'), run.vec('ext_torque')
    middle = (t >= 1.02) & (t < 1.13)
    force_error = np.linalg.norm(force_est[middle] - truth['external_force'][middle],
                                 axis=1) / force
    torque_true = truth['external_torque'][middle]
    torque_error = np.linalg.norm(torque_est[middle] - torque_true, axis=1) \
        / np.linalg.norm(torque_true, axis=1)
    quiet = (t > 0.05) & (t < 1.0)
    quiet_rms = float(np.sqrt(np.nanmean(np.sum(force_est[quiet]**2, axis=1))))
    detected = np.flatnonzero((t >= 1.0) & (np.linalg.norm(force_est, axis=1) > force / 2))
    latency = (t[detected[0]] - 1.0) * 1e3
    print(f'push {force:.0f} N: external force within {force_error.max() * 100:.1f} %, '
          f'torque within {torque_error.max() * 100:.1f} %, {quiet_rms:.2f} N RMS before, '
          f'half the push detected after {latency:.1f} ms')
    assert force_error.max() <= 0.20
    assert torque_error.max() <= 0.25
    assert quiet_rms <= 20.0
    assert latency <= 10.0


def test_friction_margin_predicts_the_slip(tmp_path: Path) -> None:
    """On a floor with friction 0.1, a forward push on the torso growing by 40 N/s: each
    foot's friction margin ``mu - |f_t| / f_n`` is well positive while standing and goes
    negative before MuJoCo's foot starts to slide (sole faster than 5 mm/s)."""
    params = _params(**{'left_foot.friction_coefficient': 0.1,
                        'right_foot.friction_coefficient': 0.1})
    run = simulate(tmp_path, 'slide', push_force=40.0, params=params,
                   sim_options={'friction': 0.1})
    truth = run.recording.truth
    t = _time(run)
    for foot in ('left_foot', 'right_foot'):
        margin = run.col(f'friction_{foot}_margin')
        assert np.nanmin(margin[(t > 0.1) & (t < 1.0)]) > 0.09
        slide = t[np.flatnonzero(truth[f'sole_speed_{foot}'][:, 0] > 0.005)[0]]
        warned = t[np.flatnonzero(margin < 0.0)[0]]
        print(f'{foot}: friction margin negative at {warned:.3f} s, foot slides at '
              f'{slide:.3f} s ({(slide - warned) * 1e3:.0f} ms of warning)')
        assert warned < slide


def test_fri_unbalanced_moment(tmp_path: Path) -> None:
    """Tipping over the stance toe: the FRI's unbalanced moment is zero while the FRI is
    inside (the hold on one flat foot), exceeds 5 N m within 100 ms of the foot starting
    to rotate (sole tilt > 0.01 rad), and is finite wherever the FRI is defined, also
    where the FRI itself flies metres away."""
    run = simulate(tmp_path, 'tip')
    t = _time(run)
    moment = np.linalg.norm(run.vec('fri_moment'), axis=1)
    defined = np.isfinite(run.xy('fri')).all(axis=1)
    assert np.isfinite(moment[defined]).all()
    assert np.isnan(moment[~defined]).all()
    hold = (t >= 5.1) & (t < 6.0)
    assert np.nanmax(moment[hold]) <= 1e-6
    tilt = run.recording.truth['tilt_left_foot'][:, 0]
    onset = t[np.flatnonzero((t > 6.0) & (tilt > 0.01))[0]]
    first = t[np.flatnonzero((t > 6.0) & (moment > 5.0))[0]]
    print(f'foot rotates from {onset:.3f} s; unbalanced moment > 5 N m from {first:.3f} s; '
          f'largest FRI distance {np.nanmax(-run.col("fri_margin")):.1f} m')
    assert first <= onset + 0.1
