"""Fig. 2 (experiments/cases.py): the three constraint cases on the seven-link arm.

The paper's Fig. 2: a seven-link planar arm (l = 3 rows per point); (a) a virtual point on link 4:
J 6 x 7 of full row rank, under-constrained; (b) five virtual points: 18 x 7 of full column rank,
over-constrained; (c) a virtual point on link 6: J not of full rank (only joint 7 lies between the
two points), singular.

With ``W = I`` the minimum of eq. (11) has a closed form used here as the reference: the best
``J C_j J^T`` is ``Pi C* Pi`` with ``Pi`` the orthogonal projector onto the range of ``J``.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from multipoint_ctrl import MultiPointCompliance, robots
from multipoint_ctrl.apps.paper import FIG2_Q, fig2_points, format_fig2_table

EPS = np.finfo(float).eps


@pytest.fixture(scope="module")
def cases(fig2_results):
    return fig2_results


@pytest.fixture(scope="module")
def jacobians(fig2_paper):
    robot = robots.load("planar_7link")
    out = {}
    for label in fig2_paper:
        mp = MultiPointCompliance(robot, fig2_points(label))
        out[label] = (mp.jacobian(FIG2_Q), mp.C_des)
    return out


def test_rows_rank_case_as_the_paper_says(cases, fig2_paper):
    assert sorted(cases) == ["a", "b", "c"]
    for label, (links, rows, rank, case) in fig2_paper.items():
        c = cases[label]
        assert c.virtual_links == links
        assert (c.rows, c.joints, c.rank, c.case) == (rows, 7, rank, case), label


def test_points_of_each_case(fig2_paper):
    for label, (links, rows, _, _) in fig2_paper.items():
        points = fig2_points(label)
        assert points[0].frame == "tip"
        assert [p.frame for p in points[1:]] == [f"link{k}" for k in links]
        assert sum(p.n_rows for p in points) == rows
        for p in points:
            assert p.rows == (0, 1, 5) and p.task_frame == "world"
            np.testing.assert_array_equal(p.compliance, np.diag([0.05, 0.01, 0.01]))
    with pytest.raises(KeyError):
        fig2_points("d")


def test_rank_by_numpy(jacobians, fig2_paper):
    """The ranks, independently of the solver's SVD tolerance."""
    for label, (_, rows, rank, _) in fig2_paper.items():
        J, _ = jacobians[label]
        assert J.shape == (rows, 7)
        assert np.linalg.matrix_rank(J) == rank
        s = np.linalg.svd(J, compute_uv=False)
        if rank < min(J.shape):
            assert s[rank] < 1e3 * max(J.shape) * EPS * s[0]  # a true rank drop, not a small value
        assert s[rank - 1] > 1e-3 * s[0]


def test_under_constrained_error_is_round_off(cases, jacobians):
    J, C = jacobians["a"]
    tol = 10 * J.shape[0] * EPS * np.linalg.cond(J) ** 2 * np.abs(C).max()
    assert cases["a"].error_max <= tol
    assert cases["a"].error_fro <= tol * J.shape[0]
    assert cases["a"].cost <= tol * J.shape[0]


@pytest.mark.parametrize("label", ["b", "c"])
def test_least_squares_cases_reach_the_projection_minimum(label, cases, jacobians, fig2_paper):
    J, C = jacobians[label]
    rank = fig2_paper[label][2]
    U = scipy.linalg.orth(J, rcond=1e-10)
    assert U.shape[1] == rank
    Pi = U @ U.T
    minimum = np.linalg.norm(C - Pi @ C @ Pi)
    assert minimum > 1e-3  # (b) and (c) cannot be met exactly
    kappa = np.linalg.svd(J, compute_uv=False)[0] / np.linalg.svd(J, compute_uv=False)[rank - 1]
    tol = 100 * J.shape[0] * EPS * kappa**2 * np.abs(C).max()
    assert cases[label].cost == pytest.approx(minimum, abs=tol)
    assert cases[label].error_fro == pytest.approx(minimum, abs=tol)  # W = I: error = cost
    assert cases[label].error_max > 1e-3


def test_format_table(cases, fig2_paper):
    text = format_fig2_table(list(cases.values()))
    lines = text.splitlines()
    assert len(lines) == 2 + 3
    for line, (label, (_links, rows, rank, case)) in zip(lines[2:], fig2_paper.items(), strict=True):
        assert line.startswith(f"({label})")
        fields = line.split()
        assert f"{rows}x7" in fields and str(rank) in fields and case in fields
        assert float(fields[-2]) == pytest.approx(cases[label].cost, rel=1e-3, abs=1e-300)
