"""MuJoCo simulation of a URDF humanoid: free base, box soles on a floor, joint PD control.

The simulator is built from the same URDF as the monitor's Pinocchio model. It produces
what a robot would publish (joint states, base odometry, ankle force/torque wrenches in the
sensor frames) and, separately, ground truth computed from MuJoCo's own state (contact
points and forces, subtree CoM) to test the monitor against.

MuJoCo conventions handled here: the free joint's ``qpos`` quaternion is (w, x, y, z); its
``qvel`` holds the linear velocity of the body origin in *world* axes, then the angular
velocity in *body* axes. Pinocchio's free flyer wants both in body axes, and its
acceleration is the derivative of that body twist:
``d/dt (R^T v_w) = R^T a_w - w_b x v_b``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin

from ..core.errors import ModelError
from ..core.model import RobotModel
from ..core.params import Params


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product of two 3-vectors (``np.cross`` costs ~40 us a call in numpy 2.x)."""
    a0, a1, a2 = a.tolist()
    b0, b1, b2 = b.tolist()
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


#: A knees-bent standing posture for the project's humanoid [rad].
STANDING = {
    'left_hip_pitch': -0.25, 'left_knee': 0.5, 'left_ankle_pitch': -0.25,
    'right_hip_pitch': -0.25, 'right_knee': 0.5, 'right_ankle_pitch': -0.25,
    'left_elbow': -0.3, 'right_elbow': -0.3,
}


@dataclass(frozen=True)
class Gains:
    """Joint PD gains, by joint-name substring (first match wins) [N m/rad, N m s/rad]."""

    table: tuple[tuple[str, float, float], ...] = (
        ('hip', 3000.0, 80.0), ('knee', 3000.0, 80.0), ('ankle', 3000.0, 60.0),
        ('torso', 2000.0, 60.0), ('shoulder', 200.0, 6.0), ('elbow', 150.0, 4.0),
        ('neck', 60.0, 1.5),
    )
    default: tuple[float, float] = (100.0, 3.0)

    def of(self, joint: str) -> tuple[float, float]:
        """Gains of ``joint``."""
        for key, kp, kd in self.table:
            if key in joint:
                return kp, kd
        return self.default


@dataclass
class SimFrame:
    """What the robot publishes at one instant, and the simulator's ground truth.

    Attributes:
        time: Simulated time [s].
        joint_names: Joint names (model order).
        joint_positions: [rad]; ``joint_velocities`` [rad/s].
        base_position: Base origin in the world [m]; ``base_orientation_xyzw``.
        base_linear_velocity_in_base: [m/s]; ``base_angular_velocity_in_base`` [rad/s].
        wrenches: Per contact name: ``(frame, force_in_frame, torque_in_frame)``, the wrench
            the ground exerts on that foot, moment about the frame origin.
        truth: Ground truth from MuJoCo (see :meth:`HumanoidSim.frame`).
    """

    time: float
    joint_names: tuple[str, ...]
    joint_positions: np.ndarray
    joint_velocities: np.ndarray
    base_position: np.ndarray
    base_orientation_xyzw: np.ndarray
    base_linear_velocity_in_base: np.ndarray
    base_angular_velocity_in_base: np.ndarray
    wrenches: dict[str, tuple[str, np.ndarray, np.ndarray]]
    truth: dict[str, np.ndarray]


