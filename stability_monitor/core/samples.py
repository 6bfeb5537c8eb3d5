"""ROS-free input samples, shared by the node and ``analyze``.

Messages become these plain records at the edge (the node's callbacks, the bag reader);
:class:`~.session.InputSession` then pairs each joint-state sample with the odometry and
wrenches of its stamp, exactly the same way live and offline.

They are read-only by convention (nothing writes to a sample or its arrays once made),
not frozen: a frozen dataclass's ``__init__`` costs 0.6 us more, five times a sample.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(slots=True)
class JointStateSample:
    """One ``sensor_msgs/JointState``.

    Attributes:
        stamp_ns: Header stamp [ns].
        names: Joint names, in message order.
        position: Joint positions [rad or m], in message order.
        velocity: Joint velocities [rad/s or m/s], or None when the message has none.
    """

    stamp_ns: int
    names: tuple[str, ...]
    position: np.ndarray
    velocity: np.ndarray | None = None


@dataclass(slots=True)
class WrenchSample:
    """One ``geometry_msgs/WrenchStamped``: the wrench the environment exerts on the robot.

    Attributes:
        stamp_ns: Header stamp [ns].
        frame: ``header.frame_id``, a URDF frame.
        force_in_frame: Force in ``frame`` axes [N].
        torque_in_frame: Moment about the origin of ``frame``, in its axes [N m].
    """

    stamp_ns: int
    frame: str
    force_in_frame: np.ndarray
    torque_in_frame: np.ndarray


@dataclass(slots=True)
class OdometrySample:
    """One ``nav_msgs/Odometry`` of the base frame.

    Attributes:
        stamp_ns: Header stamp [ns].
        position_in_world: Base frame origin in the world [m].
        orientation_in_world: Base frame orientation, quaternion (x, y, z, w).
        linear_velocity_in_base: Velocity of the base origin, in base axes [m/s].
        angular_velocity_in_base: Angular velocity of the base, in base axes [rad/s]
            (in world axes with ``base.twist_frame: world``, as the linear velocity).
        frame_id: ``header.frame_id`` (the world frame; empty: not said).
        child_frame_id: ``child_frame_id`` (the base frame; empty: not said).
    """

    stamp_ns: int
    position_in_world: np.ndarray
    orientation_in_world: np.ndarray
    linear_velocity_in_base: np.ndarray
    angular_velocity_in_base: np.ndarray
    frame_id: str = ''
    child_frame_id: str = ''


@dataclass(slots=True)
class Sample:
    """One time-aligned input of the monitor.

    Attributes:
        joints: The joint-state sample that defines the instant (every model joint).
        odometry: The odometry message nearest to the joints' stamp within
            ``odometry_timeout``, or None; the monitor brings it to the joints' stamp.
        wrenches: Per contact name, the wrench nearest to the joints' stamp within
            ``wrench_timeout``, or None when it is missing or stale.
    """

    joints: JointStateSample
    odometry: OdometrySample | None
    wrenches: dict[str, WrenchSample | None] = field(default_factory=dict)
