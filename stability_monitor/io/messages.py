"""Serialized input messages (for bags and publishers that work without ROS tools).

``joint_state``, ``wrench_stamped`` and ``odometry`` use the hand encoders of :mod:`.cdr`
(tested against ``rosbags``' deserializer); the rest goes through ``rosbags``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .bag import TYPESTORE
from .cdr import JointStateEncoder, encode_odometry, encode_wrench_stamped

_T = TYPESTORE.types
def _header(stamp_ns: int, frame_id: str) -> Any:
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    return _T['std_msgs/msg/Header'](stamp=_T['builtin_interfaces/msg/Time'](
        sec=sec, nanosec=nanosec), frame_id=frame_id)


def joint_state_generic(stamp_ns: int, names: tuple[str, ...], position: np.ndarray,
                        velocity: np.ndarray | None = None) -> bytes:
    """Serialized ``sensor_msgs/msg/JointState`` by ``rosbags`` (the tests' reference)."""
    empty = np.zeros(0)
    msg = _T['sensor_msgs/msg/JointState'](
        header=_header(stamp_ns, ''), name=list(names),
        position=np.asarray(position, dtype=np.float64),
        velocity=empty if velocity is None else np.asarray(velocity, dtype=np.float64),
        effort=empty)
    return bytes(TYPESTORE.serialize_cdr(msg, 'sensor_msgs/msg/JointState'))


def wrench_stamped_generic(stamp_ns: int, frame_id: str, force: np.ndarray,
                           torque: np.ndarray) -> bytes:
    """Serialized ``geometry_msgs/msg/WrenchStamped`` by ``rosbags``."""
    msg = _T['geometry_msgs/msg/WrenchStamped'](
        header=_header(stamp_ns, frame_id),
        wrench=_T['geometry_msgs/msg/Wrench'](force=_vector(force), torque=_vector(torque)))
    return bytes(TYPESTORE.serialize_cdr(msg, 'geometry_msgs/msg/WrenchStamped'))


def _vector(values: np.ndarray) -> Any:
    return _T['geometry_msgs/msg/Vector3'](x=float(values[0]), y=float(values[1]),
                                           z=float(values[2]))


joint_state = JointStateEncoder()
wrench_stamped = encode_wrench_stamped
odometry = encode_odometry


def odometry_generic(stamp_ns: int, frame_id: str, child_frame_id: str, position: np.ndarray,
                     orientation_xyzw: np.ndarray, linear_in_child: np.ndarray,
                     angular_in_child: np.ndarray) -> bytes:
    """Serialized ``nav_msgs/msg/Odometry`` by ``rosbags`` (the reference for the tests)."""
    pose = _T['geometry_msgs/msg/Pose'](
        position=_T['geometry_msgs/msg/Point'](x=float(position[0]), y=float(position[1]),
                                               z=float(position[2])),
        orientation=_T['geometry_msgs/msg/Quaternion'](
            x=float(orientation_xyzw[0]), y=float(orientation_xyzw[1]),
            z=float(orientation_xyzw[2]), w=float(orientation_xyzw[3])))
    twist = _T['geometry_msgs/msg/Twist'](linear=_vector(linear_in_child),
                                          angular=_vector(angular_in_child))
    msg = _T['nav_msgs/msg/Odometry'](
        header=_header(stamp_ns, frame_id), child_frame_id=child_frame_id,
        pose=_T['geometry_msgs/msg/PoseWithCovariance'](pose=pose,
                                                        covariance=np.zeros(36)),
        twist=_T['geometry_msgs/msg/TwistWithCovariance'](twist=twist,
                                                          covariance=np.zeros(36)))
    return bytes(TYPESTORE.serialize_cdr(msg, 'nav_msgs/msg/Odometry'))


def string(text: str) -> bytes:
    """Serialized ``std_msgs/msg/String``."""
    return bytes(TYPESTORE.serialize_cdr(_T['std_msgs/msg/String'](data=text),
                                         'std_msgs/msg/String'))
