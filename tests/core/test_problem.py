"""The prepared problem (core/problem.py): W and the null-space term validated once, J checked
against them, and the factors the fast paths derive (``F^T F = C*^-1``, ``F^T F = W C* W^T``)."""

from __future__ import annotations

import numpy as np
import pytest

from multipoint_ctrl.core.problem import (
    DEFINITE_MARGIN,
    FAST_COND_NORMAL,
    FAST_COND_SQUARE,
    Problem,
    definite_factor,
    validate_null,
    validate_weight,
)
from multipoint_ctrl.errors import (
    InputError,
    NotPositiveDefiniteError,
    NotSymmetricError,
    ShapeError,
    SingularWeightError,
)

EPS = np.finfo(float).eps


def spd(n: int, rng, cond: float = 10.0) -> np.ndarray:
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    return (Q * np.logspace(0, -np.log10(cond), n)) @ Q.T


# ---------------------------------------------------------------------- W


def test_validate_weight_forms():
    assert validate_weight(None, 3) is None
    np.testing.assert_array_equal(validate_weight([1, 2, 3], 3), [1.0, 2.0, 3.0])  # converted, not computed
    diag = validate_weight(np.diag([4.0, 5.0]), 2)
    assert diag.ndim == 1  # a diagonal matrix is kept as its diagonal
    np.testing.assert_array_equal(diag, [4.0, 5.0])
    W = np.array([[2.0, 1.0], [0.0, 1.0]])
    np.testing.assert_array_equal(validate_weight(W, 2), W)
    np.testing.assert_array_equal(validate_weight([-1.0, 2.0], 2), [-1.0, 2.0])  # nonsingular, any sign


@pytest.mark.parametrize(
    "W, error, match",
    [
        (
            [1.0, 0.0, 2.0],
            SingularWeightError,
            r"W: expected a nonsingular weighting matrix, got zero diagonal entries at rows "
            r"\[1\]",
        ),
        (np.diag([1.0, 0.0, 0.0]), SingularWeightError, r"zero diagonal entries at rows \[1, 2\]"),
        (np.ones((3, 3)), SingularWeightError, "W: expected a nonsingular weighting matrix, got condition number"),
        ([1.0, 2.0], ShapeError, r"W: expected shape \(3,\), got \(2,\)"),
        (np.eye(2), ShapeError, r"W: expected shape \(3, 3\), got \(2, 2\)"),
        ([1.0, np.nan, 1.0], InputError, "W: expected finite values"),
    ],
)
def test_validate_weight_errors(W, error, match):
    with pytest.raises(error, match=match):
        validate_weight(W, 3)


def test_singular_weight_threshold_is_relative():
    """A matrix W counts as singular where s_min <= rows eps s_max (independent of its scale)."""
    rows = 3
    for scale in (1e-8, 1.0, 1e8):
        ok = scale * np.diag([1.0, 1.0, 1.0]) + scale * np.triu(np.ones((3, 3)), 1)  # not diagonal, cond ~ 6
        assert validate_weight(ok, rows) is not None
        U, _ = np.linalg.qr(np.arange(1.0, 10.0).reshape(3, 3) + np.eye(3))
        bad = scale * (U * [1.0, 1.0, 0.1 * rows * EPS]) @ U.T
        with pytest.raises(SingularWeightError):
            validate_weight(bad, rows)


# ---------------------------------------------------------------------- the null-space term


def test_validate_null_forms(rng):
    assert validate_null(None, None, 4) == (None, None)
    assert validate_null(0.5, None, 4) == (0.5, None)
    N = spd(4, rng)
    n, Z = validate_null(N, None, 4)
    np.testing.assert_array_equal(n, N)
    assert Z is None
    Zin = -np.eye(4)  # a raw Z may be indefinite (the paper's form)
    n, Z = validate_null(None, Zin, 4)
    assert n is None
    np.testing.assert_array_equal(Z, Zin)


@pytest.mark.parametrize(
    "null, Z, error, match",
    [
        (0.5, np.eye(4), InputError, "null_compliance, Z: expected at most one of them, got both"),
        (0.0, None, InputError, "null_compliance: expected a positive"),
        (-1.0, None, InputError, "null_compliance: expected a positive"),
        (-np.eye(4), None, NotPositiveDefiniteError, "null_compliance: expected"),
        (np.eye(3), None, ShapeError, r"null_compliance: expected shape \(4, 4\)"),
        (None, np.triu(np.ones((4, 4))), NotSymmetricError, "Z: expected a symmetric matrix"),
        (None, np.eye(3), ShapeError, r"Z: expected shape \(4, 4\), got \(3, 3\)"),
    ],
)
def test_validate_null_errors(null, Z, error, match):
    with pytest.raises(error, match=match):
        validate_null(null, Z, 4)


