"""Independent reference computations for the tests.

These use Pinocchio's generic algorithms (RNEA, Jacobians, linear solves) rather than the
monitor's own code paths, so that a test compares two different computations.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin

from stability_monitor.core import RobotModel

ROOT = Path(__file__).resolve().parent.parent
URDF = ROOT / 'urdf' / 'sm_humanoid.urdf'
PARAMS = ROOT / 'config' / 'sm_humanoid.yaml'
GRAVITY = 9.81


def standing_joints(robot: RobotModel, rng: np.random.Generator | None = None,
                    spread: float = 0.0) -> dict[str, float]:
    """A knees-bent standing posture, optionally perturbed by ``spread`` [rad]."""
    angles = dict.fromkeys(robot.joint_names, 0.0)
    for side in ('left', 'right'):
        angles[f'{side}_hip_pitch'] = -0.25
        angles[f'{side}_knee'] = 0.5
        angles[f'{side}_ankle_pitch'] = -0.25
        angles[f'{side}_elbow'] = -0.3
    if rng is not None:
        for name in angles:
            angles[name] += spread * rng.uniform(-1.0, 1.0)
    return angles


def configuration(robot: RobotModel, angles: dict[str, float]) -> np.ndarray:
    """Pinocchio q with the given joint angles and the base at the identity."""
    model = robot.model
    q = pin.neutral(model)
    for name, value in angles.items():
        q[model.joints[model.getJointId(name)].idx_q] = value
    return q


def place_frame(robot: RobotModel, q: np.ndarray, frame: str, world_to_frame: pin.SE3) -> None:
    """Set the base of ``q`` so that ``frame`` sits at ``world_to_frame``."""
    model = robot.model
    data = model.createData()
    q[:7] = pin.SE3ToXYZQUAT(pin.SE3.Identity())
    pin.framesForwardKinematics(model, data, q)
    root_to_frame = data.oMf[model.getFrameId(frame)]
    q[:7] = pin.SE3ToXYZQUAT(world_to_frame * root_to_frame.inverse())


def frame_fixed_motion(robot: RobotModel, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
                       frame: str) -> tuple[np.ndarray, np.ndarray]:
    """Base velocity/acceleration keeping ``frame`` at rest, by solving ``J v = 0``,
    ``J a + Jdot v = 0`` with the frame Jacobian (independent of the monitor's adjoints)."""
    model = robot.model
    data = model.createData()
    fid = model.getFrameId(frame)
    pin.computeJointJacobians(model, data, q)
    jac = pin.getFrameJacobian(model, data, fid, pin.ReferenceFrame.LOCAL)
    v = np.zeros(model.nv)
    v[6:] = qd
    v[:6] = np.linalg.solve(jac[:, :6], -jac[:, 6:] @ qd)
    a = np.zeros(model.nv)
    a[6:] = qdd
    pin.forwardKinematics(model, data, q, v, np.zeros(model.nv))
    drift = pin.getFrameAcceleration(model, data, fid, pin.ReferenceFrame.LOCAL).vector
    a[:6] = np.linalg.solve(jac[:, :6], -(jac[:, 6:] @ qdd + drift))
    return v, a


def external_wrench_from_rnea(robot: RobotModel, q: np.ndarray, v: np.ndarray,
                              a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Total external wrench the motion needs, from RNEA's free-flyer torque.

    Returns:
        ``(force_world, moment_world, point_world)``: moment about ``point`` (the base origin).
    """
    model = robot.model
    data = model.createData()
    model.gravity.linear = np.array([0.0, 0.0, -GRAVITY])
    tau = pin.rnea(model, data, q, v, a)
    pin.forwardKinematics(model, data, q)  # rnea does not fill oMi
    base = data.oMi[1]
    return base.rotation @ tau[:3], base.rotation @ tau[3:6], base.translation.copy()


def wrench_in_frame(robot: RobotModel, q: np.ndarray, frame: str, force_world: np.ndarray,
                    moment_world: np.ndarray, point_world: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Express a world wrench (moment about ``point``) in ``frame``, moment about its origin."""
    model = robot.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    placement = data.oMf[model.getFrameId(frame)]
    moment_at_origin = moment_world + np.cross(point_world - placement.translation, force_world)
    return placement.rotation.T @ force_world, placement.rotation.T @ moment_at_origin


def ground_cop(force: np.ndarray, moment: np.ndarray, point: np.ndarray,
               height: float = 0.0) -> np.ndarray:
    """CoP by brute force: the ground point p minimising the tangential moment about p."""
    def tangential(p: np.ndarray) -> np.ndarray:
        about = np.array([p[0], p[1], height])
        return (moment + np.cross(point - about, force))[:2]
    # The tangential moment is affine in p: solve the 2x2 system it defines.
    origin = tangential(np.zeros(2))
    jac = np.column_stack([tangential(np.array([1.0, 0.0])) - origin,
                           tangential(np.array([0.0, 1.0])) - origin])
    return np.linalg.solve(jac, -origin)
