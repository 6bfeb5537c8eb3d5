"""What Foxglove and RViz draw next to the numbers: markers and the robot's ``/tf``.

Built with ``rosbags``' message types and serialized to CDR, so the live node (which
publishes the bytes) and ``analyze`` (which writes them into its bag) share them.
"""

from __future__ import annotations

import math
import struct
from typing import Any

import numpy as np
import pinocchio as pin

from ..core import kernels
from ..core.criteria import Criteria
from ..core.model import RobotModel
from ..quantities import POINTS
from .decode import typestore

MARKER_ARRAY = 'visualization_msgs/msg/MarkerArray'
TF_MESSAGE = 'tf2_msgs/msg/TFMessage'
STRING = 'std_msgs/msg/String'

# visualization_msgs/Marker constants.
_SPHERE, _LINE_STRIP, _ADD, _DELETE = 2, 4, 0, 2


def _types() -> Any:
    return typestore().types


def _header(stamp_ns: int, frame: str) -> Any:
    t = _types()
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    return t['std_msgs/msg/Header'](stamp=t['builtin_interfaces/msg/Time'](
        sec=sec, nanosec=nanosec), frame_id=frame)


def _marker(stamp_ns: int, frame: str, ns: str, marker_id: int, kind: int, action: int,
            position: tuple[float, float, float], scale: float,
            colour: tuple[float, float, float], points: list[Any]) -> Any:
    t = _types()
    duration = t['builtin_interfaces/msg/Duration'](sec=0, nanosec=0)
    return t['visualization_msgs/msg/Marker'](
        header=_header(stamp_ns, frame), ns=ns, id=marker_id, type=kind, action=action,
        pose=t['geometry_msgs/msg/Pose'](
            position=t['geometry_msgs/msg/Point'](x=position[0], y=position[1],
                                                  z=position[2]),
            orientation=t['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0)),
        scale=t['geometry_msgs/msg/Vector3'](x=scale, y=scale, z=scale),
        color=t['std_msgs/msg/ColorRGBA'](r=colour[0], g=colour[1], b=colour[2], a=1.0),
        lifetime=duration, frame_locked=False, points=points, colors=[], texture_resource='',
        texture=t['sensor_msgs/msg/CompressedImage'](header=_header(0, ''), format='',
                                                    data=np.zeros(0, dtype=np.uint8)),
        uv_coordinates=[], text='', mesh_resource='',
        mesh_file=t['visualization_msgs/msg/MeshFile'](filename='',
                                                       data=np.zeros(0, dtype=np.uint8)),
        mesh_use_embedded_materials=False)


def _rgb(colour: str) -> tuple[float, float, float]:
    """``#rrggbb`` as fractions."""
    r, g, b = (int(colour[k:k + 2], 16) / 255.0 for k in (1, 3, 5))
    return r, g, b


def markers_period_ns(rate: float) -> int:
    """The period of ``~/markers`` at ``markers_rate`` [Hz] (0: off) [ns]."""
    return round(1e9 / rate) if rate > 0 else 0


def markers(criteria: Criteria, row: int, polygon: np.ndarray | None,
            world_frame: str) -> bytes:
    """Row ``row`` as a serialized MarkerArray: a sphere per ground point, the polygon.

    A point undefined at the instant is a DELETE of its sphere; the polygon a closed
    line strip on the support plane. The message is a template of its layout (one per
    polygon size) with the numbers written in: the bytes of :func:`serialize_markers`.
    """
    stamp = int(criteria.stamp_ns[row])
    height = float(criteria.ground_z[row])
    spheres = []
    for point in POINTS:
        x, y = getattr(criteria, point.source)[row].tolist()
        if math.isfinite(x) and math.isfinite(y):
            spheres.append((_ADD, (x, y, height)))
        else:
            spheres.append((_DELETE, (0.0, 0.0, 0.0)))
    vertices = [] if polygon is None else [*polygon.tolist(), polygon[0].tolist()]
    key = (world_frame, len(vertices))
    template = _TEMPLATES.get(key)
    if template is None:
        if len(_TEMPLATES) > 64:
            _TEMPLATES.clear()
        template = _TEMPLATES[key] = _MarkerTemplate(world_frame, len(vertices))
    return template.fill(stamp, spheres, _DELETE if polygon is None else _ADD, vertices)


def serialize_markers(stamp_ns: int, world_frame: str,
                      spheres: list[tuple[int, tuple[float, float, float]]],
                      polygon_action: int, vertices: list[list[float]]) -> bytes:
    """A MarkerArray through ``rosbags``: spheres ``(action, position)``, the polygon line.

    The reference of :func:`markers` (which fills a template of this serialization).
    """
    t = _types()
    out = [_marker(stamp_ns, world_frame, 'stability_points', k, _SPHERE, action, position,
                   0.03, _rgb(point.colour), [])
           for k, (point, (action, position)) in enumerate(zip(POINTS, spheres,
                                                                strict=True))]
    points = [t['geometry_msgs/msg/Point'](x=float(p[0]), y=float(p[1]), z=float(p[2]))
              for p in vertices]
    out.append(_marker(stamp_ns, world_frame, 'support_polygon', 0, _LINE_STRIP,
                       polygon_action, (0.0, 0.0, 0.0), 0.005, (0.2, 0.2, 0.2), points))
    message = t['visualization_msgs/msg/MarkerArray'](markers=out)
    return bytes(typestore().serialize_cdr(message, MARKER_ARRAY))


class _MarkerTemplate:
    """A MarkerArray of one polygon size, and where its variable numbers lie.

    Found by serializing it once with distinct sentinel values (each must occur exactly
    once in the bytes) in place of the stamps, actions, positions and vertices.
    """

    def __init__(self, world_frame: str, vertices: int) -> None:
        sec, nanosec = 0x5EC0_0DE5, 0x3A5E_C0DE
        count = len(POINTS)
        spheres = [(0x0A_C710 + k, (1e15 + 3 * k, 1e15 + 3 * k + 1, 1e15 + 3 * k + 2))
                   for k in range(count)]
        polygon_action = 0x0A_C710 + count
        points = [[2e15 + 3 * j + a for a in range(3)] for j in range(vertices)]
        self.data = serialize_markers(sec * 1_000_000_000 + nanosec, world_frame, spheres,
                                      polygon_action, points)

        def find(raw: bytes, times: int = 1) -> list[int]:
            found = []
            start = self.data.find(raw)
            while start >= 0:
                found.append(start)
                start = self.data.find(raw, start + 1)
            if len(found) != times:
                raise ValueError('MarkerArray template: a sentinel is not unique')
            return found

        self.stamps = find(_STAMP.pack(sec, nanosec), count + 1)
        self.actions = [find(_I32.pack(action))[0]
                        for action in [*(a for a, _ in spheres), polygon_action]]
        self.positions = [find(_F64.pack(p[0]))[0] for _, p in spheres]
        self.vertices = find(_F64.pack(points[0][0]))[0] if vertices else 0
        for k, (_, p) in enumerate(spheres):  # x, y, z of a position follow each other
            if find(_F64x3.pack(*p)) != [self.positions[k]]:
                raise ValueError('MarkerArray template: positions not contiguous')
        if vertices and find(np.array(points).tobytes()) != [self.vertices]:
            raise ValueError('MarkerArray template: vertices not contiguous')
        self.size = vertices

    def fill(self, stamp_ns: int, spheres: list[tuple[int, tuple[float, float, float]]],
             polygon_action: int, vertices: list[list[float]]) -> bytes:
        """The message with these values (as :func:`serialize_markers` would make it)."""
        out = bytearray(self.data)
        stamp = _STAMP.pack(*divmod(stamp_ns, 1_000_000_000))
        for offset in self.stamps:
            out[offset:offset + 8] = stamp
        for offset, (action, _) in zip(self.actions, spheres, strict=False):
            _I32.pack_into(out, offset, action)
        _I32.pack_into(out, self.actions[-1], polygon_action)
        for offset, (_, position) in zip(self.positions, spheres, strict=True):
            _F64x3.pack_into(out, offset, *position)
        if self.size:
            out[self.vertices:self.vertices + 24 * self.size] = np.asarray(
                vertices, dtype='<f8').tobytes()
        return bytes(out)


_TEMPLATES: dict[tuple[str, int], _MarkerTemplate] = {}
_STAMP = struct.Struct('<iI')
_I32 = struct.Struct('<i')
_F64 = struct.Struct('<d')
_F64x3 = struct.Struct('<3d')


class RobotTf:
    """The robot's ``/tf``: every URDF link from its parent link, the root from the world.

    Args:
        robot: The model (with its free-flyer base).
        world_frame: The odometry's world frame.
    """

    def __init__(self, robot: RobotModel, world_frame: str) -> None:
        self.model = robot.model
        self.data = self.model.createData()
        self.world_frame = world_frame
        frames = self.model.frames
        self.links: list[tuple[int, int]] = []  # (parent body frame, child body frame)
        root = None
        for index, frame in enumerate(frames):
            if frame.type != pin.FrameType.BODY:
                continue
            joint_frame = frames[frame.parentFrame]
            parent = joint_frame.parentFrame
            if frames[parent].type == pin.FrameType.BODY and parent != index:
                self.links.append((parent, index))
            elif root is None:
                root = index
        if root is None:
            raise ValueError('the model has no root link')
        self.root = root
        self._layout: _TfLayout | None = None

    def message(self, stamp_ns: int, q: np.ndarray) -> bytes:
        """A serialized ``TFMessage`` for the configuration ``q``."""
        return self.messages(np.array([stamp_ns], dtype=np.int64), q[None])[0]

    def messages(self, stamps_ns: np.ndarray, qs: np.ndarray) -> list[bytes]:
        """Serialized ``TFMessage`` for each configuration of ``qs`` (n, nq).

        One layout for every message (the frame names do not change): a template
        serialized once, then the stamps and the transforms written into its copies.
        """
        n = len(stamps_ns)
        if not n:
            return []
        if self._layout is None:
            self._layout = _TfLayout(self)
        layout = self._layout
        # Pinocchio places the joints; a link's frame is its joint's placement times the
        # frame's fixed placement on that joint, for every row at once (one Python step
        # a joint a row, not two a frame).
        model, data = self.model, self.data
        joints = np.empty((n, model.njoints, 4, 4))
        for k in range(n):
            pin.forwardKinematics(model, data, qs[k])
            joints[k] = [placement.np for placement in data.oMi]
        placements = np.matmul(joints[:, layout.joints], layout.on_joint)
        rotations = placements[..., :3, :3]
        translations = placements[..., :3, 3]
        # The root from the world, every other link from its parent: parent^-1 * child.
        parent_r = rotations[:, layout.parents]
        parent_t = translations[:, layout.parents]
        child_r = rotations[:, layout.children]
        relative_r = np.matmul(np.swapaxes(parent_r, -1, -2), child_r)
        relative_t = np.matmul(np.swapaxes(parent_r, -1, -2),
                               (translations[:, layout.children] - parent_t)[..., None])[..., 0]
        relative_r[:, 0] = child_r[:, 0]
        relative_t[:, 0] = translations[:, layout.children[0]]
        values = np.empty((n, len(layout.children), 7))
        values[..., :3] = relative_t
        values[..., 3:] = quaternions_xyzw(relative_r)
        out = np.repeat(layout.template[None], n, axis=0)
        sec, nanosec = np.divmod(np.asarray(stamps_ns, dtype=np.int64), 1_000_000_000)
        stamp = np.empty((n, 2), dtype='<u4')
        stamp[:, 0] = sec.astype('<i4').view('<u4')
        stamp[:, 1] = nanosec
        stamp_bytes = stamp.view(np.uint8)
        value_bytes = values.astype('<f8').view(np.uint8)  # (n, transforms, 56)
        for j, (stamp_at, value_at) in enumerate(zip(layout.stamp_at, layout.value_at,
                                                     strict=True)):
            out[:, stamp_at:stamp_at + 8] = stamp_bytes
            out[:, value_at:value_at + 56] = value_bytes[:, j].reshape(n, 56)
        buffer = out.tobytes()
        size = out.shape[1]
        return [buffer[k:k + size] for k in range(0, len(buffer), size)]

    @staticmethod
    def _transform(stamp_ns: int, parent: str, child: str, placement: pin.SE3) -> Any:
        t = _types()
        x, y, z, w = pin.Quaternion(placement.rotation).coeffs()
        p = placement.translation
        return t['geometry_msgs/msg/TransformStamped'](
            header=_header(stamp_ns, parent), child_frame_id=child,
            transform=t['geometry_msgs/msg/Transform'](
                translation=t['geometry_msgs/msg/Vector3'](x=float(p[0]), y=float(p[1]),
                                                           z=float(p[2])),
                rotation=t['geometry_msgs/msg/Quaternion'](x=float(x), y=float(y),
                                                           z=float(z), w=float(w))))


def string(text: str) -> bytes:
    """A serialized ``std_msgs/String``."""
    return bytes(typestore().serialize_cdr(_types()['std_msgs/msg/String'](data=text),
                                           STRING))


class _TfLayout:
    """Where the stamps and the numbers of a robot's ``TFMessage`` lie in its CDR.

    Attributes:
        template: The message serialized with zero stamps and identity transforms.
        frames: The body frames whose placements the transforms need.
        joints: The joint each of them is on.
        on_joint: Their placements on it (homogeneous, (frames, 4, 4)).
        parents: Per transform, the index in ``frames`` of its parent (the root's: itself).
        children: Per transform, the index in ``frames`` of its child.
        stamp_at: Where every transform's (sec, nanosec) starts.
        value_at: Where every transform's translation and rotation (7 f64) start.
    """

    def __init__(self, tf: RobotTf) -> None:
        names = tf.model.frames
        pairs = [(tf.root, tf.root), *tf.links]
        self.frames = sorted({f for pair in pairs for f in pair})
        where = {f: k for k, f in enumerate(self.frames)}
        self.parents = np.array([where[p] for p, _ in pairs])
        self.children = np.array([where[c] for _, c in pairs])
        self.joints = np.array([names[f].parentJoint for f in self.frames])
        self.on_joint = np.array([names[f].placement.np for f in self.frames])
        t = _types()
        identity = pin.SE3.Identity()
        transforms = [tf._transform(0, tf.world_frame, str(names[tf.root].name), identity)]
        transforms += [tf._transform(0, str(names[p].name), str(names[c].name), identity)
                       for p, c in tf.links]
        message = t['tf2_msgs/msg/TFMessage'](transforms=transforms)
        self.template = np.frombuffer(bytes(typestore().serialize_cdr(message, TF_MESSAGE)),
                                      dtype=np.uint8)
        # XCDR1: fields aligned to their size from the end of the 4-byte header.
        stamps, values = [], []
        pos = 8  # header, uint32 count
        for transform in transforms:
            stamps.append(pos)  # sec, nanosec (already 4-aligned)
            pos += 8
            for text in (transform.header.frame_id, transform.child_frame_id):
                pos += -(pos - 4) % 4
                pos += 4 + len(text.encode()) + 1
            pos += -(pos - 4) % 8
            values.append(pos)
            pos += 56
        if pos != len(self.template):
            raise ValueError('TFMessage layout does not match its serialization')
        self.stamp_at = stamps
        self.value_at = values


def quaternions_xyzw(rotations: np.ndarray) -> np.ndarray:
    """Unit quaternions (x, y, z, w) of rotation matrices (..., 3, 3), as Eigen makes them.

    :func:`.kernels.quaternion_of_rotation` of each: Eigen's (and so
    ``pin.Quaternion(R)``'s) branch on the trace and the largest diagonal element,
    operation for operation, so both give the same numbers.
    """
    r = np.ascontiguousarray(rotations.reshape(-1, 3, 3), dtype=float)
    out = np.empty((len(r), 4))
    kernels.quaternions_of_rotations(r, out)
    return out.reshape(*rotations.shape[:-2], 4)
