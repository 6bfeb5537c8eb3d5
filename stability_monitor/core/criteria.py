"""Every stability criterion for a batch of measured instants.

:class:`MeasuredBatch` holds what the per-sample, stateful part of the monitor measured
(kinematics, Pinocchio's centroidal quantities, wrenches in the world, active soles);
:func:`compute_criteria` turns it into the points, margins and recovery strategies of
SPEC.md. The live node runs batches of one sample, ``analyze`` batches of thousands: the
same compiled row kernel (:mod:`.kernels`), so both give the same numbers.

The formulas, with their derivations, are the kernels' (:mod:`.kernels`); the tests check
them against independent computations.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .flags import FAILED, WRENCH_MISSING
from .layout import CAPTURE_POINT, COP, FRI, GCOM, GROUND_POINTS, ZMP, ZRAM

__all__ = ['GROUND_POINTS', 'Criteria', 'MeasuredBatch', 'compute_criteria', 'warm_up']


class MeasuredBatch:
    """Preallocated arrays for up to ``capacity`` measured instants.

    Args:
        capacity: Number of rows.
        contacts: Number of contacts ``C``.
        max_sole_vertices: Most vertices of the active support soles together.
    """

    def __init__(self, capacity: int, contacts: int, max_sole_vertices: int,
                 nq: int = 7) -> None:
        n, c = capacity, contacts
        self.capacity = capacity
        self.size = 0
        self.stamp_ns = np.zeros(n, dtype=np.int64)
        self.q = np.full((n, nq), np.nan)  # the configuration measured (for /tf)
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
        # Every contact's force and moment about the world origin, summed, then delayed
        # like the differentiated accelerations (for the external wrench) [N, N m].
        self.contact_total = np.full((n, 6), np.nan)
        self.plane_point = np.full((n, c, 3), np.nan)  # contact (sole) frame origin [m]
        self.plane_normal = np.full((n, c, 3), np.nan)  # its z axis: the sole normal
        self.sole_xy = np.full((n, max_sole_vertices, 2), np.nan)
        self.sole_count = np.zeros(n, dtype=np.int64)
        self.single_sole = np.zeros(n, dtype=bool)  # the soles are one ordered polygon
        self.failed_rows: list[int] = []  # the rows made by failed(), in order

    def clear(self) -> None:
        """Empty the batch (rows are overwritten as they are filled)."""
        self.size = 0
        self.failed_rows = []

    def head(self) -> MeasuredBatch:
        """A copy of the rows filled so far, as a batch of that capacity (full)."""
        size = self.size
        copy = object.__new__(MeasuredBatch)
        for name, value in vars(self).items():  # every array holds one entry a row
            setattr(copy, name, value[:size].copy() if isinstance(value, np.ndarray)
                    else list(value) if isinstance(value, list) else value)
        copy.capacity = size
        return copy

    def failed(self, stamp_ns: int) -> None:
        """Append a row for an instant that could not be measured."""
        i = self.size
        self.set_failed(i, stamp_ns)
        self.failed_rows.append(i)
        self.size += 1

    def set_failed(self, rows: int | np.ndarray, stamps_ns: int | np.ndarray) -> None:
        """Rows ``rows`` as :meth:`failed` makes them (stamped ``stamps_ns``)."""
        self.stamp_ns[rows] = stamps_ns
        self.flags[rows] = FAILED
        self.active[rows] = False
        self.wrench_state[rows] = WRENCH_MISSING
        for array in (self.q, self.com, self.com_velocity, self.hg, self.dhg, self.fri_wrench,
                      self.force, self.torque, self.origin, self.plane_point,
                      self.plane_normal, self.contact_total):
            array[rows] = np.nan
        self.sole_count[rows] = 0


@dataclass
class Criteria:
    """The criteria of ``n`` instants, as arrays (NaN where undefined).

    Points are ground points ``(n, 2)`` in world axes [m], on the support plane at height
    ``ground_z`` [m]; vectors ``(n, 3)`` in world axes. ``polygon`` is padded to
    ``(n, H + 1, 2)``: the first ``polygon_count[i]`` vertices counter-clockwise, then the
    first vertex repeated. Per contact: ``cop_per_contact`` (n, C, 2) on its own sole plane
    (height ``cop_per_contact_z``), ``friction`` (n, C, 3): tangential over normal force
    (x, y) and the margin ``mu - |f_t| / f_n``.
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
    cop_per_contact_z: np.ndarray  # (n, C)
    friction: np.ndarray  # (n, C, 3)
    ground_z: np.ndarray  # (n,)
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
    margins: np.ndarray  # (n, P), GROUND_POINTS order
    margin_vectors: np.ndarray  # (n, P, 2)
    step: np.ndarray
    com_shift: np.ndarray
    com_shift_residual: np.ndarray
    com_acceleration_change: np.ndarray
    com_acceleration_residual: np.ndarray
    external_wrench: np.ndarray  # (n, 6): force [N], torque about the CoM [N m]
    fri_moment: np.ndarray  # (n, 3) [N m]
    q: np.ndarray  # (n, nq): the configuration (NaN where the sample failed)

    def __len__(self) -> int:
        return len(self.stamp_ns)

    @property
    def level(self) -> np.ndarray:
        """Diagnostic level per row: 2 (ERROR) failed, 1 (WARN) anything flagged, else 0."""
        flags = self.flags
        warned = ((flags & ~FAILED) != 0) | (self.wrench_state != 0).any(axis=1)
        return np.where((flags & FAILED) != 0, 2, np.where(warned, 1, 0))


