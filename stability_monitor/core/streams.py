"""One input's recent messages for the pairing by stamp (:mod:`.session`)."""

from __future__ import annotations

import itertools
from collections import deque

from .samples import JointStateSample, OdometrySample, WrenchSample

#: Messages kept per input for pairing (at 1 kHz, 64 ms).
HISTORY = 64

#: An input whose stamps go back by more than this restarts its history (a bag loop) [ns].
MAX_REORDER_NS = 10_000_000

Message = JointStateSample | WrenchSample | OdometrySample


class Stream:
    """Recent messages of one input in stamp order, with its period estimated from them.

    Args:
        timeout_ns: A message further than this from a joint state is not used for it,
            and an input silent for longer is not waited for [ns].
    """

    __slots__ = ('_diffs', 'history', 'jitter', 'last', 'period', 'timeout')

    def __init__(self, timeout_ns: int) -> None:
        self.timeout = timeout_ns
        self.history: deque[tuple[int, Message]] = deque(maxlen=HISTORY)
        self._diffs: deque[int] = deque(maxlen=7)
        self.last: int | None = None  # newest stamp
        self.period: int | None = None  # median stamp difference [ns]
        self.jitter = 0  # spread of the recent stamp differences [ns]

    def clear(self) -> None:
        """Forget the messages (the period, a property of the publisher, is kept)."""
        self.history.clear()
        self.last = None

    def add(self, stamp: int, message: Message) -> None:
        """Keep ``message`` stamped ``stamp`` [ns]; update the period and jitter."""
        last = self.last
        history = self.history
        if last is not None and stamp < last - MAX_REORDER_NS:  # back in time: start again
            self.clear()
            last = None
        if last is None or stamp >= last:
            if last is not None and stamp > last:
                diffs = self._diffs
                diff = stamp - last
                # The estimate depends on the set of differences only: unchanged when
                # the one that leaves equals the one that comes (a steady publisher).
                steady = (len(diffs) == diffs.maxlen and diffs[0] == diff
                          and self.period is not None)
                diffs.append(diff)
                if not steady:
                    self._estimate()
            history.append((stamp, message))
            self.last = stamp
            return
        # A late message (reordered in transport): into its place, so the history stays
        # in stamp order, and the period from the history (the arrival order lied).
        k = len(history)
        while k > 0 and history[k - 1][0] > stamp:
            k -= 1
        if len(history) == history.maxlen:
            if k == 0:
                return  # older than everything kept
            history.popleft()
            k -= 1
        history.insert(k, (stamp, message))
        stamps = [entry[0] for entry in list(history)[-(self._diffs.maxlen or 7) - 1:]]
        self._diffs.clear()
        self._diffs.extend(b - a for a, b in itertools.pairwise(stamps) if b > a)
        if self._diffs:
            self._estimate()

    def _estimate(self) -> None:
        """Period (median difference) and jitter from the recent stamp differences."""
        ordered = sorted(self._diffs)
        period = ordered[len(ordered) // 2]
        self.period = period
        # The spread of the differences near the period (a dropout's gap is not jitter),
        # at most half a period.
        regular = [d for d in ordered if period // 2 <= d <= period + period // 2]
        self.jitter = min(regular[-1] - regular[0], period // 2)

    def complete(self, t: int, tol: int) -> bool:
        """Whether nothing more is expected from this input for a joint state at ``t``.

        Complete when a message stamped at or after ``t`` is there (and none is missing
        just before it), when the input's next
        message is predicted after ``t + tol`` (its last stamp plus its period, less its
        jitter), or when it has been silent for longer than its timeout. An input not seen
        yet (start, after a time jump) is waited for: its first message may be on its way.
        """
        last = self.last
        if last is None:
            return False
        period = self.period
        if last >= t:
            if period is None:
                return True
            # Unless a message just before t is missing while a later one has come (two
            # messages of this input swapped in transport): the first at or after t and
            # the one before it must be about a period apart.
            after = last
            for stamp, _ in reversed(self.history):
                if stamp < t:
                    return after - stamp <= period + self.jitter + period // 2
                after = stamp
            return True
        if t - last > self.timeout:
            return True
        return period is not None and last + period - self.jitter > t + tol

    def nearest(self, t: int, tol: int) -> Message | None:
        """The message nearest to ``t`` stamped at most ``t + tol``, within the timeout.

        On equal distances the later one. The history is in stamp order: the scan stops
        at the first message stamped at or before ``t``.
        """
        best: Message | None = None
        best_gap = self.timeout + 1
        newest = t + tol
        for stamp, message in reversed(self.history):
            if stamp > newest:
                continue
            gap = t - stamp if stamp <= t else stamp - t
            if gap < best_gap:
                best, best_gap = message, gap
            if stamp <= t:
                break
        return best
