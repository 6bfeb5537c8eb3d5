"""``stability-monitor demo``: the simulated humanoid through the live monitor.

MuJoCo runs the project's humanoid through a scripted scenario and publishes what a robot
would (``joint_states``, ``odom``, the feet's wrenches) over ROS 2 on this host at 1 kHz of
simulated time, paced to real time; ``stability_monitor_node`` runs in its own process as
it would beside a robot; a terminal view shows its outputs live. At the end the inputs are
analysed offline and ``demo_out/`` holds the input bag, the analysis (CSV, plot) and one
MCAP with inputs and outputs for Foxglove.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .analyze import NODE_NAMESPACE, analyze
from .core.params import load_params
from .io import messages
from .io.bag import STRING, TYPESTORE
from .io.cdr import decode_triple
from .io.writer import McapWriter
from .quantities import POINTS, by_name
from .resources import share_path
from .sim.humanoid import HumanoidSim
from .sim.record import STAMP_OFFSET_NS, Sent, input_topics, run
from .sim.scenario import Scenario

SENSORS = {'left_foot': 'left_ft_sensor_link', 'right_foot': 'right_ft_sensor_link'}
#: The view's margins: every ground point's (topic, label).
VIEW_POINTS = tuple((p.topic, p.label) for p in POINTS)
#: The view's vectors: recovery suggestions and disturbances (topic, label, scale, unit).
RECOVERY = (*((q.topic, q.label, 1000.0 if q.unit == 'm' else 1.0,
               'mm' if q.unit == 'm' else q.unit.replace('^2', '²'))
              for q in (by_name(n) for n in ('step', 'com_shift', 'com_acceleration'))),
            ('external_wrench', 'external force (push)', 1.0, 'N'),
            ('fri/unbalanced_moment', 'FRI unbalanced moment', 1.0, 'N m'))


@dataclass
class LiveState:
    """What the view shows, updated by the subscription callbacks."""

    margins: dict[str, float] = field(default_factory=dict)
    recovery: dict[str, np.ndarray] = field(default_factory=dict)
    diagnostic: tuple[int, str] = (0, 'waiting for the monitor')
    received: int = 0
    phase: str = ''
    sim_time: float = 0.0
    factor: float = 0.0
    worst: dict[str, float] = field(default_factory=dict)


def _view(state: LiveState, scenario: str) -> Any:
    from rich.console import Group
    from rich.table import Table
    from rich.text import Text

    header = Text.assemble(
        ('stability_monitor demo  ', 'bold'), (f'{scenario}: ', ''),
        (f'{state.phase or "-"}  ', 'bold cyan'),
        f't = {state.sim_time:5.2f} s  x{state.factor:4.2f} real time')
    margins = Table(title='signed margins [mm] (positive: inside the support polygon)',
                    expand=True)
    margins.add_column('point')
    margins.add_column('margin [mm]', justify='right')
    margins.add_column('', ratio=1)
    margins.add_column('worst [mm]', justify='right')
    for key, label in VIEW_POINTS:
        value = state.margins.get(key)
        if value is None:
            margins.add_row(label, '-', Text('undefined now', style='dim'),
                            _mm(state.worst.get(key)))
            continue
        width = 30
        filled = int(min(abs(value) / 0.15, 1.0) * width)
        bar = Text(('█' * filled).ljust(width), style='green' if value >= 0 else 'bold red')
        margins.add_row(label, _mm(value), bar, _mm(state.worst.get(key)))
    recovery = Table(title='recovery suggestions (ZRAM paper §V) and disturbances',
                     expand=True)
    recovery.add_column('strategy')
    recovery.add_column('x', justify='right')
    recovery.add_column('y', justify='right')
    recovery.add_column('z', justify='right')
    for key, label, scale, unit in RECOVERY:
        vector = state.recovery.get(key)
        if vector is None:
            recovery.add_row(label, '-', '-', '-')
        else:
            recovery.add_row(f'{label} [{unit}]', *(f'{v * scale:+8.1f}' for v in vector))
    level, message = state.diagnostic
    style = ('green', 'yellow', 'bold red', 'red')[min(level, 3)]
    status = Text.assemble(('diagnostics: ', 'bold'),
                           (('OK', 'WARN', 'ERROR', 'STALE')[min(level, 3)] + '  ', style),
                           message[:200])
    return Group(header, margins, recovery, status)


def _mm(value: float | None) -> str:
    """A margin [m] as mm for the view; beyond 10 m (a fall) it is shown as a bound."""
    if value is None:
        return '-'
    if abs(value) >= 10.0:
        return '< -10 m' if value < 0 else '> 10 m'
    return f'{value * 1000:+7.1f}'


class _Monitoring:
    """The demo's ROS side: publishers of the robot's topics, subscriptions for the view."""

    def __init__(self, params: Any, state: LiveState) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import Vector3Stamped, WrenchStamped
        from nav_msgs.msg import Odometry
        from sensor_msgs.msg import JointState

        from .ros.qos import STREAM_QOS
        from .ros.spinner import BackgroundSpinner

        rclpy.init()
        self.node = rclpy.create_node('stability_monitor_demo')
        self.state = state
        self.joints = self.node.create_publisher(JointState, params.joint_states_topic,
                                                 STREAM_QOS)
        self.odom = self.node.create_publisher(Odometry, params.base.odometry_topic,
                                               STREAM_QOS)
        self.wrenches = {c.name: self.node.create_publisher(WrenchStamped, c.wrench_topic,
                                                            STREAM_QOS)
                         for c in params.contacts}
        for key, _ in VIEW_POINTS:
            self.node.create_subscription(
                Vector3Stamped, f'{NODE_NAMESPACE}/{key}/margin',
                lambda raw, k=key: self._margin(k, raw), STREAM_QOS, raw=True)
        for key, *_ in RECOVERY:
            self.node.create_subscription(
                WrenchStamped if key == 'external_wrench' else Vector3Stamped,
                f'{NODE_NAMESPACE}/{key}',
                lambda raw, k=key: self.state.recovery.__setitem__(k, decode_triple(
                    raw, 6 if k == 'external_wrench' else 3)[:3]),
                STREAM_QOS, raw=True)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._diagnostics, 10)
        self.spinner = BackgroundSpinner(self.node)

    def _margin(self, key: str, raw: bytes) -> None:
        value = float(decode_triple(raw)[2])
        self.state.margins[key] = value
        self.state.worst[key] = min(self.state.worst.get(key, np.inf), value)
        self.state.received += 1

    def _diagnostics(self, msg: Any) -> None:
        for status in msg.status:
            if status.name.startswith('stability_monitor'):
                self.state.diagnostic = (status.level[0] if isinstance(status.level, bytes)
                                         else int(status.level), status.message)

    def monitor_ready(self) -> bool:
        return self.joints.get_subscription_count() > 0 and self.node.count_publishers(
            f'{NODE_NAMESPACE}/cop/margin') > 0

    def close(self) -> None:
        import rclpy
        self.spinner.close()
        self.node.destroy_node()
        rclpy.try_shutdown()


def _merge(inputs: Path, outputs: Path, target: Path) -> None:
    """One MCAP with the input bag's and the output bag's messages, in log order."""
    import heapq

    from mcap.reader import make_reader
    from rosbags.highlevel import AnyReader


    def input_messages() -> Any:
        with AnyReader([inputs], default_typestore=TYPESTORE) as reader:
            for connection, log_time, raw in reader.messages():
                yield log_time, connection.topic, connection.msgtype, bytes(raw)

    def output_messages() -> Any:
        with outputs.open('rb') as stream:
            for schema, channel, message in make_reader(stream).iter_messages():
                yield message.log_time, channel.topic, schema.name, message.data

    with McapWriter(target, metadata=False) as writer:
        for log_time, topic, msgtype, data in heapq.merge(input_messages(), output_messages(),
                                                          key=lambda m: m[0]):
            writer.write(topic, msgtype, log_time, data)


def run_demo(out: Path, *, scenario_name: str = 'full', duration: float | None = None,
             factor: float = 1.0, viewer: bool = False, live: bool | None = None) -> int:
    """Run the live demo; returns the process exit code."""
    from rich.console import Console

    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    os.environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    console = Console(stderr=False, soft_wrap=True)
    live = console.is_terminal if live is None else live
    config = share_path('config', 'sm_humanoid.yaml')
    params = load_params(config)
    out.mkdir(parents=True, exist_ok=True)
    bag = out / 'input_bag'
    if bag.exists():
        shutil.rmtree(bag)
    sim = HumanoidSim(Path(params.robot_description_file), params, sensor_frames=SENSORS)
    scenario = Scenario(scenario_name, sim.joint_names)
    duration = duration or scenario.duration
    state = LiveState()
    started = time.perf_counter()

    node = subprocess.Popen(
        [sys.executable, '-m', 'stability_monitor.ros.node', '--ros-args', '--params-file',
         str(config)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    ros = _Monitoring(params, state)
    viewer_handle = None
    interrupted = False
    try:
        deadline = time.monotonic() + 30.0
        while not ros.monitor_ready() and time.monotonic() < deadline:
            if node.poll() is not None:
                raise RuntimeError('the monitor node exited:\n' + (node.stdout.read()
                                                                 if node.stdout else ''))
            time.sleep(0.05)
        time.sleep(0.5)
        if viewer:
            if not os.environ.get('DISPLAY') and sys.platform.startswith('linux'):
                console.print('--viewer: no display here (DISPLAY is not set); headless')
            else:
                import mujoco.viewer
                viewer_handle = mujoco.viewer.launch_passive(sim.mj, sim.data)
        console.print(f'demo: scenario {scenario_name!r}, {duration:.1f} s of simulated '
                      f'time at 1 kHz, x{factor:g} real time; monitor node pid {node.pid}')
        bag.mkdir(parents=True, exist_ok=True)
        # zstd chunks (Foxglove opens it), offered QoS recorded (robot_description latched)
        with McapWriter(bag / 'input_bag.mcap') as writer:
            writer.write('/robot_description', STRING, STAMP_OFFSET_NS, messages.string(
                Path(params.robot_description_file).read_text()))
            interrupted = _simulate(sim, scenario, duration, factor, params, ros, writer,
                                    input_topics(params), state, console, live,
                                    scenario_name, viewer_handle)
        time.sleep(1.0)  # the monitor's last outputs
    finally:
        if viewer_handle is not None:
            viewer_handle.close()
        ros.close()
        node.send_signal(signal.SIGINT)
        try:
            node.wait(timeout=15)
        except subprocess.TimeoutExpired:
            node.kill()
    console.print(f'simulated {state.sim_time:.1f} s at x{state.factor:.2f} real time; the '
                  f'view received {state.received} margin messages; analysing the recorded '
                  'inputs offline ...')
    summary = analyze(bag, params, out_dir=out)
    _merge(bag, out / 'stability.mcap', out / 'demo.mcap')
    console.print(f'\ndone in {time.perf_counter() - started:.1f} s. In {out}/:')
    console.print('  demo.mcap        inputs and outputs, open in Foxglove '
                  '(https://app.foxglove.dev, "Open local file")')
    console.print('  input_bag/       the inputs as a rosbag2 (replay: stability-monitor '
                  f'play {bag})')
    console.print('  stability.csv    every criterion per sample')
    console.print('  stability.png    trajectories over the feet, margins, Hdot_G')
    console.print('  stability.mcap   the outputs alone')
    for reason, count in summary.problems.most_common(4):
        console.print(f'  {count:6d} samples: {reason}')
    return 130 if interrupted else 0


def _simulate(sim: HumanoidSim, scenario: Scenario, duration: float, factor: float,
              params: Any, ros: _Monitoring, writer: Any, conns: dict[str, Any],
              state: LiveState, console: Any, live: bool, name: str,
              viewer_handle: Any) -> bool:
    """The paced simulation loop; returns True when interrupted with Ctrl-C."""
    from rich.live import Live

    publishers = {'joints': ros.joints, 'odometry': ros.odom, **ros.wrenches}
    wall = time.perf_counter()
    last_phase = ''
    display = Live(_view(state, name), console=console, refresh_per_second=8,
                   transient=False) if live else None
    try:
        if display is not None:
            display.start()
        k = 0
        for item in run(sim, scenario, params, duration=duration, truth=False):
            if isinstance(item, Sent):
                key = item.contact or item.kind
                publishers[key].publish(item.data)
                writer.write(*conns[key], item.log_time_ns, item.data)
                continue
            t = item.time
            state.phase, state.sim_time = item.phase, t
            elapsed = time.perf_counter() - wall
            state.factor = (t + 1e-3) / elapsed if elapsed > 0 else 0.0
            if item.phase != last_phase:
                last_phase = item.phase
                if display is None:
                    console.print(f'  t = {t:5.2f} s  phase: {item.phase}')
            if display is not None and k % 100 == 0:
                display.update(_view(state, name))
            if viewer_handle is not None and k % 16 == 0:
                viewer_handle.sync()
            target = wall + (k + 1) * 1e-3 / factor
            remaining = target - time.perf_counter()
            if remaining > 0:
                time.sleep(remaining)
            k += 1
    except KeyboardInterrupt:
        console.print('interrupted: writing what was recorded')
        return True
    finally:
        if display is not None:
            display.update(_view(state, name))
            display.stop()
    return False
