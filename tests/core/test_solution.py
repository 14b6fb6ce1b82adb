"""What a solve returns (core/solution.py): the Fig. 2 case rule, the numerical rank, the cost of
eq. (11), the guarded SPD inverse, ``describe`` and the deferred fields of ComplianceSolution.

References are computed independently (explicit W matrices, numpy's pinv and inv, loops by hand);
tolerances are a few rounding steps of the magnitudes involved.
"""

from __future__ import annotations

import dataclasses
import pickle

import numpy as np
import pytest

import multipoint_ctrl as mpc
from multipoint_ctrl.core.solution import (
    ComplianceSolution,
    ConstraintCase,
    classify,
    describe,
    numerical_rank,
    spd_inverse,
    weighted_cost,
)

EPS = np.finfo(float).eps


def random_orthogonal(n: int, rng) -> np.ndarray:
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    return Q


def jacobian_with(rows: int, m: int, s, rng) -> np.ndarray:
    """A rows x m matrix with singular values ``s`` (the rest zero)."""
    U, V = random_orthogonal(rows, rng), random_orthogonal(m, rng)
    S = np.zeros((rows, m))
    S[: len(s), : len(s)] = np.diag(s)
    return U @ S @ V.T


def spd(n: int, rng, cond: float = 10.0) -> np.ndarray:
    Q = random_orthogonal(n, rng)
    return (Q * np.logspace(0, -np.log10(cond), n)) @ Q.T


# ---------------------------------------------------------------------- the case rule and the rank


def test_classify_table():
    assert classify(6, 7, 6) is ConstraintCase.UNDER_CONSTRAINED
    assert classify(6, 6, 6) is ConstraintCase.SQUARE
    assert classify(18, 7, 7) is ConstraintCase.OVER_CONSTRAINED
    assert classify(6, 7, 4) is ConstraintCase.SINGULAR
    assert classify(6, 6, 5) is ConstraintCase.SINGULAR
    assert classify(18, 7, 6) is ConstraintCase.SINGULAR


def test_classify_every_shape_and_rank():
    """Fig. 2: singular where p < min(rows, m), else by the shape alone."""
    for rows in range(1, 8):
        for m in range(1, 8):
            for p in range(min(rows, m) + 1):
                case = classify(rows, m, p)
                if p < min(rows, m):
                    assert case is ConstraintCase.SINGULAR
                elif rows < m:
                    assert case is ConstraintCase.UNDER_CONSTRAINED
                elif rows > m:
                    assert case is ConstraintCase.OVER_CONSTRAINED
                else:
                    assert case is ConstraintCase.SQUARE


def test_constraint_case_is_a_str_enum_with_the_papers_names():
    assert [c.value for c in ConstraintCase] == ["under-constrained", "square", "over-constrained", "singular"]
    assert ConstraintCase("square") is ConstraintCase.SQUARE and ConstraintCase.SINGULAR == "singular"


def test_numerical_rank_default_tolerance_is_strict():
    rows, m = 6, 8
    tol = max(rows, m) * EPS  # the documented default, relative to s_max
    s = np.array([2.0, 1.0, 2.0 * tol * 1.01, 2.0 * tol, 2.0 * tol * 0.99, 0.0])
    assert numerical_rank(s, rows, m, None) == 3  # a value equal to the tolerance counts as zero
    assert numerical_rank(s, rows, m, 0.4) == 2  # 1.0 > 0.4 * 2
    assert numerical_rank(s, rows, m, 0.5) == 1  # 1.0 is not above 0.5 * 2
    assert numerical_rank(np.zeros(0), rows, m, None) == 0
    assert numerical_rank(np.zeros(3), 3, 3, None) == 0  # J = 0: no value above 0


# ---------------------------------------------------------------------- the cost of eq. (11)


def test_weighted_cost_forms_agree_with_the_explicit_W(rng):
    rows = 5
    C, C_ach = spd(rows, rng), spd(rows, rng)
    D = C - C_ach
    w = rng.uniform(0.5, 3.0, rows)
    Wm = rng.standard_normal((rows, rows)) + 3 * np.eye(rows)
    # each entry: a product of three factors, then a sum of rows^2 squares (a few rounding steps each)
    tol = 4 * rows * rows * EPS
    assert weighted_cost(C, C_ach, None) == pytest.approx(np.sqrt(np.sum(D * D)), rel=tol)
    by_hand = np.sqrt(sum((w[i] * D[i, j] * w[j]) ** 2 for i in range(rows) for j in range(rows)))
    assert weighted_cost(C, C_ach, w) == pytest.approx(by_hand, rel=tol)
    explicit = np.linalg.norm(np.diag(w) @ D @ np.diag(w).T)
    assert weighted_cost(C, C_ach, np.diag(w)) == pytest.approx(explicit, rel=tol)
    full = np.linalg.norm(Wm @ D @ Wm.T)
    # W D W^T: two products of rows terms, rounding relative to |W| |D| |W| (cond of the sum)
    scale = np.linalg.norm(np.abs(Wm) @ np.abs(D) @ np.abs(Wm).T)
    assert weighted_cost(C, C_ach, Wm) == pytest.approx(full, abs=tol * scale)
    assert weighted_cost(C, C, Wm) == 0.0  # C - C is exactly zero
    assert isinstance(weighted_cost(C, C_ach, w), float)


