"""The monitor's numbers one instant at a time, for the tests.

The package computes whole batches (:class:`~stability_monitor.core.criteria.Criteria`);
tests often want one instant as a record: :class:`StabilityResult`, from
:func:`update` (an aligned sample through the measurement, as the session does),
:func:`evaluate` (a known state, no estimation) or :func:`result` (a row of criteria).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from stability_monitor.core import GROUND_POINTS, Sample, StabilityMonitor, WrenchSample
from stability_monitor.core.criteria import Criteria
from stability_monitor.core.diagnostics import describe
from stability_monitor.core.flags import WRENCH_MISSING, WRENCH_OK


@dataclass
class StabilityResult:
    """Everything the monitor computes at one instant (NaN where undefined).

    Points are on the ground plane, in world axes [m]; vectors in world axes.

    Attributes:
        stamp_ns: The joint-state header stamp [ns].
        contacts: Names of the active contacts, in parameter order.
        com: CoM [m], (3,).
        com_velocity: CoM velocity [m/s], (3,).
        gcom: Ground projection of the CoM, (2,).
        cop: Net CoP of the active support contacts from the measured wrenches, (2,).
        cop_per_contact: CoP of each contact from its own wrench (NaN off contact).
        zmp: Model-based ZMP from the joint and base motion, (2,).
        fri: FRI point of the stance foot (single support only), (2,).
        zram: ZRAM point (= CMP) from the measured ground reaction, (2,).
        zram_model: ZRAM point from the model ground reaction ``m (a - g)``, (2,).
        capture_point: Instantaneous capture point, (2,).
        hg: Centroidal angular momentum ``H_G`` [kg m^2/s], (3,).
        hgdot: ``Hdot_G`` from the model [N m], (3,).
        hgdot_measured: ``Hdot_G`` from every measured wrench (ZRAM paper Eq. 5), (3,).
        ground_reaction_measured: Sum of the support contacts' forces ``R`` [N], (3,).
        ground_height: Height of the support plane the points lie on [m].
        external_wrench: Estimated external force [N] and torque about the CoM [N m], (6,).
        fri_moment: The FRI's unbalanced moment [N m], (3,).
        friction: Per contact: tangential over normal force (x, y), friction margin.
        support_polygon: Convex hull of the active support soles, (H, 2), CCW.
        margins: Per point of :data:`GROUND_POINTS`, signed distance to the polygon
            boundary [m] (positive inside).
        margin_vectors: Per point, vector from the point to its nearest boundary point, (2,).
        step: Strategy 1 edge shift ``d (k × e)`` [m], (3,); zero when the ZRAM is inside.
        com_shift: Strategy 2 ``GG'`` [m], (3,); ``com_shift_residual`` [N m].
        com_acceleration_change: Strategy 3 ``a' - a`` [m/s^2], (3,);
            ``com_acceleration_residual`` [N m].
        diagnostics: ``(level, message)`` pairs, level in OK / WARN / ERROR.
    """

    stamp_ns: int
    contacts: tuple[str, ...]
    com: np.ndarray
    com_velocity: np.ndarray
    gcom: np.ndarray
    cop: np.ndarray
    cop_per_contact: dict[str, np.ndarray]
    zmp: np.ndarray
    fri: np.ndarray
    zram: np.ndarray
    zram_model: np.ndarray
    capture_point: np.ndarray
    hg: np.ndarray
    hgdot: np.ndarray
    hgdot_measured: np.ndarray
    ground_reaction_measured: np.ndarray
    ground_height: float
    external_wrench: np.ndarray
    fri_moment: np.ndarray
    friction: dict[str, np.ndarray]
    support_polygon: np.ndarray
    margins: dict[str, float]
    margin_vectors: dict[str, np.ndarray]
    step: np.ndarray
    com_shift: np.ndarray
    com_shift_residual: float
    com_acceleration_change: np.ndarray
    com_acceleration_residual: float
    diagnostics: list[tuple[int, str]] = field(default_factory=list)

    @property
    def level(self) -> int:
        """Worst diagnostic level."""
        return max((level for level, _ in self.diagnostics), default=0)


def result(monitor: StabilityMonitor, criteria: Criteria, i: int) -> StabilityResult:
    """Row ``i`` of ``criteria`` as a :class:`StabilityResult`."""
    count = int(criteria.polygon_count[i])
    margins = criteria.margins[i]
    return StabilityResult(
        stamp_ns=int(criteria.stamp_ns[i]),
        contacts=tuple(n for n, a in zip(monitor.contact_names, criteria.active[i],
                                         strict=True) if a),
        com=criteria.com[i], com_velocity=criteria.com_velocity[i],
        gcom=criteria.gcom[i], cop=criteria.cop[i],
        cop_per_contact={n: criteria.cop_per_contact[i, k]
                         for k, n in enumerate(monitor.contact_names)},
        zmp=criteria.zmp[i], fri=criteria.fri[i], zram=criteria.zram[i],
        zram_model=criteria.zram_model[i], capture_point=criteria.capture_point[i],
        hg=criteria.hg[i], hgdot=criteria.hgdot[i],
        hgdot_measured=criteria.hgdot_measured[i],
        ground_reaction_measured=criteria.ground_reaction_measured[i],
        ground_height=float(criteria.ground_z[i]),
        external_wrench=criteria.external_wrench[i], fri_moment=criteria.fri_moment[i],
        friction={n: criteria.friction[i, k] for k, n in enumerate(monitor.contact_names)},
        support_polygon=criteria.polygon[i, :count],
        margins={p: float(margins[k]) for k, p in enumerate(GROUND_POINTS)},
        margin_vectors={p: criteria.margin_vectors[i, k]
                        for k, p in enumerate(GROUND_POINTS)},
        step=criteria.step[i], com_shift=criteria.com_shift[i],
        com_shift_residual=float(criteria.com_shift_residual[i]),
        com_acceleration_change=criteria.com_acceleration_change[i],
        com_acceleration_residual=float(criteria.com_acceleration_residual[i]),
        diagnostics=describe(criteria, i, monitor.contact_names))


def update(monitor: StabilityMonitor, sample: Sample) -> StabilityResult:
    """Measure one aligned sample and compute its criteria alone.

    Raises:
        InputError: the sample cannot be used (see :meth:`StabilityMonitor.measure`).
    """
    batch = monitor.new_batch(1)
    monitor.measure(sample, batch)
    return result(monitor, monitor.finish(batch), 0)


def evaluate(monitor: StabilityMonitor, stamp_ns: int, q: np.ndarray, v: np.ndarray,
             a: np.ndarray | None, wrenches: list[WrenchSample | None],
             active: list[bool]) -> StabilityResult:
    """Every criterion for a known state (no estimation, no filter state touched).

    Args:
        stamp_ns: Stamp of the instant [ns].
        q: Pinocchio configuration (free-flyer base in the world).
        v: Pinocchio velocity (base twist in base axes, then joint rates).
        a: Pinocchio acceleration, or None when unknown (model ZMP, FRI and model
            ``Hdot_G`` are then undefined).
        wrenches: Per contact (parameter order), its wrench or None.
        active: Per contact, whether it is in contact.

    Raises:
        InputMismatchError: a wrench frame is not in the URDF.
    """
    for contact, wrench in zip(monitor.contacts, wrenches, strict=True):
        if wrench is not None:
            monitor.check_wrench(contact.params.name, wrench)
    batch = monitor.new_batch(1)
    states = [WRENCH_MISSING if w is None else WRENCH_OK for w in wrenches]
    monitor.fill_row(batch, stamp_ns, q, v, a, wrenches, active, 0, states)
    return result(monitor, monitor.finish(batch), 0)
