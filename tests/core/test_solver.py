"""The solver (compliance.py): eq. (7)-(16) in every case of Fig. 2, against independent references.

References used here, none of them the solver's own code path:

* the defining property ``J C_j J^T = C*`` where ``J`` has full row rank;
* scipy's least-squares optimiser minimising eq. (11) over symmetric ``C_jb`` (upper triangle as
  parameters), where it has not;
* a literal transcription of eq. (14)-(16) with ``np.linalg.inv`` / ``np.linalg.pinv`` on a different
  maximum rank decomposition (a column basis of ``J``, found by pivoted QR, instead of the SVD).

Tolerances scale with ``eps`` and the conditioning of the data: with ``kappa = cond(J)`` the solution
``C_j ~ J^+ C* J^+T`` carries relative round-off ``~ eps kappa^2``.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
import scipy.optimize

import multipoint_ctrl as mpc
from multipoint_ctrl import ConstraintCase, solve_joint_compliance
from multipoint_ctrl.core.fast_paths import stiffness_kernel
from multipoint_ctrl.core.problem import Problem
from multipoint_ctrl.core.solution import describe

EPS = np.finfo(float).eps


# ---------------------------------------------------------------------- test data


def orthogonal(n: int, rng) -> np.ndarray:
    Q, R = np.linalg.qr(rng.standard_normal((n, n)))
    return Q * np.sign(np.diagonal(R))


def jacobian_with(rows: int, m: int, singular_values, rng) -> np.ndarray:
    """A random ``rows x m`` matrix with the given nonzero singular values (its rank = their count)."""
    s = np.asarray(singular_values, dtype=float)
    U = orthogonal(rows, rng)[:, : s.size]
    V = orthogonal(m, rng)[:, : s.size]
    return (U * s) @ V.T


def spd(n: int, rng, floor: float = 0.1) -> np.ndarray:
    A = rng.standard_normal((n, n))
    return A @ A.T / n + floor * np.eye(n)


def block_spd(blocks: int, size: int, rng) -> np.ndarray:
    """Block-diagonal SPD ``C*`` of ``blocks`` points with ``size`` rows each (the usual use)."""
    return scipy.linalg.block_diag(*[0.01 * spd(size, rng) for _ in range(blocks)])


#: (label, rows, m, singular values, expected case). Rows are multiples of 3 where possible, as for
#: planar points; the singular values fix rank and conditioning.
CASES = [
    ("under", 6, 9, [3.0, 2.0, 1.5, 1.0, 0.6, 0.3], ConstraintCase.UNDER_CONSTRAINED),
    ("square", 6, 6, [2.0, 1.7, 1.0, 0.8, 0.5, 0.1], ConstraintCase.SQUARE),
    ("over", 12, 5, [4.0, 2.0, 1.0, 0.7, 0.2], ConstraintCase.OVER_CONSTRAINED),
    ("singular_tall", 9, 6, [3.0, 1.0, 0.8, 0.4], ConstraintCase.SINGULAR),
    ("singular_wide", 6, 7, [2.0, 1.0, 0.5, 0.25], ConstraintCase.SINGULAR),
]
FULL_ROW_RANK = [c for c in CASES if c[4] in (ConstraintCase.UNDER_CONSTRAINED, ConstraintCase.SQUARE)]
LEAST_SQUARES = [c for c in CASES if c[4] in (ConstraintCase.OVER_CONSTRAINED, ConstraintCase.SINGULAR)]


def make(case, rng):
    label, rows, m, s, expected = case
    J = jacobian_with(rows, m, s, rng)
    C = block_spd(rows // 3, 3, rng)
    return J, C, np.array(s), expected


def weights(rows: int, rng) -> np.ndarray:
    return rng.uniform(0.5, 3.0, rows)


def cond(s) -> float:
    s = np.asarray(s)
    return float(s.max() / s.min())


# ---------------------------------------------------------------------- independent references


def column_basis_decomposition(J: np.ndarray):
    """A maximum rank decomposition (eq. 7) different from the solver's SVD one: ``J_a`` = ``p``
    linearly independent columns of ``J`` (pivoted QR), ``J_b`` the coefficients of all columns in
    that basis."""
    p = np.linalg.matrix_rank(J)
    _, _, piv = scipy.linalg.qr(J, pivoting=True)
    J_a = J[:, np.sort(piv[:p])]
    J_b = np.linalg.lstsq(J_a, J, rcond=None)[0]
    return J_a, J_b


def literal_solution(J_a, J_b, C, W=None, Z=None):
    """Eq. (14)-(16) as printed, with ``inv`` for eq. (15) and ``pinv`` for ``J_b^+``."""
    rows, m = J_a.shape[0], J_b.shape[1]
    W = np.eye(rows) if W is None else (np.diag(W) if np.ndim(W) == 1 else W)
    WJa = W @ J_a
    WJa_sharp = np.linalg.inv(WJa.T @ WJa) @ WJa.T  # eq. (15)
    C_jb = WJa_sharp @ W @ C @ W.T @ WJa_sharp.T  # eq. (14)
    Jb_plus = np.linalg.pinv(J_b)
    P = Jb_plus @ J_b
    Zm = np.zeros((m, m)) if Z is None else Z
    return Jb_plus @ C_jb @ Jb_plus.T + (Zm - P @ Zm @ P.T)  # eq. (16)


def cost_G(J, C_joint, C, W=None) -> float:
    """Eq. (11)-(12): ``||W (C* - J C_j J^T) W^T||_F``."""
    W = np.eye(J.shape[0]) if W is None else (np.diag(W) if np.ndim(W) == 1 else W)
    R = W @ (C - J @ C_joint @ J.T) @ W.T
    return float(np.sqrt(np.trace(R.T @ R)))


def scipy_minimum(J, C, W=None) -> float:
    """The minimum of eq. (11) over symmetric ``C_jb`` (p x p, parametrised by its upper triangle)
    that ``scipy.optimize.least_squares`` finds, with ``J_a`` a column basis of ``J``."""
    J_a, _ = column_basis_decomposition(J)
    p = J_a.shape[1]
    W = np.eye(J.shape[0]) if W is None else (np.diag(W) if np.ndim(W) == 1 else W)
    iu = np.triu_indices(p)

    def C_jb(x):
        S = np.zeros((p, p))
        S[iu] = x
        return S + np.triu(S, 1).T

    def residual(x):
        return (W @ (C - J_a @ C_jb(x) @ J_a.T) @ W.T).ravel()

    result = scipy.optimize.least_squares(
        residual, np.zeros(iu[0].size), method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15
    )
    assert result.success, result.message
    return float(np.linalg.norm(residual(result.x)))


def random_symmetric(n, rng) -> np.ndarray:
    A = rng.standard_normal((n, n))
    return 0.5 * (A + A.T)


# ---------------------------------------------------------------------- cases and rank


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_case_and_rank(case, rng):
    J, C, s, expected = make(case, rng)
    sol = solve_joint_compliance(J, C, null_compliance=0.2)
    assert sol.rank == s.size
    assert sol.case is expected
    assert isinstance(sol.case, str) and sol.case == expected.value
    assert sol.C_joint.shape == (J.shape[1],) * 2
    assert sol.C_achieved.shape == C.shape
    assert sol.C_jb.shape == (s.size, s.size)


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_rank_decomposition_fields(case, rng):
    """``J = J_a J_b`` (eq. 7), ``J_b`` with orthonormal rows, ``P`` the row-space projector."""
    J, C, s, _ = make(case, rng)
    sol = solve_joint_compliance(J, C)
    p = s.size
    assert sol.J_a.shape == (J.shape[0], p) and sol.J_b.shape == (p, J.shape[1])
    tol = 10 * max(J.shape) * EPS * s.max()
    np.testing.assert_allclose(sol.J_a @ sol.J_b, J, rtol=0, atol=tol)
    np.testing.assert_allclose(sol.J_b @ sol.J_b.T, np.eye(p), rtol=0, atol=10 * J.shape[1] * EPS)
    P = sol.null_projector
    np.testing.assert_allclose(P, np.linalg.pinv(J) @ J, rtol=0, atol=10 * J.shape[1] * EPS * cond(s))
    np.testing.assert_allclose(sol.singular_values[:p], s, rtol=10 * max(J.shape) * EPS * cond(s))


def test_rank_tolerance_default_and_explicit(rng):
    """Singular values count above ``rank_tol * s_max``, default ``max(rows, m) * eps``."""
    rows, m = 6, 8
    default = max(rows, m) * EPS
    above = jacobian_with(rows, m, [1.0] * 5 + [100 * default], rng)
    below = jacobian_with(rows, m, [1.0] * 5 + [default / 100], rng)
    C = block_spd(2, 3, rng)
    assert solve_joint_compliance(above, C).rank == 6
    assert solve_joint_compliance(below, C).rank == 5
    small = jacobian_with(rows, m, [1.0] * 5 + [1e-6], rng)
    assert solve_joint_compliance(small, C).rank == 6
    sol = solve_joint_compliance(small, C, rank_tol=1e-4)
    assert sol.rank == 5 and sol.case is ConstraintCase.SINGULAR


# ---------------------------------------------------------------------- exact cases


@pytest.mark.parametrize("case", FULL_ROW_RANK, ids=[c[0] for c in FULL_ROW_RANK])
def test_full_row_rank_achieves_C_des(case, rng):
    """Under-constrained and square: ``J C_joint J^T == C*`` to round-off (eq. 17)."""
    J, C, s, _ = make(case, rng)
    for null in (None, 0.3, spd(J.shape[1], rng)):
        sol = solve_joint_compliance(J, C, null_compliance=null)
        achieved = J @ sol.C_joint @ J.T
        tol = 10 * J.shape[0] * EPS * cond(s) ** 2 * np.abs(C).max()
        np.testing.assert_allclose(achieved, C, rtol=0, atol=tol)
        np.testing.assert_allclose(sol.C_achieved, C, rtol=0, atol=tol)
        assert sol.cost <= tol * J.shape[0]


def test_square_case_is_inverse_of_J(rng):
    """Square and nonsingular: ``C_j = J^-1 C* J^-T`` and ``K_j = J^T C*^-1 J``."""
    J, C, s, _ = make(CASES[1], rng)
    sol = solve_joint_compliance(J, C)
    Jinv = np.linalg.inv(J)
    tol = 10 * J.shape[0] * EPS * cond(s) ** 2
    np.testing.assert_allclose(sol.C_joint, Jinv @ C @ Jinv.T, rtol=0, atol=tol * np.abs(sol.C_joint).max())
    K = J.T @ np.linalg.inv(C) @ J
    np.testing.assert_allclose(sol.K_joint, K, rtol=0, atol=tol * np.abs(K).max())


# ---------------------------------------------------------------------- least-squares cases


@pytest.mark.parametrize("weighted", [False, True], ids=["W=I", "W=diag"])
@pytest.mark.parametrize("case", LEAST_SQUARES, ids=[c[0] for c in LEAST_SQUARES])
def test_cost_is_scipy_minimum(case, weighted, rng):
    """Over-constrained and singular: ``cost`` is the minimum of eq. (11) scipy's optimiser finds."""
    J, C, s, _ = make(case, rng)
    W = weights(J.shape[0], rng) if weighted else None
    sol = solve_joint_compliance(J, C, W)
    assert sol.cost > 1e3 * EPS  # these problems have no exact solution
    # G is stationary at the minimum, so optimiser errors in C_jb enter G squared; round-off in
    # evaluating G itself is ~ rows eps ||W C* W^T||.
    tol = 100 * J.shape[0] * EPS * cond(s) ** 2 * max(sol.cost, np.abs(C).max())
    assert sol.cost == pytest.approx(scipy_minimum(J, C, W), abs=tol)
    assert sol.cost == pytest.approx(cost_G(J, sol.C_joint, C, W), abs=tol)


