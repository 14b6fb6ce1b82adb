"""Points that fade in and out (core/blend.py): the subsets and weights of both blends against
independent definitions, the stacked rows, and the blended K = sum_S w_S K(S) against separate solves.

Fading points here are plain rows (no robot): the blend is numpy maths. Its use by obstacle points
on an arm is tested in tests/kinematics/test_obstacle_points.py.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
import pytest
import scipy.linalg

from multipoint_ctrl import solve_joint_compliance
from multipoint_ctrl.core.blend import BLENDS, BlendInfo, blend_subsets, solve_blend, stack_rows
from multipoint_ctrl.core.problem import Problem
from multipoint_ctrl.core.solver import solve

EPS = np.finfo(float).eps
M = 6  # joints


@dataclass(frozen=True)
class Rows:
    """A FadingRows: two rows of J, their C* block and W diagonal, a fade factor."""

    name: str
    alpha: float
    jacobian: np.ndarray
    compliance: np.ndarray
    weight: np.ndarray


def make_points(alphas, rng, weight=1.0) -> list[Rows]:
    return [
        Rows(f"p{k}", a, rng.standard_normal((2, M)), np.diag(rng.uniform(0.01, 0.05, 2)), np.full(2, weight))
        for k, a in enumerate(alphas)
    ]


@pytest.fixture
def base(rng):
    """Three always-present rows (an end-point) and their problem, with self-motion compliance."""
    J0 = rng.standard_normal((3, M))
    pb = Problem(np.diag([0.05, 0.01, 0.01]), null_compliance=0.5, m=M)
    return J0, pb


def stacked(J0, C0, pts):
    """The rows of J0 and pts as plain arrays (an independent stacking)."""
    J = np.vstack([J0, *[p.jacobian for p in pts]])
    C = scipy.linalg.block_diag(C0, *[p.compliance for p in pts])
    W = np.concatenate([np.ones(J0.shape[0]), *[p.weight for p in pts]])
    return J, C, W


# ---------------------------------------------------------------------- the subsets and their weights


def threshold_reference(alphas):
    """``{S: w}``: the measure of the u in [0, 1] for which {k : alpha_k >= u} = S."""
    cuts = sorted({0.0, 1.0, *alphas})
    out: dict[tuple[int, ...], float] = {}
    for lo, hi in itertools.pairwise(cuts):
        S = tuple(k for k, a in enumerate(alphas) if a >= hi)  # for u in (lo, hi): alpha_k >= u iff >= hi
        out[S] = out.get(S, 0.0) + (hi - lo)
    return out


@pytest.mark.parametrize("alphas", [[0.3, 1.0, 0.6], [0.5, 0.5], [1.0, 1.0], [0.2], [0.9, 0.1, 0.4, 0.7]])
def test_threshold_weights_are_the_lovasz_extension(alphas):
    used, terms, capped = blend_subsets(alphas, "threshold", 4)
    assert used == list(range(len(alphas))) and not capped
    got = dict((S, w) for w, S in terms)
    ref = threshold_reference(alphas)
    assert set(got) == set(ref)
    for S, w in ref.items():
        # a difference of two fades: one rounding step of 1 each side
        assert got[S] == pytest.approx(w, abs=2 * EPS)
    assert all(w > 0 for w, _ in terms)
    assert sum(got.values()) == pytest.approx(1.0, abs=len(alphas) * 2 * EPS)
    assert len(terms) <= len(alphas) + 1  # at most f + 1 solves


def test_threshold_subsets_are_nested_by_alpha():
    _, terms, _ = blend_subsets([0.3, 1.0, 0.6], "threshold", 4)
    assert [S for _, S in terms] == [(1,), (1, 2), (0, 1, 2)]  # the largest fades first; alpha 1 in every term


def test_multilinear_weights_are_independent_inclusions():
    alphas = [1.0, 0.25, 0.5]
    used, terms, capped = blend_subsets(alphas, "multilinear", 4)
    assert used == [0, 1, 2] and not capped
    # products of 0.25, 0.75, 0.5 (dyadic): exact in binary
    assert dict((S, w) for w, S in terms) == {(0,): 0.375, (0, 2): 0.375, (0, 1): 0.125, (0, 1, 2): 0.125}


def test_multilinear_against_the_product_formula(rng):
    alphas = list(rng.uniform(0.05, 0.95, 4))
    _, terms, _ = blend_subsets(alphas, "multilinear", 4)
    assert len(terms) == 2**4
    for w, S in terms:
        ref = np.prod([a if k in S else 1.0 - a for k, a in enumerate(alphas)])
        assert w == pytest.approx(ref, rel=8 * EPS)  # four products and four differences
    assert sum(w for w, _ in terms) == pytest.approx(1.0, abs=16 * 8 * EPS)


def test_a_point_at_alpha_zero_appears_in_no_weighted_subset():
    for blend in BLENDS:
        used, terms, _ = blend_subsets([0.0, 0.4], blend, 4)
        assert used == [0, 1]
        assert all(0 not in S for _, S in terms), blend


def test_multilinear_cap():
    """Beyond max_fading, the fading points of smallest alpha count as present where alpha >= 1/2."""
    alphas = [0.9, 0.8, 0.7, 0.4, 0.6]
    used, terms, capped = blend_subsets(alphas, "multilinear", 2)
    assert capped and used == [0, 1, 2, 4]  # 3 (alpha 0.4) dropped; 2 and 4 present in every term
    assert len(terms) == 4
    assert all({2, 4} <= set(S) and 3 not in S for _, S in terms)
    assert not blend_subsets(alphas, "multilinear", 5)[2]


# ---------------------------------------------------------------------- stacking rows


def test_stack_rows_without_points_is_the_base(base):
    J0, pb = base
    J, pb2 = stack_rows(pb, J0, [])
    assert J is J0 and pb2 is pb


def test_stack_rows_blocks_and_weights(base, rng):
    J0, pb = base
    pts = make_points([0.5, 1.0], rng)
    J, pb2 = stack_rows(pb, J0, pts)
    Jr, Cr, _ = stacked(J0, pb.C, pts)
    np.testing.assert_array_equal(J, Jr)  # the same rows copied into place
    np.testing.assert_array_equal(pb2.C, Cr)  # block diagonal: copied blocks and exact zeros
    assert pb2.Wv is None  # every weight 1: the identity
    assert pb2.null == pb.null and pb2.Zm is None and pb2.rank_tol is None
    heavy = make_points([0.5], rng, weight=3.0)
    _, pb3 = stack_rows(pb, J0, heavy)
    np.testing.assert_array_equal(pb3.Wv, [1.0, 1.0, 1.0, 3.0, 3.0])


def test_stack_rows_keeps_the_base_weighting(rng):
    J0 = rng.standard_normal((3, M))
    pts = make_points([0.5], rng, weight=2.0)
    vec = Problem(np.eye(3), [1.0, 4.0, 5.0], rank_tol=1e-6)
    _, pb = stack_rows(vec, J0, pts)
    np.testing.assert_array_equal(pb.Wv, [1.0, 4.0, 5.0, 2.0, 2.0])
    assert pb.rank_tol == 1e-6
    Wm = np.triu(np.ones((3, 3)))
    mat = Problem(np.eye(3), Wm)
    _, pb = stack_rows(mat, J0, pts)
    np.testing.assert_array_equal(pb.Wv, scipy.linalg.block_diag(Wm, np.diag([2.0, 2.0])))


# ---------------------------------------------------------------------- the blended solution


class CountingSolver:
    def __init__(self):
        self.rows: list[int] = []

    def __call__(self, J, pb):
        self.rows.append(J.shape[0])
        return solve(J, pb)


def test_no_points_is_one_solve_of_the_base(base):
    J0, pb = base
    solver = CountingSolver()
    sol, info = solve_blend(J0, pb, [], solver)
    assert info is None and solver.rows == [3]
    np.testing.assert_array_equal(sol.K_joint, solve(J0, pb).K_joint)  # the same solver on the same arrays


def test_points_at_full_effect_are_one_stacked_solve(base, rng):
    J0, pb = base
    pts = make_points([1.0, 1.0], rng)
    solver = CountingSolver()
    sol, info = solve_blend(J0, pb, pts, solver)
    assert solver.rows == [7] and info.n_solves == 1 and info.weights == (1.0,)
    J, C, W = stacked(J0, pb.C, pts)
    ref = solve_joint_compliance(J, C, W, null_compliance=0.5)
    # the same solver on the same stacked arrays (only the construction differs, by copies): exact
    np.testing.assert_array_equal(sol.K_joint, ref.K_joint)
    assert sol.rank == ref.rank and sol.case == ref.case


@pytest.mark.parametrize("blend", BLENDS)
def test_fading_points_blend_the_subset_stiffnesses(base, rng, blend):
    J0, pb = base
    pts = make_points([0.7, 0.2], rng)
    sol, info = solve_blend(J0, pb, pts, solve, blend=blend)
    assert isinstance(info, BlendInfo) and info.blend == blend and not info.capped
    assert info.points == ("p0", "p1") and info.alphas == (0.7, 0.2)
    by_name = {p.name: p for p in pts}
    K_ref = np.zeros((M, M))
    scale = 0.0
    for w, S in zip(info.weights, info.subsets, strict=True):
        sub = [by_name[n] for n in S]
        J, C, W = stacked(J0, pb.C, sub)
        K_S = solve_joint_compliance(J, C, W, null_compliance=0.5).K_joint
        K_ref += w * K_S
        scale += w * np.abs(K_S).max()
    assert sum(info.weights) == pytest.approx(1.0, abs=8 * EPS)
    # a convex sum of n_solves terms, then symmetrised: a few rounding steps of sum w |K(S)|
    tol = 4 * info.n_solves * EPS * scale
    np.testing.assert_allclose(sol.K_joint, K_ref, rtol=0, atol=tol)
    assert np.linalg.eigvalsh(sol.K_joint).min() > 0  # SPD: a convex combination of SPD matrices
    # C_joint is its inverse (Cholesky: residual ~ n eps cond)
    cond = np.linalg.cond(sol.K_joint)
    np.testing.assert_allclose(sol.C_joint @ sol.K_joint, np.eye(M), rtol=0, atol=10 * M * EPS * cond)
    # the diagnostics describe the used rows: J of the base plus both points
    J, C, _ = stacked(J0, pb.C, pts)
    assert sol.C_achieved.shape == (7, 7) and sol.rank == 6
    achieved_scale = np.abs(J).max() ** 2 * np.abs(sol.C_joint).max() * M
    np.testing.assert_allclose(sol.C_achieved, J @ sol.C_joint @ J.T, rtol=0, atol=10 * M * EPS * achieved_scale)


def test_one_fading_point_is_linear_in_alpha_for_both_blends(base, rng):
    """One point: K = (1 - alpha) K(without) + alpha K(with), whichever blend."""
    J0, pb = base
    (p,) = make_points([1.0], rng)
    K0 = solve(J0, pb).K_joint
    K1 = solve_blend(J0, pb, [p], solve)[0].K_joint
    for alpha in (0.1, 0.5, 0.9):
        q = Rows(p.name, alpha, p.jacobian, p.compliance, p.weight)
        ref = (1 - alpha) * K0 + alpha * K1
        tol = 8 * EPS * max(np.abs(K0).max(), np.abs(K1).max())  # two products and a sum, symmetrised
        for blend in BLENDS:
            np.testing.assert_allclose(solve_blend(J0, pb, [q], solve, blend=blend)[0].K_joint, ref, rtol=0, atol=tol)


@pytest.mark.parametrize("blend", BLENDS)
def test_a_point_at_alpha_zero_changes_nothing_to_the_last_bit(base, rng, blend):
    """The module's promise: K = 1.0 * K(without the point), symmetrised; K(without) is exactly
    symmetric (the solver symmetrises it), so 0.5 (K + K^T) is K itself: exact."""
    J0, pb = base
    K0 = solve(J0, pb).K_joint
    sol, info = solve_blend(J0, pb, make_points([0.0], rng), solve, blend=blend)
    np.testing.assert_array_equal(sol.K_joint, K0)
    assert info.subsets == ((),) and info.weights == (1.0,)


def test_a_subset_without_stiffness_gives_none_with_the_reason(rng):
    """No self-motion compliance: the subset {p1} (5 x 6) has no K_joint, so the blend cannot form one."""
    J0 = rng.standard_normal((3, M))
    pb = Problem(np.diag([0.05, 0.01, 0.01]))
    pts = make_points([0.5, 1.0], rng)
    sol, info = solve_blend(J0, pb, pts, solve)
    assert info.subsets == (("p1",), ("p0", "p1"))
    assert sol.K_joint is None
    assert sol.K_joint_reason.startswith("the blend needs K_joint of the subset ['p1'], which has none: ")
    # the rest of the solution is that of every used point at full effect (7 x 6, over-constrained)
    J, C, W = stacked(J0, pb.C, pts)
    full = solve_joint_compliance(J, C, W)
    assert full.K_joint is not None
    assert sol.rank == full.rank == M and sol.case == full.case == "over-constrained"
    np.testing.assert_array_equal(sol.C_joint, full.C_joint)  # the same solve on the same arrays, K replaced
