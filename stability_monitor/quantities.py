"""Every output quantity, once: name, kind, CSV columns, topic, label, colour.

The CSV columns (:mod:`.io.table`), the output topics and their values (:mod:`.outputs`,
the node and ``analyze``'s bag), the node's markers, the plot and the demo's view are all
derived from :data:`QUANTITIES`, in its order. A new output is one entry here plus its
formula (an array of :class:`~stability_monitor.core.criteria.Criteria` named by
``attribute``; for a ground point, its row in the kernels, :data:`GROUND_POINTS`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .core.criteria import GROUND_POINTS, Criteria

POINT = 'geometry_msgs/msg/PointStamped'
VECTOR = 'geometry_msgs/msg/Vector3Stamped'
WRENCH = 'geometry_msgs/msg/WrenchStamped'
POLYGON = 'geometry_msgs/msg/PolygonStamped'
POLYGON_TOPIC = 'support_polygon'

#: Kinds: a point in space (3 columns, PointStamped), a point on a plane (2 columns,
#: PointStamped at the plane's height), a vector (3 columns, Vector3Stamped), a signed
#: margin (1 column; Vector3Stamped: the vector to the boundary, then the distance), a
#: wrench (6 columns, WrenchStamped), a scalar (1 column, CSV only).
POSITION, GROUND, VECTOR3, MARGIN, WRENCH6, SCALAR = (
    'position', 'ground', 'vector', 'margin', 'wrench', 'scalar')
_AXES: dict[str, tuple[str, ...]] = {
    POSITION: ('x', 'y', 'z'), GROUND: ('x', 'y'), VECTOR3: ('x', 'y', 'z'),
    WRENCH6: ('force_x', 'force_y', 'force_z', 'torque_x', 'torque_y', 'torque_z'),
    MARGIN: ('',), SCALAR: ('',)}


@dataclass(frozen=True)
class Quantity:
    """One output quantity.

    Attributes:
        name: Its one name (``capture_point``).
        kind: :data:`POSITION`, :data:`GROUND`, :data:`VECTOR3`, :data:`MARGIN`,
            :data:`WRENCH6` or :data:`SCALAR`.
        csv: CSV column prefix (``cp`` gives ``cp_x, cp_y``), a scalar's column; with
            ``per_contact``, ``{c}`` stands for the contact (``cop_{c}``); '' for none.
        attribute: The :class:`~stability_monitor.core.criteria.Criteria` array holding it
            (default: ``name``); for a margin, the ground point it belongs to.
        topic: Output topic relative to the node's namespace ('' for CSV only); with
            ``per_contact``, under the contact's name (``<contact>/<topic>``).
        label: What a person reads (plot, demo, markers).
        colour: ``#rrggbb`` for the plot, the markers and the demo ('' for none).
        unit: Its unit, for labels and docs.
        per_contact: One per contact; ``attribute`` is (n, C, k).
        csv_axes: The column suffixes written to the CSV, one per value ('' skips it);
            default: every value, named by the kind's axes.
        z_attribute: For a ground point's topic, the Criteria array of its height.
    """

    name: str
    kind: str
    csv: str
    attribute: str = ''
    topic: str = ''
    label: str = ''
    colour: str = ''
    unit: str = ''
    per_contact: bool = False
    csv_axes: tuple[str, ...] = ()
    z_attribute: str = 'ground_z'

    @property
    def source(self) -> str:
        """The Criteria attribute."""
        return self.attribute or self.name

    @property
    def msgtype(self) -> str:
        """The topic's message type."""
        if self.kind in (POSITION, GROUND):
            return POINT
        return WRENCH if self.kind == WRENCH6 else VECTOR

    def columns(self, contacts: Sequence[str] = ()) -> tuple[str, ...]:
        """Its CSV columns."""
        names = self.csv_axes or _AXES[self.kind]
        suffixes = [names[k] for k in self.csv_values()]
        prefixes = [self.csv.format(c=c) for c in contacts] if self.per_contact \
            else [self.csv]
        return tuple(f'{p}_{s}' if s else p for p in prefixes for s in suffixes)

    def csv_values(self) -> list[int]:
        """Which of its values go to the CSV (indices into its values)."""
        if not self.csv:
            return []
        if not self.csv_axes:
            return list(range(len(_AXES[self.kind])))
        return [k for k, s in enumerate(self.csv_axes) if s]


def _point(name: str, csv: str, label: str, colour: str) -> Quantity:
    return Quantity(name, GROUND, csv, topic=name, label=label, colour=colour, unit='m')