@pytest.mark.parametrize("case", LEAST_SQUARES, ids=[c[0] for c in LEAST_SQUARES])
def test_no_symmetric_perturbation_does_better(case, rng):
    """At the minimum of eq. (11) the gradient vanishes, so for any symmetric ``dC``
    ``G(C_j + dC)^2 = G(C_j)^2 + ||W J dC J^T W^T||^2`` exactly (no first-order term)."""
    J, C, s, _ = make(case, rng)
    W = np.diag(weights(J.shape[0], rng))
    sol = solve_joint_compliance(J, C, W)
    G0 = cost_G(J, sol.C_joint, C, W)
    for _ in range(20):
        dC = random_symmetric(J.shape[1], rng)
        dC *= 1e-3 * sol.cost / np.linalg.norm(W @ J @ dC @ J.T @ W.T)
        G1 = cost_G(J, sol.C_joint + dC, C, W)
        second_order = np.linalg.norm(W @ J @ dC @ J.T @ W.T) ** 2
        assert G1 >= G0
        # A first-order term 2 <R, W J dC J^T W^T> would be ~ 1e-3 G0^2, a thousand times the
        # second-order one; round-off is ~ rows eps kappa^2 G0^2.
        tol = 100 * J.shape[0] * EPS * cond(s) ** 2 * G0**2
        assert G1**2 - G0**2 == pytest.approx(second_order, abs=tol)


