"""Serialized input messages to samples: one decoder for the live node and ``analyze``.

The fast decoders of :mod:`.cdr` take little-endian plain CDR (the ROS 2 default); what
they refuse (big-endian, another encapsulation) goes through ``rosbags``' generic
deserialiser, so a message the bag analyser reads is one the node reads too.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np

from ..core.samples import JointStateSample, OdometrySample, WrenchSample
from .cdr import CdrError, JointStateDecoder, OdometryDecoder, WrenchDecoder

JOINT_STATE = 'sensor_msgs/msg/JointState'
WRENCH_STAMPED = 'geometry_msgs/msg/WrenchStamped'
ODOMETRY = 'nav_msgs/msg/Odometry'


@functools.cache
def typestore() -> Any:
    """``rosbags``' Jazzy type store (loaded on first use)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def _generic(raw: bytes | memoryview, msgtype: str, error: CdrError) -> Any:
    try:
        return typestore().deserialize_cdr(bytes(raw), msgtype)
    except Exception as err:  # rosbags raises several unrelated types
        raise CdrError(f'cannot decode a {msgtype} message: {error}; {err}') from err


def _stamp(msg: Any) -> int:
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


class InputDecoder:
    """Decode ``JointState``, ``WrenchStamped`` and ``Odometry`` bytes into samples.

    Every method raises :class:`~.cdr.CdrError` (naming the type) for a message that
    neither decoder reads.
    """

    def __init__(self) -> None:
        self._joints = JointStateDecoder()
        self._wrench = WrenchDecoder()
        self._odometry = OdometryDecoder()

    def joints(self, raw: bytes | memoryview) -> JointStateSample:
        """A ``sensor_msgs/JointState``."""
        try:
            return self._joints(raw)
        except CdrError as err:
            msg = _generic(raw, JOINT_STATE, err)
        velocity = np.asarray(msg.velocity, dtype=float)
        return JointStateSample(_stamp(msg), tuple(msg.name),
                                np.asarray(msg.position, dtype=float),
                                velocity if len(velocity) else None)

    def wrench(self, raw: bytes | memoryview) -> WrenchSample:
        """A ``geometry_msgs/WrenchStamped``."""
        try:
            return self._wrench(raw)
        except CdrError as err:
            msg = _generic(raw, WRENCH_STAMPED, err)
        w = msg.wrench
        return WrenchSample(_stamp(msg), msg.header.frame_id,
                            np.array([w.force.x, w.force.y, w.force.z]),
                            np.array([w.torque.x, w.torque.y, w.torque.z]))

    def odometry(self, raw: bytes | memoryview) -> OdometrySample:
        """A ``nav_msgs/Odometry``."""
        try:
            return self._odometry(raw)
        except CdrError as err:
            msg = _generic(raw, ODOMETRY, err)
        p, o = msg.pose.pose.position, msg.pose.pose.orientation
        t = msg.twist.twist
        return OdometrySample(_stamp(msg), np.array([p.x, p.y, p.z]),
                              np.array([o.x, o.y, o.z, o.w]),
                              np.array([t.linear.x, t.linear.y, t.linear.z]),
                              np.array([t.angular.x, t.angular.y, t.angular.z]),
                              msg.header.frame_id, msg.child_frame_id)
