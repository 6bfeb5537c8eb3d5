"""Scripted motions for the simulated humanoid: joint targets and pushes over time.

Every target is a smooth (cosine-ramped) offset from the standing posture, so joint
accelerations stay finite except at the deliberate push and tip.

Leg kinematics used below (x forward, y left, z up): tilting both legs by ``theta`` about
x with the feet flat and the pelvis level needs ``hip_roll = -theta``, ``ankle_roll =
+theta`` and moves the pelvis by ``L sin(theta)`` to the left (``L`` ankle-to-hip length);
leaning a shin forward by ``phi`` with the foot flat needs ``ankle_pitch -= phi``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from .humanoid import STANDING

SCENARIOS = ('stand', 'sway', 'single_support', 'tip', 'push', 'slide', 'full')


def _ramp(t: float, start: float, duration: float) -> float:
    """0 before ``start``, 1 after ``start + duration``, a cosine step in between."""
    if t <= start:
        return 0.0
    if t >= start + duration:
        return 1.0
    return 0.5 - 0.5 * float(np.cos(np.pi * (t - start) / duration))


@dataclass(frozen=True)
class Command:
    """Targets at one instant.

    Attributes:
        targets: Joint targets [rad], in the simulator's joint order.
        push: Force on the torso [N], world axes.
        phase: Name of the current phase.
        hand: Force on the hand contact [N], world axes (see ``HumanoidSim(hand=...)``).
    """

    targets: np.ndarray
    push: np.ndarray
    phase: str
    hand: np.ndarray = field(default_factory=lambda: np.zeros(3))


class Scenario:
    """A named motion script.

    ``full`` (8 s): stand, sway (front/back and side to side), shift onto the left foot,
    lift the right foot, hold single support, lean forward on the stance ankle until the
    foot tips over its toe. ``push``: stand, then a 0.15 s lateral push on the torso.
    ``slide``: stand, then a forward push on the torso growing by ``push_force`` per second
    from 1 s (on a slippery floor the feet slide before the robot tips). The others are
    the first phases of ``full`` alone; with ``hand_force``, the single-support hold
    (5.3-5.9 s, ramped in and out over 0.15 s) has an upward force on the hand contact
    (phase ``hand push``).

    Args:
        name: One of :data:`SCENARIOS`.
        joint_names: The simulator's joint order.
        shift_angle: Leg roll that moves the CoM over one foot [rad].
        push_force: Magnitude of the push [N] (``slide``: its growth [N/s]).
        hand_force: Upward force on the hand during the single-support hold [N].
    """

    def __init__(self, name: str, joint_names: Sequence[str], *, shift_angle: float = 0.17,
                 push_force: float = 180.0, hand_force: float = 0.0) -> None:
        if name not in SCENARIOS:
            raise ValueError(f'unknown scenario {name!r} (choose from {", ".join(SCENARIOS)})')
        self.name = name
        self.joint_names = tuple(joint_names)
        self._index = {n: i for i, n in enumerate(self.joint_names)}
        self._standing = np.array([STANDING.get(n, 0.0) for n in self.joint_names])
        self.shift_angle = shift_angle
        self.push_force = push_force
        self.hand_force = hand_force
        self.duration = {'stand': 2.0, 'sway': 4.0, 'single_support': 6.0, 'tip': 7.5,
                         'push': 3.0, 'slide': 4.0, 'full': 8.0}[name]

    def _add(self, targets: np.ndarray, joint: str, value: float) -> None:
        i = self._index.get(joint)
        if i is not None:
            targets[i] += value

    def __call__(self, t: float) -> Command:
        """Targets and push at time ``t`` [s] from the scenario start."""
        targets = self._standing.copy()
        push = np.zeros(3)
        name = self.name
        phase = 'standing'
        if name == 'push':
            if 1.0 <= t < 1.15:
                push[1] = self.push_force
                phase = 'pushed'
            elif t >= 1.15:
                phase = 'recovering'
            return Command(targets, push, phase)
        if name == 'slide':
            if t >= 1.0:
                push[0] = self.push_force * (t - 1.0)
                phase = 'pushed'
            return Command(targets, push, phase)
        if name == 'stand':
            return Command(targets, push, phase)
        # Sway, 1.0-3.0 s: ankles and hips, 0.5 Hz sideways and 0.75 Hz front-back.
        envelope = _ramp(t, 1.0, 0.5) * (1.0 - _ramp(t, 2.5, 0.5))
        if envelope > 0.0:
            phase = 'swaying'
        side = 0.035 * envelope * np.sin(2 * np.pi * 0.5 * (t - 1.0))
        front = 0.02 * envelope * np.sin(2 * np.pi * 0.5 * (t - 1.0))
        for leg in ('left', 'right'):
            self._add(targets, f'{leg}_hip_roll', -side)
            self._add(targets, f'{leg}_ankle_roll', side)
            self._add(targets, f'{leg}_ankle_pitch', -front)
            self._add(targets, f'{leg}_hip_pitch', front)
        if name == 'sway':
            return Command(targets, push, phase)
        # Weight onto the left foot, 3.0-4.5 s; lift the right foot, 4.5-5.1 s.
        shift = self.shift_angle * _ramp(t, 3.0, 1.5)
        for leg in ('left', 'right'):
            self._add(targets, f'{leg}_hip_roll', -shift)
            self._add(targets, f'{leg}_ankle_roll', shift)
        lift = _ramp(t, 4.5, 0.6)
        self._add(targets, 'right_hip_pitch', -0.35 * lift)
        self._add(targets, 'right_knee', 0.7 * lift)
        self._add(targets, 'right_ankle_pitch', -0.35 * lift)
        if t >= 3.0:
            phase = 'shifting weight' if t < 4.5 else 'single support'
        hand = np.zeros(3)
        if self.hand_force and 5.3 <= t < 5.9:  # ramped in and out, 0.15 s each
            hand[2] = self.hand_force * _ramp(t, 5.3, 0.15) * (1.0 - _ramp(t, 5.75, 0.15))
            phase = 'hand push'
        if name == 'single_support':
            return Command(targets, push, phase, hand)
        # Lean forward on the stance ankle, 6.0-6.5 s, until the foot tips over its toe.
        lean = 0.45 * _ramp(t, 6.0, 0.5)
        self._add(targets, 'left_ankle_pitch', -lean)
        if t >= 6.0:
            phase = 'tipping'
        return Command(targets, push, phase, hand)
