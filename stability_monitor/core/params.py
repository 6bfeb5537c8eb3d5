"""Parameters: one table, one frozen dataclass tree, validated as a whole.

:data:`PARAMETERS` and :data:`CONTACT_PARAMETERS` say everything about each parameter
(key, type, default, description with unit, check); the dataclasses take their defaults
from them, :func:`params_from_flat` validates by them, the node declares them with their
descriptions, and :func:`markdown_table` writes the README's table (a test keeps it equal).

The ROS 2 parameter file is the source of truth. Its ``ros__parameters`` mapping is flattened
to dotted names (``base.source``, ``left_foot.frame``), which are both the ROS parameter names
the node declares and the keys :func:`params_from_flat` validates. Every problem is reported
as a :class:`~stability_monitor.core.errors.ConfigError` whose message names the key.
"""

from __future__ import annotations

import os
import re
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from .errors import ConfigError
from .param_checks import (
    at_least_one,
    at_most_one,
    choice,
    flat_vertices,
    not_negative,
    pose,
    positive,
    sole_polygon,
    suggest,
    typed,
)

NODE_NAME = 'stability_monitor'
BASE_SOURCES = ('odometry', 'stance_foot')
VELOCITY_SOURCES = ('auto', 'message', 'differentiate')
TWIST_FRAMES = ('child', 'world')

#: rclpy's own parameters: accepted in a parameter file, not the monitor's to validate.
ROS_PARAMETERS = ('use_sim_time', 'start_type_description_service')
ROS_PARAMETER_PREFIXES = ('qos_overrides.',)


def is_ros_parameter(key: str) -> bool:
    """Whether ``key`` belongs to rclpy (``use_sim_time``, ``qos_overrides.*``, ...)."""
    return key in ROS_PARAMETERS or key.startswith(ROS_PARAMETER_PREFIXES)


#: The default of a key every contact must set.
REQUIRED: Any = object()


# ----------------------------------------------------------------------- the table
@dataclass(frozen=True)
class Parameter:
    """One parameter: everything about it, in one place.

    Attributes:
        key: Flat ROS parameter name; a contact's keys are ``<c>.<key>``.
        kind: Python type of the value in the file (``float``, ``int``, ``str``,
            ``bool``, ``list``).
        default: Value when absent (:data:`REQUIRED`: must be given).
        description: What it does, with its unit in brackets.
        check: ``check(key, value) -> value``: validation (and conversion) beyond the
            type, raising :class:`ConfigError` naming the key.
        to_flat: The stored value back to its file form (default: as stored).
        node_only: Used by the live node only (``analyze`` accepts and ignores it).
        runtime: The node accepts a new value while running (``ros2 param set``); the
            others define the model and are read-only.
    """

    key: str
    kind: type
    default: Any
    description: str
    check: Any = None
    to_flat: Any = None
    node_only: bool = False
    runtime: bool = False

    @property
    def attribute(self) -> str:
        """The dataclass field it fills (``base.frame`` -> ``frame`` of ``base``)."""
        return self.key.rsplit('.', 1)[-1]


