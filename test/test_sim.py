"""The monitor against a physics simulation: MuJoCo runs the humanoid, a bag is written,
``analyze`` reads it, and every output is compared with MuJoCo's own ground truth."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml

pytest.importorskip('mujoco')

from helpers import PARAMS
from sim_runs import Run, simulate
from stability_monitor.analyze import analyze
from stability_monitor.core import RobotModel, load_params
from stability_monitor.core.params import Params, params_from_flat, ros_parameters

pytestmark = pytest.mark.sim


def _run(tmp_path_factory: pytest.TempPathFactory, scenario: str, storage: str) -> Run:
    run = simulate(tmp_path_factory.mktemp(scenario), scenario, storage=storage)
    assert run.summary.samples == len(run.recording.stamps_ns)
    stamps = [round(float(r['t']) * 1e9) for r in run.rows]
    assert np.abs(np.array(stamps) - run.recording.stamps_ns).max() < 1_000  # same instants
    return run


@pytest.fixture(scope='module')
def tip(tmp_path_factory: pytest.TempPathFactory) -> Run:
    return _run(tmp_path_factory, 'tip', 'mcap')


@pytest.fixture(scope='module')
def push(tmp_path_factory: pytest.TempPathFactory) -> Run:
    return _run(tmp_path_factory, 'push', 'sqlite3')


def _errors(estimate: np.ndarray, truth: np.ndarray, keep: np.ndarray) -> np.ndarray:
    error = np.linalg.norm(estimate - truth, axis=1)[keep]
    assert np.isfinite(error).sum() > 0.5 * keep.sum()
    return error[np.isfinite(error)]


def test_scenario_went_through_its_phases(tip: Run) -> None:
    phases = set(tip.recording.phases)
    assert {'standing', 'swaying', 'shifting weight', 'single support', 'tipping'} <= phases
    contacts = {r['contacts'] for r in tip.rows}
    assert {'left_foot+right_foot', 'left_foot'} <= contacts


@pytest.mark.parametrize('name', ['tip', 'push'])
def test_cop_zram_capture_point_match_mujoco(name: str, request: pytest.FixtureRequest) -> None:
    run: Run = request.getfixturevalue(name)
    truth = run.recording.truth
    keep = run.feet_only
    cop = _errors(run.xy('cop'), truth['cop'], keep)
    zram = _errors(run.xy('zram'), truth['zram'], keep)
    cp = _errors(run.xy('cp'), truth['capture_point'], keep)
    print(f'{name}: CoP max {cop.max() * 1e3:.3f} mm, ZRAM max {zram.max() * 1e3:.2e} mm, '
          f'capture point max {cp.max() * 1e3:.2e} mm')
    assert cop.max() <= 1e-3
    assert zram.max() <= 2e-3
    assert cp.max() <= 3e-3


def test_model_zmp_tracks_the_cop_during_smooth_motion(tip: Run) -> None:
    phases = np.array(tip.recording.phases)
    smooth = np.isin(phases, ['standing', 'swaying', 'shifting weight', 'single support'])
    error = _errors(tip.xy('zmp'), tip.recording.truth['cop'], smooth & tip.feet_only)
    rms = float(np.sqrt(np.mean(error**2)))
    print(f'model ZMP vs MuJoCo CoP: RMS {rms * 1e3:.2f} mm, p99 '
          f'{np.percentile(error, 99) * 1e3:.2f} mm')
    assert rms <= 0.01


@pytest.mark.parametrize('name', ['tip', 'push'])
def test_measured_hgdot_matches_the_dynamics(name: str, request: pytest.FixtureRequest) -> None:
    """Hdot_G from the wrenches (Eq. 5) against Pinocchio at MuJoCo's exact accelerations.
    During the push the wrenches miss the pushing force: the difference is its moment."""
    run: Run = request.getfixturevalue(name)
    truth = run.recording.truth
    keep = run.feet_only & ~np.isin(run.recording.phases, ['pushed'])
    measured, expected = run.vec('hgdot_meas')[keep], truth['hgdot'][keep]
    finite = np.isfinite(measured).all(axis=1)
    error = np.linalg.norm(measured[finite] - expected[finite], axis=1)
    relative = np.sqrt(np.mean(error**2) / np.mean(np.sum(expected[finite]**2, axis=1)))
    print(f'{name}: measured Hdot_G relative RMS error {relative * 100:.4f} %')
    assert relative <= 0.03


def test_push_shows_as_model_minus_measured_moment(push: Run) -> None:
    """While pushed, Hdot_G(model) - Hdot_G(measured) is the push's moment about G: large
    against the measurement noise outside the push."""
    phases = np.array(push.recording.phases)
    gap = np.linalg.norm(push.vec('hgdot') - push.vec('hgdot_meas'), axis=1)
    during = np.nanmedian(gap[phases == 'pushed'])
    before = np.nanmedian(gap[(phases == 'standing') & push.feet_only])
    assert during > 10 * before
    assert during > 5.0  # 180 N at ~0.3 m from the CoM


def _anchored_sole(stance: Run, params: Params) -> tuple[str, np.ndarray, np.ndarray]:
    """The sole the stance-foot base anchored, and its true placement in MuJoCo's world.

    That base puts the first stance sole (the active support contact with the largest
    normal force) at the world origin, yaw zero, so its world is MuJoCo's up to that sole's
    placement. The simulator's stance is symmetric: at the first sample both feet carry the
    same load but for round-off (about 1e-10 N of 245 N), so which sole is anchored
    depends on the build (MuJoCo 3.7: the left one; 3.17 and 4.1: the right one). Each
    support sole's true placement at the first sample (x, y and yaw; the monitor holds it
    on the ground) predicts the first row's per-contact CoPs; exactly one must match.

    Returns:
        The contact's name, and the rotation (2, 2) and translation (2,) that take the
        monitor's horizontal coordinates to MuJoCo's.
    """
    robot = RobotModel(params.robot_description_file)
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, stance.recording.truth['q'][0])
    supports = [c for c in params.contacts if c.support]
    matches = []
    for contact in supports:
        sole = data.oMf[robot.sole_frame(contact.frame, contact.sole_offset,
                                         name=f'{contact.name}_sole')]
        yaw = float(np.arctan2(sole.rotation[1, 0], sole.rotation[0, 0]))
        rotation = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
        translation = sole.translation[:2].copy()
        error = max(float(np.linalg.norm(
            stance.xy(f'cop_{other.name}')[0]
            - rotation.T @ (stance.recording.truth[f'cop_{other.name}'][0] - translation)))
            for other in supports)
        print(f'{contact.name} sole at ({translation[0] * 1e3:.3f}, '
              f'{translation[1] * 1e3:.3f}) mm, yaw {yaw:.1e} rad: first-row CoPs '
              f'{error * 1e3:.3f} mm from its prediction')
        if error < 1e-3:
            matches.append((contact.name, rotation, translation))
    assert len(matches) == 1, [name for name, _, _ in matches]
    return matches[0]


def test_stance_foot_base_without_odometry(tip: Run, tmp_path: Path) -> None:
    """base.source: stance_foot ignores the odometry: the stance sole is assumed flat and
    fixed; the first stance sole is at the world origin, yaw zero. The outputs are
    compared with MuJoCo's truth once taken to MuJoCo's world by that sole's true
    placement (:func:`_anchored_sole`)."""
    flat = ros_parameters(yaml.safe_load(PARAMS.read_text()))
    flat['base.source'] = 'stance_foot'
    flat['robot_description_file'] = str(load_params(PARAMS).robot_description_file)
    params = params_from_flat(flat)
    summary = analyze(tip.bag, params, out_dir=tmp_path, write_bag=False, write_plot=False)
    with summary.csv.open() as stream:
        stance = Run(tip.recording, list(csv.DictReader(stream)), tip.bag, summary)
    name, rotation, translation = _anchored_sole(stance, params)

    def in_mujoco(points: np.ndarray) -> np.ndarray:
        out = points.copy()
        out[:, :2] = points[:, :2] @ rotation.T + translation
        return out

    phases = np.array(tip.recording.phases)
    before_tip = np.isin(phases, ['standing', 'swaying', 'shifting weight', 'single support'])
    com = _errors(in_mujoco(stance.vec('com')), tip.recording.truth['com'], before_tip)
    cop = _errors(in_mujoco(stance.xy('cop')), tip.recording.truth['cop'], before_tip)
    zmp = _errors(in_mujoco(stance.xy('zmp')), tip.recording.truth['cop'],
                  np.isin(phases, ['standing', 'swaying']))
    print(f'stance_foot base (anchored: {name}): CoM max {com.max() * 1e3:.2f} mm, CoP max '
          f'{cop.max() * 1e3:.2f} mm, ZMP RMS (double support) '
          f'{np.sqrt(np.mean(zmp**2)) * 1e3:.2f} mm')
    assert com.max() < 5e-3
    assert cop.max() < 1e-3
    assert np.sqrt(np.mean(zmp**2)) < 0.01
    # With the stance sole held fixed for the base, the model's own motion is the FRI's
    # stance-fixed reconstruction (the monitor reuses it): in single support the FRI is
    # that motion's ZMP. Check it against the FRI reconstructed from the odometry base
    # while the stance foot is flat.
    t = (tip.recording.stamps_ns - tip.recording.stamps_ns[0]) * 1e-9
    flat_single = (phases == 'single support') & (
        t > t[np.argmax(phases == 'single support')] + 0.7)
    fri, model_zmp = stance.xy('fri'), stance.xy('zmp')
    assert np.isfinite(fri[flat_single]).all()
    assert np.abs(fri[flat_single] - model_zmp[flat_single]).max() < 1e-9
    fri_error = np.linalg.norm(in_mujoco(fri)[flat_single] - tip.xy('fri')[flat_single],
                               axis=1)
    print(f'stance_foot FRI vs odometry FRI, flat single support: RMS '
          f'{np.sqrt(np.mean(fri_error**2)) * 1e3:.2f} mm, max {fri_error.max() * 1e3:.2f} mm')
    assert np.sqrt(np.mean(fri_error**2)) < 0.01


def test_fri_leaves_the_sole_when_the_foot_starts_to_rotate(tip: Run) -> None:
    phases = np.array(tip.recording.phases)
    tilt = tip.recording.truth['tilt_left_foot'][:, 0]
    margin = tip.col('fri_margin')
    t = (tip.recording.stamps_ns - tip.recording.stamps_ns[0]) * 1e-9
    flat = (phases == 'single support') & (t > t[np.argmax(phases == 'single support')] + 0.7)
    assert flat.sum() > 300
    assert tilt[flat].max() < 1.5e-3  # the stance foot is flat there (soft-contact sink only)
    # While the stance foot is flat, the FRI point stays inside its sole.
    assert np.all(margin[flat] > 0.0), margin[flat].min()
    baseline = np.median(tilt[flat])
    tipping = np.flatnonzero(phases == 'tipping')
    onset = tipping[np.argmax(tilt[tipping] - baseline > 1e-3)]
    exits = tipping[margin[tipping] < 0.0]
    assert len(exits)
    first_exit = exits[0]
    print(f'foot rotation onset at {t[onset]:.3f} s, FRI leaves the sole at '
          f'{t[first_exit]:.3f} s ({(t[first_exit] - t[onset]) * 1e3:+.0f} ms)')
    assert abs(t[first_exit] - t[onset]) <= 0.05
