"""A trivial relay node for bench_node.py: JointState in, PointStamped (same stamp) out.

The same rclpy machinery as the monitor (EventsExecutor ``spin_once`` loop, raw
subscription, hand CDR decode/encode), doing no work: the baseline the monitor's cost is
compared with.
"""

from __future__ import annotations

import numpy as np
import rclpy
from geometry_msgs.msg import PointStamped
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from sensor_msgs.msg import JointState

from stability_monitor.io.cdr import JointStateDecoder, StampedEncoder
from stability_monitor.ros.qos import SENSOR_QOS, STREAM_QOS


def main() -> None:
    rclpy.init()
    node = rclpy.create_node('relay')
    decode = JointStateDecoder()
    encoder = StampedEncoder('world')
    publisher = node.create_publisher(PointStamped, '~/point', STREAM_QOS)

    def relay(raw: bytes) -> None:
        sample = decode(raw)
        publisher.publish(encoder.triple(sample.stamp_ns, np.zeros(3)))

    node.create_subscription(JointState, 'joint_states', relay, SENSOR_QOS, raw=True)
    executor = EventsExecutor(context=node.context)
    executor.add_node(node)
    try:
        while node.context.ok():
            executor.spin_once(timeout_sec=0.2)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
