"""Every stability criterion, vectorized over a batch of measured instants.

:class:`MeasuredBatch` holds what the per-sample, stateful part of the monitor measured
(kinematics, Pinocchio's centroidal quantities, wrenches in the world, active soles);
:func:`compute_criteria` turns it into the points, margins and recovery strategies of
SPEC.md with array operations only. The live node runs batches of one sample, ``analyze``
batches of thousands: the same code, elementwise, so both give the same numbers.

Formulas and their derivations are in :mod:`.physics` (the scalar reference versions);
the tests check both against independent computations.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .geometry import convex_hull, most_violated_edges, signed_margins_batch

#: Points whose margin is computed, in output order (CSV ``<name>_margin``).
MARGIN_POINTS = ('cop', 'zmp', 'fri', 'zram', 'gcom', 'cp')

#: Diagnostic flags (bits of :attr:`MeasuredBatch.flags` and :attr:`Criteria.flags`).
TIME_JUMP = 1
ACCELERATION_UNKNOWN = 2
NO_SUPPORT = 4
FAILED = 8
OUTSIDE = {'zram': 16, 'fri': 32, 'zmp': 64, 'cp': 128}
#: A support contact's state is unknown (no wrench since the start or a reset): the
#: support polygon, every margin and the FRI are undefined.
CONTACT_UNKNOWN = 256

#: Per-contact wrench states (:attr:`MeasuredBatch.wrench_state`).
WRENCH_OK, WRENCH_MISSING, WRENCH_INVALID = 0, 1, 2

#: Below this normal force [N] a ground point is undefined.
MIN_NORMAL_FORCE = 1e-6


class MeasuredBatch:
    """Preallocated arrays for up to ``capacity`` measured instants.

    Args:
        capacity: Number of rows.
        contacts: Number of contacts ``C``.
        max_sole_vertices: Most vertices of the active support soles together.
    """

    def __init__(self, capacity: int, contacts: int, max_sole_vertices: int) -> None:
        n, c = capacity, contacts
        self.capacity = capacity
        self.size = 0
        self.stamp_ns = np.zeros(n, dtype=np.int64)
        self.flags = np.zeros(n, dtype=np.int64)
        self.active = np.zeros((n, c), dtype=bool)
        self.wrench_state = np.zeros((n, c), dtype=np.int8)
        self.com = np.full((n, 3), np.nan)
        self.com_velocity = np.full((n, 3), np.nan)
        self.hg = np.full((n, 3), np.nan)
        self.dhg = np.full((n, 6), np.nan)  # m a_G, Hdot_G (NaN: accelerations unknown)
        self.fri_wrench = np.full((n, 9), np.nan)  # reconstructed R, Hdot_G, CoM
        self.force = np.full((n, c, 3), np.nan)  # world axes [N]
        self.torque = np.full((n, c, 3), np.nan)  # about the wrench frame origin [N m]
        self.origin = np.full((n, c, 3), np.nan)  # wrench frame origin in the world [m]
        self.sole_xy = np.full((n, max_sole_vertices, 2), np.nan)
        self.sole_count = np.zeros(n, dtype=np.int64)
        self.single_sole = np.zeros(n, dtype=bool)  # the soles are one ordered polygon

    def clear(self) -> None:
        """Empty the batch (rows are overwritten as they are filled)."""
        self.size = 0

    def failed(self, stamp_ns: int) -> None:
        """Append a row for an instant that could not be measured."""
        i = self.size
        self.stamp_ns[i] = stamp_ns
        self.flags[i] = FAILED
        self.active[i] = False
        self.wrench_state[i] = WRENCH_MISSING
        for array in (self.com, self.com_velocity, self.hg, self.dhg, self.fri_wrench,
                      self.force, self.torque, self.origin):
            array[i] = np.nan
        self.sole_count[i] = 0
        self.size += 1


@dataclass
class Criteria:
    """The criteria of ``n`` instants, as arrays (NaN where undefined).

    Points are ground points ``(n, 2)`` in world axes [m]; vectors ``(n, 3)`` in world axes.
    ``polygon`` is padded to ``(n, H + 1, 2)``: the first ``polygon_count[i]`` vertices
    counter-clockwise, then the first vertex repeated.
    """

    stamp_ns: np.ndarray
    flags: np.ndarray
    active: np.ndarray
    wrench_state: np.ndarray
    com: np.ndarray
    com_velocity: np.ndarray
    gcom: np.ndarray
    cop: np.ndarray
    cop_per_contact: np.ndarray  # (n, C, 2)
    zmp: np.ndarray
    fri: np.ndarray
    zram: np.ndarray
    zram_model: np.ndarray
    capture_point: np.ndarray
    hg: np.ndarray
    hgdot: np.ndarray
    hgdot_measured: np.ndarray
    ground_reaction_measured: np.ndarray
    polygon: np.ndarray
    polygon_count: np.ndarray
    margins: np.ndarray  # (n, 6), MARGIN_POINTS order
    margin_vectors: np.ndarray  # (n, 6, 2)
    step: np.ndarray
    com_shift: np.ndarray
    com_shift_residual: np.ndarray
    com_acceleration_change: np.ndarray
    com_acceleration_residual: np.ndarray

    def __len__(self) -> int:
        return len(self.stamp_ns)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (..., 3) arrays (``np.cross`` is slow on small arrays)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.asarray((a * b).sum(axis=-1))


def ground_points(force: np.ndarray, moment: np.ndarray, about: np.ndarray,
                  ground_height: float) -> np.ndarray:
    """Ground point of each wrench (force, moment about ``about``); see physics.py.

    ``p_x = c_x + (dz f_x - tau_y) / f_z``, ``p_y = c_y + (dz f_y + tau_x) / f_z``,
    ``dz = h - c_z``; NaN where ``|f_z|`` is below :data:`MIN_NORMAL_FORCE`.
    """
    fz = force[..., 2]
    with np.errstate(divide='ignore', invalid='ignore'):
        inverse = 1.0 / fz
    inverse[~(np.abs(fz) > MIN_NORMAL_FORCE)] = np.nan
    dz = ground_height - about[..., 2]
    out = np.empty((*force.shape[:-1], 2))
    out[..., 0] = about[..., 0] + (dz * force[..., 0] - moment[..., 1]) * inverse
    out[..., 1] = about[..., 1] + (dz * force[..., 1] + moment[..., 0]) * inverse
    return out


def _polygons(batch: MeasuredBatch, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Support polygons, padded and closed: ``(n, H + 1, 2)`` and vertex counts ``(n,)``."""
    hulls: list[np.ndarray] = []
    for i in range(n):
        count = int(batch.sole_count[i])
        vertices = batch.sole_xy[i, :count]
        if count == 0:
            hulls.append(vertices)
        elif batch.single_sole[i]:
            hulls.append(vertices)  # one sole: already a convex, counter-clockwise polygon
        else:
            hulls.append(convex_hull(vertices))
    width = max((len(h) for h in hulls), default=0) + 1
    polygon = np.full((n, width, 2), np.nan)
    counts = np.zeros(n, dtype=np.int64)
    for i, hull in enumerate(hulls):
        m = len(hull)
        counts[i] = m
        if m:
            polygon[i, :m] = hull
            polygon[i, m:] = hull[0]
    return polygon, counts


