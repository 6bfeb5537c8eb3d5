#!/usr/bin/env python3
"""Write ``sm_humanoid.urdf``, the humanoid this project is tested on.

The robot is authored here rather than by hand so that every inertia is the exact tensor of
the box that carries it (box inertias are positive definite and satisfy the triangle
inequality by construction). Run ``python urdf/generate_sm_humanoid.py`` after editing; a
test checks that the committed URDF is this script's output.

Layout (all lengths [m], masses [kg]): pelvis ``base_link`` 8 kg, torso on a yaw joint, a
2-joint neck, 4-joint arms, 6-joint legs (hip yaw/roll/pitch, knee, ankle pitch/roll); 24
joints, about 50 kg. Each foot carries ``<side>_ft_sensor_link`` (an ankle force/torque
sensor frame, 45 mm above the sole) and ``<side>_sole_link`` on the sole surface below the
ankle, z along the sole normal, x forward.
"""

from __future__ import annotations

from pathlib import Path

ANKLE_TO_SOLE = 0.08
FOOT_BOX = (0.24, 0.12, 0.04)  # length, width, thickness
FOOT_BOX_CENTRE_X = 0.02  # the sole reaches from x = -0.10 to x = +0.14 in the sole frame


def _box_inertia(mass: float, size: tuple[float, float, float]) -> tuple[float, float, float]:
    sx, sy, sz = size
    return (
        mass / 12.0 * (sy**2 + sz**2),
        mass / 12.0 * (sx**2 + sz**2),
        mass / 12.0 * (sx**2 + sy**2),
    )


def _fmt(values: tuple[float, ...]) -> str:
    return ' '.join(f'{v:.6g}' for v in values)


def _link(name: str, mass: float, size: tuple[float, float, float],
          centre: tuple[float, float, float], *, collide: bool = True) -> str:
    ixx, iyy, izz = _box_inertia(mass, size)
    geometry = f'<geometry><box size="{_fmt(size)}"/></geometry>'
    collision = (f'    <collision><origin xyz="{_fmt(centre)}"/>{geometry}</collision>\n'
                 if collide else '')
    return (
        f'  <link name="{name}">\n'
        f'    <inertial><origin xyz="{_fmt(centre)}"/><mass value="{mass:.6g}"/>'
        f'<inertia ixx="{ixx:.6g}" ixy="0" ixz="0" iyy="{iyy:.6g}" iyz="0" izz="{izz:.6g}"/>'
        '</inertial>\n'
        f'    <visual><origin xyz="{_fmt(centre)}"/>{geometry}</visual>\n'
        f'{collision}'
        '  </link>\n'
    )


def _frame_link(name: str) -> str:
    return f'  <link name="{name}"/>\n'


def _joint(name: str, parent: str, child: str, xyz: tuple[float, float, float],
           axis: tuple[float, float, float] | None, limits: tuple[float, float] = (-2.0, 2.0),
           effort: float = 200.0) -> str:
    if axis is None:
        return (f'  <joint name="{name}" type="fixed"><parent link="{parent}"/>'
                f'<child link="{child}"/><origin xyz="{_fmt(xyz)}"/></joint>\n')
    return (
        f'  <joint name="{name}" type="revolute"><parent link="{parent}"/>'
        f'<child link="{child}"/><origin xyz="{_fmt(xyz)}"/><axis xyz="{_fmt(axis)}"/>'
        f'<limit lower="{limits[0]:.6g}" upper="{limits[1]:.6g}" effort="{effort:.6g}"'
        ' velocity="20"/></joint>\n'
    )


X, Y, Z = (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)
SMALL = (0.05, 0.05, 0.05)


