"""ROS-free input samples and their time alignment, shared by the node and ``analyze``.

Messages become these plain records at the edge (the node's callbacks, the bag reader);
:class:`InputAligner` then pairs each joint-state sample with the latest odometry and
wrenches, exactly the same way live and offline.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .params import Params


@dataclass(frozen=True, slots=True)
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


@dataclass(frozen=True, slots=True)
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


@dataclass(frozen=True, slots=True)
class OdometrySample:
    """One ``nav_msgs/Odometry`` of the base frame.

    Attributes:
        stamp_ns: Header stamp [ns].
        position_in_world: Base frame origin in the world [m].
        orientation_in_world: Base frame orientation, quaternion (x, y, z, w).
        linear_velocity_in_base: Velocity of the base origin, in base axes [m/s].
        angular_velocity_in_base: Angular velocity of the base, in base axes [rad/s].
    """

    stamp_ns: int
    position_in_world: np.ndarray
    orientation_in_world: np.ndarray
    linear_velocity_in_base: np.ndarray
    angular_velocity_in_base: np.ndarray


@dataclass(frozen=True, slots=True)
class Sample:
    """One time-aligned input of the monitor.

    Attributes:
        joints: The joint-state sample that defines the instant.
        odometry: Latest odometry stamped within ``odometry_timeout`` of the joints, or None.
        wrenches: Per contact name, the latest wrench stamped within ``wrench_timeout``, or
            None when it is missing or stale.
    """

    joints: JointStateSample
    odometry: OdometrySample | None
    wrenches: dict[str, WrenchSample | None] = field(default_factory=dict)


class InputAligner:
    """Keep the latest odometry and wrenches; pair them with each joint-state sample.

    An odometry or wrench sample is used for a joint-state sample at time ``t`` when its
    header stamp is within ``timeout`` of ``t``, before or after (the sensors are not
    synchronised, so a slightly newer stamp is fine; one far in the future is as unusable
    as a stale one: after a bag loops, the last wrench before the loop is stamped up to the
    bag's length after the first joint states of the next pass). Messages are fed in
    arrival order (live) or log order (bags), which is what makes the node and ``analyze``
    agree.

    Args:
        params: The monitor parameters (topics, timeouts).
    """

    def __init__(self, params: Params) -> None:
        self._contacts = tuple(c.name for c in params.contacts)
        self._wrench_timeout_ns = round(params.wrench_timeout * 1e9)
        self._odometry_timeout_ns = round(params.odometry_timeout * 1e9)
        self._odometry: OdometrySample | None = None
        self._wrenches: dict[str, WrenchSample] = {}

    def add_odometry(self, odometry: OdometrySample) -> None:
        """Remember the latest odometry."""
        self._odometry = odometry

    def add_wrench(self, contact: str, wrench: WrenchSample) -> None:
        """Remember the latest wrench of ``contact``."""
        self._wrenches[contact] = wrench

    def sample(self, joints: JointStateSample) -> Sample:
        """The aligned sample for ``joints``."""
        t = joints.stamp_ns
        odometry = self._odometry
        if odometry is not None and abs(t - odometry.stamp_ns) > self._odometry_timeout_ns:
            odometry = None
        wrenches: dict[str, WrenchSample | None] = {}
        for name in self._contacts:
            wrench = self._wrenches.get(name)
            if wrench is not None and abs(t - wrench.stamp_ns) > self._wrench_timeout_ns:
                wrench = None
            wrenches[name] = wrench
        return Sample(joints=joints, odometry=odometry, wrenches=wrenches)
