"""The floating base from odometry, brought to each joint-state stamp.

State estimators publish odometry at their own rate (100-500 Hz is common) and stamps,
not the joint encoders'. Differentiating a held twist at the joint rate puts a ripple at
the odometry rate on every acceleration (a 0.2 m ripple on the model ZMP for 100 Hz
odometry under 1 m/s^2). So the base acceleration is differentiated on the odometry's own
stamps, and the pose and twist are advanced from the odometry stamp ``s`` to the joint
stamp ``t`` with it (``dt = t - s``, either sign):

* twist: ``v(t) = v(s) + a dt`` (Pinocchio's free-flyer acceleration is the derivative of
  the body twist in body axes, so this is its first-order extrapolation);
* pose: ``oMr(t) = oMr(s) · exp6((v(s) + a dt / 2) dt)``, the motion under the mean twist
  of the interval (second order in ``dt``; for a held twist, exact).

Until the acceleration is known (first odometry message, after a gap longer than
``odometry_timeout``, after a time jump) the twist is held and the acceleration is
unknown, so nothing that needs it is published.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from .errors import InputError
from .filters import Differentiator
from .samples import OdometrySample

#: Odometry beyond this is rejected as implausible [m] and [m/s, rad/s].
MAX_BASE_SPEED = 1e3


def odometry_to_base(odometry: OdometrySample, frame_in_root: pin.SE3, *,
                     twist_in_world: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Free-flyer ``q[0:7]`` and ``v[0:6]`` of the root from odometry of a rigid base frame.

    The odometry gives the pose of frame ``B`` (rigid on the root ``r``) in the world and
    its twist in ``B`` axes (ROS convention: twist in ``child_frame_id``), or in world axes
    with ``twist_in_world`` (then ``v_B = R^T v_w``, ``omega_B = R^T omega_w``, ``R`` the
    orientation of ``B``). Pinocchio's free-flyer stores ``oMr`` and the root twist in root
    axes, so ``oMr = oMB · (rMB)^-1`` and ``v_r = rMB · v_B`` (adjoint action of the
    constant placement ``rMB``).

    Raises:
        InputError: NaN, implausible values, or a quaternion far from unit norm.
    """
    values = [*odometry.position_in_world.tolist(), *odometry.orientation_in_world.tolist(),
              *odometry.linear_velocity_in_base.tolist(),
              *odometry.angular_velocity_in_base.tolist()]
    if not all(map(math.isfinite, values)):
        raise InputError('odometry holds NaN or Inf')
    if max(map(abs, values)) > MAX_BASE_SPEED:
        raise InputError('odometry beyond 1000 m or 1000 m/s: implausible')
    x, y, z, w = values[3:7]
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if abs(norm - 1.0) > 1e-3:
        raise InputError(f'odometry orientation is not a unit quaternion (norm {norm:.6g})')
    twist = np.array(values[7:])
    if twist_in_world:
        rotation = pin.Quaternion(w / norm, x / norm, y / norm, z / norm).matrix()
        twist = np.concatenate([rotation.T @ twist[:3], rotation.T @ twist[3:]])
    if frame_in_root.isIdentity():  # the odometry is of the root itself (the usual case)
        pose = np.array([*values[:3], x / norm, y / norm, z / norm, w / norm])
        return pose, twist
    rotation = pin.Quaternion(w / norm, x / norm, y / norm, z / norm).matrix()
    world_to_frame = pin.SE3(rotation, odometry.position_in_world)
    world_to_root = world_to_frame * frame_in_root.inverse()
    root_twist = frame_in_root.act(pin.Motion(twist[:3], twist[3:]))
    return pin.SE3ToXYZQUAT(world_to_root), root_twist.vector


class OdometryBase:
    """Root pose, twist and acceleration at joint-state stamps from odometry messages.

    Args:
        frame_in_root: Placement of the odometry's frame in the root link.
        cutoff: Low-pass cut-off of the differentiated twist [Hz].
        timeout_ns: Odometry messages further apart restart the differentiation [ns].
        twist_in_world: The twist is in world axes (``base.twist_frame: world``).
    """

    def __init__(self, frame_in_root: pin.SE3, cutoff: float, timeout_ns: int, *,
                 twist_in_world: bool = False) -> None:
        self.frame_in_root = frame_in_root
        self.timeout_ns = timeout_ns
        self.twist_in_world = twist_in_world
        self._filter = Differentiator(cutoff)
        self._stamp: int | None = None
        self._acceleration: np.ndarray | None = None
        self._jerk: np.ndarray | None = None

    def reset(self) -> None:
        """Forget the differentiation history (time jump)."""
        self._filter.reset()
        self._stamp = None
        self._acceleration = None
        self._jerk = None

    def convert(self, odometry: OdometrySample) -> tuple[np.ndarray, np.ndarray]:
        """``(q[0:7], v[0:6])`` of the root at the odometry's stamp (no state change).

        Raises:
            InputError: unusable odometry (see :func:`odometry_to_base`).
        """
        return odometry_to_base(odometry, self.frame_in_root,
                                twist_in_world=self.twist_in_world)

    def at(self, odometry: OdometrySample, pose: np.ndarray, twist: np.ndarray,
           stamp_ns: int) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """The root at ``stamp_ns`` from ``odometry`` (converted by :meth:`convert`).

        A message newer than the last one used updates the twist derivative, on the two
        messages' stamps.

        Returns:
            ``(q[0:7], v[0:6], a[0:6] or None)``.
        """
        stamp = odometry.stamp_ns
        if stamp != self._stamp:
            last = self._stamp
            if last is not None and not 0 < stamp - last <= self.timeout_ns:
                self._filter.reset()  # a gap, or back in time: start again
                last = None
            dt = 0.0 if last is None else (stamp - last) * 1e-9
            previous = self._acceleration
            self._acceleration = self._filter.update(twist, dt)
            self._jerk = (None if previous is None or self._acceleration is None or dt <= 0
                          else (self._acceleration - previous) / dt)
            self._stamp = stamp
        acceleration = self._acceleration
        if stamp_ns == stamp:
            return pose, twist, acceleration
        dt = (stamp_ns - stamp) * 1e-9
        jerk = self._jerk
        if acceleration is None:
            mean, now = twist, twist
        elif jerk is None:
            mean, now = twist + (0.5 * dt) * acceleration, twist + dt * acceleration
        else:
            mean = twist + (0.5 * dt) * acceleration + (dt * dt / 6.0) * jerk
            now = twist + dt * acceleration + (0.5 * dt * dt) * jerk
            acceleration = acceleration + dt * jerk
        moved = pin.XYZQUATToSE3(pose) * pin.exp6(pin.Motion(mean * dt))
        return pin.SE3ToXYZQUAT(moved), now, acceleration
