"""Joint gains that stay continuous through singular configurations (numpy only).

The exact solution of eq. (7)-(16) counts the rank ``p`` of ``J`` with a hard threshold. Where a
singular value crosses it the solution changes form: the direction leaves the row space, so its
stiffness jumps from the task term (``~ s_i^2``, which has been falling to zero as ``s_i -> 0``:
the arm is floppy just before) to the null-space stiffness ``1/n``, and because ``C_jb`` of eq. (14)
is then built from ``U_p^T C* U_p`` of the remaining directions only, the stiffness of the *other*
directions changes too where ``C*`` couples them to the lost one (the Schur complement of eq. 14).
Along a sampled trajectory the exact ``K_j`` is smooth except at the samples that fall within the
rank tolerance of a singular configuration (with the default tolerance ~ ``1e-15 s_max``, only a
trajectory that passes *exactly* through it; with a practical tolerance, on every grid).

The continuous treatment (:class:`ContinuousSolver`, :func:`solve_continuous`) works on the SVD
``W J = U S V^T`` (thin, ``k = min(rows, m)`` values; ``W = I`` by default, then it is the SVD of
``J``) and filters each singular value through a band ``[s_lo, s_hi]``:

* the retained fraction ``psi(s) = smoothstep((s - s_lo) / (s_hi - s_lo))`` (``3x^2 - 2x^3``,
  clipped to [0, 1]): 1 above the band, 0 below it, C1 in between;
* the filtered inverse ``phi(s) = psi(s) / s`` (0 below the band): the exact ``1/s`` above it;
* ``C_j = V phi(S) [U^T W C* W^T U] phi(S) V^T + n (I - V psi(S) V^T)`` for a scalar null
  compliance ``n`` (``(I - P_psi)^{1/2} N (I - P_psi)^{1/2}`` for a matrix ``N``,
  ``Z - P_psi Z P_psi`` for the paper's raw ``Z``), and ``K_j = C_j^{-1}``.

Why this is the right blend: with all ``s_i >= s_hi`` it *is* the paper's solution,
``C_j = (W J)^+ W C* W^T (W J)^{+T} + n (I - P)`` (eq. 14-16 in every case: under-constrained,
square and over-constrained; ``J_b^+ = V``), to round-off. In each direction ``v_i`` the compliance
runs from the task value ``(u_i^T W C* W^T u_i) / s_i^2`` (above the band) to the null-space value
``n`` (below it): the stiffness blends between the ``s_i^2 u_i^T (W C* W^T)^{-1} u_i``-type task
term and ``1/n``, instead of falling to zero and jumping. Continuity: ``V phi(S) U^T = (W J)^T
h((W J)(W J)^T)`` and ``V psi(S) V^T = g((W J)^T (W J))`` with ``h(mu) = psi(sqrt mu) / mu`` and
``g(mu) = psi(sqrt mu)``, both C1 on [0, inf) and zero near 0 (below the band), so ``C_j`` is a C1
function of ``J`` whatever the ordering, multiplicity or rank of the singular values; it is
symmetric positive definite (where ``C*`` is definite and ``n > 0``: every direction has
``phi_i > 0`` or ``psi_i < 1``), so ``K_j`` is C1 too. It is also bounded: ``phi(s) <= 1.125 / s_hi``
for every band (``psi`` only shrinks as ``s_lo`` grows, and ``max psi(s)/s = 1.125/s_hi`` for
``s_lo = 0``), so ``||C_j||_2 <= (1.125 / s_hi)^2 ||W C* W^T||_2 + ||N||_2``, a cap on the
compliance an ill-conditioned ``J`` would otherwise ask for. The price: inside the band the points'
compliance is not the one asked for (``C_achieved`` and ``cost`` say by how much), and the band has
the units of the singular values of ``W J`` (m/rad for translation rows with ``W = I``; rad/rad for
rotation rows).

The solution is returned as a :class:`~multipoint_ctrl.core.solution.ComplianceSolution` whose fields
are those of ``C_j`` above (``rank``, ``case``, ``J_a`` and ``J_b`` from the SVD of ``J``, as the
exact solver has them: :func:`~multipoint_ctrl.core.solution.describe`).
``MultiPointCompliance(..., solver=ContinuousSolver(band))`` uses it at every solve; the exact
solver stays the default.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import InputError
from .problem import Problem
from .solution import ComplianceSolution, describe, spd_inverse
from .solver import prepare

__all__ = ["ContinuousSolver", "solve_continuous", "retention", "smoothstep", "DEFAULT_BAND"]

#: Default band ``(s_lo, s_hi)`` of the singular values of ``W J`` [m/rad for translation rows]:
#: the paper's solution above 0.02 (the paper's 6 x 6 multi-point ``J`` at ``q_c`` has
#: ``s_min = 0.049``, the Panda's hand at its ready pose 0.22), the null-space compliance below
#: 0.005 (the six-link arm within ~2 degrees of straight).
DEFAULT_BAND = (0.005, 0.02)


def smoothstep(x: Any) -> np.ndarray:
    """``3 x^2 - 2 x^3`` of ``x`` clipped to [0, 1]: 0 -> 0, 1 -> 1, zero slope at both ends."""
    x = np.clip(np.asarray(x, dtype=float), 0.0, 1.0)
    out: np.ndarray = x * x * (3.0 - 2.0 * x)
    return out


def retention(s: Any, band: tuple[float, float] = DEFAULT_BAND) -> np.ndarray:
    """The retained fraction ``psi(s)`` of each singular value: 1 above ``band``, 0 below, smooth between."""
    s_lo, s_hi = band
    return smoothstep((np.asarray(s, dtype=float) - s_lo) / (s_hi - s_lo))


def _check_band(band: Any) -> tuple[float, float]:
    try:
        lo, hi = (float(b) for b in band)
    except (TypeError, ValueError):
        raise InputError(f"band: expected two numbers (s_lo, s_hi) with 0 <= s_lo < s_hi, got {band!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo < 0.0 or not hi > lo:
        raise InputError(f"band: expected two finite numbers (s_lo, s_hi) with 0 <= s_lo < s_hi, got ({lo!r}, {hi!r})")
    return lo, hi


@dataclass(frozen=True)
class ContinuousSolver:
    """The continuous solver (module docstring), callable like the exact solver on validated arrays.

    Args:
        band: ``(s_lo, s_hi)``, the band of singular values of ``W J`` over which a direction goes
            from the task compliance (above ``s_hi``: the paper's solution exactly) to the
            null-space compliance (below ``s_lo``); ``0 <= s_lo < s_hi`` [m/rad for translation rows].

    ``solver(J, problem)`` takes a checked ``J`` and a prepared
    :class:`~multipoint_ctrl.core.problem.Problem`, as the exact solver
    :func:`~multipoint_ctrl.core.solver.solve` does, and returns a ``ComplianceSolution``.
    ``MultiPointCompliance(..., solver=ContinuousSolver())`` uses it.
    """

    band: tuple[float, float] = DEFAULT_BAND

    def __post_init__(self) -> None:
        object.__setattr__(self, "band", _check_band(self.band))

    def retention(self, s: Any) -> np.ndarray:
        """``psi(s)`` for this band."""
        return retention(s, self.band)

    def __call__(self, J: np.ndarray, pb: Problem) -> ComplianceSolution:
        """The continuous solution of ``J`` (checked, ``pb.rows`` x m) and ``pb``."""
        return _solve_continuous(J, pb, self.band)


def solve_continuous(
    J: Any,
    C_des: Any,
    W: Any = None,
    *,
    null_compliance: Any = None,
    Z: Any = None,
    rank_tol: Any = None,
    band: Any = DEFAULT_BAND,
) -> ComplianceSolution:
    """The continuous counterpart of :func:`~multipoint_ctrl.solve_joint_compliance`, plus ``band``.

    Same arguments, validated the same way (see the module docstring). Equal to it wherever every
    singular value of ``W J`` is at least ``band[1]``.
    """
    band = _check_band(band)
    J, pb = prepare(J, C_des, W, null_compliance=null_compliance, Z=Z, rank_tol=rank_tol)
    return _solve_continuous(J, pb, band)


def _solve_continuous(J: np.ndarray, pb: Problem, band: tuple[float, float]) -> ComplianceSolution:
    C, Wv, null, Zm, rank_tol = pb.C, pb.Wv, pb.null, pb.Zm, pb.rank_tol
    rows, m = J.shape
    if Wv is None:
        WJ, WCW = J, C
    elif Wv.ndim == 1:
        WJ, WCW = Wv[:, None] * J, Wv[:, None] * C * Wv[None, :]
    else:
        WJ, WCW = Wv @ J, Wv @ C @ Wv.T
    U, s, Vt = np.linalg.svd(WJ, full_matrices=False)  # k = min(rows, m)
    s_lo, s_hi = band
    psi = smoothstep((s - s_lo) / (s_hi - s_lo))
    phi = np.zeros_like(s)
    np.divide(psi, s, out=phi, where=psi > 0.0)
    V = Vt.T  # m x k
    core = U.T @ WCW @ U  # k x k
    A = phi[:, None] * core * phi[None, :]  # phi core phi
    eye = np.eye(m)
    outside = eye - V @ Vt  # the directions beyond k = min(rows, m) (none when rows >= m)

    K_joint, reason = None, None
    if null is not None and np.ndim(null) == 0:
        Ck = A + np.diag(null * (1.0 - psi))
        Ck = 0.5 * (Ck + Ck.T)
        C_joint = V @ Ck @ Vt + null * outside
        Kk = spd_inverse(Ck)
        if Kk is not None:
            K_joint = V @ Kk @ Vt + outside / null
        else:
            reason = "C_joint is singular to working precision: C_des is only semidefinite in the retained directions"
    else:
        C_joint = V @ A @ Vt
        if null is not None:  # SPD matrix N: (I - P_psi)^(1/2) N (I - P_psi)^(1/2)
            R = (V * np.sqrt(1.0 - psi)) @ Vt + outside
            C_joint = C_joint + R @ null @ R
        elif Zm is not None:  # the paper's raw Z, with the soft projector
            P = (V * psi) @ Vt
            C_joint = C_joint + Zm - P @ Zm @ P
        C_joint = 0.5 * (C_joint + C_joint.T)
        K_joint = spd_inverse(C_joint)
        if K_joint is None:
            if null is None and Zm is None:
                reason = (
                    "C_joint is singular: without a null-space term (Z = 0) the filtered solution has "
                    "no stiffness in the self-motion and filtered directions; pass null_compliance"
                )
            elif Zm is not None:
                reason = "C_joint with the given Z is not positive definite to working precision"
            else:
                reason = "C_joint is singular to working precision"
    if K_joint is not None:
        K_joint = 0.5 * (K_joint + K_joint.T)

    return describe(J, C, Wv, rank_tol, C_joint, K_joint, reason)
