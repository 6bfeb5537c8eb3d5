"""What Foxglove and RViz draw next to the numbers: markers and the robot's ``/tf``.

Built with ``rosbags``' message types and serialized to CDR, so the live node (which
publishes the bytes) and ``analyze`` (which writes them into its bag) share them.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin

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


def markers(criteria: Criteria, row: int, polygon: np.ndarray | None,
            world_frame: str) -> bytes:
    """Row ``row`` as a serialized MarkerArray: a sphere per ground point, the polygon.

    A point undefined at the instant is a DELETE of its sphere; the polygon a closed
    line strip on the support plane.
    """
    t = _types()
    stamp = int(criteria.stamp_ns[row])
    height = float(criteria.ground_z[row])
    out = []
    for k, point in enumerate(POINTS):
        xy = getattr(criteria, point.source)[row]
        defined = bool(np.isfinite(xy).all())
        position = (float(xy[0]), float(xy[1]), height) if defined else (0.0, 0.0, 0.0)
        out.append(_marker(stamp, world_frame, 'stability_points', k, _SPHERE,
                           _ADD if defined else _DELETE, position, 0.03,
                           _rgb(point.colour), []))
    vertices = [] if polygon is None else [
        t['geometry_msgs/msg/Point'](x=float(p[0]), y=float(p[1]), z=float(p[2]))
        for p in [*polygon, polygon[0]]]
    out.append(_marker(stamp, world_frame, 'support_polygon', 0, _LINE_STRIP,
                       _DELETE if polygon is None else _ADD, (0.0, 0.0, 0.0), 0.005,
                       (0.2, 0.2, 0.2), vertices))
    message = t['visualization_msgs/msg/MarkerArray'](markers=out)
    return bytes(typestore().serialize_cdr(message, MARKER_ARRAY))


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

    def message(self, stamp_ns: int, q: np.ndarray) -> bytes:
        """A serialized ``TFMessage`` for the configuration ``q``."""
        t = _types()
        pin.framesForwardKinematics(self.model, self.data, q)
        placements = self.data.oMf
        names = self.model.frames
        transforms = [self._transform(stamp_ns, self.world_frame, str(names[self.root].name),
                                      placements[self.root])]
        for parent, child in self.links:
            transforms.append(self._transform(
                stamp_ns, str(names[parent].name), str(names[child].name),
                placements[parent].actInv(placements[child])))
        message = t['tf2_msgs/msg/TFMessage'](transforms=transforms)
        return bytes(typestore().serialize_cdr(message, TF_MESSAGE))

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
