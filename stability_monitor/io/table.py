"""The ``stability.csv`` table: one row per joint-state sample (SPEC.md column names first)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..core.criteria import FAILED, MARGIN_POINTS, Criteria

SPEC_COLUMNS = (
    'com_x', 'com_y', 'com_z', 'gcom_x', 'gcom_y', 'cop_x', 'cop_y', 'zmp_x', 'zmp_y',
    'fri_x', 'fri_y', 'zram_x', 'zram_y', 'cp_x', 'cp_y', 'hg_x', 'hg_y', 'hg_z',
    'hgdot_x', 'hgdot_y', 'hgdot_z', 'hgdot_meas_x', 'hgdot_meas_y', 'hgdot_meas_z',
    *(f'{p}_margin' for p in MARGIN_POINTS),
)
EXTRA_COLUMNS = (
    'zram_model_x', 'zram_model_y', 'step_x', 'step_y', 'step_z', 'com_shift_x',
    'com_shift_y', 'com_shift_z', 'com_shift_residual', 'com_acc_x', 'com_acc_y', 'com_acc_z',
    'com_acc_residual', 'level',
)


def levels(criteria: Criteria) -> np.ndarray:
    """Diagnostic level per row: 2 (ERROR) failed, 1 (WARN) anything flagged, else 0."""
    warned = ((criteria.flags & ~FAILED) != 0) | (criteria.wrench_state != 0).any(axis=1)
    return np.where((criteria.flags & FAILED) != 0, 2, np.where(warned, 1, 0))


class ResultTable:
    """Collect results into a float matrix and write them as CSV.

    Args:
        contacts: Contact names, for the per-contact CoP columns.
        capacity: Initial number of rows (grows as needed).
    """

    def __init__(self, contacts: tuple[str, ...], capacity: int = 1024) -> None:
        self.contacts = contacts
        self.columns = ('t', 'contacts', *SPEC_COLUMNS, *EXTRA_COLUMNS,
                        *(f'cop_{c}_{axis}' for c in contacts for axis in 'xy'))
        self._values = np.full((max(capacity, 1), len(self.columns) - 2), np.nan)
        self._stamps: list[int] = []
        self._active: list[str] = []
        #: Support polygons kept for plotting: ``(stamp_ns, (H, 2) array)``, one when the
        #: contact set changes and at most one every ``polygon_period_ns`` otherwise.
        self.polygons: list[tuple[int, np.ndarray]] = []
        self.polygon_period_ns = 250_000_000

    def __len__(self) -> int:
        return len(self._stamps)

    @property
    def values(self) -> np.ndarray:
        """Numeric columns (all but ``t`` and ``contacts``), shape (rows, columns - 2)."""
        return self._values[:len(self._stamps)]

    @property
    def stamps_ns(self) -> np.ndarray:
        """Header stamps [ns] of the rows."""
        return np.asarray(self._stamps, dtype=np.int64)

    def column(self, name: str) -> np.ndarray:
        """One numeric column by name."""
        return self.values[:, self.columns.index(name) - 2]

    def add(self, criteria: Criteria, contact_names: tuple[str, ...]) -> None:
        """Append the rows of a batch of criteria."""
        n = len(criteria)
        start = len(self._stamps)
        if start + n > len(self._values):
            grown = np.full((max(2 * len(self._values), start + n), self._values.shape[1]),
                            np.nan)
            grown[:start] = self._values[:start]
            self._values = grown
        rows = self._values[start:start + n]
        rows[:, 0:3] = criteria.com
        rows[:, 3:5] = criteria.gcom
        rows[:, 5:7] = criteria.cop
        rows[:, 7:9] = criteria.zmp
        rows[:, 9:11] = criteria.fri
        rows[:, 11:13] = criteria.zram
        rows[:, 13:15] = criteria.capture_point
        rows[:, 15:18] = criteria.hg
        rows[:, 18:21] = criteria.hgdot
        rows[:, 21:24] = criteria.hgdot_measured
        rows[:, 24:30] = criteria.margins
        rows[:, 30:32] = criteria.zram_model
        rows[:, 32:35] = criteria.step
        rows[:, 35:38] = criteria.com_shift
        rows[:, 38] = criteria.com_shift_residual
        rows[:, 39:42] = criteria.com_acceleration_change
        rows[:, 42] = criteria.com_acceleration_residual
        rows[:, 43] = levels(criteria)
        rows[:, 44:44 + 2 * len(self.contacts)] = criteria.cop_per_contact.reshape(n, -1)
        active = ['+'.join(name for name, a in zip(contact_names, row, strict=True) if a)
                  for row in criteria.active.tolist()]
        for i in range(n):
            stamp = int(criteria.stamp_ns[i])
            count = int(criteria.polygon_count[i])
            if count and (not self.polygons or (self._active and active[i] != self._active[-1])
                          or stamp - self.polygons[-1][0] >= self.polygon_period_ns):
                self.polygons.append((stamp, criteria.polygon[i, :count].copy()))
            self._stamps.append(stamp)
            self._active.append(active[i])

    def write_csv(self, path: Path) -> None:
        """Write the table; undefined values are empty fields."""
        level = self.columns.index('level') - 2
        numeric = ','.join(['%.9g'] * (len(self.columns) - 2))
        with path.open('w') as stream:
            stream.write(','.join(self.columns) + '\n')
            lines = []
            for stamp, active, row in zip(self._stamps, self._active, self.values.tolist(),
                                          strict=True):
                row[level] = int(row[level])
                lines.append(f'{stamp // 1_000_000_000}.{stamp % 1_000_000_000:09d},{active},'
                             + numeric % tuple(row))
                if len(lines) == 4096:
                    stream.write('\n'.join(lines).replace('nan', '') + '\n')
                    lines.clear()
            if lines:
                stream.write('\n'.join(lines).replace('nan', '') + '\n')
