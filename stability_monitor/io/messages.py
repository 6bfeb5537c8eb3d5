"""Serialized input messages (for bags and publishers that work without ROS tools).

``joint_state``, ``wrench_stamped`` and ``odometry`` are the hand encoders of :mod:`.cdr`
(tested against ``rosbags``' serializer); ``string`` goes through ``rosbags``.
"""

from __future__ import annotations

from .bag import TYPESTORE
from .cdr import JointStateEncoder, encode_odometry, encode_wrench_stamped

_T = TYPESTORE.types
joint_state = JointStateEncoder()
wrench_stamped = encode_wrench_stamped
odometry = encode_odometry


def string(text: str) -> bytes:
    """Serialized ``std_msgs/msg/String``."""
    return bytes(TYPESTORE.serialize_cdr(_T['std_msgs/msg/String'](data=text),
                                         'std_msgs/msg/String'))
