"""The multi-point compliance solver: eq. (7)-(16) of the paper, numpy only.

Given the concatenated Jacobian ``J`` (rows x m, eq. 6) of the actual and virtual end-points and the
desired block-diagonal compliance ``C*`` (rows x rows), find the joint compliance ``C_j`` (m x m)
whose task compliance ``J C_j J^T`` is ``C*``, or the closest to it in the weighted Frobenius norm
of eq. (11), in every case: under-constrained, square, over-constrained and singular.

Method (one SVD, no pseudo-inverse computed twice, no m x m inversion on the usual paths):

* maximum rank decomposition (eq. 7) from ``J = U_p S_p V_p^T``: ``J_a = U_p S_p``, ``J_b = V_p^T``;
  the rank ``p`` counts singular values above ``rank_tol * s_max`` (default
  ``rank_tol = max(rows, m) * eps``, numpy's ``matrix_rank`` rule);
* eq. (14)-(15): ``C_jb = (W J_a)^# W C* W^T ((W J_a)^#)^T``. Where ``J`` has full row rank ``W J_a``
  is square and invertible and ``C_jb = S_p^-1 U_p^T C* U_p S_p^-1`` whatever ``W`` is; with
  ``W = I`` ``(J_a)^# = S_p^-1 U_p^T``; otherwise a QR factorisation of ``W J_a``;
* eq. (16): ``C_j = J_b^+ C_jb J_b^+T + [Z - P Z P^T]`` with ``J_b^+ = V_p`` and ``P = V_p V_p^T``.
  The null-space term is given either as

  - ``null_compliance`` ``n`` (scalar) or ``N`` (SPD m x m): ``Z = (I - P) N (I - P)``, an instance of
    eq. (16) that keeps ``C_j`` positive definite, so that
    ``K_j = V_p C_jb^-1 V_p^T + V_perp (V_perp^T N V_perp)^-1 V_perp^T`` (``(1/n)(I - P)`` for a scalar);
  - ``Z``: the paper's arbitrary matrix, taken as written; the bracket may make ``C_j`` indefinite, in
    which case ``K_joint`` is None and ``K_joint_reason`` says why;
  - neither: ``Z = 0``, the paper's particular solution, singular in the self-motion directions
    whenever ``p < m``.

  ``K_joint`` is None where ``C_j`` is singular to working precision: ``C*`` only semidefinite in
  the directions ``J`` reaches (judged on ``U_p^T C* U_p``, resp. ``Q^T W C* W^T Q``, so that an
  ill-conditioned ``J`` does not count), or with a raw ``Z`` a ``C_j`` that is not positive
  definite or has ``cond_F(C_j) > 1 / (100 m eps)``.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np

from ..errors import InputError, SingularWeightError
from . import validate as V

__all__ = ["ConstraintCase", "ComplianceSolution", "solve_joint_compliance", "classify"]

_EPS = float(np.finfo(float).eps)


class ConstraintCase(enum.StrEnum):
    """The cases of Fig. 2, decided by the rows, the joints and the rank ``p`` of ``J``."""

    UNDER_CONSTRAINED = "under-constrained"  # p = rows < m
    SQUARE = "square"  # p = rows = m
    OVER_CONSTRAINED = "over-constrained"  # p = m < rows
    SINGULAR = "singular"  # p < min(rows, m)


def classify(rows: int, m: int, rank: int) -> ConstraintCase:
    """The Fig. 2 case of a ``rows x m`` Jacobian of rank ``rank``."""
    if rank < min(rows, m):
        return ConstraintCase.SINGULAR
    if rows < m:
        return ConstraintCase.UNDER_CONSTRAINED
    if rows > m:
        return ConstraintCase.OVER_CONSTRAINED
    return ConstraintCase.SQUARE


class _Deferred:
    """A :class:`ComplianceSolution` field that a fast path computes on first access.

    A non-data descriptor: once computed (or when given to the constructor) the value is an ordinary
    instance attribute and the descriptor is no longer consulted. Class-level access raises
    AttributeError, so that the dataclass sees no default and the field stays required.
    """

    __slots__ = ("name",)

    def __set_name__(self, owner, name: str) -> None:
        self.name = name

    def __get__(self, obj, owner=None):
        if obj is None:
            raise AttributeError(self.name)
        rest = obj.__dict__.get("_rest")
        if rest is None:
            raise AttributeError(self.name)
        rest(obj.__dict__, self.name)
        return obj.__dict__[self.name]


_DEFERRED = ("C_joint", "C_achieved", "cost", "C_jb", "J_a", "J_b", "singular_values")


@dataclass(frozen=True, eq=False)
class ComplianceSolution:
    """The joint compliance that achieves a desired multi-point compliance, and how well it does.

    Attributes:
        C_joint: joint compliance ``C_j`` (m x m) [rad/(N m)], eq. (16).
        K_joint: its inverse, the joint stiffness ``K_j`` [N m/rad], or None where ``C_joint`` is
            singular or indefinite (``K_joint_reason`` says which).
        rank: ``p``, the rank of ``J``.
        case: the Fig. 2 case.
        C_achieved: ``J C_joint J^T`` (rows x rows), eq. (5).
        cost: ``G = ||W (C* - C_achieved) W^T||_F``, eq. (11)-(12).
        C_jb: ``J_b C_j J_b^T`` (p x p), eq. (9), (14).
        J_a, J_b: the maximum rank decomposition ``J = J_a J_b`` used (eq. 7): always the SVD's,
            ``J_a = U_p S_p``, ``J_b = V_p^T``.
        singular_values: all singular values of ``J``, largest first.
        K_joint_reason: None where ``K_joint`` exists, else why it does not.

    On the fast paths of the solver (full rank, see :func:`solve_joint_compliance`) only
    ``K_joint``, ``rank``, ``case`` and ``K_joint_reason`` are computed by the solve; ``C_joint``,
    ``C_achieved``, ``cost`` (from the same factorisation), and ``J_a``, ``J_b``, ``singular_values``,
    ``C_jb`` (from an SVD of ``J``, so that they are the general path's) are computed on first access
    and kept. They are the same quantities, to round-off, whichever path ran.
    """

    C_joint: np.ndarray = _Deferred()
    K_joint: np.ndarray | None
    rank: int
    case: ConstraintCase
    C_achieved: np.ndarray = _Deferred()
    cost: float = _Deferred()
    C_jb: np.ndarray = _Deferred()
    J_a: np.ndarray = _Deferred()
    J_b: np.ndarray = _Deferred()
    singular_values: np.ndarray = _Deferred()
    K_joint_reason: str | None = None

    @classmethod
    def _deferred(cls, K_joint, rank: int, case: ConstraintCase, reason: str | None, rest) -> ComplianceSolution:
        """A solution whose other fields ``rest(instance_dict, name)`` fills in on first access."""
        self = object.__new__(cls)
        self.__dict__.update(K_joint=K_joint, rank=rank, case=case, K_joint_reason=reason, _rest=rest)
        return self

    def __getstate__(self) -> dict:
        for name in _DEFERRED:
            getattr(self, name)
        return {k: v for k, v in self.__dict__.items() if k != "_rest"}

    @property
    def null_projector(self) -> np.ndarray:
        """``P = J_b^+ J_b`` (m x m): projector onto the row space of ``J``."""
        return self.J_b.T @ self.J_b

    def __repr__(self) -> str:
        m = self.C_joint.shape[0]
        return (
            f"ComplianceSolution(case={self.case.value!r}, rows={self.C_achieved.shape[0]}, m={m}, "
            f"rank={self.rank}, cost={self.cost:.3g}, K_joint={'None' if self.K_joint is None else 'ok'})"
        )


# --------------------------------------------------------------------------------------------
# validation


def _validate_W(W, rows: int) -> np.ndarray | None:
    """``W`` as a vector (diagonal) or a matrix; None for the identity."""
    if W is None:
        return None
    arr = V.as_float_array(W, "W")
    if arr.ndim == 1:
        arr = V.vector(arr, "W", rows)
        if np.any(arr == 0.0):
            raise SingularWeightError("W", f"zero diagonal entries at rows {np.flatnonzero(arr == 0).tolist()}")
        return arr
    arr = V.matrix(arr, "W", (rows, rows))
    if V.is_diagonal(arr):
        return _validate_W(np.diagonal(arr).copy(), rows)
    s = np.linalg.svd(arr, compute_uv=False)
    if s[-1] <= rows * np.finfo(float).eps * s[0]:
        raise SingularWeightError("W", f"condition number {s[0] / s[-1] if s[-1] > 0 else np.inf:.3g}")
    return arr


def _validate_null(null_compliance, Z, m: int):
    if null_compliance is not None and Z is not None:
        raise InputError("null_compliance, Z: expected at most one of them, got both")
    if null_compliance is not None:
        if np.ndim(null_compliance) == 0:
            return V.positive_scalar(null_compliance, "null_compliance"), None
        return V.symmetric_psd(null_compliance, "null_compliance", m, definite=True), None
    if Z is not None:
        Zm = V.matrix(Z, "Z", (m, m))
        V.check_symmetric(Zm, "Z")
        return None, Zm
    return None, None


def validate_inputs(J, C_des, W=None, null_compliance=None, Z=None, rank_tol=None):
    """Check and convert the arguments of :func:`solve_joint_compliance`; returns them as arrays."""
    J = V.matrix(J, "J")
    rows, m = J.shape
    if rows == 0 or m == 0:
        raise InputError(f"J: expected at least one row and one column, got shape {J.shape}")
    C = V.symmetric_psd(C_des, "C_des", rows, definite=False)
    Wv = _validate_W(W, rows)
    null, Zm = _validate_null(null_compliance, Z, m)
    if rank_tol is not None:
        rank_tol = V.positive_scalar(rank_tol, "rank_tol")
    return J, C, Wv, null, Zm, rank_tol


# --------------------------------------------------------------------------------------------
# solver


def solve_joint_compliance(J, C_des, W=None, *, null_compliance=None, Z=None, rank_tol=None) -> ComplianceSolution:
    """Joint compliance achieving the desired multi-point compliance, eq. (7)-(16).

    Args:
        J: concatenated Jacobian (rows x m), each point's rows in its task frame (eq. 6).
        C_des: desired concatenated compliance ``C*`` (rows x rows), symmetric positive
            semidefinite, block-diagonal in the usual use [m/N, rad/(N m)].
        W: weighting matrix of eq. (11): None (identity), a vector (its diagonal) or a nonsingular
            rows x rows matrix. It only changes the answer where ``J`` lacks full row rank.
        null_compliance: compliance of the self-motion [rad/(N m)]: a positive scalar ``n`` or an
            SPD m x m ``N``; adds ``(I - P) N (I - P)`` (eq. 16 with a Z that keeps ``C_j`` SPD).
        Z: the paper's arbitrary symmetric m x m matrix of eq. (16), added as ``Z - P Z P^T``.
        rank_tol: singular values below ``rank_tol * s_max`` count as zero; default
            ``max(rows, m) * eps``.

    Returns:
        A :class:`ComplianceSolution`.
    """
    J, C, Wv, null, Zm, rank_tol = validate_inputs(J, C_des, W, null_compliance, Z, rank_tol)
    return _solve(J, C, Wv, null, Zm, rank_tol)


def weighted_cost(C: np.ndarray, C_achieved: np.ndarray, Wv: np.ndarray | None) -> float:
    """``G = ||W (C* - C_achieved) W^T||_F`` of eq. (11)-(12); ``Wv``: None (identity), diagonal or matrix."""
    diff = C - C_achieved
    if Wv is None:
        return float(np.linalg.norm(diff))
    if Wv.ndim == 1:
        return float(np.linalg.norm(Wv[:, None] * diff * Wv[None, :]))
    return float(np.linalg.norm(Wv @ diff @ Wv.T))


def numerical_rank(s: np.ndarray, rows: int, m: int, rank_tol: float | None) -> int:
    """The number of singular values above ``rank_tol * s_max`` (default ``max(rows, m) * eps``)."""
    tol = (rank_tol if rank_tol is not None else max(rows, m) * np.finfo(float).eps) * (s[0] if s.size else 0.0)
    return int(np.count_nonzero(s > tol))


def _spd_inverse(A: np.ndarray) -> np.ndarray | None:
    """``A^-1`` of a symmetric positive definite ``A`` (Cholesky); None where ``A`` is singular to
    working precision: Cholesky fails, or ``||A||_F ||A^-1||_F > 1 / (100 n eps)`` (the tolerance
    of the definiteness checks of the inputs). Without the second test a semidefinite ``A`` whose
    round-off happens to leave a tiny positive pivot would give an "inverse" of size ~ 1/eps.
    """
    n = A.shape[0]
    if n == 0:
        return np.zeros((0, 0))
    try:
        L = np.linalg.cholesky(A)
    except np.linalg.LinAlgError:
        return None
    Linv = np.linalg.inv(L)
    A_inv = Linv.T @ Linv
    if np.sqrt(np.vdot(A, A) * np.vdot(A_inv, A_inv)) * (100.0 * n * np.finfo(float).eps) > 1.0:
        return None
    return A_inv


def _solve(J, C, Wv, null, Zm, rank_tol) -> ComplianceSolution:
    """The solver on validated arrays: a fast path where one applies, else the general SVD path."""
    sol = _solve_fast(J, _Problem(C, Wv, null, Zm, rank_tol))
    return sol if sol is not None else _solve_svd(J, C, Wv, null, Zm, rank_tol)


def _solve_problem(J, pb: _Problem) -> ComplianceSolution:
    """:func:`_solve` with the J-independent parts prepared once (``MultiPointCompliance``)."""
    sol = _solve_fast(J, pb)
    return sol if sol is not None else _solve_svd(J, pb.C, pb.Wv, pb.null, pb.Zm, pb.rank_tol)


def _solve_svd(J, C, Wv, null, Zm, rank_tol) -> ComplianceSolution:
    """The general path, eq. (7)-(16) from one SVD: every case, every rank, W, N and Z."""
    rows, m = J.shape
    full_v = null is not None and np.ndim(null) == 2
    U, s, Vt = np.linalg.svd(J, full_matrices=full_v)
    p = numerical_rank(s, rows, m, rank_tol)
    Up, sp, Vp_t = U[:, :p], s[:p], Vt[:p]

    J_a = Up * sp  # rows x p, eq. (7)
    if p == rows or Wv is None:
        # (W J_a)^# = S^-1 U^T: with full row rank W J_a is invertible and W cancels; with W = I
        # J_a has orthogonal columns of norms s.
        core = Up.T @ C @ Up  # C* in the directions J reaches; C_jb = S^-1 core S^-1
        C_jb = core / np.outer(sp, sp)
        R = None
    else:
        WJa = Wv[:, None] * J_a if Wv.ndim == 1 else Wv @ J_a
        WCW = (Wv[:, None] * C * Wv[None, :]) if Wv.ndim == 1 else Wv @ C @ Wv.T
        Q, R = np.linalg.qr(WJa)  # (W J_a)^# = R^-1 Q^T, eq. (15)
        core = Q.T @ WCW @ Q  # C_jb = R^-1 core R^-T
        X = np.linalg.solve(R, core)
        C_jb = np.linalg.solve(R, X.T).T
    C_jb = 0.5 * (C_jb + C_jb.T)

    C_joint = Vp_t.T @ C_jb @ Vp_t  # J_b^+ C_jb J_b^+T, eq. (16) with J_b^+ = V_p
    C_achieved = J_a @ C_jb @ J_a.T  # = J C_joint J^T, eq. (10)
    cost = weighted_cost(C, C_achieved, Wv)

    K_joint, reason = None, None
    if Zm is not None:
        P = Vp_t.T @ Vp_t
        C_joint = C_joint + Zm - P @ Zm @ P
        C_joint = 0.5 * (C_joint + C_joint.T)
        K_joint = _spd_inverse(C_joint)
        if K_joint is None:
            reason = (
                "C_joint with the given Z is not positive definite to working precision (eq. 16 with "
                "a raw Z may be indefinite or singular)"
            )
    else:
        # C_jb^-1 from the inverse of ``core`` (C* in the reached directions): C_jb itself carries
        # cond(J)^2, core does not, so singularity is judged on core and the inverse stays accurate.
        core_inv = _spd_inverse(core)
        if core_inv is None:
            Cjb_inv = None
            reason = "C_jb is singular: C_des is only semidefinite in the directions J reaches"
        else:
            Cjb_inv = core_inv * np.outer(sp, sp) if R is None else R.T @ core_inv @ R
        if null is None:
            if p < m and reason is None:
                reason = (
                    f"C_joint has rank {p} < m = {m}: the particular solution (Z = 0) is singular in "
                    "the self-motion directions; pass null_compliance"
                )
            elif Cjb_inv is not None:
                K_joint = Vp_t.T @ Cjb_inv @ Vp_t
        elif np.ndim(null) == 0:
            P = Vp_t.T @ Vp_t
            C_joint = C_joint - null * P  # + null (I - P), the identity added on the diagonal
            C_joint.ravel()[:: m + 1] += null
            if Cjb_inv is not None:
                K_joint = Vp_t.T @ Cjb_inv @ Vp_t - P * (1.0 / null)  # + (I - P) / null
                K_joint.ravel()[:: m + 1] += 1.0 / null
        else:
            Vperp = Vt[p:].T  # m x (m - p)
            N_perp = Vperp.T @ null @ Vperp
            C_joint = C_joint + Vperp @ N_perp @ Vperp.T
            if Cjb_inv is not None:
                K_joint = Vp_t.T @ Cjb_inv @ Vp_t + Vperp @ np.linalg.inv(N_perp) @ Vperp.T
        if K_joint is not None:
            K_joint = 0.5 * (K_joint + K_joint.T)

    return ComplianceSolution(
        C_joint=C_joint,
        K_joint=K_joint,
        rank=p,
        case=classify(rows, m, p),
        C_achieved=C_achieved,
        cost=cost,
        C_jb=C_jb,
        J_a=J_a,
        J_b=Vp_t,
        singular_values=s,
        K_joint_reason=reason,
    )


# --------------------------------------------------------------------------------------------
# fast paths: full rank by a factorisation cheaper than the SVD
#
# Where J has full rank the general path's answer has closed forms that need no SVD (W cancels where
# J has full row rank, eq. 14-15; ``P = I`` where J is square; ``N`` and ``Z`` only act in the
# self-motion, which a full-column-rank J does not have):
#
# * square (rows = m):      ``K_j = J^T C*^-1 J``,                  ``C_j = J^-1 C* J^-T``;
# * under-constrained:      ``K_j = J^T C*^-1 J + (I - P) / n``,     ``C_j = J^+ C* J^+T + n (I - P)``,
#   with ``G = J J^T``, ``J^+ = J^T G^-1``, ``P = J^T G^-1 J`` (scalar ``n``; ``n = None``: no K_j);
# * over-constrained:       ``K_j = H S^-1 H``,                      ``C_j = H^-1 S H^-1``,
#   with ``A = W J``, ``H = A^T A``, ``S = A^T W C* W^T A`` (``W`` None or diagonal).
#
# Each path is taken only where its own inverse certifies the rank the SVD would count, with a
# margin: ``kappa >= cond_2(J)`` from Frobenius norms of the matrix and its computed inverse
# (``||X||_F ||X^-1||_F >= cond_2(X)``), and ``kappa < min(limit, 0.5 / rank_tol)``. The computed
# inverse is backward stable (LU), so near a rank deficiency its norm is large and the path declines
# (and ``np.linalg.inv`` raises on an exactly singular pivot); far below ``1 / eps`` the estimate is
# accurate. The square path's error is that of one inverse (~ eps cond J); the other two go through
# normal equations (~ eps cond(J)^2), hence the smaller limit. ``K_joint`` is None on the general path
# where ``U_p^T C* U_p`` (resp. ``Q^T W C* W^T Q``) is singular to working precision: the fast paths
# require ``C*`` (resp. ``W C* W^T``) definite with a margin of 100 over that tolerance
# (``100 p^2 eps cond_2 < 0.01``), which decides the same, and leave the rest (semidefinite ``C*``,
# a raw ``Z``, a matrix ``N`` in the under-constrained case, a full matrix ``W`` in the
# over-constrained case) to the general path. ``rank`` and ``case`` therefore always agree with it.

#: Upper bound of ``cond_2(J)`` below which the square path (one LU inverse) is taken.
FAST_COND_SQUARE = 1e8
#: Upper bound of ``cond_2(J)`` below which the normal-equation paths (``J J^T``, ``(W J)^T W J``)
#: are taken: their error is ~ eps cond^2, at most ~ 2e-8 relative there.
FAST_COND_NORMAL = 1e4
_DEFINITE_MARGIN = 1e-2
_UNSET = object()
_REASON_Z0 = (
    "C_joint has rank {p} < m = {m}: the particular solution (Z = 0) is singular in the "
    "self-motion directions; pass null_compliance"
)


def _definite_factor(X: np.ndarray, p: int, inverse: bool):
    """``(F, diagonal, cond_2)`` with ``F^T F = X^-1`` (``inverse``) or ``X``, ``F`` a column (the
    diagonal of ``F``) where ``X`` is diagonal; None unless ``X`` is definite with the margin of the
    fast paths for a ``p x p`` core.
    """
    d = X.diagonal()
    if np.count_nonzero(X) == np.count_nonzero(d):
        dl = d.tolist()
        lo, hi = min(dl), max(dl)
        if not lo > 0.0:
            return None
        F, diagonal = (1.0 / np.sqrt(d) if inverse else np.sqrt(d))[:, None], True  # a column
    else:
        lam, Q = np.linalg.eigh(0.5 * (X + X.T))
        lo, hi = float(lam[0]), float(lam[-1])
        if not lo > 0.0:
            return None
        F, diagonal = (Q * (lam ** (-0.5 if inverse else 0.5))).T, False
    cond = hi / lo
    if not 100.0 * p * p * _EPS * cond < _DEFINITE_MARGIN:
        return None
    return F, diagonal, cond


class _Problem:
    """The J-independent inputs of a solve (validated) and what the fast paths derive from them,
    computed on first use: per call in ``solve_joint_compliance``, once per ``MultiPointCompliance``.
    """

    __slots__ = ("C", "Wv", "null", "Zm", "rank_tol", "_c_fac", "_d_fac", "_cond_W", "_limit")

    def __init__(self, C, Wv, null, Zm, rank_tol):
        self.C, self.Wv, self.null, self.Zm, self.rank_tol = C, Wv, null, Zm, rank_tol
        self._c_fac = self._d_fac = self._cond_W = _UNSET
        self._limit = None

    def c_factor(self):
        """``T`` with ``T^T T = C*^-1`` (row paths), or None."""
        if self._c_fac is _UNSET:
            self._c_fac = _definite_factor(self.C, self.C.shape[0], inverse=True)
        return self._c_fac

    def d_factor(self, m: int):
        """``F`` with ``F^T F = W C* W^T`` (over-constrained path; W None or diagonal), or None."""
        if self._d_fac is _UNSET:
            Wv, C = self.Wv, self.C
            D = C if Wv is None else Wv[:, None] * C * Wv[None, :]  # (diagonal where C is)
            self._d_fac = _definite_factor(D, m, inverse=False)
        return self._d_fac

    def cond_W(self) -> float:
        if self._cond_W is _UNSET:
            a = np.abs(self.Wv)
            self._cond_W = float(a.max() / a.min())
        return self._cond_W

    def limit(self, rows: int, m: int) -> float:
        """The fast paths' bound on ``cond_2(J)`` for ``rows x m`` (kept for the last shape)."""
        lim = self._limit
        if lim is None or lim[0] != rows or lim[1] != m:
            tol = self.rank_tol if self.rank_tol is not None else max(rows, m) * _EPS
            lim = self._limit = (rows, m, min(FAST_COND_SQUARE if rows == m else FAST_COND_NORMAL, 0.5 / tol))
        return lim[2]

    def prepare(self, rows: int, m: int) -> _Problem:
        """Compute now what the fast path for ``rows x m`` Jacobians needs (a controller's setup)."""
        self.limit(rows, m)
        if rows <= m:
            self.c_factor()
        elif self.Wv is None or self.Wv.ndim == 1:
            self.d_factor(m)
            if self.Wv is not None:
                self.cond_W()
        return self


def _times(F, diagonal: bool, A: np.ndarray) -> np.ndarray:
    return F * A if diagonal else F @ A


def _solve_fast(J, pb: _Problem) -> ComplianceSolution | None:
    """A fast-path solution, or None where the general path must decide."""
    if pb.Zm is not None:
        return None
    rows, m = J.shape
    if rows == m:
        return _fast_square(J, pb, pb.limit(rows, m))
    if rows < m:
        if pb.null is not None and np.ndim(pb.null) != 0:
            return None
        return _fast_under(J, pb, pb.limit(rows, m))
    if pb.Wv is not None and pb.Wv.ndim != 1:
        return None
    return _fast_over(J, pb, pb.limit(rows, m))


def _inverse(A: np.ndarray):
    """``(A^-1, ||A||_F ||A^-1||_F)``; None where LU meets an exactly singular pivot."""
    try:
        Ai = np.linalg.inv(A)
    except np.linalg.LinAlgError:
        return None
    return Ai, math.sqrt(float(np.vdot(A, A)) * float(np.vdot(Ai, Ai)))


def _fast_square(J, pb: _Problem, limit: float):
    fac = pb.c_factor()
    if fac is None:
        return None
    inv = _inverse(J)
    if inv is None or not inv[1] < limit:  # kappa_F(J) >= cond_2(J); NaN fails too
        return None
    T, diagonal, _ = fac
    Y = _times(T, diagonal, J)
    K = Y.T @ Y  # J^T C*^-1 J, symmetric by construction (one syrk)
    m = J.shape[1]
    return ComplianceSolution._deferred(K, m, ConstraintCase.SQUARE, None, _Rest(J, pb, m, "square", inv[0], None))


def _fast_under(J, pb: _Problem, limit: float):
    fac = pb.c_factor()
    if fac is None:
        return None
    rows, m = J.shape
    G = J @ J.T
    inv = _inverse(G)
    if inv is None or not inv[1] < limit * limit:  # kappa_F(G) >= cond_2(G) = cond_2(J)^2
        return None
    X = inv[0] @ J  # J^+T (rows x m)
    null = pb.null
    if null is None:
        K, reason = None, _REASON_Z0.format(p=rows, m=m)
    else:
        T, diagonal, _ = fac
        Y = _times(T, diagonal, J)
        K = Y.T @ Y
        K -= (J.T @ X) * (1.0 / null)  # - P / n
        K.ravel()[:: m + 1] += 1.0 / null  # + I / n
        K += K.T
        K *= 0.5
        reason = None
    return ComplianceSolution._deferred(
        K, rows, ConstraintCase.UNDER_CONSTRAINED, reason, _Rest(J, pb, rows, "under", X, None)
    )


def _fast_over(J, pb: _Problem, limit: float):
    rows, m = J.shape
    fac = pb.d_factor(m)
    if fac is None:
        return None
    F, diagonal, cond_D = fac
    Wv = pb.Wv
    A = J if Wv is None else Wv[:, None] * J
    B = _times(F, diagonal, A)  # B^T B = A^T W C* W^T A
    S = B.T @ B
    inv = _inverse(S)
    if Wv is not None:
        limit = limit / pb.cond_W()  # cond_2(J) <= cond_2(W) cond_2(W J)
    # cond_2(W J)^2 <= cond_2(S) cond_2(W C* W^T)
    if inv is None or not inv[1] * cond_D < limit * limit:
        return None
    H = A.T @ A
    K = H @ inv[0] @ H
    K += K.T
    K *= 0.5
    return ComplianceSolution._deferred(K, m, ConstraintCase.OVER_CONSTRAINED, None, _Rest(J, pb, m, "over", H, S))


class _Rest:
    """Fills in the deferred fields of a fast-path solution (see :class:`ComplianceSolution`)."""

    __slots__ = ("J", "pb", "p", "kind", "a", "b")

    def __init__(self, J, pb, p, kind, a, b):
        self.J, self.pb, self.p, self.kind, self.a, self.b = J, pb, p, kind, a, b

    def __call__(self, d: dict, name: str) -> None:
        if name == "C_joint":
            d["C_joint"] = self._c_joint()
        elif name in ("C_achieved", "cost"):
            J, C, Wv = self.J, self.pb.C, self.pb.Wv
            if self.kind == "square":  # J C_j J^T = (J J^-1) C* (J J^-1)^T: no cond(J)^2 from C_j
                E = J @ self.a
                C_ach = E @ C @ E.T
            elif self.kind == "under":  # with E = J J^+ = G G^-1: E C* E^T + n (I - E) G
                E = J @ self.a.T
                C_ach = E @ C @ E.T
                if self.pb.null is not None:
                    C_ach += self.pb.null * ((np.eye(E.shape[0]) - E) @ (J @ J.T))
            else:
                C_joint = d["C_joint"] if "C_joint" in d else self._fill(d, "C_joint")
                C_ach = J @ C_joint @ J.T  # eq. (5)
            C_ach = 0.5 * (C_ach + C_ach.T)
            R = C - C_ach
            if Wv is not None:
                R = Wv[:, None] * R * Wv[None, :] if Wv.ndim == 1 else Wv @ R @ Wv.T
            d["C_achieved"], d["cost"] = C_ach, float(np.linalg.norm(R))
        else:  # the SVD's decomposition, as on the general path
            U, s, Vt = np.linalg.svd(self.J, full_matrices=False)
            p = self.p
            J_b = Vt[:p]
            C_joint = d["C_joint"] if "C_joint" in d else self._fill(d, "C_joint")
            C_jb = J_b @ C_joint @ J_b.T  # eq. (9)
            d.update(singular_values=s, J_a=U[:, :p] * s[:p], J_b=J_b, C_jb=0.5 * (C_jb + C_jb.T))

    def _fill(self, d, name):
        self(d, name)
        return d[name]

    def _c_joint(self) -> np.ndarray:
        kind, C, null = self.kind, self.pb.C, self.pb.null
        if kind == "square":
            Ji = self.a
            Cj = Ji @ C @ Ji.T
        elif kind == "under":
            X = self.a  # J^+T
            Cj = X.T @ C @ X
            if null is not None:
                m = Cj.shape[0]
                Cj -= null * (self.J.T @ X)  # + n (I - P)
                Cj.ravel()[:: m + 1] += null
        else:
            H, S = self.a, self.b
            Hi = np.linalg.inv(H)
            Cj = Hi @ S @ Hi
        return 0.5 * (Cj + Cj.T)
