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

from .geometry import convex_hull

#: Points whose margin is computed, in output order (CSV ``<name>_margin``).
MARGIN_POINTS = ('cop', 'zmp', 'fri', 'zram', 'gcom', 'cp')

#: Diagnostic flags (bits of :attr:`MeasuredBatch.flags` and :attr:`Criteria.flags`).
TIME_JUMP = 1
ACCELERATION_UNKNOWN = 2
NO_SUPPORT = 4
FAILED = 8
OUTSIDE = {'zram': 16, 'fri': 32, 'zmp': 64, 'cp': 128}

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
    ok = np.abs(fz) > MIN_NORMAL_FORCE
    inverse = np.where(ok, 1.0 / np.where(ok, fz, 1.0), np.nan)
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


def signed_margins_batch(points: np.ndarray, polygon: np.ndarray, counts: np.ndarray
                         ) -> tuple[np.ndarray, np.ndarray]:
    """Signed margins of ``K`` points per row against each row's polygon.

    Args:
        points: (n, K, 2) [m]; NaN points give NaN.
        polygon: (n, H + 1, 2) padded, closed polygons (see :class:`Criteria`).
        counts: (n,) vertex counts; rows with fewer than 3 vertices count every point as
            outside, rows with none give NaN.

    Returns:
        ``(margin (n, K), to_boundary (n, K, 2))``: positive inside; vector from the point
        to its nearest boundary point. Padding edges have zero length: their nearest point
        is a real vertex, and their inside test is neutral.
    """
    n, k = points.shape[:2]
    if polygon.shape[1] < 2:
        return np.full((n, k), np.nan), np.full((n, k, 2), np.nan)
    start = polygon[:, :-1]  # (n, H, 2)
    edge = polygon[:, 1:] - start
    ex, ey = edge[..., 0][:, None, :], edge[..., 1][:, None, :]  # (n, 1, H)
    length2 = ex * ex + ey * ey
    inverse = np.where(length2 > 0.0, 1.0 / np.where(length2 > 0.0, length2, 1.0), 0.0)
    px, py = points[..., 0][..., None], points[..., 1][..., None]  # (n, K, 1)
    rx = px - start[..., 0][:, None, :]
    ry = py - start[..., 1][:, None, :]
    t = np.minimum(np.maximum((rx * ex + ry * ey) * inverse, 0.0), 1.0)
    dx = t * ex - rx
    dy = t * ey - ry
    dist2 = dx * dx + dy * dy  # (n, K, H)
    dist2 = np.where(np.isnan(dist2), np.inf, dist2)
    best = np.argmin(dist2, axis=-1)[..., None]
    to_boundary = np.concatenate([np.take_along_axis(dx, best, -1),
                                  np.take_along_axis(dy, best, -1)], axis=-1)
    distance = np.sqrt(np.take_along_axis(dist2, best, -1)[..., 0])
    side = ex * ry - ey * rx
    inside = (np.where(np.isnan(side), 0.0, side) >= 0.0).all(axis=-1) & (counts >= 3)[:, None]
    margin = np.where(inside, distance, -distance)
    undefined = np.isnan(points).any(axis=-1) | (counts == 0)[:, None]
    margin[undefined] = np.nan
    to_boundary[undefined] = np.nan
    return margin, to_boundary


def _solve_cross(b: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Row-wise minimum-norm ``x`` with ``x × b = c`` and the residual ``|b·c| / |b|``."""
    b2 = _dot(b, b)
    ok = b2 > 1e-18
    inverse = np.where(ok, 1.0 / np.where(ok, b2, 1.0), np.nan)
    return _cross(b, c) * inverse[:, None], np.abs(_dot(b, c)) * np.sqrt(inverse)


def _step(zram: np.ndarray, zram_margin: np.ndarray, polygon: np.ndarray, counts: np.ndarray,
          com: np.ndarray, force: np.ndarray, sigma: np.ndarray, h: float) -> np.ndarray:
    """Strategy 1 (see :func:`.physics.step_to_capture`), row-wise."""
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
    rel = zram[rows][:, None, :] - start
    outward = -(edge[..., 0] * rel[..., 1] - edge[..., 1] * rel[..., 0])
    outward = np.where(length > 0.0, outward / np.where(length > 0.0, length, 1.0), -np.inf)
    j = np.argmax(outward, axis=1)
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

    # Model: R = m a_G - m g_vec, moment Hdot_G about G.
    dhg = batch.dhg[:n]
    model_reaction = dhg[:, :3] + weight
    hgdot = dhg[:, 3:]
    zmp = ground_points(model_reaction, hgdot, com, h)
    zram_model = ground_points(model_reaction, np.zeros((n, 3)), com, h)
    fri_wrench = batch.fri_wrench[:n]
    fri = ground_points(fri_wrench[:, :3], fri_wrench[:, 3:6], fri_wrench[:, 6:], h)

    # Measured wrenches: moments about G (ZRAM paper Eq. 5), support reaction, CoPs.
    measured = np.isfinite(force).all(axis=-1)  # (n, C)
    all_measured = measured.all(axis=1)
    moment_at_com = torque + _cross(origin - com[:, None, :], force)
    zeroed_force = np.where(measured[..., None], force, 0.0)
    zeroed_moment = np.where(measured[..., None], moment_at_com, 0.0)
    support_rows = active & support[None, :]
    support_force = (zeroed_force * support[None, :, None]).sum(axis=1)
    support_moment = (zeroed_moment * support[None, :, None]).sum(axis=1)
    total_force = zeroed_force.sum(axis=1)
    hgdot_measured = np.where(all_measured[:, None], zeroed_moment.sum(axis=1), np.nan)
    any_support = support_rows.any(axis=1)
    valid = all_measured & any_support
    cop = np.where(valid[:, None], ground_points(support_force, support_moment, com, h), np.nan)
    zram = np.where(valid[:, None], ground_points(support_force, np.zeros((n, 3)), com, h),
                    np.nan)
    cop_per_contact = np.where((support_rows & measured)[..., None],
                               ground_points(force, torque, origin, h), np.nan)

    gcom = com[:, :2].copy()
    height = com[:, 2] - h
    scale = np.sqrt(np.where(height > 1e-6, height, np.nan) / gravity)  # 1 / omega
    capture = gcom + batch.com_velocity[:n, :2] * scale[:, None]

    polygon, counts = _polygons(batch, n)
    points = np.stack([cop, zmp, fri, zram, gcom, capture], axis=1)
    margins, vectors = signed_margins_batch(points, polygon, counts)

    # Recovery strategies from the measured wrenches, with P the measured CoP.
    cop3 = np.column_stack([cop, np.full(n, h)])
    com_to_cop = cop3 - com
    sigma = hgdot_measured - _cross(com_to_cop, support_force)
    step = _step(zram, margins[:, 3], polygon, counts, com, support_force, sigma, h)
    step[~valid] = np.nan
    shift, shift_residual = _solve_cross(np.where(valid[:, None], total_force, np.nan),
                                         hgdot_measured)
    change, change_residual = _solve_cross(com_to_cop, hgdot_measured)

    flags = batch.flags[:n].copy()
    flags |= np.where(any_support, 0, NO_SUPPORT)
    for name, bit in OUTSIDE.items():
        flags |= np.where(margins[:, MARGIN_POINTS.index(name)] < 0.0, bit, 0)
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
