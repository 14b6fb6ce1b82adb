"""What a solve returns: the joint compliance and stiffness, the Fig. 2 case, the cost of eq. (11).

:class:`ComplianceSolution` is a frozen dataclass, filled by the general SVD path (every field at
once) or by a fast path of :mod:`~multipoint_ctrl.core.fast_paths` (``K_joint``, ``rank`` and
``case`` at once, the other fields on first access, from a :class:`LazyFields`). The helpers here (the case rule, the
numerical rank, the weighted cost, a guarded SPD inverse) are shared by every solver.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, fields
from typing import Any, Protocol

import numpy as np

__all__ = [
    "ConstraintCase",
    "ComplianceSolution",
    "describe",
    "LazyFields",
    "classify",
    "numerical_rank",
    "weighted_cost",
    "spd_inverse",
]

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


def numerical_rank(s: np.ndarray, rows: int, m: int, rank_tol: float | None) -> int:
    """The number of singular values above ``rank_tol * s_max`` (default ``max(rows, m) * eps``)."""
    tol = (rank_tol if rank_tol is not None else max(rows, m) * _EPS) * (float(s[0]) if s.size else 0.0)
    return int(np.count_nonzero(s > tol))


def weighted_cost(C: np.ndarray, C_achieved: np.ndarray, Wv: np.ndarray | None) -> float:
    """``G = ||W (C* - C_achieved) W^T||_F`` of eq. (11)-(12).

    Args:
        C: the desired compliance ``C*`` (rows x rows).
        C_achieved: ``J C_j J^T`` (rows x rows).
        Wv: the weighting: None (identity), its diagonal (rows,) or a matrix (rows x rows).
    """
    diff = C - C_achieved
    if Wv is None:
        return float(np.linalg.norm(diff))
    if Wv.ndim == 1:
        return float(np.linalg.norm(Wv[:, None] * diff * Wv[None, :]))
    return float(np.linalg.norm(Wv @ diff @ Wv.T))


def spd_inverse(A: np.ndarray) -> np.ndarray | None:
    """``A^-1`` of a symmetric positive definite ``A`` (Cholesky), or None where it is singular.

    Singular to working precision means: Cholesky fails, or ``||A||_F ||A^-1||_F > 1 / (100 n eps)``
    (the tolerance of the definiteness checks of the inputs). Without the second test a semidefinite
    ``A`` whose round-off leaves a tiny positive pivot would give an "inverse" of size ~ 1/eps.
    """
    n = A.shape[0]
    if n == 0:
        return np.zeros((0, 0))
    try:
        L = np.linalg.cholesky(A)
    except np.linalg.LinAlgError:
        return None
    Linv = np.linalg.inv(L)
    A_inv: np.ndarray = Linv.T @ Linv
    if np.sqrt(np.vdot(A, A) * np.vdot(A_inv, A_inv)) * (100.0 * n * _EPS) > 1.0:
        return None
    return A_inv


class LazyFields(Protocol):
    """What a fast path leaves for later: the fields of a solution it did not need to compute."""

    def c_joint(self) -> np.ndarray:
        """``C_j`` (m x m)."""

    def achieved(self, C_joint: np.ndarray) -> tuple[np.ndarray, float]:
        """``(C_achieved, cost)``."""

    def decomposition(self, C_joint: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(J_a, J_b, singular_values, C_jb)`` of the SVD of ``J``, as the general path has them."""


