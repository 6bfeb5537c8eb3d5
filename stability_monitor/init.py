"""``stability-monitor init URDF``: a first parameter file for a biped or humanoid.

Everything is guessed from the URDF at the neutral configuration (free-flyer base at the
origin, every joint at zero):

- the two feet: the link whose collision geometry reaches lowest, and the lowest link on
  another branch of the kinematic tree (neither an ancestor nor a descendant of the first);
  both must reach the ground (the lowest point) within ``FOOT_TOLERANCE``. Link names are not
  used: "foot", "sole" or "ankle" are conventions, the tree is not;
- each sole frame: on the lowest point of its foot, below the foot link's origin, axes
  parallel to the world's at neutral (z up, the outward sole normal), written as
  ``<c>.sole_offset`` from the foot link so that the URDF is not edited;
- each sole polygon: the convex hull (scipy) of the foot's collision points that lie within
  ``SOLE_TOLERANCE`` of its lowest point, in the sole frame. Boxes and cylinders give their
  exact corners and rims, meshes their vertices (loaded by Pinocchio's collision library);
- ``base.frame``: the URDF's root link.

The file says what the user must still confirm (topics, the sensor's wrench convention, the
thresholds); ``stability-monitor check`` on a recording of the robot standing confirms it.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .core.errors import ModelError
from .core.model import RobotModel

FOOT_TOLERANCE = 0.02  # [m] both feet reach the ground within this at the neutral pose
SOLE_TOLERANCE = 0.005  # [m] collision points this close to the lowest one form the sole
_RIM_POINTS = 32  # points per cylinder rim


@dataclass(frozen=True)
class Foot:
    """A foot found in the URDF.

    ``link`` carries it; ``sole_offset`` is the sole frame in ``link`` as ``[x, y, z, roll,
    pitch, yaw]`` [m, rad]; ``vertices`` the sole polygon (N, 2), counter-clockwise in the
    sole frame [m].
    """

    link: str
    sole_offset: tuple[float, ...]
    vertices: np.ndarray
    sole_in_world: np.ndarray  # (3,) at the neutral pose [m]


@dataclass(frozen=True)
class Guess:
    """What ``init`` found: the root link, the mass, the left and right foot."""

    urdf: Path
    base_frame: str
    mass: float
    left: Foot
    right: Foot
    com: np.ndarray  # (3,) at the neutral pose [m]


def _points(geometry: object, placement: object) -> np.ndarray:
    """Points of one collision geometry in the world [m], shape (N, 3).

    Enough of them that the lowest ones span the geometry's bottom face.
    """
    try:
        import coal
    except ImportError:  # Pinocchio 3 ships it as hppfcl
        import hppfcl as coal

    if isinstance(geometry, coal.Box):
        half = np.asarray(geometry.halfSide)
        local = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1)
                          for sz in (-1, 1)]) * half
    elif isinstance(geometry, (coal.Cylinder, coal.Capsule)):
        angle = np.linspace(0.0, 2.0 * np.pi, _RIM_POINTS, endpoint=False)
        rim = np.stack([np.cos(angle), np.sin(angle)], axis=1) * geometry.radius
        local = np.concatenate([np.column_stack([rim, np.full(_RIM_POINTS, z)])
                                for z in (-geometry.halfLength, geometry.halfLength)])
        if isinstance(geometry, coal.Capsule):  # the caps reach further along their axis
            local = np.concatenate([local, [[0, 0, -geometry.halfLength - geometry.radius],
                                            [0, 0, geometry.halfLength + geometry.radius]]])
    elif isinstance(geometry, coal.Sphere):
        centre = np.asarray(placement.translation)  # type: ignore[attr-defined]
        return centre + np.array([[0.0, 0.0, -geometry.radius]])
    elif hasattr(geometry, 'vertices'):
        local = np.asarray(geometry.vertices(), dtype=float).reshape(-1, 3)
    else:
        return np.zeros((0, 3))
    rotation = np.asarray(placement.rotation)  # type: ignore[attr-defined]
    return local @ rotation.T + np.asarray(placement.translation)  # type: ignore[attr-defined]


def _side_named(link: str) -> str | None:
    """``left`` or ``right`` when the link's name says so (``l_foot``, ``LeftAnkle``, …)."""
    words = set(re.findall(r'[a-z]+', re.sub(r'([a-z])([A-Z])', r'\1_\2', link).lower()))
    left, right = bool(words & {'l', 'left'}), bool(words & {'r', 'right'})
    return 'left' if left and not right else 'right' if right and not left else None


