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
from .background import InOrder
from .csv_format import RowFormatter


def csv_columns(contacts: Sequence[str], quantities: Sequence[Quantity] = QUANTITIES
                ) -> tuple[str, ...]:
    """Every column of the table, ``t`` and ``contacts`` first."""
    return ('t', 'contacts', *(c for q in quantities for c in q.columns(contacts)))


def table_rows(criteria: Criteria, quantities: Sequence[Quantity] = QUANTITIES) -> np.ndarray:
    """A batch's numeric columns ``(n, columns - 2)`` (the ``contacts`` column aside)."""
    n = len(criteria)
    blocks = []
    for quantity in quantities:
        keep = quantity.csv_values()
        if keep:
            blocks.append(values(criteria, quantity)[..., keep].reshape(n, -1))
    return np.concatenate(blocks, axis=1) if blocks else np.empty((n, 0))


def contact_labels(active: np.ndarray, contact_names: Sequence[str]) -> list[str]:
    """The ``contacts`` column of rows: the active contacts' names joined by ``+``."""
    return ['+'.join(name for name, a in zip(contact_names, row, strict=True) if a)
            for row in active.tolist()]


class CsvWriter:
    """Write ``stability.csv`` batch by batch; undefined values are empty fields.

    The numbers as ``'%.9g' % x`` writes them, by the compiled :mod:`.csv_format`, in a
    thread while the caller goes on (the kernel releases the GIL); one batch in flight,
    an error writing it raised by the next write or by :meth:`close`.

    Args:
        path: The file (written from its header on).
        columns: Every column, ``t`` and ``contacts`` first (:func:`csv_columns`).
        contact_names: The contacts, in the order of the rows' active flags.
    """

    def __init__(self, path: Path, columns: Sequence[str], contact_names: Sequence[str]
                 ) -> None:
        self.path = path
        self._level = columns.index('level') - 2 if 'level' in columns else None
        self._formatter = RowFormatter(contact_names, len(columns) - 2)
        self._stream = path.open('wb')
        self._stream.write((','.join(columns) + '\n').encode())
        self._thread = InOrder('csv-rows')

    def write(self, stamps: np.ndarray, active: np.ndarray, rows: np.ndarray) -> None:
        """Append rows: header stamps [ns] (n,), active contacts (n, contacts), numbers.

        The arrays are copied: the caller may reuse them at once.
        """
        rows = np.array(rows, dtype=float)
        if self._level is not None and len(rows):
            rows[:, self._level] = np.trunc(rows[:, self._level])  # an integer code
        stamps, active = np.array(stamps), np.array(active)
        self._thread.submit(self._write_rows, stamps, active, rows)

    def _write_rows(self, stamps: np.ndarray, active: np.ndarray, rows: np.ndarray) -> None:
        for start in range(0, len(rows), _BLOCK):
            block = slice(start, start + _BLOCK)
            self._stream.write(self._formatter.format(stamps[block], active[block],
                                                      rows[block]))

    def close(self) -> None:
        """Write what is in flight and close the file."""
        try:
            self._thread.close()
        finally:
            self._stream.close()


class ResultTable:
    """Collect results into a float matrix (for callers that keep a whole analysis).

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
        self._active: list[np.ndarray] = []

    def __len__(self) -> int:
        return len(self._stamps)

    @property
    def values(self) -> np.ndarray:
        """Numeric columns (all but ``t`` and ``contacts``), shape (rows, columns - 2)."""
        return self._values[:len(self._stamps)]

    @property
    def active(self) -> list[str]:
        """The active contacts of each row, as in the ``contacts`` column (``a+b``)."""
        return contact_labels(self._active_flags(), self.contacts)

    def _active_flags(self) -> np.ndarray:
        if not self._active:
            return np.zeros((0, len(self.contacts)), dtype=bool)
        return np.concatenate(self._active)

    @property
    def stamps_ns(self) -> np.ndarray:
        """Header stamps [ns] of the rows."""
        return np.asarray(self._stamps, dtype=np.int64)

    def column(self, name: str) -> np.ndarray:
        """One numeric column by name."""
        return self.values[:, self.columns.index(name) - 2]

    def add(self, criteria: Criteria, contact_names: tuple[str, ...]) -> None:
        """Append the rows of a batch of criteria."""
        rows = table_rows(criteria, self.quantities)
        n = len(criteria)
        start = len(self._stamps)
        if start + n > len(self._values):
            grown = np.full((max(2 * len(self._values), start + n), self._values.shape[1]),
                            np.nan)
            grown[:start] = self._values[:start]
            self._values = grown
        self._values[start:start + n] = rows
        self._stamps.extend(criteria.stamp_ns.tolist())
        self._active.append(criteria.active.copy())

    def write_csv(self, path: Path) -> None:
        """Write the table as ``stability.csv``."""
        writer = CsvWriter(path, self.columns, self.contacts)
        try:
            writer.write(self.stamps_ns, self._active_flags(), self.values)
        finally:
            writer.close()


#: Rows formatted at once by :meth:`CsvWriter.write`.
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
