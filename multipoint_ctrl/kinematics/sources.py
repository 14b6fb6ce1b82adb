"""Point sources: what gives ``MultiPointCompliance`` its rows of ``J``, ``C*`` and ``W`` at a configuration.

Modelled on pink's ``Task``: a :class:`PointSource` is a specification; ``bind(robot)`` makes the
:class:`BoundPointSource` that, at each configuration, gives its points' rows (each a
:class:`~multipoint_ctrl.core.blend.FadingRows`: its part of ``J``, ``C*``, ``W`` and a fade factor).
``MultiPointCompliance`` stacks them. Two implementations:

* :class:`StaticPoints`: fixed :class:`~multipoint_ctrl.CompliancePoint` s, each carried by an
  operational frame added to the robot; always present (``alpha = 1``). Its bound form also gives
  the fixed map ``T`` with ``J = T J6`` that the per-step stiffness path needs.
* :class:`~multipoint_ctrl.kinematics.obstacle_points.ObstaclePoints`: points placed at every
  configuration where a link nears an obstacle, fading in with the distance.
"""

from __future__ import annotations

import abc
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin
import scipy.linalg

from ..core import validate as V
from ..core.blend import BlendInfo, FadingRows
from ..core.points import CompliancePoint, check_rotation
from ..errors import InputError, TaskFrameError
from .robot_model import RobotModel

__all__ = ["PointSource", "BoundPointSource", "StaticPoints", "BoundStaticPoints", "PointRows", "FRAME_PREFIX"]

#: Prefix of the operational frames that carry static points (``"mpc:<point name>"``).
FRAME_PREFIX = "mpc:"


@dataclass(frozen=True, eq=False)
class PointRows:
    """One point's rows at one configuration (a :class:`~multipoint_ctrl.core.blend.FadingRows`)."""

    name: str
    alpha: float
    jacobian: np.ndarray = field(repr=False)
    compliance: np.ndarray = field(repr=False)
    weight: np.ndarray = field(repr=False)


class PointSource(abc.ABC):
    """A specification of compliance points, bound to an arm by ``MultiPointCompliance``."""

    name: str

    @abc.abstractmethod
    def bind(self, robot: RobotModel) -> BoundPointSource:
        """The source on ``robot`` (``MultiPointCompliance`` calls this with its copy of the arm)."""


class BoundPointSource(abc.ABC):
    """A point source on an arm: the rows of its points at each configuration.

    Attributes:
        name: the source's name.
        blend: how ``MultiPointCompliance`` blends over its fading points (:data:`~multipoint_ctrl.core.blend.BLENDS`;
            the first source's setting is used for all).
        max_fading: the cap of the multilinear blend.
    """

    name: str
    blend: str = "threshold"
    max_fading: int = 4

    def observe_blend(self, info: BlendInfo | None) -> None:  # noqa: B027 - an optional hook, not abstract
        """Told after each solve how it blended (None: no point was present). Default: nothing."""

    @abc.abstractmethod
    def active_points(self, q: np.ndarray) -> Sequence[FadingRows]:
        """The points present at ``q`` (validated), each with its rows and fade factor."""


class StaticPoints(PointSource):
    """Fixed compliance points: the paper's actual and virtual end-points.

    Args:
        points: the points, in the order of their rows (names distinct).
        name: a label for the source.
    """

    def __init__(self, points: Sequence[CompliancePoint], name: str = "points") -> None:
        points = list(points)
        if not points:
            raise InputError("points: expected at least one CompliancePoint, got none")
        for i, p in enumerate(points):
            if not isinstance(p, CompliancePoint):
                raise InputError(f"points[{i}]: expected a CompliancePoint, got {type(p).__name__}")
        V.distinct_names((p.name for p in points), "points", "point names")
        self.points = tuple(points)
        self.name = name

    def bind(self, robot: RobotModel) -> BoundStaticPoints:
        """Add an operational frame per point to ``robot`` (which must not have them) and bind."""
        return BoundStaticPoints(self, robot)


def _world(tf: Any) -> bool:
    return isinstance(tf, str) and tf == "world"