def _leg(side: str, sign: float) -> str:
    p = f'{side}_'
    out = []
    out.append(_joint(p + 'hip_yaw', 'base_link', p + 'hip_yaw_link', (0, sign * 0.09, -0.06), Z,
                      (-0.8, 0.8)))
    out.append(_link(p + 'hip_yaw_link', 0.5, SMALL, (0, 0, 0), collide=False))
    out.append(_joint(p + 'hip_roll', p + 'hip_yaw_link', p + 'hip_roll_link', (0, 0, 0), X,
                      (-0.6, 0.6)))
    out.append(_link(p + 'hip_roll_link', 0.5, SMALL, (0, 0, 0), collide=False))
    out.append(_joint(p + 'hip_pitch', p + 'hip_roll_link', p + 'thigh_link', (0, 0, 0), Y,
                      (-2.0, 1.0)))
    out.append(_link(p + 'thigh_link', 4.0, (0.08, 0.08, 0.36), (0, 0, -0.18)))
    out.append(_joint(p + 'knee', p + 'thigh_link', p + 'shin_link', (0, 0, -0.36), Y,
                      (0.0, 2.4)))
    out.append(_link(p + 'shin_link', 3.0, (0.07, 0.07, 0.36), (0, 0, -0.18)))
    out.append(_joint(p + 'ankle_pitch', p + 'shin_link', p + 'ankle_pitch_link', (0, 0, -0.36),
                      Y, (-1.0, 1.0)))
    out.append(_link(p + 'ankle_pitch_link', 0.2, SMALL, (0, 0, 0), collide=False))
    out.append(_joint(p + 'ankle_roll', p + 'ankle_pitch_link', p + 'foot_link', (0, 0, 0), X,
                      (-0.6, 0.6)))
    foot_centre = (FOOT_BOX_CENTRE_X, 0.0, -ANKLE_TO_SOLE + FOOT_BOX[2] / 2)
    out.append(_link(p + 'foot_link', 1.0, FOOT_BOX, foot_centre))
    out.append(_joint(p + 'ft_sensor_joint', p + 'foot_link', p + 'ft_sensor_link',
                      (0, 0, -0.035), None))
    out.append(_frame_link(p + 'ft_sensor_link'))
    out.append(_joint(p + 'sole_joint', p + 'foot_link', p + 'sole_link',
                      (0, 0, -ANKLE_TO_SOLE), None))
    out.append(_frame_link(p + 'sole_link'))
    return ''.join(out)


def _arm(side: str, sign: float) -> str:
    p = f'{side}_'
    return ''.join([
        _joint(p + 'shoulder_pitch', 'torso_link', p + 'shoulder_pitch_link',
               (0, sign * 0.19, 0.36), Y, (-3.0, 3.0), 80.0),
        _link(p + 'shoulder_pitch_link', 0.3, SMALL, (0, 0, 0), collide=False),
        _joint(p + 'shoulder_roll', p + 'shoulder_pitch_link', p + 'shoulder_roll_link',
               (0, 0, 0), X, (-1.5, 1.5), 80.0),
        _link(p + 'shoulder_roll_link', 0.3, SMALL, (0, 0, 0), collide=False),
        _joint(p + 'shoulder_yaw', p + 'shoulder_roll_link', p + 'upper_arm_link',
               (0, 0, 0), Z, (-1.5, 1.5), 80.0),
        _link(p + 'upper_arm_link', 1.5, (0.06, 0.06, 0.26), (0, 0, -0.13)),
        _joint(p + 'elbow', p + 'upper_arm_link', p + 'forearm_link', (0, 0, -0.26), Y,
               (-2.4, 0.0), 80.0),
        _link(p + 'forearm_link', 1.0, (0.05, 0.05, 0.24), (0, 0, -0.12)),
    ])


def build() -> str:
    parts = ['<?xml version="1.0"?>\n',
             '<!-- Generated by generate_sm_humanoid.py: edit that script, not this file. -->\n',
             '<robot name="sm_humanoid">\n',
             _link('base_link', 8.0, (0.2, 0.28, 0.12), (0, 0, 0)),
             _joint('torso_yaw', 'base_link', 'torso_link', (0, 0, 0.06), Z, (-1.0, 1.0)),
             _link('torso_link', 14.0, (0.18, 0.30, 0.40), (0, 0, 0.2)),
             _joint('neck_yaw', 'torso_link', 'neck_link', (0, 0, 0.42), Z, (-1.2, 1.2), 20.0),
             _link('neck_link', 0.3, SMALL, (0, 0, 0), collide=False),
             _joint('neck_pitch', 'neck_link', 'head_link', (0, 0, 0), Y, (-0.8, 0.8), 20.0),
             _link('head_link', 3.0, (0.18, 0.18, 0.18), (0, 0, 0.1)),
             _joint('imu_joint', 'base_link', 'imu_link', (0, 0, 0.02), None),
             _frame_link('imu_link')]
    for side, sign in (('left', 1.0), ('right', -1.0)):
        parts.append(_leg(side, sign))
    for side, sign in (('left', 1.0), ('right', -1.0)):
        parts.append(_arm(side, sign))
    parts.append('</robot>\n')
    return ''.join(parts)


def main() -> None:
    target = Path(__file__).with_name('sm_humanoid.urdf')
    target.write_text(build())
    print(f'wrote {target}')


if __name__ == '__main__':
    main()