#: Every parameter of the monitor but the contacts' own keys, in documentation order.
PARAMETERS: tuple[Parameter, ...] = (
    Parameter('robot_description_file', str, '',
              'URDF file; `${VAR}` expanded, relative to the parameter file; empty: the '
              '`robot_description` topic'),
    Parameter('world_frame', str, 'world', 'frame of every output'),
    Parameter('gravity', float, 9.81, 'gravity along -z of the world [m/s²]', positive),
    Parameter('ground_height', float, 0.0, 'height of the ground plane [m]'),
    Parameter('base.source', str, 'odometry',
              '`odometry`, or `stance_foot` (stance sole assumed flat and fixed)',
              choice(BASE_SOURCES)),
    Parameter('base.odometry_topic', str, 'odom', '`nav_msgs/Odometry` of `base.frame`'),
    Parameter('base.frame', str, 'base_link',
              'URDF link whose pose the odometry reports (rigid on the root link)'),
    Parameter('base.twist_frame', str, 'child',
              'axes of the odometry twist: `child` (`child_frame_id`, ROS) or `world`',
              choice(TWIST_FRAMES)),
    Parameter('contacts', list, ['left_foot', 'right_foot'],
              'contact names; each has the `<c>.` keys below'),
    Parameter('wrench_timeout', float, 0.02,
              'a wrench stamped further than this from the joint state counts as missing '
              '[s]', positive, runtime=True),
    Parameter('odometry_timeout', float, 0.05,
              'odometry stamped further than this from the joint state counts as missing; '
              'a longer gap between odometry messages restarts the base filter [s]',
              positive, runtime=True),
    Parameter('sync_timeout', float, 0.002,
              'longest a joint state waits for the inputs of its cycle [s]', positive,
              runtime=True),
    Parameter('joint_state_timeout', float, 0.1,
              'joints of another `joint_states` publisher are used up to this age; a '
              'longer gap between joint states restarts the filters [s]', positive, runtime=True),
    Parameter('joint_states_topic', str, 'joint_states', '`sensor_msgs/JointState` input'),
    Parameter('velocity_source', str, 'auto',
              '`auto`, `message` or `differentiate` joint velocities',
              choice(VELOCITY_SOURCES)),
    Parameter('acceleration_cutoff', float, 50.0,
              'low-pass cut-off of differentiated velocities [Hz]', positive, runtime=True),
    Parameter('contact_release_ratio', float, 0.6,
              'hysteresis: a contact is released below this fraction of its threshold',
              at_most_one, runtime=True),
    Parameter('publish_every', int, 1, 'node: publish one sample in N', at_least_one,
              node_only=True, runtime=True),
    Parameter('markers_rate', float, 20.0, 'node: rate of `~/markers` [Hz] (0: off)',
              not_negative, node_only=True, runtime=True),
    Parameter('events.min_duration', float, 0.005,
              'stability events: spans of one kind closer than this are merged, then '
              'shorter ones dropped [s]', not_negative, runtime=True),
    Parameter('events.push_force', float, 0.0,
              'a `push` event: external force above this [N] (0: 5 % of the weight)',
              not_negative, runtime=True),
    Parameter('events.zmp_cop_distance', float, 0.03,
              'a `zmp_cop_disagree` event: model ZMP this far from the measured CoP [m]',
              positive, runtime=True),
    Parameter('events.fall_speed', float, 0.3,
              'a `fall` starts when the ground CoM is outside the support polygon (or no '
              'support) while the CoM descends faster than this [m/s]', positive, runtime=True),
)

#: Prefixes of the grouped keys (``base.frame``, ``events.min_duration``): one dataclass each.
GROUPS = ('base', 'events')

#: The keys of each contact ``<c>``.
CONTACT_PARAMETERS: tuple[Parameter, ...] = (
    Parameter('frame', str, REQUIRED, 'URDF frame on the sole surface, z along the sole '
              'normal'),
    Parameter('wrench_topic', str, REQUIRED,
              '`geometry_msgs/WrenchStamped` the environment exerts on the robot'),
    Parameter('sole_vertices', list, REQUIRED,
              '`x1, y1, x2, y2, …` in `<c>.frame`, convex [m]', sole_polygon,
              flat_vertices),
    Parameter('contact_force_threshold', float, 30.0,
              'normal force that makes the contact active [N]', positive, runtime=True),
    Parameter('support', bool, True,
              '`false`: a hand or tool contact, counted in `R` and `Hdot_G`, not in the '
              'support polygon'),
    Parameter('sole_offset', list, [0.0] * 6,
              '`[x, y, z, roll, pitch, yaw]` of the sole frame in `<c>.frame` [m, rad]: any '
              'link can carry a contact without editing the URDF', pose, list),
    Parameter('friction_coefficient', float, 0.7,
              'Coulomb friction coefficient of the contact, for `~/<c>/friction`',
              positive, runtime=True),
)


