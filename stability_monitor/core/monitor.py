"""The measurement: an aligned :class:`Sample` in, a row of a batch out; then the criteria.

:class:`~.session.InputSession` (the node's and ``analyze``'s one entry point) calls
:meth:`StabilityMonitor.measure` for every joint-state sample it has paired, and
:meth:`StabilityMonitor.finish` for a batch of them. Nothing here reads a clock: time is
the sample's header stamp.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from . import kernels
from .base_state import OdometryBase, StanceFootBase, fixed_frame_motion
from .criteria import Criteria, MeasuredBatch, cache_misses, compute_criteria, warm_up
from .errors import ConfigError, InputError, InputMismatchError, ModelError
from .filters import Differentiator, MatchedLowPass
from .flags import (
    ACCELERATION_UNKNOWN,
    CONTACT_UNKNOWN,
    TIME_JUMP,
)
from .model import RobotModel, check_finite
from .params import ContactParams, Params
from .samples import JointStateSample, Sample, WrenchSample

#: Inputs beyond these are rejected as implausible (a corrupt message, a unit error).
MAX_JOINT_POSITION = 1e4  # [rad or m]
MAX_JOINT_VELOCITY = 1e4  # [rad/s or m/s]
MAX_FORCE = 1e5  # [N]
MAX_TORQUE = 1e5  # [N m]

#: A joint state stamped at most this much before the previous one is a late (reordered)
#: message and is skipped; further back, time jumped (a bag loop, a clock reset) [ns].
MAX_REORDER_NS = 10_000_000

_LOCAL = pin.ReferenceFrame.LOCAL

__all__ = ['DetachedRows', 'StabilityMonitor']


@dataclass
class _Contact:
    params: ContactParams
    frame_id: int
    sole_in_frame: np.ndarray  # (2, N): sole vertices in the contact frame (z = 0)
    wrench_frames: dict[str, int] = field(default_factory=dict)


class _Staged:
    """Rows of a batch accepted by :meth:`StabilityMonitor.measure` and not yet computed.

    With odometry, ``measure`` checks a sample and gathers its values here; the rest
    (filters, base, Pinocchio, contacts, the row) runs for all staged rows at once in
    :meth:`StabilityMonitor.complete`, in order, as it would have sample by sample.
    """

    def __init__(self, capacity: int, contacts: int, nq: int, nv: int) -> None:
        n, c = capacity, contacts
        self.capacity = capacity
        self.size = 0
        self.batch: MeasuredBatch | None = None
        self.rows = np.zeros(n, dtype=np.int64)  # the batch row of each
        self.stamps = np.zeros(n, dtype=np.int64)
        self.restarts = np.zeros(n, dtype=np.int8)  # kernels.RESTART_*
        self.dts = np.zeros(n)
        self.flags = np.zeros(n, dtype=np.int64)
        self.use_message = np.zeros(n, dtype=bool)  # the message's joint velocities
        self.q = np.zeros((n, nq))
        self.v = np.zeros((n, nv))
        self.a = np.zeros((n, nv))
        self.velocity_known = np.zeros(n, dtype=bool)
        self.acceleration_known = np.zeros(n, dtype=bool)
        self.odometry_stamps = np.zeros(n, dtype=np.int64)
        self.odometry = np.zeros((n, 13))  # the root's pose and twist at the message
        self.wrenches = np.zeros((n, c, 6))
        self.has_wrench = np.zeros((n, c), dtype=bool)
        self.wrench_frames = np.zeros((n, c), dtype=np.int64)
        self.wrench_state = np.zeros((n, c), dtype=np.int8)
        self.com = np.zeros((n, 3))
        self.hg = np.zeros((n, 6))
        self.dhg = np.zeros((n, 6))
        self.placements = np.zeros((n, 2, c, 4, 4))  # wrench frame, sole frame
        self.stance = np.zeros(n, dtype=np.int64)
        # The FRI's reconstruction: the stance sole's twist and acceleration (LOCAL) in
        # the measured motion, the motion with it at rest, that motion's dhg.
        self.sole_motion = np.zeros((n, 2, 6))
        self.fixed_v = np.zeros((n, nv))
        self.fixed_a = np.zeros((n, nv))
        self.fixed_dhg = np.zeros((n, 6))


#: What a monitor may load when it is made (``StabilityMonitor(preload=...)``).
PRELOADS = ('all', 'staging', 'finishing')

#: What :meth:`StabilityMonitor.measure` writes into a staged row: all that
#: :meth:`StabilityMonitor.complete` needs of it (the rest it computes).
_STAGED_INPUTS = ('rows', 'stamps', 'restarts', 'dts', 'flags', 'use_message', 'q', 'v',
                  'odometry_stamps', 'odometry', 'wrenches', 'has_wrench', 'wrench_frames')


@dataclass
class DetachedRows:
    """A batch's rows as :meth:`StabilityMonitor.measure` left them, to finish elsewhere.

    Picklable copies: ``batch``, the rows (the staged ones hold only their stamp yet), and
    ``staged``, the staged rows' inputs (empty with the stance-foot base, whose rows are
    measured in full). When every row is staged or failed (with odometry, always) the
    rows are not copied (half the bytes): ``batch`` is None and ``failed`` holds the
    failed rows' indices and stamps ((2, k) int64), all that is known of them. ``size``:
    the rows. Made by :meth:`StabilityMonitor.detach`, finished by
    :meth:`StabilityMonitor.finish_detached`.
    """

    batch: MeasuredBatch | None
    staged: dict[str, np.ndarray]
    size: int
    failed: np.ndarray | None = None

    def __len__(self) -> int:
        return self.size


class StabilityMonitor:
    """Compute every stability criterion of SPEC.md for a stream of aligned samples.

    The work is split in two: :meth:`measure` does the stateful, per-sample part (joint
    mapping, base state, filters, contact detection, Pinocchio) into a row of a
    :class:`~.criteria.MeasuredBatch`; :meth:`finish` computes every criterion for a whole
    batch in the compiled kernel.

    With odometry, :meth:`measure` only checks a sample and gathers its values (a
    staged row); :meth:`complete` (called by :meth:`finish`) then measures the staged
    rows of the batch together: the filters, the base and the contacts in compiled scans
    over the rows, Pinocchio's calls in a loop between them. The rows are those of a
    sample-by-sample measurement; the node (batches of one) and ``analyze`` (batches of
    thousands) run this same path. The stance-foot base is measured sample by sample:
    the base of a sample needs its contact states.

    A batch may also be finished by another monitor (of the same robot and parameters):
    :meth:`detach`, instead of :meth:`finish`, hands the rows over as :meth:`measure` left
    them; that monitor's :meth:`finish_detached`, given every detached batch in order,
    measures the staged rows and computes the criteria: the rows this one would have.
    ``analyze`` so reads and pairs the samples in one process and measures them in
    another.

    Args:
        model: The robot model.
        params: Validated parameters; every frame they name is checked against the URDF.
        preload: The compiled kernels loaded now, for what the monitor will do (any other
            loads at its first use; see :data:`PRELOADS`): ``'all'``; ``'staging'``, it
            measures samples and detaches its batches (:meth:`detach`, as ``analyze``'s
            reading process); ``'finishing'``, it finishes batches another detached
            (:meth:`finish_detached`, as ``analyze``'s files process).

    Raises:
        ConfigError: a frame named in the parameters is not in the URDF, or the base frame
            is not rigidly attached to the root link.
    """

    def __init__(self, model: RobotModel, params: Params, *,
                 preload: str = 'all') -> None:
        if preload not in PRELOADS:
            raise ValueError(f'preload {preload!r} is not one of {", ".join(PRELOADS)}')
        self.robot = model
        self.params = params
        self.model = model.model
        try:
            sole_frames = [model.sole_frame(c.frame, c.sole_offset, name=f'{c.name}_sole',
                                            what=f"parameter '{c.name}.frame'")
                           for c in params.contacts]
        except ModelError as err:
            raise ConfigError(str(err)) from err
        self.data = model.data  # after the sole frames: it knows them
        self.fixed_data = self.model.createData()  # for the stance-foot reconstruction
        self.mass = model.mass
        self.gravity = params.gravity
        self.ground_height = params.ground_height
        self.model.gravity.linear = np.array([0.0, 0.0, -params.gravity])
        try:
            self.base_in_root = model.check_rigid_on_root(params.base.frame,
                                                          what="parameter 'base.frame'")
            self.contacts = []
            for contact, fid in zip(params.contacts, sole_frames, strict=True):
                self.contacts.append(_Contact(
                    params=contact, frame_id=fid,
                    sole_in_frame=contact.sole_vertices_in_frame.T.copy()))
        except ModelError as err:
            raise ConfigError(str(err)) from err
        self.contact_names = tuple(c.params.name for c in self.contacts)
        self._contact_of = {c.params.name: c for c in self.contacts}
        self.support = np.array([c.params.support for c in self.contacts])
        self.friction_coefficients = np.array([c.params.friction_coefficient
                                               for c in self.contacts])
        self.max_sole_vertices = sum(len(c.params.sole_vertices) for c in self.contacts
                                     if c.params.support)
        # Contact detection (kernels.contact_states): thresholds, the hysteresis' state.
        count = len(self.contacts)
        self._thresholds = np.zeros(count)
        self._releases = np.zeros(count)
        self._set_thresholds(params)
        self._contact_state = np.zeros(count, dtype=bool)
        self._reported = np.zeros(count, dtype=bool)
        # Scratch arrays of the row's kernels (kernels.measured_row).
        self._placements = np.zeros((2, count, 4, 4))  # wrench frame, sole frame
        self._wrench_values = np.zeros((count, 6))
        self._has_wrench = np.zeros(count, dtype=bool)
        self._wrench_frames = [0] * count  # the frame of each contact's wrench
        self._sole_frames = [c.frame_id for c in self.contacts]
        # A frame on the same body as a contact's sole (an ankle F/T sensor's), its
        # placement in the sole frame: the staged rows read the sole's placement from
        # Pinocchio and compose that frame's (kernels.contact_rows), a read less a row.
        frames = self.model.frames
        self._on_sole = np.zeros((count, len(frames)), dtype=bool)
        self._in_sole = np.zeros((count, len(frames), 4, 4))
        for k, sole_id in enumerate(self._sole_frames):
            sole = frames[sole_id]
            for fid, frame in enumerate(frames):
                if frame.parentJoint == sole.parentJoint:
                    self._on_sole[k, fid] = True
                    self._in_sole[k, fid] = (sole.placement.actInv(frame.placement)
                                             ).homogeneous
        self._on_sole_lists = self._on_sole.tolist()
        self._wrench_state = np.zeros(count, dtype=np.int8)
        self._in_polygon = np.zeros(count, dtype=bool)
        self._normal_force = np.zeros(count)
        self._sole_sizes = np.array([c.sole_in_frame.shape[1] for c in self.contacts],
                                    dtype=np.int64)
        self._soles = np.zeros((count, 2, max(self._sole_sizes.max(initial=0), 1)))
        for k, measured in enumerate(self.contacts):
            self._soles[k, :, :measured.sole_in_frame.shape[1]] = measured.sole_in_frame
        self._stance_mode = params.base.source == 'stance_foot'
        nv = self.model.nv
        self._velocity_filter = Differentiator(params.acceleration_cutoff,
                                               len(model.joint_names))
        # With odometry the base's acceleration comes from the odometry's own stamps.
        self._acceleration_filter = Differentiator(params.acceleration_cutoff,
                                                   nv if self._stance_mode else nv - 6)
        self._contact_filter = MatchedLowPass(params.acceleration_cutoff, 6)
        self._staged: _Staged | None = None
        self._odometry_base = OdometryBase(
            self.base_in_root, params.acceleration_cutoff,
            round(params.odometry_timeout * 1e9),
            twist_in_world=params.base.twist_frame == 'world')
        self._gap_ns = round(params.joint_state_timeout * 1e9)
        self.key_joints = self._support_chain_joints()
        self._stance_base = StanceFootBase(
            self.model, self.fixed_data, [c.frame_id for c in self.contacts],
            [c.params.support for c in self.contacts], params.ground_height)
        self._last_stamp: int | None = None
        self._neutral = self.robot.neutral()
        self._weight = np.array([0.0, 0.0, self.mass * self.gravity])
        self.time_jumps = 0
        self._detaching = False  # detach() was called: another monitor has the state
        # The compiled kernels now, not when the first sample arrives. A monitor that
        # stages with the stance-foot base measures every sample: all of them then, but
        # the criteria's.
        self.compiled_kernel = warm_up() if preload != 'staging' else False
        self.compiled_kernel |= self._warm_up(
            'all' if preload == 'staging' and self._stance_mode else preload)

    def _warm_up(self, preload: str) -> bool:
        """Load (or compile) the kernels of :meth:`measure`, with the types it calls them.

        Loading one from numba's cache takes 3-25 ms, the first of a process 0.15-0.25 s
        more (numba's own start). With ``preload`` (see :meth:`__init__`):

        * ``'staging'``: those that stage a row, the joints' (on plain arrays and on
          read-only ones, as decoded from a bag's buffer) and the odometry's;
        * ``'finishing'``: those of the staged rows (the staged path on no row) and the
          quaternions of the output bag's ``/tf``;
        * ``'all'``: both, and the per-sample kernels (the stance foot's path,
          :meth:`fill_row`) and the filters' steps, on plain arrays.

        Returns:
            Whether a kernel had to be compiled.
        """
        staging = (kernels.joint_vectors, kernels.odometry_values)
        finishing = (kernels.base_rows, kernels.contact_rows, kernels.stance_fixed_rows,
                     kernels.quaternions_of_rotations)
        compiled = {'staging': staging, 'finishing': finishing}.get(preload, (
            *staging, *finishing, kernels.measured_row, kernels.contact_states,
            kernels.wrench_states, kernels.differentiate_step, kernels.low_pass_step,
            kernels.joint_angles))
        before = cache_misses(compiled)
        if preload != 'finishing':
            index = np.zeros(1, dtype=np.intp)
            read_only = np.zeros(1)  # as decoded from a bag's buffer
            read_only.flags.writeable = False
            for positions in (np.zeros(1), read_only):
                for velocities in (np.zeros(1), read_only):
                    kernels.joint_vectors(positions, velocities, index, index, index,
                                          np.zeros(1, dtype=np.bool_), np.zeros(1),
                                          np.zeros(1))
            kernels.odometry_values(np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]), np.zeros(3),
                                    np.zeros(3), 1.0, np.empty(13))
        if preload != 'staging':
            staged = _Staged(1, len(self.contacts), self.model.nq, self.model.nv)
            self._measure_staged(staged, self.new_batch(1), 0)
            kernels.stance_fixed_rows(0, staged.stance, staged.q, staged.v, staged.a,
                                      staged.placements, staged.sole_motion, staged.fixed_v,
                                      staged.fixed_a)
            kernels.quaternions_of_rotations(np.zeros((1, 3, 3)), np.empty((1, 4)))  # /tf
        if preload != 'all':
            return cache_misses(compiled) > before
        batch = MeasuredBatch(1, 1, 1)
        placements, wrenches = np.zeros((2, 1, 4, 4)), np.zeros((1, 6))
        flag = np.zeros(1, dtype=np.bool_)
        kernels.contact_states(placements, wrenches, flag, np.zeros(1), np.zeros(1), flag, flag,
                               np.zeros(1), flag)
        kernels.measured_row(0, 0, 0, np.zeros(1), flag, np.zeros(1, dtype=np.int8),
                             np.zeros(3), np.zeros(6), np.zeros(6), 1.0, True, True,
                             placements, wrenches, flag, flag, np.zeros((1, 2, 1)),
                             np.ones(1, dtype=np.int64), flag, batch.stamp_ns, batch.q,
                             batch.flags, batch.active, batch.wrench_state, batch.com,
                             batch.com_velocity, batch.hg, batch.dhg, batch.fri_wrench,
                             batch.force, batch.torque, batch.origin, batch.contact_total,
                             batch.plane_point, batch.plane_normal, batch.sole_xy,
                             batch.sole_count, batch.single_sole)
        kernels.wrench_states(np.zeros((1, 6)), np.ones(1, dtype=np.bool_), 1.0, 1.0,
                              np.zeros(1, dtype=np.int8))
        Differentiator(1.0).update(np.zeros(1), 1e-3)
        MatchedLowPass(1.0).update(np.zeros(1), 1e-3)
        self.robot.joint_positions_of(self._neutral)
        return cache_misses(compiled) > before

    def new_batch(self, capacity: int) -> MeasuredBatch:
        """An empty batch sized for this robot."""
        return MeasuredBatch(capacity, len(self.contacts), max(self.max_sole_vertices, 1),
                             self.model.nq)

    def set_params(self, params: Params) -> None:
        """Take new values of the runtime parameters (thresholds, timeouts, cut-off).

        ``params`` must differ from the current ones only in parameters marked
        ``runtime`` in :data:`.params.PARAMETERS`; filter and contact states are kept.
        Rows staged before are measured first, with the former values.
        """
        self._check_not_detaching('set_params')
        self._complete_staged()
        self.params = params
        for contact, contact_params in zip(self.contacts, params.contacts, strict=True):
            contact.params = contact_params
        self._set_thresholds(params)
        self.friction_coefficients = np.array([c.friction_coefficient
                                               for c in params.contacts])
        tau = 1.0 / (2.0 * np.pi * params.acceleration_cutoff)
        for smoother in (self._velocity_filter, self._acceleration_filter,
                         self._contact_filter, self._odometry_base.filter):
            smoother.tau = tau
        self._odometry_base.timeout_ns = round(params.odometry_timeout * 1e9)
        self._gap_ns = round(params.joint_state_timeout * 1e9)

    def _set_thresholds(self, params: Params) -> None:
        """Each contact's detection thresholds: active above, released below [N]."""
        for k, contact in enumerate(params.contacts):
            self._thresholds[k] = contact.contact_force_threshold
            self._releases[k] = contact.contact_force_threshold * params.contact_release_ratio

    # ----------------------------------------------------------------- state handling
    def reset(self) -> None:
        """Forget filter and contact history (after a jump back in time).

        Rows staged before are measured first, with the history they were staged with.
        """
        self._check_not_detaching('reset')
        self._complete_staged()
        self._reset_state()

    def _reset_state(self) -> None:
        self._velocity_filter.reset()
        self._acceleration_filter.reset()
        self._contact_filter.reset()
        self._odometry_base.reset()
        self._contact_state[:] = False
        self._last_stamp = None
        self._stance_base.reset()

    def _support_chain_joints(self) -> frozenset[str]:
        """Names of the joints between the root and the support contacts' frames."""
        model = self.model
        names: set[str] = set()
        for contact in self.contacts:
            if not contact.params.support:
                continue
            joint = model.frames[contact.frame_id].parentJoint
            while joint > 1:  # 0 is the universe, 1 the free flyer
                names.add(str(model.names[joint]))
                joint = model.parents[joint]
        return frozenset(names)

    def check_wrench(self, contact: str, wrench: WrenchSample) -> None:
        """Check a wrench's frame against the URDF before it is kept.

        Raises:
            InputMismatchError: empty or unknown ``frame_id``.
        """
        self._wrench_frame_id(self._contact_of[contact], wrench.frame)

    def _wrench_frame_id(self, contact: _Contact, frame: str) -> int:
        fid = contact.wrench_frames.get(frame)
        if fid is None:
            if not frame:
                raise InputMismatchError(
                    f'wrench of {contact.params.name!r} has an empty frame_id')
            if not self.model.existFrame(frame):
                raise InputMismatchError(f'wrench of {contact.params.name!r} is in frame '
                                         f'{frame!r}, which is not in the URDF')
            fid = int(self.model.getFrameId(frame))
            contact.wrench_frames[frame] = fid
        return fid

    # ----------------------------------------------------------------- entry points
    def finish(self, batch: MeasuredBatch) -> Criteria:
        """Every criterion for the rows of ``batch`` (its staged rows measured first)."""
        self.complete(batch)
        return compute_criteria(batch, mass=self.mass, gravity=self.gravity,
                                ground_height=self.ground_height, support=self.support,
                                friction_coefficients=self.friction_coefficients)

    def detach(self, batch: MeasuredBatch) -> DetachedRows:
        """The rows of ``batch`` so far, for another monitor's :meth:`finish_detached`.

        In place of :meth:`finish`: the staged rows are handed over, not measured (this
        monitor's filters, base and contact states stay as they were: the other monitor
        carries them on). ``batch`` may be cleared and reused at once.
        """
        self._detaching = True
        staged = self._staged
        inputs: dict[str, np.ndarray] = {}
        if staged is not None and staged.batch is batch and staged.size:
            n = staged.size
            inputs = {name: getattr(staged, name)[:n].copy() for name in _STAGED_INPUTS}
            staged.size = 0
        failed = batch.failed_rows
        if len(inputs.get('rows', ())) + len(failed) == batch.size:  # no row measured here
            rows = np.array(failed, dtype=np.int64)
            return DetachedRows(None, inputs, batch.size, np.stack([rows, batch.stamp_ns[rows]]))
        return DetachedRows(batch.head(), inputs, batch.size)

    def _check_not_detaching(self, what: str) -> None:
        if self._detaching:
            raise RuntimeError(f'{what} on a monitor that detaches its batches: the monitor '
                               'that finishes them would not know; measure and finish in '
                               'one monitor to reset or change parameters')

    def finish_detached(self, rows: DetachedRows) -> Criteria:
        """Every criterion for rows another monitor detached (:meth:`detach`).

        This monitor must be given that monitor's every detached batch, in order, and
        not measure samples itself: its filters, base and contact states carry on from
        batch to batch as the other's would have.
        """
        batch = rows.batch
        if batch is None:  # every row staged or failed (see DetachedRows)
            batch = self.new_batch(max(rows.size, 1))
            assert rows.failed is not None
            batch.set_failed(rows.failed[0], rows.failed[1])
            batch.failed_rows = rows.failed[0].tolist()
            if rows.staged:
                batch.stamp_ns[rows.staged['rows']] = rows.staged['stamps']
            batch.size = rows.size
        if rows.staged:
            staged = self._staged_for(batch)
            n = len(rows.staged['stamps'])
            for name, values in rows.staged.items():
                getattr(staged, name)[:n] = values
            staged.size = n
        return self.finish(batch)

    def measure(self, sample: Sample, batch: MeasuredBatch) -> None:
        """Measure one aligned sample into the next row of ``batch``.

        With odometry the row is staged: its values are computed by :meth:`complete`
        (which :meth:`finish` calls), from the state the monitor had when it was staged.

        Raises:
            InputError: the joint-state sample cannot be used (NaN, sizes that disagree,
                missing odometry); :class:`InputMismatchError` when the inputs do not fit
                the model (missing joints, a wrench in an unknown frame). Neither the
                monitor's state nor the batch is changed then.
        """
        joints = sample.joints
        stamp = joints.stamp_ns

        # Time: duplicates keep the filters; a late message (a little before the previous
        # one) is skipped, it would be differentiated with a negative dt; a jump further
        # back resets the filters.
        dt = 0.0
        jumped = False
        if self._last_stamp is not None:
            behind = self._last_stamp - stamp
            if 0 < behind <= MAX_REORDER_NS:
                raise InputError(f'joint_states stamped {behind * 1e-6:.3g} ms before the '
                                 'previous one: out of order, skipped')
            jumped = behind > 0
            dt = 0.0 if jumped else -behind * 1e-9

        # Joints, into the staged row's vectors (with odometry) or new ones. A staged row
        # needs no neutral start: every joint is written (a missing one is an error),
        # the velocities by the message or by complete(), the base by complete().
        stance_mode = self._stance_mode
        if stance_mode:
            q = self._neutral.copy()
            v = np.zeros(self.model.nv)
        else:
            current = self._staged
            staged = (current if current is not None and current.batch is batch
                      else self._staged_for(batch))
            s = staged.size
            q, v = staged.q[s], staged.v[s]
        use_message = self._joint_vectors(joints, q, v)

        # Wrenches and odometry are checked before any state changes.
        wrenches = [sample.wrenches.get(name) for name in self.contact_names]
        if stance_mode:
            self._load_wrenches(wrenches, self._wrench_values, self._has_wrench,
                                self._wrench_frames)
        else:
            self._load_wrenches(wrenches, staged.wrenches[s], staged.has_wrench[s],
                                staged.wrench_frames[s])
            odometry = sample.odometry
            if odometry is None:
                raise InputError('no odometry within odometry_timeout (base.source: odometry)')
            self._odometry_base.convert(odometry, staged.odometry[s])
            odometry_stamp = odometry.stamp_ns

        # From here on the sample is accepted: state changes.
        flags = 0
        restart = kernels.RESTART_NONE
        if jumped:
            self.time_jumps += 1
            flags |= TIME_JUMP
            restart = kernels.RESTART_JUMP
        elif dt * 1e9 > self._gap_ns:  # joint states stopped for a while: start again
            restart = kernels.RESTART_GAP
        if stance_mode:
            self._measure_stance(batch, stamp, dt, restart, flags, q, v, use_message)
            self._last_stamp = stamp
            return
        self._last_stamp = stamp
        staged.odometry_stamps[s] = odometry_stamp
        staged.stamps[s] = stamp
        staged.dts[s] = dt
        staged.restarts[s] = restart
        staged.flags[s] = flags
        staged.use_message[s] = use_message
        row = batch.size
        staged.rows[s] = row
        batch.stamp_ns[row] = stamp  # the row's other fields wait for complete()
        batch.size = row + 1
        staged.size = s + 1

    def _joint_vectors(self, joints: JointStateSample, q: np.ndarray, v: np.ndarray) -> bool:
        """The sample's joints into ``q`` and, if it has usable ones, velocities into ``v``.

        Returns:
            Whether ``v`` holds the message's velocities (else they are differentiated).

        Raises:
            InputError: see :meth:`measure`.
        """
        position = joints.position
        if len(position) != len(joints.names):
            raise InputError(f'joint_states has {len(joints.names)} names but '
                             f'{len(position)} positions')
        mapping = self.robot.joint_map(joints.names)
        velocity = joints.velocity
        velocity_count = 0 if velocity is None else len(velocity)
        use_message = self.params.velocity_source != 'differentiate' and velocity_count > 0
        velocity_fits = use_message and velocity_count == len(joints.names)
        largest_q, largest_v = self.robot.joint_vectors(
            mapping, position, velocity if velocity_fits else None, q, v)
        if not largest_q <= MAX_JOINT_POSITION:  # NaN fails too
            check_finite('joint_states positions', q)
            raise InputError(f'joint_states positions beyond {MAX_JOINT_POSITION:g}: '
                             'implausible, sample skipped')
        if use_message:
            if not velocity_fits:
                raise InputError(f'joint_states has {len(joints.names)} names but '
                                 f'{velocity_count} velocities')
            if not largest_v <= MAX_JOINT_VELOCITY:  # NaN fails too
                check_finite('joint_states velocities', v)
                raise InputError(f'joint_states velocities beyond {MAX_JOINT_VELOCITY:g}: '
                                 'implausible, sample skipped')
        elif self.params.velocity_source == 'message':
            raise InputError('joint_states has no velocities (velocity_source: message)')
        return use_message

    def _staged_for(self, batch: MeasuredBatch) -> _Staged:
        """The staged rows of ``batch`` (those of another batch are completed first)."""
        staged = self._staged
        if staged is not None and staged.batch is not batch:
            self._complete_staged()
        if staged is None or staged.capacity < batch.capacity:
            staged = self._staged = _Staged(batch.capacity, len(self.contacts),
                                            self.model.nq, self.model.nv)
        staged.batch = batch
        return staged

    def complete(self, batch: MeasuredBatch) -> None:
        """Measure the rows of ``batch`` staged by :meth:`measure` (see the class)."""
        staged = self._staged
        if staged is not None and staged.batch is batch:
            self._complete_staged()

    def _complete_staged(self) -> None:
        staged = self._staged
        if staged is None or not staged.size or staged.batch is None:
            return
        n = staged.size
        staged.size = 0
        self._measure_staged(staged, staged.batch, n)

    def _measure_staged(self, staged: _Staged, batch: MeasuredBatch, n: int) -> None:
        """The first ``n`` rows of ``staged`` into their rows of ``batch``."""
        robot, base = self.robot, self._odometry_base
        velocity, acceleration = self._velocity_filter, self._acceleration_filter
        stages = np.array([velocity.stage, acceleration.stage, base.filter.stage],
                          dtype=np.int64)
        kernels.base_rows(
            n, staged.stamps, staged.restarts, staged.dts, staged.use_message, staged.q,
            staged.v, staged.a, staged.velocity_known, staged.acceleration_known,
            robot.idx_q, robot.idx_v, robot.unbounded, staged.odometry_stamps,
            staged.odometry, base.timeout_ns, velocity.tau, stages, velocity.last,
            velocity.estimate, acceleration.last, acceleration.estimate, base.filter.last,
            base.filter.estimate, base.status, base.jerk, staged.wrenches,
            staged.has_wrench, MAX_FORCE, MAX_TORQUE, staged.wrench_state)
        velocity.stage, acceleration.stage, base.filter.stage = stages.tolist()
        # Pinocchio, per row: the centroidal values (as :meth:`_centroidal`) and, as it
        # places the joints, the soles of the contacts with a wrench, and the wrench
        # frames not on a sole's body (the others are composed in contact_rows). The
        # loop is the hottest Python of analyze and of the node: its names bound once.
        model, data = self.model, self.data
        rate, momentum = pin.computeCentroidalMomentumTimeVariation, pin.computeCentroidalMomentum
        place = pin.updateFramePlacement
        data_com, data_hg, data_dhg = data.com, data.hg, data.dhg
        com, hg, dhg = staged.com, staged.hg, staged.dhg
        sole_frames, on_sole = self._sole_frames, self._on_sole_lists
        for s, (known, has_wrench, frames, q, v, a, placements) in enumerate(zip(
                staged.acceleration_known[:n].tolist(), staged.has_wrench[:n].tolist(),
                staged.wrench_frames[:n].tolist(), staged.q[:n], staged.v[:n],
                staged.a[:n], staged.placements[:n], strict=True)):
            if known:
                rate(model, data, q, v, a)
            else:
                momentum(model, data, q, v)
            com[s] = data_com[0]
            hg[s] = data_hg.vector
            dhg[s] = data_dhg.vector
            for k, present in enumerate(has_wrench):
                if present:
                    placements[1, k] = place(model, data, sole_frames[k]).homogeneous
                    if not on_sole[k][frames[k]]:
                        placements[0, k] = place(model, data, frames[k]).homogeneous
        contact = self._contact_filter
        contact.stage = kernels.contact_rows(
            n, staged.wrench_frames, self._on_sole, self._in_sole,
            staged.rows, staged.stamps, staged.restarts, staged.dts, staged.flags,
            staged.q, staged.velocity_known, staged.acceleration_known, staged.com,
            staged.hg, staged.dhg, staged.placements, staged.wrenches, staged.has_wrench,
            staged.wrench_state, self._thresholds, self._releases, self.support,
            self._contact_state, self.mass, self._soles, self._sole_sizes, contact.tau,
            contact.stage, contact.last, contact.estimate, staged.stance, batch.stamp_ns,
            batch.q, batch.flags, batch.active, batch.wrench_state, batch.com,
            batch.com_velocity, batch.hg, batch.dhg, batch.fri_wrench, batch.force,
            batch.torque, batch.origin, batch.contact_total, batch.plane_point,
            batch.plane_normal, batch.sole_xy, batch.sole_count, batch.single_sole)
        self._fri_staged(staged, batch, n)

    def _fri_staged(self, staged: _Staged, batch: MeasuredBatch, n: int) -> None:
        """The FRI wrench of the staged rows with a stance sole (see :meth:`_fri_wrench`).

        Per row, the stance sole's motion in the measured motion (a kinematics pass),
        from it the motion with the sole at rest (:func:`.kernels.stance_fixed_rows`, for
        all rows at once), then its centroidal pass. The CoM is the measured one (the
        same configuration, the same computation).
        """
        # Lists: for the node's batches of one, far cheaper than numpy's index arrays.
        stance = staged.stance[:n].tolist()
        rows = [s for s, k in enumerate(stance) if k >= 0]
        if not rows:
            return
        model, data = self.model, self.fixed_data
        q, v, a, motion = staged.q, staged.v, staged.a, staged.sole_motion
        sole_frames = self._sole_frames
        for s in rows:
            k = stance[s]
            pin.forwardKinematics(model, data, q[s], v[s], a[s])
            motion[s, 0] = pin.getFrameVelocity(model, data, sole_frames[k], _LOCAL).vector
            motion[s, 1] = pin.getFrameAcceleration(model, data, sole_frames[k],
                                                    _LOCAL).vector
        fixed_v, fixed_a, dhg = staged.fixed_v, staged.fixed_a, staged.fixed_dhg
        kernels.stance_fixed_rows(n, staged.stance, q, v, a, staged.placements, motion,
                                  fixed_v, fixed_a)
        for s in rows:
            pin.computeCentroidalMomentumTimeVariation(model, data, q[s], fixed_v[s],
                                                       fixed_a[s])
            dhg[s] = data.dhg.vector
        wrench = dhg[rows]
        wrench[:, :3] += self._weight
        batch_rows = staged.rows[rows]
        batch.fri_wrench[batch_rows, :6] = wrench
        batch.fri_wrench[batch_rows, 6:] = staged.com[rows]

    def _measure_stance(self, batch: MeasuredBatch, stamp: int, dt: float, restart: int,
                        flags: int, q: np.ndarray, v: np.ndarray, use_message: bool) -> None:
        """The rest of :meth:`measure` with the stance-foot base, for one sample.

        The wrenches are loaded (:meth:`_load_wrenches`); ``q``, ``v`` hold the joints.
        """
        model, data = self.model, self.data
        if restart == kernels.RESTART_JUMP:
            self._reset_state()
        elif restart == kernels.RESTART_GAP:
            self._velocity_filter.reset()
            self._acceleration_filter.reset()
            self._contact_filter.reset()
        wrench_state = self._wrench_state
        kernels.wrench_states(self._wrench_values, self._has_wrench, MAX_FORCE, MAX_TORQUE,
                              wrench_state)
        velocity_known = True
        if not use_message:
            rates = self._velocity_filter.update(self.robot.joint_positions_of(q), dt)
            velocity_known = rates is not None
            v[self.robot.idx_v] = 0.0 if rates is None else rates
        # The base is not placed yet; the relative rotation of each wrench frame and
        # contact frame, all detection needs, does not depend on it. Then the
        # accelerations: the velocities differentiated, once known (a zero would give an
        # absurd acceleration), with the base's that keeps the stance sole at rest.
        pin.forwardKinematics(model, data, q)
        self._place_contacts()
        if self._detect_contacts():
            flags |= CONTACT_UNKNOWN
        active, normal_force = self._contact_state.tolist(), self._normal_force.tolist()
        v = self._stance_base.place(q, v, active, normal_force)
        a = None
        if velocity_known:
            acceleration = self._acceleration_filter.update(v, dt)
            if acceleration is not None:
                a = self._stance_base.acceleration(q, v, acceleration, active, normal_force)
        self._centroidal(q, v, a)
        self._place_contacts()  # the base moved; the soles in the polygon have wrenches
        finite = self._row(batch, stamp, q, v, a, self._reported, flags, wrench_state,
                           stance_fixed=True, velocity_known=velocity_known)
        total = batch.contact_total[batch.size - 1]
        if finite:  # delayed like the accelerations
            total[:] = self._contact_filter.update(total, dt)
        else:
            self._contact_filter.reset()

    def _detect_contacts(self) -> bool:
        """Update the contact states from the wrenches placed (:meth:`_place_contacts`).

        ``self._reported``: which are active now (a contact without a usable wrench is
        not; its state is kept for the hysteresis once wrenches come back).

        Returns:
            Whether a support contact's state is unknown (no usable wrench).
        """
        return kernels.contact_states(self._placements, self._wrench_values, self._has_wrench,
                                      self._thresholds, self._releases, self.support,
                                      self._contact_state, self._normal_force, self._reported)

    def _centroidal(self, q: np.ndarray, v: np.ndarray, a: np.ndarray | None) -> None:
        """Pinocchio's centroidal momentum of ``q, v`` (and its rate with ``a``).

        This also places the joints for ``q`` (``data.oMi``), as ``forwardKinematics``
        would, for :meth:`_place_contacts`.
        """
        if a is None:
            pin.computeCentroidalMomentum(self.model, self.data, q, v)
        else:
            pin.computeCentroidalMomentumTimeVariation(self.model, self.data, q, v, a)

    def _load_wrenches(self, wrenches: list[WrenchSample | None], values: np.ndarray,
                       has_wrench: np.ndarray, frames: np.ndarray | list[int]) -> None:
        """Each contact's wrench (None: none) and its frame into the arrays given.

        ``values`` (C, 6) force and moment, ``has_wrench`` (C,), ``frames`` (C,) frame ids.

        Raises:
            InputMismatchError: a wrench's frame is empty or not in the URDF.
        """
        for k, (contact, wrench) in enumerate(zip(self.contacts, wrenches, strict=True)):
            has_wrench[k] = wrench is not None
            if wrench is not None:
                frames[k] = self._wrench_frame_id(contact, wrench.frame)
                row = values[k]
                row[:3] = wrench.force_in_frame
                row[3:] = wrench.torque_in_frame

    def _place_contacts(self, placements: np.ndarray | None = None,
                        has_wrench: list[bool] | None = None,
                        wrench_frames: list[int] | None = None,
                        soles: np.ndarray | None = None) -> None:
        """The placements in the world of each contact's frames, from ``self.data``.

        Into ``placements`` (2, C, 4, 4): those of the wrench frame and the sole frame of
        a contact with a wrench (``has_wrench``, its frame in ``wrench_frames``; see
        :meth:`_load_wrenches`), and of the sole frame of a contact in ``soles`` (C,).
        By default the monitor's own (``self._placements``, ``self._has_wrench``,
        ``self._wrench_frames``); a staged row gives its own.
        """
        model, data = self.model, self.data
        if placements is None:
            placements = self._placements
        if has_wrench is None:
            has_wrench = self._has_wrench.tolist()
        if wrench_frames is None:
            wrench_frames = self._wrench_frames
        sole_frames = self._sole_frames
        for k, present in enumerate(has_wrench):
            if present:
                placements[0, k] = pin.updateFramePlacement(model, data,
                                                            wrench_frames[k]).homogeneous
            if present or (soles is not None and soles[k]):
                placements[1, k] = pin.updateFramePlacement(model, data,
                                                            sole_frames[k]).homogeneous

    def fill_row(self, batch: MeasuredBatch, stamp: int, q: np.ndarray, v: np.ndarray,
                 a: np.ndarray | None, wrenches: list[WrenchSample | None],
                 active: np.ndarray | list[bool], flags: int,
                 wrench_state: np.ndarray | list[int], *, velocity_known: bool = True) -> None:
        """The measurement of a known state into a batch row, without the estimation.

        ``q``, ``v``, ``a`` (None: unknown) as Pinocchio's; ``wrenches`` per contact (wrench
        frames checked by :meth:`check_wrench`), ``active`` the contacts' states. What
        :meth:`measure` does after it estimated them.

        ``velocity_known`` false: ``v`` is a placeholder, so ``H_G``, the CoM velocity and
        the capture point are undefined.
        """
        self._load_wrenches(wrenches, self._wrench_values, self._has_wrench,
                            self._wrench_frames)
        self._centroidal(q, v, a)
        reported = np.asarray(active, dtype=bool)
        self._place_contacts(soles=reported)  # every active sole: those in the polygon among them
        self._row(batch, stamp, q, v, a, reported, flags,
                  np.asarray(wrench_state, dtype=np.int8), velocity_known=velocity_known)

    def _row(self, batch: MeasuredBatch, stamp: int, q: np.ndarray, v: np.ndarray,
             a: np.ndarray | None, reported: np.ndarray, flags: int,
             wrench_state: np.ndarray, *, stance_fixed: bool = False,
             velocity_known: bool = True) -> bool:
        """Pinocchio's centroidal quantities, world wrenches and soles into a batch row.

        From ``self.data`` after :meth:`_centroidal` and the placements of
        :meth:`_place_contacts` (the wrench frames of the contacts with a wrench, the soles
        of those in the polygon); ``reported``: the contacts active.

        ``stance_fixed``: ``v`` and ``a`` already hold the active support sole at rest
        (``base.source: stance_foot``), so in single support they are the FRI's
        reconstruction and it is not computed a second time.

        Returns:
            Whether the contacts' summed wrench (``contact_total``) is finite.
        """
        data = self.data
        i = batch.size
        if a is None:
            flags |= ACCELERATION_UNKNOWN
        supporting, finite = kernels.measured_row(  # without accelerations data.dhg is stale
            i, stamp, flags, q, reported, wrench_state, data.com[0], data.hg.vector,
            data.dhg.vector, self.mass, velocity_known, a is not None, self._placements,
            self._wrench_values, self._has_wrench, self.support, self._soles,
            self._sole_sizes, self._in_polygon, batch.stamp_ns, batch.q, batch.flags,
            batch.active, batch.wrench_state, batch.com, batch.com_velocity, batch.hg,
            batch.dhg, batch.fri_wrench, batch.force, batch.torque, batch.origin,
            batch.contact_total, batch.plane_point, batch.plane_normal, batch.sole_xy,
            batch.sole_count, batch.single_sole)
        if supporting == 1 and a is not None:
            stance = int(self._in_polygon.argmax())  # the one sole in the polygon
            anchor = self._stance_base.anchor
            if stance_fixed and anchor is not None and anchor[0] == stance:
                self._fri_row(data, batch.fri_wrench[i])
            else:
                batch.fri_wrench[i] = self._fri_wrench(q, v[6:], a[6:],
                                                       self.contacts[stance].frame_id)
        batch.size = i + 1
        return bool(finite)

    def _fri_wrench(self, q: np.ndarray, joint_velocity: np.ndarray,
                    joint_acceleration: np.ndarray, stance_frame_id: int) -> np.ndarray:
        """Ground reaction, ``Hdot_G`` and CoM of the stance-foot-fixed motion, (9,).

        The FRI point is where the ground reaction would have to act for the stance foot
        to stay at rest (FRI paper Eq. 6-8: the tangential moment, about F, of gravity and
        inertia of every segment but the foot, plus the foot's weight, vanishes), taken, as
        PHYSICS.md defines it, for the motion the measured *joint* motion would give with
        the foot held fixed (:func:`.fixed_frame_motion`), not for the measured body
        motion (with which it would differ from the CoP by the foot's own inertia only).
        In that motion the foot has no acceleration and no Hdot, so the sum over the
        segments but the foot *is* the total one, and F is the ZMP of the reconstructed
        motion: the ground point of the wrench ``(m (a'_G - g_vec), Hdot'_G)`` about the
        CoM. (An outside check: while the foot really rotates, this differs from Eq. 8-10
        with the measured segment accelerations by centimetres to decimetres; at rest or
        sliding without rotating, by round-off.)
        """
        data = self.fixed_data
        v, a = fixed_frame_motion(self.model, data, q, joint_velocity, joint_acceleration,
                                  stance_frame_id)
        pin.computeCentroidalMomentumTimeVariation(self.model, data, q, v, a)
        return self._fri_row(data, np.empty(9))

    def _fri_row(self, data: pin.Data, out: np.ndarray) -> np.ndarray:
        """The ground reaction, ``Hdot_G`` and CoM of ``data``'s motion into ``out`` (9,).

        The reaction is ``m a_G + m g`` [N] (``data.dhg`` holds ``m a_G``), ``Hdot_G`` [N m]
        about the CoM [m].
        """
        out[:6] = data.dhg.vector
        out[:3] += self._weight
        out[6:] = data.com[0]
        return out