W_FORMS = ["none", "vector", "diag_matrix", "full_matrix"]


def w_form(form: str, rows: int, rng):
    if form == "none":
        return None
    w = weights(rows, rng)
    if form == "vector":
        return w
    if form == "diag_matrix":
        return np.diag(w)
    return np.diag(w) + 0.2 * rng.standard_normal((rows, rows))  # nonsingular, not diagonal


@pytest.mark.parametrize("form", W_FORMS)
@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_matches_literal_eq_14_16(case, form, rng):
    """The solver against eq. (14)-(16) transcribed with inv/pinv on a column-basis decomposition."""
    J, C, s, _ = make(case, rng)
    W = w_form(form, J.shape[0], rng)
    sol = solve_joint_compliance(J, C, W)
    J_a, J_b = column_basis_decomposition(J)
    ref = literal_solution(J_a, J_b, C, W)
    Wm = np.eye(J.shape[0]) if W is None else (np.diag(W) if np.ndim(W) == 1 else W)
    kappa = cond(s) * np.linalg.cond(Wm)
    tol = 100 * J.shape[0] * EPS * kappa**2 * np.abs(ref).max()
    np.testing.assert_allclose(sol.C_joint, ref, rtol=0, atol=tol)
    np.testing.assert_allclose(sol.C_achieved, J @ ref @ J.T, rtol=0, atol=tol * s.max() ** 2)
    assert sol.cost == pytest.approx(cost_G(J, ref, C, W), abs=tol * s.max() ** 2 * np.abs(Wm).max() ** 2 * J.shape[0])


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_independent_of_rank_decomposition(case, rng):
    """Any ``J = (J_a T^-1)(T J_b)`` gives the same ``C_j`` through eq. (14)-(16)."""
    J, C, s, _ = make(case, rng)
    W = weights(J.shape[0], rng)
    sol = solve_joint_compliance(J, C, W)
    p = sol.rank
    T = np.eye(p) + 0.5 * rng.standard_normal((p, p))
    J_a2, J_b2 = sol.J_a @ np.linalg.inv(T), T @ sol.J_b
    ref = literal_solution(J_a2, J_b2, C, W)
    kappa = cond(s) * np.linalg.cond(T) * W.max() / W.min()
    tol = 100 * J.shape[0] * EPS * kappa**2 * np.abs(sol.C_joint).max()
    np.testing.assert_allclose(ref, sol.C_joint, rtol=0, atol=tol)