# ---------------------------------------------------------------------- the guarded SPD inverse


@pytest.mark.parametrize("cond", [1.0, 1e3, 1e8, 1e11])
def test_spd_inverse_inverts(rng, cond):
    n = 6
    A = spd(n, rng, cond)
    A_inv = spd_inverse(A)
    assert A_inv is not None
    # Cholesky inverse: residual ~ n eps cond(A) (Higham, ch. 14); 10 n eps cond as the bound
    np.testing.assert_allclose(A @ A_inv, np.eye(n), rtol=0, atol=10 * n * EPS * cond)
    np.testing.assert_allclose(A_inv, np.linalg.inv(A), rtol=0, atol=10 * n * EPS * cond * np.abs(A_inv).max())


def test_spd_inverse_refuses_singular_and_indefinite(rng):
    n = 5
    Q = random_orthogonal(n, rng)
    indefinite = (Q * [1.0, 0.5, 0.2, 0.1, -0.1]) @ Q.T
    assert spd_inverse(indefinite) is None  # Cholesky fails
    semidefinite = (Q * [1.0, 0.5, 0.2, 0.1, 0.0]) @ Q.T
    assert spd_inverse(semidefinite) is None  # round-off may leave a tiny pivot: the size test refuses it
    # cond ~ 1e14 is beyond the documented limit 1 / (100 n eps) ~ 9e12 (Frobenius norms, so ~ n^2 more)
    near = (Q * [1.0, 0.5, 0.2, 0.1, 1e-14]) @ Q.T
    assert spd_inverse(near) is None
    assert spd_inverse(np.zeros((n, n))) is None
    empty = spd_inverse(np.zeros((0, 0)))
    assert empty is not None and empty.shape == (0, 0)


# ---------------------------------------------------------------------- describe


@pytest.mark.parametrize(
    "rows, m, s",
    [(6, 9, [3.0, 2.0, 1.5, 1.0, 0.6, 0.3]), (6, 6, [2.0, 1.0, 0.5, 0.5, 0.4, 0.1]), (9, 5, [4, 2, 1, 0.5, 0.2])],
)
def test_describe_fields_from_an_independent_svd(rows, m, s, rng):
    J = jacobian_with(rows, m, s, rng)
    C = spd(rows, rng)
    w = rng.uniform(0.5, 2.0, rows)
    C_joint = spd(m, rng)
    K_joint = np.linalg.inv(C_joint)
    sol = describe(J, C, w, None, C_joint, K_joint)
    p = len(s)
    assert sol.rank == p and sol.case is classify(rows, m, p)
    assert sol.C_joint is C_joint and sol.K_joint is K_joint and sol.K_joint_reason is None
    # products of up to three factors of size s_max: a few rounding steps of s_max^2 |C_joint| per term
    tol = 10 * max(rows, m) * EPS * max(s) ** 2 * np.abs(C_joint).max()
    np.testing.assert_allclose(sol.C_achieved, J @ C_joint @ J.T, rtol=0, atol=tol)
    D = C - J @ C_joint @ J.T
    assert sol.cost == pytest.approx(np.linalg.norm(np.diag(w) @ D @ np.diag(w)), abs=tol * np.abs(w).max() ** 2 * rows)
    # against the singular values J was made with (J = U S V^T rounds too): backward stable, eps s_max each
    s_all = np.r_[s, np.zeros(min(rows, m) - p)]
    np.testing.assert_allclose(sol.singular_values, s_all, rtol=0, atol=10 * max(rows, m) * EPS * max(s))
    np.testing.assert_allclose(sol.J_a @ sol.J_b, J, rtol=0, atol=10 * max(rows, m) * EPS * max(s))
    np.testing.assert_allclose(sol.J_b @ sol.J_b.T, np.eye(p), rtol=0, atol=10 * m * EPS)
    np.testing.assert_allclose(sol.C_jb, sol.J_b @ C_joint @ sol.J_b.T, rtol=0, atol=tol)
    # the row-space projector against numpy's pseudo-inverse (cond(J) = s_max / s_min)
    cond = max(s) / min(s)
    np.testing.assert_allclose(sol.null_projector, np.linalg.pinv(J) @ J, rtol=0, atol=10 * m * EPS * cond)


def test_describe_counts_the_rank_with_the_tolerance_given(rng):
    J = jacobian_with(6, 7, [1.0, 1.0, 1.0, 1.0, 1.0, 1e-6], rng)
    C, C_joint = spd(6, rng), spd(7, rng)
    assert describe(J, C, None, None, C_joint, None).rank == 6
    cut = describe(J, C, None, 1e-4, C_joint, None, "reason")
    assert cut.rank == 5 and cut.case is ConstraintCase.SINGULAR and cut.K_joint_reason == "reason"
    assert cut.J_b.shape == (5, 7) and cut.J_a.shape == (6, 5) and cut.C_jb.shape == (5, 5)


