"""Argument checks shared by the numpy-only layers (numpy and the standard library only).

Each helper takes the argument's public name so that the error it raises says which argument was
wrong, what was expected and what came.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

import numpy as np

from ..errors import (
    DuplicateNameError,
    InputError,
    NotFiniteError,
    NotPositiveDefiniteError,
    NotSymmetricError,
    ShapeError,
)

#: Relative tolerance of the symmetry check: max |A - A^T| <= SYM_RTOL * max |A|.
SYM_RTOL = 1e-9

_F64 = np.dtype(np.float64)
_REAL_KINDS = "fiu"  # float, signed and unsigned integer dtypes
_EPS = float(np.finfo(float).eps)

# The checks below sit on the per-call path of ``solve_joint_compliance``, so each has a lean path
# for the common, valid input (a float64 ndarray, finite, the right shape): no conversion, one sum
# for finiteness. Any failure goes to the exact check, which raises the same error as before.


def as_float_array(value: object, name: str) -> np.ndarray:
    """``value`` as a float64 array; a clear error if it is not an array of real numbers.

    Integers and floats (Python or numpy, in lists or arrays) are numbers; booleans, complex
    numbers, strings (also numeric ones such as ``"0.1"``) and other objects are not.
    """
    if type(value) is np.ndarray and value.dtype is _F64:
        return value  # what np.asarray(value, dtype=float) returns, without the call
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name}: expected an array of numbers, got {type(value).__name__}") from exc
    if raw.dtype.kind not in _REAL_KINDS:
        raise InputError(f"{name}: expected an array of numbers (int or float), got {_describe(value, raw)}")
    return raw if raw.dtype is _F64 else raw.astype(float)


def _describe(value: object, raw: np.ndarray) -> str:
    kind = {"b": "booleans", "c": "complex numbers", "U": "strings", "S": "bytes", "O": "objects"}
    what = kind.get(raw.dtype.kind, f"dtype {raw.dtype}")
    return f"{what} ({value!r})" if raw.ndim == 0 else f"an array of {what} (dtype {raw.dtype})"


def real_scalar(value: object, name: str, expected: str = "a real number") -> float:
    """``value`` as a float: an int or a float (Python or numpy), not a bool, complex number or string.

    ``expected`` is what the error message says was expected.
    """
    if type(value) is float:
        return value
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        if isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in _REAL_KINDS:
            return float(value)
        raise InputError(f"{name}: expected {expected}, got {value!r} ({type(value).__name__})")
    return float(value)


def finite_scalar(value: object, name: str) -> float:
    """``value`` as a finite float (:func:`real_scalar`, not NaN or infinite)."""
    x = real_scalar(value, name)
    if not math.isfinite(x):
        raise InputError(f"{name}: expected a finite number, got {x!r}")
    return x


def check_finite(arr: np.ndarray, name: str) -> None:
    """Raise :class:`NotFiniteError` (with the count of bad entries) unless every entry of ``arr`` is finite."""
    # one reduction: a finite sum means finite entries; inf, nan (or a sum that overflows) ->
    # the exact, entrywise check decides
    if not math.isfinite(arr.sum()) and not np.isfinite(arr).all():
        raise NotFiniteError(name, int(np.count_nonzero(~np.isfinite(arr))))


def vector(value: object, name: str, size: int | None = None) -> np.ndarray:
    """A finite 1-D float vector (of ``size`` entries when given)."""
    arr = as_float_array(value, name)
    if arr.ndim != 1 or (size is not None and arr.shape[0] != size):
        raise ShapeError(name, f"({size if size is not None else 'n'},)", arr.shape)
    check_finite(arr, name)
    return arr


def matrix(value: object, name: str, shape: tuple[int | None, int | None] = (None, None)) -> np.ndarray:
    """A finite 2-D float matrix; ``None`` in ``shape`` leaves that dimension free."""
    arr = as_float_array(value, name)
    rows, cols = shape
    if arr.ndim != 2 or (rows is not None and rows != arr.shape[0]) or (cols is not None and cols != arr.shape[1]):
        expected = "(" + ", ".join("n" if e is None else str(e) for e in shape) + ")"
        raise ShapeError(name, expected, arr.shape)
    check_finite(arr, name)
    return arr


def is_diagonal(arr: np.ndarray) -> bool:
    """True where every off-diagonal entry is zero (counted: no ``arr - diag(arr)`` is formed)."""
    return bool(np.count_nonzero(arr) == np.count_nonzero(arr.diagonal()))


def check_symmetric(arr: np.ndarray, name: str) -> None:
    """Raise :class:`NotSymmetricError` unless ``max |arr - arr^T| <= SYM_RTOL * max |arr|``.

    Relative to the matrix's own scale, so that a matrix of entries ~1e-10 is judged as one of ~1.
    """
    if not arr.size:
        return
    asym = float(np.max(np.abs(arr - arr.T)))
    if asym > SYM_RTOL * float(np.max(np.abs(arr))):
        raise NotSymmetricError(name, asym)


def psd_tolerance(eigenvalues: np.ndarray) -> float:
    """Round-off allowance for a zero eigenvalue: 100 n eps max |lambda|."""
    n = max(1, eigenvalues.shape[0])
    tol: float = 100.0 * n * np.finfo(float).eps * max(float(np.max(np.abs(eigenvalues), initial=0.0)), 1e-300)
    return tol


def symmetric_psd(value: object, name: str, size: int, *, definite: bool) -> np.ndarray:
    """A symmetric positive semidefinite (or definite) ``size x size`` matrix.

    Diagonal matrices are checked on their diagonal; others by their eigenvalues.
    """
    arr = matrix(value, name, (size, size))
    if is_diagonal(arr):
        # the same tests as below on Python floats (same operations, so the same decision and message)
        d = arr.diagonal().tolist()
        lo, hi = (min(d), max(d)) if d else (0.0, 0.0)
        tol = 100.0 * max(1, size) * _EPS * max(max(abs(lo), abs(hi)), 1e-300)
        if definite and not lo > tol:
            raise NotPositiveDefiniteError(name, "a symmetric positive definite matrix", lo)
        if not definite and lo < -tol:
            raise NotPositiveDefiniteError(name, "a symmetric positive semidefinite matrix", lo)
        return arr
    check_symmetric(arr, name)
    eig = np.linalg.eigvalsh(arr)
    lo = float(eig.min()) if eig.size else 0.0
    if definite and not lo > psd_tolerance(eig):
        raise NotPositiveDefiniteError(name, "a symmetric positive definite matrix", lo)
    if not definite and lo < -psd_tolerance(eig):
        raise NotPositiveDefiniteError(name, "a symmetric positive semidefinite matrix", lo)
    return arr


def positive_scalar(value: Any, name: str) -> float:
    """``value`` as a positive finite float (:func:`real_scalar`); :class:`InputError` naming ``name`` otherwise."""
    if type(value) is float and 0.0 < value < math.inf:
        return value
    x = real_scalar(value, name, "a positive number")
    if not math.isfinite(x) or x <= 0.0:
        raise InputError(f"{name}: expected a positive finite number, got {x!r}")
    return x


def rank_tolerance(value: Any, name: str = "rank_tol") -> float:
    """A relative rank tolerance: a number in (0, 1) (1 or more would count every singular value as zero)."""
    x = positive_scalar(value, name)
    if not x < 1.0:
        raise InputError(
            f"{name}: expected a relative tolerance in (0, 1) (singular values below rank_tol * s_max count "
            f"as zero, so rank_tol >= 1 gives rank 0), got {x!r}"
        )
    return x


def distinct_names(names: Iterable[str], argument: str, what: str) -> None:
    """:class:`DuplicateNameError` naming ``argument`` where ``names`` repeat (``what``: "point names")."""
    names = list(names)
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise DuplicateNameError(f"{argument}: expected distinct {what}, got duplicates {dup}")