class BoundStaticPoints(BoundPointSource):
    """:class:`StaticPoints` on an arm: its frames, its stacked ``J(q)``, ``C*`` and ``W``.

    ``J = T J6``: ``J6`` stacks the points' 6-row ``LOCAL_WORLD_ALIGNED`` frame Jacobians and ``T``
    (rows x 6 n) holds each point's ``S_i blockdiag(R_i, R_i)``, ``R_i = R_WT^T``. ``T`` is fixed where
    every task frame is ("world" or a rotation); points with a moving task frame ("local", a
    callable) get their block filled in at each configuration (``moving``).

    Attributes:
        points: the :class:`CompliancePoint` s.
        robot: the arm (with the point frames added).
        frame_ids: the operational frame of each point.
        slices: ``{name: slice}`` of each point's rows.
        n_rows: the number of rows.
        C_des: ``C* = blockdiag(C*_i)`` (read-only).
        weights: the diagonal of ``W`` from the points' weights.
        T: the fixed map (with zero blocks for moving task frames).
        moving: indices of the points whose task frame moves with the arm.
    """

    def __init__(self, spec: StaticPoints, robot: RobotModel) -> None:
        self.spec = spec
        self.name = spec.name
        self.points = spec.points
        self.robot = robot
        self.frame_ids: list[int] = []
        for p in self.points:
            robot.frame_id(p.frame, argument=f"points[{p.name!r}].frame")
            self.frame_ids.append(robot.add_point_frame(FRAME_PREFIX + p.name, p.frame, p.offset))
        self.slices: dict[str, slice] = {}
        start = 0
        for p in self.points:
            self.slices[p.name] = slice(start, start + p.n_rows)
            start += p.n_rows
        self.n_rows = start
        self.C_des = scipy.linalg.block_diag(*[p.compliance for p in self.points])
        self.C_des.setflags(write=False)
        self.weights = np.concatenate([p.weight for p in self.points])
        self._fixed_R = [p.task_frame if isinstance(p.task_frame, np.ndarray) else None for p in self.points]
        n = len(self.points)
        T = np.zeros((self.n_rows, 6 * n))
        moving = []
        for k, p in enumerate(self.points):
            R = self._fixed_R[k]
            if R is None and not _world(p.task_frame):
                moving.append(k)
                continue
            T[self.slices[p.name], 6 * k : 6 * k + 6] = self._block(k, np.eye(3) if R is None else R)
        self.T = T
        self.moving = tuple(moving)
        all_world = all(_world(p.task_frame) for p in self.points)
        self._select = (
            np.concatenate([6 * k + np.asarray(p.rows, dtype=np.intp) for k, p in enumerate(self.points)])
            if all_world
            else None
        )
        self.J6 = np.empty((6 * n, robot.nv))  # the stacked frame Jacobians, overwritten per configuration

    def _block(self, k: int, R_WT: np.ndarray) -> np.ndarray:
        block = np.zeros((6, 6))
        block[:3, :3] = block[3:, 3:] = R_WT.T
        return block[list(self.points[k].rows)]

    # ---------------------------------------------------------------- per configuration
    def task_rotation(self, k: int, q: np.ndarray) -> np.ndarray | None:
        """``R_WT`` of point ``k`` after an update at ``q``; None for the world frame."""
        p = self.points[k]
        tf = p.task_frame
        if isinstance(tf, np.ndarray):
            return tf  # a fixed rotation (validated by CompliancePoint)
        if isinstance(tf, str):
            if tf == "world":
                return None
            R: np.ndarray = self.robot.data.oMf[self.frame_ids[k]].rotation
            return R
        try:
            R_WT = tf(q.copy())
        except Exception as exc:  # the user's code: say which point and where, keep its error as the cause
            raise TaskFrameError(
                f"points[{p.name!r}].task_frame: expected a callable q -> R_WT, got one that raised "
                f"{type(exc).__name__}: {exc} at q = {q.tolist()}"
            ) from exc
        return check_rotation(R_WT, f"points[{p.name!r}].task_frame(q)")

    def update(self, q: np.ndarray) -> np.ndarray:
        """Kinematics at ``q`` (validated) and the stacked frame Jacobians ``J6`` (returned, reused)."""
        robot = self.robot
        if self.moving:
            robot.update(q)
        else:
            robot.update_jacobians(q)
        robot.stack_frame_jacobians(self.frame_ids, self.J6)
        return self.J6

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """The stacked ``J`` (rows x nv) at ``q`` (validated), eq. (6): a new array."""
        J6 = self.update(q)
        if self._select is not None:
            out: np.ndarray = J6[self._select]
            return out
        T = self.T
        if self.moving:
            T = T.copy()
            for k in self.moving:
                R = self.task_rotation(k, q)
                T[self.slices[self.points[k].name], 6 * k : 6 * k + 6] = self._block(k, np.eye(3) if R is None else R)
        J: np.ndarray = T @ J6
        return J

    def active_points(self, q: np.ndarray) -> list[PointRows]:
        """Every point, always present (``alpha = 1``)."""
        J = self.jacobian(q)
        return [
            PointRows(p.name, 1.0, J[self.slices[p.name]], np.array(p.compliance), np.array(p.weight))
            for p in self.points
        ]

    def point_poses(self, q: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """``{name: (R_WP, p_WP)}``: each point's frame in the world at ``q`` [m]."""
        self.robot.update(q)
        return {p.name: self.robot.frame_pose(fid) for p, fid in zip(self.points, self.frame_ids, strict=True)}

    def point_displacements(self, q: np.ndarray, q_ref: np.ndarray) -> dict[str, np.ndarray]:
        """Each point's displacement from its pose at ``q_ref``, in its task frame at ``q_ref``.

        Translation rows: ``R_WT^T (p_WP(q) - p_WP(q_ref))`` [m]; rotation rows:
        ``R_WT^T log(R_WP(q) R_WP(q_ref)^T)`` [rad]; only the point's rows, in its order.
        """
        self.robot.update(q_ref)
        ref = []
        for k in range(len(self.points)):
            R = self.task_rotation(k, q_ref)
            ref.append((np.eye(3) if R is None else np.array(R), *self.robot.frame_pose(self.frame_ids[k])))
        now = self.point_poses(q)
        out = {}
        for p, (R_WT, R0, p0) in zip(self.points, ref, strict=True):
            R1, p1 = now[p.name]
            d6 = np.concatenate((R_WT.T @ (p1 - p0), R_WT.T @ pin.log3(R1 @ R0.T)))
            out[p.name] = d6[list(p.rows)]
        return out
