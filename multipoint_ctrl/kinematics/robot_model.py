"""RobotModel: a Pinocchio model and its data, with operational frames for compliance points.

The only module of the maths layers that imports Pinocchio. It places points as
``FrameType.OP_FRAME`` frames on their parent frames, runs forward kinematics once per
configuration and serves every frame's pose and ``LOCAL_WORLD_ALIGNED`` Jacobian from it.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np
import numpy.typing as npt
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
        urdf_path: str | os.PathLike[str] | None = None,
        package_dirs: Iterable[str | os.PathLike[str]] | None = None,
        locked_joints: tuple[str, ...] = (),
    ) -> None:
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
    def from_urdf(
        cls,
        path: str | os.PathLike[str],
        package_dirs: Iterable[str | os.PathLike[str]] | None = None,
        *,
        name: str | None = None,
    ) -> RobotModel:
        """Load a fixed-base arm from a URDF file (Pinocchio's parser)."""
        urdf = Path(path)
        if not urdf.is_file():
            raise InputError(f"path: expected an existing URDF file, got {str(urdf)!r}")
        dirs = [str(p) for p in (package_dirs or [])]
        # package_dirs resolve meshes (geometry models, Drake); the kinematic tree needs none.
        model = pin.buildModelFromUrdf(str(urdf))
        return cls(model, name or urdf.stem, urdf_path=urdf, package_dirs=dirs)

    def copy(self) -> RobotModel:
        """An independent RobotModel of this model (point frames added so far included), with fresh data."""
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
        """Size of the configuration vector ``q``."""
        nq: int = self.model.nq
        return nq

    @property
    def nv(self) -> int:
        """Number of joint velocities (columns of a Jacobian)."""
        nv: int = self.model.nv
        return nv

    @property
    def frame_names(self) -> list[str]:
        """Names of every frame of the model, in index order."""
        return [f.name for f in self.model.frames]

    @property
    def joint_names(self) -> list[str]:
        """Names of the moving joints, in the order of ``q``."""
        return list(self.model.names)[1:]

    @property
    def q_lower(self) -> np.ndarray:
        """Lower joint position limits [rad or m] (a copy)."""
        return np.array(self.model.lowerPositionLimit)

    @property
    def q_upper(self) -> np.ndarray:
        """Upper joint position limits [rad or m] (a copy)."""
        return np.array(self.model.upperPositionLimit)

    def frame_id(self, name: str, argument: str = "frame") -> int:
        """Index of frame ``name``; :class:`FrameNotFound` (listing the frames) if there is none."""
        if not isinstance(name, str) or not self.model.existFrame(name):
            raise FrameNotFound(name, self.frame_names, argument)
        fid: int = self.model.getFrameId(name)
        return fid

    def add_point_frame(self, name: str, parent: str, offset: npt.ArrayLike = (0.0, 0.0, 0.0)) -> int:
        """Add an ``OP_FRAME`` named ``name`` on frame ``parent`` at ``offset`` [m] (in ``parent``).

        The data is rebuilt (a Model's Data must be made after ``addFrame``).
        """
        if self.model.existFrame(name):
            raise InputError(f"name: expected a new frame name, got {name!r}, which the model already has")
        pid = self.frame_id(parent)
        parent_frame = self.model.frames[pid]
        placement = parent_frame.placement * pin.SE3(np.eye(3), np.asarray(offset, dtype=float))
        frame = pin.Frame(name, parent_frame.parentJoint, pid, placement, pin.FrameType.OP_FRAME)
        fid: int = self.model.addFrame(frame, False)
        self.data = self.model.createData()
        self._dyn_data = self.model.createData()
        self._q_cached = None
        self._q_jac_key = None
        return fid

    # ------------------------------------------------------------------ per-configuration
    def check_q(self, q: object, name: str = "q") -> np.ndarray:
        """``q`` as a finite float vector of ``nq`` entries; an error naming ``name`` otherwise."""
        return V.vector(q, name, self.nq)

    def update(self, q: npt.ArrayLike) -> None:
        """Forward kinematics, joint Jacobians and frame placements at ``q`` (once per q)."""
        qa = np.asarray(q, dtype=float)
        if self._q_cached is not None and np.array_equal(qa, self._q_cached):
            return
        key = qa.tobytes()
        if key != self._q_jac_key:  # else update_jacobians(q) ran last: the joint placements are at q
            pin.computeJointJacobians(self.model, self.data, qa)
        pin.updateFramePlacements(self.model, self.data)
        self._q_cached = qa.copy()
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
        J: np.ndarray = pin.getFrameJacobian(self.model, self.data, frame_id, pin.LOCAL_WORLD_ALIGNED)
        return J

    def stack_frame_jacobians(self, frame_ids: Sequence[int], out: np.ndarray) -> np.ndarray:
        """Fill ``out`` (6 n x nv) with the frames' 6-row Jacobians (:meth:`frame_jacobian`), stacked.

        After :meth:`update` or :meth:`update_jacobians`; returns ``out``.
        """
        model, data, lwa = self.model, self.data, pin.LOCAL_WORLD_ALIGNED
        for k, fid in enumerate(frame_ids):
            out[6 * k : 6 * k + 6] = pin.getFrameJacobian(model, data, fid, lwa)
        return out

    def point_jacobian(self, frame_id: int, p_WP: np.ndarray) -> np.ndarray:
        """6 x nv Jacobian of the point P of frame ``frame_id``'s body at ``p_WP`` [m] (world), at the last update.

        The frame's ``LOCAL_WORLD_ALIGNED`` Jacobian (:meth:`update`) shifted to P,
        ``Jv_P = Jv_F - [p_WP - p_WF]x Jw_F`` (the angular rows are the frame's).
        """
        J = self.frame_jacobian(frame_id)
        J[:3] -= pin.skew(np.asarray(p_WP, dtype=float) - self.data.oMf[frame_id].translation) @ J[3:]
        return J

    def frame_pose(self, frame_id: int) -> tuple[np.ndarray, np.ndarray]:
        """``(R_WF, p_WF)`` of the frame at the last ``update``."""
        X = self.data.oMf[frame_id]
        return X.rotation.copy(), X.translation.copy()

    def mass_matrix(self, q: npt.ArrayLike) -> np.ndarray:
        """Joint-space inertia ``M(q)`` [kg m^2] (Pinocchio CRBA, symmetrised)."""
        M = pin.crba(self.model, self._dyn_data, np.asarray(q, dtype=float))  # upper triangle filled
        out: np.ndarray = np.where(self._upper, M, M.T)
        return out

    def gravity(self, q: npt.ArrayLike) -> np.ndarray:
        """Generalised gravity ``g(q)`` [N m]: the torque that holds the arm still against gravity."""
        g: np.ndarray = pin.computeGeneralizedGravity(self.model, self._dyn_data, np.asarray(q, dtype=float)).copy()
        return g

    def neutral(self) -> np.ndarray:
        """The model's neutral configuration ``q`` (zero angles for revolute joints)."""
        q: np.ndarray = pin.neutral(self.model)
        return q

    def __repr__(self) -> str:
        return f"RobotModel({self.name!r}, nq={self.nq}, joints={self.joint_names})"
