"""Stability events: the spans of rows in which something worth a look happened.

Each *track* turns every row of criteria into one of three states: the condition holds
(1), it does not (0), or the row cannot tell (-1: the sample failed, or a support
contact's wrench is missing; the track keeps its state through such rows). A span is a
run of rows in which the state is 1; it starts at the first such row's stamp and ends at
the stamp of the first row where the condition no longer holds (the last row's stamp at
the end of the data).

Spans of one track separated by less than ``events.min_duration`` are merged into one;
after merging, spans shorter than ``events.min_duration`` are dropped (a one-sample
flicker is not an event). The events do not depend on how the rows are split into
batches: the node (rows one or a few at a time) and ``analyze`` (thousands) find the
same ones.

Kinds, with their condition and ``worst`` (the extreme over the span):

* ``fri_outside``, ``capture_point_outside``, ``zram_outside``: the point's signed
  margin is negative (the stance foot starts to rotate; a step is needed; the whole
  ground reaction cannot balance the robot on this polygon). ``worst``: the most negative
  margin [m]. A point that is undefined while the row is otherwise known (flight, no
  polygon) does not hold.
* ``zmp_cop_disagree``: the model ZMP is further than ``events.zmp_cop_distance`` from
  the measured CoP: the model (masses, joint or base estimates) and the force sensors
  disagree, or an external force nobody measures acts (a push shows here too).
  ``worst``: the largest distance [m]. Unknown while accelerations are not yet known or
  a hand wrench is missing.
* ``push``: the estimated external force exceeds ``events.push_force`` (default 5 % of
  the weight). ``worst``: its largest magnitude [N].
* ``slip``, per contact: an active contact's friction margin ``mu - |f_t| / f_n`` is
  negative. ``worst``: the most negative margin [1].
* ``flight``: the ground reaction is below 5 % of the weight. ``worst``: the smallest
  vertical ground reaction [N].
* ``fall``: starts at a row where the robot is falling by the static criterion (the
  ground CoM outside the support polygon, no support contact, or flight) while its CoM
  descends faster than ``events.fall_speed``; lasts while it is falling by that
  criterion (the descent need not go on). ``worst``: the most negative ground-CoM
  margin [m]. A fall ends the spans of every other kind, and none starts while it
  lasts: what follows (impacts read as pushes, the model and sensors disagree) is the
  fall, not news.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np

from .criteria import GROUND_POINTS, Criteria
from .flags import (
    ACCELERATION_UNKNOWN,
    CONTACT_UNKNOWN,
    FAILED,
    FLIGHT,
    NO_SUPPORT,
    OTHERS_UNKNOWN,
)
from .params import EventParams

__all__ = ['KINDS', 'Event', 'EventBuffer', 'EventDetector', 'EventRows', 'format_stamp']

#: Every kind of event, in the order of the tables.
KINDS = ('fall', 'fri_outside', 'capture_point_outside', 'zram_outside', 'zmp_cop_disagree',
         'push', 'slip', 'flight')

#: The unit of each kind's ``worst``.
UNITS = {'fall': 'm', 'fri_outside': 'm', 'capture_point_outside': 'm', 'zram_outside': 'm',
         'zmp_cop_disagree': 'm', 'push': 'N', 'slip': '1', 'flight': 'N'}

#: ``push`` threshold when ``events.push_force`` is 0: this fraction of the weight.
PUSH_WEIGHT_FRACTION = 0.05


def format_stamp(stamp_ns: int) -> str:
    """A stamp as seconds with nanoseconds, as in the CSV's ``t`` column."""
    return f'{stamp_ns // 1_000_000_000}.{stamp_ns % 1_000_000_000:09d}'


@dataclass(frozen=True)
class Event:
    """One event.

    Attributes:
        kind: One of :data:`KINDS`.
        start_ns: Header stamp of its first row [ns].
        end_ns: Stamp of the first row after it (the last row's at the end of the data).
        worst: The extreme of the kind's value over the span (unit: :data:`UNITS`).
        point: The ground point it is about ('' for none).
        contact: The contact it is about ('' for none).
    """

    kind: str
    start_ns: int
    end_ns: int
    worst: float
    point: str = ''
    contact: str = ''

    @property
    def duration(self) -> float:
        """Its length [s]."""
        return (self.end_ns - self.start_ns) * 1e-9

    @property
    def worst_text(self) -> str:
        """``worst`` for a person: mm for lengths, then its unit."""
        unit = UNITS[self.kind]
        if unit == 'm':
            return f'{self.worst * 1000:.0f} mm'
        return f'{self.worst:.3g}' + (f' {unit}' if unit != '1' else '')

    def order(self) -> tuple[int, int, str, str, int]:
        """The key of the one order of events: by start, then kind, point, contact."""
        return self.start_ns, KINDS.index(self.kind), self.point, self.contact, self.end_ns

    def describe(self) -> str:
        """One line for a person: what, where, how long, how bad."""
        about = self.point or self.contact
        return (f'{self.kind}{f" ({about})" if about else ""} at {format_stamp(self.start_ns)}'
                f' for {self.duration * 1000:.0f} ms, worst {self.worst_text}')


