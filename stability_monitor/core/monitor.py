"""The one computation path: an aligned :class:`Sample` in, a :class:`StabilityResult` out.

:class:`StabilityMonitor.update` is called by the live node for every joint-state message
and by ``analyze`` for every joint-state sample of a bag. It never reads a clock: time is
the sample's header stamp.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from . import physics
from .errors import ConfigError, InputError, InputMismatchError, ModelError
from .filters import ContactDetector, Differentiator
from .geometry import convex_hull, signed_margins
from .model import RobotModel, check_finite
from .params import ContactParams, Params
from .samples import OdometrySample, Sample, WrenchSample

#: Points whose margin is computed, in output order (CSV ``<name>_margin``).
MARGIN_POINTS = ('cop', 'zmp', 'fri', 'zram', 'gcom', 'cp')

_NAN2 = np.full(2, np.nan)
_NAN3 = np.full(3, np.nan)
_LOCAL = pin.ReferenceFrame.LOCAL

#: Diagnostic levels, as in diagnostic_msgs/DiagnosticStatus.
OK, WARN, ERROR = 0, 1, 2


@dataclass
class StabilityResult:
    """Everything the monitor computes at one instant (NaN where undefined).

    Points are on the ground plane, in world axes [m]; vectors in world axes.

    Attributes:
        stamp_ns: The joint-state header stamp [ns].
        contacts: Names of the active contacts, in parameter order.
        com: CoM [m], (3,).
        com_velocity: CoM velocity [m/s], (3,).
        gcom: Ground projection of the CoM, (2,).
        cop: Net CoP of the active support contacts from the measured wrenches, (2,).
        cop_per_contact: CoP of each contact from its own wrench (NaN off contact).
        zmp: Model-based ZMP from the joint and base motion, (2,).
        fri: FRI point of the stance foot (single support only), (2,).
        zram: ZRAM point (= CMP) from the measured ground reaction, (2,).
        zram_model: ZRAM point from the model ground reaction ``m (a - g)``, (2,).
        capture_point: Instantaneous capture point, (2,).
        hg: Centroidal angular momentum ``H_G`` [kg m^2/s], (3,).
        hgdot: ``Hdot_G`` from the model [N m], (3,).
        hgdot_measured: ``Hdot_G`` from every measured wrench (ZRAM paper Eq. 5), (3,).
        ground_reaction_measured: Sum of the support contacts' forces ``R`` [N], (3,).
        support_polygon: Convex hull of the active support soles, (H, 2), CCW.
        margins: Per point of :data:`MARGIN_POINTS`, signed distance to the polygon
            boundary [m] (positive inside).
        margin_vectors: Per point, vector from the point to its nearest boundary point, (2,).
        step: Strategy 1 edge shift ``d (k × e)`` [m], (3,); zero when the ZRAM is inside.
        com_shift: Strategy 2 ``GG'`` [m], (3,); ``com_shift_residual`` [N m].
        com_acceleration_change: Strategy 3 ``a' - a`` [m/s^2], (3,);
            ``com_acceleration_residual`` [N m].
        diagnostics: ``(level, message)`` pairs, level in OK / WARN / ERROR.
    """

    stamp_ns: int
    contacts: tuple[str, ...]
    com: np.ndarray
    com_velocity: np.ndarray
    gcom: np.ndarray
    cop: np.ndarray
    cop_per_contact: dict[str, np.ndarray]
    zmp: np.ndarray
    fri: np.ndarray
    zram: np.ndarray
    zram_model: np.ndarray
    capture_point: np.ndarray
    hg: np.ndarray
    hgdot: np.ndarray
    hgdot_measured: np.ndarray
    ground_reaction_measured: np.ndarray
    support_polygon: np.ndarray
    margins: dict[str, float]
    margin_vectors: dict[str, np.ndarray]
    step: np.ndarray
    com_shift: np.ndarray
    com_shift_residual: float
    com_acceleration_change: np.ndarray
    com_acceleration_residual: float
    diagnostics: list[tuple[int, str]] = field(default_factory=list)

    @property
    def level(self) -> int:
        """Worst diagnostic level."""
        return max((level for level, _ in self.diagnostics), default=OK)


@dataclass
class _Contact:
    params: ContactParams
    frame_id: int
    sole_in_frame: np.ndarray  # (N, 3) homogeneous-free points of the sole, z = 0
    detector: ContactDetector
    wrench_frames: dict[str, int] = field(default_factory=dict)


def odometry_to_base(odometry: OdometrySample, frame_in_root: pin.SE3
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Free-flyer ``q[0:7]`` and ``v[0:6]`` of the root from odometry of a rigid base frame.

    The odometry gives the pose of frame ``B`` (rigid on the root ``r``) in the world and
    its twist in ``B`` axes (ROS convention: twist in ``child_frame_id``). Pinocchio's
    free-flyer stores ``oMr`` and the root twist in root axes, so
    ``oMr = oMB · (rMB)^-1`` and ``v_r = rMB · v_B`` (adjoint action of the constant
    placement ``rMB``).

    Raises:
        InputError: NaN or a quaternion far from unit norm.
    """
    quat = odometry.orientation_in_world
    check_finite('odometry', np.concatenate([odometry.position_in_world, quat,
                                             odometry.linear_velocity_in_base,
                                             odometry.angular_velocity_in_base]))
    norm = float(np.linalg.norm(quat))
    if abs(norm - 1.0) > 1e-3:
        raise InputError(f'odometry orientation is not a unit quaternion (norm {norm:.6g})')
    rotation = pin.Quaternion(quat[3], quat[0], quat[1], quat[2]).normalized().matrix()
    world_to_frame = pin.SE3(rotation, odometry.position_in_world)
    world_to_root = world_to_frame * frame_in_root.inverse()
    twist = frame_in_root.act(pin.Motion(odometry.linear_velocity_in_base,
                                         odometry.angular_velocity_in_base))
    return pin.SE3ToXYZQUAT(world_to_root), twist.vector


