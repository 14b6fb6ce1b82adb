"""MultiPointCompliance: a robot and its compliance points -> J(q), C*, W -> joint compliance.

This is the framework-free core of the controller: it stacks each point's rows of the concatenated
Jacobian (eq. 6) in the point's task frame, builds the block-diagonal ``C*`` and the diagonal ``W``
from the points, solves eq. (14)-(16) at a configuration, and gives the torque law of eq. (19)
(written as a restoring law) and a modal damping design. The Drake LeafSystem in
``multipoint_ctrl.drake`` only turns ports into arrays and calls this.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import pinocchio as pin
import scipy.linalg
from scipy.linalg import blas as _blas
from scipy.linalg import lapack as _lapack

from ..core import validate as V
from ..core.points import CompliancePoint, check_rotation
from ..core.solver import _EPS, ComplianceSolution, _Problem, _solve_problem, _validate_null, _validate_W
from ..errors import InputError
from .robot_model import RobotModel

__all__ = [
    "MultiPointCompliance",
    "DEFAULT_NULL_COMPLIANCE",
    "active_stiffness",
]

_SAME = object()

#: Default compliance of the self-motion [rad/(N m)]: a joint-space stiffness of 10 N m/rad in
#: the directions no compliance point sees. It is invisible at every point (eq. 16) and only keeps
#: ``K_j`` finite where the arm is redundant for its points.
DEFAULT_NULL_COMPLIANCE = 0.1

_FRAME_PREFIX = "mpc:"


class MultiPointCompliance:
    """Multi-point compliance of one arm: its compliance points and the solver settings.

    Args:
        robot: the arm (:class:`RobotModel`); it is copied, and each point is added to the copy as an
            operational frame named ``"mpc:<point name>"``.
        points: the compliance points, the actual end-point first by convention (the order of the
            rows of ``J``, ``C*`` and ``W``).
        null_compliance: self-motion compliance: positive scalar ``n`` or SPD m x m ``N``
            [rad/(N m)]; ``None`` with ``Z=None`` is the paper's particular solution ``Z = 0``.
        W: weighting matrix of eq. (11) (rows x rows, or its diagonal); default: the diagonal of
            the points' weights.
        Z: the paper's raw matrix of eq. (16), instead of ``null_compliance``.
        rank_tol: relative rank tolerance of the SVD (see ``solve_joint_compliance``).
        solver: None (the exact solver, eq. 7-16) or a callable ``(J, C, W, null, Z, rank_tol) ->
            ComplianceSolution`` on validated arrays, e.g. ``continuous.ContinuousSolver()``.

    Point sources (issue 4): ``points`` may also hold point sources such as
    :class:`~multipoint_ctrl.obstacle_points.ObstaclePoints`, which place their own points at every
    ``solve(q)``. They are bound to the robot in ``point_sources``; ``points``, ``slices``, ``C_des``,
    ``W`` and ``jacobian(q)`` are the static points' only, and ``solve(q)`` delegates to
    :func:`~multipoint_ctrl.obstacle_points.solve_with_sources`.
    """

    def __init__(
        self,
        robot: RobotModel,
        points: Sequence[CompliancePoint],
        null_compliance=DEFAULT_NULL_COMPLIANCE,
        W=None,
        *,
        Z=None,
        rank_tol=None,
        solver=None,
    ):
        if not isinstance(robot, RobotModel):
            raise InputError(f"robot: expected a RobotModel, got {type(robot).__name__}")
        points = list(points) if not isinstance(points, CompliancePoint) else [points]
        points, sources = _split_point_sources(points)  # issue 4: ObstaclePoints & co. (bound at the end)
        if not points:
            raise InputError("points: expected at least one CompliancePoint, got none")
        for i, p in enumerate(points):
            if not isinstance(p, CompliancePoint):
                raise InputError(f"points[{i}]: expected a CompliancePoint, got {type(p).__name__}")
        V.distinct_names((p.name for p in points), "points", "point names")
        self.base_robot = robot.copy()
        self.robot = robot.copy()
        self.points = tuple(points)
        self._frame_ids = []
        for p in points:
            self.robot.frame_id(p.frame, argument=f"points[{p.name!r}].frame")
            self._frame_ids.append(self.robot.add_point_frame(_FRAME_PREFIX + p.name, p.frame, p.offset))
        self.slices: dict[str, slice] = {}
        start = 0
        for p in points:
            self.slices[p.name] = slice(start, start + p.n_rows)
            start += p.n_rows
        self.n_rows = start
        self.C_des = scipy.linalg.block_diag(*[p.compliance for p in points])
        self.C_des.setflags(write=False)
        self._W = _validate_W(np.concatenate([p.weight for p in points]) if W is None else W, self.n_rows)
        if self._W is not None and self._W.ndim == 1 and np.all(self._W == 1.0):
            self._W = None  # identity: the solver's fast path
        self.null_compliance, self.Z = _validate_null(null_compliance, Z, robot.nv)
        self.rank_tol = None if rank_tol is None else V.positive_scalar(rank_tol, "rank_tol")
        # fixed task rotations, resolved once
        self._fixed_R = [p.task_frame if isinstance(p.task_frame, np.ndarray) else None for p in points]
        self._prepare_per_step()  # issue 5: what solve(q) needs at every step, once
        self._init_extensions(sources, solver)  # issue 4 (see the end of this class)
        self._lean = _lean_stiffness(self)  # issue 5: the controller's per-step K_j(q)
        self._q_shape = (self.robot.nq,)

    # ------------------------------------------------------------------ properties
    @property
    def nq(self) -> int:
        return self.robot.nq

    @property
    def W(self) -> np.ndarray:
        """The weighting matrix of eq. (11) (rows x rows)."""
        if self._W is None:
            return np.eye(self.n_rows)
        return np.diag(self._W) if self._W.ndim == 1 else self._W.copy()

    @property
    def point_names(self) -> list[str]:
        return [p.name for p in self.points]

    def point(self, name: str) -> CompliancePoint:
        for p in self.points:
            if p.name == name:
                return p
        raise InputError(f"name: expected one of the points {self.point_names}, got {name!r}")

    def frame_name(self, point_name: str) -> str:
        """Name of the operational frame that carries a point in ``self.robot``."""
        self.point(point_name)
        return _FRAME_PREFIX + point_name

    # ------------------------------------------------------------------ kinematics
    def _update(self, q) -> np.ndarray:
        q = self.robot.check_q(q)
        self.robot.update(q)
        return q

    def _task_rotation(self, k: int, q: np.ndarray) -> np.ndarray | None:
        """``R_WT`` of point ``k`` at the last update; None for the world frame."""
        p = self.points[k]
        tf = p.task_frame
        if self._fixed_R[k] is not None:
            return self._fixed_R[k]
        if isinstance(tf, str):
            if tf == "world":
                return None
            return self.robot.data.oMf[self._frame_ids[k]].rotation
        return check_rotation(tf(q.copy()), f"points[{p.name!r}].task_frame(q)")

    def task_rotations(self, q) -> dict[str, np.ndarray]:
        """``R_WT`` of every point at ``q`` (identity for "world")."""
        q = self._update(q)
        out = {}
        for k, p in enumerate(self.points):
            R = self._task_rotation(k, q)
            out[p.name] = np.eye(3) if R is None else np.array(R)
        return out

    def jacobian(self, q) -> np.ndarray:
        """The concatenated Jacobian ``J`` (rows x nv) at ``q``, eq. (6).

        Point ``i`` contributes ``S_i blockdiag(R_i, R_i) J_i`` where ``J_i`` is its
        ``LOCAL_WORLD_ALIGNED`` frame Jacobian, ``R_i = R_WT^T`` and ``S_i`` selects its rows.
        """
        return self._jacobian_at(self.robot.check_q(q))

    def _prepare_per_step(self) -> None:
        """Precompute the per-step path of :meth:`jacobian` and :meth:`solve`.

        ``J = T [J_0; J_1; ...]``: the stacked 6-row frame Jacobians times one (rows x 6 n) matrix
        ``T = blockdiag(S_i blockdiag(R_i, R_i))``, fixed where every task frame is ("world" or a
        rotation), a row selection where all are "world". Points with a moving task frame ("local",
        a callable) get their block filled in at every step, after a full kinematics update; without
        them only the joint Jacobians are computed (no frame placements, see
        ``RobotModel.update_jacobians``). The solver's J-independent parts (``C*^-1``, ``W C* W^T``,
        their factors) are prepared once in a ``compliance._Problem``.
        """
        n = len(self.points)
        T = np.zeros((self.n_rows, 6 * n))
        moving = []
        for k, p in enumerate(self.points):
            R = self._fixed_R[k]
            if R is None and not (isinstance(p.task_frame, str) and p.task_frame == "world"):
                moving.append(k)
            block = np.zeros((6, 6))
            block[:3, :3] = block[3:, 3:] = np.eye(3) if R is None else np.asarray(R).T
            T[self.slices[p.name], 6 * k : 6 * k + 6] = block[list(p.rows)]
        self._J_map = T
        self._J_moving = tuple(moving)
        all_world = all(isinstance(p.task_frame, str) and p.task_frame == "world" for p in self.points)
        self._J_select = (
            np.concatenate([6 * k + np.asarray(p.rows, dtype=np.intp) for k, p in enumerate(self.points)])
            if all_world
            else None
        )
        self._J6 = np.empty((6 * n, self.robot.nv))  # the stacked frame Jacobians, overwritten per step
        self._J6_rows = [(slice(6 * k, 6 * k + 6), fid) for k, fid in enumerate(self._frame_ids)]
        self._problem = _Problem(self.C_des, self._W, self.null_compliance, self.Z, self.rank_tol).prepare(
            self.n_rows, self.robot.nv
        )

    def _jacobian_at(self, q: np.ndarray) -> np.ndarray:
        """``J(q)`` for a validated ``q`` (the per-step path of :meth:`solve`)."""
        if self._J_moving:
            self.robot.update(q)
        else:
            self.robot.update_jacobians(q)
        return self._jacobian(q)

    def _jacobian(self, q: np.ndarray) -> np.ndarray:
        """``J`` from the kinematics of the last update at ``q`` (see :meth:`_prepare_per_step`)."""
        robot = self.robot
        model, data, lwa, J6 = robot.model, robot.data, pin.LOCAL_WORLD_ALIGNED, self._J6
        for rows, fid in self._J6_rows:
            J6[rows] = pin.getFrameJacobian(model, data, fid, lwa)
        if self._J_select is not None:
            return J6[self._J_select]
        T = self._J_map
        if self._J_moving:
            T = T.copy()
            for k in self._J_moving:
                p = self.points[k]
                block = np.zeros((6, 6))
                block[:3, :3] = block[3:, 3:] = self._task_rotation(k, q).T
                T[self.slices[p.name], 6 * k : 6 * k + 6] = block[list(p.rows)]
        return T @ J6

    def point_poses(self, q) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """``{name: (R_WP, p_WP)}``: each point's frame in world at ``q`` [m]."""
        self._update(q)
        return {p.name: self.robot.frame_pose(fid) for p, fid in zip(self.points, self._frame_ids)}

    def point_displacements(self, q, q_ref) -> dict[str, np.ndarray]:
        """Each point's displacement from its pose at ``q_ref``, in its task frame at ``q_ref``.

        Translation rows: ``R_WT^T (p_WP(q) - p_WP(q_ref))`` [m]; rotation rows:
        ``R_WT^T log(R_WP(q) R_WP(q_ref)^T)`` [rad]; only the point's rows, in its order. To first
        order this is ``J(q_ref) (q - q_ref)`` restricted to the point.
        """
        q_ref = self._update(q_ref)
        ref = {}
        for k, p in enumerate(self.points):
            R = self._task_rotation(k, q_ref)
            ref[p.name] = (np.eye(3) if R is None else np.array(R), *self.robot.frame_pose(self._frame_ids[k]))
        now = self.point_poses(q)
        out = {}
        for p in self.points:
            R_WT, R0, p0 = ref[p.name]
            R1, p1 = now[p.name]
            d6 = np.concatenate((R_WT.T @ (p1 - p0), R_WT.T @ pin.log3(R1 @ R0.T)))
            out[p.name] = d6[list(p.rows)]
        return out

    # ------------------------------------------------------------------ solution
    def solve(self, q) -> ComplianceSolution:
        """The joint compliance at ``q`` (eq. 14-16) for the points' ``C*`` and ``W``."""
        if self._extended_solve is not None:  # issue 4: point sources present
            return self._extended_solve(q)
        J = self._jacobian_at(self.robot.check_q(q))  # built here: not validated again
        if self.solver is not None:  # issue 4: e.g. continuous.ContinuousSolver
            return self.solver(J, self.C_des, self._W, self.null_compliance, self.Z, self.rank_tol)
        return _solve_problem(J, self._problem)

    def stiffness(self, q) -> tuple[np.ndarray | None, str | None]:
        """``(K_joint, K_joint_reason)`` of :meth:`solve` at ``q``, without a ``ComplianceSolution``.

        The per-step path of the Drake controller. Where the problem allows it (static points whose
        task frames do not move with the arm, no custom ``solver``, no raw ``Z``; square, or
        under-constrained with a scalar ``null_compliance``, or over-constrained with a diagonal
        ``W``) and a Cholesky factorisation certifies that ``J(q)`` has full rank with a margin,
        ``K_joint`` comes from that factorisation (see :func:`_lean_stiffness`): the same matrix as
        ``solve(q).K_joint`` to the round-off of ``solve``'s own fast paths. Everywhere else
        (rank-deficient or ill-conditioned ``J``, a non-finite ``q``, any other set-up) this is
        ``solve(q)``'s ``K_joint`` and ``K_joint_reason``, and raises what ``solve(q)`` raises. The
        ``K_joint`` returned is finite or None (a ``solver`` that returns a non-finite one gives
        ``(None, "K_joint is not finite")``).
        """
        lean = self._lean
        if lean is not None:
            if type(q) is not np.ndarray or q.dtype is not _F64 or q.shape != self._q_shape:
                q = self.robot.check_q(q)
            if math.isfinite(sum(q.tolist())):  # else solve(q) raises the validation error
                K = lean(q)
                if K is not None:
                    return K, None
        sol = self.solve(q)
        K = sol.K_joint
        if K is not None and not np.isfinite(K).all():
            return None, "K_joint is not finite"
        return K, sol.K_joint_reason

    def solve_jacobian(self, J: np.ndarray) -> ComplianceSolution:
        """The solution for a given concatenated Jacobian (already in the points' task frames).

        With point sources this is the static points' solution alone (their rows are ``J``).
        """
        J = V.matrix(J, "J", (self.n_rows, self.robot.nv))
        if self.solver is not None:  # issue 4: e.g. continuous.ContinuousSolver
            return self.solver(J, self.C_des, self._W, self.null_compliance, self.Z, self.rank_tol)
        return _solve_problem(J, self._problem)

    # ------------------------------------------------------------------ issue 4: point sources, solver
    def _init_extensions(self, sources, solver) -> None:
        """Bind point sources (e.g. :class:`~multipoint_ctrl.obstacle_points.ObstaclePoints`) to the
        robot and check ``solver``. Without either, ``solve`` is the static path, unchanged.
        """
        if solver is not None and not callable(solver):
            raise InputError(
                f"solver: expected None (the exact solver) or a callable (J, C, W, null, Z, rank_tol) "
                f"-> ComplianceSolution such as continuous.ContinuousSolver(), got {type(solver).__name__}"
            )
        self.solver = solver
        V.distinct_names(
            [p.name for p in self.points] + [s.name for s in sources], "points", "names of points and point sources"
        )
        #: The bound point sources (``ObstaclePointSource``), in the order given.
        self.point_sources = tuple(s.bind(self.robot) for s in sources)
        self._extended_solve = None
        if self.point_sources:
            from .obstacle_points import solve_with_sources

            def extended(q):
                q = self.robot.check_q(q)
                return solve_with_sources(
                    self.point_sources,
                    q,
                    self.jacobian(q),
                    self.C_des,
                    self._W,
                    self.null_compliance,
                    self.Z,
                    self.rank_tol,
                    self.solver,
                )

            self._extended_solve = extended

    def subset(self, names: Sequence[str], *, null_compliance: Any = _SAME) -> MultiPointCompliance:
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
        W = None
        if self._W is not None:
            W = self._W[rows] if self._W.ndim == 1 else self._W[np.ix_(rows, rows)]
        null = self.null_compliance if null_compliance is _SAME else null_compliance
        return MultiPointCompliance(self.base_robot, chosen, null_compliance=null, W=W,
                                    Z=self.Z if null_compliance is _SAME else None,
                                    rank_tol=self.rank_tol, solver=self.solver)

    def __repr__(self) -> str:
        pts = ", ".join(f"{p.name}@{p.frame}[{'/'.join(p.row_names)}]" for p in self.points)
        return (
            f"MultiPointCompliance({self.robot.name!r}, m={self.nq}, rows={self.n_rows}, "
            f"points=[{pts}], null_compliance={self.null_compliance if np.ndim(self.null_compliance) == 0 else 'matrix'})"
        )