@dataclass(frozen=True)
class EventRows:
    """The columns of :class:`~.criteria.Criteria` the events are found from (copies).

    The node keeps its batches for a few hundred rows (:class:`EventBuffer`) and hands
    their columns over together: the detector's cost is mostly per call (on Talos 0.13
    ms a call of 50 rows, 0.16 ms of 200), and the events do not depend on the batches.
    """

    stamp_ns: np.ndarray  # (n,)
    flags: np.ndarray  # (n,)
    margins: np.ndarray  # (n, P), GROUND_POINTS order
    zmp_cop: np.ndarray  # (n, 2): model ZMP - CoP
    external_force: np.ndarray  # (n, 3)
    friction_margin: np.ndarray  # (n, C)
    active: np.ndarray  # (n, C)
    vertical_reaction: np.ndarray  # (n,)
    com_vz: np.ndarray  # (n,)

    def __len__(self) -> int:
        return len(self.stamp_ns)

    @classmethod
    def of(cls, criteria: Criteria) -> EventRows:
        """The event columns of a batch of criteria."""
        return cls(*_columns(criteria))


#: How each column of :class:`EventRows` is made, in field order: the fields of
#: :class:`~.criteria.Criteria` it reads, and what of them.
_COLUMNS: tuple[tuple[tuple[str, ...], Callable[..., np.ndarray]], ...] = (
    (('stamp_ns',), lambda stamp_ns: stamp_ns),
    (('flags',), lambda flags: flags),
    (('margins',), lambda margins: margins),
    (('zmp', 'cop'), lambda zmp, cop: zmp - cop),
    (('external_wrench',), lambda wrench: wrench[:, :3]),
    (('friction',), lambda friction: friction[:, :, 2]),
    (('active',), lambda active: active),
    (('ground_reaction_measured',), lambda reaction: reaction[:, 2]),
    (('com_velocity',), lambda velocity: velocity[:, 2]))
#: The fields of :class:`~.criteria.Criteria` the columns read, each once.
_READ = tuple(dict.fromkeys(name for names, _ in _COLUMNS for name in names))


def _columns(source: Criteria | SimpleNamespace) -> list[np.ndarray]:
    """The columns of :class:`EventRows` (copies) from ``source``'s fields (:data:`_READ`)."""
    return [np.array(make(*(getattr(source, name) for name in names)))
            for names, make in _COLUMNS]


class EventBuffer:
    """The event columns of batches of criteria, kept until they are taken together.

    The criteria's columns are copied into arrays of ``capacity`` rows as the batches
    come (ten copies, about 7.5 µs for a batch of one), so that taking them is a copy of
    each, not a concatenation of every batch's.

    Args:
        capacity: Most rows held.
    """

    def __init__(self, capacity: int) -> None:
        self.capacity = capacity
        self.size = 0
        self._arrays: dict[str, np.ndarray] = {}  # made at the first batch, as its columns

    def add(self, criteria: Criteria) -> bool:
        """Keep a batch's columns; whether the buffer is full now.

        Raises:
            ValueError: the batch does not fit in the room left.
        """
        start, end = self.size, self.size + len(criteria)
        if end > self.capacity:
            raise ValueError(f'{len(criteria)} rows do not fit in the '
                             f'{self.capacity - start} left')
        arrays = self._arrays
        if not arrays:
            for name in _READ:
                column = getattr(criteria, name)
                arrays[name] = np.empty((self.capacity, *column.shape[1:]), column.dtype)
        for name, array in arrays.items():
            array[start:end] = getattr(criteria, name)
        self.size = end
        return end == self.capacity

    def take(self) -> EventRows:
        """The event columns of the batches kept, as one; the buffer emptied."""
        n, self.size = self.size, 0
        joined = SimpleNamespace(**{name: array[:n] for name, array in self._arrays.items()})
        return EventRows(*_columns(joined))


#: A track's rows: ``(states, values)``, both (n,): 1 holds, 0 does not, -1 unknown.
Rows = Callable[[EventRows, np.ndarray], tuple[np.ndarray, np.ndarray]]