class StabilityMonitor:
    """Compute every stability criterion of SPEC.md for a stream of aligned samples.

    Args:
        model: The robot model.
        params: Validated parameters; every frame they name is checked against the URDF.

    Raises:
        ConfigError: a frame named in the parameters is not in the URDF, or the base frame
            is not rigidly attached to the root link.
    """

    def __init__(self, model: RobotModel, params: Params) -> None:
        self.robot = model
        self.params = params
        self.model = model.model
        self.data = model.data
        self.fixed_data = self.model.createData()  # for the stance-foot reconstruction
        self.mass = model.mass
        self.gravity = params.gravity
        self.ground_height = params.ground_height
        self.model.gravity.linear = np.array([0.0, 0.0, -params.gravity])
        try:
            self.base_in_root = model.check_rigid_on_root(params.base.frame,
                                                          what="parameter 'base.frame'")
            self.contacts = []
            for contact in params.contacts:
                fid = model.frame_id(contact.frame, what=f"parameter '{contact.name}.frame'")
                sole = np.zeros((len(contact.sole_vertices), 3))
                sole[:, :2] = contact.sole_vertices_in_frame
                self.contacts.append(_Contact(
                    params=contact, frame_id=fid, sole_in_frame=sole,
                    detector=ContactDetector(contact.contact_force_threshold,
                                             params.contact_release_ratio)))
        except ModelError as err:
            raise ConfigError(str(err)) from err
        self._velocity_filter = Differentiator(params.acceleration_cutoff)
        self._acceleration_filter = Differentiator(params.acceleration_cutoff)
        self._last_stamp: int | None = None
        self._stance_anchor: tuple[int, pin.SE3] | None = None  # (contact index, oMsole)
        self.time_jumps = 0

    # ----------------------------------------------------------------- state handling
    def reset(self) -> None:
        """Forget filter and contact history (after a jump back in time)."""
        self._velocity_filter.reset()
        self._acceleration_filter.reset()
        for contact in self.contacts:
            contact.detector.active = False
        self._last_stamp = None
        self._stance_anchor = None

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

    # ----------------------------------------------------------------- the entry point
    def update(self, sample: Sample) -> StabilityResult:
        """Process one aligned sample.

        Raises:
            InputError: the joint-state sample cannot be used (missing joints, NaN, a wrench
                in an unknown frame). The monitor's state is left as before the call.
        """
        diagnostics: list[tuple[int, str]] = []
        joints = sample.joints
        stamp = joints.stamp_ns
        model, data = self.model, self.data

        # Time: duplicates keep the filters, a jump backwards resets them.
        dt = 0.0
        if self._last_stamp is not None:
            dt = (stamp - self._last_stamp) * 1e-9
            if dt < 0.0:
                self.reset()
                self.time_jumps += 1
                diagnostics.append((WARN, 'time jumped backwards: filters reset'))
                dt = 0.0

        # Joints.
        position = np.asarray(joints.position, dtype=float)
        if len(position) != len(joints.names):
            raise InputError(f'joint_states has {len(joints.names)} names but '
                             f'{len(position)} positions')
        mapping = self.robot.joint_map(joints.names)
        q = self.robot.neutral()
        self.robot.joint_configuration(mapping, position, q)
        check_finite('joint_states positions', q)
        v = np.zeros(model.nv)
        use_message = (self.params.velocity_source != 'differentiate'
                       and joints.velocity is not None and len(joints.velocity) > 0)
        if use_message:
            assert joints.velocity is not None
            if len(joints.velocity) != len(joints.names):
                raise InputError(f'joint_states has {len(joints.names)} names but '
                                 f'{len(joints.velocity)} velocities')
            v[mapping.idx_v] = np.asarray(joints.velocity, dtype=float)[mapping.message_index]
            check_finite('joint_states velocities', v)
        elif self.params.velocity_source == 'message':
            raise InputError('joint_states has no velocities (velocity_source: message)')

        # Wrenches are checked before any state changes.
        wrench_of: list[WrenchSample | None] = []
        for contact in self.contacts:
            wrench = sample.wrenches.get(contact.params.name)
            if wrench is not None:
                self._wrench_frame_id(contact, wrench.frame)
                if not (np.isfinite(wrench.force_in_frame).all()
                        and np.isfinite(wrench.torque_in_frame).all()):
                    diagnostics.append((WARN, f'{contact.params.name}: wrench holds NaN/Inf'))
                    wrench = None
            wrench_of.append(wrench)

        # Base pose and twist.
        stance_mode = self.params.base.source == 'stance_foot'
        if not stance_mode:
            if sample.odometry is None:
                raise InputError('no odometry within odometry_timeout (base.source: odometry)')
            q[:7], v[:6] = odometry_to_base(sample.odometry, self.base_in_root)
        if not use_message:
            rates = self._velocity_filter.update(self.robot.joint_positions_of(q), dt)
            v[mapping.idx_v] = 0.0 if rates is None else rates

        # Contact states from the normal force along each contact frame's z axis. The
        # relative rotation of wrench frame and contact frame does not depend on the base.
        pin.framesForwardKinematics(model, data, q)
        active: list[bool] = []
        normal_force: list[float] = []
        for contact, wrench in zip(self.contacts, wrench_of, strict=True):
            if wrench is None:
                active.append(contact.detector.active)
                normal_force.append(float('nan'))
                diagnostics.append((WARN, f'{contact.params.name}: wrench missing or stale'))
                continue
            relative = (data.oMf[contact.frame_id].rotation.T
                        @ data.oMf[contact.wrench_frames[wrench.frame]].rotation)
            fn = float(relative[2] @ wrench.force_in_frame)
            normal_force.append(fn)
            active.append(contact.detector.update(fn))

        if stance_mode:
            v = self._stance_base(q, v, active, normal_force)

        # Accelerations: differentiate v (for the free-flyer, a = d/dt of the body twist).
        acceleration = self._acceleration_filter.update(v, dt)
        accelerations_known = acceleration is not None
        a = np.zeros(model.nv) if acceleration is None else acceleration.copy()
        if not accelerations_known:
            diagnostics.append((WARN, 'accelerations unknown on the first sample'))
        if stance_mode and accelerations_known:
            stance = self._stance_index(active, normal_force)
            if stance is not None:
                _, a = self._fixed_frame_motion(self.fixed_data, q, v[6:], a[6:],
                                                self.contacts[stance].frame_id)

        self._last_stamp = stamp
        return self.evaluate(stamp, q, v, a if accelerations_known else None, wrench_of,
                             active, diagnostics)

    def evaluate(self, stamp_ns: int, q: np.ndarray, v: np.ndarray, a: np.ndarray | None,
                 wrenches: list[WrenchSample | None], active: list[bool],
                 diagnostics: list[tuple[int, str]] | None = None) -> StabilityResult:
        """Every criterion for a known state (no estimation, no filter state touched).

        Args:
            stamp_ns: Stamp of the instant [ns].
            q: Pinocchio configuration (free-flyer base in the world).
            v: Pinocchio velocity (base twist in base axes, then joint rates).
            a: Pinocchio acceleration, or None when unknown (model ZMP, FRI and model
                ``Hdot_G`` are then undefined).
            wrenches: Per contact (parameter order), its wrench or None; frames must have
                been checked by :meth:`update` or be URDF frames.
            active: Per contact, whether it is in contact.
            diagnostics: Diagnostics gathered so far; extended in place.
        """
        diagnostics = [] if diagnostics is None else diagnostics
        model, data = self.model, self.data
        wrench_of = wrenches
        accelerations_known = a is not None
        if a is None:
            a = np.zeros(model.nv)
        for contact, wrench in zip(self.contacts, wrench_of, strict=True):
            if wrench is not None:
                self._wrench_frame_id(contact, wrench.frame)

        # Centroidal dynamics of the measured motion.
        pin.computeCentroidalMomentumTimeVariation(model, data, q, v, a)
        pin.updateFramePlacements(model, data)
        com = data.com[0].copy()
        hg = data.hg.angular.copy()
        com_velocity = data.hg.linear / self.mass
        gravity_vec = np.array([0.0, 0.0, -self.gravity])
        model_reaction = data.dhg.linear - self.mass * gravity_vec
        if accelerations_known:
            hgdot = data.dhg.angular.copy()
            zmp = physics.ground_point_of_wrench(model_reaction, hgdot, com, self.ground_height)
            zram_model = physics.zram_point(com, model_reaction, self.ground_height)
        else:
            hgdot, zmp, zram_model = _NAN3, _NAN2, _NAN2
        gcom = com[:2].copy()
        cp = physics.capture_point(com, com_velocity, self.gravity, self.ground_height)

        force_world: list[np.ndarray | None] = []
        torque_world_at_origin: list[np.ndarray | None] = []
        origin_world: list[np.ndarray | None] = []
        for contact, wrench in zip(self.contacts, wrench_of, strict=True):
            if wrench is None:
                force_world.append(None)
                torque_world_at_origin.append(None)
                origin_world.append(None)
                continue
            placement = data.oMf[contact.wrench_frames[wrench.frame]]
            force_world.append(placement.rotation @ wrench.force_in_frame)
            torque_world_at_origin.append(placement.rotation @ wrench.torque_in_frame)
            origin_world.append(placement.translation.copy())

        # Measured wrenches: per-contact CoP, support reaction, Hdot_G by Eq. 5.
        cop_per_contact: dict[str, np.ndarray] = {}
        support_force = np.zeros(3)
        support_moment_at_com = np.zeros(3)
        total_force = np.zeros(3)
        total_moment_at_com = np.zeros(3)
        measured_ok = True
        for contact, f, tau, origin, is_active in zip(
                self.contacts, force_world, torque_world_at_origin, origin_world, active,
                strict=True):
            name = contact.params.name
            if f is None or tau is None or origin is None:
                cop_per_contact[name] = _NAN2
                measured_ok = False
                continue
            moment_at_com = tau + np.cross(origin - com, f)
            total_force += f
            total_moment_at_com += moment_at_com
            if contact.params.support:
                cop_per_contact[name] = (
                    physics.ground_point_of_wrench(f, tau, origin, self.ground_height)
                    if is_active else _NAN2)
                support_force += f
                support_moment_at_com += moment_at_com
        any_support = any(a_ and c.params.support for a_, c in zip(active, self.contacts,
                                                                  strict=True))
        if measured_ok and any_support:
            cop = physics.ground_point_of_wrench(support_force, support_moment_at_com, com,
                                                 self.ground_height)
            zram = physics.zram_point(com, support_force, self.ground_height)
            hgdot_measured = total_moment_at_com
        else:
            cop, zram = _NAN2, _NAN2
            hgdot_measured = total_moment_at_com if measured_ok else _NAN3
            if not any_support:
                diagnostics.append((WARN, 'no support contact active'))

        # FRI point: single support only, from the stance-foot-fixed reconstruction.
        support_active = [i for i, c in enumerate(self.contacts)
                          if active[i] and c.params.support]
        fri = _NAN2
        if len(support_active) == 1 and accelerations_known:
            fri = self.fri_point(q, v[6:], a[6:], self.contacts[support_active[0]].frame_id)

        # Support polygon and margins.
        if support_active:
            soles = [(data.oMf[self.contacts[i].frame_id].rotation
                      @ self.contacts[i].sole_in_frame.T).T
                     + data.oMf[self.contacts[i].frame_id].translation
                     for i in support_active]
            polygon = convex_hull(np.vstack(soles)[:, :2])
        else:
            polygon = np.zeros((0, 2))
        points = np.vstack([cop, zmp, fri, zram, gcom, cp])
        margin, to_boundary = signed_margins(points, polygon)
        margins = {name: float(margin[i]) for i, name in enumerate(MARGIN_POINTS)}
        vectors = {name: to_boundary[i] for i, name in enumerate(MARGIN_POINTS)}
        for name in ('zram', 'fri', 'zmp', 'cp'):
            if margins[name] < 0.0:
                diagnostics.append((WARN, f'{name} outside the support polygon '
                                          f'by {-margins[name] * 1000:.0f} mm'))

        # Recovery strategies, from the measured wrenches.
        if np.isfinite(cop).all():
            cop3 = np.array([cop[0], cop[1], self.ground_height])
            sigma = hgdot_measured - np.cross(cop3 - com, support_force)
            step = physics.step_to_capture(zram, polygon, com, support_force, sigma,
                                           self.ground_height)
            shift, shift_residual = physics.com_shift(total_force, hgdot_measured)
            accel_change, accel_residual = physics.com_acceleration_change(
                cop3 - com, hgdot_measured, self.mass)
        else:
            step = shift = accel_change = _NAN3
            shift_residual = accel_residual = float('nan')

        return StabilityResult(
            stamp_ns=stamp_ns,
            contacts=tuple(c.params.name for c, a_ in zip(self.contacts, active, strict=True)
                           if a_),
            com=com, com_velocity=com_velocity, gcom=gcom, cop=cop,
            cop_per_contact=cop_per_contact, zmp=zmp, fri=fri, zram=zram,
            zram_model=zram_model, capture_point=cp, hg=hg, hgdot=hgdot,
            hgdot_measured=hgdot_measured, ground_reaction_measured=support_force,
            support_polygon=polygon, margins=margins, margin_vectors=vectors, step=step,
            com_shift=shift, com_shift_residual=shift_residual,
            com_acceleration_change=accel_change, com_acceleration_residual=accel_residual,
            diagnostics=diagnostics)

    # ----------------------------------------------------------------- stance foot
    def _fixed_frame_motion(self, data: pin.Data, q: np.ndarray, joint_velocity: np.ndarray,
                            joint_acceleration: np.ndarray, frame_id: int
                            ) -> tuple[np.ndarray, np.ndarray]:
        """Base twist and acceleration that keep ``frame_id`` at rest, given the joint motion.

        With the frame's twist ``nu_f = Ad(fMb) v_b + nu_j`` (``nu_j``: its twist from the
        joint rates alone, base at rest) and spatial acceleration
        ``alpha_f = Ad(fMb) a_b + alpha_0`` (``alpha_0``: with ``a_b = 0``), setting both to
        zero gives ``v_b = -bMf · nu_j`` and ``a_b = -bMf · alpha_0`` (Pinocchio's base
        ``v``, ``a`` are the body twist and its derivative in the base frame).

        Returns:
            ``(v, a)``, full Pinocchio velocity and acceleration vectors.
        """
        model = self.model
        v = np.zeros(model.nv)
        v[6:] = joint_velocity
        a = np.zeros(model.nv)
        a[6:] = joint_acceleration
        pin.forwardKinematics(model, data, q, v)
        frame_in_base = data.oMi[1].actInv(pin.updateFramePlacement(model, data, frame_id))
        nu_j = pin.getFrameVelocity(model, data, frame_id, _LOCAL)
        v[:6] = -frame_in_base.act(nu_j).vector
        pin.forwardKinematics(model, data, q, v, a)
        alpha_0 = pin.getFrameAcceleration(model, data, frame_id, _LOCAL)
        a[:6] = -frame_in_base.act(alpha_0).vector
        return v, a

    def fri_point(self, q: np.ndarray, joint_velocity: np.ndarray,
                  joint_acceleration: np.ndarray, stance_frame_id: int) -> np.ndarray:
        """FRI point [m] of the stance foot whose sole frame is ``stance_frame_id``.

        The FRI point is where the ground reaction would have to act for the stance foot
        to stay at rest (FRI paper Eq. 6-8: the tangential moment, about F, of gravity and
        inertia of every segment but the foot, plus the foot's weight, vanishes). For the
        motion reconstructed with the foot at rest (:meth:`_fixed_frame_motion`) the foot
        has no acceleration and no Hdot, so that sum over all segments *is* the total one,
        and F is the ZMP of the reconstructed motion: the ground point of
        ``(m (a'_G - g), Hdot'_G)`` about the reconstructed CoM acceleration ``a'_G``.
        """
        data = self.fixed_data
        v, a = self._fixed_frame_motion(data, q, joint_velocity, joint_acceleration,
                                        stance_frame_id)
        pin.computeCentroidalMomentumTimeVariation(self.model, data, q, v, a)
        reaction = data.dhg.linear + np.array([0.0, 0.0, self.mass * self.gravity])
        return physics.ground_point_of_wrench(reaction, data.dhg.angular, data.com[0],
                                              self.ground_height)

    def _stance_index(self, active: list[bool], normal_force: list[float]) -> int | None:
        """The stance contact: the active support contact with the largest normal force."""
        best, best_force = None, -np.inf
        for i, contact in enumerate(self.contacts):
            if active[i] and contact.params.support and normal_force[i] > best_force:
                best, best_force = i, normal_force[i]
        return best

    def _stance_base(self, q: np.ndarray, v: np.ndarray, active: list[bool],
                     normal_force: list[float]) -> np.ndarray:
        """Set the base pose in ``q`` and return ``v`` with the stance sole flat and fixed.

        The first stance sole is placed at the world origin, yaw zero. When the stance
        contact changes, the new stance sole is anchored where the kinematics put it,
        levelled onto the ground plane (roll, pitch zeroed; yaw kept).
        """
        stance = self._stance_index(active, normal_force)
        if stance is None:
            stance = 0 if self._stance_anchor is None else self._stance_anchor[0]
        fid = self.contacts[stance].frame_id
        if self._stance_anchor is None or self._stance_anchor[0] != stance:
            if self._stance_anchor is None:
                placement = pin.SE3(np.eye(3), np.array([0.0, 0.0, self.ground_height]))
            else:
                # Where the previous anchor puts the new stance sole now.
                self._place_base(q, *self._stance_anchor)
                pin.framesForwardKinematics(self.model, self.data, q)
                current = self.data.oMf[fid]
                yaw = float(np.arctan2(current.rotation[1, 0], current.rotation[0, 0]))
                placement = pin.SE3(pin.utils.rpyToMatrix(0.0, 0.0, yaw),
                                    np.array([current.translation[0], current.translation[1],
                                              self.ground_height]))
            self._stance_anchor = (stance, placement)
        self._place_base(q, *self._stance_anchor)
        v_fixed, _ = self._fixed_frame_motion(self.fixed_data, q, v[6:], np.zeros(len(v) - 6),
                                              fid)
        return v_fixed

    def _place_base(self, q: np.ndarray, stance: int, world_to_sole: pin.SE3) -> None:
        """Set ``q[0:7]`` so that the sole of ``stance`` sits at ``world_to_sole``."""
        fid = self.contacts[stance].frame_id
        q[:7] = pin.SE3ToXYZQUAT(pin.SE3.Identity())
        pin.framesForwardKinematics(self.model, self.fixed_data, q)
        sole_in_root = self.fixed_data.oMf[fid]
        q[:7] = pin.SE3ToXYZQUAT(world_to_sole * sole_in_root.inverse())
