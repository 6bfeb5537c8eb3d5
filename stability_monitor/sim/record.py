"""Run a scenario in the simulator and record it as a rosbag2 bag (MCAP or SQLite3)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer

from ..core.params import Params
from ..io import messages
from ..io.bag import JOINT_STATE, ODOMETRY, STRING, TYPESTORE, WRENCH_STAMPED, absolute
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
    """

    stamps_ns: np.ndarray
    phases: list[str]
    truth: dict[str, np.ndarray] = field(default_factory=dict)


def simulate(sim: HumanoidSim, scenario: Scenario, *, rate: float = 1000.0,
             settle: float = 0.5, duration: float | None = None):
    """Yield ``(stamp_ns, phase, frame)`` at ``rate`` while running the scenario.

    The robot is reset, left to settle for ``settle`` seconds (not yielded), then driven.
    """
    sim.reset()
    steps_per_sample = max(1, round(1.0 / (rate * sim.mj.opt.timestep)))
    for _ in range(round(settle / sim.mj.opt.timestep)):
        sim.step()
    start = sim.time
    duration = scenario.duration if duration is None else duration
    count = round(duration * rate)
    for k in range(count):
        t = sim.time - start
        command = scenario(t)
        sim.push_force = command.push
        frame: SimFrame = sim.frame()
        yield STAMP_OFFSET_NS + round(k * 1e9 / rate), command.phase, frame
        for _ in range(steps_per_sample):
            sim.step(command.targets)


def record(sim: HumanoidSim, scenario: Scenario, path: Path, params: Params, *,
           rate: float = 1000.0, storage: str = 'mcap', duration: float | None = None,
           with_velocities: bool = True, robot_description: str | None = None) -> Recording:
    """Simulate ``scenario`` and write its inputs to a new bag at ``path``.

    Writes ``joint_states``, odometry of ``params.base.frame`` (the simulator's root link),
    one WrenchStamped per contact and, if given, ``/robot_description``.

    Returns:
        The ground truth per sample.
    """
    plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
    writer = Writer(path, version=9, storage_plugin=plugin)
    stamps: list[int] = []
    phases: list[str] = []
    truth: dict[str, list[np.ndarray]] = {}
    with writer:
        joints = writer.add_connection(absolute(params.joint_states_topic), JOINT_STATE,
                                       typestore=TYPESTORE)
        odom = writer.add_connection(absolute(params.base.odometry_topic), ODOMETRY,
                                     typestore=TYPESTORE)
        wrench = {c.name: writer.add_connection(absolute(c.wrench_topic), WRENCH_STAMPED,
                                                typestore=TYPESTORE) for c in params.contacts}
        if robot_description is not None:
            description = writer.add_connection('/robot_description', STRING,
                                                typestore=TYPESTORE)
            writer.write(description, STAMP_OFFSET_NS, messages.string(robot_description))
        for stamp, phase, frame in simulate(sim, scenario, rate=rate, duration=duration):
            for name, (frame_id, force, torque) in frame.wrenches.items():
                writer.write(wrench[name], stamp,
                             messages.wrench_stamped(stamp, frame_id, force, torque))
            writer.write(odom, stamp, messages.odometry(
                stamp, params.world_frame, params.base.frame, frame.base_position,
                frame.base_orientation_xyzw, frame.base_linear_velocity_in_base,
                frame.base_angular_velocity_in_base))
            writer.write(joints, stamp, messages.joint_state(
                stamp, frame.joint_names, frame.joint_positions,
                frame.joint_velocities if with_velocities else None))
            stamps.append(stamp)
            phases.append(phase)
            for key, value in frame.truth.items():
                truth.setdefault(key, []).append(value)
    return Recording(np.asarray(stamps, dtype=np.int64), phases,
                     {k: np.asarray(v) for k, v in truth.items()})
