"""The multi-point compliance solver: eq. (7)-(16) of the paper, in every case, on plain arrays.

Given the concatenated Jacobian ``J`` (rows x m, eq. 6) of the actual and virtual end-points and the
desired block-diagonal compliance ``C*`` (rows x rows), find the joint compliance ``C_j`` (m x m)
whose task compliance ``J C_j J^T`` is ``C*``, or the closest to it in the weighted Frobenius norm
of eq. (11): under-constrained, square, over-constrained and singular.

The general path (:func:`solve_svd`) takes one SVD and no m x m inversion:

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
  definite or has ``cond_F(C_j) > 1 / (100 m eps)``; also where the points' stiffness and the
  self-motion's (``null_compliance``) span more than ``1 / (100 m eps)`` together, so that their
  sum may come out indefinite (:func:`~multipoint_ctrl.core.problem.mixed_stiffness_reason`: a ``J``
  1e-9 of an arm's against ``null_compliance = 0.1``), and where ``K_joint`` overflows.

Where ``J`` has full rank with a certified margin, :func:`solve` takes a closed form of
:mod:`~multipoint_ctrl.core.fast_paths` instead: the same solution to round-off.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import InputError
from . import validate as V
from .fast_paths import solve_fast
from .problem import Problem, mixed_stiffness_reason
from .solution import ComplianceSolution, ConstraintCase, classify, numerical_rank, spd_inverse, weighted_cost

__all__ = ["solve_joint_compliance", "solve", "solve_svd", "prepare", "ConstraintCase", "ComplianceSolution"]


def prepare(
    J: Any, C_des: Any, W: Any = None, *, null_compliance: Any = None, Z: Any = None, rank_tol: Any = None
) -> tuple[np.ndarray, Problem]:
    """``(J, problem)``: the arguments of :func:`solve_joint_compliance`, checked and converted."""
    J = V.matrix(J, "J")
    rows, m = J.shape
    if rows == 0 or m == 0:
        raise InputError(f"J: expected at least one row and one column, got shape {J.shape}")
    pb = Problem(C_des, W, null_compliance=null_compliance, Z=Z, rank_tol=rank_tol, rows=rows, m=m)
    return J, pb


def solve_joint_compliance(
    J: Any, C_des: Any, W: Any = None, *, null_compliance: Any = None, Z: Any = None, rank_tol: Any = None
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
        A :class:`~multipoint_ctrl.core.solution.ComplianceSolution`.
    """
    J, pb = prepare(J, C_des, W, null_compliance=null_compliance, Z=Z, rank_tol=rank_tol)
    sol = solve_fast(J, pb)  # solve(J, pb), one call fewer on this per-call path
    return sol if sol is not None else solve_svd(J, pb)


def solve(J: np.ndarray, pb: Problem) -> ComplianceSolution:
    """The exact solver on a checked ``J`` (finite, ``pb.rows`` x m): a certified fast path, else the SVD path.

    The default ``solver`` of ``MultiPointCompliance``.
    """
    sol = solve_fast(J, pb)
    return sol if sol is not None else solve_svd(J, pb)


def _mixed_reason(Cjb_inv: np.ndarray, null: tuple[float, float], p: int, m: int, s: np.ndarray) -> str | None:
    """:func:`~multipoint_ctrl.core.problem.mixed_stiffness_reason` of ``C_jb^-1`` and the self-motion's stiffness."""
    if p == m or p == 0:
        return None  # one part only: no sum of two scales
    lam = np.linalg.eigvalsh(0.5 * (Cjb_inv + Cjb_inv.T))
    return mixed_stiffness_reason((float(lam[0]), float(lam[-1])), null, m, float(s[0]))


def solve_svd(J: np.ndarray, pb: Problem) -> ComplianceSolution:
    """The general path, eq. (7)-(16) from one SVD: every case, every rank, ``W``, ``N`` and ``Z``.

    Args:
        J: the concatenated Jacobian (rows x m), finite.
        pb: the prepared problem (``pb.rows`` rows).
    """
    C, Wv, null, Zm = pb.C, pb.Wv, pb.null, pb.Zm
    rows, m = J.shape
    full_v = isinstance(null, np.ndarray)
    U, s, Vt = np.linalg.svd(J, full_matrices=full_v)
    p = numerical_rank(s, rows, m, pb.rank_tol)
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
        K_joint = spd_inverse(C_joint)
        if K_joint is None:
            reason = (
                "C_joint with the given Z is not positive definite to working precision (eq. 16 with "
                "a raw Z may be indefinite or singular)"
            )
    else:
        # C_jb^-1 from the inverse of ``core`` (C* in the reached directions): C_jb itself carries
        # cond(J)^2, core does not, so singularity is judged on core and the inverse stays accurate.
        core_inv = spd_inverse(core)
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
                n_inv = 1.0 / float(null)
                reason = _mixed_reason(Cjb_inv, (n_inv, n_inv), p, m, s)
                if reason is None:
                    K_joint = Vp_t.T @ Cjb_inv @ Vp_t - P * (1.0 / null)  # + (I - P) / null
                    K_joint.ravel()[:: m + 1] += 1.0 / null
        else:
            Vperp = Vt[p:].T  # m x (m - p)
            N_perp = Vperp.T @ null @ Vperp
            C_joint = C_joint + Vperp @ N_perp @ Vperp.T
            if Cjb_inv is not None:
                n_eig = np.linalg.eigvalsh(N_perp) if p < m else np.ones(1)
                reason = _mixed_reason(Cjb_inv, (1.0 / float(n_eig[-1]), 1.0 / float(n_eig[0])), p, m, s)
                if reason is None:
                    K_joint = Vp_t.T @ Cjb_inv @ Vp_t + Vperp @ np.linalg.inv(N_perp) @ Vperp.T
        if K_joint is not None:
            K_joint = 0.5 * (K_joint + K_joint.T)
    if K_joint is not None and not np.isfinite(K_joint).all():
        K_joint, reason = (
            None,
            (
                f"K_joint is not finite: it overflows floating point (J's largest singular value {s[0]:.3g}, "
                f"C*'s largest entry {np.abs(C).max():.3g}); check their units"
            ),
        )
    if p < min(rows, m):
        # the rank cut dropped singular values of J that may be far from zero (rank_tol): describe
        # the C_joint returned through the J given, not through its truncation J_a J_b
        C_achieved = J @ C_joint @ J.T
        C_achieved = 0.5 * (C_achieved + C_achieved.T)
        cost = weighted_cost(C, C_achieved, Wv)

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