# ---------------------------------------------------------------------- the weighting matrix


@pytest.mark.parametrize("form", ["vector", "diag_matrix", "full_matrix"])
@pytest.mark.parametrize("case", FULL_ROW_RANK, ids=[c[0] for c in FULL_ROW_RANK])
def test_W_irrelevant_with_full_row_rank(case, form, rng):
    J, C, s, _ = make(case, rng)
    plain = solve_joint_compliance(J, C)
    weighted = solve_joint_compliance(J, C, w_form(form, J.shape[0], rng))
    tol = 10 * J.shape[0] * EPS * cond(s) ** 2 * np.abs(plain.C_joint).max()
    np.testing.assert_allclose(weighted.C_joint, plain.C_joint, rtol=0, atol=tol)


def test_W_favours_heavier_point_when_over_constrained(rng):
    """Four 3-row points, 7 joints: weighting point k more shrinks point k's error.

    With ``D = W R W^T`` and ``R = C* - J C_j J^T``, ``G_W^2 = G_I^2 + H`` where
    ``H = sum (w_i^2 w_j^2 - 1) R_ij^2`` weighs exactly the entries that involve point k. Optimality
    of both solutions gives ``H(C_W) <= H(C_I)`` and ``G_I(C_W) >= G_I(C_I)``.
    """
    J = jacobian_with(12, 7, [3.0, 2.0, 1.6, 1.0, 0.8, 0.5, 0.3], rng)
    C = block_spd(4, 3, rng)
    plain = solve_joint_compliance(J, C)
    for k in range(4):
        w = np.ones(12)
        rows = slice(3 * k, 3 * k + 3)
        w[rows] = 10.0
        heavy = solve_joint_compliance(J, C, w)
        R_plain = C - J @ plain.C_joint @ J.T
        R_heavy = C - J @ heavy.C_joint @ J.T
        factor = np.outer(w, w) ** 2 - 1.0

        assert np.sum(factor * R_heavy**2) < np.sum(factor * R_plain**2)
        assert np.linalg.norm(R_heavy[rows, rows]) < 0.5 * np.linalg.norm(R_plain[rows, rows])
        assert np.linalg.norm(R_heavy) > np.linalg.norm(R_plain)  # the unweighted optimum is W = I
        assert not np.allclose(heavy.C_joint, plain.C_joint)


