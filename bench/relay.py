"""Trivial relay nodes for bench_node.py: the baselines the monitor's cost is compared with.

The same rclpy machinery as the monitor (EventsExecutor ``spin_once`` loop, raw
subscriptions, hand CDR decode/encode), doing no work:

* ``relay.py``: JointState in, one PointStamped (same stamp) out (issue 11's baseline);
* ``relay.py --same-io CONTACT...``: the monitor's inputs (``joint_states``, ``odom``, each
  contact's ``wrench``, all decoded) and outputs (every topic the monitor publishes per
  sample, ``support_polygon`` last, each a pre-serialized message with the joint state's
  stamp written in), published as the monitor publishes them: on the topics that have a
  subscriber, looked up every 20 ms (``--every-topic``: on all of them). What rclpy and
  DDS cost for the monitor's traffic alone.
"""

from __future__ import annotations

import argparse
import struct
import time

import numpy as np
import rclpy
from geometry_msgs.msg import (
    PointStamped,
    PolygonStamped,
    Vector3Stamped,
    WrenchStamped,
)
from nav_msgs.msg import Odometry
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from sensor_msgs.msg import JointState

from stability_monitor.io.cdr import (
    JointStateDecoder,
    StampedEncoder,
    decode_odometry,
    decode_wrench_stamped,
)
from stability_monitor.outputs import POLYGON_TOPIC, streams
from stability_monitor.quantities import POINT, VECTOR, WRENCH
from stability_monitor.ros.qos import SENSOR_QOS, STREAM_QOS

_STAMP = struct.Struct('<iI')


def _same_io(node: rclpy.node.Node, contacts: list[str], every_topic: bool) -> None:
    """The monitor's subscriptions and per-sample publications, without its work."""
    decode = JointStateDecoder()
    encoder = StampedEncoder('world')
    types = {POINT: (PointStamped, 3), VECTOR: (Vector3Stamped, 3), WRENCH: (WrenchStamped, 6)}
    outputs = []
    for stream in streams(contacts):
        kind, count = types[stream.msgtype]
        template = bytearray(encoder.records(np.zeros(1, dtype=np.int64),
                                             np.zeros((1, count)))[0].tobytes())
        outputs.append((node.create_publisher(kind, f'~/{stream.topic}', STREAM_QOS),
                        template))
    square = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.1, 0.1, 0.0], [0.0, 0.1, 0.0]])
    polygon = bytearray(encoder.polygon(0, square))
    outputs.append((node.create_publisher(PolygonStamped, f'~/{POLYGON_TOPIC}', STREAM_QOS),
                    polygon))

    live = list(outputs)
    next_check = [0]

    def joints(raw: bytes) -> None:
        sample = decode(raw)
        now = time.monotonic_ns()
        if not every_topic and now >= next_check[0]:
            next_check[0] = now + 20_000_000
            live[:] = [(p, m) for p, m in outputs if p.get_subscription_count()]
        stamp = _STAMP.pack(sample.stamp_ns // 1_000_000_000, sample.stamp_ns % 1_000_000_000)
        for publisher, message in live:
            message[4:12] = stamp
            publisher.publish(bytes(message))

    node.create_subscription(JointState, 'joint_states', joints, SENSOR_QOS, raw=True)
    node.create_subscription(Odometry, 'odom', decode_odometry, SENSOR_QOS, raw=True)
    for contact in contacts:
        node.create_subscription(WrenchStamped, f'{contact}/wrench', decode_wrench_stamped,
                                 SENSOR_QOS, raw=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--same-io', nargs='+', metavar='CONTACT',
                        help="the monitor's inputs and outputs for these contacts")
    parser.add_argument('--every-topic', action='store_true',
                        help='with --same-io: publish every output, subscribed or not')
    args = parser.parse_args()
    rclpy.init()
    node = rclpy.create_node('relay_io' if args.same_io else 'relay')
    if args.same_io:
        _same_io(node, args.same_io, args.every_topic)
    else:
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