def solve_cross(b: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Row-wise minimum-norm ``x`` with ``x × b = c`` and the residual ``|b·c| / |b|``."""
    b2 = (b * b).sum(axis=-1)
    with np.errstate(divide='ignore', invalid='ignore'):
        inverse = 1.0 / b2
    inverse[~(b2 > 1e-18)] = np.nan
    return _cross(b, c) * inverse[..., None], np.abs((b * c).sum(axis=-1)) * np.sqrt(inverse)


def step_to_capture(zram: np.ndarray, zram_margin: np.ndarray, polygon: np.ndarray,
                    counts: np.ndarray, com: np.ndarray, force: np.ndarray, sigma: np.ndarray,
                    h: float) -> np.ndarray:
    """Strategy 1, row-wise (derivation: :func:`.physics.step_to_capture`).

    Args:
        zram: (n, 2) ZRAM points [m].
        zram_margin: (n,) their signed margins [m].
        polygon: (n, H + 1, 2) padded, closed support polygons [m].
        counts: (n,) vertex counts.
        com: (n, 3) CoM [m].
        force: (n, 3) support reaction R [N].
        sigma: (n, 3) every other moment about G [N m].
        h: Ground height [m].

    Returns:
        (n, 3) edge shifts ``d (k × e)``: zero where the ZRAM point is inside, NaN where
        undefined.
    """
    n = len(zram)
    step = np.zeros((n, 3))
    defined = np.isfinite(zram).all(axis=1) & (counts >= 3) & np.isfinite(force).all(axis=1)
    step[~defined] = np.nan
    rows = np.flatnonzero(defined & (zram_margin < 0.0))
    if len(rows) == 0:
        return step
    start = polygon[rows, :-1]
    edge = polygon[rows, 1:] - start
    length = np.hypot(edge[..., 0], edge[..., 1])
    j = most_violated_edges(zram[rows], polygon[rows])
    pick = np.arange(len(rows))
    e2 = edge[pick, j] / length[pick, j][:, None]
    e = np.column_stack([e2, np.zeros(len(rows))])
    normal = np.column_stack([-e2[:, 1], e2[:, 0], np.zeros(len(rows))])  # k × e
    corner = np.column_stack([start[pick, j], np.full(len(rows), h)])
    denominator = _dot(e, _cross(normal, force[rows]))
    numerator = -_dot(e, _cross(corner - com[rows], force[rows]) + sigma[rows])
    ok = np.abs(denominator) > 1e-12
    d = np.where(ok, numerator / np.where(ok, denominator, 1.0), np.nan)
    step[rows] = d[:, None] * normal
    return step


def compute_criteria(batch: MeasuredBatch, *, mass: float, gravity: float,
                     ground_height: float, support: np.ndarray) -> Criteria:
    """Every criterion for the ``batch.size`` rows of ``batch``.

    Args:
        batch: The measured instants.
        mass: Total mass ``m`` [kg].
        gravity: Gravity magnitude ``g`` [m/s^2] (along -z).
        ground_height: Ground height ``h`` [m].
        support: (C,) whether each contact counts in the support polygon.
    """
    n, h = batch.size, ground_height
    active = batch.active[:n]
    com = batch.com[:n]
    force = batch.force[:n]
    torque = batch.torque[:n]
    origin = batch.origin[:n]
    weight = np.array([0.0, 0.0, mass * gravity])

    # Measured wrenches: moments about G (ZRAM paper Eq. 5) and the support reaction.
    measured = ~np.isnan(force).any(axis=-1)  # (n, C)
    all_measured = measured.all(axis=1)
    moment_at_com = torque + _cross(origin - com[:, None, :], force)
    zeroed_force = np.where(measured[..., None], force, 0.0)
    zeroed_moment = np.where(measured[..., None], moment_at_com, 0.0)
    support_rows = active & support[None, :]
    support_force = zeroed_force[:, support].sum(axis=1)
    support_moment = zeroed_moment[:, support].sum(axis=1)
    total_force = zeroed_force.sum(axis=1)
    hgdot_measured = zeroed_moment.sum(axis=1)
    hgdot_measured[~all_measured] = np.nan
    any_support = support_rows.any(axis=1)
    valid = all_measured & any_support

    # Every ground point in one go: model ZMP and ZRAM (R = m a_G - m g_vec, moment
    # Hdot_G about G), FRI (the stance-fixed reconstruction), measured CoP and ZRAM, and
    # each contact's own CoP.
    dhg = batch.dhg[:n]
    model_reaction = dhg[:, :3] + weight
    hgdot = dhg[:, 3:]
    fri_wrench = batch.fri_wrench[:n]
    zero = np.zeros((n, 3))
    c = force.shape[1]
    forces = np.concatenate([np.stack([model_reaction, model_reaction, fri_wrench[:, :3],
                                       support_force, support_force], axis=1), force], axis=1)
    moments = np.concatenate([np.stack([hgdot, zero, fri_wrench[:, 3:6], support_moment,
                                        zero], axis=1), torque], axis=1)
    abouts = np.concatenate([np.stack([com, com, fri_wrench[:, 6:], com, com], axis=1),
                             origin], axis=1)
    grounds = ground_points(forces, moments, abouts, h)  # (n, 5 + C, 2)
    zmp, zram_model, fri = grounds[:, 0], grounds[:, 1], grounds[:, 2]
    cop, zram = grounds[:, 3], grounds[:, 4]
    cop[~valid] = np.nan
    zram[~valid] = np.nan
    cop_per_contact = grounds[:, 5:5 + c]
    cop_per_contact[~(support_rows & measured)] = np.nan

    gcom = com[:, :2].copy()
    height = com[:, 2] - h
    scale = np.sqrt(np.where(height > 1e-6, height, np.nan) / gravity)  # 1 / omega
    capture = gcom + batch.com_velocity[:n, :2] * scale[:, None]

    polygon, counts = _polygons(batch, n)
    points = np.stack([cop, zmp, fri, zram, gcom, capture], axis=1)
    margins, vectors = signed_margins_batch(points, polygon, counts)

    # Recovery strategies from the measured wrenches, with P the measured CoP.
    cop3 = np.empty((n, 3))
    cop3[:, :2] = cop
    cop3[:, 2] = h
    com_to_cop = cop3 - com
    sigma = hgdot_measured - _cross(com_to_cop, support_force)
    step = step_to_capture(zram, margins[:, 3], polygon, counts, com, support_force, sigma, h)
    step[~valid] = np.nan
    total_force[~valid] = np.nan
    solutions, residuals = solve_cross(np.stack([total_force, com_to_cop], axis=1),
                                        hgdot_measured[:, None, :])
    shift, shift_residual = solutions[:, 0], residuals[:, 0]
    change, change_residual = solutions[:, 1], residuals[:, 1]

    # Nothing non-finite leaves: an overflow (a division by f_z or |b|^2 just above its
    # threshold) is as undefined as a NaN. Everything else is built from finite inputs
    # (bounded by measure()) without division.
    for array in (grounds, solutions, residuals, step, margins, vectors):
        array[np.isinf(array)] = np.nan

    flags = batch.flags[:n].copy()
    flags[~any_support & (flags & CONTACT_UNKNOWN == 0)] |= NO_SUPPORT
    outside = margins[:, [MARGIN_POINTS.index(name) for name in OUTSIDE]] < 0.0
    flags |= (outside * np.array(list(OUTSIDE.values()))).sum(axis=1)
    return Criteria(
        stamp_ns=batch.stamp_ns[:n].copy(), flags=flags, active=active.copy(),
        wrench_state=batch.wrench_state[:n].copy(), com=com.copy(),
        com_velocity=batch.com_velocity[:n].copy(), gcom=gcom, cop=cop,
        cop_per_contact=cop_per_contact, zmp=zmp, fri=fri, zram=zram, zram_model=zram_model,
        capture_point=capture, hg=batch.hg[:n].copy(), hgdot=hgdot.copy(),
        hgdot_measured=hgdot_measured, ground_reaction_measured=np.where(
            valid[:, None], support_force, np.nan),
        polygon=polygon, polygon_count=counts, margins=margins, margin_vectors=vectors,
        step=step, com_shift=shift, com_shift_residual=shift_residual,
        com_acceleration_change=change / mass, com_acceleration_residual=change_residual)