_LAZY_NAMES = ("C_joint", "C_achieved", "cost", "C_jb", "J_a", "J_b", "singular_values")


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
        J_a, J_b: the maximum rank decomposition ``J = J_a J_b`` (eq. 7): always the SVD's,
            ``J_a = U_p S_p``, ``J_b = V_p^T``.
        singular_values: all singular values of ``J``, largest first.
        K_joint_reason: None where ``K_joint`` exists, else why it does not.

    A fast path (:meth:`deferred`) computes only ``K_joint``, ``rank``, ``case`` and
    ``K_joint_reason``; the other fields are computed by its :class:`LazyFields` on first access
    and kept. They are the same quantities, to round-off, whichever path ran.
    """

    C_joint: np.ndarray
    K_joint: np.ndarray | None
    rank: int
    case: ConstraintCase
    C_achieved: np.ndarray
    cost: float
    C_jb: np.ndarray
    J_a: np.ndarray
    J_b: np.ndarray
    singular_values: np.ndarray
    K_joint_reason: str | None = None

    @classmethod
    def deferred(
        cls,
        K_joint: np.ndarray | None,
        rank: int,
        case: ConstraintCase,
        K_joint_reason: str | None,
        lazy: LazyFields,
    ) -> ComplianceSolution:
        """A solution whose other fields ``lazy`` computes on first access (a fast path's; no checks)."""
        self = cls.__new__(cls)
        self.__dict__.update(K_joint=K_joint, rank=rank, case=case, K_joint_reason=K_joint_reason, _lazy=lazy)
        return self

    def __getattr__(self, name: str) -> Any:
        """Compute a field a fast path left out (called only where the field is not set yet)."""
        lazy = self.__dict__.get("_lazy")
        if lazy is None or name not in _LAZY_NAMES:
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")
        d = self.__dict__
        if name == "C_joint":
            d["C_joint"] = lazy.c_joint()
        elif name in ("C_achieved", "cost"):
            d["C_achieved"], d["cost"] = lazy.achieved(self.C_joint)
        else:
            d["J_a"], d["J_b"], d["singular_values"], d["C_jb"] = lazy.decomposition(self.C_joint)
        return d[name]

    @property
    def null_projector(self) -> np.ndarray:
        """``P = J_b^+ J_b`` (m x m): projector onto the row space of ``J``."""
        P: np.ndarray = self.J_b.T @ self.J_b
        return P

    def __getstate__(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)

    def __repr__(self) -> str:
        m = self.C_joint.shape[0]
        return (
            f"ComplianceSolution(case={self.case.value!r}, rows={self.C_achieved.shape[0]}, m={m}, "
            f"rank={self.rank}, cost={self.cost:.3g}, K_joint={_state(self.K_joint)})"
        )


def _state(K: np.ndarray | None) -> str:
    """How a repr shows ``K_joint``: "None", "ok", or "not finite" (never "ok" for NaN or inf)."""
    if K is None:
        return "None"
    return "ok" if bool(np.isfinite(K).all()) else "not finite"


def describe(
    J: np.ndarray,
    C: np.ndarray,
    Wv: np.ndarray | None,
    rank_tol: float | None,
    C_joint: np.ndarray,
    K_joint: np.ndarray | None,
    K_joint_reason: str | None = None,
) -> ComplianceSolution:
    """The solution of a given ``C_joint`` (and ``K_joint``) for ``J`` and ``C*``.

    For solvers that find ``C_joint`` another way than eq. (14)-(16) (the continuous solver, the
    blend of fading points): the rank and case as the exact solver counts them, the maximum rank
    decomposition from an SVD of ``J``, ``C_achieved = J C_joint J^T`` and the cost of eq. (11).
    """
    rows, m = J.shape
    U, s, Vt = np.linalg.svd(J, full_matrices=False)
    p = numerical_rank(s, rows, m, rank_tol)
    J_b = Vt[:p]
    C_achieved = J @ C_joint @ J.T
    return ComplianceSolution(
        C_joint=C_joint,
        K_joint=K_joint,
        rank=p,
        case=classify(rows, m, p),
        C_achieved=C_achieved,
        cost=weighted_cost(C, C_achieved, Wv),
        C_jb=J_b @ C_joint @ J_b.T,
        J_a=U[:, :p] * s[:p],
        J_b=J_b,
        singular_values=s,
        K_joint_reason=K_joint_reason,
    )