@dataclass
class _Span:
    start_ns: int
    end_ns: int
    worst: float


class _Track:
    """One kind (of one point or contact): its open span and the one that may still merge."""

    def __init__(self, kind: str, rows: Rows, lowest: bool, *, point: str = '',
                 contact: str = '') -> None:
        self.kind, self.rows, self.lowest = kind, rows, lowest
        self.point, self.contact = point, contact
        self.state = 0
        self.open: _Span | None = None
        self.pending: _Span | None = None  # ended, may still merge with the next span
        #: The last batch's states, unknown rows filled (1: the condition held).
        self.filled = np.zeros(0, dtype=np.int64)

    def _extreme(self, a: float, b: float) -> float:
        if math.isnan(a):
            return b
        if math.isnan(b):
            return a
        return min(a, b) if self.lowest else max(a, b)

    def _event(self, span: _Span, min_duration_ns: int) -> list[Event]:
        if span.end_ns - span.start_ns < min_duration_ns:
            return []
        return [Event(self.kind, span.start_ns, span.end_ns, span.worst, self.point,
                      self.contact)]

    def add(self, stamps: np.ndarray, states: np.ndarray, values: np.ndarray,
            min_duration_ns: int) -> list[Event]:
        """Take a batch of rows; return the events that are now final."""
        if (self.open is None and self.pending is None and self.state == 0
                and not (states > 0).any()):  # nothing held, holds or may merge
            self.filled = np.zeros(len(states), dtype=np.int64)  # unknown rows keep 0
            return []
        filled = states.copy()
        unknown = filled < 0
        if unknown.any():  # an unknown row keeps the state before it
            index = np.where(unknown, 0, np.arange(len(filled)))
            np.maximum.accumulate(index, out=index)
            filled = np.where(unknown[index], self.state, filled[index])
        done: list[Event] = []
        if self.open is not None:  # the span open at the end of the last batch goes on
            self._accumulate(values, filled)
        edges = np.flatnonzero(np.diff(np.concatenate([[self.state], filled])))
        for edge in edges.tolist():
            stamp = int(stamps[edge])
            if filled[edge]:  # a span starts
                if self.pending is not None and stamp - self.pending.end_ns < min_duration_ns:
                    self.open, self.pending = self.pending, None
                else:
                    if self.pending is not None:
                        done += self._event(self.pending, min_duration_ns)
                        self.pending = None
                    self.open = _Span(stamp, stamp, np.nan)
                self._accumulate(values[edge:], filled[edge:])
            else:  # it ends
                assert self.open is not None
                self.open.end_ns = stamp
                self.pending, self.open = self.open, None
        if self.open is not None:
            self.open.end_ns = int(stamps[-1])
        if self.pending is not None and int(stamps[-1]) - self.pending.end_ns >= min_duration_ns:
            done += self._event(self.pending, min_duration_ns)
            self.pending = None
        self.state = int(filled[-1])
        self.filled = filled
        return done

    def _accumulate(self, values: np.ndarray, filled: np.ndarray) -> None:
        """Fold the values of the open span's rows (up to its end) into its worst."""
        assert self.open is not None
        stop = np.flatnonzero(filled == 0)
        run = values[:stop[0] if stop.size else len(values)]
        run = run[np.isfinite(run)]
        if run.size:
            self.open.worst = self._extreme(self.open.worst,
                                            float(run.min() if self.lowest else run.max()))

    def finish(self, min_duration_ns: int) -> list[Event]:
        """The data ended: the spans still open or pending become final."""
        done: list[Event] = []
        for span in (self.pending, self.open):
            if span is not None:
                done += self._event(span, min_duration_ns)
        self.open = self.pending = None
        self.state = 0
        return done

    def ongoing(self, min_duration_ns: int) -> Event | None:
        """The open span, once it has lasted ``min_duration`` (it will be reported)."""
        span = self.open
        if span is None or span.end_ns - span.start_ns < min_duration_ns:
            return None
        return Event(self.kind, span.start_ns, span.end_ns, span.worst, self.point,
                     self.contact)


def _known(rows: EventRows) -> np.ndarray:
    return np.asarray((rows.flags & (FAILED | CONTACT_UNKNOWN)) == 0)


def _states(holds: np.ndarray, known: np.ndarray) -> np.ndarray:
    return np.asarray(np.where(known, holds.astype(np.int64), -1))


