"""Property tests of the solver (hypothesis): random J and C* at every rank, scales from 1e-8 to 1e8.

Each example draws the structure (joints, points and their rows, rank, scales, conditioning, the
kind of W and of null-space compliance) and a seed for the random orthogonal factors. Tolerances
follow the numerics: a quantity that passes through ``C_j`` carries ``cond(J)^2`` (eq. 14-16 invert
``J`` twice), one that passes through ``K_j`` also ``cond(C_j)``. The profile stays small (a few
hundred examples in all) so that the suite stays fast.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
import scipy.linalg
from hypothesis import given, settings
from hypothesis import strategies as st

import multipoint_ctrl as mpc
from multipoint_ctrl.core.problem import Problem
from multipoint_ctrl.core.solution import classify
from multipoint_ctrl.core.solver import solve_svd

EPS = np.finfo(float).eps
PROFILE = settings(max_examples=50, deadline=None)


@dataclass
class Case:
    J: np.ndarray
    C: np.ndarray
    blocks: list[int]  # rows of each point
    W: np.ndarray | None
    null: float | np.ndarray | None
    rank: int
    cond: float  # cond_2 of J on its rank

    @property
    def rows(self) -> int:
        return self.J.shape[0]

    @property
    def m(self) -> int:
        return self.J.shape[1]


def orthogonal(rng: np.random.Generator, n: int) -> np.ndarray:
    Q, R = np.linalg.qr(rng.standard_normal((n, n)))
    return Q * np.sign(np.diagonal(R))


def spd(rng: np.random.Generator, n: int, cond: float, diagonal: bool) -> np.ndarray:
    lam = np.exp(rng.uniform(0.0, np.log(cond), n))
    if diagonal:
        return np.diag(lam)
    Q = orthogonal(rng, n)
    return (Q * lam) @ Q.T


@st.composite
def cases(draw, max_m: int = 6, max_points: int = 3, small: bool = False) -> Case:
    m = draw(st.integers(1, 3 if small else max_m))
    blocks = draw(st.lists(st.integers(1, 2 if small else 3), min_size=1, max_size=2 if small else max_points))
    rows = sum(blocks)
    p = draw(st.integers(1, min(rows, m)))
    log_cond = draw(st.sampled_from([0.0, 1.0, 3.0, 5.0, 8.0]))  # 8: near-singular
    j_scale = 10.0 ** draw(st.integers(-4, 4))
    c_scale = 10.0 ** draw(st.integers(-8, 8)) / j_scale**2
    w_kind = draw(st.sampled_from(["none", "diagonal", "full"]))
    null_kind = draw(st.sampled_from(["none", "scalar", "matrix"]))
    diagonal_c = draw(st.booleans())
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))

    s = j_scale * np.exp(-np.linspace(0.0, log_cond * np.log(10.0), p))
    J = (orthogonal(rng, rows)[:, :p] * s) @ orthogonal(rng, m)[:p]
    C = scipy.linalg.block_diag(*[c_scale * spd(rng, b, 10.0, diagonal_c) for b in blocks])
    W = None
    if w_kind == "diagonal":
        W = np.exp(rng.uniform(-1.0, 1.0, rows))
    elif w_kind == "full":
        W = orthogonal(rng, rows) @ np.diag(np.exp(rng.uniform(-1.0, 1.0, rows))) @ orthogonal(rng, rows)
    n_scale = c_scale / j_scale**2 * 10.0 ** rng.uniform(-1.0, 1.0)  # the self-motion as soft as the task
    null: float | np.ndarray | None = None
    if null_kind == "scalar":
        null = n_scale
    elif null_kind == "matrix":
        null = n_scale * spd(rng, m, 10.0, False)
    return Case(J, C, blocks, W, null, p, float(s[0] / s[-1]))


def solve(case: Case, **kwargs) -> mpc.ComplianceSolution:
    return mpc.solve_joint_compliance(case.J, case.C, case.W, null_compliance=case.null, **kwargs)


def c_tol(case: Case) -> float:
    """Round-off allowance of a product ``J C_j J^T`` relative to ``|C*|``: ``C_j`` carries ``cond(J)^2``."""
    return 1e3 * max(case.rows, case.m) * EPS * case.cond**2


@PROFILE
@given(cases())
def test_valid_input_gives_a_finite_symmetric_psd_solution_of_the_right_case(case):
    sol = solve(case)
    assert np.isfinite(sol.C_joint).all() and np.isfinite(sol.C_achieved).all() and np.isfinite(sol.cost)
    assert sol.rank == case.rank
    assert sol.case == classify(case.rows, case.m, case.rank)
    C = sol.C_joint
    scale = np.abs(C).max()
    np.testing.assert_allclose(C, C.T, rtol=0, atol=10 * EPS * scale)
    assert np.linalg.eigvalsh(C).min() >= -c_tol(case) * scale
    if sol.K_joint is not None:
        assert np.isfinite(sol.K_joint).all()
        cond_C = np.linalg.norm(sol.K_joint, 2) * np.linalg.norm(C, 2)
        err = np.abs(sol.K_joint @ C - np.eye(case.m)).max()
        assert err <= c_tol(case) * cond_C  # the error of C_j (~ eps cond(J)^2) amplified by cond(C_j)
        if case.null is not None and case.rank < case.m:  # a sum of the points' and the self-motion's parts
            assert np.linalg.eigvalsh(sol.K_joint).min() > 0
    else:
        assert sol.K_joint_reason
        # the particular solution of a redundant arm, or a self-motion stiffness on a scale too far
        # from the points' (cond(J) 1e8 here) for the sum to stay definite
        assert (case.null is None and case.rank < case.m) or "working precision" in sol.K_joint_reason


@PROFILE
@given(cases())
def test_fit_is_exact_when_rows_equal_rank(case):
    sol = solve(case)
    if case.rank == case.rows:
        err = np.abs(case.J @ sol.C_joint @ case.J.T - case.C).max()
        assert err <= c_tol(case) * np.abs(case.C).max()
        assert sol.cost <= c_tol(case) * np.linalg.norm(case.C) * (1.0 if case.W is None else np.abs(case.W).max() ** 2)


@PROFILE
@given(cases(), st.randoms(use_true_random=False))
def test_invariant_to_permuting_the_points(case, random):
    order = list(range(len(case.blocks)))
    random.shuffle(order)
    starts = np.cumsum([0, *case.blocks])
    rows = np.concatenate([np.arange(starts[k], starts[k + 1]) for k in order])
    W = case.W
    if W is not None:
        W = W[rows] if W.ndim == 1 else W[np.ix_(rows, rows)]
    permuted = mpc.solve_joint_compliance(case.J[rows], case.C[np.ix_(rows, rows)], W, null_compliance=case.null)
    sol = solve(case)
    scale = np.abs(sol.C_joint).max()
    np.testing.assert_allclose(permuted.C_joint, sol.C_joint, rtol=0, atol=c_tol(case) * scale)
    assert permuted.rank == sol.rank and permuted.case == sol.case


@PROFILE
@given(cases())
def test_fast_paths_equal_the_svd_path(case):
    pb = Problem(case.C, case.W, null_compliance=case.null, rows=case.rows, m=case.m)
    fast, svd = solve(case), solve_svd(case.J, pb)
    assert fast.rank == svd.rank and fast.case == svd.case
    np.testing.assert_allclose(fast.C_joint, svd.C_joint, rtol=0, atol=c_tol(case) * np.abs(svd.C_joint).max())
    assert (fast.K_joint is None) == (svd.K_joint is None)
    if svd.K_joint is not None:
        cond_C = np.linalg.norm(svd.K_joint, 2) * np.linalg.norm(svd.C_joint, 2)
        tol = c_tol(case) * cond_C * np.abs(svd.K_joint).max()
        np.testing.assert_allclose(fast.K_joint, svd.K_joint, rtol=0, atol=tol)


def least_squares_optimum(case: Case) -> float:
    """min over symmetric C_j of eq. (11), ``||W (C* - J C_j J^T) W^T||_F``, by scipy's linear least squares."""
    m = case.m
    W = np.eye(case.rows) if case.W is None else (np.diag(case.W) if case.W.ndim == 1 else case.W)
    basis = []
    for i in range(m):
        for j in range(i, m):
            E = np.zeros((m, m))
            E[i, j] = E[j, i] = 1.0
            basis.append((W @ case.J @ E @ case.J.T @ W.T).ravel())
    A = np.column_stack(basis)
    b = (W @ case.C @ W.T).ravel()
    # the map has rank p (p + 1) / 2 < m (m + 1) / 2 where J is rank deficient: cut its round-off
    # singular values (~eps), or lstsq's answer blows up by 1 / eps
    x, *_ = scipy.linalg.lstsq(A, b, cond=1e-10)
    return float(np.linalg.norm(A @ x - b))


