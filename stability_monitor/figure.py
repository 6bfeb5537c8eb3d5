"""What the analysis figure needs of a whole bag, gathered batch by batch in bounded memory.

``analyze`` hands every batch's table rows to a :class:`FigureData` and draws the figure
(:mod:`.plot`) from it at the end, so neither the figure nor the analysis keeps the table:
memory does not grow with the bag's length. A long series is kept as each bucket's
minimum and maximum (:class:`Envelope`, a bucket being a fixed number of rows: every spike
and every gap stays visible), the top view's trajectories and the axis ranges' percentiles
from every ``stride``-th row, spans (in contact, unstable) as their start and end times.
A bag of at most ``2 * ENVELOPE_BUCKETS`` rows is drawn from every row.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .core.criteria import Criteria
from .quantities import POINTS

#: A time series longer than this many buckets is drawn as its min/max envelope.
ENVELOPE_BUCKETS = 2000

#: Rows of each top-view trajectory and of the percentile samples at most (every
#: ``stride``-th row beyond).
PATH_POINTS = 20_000

#: Points whose leaving the polygon shades the margins plot (the robot tips).
UNSTABLE_WHEN_OUTSIDE = ('zram', 'fri')

#: Trajectory samples further outside the polygon than this [m] are left out of the top view.
FAR_OUTSIDE_M = 0.25

#: Margins below this [mm] are drawn at it (an FRI far outside would flatten the plot).
MARGIN_FLOOR_MM = 300.0

#: One support polygon drawn at most this often, besides one per change of contacts [ns].
POLYGON_PERIOD_NS = 250_000_000


class Envelope:
    """A series, streamed in, reduced to each bucket's minimum and maximum.

    Rows go ``size`` to a bucket in arrival order. :meth:`points` gives, per bucket, its
    first minimum and first maximum in their order (NaNs ignored; a bucket of NaNs is one
    NaN point: a gap stays a gap), the same whatever the batches. With ``size <= 2`` every
    row is kept.
    """

    def __init__(self, size: int) -> None:
        self.size = size
        self.rows = 0
        self._t: list[np.ndarray] = []
        self._y: list[np.ndarray] = []
        buckets = 16
        self._first_t = np.full(buckets, np.nan)  # time of each bucket's first row
        self._low = np.full(buckets, np.inf)
        self._high = np.full(buckets, -np.inf)
        self._low_at = np.zeros(buckets, dtype=np.int64)  # row index of the extreme
        self._high_at = np.zeros(buckets, dtype=np.int64)
        self._low_t = np.full(buckets, np.nan)
        self._high_t = np.full(buckets, np.nan)

    def _grow(self, buckets: int) -> None:
        if buckets <= len(self._low):
            return
        size = max(buckets, 2 * len(self._low))
        for name, fill in (('_first_t', np.nan), ('_low', np.inf), ('_high', -np.inf),
                           ('_low_at', 0), ('_high_at', 0), ('_low_t', np.nan),
                           ('_high_t', np.nan)):
            old = getattr(self, name)
            new = np.full(size, fill, dtype=old.dtype)
            new[:len(old)] = old
            setattr(self, name, new)

    def add(self, t: np.ndarray, y: np.ndarray) -> None:
        """Append rows: times and values (NaN: undefined)."""
        n = len(y)
        if not n:
            return
        start = self.rows
        self.rows += n
        if self.size <= 2:
            self._t.append(np.array(t, dtype=float))
            self._y.append(np.array(y, dtype=float))
            return
        size = self.size
        offset = start % size  # rows of the first bucket seen in earlier batches
        m = -(-(offset + n) // size)
        values = np.full(m * size, np.nan)
        values[offset:offset + n] = y
        values = values.reshape(m, size)
        times = np.full(m * size, np.nan)
        times[offset:offset + n] = t
        times = times.reshape(m, size)
        first = start // size
        self._grow(first + m)
        here = slice(first, first + m)
        rows = np.arange(m)
        base = (first + rows) * size
        known = self._first_t[here]
        self._first_t[here] = np.where(np.isnan(known), times[:, 0], known)
        missing = np.isnan(values)
        low = np.where(missing, np.inf, values).argmin(axis=1)
        high = np.where(missing, -np.inf, values).argmax(axis=1)
        # Strictly better only: on a tie the earlier row (an earlier batch's) stays.
        for at, extreme, found, at_row, at_t, better in (
                (low, self._low, values[rows, low], self._low_at, self._low_t, np.less),
                (high, self._high, values[rows, high], self._high_at, self._high_t,
                 np.greater)):
            value = np.where(np.isnan(found), extreme[here], found)
            take = better(value, extreme[here])
            extreme[here] = np.where(take, value, extreme[here])
            at_row[here] = np.where(take, base + at, at_row[here])
            at_t[here] = np.where(take, times[rows, at], at_t[here])

    def points(self) -> tuple[np.ndarray, np.ndarray]:
        """``(t, y)`` to draw."""
        if self.size <= 2:
            if not self._t:
                return np.empty(0), np.empty(0)
            return np.concatenate(self._t), np.concatenate(self._y)
        m = -(-self.rows // self.size)
        low, high = self._low[:m], self._high[:m]
        empty = np.isinf(low)
        low_first = self._low_at[:m] <= self._high_at[:m]
        first_t = np.where(low_first, self._low_t[:m], self._high_t[:m])
        second_t = np.where(low_first, self._high_t[:m], self._low_t[:m])
        first_y = np.where(low_first, low, high)
        second_y = np.where(low_first, high, low)
        first_t = np.where(empty, self._first_t[:m], first_t)
        second_t = np.where(empty, self._first_t[:m], second_t)
        out_t = np.column_stack([first_t, second_t]).ravel()
        out_y = np.column_stack([first_y, second_y]).ravel()
        out_y[np.repeat(empty, 2)] = np.nan
        return out_t, out_y

    def finite(self) -> bool:
        """Whether any value was finite."""
        if self.size <= 2:
            return any(np.isfinite(y).any() for y in self._y)
        return bool(np.isfinite(self._low[:-(-self.rows // self.size)]).any())


def envelope(t: np.ndarray, y: np.ndarray, buckets: int = ENVELOPE_BUCKETS
             ) -> tuple[np.ndarray, np.ndarray]:
    """``(t, y)`` reduced to each bucket's minimum and maximum (:class:`Envelope`).

    A series of at most ``2 * buckets`` rows is returned as it is.
    """
    size = -(-len(t) // buckets)
    if size <= 2:
        return t, y
    reduced = Envelope(size)
    reduced.add(t, y)
    return reduced.points()


class Spans:
    """Runs of rows where a condition holds, streamed in, as ``(start, end)`` times.

    A run ends at the time of the first row after it (the last row's at the end).
    """

    def __init__(self) -> None:
        self.closed: list[tuple[float, float]] = []
        self._start: float | None = None
        self._last = 0.0

    def add(self, t: np.ndarray, on: np.ndarray) -> None:
        """Append rows: times and whether the condition holds."""
        if not len(t):
            return
        before = np.concatenate([[self._start is not None], on[:-1]])
        for k in np.flatnonzero(on != before).tolist():
            if on[k]:
                self._start = float(t[k])
            else:
                assert self._start is not None
                self.closed.append((self._start, float(t[k])))
                self._start = None
        self._last = float(t[-1])

    def spans(self) -> list[tuple[float, float]]:
        """Every run, the one still open included."""
        return self.closed + ([(self._start, self._last)] if self._start is not None else [])


class FigureData:
    """Everything :func:`~stability_monitor.plot.plot_analysis` draws, batch by batch.

    Args:
        contacts: Contact names.
        columns: The table's columns (:func:`~stability_monitor.io.table.csv_columns`).
        expected_rows: Rows the analysis will have at most (the bag's joint-state count):
            sets the bucket size and the stride.
        buckets: Envelope buckets.
        path_points: Trajectory and percentile samples at most.
    """

    def __init__(self, contacts: Sequence[str], columns: Sequence[str], expected_rows: int,
                 buckets: int = ENVELOPE_BUCKETS, path_points: int = PATH_POINTS) -> None:
        self.contacts = tuple(contacts)
        self._index = {name: i - 2 for i, name in enumerate(columns)}
        expected = max(expected_rows, 1)
        size = -(-expected // buckets)
        self.stride = max(1, -(-expected // path_points))
        self.rows = 0
        self.first_ns: int | None = None
        self.last_ns: int | None = None
        names = ([f'margin_{p.name}' for p in POINTS] + ['force']
                 + [f'hgdot{s}_{a}' for s in ('', '_meas') for a in 'xy']
                 + [f'friction_{c}' for c in self.contacts])
        self.series = {name: Envelope(size) for name in names}
        self._samples: dict[str, list[np.ndarray]] = {'force': [], 'hgdot': []}
        self._paths: dict[str, list[np.ndarray]] = {p.name: [] for p in POINTS}
        self.last_point: dict[str, tuple[float, float]] = {}
        self.unstable = Spans()
        self.in_contact = {c: Spans() for c in self.contacts}
        self.polygons: list[tuple[int, np.ndarray]] = []
        self._previous_active: int | None = None  # the active contacts' bits
        self._bits = np.left_shift(1, np.arange(len(self.contacts), dtype=np.int64))

    def _column(self, rows: np.ndarray, name: str) -> np.ndarray:
        return rows[:, self._index[name]]

    def add(self, criteria: Criteria, rows: np.ndarray) -> None:
        """A batch: its criteria and its table rows (:func:`.io.table.table_rows`)."""
        n = len(rows)
        if not n:
            return
        stamps = criteria.stamp_ns
        if self.first_ns is None:
            self.first_ns = int(stamps[0])
        self.last_ns = int(stamps[-1])
        t = (stamps - self.first_ns) * 1e-9
        column = self._column
        start = self.rows
        picked = slice((-start) % self.stride, None, self.stride)  # every stride-th row
        self.rows += n

        unstable = np.zeros(n, dtype=bool)
        for point in POINTS:
            margin = column(rows, f'{point.csv}_margin')
            self.series[f'margin_{point.name}'].add(
                t, np.maximum(margin * 1000.0, -MARGIN_FLOOR_MM))
            if point.name in UNSTABLE_WHEN_OUTSIDE:
                unstable |= np.nan_to_num(margin, nan=1.0) < 0.0
            xy = np.column_stack([column(rows, f'{point.csv}_x'),
                                  column(rows, f'{point.csv}_y')])
            xy[~(margin >= -FAR_OUTSIDE_M)] = np.nan  # far outside (a fall), or no polygon
            self._paths[point.name].append(xy[picked].copy())  # not a view of the batch
            finite = np.flatnonzero(np.isfinite(xy[:, 0]))
            if len(finite):
                self.last_point[point.name] = (float(xy[finite[-1], 0]),
                                               float(xy[finite[-1], 1]))
        self.unstable.add(t, unstable)
        force = np.linalg.norm(np.column_stack([column(rows, f'ext_force_{a}')
                                                for a in 'xyz']), axis=1)
        self.series['force'].add(t, force)
        self._samples['force'].append(force[picked].copy())
        rates = []
        for source in ('', '_meas'):
            for axis in 'xy':
                rate = column(rows, f'hgdot{source}_{axis}')
                self.series[f'hgdot{source}_{axis}'].add(t, rate)
                rates.append(rate[picked])
        self._samples['hgdot'].append(np.concatenate(rates))
        for k, contact in enumerate(self.contacts):
            self.series[f'friction_{contact}'].add(t, column(rows, f'friction_{contact}_margin'))
            self.in_contact[contact].add(t, criteria.active[:, k])
        self._polygons(criteria)

    def _polygons(self, criteria: Criteria) -> None:
        """One polygon when the contacts change and at most one per POLYGON_PERIOD_NS."""
        counts = criteria.polygon_count.tolist()
        active = (criteria.active.astype(np.int64) @ self._bits).tolist()
        previous = self._previous_active
        for i, (stamp, count) in enumerate(zip(criteria.stamp_ns.tolist(), counts,
                                               strict=True)):
            if count and (not self.polygons or (previous is not None and active[i] != previous)
                          or stamp - self.polygons[-1][0] >= POLYGON_PERIOD_NS):
                self.polygons.append((stamp, criteria.polygon[i, :count].copy()))
            previous = active[i]
        self._previous_active = previous

    def path(self, point: str) -> np.ndarray:
        """A point's top-view trajectory (every ``stride``-th row), (k, 2); NaN: not drawn."""
        parts = self._paths[point]
        return np.concatenate(parts) if parts else np.empty((0, 2))

    def sample(self, name: str) -> np.ndarray:
        """Every ``stride``-th value of ``force`` or of the four ``hgdot`` series."""
        parts = self._samples[name]
        return np.concatenate(parts) if parts else np.empty(0)
