"""Certified closed forms of the solution where ``J`` has full rank: cheaper than the SVD, same answer.

Where ``J`` has full rank the general path's answer (:mod:`~multipoint_ctrl.core.solver`) has closed
forms that need no SVD (``W`` cancels where ``J`` has full row rank, eq. 14-15; ``P = I`` where
``J`` is square; ``N`` and ``Z`` only act in the self-motion, which a full-column-rank ``J`` lacks):

* square (rows = m):      ``K_j = J^T C*^-1 J``,                  ``C_j = J^-1 C* J^-T``;
* under-constrained:      ``K_j = J^T C*^-1 J + (I - P) / n``,     ``C_j = J^+ C* J^+T + n (I - P)``,
  with ``G = J J^T``, ``J^+ = J^T G^-1``, ``P = J^T G^-1 J`` (scalar ``n``; ``n = None``: no K_j);
* over-constrained:       ``K_j = H S^-1 H``,                      ``C_j = H^-1 S H^-1``,
  with ``A = W J``, ``H = A^T A``, ``S = A^T W C* W^T A`` (``W`` None or diagonal).

**Certificate.** Each path is taken only where its own factorisation certifies the rank the SVD
would count, with a margin: ``kappa >= cond_2(J)`` and ``kappa < Problem.fast_limit``. Two forms:

* :func:`solve_fast` (a solve): ``kappa`` from Frobenius norms of the matrix and its computed LU
  inverse (``||X||_F ||X^-1||_F >= cond_2(X)``). The inverse is backward stable, so near a rank
  deficiency its norm is large and the path declines (``np.linalg.inv`` raises on an exactly
  singular pivot). The square path's error is that of one inverse (~ eps cond J); the other two go
  through normal equations (~ eps cond(J)^2), hence the smaller limit.
* :class:`StiffnessKernel` (a controller's per-step ``K_j``): one Cholesky factorisation of a Gram
  matrix ``Ghat = fl(X^T X)`` (X is r x k) with factor ``R``: ``R^T R = X^T X + E`` with
  ``||E||_2 <= delta ||X||_F^2``, ``delta = 2 (r + k + 1) eps`` (the product's error
  ``gamma_r ||X||_F^2`` plus Cholesky's ``gamma_{k+1} ||R||_F^2``, Higham Thm 10.3, with a factor 2
  for second-order terms). With ``kappa = ||X||_F ||R^-1||_F`` (BLAS ``dnrm2``; ``R^-1`` from LAPACK
  ``dtrtri``), ``sigma_min(X)^2 >= 1 / ||R^-1||_F^2 - delta ||X||_F^2``, so ``cond_2(X) <= kappa /
  sqrt(1 - delta kappa^2) <= 1.2 kappa`` wherever ``delta kappa^2 <= 1/4``. Then ``cond_2(J) <=
  sqrt(cond_2(C*)) cond_2(Y)`` (square, ``Y = F J``), ``cond_2(J) <= cond_2(W) sqrt(cond_2(W C* W^T))
  cond_2(B)`` (over-constrained, ``B = F W J``), and ``X = J^T`` directly (under-constrained).

``K_joint`` is None on the general path where ``U_p^T C* U_p`` (resp. ``Q^T W C* W^T Q``) is
singular to working precision: the fast paths require ``C*`` (resp. ``W C* W^T``) definite with a
margin over that tolerance (:data:`~multipoint_ctrl.core.problem.DEFINITE_MARGIN`), which decides
the same, and leave the rest (semidefinite ``C*``, a raw ``Z``, a matrix ``N`` in the
under-constrained case, a full matrix ``W`` in the over-constrained case) to the general path.
``rank`` and ``case`` therefore always agree with it. NaN or inf anywhere fails every certificate,
and so does an overflowing ``K_j``. The under-constrained path also needs the points' part of
``K_j`` and ``1/n`` close enough in scale for their sum (``mixed_stiffness_reason``, with the same
margin), bounding the former by ``sigma_min(J)^2 / lambda_max(C*)`` and ``||F J||_F^2``.

This is the only module that calls BLAS and LAPACK directly.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .problem import DEFINITE_MARGIN, Factor, Problem
from .solution import ComplianceSolution, ConstraintCase

__all__ = ["solve_fast", "StiffnessKernel", "stiffness_kernel", "REASON_NO_NULL"]

_EPS = float(np.finfo(float).eps)

#: Why the particular solution (``Z = 0``) has no stiffness where the arm is redundant.
REASON_NO_NULL = (
    "C_joint has rank {p} < m = {m}: the particular solution (Z = 0) is singular in the "
    "self-motion directions; pass null_compliance"
)


def solve_fast(J: np.ndarray, pb: Problem) -> ComplianceSolution | None:
    """A fast-path solution of ``J`` (finite, rows x m) and ``pb``, or None where the general path must decide."""
    if pb.Zm is not None:
        return None
    rows, m = J.shape
    limit = pb.fast_limit(rows, m)
    if rows == m:
        return _square(J, pb, limit)
    if rows < m:
        if isinstance(pb.null, np.ndarray):
            return None
        return _under(J, pb, limit)
    if pb.Wv is not None and pb.Wv.ndim != 1:
        return None
    return _over(J, pb, limit)


def _inverse(A: np.ndarray) -> tuple[np.ndarray, float] | None:
    """``(A^-1, ||A||_F ||A^-1||_F)``; None where LU meets an exactly singular pivot."""
    try:
        Ai = np.linalg.inv(A)
    except np.linalg.LinAlgError:
        return None
    return Ai, math.sqrt(float(np.vdot(A, A)) * float(np.vdot(Ai, Ai)))


def _square(J: np.ndarray, pb: Problem, limit: float) -> ComplianceSolution | None:
    fac = pb.c_factor
    if fac is None:
        return None
    inv = _inverse(J)
    if inv is None or not inv[1] < limit:  # kappa_F(J) >= cond_2(J); NaN fails too
        return None
    Y = fac.F * J if fac.diagonal else fac.F @ J  # F J (fac.times, inlined on this per-call path)
    K = Y.T @ Y  # J^T C*^-1 J, symmetric by construction (one syrk)
    if not math.isfinite(K.sum()):  # overflow: the general path says why
        return None
    m = J.shape[1]
    return ComplianceSolution.deferred(K, m, ConstraintCase.SQUARE, None, _Rest(J, pb, m, "square", inv[0], None))


def _under(J: np.ndarray, pb: Problem, limit: float) -> ComplianceSolution | None:
    fac = pb.c_factor
    if fac is None:
        return None
    rows, m = J.shape
    G = J @ J.T
    inv = _inverse(G)
    if inv is None or not inv[1] < limit * limit:  # kappa_F(G) >= cond_2(G) = cond_2(J)^2
        return None
    X = inv[0] @ J  # J^+T (rows x m)
    null = pb.null
    K: np.ndarray | None
    if null is None:
        K, reason = None, REASON_NO_NULL.format(p=rows, m=m)
    else:
        n_inv = 1.0 / float(null)  # a scalar here (solve_fast declines a matrix N)
        Y = fac.times(J)
        K = Y.T @ Y
        # K's spectrum: the points' part within [sigma_min(J)^2 / c_max, ||Y||_F^2], and 1/n; where the
        # spread is too wide for the sum below (mixed_stiffness_reason), the general path decides
        Gi = inv[0]
        lo = min(1.0 / (math.sqrt(float(np.vdot(Gi, Gi))) * pb.c_max), n_inv)
        hi = max(float(np.vdot(Y, Y)), n_inv)
        if not hi * (100.0 * m * _EPS) < lo * DEFINITE_MARGIN:  # NaN and overflow fail too
            return None
        K -= (J.T @ X) * n_inv  # - P / n
        K.ravel()[:: m + 1] += n_inv  # + I / n
        K += K.T
        K *= 0.5
        reason = None
    return ComplianceSolution.deferred(
        K, rows, ConstraintCase.UNDER_CONSTRAINED, reason, _Rest(J, pb, rows, "under", X, None)
    )


def _over(J: np.ndarray, pb: Problem, limit: float) -> ComplianceSolution | None:
    rows, m = J.shape
    fac = pb.d_factor(m)
    if fac is None:
        return None
    Wv = pb.Wv
    A = J if Wv is None else Wv[:, None] * J
    B = fac.times(A)  # B^T B = A^T W C* W^T A
    S = B.T @ B
    inv = _inverse(S)
    limit = limit / pb.cond_W  # cond_2(J) <= cond_2(W) cond_2(W J)
    # cond_2(W J)^2 <= cond_2(S) cond_2(W C* W^T)
    if inv is None or not inv[1] * fac.cond < limit * limit:
        return None
    H = A.T @ A
    K = H @ inv[0] @ H
    K += K.T
    K *= 0.5
    if not math.isfinite(K.sum()):  # overflow: the general path says why
        return None
    return ComplianceSolution.deferred(K, m, ConstraintCase.OVER_CONSTRAINED, None, _Rest(J, pb, m, "over", H, S))


class _Rest:
    """The fields a fast path leaves for later (a :class:`~multipoint_ctrl.core.solution.LazyFields`)."""

    __slots__ = ("J", "pb", "p", "kind", "a", "b")

    def __init__(self, J: np.ndarray, pb: Problem, p: int, kind: str, a: np.ndarray, b: np.ndarray | None):
        self.J, self.pb, self.p, self.kind, self.a, self.b = J, pb, p, kind, a, b

    def c_joint(self) -> np.ndarray:
        kind, C, null = self.kind, self.pb.C, self.pb.null
        if kind == "square":
            Ji = self.a
            Cj = Ji @ C @ Ji.T
        elif kind == "under":
            X = self.a  # J^+T
            Cj = X.T @ C @ X
            if null is not None:
                m = Cj.shape[0]
                Cj -= float(null) * (self.J.T @ X)  # + n (I - P)
                Cj.ravel()[:: m + 1] += float(null)
        else:
            H, S = self.a, self.b
            assert S is not None
            Hi = np.linalg.inv(H)
            Cj = Hi @ S @ Hi
        out: np.ndarray = 0.5 * (Cj + Cj.T)
        return out

    def achieved(self, C_joint: np.ndarray) -> tuple[np.ndarray, float]:
        J, C, Wv = self.J, self.pb.C, self.pb.Wv
        if self.kind == "square":  # J C_j J^T = (J J^-1) C* (J J^-1)^T: no cond(J)^2 from C_j
            E = J @ self.a
            C_ach = E @ C @ E.T
        elif self.kind == "under":  # with E = J J^+ = G G^-1: E C* E^T + n (I - E) G
            E = J @ self.a.T
            C_ach = E @ C @ E.T
            if self.pb.null is not None:
                C_ach += float(self.pb.null) * ((np.eye(E.shape[0]) - E) @ (J @ J.T))
        else:
            C_ach = J @ C_joint @ J.T  # eq. (5)
        C_ach = 0.5 * (C_ach + C_ach.T)
        R = C - C_ach
        if Wv is not None:
            R = Wv[:, None] * R * Wv[None, :] if Wv.ndim == 1 else Wv @ R @ Wv.T
        return C_ach, float(np.linalg.norm(R))

    def decomposition(self, C_joint: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        U, s, Vt = np.linalg.svd(self.J, full_matrices=False)  # the general path's decomposition
        p = self.p
        J_b = Vt[:p]
        C_jb = J_b @ C_joint @ J_b.T  # eq. (9)
        return U[:, :p] * s[:p], J_b, s, 0.5 * (C_jb + C_jb.T)


# ------------------------------------------------------------------------------ per-step stiffness


@dataclass(frozen=True)
class StiffnessKernel:
    """A certified ``K_j`` of ``J = T J6`` for a fixed ``T`` (module docstring): the per-step path.

    Attributes:
        kind: "square", "under" or "over".
        map: the fused map ``[T; F T]`` (or ``[W T; F W T]``) applied to ``J6``.
        kappa2_max: the certificate's bound on ``kappa^2``.
        evaluate: ``J6 -> K_j`` (m x m), or None where the certificate fails (then solve the
            general way); ``J6`` is the (6 n x m) stack whose image under ``T`` is ``J``.
    """

    kind: str
    map: np.ndarray
    kappa2_max: float
    evaluate: Callable[[np.ndarray], np.ndarray | None]


def stiffness_kernel(pb: Problem, T: np.ndarray, m: int) -> StiffnessKernel | None:
    """The :class:`StiffnessKernel` of ``pb`` for ``J = T J6`` with ``m`` joints, or None where no fast path applies.

    No fast path applies where ``Z`` is given, where ``N`` is a matrix or absent when under-constrained,
    where ``W`` is a full matrix when over-constrained, or where ``C*`` is not definite with the margin.
    """
    if pb.Zm is not None:
        return None
    rows = T.shape[0]
    limit = pb.fast_limit(rows, m)
    Wv, null = pb.Wv, pb.null
    fac: Factor | None
    if rows == m:
        fac = pb.c_factor
        if fac is None:
            return None
        maps = [fac.times(T)]  # Y
        r, k = rows, m
        cond_bound = limit / (1.2 * math.sqrt(fac.cond))
        kind = "square"
        n_inv = 0.0
    elif rows < m:
        fac = pb.c_factor
        if null is None or isinstance(null, np.ndarray) or fac is None:
            return None
        maps = [T, fac.times(T)]  # J; Y
        r, k = m, rows
        cond_bound = limit / 1.2
        kind = "under"
        n_inv = 1.0 / float(null)
    else:
        if Wv is not None and Wv.ndim != 1:
            return None
        fac = pb.d_factor(m)
        if fac is None:
            return None
        WT = T if Wv is None else Wv[:, None] * T
        maps = [WT, fac.times(WT)]  # A; B
        r, k = rows, m
        cond_bound = limit / (1.2 * pb.cond_W * math.sqrt(fac.cond))
        kind = "over"
        n_inv = 0.0
    from scipy.linalg import blas, lapack  # here: a solve alone needs numpy only

    delta = 2.0 * (r + k + 1) * _EPS
    kappa2_max = min(cond_bound * cond_bound, 0.25 / delta)
    # under: K's points' part has eigenvalues >= sigma_min(J)^2 / c_max >= 0.75 / (||R^-1||_F^2 c_max)
    # (delta kappa^2 <= 1/4) and <= ||Y||_F^2; with 1/n, their spread must leave the sum room
    mix = 100.0 * m * _EPS / DEFINITE_MARGIN
    lo_scale = 0.75 / pb.c_max
    Tmap = np.ascontiguousarray(np.vstack(maps))
    eye_n = np.eye(m) * n_inv
    dpotrf, dtrtri, nrm2 = lapack.dpotrf, lapack.dtrtri, blas.dnrm2

    def evaluate(J6: np.ndarray) -> np.ndarray | None:
        K: np.ndarray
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
            r_inv = nrm2(Ri.ravel("K"))
            y = nrm2(Y.ravel())
            if not max(y * y, n_inv) * mix < min(lo_scale / (r_inv * r_inv), n_inv):
                return None
            Zt = Ri.T @ X  # R^-T J
            K = Y.T @ Y
            K -= (Zt.T @ Zt) * n_inv  # - P / n
            K += eye_n  # + I / n
            return K
        Zt = Ri.T @ (X.T @ X)  # R^-T H
        out: np.ndarray = Zt.T @ Zt
        return out

    return StiffnessKernel(kind, Tmap, kappa2_max, evaluate)