# ---------------------------------------------------------------------- issue 5: lean per-step stiffness


_F64 = np.dtype(np.float64)
_nrm2 = _blas.dnrm2  # ||x||_2 of a 1-D array, a Python float (a third of np.vdot's call overhead)


def _lean_stiffness(mp: MultiPointCompliance):
    """``K_j(q)`` from one Cholesky factorisation, certified full rank: :meth:`MultiPointCompliance.stiffness`.

    With ``J = T J6`` (``J6`` the stacked frame Jacobians, ``T`` fixed) and the factors of
    ``compliance._Problem`` (``F^T F = C*^-1``, resp. ``F^T F = W C* W^T``), every matrix below is
    one product of a precomputed map with ``J6``:

    * square:           ``Y = F J``: ``K = Y^T Y`` (``= J^T C*^-1 J``), Cholesky of ``K``;
    * under-constrained (scalar ``n``): ``Y = F J``, ``G = J J^T = R^T R``, ``Z = R^-T J``:
      ``K = Y^T Y - Z^T Z / n + I / n`` (``Z^T Z = P``);
    * over-constrained (``W`` None or diagonal): ``A = W J``, ``B = F A``, ``S = B^T B = R^T R``,
      ``Z = R^-T A^T A``: ``K = Z^T Z`` (``= H S^-1 H``).

    These are ``compliance``'s fast-path formulas. Every product ``X^T X`` is one ``syrk``, so ``K``
    is exactly symmetric.

    Certificate (the rank the general path's SVD counts, with the fast paths' margin): for the
    Gram matrix ``Ghat = fl(X^T X)`` (X is r x k) and its computed Cholesky factor ``R``,
    ``R^T R = X^T X + E`` with ``||E||_2 <= delta ||X||_F^2``, ``delta = 2 (r + k + 1) eps`` (the
    product's error ``gamma_r ||X||_F^2`` plus Cholesky's ``gamma_{k+1} ||R||_F^2``, Higham
    Thm 10.3, with a factor 2 for second-order terms). With ``kappa = ||X||_F ||R^-1||_F``
    (BLAS ``dnrm2``; ``R^-1`` from LAPACK ``dtrtri``, accurate to ``~ k eps cond(R)``, negligible
    here):
    ``sigma_min(X)^2 >= 1 / ||R^-1||_F^2 - delta ||X||_F^2``, so ``cond_2(X) <= kappa /
    sqrt(1 - delta kappa^2) <= 1.2 kappa`` wherever ``delta kappa^2 <= 1/4``. Then ``cond_2(J) <=
    sqrt(cond_2(C*)) cond_2(Y)`` (square), ``cond_2(J) <= cond_2(W) sqrt(cond_2(W C* W^T))
    cond_2(B)`` (over-constrained), and ``X = J^T`` directly (under-constrained); the path is taken
    only where that bound is below the fast paths' limit (``compliance._Problem.limit``), else
    ``stiffness`` calls ``solve``. NaN or inf anywhere makes ``kappa`` NaN or inf, which fails the
    test.

    Returns a function ``q -> K_j(q) or None`` (``q`` a finite float vector of the right shape;
    None: not certified), with attributes ``kind`` ("square", "under", "over"), ``map`` and
    ``kappa2_max``; or None where ``stiffness`` is ``solve`` alone. A closure over its constants:
    the per-step path looks up no attributes.
    """
    if mp.point_sources or mp.solver is not None or mp._J_moving or mp.Z is not None:
        return None
    rows, m = mp.n_rows, mp.robot.nv
    pb, T, Wv, null = mp._problem, mp._J_map, mp._W, mp.null_compliance
    limit = pb.limit(rows, m)
    if rows == m:
        fac = pb.c_factor()
        if fac is None:
            return None
        F, diagonal, cond_c = fac
        maps = [F * T if diagonal else F @ T]  # Y
        r, k = rows, m
        cond_bound = limit / (1.2 * math.sqrt(cond_c))
        kind = "square"
    elif rows < m:
        if null is None or np.ndim(null) != 0:
            return None
        fac = pb.c_factor()
        if fac is None:
            return None
        F, diagonal, _ = fac
        maps = [T, F * T if diagonal else F @ T]  # J; Y
        r, k = m, rows
        cond_bound = limit / 1.2
        kind = "under"
    else:
        if Wv is not None and Wv.ndim != 1:
            return None
        fac = pb.d_factor(m)
        if fac is None:
            return None
        F, diagonal, cond_d = fac
        WT = T if Wv is None else Wv[:, None] * T
        maps = [WT, F * WT if diagonal else F @ WT]  # A; B
        r, k = rows, m
        cond_W = 1.0 if Wv is None else pb.cond_W()
        cond_bound = limit / (1.2 * cond_W * math.sqrt(cond_d))
        kind = "over"
    delta = 2.0 * (r + k + 1) * _EPS
    kappa2_max = min(cond_bound * cond_bound, 0.25 / delta)
    Tmap = np.ascontiguousarray(np.vstack(maps))
    n_inv = None if kind != "under" else 1.0 / float(null)
    eye_n = None if kind != "under" else np.eye(m) * n_inv
    robot, J6, J6_rows = mp.robot, mp._J6, tuple(mp._J6_rows)
    update = robot.update_jacobians
    get, lwa = pin.getFrameJacobian, pin.LOCAL_WORLD_ALIGNED
    dpotrf, dtrtri, nrm2 = _lapack.dpotrf, _lapack.dtrtri, _nrm2

    def lean(q):
        update(q)
        model, data = robot.model, robot.data  # (add_point_frame makes a new Data)
        for rows_k, fid in J6_rows:
            J6[rows_k] = get(model, data, fid, lwa)
        M = Tmap @ J6
        if kind == "square":
            K = G = M.T @ M
            norm_X = nrm2(M.ravel())  # ||Y||_F: tr(G) = ||Y||_F^2
        else:
            X, Y = M[:rows], M[rows:]  # J, F J (under) or A, B (over)
            if kind == "under":
                G, norm_X = X @ X.T, nrm2(X.ravel())  # Gram of J^T
            else:
                G, norm_X = Y.T @ Y, nrm2(Y.ravel())  # Gram of B
        R, info = dpotrf(G)
        if info:
            return None
        Ri, info = dtrtri(R)
        if info:
            return None
        kappa = norm_X * nrm2(Ri.ravel("K"))  # ||X||_F ||R^-1||_F
        if not kappa * kappa < kappa2_max:  # NaN fails too
            return None
        if kind == "square":
            return K
        if kind == "under":
            Z = Ri.T @ X  # R^-T J
            K = Y.T @ Y
            K -= (Z.T @ Z) * n_inv  # - P / n
            K += eye_n  # + I / n
            return K
        Z = Ri.T @ (X.T @ X)  # R^-T H
        return Z.T @ Z

    lean.kind, lean.map, lean.kappa2_max = kind, Tmap, kappa2_max
    return lean


# ---------------------------------------------------------------------- issue 4: point sources


def _split_point_sources(points: list) -> tuple[list, list]:
    """``(compliance points, point sources)``: a point source is an object with a true
    ``is_point_source`` attribute and a ``bind(robot)`` method (``obstacle_points.ObstaclePoints``);
    anything else must be a :class:`CompliancePoint` (checked here, with the caller's index).
    """
    static, sources = [], []
    for i, p in enumerate(points):
        if getattr(p, "is_point_source", False) is True and callable(getattr(p, "bind", None)):
            sources.append(p)
        elif isinstance(p, CompliancePoint):
            static.append(p)
        else:
            raise InputError(
                f"points[{i}]: expected a CompliancePoint or a point source (ObstaclePoints), got {type(p).__name__}"
            )
    return static, sources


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