# ---------------------------------------------------------------------- Problem


def test_problem_attributes_and_W(rng):
    C = spd(3, rng)
    pb = Problem(C)
    assert pb.rows == 3 and pb.Wv is None and pb.null is None and pb.Zm is None and pb.rank_tol is None
    np.testing.assert_array_equal(pb.W, np.eye(3))
    assert Problem(C, [1.0, 1.0, 1.0]).Wv is None  # an all-ones diagonal is the identity
    w = Problem(C, [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(w.W, np.diag([1.0, 2.0, 3.0]))
    Wm = np.array([[1.0, 0.5, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 2.0]])
    full = Problem(C, Wm)
    W = full.W
    np.testing.assert_array_equal(W, Wm)
    W[0, 0] = 9.0  # a copy: the problem keeps its W
    assert full.Wv[0, 0] == 1.0
    assert Problem(C, rank_tol=1e-6).rank_tol == 1e-6
    with pytest.raises(InputError, match="rank_tol"):
        Problem(C, rank_tol=-1.0)


def test_problem_m_from_the_matrix_null_term_and_rows(rng):
    C = spd(3, rng)
    pb = Problem(C, null_compliance=spd(5, rng))
    assert isinstance(pb.null, np.ndarray) and pb.null.shape == (5, 5)
    pbZ = Problem(C, Z=np.eye(4))
    assert pbZ.Zm.shape == (4, 4)
    with pytest.raises(ShapeError, match=r"C_des: expected shape \(4, 4\), got \(3, 3\)"):
        Problem(C, rows=4)
    with pytest.raises(ShapeError, match=r"null_compliance: expected shape \(6, 6\)"):
        Problem(C, null_compliance=spd(5, rng), m=6)


def test_problem_validates_C_des(rng):
    with pytest.raises(NotSymmetricError, match="C_des"):
        Problem(np.triu(np.ones((3, 3))))
    with pytest.raises(NotPositiveDefiniteError, match="C_des"):
        Problem(-np.eye(3))
    assert Problem(np.diag([1.0, 0.0, 1.0])).rows == 3  # semidefinite is allowed


def test_check_jacobian(rng):
    pb = Problem(spd(3, rng), null_compliance=spd(5, rng))
    J = rng.standard_normal((3, 5))
    np.testing.assert_array_equal(pb.check_jacobian(J), J)
    with pytest.raises(ShapeError, match=r"^J: expected shape \(3, n\), got \(4, 5\)"):
        pb.check_jacobian(rng.standard_normal((4, 5)))
    with pytest.raises(
        InputError, match=r"null_compliance: expected shape \(6, 6\) for J of shape \(3, 6\), got \(5, 5\)"
    ):
        pb.check_jacobian(rng.standard_normal((3, 6)))
    with pytest.raises(InputError, match="J: expected at least one row and one column"):
        Problem(spd(3, rng)).check_jacobian(np.zeros((3, 0)))
    with pytest.raises(InputError, match=r"Z: expected shape \(2, 2\) for J"):
        Problem(spd(3, rng), Z=np.eye(5)).check_jacobian(np.zeros((3, 2)))
    J[0, 0] = np.nan
    with pytest.raises(InputError, match="J: expected finite values"):
        pb.check_jacobian(J)


def test_from_validated_keeps_what_it_is_given(rng):
    C, w = spd(3, rng), np.array([1.0, 2.0, 3.0])
    pb = Problem.from_validated(C, w, 0.2, None, 1e-3)
    assert pb.C is C and pb.Wv is w and pb.null == 0.2 and pb.Zm is None and pb.rank_tol == 1e-3


def test_repr(rng):
    C = spd(3, rng)
    assert repr(Problem(C)) == "Problem(rows=3, W=I, null_compliance=None, Z=None)"
    assert repr(Problem(C, [1, 2, 3], null_compliance=0.5)) == "Problem(rows=3, W=diag, null_compliance=0.5, Z=None)"
    text = repr(Problem(C, np.triu(np.ones((3, 3))), null_compliance=np.eye(4)))
    assert text == "Problem(rows=3, W=matrix, null_compliance=matrix, Z=None)"
    assert repr(Problem(C, Z=np.eye(4))).endswith("Z=set)")


# ---------------------------------------------------------------------- what the fast paths derive


def test_c_factor_inverts_C(rng):
    C = spd(4, rng, cond=100.0)
    fac = Problem(C).c_factor
    assert fac is not None and not fac.diagonal
    # F = Lambda^-1/2 Q^T from eigh (eigenvalues to ~ n eps |C| = n eps absolute, here |C| = 1): F^T F
    # and inv(C) agree to ~ n eps cond(C) |C^-1|, cond(C) = |C^-1| = 100; k = 10 n
    np.testing.assert_allclose(fac.F.T @ fac.F, np.linalg.inv(C), rtol=0, atol=10 * 4 * EPS * 100.0 * 100.0)
    assert fac.cond == pytest.approx(100.0, rel=10 * 4 * EPS * 100.0)  # lambda_min = 0.01 to n eps absolute
    A = rng.standard_normal((4, 3))
    np.testing.assert_array_equal(fac.times(A), fac.F @ A)  # the same product
    pb = Problem(C)
    assert pb.c_factor is pb.c_factor  # kept


def test_c_factor_of_a_diagonal_C_is_a_column():
    d = np.array([0.05, 0.01, 0.02])
    fac = Problem(np.diag(d)).c_factor
    assert fac.diagonal and fac.F.shape == (3, 1)
    # 1 / sqrt(d): two correctly rounded operations
    np.testing.assert_allclose(fac.F[:, 0], 1.0 / np.sqrt(d), rtol=2 * EPS)
    assert fac.cond == 5.0  # 0.05 / 0.01 (max / min of the stored diagonal, one division)
    A = np.arange(6.0).reshape(3, 2)
    np.testing.assert_array_equal(fac.times(A), fac.F * A)  # rows scaled: the same products


def test_factors_decline_where_the_fast_paths_must(rng):
    assert Problem(np.diag([1.0, 0.0, 1.0])).c_factor is None  # semidefinite
    p = 4
    # the margin: 100 p^2 eps cond < DEFINITE_MARGIN
    limit = DEFINITE_MARGIN / (100.0 * p * p * EPS)
    assert Problem(np.diag([1.0, 1.0, 1.0, 0.5 / limit])).c_factor is None
    assert Problem(np.diag([1.0, 1.0, 1.0, 2.0 / limit])).c_factor is not None
    Q, _ = np.linalg.qr(rng.standard_normal((p, p)))
    assert Problem((Q * [1.0, 1.0, 1.0, 0.0]) @ Q.T).c_factor is None


def test_definite_factor_direct(rng):
    X = spd(3, rng, cond=10.0)
    fwd = definite_factor(X, 3, inverse=False)
    np.testing.assert_allclose(fwd.F.T @ fwd.F, X, rtol=0, atol=10 * 3 * EPS * np.abs(X).max() * 10.0)
    assert definite_factor(-X, 3, inverse=False) is None
    assert definite_factor(np.zeros((3, 3)), 3, inverse=True) is None


def test_d_factor_is_W_C_W(rng):
    rows, m = 5, 3
    C = spd(rows, rng, cond=10.0)
    w = rng.uniform(0.5, 2.0, rows)
    pb = Problem(C, w)
    fac = pb.d_factor(m)
    D = np.diag(w) @ C @ np.diag(w)
    cond_D = np.linalg.cond(D)
    np.testing.assert_allclose(fac.F.T @ fac.F, D, rtol=0, atol=10 * rows * EPS * np.abs(D).max() * cond_D)
    assert pb.d_factor(m) is fac  # kept per m
    plain = Problem(C).d_factor(m)
    np.testing.assert_allclose(plain.F.T @ plain.F, C, rtol=0, atol=10 * rows * EPS * 10.0)


def test_cond_W_and_fast_limit(rng):
    C = spd(6, rng)
    assert Problem(C).cond_W == 1.0
    assert Problem(C, [1.0, -4.0, 2.0, 1.0, 1.0, 0.5]).cond_W == 8.0  # |w| max / min: one division
    pb = Problem(C)
    assert pb.fast_limit(6, 6) == FAST_COND_SQUARE
    assert pb.fast_limit(6, 7) == FAST_COND_NORMAL and pb.fast_limit(9, 7) == FAST_COND_NORMAL
    # a rank tolerance caps the bound at 0.5 / rank_tol
    assert Problem(C, rank_tol=1e-2).fast_limit(6, 6) == 50.0
    assert Problem(C, rank_tol=1e-12).fast_limit(6, 6) == FAST_COND_SQUARE
