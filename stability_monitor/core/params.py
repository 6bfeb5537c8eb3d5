"""Parameters: one frozen dataclass tree, validated as a whole, shared by node and ``analyze``.

The ROS 2 parameter file is the source of truth. Its ``ros__parameters`` mapping is flattened
to dotted names (``base.source``, ``left_foot.frame``), which are both the ROS parameter names
the node declares and the keys :func:`params_from_flat` validates. Every problem is reported
as a :class:`~stability_monitor.core.errors.ConfigError` whose message names the key.
"""

from __future__ import annotations

import difflib
import math
import os
import re
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from .errors import ConfigError

NODE_NAME = 'stability_monitor'
BASE_SOURCES = ('odometry', 'stance_foot')
VELOCITY_SOURCES = ('auto', 'message', 'differentiate')
TWIST_FRAMES = ('child', 'world')


@dataclass(frozen=True)
class ContactParams:
    """One contact (a foot, or a hand/tool when ``support`` is false).

    Attributes:
        name: Contact name, as listed in ``contacts``.
        frame: URDF frame on the contact surface, z along the surface normal.
        wrench_topic: Topic of the ``WrenchStamped`` the environment exerts on the robot.
        sole_vertices: Sole polygon in ``frame`` [m], shape (N, 2), counter-clockwise.
        contact_force_threshold: Normal force above which the contact is active [N].
        support: Whether the contact's sole counts in the support polygon.
    """

    name: str
    frame: str
    wrench_topic: str
    sole_vertices: tuple[tuple[float, float], ...]
    contact_force_threshold: float = 30.0
    support: bool = True

    @property
    def sole_vertices_in_frame(self) -> np.ndarray:
        """Sole polygon in the contact frame [m], shape (N, 2), counter-clockwise."""
        return np.asarray(self.sole_vertices, dtype=float)


@dataclass(frozen=True)
class BaseParams:
    """Where the floating-base state comes from.

    Attributes:
        source: ``odometry`` (pose and twist from the odometry topic) or ``stance_foot``
            (the stance sole is assumed flat and fixed on the ground).
        odometry_topic: Topic of the ``nav_msgs/Odometry`` input.
        frame: URDF link whose pose the odometry reports; must be rigidly attached to the
            URDF root link.
        twist_frame: Axes of the odometry twist: ``child`` (``child_frame_id``, the ROS
            convention) or ``world`` (bridges that publish the world-axes twist).
    """

    source: str = 'odometry'
    odometry_topic: str = 'odom'
    frame: str = 'base_link'
    twist_frame: str = 'child'


@dataclass(frozen=True)
class Params:
    """Every setting of the monitor.

    Attributes:
        robot_description_file: URDF path (``${VAR}`` expanded); empty: use the
            ``robot_description`` topic.
        world_frame: Frame of every published point.
        gravity: Magnitude of gravity, along -z of the world [m/s^2].
        ground_height: Height of the ground plane in the world [m].
        base: Floating-base source.
        contacts: The contacts, in the order of the ``contacts`` list.
        wrench_timeout: A wrench stamped further than this from the joint state (before
            or after) counts as missing [s].
        odometry_timeout: Odometry stamped further than this from the joint state counts
            as missing [s].
        joint_states_topic: Topic of the ``sensor_msgs/JointState`` input.
        velocity_source: ``auto`` (message velocities when present, else differentiate),
            ``message`` or ``differentiate``.
        acceleration_cutoff: Cut-off of the first-order low-pass applied to differentiated
            velocities [Hz].
        contact_release_ratio: A contact is released when its normal force falls below this
            fraction of its threshold (hysteresis).
        publish_every: Publish one result out of this many samples (node only).
        sync_timeout: Longest a joint state waits for the inputs of its stamp that publish
            at its rate [s] (live: since it arrived; ``analyze``: on the log-time axis).
        joint_state_timeout: Joints carried by another ``joint_states`` publisher (a hand
            driver) are used when their latest message is at most this old [s].
    """

    contacts: tuple[ContactParams, ...]
    robot_description_file: str = ''
    world_frame: str = 'world'
    gravity: float = 9.81
    ground_height: float = 0.0
    base: BaseParams = field(default_factory=BaseParams)
    wrench_timeout: float = 0.02
    odometry_timeout: float = 0.05
    joint_states_topic: str = 'joint_states'
    velocity_source: str = 'auto'
    acceleration_cutoff: float = 50.0
    contact_release_ratio: float = 0.6
    publish_every: int = 1
    sync_timeout: float = 0.002
    joint_state_timeout: float = 0.1

    def contact(self, name: str) -> ContactParams:
        """The contact called ``name``."""
        for contact in self.contacts:
            if contact.name == name:
                return contact
        raise KeyError(name)