@settings(max_examples=40, deadline=None)
@given(cases(small=True))
def test_cost_never_above_the_least_squares_optimum(case):
    sol = solve(case)
    W = np.eye(case.rows) if case.W is None else (np.diag(case.W) if case.W.ndim == 1 else case.W)
    scale = np.linalg.norm(W @ case.C @ W.T)
    assert sol.cost <= least_squares_optimum(case) + c_tol(case) * scale


@PROFILE
@given(cases(), st.sampled_from([None, 1e-6, 1e-3, 1e-1, 0.5]))
def test_diagnostics_describe_the_C_joint_returned(case, rank_tol):
    """``C_achieved = J C_joint J^T`` and ``cost`` its eq. (11), whatever the rank tolerance cuts."""
    sol = solve(case, rank_tol=rank_tol)
    expected = case.J @ sol.C_joint @ case.J.T
    scale = np.abs(expected).max() + np.abs(case.C).max()
    np.testing.assert_allclose(sol.C_achieved, expected, rtol=0, atol=c_tol(case) * scale)
    W = np.eye(case.rows) if case.W is None else (np.diag(case.W) if case.W.ndim == 1 else case.W)
    cost = np.linalg.norm(W @ (case.C - expected) @ W.T)
    assert sol.cost == pytest.approx(cost, rel=1e-6, abs=c_tol(case) * np.linalg.norm(W @ case.C @ W.T))


def test_rank_tol_diagnostics_on_the_six_link_arm():
    """The fuzzed case: a stiff end-point alone and rank_tol = 1e-2, C_achieved[0, 0] vs (J C_j J^T)[0, 0]."""
    robot = mpc.robots.load("planar_6link")
    end = mpc.CompliancePoint("end", "tip", axes="planar", compliance=[1e-4, 1e-4, 1e-4])
    mp = mpc.MultiPointCompliance(robot, [end], rank_tol=1e-2)
    q = np.full(6, 0.02)  # nearly straight: the smallest singular value is 4e-3 s_max, cut by rank_tol
    sol = mp.solve(q)
    J = mp.jacobian(q)
    s = np.linalg.svd(J, compute_uv=False)
    assert sol.rank < 3 and s[-1] > 1e-6 * s[0]  # the cut drops a singular value far from zero
    expected = J @ sol.C_joint @ J.T
    np.testing.assert_allclose(sol.C_achieved, expected, rtol=1e-9, atol=1e-15)
