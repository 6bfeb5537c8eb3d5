"""One input session: messages in, in any order; measured rows out, paired by stamp.

The live node and ``analyze`` are thin adapters over :class:`InputSession`: the node feeds
each decoded message with its arrival time (monotonic clock), ``analyze`` with its log
time, and both get the same rows, because what a joint state is paired with depends only
on stamps and on which messages had come within ``sync_timeout`` of it, never on the
order in which one control cycle's messages arrive.

Pairing rules (SPEC "Timing"), for a joint state stamped ``t`` with ``tol`` half the
joint-state period:

* It waits until every input *expected in its cycle* has delivered (:meth:`.Stream.complete`):
  an input is complete with a message stamped at or after ``t`` (and none missing just
  before it), or when its next message, predicted from its last stamp, its own period and
  jitter, comes after ``t + tol`` (so an input at the joint rate or faster is always
  waited for, a 100 Hz odometry only at the joint states of its own stamps), or when it
  has been silent for longer than its timeout; one not seen yet is waited for. It waits
  at most ``sync_timeout`` after its own arrival. Joint states are released in arrival
  order.
* Then each input contributes its message nearest to ``t`` among those stamped at most
  ``t + tol`` (a message of a later cycle is never used, whether or not it has come yet)
  and within the input's timeout. The odometry is then brought to ``t`` by the monitor
  (:mod:`.monitor`: pose advanced with the twist, base acceleration differentiated on the
  odometry's own stamps).
* ``joint_states`` from several publishers: a message that carries the joints between
  the root and the support contacts is a sample; a message with none of them (a hand
  driver) only supplies its joints, which are paired like any other input (within
  ``joint_state_timeout``).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from .criteria import MeasuredBatch
from .errors import InputError
from .flags import ERROR, WARN
from .monitor import StabilityMonitor
from .params import Params
from .samples import JointStateSample, OdometrySample, Sample, WrenchSample
from .streams import MAX_REORDER_NS, Stream

#: Half a joint-state period until the period is known (1 kHz) [ns].
DEFAULT_TOLERANCE_NS = 500_000

#: Joint states waiting at most; beyond, the oldest is measured (bounded memory when log
#: times stand still in a bag and an input is dead).
MAX_WAITING = 256

#: Other joint_states publishers (distinct joint sets) kept at most.
MAX_GROUPS = 16

#: Called as ``report(category, detail, level)`` for a dropped message or skipped sample.
Reporter = Callable[[str, str, int], None]

#: Called as ``sink(criteria, arrivals_ns)`` with the criteria of measured rows and the
#: arrival (log) time of each row's joint state; with a session's ``finish``, what that
#: returned instead of the criteria.
Sink = Callable[[Any, list[int]], None]

_NONE: frozenset[str] = frozenset()


@dataclass
class _Pending:
    joints: JointStateSample | None  # None: an undecodable joint_states message
    arrival: int
    error: str = ''
    missing: frozenset[str] = _NONE  # model joints it lacks


class InputSession:
    """Pair the inputs by stamp and measure each joint-state sample into rows.

    Args:
        monitor: The computation.
        sink: Receives the criteria of measured rows (see :data:`Sink`).
        report: Receives dropped messages and skipped samples (see :data:`Reporter`).
        capacity: Rows computed together at most (the results do not depend on it).
        keep_failed_rows: Give a row (every field undefined) to a joint state that cannot
            be used, as ``analyze`` does; the node only counts it.
        finish: What makes a batch of measured rows into what the sink gets (default:
            the monitor's :meth:`~.StabilityMonitor.finish`, the criteria; ``analyze``
            with a files process: :meth:`~.StabilityMonitor.detach`, which that process
            computes).
        backlog_grace: How much longer than ``sync_timeout`` a joint state may wait when
            a message arrives [s]. ``analyze`` (0): the arrival times are the log times,
            so a message arriving after the deadline came too late. The node (> 0): its
            arrival times are when a callback ran, and a node that is behind runs the
            callbacks of messages that came long ago; it releases joint states on time
            with :meth:`poll` when it has nothing else to do, which is when its arrival
            times are true.
    """

    def __init__(self, monitor: StabilityMonitor, sink: Sink, *,
                 report: Reporter | None = None, capacity: int = 1,
                 keep_failed_rows: bool = False, backlog_grace: float = 0.0,
                 finish: Callable[[MeasuredBatch], Any] | None = None) -> None:
        self.monitor = monitor
        self._finish = monitor.finish if finish is None else finish
        self._grace_ns = round(backlog_grace * 1e9)
        params = monitor.params
        self.params = params
        self._sink = sink
        self._report = report or (lambda category, detail, level: None)
        self._keep_failed = keep_failed_rows
        self.batch = monitor.new_batch(capacity)
        self._arrivals: list[int] = []
        self._sync_ns = round(params.sync_timeout * 1e9)
        self._joint_timeout_ns = round(params.joint_state_timeout * 1e9)
        self._wrenches = {c.name: Stream(round(params.wrench_timeout * 1e9))
                          for c in params.contacts}
        self._odometry = Stream(round(params.odometry_timeout * 1e9))
        self._uses_odometry = params.base.source == 'odometry'
        self._joints = Stream(self._joint_timeout_ns)  # the samples' own stamps
        self._groups: dict[frozenset[str], Stream] = {}  # other joint_states publishers
        self._missing_joints = monitor.robot.missing_joints  # cached per distinct name list
        self._key_joints = monitor.key_joints
        self._pending: deque[_Pending] = deque()
        self.measured = 0  # samples measured into rows
        self.timed_out = 0  # joint states released by sync_timeout, not by their inputs
        self.skipped = 0  # samples that could not be used

    # ------------------------------------------------------------------ inputs
    def add_wrench(self, contact: str, wrench: WrenchSample, now_ns: int) -> None:
        """A wrench of ``contact``; one in an empty or unknown frame is dropped (reported)."""
        self.poll(now_ns - self._grace_ns)
        try:
            self.monitor.check_wrench(contact, wrench)
        except InputError as err:
            self._report(f'{contact} wrench dropped', str(err), WARN)
            return
        self._wrenches[contact].add(wrench.stamp_ns, wrench)
        self._release(now_ns)

    def add_odometry(self, odometry: OdometrySample, now_ns: int) -> None:
        """An odometry message; one in other frames than the parameters' is dropped."""
        self.poll(now_ns - self._grace_ns)
        params = self.params
        frame, child = odometry.frame_id, odometry.child_frame_id
        if frame and frame != params.world_frame:
            self._report('odometry dropped', f'odometry frame_id {frame!r} is not world_frame '
                         f'{params.world_frame!r}', WARN)
            return
        if child and child != params.base.frame:
            self._report('odometry dropped', f'odometry child_frame_id {child!r} is not '
                         f'base.frame {params.base.frame!r}', WARN)
            return
        self._odometry.add(odometry.stamp_ns, odometry)
        self._release(now_ns)

    def add_joint_state(self, joints: JointStateSample, now_ns: int) -> None:
        """A joint-state message: a sample, or joints of another publisher."""
        self.poll(now_ns - self._grace_ns)
        names = joints.names
        missing = self._missing_joints(names)
        if (missing and names and len(joints.position) == len(names)
                and self._key_joints.isdisjoint(names)):
            # Another publisher's joints (a hand driver): kept for the samples.
            key = frozenset(names)
            group = self._groups.get(key)
            if group is None:
                if len(self._groups) >= MAX_GROUPS:
                    self._report('joint_states dropped', f'more than {MAX_GROUPS} '
                                 'different joint sets without the leg joints', WARN)
                    return
                group = self._groups[key] = Stream(self._joint_timeout_ns)
            group.add(joints.stamp_ns, joints)
            self._release(now_ns)
            return
        self._jumped(joints.stamp_ns)
        self._joints.add(joints.stamp_ns, joints)
        if len(self._pending) >= MAX_WAITING:
            self.timed_out += 1
            self._measure(self._pending.popleft())
        self._pending.append(_Pending(joints, now_ns, missing=missing))
        self._release(now_ns)

    def _jumped(self, stamp: int) -> None:
        """Forget the inputs still on the old time line after the joints jumped back.

        A bag loop or a clock reset: an input that has jumped already is kept.
        """
        last = self._joints.last
        if last is None or stamp >= last - MAX_REORDER_NS:
            return
        for stream in (*self._wrenches.values(), self._odometry, *self._groups.values()):
            if stream.last is not None and stream.last > stamp + MAX_REORDER_NS:
                stream.clear()

    def add_undecodable_joint_state(self, error: str, now_ns: int) -> None:
        """A ``joint_states`` message that could not be decoded (a row if rows are kept)."""
        self.poll(now_ns - self._grace_ns)
        self._pending.append(_Pending(None, now_ns, error))
        self._release(now_ns)

    # ------------------------------------------------------------------ release
    @property
    def waiting(self) -> int:
        """Joint states received but not yet measured."""
        return len(self._pending)

    @property
    def rows(self) -> int:
        """Rows measured but not yet handed to the sink."""
        return self.batch.size

    @property
    def newest_row(self) -> tuple[int, int] | None:
        """The newest row not yet handed to the sink, as ``(stamp, arrival)`` [ns].

        The arrival is its joint state's (what :meth:`add_joint_state` was given); None
        when there is no such row.
        """
        batch = self.batch
        if not batch.size:
            return None
        return int(batch.stamp_ns[batch.size - 1]), self._arrivals[-1]

    def deadline_ns(self) -> int | None:
        """When the oldest waiting joint state stops waiting (None: none waits)."""
        return self._pending[0].arrival + self._sync_ns if self._pending else None

    def poll(self, now_ns: int) -> None:
        """Release the joint states that have waited ``sync_timeout`` by ``now_ns``."""
        pending = self._pending
        while pending and now_ns - pending[0].arrival >= self._sync_ns:
            head = pending.popleft()
            if head.joints is not None:
                self.timed_out += 1
            self._measure(head)
        if pending:
            self._release(now_ns)

    def finish(self) -> None:
        """Release every waiting joint state and hand all rows to the sink (end of input)."""
        while self._pending:
            self._measure(self._pending.popleft())
        self.flush()

    def flush(self) -> None:
        """Compute the criteria of the measured rows and hand them to the sink."""
        batch = self.batch
        if batch.size:
            arrivals, self._arrivals = self._arrivals, []
            try:
                rows = self._finish(batch)
            finally:  # a failure (a bug) loses these rows, not every later batch with them
                batch.clear()
            self._sink(rows, arrivals)

    def _tolerance(self) -> int:
        """Half the joint-state period (before it is known: half of 1 ms)."""
        period = self._joints.period
        return DEFAULT_TOLERANCE_NS if period is None else period // 2

    def _release(self, now_ns: int) -> None:
        pending = self._pending
        while pending:
            head = pending[0]
            if head.joints is not None and not self._complete(head):
                return
            self._measure(pending.popleft())

    def _complete(self, head: _Pending) -> bool:
        assert head.joints is not None
        if head.missing and not head.missing.issubset(
                name for group in self._groups for name in group):
            return False  # the rest may come from another publisher not seen yet
        t = head.joints.stamp_ns
        tol = self._tolerance()
        if self._uses_odometry and not self._odometry.complete(t, tol):
            return False
        for stream in self._wrenches.values():
            if not stream.complete(t, tol):
                return False
        return not self._groups or all(group.complete(t, tol)
                                       for group in self._groups.values())

    def _assemble(self, joints: JointStateSample, tol: int) -> JointStateSample:
        """``joints`` with the other publishers' joints of its instant added."""
        t = joints.stamp_ns
        names = list(joints.names)
        positions = [joints.position]
        velocities = [joints.velocity]
        have = set(names)
        for group in self._groups.values():
            other = group.nearest(t, tol)
            if not isinstance(other, JointStateSample):
                continue
            group_names = other.names
            take = [i for i, n in enumerate(group_names) if n not in have]
            if not take:
                continue
            names += [group_names[i] for i in take]
            have.update(names[-len(take):])
            positions.append(np.asarray(other.position, dtype=float)[take])
            velocities.append(None if other.velocity is None or
                              len(other.velocity) != len(group_names)
                              else np.asarray(other.velocity, dtype=float)[take])
        if len(positions) == 1:
            return joints
        velocity = (None if any(v is None or (len(v) == 0 and len(p) > 0)
                                for v, p in zip(velocities, positions, strict=True))
                    else np.concatenate([np.asarray(v, dtype=float) for v in velocities
                                         if v is not None]))
        return JointStateSample(t, tuple(names), np.concatenate(
            [np.asarray(p, dtype=float) for p in positions]), velocity)

    def _measure(self, pending: _Pending) -> None:
        batch = self.batch
        joints = pending.joints
        try:
            if joints is None:
                raise InputError(pending.error)
            tol = self._tolerance()
            t = joints.stamp_ns
            if self._groups:
                joints = self._assemble(joints, tol)
            odometry = self._odometry.nearest(t, tol) if self._uses_odometry else None
            wrenches = {name: stream.nearest(t, tol)
                        for name, stream in self._wrenches.items()}
            self.monitor.measure(Sample(joints, odometry, wrenches),  # type: ignore[arg-type]
                                 batch)
        except InputError as err:
            self.skipped += 1
            self._report('sample skipped', str(err), ERROR)
            if not self._keep_failed:
                return
            batch.failed(joints.stamp_ns if joints is not None else pending.arrival)
        else:
            self.measured += 1
        self._arrivals.append(pending.arrival)
        if batch.size == batch.capacity:
            self.flush()

    def set_params(self, params: Params) -> None:
        """Take new values of the runtime parameters (see :meth:`StabilityMonitor.set_params`)."""
        self.monitor.set_params(params)
        self.params = params
        self._sync_ns = round(params.sync_timeout * 1e9)
        self._joint_timeout_ns = round(params.joint_state_timeout * 1e9)
        for contact in params.contacts:
            self._wrenches[contact.name].timeout = round(params.wrench_timeout * 1e9)
        self._odometry.timeout = round(params.odometry_timeout * 1e9)
        for stream in (self._joints, *self._groups.values()):
            stream.timeout = self._joint_timeout_ns

    def reset(self) -> None:
        """Forget the monitor's filters and contact states and every input's history."""
        self.monitor.reset()
        for stream in (*self._wrenches.values(), self._odometry, self._joints,
                       *self._groups.values()):
            stream.clear()
