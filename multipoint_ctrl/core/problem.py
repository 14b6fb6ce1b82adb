"""The prepared problem: the validated inputs of eq. (11)-(16) that do not depend on ``J``.

A :class:`Problem` holds ``C*``, ``W``, the null-space term and the rank tolerance, validated once,
and the factorisations the fast paths derive from them (``C*^-1``, ``W C* W^T``), computed on
first use and kept. ``solve_joint_compliance`` makes one per call; ``MultiPointCompliance`` makes one
when it is built and reuses it at every configuration. Every solver (the exact one, the
continuous one, a custom one) takes ``(J, problem)``.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from ..errors import InputError, SingularWeightError
from . import validate as V

__all__ = [
    "Problem",
    "W_RANGE",
    "mixed_stiffness_reason",
    "Factor",
    "validate_weight",
    "validate_null",
    "FAST_COND_SQUARE",
    "FAST_COND_NORMAL",
]

_EPS = float(np.finfo(float).eps)

#: Upper bound of ``cond_2(J)`` below which the square fast path (one LU inverse) is taken.
FAST_COND_SQUARE = 1e8
#: Upper bound of ``cond_2(J)`` below which the normal-equation fast paths (``J J^T``,
#: ``(W J)^T W J``) are taken: their error is ~ eps cond^2, at most ~ 2e-8 relative there.
FAST_COND_NORMAL = 1e4
#: The fast paths need ``C*`` (resp. ``W C* W^T``) definite with this margin over the general path's
#: singularity tolerance (``100 p^2 eps cond_2 < DEFINITE_MARGIN``), so that both decide alike.
DEFINITE_MARGIN = 1e-2


#: The magnitudes ``W`` may have (its entries, or its singular values). ``W`` sets only the
#: priorities between rows: scaling it leaves ``C_j`` unchanged. The solver forms products with
#: ``W`` to the fourth power (``S = A^T W C* W^T A`` with ``A = W J`` on the over-constrained path),
#: and 1e+-50 to the fourth keeps them about 100 orders of magnitude inside the floating-point
#: range (1e+-308) for any ``J`` and ``C*`` of an arm; ``W = 1e155`` overflowed to a zero ``K_j``.
W_RANGE = (1e-50, 1e50)


def _check_w_range(magnitudes: np.ndarray) -> None:
    lo, hi = float(magnitudes.min()), float(magnitudes.max())
    if not (W_RANGE[0] <= lo and hi <= W_RANGE[1]):
        bad = f"largest {hi:.3g}" if hi > W_RANGE[1] else f"smallest {lo:.3g}"
        raise InputError(
            f"W: expected weights of magnitude {W_RANGE[0]:g} to {W_RANGE[1]:g} (W_RANGE: W sets only the rows' "
            f"priorities, and its fourth power meets floating-point overflow beyond), got {bad}: divide W by its "
            "largest entry, which changes no C_joint"
        )


def validate_weight(W: Any, rows: int) -> np.ndarray | None:
    """``W`` of eq. (11) as its diagonal (rows,) or a matrix (rows x rows); None for the identity.

    Raises:
        SingularWeightError: a zero diagonal entry, or a matrix singular to working precision.
        InputError: magnitudes outside :data:`W_RANGE`.
    """
    if W is None:
        return None
    arr = V.as_float_array(W, "W")
    if arr.ndim == 1:
        arr = V.vector(arr, "W", rows)
        if np.any(arr == 0.0):
            raise SingularWeightError("W", f"zero diagonal entries at rows {np.flatnonzero(arr == 0).tolist()}")
        _check_w_range(np.abs(arr))
        return arr
    arr = V.matrix(arr, "W", (rows, rows))
    if V.is_diagonal(arr):
        return validate_weight(np.diagonal(arr).copy(), rows)
    s = np.linalg.svd(arr, compute_uv=False)
    if s[-1] <= rows * _EPS * s[0]:
        raise SingularWeightError("W", f"condition number {s[0] / s[-1] if s[-1] > 0 else np.inf:.3g}")
    _check_w_range(s)
    return arr


def mixed_stiffness_reason(
    row: tuple[float, float], null: tuple[float, float], m: int, s_max: float, margin: float = 1.0
) -> str | None:
    """Why ``K_j = V_p C_jb^-1 V_p^T + (self-motion term)`` is singular to working precision, or None where it is not.

    ``K_j``'s eigenvalues are the points' (``row``: the smallest and largest of ``C_jb^-1``) and the
    self-motion's (``null``: of ``(V_perp^T N V_perp)^-1``, ``1/n`` for a scalar). Formed as a sum
    (with ``- P / n`` on the fast path), the round-off of the larger part lands on the smaller one;
    where the spread of all of them is beyond ``1 / (100 m eps)`` (the rule of
    :func:`~multipoint_ctrl.core.solution.spd_inverse`) ``K_j`` may come out indefinite. ``margin``
    (< 1) asks for that much room: the fast paths use ``DEFINITE_MARGIN`` so that, where they take
    ``K_j``, the general path does too.
    """
    lo, hi = min(row[0], null[0]), max(row[1], null[1])
    if lo > 0.0 and hi * (100.0 * m * _EPS) < lo * margin:
        return None
    return (
        f"K_joint is singular to working precision: its stiffness spans {lo:.3g} to {hi:.3g} N m/rad, the points' "
        f"{row[0]:.3g} to {row[1]:.3g} against the self-motion's {null[0]:.3g} to {null[1]:.3g} (1 / null_compliance), "
        f"beyond 1 / (100 m eps) = {1.0 / (100.0 * m * _EPS):.3g}: J (largest singular value {s_max:.3g}) and "
        "null_compliance are on scales too far apart (check their units)"
    )


def validate_null(null_compliance: Any, Z: Any, m: int) -> tuple[float | np.ndarray | None, np.ndarray | None]:
    """``(null, Z)``: a positive scalar or SPD m x m ``null_compliance``, or a symmetric m x m ``Z``."""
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


class Factor(NamedTuple):
    """``F`` with ``F^T F = X`` (or ``X^-1``) of a definite ``X``, and ``cond_2(X)``.

    ``diagonal``: ``F`` is a column (the diagonal of ``F``, to multiply rows by) where ``X`` is
    diagonal, else a full matrix.
    """

    F: np.ndarray
    diagonal: bool
    cond: float

    def times(self, A: np.ndarray) -> np.ndarray:
        """``F A``."""
        out: np.ndarray = self.F * A if self.diagonal else self.F @ A
        return out


def definite_factor(X: np.ndarray, p: int, *, inverse: bool) -> Factor | None:
    """The :class:`Factor` of ``X`` (``inverse``: of ``X^-1``), or None unless ``X`` is definite enough.

    Definite enough: with the fast paths' margin for a ``p x p`` core (:data:`DEFINITE_MARGIN`).
    """
    d = X.diagonal()
    if np.count_nonzero(X) == np.count_nonzero(d):
        dl = d.tolist()
        lo, hi = min(dl), max(dl)
        if not lo > 0.0:
            return None
        F, diagonal = (1.0 / np.sqrt(d) if inverse else np.sqrt(d))[:, None], True
    else:
        lam, Q = np.linalg.eigh(0.5 * (X + X.T))
        lo, hi = float(lam[0]), float(lam[-1])
        if not lo > 0.0:
            return None
        F, diagonal = (Q * (lam ** (-0.5 if inverse else 0.5))).T, False
    cond = hi / lo
    if not 100.0 * p * p * _EPS * cond < DEFINITE_MARGIN:
        return None
    return Factor(F, diagonal, cond)


class Problem:
    """The J-independent inputs of a solve, validated, and what the fast paths derive from them.

    Args:
        C_des: desired concatenated compliance ``C*`` (rows x rows), symmetric positive
            semidefinite [m/N, rad/(N m)].
        W: weighting matrix of eq. (11): None (identity), its diagonal or a nonsingular matrix.
        null_compliance: self-motion compliance: a positive scalar ``n`` or an SPD m x m ``N``
            [rad/(N m)].
        Z: the paper's raw symmetric m x m matrix of eq. (16), instead of ``null_compliance``.
        rank_tol: relative rank tolerance (singular values below ``rank_tol * s_max`` are zero).
        rows: the rows of ``J`` that ``C*`` must match (default: ``C*``'s own size).
        m: the number of joints (needed where ``null_compliance`` is a matrix or ``Z`` is given).

    Attributes:
        C: ``C*`` as a float array.
        Wv: ``W`` as None (identity, also for an all-ones diagonal), a vector or a matrix.
        null: None, a float or an SPD matrix.
        Zm: None or the symmetric ``Z``.
        rank_tol: None (the default ``max(rows, m) * eps``) or a positive float.
    """

    __slots__ = ("C", "Wv", "null", "Zm", "rank_tol", "_cache")

    def __init__(
        self,
        C_des: Any,
        W: Any = None,
        *,
        null_compliance: Any = None,
        Z: Any = None,
        rank_tol: Any = None,
        rows: int | None = None,
        m: int | None = None,
    ) -> None:
        if rows is None:
            rows = V.matrix(C_des, "C_des").shape[0]
        C = V.symmetric_psd(C_des, "C_des", rows, definite=False)
        if m is None and (np.ndim(null_compliance) == 2 or Z is not None):
            m = int(np.shape(Z if Z is not None else null_compliance)[0])
        self.C = C
        Wv = validate_weight(W, C.shape[0])
        self.Wv = None if Wv is not None and Wv.ndim == 1 and bool(np.all(Wv == 1.0)) else Wv
        self.null, self.Zm = validate_null(null_compliance, Z, m if m is not None else 0)
        self.rank_tol = None if rank_tol is None else V.rank_tolerance(rank_tol, "rank_tol")
        self._cache: dict[Any, Any] = {}

    @classmethod
    def from_validated(
        cls,
        C: np.ndarray,
        Wv: np.ndarray | None,
        null: float | np.ndarray | None,
        Zm: np.ndarray | None,
        rank_tol: float | None,
    ) -> Problem:
        """A problem from inputs that are already validated (no checks: a controller's per-step path)."""
        self = cls.__new__(cls)
        self.C, self.Wv, self.null, self.Zm, self.rank_tol = C, Wv, null, Zm, rank_tol
        self._cache = {}
        return self

    @property
    def rows(self) -> int:
        """The rows of ``C*`` (and of ``J``)."""
        return int(self.C.shape[0])

    @property
    def W(self) -> np.ndarray:
        """The weighting matrix of eq. (11) (rows x rows)."""
        if self.Wv is None:
            return np.eye(self.rows)
        return np.diag(self.Wv) if self.Wv.ndim == 1 else self.Wv.copy()

    def check_jacobian(self, J: Any) -> np.ndarray:
        """``J`` as a finite float (rows x m) matrix matching this problem."""
        Jm = V.matrix(J, "J", (self.rows, None))
        if Jm.shape[1] == 0:
            raise InputError(f"J: expected at least one row and one column, got shape {Jm.shape}")
        m = Jm.shape[1]
        for name, value in (("null_compliance", self.null), ("Z", self.Zm)):
            if isinstance(value, np.ndarray) and value.shape != (m, m):
                raise InputError(f"{name}: expected shape ({m}, {m}) for J of shape {Jm.shape}, got {value.shape}")
        return Jm

    # ---------------------------------------------------------------- what the fast paths need
    # (computed on first use and kept in ``_cache``: slots and a dict, as these sit on every solve's path)
    @property
    def c_factor(self) -> Factor | None:
        """``T`` with ``T^T T = C*^-1`` (the square and under-constrained paths), or None."""
        cache = self._cache
        if "c" not in cache:
            cache["c"] = definite_factor(self.C, self.C.shape[0], inverse=True)
        out: Factor | None = cache["c"]
        return out

    def d_factor(self, m: int) -> Factor | None:
        """``F`` with ``F^T F = W C* W^T`` (the over-constrained path; ``W`` None or diagonal), or None."""
        cache, key = self._cache, ("d", m)
        if key not in cache:
            Wv, C = self.Wv, self.C
            D = C if Wv is None else Wv[:, None] * C * Wv[None, :]  # W C* W^T, diagonal where C* is
            cache[key] = definite_factor(D, m, inverse=False)
        out: Factor | None = cache[key]
        return out

    @property
    def c_max(self) -> float:
        """The largest eigenvalue of ``C*`` (kept)."""
        cache = self._cache
        if "c_max" not in cache:
            C = self.C
            cache["c_max"] = float(C.diagonal().max() if V.is_diagonal(C) else np.linalg.eigvalsh(C)[-1])
        out: float = cache["c_max"]
        return out

    @property
    def cond_W(self) -> float:
        """``cond_2(W)`` of a diagonal ``W`` (1 for the identity)."""
        if self.Wv is None:
            return 1.0
        a = np.abs(self.Wv)
        return float(a.max() / a.min())

    def fast_limit(self, rows: int, m: int) -> float:
        """The fast paths' bound on ``cond_2(J)`` for a ``rows x m`` Jacobian (kept per shape)."""
        key = (rows, m)
        limit: float | None = self._cache.get(key)
        if limit is None:
            tol = self.rank_tol if self.rank_tol is not None else max(rows, m) * _EPS
            limit = self._cache[key] = min(FAST_COND_SQUARE if rows == m else FAST_COND_NORMAL, 0.5 / tol)
        return limit

    def __repr__(self) -> str:
        W = "I" if self.Wv is None else ("diag" if self.Wv.ndim == 1 else "matrix")
        null = "None" if self.null is None else ("matrix" if isinstance(self.null, np.ndarray) else f"{self.null:g}")
        return f"Problem(rows={self.rows}, W={W}, null_compliance={null}, Z={'set' if self.Zm is not None else 'None'})"
