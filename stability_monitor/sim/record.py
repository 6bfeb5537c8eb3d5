"""Run a scenario in the simulator and record it as a rosbag2 bag (MCAP or SQLite3)."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from rosbags.rosbag2 import StoragePlugin, Writer

from ..core.params import Params
from ..io import messages
from ..io.bag import JOINT_STATE, ODOMETRY, STRING, TYPESTORE, WRENCH_STAMPED, absolute
from ..io.cdr import stamp_of
from .humanoid import HumanoidSim, SimFrame
from .scenario import Scenario

#: Stamps start here, as on a robot whose clock is not at zero [ns].
STAMP_OFFSET_NS = 1_700_000_000_000_000_000


@dataclass
class Recording:
    """Ground truth of a recorded run, one entry per published sample.

    Attributes:
        stamps_ns: Header stamps of the joint states [ns].
        phases: Scenario phase of each sample.
        truth: Per truth key of :meth:`HumanoidSim.frame`, the stacked values.
        wrench_stamps_ns: Stamps of the wrench messages [ns].
        wrench_cop: MuJoCo's CoP at each wrench message's instant [m], (n, 2).
    """

    stamps_ns: np.ndarray
    phases: list[str]
    truth: dict[str, np.ndarray] = field(default_factory=dict)
    wrench_stamps_ns: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    wrench_cop: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))


@dataclass(frozen=True)
class Timing:
    """How the simulated robot stack publishes one control cycle.

    The default is the project's original stack: every input of a cycle stamped with the
    joint-state stamp, wrenches and odometry logged before the joint state. Real stacks
    differ; these vary what they vary.

    Attributes:
        joints_first: Log the joint state before the cycle's other inputs (as
            ros2_control does with the joint_state_broadcaster listed first). The others
            are then logged ``latency`` later.
        odometry_rate: Odometry rate [Hz] (None: the joint rate), stamped when sampled.
        wrench_rate: Wrench rate [Hz] (None: the joint rate).
        wrench_offset: The F/T sensors sample this long after the joints [s] (a multiple
            of the physics time step; the wrench is stamped then).
        joint_groups: Split ``joint_states`` into one message per group, in this order;
            a group is the joints whose names contain one of its substrings (the last
            group takes the rest when it is empty).
        latency: Log-time delay of messages published after another in a cycle [s].
        twist_in_world: Publish the odometry twist in world axes (some bridges do),
            instead of in ``child_frame_id`` axes.
    """

    joints_first: bool = False
    odometry_rate: float | None = None
    wrench_rate: float | None = None
    wrench_offset: float = 0.0
    joint_groups: tuple[tuple[str, ...], ...] = ()
    latency: float = 50e-6
    twist_in_world: bool = False


def _groups(names: tuple[str, ...], groups: tuple[tuple[str, ...], ...]) -> list[list[int]]:
    """Indices of ``names`` per group of :attr:`Timing.joint_groups`."""
    if not groups:
        return [list(range(len(names)))]
    taken: set[int] = set()
    out = []
    for keys in groups:
        members = [i for i, n in enumerate(names) if i not in taken
                   and (any(k in n for k in keys) if keys else True)]
        taken.update(members)
        out.append(members)
    return out


@dataclass(frozen=True)
class Sent:
    """One message the simulated stack publishes.

    Attributes:
        log_time_ns: When it is published (as a recorder would log it) [ns].
        kind: ``joints``, ``odometry`` or ``wrench``.
        contact: For a wrench, the contact's name.
        data: The serialized message.
        cop: For a wrench, MuJoCo's CoP at its instant [m] (NaN without truth).
    """

    log_time_ns: int
    kind: str
    contact: str
    data: bytes
    cop: np.ndarray | None = None


@dataclass(frozen=True)
class Tick:
    """A control cycle's joint state has been published (after its :class:`Sent`).

    Attributes:
        stamp_ns: Its stamp [ns].
        time: Scenario time [s].
        phase: Scenario phase.
        truth: MuJoCo's ground truth at the instant (empty without truth).
    """

    stamp_ns: int
    time: float
    phase: str
    truth: dict[str, np.ndarray]


def run(sim: HumanoidSim, scenario: Scenario, params: Params, *, rate: float = 1000.0,
        duration: float | None = None, with_velocities: bool = True,
        timing: Timing | None = None, truth: bool = True) -> Iterator[Sent | Tick]:
    """Simulate ``scenario`` and yield what the robot stack publishes, in publishing order.

    The robot is reset, left to settle for 0.5 s, then driven; every message is stamped
    with the simulated time it was sampled at and published as ``timing`` says.
    """
    timing = timing or Timing()
    step_ns = round(sim.mj.opt.timestep * 1e9)
    joint_ns = round(1e9 / rate)
    odometry_ns = round(1e9 / (timing.odometry_rate or rate))
    wrench_ns = round(1e9 / (timing.wrench_rate or rate))
    offset_ns = round(timing.wrench_offset * 1e9)
    for period in (joint_ns, odometry_ns, wrench_ns, offset_ns):
        if period % step_ns:
            raise ValueError(f'{period} ns is not a multiple of the physics step {step_ns} ns')
    latency_ns = round(timing.latency * 1e9)
    groups = _groups(sim.joint_names, timing.joint_groups)
    sim.reset()
    for _ in range(round(0.5 / sim.mj.opt.timestep)):
        sim.step()
    start = sim.time
    total = round((scenario.duration if duration is None else duration) * 1e9)
    command = scenario(0.0)
    for elapsed in range(0, total, step_ns):
        is_joint = elapsed % joint_ns == 0
        if is_joint:
            command = scenario(sim.time - start)
            sim.push_force = command.push
            if sim.hand is not None:
                sim.hand_force = command.hand
        stamp = STAMP_OFFSET_NS + elapsed
        has_odometry = elapsed % odometry_ns == 0
        has_wrench = elapsed >= offset_ns and (elapsed - offset_ns) % wrench_ns == 0
        if is_joint or has_odometry or has_wrench:
            frame: SimFrame = sim.frame(truth=truth and (is_joint or has_wrench))
            others = stamp + (latency_ns if timing.joints_first and is_joint else 0)
            if has_wrench:
                cop = frame.truth.get('cop')
                for name, (frame_id, force, torque) in frame.wrenches.items():
                    yield Sent(others, 'wrench', name,
                               messages.wrench_stamped(stamp, frame_id, force, torque), cop)
            if has_odometry:
                linear = frame.base_linear_velocity_in_base
                angular = frame.base_angular_velocity_in_base
                if timing.twist_in_world:
                    x, y, z, w = frame.base_orientation_xyzw
                    rotation = pin.Quaternion(w, x, y, z).normalized().matrix()
                    linear, angular = rotation @ linear, rotation @ angular
                yield Sent(others, 'odometry', '', messages.odometry(
                    stamp, params.world_frame, params.base.frame, frame.base_position,
                    frame.base_orientation_xyzw, linear, angular))
            if is_joint:
                for k, members in enumerate(groups):
                    names = tuple(frame.joint_names[i] for i in members)
                    log = stamp if timing.joints_first else others
                    yield Sent(log + k * latency_ns, 'joints', '', messages.joint_state(
                        stamp, names, frame.joint_positions[members],
                        frame.joint_velocities[members] if with_velocities else None))
                yield Tick(stamp, elapsed * 1e-9, command.phase, frame.truth)
        sim.step(command.targets)


def input_topics(params: Params) -> dict[str, tuple[str, str]]:
    """``(topic, type)`` of the inputs, by :attr:`Sent.kind` (wrenches by contact)."""
    return {'joints': (absolute(params.joint_states_topic), JOINT_STATE),
            'odometry': (absolute(params.base.odometry_topic), ODOMETRY),
            **{c.name: (absolute(c.wrench_topic), WRENCH_STAMPED) for c in params.contacts}}


def connections(writer: Writer, params: Params) -> dict[str, Any]:
    """The bag connections of the inputs, by :attr:`Sent.kind` (wrenches by contact)."""
    return {key: writer.add_connection(topic, msgtype, typestore=TYPESTORE)
            for key, (topic, msgtype) in input_topics(params).items()}


def record(sim: HumanoidSim, scenario: Scenario, path: Path, params: Params, *,
           rate: float = 1000.0, storage: str = 'mcap', duration: float | None = None,
           with_velocities: bool = True, robot_description: str | None = None,
           timing: Timing | None = None) -> Recording:
    """Simulate ``scenario`` and write its inputs to a new bag at ``path``.

    Writes ``joint_states``, odometry of ``params.base.frame`` (the simulator's root link),
    one WrenchStamped per contact and, if given, ``/robot_description``, published as
    ``timing`` says (:func:`run`).

    Returns:
        The ground truth per joint-state sample.
    """
    plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
    writer = Writer(path, version=9, storage_plugin=plugin)
    stamps: list[int] = []
    phases: list[str] = []
    truth: dict[str, list[np.ndarray]] = {}
    wrench_stamps: list[int] = []
    wrench_cop: list[np.ndarray] = []
    with writer:
        conns = connections(writer, params)
        if robot_description is not None:
            description = writer.add_connection('/robot_description', STRING,
                                                typestore=TYPESTORE)
            writer.write(description, STAMP_OFFSET_NS, messages.string(robot_description))
        for item in run(sim, scenario, params, rate=rate, duration=duration,
                        with_velocities=with_velocities, timing=timing):
            if isinstance(item, Tick):
                stamps.append(item.stamp_ns)
                phases.append(item.phase)
                for key, value in item.truth.items():
                    truth.setdefault(key, []).append(value)
                continue
            writer.write(conns[item.contact or item.kind], item.log_time_ns, item.data)
            if item.kind == 'wrench' and item.cop is not None:
                stamp = stamp_of(item.data)
                if not wrench_stamps or wrench_stamps[-1] != stamp:  # one per instant
                    wrench_stamps.append(stamp)
                    wrench_cop.append(item.cop)
    return Recording(np.asarray(stamps, dtype=np.int64), phases,
                     {k: np.asarray(v) for k, v in truth.items()},
                     np.asarray(wrench_stamps, dtype=np.int64), np.asarray(wrench_cop))