# ---------------------------------------------------------------------- the null-space term (16)


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_Z_term_is_invisible_at_the_points(case, rng):
    """``J (Z - P Z P^T) J^T = 0``; a raw Z changes ``C_j`` by exactly that bracket."""
    J, C, s, _ = make(case, rng)
    m = J.shape[1]
    Z = random_symmetric(m, rng)
    base = solve_joint_compliance(J, C)
    withZ = solve_joint_compliance(J, C, Z=Z)
    P = np.linalg.pinv(J) @ J  # independent of the solver's J_b
    bracket = Z - P @ Z @ P.T
    tol = 100 * m * EPS * cond(s) * s.max() ** 2 * np.abs(Z).max()
    np.testing.assert_allclose(J @ bracket @ J.T, 0.0, atol=tol)
    Pk = withZ.null_projector
    np.testing.assert_allclose(J @ (Z - Pk @ Z @ Pk.T) @ J.T, 0.0, atol=tol)
    np.testing.assert_allclose(withZ.C_joint - base.C_joint, bracket, rtol=0, atol=tol)
    np.testing.assert_allclose(
        J @ withZ.C_joint @ J.T, J @ base.C_joint @ J.T, rtol=0, atol=tol + 10 * EPS * cond(s) ** 2 * np.abs(C).max()
    )
    if s.size < m:  # there is a null space, and Z shows in it
        assert np.linalg.norm(bracket) > 0.1 * np.linalg.norm(Z)


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_null_compliance_scalar(case, rng):
    """``null_compliance = n``: ``C_j`` SPD, ``K_j C_j = I``, self-motion compliance ``n``."""
    J, C, s, _ = make(case, rng)
    m = J.shape[1]
    n = 0.37
    base = solve_joint_compliance(J, C)
    sol = solve_joint_compliance(J, C, null_compliance=n)
    P = np.linalg.pinv(J) @ J
    tol = 100 * m * EPS * cond(s) ** 2 * max(np.abs(base.C_joint).max(), n)
    np.testing.assert_allclose(sol.C_joint, base.C_joint + n * (np.eye(m) - P), rtol=0, atol=tol)
    assert np.all(np.linalg.eigvalsh(sol.C_joint) > 0)
    assert sol.K_joint is not None and sol.K_joint_reason is None
    kappa_C = np.linalg.cond(sol.C_joint)
    np.testing.assert_allclose(sol.K_joint @ sol.C_joint, np.eye(m), rtol=0, atol=100 * m * EPS * kappa_C)
    np.testing.assert_allclose(sol.K_joint, sol.K_joint.T, rtol=0, atol=0)  # exact: every path symmetrises K
    null_dirs = scipy.linalg.null_space(J)
    if null_dirs.size:
        np.testing.assert_allclose(
            null_dirs.T @ sol.C_joint @ null_dirs, n * np.eye(null_dirs.shape[1]), rtol=0, atol=tol
        )
    np.testing.assert_allclose(sol.C_achieved, base.C_achieved, rtol=0, atol=tol * s.max() ** 2)


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_null_compliance_matrix(case, rng):
    """``null_compliance = N`` (SPD): adds ``(I - P) N (I - P)``; ``C_j`` SPD, ``K_j C_j = I``."""
    J, C, s, _ = make(case, rng)
    m = J.shape[1]
    N = 0.5 * spd(m, rng)
    base = solve_joint_compliance(J, C)
    sol = solve_joint_compliance(J, C, null_compliance=N)
    I_P = np.eye(m) - np.linalg.pinv(J) @ J
    tol = 100 * m * EPS * cond(s) ** 2 * max(np.abs(base.C_joint).max(), np.abs(N).max())
    np.testing.assert_allclose(sol.C_joint, base.C_joint + I_P @ N @ I_P, rtol=0, atol=tol)
    np.linalg.cholesky(sol.C_joint)  # SPD
    assert sol.K_joint is not None
    kappa_C = np.linalg.cond(sol.C_joint)
    np.testing.assert_allclose(sol.K_joint @ sol.C_joint, np.eye(m), rtol=0, atol=100 * m * EPS * kappa_C)


@pytest.mark.parametrize("null", ["scalar", "matrix"])
@pytest.mark.parametrize("form", W_FORMS)
@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_K_joint_inverts_C_joint(case, form, null, rng):
    """``K_joint C_joint = I`` in every case and for every form of ``W`` (each path of eq. 14)."""
    J, C, s, _ = make(case, rng)
    m = J.shape[1]
    sol = solve_joint_compliance(
        J, C, w_form(form, J.shape[0], rng), null_compliance=0.3 if null == "scalar" else 0.5 * spd(m, rng)
    )
    assert sol.K_joint is not None, sol.K_joint_reason
    np.linalg.cholesky(sol.C_joint)
    kappa_C = np.linalg.cond(sol.C_joint)
    np.testing.assert_allclose(sol.K_joint @ sol.C_joint, np.eye(m), rtol=0, atol=100 * m * EPS * kappa_C)


def test_null_compliance_is_an_instance_of_eq_16(rng):
    """``null_compliance = N`` is eq. (16) with ``Z = (I - P) N (I - P)``; ``n`` is ``Z = n I``."""
    J, C, s, _ = make(CASES[0], rng)
    m = J.shape[1]
    N = spd(m, rng)
    P = np.linalg.pinv(J) @ J
    a = solve_joint_compliance(J, C, null_compliance=N)
    b = solve_joint_compliance(J, C, Z=(np.eye(m) - P) @ N @ (np.eye(m) - P))
    c = solve_joint_compliance(J, C, null_compliance=0.25)
    d = solve_joint_compliance(J, C, Z=0.25 * np.eye(m))
    tol = 100 * m * EPS * cond(s) ** 2 * np.abs(N).max()
    np.testing.assert_allclose(a.C_joint, b.C_joint, rtol=0, atol=tol)
    np.testing.assert_allclose(c.C_joint, d.C_joint, rtol=0, atol=tol)
    assert b.K_joint is not None and d.K_joint is not None  # Z that keeps C_j SPD: K exists
    np.testing.assert_allclose(b.K_joint, a.K_joint, rtol=1e6 * EPS * np.linalg.cond(a.C_joint), atol=0)