# Flat keys (ROS parameter names) of the scalar settings, with their Python type.
_TOP_KEYS: dict[str, type] = {
    'robot_description_file': str,
    'world_frame': str,
    'gravity': float,
    'ground_height': float,
    'base.source': str,
    'base.odometry_topic': str,
    'base.frame': str,
    'base.twist_frame': str,
    'contacts': list,
    'wrench_timeout': float,
    'odometry_timeout': float,
    'joint_states_topic': str,
    'velocity_source': str,
    'acceleration_cutoff': float,
    'contact_release_ratio': float,
    'publish_every': int,
    'sync_timeout': float,
    'joint_state_timeout': float,
}
_CONTACT_KEYS: dict[str, type] = {
    'frame': str,
    'wrench_topic': str,
    'sole_vertices': list,
    'contact_force_threshold': float,
    'support': bool,
}


#: Description of every parameter (ROS parameter descriptors, docs); ``<c>`` is a contact.
DESCRIPTIONS: dict[str, str] = {
    'robot_description_file': 'URDF file (${VAR} expanded); empty: use the robot_description '
                              'topic',
    'world_frame': 'frame_id of every output',
    'gravity': 'gravity magnitude along -z of the world [m/s^2]',
    'ground_height': 'height of the ground plane in the world [m]',
    'base.source': 'odometry | stance_foot (stance sole assumed flat and fixed)',
    'base.odometry_topic': 'nav_msgs/Odometry of base.frame',
    'base.frame': 'URDF link whose pose the odometry reports (rigid on the root link)',
    'base.twist_frame': 'child | world: axes of the odometry twist (ROS: child_frame_id)',
    'contacts': 'contact names; each has <name>.frame, .wrench_topic, .sole_vertices, ...',
    'wrench_timeout': 'a wrench stamped further than this from the joint state counts as '
                      'missing [s]',
    'odometry_timeout': 'odometry stamped further than this from the joint state counts as '
                        'missing [s]',
    'joint_states_topic': 'sensor_msgs/JointState input',
    'velocity_source': 'auto | message | differentiate (joint velocities)',
    'acceleration_cutoff': 'low-pass cut-off of differentiated velocities [Hz]',
    'contact_release_ratio': 'a contact is released below this fraction of its threshold',
    'publish_every': 'publish one result out of this many samples',
    'sync_timeout': 'longest a joint state waits for the inputs of its stamp [s]',
    'joint_state_timeout': 'joints of another joint_states publisher are used up to this '
                           'age [s]',
    '<c>.frame': 'URDF frame on the contact surface, z along its normal',
    '<c>.wrench_topic': 'geometry_msgs/WrenchStamped the environment exerts on the robot',
    '<c>.sole_vertices': 'sole polygon x1, y1, x2, y2, ... in <c>.frame [m], convex',
    '<c>.contact_force_threshold': 'normal force above which the contact is active [N]',
    '<c>.support': 'true: counts in the support polygon; false: a hand or tool contact',
}


def flatten(tree: Mapping[str, Any], prefix: str = '') -> dict[str, Any]:
    """Flatten nested mappings to dotted keys, as ROS 2 does with parameter files."""
    flat: dict[str, Any] = {}
    for key, value in tree.items():
        name = f'{prefix}{key}'
        if isinstance(value, Mapping):
            flat.update(flatten(value, f'{name}.'))
        else:
            flat[name] = value
    return flat


def as_flat(params: Params) -> dict[str, Any]:
    """The flat (ROS parameter) form of validated parameters, with canonical types."""
    flat: dict[str, Any] = {
        'robot_description_file': params.robot_description_file,
        'world_frame': params.world_frame, 'gravity': params.gravity,
        'ground_height': params.ground_height, 'base.source': params.base.source,
        'base.odometry_topic': params.base.odometry_topic, 'base.frame': params.base.frame,
        'base.twist_frame': params.base.twist_frame,
        'contacts': [c.name for c in params.contacts],
        'wrench_timeout': params.wrench_timeout, 'odometry_timeout': params.odometry_timeout,
        'joint_states_topic': params.joint_states_topic,
        'velocity_source': params.velocity_source,
        'acceleration_cutoff': params.acceleration_cutoff,
        'contact_release_ratio': params.contact_release_ratio,
        'publish_every': params.publish_every,
        'sync_timeout': params.sync_timeout,
        'joint_state_timeout': params.joint_state_timeout,
    }
    for c in params.contacts:
        flat[f'{c.name}.frame'] = c.frame
        flat[f'{c.name}.wrench_topic'] = c.wrench_topic
        flat[f'{c.name}.sole_vertices'] = [v for xy in c.sole_vertices for v in xy]
        flat[f'{c.name}.contact_force_threshold'] = c.contact_force_threshold
        flat[f'{c.name}.support'] = c.support
    return flat


