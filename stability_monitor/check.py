"""``stability-monitor check``: a doctor for a recording, before anyone trusts its numbers.

It reads the bag as ``analyze`` does (the same decoder, session and monitor) and reports,
one actionable line each: the inputs (present, rate, stamps going back, the order a
control cycle was published in, frames, joint coverage) and the physics while the robot
stands still (the normal force against the weight and its sign, the CoP inside the soles,
the measured against the model ZMP).
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .analyze import load_robot
from .core import InputSession, JointStateSample, OdometrySample, Params, WrenchSample
from .core.criteria import Criteria
from .core.monitor import StabilityMonitor
from .io.bag import InputBag

#: While standing still: the CoM slower than this [m/s], every support foot loaded.
STILL_SPEED = 0.02
#: The normal force may differ from the weight by this fraction while still.
WEIGHT_TOLERANCE = 0.03
#: The measured and the model ZMP may differ by this on average while still [m].
ZMP_AGREEMENT = 0.01
#: The CoP may be outside the support polygon by this while still [m] (sensor noise).
COP_OUTSIDE = 0.005


@dataclass
class _Input:
    stamps: list[int] = field(default_factory=list)
    logs: list[int] = field(default_factory=list)
    frames: set[tuple[str, ...]] = field(default_factory=set)  # (frame,) or (parent, child)

    def rate(self) -> float:
        diffs = np.diff(np.asarray(sorted(set(self.stamps)), dtype=np.int64))
        return 1e9 / float(np.median(diffs)) if len(diffs) else 0.0

    def backwards(self) -> int:
        return int(np.count_nonzero(np.diff(np.asarray(self.stamps, dtype=np.int64)) < 0))


def check(bag_path: Path, params: Params, *, urdf: str | None = None) -> list[str]:
    """The problems of a recording, one line each (empty: nothing found).

    Raises:
        StabilityMonitorError: the bag cannot be read, or lacks an input topic.
    """
    findings: list[str] = []
    inputs: dict[str, _Input] = defaultdict(_Input)
    rows: list[Criteria] = []
    carried: set[str] = set()
    with InputBag(bag_path, params) as bag:
        robot = load_robot(params, urdf, bag)
        monitor = StabilityMonitor(robot, params)
        session = InputSession(monitor, lambda c, _: rows.append(c), capacity=4096,
                               report=lambda *_: None, keep_failed_rows=True)
        for event in bag.events():
            sample, now = event.sample, event.log_time_ns
            key = event.contact or event.kind
            if sample is not None:
                inputs[key].stamps.append(sample.stamp_ns)
                inputs[key].logs.append(now)
            if isinstance(sample, JointStateSample):
                carried.update(sample.names)
            elif isinstance(sample, WrenchSample):
                inputs[key].frames.add((sample.frame,))
            elif isinstance(sample, OdometrySample):
                inputs[key].frames.add((sample.frame_id, sample.child_frame_id))
            if sample is not None:  # undecodable messages are not checked
                event.feed(session)
        session.finish()
    missing_joints = set(robot.joint_names) - carried  # by no message (split ones too)
    findings += _inputs(inputs, params, robot.model, missing_joints)
    if rows:
        findings += _physics(rows, monitor, params)
    return findings


def _inputs(inputs: dict[str, _Input], params: Params, model: object,
            missing_joints: set[str]) -> list[str]:
    out: list[str] = []
    joints = inputs.get('joints')
    if joints is None or not joints.stamps:
        return [f'no readable joint_states on {params.joint_states_topic}']
    joint_rate = joints.rate()
    if missing_joints:
        names = ', '.join(sorted(missing_joints)[:6])
        out.append(f'joint_states never carry {len(missing_joints)} model joint(s) ({names}): '
                   'check the joint names against the URDF')
    for key, stream in sorted(inputs.items()):
        name = 'joint_states' if key == 'joints' else key
        if stream.backwards():
            out.append(f'{name}: stamps go back {stream.backwards()} time(s): a clock reset, '
                       'a bag loop, or messages reordered')
        if key not in ('joints', 'odometry') and joint_rate and stream.rate() < 0.9 * joint_rate:
            out.append(f'{name} wrench at {stream.rate():.0f} Hz, joint_states at '
                       f'{joint_rate:.0f} Hz: between wrenches the nearest one is used')
    odometry = inputs.get('odometry')
    if params.base.source == 'odometry' and odometry is not None and odometry.stamps:
        if joint_rate and odometry.rate() < 0.9 * joint_rate:
            out.append(f'odometry at {odometry.rate():.0f} Hz, joint_states at '
                       f'{joint_rate:.0f} Hz: the base is extrapolated between odometry '
                       'messages (publish odometry at the joint rate if you can)')
        expected = f'{params.world_frame} -> {params.base.frame}'
        wrong = {f'{parent} -> {child}' for parent, child in odometry.frames
                 if parent not in ('', params.world_frame)
                 or child not in ('', params.base.frame)}
        if wrong:
            out.append(f'odometry frames {", ".join(sorted(wrong))}, expected {expected}: '
                       'set world_frame / base.frame or fix the odometry publisher')
    for contact in params.contacts:
        stream = inputs.get(contact.name)
        if stream is None or not stream.stamps:
            out.append(f'{contact.name}: no readable wrench on {contact.wrench_topic}')
            continue
        unknown = sorted(f for (f,) in stream.frames if not model.existFrame(f))  # type: ignore[attr-defined]
        if unknown:
            out.append(f'{contact.name}: wrench frame(s) {", ".join(map(repr, unknown))} not '
                       "in the URDF: set header.frame_id to the sensor's URDF frame")
    out += _order(inputs, params)
    return out


def _order(inputs: dict[str, _Input], params: Params) -> list[str]:
    """Whether joint states are logged before the other inputs of their stamp."""
    joints = inputs['joints']
    logged = dict(zip(joints.stamps, joints.logs, strict=True))
    first = total = 0
    for contact in params.contacts:
        stream = inputs.get(contact.name)
        if stream is None:
            continue
        for stamp, log in zip(stream.stamps, stream.logs, strict=True):
            joint_log = logged.get(stamp)
            if joint_log is not None:
                total += 1
                first += joint_log < log
    if total and first > 0.5 * total:
        return [f'joint_states are published before the wrenches of their cycle '
                f'({100 * first / total:.0f} % of cycles): the monitor waits for them up to '
                f'sync_timeout ({params.sync_timeout * 1e3:.1f} ms of latency); publishing the '
                'joint state last (controller order) removes the wait']
    return []


def _physics(rows: list[Criteria], monitor: StabilityMonitor, params: Params) -> list[str]:
    """Sanity of the measured wrenches while the robot stands still.

    The contacts' total vertical force comes from the external-wrench estimate (``m g``
    minus it, the CoM not accelerating): it does not need the contacts to be detected,
    which a flipped sign prevents.
    """
    out: list[str] = []
    speed = np.concatenate([np.linalg.norm(c.com_velocity, axis=1) for c in rows])
    active = np.concatenate([c.active for c in rows])
    weight = monitor.mass * params.gravity
    forces = weight - np.concatenate([c.external_wrench[:, 2] for c in rows])
    cop_margin = np.concatenate([c.margins[:, 0] for c in rows])
    gap = np.concatenate([np.linalg.norm(c.zmp - c.cop, axis=1) for c in rows])
    still = (speed < STILL_SPEED) & np.isfinite(forces)
    if still.sum() < 50:
        return out
    total = float(np.median(forces[still]))
    if total < -0.5 * weight:
        return [f'standing still, the feet measure {total:.0f} N against a weight of '
                f'{weight:.0f} N: the wrench sign is flipped (a sensor upside down, or the '
                'force the robot exerts instead of the one it receives)']
    ratio = total / weight
    if abs(ratio - 1.0) > WEIGHT_TOLERANCE:
        missing = (1.0 - ratio) * monitor.mass
        out.append(f'standing still, the feet carry {ratio * 100:.1f} % of the weight '
                   f'({missing:.2f} kg unaccounted): the mass below the sensors is not '
                   "compensated, or the model's mass is wrong")
    standing = still & active[:, monitor.support].all(axis=1)
    if standing.sum() > 50:
        outside = float(np.nanmedian(cop_margin[standing]))
        if outside < -COP_OUTSIDE:
            out.append(f'standing still, the CoP is {-outside * 1000:.0f} mm outside the '
                       'soles: a wrench frame, its origin or the sole vertices are wrong')
        mean_gap = float(np.nanmean(gap[standing]))
        if mean_gap > ZMP_AGREEMENT:
            out.append(f'standing still, the measured CoP and the model ZMP differ by '
                       f'{mean_gap * 1000:.0f} mm on average: a wrench frame or sensor '
                       "offset, or the model's mass distribution, is off")
    return out