def test_raw_Z_indefinite_gives_no_K(rng):
    J, C, s, _ = make(CASES[0], rng)
    m = J.shape[1]
    sol = solve_joint_compliance(J, C, Z=-np.eye(m))  # bracket = -(I - P): negative self-motion
    assert np.linalg.eigvalsh(sol.C_joint).min() < 0
    assert sol.K_joint is None
    assert isinstance(sol.K_joint_reason, str) and "Z" in sol.K_joint_reason
    assert "K_joint=None" in repr(sol)


def test_particular_solution_has_no_K_when_redundant(rng):
    """Neither null term and ``p < m``: ``C_j`` (rank p) is singular, so ``K_j`` is None."""
    J, C, s, _ = make(CASES[0], rng)
    sol = solve_joint_compliance(J, C)
    assert np.linalg.matrix_rank(sol.C_joint) == s.size < J.shape[1]
    assert sol.K_joint is None
    assert "null_compliance" in sol.K_joint_reason


def test_particular_solution_has_K_when_full_column_rank(rng):
    J, C, s, _ = make(CASES[2], rng)  # over-constrained, p = m
    sol = solve_joint_compliance(J, C)
    assert sol.K_joint is not None and sol.K_joint_reason is None
    m = J.shape[1]
    np.testing.assert_allclose(
        sol.K_joint @ sol.C_joint, np.eye(m), rtol=0, atol=100 * m * EPS * np.linalg.cond(sol.C_joint)
    )


@pytest.mark.parametrize("shape", [(6, 6), (6, 8)], ids=["square", "under"])
def test_semidefinite_C_des_gives_no_K(shape, rng):
    """``C*`` singular in a direction ``J`` reaches: ``C_jb`` is singular, so ``K_j`` is None and
    the solution says why, whatever the round-off (seeded Jacobians, every one must say so)."""
    C = np.diag([0.05, 0.01, 0.0, 0.05, 0.01, 0.01])
    for _ in range(25):
        s = np.sort(rng.uniform(0.2, 2.0, 6))[::-1]
        J = jacobian_with(*shape, s, rng)
        sol = solve_joint_compliance(J, C, null_compliance=0.1)
        assert sol.K_joint is None and "C_jb" in sol.K_joint_reason
        tol = 10 * 6 * EPS * cond(s) ** 2 * 0.05
        np.testing.assert_allclose(J @ sol.C_joint @ J.T, C, rtol=0, atol=tol)
        raw = solve_joint_compliance(J, C, Z=0.1 * np.eye(shape[1]))  # the same C_j through a raw Z
        assert raw.K_joint is None and raw.K_joint_reason


@pytest.mark.parametrize("s_min", [1e-5, 1e-7, 1e-9])
def test_K_accurate_when_J_is_ill_conditioned(s_min, rng):
    """Near a singular configuration ``C_jb`` is ill-conditioned (``~ cond(J)^2``), but ``K_j`` is
    not: square case ``K_j = J^T C*^-1 J``, whose entries are computed to ``~ eps cond(C*)``."""
    J = jacobian_with(6, 6, [2.0, 1.5, 1.0, 0.7, 0.4, s_min], rng)
    C = block_spd(2, 3, rng)
    sol = solve_joint_compliance(J, C)
    assert sol.rank == 6 and sol.K_joint is not None
    K = J.T @ np.linalg.solve(C, J)
    np.testing.assert_allclose(sol.K_joint, K, rtol=0, atol=1e3 * EPS * np.linalg.cond(C) * np.abs(K).max())


# ---------------------------------------------------------------------- validation


def _J_C(rng):
    J = jacobian_with(6, 7, [2.0, 1.5, 1.0, 0.8, 0.6, 0.4], rng)
    return J, block_spd(2, 3, rng)


def _raises(exc, argument, fn, *args, **kwargs):
    with pytest.raises(exc) as info:
        fn(*args, **kwargs)
    assert isinstance(info.value, mpc.MultipointCtrlError)
    assert isinstance(info.value, ValueError)
    assert str(info.value).startswith(argument), str(info.value)
    return info.value