# ---------------------------------------------------------------------- the deferred fields


class CountingLazy:
    """A LazyFields that counts its calls and returns fixed arrays."""

    def __init__(self, m: int, rows: int):
        self.calls = {"c_joint": 0, "achieved": 0, "decomposition": 0}
        self.C = np.eye(m)
        self.C_ach, self.cost = np.full((rows, rows), 2.0), 0.25
        self.dec = (np.ones((rows, m)), np.eye(m), np.arange(m, 0, -1.0), 3 * np.eye(m))

    def c_joint(self):
        self.calls["c_joint"] += 1
        return self.C

    def achieved(self, C_joint):
        assert C_joint is self.C
        self.calls["achieved"] += 1
        return self.C_ach, self.cost

    def decomposition(self, C_joint):
        assert C_joint is self.C
        self.calls["decomposition"] += 1
        return self.dec


def test_deferred_fields_are_computed_once_on_first_access():
    lazy = CountingLazy(3, 4)
    sol = ComplianceSolution.deferred(np.eye(3), 3, ConstraintCase.OVER_CONSTRAINED, None, lazy)
    assert lazy.calls == {"c_joint": 0, "achieved": 0, "decomposition": 0}
    assert sol.rank == 3 and sol.case is ConstraintCase.OVER_CONSTRAINED and sol.K_joint_reason is None
    assert sol.cost == 0.25 and sol.C_achieved is lazy.C_ach  # one call gives both
    assert lazy.calls == {"c_joint": 1, "achieved": 1, "decomposition": 0}
    assert sol.singular_values is lazy.dec[2] and sol.J_a is lazy.dec[0] and sol.J_b is lazy.dec[1]
    assert sol.C_jb is lazy.dec[3]
    for _ in range(3):
        sol.C_joint, sol.cost, sol.C_jb, sol.J_a  # noqa: B018 - kept: no more calls
    assert lazy.calls == {"c_joint": 1, "achieved": 1, "decomposition": 1}


def test_unknown_attributes_raise_attribute_error():
    sol = ComplianceSolution.deferred(None, 1, ConstraintCase.SINGULAR, "why", CountingLazy(2, 2))
    with pytest.raises(AttributeError, match="'ComplianceSolution' object has no attribute 'K_joint_inverse'"):
        sol.K_joint_inverse  # noqa: B018
    assert not hasattr(sol, "_private")
    full = describe(np.eye(2), np.eye(2), None, None, np.eye(2), np.eye(2))
    with pytest.raises(AttributeError, match="no attribute 'C_j'"):
        full.C_j  # noqa: B018


def test_pickling_a_deferred_solution_computes_and_keeps_every_field():
    lazy = CountingLazy(3, 4)
    sol = ComplianceSolution.deferred(np.eye(3), 3, ConstraintCase.OVER_CONSTRAINED, None, lazy)
    copy = pickle.loads(pickle.dumps(sol))
    assert "_lazy" not in vars(copy)
    assert {f.name for f in dataclasses.fields(ComplianceSolution)} <= set(vars(copy))
    # stored arrays, copied by pickle: exact
    np.testing.assert_array_equal(copy.C_achieved, lazy.C_ach)
    np.testing.assert_array_equal(copy.singular_values, lazy.dec[2])
    assert copy.cost == 0.25


def test_deferred_fields_are_ordinary_fields(paper_mp, paper_q):
    J, C = paper_mp.jacobian(paper_q), np.array(paper_mp.C_des)
    sol = mpc.solve_joint_compliance(J, C, null_compliance=0.1)
    assert "C_joint" not in vars(sol)  # deferred until asked for
    C_joint = sol.C_joint
    assert sol.C_joint is C_joint  # computed once
    with pytest.raises(AttributeError):
        sol.C_joint = C_joint  # frozen
    copy = pickle.loads(pickle.dumps(sol))
    np.testing.assert_array_equal(copy.C_jb, sol.C_jb)  # a pickled copy of the stored array: exact
    assert repr(copy) == repr(sol)

    assert [f.name for f in dataclasses.fields(sol)][:6] == ["C_joint", "K_joint", "rank", "case", "C_achieved", "cost"]
    again = dataclasses.replace(sol)
    np.testing.assert_array_equal(again.C_achieved, sol.C_achieved)  # replace() copies the field: exact


def test_repr():
    ok = describe(np.eye(2, 3), np.eye(2), None, None, np.eye(3), np.eye(3))
    assert repr(ok) == "ComplianceSolution(case='under-constrained', rows=2, m=3, rank=2, cost=0, K_joint=ok)"
    none = describe(np.zeros((2, 2)), np.eye(2), None, None, np.eye(2), None, "singular")
    assert repr(none) == "ComplianceSolution(case='singular', rows=2, m=2, rank=0, cost=1.41, K_joint=None)"