class HumanoidSim:
    """A floating-base humanoid in MuJoCo, stepped with joint PD control.

    Args:
        urdf: URDF file of the robot.
        params: Monitor parameters: the contacts (sole frames, wrench frames are the
            ``<side>_ft_sensor_link`` convention is not assumed: ``sensor_frames`` says).
        sensor_frames: Per contact, the URDF frame its wrench is expressed in (default: the
            contact frame).
        timestep: Physics step [s].
        gains: Joint PD gains.
        friction: Coulomb friction coefficient between the robot and the floor.
        platform: Height of a platform the robot stands on (a box under both feet) [m].
        hand: A non-support contact the scenario's hand force acts on: the force is
            applied at its frame's origin and its sensor measures it exactly.
    """

    def __init__(self, urdf: Path, params: Params, *,
                 sensor_frames: Mapping[str, str] | None = None, timestep: float = 0.0005,
                 gains: Gains | None = None, friction: float = 1.0, platform: float = 0.0,
                 hand: str | None = None) -> None:
        self.robot = RobotModel(urdf)
        self.params = params
        spec = mujoco.MjSpec.from_file(str(urdf))
        root = self.robot.root_link()
        spec.body(root).add_freejoint().name = 'root'
        floor = spec.worldbody.add_geom(name='floor', type=mujoco.mjtGeom.mjGEOM_PLANE,
                                        size=[20.0, 20.0, 0.1])
        floor.contype, floor.conaffinity = 0, 1
        self.platform = platform
        if platform > 0.0:
            box = spec.worldbody.add_geom(name='platform', type=mujoco.mjtGeom.mjGEOM_BOX,
                                          size=[0.6, 0.6, platform / 2],
                                          pos=[0.0, 0.0, platform / 2])
            box.contype, box.conaffinity = 0, 1
        for geom in spec.geoms:
            if geom.name not in ('floor', 'platform'):
                geom.contype, geom.conaffinity = 1, 0  # robot touches the floor, not itself
            geom.solref = [0.004, 1.0]
            geom.solimp = [0.95, 0.99, 0.001, 0.5, 2.0]
            geom.friction = [friction, 0.005, 0.0001]
        gains = gains or Gains()
        for joint in spec.joints:
            if joint.name in self.robot.joint_names:
                # Joint damping lives in MuJoCo, where the implicit integrator treats it
                # implicitly (stable for the light feet and hands); stiffness is applied as
                # an explicit torque in step().
                joint.damping = [gains.of(joint.name)[1], 0.0, 0.0]
        spec.option.timestep = timestep
        spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
        spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
        spec.option.noslip_iterations = 0
        self.mj = spec.compile()
        self.data = mujoco.MjData(self.mj)
        self.joint_names = self.robot.joint_names
        self._qadr = np.array([self.mj.joint(n).qposadr[0] for n in self.joint_names])
        self._dadr = np.array([self.mj.joint(n).dofadr[0] for n in self.joint_names])
        self._kp = np.array([gains.of(n)[0] for n in self.joint_names])
        self._root_body = self.mj.body(root).id
        names = {self.mj.body(i).name for i in range(self.mj.nbody)}
        self._torso_body = self.mj.body('torso_link').id if 'torso_link' in names \
            else self._root_body
        self._sensor = {}
        model = self.robot.model
        sensor_frames = dict(sensor_frames or {})
        for contact in params.contacts:
            frame = sensor_frames.get(contact.name, contact.frame)
            fid = self.robot.frame_id(frame, what=f'{contact.name} sensor frame')
            joint = model.frames[fid].parentJoint
            body = self._body_of_joint(joint)
            self._sensor[contact.name] = (frame, self.mj.body(body).id,
                                          model.frames[fid].placement.copy())
        self._pin_data = model.createData()
        self._push = np.zeros(3)
        self.hand = hand
        self._hand_force = np.zeros(3)
        if hand is not None:
            if params.contact(hand).support:
                raise ModelError(f'{hand!r} is a support contact, not a hand')
            self._hand_frame = model.getFrameId(params.contact(hand).frame)
            self._hand_body = self.mj.body(
                self._body_of_joint(model.frames[self._hand_frame].parentJoint)).id

    def _body_of_joint(self, joint: int) -> str:
        for frame in self.robot.model.frames:
            if (frame.type == pin.FrameType.BODY and frame.parentJoint == joint
                    and frame.placement.isIdentity()):
                return str(frame.name)
        raise ModelError(f'no link carries joint {self.robot.model.names[joint]}')

    @property
    def push_force(self) -> np.ndarray:
        """Force on the torso [N], world axes."""
        return self._push

    @push_force.setter
    def push_force(self, force: np.ndarray) -> None:
        self._push = np.asarray(force, dtype=float).copy()
        self._apply()

    @property
    def hand_force(self) -> np.ndarray:
        """Force on the hand contact's frame origin [N], world axes (measured by its sensor)."""
        return self._hand_force

    @hand_force.setter
    def hand_force(self, force: np.ndarray) -> None:
        self._hand_force = np.asarray(force, dtype=float).copy()
        self._apply()

    def _hand_origin(self) -> tuple[int, np.ndarray, np.ndarray]:
        """The hand's MuJoCo body, its frame origin and rotation in the world."""
        body = self._hand_body
        rotation = self.data.xmat[body].reshape(3, 3)
        frame = self.robot.model.frames[self._hand_frame].placement
        return body, self.data.xpos[body] + rotation @ frame.translation, \
            rotation @ frame.rotation

    def _apply(self) -> None:
        """Apply the push on the torso and the hand force at the hand frame's origin.

        At once, so that what frame() reports includes them, as the next step will.
        """
        applied = self.data.xfrc_applied
        applied[:] = 0.0
        applied[self._torso_body, :3] = self._push
        if self.hand is not None and self._hand_force.any():
            body, origin, _ = self._hand_origin()
            applied[body, :3] += self._hand_force
            # xfrc_applied acts at the body's CoM: add the moment of the offset.
            applied[body, 3:] += cross(origin - self.data.xipos[body], self._hand_force)

    # ------------------------------------------------------------------ set-up
    def reset(self, posture: Mapping[str, float] | None = None, *,
              sole: str | None = None) -> None:
        """Place the robot at ``posture`` with the soles on the floor, at rest.

        Args:
            posture: Joint angles [rad] (others zero); default :data:`STANDING`.
            sole: The frame set on the floor at the world origin (default: first contact).
        """
        posture = dict(STANDING if posture is None else posture)
        self.targets = np.array([posture.get(n, 0.0) for n in self.joint_names])
        model, data = self.robot.model, self._pin_data
        q = pin.neutral(model)
        for name, value in posture.items():
            q[model.joints[model.getJointId(name)].idx_q] = value
        pin.framesForwardKinematics(model, data, q)
        sole_frame = sole or self.params.contacts[0].frame
        sole_in_root = data.oMf[model.getFrameId(sole_frame)]
        root = pin.SE3(np.eye(3), np.zeros(3)) * sole_in_root.inverse()
        root.translation[2] += 0.0005 + self.platform  # released a hair above the floor
        mujoco.mj_resetData(self.mj, self.data)
        self._hand_force = np.zeros(3)
        self.push_force = np.zeros(3)
        self.data.qpos[:3] = root.translation
        quat = pin.Quaternion(root.rotation)
        self.data.qpos[3:7] = [quat.w, quat.x, quat.y, quat.z]
        self.data.qpos[self._qadr] = self.targets
        mujoco.mj_forward(self.mj, self.data)

    # ------------------------------------------------------------------ stepping
    def step(self, targets: np.ndarray | None = None) -> None:
        """One physics step towards ``targets`` [rad] (model joint order).

        Stiffness torques ``kp (target - q)`` are applied here; the ``kd`` part is MuJoCo's
        joint damping.
        """
        if targets is not None:
            self.targets = targets
        data = self.data
        error = self.targets - data.qpos[self._qadr]
        data.qfrc_applied[:] = 0.0
        data.qfrc_applied[self._dadr] = self._kp * error
        if self.hand is not None and self._hand_force.any():
            mujoco.mj_kinematics(self.mj, data)  # where the hand is now
            self._apply()
        mujoco.mj_step(self.mj, data)

    @property
    def time(self) -> float:
        """Simulated time [s]."""
        return float(self.data.time)

    # ------------------------------------------------------------------ observation
    def _pinocchio_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pinocchio ``q, v, a`` of the current MuJoCo state (after ``mj_forward``)."""
        data, model = self.data, self.robot.model
        q = pin.neutral(model)
        v = np.zeros(model.nv)
        a = np.zeros(model.nv)
        w, x, y, z = data.qpos[3:7]
        q[:3] = data.qpos[:3]
        q[3:7] = np.array([x, y, z, w]) / np.linalg.norm([x, y, z, w])
        rotation = pin.Quaternion(w, x, y, z).normalized().matrix()
        v_base = rotation.T @ data.qvel[:3]
        omega = data.qvel[3:6].copy()
        v[:3], v[3:6] = v_base, omega
        a[:3] = rotation.T @ data.qacc[:3] - cross(omega, v_base)
        a[3:6] = data.qacc[3:6]
        joints = self.robot.model.joints
        for name, qadr, dadr in zip(self.joint_names, self._qadr, self._dadr, strict=True):
            joint = joints[model.getJointId(name)]
            q[joint.idx_q] = data.qpos[qadr]
            v[joint.idx_v] = data.qvel[dadr]
            a[joint.idx_v] = data.qacc[dadr]
        return q, v, a

    def _contact_forces(self) -> dict[int, list[tuple[np.ndarray, np.ndarray]]]:
        """Per robot body id: ``(point_world, force_on_robot_world)`` of each contact."""
        out: dict[int, list[tuple[np.ndarray, np.ndarray]]] = {}
        wrench = np.zeros(6)
        for i in range(self.data.ncon):
            contact = self.data.contact[i]
            mujoco.mj_contactForce(self.mj, self.data, i, wrench)
            frame = contact.frame.reshape(3, 3)  # rows: normal, tangent1, tangent2
            force = frame.T @ wrench[:3]  # force of geom1 on geom2, world axes
            body1 = self.mj.geom_bodyid[contact.geom1]
            body2 = self.mj.geom_bodyid[contact.geom2]
            if body2 != 0:
                out.setdefault(int(body2), []).append((contact.pos.copy(), force))
            if body1 != 0:
                out.setdefault(int(body1), []).append((contact.pos.copy(), -force))
        return out

    def frame(self, *, truth: bool = True) -> SimFrame:
        """What the robot publishes now, with MuJoCo ground truth unless ``truth=False``.

        ``truth`` holds: ``com``, ``com_velocity`` (MuJoCo subtree CoM and its velocity),
        ``ground_force`` (sum of all contact forces on the robot), ``cop`` (pressure-weighted
        centre of the contact points, NaN without contact), ``cop_<contact>`` per foot,
        ``zram``, ``capture_point``, ``hgdot`` (Pinocchio's centroidal rate at MuJoCo's
        q, v, qacc), ``tilt_<contact>`` (angle of each sole's normal from vertical [rad]),
        ``other_contact_force`` (force on bodies without a sensor: the robot has fallen),
        ``external_force`` and ``external_torque`` (the push, its moment about the CoM),
        ``sole_speed_<contact>`` (horizontal speed of each contact frame [m/s]).
        """
        mujoco.mj_forward(self.mj, self.data)
        data = self.data
        forces = self._contact_forces()
        values: dict[str, np.ndarray] = {}
        wrenches: dict[str, tuple[str, np.ndarray, np.ndarray]] = {}
        total_force = np.zeros(3)
        weighted = np.zeros(2)
        for name, (frame, body, placement) in self._sensor.items():
            rotation = data.xmat[body].reshape(3, 3)
            origin = data.xpos[body] + rotation @ placement.translation
            frame_rotation = rotation @ placement.rotation
            force = np.zeros(3)
            moment = np.zeros(3)
            foot_weighted = np.zeros(2)
            for point, f in forces.get(body, []):
                force += f
                moment += cross(point - origin, f)
                foot_weighted += point[:2] * f[2]
            measured, measured_moment = force, moment
            if name == self.hand:  # its sensor measures the force applied to it
                _, hand_origin, _ = self._hand_origin()
                measured = force + self._hand_force
                measured_moment = moment + cross(hand_origin - origin, self._hand_force)
            wrenches[name] = (frame, frame_rotation.T @ measured,
                              frame_rotation.T @ measured_moment)
            total_force += force
            weighted += foot_weighted
            if truth:
                values[f'cop_{name}'] = (foot_weighted / force[2] if force[2] > 1.0
                                         else np.full(2, np.nan))
                sole_id = self.robot.model.getFrameId(self.params.contact(name).frame)
                sole = rotation @ self.robot.model.frames[sole_id].placement.rotation
                values[f'tilt_{name}'] = np.array([np.arccos(np.clip(sole[2, 2], -1, 1))])
        if not truth:
            return self._published(wrenches, values)
        mujoco.mj_subtreeVel(self.mj, self.data)
        feet = {body for _, body, _ in self._sensor.values()}
        values['other_contact_force'] = np.array([sum(
            float(np.linalg.norm(f)) for body, items in forces.items() if body not in feet
            for _, f in items)])
        com = data.subtree_com[self._root_body].copy()
        com_velocity = data.subtree_linvel[self._root_body].copy()
        values['com'] = com
        values['com_velocity'] = com_velocity
        values['ground_force'] = total_force
        values['cop'] = (weighted / total_force[2] if total_force[2] > 1.0
                         else np.full(2, np.nan))
        h = self.params.ground_height + self.platform
        values['zram'] = (com[:2] - (com[2] - h) / total_force[2] * total_force[:2]
                          if total_force[2] > 1.0 else np.full(2, np.nan))
        omega = np.sqrt(self.params.gravity / (com[2] - h))
        values['capture_point'] = com[:2] + com_velocity[:2] / omega
        q, v, a = self._pinocchio_state()
        pin.computeCentroidalMomentumTimeVariation(self.robot.model, self._pin_data, q, v, a)
        values['hgdot'] = self._pin_data.dhg.angular.copy()
        # The push: the only force on the robot no sensor measures (the hand's is measured).
        values['external_force'] = self._push.copy()
        values['external_torque'] = cross(data.xipos[self._torso_body] - com, self._push)
        model = self.robot.model
        pin.forwardKinematics(model, self._pin_data, q, v)
        for contact in self.params.contacts:
            velocity = pin.getFrameVelocity(model, self._pin_data,
                                            model.getFrameId(contact.frame),
                                            pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
            values[f'sole_speed_{contact.name}'] = np.array(
                [float(np.hypot(*velocity.linear[:2]))])
        values['q'], values['v'], values['a'] = q, v, a
        return self._published(wrenches, values, v)

    def _published(self, wrenches: dict[str, tuple[str, np.ndarray, np.ndarray]],
                   truth: dict[str, np.ndarray], v: np.ndarray | None = None) -> SimFrame:
        data = self.data
        w, x, y, z = data.qpos[3:7]
        if v is None:
            rotation = pin.Quaternion(w, x, y, z).normalized().matrix()
            linear, angular = rotation.T @ data.qvel[:3], data.qvel[3:6].copy()
        else:
            linear, angular = v[:3].copy(), v[3:6].copy()
        return SimFrame(
            time=float(data.time), joint_names=self.joint_names,
            joint_positions=data.qpos[self._qadr].copy(),
            joint_velocities=data.qvel[self._dadr].copy(),
            base_position=data.qpos[:3].copy(),
            base_orientation_xyzw=np.array([x, y, z, w]),
            base_linear_velocity_in_base=linear, base_angular_velocity_in_base=angular,
            wrenches=wrenches, truth=truth)
