"""The floating base, from odometry (:class:`OdometryBase`) or the stance foot.

State estimators publish odometry at their own rate (100-500 Hz is common) and stamps,
not the joint encoders'. Differentiating a held twist at the joint rate puts a ripple at
the odometry rate on every acceleration (a 0.2 m ripple on the model ZMP for 100 Hz
odometry under 1 m/s^2). So the base acceleration ``a`` is differentiated on the
odometry's own stamps (the joints' filter), its change between the last two messages
gives a jerk ``j``, and the base is advanced from the odometry stamp ``s`` to the joint
stamp ``t`` (``dt = t - s``, either sign):

* acceleration: ``a(t) = a + j dt`` (the estimate's staircase would step at the odometry
  rate; this also takes back most of its lag);
* twist: ``v(t) = v(s) + a dt + j dt^2 / 2`` (Pinocchio's free-flyer acceleration is the
  derivative of the body twist in body axes, so this is its Taylor expansion);
* pose: ``oMr(t) = oMr(s) · exp6(v_mean dt)`` with the mean twist of the interval
  ``v_mean = v(s) + a dt / 2 + j dt^2 / 6``.

Until the acceleration is known (first odometry message, after a gap longer than
``odometry_timeout``, after a time jump) the twist is held and the acceleration is
unknown, so nothing that needs it is published.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from . import kernels
from .errors import InputError
from .filters import Differentiator
from .samples import OdometrySample

#: Odometry beyond this is rejected as implausible [m] and [m/s, rad/s].
MAX_BASE_SPEED = 1e3

_LOCAL = pin.ReferenceFrame.LOCAL


def odometry_to_base(odometry: OdometrySample, frame_in_root: pin.SE3, out: np.ndarray, *,
                     of_root: bool, twist_in_world: bool = False) -> None:
    """Free-flyer ``q[0:7]`` and ``v[0:6]`` of the root from odometry of a rigid base frame.

    The odometry gives the pose of frame ``B`` (rigid on the root ``r``) in the world and
    its twist in ``B`` axes (ROS convention: twist in ``child_frame_id``), or in world axes
    with ``twist_in_world`` (then ``v_B = R^T v_w``, ``omega_B = R^T omega_w``, ``R`` the
    orientation of ``B``). Pinocchio's free-flyer stores ``oMr`` and the root twist in root
    axes, so ``oMr = oMB · (rMB)^-1`` and ``v_r = rMB · v_B`` (adjoint action of the
    constant placement ``rMB``). ``of_root``: whether ``frame_in_root`` is the identity
    (the odometry is of the root itself, as usual). ``out`` (13,) receives ``q[0:7]``
    then ``v[0:6]``.

    Raises:
        InputError: NaN, implausible values, or a quaternion far from unit norm.
    """
    status, norm = kernels.odometry_values(
        odometry.position_in_world, odometry.orientation_in_world,
        odometry.linear_velocity_in_base, odometry.angular_velocity_in_base,
        MAX_BASE_SPEED, out)
    if status == 1:
        raise InputError('odometry holds NaN or Inf')
    if status == 2:
        raise InputError('odometry beyond 1000 m or 1000 m/s: implausible')
    if status == 3:
        raise InputError(f'odometry orientation is not a unit quaternion (norm {norm:.6g})')
    if of_root and not twist_in_world:
        return
    pose, twist = out[:7], out[7:]
    x, y, z, w = pose[3:].tolist()
    rotation = pin.Quaternion(w, x, y, z).matrix()
    if twist_in_world:
        twist[:] = np.concatenate([rotation.T @ twist[:3], rotation.T @ twist[3:]])
    if of_root:
        return
    world_to_frame = pin.SE3(rotation, odometry.position_in_world)
    world_to_root = world_to_frame * frame_in_root.inverse()
    root_twist = frame_in_root.act(pin.Motion(twist[:3], twist[3:]))
    pose[:] = pin.SE3ToXYZQUAT(world_to_root)
    twist[:] = root_twist.vector


class OdometryBase:
    """Root pose, twist and acceleration at joint-state stamps from odometry messages.

    This holds the messages' conversion (:meth:`convert`) and the state of
    :func:`.kernels.odometry_at`, which brings the root to each joint stamp (the
    monitor calls it in its compiled scan of the staged rows).

    Args:
        frame_in_root: Placement of the odometry's frame in the root link.
        cutoff: Low-pass cut-off of the differentiated twist [Hz].
        timeout_ns: Odometry messages further apart restart the differentiation [ns].
        twist_in_world: The twist is in world axes (``base.twist_frame: world``).
    """

    def __init__(self, frame_in_root: pin.SE3, cutoff: float, timeout_ns: int, *,
                 twist_in_world: bool = False) -> None:
        self.frame_in_root = frame_in_root
        self._of_root = bool(frame_in_root.isIdentity())
        self.timeout_ns = timeout_ns
        self.twist_in_world = twist_in_world
        self.filter = Differentiator(cutoff, 6)
        #: The last message used: its stamp, whether there is one, whether the jerk is known.
        self.status = np.zeros(3, dtype=np.int64)
        self.jerk = np.zeros(6)
        self._converted: tuple[OdometrySample, np.ndarray] | None = None

    def reset(self) -> None:
        """Forget the differentiation history (time jump)."""
        self.filter.reset()
        self.status[:] = 0

    def convert(self, odometry: OdometrySample, out: np.ndarray) -> None:
        """``q[0:7]`` then ``v[0:6]`` of the root at the odometry's stamp into ``out`` (13,).

        No state changes but the last message's conversion, kept: with odometry slower
        than the joint states (100-500 Hz against 1 kHz) several samples use one message.

        Raises:
            InputError: unusable odometry (see :func:`odometry_to_base`).
        """
        last = self._converted
        if last is not None and last[0] is odometry:
            out[:] = last[1]
            return
        odometry_to_base(odometry, self.frame_in_root, out, twist_in_world=self.twist_in_world,
                         of_root=self._of_root)
        self._converted = (odometry, out.copy())


def fixed_frame_motion(model: pin.Model, data: pin.Data, q: np.ndarray,
                       joint_velocity: np.ndarray, joint_acceleration: np.ndarray,
                       frame_id: int) -> tuple[np.ndarray, np.ndarray]:
    """Base twist and acceleration that keep ``frame_id`` at rest, given the joint motion.

    Spatial vectors in the frame ``f`` (Pinocchio's LOCAL), ``b`` the base (root joint)
    frame, ``X = Ad(fMb)``. The frame's twist is ``nu_f = X v_b + nu_r``, with ``nu_r``
    its twist from the joint rates alone (base at rest). Differentiating, with
    ``d/dt X = -nu_r x X`` (the base as seen from the frame turns with ``-nu_r``), its
    spatial acceleration is ``alpha_f = X a_b + (X v_b) x nu_r + c_r``, where ``c_r`` is
    its acceleration from the joint motion alone (base at rest, ``v_b = a_b = 0``). At rest:
    ``nu_f = 0`` gives ``X v_b = -nu_r``, so ``(X v_b) x nu_r = -nu_r x nu_r = 0``, and
    ``alpha_f = 0`` gives ``X a_b = -c_r``. So one kinematics pass with the base at rest
    gives both: ``v_b = -bMf · nu_r``, ``a_b = -bMf · c_r`` (Pinocchio's base ``v``, ``a``
    are the body twist and its derivative in the base frame). Tested: the frame's twist
    and acceleration in the returned motion vanish, for random configurations and
    motions of the project humanoid and Talos.

    Returns:
        ``(v, a)``, full Pinocchio velocity and acceleration vectors.
    """
    v = np.zeros(model.nv)
    v[6:] = joint_velocity
    a = np.zeros(model.nv)
    a[6:] = joint_acceleration
    pin.forwardKinematics(model, data, q, v, a)
    frame_in_base = data.oMi[1].actInv(pin.updateFramePlacement(model, data, frame_id))
    nu_r = pin.getFrameVelocity(model, data, frame_id, _LOCAL)
    c_r = pin.getFrameAcceleration(model, data, frame_id, _LOCAL)
    v[:6] = -frame_in_base.act(nu_r).vector
    a[:6] = -frame_in_base.act(c_r).vector
    return v, a


class StanceFootBase:
    """The base from the stance foot, assumed flat and fixed on the ground (no odometry).

    The first stance sole is placed at the world origin, yaw zero. When the stance
    contact changes, the new stance sole is anchored where the kinematics put it,
    levelled onto the ground plane (roll, pitch zeroed; yaw kept).

    Args:
        model: The Pinocchio model.
        data: Scratch data for the kinematics (overwritten).
        sole_frames: Per contact, its sole frame id.
        support: Per contact, whether it can be a stance foot.
        ground_height: Height of the ground plane [m].
    """

    def __init__(self, model: pin.Model, data: pin.Data, sole_frames: list[int],
                 support: list[bool], ground_height: float) -> None:
        self.model = model
        self.data = data
        self.sole_frames = sole_frames
        self.support = support
        self.ground_height = ground_height
        #: ``(contact index, oMsole)`` of the current anchor, or None.
        self.anchor: tuple[int, pin.SE3] | None = None

    def reset(self) -> None:
        """Forget the anchor (time jump)."""
        self.anchor = None

    def stance_index(self, active: list[bool], normal_force: list[float]) -> int | None:
        """The stance contact: the active support contact with the largest normal force."""
        best, best_force = None, -np.inf
        for i, supports in enumerate(self.support):
            if active[i] and supports and normal_force[i] > best_force:
                best, best_force = i, normal_force[i]
        return best

    def place(self, q: np.ndarray, v: np.ndarray, active: list[bool],
              normal_force: list[float]) -> np.ndarray:
        """Set the base pose in ``q`` and return ``v`` with the stance sole at rest."""
        stance = self.stance_index(active, normal_force)
        if stance is None:
            stance = 0 if self.anchor is None else self.anchor[0]
        fid = self.sole_frames[stance]
        if self.anchor is None or self.anchor[0] != stance:
            if self.anchor is None:
                placement = pin.SE3(np.eye(3), np.array([0.0, 0.0, self.ground_height]))
            else:
                # Where the previous anchor puts the new stance sole now.
                self._place_base(q, *self.anchor)
                pin.forwardKinematics(self.model, self.data, q)
                current = pin.updateFramePlacement(self.model, self.data, fid)
                yaw = float(np.arctan2(current.rotation[1, 0], current.rotation[0, 0]))
                placement = pin.SE3(pin.utils.rpyToMatrix(0.0, 0.0, yaw),
                                    np.array([current.translation[0], current.translation[1],
                                              self.ground_height]))
            self.anchor = (stance, placement)
        self._place_base(q, *self.anchor)
        v_fixed, _ = fixed_frame_motion(self.model, self.data, q, v[6:],
                                        np.zeros(len(v) - 6), fid)
        return v_fixed

    def acceleration(self, q: np.ndarray, v: np.ndarray, a: np.ndarray, active: list[bool],
                     normal_force: list[float]) -> np.ndarray:
        """``a`` with the base acceleration that keeps the stance sole at rest."""
        stance = self.stance_index(active, normal_force)
        if stance is None:
            return a
        return fixed_frame_motion(self.model, self.data, q, v[6:], a[6:],
                                  self.sole_frames[stance])[1]

    def _place_base(self, q: np.ndarray, stance: int, world_to_sole: pin.SE3) -> None:
        """Set ``q[0:7]`` so that the sole of ``stance`` sits at ``world_to_sole``."""
        fid = self.sole_frames[stance]
        q[:7] = pin.SE3ToXYZQUAT(pin.SE3.Identity())
        pin.forwardKinematics(self.model, self.data, q)
        sole_in_root = pin.updateFramePlacement(self.model, self.data, fid)
        q[:7] = pin.SE3ToXYZQUAT(world_to_sole * sole_in_root.inverse())
