"""PointObserver: poses and displacements of compliance points from Drake's kinematics.

Drake's ``CalcRelativeTransform``, not Pinocchio's, so that the two libraries check each other
against ``MultiPointCompliance.point_displacements``.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from pydrake.math import RotationMatrix
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex

from ..core import validate as V
from ..core.points import CompliancePoint, check_rotation
from ..errors import InputError
from ..kinematics.multipoint import MultiPointCompliance
from .plant import JointMap, drake_frame

__all__ = ["PointObserver", "observed_points"]

#: ``(R_WP, p_WP)``: a point's rotation and position in world [-, m].
Pose = tuple[np.ndarray, np.ndarray]


def observed_points(
    observe: MultiPointCompliance | CompliancePoint | Iterable[CompliancePoint] | None,
    mp: MultiPointCompliance,
) -> list[CompliancePoint]:
    """The points a simulation logs.

    Args:
        observe: a MultiPointCompliance (its points), one CompliancePoint, a sequence of them, or
            None (``mp``'s points).
        mp: the controller's points, the default.

    Returns:
        The points, with distinct names.

    Raises:
        InputError: ``observe`` is none of these, or its names repeat.
    """
    if observe is None:
        return list(mp.points)
    if isinstance(observe, MultiPointCompliance):
        return list(observe.points)
    if isinstance(observe, CompliancePoint):
        return [observe]
    try:
        pts = list(observe)
    except TypeError:
        raise InputError(
            f"observe: expected a MultiPointCompliance, CompliancePoints or None, got {type(observe).__name__}"
        ) from None
    for i, p in enumerate(pts):
        if not isinstance(p, CompliancePoint):
            raise InputError(f"observe[{i}]: expected a CompliancePoint, got {type(p).__name__}")
    names = [p.name for p in pts]
    if len(set(names)) != len(names):
        raise InputError(f"observe: expected distinct point names, got {names}")
    return pts


def _log_so3(R: np.ndarray) -> np.ndarray:
    """The rotation vector (axis * angle) of ``R`` [rad] (Drake's AngleAxis)."""
    aa = RotationMatrix(R).ToAngleAxis()
    return np.asarray(aa.axis()) * aa.angle()


class PointObserver:
    """Poses and displacements of compliance points from Drake's kinematics.

    For each point (frame + offset) on the plant: its world position, and its displacement from its
    pose at ``q_ref`` in its task frame at ``q_ref``, the definition of
    ``MultiPointCompliance.point_displacements``: translation rows ``R_WT^T (p_WP(q) - p_WP(q_ref))``
    [m], rotation rows ``R_WT^T log(R_WP(q) R_WP(q_ref)^T)`` [rad]; only the point's rows.

    Args:
        plant: a finalized MultibodyPlant of the arm.
        points: the points to observe.
        q_ref: the reference configuration (m,) [rad], in Pinocchio's joint order.
        joint_map: where Pinocchio's joints sit in the plant.
        instance: the arm's model instance, where the plant holds several.
    """

    def __init__(
        self,
        plant: MultibodyPlant,
        points: Sequence[CompliancePoint],
        q_ref: ArrayLike,
        joint_map: JointMap,
        instance: ModelInstanceIndex | None = None,
    ) -> None:
        self.plant = plant
        self.points = list(points)
        self.joint_map = joint_map
        self._context = plant.CreateDefaultContext()
        self._q_full: Any = np.array(plant.GetPositions(self._context))  # Any: pydrake's stubs match no numpy array
        self._frames = [
            drake_frame(plant, p.frame, instance, argument=f"observe[{p.name!r}].frame") for p in self.points
        ]
        self.q_ref = np.array(V.vector(q_ref, "q_ref", joint_map.q_index.size))
        self._ref: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        for p, (R0, p0) in zip(self.points, self.poses(self.q_ref), strict=True):
            tf = p.task_frame
            if isinstance(tf, np.ndarray):
                R_WT = np.array(tf)
            elif isinstance(tf, str):
                R_WT = np.eye(3) if tf == "world" else R0
            else:
                R_WT = check_rotation(tf(self.q_ref.copy()), f"observe[{p.name!r}].task_frame(q)")
            self._ref.append((R_WT, R0, p0))

    def poses(self, q: ArrayLike) -> list[Pose]:
        """Every point's pose in world.

        Args:
            q: the configuration (m,) [rad], in Pinocchio's joint order.

        Returns:
            ``[(R_WP, p_WP)]`` in the order of the points [-, m].
        """
        self._q_full[self.joint_map.q_index] = q
        self.plant.SetPositions(self._context, self._q_full)
        world = self.plant.world_frame()
        out: list[Pose] = []
        for p, F in zip(self.points, self._frames, strict=True):
            X_WF = self.plant.CalcRelativeTransform(self._context, world, F)
            R_WP: np.ndarray = np.array(X_WF.rotation().matrix())
            p_WP: np.ndarray = np.asarray(X_WF.multiply(p.offset)).reshape(3)
            out.append((R_WP, p_WP))
        return out

    @staticmethod
    def _displacement(point: CompliancePoint, pose: Pose, ref: tuple[np.ndarray, np.ndarray, np.ndarray]) -> np.ndarray:
        """One point's rows of ``[R_WT^T (p - p0); R_WT^T log(R R0^T)]`` (the log only where needed)."""
        (R1, p1), (R_WT, R0, p0) = pose, ref
        d6 = np.zeros(6)
        d6[:3] = R_WT.T @ (p1 - p0)
        if any(r >= 3 for r in point.rows):
            d6[3:] = R_WT.T @ _log_so3(R1 @ R0.T)
        return d6[list(point.rows)]

    def displacements(self, q: ArrayLike) -> dict[str, np.ndarray]:
        """Every point's displacement at ``q`` from its pose at ``q_ref``, in its task frame at ``q_ref``.

        Args:
            q: the configuration (m,) [rad], in Pinocchio's joint order.

        Returns:
            ``{name: (l_i,)}``, the point's rows [m, rad].
        """
        return {
            p.name: self._displacement(p, pose, ref)
            for p, pose, ref in zip(self.points, self.poses(q), self._ref, strict=True)
        }

    def trajectory(self, qs: np.ndarray) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
        """Displacements and world positions over samples.

        Args:
            qs: configurations (N, m) [rad], in Pinocchio's joint order.

        Returns:
            ``(displacements, positions)``: ``{name: (N, l_i)}`` [m, rad] and ``{name: (N, 3)}`` [m].
        """
        N = qs.shape[0]
        disp = {p.name: np.empty((N, p.n_rows)) for p in self.points}
        pos = {p.name: np.empty((N, 3)) for p in self.points}
        for k in range(N):
            for p, pose, ref in zip(self.points, self.poses(qs[k]), self._ref, strict=True):
                pos[p.name][k] = pose[1]
                disp[p.name][k] = self._displacement(p, pose, ref)
        return disp, pos