#: The ground points, in the kernels' order, with their look.
POINTS: tuple[Quantity, ...] = (
    _point('cop', 'cop', 'CoP (measured)', '#1f77b4'),
    _point('zmp', 'zmp', 'ZMP (model)', '#ff7f0e'),
    _point('fri', 'fri', 'FRI point', '#d62728'),
    _point('zram', 'zram', 'ZRAM / CMP', '#2ca02c'),
    _point('gcom', 'gcom', 'GCoM', '#7f7f7f'),
    _point('capture_point', 'cp', 'capture point', '#9467bd'),
)
assert tuple(p.name for p in POINTS) == GROUND_POINTS


def _point_of(name: str) -> Quantity:
    return next(p for p in POINTS if p.name == name)


def margins_of(points: Sequence[Quantity]) -> tuple[Quantity, ...]:
    """The signed margin of each ground point (CSV ``<csv>_margin``, ``<topic>/margin``)."""
    return tuple(Quantity(f'{p.name}_margin', MARGIN, f'{p.csv}_margin', attribute=p.name,
                          topic=f'{p.topic}/margin', label=p.label, colour=p.colour, unit='m')
                 for p in points)


#: Every output, in CSV column and topic order (SPEC.md's columns first, extensions after).
QUANTITIES: tuple[Quantity, ...] = (
    Quantity('com', POSITION, 'com', topic='com', label='CoM', unit='m'),
    *(_point_of(name) for name in ('gcom', 'cop', 'zmp', 'fri', 'zram', 'capture_point')),
    Quantity('angular_momentum', VECTOR3, 'hg', attribute='hg', topic='angular_momentum',
             label='H_G', unit='kg m^2/s'),
    Quantity('angular_momentum_rate', VECTOR3, 'hgdot', attribute='hgdot',
             topic='angular_momentum_rate', label='Hdot_G (model)', unit='N m'),
    Quantity('angular_momentum_rate_measured', VECTOR3, 'hgdot_meas',
             attribute='hgdot_measured', topic='angular_momentum_rate/measured',
             label='Hdot_G (wrenches)', unit='N m'),
    *margins_of(POINTS),
    Quantity('zram_model', GROUND, 'zram_model', label='ZRAM (model reaction)', unit='m'),
    Quantity('step', VECTOR3, 'step', topic='recovery/step', label='step', unit='m'),
    Quantity('com_shift', VECTOR3, 'com_shift', topic='recovery/com_shift',
             label='CoM shift', unit='m'),
    Quantity('com_shift_residual', SCALAR, 'com_shift_residual', unit='N m'),
    Quantity('com_acceleration', VECTOR3, 'com_acc', attribute='com_acceleration_change',
             topic='recovery/com_acceleration', label='CoM accel. change', unit='m/s^2'),
    Quantity('com_acceleration_residual', SCALAR, 'com_acc_residual', unit='N m'),
    Quantity('level', SCALAR, 'level', label='diagnostic level'),
    Quantity('cop_per_contact', GROUND, 'cop_{c}', topic='cop', label='CoP of one contact',
             unit='m', per_contact=True, z_attribute='cop_per_contact_z'),
    Quantity('external_wrench', WRENCH6, 'ext', topic='external_wrench',
             label='external force', colour='#8c564b', unit='N, N m'),
    Quantity('fri_moment', VECTOR3, 'fri_moment', topic='fri/unbalanced_moment',
             label='FRI unbalanced moment', unit='N m'),
    Quantity('friction', VECTOR3, 'friction_{c}', topic='friction', label='friction use',
             unit='1', per_contact=True, csv_axes=('', '', 'margin')),
)


def by_name(name: str, quantities: Sequence[Quantity] = QUANTITIES) -> Quantity:
    """The quantity called ``name``."""
    for quantity in quantities:
        if quantity.name == name:
            return quantity
    raise KeyError(name)


def values(criteria: Criteria, quantity: Quantity) -> np.ndarray:
    """The quantity's numbers for every row: (n, k), per contact (n, C, k).

    A margin gives the signed distance; :func:`margin_vectors` the vector to the boundary.
    """
    n = len(criteria)
    if quantity.kind == MARGIN:
        return criteria.margins[:, GROUND_POINTS.index(quantity.source), None]
    data = np.asarray(getattr(criteria, quantity.source))
    if quantity.per_contact:
        return data.reshape(n, data.shape[1], -1)
    return data.reshape(n, -1)


def margin_vectors(criteria: Criteria, quantity: Quantity) -> np.ndarray:
    """For a margin: the vector from the point to the nearest boundary point, (n, 2)."""
    return criteria.margin_vectors[:, GROUND_POINTS.index(quantity.source)]