def description(key: str) -> str:
    """Description of a flat parameter name."""
    if key in DESCRIPTIONS:
        return DESCRIPTIONS[key]
    return DESCRIPTIONS.get('<c>.' + key.split('.', 1)[-1], '')


def _typed(key: str, value: Any, kind: type) -> Any:
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f'parameter {key!r} must be a number, got {value!r}')
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(f'parameter {key!r} must be finite, got {value!r}')
        return value
    if kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f'parameter {key!r} must be an integer, got {value!r}')
        return value
    if kind is bool:
        if not isinstance(value, bool):
            raise ConfigError(f'parameter {key!r} must be true or false, got {value!r}')
        return value
    if kind is str:
        if not isinstance(value, str):
            raise ConfigError(f'parameter {key!r} must be a string, got {value!r}')
        return value
    if not isinstance(value, list | tuple):
        raise ConfigError(f'parameter {key!r} must be a list, got {value!r}')
    return list(value)


def _suggest(key: str, valid: list[str]) -> str:
    close = difflib.get_close_matches(key, valid, n=1, cutoff=0.6)
    return f' (did you mean {close[0]!r}?)' if close else ''


def _sole_polygon(key: str, values: list[Any]) -> tuple[tuple[float, float], ...]:
    numbers = [_typed(key, v, float) for v in values]
    if len(numbers) % 2 or len(numbers) < 6:
        raise ConfigError(
            f'parameter {key!r} must list at least 3 vertices as x1, y1, x2, y2, ... '
            f'(got {len(numbers)} numbers)')
    vertices = np.asarray(numbers).reshape(-1, 2)
    edges = np.roll(vertices, -1, axis=0) - vertices
    following = np.roll(edges, -1, axis=0)
    turns = edges[:, 0] * following[:, 1] - edges[:, 1] * following[:, 0]
    scale = float(np.max(np.abs(edges))) ** 2
    if np.all(turns > 1e-9 * scale):
        ordered = vertices
    elif np.all(turns < -1e-9 * scale):
        ordered = vertices[::-1]
    else:
        raise ConfigError(
            f'parameter {key!r} must be a strictly convex polygon with vertices in order '
            '(counter-clockwise seen from above the sole)')
    return tuple((float(x), float(y)) for x, y in ordered)


def _positive(key: str, value: float, *, upper: float | None = None) -> float:
    if value <= 0.0 or (upper is not None and value > upper):
        bound = f' and at most {upper}' if upper is not None else ''
        raise ConfigError(f'parameter {key!r} must be positive{bound}, got {value}')
    return value


def _choice(key: str, value: str, choices: tuple[str, ...]) -> str:
    if value not in choices:
        raise ConfigError(f'parameter {key!r} must be one of {", ".join(choices)}; '
                          f'got {value!r}{_suggest(value, list(choices))}')
    return value


