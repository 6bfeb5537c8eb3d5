"""The robot: a Pinocchio model with a free-flyer base, and the maps from messages into it."""

from __future__ import annotations

import os
import sys
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from . import kernels
from .errors import InputError, InputMismatchError, ModelError

_NO_VALUES = np.zeros(0)  # the velocities of a message without any

#: Joint types whose configuration is one angle stored as (cos, sin) in Pinocchio.
_UNBOUNDED = ('JointModelRUBX', 'JointModelRUBY', 'JointModelRUBZ', 'JointModelRUBP')

#: Distinct joint name lists whose mapping (and missing joints) are remembered.
MAX_NAME_LISTS = 64

_NONE: frozenset[str] = frozenset()


@dataclass(frozen=True)
class JointMap:
    """Where each model joint sits in a ``JointState`` name list (computed once per list).

    Attributes:
        message_index: For each 1-DoF model joint, its index in the message, shape (nj,).
        idx_q: Index of that joint in Pinocchio ``q`` (first of two for unbounded joints).
        idx_v: Index of that joint in Pinocchio ``v``.
        unbounded: Whether the joint is continuous (``q`` holds cos, sin).
    """

    message_index: np.ndarray
    idx_q: np.ndarray
    idx_v: np.ndarray
    unbounded: np.ndarray


@contextmanager
def _parser_messages() -> Iterator[list[str]]:
    """Collect what the C++ URDF parser prints on file descriptor 2 while the block runs.

    urdfdom writes its errors straight to stderr, which would put several raw lines in
    front of our one-line refusal. The lines are handed to the caller after the block.
    """
    lines: list[str] = []
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as sink:
        os.dup2(sink.fileno(), 2)
        try:
            yield lines
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            sink.seek(0)
            lines.extend(line.strip() for line in
                         sink.read().decode(errors='replace').splitlines() if line.strip())