def _sides(feet: list[Foot]) -> tuple[Foot, Foot]:
    """(left, right): by the names when both say opposite sides, else +y is left.

    Some robots, iCub among them, have a root link whose +y is the robot's right.
    """
    named = [_side_named(foot.link) for foot in feet]
    if set(named) == {'left', 'right'}:
        return (feet[0], feet[1]) if named[0] == 'left' else (feet[1], feet[0])
    first, second = sorted(feet, key=lambda foot: -foot.sole_in_world[1])
    return first, second


def _package_dirs(urdf: Path) -> list[str]:
    """Where ``package://`` meshes may be: every folder above the URDF.

    That covers a source tree, an install's share folder and example-robot-data.
    """
    return [str(p) for p in urdf.resolve().parents]


def guess(urdf: Path) -> Guess:
    """Find the feet, soles and root link of the biped or humanoid in ``urdf``.

    Raises:
        ModelError: the URDF does not load, has no collision geometry, or not two legs.
    """
    import pinocchio as pin
    from scipy.spatial import ConvexHull, QhullError

    if not urdf.is_file():
        raise ModelError(f'{urdf}: no such file')
    robot = RobotModel(urdf)  # the monitor's own loading: the same model, the same refusals
    model = robot.model
    try:
        collisions = pin.buildGeomFromUrdf(model, str(urdf), pin.COLLISION,
                                           package_dirs=_package_dirs(urdf))
    except (ValueError, RuntimeError) as err:
        raise ModelError(f'{urdf}: {err}') from err
    data, geometry_data = model.createData(), collisions.createData()
    q = pin.neutral(model)
    pin.framesForwardKinematics(model, data, q)
    pin.updateGeometryPlacements(model, data, collisions, geometry_data)
    points: dict[int, list[np.ndarray]] = {}  # by the frame of the link carrying them
    for index, obj in enumerate(collisions.geometryObjects):
        found = _points(obj.geometry, geometry_data.oMg[index])
        if len(found):
            points.setdefault(obj.parentFrame, []).append(found)
    if not points:
        raise ModelError(f'{urdf}: no collision geometry; init finds the feet and soles from '
                         'it (write the contacts by hand, see the README)')
    by_link = {frame: np.concatenate(p) for frame, p in points.items()}
    lowest = {frame: float(p[:, 2].min()) for frame, p in by_link.items()}
    first = min(lowest, key=lowest.__getitem__)

    def branch(frame: int) -> set[int]:
        return set(model.supports[model.frames[frame].parentJoint])

    def apart(a: int, b: int) -> bool:
        ja, jb = model.frames[a].parentJoint, model.frames[b].parentJoint
        return ja not in branch(b) and jb not in branch(a)

    others = [f for f in lowest if apart(f, first)]
    ground = lowest[first]
    second = min(others, key=lowest.__getitem__) if others else None
    if second is None or lowest[second] > ground + FOOT_TOLERANCE:
        higher = '' if second is None else (
            f'; the lowest link on another branch, {model.frames[second].name}, is '
            f'{(lowest[second] - ground) * 1e3:.0f} mm higher')
        raise ModelError(
            f'{urdf}: not two legs at the neutral pose: {model.frames[first].name} reaches '
            f'lowest{higher}; init needs two feet on the ground with every joint at zero '
            '(write the contacts by hand, see the README)')
    feet = []
    for frame in (first, second):
        cloud = by_link[frame]
        bottom = cloud[cloud[:, 2] <= lowest[frame] + SOLE_TOLERANCE]
        link = data.oMf[frame]
        origin = np.array([link.translation[0], link.translation[1], lowest[frame]])
        flat = bottom[:, :2] - origin[:2]
        try:
            hull = flat[ConvexHull(flat).vertices]  # counter-clockwise
        except QhullError:  # fewer than 3 points, or all on a line
            hull = np.zeros((0, 2))
        if len(hull) < 3 or np.ptp(hull, axis=0).min() < 1e-3:
            raise ModelError(f'{urdf}: the bottom of {model.frames[frame].name} is not a '
                             'sole (a point or a line): write its sole_vertices by hand')
        rotation = np.asarray(link.rotation).T  # sole axes = world axes at neutral
        offset = rotation @ (origin - np.asarray(link.translation))
        rpy = pin.rpy.matrixToRpy(rotation)
        feet.append(Foot(model.frames[frame].name,
                         tuple(float(v) for v in (*offset, *rpy)), hull, origin))
    left, right = _sides(feet)
    return Guess(urdf, robot.root_link(), robot.mass, left, right,
                 np.asarray(pin.centerOfMass(model, data, q)))


