"""RobotModel: a Pinocchio model and its data, with operational frames for compliance points.

The only module of the maths layers that imports Pinocchio. It places points as
``FrameType.OP_FRAME`` frames on their parent frames, runs forward kinematics once per
configuration and serves every frame's pose and ``LOCAL_WORLD_ALIGNED`` Jacobian from it.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..core import validate as V
from ..errors import FrameNotFound, InputError

__all__ = ["RobotModel"]


class RobotModel:
    """A Pinocchio ``Model`` with its ``Data``.

    Args:
        model: a ``pinocchio.Model`` (copied, so that frames added here do not leak into it).
        name: a label for reprs and figures.
        urdf_path: the URDF it came from, when it came from one (the Drake layer loads the same file).
        package_dirs: the package folders that resolve that URDF's ``package://`` URIs.
    """

    def __init__(
        self,
        model: pin.Model,
        name: str | None = None,
        *,
        urdf_path=None,
        package_dirs=None,
        locked_joints: tuple[str, ...] = (),
    ):
        self.model = pin.Model(model)
        self.data = self.model.createData()
        self._dyn_data = self.model.createData()  # dynamics never disturb the kinematics cache
        self.name = name or self.model.name
        self.urdf_path = Path(urdf_path) if urdf_path is not None else None
        self.package_dirs = [str(p) for p in (package_dirs or [])]
        self.locked_joints = tuple(locked_joints)
        self._q_cached: np.ndarray | None = None  # q of the last update (Jacobians and frame placements)
        self._q_jac_key: bytes | None = None  # q.tobytes() of the joint Jacobians in data (placements maybe stale)
        self._upper = np.triu(np.ones((self.model.nv, self.model.nv), dtype=bool))

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_urdf(cls, path, package_dirs=None, *, name: str | None = None) -> RobotModel:
        """Load a fixed-base arm from a URDF file (Pinocchio's parser)."""
        path = Path(path)
        if not path.is_file():
            raise InputError(f"path: expected an existing URDF file, got {str(path)!r}")
        dirs = [str(p) for p in (package_dirs or [])]
        # package_dirs resolve meshes (geometry models, Drake); the kinematic tree needs none.
        model = pin.buildModelFromUrdf(str(path))
        return cls(model, name or path.stem, urdf_path=path, package_dirs=dirs)

    def copy(self) -> RobotModel:
        return RobotModel(
            self.model,
            self.name,
            urdf_path=self.urdf_path,
            package_dirs=self.package_dirs,
            locked_joints=self.locked_joints,
        )

    # ------------------------------------------------------------------ sizes and names
    @property
    def nq(self) -> int:
        return self.model.nq

    @property
    def nv(self) -> int:
        return self.model.nv

    @property
    def frame_names(self) -> list[str]:
        return [f.name for f in self.model.frames]

    @property
    def joint_names(self) -> list[str]:
        """Names of the moving joints, in the order of ``q``."""
        return list(self.model.names)[1:]

    @property
    def q_lower(self) -> np.ndarray:
        return np.array(self.model.lowerPositionLimit)

    @property
    def q_upper(self) -> np.ndarray:
        return np.array(self.model.upperPositionLimit)

    def frame_id(self, name: str, argument: str = "frame") -> int:
        """Index of frame ``name``; :class:`FrameNotFound` (listing the frames) if there is none."""
        if not isinstance(name, str) or not self.model.existFrame(name):
            raise FrameNotFound(name, self.frame_names, argument)
        return self.model.getFrameId(name)

    def add_point_frame(self, name: str, parent: str, offset=(0.0, 0.0, 0.0)) -> int:
        """Add an ``OP_FRAME`` named ``name`` on frame ``parent`` at ``offset`` [m] (in ``parent``).

        The data is rebuilt (a Model's Data must be made after ``addFrame``).
        """
        if self.model.existFrame(name):
            raise InputError(f"name: expected a new frame name, got {name!r}, which the model already has")
        pid = self.frame_id(parent)
        parent_frame = self.model.frames[pid]
        placement = parent_frame.placement * pin.SE3(np.eye(3), np.asarray(offset, dtype=float))
        frame = pin.Frame(name, parent_frame.parentJoint, pid, placement, pin.FrameType.OP_FRAME)
        fid = self.model.addFrame(frame, False)
        self.data = self.model.createData()
        self._dyn_data = self.model.createData()
        self._q_cached = None
        self._q_jac_key = None
        return fid

    # ------------------------------------------------------------------ per-configuration
    def check_q(self, q, name: str = "q") -> np.ndarray:
        return V.vector(q, name, self.nq)

    def update(self, q) -> None:
        """Forward kinematics, joint Jacobians and frame placements at ``q`` (once per q)."""
        q = np.asarray(q, dtype=float)
        if self._q_cached is not None and np.array_equal(q, self._q_cached):
            return
        key = q.tobytes()
        if key != self._q_jac_key:  # else update_jacobians(q) ran last: the joint placements are at q
            pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        self._q_cached = q.copy()
        self._q_jac_key = key

    def update_jacobians(self, q: np.ndarray) -> None:
        """Joint placements and Jacobians at ``q`` (a validated float vector), not the frame placements.

        Enough for :meth:`frame_jacobian` (``getFrameJacobian`` with ``LOCAL_WORLD_ALIGNED`` composes
        the joint placement with the frame's fixed placement itself; ``data.oMf`` is not read), not
        for :meth:`frame_pose`: after it, :meth:`update` recomputes the placements. The per-step
        path of ``MultiPointCompliance.solve`` where no task frame moves with the arm.
        """
        key = q.tobytes()
        if key == self._q_jac_key:
            return
        pin.computeJointJacobians(self.model, self.data, q)
        self._q_jac_key = key
        self._q_cached = None  # frame placements are not at q

    def frame_jacobian(self, frame_id: int) -> np.ndarray:
        """6 x nv Jacobian (linear; angular), ``LOCAL_WORLD_ALIGNED``, at the last ``update``."""
        return pin.getFrameJacobian(self.model, self.data, frame_id, pin.LOCAL_WORLD_ALIGNED)

    def stack_frame_jacobians(self, frame_ids: Sequence[int], out: np.ndarray) -> np.ndarray:
        """Fill ``out`` (6 n x nv) with the frames' 6-row Jacobians (:meth:`frame_jacobian`), stacked.

        After :meth:`update` or :meth:`update_jacobians`; returns ``out``.
        """
        model, data, lwa = self.model, self.data, pin.LOCAL_WORLD_ALIGNED
        for k, fid in enumerate(frame_ids):
            out[6 * k : 6 * k + 6] = pin.getFrameJacobian(model, data, fid, lwa)
        return out

    def point_jacobian(self, frame_id: int, p_WP: np.ndarray) -> np.ndarray:
        """6 x nv Jacobian of the point P of frame ``frame_id``'s body at ``p_WP`` [m] (world), at the
        last :meth:`update`: the frame's ``LOCAL_WORLD_ALIGNED`` Jacobian shifted to P,
        ``Jv_P = Jv_F - [p_WP - p_WF]x Jw_F`` (the angular rows are the frame's)."""
        J = self.frame_jacobian(frame_id)
        J[:3] -= pin.skew(np.asarray(p_WP, dtype=float) - self.data.oMf[frame_id].translation) @ J[3:]
        return J

    def frame_pose(self, frame_id: int) -> tuple[np.ndarray, np.ndarray]:
        """``(R_WF, p_WF)`` of the frame at the last ``update``."""
        X = self.data.oMf[frame_id]
        return X.rotation.copy(), X.translation.copy()

    def mass_matrix(self, q) -> np.ndarray:
        """Joint-space inertia ``M(q)`` [kg m^2] (Pinocchio CRBA, symmetrised)."""
        M = pin.crba(self.model, self._dyn_data, np.asarray(q, dtype=float))  # upper triangle filled
        return np.where(self._upper, M, M.T)

    def gravity(self, q) -> np.ndarray:
        """Generalised gravity ``g(q)`` [N m]: the torque that holds the arm still against gravity."""
        return pin.computeGeneralizedGravity(self.model, self._dyn_data, np.asarray(q, dtype=float)).copy()

    def neutral(self) -> np.ndarray:
        return pin.neutral(self.model)

    def __repr__(self) -> str:
        return f"RobotModel({self.name!r}, nq={self.nq}, joints={self.joint_names})"