class RobotModel:
    """A floating-base rigid-body model built from a URDF.

    Args:
        urdf: URDF as a file path or as an XML string.

    Raises:
        ModelError: the URDF cannot be parsed, or has no joint.
    """

    def __init__(self, urdf: str | Path) -> None:
        text = str(urdf)
        from_file = isinstance(urdf, Path) or not text.lstrip().startswith('<')
        if from_file and not Path(text).is_file():
            raise ModelError(f'robot description file not found: {text}')
        try:
            with _parser_messages() as parser:
                if from_file:
                    self.model = pin.buildModelFromUrdf(text, pin.JointModelFreeFlyer())
                else:
                    self.model = pin.buildModelFromXML(text, pin.JointModelFreeFlyer())
        except (RuntimeError, ValueError) as err:
            first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
            detail = f' (parser: {parser[0].removeprefix("Error:").strip()})' if parser else ''
            raise ModelError(f'cannot load URDF: {first}{detail}') from err
        if parser:  # warnings about a model that loaded: pass them on
            print('\n'.join(parser), file=sys.stderr)
        self.data = self.model.createData()
        #: The URDF's text (for ``/robot_description`` in output bags).
        self.urdf = Path(text).read_text() if from_file else text
        self.mass = float(sum(inertia.mass for inertia in self.model.inertias))
        if self.mass <= 0.0:
            raise ModelError('URDF has no mass: every link inertial is zero')
        self.joint_names: tuple[str, ...] = tuple(
            name for name, joint in zip(self.model.names[2:], self.model.joints[2:], strict=True)
            if joint.nv == 1)
        skipped = [n for n, j in zip(self.model.names[2:], self.model.joints[2:], strict=True)
                   if j.nv != 1]
        if skipped:
            raise ModelError(f'URDF joints with more than one DoF are not supported: {skipped}')
        joints = [self.model.joints[self.model.getJointId(n)] for n in self.joint_names]
        #: Per model joint (in :attr:`joint_names` order): its index in ``q``, in ``v``,
        #: and whether it is continuous (``(cos, sin)`` in ``q``).
        self.idx_q = np.array([j.idx_q for j in joints], dtype=np.intp)
        self.idx_v = np.array([j.idx_v for j in joints], dtype=np.intp)
        self.unbounded = np.array([j.shortname() in _UNBOUNDED for j in joints], dtype=bool)
        self._joint_set = frozenset(self.joint_names)
        self._maps: dict[tuple[str, ...], JointMap] = {}
        self._missing: dict[tuple[str, ...], frozenset[str]] = {}
        # The last name list asked for, and its answers: a stream's decoder hands the
        # same tuple with every message, and a tuple hashes its 44 names at every lookup.
        # The reference held keeps its identity from being reused.
        self._last_names: tuple[str, ...] | None = None
        self._last_map: JointMap | None = None
        self._last_missing_names: tuple[str, ...] | None = None
        self._last_missing: frozenset[str] = _NONE

    @property
    def nq(self) -> int:
        """Size of the configuration vector."""
        return int(self.model.nq)

    @property
    def nv(self) -> int:
        """Size of the velocity vector."""
        return int(self.model.nv)

    def frame_id(self, name: str, *, what: str = 'frame') -> int:
        """Pinocchio id of a URDF frame (link or joint frame).

        Raises:
            ModelError: the frame is not in the URDF (the message names ``what``).
        """
        if not self.model.existFrame(name):
            links = sorted({f.name for f in self.model.frames if f.type == pin.FrameType.BODY})
            shown = ', '.join(links[:12]) + (', ...' if len(links) > 12 else '')
            raise ModelError(f'{what} {name!r} is not a frame of the URDF (links: {shown})')
        return int(self.model.getFrameId(name))

    def sole_frame(self, frame: str, offset: tuple[float, ...], *, name: str,
                   what: str = 'frame') -> int:
        """The id of the sole frame: ``frame`` itself, or a frame placed at ``offset``.

        ``offset`` is ``[x, y, z, roll, pitch, yaw]`` [m, rad] of the sole frame in
        ``frame`` (rotation ``Rz(yaw) Ry(pitch) Rx(roll)``); a nonzero one adds an
        operational frame ``name`` on the same joint, so any link can carry a contact
        without editing the URDF.

        Raises:
            ModelError: ``frame`` is not in the URDF.
        """
        fid = self.frame_id(frame, what=what)
        if not any(offset):
            return fid
        parent = self.model.frames[fid]
        local = pin.SE3(pin.utils.rpyToMatrix(*offset[3:]), np.asarray(offset[:3], dtype=float))
        placement = parent.placement * local
        if self.model.existFrame(name):
            existing = int(self.model.getFrameId(name))
            if self.model.frames[existing].placement.isApprox(placement, 1e-12):
                return existing
            raise ModelError(f'{what}: frame {name!r} exists already at another placement')
        added = int(self.model.addFrame(pin.Frame(name, parent.parentJoint, fid, placement,
                                                  pin.FrameType.OP_FRAME)))
        self.data = self.model.createData()
        return added

    def joint_map(self, names: tuple[str, ...]) -> JointMap:
        """Map a ``JointState`` name list onto the model (cached per distinct list).

        Raises:
            InputError: a model joint is missing from ``names``.
        """
        if names is self._last_names and self._last_map is not None:
            return self._last_map
        cached = self._maps.get(names)
        if cached is not None:
            self._last_names, self._last_map = names, cached
            return cached
        absent = self.missing_joints(names)
        if absent:
            missing = [n for n in self.joint_names if n in absent]
            shown = ', '.join(missing[:6]) + (', ...' if len(missing) > 6 else '')
            raise InputMismatchError(f'joint_states lacks {len(missing)} model joint(s): {shown}')
        position = {name: i for i, name in enumerate(names)}
        mapping = JointMap(
            message_index=np.array([position[n] for n in self.joint_names], dtype=np.intp),
            idx_q=self.idx_q, idx_v=self.idx_v, unbounded=self.unbounded)
        if len(self._maps) >= MAX_NAME_LISTS:
            self._maps.clear()
        self._maps[names] = mapping
        self._last_names, self._last_map = names, mapping
        return mapping

    def missing_joints(self, names: tuple[str, ...]) -> frozenset[str]:
        """The model joints that ``names`` lacks (cached per distinct list)."""
        if names is self._last_missing_names:
            return self._last_missing
        missing = self._missing.get(names)
        if missing is None:
            missing = _NONE if self._joint_set.issubset(names) else \
                self._joint_set.difference(names)
            if len(self._missing) >= MAX_NAME_LISTS:
                self._missing.clear()
            self._missing[names] = missing
        self._last_missing_names, self._last_missing = names, missing
        return missing

    def joint_vectors(self, mapping: JointMap, positions: np.ndarray,
                      velocities: np.ndarray | None, q: np.ndarray,
                      v: np.ndarray) -> tuple[float, float]:
        """Write a message's joint angles [rad or m] into ``q``, rates into ``v``, in place.

        ``velocities`` None leaves ``v``. Returns the largest magnitude written into each
        (NaN when a NaN was), for the caller's plausibility checks.
        """
        return kernels.joint_vectors(
            np.asarray(positions, dtype=float),
            _NO_VALUES if velocities is None else np.asarray(velocities, dtype=float),
            mapping.message_index, mapping.idx_q, mapping.idx_v, mapping.unbounded, q, v)

    def neutral(self) -> np.ndarray:
        """Neutral configuration (base at the origin, joints at zero)."""
        return np.asarray(pin.neutral(self.model), dtype=float)

    def joint_positions_of(self, q: np.ndarray) -> np.ndarray:
        """Joint angles in the order of :attr:`joint_names`, from a configuration."""
        angles = np.empty(self.idx_q.size)
        kernels.joint_angles(q, self.idx_q, self.unbounded, angles)
        return angles

    def joint_velocities_of(self, v: np.ndarray) -> np.ndarray:
        """Joint rates in the order of :attr:`joint_names`, from a velocity vector."""
        return v[self.idx_v].copy()

    def root_link(self) -> str:
        """Name of the URDF root link (the body of the free-flyer joint)."""
        for frame in self.model.frames:
            if frame.type == pin.FrameType.BODY and frame.parentJoint == 1:
                return str(frame.name)
        raise ModelError('URDF has no root link')  # pragma: no cover - Pinocchio always has one

    def check_rigid_on_root(self, frame: str, *, what: str) -> pin.SE3:
        """Placement of ``frame`` in the root joint frame; it must not move with any joint.

        Raises:
            ModelError: the frame is missing or is carried by a joint.
        """
        fid = self.frame_id(frame, what=what)
        if self.model.frames[fid].parentJoint != 1:
            raise ModelError(f'{what} {frame!r} must be rigidly attached to the root link '
                             f'{self.root_link()!r} (it moves with a joint)')
        return self.model.frames[fid].placement.copy()


def check_finite(name: str, values: np.ndarray) -> None:
    """Raise :class:`InputError` naming ``name`` when ``values`` holds NaN or Inf."""
    if not np.isfinite(values).all():
        raise InputError(f'{name} holds NaN or Inf')