def _default(key: str, table: tuple[Parameter, ...] = PARAMETERS) -> Any:
    return next(p.default for p in table if p.key == key)


# ----------------------------------------------------------------------- dataclasses
@dataclass(frozen=True)
class ContactParams:
    """One contact (a foot, or a hand/tool when ``support`` is false).

    Attributes: see :data:`CONTACT_PARAMETERS`; ``name`` as listed in ``contacts``,
    ``sole_vertices`` (N, 2) counter-clockwise in ``frame`` [m].
    """

    name: str
    frame: str
    wrench_topic: str
    sole_vertices: tuple[tuple[float, float], ...]
    contact_force_threshold: float = _default('contact_force_threshold', CONTACT_PARAMETERS)
    support: bool = _default('support', CONTACT_PARAMETERS)
    sole_offset: tuple[float, ...] = tuple(_default('sole_offset', CONTACT_PARAMETERS))
    friction_coefficient: float = _default('friction_coefficient', CONTACT_PARAMETERS)

    @property
    def sole_vertices_in_frame(self) -> np.ndarray:
        """Sole polygon in the contact frame [m], shape (N, 2), counter-clockwise."""
        return np.asarray(self.sole_vertices, dtype=float)


@dataclass(frozen=True)
class BaseParams:
    """Where the floating-base state comes from (the ``base.`` keys of :data:`PARAMETERS`)."""

    source: str = _default('base.source')
    odometry_topic: str = _default('base.odometry_topic')
    frame: str = _default('base.frame')
    twist_frame: str = _default('base.twist_frame')


@dataclass(frozen=True)
class EventParams:
    """When a span of rows becomes a stability event (the ``events.`` keys)."""

    min_duration: float = _default('events.min_duration')
    push_force: float = _default('events.push_force')
    zmp_cop_distance: float = _default('events.zmp_cop_distance')
    fall_speed: float = _default('events.fall_speed')


@dataclass(frozen=True)
class Params:
    """Every setting of the monitor; each field is described in :data:`PARAMETERS`."""

    contacts: tuple[ContactParams, ...]
    robot_description_file: str = _default('robot_description_file')
    world_frame: str = _default('world_frame')
    gravity: float = _default('gravity')
    ground_height: float = _default('ground_height')
    base: BaseParams = field(default_factory=BaseParams)
    events: EventParams = field(default_factory=EventParams)
    wrench_timeout: float = _default('wrench_timeout')
    odometry_timeout: float = _default('odometry_timeout')
    sync_timeout: float = _default('sync_timeout')
    joint_state_timeout: float = _default('joint_state_timeout')
    joint_states_topic: str = _default('joint_states_topic')
    velocity_source: str = _default('velocity_source')
    acceleration_cutoff: float = _default('acceleration_cutoff')
    contact_release_ratio: float = _default('contact_release_ratio')
    publish_every: int = _default('publish_every')
    markers_rate: float = _default('markers_rate')

    def contact(self, name: str) -> ContactParams:
        """The contact called ``name``."""
        for contact in self.contacts:
            if contact.name == name:
                return contact
        raise KeyError(name)


# ----------------------------------------------------------------------- flat form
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


def _stored(params: Params, key: str) -> Any:
    group = key.split('.', 1)[0]
    holder: Any = getattr(params, group) if '.' in key and group in GROUPS else params
    return getattr(holder, key.rsplit('.', 1)[-1])


def as_flat(params: Params) -> dict[str, Any]:
    """The flat (ROS parameter) form of validated parameters, with canonical types."""
    flat: dict[str, Any] = {}
    for parameter in PARAMETERS:
        value = ([c.name for c in params.contacts] if parameter.key == 'contacts'
                 else _stored(params, parameter.key))
        flat[parameter.key] = value
    for contact in params.contacts:
        for parameter in CONTACT_PARAMETERS:
            value = getattr(contact, parameter.attribute)
            flat[f'{contact.name}.{parameter.key}'] = (
                parameter.to_flat(value) if parameter.to_flat else value)
    return flat