def params_from_flat(flat: Mapping[str, Any]) -> Params:
    """Validate flat (dotted) parameters and build :class:`Params`.

    Args:
        flat: Parameter names to values, as in a flattened ``ros__parameters`` mapping.

    Returns:
        The validated parameters.

    Raises:
        ConfigError: naming the first bad key: unknown (with the nearest valid key), of the
            wrong type, out of range, or a sole polygon that is not convex.
    """
    contacts_value = flat.get('contacts', ['left_foot', 'right_foot'])
    names = [_typed('contacts', n, str) for n in _typed('contacts', contacts_value, list)]
    if not names:
        raise ConfigError("parameter 'contacts' must name at least one contact")
    if len(set(names)) != len(names):
        raise ConfigError(f"parameter 'contacts' lists a name twice: {names}")
    for name in names:
        if '.' in name or not re.fullmatch(r'[A-Za-z_][A-Za-z0-9_]*', name):
            raise ConfigError(f"parameter 'contacts': {name!r} is not a valid parameter name")
    valid = list(_TOP_KEYS) + [f'{n}.{k}' for n in names for k in _CONTACT_KEYS]
    for key in flat:
        if key not in valid:
            prefix = key.split('.', 1)[0]
            if '.' in key and prefix not in names and prefix != 'base':
                hint = f' ({prefix!r} is not listed in contacts: {names})'
            else:
                hint = _suggest(key, valid)
            raise ConfigError(f'unknown parameter {key!r}{hint}')
    values = {k: _typed(k, v, _TOP_KEYS[k]) for k, v in flat.items() if k in _TOP_KEYS}

    contacts = []
    for name in names:
        def get(sub: str, name: str = name) -> Any:
            key = f'{name}.{sub}'
            if key not in flat:
                raise ConfigError(f'missing parameter {key!r}')
            return _typed(key, flat[key], _CONTACT_KEYS[sub])
        threshold_key = f'{name}.contact_force_threshold'
        threshold = (_typed(threshold_key, flat[threshold_key], float)
                     if threshold_key in flat else 30.0)
        support_key = f'{name}.support'
        contacts.append(ContactParams(
            name=name,
            frame=get('frame'),
            wrench_topic=get('wrench_topic'),
            sole_vertices=_sole_polygon(f'{name}.sole_vertices', get('sole_vertices')),
            contact_force_threshold=_positive(threshold_key, threshold),
            support=_typed(support_key, flat[support_key], bool) if support_key in flat
            else True,
        ))
    if not any(c.support for c in contacts):
        raise ConfigError("parameter 'contacts': at least one contact must have support: true")

    base = BaseParams(
        source=_choice('base.source', values.get('base.source', 'odometry'), BASE_SOURCES),
        odometry_topic=values.get('base.odometry_topic', 'odom'),
        frame=values.get('base.frame', 'base_link'),
        twist_frame=_choice('base.twist_frame', values.get('base.twist_frame', 'child'),
                            TWIST_FRAMES),
    )
    publish_every = values.get('publish_every', 1)
    if publish_every < 1:
        raise ConfigError(f"parameter 'publish_every' must be at least 1, got {publish_every}")
    return Params(
        contacts=tuple(contacts),
        robot_description_file=values.get('robot_description_file', ''),
        world_frame=values.get('world_frame', 'world') or 'world',
        gravity=_positive('gravity', values.get('gravity', 9.81)),
        ground_height=values.get('ground_height', 0.0),
        base=base,
        wrench_timeout=_positive('wrench_timeout', values.get('wrench_timeout', 0.02)),
        odometry_timeout=_positive('odometry_timeout', values.get('odometry_timeout', 0.05)),
        joint_states_topic=values.get('joint_states_topic', 'joint_states'),
        velocity_source=_choice('velocity_source', values.get('velocity_source', 'auto'),
                                VELOCITY_SOURCES),
        acceleration_cutoff=_positive('acceleration_cutoff',
                                      values.get('acceleration_cutoff', 50.0)),
        contact_release_ratio=_positive('contact_release_ratio',
                                        values.get('contact_release_ratio', 0.6), upper=1.0),
        publish_every=publish_every,
        sync_timeout=_positive('sync_timeout', values.get('sync_timeout', 0.002)),
        joint_state_timeout=_positive('joint_state_timeout',
                                      values.get('joint_state_timeout', 0.1)),
    )


def ros_parameters(document: Any, *, node_name: str = NODE_NAME) -> dict[str, Any]:
    """Pick the ``ros__parameters`` of ``node_name`` (or of ``/**``) from a parameter file."""
    if not isinstance(document, Mapping):
        raise ConfigError('parameter file must be a mapping of node names to ros__parameters')
    merged: dict[str, Any] = {}
    found = False
    for key in ('/**', node_name, f'/{node_name}'):
        section = document.get(key)
        if section is None:
            continue
        if not isinstance(section, Mapping) or 'ros__parameters' not in section:
            raise ConfigError(f'parameter file: {key!r} must hold a ros__parameters mapping')
        block = section['ros__parameters']
        if not isinstance(block, Mapping):
            raise ConfigError(f'parameter file: {key}.ros__parameters must be a mapping')
        merged.update(flatten(block))
        found = True
    if not found:
        raise ConfigError(f'parameter file has no section for node {node_name!r} '
                          f'(top-level keys: {sorted(document)})')
    return merged


def load_params(path: str | Path) -> Params:
    """Load and validate a ROS 2 parameter file.

    A relative ``robot_description_file`` is resolved against the parameter file's folder.

    Raises:
        ConfigError: the file is missing, not YAML, or holds a bad parameter.
    """
    path = Path(path)
    try:
        document = yaml.safe_load(path.read_text())
    except OSError as err:
        raise ConfigError(f'cannot read parameter file {path}: {err.strerror}') from err
    except yaml.YAMLError as err:
        raise ConfigError(f'parameter file {path} is not valid YAML: {err}') from err
    params = params_from_flat(ros_parameters(document))
    if params.robot_description_file:
        resolved = resolve_path(params.robot_description_file, relative_to=path.parent)
        params = replace(params, robot_description_file=str(resolved))
    return params


def resolve_path(value: str, *, relative_to: Path | None = None) -> Path:
    """Expand ``${VAR}`` (and ``~``) in a path; resolve a relative path against a folder.

    Raises:
        ConfigError: a referenced environment variable is not set.
    """
    def substitute(match: re.Match[str]) -> str:
        name = match.group(1)
        if name not in os.environ:
            raise ConfigError(f'robot_description_file: environment variable {name} is not set')
        return os.environ[name]
    expanded = Path(re.sub(r'\$\{([A-Za-z_][A-Za-z0-9_]*)\}', substitute, value)).expanduser()
    if not expanded.is_absolute() and relative_to is not None:
        expanded = relative_to / expanded
    return expanded