def compute_criteria(batch: MeasuredBatch, *, mass: float, gravity: float,
                     ground_height: float, support: np.ndarray,
                     friction_coefficients: np.ndarray) -> Criteria:
    """Every criterion for the ``batch.size`` rows of ``batch``.

    Per row: :func:`.kernels.criteria_rows`. Nothing non-finite comes out: an overflow is
    as undefined as a NaN.

    Args:
        batch: The measured instants.
        mass: Total mass ``m`` [kg].
        gravity: Gravity magnitude ``g`` [m/s^2] (along -z).
        ground_height: Ground height ``h`` [m].
        support: (C,) whether each contact counts in the support polygon.
        friction_coefficients: (C,) each contact's ``mu``.
    """
    from . import kernels  # numba: not for what only reads criteria (see .layout)

    n = batch.size
    c = batch.force.shape[1]
    flags = np.empty(n, dtype=np.int64)
    points = np.empty((n, len(GROUND_POINTS), 2))
    ground_z = np.empty(n)
    zram_model = np.empty((n, 2))
    per_contact = np.empty((n, c, 6))
    polygon = np.empty((n, batch.sole_xy.shape[1] + 1, 2))
    counts = np.empty(n, dtype=np.int64)
    margins = np.empty((n, len(GROUND_POINTS)))
    vectors = np.empty((n, len(GROUND_POINTS), 2))
    vectors3 = np.empty((n, kernels.VECTORS, 3))
    residuals = np.empty((n, 2))
    widest = kernels.criteria_rows(
        n, float(mass), float(gravity), float(ground_height),
        np.ascontiguousarray(support, dtype=np.bool_),
        np.ascontiguousarray(friction_coefficients, dtype=float), batch.flags, batch.active,
        batch.com, batch.com_velocity, batch.dhg, batch.fri_wrench, batch.force,
        batch.torque, batch.origin, batch.contact_total, batch.plane_point,
        batch.plane_normal, batch.sole_xy,
        batch.sole_count, batch.single_sole, flags, points, ground_z, zram_model,
        per_contact, polygon, counts, margins, vectors, vectors3, residuals)
    com = batch.com[:n].copy()
    cop = kernels.CONTACT_COP
    return Criteria(
        stamp_ns=batch.stamp_ns[:n].copy(), flags=flags, active=batch.active[:n].copy(),
        wrench_state=batch.wrench_state[:n].copy(), com=com,
        com_velocity=batch.com_velocity[:n].copy(), gcom=points[:, GCOM],
        cop=points[:, COP], cop_per_contact=per_contact[:, :, cop:cop + 2],
        cop_per_contact_z=per_contact[:, :, cop + 2],
        friction=per_contact[:, :, kernels.CONTACT_FRICTION:], ground_z=ground_z,
        zmp=points[:, ZMP], fri=points[:, FRI], zram=points[:, ZRAM], zram_model=zram_model,
        capture_point=points[:, CAPTURE_POINT], hg=batch.hg[:n].copy(),
        hgdot=batch.dhg[:n, 3:].copy(), hgdot_measured=vectors3[:, kernels.HGDOT_MEASURED],
        ground_reaction_measured=vectors3[:, kernels.REACTION],
        polygon=polygon[:, :widest + 1], polygon_count=counts, margins=margins,
        margin_vectors=vectors, step=vectors3[:, kernels.STEP],
        com_shift=vectors3[:, kernels.COM_SHIFT], com_shift_residual=residuals[:, 0],
        com_acceleration_change=vectors3[:, kernels.COM_ACCELERATION],
        com_acceleration_residual=residuals[:, 1],
        external_wrench=vectors3[:, kernels.EXTERNAL_FORCE:kernels.EXTERNAL_TORQUE + 1]
        .reshape(n, 6), fri_moment=vectors3[:, kernels.FRI_MOMENT], q=batch.q[:n].copy())


def cache_misses(dispatchers: tuple[Any, ...]) -> int:
    """How many times numba found nothing usable in its cache for these kernels."""
    return sum(sum(kernel.stats.cache_misses.values()) for kernel in dispatchers)


def warm_up() -> bool:
    """Load the compiled criteria kernel now rather than at the first batch.

    From numba's on-disk cache that takes about half a second; the first time (once per
    installation and source change) numba compiles it, about 15 s. The measurement's
    kernels are loaded by :class:`.monitor.StabilityMonitor`.

    Returns:
        Whether it had to be compiled (nothing usable in the cache).
    """
    from . import kernels

    before = cache_misses((kernels.criteria_rows,))
    batch = MeasuredBatch(1, 1, 1)
    batch.failed(0)  # the row over
    compute_criteria(batch, mass=1.0, gravity=9.81, ground_height=0.0,
                     support=np.ones(1, dtype=bool), friction_coefficients=np.ones(1))
    return cache_misses((kernels.criteria_rows,)) > before
