"""MultiPointCompliance: an arm and its compliance points -> J(q), C*, W -> the joint compliance.

It binds the points to its own copy of the arm (:mod:`~multipoint_ctrl.kinematics.sources`),
stacks each point's rows of the concatenated Jacobian (eq. 6) in the point's task frame, builds the
block-diagonal ``C*`` and the diagonal ``W`` from the points, prepares the J-independent part of the
problem once (:class:`~multipoint_ctrl.core.problem.Problem`) and solves eq. (14)-(16) at each
configuration. :meth:`MultiPointCompliance.stiffness` is the controllers' lean per-step ``K_j(q)``; with
:meth:`~MultiPointCompliance.mass_matrix` and :meth:`~MultiPointCompliance.gravity` it is the arm model a
control tick needs (:class:`~multipoint_ctrl.control.tick.ArmModel`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..core import validate as V
from ..core.blend import solve_blend
from ..core.fast_paths import StiffnessKernel, stiffness_kernel
from ..core.points import CompliancePoint
from ..core.problem import Problem
from ..core.solution import ComplianceSolution
from ..core.solver import solve as exact_solve
from ..errors import InputError, PointRowsNotice
from ..notices import notify
from .robot_model import RobotModel
from .sources import FRAME_PREFIX, BoundPointSource, BoundStaticPoints, PointSource, StaticPoints

__all__ = ["MultiPointCompliance", "DEFAULT_NULL_COMPLIANCE", "active_stiffness"]

#: Default compliance of the self-motion [rad/(N m)]: a joint-space stiffness of 10 N m/rad in
#: the directions no compliance point sees. It is invisible at every point (eq. 16) and only keeps
#: ``K_j`` finite where the arm is redundant for its points.
DEFAULT_NULL_COMPLIANCE = 0.1

_SAME: Any = object()
_F64 = np.dtype(np.float64)
#: Below this fraction of the arm's largest singular value (and of 1), a singular value of a point's
#: rows is structurally zero: such zeros come out at round-off (~1e-16) at every configuration, a
#: generic singular value at a random configuration is of the order of the links, and sqrt(eps)
#: lies far from both.
_STRUCTURAL_TOL = float(np.sqrt(np.finfo(float).eps))


def _tell_point_rows(robot: RobotModel, static: BoundStaticPoints) -> None:
    """A :class:`PointRowsNotice` for each point whose rows have less than full rank at every configuration.

    The rank of a point's rows is judged at three seeded configurations within the limits (the
    largest of the three: the generic rank); a point whose task frame is a callable is not
    judged (user code is not called when the problem is built). The cause named: no joint moves
    the point (its frame is fixed to the base), fewer joints than rows move it, or it lies on the
    axis of its own joint (at a joint's origin), which then turns it without moving it.
    """
    judged = [k for k, p in enumerate(static.points) if isinstance(p.task_frame, (str, np.ndarray))]
    if not judged:
        return
    lo, hi = robot.q_lower, robot.q_upper
    lo, hi = np.where(np.isfinite(lo), lo, -math.pi), np.where(np.isfinite(hi), hi, math.pi)
    rng = np.random.default_rng(0)
    rank = dict.fromkeys(judged, 0)
    moved = {k: np.zeros(static.points[k].n_rows, dtype=bool) for k in judged}
    on_axis = dict.fromkeys(judged, True)
    for _ in range(3):
        q = rng.uniform(lo, hi)
        J = static.jacobian(q)
        J6 = static.J6
        tol = _STRUCTURAL_TOL * max(1.0, float(np.linalg.norm(J, 2)))
        for k in judged:
            p = static.points[k]
            Ji = J[static.slices[p.name]]
            s = np.linalg.svd(Ji, compute_uv=False)
            rank[k] = max(rank[k], int(np.count_nonzero(s > tol)))
            moved[k] |= np.linalg.norm(Ji, axis=1) > tol
            joint = robot.model.frames[static.frame_ids[k]].parentJoint
            if joint > 0:
                col = J6[6 * k : 6 * k + 6, robot.model.joints[joint].idx_v]
                on_axis[k] &= bool(np.linalg.norm(col[:3]) <= tol < np.linalg.norm(col[3:]))
    model = robot.model
    for k in judged:
        p = static.points[k]
        if rank[k] == p.n_rows:
            continue
        joint = model.frames[static.frame_ids[k]].parentJoint
        before = [model.names[j] for j in model.supports[joint].tolist()[1:]] if joint > 0 else []
        if not before:
            cause = "no joint moves it: its frame is fixed to the base"
        elif on_axis[k] and any(r < 3 for r in p.rows):
            cause = (
                f"it lies on the axis of {before[-1]!r}, which turns it without moving it, so only the joints before "
                f"that one ({', '.join(map(repr, before[:-1])) or 'none'}) move its position"
            )
        elif len(before) < p.n_rows:
            cause = f"only {len(before)} joints move it ({', '.join(map(repr, before))}), fewer than its rows"
        else:
            cause = f"the joints that move it ({', '.join(map(repr, before))}) cannot move these rows independently"
        still = [p.row_names[i] for i in range(p.n_rows) if not moved[k][i]]
        if still:
            cause += f"; rows {', '.join(still)} never move"
        notify(
            __name__,
            PointRowsNotice,
            (robot.name, p.name, p.frame, tuple(p.offset.tolist()), p.rows),
            f"{robot.name}: point {p.name!r} (frame {p.frame!r}, offset {p.offset.tolist()}): its rows "
            f"{', '.join(p.row_names)} have rank {rank[k]} < {p.n_rows} at every configuration: {cause}. The "
            "problem is singular (or over-constrained) wherever the point is used, and its C* cannot be met: "
            "move the point off the joint (offset) or control fewer rows (axes)",
        )


class MultiPointCompliance:
    """Multi-point compliance of one arm: its compliance points and the solver settings.

    Args:
        robot: the arm (:class:`RobotModel`); it is copied, and each point is added to the copy as an
            operational frame named ``"mpc:<point name>"``.
        points: the compliance points, the actual end-point first by convention (the order of the
            rows of ``J``, ``C*`` and ``W``), and any point sources
            (:class:`~multipoint_ctrl.kinematics.sources.PointSource`, e.g.
            :class:`~multipoint_ctrl.kinematics.obstacle_points.ObstaclePoints`), which place their
            own points at every ``solve(q)``.
        null_compliance: self-motion compliance: positive scalar ``n`` or SPD m x m ``N``
            [rad/(N m)]; ``None`` with ``Z=None`` is the paper's particular solution ``Z = 0``.
        W: weighting matrix of eq. (11) (rows x rows, or its diagonal); default: the diagonal of
            the points' weights.
        Z: the paper's raw matrix of eq. (16), instead of ``null_compliance``.
        rank_tol: relative rank tolerance of the SVD (see ``solve_joint_compliance``).
        solver: None (the exact solver, eq. 7-16) or a callable ``(J, problem) -> ComplianceSolution``
            such as :class:`~multipoint_ctrl.core.continuous.ContinuousSolver`.

    ``points``, ``slices``, ``C_des``, ``W``, ``problem`` and ``jacobian(q)`` are the static points';
    ``solve(q)`` adds the rows of the point sources (``point_sources``) and blends over the fading
    ones (:mod:`~multipoint_ctrl.core.blend`).
    """

    def __init__(
        self,
        robot: RobotModel,
        points: Sequence[CompliancePoint | PointSource] | CompliancePoint,
        null_compliance: Any = DEFAULT_NULL_COMPLIANCE,
        W: Any = None,
        *,
        Z: Any = None,
        rank_tol: Any = None,
        solver: Any = None,
    ):
        if not isinstance(robot, RobotModel):
            raise InputError(f"robot: expected a RobotModel, got {type(robot).__name__}")
        if isinstance(points, (CompliancePoint, PointSource)):
            given: list[Any] = [points]
        elif isinstance(points, Sequence) and not isinstance(points, str):
            given = list(points)
        else:
            raise InputError(
                "points: expected a CompliancePoint or a sequence of CompliancePoints and point sources, "
                f"got {type(points).__name__}"
            )
        static: list[CompliancePoint] = []
        sources: list[PointSource] = []
        for i, p in enumerate(given):
            if isinstance(p, CompliancePoint):
                static.append(p)
            elif isinstance(p, PointSource):
                sources.append(p)
            else:
                raise InputError(
                    f"points[{i}]: expected a CompliancePoint or a point source (ObstaclePoints), "
                    f"got {type(p).__name__}"
                )
        if not static:
            raise InputError("points: expected at least one CompliancePoint, got none")
        if solver is not None and not callable(solver):
            raise InputError(
                "solver: expected None (the exact solver) or a callable (J, problem) -> ComplianceSolution "
                f"such as ContinuousSolver(), got {type(solver).__name__}"
            )
        V.distinct_names(
            [p.name for p in static] + [s.name for s in sources], "points", "names of points and point sources"
        )
        self.base_robot = robot.copy()
        self.robot = robot.copy()
        self.static = StaticPoints(static).bind(self.robot)
        self.points = self.static.points
        self.slices = self.static.slices
        self.n_rows = self.static.n_rows
        self.C_des = self.static.C_des
        self.problem = Problem(
            self.C_des,
            self.static.weights if W is None else W,
            null_compliance=null_compliance,
            Z=Z,
            rank_tol=rank_tol,
            m=robot.nv,
        )
        self.null_compliance = self.problem.null
        self.Z = self.problem.Zm
        self.rank_tol = self.problem.rank_tol
        self.solver = solver
        #: The bound point sources, in the order given.
        self.point_sources: tuple[BoundPointSource, ...] = tuple(s.bind(self.robot) for s in sources)
        self.kernel: StiffnessKernel | None = None
        if not self.point_sources and solver is None and not self.static.moving:
            self.kernel = stiffness_kernel(self.problem, self.static.T, self.robot.nv)
        self._q_shape = (self.robot.nq,)
        #: Held by every per-configuration call (the arm's Pinocchio data and the ``J6`` buffer are shared).
        self.lock = self.robot.lock
        with self.lock:
            _tell_point_rows(self.robot, self.static)

    # ------------------------------------------------------------------ properties
    @property
    def nq(self) -> int:
        """The number of joint positions."""
        return self.robot.nq

    @property
    def nv(self) -> int:
        """The number of joint velocities (the number of joints of a fixed-base arm)."""
        return self.robot.nv

    @property
    def effort_limits(self) -> np.ndarray:
        """The joints' torque limits [N m] (:attr:`RobotModel.effort_limits`: the URDF's, inf where it gives none)."""
        return self.robot.effort_limits

    def mass_matrix(self, q: Any) -> np.ndarray:
        """The joint-space inertia ``M(q)`` (nv x nv) [kg m^2] (:meth:`RobotModel.mass_matrix`)."""
        return self.robot.mass_matrix(q)

    def gravity(self, q: Any) -> np.ndarray:
        """The gravity torque ``g(q)`` (nv,) [N m] (:meth:`RobotModel.gravity`)."""
        return self.robot.gravity(q)

    @property
    def W(self) -> np.ndarray:
        """The weighting matrix of eq. (11) (rows x rows)."""
        return self.problem.W

    @property
    def point_names(self) -> list[str]:
        """The names of the static points, in the order of their rows."""
        return [p.name for p in self.points]

    def point(self, name: str) -> CompliancePoint:
        """The static point ``name``."""
        for p in self.points:
            if p.name == name:
                return p
        raise InputError(f"name: expected one of the points {self.point_names}, got {name!r}")

    def frame_name(self, point_name: str) -> str:
        """Name of the operational frame that carries a point in ``self.robot``."""
        self.point(point_name)
        return FRAME_PREFIX + point_name

    # ------------------------------------------------------------------ kinematics
    def task_rotations(self, q: Any) -> dict[str, np.ndarray]:
        """``R_WT`` of every point at ``q`` (identity for "world")."""
        q = self.robot.check_q(q)
        out = {}
        with self.lock:
            self.robot.update(q)
            for k, p in enumerate(self.points):
                R = self.static.task_rotation(k, q)
                out[p.name] = np.eye(3) if R is None else np.array(R)
        return out

    def jacobian(self, q: Any) -> np.ndarray:
        """The concatenated Jacobian ``J`` (rows x nv) of the static points at ``q``, eq. (6).

        Point ``i`` contributes ``S_i blockdiag(R_i, R_i) J_i`` where ``J_i`` is its
        ``LOCAL_WORLD_ALIGNED`` frame Jacobian, ``R_i = R_WT^T`` and ``S_i`` selects its rows.
        """
        q = self.robot.check_q(q)
        with self.lock:
            return self.static.jacobian(q)

    def point_poses(self, q: Any) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """``{name: (R_WP, p_WP)}``: each point's frame in world at ``q`` [m]."""
        q = self.robot.check_q(q)
        with self.lock:
            return self.static.point_poses(q)

    def point_displacements(self, q: Any, q_ref: Any) -> dict[str, np.ndarray]:
        """Each point's displacement from its pose at ``q_ref``, in its task frame at ``q_ref``.

        Translation rows: ``R_WT^T (p_WP(q) - p_WP(q_ref))`` [m]; rotation rows:
        ``R_WT^T log(R_WP(q) R_WP(q_ref)^T)`` [rad]; only the point's rows, in its order. To first
        order this is ``J(q_ref) (q - q_ref)`` restricted to the point.
        """
        q, q_ref = self.robot.check_q(q), self.robot.check_q(q_ref, "q_ref")
        with self.lock:
            return self.static.point_displacements(q, q_ref)

    # ------------------------------------------------------------------ solution
    def solve(self, q: Any) -> ComplianceSolution:
        """The joint compliance at ``q`` (eq. 14-16) for the points' ``C*`` and ``W``."""
        q = self.robot.check_q(q)
        with self.lock:
            return self._solve(q)

    def _solve(self, q: np.ndarray) -> ComplianceSolution:
        J = self.static.jacobian(q)
        solver = exact_solve if self.solver is None else self._checked_solver
        if not self.point_sources:
            sol: ComplianceSolution = solver(J, self.problem)
            return sol
        points = []
        for s in self.point_sources:
            points += list(s.active_points(q))
        first = self.point_sources[0]
        sol, info = solve_blend(
            J,
            self.problem,
            points,
            solver,
            blend=first.blend,
            max_fading=first.max_fading,
        )
        for s in self.point_sources:
            s.observe_blend(info)
        return sol

    def stiffness(self, q: Any) -> tuple[np.ndarray | None, str | None]:
        """``(K_joint, K_joint_reason)`` of :meth:`solve` at ``q``, without a ``ComplianceSolution``.

        The per-step path of the controllers. Where the problem allows it (static points whose task
        frames do not move with the arm, no custom ``solver``, no raw ``Z``; square, or
        under-constrained with a scalar ``null_compliance``, or over-constrained with a diagonal
        ``W``) and a Cholesky factorisation certifies that ``J(q)`` has full rank with a margin,
        ``K_joint`` comes from that factorisation (:class:`~multipoint_ctrl.core.fast_paths.StiffnessKernel`):
        the same matrix as ``solve(q).K_joint`` to the round-off of ``solve``'s own fast paths.
        Everywhere else (rank-deficient or ill-conditioned ``J``, a non-finite ``q``, any other
        set-up) this is ``solve(q)``'s ``K_joint`` and ``K_joint_reason``, and raises what
        ``solve(q)`` raises. The ``K_joint`` returned is finite or None (a ``solver`` that returns a
        non-finite one gives ``(None, "K_joint is not finite")``).
        """
        kernel = self.kernel
        if kernel is not None:
            if type(q) is not np.ndarray or q.dtype is not _F64 or q.shape != self._q_shape:
                q = self.robot.check_q(q)
            if math.isfinite(sum(q.tolist())):  # else solve(q) raises the validation error
                with self.lock:
                    K = kernel.evaluate(self.static.update(q))
                if K is not None:
                    return K, None
        sol = self.solve(q)
        K = sol.K_joint
        if K is not None and not np.isfinite(K).all():
            return None, "K_joint is not finite"
        return K, sol.K_joint_reason

    # ------------------------------------------------------------------ load
    @property
    def wrench_size(self) -> int:
        """The length of the static points' stacked world wrenches: 6 per point, in the order of the points."""
        return 6 * len(self.points)

    def loaded_gains(
        self, q: Any, wrenches: Any, start: tuple[Any, Any] | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
        """``(K, q*, bias, clipped)``: :func:`~multipoint_ctrl.kinematics.load.loaded_gains` at the desired ``q``."""
        from .load import loaded_gains

        return tuple(loaded_gains(self, q, wrenches, start=start))  # type: ignore[return-value]

    def point_wrenches_from_torque(self, q: Any, tau_ext: Any) -> np.ndarray:
        """The stacked world wrenches that explain ``tau_ext``.

        :func:`~multipoint_ctrl.kinematics.load.point_wrenches_from_torque` at ``q``.
        """
        from .load import point_wrenches_from_torque

        return point_wrenches_from_torque(self, q, tau_ext)

    def solve_jacobian(self, J: Any) -> ComplianceSolution:
        """The solution for a given concatenated Jacobian (already in the points' task frames).

        With point sources this is the static points' solution alone (their rows are ``J``).
        """
        J = V.matrix(J, "J", (self.n_rows, self.robot.nv))
        solver = exact_solve if self.solver is None else self._checked_solver
        with self.lock:
            sol: ComplianceSolution = solver(J, self.problem)
        return sol

    def _checked_solver(self, J: np.ndarray, problem: Problem) -> ComplianceSolution:
        """The custom ``solver``'s answer, checked to be a ComplianceSolution of the right size."""
        sol = self.solver(J, problem)
        m = J.shape[1]
        if not isinstance(sol, ComplianceSolution):
            raise InputError(
                f"solver: expected a callable that returns a ComplianceSolution, got {type(sol).__name__} "
                f"from {self.solver!r}"
            )
        K = sol.K_joint
        if K is not None and (not isinstance(K, np.ndarray) or K.shape != (m, m)):
            raise InputError(
                f"solver: expected a K_joint of shape ({m}, {m}) or None, got {type(K).__name__} "
                f"{np.shape(K)} from {self.solver!r}"
            )
        return sol

    def subset(self, names: Sequence[str] | str, *, null_compliance: Any = _SAME) -> MultiPointCompliance:
        """The same arm and settings with only the named static points, in the order given.

        Args:
            names: names of points of ``self.points``.
            null_compliance: the subset's self-motion compliance; default the same as ``self``'s.

        The weights, rank tolerance and solver are kept; a full matrix ``W`` is cut to the
        subset's rows. Point sources are not carried over.
        """
        if isinstance(names, str):
            names = [names]
        chosen = [self.point(n) for n in names]
        rows = np.concatenate([np.arange(self.n_rows)[self.slices[p.name]] for p in chosen])
        Wv = self.problem.Wv
        W = None if Wv is None else (Wv[rows] if Wv.ndim == 1 else Wv[np.ix_(rows, rows)])
        same = null_compliance is _SAME
        return MultiPointCompliance(
            self.base_robot,
            chosen,
            null_compliance=self.null_compliance if same else null_compliance,
            W=W,
            Z=self.Z if same else None,
            rank_tol=self.rank_tol,
            solver=self.solver,
        )

    def __repr__(self) -> str:
        pts = ", ".join(f"{p.name}@{p.frame}[{'/'.join(p.row_names)}]" for p in self.points)
        null = self.null_compliance if not isinstance(self.null_compliance, np.ndarray) else "matrix"
        return (
            f"MultiPointCompliance({self.robot.name!r}, m={self.nq}, rows={self.n_rows}, "
            f"points=[{pts}], null_compliance={null})"
        )


def active_stiffness(
    mp: MultiPointCompliance, end_point_name: str | None = None, null_compliance: Any = _SAME
) -> MultiPointCompliance:
    """Salisbury's active stiffness control (1980): ``mp`` with its end-point alone.

    With the end-point's ``l`` rows (``l < m``) the solver is in the under-constrained case and gives
    ``K_j = J_0^T C*_e^{-1} J_0 + (1/n)(I - P)`` (scalar null compliance ``n``): Salisbury's
    ``J^T K_e J`` plus a stiffness ``1/n`` of the self-motion, which ``J^T K_e J`` alone leaves
    unrestrained. The self-motion term does not change the statics of an end-point force
    (``J_0^T F`` lies in the row space of ``J_0``), so a virtual point's static displacement
    ``J_i C_j J_0^T F`` does not depend on it; it does change the dynamics.

    Args:
        mp: the multi-point controller whose baseline this is.
        end_point_name: the end-point; default the first point of ``mp`` (the convention).
        null_compliance: self-motion compliance [rad/(N m)]; default the same as ``mp``'s, or
            :data:`DEFAULT_NULL_COMPLIANCE` where ``mp`` has none (``Z = 0`` gives no ``K_j`` here);
            ``None`` is the paper's ``Z = 0``.

    Returns:
        ``mp.subset([end_point_name], null_compliance=...)``.
    """
    if not isinstance(mp, MultiPointCompliance):
        raise InputError(f"mp: expected a MultiPointCompliance, got {type(mp).__name__}")
    name = mp.points[0].name if end_point_name is None else end_point_name
    if null_compliance is _SAME:
        null_compliance = mp.null_compliance if mp.null_compliance is not None else DEFAULT_NULL_COMPLIANCE
    return mp.subset([name], null_compliance=null_compliance)
