"""The ``stability.csv`` table: one row per joint-state sample (SPEC.md column names first)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..core.monitor import MARGIN_POINTS, StabilityResult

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

    def _grow(self) -> np.ndarray:
        if len(self._stamps) == len(self._values):
            grown = np.full((2 * len(self._values), self._values.shape[1]), np.nan)
            grown[:len(self._values)] = self._values
            self._values = grown
        return self._values[len(self._stamps)]

    def add(self, result: StabilityResult) -> None:
        """Append the row of one result."""
        row = self._grow()
        row[0:3] = result.com
        row[3:5] = result.gcom
        row[5:7] = result.cop
        row[7:9] = result.zmp
        row[9:11] = result.fri
        row[11:13] = result.zram
        row[13:15] = result.capture_point
        row[15:18] = result.hg
        row[18:21] = result.hgdot
        row[21:24] = result.hgdot_measured
        margins = result.margins
        row[24:30] = [margins[p] for p in MARGIN_POINTS]
        row[30:32] = result.zram_model
        row[32:35] = result.step
        row[35:38] = result.com_shift
        row[38] = result.com_shift_residual
        row[39:42] = result.com_acceleration_change
        row[42] = result.com_acceleration_residual
        row[43] = result.level
        for i, name in enumerate(self.contacts):
            row[44 + 2 * i:46 + 2 * i] = result.cop_per_contact.get(name, (np.nan, np.nan))
        active = '+'.join(result.contacts)
        if len(result.support_polygon) and (
                not self.polygons or active != self._active[-1]
                or result.stamp_ns - self.polygons[-1][0] >= self.polygon_period_ns):
            self.polygons.append((result.stamp_ns, result.support_polygon.copy()))
        self._stamps.append(result.stamp_ns)
        self._active.append(active)

    def add_failed(self, stamp_ns: int, level: int) -> None:
        """Append a row for a sample that could not be processed (every quantity empty)."""
        row = self._grow()
        row[:] = np.nan
        row[43] = level
        self._stamps.append(stamp_ns)
        self._active.append('')

    def write_csv(self, path: Path) -> None:
        """Write the table; undefined values are empty fields."""
        level = self.columns.index('level') - 2
        with path.open('w') as stream:
            stream.write(','.join(self.columns) + '\n')
            for stamp, active, row in zip(self._stamps, self._active, self.values, strict=True):
                fields = ['' if math.isnan(v) else f'{v:.9g}' for v in row.tolist()]
                fields[level] = str(int(row[level]))
                stream.write(f'{stamp // 1_000_000_000}.{stamp % 1_000_000_000:09d},{active},'
                             + ','.join(fields) + '\n')
