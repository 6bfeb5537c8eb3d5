"""The node's own Python work per sample, without DDS, next to another tree's.

Not a test. ``bench_node.py`` measures the node as a process among others (DDS threads,
a driver, a machine whose load varies by 20-40 %); this measures what the node's code
costs alone: one process builds the node (rclpy, publishers with no subscriber), feeds
its callbacks the raw messages of an 8 s, 1 kHz bag (``bench_analyze.py``'s, cached) in
log order, and every row is computed and published when its inputs have come, as a node
that keeps up does (``node.keeping_up`` forced true: fed faster than real time, the node
would take the rows for a backlog and compute them together). It reports the CPU time a
sample, the fastest of ``--rounds`` passes over the bag. The wrench and odometry
messages go to their callbacks directly: the node's own takes from those subscriptions
(at each joint state) find them empty, and the wake-ups they save live are not seen.

The node publishes only the outputs that have a subscriber: none by default (its
computation alone); ``--subscribe support_polygon com ...`` subscribes to those (in this
process, another rclpy context: what reaching the subscriber costs here is counted too).
An older tree that publishes every output to no one shows what those cost.

Run: ``python bench/bench_node_callbacks.py [--robot talos|humanoid] [--rounds 3]
[--subscribe TOPIC ...]``; with ``--against TREE`` the two trees alternate (each pass in
a fresh process).
DDS stays on this host (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / 'bench'))

from bench_analyze import humanoid_bag, talos_bag, talos_urdf  # noqa: E402


def _bag_and_params(robot: str, cache: Path) -> tuple[Path, Path]:
    """The cached 8 s bag of ``robot`` and a parameter file naming its URDF."""
    import yaml

    cache.mkdir(parents=True, exist_ok=True)
    if robot == 'talos':
        urdf = talos_urdf()
        if urdf is None:
            raise SystemExit('Talos needs example-robot-data (pip install example-robot-data)')
        bag = cache / 'talos_8s'
        if not bag.exists():
            talos_bag(bag, urdf, 8.0)
        config = ROOT / 'config' / 'talos.yaml'
    else:
        urdf = ROOT / 'urdf' / 'sm_humanoid.urdf'
        bag = cache / 'sm_humanoid_8s'
        if not bag.exists():
            humanoid_bag(bag, 8.0)
        config = ROOT / 'config' / 'sm_humanoid.yaml'
    document = yaml.safe_load(config.read_text())
    document['stability_monitor']['ros__parameters']['robot_description_file'] = str(urdf)
    params = Path(tempfile.mkdtemp()) / 'params.yaml'
    params.write_text(yaml.safe_dump(document))
    return bag, params


def _subscribe(node: Any, topics: list[str]) -> Any:
    """A node of its own rclpy context subscribed to ``topics`` of the monitor ``node``
    (names relative to its namespace), once each is matched."""
    import rclpy
    from rclpy.qos import HistoryPolicy, QoSProfile

    publishers = {pub.topic_name: pub for pub in (*(p for _, p in node._outputs),
                                                  node._polygon_pub, node._markers_pub)}
    wanted = [publishers[f'{node.get_fully_qualified_name()}/{topic}'] for topic in topics]
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=int(os.environ['ROS_DOMAIN_ID']))
    reader = rclpy.create_node('bench_reader', context=context)
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10)
    for pub in wanted:
        reader.create_subscription(pub.msg_type, pub.topic_name, lambda _: None, qos,
                                   raw=True)
    deadline = time.monotonic() + 20
    while (any(pub.get_subscription_count() == 0 for pub in wanted)
           and time.monotonic() < deadline):
        time.sleep(0.02)
    return reader


def measure(bag: Path, params_file: Path, passes: int,
            subscribe: list[str] | None = None) -> float:
    """CPU µs a sample of this process's tree (the fastest of ``passes``)."""
    os.environ.update({'ROS_DOMAIN_ID': str(140 + os.getpid() % 40),
                       'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'})
    import rclpy

    from stability_monitor.core import load_params
    from stability_monitor.io.bag import InputBag, absolute
    from stability_monitor.ros import node as node_module

    node_module.keeping_up = lambda handed, newest: True  # type: ignore[assignment]
    params = load_params(params_file)
    rclpy.init(args=['--ros-args', '--params-file', str(params_file),
                     '--log-level', 'warn'])
    try:
        node = node_module.StabilityMonitorNode()
        reader = _subscribe(node, subscribe or [])
        joints = absolute(params.joint_states_topic)
        odometry = absolute(params.base.odometry_topic)
        wrenches = {absolute(c.wrench_topic): c.name for c in params.contacts}
        with InputBag(bag, params) as source:
            messages = [(topic, bytes(raw)) for topic, _, _, raw in source.source.messages(
                {joints, odometry, *wrenches})]
        samples = sum(topic == joints for topic, _ in messages)
        best = float('inf')
        for _ in range(passes):  # the bag again: a time jump back, the node restarts
            start = time.process_time()
            for topic, raw in messages:
                if topic == joints:
                    node._on_joints(raw)
                elif topic == odometry:
                    node._on_odometry(raw)
                else:
                    node._on_wrench(wrenches[topic], raw)
            node.flush()
            best = min(best, time.process_time() - start)
        node.destroy_node()
        reader.destroy_node()
        rclpy.try_shutdown(context=reader.context)
    finally:
        rclpy.try_shutdown()
    return best / samples * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--robot', choices=('talos', 'humanoid'), default='talos')
    parser.add_argument('--cache', type=Path, default=ROOT / 'bench' / '.cache')
    parser.add_argument('--rounds', type=int, default=3)
    parser.add_argument('--against', type=Path, metavar='TREE',
                        help='another tree of the project: the two alternate, --rounds times')
    parser.add_argument('--subscribe', nargs='*', default=[], metavar='TOPIC',
                        help="outputs subscribed to (relative to the node's namespace)")
    parser.add_argument('--measure', nargs=2, metavar=('BAG', 'PARAMS'),
                        help=argparse.SUPPRESS)  # one tree's pass, in its own process
    args = parser.parse_args()
    if args.measure is not None:
        print(measure(Path(args.measure[0]), Path(args.measure[1]), 2, args.subscribe))
        return
    bag, params = _bag_and_params(args.robot, args.cache)
    trees = [('this tree', ROOT)] + ([] if args.against is None
                                      else [(str(args.against), args.against.resolve())])
    print(f"{args.robot}, {bag.name}: the node's CPU a sample, its callbacks fed the bag, "
          'each row published at once, subscribed: '
          f"{', '.join(args.subscribe) or 'none'}")
    results: dict[str, list[float]] = {}
    for _ in range(args.rounds):
        for label, tree in trees:
            # PYTHONSAFEPATH: not the working directory's copy of the package first.
            env = {**os.environ, 'PYTHONPATH': str(tree), 'PYTHONSAFEPATH': '1'}
            done = subprocess.run([sys.executable, __file__, '--measure', str(bag),
                                   str(params), '--subscribe', *args.subscribe],
                                  capture_output=True, text=True, env=env, check=True)
            value = float(done.stdout.split()[-1])
            results.setdefault(label, []).append(value)
            print(f'  {label}: {value:.1f} µs', flush=True)
    for label, values in results.items():
        print(f'{label}: fastest {min(values):.1f} µs a sample, '
              f'median {sorted(values)[len(values) // 2]:.1f}')


if __name__ == '__main__':
    main()