def parameter_of(key: str) -> Parameter | None:
    """The table entry of a flat key (a contact key by its ``<c>.`` suffix)."""
    for parameter in PARAMETERS:
        if parameter.key == key:
            return parameter
    if '.' in key:
        suffix = key.split('.', 1)[1]
        for parameter in CONTACT_PARAMETERS:
            if parameter.key == suffix:
                return parameter
    return None


def description(key: str) -> str:
    """Description of a flat parameter name."""
    parameter = parameter_of(key)
    return '' if parameter is None else parameter.description.replace('`', '')


def markdown_table() -> str:
    """The README's parameter table, from :data:`PARAMETERS` (a test keeps them equal)."""
    def shown(value: Any) -> str:
        if value is REQUIRED:
            return '—'
        if isinstance(value, bool):
            return f'`{str(value).lower()}`'
        if isinstance(value, list):
            return f'`[{", ".join(map(str, value))}]`'
        return f'`{value}`' if value != '' else '`""`'
    lines = ['| parameter | default | meaning |', '|---|---|---|']
    for parameter in PARAMETERS:
        lines.append(f'| `{parameter.key}`{" ⟳" if parameter.runtime else ""} | '
                     f'{shown(parameter.default)} | {parameter.description} |')
    for parameter in CONTACT_PARAMETERS:
        lines.append(f'| `<c>.{parameter.key}`{" ⟳" if parameter.runtime else ""} | '
                     f'{shown(parameter.default)} | {parameter.description} |')
    return '\n'.join(lines)


def _value(parameter: Parameter, key: str, flat: Mapping[str, Any]) -> Any:
    """The validated value of ``key`` (default when absent)."""
    if key not in flat:
        if parameter.default is REQUIRED:
            raise ConfigError(f'missing parameter {key!r}')
        default = parameter.default  # in its checked form too (a list becomes a tuple)
        return parameter.check(key, default) if parameter.check else default
    value = typed(key, flat[key], parameter.kind)
    return parameter.check(key, value) if parameter.check else value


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
    contacts_value = flat.get('contacts', _default('contacts'))
    names = [typed('contacts', n, str) for n in typed('contacts', contacts_value, list)]
    if not names:
        raise ConfigError("parameter 'contacts' must name at least one contact")
    if len(set(names)) != len(names):
        raise ConfigError(f"parameter 'contacts' lists a name twice: {names}")
    for name in names:
        if '.' in name or not re.fullmatch(r'[A-Za-z_][A-Za-z0-9_]*', name):
            raise ConfigError(f"parameter 'contacts': {name!r} is not a valid parameter name")
    flat = {key: value for key, value in flat.items() if not is_ros_parameter(key)}
    valid = [p.key for p in PARAMETERS] + [f'{n}.{p.key}' for n in names
                                           for p in CONTACT_PARAMETERS]
    for key in flat:
        if key not in valid:
            prefix = key.split('.', 1)[0]
            if '.' in key and prefix not in names and prefix not in GROUPS:
                hint = f' ({prefix!r} is not listed in contacts: {names})'
            else:
                hint = suggest(key, valid)
            raise ConfigError(f'unknown parameter {key!r}{hint}')
    values = {p.key: _value(p, p.key, flat) for p in PARAMETERS if p.key != 'contacts'}
    contacts = tuple(
        ContactParams(name=name, **{p.attribute: _value(p, f'{name}.{p.key}', flat)
                                    for p in CONTACT_PARAMETERS})
        for name in names)
    if not any(c.support for c in contacts):
        raise ConfigError("parameter 'contacts': at least one contact must have support: true")
    def group(prefix: str) -> dict[str, Any]:
        return {key.split('.', 1)[1]: value for key, value in values.items()
                if key.startswith(f'{prefix}.')}
    top = {key: value for key, value in values.items()
           if key.split('.', 1)[0] not in GROUPS or '.' not in key}
    top['world_frame'] = top['world_frame'] or _default('world_frame')
    return Params(contacts=contacts, base=BaseParams(**group('base')),
                  events=EventParams(**group('events')), **top)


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
