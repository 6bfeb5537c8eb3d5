"""Benchmark the live node at 500, 1000 and 2000 Hz next to a trivial relay node.

Not a test. A driver (this process) publishes joint_states of a 30+ joint humanoid (Talos
from example-robot-data when installed, else the project's 23-joint robot), two foot
wrenches and odometry at each rate for ``--seconds``; it subscribes to the tick's last
output (``~/support_polygon`` for the monitor and the same-I/O relay, ``~/point`` for the
relay; ``relay.py`` has both relays) and reports:

* processed rate and drops (outputs received vs inputs sent);
* end-to-end latency p50 / p99: input publish -> that tick's last output received;
* node CPU (user + system time of the node process over the window, in cores);
* node memory: its resident set at the end of the window and its peak (VmRSS, VmHWM).

The monitor runs twice per rate: with each tick's joint state published last (after the
wrenches and odometry) and first (before them, as ros2_control does with the
joint_state_broadcaster listed first). Latency is timed from the joint state's publish:
with the joint state first it includes the node waiting for the tick's other inputs,
which the stamp pairing adds (at most ``sync_timeout``).

All DDS traffic stays on this host (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``).
Run: ``python bench/bench_node.py [--seconds 30] [--rates 500 1000 2000]``; with
``--against TREE [--rounds 3]`` the monitor of this tree and of another one (a git
worktree of an older commit) run in turn instead, the comparison this machine's drift
allows.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
import yaml

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / 'bench'))

from bench_analyze import talos_urdf  # noqa: E402

DOMAIN = str(140 + os.getpid() % 40)
os.environ.update({'ROS_DOMAIN_ID': DOMAIN, 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
                   'RMW_IMPLEMENTATION': 'rmw_fastrtps_cpp'})

import rclpy  # noqa: E402
from geometry_msgs.msg import PointStamped, PolygonStamped, WrenchStamped  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from stability_monitor.core import RobotModel  # noqa: E402
from stability_monitor.io import messages  # noqa: E402
from stability_monitor.ros.qos import STREAM_QOS as QOS  # noqa: E402
from stability_monitor.ros.spinner import BackgroundSpinner  # noqa: E402


def _cpu_seconds(pid: int) -> float:
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def _memory_mib(pid: int) -> tuple[float, float]:
    """(resident, peak resident) memory of a process [MiB]."""
    fields = dict(line.split(':', 1) for line in
                  Path(f'/proc/{pid}/status').read_text().splitlines() if ':' in line)

    def mib(key: str) -> float:
        return int(fields[key].split()[0]) / 1024  # kB

    return mib('VmRSS'), mib('VmHWM')


def robot_setup() -> tuple[str, Path, Path, tuple[str, str]]:
    """(name, URDF, params file, wrench frames) of the benchmarked robot."""
    urdf = talos_urdf()
    if urdf is not None:
        document = yaml.safe_load((ROOT / 'config' / 'talos.yaml').read_text())
        frames = ('leg_left_6_link', 'leg_right_6_link')
        name = 'Talos'
    else:
        urdf = ROOT / 'urdf' / 'sm_humanoid.urdf'
        document = yaml.safe_load((ROOT / 'config' / 'sm_humanoid.yaml').read_text())
        frames = ('left_ft_sensor_link', 'right_ft_sensor_link')
        name = 'sm_humanoid'
    document['stability_monitor']['ros__parameters']['robot_description_file'] = str(urdf)
    params = Path(tempfile.mkdtemp()) / 'params.yaml'
    params.write_text(yaml.safe_dump(document))
    return name, urdf, params, frames


class Driver:
    """Publishes the inputs and times the outputs."""

    def __init__(self, urdf: Path, frames: tuple[str, str], output: str,
                 output_type: type) -> None:
        self.node = rclpy.create_node('bench_driver')
        self.robot = RobotModel(urdf)
        model, data = self.robot.model, self.robot.model.createData()
        q = pin.neutral(model)
        pin.framesForwardKinematics(model, data, q)
        self.lift = -min(data.oMf[model.getFrameId(f)].translation[2] for f in frames) + 0.1
        self.frames = frames
        self.joints = self.node.create_publisher(JointState, 'joint_states', QOS)
        self.odom = self.node.create_publisher(Odometry, 'odom', QOS)
        self.wrenches = [self.node.create_publisher(WrenchStamped, f'{side}_foot/wrench', QOS)
                         for side in ('left', 'right')]
        self.sent: dict[int, float] = {}
        self.latency: list[float] = []
        self.node.create_subscription(output_type, output, self._received, QOS, raw=True)
        self.spinner = BackgroundSpinner(self.node)

    def _received(self, raw: bytes) -> None:
        now = time.perf_counter()
        sec = int.from_bytes(raw[4:8], 'little', signed=True)
        nanosec = int.from_bytes(raw[8:12], 'little')
        sent = self.sent.pop(sec * 1_000_000_000 + nanosec, None)
        if sent is not None:
            self.latency.append(now - sent)

    def wait_for(self, topic: str, timeout: float = 30.0) -> None:
        deadline = time.monotonic() + timeout
        while self.node.count_publishers(topic) == 0 and time.monotonic() < deadline:
            time.sleep(0.05)
        while self.joints.get_subscription_count() == 0 and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(1.0)

    def run(self, rate: float, seconds: float, *, joints_first: bool = False) -> int:
        names = self.robot.joint_names
        n = len(names)
        rng = np.random.default_rng(1)
        amplitude, frequency = 0.05 * rng.random(n), 0.2 + rng.random(n)
        weight = self.robot.mass * 9.81 / 2
        period = 1.0 / rate
        start = time.perf_counter()
        count = int(rate * seconds)
        for k in range(count):
            deadline = start + k * period
            remaining = deadline - time.perf_counter()
            if remaining > 3e-4:
                time.sleep(remaining - 2e-4)  # sleeping releases the GIL to the receiver
            while time.perf_counter() < deadline:
                pass
            t = k * period
            stamp = 1_700_000_000_000_000_000 + round(t * 1e9)
            w = 2 * np.pi * frequency
            raw = messages.joint_state(stamp, names, amplitude * np.sin(w * t),
                                       amplitude * w * np.cos(w * t))
            if joints_first:
                self.sent[stamp] = time.perf_counter()
                self.joints.publish(raw)
            for publisher, frame in zip(self.wrenches, self.frames, strict=True):
                publisher.publish(messages.wrench_stamped(
                    stamp, frame, np.array([0.0, 0.0, weight]), np.zeros(3)))
            self.odom.publish(messages.odometry(
                stamp, 'world', 'base_link', np.array([0.0, 0.0, self.lift]),
                np.array([0.0, 0.0, 0.0, 1.0]), np.zeros(3), np.zeros(3)))
            if not joints_first:
                self.sent[stamp] = time.perf_counter()
                self.joints.publish(raw)
        time.sleep(1.0)
        return count

    def close(self) -> None:
        self.spinner.close()
        self.node.destroy_node()


def measure(kind: str, rate: float, seconds: float, urdf: Path, params: Path,
            frames: tuple[str, str], *, joints_first: bool = False,
            tree: Path | None = None) -> dict[str, float]:
    """One run of a node (``tree``: the monitor from that tree of the project)."""
    # PYTHONSAFEPATH: `-m` would put the working directory's tree first on sys.path;
    # without PYTHONPATH the monitor is this tree's (installed editable).
    env = {**os.environ, 'PYTHONSAFEPATH': '1'}
    if tree is not None:
        env['PYTHONPATH'] = str(tree)
    if kind == 'monitor':
        args = [sys.executable, '-m', 'stability_monitor.ros.node', '--ros-args',
                '--params-file', str(params)]
        output, output_type = '/stability_monitor/support_polygon', PolygonStamped
    elif kind == 'relay_io':
        document = yaml.safe_load(params.read_text())['stability_monitor']['ros__parameters']
        contacts = [c for c in document['contacts'] if isinstance(document[c], dict)]
        args = [sys.executable, str(ROOT / 'bench' / 'relay.py'), '--same-io', *contacts]
        output, output_type = '/relay_io/support_polygon', PolygonStamped
    else:
        args = [sys.executable, str(ROOT / 'bench' / 'relay.py')]
        output, output_type = '/relay/point', PointStamped
    process = subprocess.Popen(args, env=env, stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL)
    driver = Driver(urdf, frames, output, output_type)
    try:
        driver.wait_for(output)
        cpu_before, wall_before = _cpu_seconds(process.pid), time.perf_counter()
        sent = driver.run(rate, seconds, joints_first=joints_first)
        cpu = (_cpu_seconds(process.pid) - cpu_before) / (time.perf_counter() - wall_before)
        rss, peak = _memory_mib(process.pid)
    finally:
        process.send_signal(2)
        process.wait(timeout=20)
        driver.close()
    latency = np.array(driver.latency) * 1e3
    return {'sent': sent, 'received': len(latency), 'drops': sent - len(latency),
            'rate': len(latency) / seconds, 'p50': float(np.percentile(latency, 50))
            if len(latency) else float('nan'),
            'p99': float(np.percentile(latency, 99)) if len(latency) else float('nan'),
            'cpu': cpu, 'rss': rss, 'peak': peak}


def _row(label: str, rate: float, r: dict[str, float]) -> str:
    return (f'| {label} | {rate:.0f} | {r["rate"]:.0f} | {r["drops"]} '
            f'({r["drops"] / r["sent"] * 100:.1f} %) | {r["p50"]:.2f} | {r["p99"]:.2f} | '
            f'{r["cpu"]:.2f} | {r["rss"]:.0f} ({r["peak"]:.0f}) |')


def alternate(args: argparse.Namespace, urdf: Path, params: Path,
              frames: tuple[str, str]) -> None:
    """The monitor of this tree and of ``args.against`` in turn, both input orders: the
    machine's drift over minutes (20-40 % here) hits both alike."""
    trees = {'this tree': ROOT, str(args.against): args.against.resolve()}
    for rate in args.rates:
        for first in (False, True):
            for _ in range(args.rounds):
                for label, tree in trees.items():
                    r = measure('monitor', rate, args.seconds, urdf, params, frames,
                                joints_first=first, tree=tree)
                    order = 'first' if first else 'last'
                    print(_row(f'monitor ({label}), joint state {order}', rate, r),
                          flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=30.0)
    parser.add_argument('--rates', type=float, nargs='+', default=[500.0, 1000.0, 2000.0])
    parser.add_argument('--against', type=Path, metavar='TREE',
                        help='another tree of the project (git worktree or archive): its '
                        'monitor and this one run in turn, --rounds times, instead')
    parser.add_argument('--rounds', type=int, default=3)
    args = parser.parse_args()
    name, urdf, params, frames = robot_setup()
    sys.setswitchinterval(1e-4)  # let the receiving thread in promptly
    rclpy.init()
    try:
        print(f'robot: {name} ({len(RobotModel(urdf).joint_names)} joints); '
              f'{args.seconds:.0f} s per rate; ROS_DOMAIN_ID={DOMAIN}, localhost only')
        print('| node | rate [Hz] | processed [Hz] | drops | latency p50 [ms] | '
              'p99 [ms] | node CPU [cores] | node RSS (peak) [MiB] |\n'
              '|---|---|---|---|---|---|---|---|')
        if args.against is not None:
            alternate(args, urdf, params, frames)
            return
        for rate in args.rates:
            for kind, first in (('relay', False), ('relay_io', False), ('monitor', False),
                                ('monitor', True)):
                r = measure(kind, rate, args.seconds, urdf, params, frames,
                            joints_first=first)
                label = {'relay': 'relay', 'relay_io': "relay, the monitor's inputs and "
                         'published outputs'}.get(kind, f'{kind}, joint state '
                                              f'{"first" if first else "last"}')
                print(_row(label, rate, r), flush=True)
    finally:
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
