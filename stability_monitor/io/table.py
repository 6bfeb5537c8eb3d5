"""The ``stability.csv`` table: one row per joint-state sample.

The columns of :data:`~stability_monitor.quantities.QUANTITIES`, in order (SPEC.md's first).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..core.criteria import Criteria
from ..core.events import Event, format_stamp
from ..quantities import QUANTITIES, Quantity, values


def csv_columns(contacts: Sequence[str], quantities: Sequence[Quantity] = QUANTITIES
                ) -> tuple[str, ...]:
    """Every column of the table, ``t`` and ``contacts`` first."""
    return ('t', 'contacts', *(c for q in quantities for c in q.columns(contacts)))

class ResultTable:
    """Collect results into a float matrix and write them as CSV.

    Args:
        contacts: Contact names, for the per-contact columns.
        capacity: Initial number of rows (grows as needed).
        quantities: The quantities, in column order.
    """

    def __init__(self, contacts: tuple[str, ...], capacity: int = 1024,
                 quantities: Sequence[Quantity] = QUANTITIES) -> None:
        self.contacts = contacts
        self.quantities = tuple(quantities)
        self.columns = csv_columns(contacts, quantities)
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
    def active(self) -> list[str]:
        """The active contacts of each row, as in the ``contacts`` column (``a+b``)."""
        return self._active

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
        column = 0
        for quantity in self.quantities:
            keep = quantity.csv_values()
            if not keep:
                continue
            block = values(criteria, quantity)
            block = block[..., keep].reshape(n, -1)
            rows[:, column:column + block.shape[1]] = block
            column += block.shape[1]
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
        """Write the table; undefined values are empty fields.

        Block by block: the rows as Python floats (which ``%`` formats) take four times the
        matrix's memory, so a whole long bag's at once would be the peak of ``analyze``.
        """
        level = self.columns.index('level') - 2 if 'level' in self.columns else None
        numeric = ','.join(['%.9g'] * (len(self.columns) - 2))
        values = self.values
        with path.open('w') as stream:
            stream.write(','.join(self.columns) + '\n')
            for start in range(0, len(values), _BLOCK):
                lines = []
                stamps = self._stamps[start:start + _BLOCK]
                active = self._active[start:start + _BLOCK]
                for stamp, contacts, row in zip(stamps, active,
                                                values[start:start + _BLOCK].tolist(),
                                                strict=True):
                    if level is not None:
                        row[level] = int(row[level])
                    lines.append(f'{stamp // 1_000_000_000}.{stamp % 1_000_000_000:09d},'
                                 f'{contacts},' + numeric % tuple(row))
                stream.write('\n'.join(lines).replace('nan', '') + '\n')


#: Rows formatted at once by :meth:`ResultTable.write_csv`.
_BLOCK = 4096


#: The columns of ``events.csv`` (SPEC.md).
EVENT_COLUMNS = ('kind', 'start', 'end', 'duration', 'worst', 'point', 'contact')


def write_events(path: Path, events: Sequence[Event]) -> None:
    """Write ``events.csv``: one row per event, times in seconds of header stamps."""
    with path.open('w') as stream:
        stream.write(','.join(EVENT_COLUMNS) + '\n')
        for e in events:
            worst = '' if np.isnan(e.worst) else f'{e.worst:.9g}'
            stream.write(f'{e.kind},{format_stamp(e.start_ns)},{format_stamp(e.end_ns)},'
                         f'{e.duration:.9f},{worst},{e.point},{e.contact}\n')