class EventDetector:
    """Find the events of a stream of criteria, batch by batch (see the module doc).

    Args:
        params: The ``events.`` parameters.
        contacts: The contact names (``slip`` is per contact).
        support: Which contacts are support contacts.
        weight: The robot's weight [N] (the default ``push`` threshold).
    """

    def __init__(self, params: EventParams, contacts: Sequence[str], support: Sequence[bool],
                 weight: float) -> None:
        self.weight = weight
        self.set_params(params)
        self.fall = _Track('fall', self._fall, True, point='gcom')
        self.tracks = [
            *(_Track(f'{point}_outside', self._outside(point), True, point=point)
              for point in ('fri', 'capture_point', 'zram')),
            _Track('zmp_cop_disagree', self._disagree, False, point='zmp'),
            _Track('push', self._push, False),
            *(_Track('slip', self._slip(k), True, contact=name)
              for k, name in enumerate(contacts) if support[k]),
            _Track('flight', self._flight, True),
        ]

    def set_params(self, params: EventParams) -> None:
        """New thresholds (the node's runtime parameters); spans under way go on."""
        self.params = params
        self.push_force = params.push_force or PUSH_WEIGHT_FRACTION * self.weight
        self.min_duration_ns = round(params.min_duration * 1e9)

    def add(self, batch: Criteria | EventRows) -> list[Event]:
        """Take a batch of rows (in stamp order); return the events that ended for good."""
        if not len(batch):
            return []
        criteria = batch if isinstance(batch, EventRows) else EventRows.of(batch)
        known = _known(criteria)
        stamps = criteria.stamp_ns
        states, values = self.fall.rows(criteria, known)
        done = self.fall.add(stamps, states, values, self.min_duration_ns)
        falling = self.fall.filled == 1
        for track in self.tracks:
            states, values = track.rows(criteria, known)
            # A fall ends every other span and starts none while it lasts.
            states = np.where(falling, 0, states)
            done += track.add(stamps, states, values, self.min_duration_ns)
        return sorted(done, key=Event.order)

    def finish(self) -> list[Event]:
        """The data ended: every span still open becomes an event."""
        done = self.fall.finish(self.min_duration_ns)
        for track in self.tracks:
            done += track.finish(self.min_duration_ns)
        return sorted(done, key=Event.order)

    def ongoing(self) -> list[Event]:
        """The events under way (lasted ``min_duration``; end = the latest row)."""
        found = [track.ongoing(self.min_duration_ns) for track in (self.fall, *self.tracks)]
        return [event for event in found if event is not None]

    # ------------------------------------------------------------------ the conditions
    @staticmethod
    def _outside(point: str) -> Rows:
        column = GROUND_POINTS.index(point)

        def rows(criteria: EventRows, known: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            margin = criteria.margins[:, column]
            if point in ('fri', 'zmp'):
                known = known & ((criteria.flags & OTHERS_UNKNOWN) == 0)
            return _states(margin < 0.0, known), margin  # NaN: False
        return rows

    def _disagree(self, criteria: EventRows, known: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
        distance = np.hypot(criteria.zmp_cop[:, 0], criteria.zmp_cop[:, 1])
        known = known & ((criteria.flags & (ACCELERATION_UNKNOWN | OTHERS_UNKNOWN)) == 0)
        holds = distance > self.params.zmp_cop_distance  # NaN: False
        return _states(holds, known), distance

    def _push(self, criteria: EventRows, known: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        force = np.linalg.norm(criteria.external_force, axis=1)
        known = known & ((criteria.flags & (ACCELERATION_UNKNOWN | OTHERS_UNKNOWN)) == 0)
        return _states(force > self.push_force, known), force  # NaN: False

    @staticmethod
    def _slip(k: int) -> Rows:
        def rows(criteria: EventRows, known: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            margin = np.where(criteria.active[:, k], criteria.friction_margin[:, k], np.nan)
            return _states(margin < 0.0, known), margin  # NaN: False
        return rows

    @staticmethod
    def _flight(criteria: EventRows, known: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        holds = (criteria.flags & FLIGHT) != 0
        known = (criteria.flags & FAILED) == 0
        return _states(holds, known), criteria.vertical_reaction

    def _fall(self, criteria: EventRows, known: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        flags = criteria.flags
        margin = criteria.margins[:, GROUND_POINTS.index('gcom')]
        no_ground = (flags & (FLIGHT | NO_SUPPORT)) != 0
        known = known | (no_ground & ((flags & FAILED) == 0))
        falling = no_ground | (margin < 0.0)  # a comparison with NaN is False
        descending = criteria.com_vz < -self.params.fall_speed
        # 1: starts or goes on; 0: not falling; -1: falling but not descending (goes on if
        # started, does not start), or unknown.
        states = np.where(falling & descending, 1, np.where(falling, -1, 0))
        return np.where(known, states, -1), margin
