"""Points that fade in and out: the joint stiffness blended over subsets of points (numpy only).

A point source (an obstacle point, say) adds a point with a fade factor ``alpha`` in (0, 1]. A point
cannot enter ``J`` gradually, so the joint stiffness is blended over subsets of the fading points,
each ``K(S)`` from the solver with the always-present rows plus the points of ``S``:

* ``"threshold"``: sort the points by ``alpha`` (``alpha_(1) >= ... >= alpha_(f)``, ``alpha_(0) = 1``,
  ``alpha_(f+1) = 0``) and take ``K = sum_j (alpha_(j) - alpha_(j+1)) K({(1), ..., (j)})``: the
  expectation of ``K(S)`` when the points with ``alpha_k >= u`` are included, ``u`` uniform on
  [0, 1] (the Lovasz extension); at most ``f + 1`` solves;
* ``"multilinear"``: ``K = sum_S prod_{k in S} alpha_k prod_{k not in S} (1 - alpha_k) K(S)``, the
  expectation when each point is included independently with probability ``alpha_k``; ``2^f``
  solves over the fading points. At most ``max_fading`` points fade at once: beyond that, the
  fading points of smallest ``alpha`` count as present where ``alpha >= 1/2`` and absent otherwise.

Both are convex combinations of SPD ``K(S)`` with weights continuous in the ``alpha`` s, so ``K`` is
SPD and continuous; a point at ``alpha = 0`` has weight zero in every term that contains it, so a
point that appears changes nothing (to the last bit).
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import scipy.linalg

from .problem import Problem
from .solution import ComplianceSolution, describe, spd_inverse

__all__ = ["FadingRows", "BlendInfo", "BLENDS", "blend_subsets", "stack_rows", "solve_blend", "Solver"]

#: The blends :func:`solve_blend` knows.
BLENDS = ("threshold", "multilinear")

#: A solver: ``(J, problem) -> ComplianceSolution`` (the exact ``core.solver.solve`` by default).
Solver = Callable[[np.ndarray, Problem], ComplianceSolution]


class FadingRows(Protocol):
    """The rows one fading point adds: its part of ``J``, ``C*`` and ``W``, and its fade factor."""

    @property
    def name(self) -> str:
        """The point's name."""

    @property
    def alpha(self) -> float:
        """The fade factor in (0, 1]."""

    @property
    def jacobian(self) -> np.ndarray:
        """Its rows of ``J`` (l x m), in its task frame."""

    @property
    def compliance(self) -> np.ndarray:
        """Its block of ``C*`` (l x l)."""

    @property
    def weight(self) -> np.ndarray:
        """Its diagonal of ``W`` (l,)."""


@dataclass(frozen=True)
class BlendInfo:
    """How the last solve blended: the points used, their fades, the subsets and their weights."""

    points: tuple[str, ...]
    alphas: tuple[float, ...]
    subsets: tuple[tuple[str, ...], ...]
    weights: tuple[float, ...]
    blend: str
    capped: bool = False

    @property
    def n_solves(self) -> int:
        """The number of subset solves the blend needs."""
        return len(self.subsets)


def stack_rows(pb: Problem, J0: np.ndarray, pts: Sequence[FadingRows]) -> tuple[np.ndarray, Problem]:
    """``(J, problem)`` of the always-present rows (``J0``, ``pb``) plus the rows of ``pts``."""
    if not pts:
        return J0, pb
    J = np.vstack([J0] + [p.jacobian for p in pts])
    C = scipy.linalg.block_diag(pb.C, *[p.compliance for p in pts])
    w = np.concatenate([p.weight for p in pts])
    W0 = pb.Wv
    W: np.ndarray | None
    if W0 is None:
        W = None if np.all(w == 1.0) else np.concatenate((np.ones(J0.shape[0]), w))
    elif W0.ndim == 1:
        W = np.concatenate((W0, w))
    else:
        W = scipy.linalg.block_diag(W0, np.diag(w))
    return J, Problem.from_validated(C, W, pb.null, pb.Zm, pb.rank_tol)


def blend_subsets(
    alphas: Sequence[float], blend: str, max_fading: int
) -> tuple[list[int], list[tuple[float, tuple[int, ...]]], bool]:
    """``(used, [(weight, subset)], capped)``: the subsets of the blend with non-zero weight.

    ``used`` are the indices of the points that appear in some subset; ``capped`` says that the
    multilinear blend met more than ``max_fading`` fading points.
    """
    n = len(alphas)
    a_ = np.asarray(alphas, dtype=float)
    if blend == "threshold":
        order = np.argsort(-a_, kind="stable")
        a = np.concatenate(([1.0], a_[order], [0.0]))
        terms = []
        for j in range(n + 1):
            w = a[j] - a[j + 1]
            if w > 0.0:
                terms.append((float(w), tuple(sorted(order[:j].tolist()))))
        return list(range(n)), terms, False
    full = [k for k in range(n) if a_[k] >= 1.0]
    fading = [k for k in range(n) if a_[k] < 1.0]
    capped = len(fading) > max_fading
    if capped:
        fading = sorted(fading, key=lambda k: -a_[k])
        rest = fading[max_fading:]
        fading = fading[:max_fading]
        full = full + [k for k in rest if a_[k] >= 0.5]
    used = sorted(full + fading)
    terms = []
    for bits in itertools.product((0, 1), repeat=len(fading)):
        w = 1.0
        for b, k in zip(bits, fading, strict=True):
            w *= a_[k] if b else 1.0 - a_[k]
        if w > 0.0:
            chosen = [k for b, k in zip(bits, fading, strict=True) if b]
            terms.append((float(w), tuple(sorted(full + chosen))))
    return used, terms, capped


def solve_blend(
    J0: np.ndarray,
    pb: Problem,
    points: Sequence[FadingRows],
    solver: Solver,
    *,
    blend: str = "threshold",
    max_fading: int = 4,
) -> tuple[ComplianceSolution, BlendInfo | None]:
    """The blended solution of the always-present rows (``J0``, ``pb``) and the fading ``points``.

    Returns the solution and how it blended (None without points).
    """
    if not points:
        return solver(J0, pb), None
    used, terms, capped = blend_subsets([p.alpha for p in points], blend, max_fading)
    info = BlendInfo(
        tuple(points[k].name for k in used),
        tuple(points[k].alpha for k in used),
        tuple(tuple(points[k].name for k in S) for _, S in terms),
        tuple(w for w, _ in terms),
        blend,
        capped,
    )
    if len(terms) == 1 and list(terms[0][1]) == used:  # every used point at full effect
        return solver(*stack_rows(pb, J0, [points[k] for k in used])), info
    K: np.ndarray | None = None
    for w, S in terms:
        sol = solver(*stack_rows(pb, J0, [points[k] for k in S]))
        if sol.K_joint is None:
            full = solver(*stack_rows(pb, J0, [points[k] for k in used]))
            reason = (
                f"the blend needs K_joint of the subset {[points[k].name for k in S]}, which has "
                f"none: {sol.K_joint_reason}"
            )
            return dataclasses.replace(full, K_joint=None, K_joint_reason=reason), info
        K = w * sol.K_joint if K is None else K + w * sol.K_joint
    assert K is not None
    K = 0.5 * (K + K.T)
    C_joint = spd_inverse(K)
    if C_joint is None:
        C_joint = np.linalg.inv(K)
    C_joint = 0.5 * (C_joint + C_joint.T)
    J, pb_used = stack_rows(pb, J0, [points[k] for k in used])
    return describe(J, pb_used.C, pb_used.Wv, pb_used.rank_tol, C_joint, K), info
