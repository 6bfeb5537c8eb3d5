"""The FRI paper's Fig. 4 examples: an inverted pendulum on a massless foot.

A point-like bob of mass m on a rod of length l, hinged at an ankle at height h above a
massless foot whose sole spans x in [-0.05, 0.15] m. With the pendulum angle phi from the
vertical (about +y), the bob is at x = l sin(phi), z = h + l cos(phi) and its acceleration
is a = l phî (cos, -sin) - l phi'^2 (sin, cos). The FRI point of the foot at rest follows
from the moment balance of the bob alone (foot massless, FRI paper Eq. 8):
x_F = x - z a_x / (a_z + g) - I phî / (m (a_z + g)), with I the bob's own inertia.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq

from results import update
from stability_monitor.core import (
    JointStateSample,
    OdometrySample,
    RobotModel,
    Sample,
    StabilityMonitor,
    WrenchSample,
    params_from_flat,
)

MASS, LENGTH, ANKLE_HEIGHT, RADIUS, G = 10.0, 1.0, 0.1, 0.02, 9.81
INERTIA = 0.4 * MASS * RADIUS**2

PENDULUM_URDF = f"""<?xml version="1.0"?>
<robot name="fri_pendulum">
  <link name="foot"/>
  <joint name="sole_joint" type="fixed"><parent link="foot"/><child link="sole"/>
    <origin xyz="0 0 0"/></joint>
  <link name="sole"/>
  <joint name="ankle" type="revolute"><parent link="foot"/><child link="rod"/>
    <origin xyz="0 0 {ANKLE_HEIGHT}"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="1000" velocity="50"/></joint>
  <link name="rod">
    <inertial><origin xyz="0 0 {LENGTH}"/><mass value="{MASS}"/>
      <inertia ixx="{INERTIA}" ixy="0" ixz="0" iyy="{INERTIA}" iyz="0" izz="{INERTIA}"/>
    </inertial>
  </link>
</robot>
"""


def _monitor() -> StabilityMonitor:
    params = params_from_flat({
        'base.frame': 'foot', 'contacts': ['foot'], 'foot.frame': 'sole',
        'foot.wrench_topic': 'foot/wrench',
        'foot.sole_vertices': [0.15, 0.05, -0.05, 0.05, -0.05, -0.05, 0.15, -0.05],
        'foot.contact_force_threshold': 5.0, 'gravity': G})
    return StabilityMonitor(RobotModel(PENDULUM_URDF), params)


def _analytic_fri(phi: float, rate: float, accel: float) -> float:
    x = LENGTH * np.sin(phi)
    z = ANKLE_HEIGHT + LENGTH * np.cos(phi)
    ax = LENGTH * accel * np.cos(phi) - LENGTH * rate**2 * np.sin(phi)
    az = -LENGTH * accel * np.sin(phi) - LENGTH * rate**2 * np.cos(phi)
    return float(x - z * ax / (az + G) - INERTIA * accel / (MASS * (az + G)))


def _run(phi0: float, rate0: float, accel: float, steps: int = 5):
    """Drive update() with a constant-acceleration swing; return the last result and state."""
    monitor = _monitor()
    odometry = OdometrySample(0, np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]), np.zeros(3),
                              np.zeros(3))
    result, phi, rate = None, phi0, rate0
    for k in range(steps):
        t = k * 1e-3
        phi = phi0 + rate0 * t + 0.5 * accel * t * t
        rate = rate0 + accel * t
        stamp = 1_000_000 * k
        wrench = WrenchSample(stamp, 'sole', np.array([0.0, 0.0, MASS * G]), np.zeros(3))
        result = update(monitor, Sample(
            JointStateSample(stamp, ('ankle',), np.array([phi]), np.array([rate])),
            OdometrySample(stamp, odometry.position_in_world, odometry.orientation_in_world,
                           odometry.linear_velocity_in_base, odometry.angular_velocity_in_base),
            {'foot': wrench}))
    assert result is not None
    return result, phi, rate


def test_fig4_bottom_upright_pendulum_rotates_the_foot() -> None:
    """Upright pendulum, GCoM inside, ankle torque m l² phî: F outside at (l phî / g)(l + h)."""
    accel = 3.0
    result, phi, rate = _run(0.0, 0.0, accel, steps=2)
    assert abs(phi) < 1e-5
    paper = -(LENGTH * accel / G) * (LENGTH + ANKLE_HEIGHT)  # behind the ankle
    assert result.fri[0] == pytest.approx(_analytic_fri(phi, rate, accel), abs=1e-6)
    # The paper's point-mass value, up to the bob's own inertia and the tiny swing.
    assert result.fri[0] == pytest.approx(paper, abs=INERTIA * accel / (MASS * G) + 1e-3)
    assert result.margins['gcom'] > 0.0
    assert result.margins['fri'] < 0.0


def test_fig4_top_leaning_pendulum_held_by_the_ankle() -> None:
    """GCoM outside the sole, but the forward acceleration shifts the FRI point back inside."""
    phi = 0.3  # bob at x = 0.296 m, beyond the toe at 0.15 m
    target = 0.05
    # The acceleration that puts F at `target` (the forward push of the ankle).
    accel = brentq(lambda x: _analytic_fri(phi, 0.0, x) - target, 0.0, 10.0)
    result, phi_last, rate_last = _run(phi, 0.0, accel, steps=4)
    assert result.fri[0] == pytest.approx(_analytic_fri(phi_last, rate_last, accel), abs=1e-6)
    assert result.fri[0] == pytest.approx(target, abs=5e-3)
    assert result.margins['gcom'] < 0.0
    assert result.margins['fri'] > 0.0


@pytest.mark.parametrize(('phi', 'rate', 'accel'),
                         [(0.2, 0.5, -2.0), (-0.4, 1.5, 4.0), (0.05, -2.0, 0.3)])
def test_fri_of_a_swinging_pendulum(phi: float, rate: float, accel: float) -> None:
    result, phi_last, rate_last = _run(phi, rate, accel)
    assert result.fri[0] == pytest.approx(_analytic_fri(phi_last, rate_last, accel), abs=1e-6)
    assert result.fri[1] == pytest.approx(0.0, abs=1e-12)