def test_validation_shapes(rng):
    J, C = _J_C(rng)
    _raises(mpc.ShapeError, "J", solve_joint_compliance, J[0], C)
    _raises(mpc.ShapeError, "J", solve_joint_compliance, J[None], C)
    _raises(mpc.InputError, "J", solve_joint_compliance, np.zeros((0, 7)), np.zeros((0, 0)))
    _raises(mpc.ShapeError, "C_des", solve_joint_compliance, J, C[:5, :5])
    _raises(mpc.ShapeError, "C_des", solve_joint_compliance, J, np.diagonal(C))
    _raises(mpc.ShapeError, "W", solve_joint_compliance, J, C, np.ones(5))
    _raises(mpc.ShapeError, "W", solve_joint_compliance, J, C, np.eye(7))
    _raises(mpc.ShapeError, "null_compliance", solve_joint_compliance, J, C, null_compliance=np.eye(6))
    _raises(mpc.ShapeError, "Z", solve_joint_compliance, J, C, Z=np.eye(6))
    _raises(mpc.InputError, "J", solve_joint_compliance, "not a matrix", C)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("argument", ["J", "C_des", "W", "null_compliance", "Z"])
def test_validation_not_finite(argument, bad, rng):
    J, C = _J_C(rng)
    args = {"J": J, "C_des": C, "W": np.ones(6), "null_compliance": None, "Z": None}
    if argument in ("null_compliance", "Z"):
        args[argument] = np.eye(7)
    target = args[argument].copy()
    target[(1, 1) if target.ndim == 2 else 1] = bad
    args[argument] = target
    err = _raises(
        mpc.NotFiniteError,
        argument,
        solve_joint_compliance,
        args["J"],
        args["C_des"],
        args["W"],
        null_compliance=args["null_compliance"],
        Z=args["Z"],
    )
    assert err.count == 1


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_validation_not_finite_scalars(bad, rng):
    J, C = _J_C(rng)
    _raises(mpc.InputError, "null_compliance", solve_joint_compliance, J, C, null_compliance=bad)
    _raises(mpc.InputError, "rank_tol", solve_joint_compliance, J, C, rank_tol=bad)


def test_validation_C_des_symmetry_and_definiteness(rng):
    J, C = _J_C(rng)
    nonsym = C.copy()
    nonsym[0, 1] += 1e-3
    err = _raises(mpc.NotSymmetricError, "C_des", solve_joint_compliance, J, nonsym)
    assert err.asymmetry == pytest.approx(1e-3)
    indefinite = C.copy()
    indefinite[2, 2] = -0.01
    _raises(mpc.NotPositiveDefiniteError, "C_des", solve_joint_compliance, J, np.diag(np.diagonal(indefinite)))
    v = rng.standard_normal(6)
    _raises(mpc.NotPositiveDefiniteError, "C_des", solve_joint_compliance, J, C - 10 * np.outer(v, v))
    # semidefinite is allowed (a zero compliance row), and so is round-off asymmetry
    solve_joint_compliance(J, np.diag([0.05, 0.01, 0.0, 0.05, 0.01, 0.01]))
    roundoff = C.copy()
    roundoff[0, 1] += 10 * EPS * np.abs(C).max()
    solve_joint_compliance(J, roundoff)


def test_validation_singular_W(rng):
    J, C = _J_C(rng)
    w = np.ones(6)
    w[3] = 0.0
    _raises(mpc.SingularWeightError, "W", solve_joint_compliance, J, C, w)
    _raises(mpc.SingularWeightError, "W", solve_joint_compliance, J, C, np.diag(w))
    A = rng.standard_normal((6, 5))
    _raises(mpc.SingularWeightError, "W", solve_joint_compliance, J, C, A @ A.T)


def test_validation_null_compliance_and_Z(rng):
    J, C = _J_C(rng)
    for bad in (0.0, -0.1, "soft"):
        _raises(mpc.InputError, "null_compliance", solve_joint_compliance, J, C, null_compliance=bad)
    v = rng.standard_normal(7)
    _raises(
        mpc.NotPositiveDefiniteError,
        "null_compliance",
        solve_joint_compliance,
        J,
        C,
        null_compliance=np.eye(7) - 2 * np.outer(v, v) / (v @ v),
    )
    _raises(
        mpc.NotPositiveDefiniteError,
        "null_compliance",
        solve_joint_compliance,
        J,
        C,
        null_compliance=np.diag([1.0] * 6 + [0.0]),
    )
    nonsym = np.eye(7)
    nonsym[0, 3] = 0.5
    _raises(mpc.NotSymmetricError, "null_compliance", solve_joint_compliance, J, C, null_compliance=nonsym)
    _raises(mpc.NotSymmetricError, "Z", solve_joint_compliance, J, C, Z=nonsym)
    err = _raises(mpc.InputError, "null_compliance", solve_joint_compliance, J, C, null_compliance=0.1, Z=np.eye(7))
    assert "Z" in str(err)


def test_validation_rank_tol(rng):
    J, C = _J_C(rng)
    for bad in (0.0, -1e-6, "tight"):
        _raises(mpc.InputError, "rank_tol", solve_joint_compliance, J, C, rank_tol=bad)