def _number(value: float) -> str:
    text = f'{round(float(value), 4) + 0.0:g}'  # + 0.0: no -0
    return text if '.' in text or 'e' in text else text + '.0'


def _numbers(values: object) -> str:
    return '[' + ', '.join(_number(v) for v in np.ravel(values)) + ']'  # type: ignore[arg-type]


def parameter_file(found: Guess, gravity: float = 9.81) -> str:
    """The commented parameter file for ``found``."""
    threshold = max(10.0, round(0.05 * found.mass * gravity / 5.0) * 5.0)
    lines = [
        f'# stability_monitor parameters for {found.urdf.name}, written by '
        '`stability-monitor init`.',
        '# Guessed from the URDF at the neutral pose; confirm every line marked CONFIRM, then',
        '# record the robot standing still and run `stability-monitor check BAG --params '
        'THIS_FILE`.',
        f'# Mass {found.mass:.1f} kg; CoM at the neutral pose {_numbers(found.com)} m.',
        'stability_monitor:',
        '  ros__parameters:',
        f'    robot_description_file: {found.urdf.resolve()}',
        '    world_frame: world   # CONFIRM: the frame of your odometry',
        '    gravity: 9.81',
        '    ground_height: 0.0',
        '    base:',
        '      source: odometry',
        '      odometry_topic: odom   # CONFIRM: nav_msgs/Odometry of base.frame',
        f'      frame: {found.base_frame}   # the URDF root link',
        '    contacts: [left_foot, right_foot]',
    ]
    for name, foot in (('left_foot', found.left), ('right_foot', found.right)):
        lines += [
            f'    {name}:',
            f'      frame: {foot.link}   # the lowest link of this leg',
            f'      sole_offset: {_numbers(foot.sole_offset)}   # sole frame in {foot.link}: '
            'on the lowest collision point, z up at neutral',
            f'      sole_vertices: {_numbers(foot.vertices)}   # collision bottom, convex hull',
            f'      wrench_topic: {name}/wrench   # CONFIRM: the force the ground exerts on '
            'the foot, in a URDF frame',
            f'      contact_force_threshold: {threshold:.1f}   # about 5 % of the weight [N]',
            '      support: true',
        ]
    return '\n'.join(lines) + '\n'


def summary(found: Guess) -> list[str]:
    """What ``init`` guessed and what the user must confirm, one line each."""
    lines = [f'{found.urdf.name}: {found.mass:.1f} kg, root link {found.base_frame}']
    for side, foot in (('left', found.left), ('right', found.right)):
        size = np.ptp(foot.vertices, axis=0)
        lines.append(f'{side} foot: {foot.link}, sole {size[0] * 1e3:.0f} x '
                     f'{size[1] * 1e3:.0f} mm ({len(foot.vertices)} vertices) at '
                     f'{_numbers(foot.sole_in_world)} m at the neutral pose')
    lines.append('confirm: the wrench topics and their convention (the force on the robot, in '
                 'a URDF frame, sensor mass compensated), the odometry topic and its frames')
    return lines
