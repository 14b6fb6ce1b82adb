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
from dataclasses import dataclass, field

import numpy as np

from . import _validate as V
from .errors import InputError, SingularWeightError

__all__ = ["ConstraintCase", "ComplianceSolution", "solve_joint_compliance", "classify"]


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
        J_a, J_b: the maximum rank decomposition ``J = J_a J_b`` used (eq. 7).
        singular_values: all singular values of ``J``, largest first.
        K_joint_reason: None where ``K_joint`` exists, else why it does not.
    """

    C_joint: np.ndarray
    K_joint: np.ndarray | None
    rank: int
    case: ConstraintCase
    C_achieved: np.ndarray
    cost: float
    C_jb: np.ndarray = field(repr=False)
    J_a: np.ndarray = field(repr=False)
    J_b: np.ndarray = field(repr=False)
    singular_values: np.ndarray = field(repr=False)
    K_joint_reason: str | None = None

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


def solve_joint_compliance(
    J, C_des, W=None, *, null_compliance=None, Z=None, rank_tol=None
) -> ComplianceSolution:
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


def _spd_inverse(A: np.ndarray) -> np.ndarray | None:
    """``A^-1`` of a symmetric positive definite ``A`` (Cholesky); None where ``A`` is singular to
    working precision: Cholesky fails, or ``||A||_F ||A^-1||_F > 1 / (100 n eps)`` (the tolerance
    of the definiteness checks of the inputs). Without the second test a semidefinite ``A`` whose
    round-off happens to leave a tiny positive pivot would give an "inverse" of size ~ 1/eps."""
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
    """The solver on validated arrays (the per-step path of the controller)."""
    rows, m = J.shape
    full_v = null is not None and np.ndim(null) == 2
    U, s, Vt = np.linalg.svd(J, full_matrices=full_v)
    tol = (rank_tol if rank_tol is not None else max(rows, m) * np.finfo(float).eps) * (s[0] if s.size else 0.0)
    p = int(np.count_nonzero(s > tol))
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
    if Wv is None:
        cost = float(np.linalg.norm(C - C_achieved))
    elif Wv.ndim == 1:
        cost = float(np.linalg.norm(Wv[:, None] * (C - C_achieved) * Wv[None, :]))
    else:
        cost = float(np.linalg.norm(Wv @ (C - C_achieved) @ Wv.T))

    K_joint, reason = None, None
    if Zm is not None:
        P = Vp_t.T @ Vp_t
        C_joint = C_joint + Zm - P @ Zm @ P
        C_joint = 0.5 * (C_joint + C_joint.T)
        K_joint = _spd_inverse(C_joint)
        if K_joint is None:
            reason = ("C_joint with the given Z is not positive definite to working precision (eq. 16 with "
                      "a raw Z may be indefinite or singular)")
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
            C_joint = C_joint + null * (np.eye(m) - P)
            if Cjb_inv is not None:
                K_joint = Vp_t.T @ Cjb_inv @ Vp_t + (np.eye(m) - P) / null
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