def test_inputs_not_modified(rng):
    J, C = _J_C(rng)
    W, N = weights(6, rng), spd(7, rng)
    copies = [a.copy() for a in (J, C, W, N)]
    solve_joint_compliance(J, C, W, null_compliance=N)
    for a, b in zip((J, C, W, N), copies, strict=True):
        np.testing.assert_array_equal(a, b)


def test_repr_is_readable(rng):
    J, C = _J_C(rng)
    text = repr(solve_joint_compliance(J, C, null_compliance=0.1))
    assert "under-constrained" in text and "rank=6" in text and "K_joint=ok" in text


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_unweighted_optimum_is_projection(case, rng):
    """With ``W = I`` the closest ``J C_j J^T`` to ``C*`` is ``Pi C* Pi``, ``Pi`` the orthogonal
    projector onto the range of ``J`` (for full row rank, ``Pi = I``)."""
    J, C, s, _ = make(case, rng)
    sol = solve_joint_compliance(J, C)
    U = scipy.linalg.orth(J)
    Pi = U @ U.T
    tol = 100 * J.shape[0] * EPS * cond(s) ** 2 * np.abs(C).max()
    np.testing.assert_allclose(J @ sol.C_joint @ J.T, Pi @ C @ Pi, rtol=0, atol=tol)
    assert sol.cost == pytest.approx(np.linalg.norm(C - Pi @ C @ Pi), abs=tol * J.shape[0])


# ---------------------------------------------------------------------- inputs at the edge of floating point (fuzzed)


def test_weights_beyond_the_floating_point_range_are_refused(rng):
    """W = 1e155 overflowed W C* W^T: K_joint came out ~0 and the cost NaN. W sets priorities only."""
    J, C = rng.standard_normal((9, 6)), np.diag(rng.uniform(0.01, 0.05, 9))
    ref = solve_joint_compliance(J, C, np.ones(9))
    for W in (np.full(9, 1e155), np.full(9, 1e-60), 1e60 * np.diag(rng.uniform(1, 2, 9)) + 1e58):
        with pytest.raises(mpc.InputError, match=r"^W: expected weights of magnitude 1e-50 to 1e\+50") as info:
            solve_joint_compliance(J, C, W)
        assert "largest" in str(info.value) or "smallest" in str(info.value)
    for scale in (1e50, 1e-50):  # at the bound: the same C_j, K_j as unit weights
        sol = solve_joint_compliance(J, C, np.full(9, scale))
        assert np.isfinite(sol.cost)
        np.testing.assert_allclose(sol.K_joint, ref.K_joint, rtol=1e-10, atol=1e-10 * np.abs(ref.K_joint).max())


@pytest.mark.parametrize("scale", [1e-9, 1e-12])
def test_a_tiny_jacobian_against_a_null_compliance_gives_no_K_and_a_reason(scale, rng):
    """J 1e-9 of a real arm's with null_compliance 0.1: the points' stiffness (1e-16 N m/rad) is below the
    round-off of the self-motion's (10 N m/rad): K_joint came out indefinite (eigenvalues +-6e-18)."""
    J = jacobian_with(3, 7, [1.0, 0.6, 0.3], rng)
    C = np.diag([0.05, 0.01, 0.01])
    fine = solve_joint_compliance(J * 1e-3, C, null_compliance=0.1)
    assert np.linalg.eigvalsh(fine.K_joint).min() > 0
    for null in (0.1, 0.1 * np.eye(7)):
        sol = solve_joint_compliance(J * scale, C, null_compliance=null)
        assert sol.K_joint is None, np.linalg.eigvalsh(sol.K_joint)
        assert "working precision" in sol.K_joint_reason and "null_compliance" in sol.K_joint_reason
    # the per-step kernel declines too, and the exact solver decides
    pb = Problem(C, null_compliance=0.1, m=7)
    kernel = stiffness_kernel(pb, np.eye(3), 7)
    assert kernel.evaluate(J * 1e-3) is not None and kernel.evaluate(J * scale) is None


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning", "ignore:invalid value:RuntimeWarning")
def test_a_result_that_overflows_is_not_ok(rng):
    """J 1e200: J^T C*^-1 J overflows; K_joint is None with the reason, and no repr calls it ok."""
    J = rng.standard_normal((6, 6)) * 1e200
    sol = solve_joint_compliance(J, np.eye(6) * 0.01)
    assert sol.K_joint is None and "not finite" in sol.K_joint_reason
    assert "K_joint=None" in repr(sol)
    good = solve_joint_compliance(J / 1e200, np.eye(6) * 0.01)
    broken = describe(J, np.eye(6), None, None, good.C_joint, np.full((6, 6), np.inf))
    assert "K_joint=not finite" in repr(broken) and "K_joint=ok" not in repr(broken)
