"""The output registry: every table, topic and view is derived from it, so a new output is
one entry (plus its formula), and SPEC.md's names come out of it unchanged."""

from __future__ import annotations

import numpy as np

from stability_monitor.core import StabilityMonitor
from stability_monitor.core.criteria import Criteria
from stability_monitor.io.table import ResultTable, csv_columns
from stability_monitor.outputs import row_values, stream_values, streams
from stability_monitor.quantities import GROUND, POINT, QUANTITIES, VECTOR, WRENCH, Quantity

#: SPEC.md "Offline analysis": the columns every CSV has, in this order.
SPEC_COLUMNS = (
    't', 'contacts', 'com_x', 'com_y', 'com_z', 'gcom_x', 'gcom_y', 'cop_x', 'cop_y', 'zmp_x',
    'zmp_y', 'fri_x', 'fri_y', 'zram_x', 'zram_y', 'cp_x', 'cp_y', 'hg_x', 'hg_y', 'hg_z',
    'hgdot_x', 'hgdot_y', 'hgdot_z', 'hgdot_meas_x', 'hgdot_meas_y', 'hgdot_meas_z',
    'cop_margin', 'zmp_margin', 'fri_margin', 'zram_margin', 'gcom_margin', 'cp_margin')
#: SPEC.md "Outputs": topic -> type.
SPEC_TOPICS = {
    'com': POINT, 'gcom': POINT, 'cop': POINT, 'zmp': POINT, 'fri': POINT, 'zram': POINT,
    'capture_point': POINT, 'angular_momentum': VECTOR, 'angular_momentum_rate': VECTOR,
    'angular_momentum_rate/measured': VECTOR, 'recovery/step': VECTOR,
    'recovery/com_shift': VECTOR, 'recovery/com_acceleration': VECTOR,
    **{f'{p}/margin': VECTOR for p in ('cop', 'zmp', 'fri', 'zram', 'gcom', 'capture_point')}}
#: SPEC.md "More outputs".
MORE_TOPICS = {
    'external_wrench': WRENCH, 'fri/unbalanced_moment': VECTOR,
    **{f'{c}/{t}': m for c in ('left_foot', 'right_foot')
       for t, m in (('cop', POINT), ('friction', VECTOR))}}
MORE_COLUMNS = (
    'ext_force_x', 'ext_force_y', 'ext_force_z', 'ext_torque_x', 'ext_torque_y',
    'ext_torque_z', 'fri_moment_x', 'fri_moment_y', 'fri_moment_z',
    'friction_left_foot_margin', 'friction_right_foot_margin')


def _criteria(monitor: StabilityMonitor) -> Criteria:
    """Criteria of a few made-up rows (no physics needed to test the plumbing)."""
    batch = monitor.new_batch(3)
    for k in range(3):
        batch.failed(k)
    rng = np.random.default_rng(3)
    criteria = monitor.finish(batch)
    for name, value in vars(criteria).items():
        if isinstance(value, np.ndarray) and value.dtype == float:
            setattr(criteria, name, rng.normal(size=value.shape))
    return criteria


def test_spec_names_come_out_of_the_registry() -> None:
    contacts = ('left_foot', 'right_foot')
    columns = csv_columns(contacts)
    assert columns[:len(SPEC_COLUMNS)] == SPEC_COLUMNS
    assert set(MORE_COLUMNS) <= set(columns)
    assert {'cop_left_foot_x', 'cop_left_foot_y', 'cop_right_foot_x',
            'cop_right_foot_y'} <= set(columns)
    assert len(set(columns)) == len(columns)
    assert {s.topic: s.msgtype for s in streams(contacts)} == {**SPEC_TOPICS, **MORE_TOPICS}
    names = [q.name for q in QUANTITIES]
    assert len(set(names)) == len(names)
    assert 'capture_point' in names
    assert 'cp' not in names


def test_a_new_output_is_one_entry(monitor: StabilityMonitor) -> None:
    """A made-up ground point (its formula here: an existing array) added to the registry
    appears in the CSV columns and values, the topics and their values, at its place."""
    extra = Quantity('made_up_point', GROUND, 'mup', attribute='zram_model',
                     topic='made_up_point', label='made-up point', colour='#000000')
    registry = (*QUANTITIES, extra)
    criteria = _criteria(monitor)
    contacts = monitor.contact_names
    assert csv_columns(contacts, registry) == (*csv_columns(contacts), 'mup_x', 'mup_y')
    published = streams(contacts, registry)
    assert published[:-1] == streams(contacts)
    assert published[-1].topic == 'made_up_point'
    assert published[-1].msgtype == POINT
    values = stream_values(criteria, published[-1])
    assert np.array_equal(values[:, :2], criteria.zram_model)
    assert np.array_equal(values[:, 2], criteria.ground_z)
    table = ResultTable(contacts, quantities=registry)
    table.add(criteria, contacts)
    assert np.array_equal(table.column('mup_y'), criteria.zram_model[:, 1])
    assert np.array_equal(table.column('cp_margin'), criteria.margins[:, 5])
    assert np.array_equal(table.column('level'), criteria.level)


def test_row_values_are_stream_values_row_by_row(monitor: StabilityMonitor) -> None:
    """The node's per-row values equal the column values analyze writes, NaN as None."""
    rng = np.random.default_rng(2)
    batch = monitor.new_batch(3)
    for _ in range(3):
        batch.failed(1)
    criteria = monitor.finish(batch)
    for name in criteria.__dataclass_fields__:
        array = getattr(criteria, name)
        if array.dtype == float:
            array[...] = rng.normal(size=array.shape)
    criteria.cop[1, 0] = np.nan
    criteria.margins[2, 1] = np.nan
    criteria.cop_per_contact_z[0, 1] = np.nan
    published = streams(monitor.contact_names)
    columns = [stream_values(criteria, s) for s in published]
    undefined = 0
    for row in range(3):
        for values, column in zip(row_values(criteria, row, published), columns, strict=True):
            if np.isfinite(column[row]).all():
                assert values == column[row].tolist()
            else:
                assert values is None
                undefined += 1
    assert undefined >= 3
