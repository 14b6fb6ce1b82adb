"""Compliance under a held load from the statics (apps/paper/held_load.py): the curves of the report's section,
checked against finite differences of the static equilibrium, ``C*`` and the fold."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.optimize as so

import multipoint_ctrl as mpc
from multipoint_ctrl.apps.paper.held_load import C_STAR_Y, along_y, held_load_statics
from multipoint_ctrl.apps.scenarios import PAPER_Q_C, paper_points
from multipoint_ctrl.kinematics import robots
from multipoint_ctrl.kinematics.load import (
    corrected_setpoint_branch,
    fold_of,
    geometric_stiffness,
    held_setpoint_branch,
    load_torque,
)

UNIT = np.array([0.0, -1.0, 0.0, 0.0, 0.0, 0.0])


@pytest.fixture(scope="module")
def mp():
    return mpc.MultiPointCompliance(robots.load("planar_6link"), paper_points())


@pytest.fixture(scope="module")
def statics():
    return held_load_statics()


@pytest.fixture(scope="module")
def paper_branch(mp):
    K = mp.stiffness(PAPER_Q_C)[0]
    return K, held_setpoint_branch(mp, PAPER_Q_C, K, {"end": UNIT}, ds=0.1, load_max=20.0, max_steps=2000)


def equilibrium(mp, K, F, q0):
    """q of K (q - q_c) = J(q)^T F (F along -y, newtons), by scipy's root from q0: independent of the follower."""
    W = {"end": F * UNIT}
    res = lambda x: K @ (x - PAPER_Q_C) - load_torque(mp, x, W)  # noqa: E731
    sol = so.root(res, q0, jac=lambda x: K + geometric_stiffness(mp, x, W), tol=1e-14)
    assert np.abs(res(sol.x)).max() < 1e-11
    return sol.x


def fd_compliance(mp, K, F, q0, dF):
    """The end-point's motion along -y between the equilibria under F - dF and F + dF, over 2 dF [m/N]."""
    qp, qm = equilibrium(mp, K, F + dF, q0), equilibrium(mp, K, F - dF, q0)
    d = mp.point_displacements(qp, qm)["end"]
    return -float(d[1]) / (2 * dF)


@pytest.mark.parametrize("newtons", [1.0, 2.0, 4.0, 10.0, 15.0])
def test_the_paper_laws_tangent_compliance_is_the_derivative_of_its_static_equilibrium(mp, paper_branch, newtons):
    K, branch = paper_branch
    k = int(np.argmin(np.abs(branch.load - newtons)))
    q, F = branch.q[k], float(branch.load[k])
    c_tangent, _ = along_y(mp, q, K + F * geometric_stiffness(mp, q, {"end": UNIT}))
    # The central difference errs by a dF^2 + O(dF^4): halving dF divides it by 4, so the error at dF/2
    # is about a third of the change between the two; round-off (residual 1e-11 over K ~ 10 N m/rad,
    # over dF) stays below 1e-10.
    dF = 0.02
    c1, c2 = fd_compliance(mp, K, F, q, dF), fd_compliance(mp, K, F, q, dF / 2)
    bound = abs(c1 - c2) + 1e-9
    print(f"{F:.3f} N: tangent {c_tangent:.6f}, central differences {c1:.6f} / {c2:.6f} m/N")
    assert abs(c2 - c_tangent) <= bound
    assert bound < 1e-2 * c_tangent  # the check is sharp enough to see a wrong stiffness term


def test_the_paper_law_softens_far_beyond_c_star_without_folding(statics, paper_branch, mp):
    K, branch = paper_branch
    assert fold_of(branch) is None and statics["paper_law"]["fold_N"] is None
    # without a fold, the tangent stiffness stays positive definite along the branch
    lo = min(
        np.linalg.eigvalsh(K + lam * geometric_stiffness(mp, q, {"end": UNIT})).min()
        for q, lam in zip(branch.q, branch.load, strict=True)
    )
    assert lo > 0
    c = np.array(statics["paper_law"]["compliance_y"])
    assert abs(c[0] / C_STAR_Y - 1) < 1e-12  # unloaded: C*
    assert c.max() > 10 * C_STAR_Y


def test_the_load_aware_curve_is_c_star_within_the_numerics(statics, mp):
    aware = statics["load_aware"]
    assert aware["load_N"][0] == 0.5 and aware["load_N"][-1] == 20.0
    # K + K_g(q*) is K_paper(q*) to round-off, whose compliance is C* as the square solve gives it:
    # an error of about cond(J)^2 eps
    cond = np.linalg.cond(mp.jacobian(PAPER_Q_C))
    tol = 10 * cond**2 * np.finfo(float).eps
    for F, c, cross, clipped in zip(
        *(aware[k] for k in ("load_N", "compliance_y", "cross_motion", "clipped")), strict=True
    ):
        if clipped:  # clipping only adds stiffness
            assert c <= C_STAR_Y * (1 + tol), F
        else:
            assert abs(c / C_STAR_Y - 1) < tol and cross < tol, (F, c, cross)
    assert not aware["clipped"][0] and aware["clipped"][-1]  # clipped only under the large loads


def test_the_fold_is_where_the_equilibriums_jacobian_determinant_changes_sign(mp, statics):
    branch = corrected_setpoint_branch(mp, PAPER_Q_C, {"end": UNIT}, ds=0.1, load_max=20.0, fall=0.2)
    load, k = fold_of(branch)
    assert load == pytest.approx(statics["corrected_at_q_c"]["fold_N"], rel=1e-12)  # the summary's branch

    def R(q, lam):
        return (mp.stiffness(q)[0] - lam * geometric_stiffness(mp, q, {"end": UNIT})) @ (q - PAPER_Q_C) - lam * (
            load_torque(mp, q, {"end": UNIT})
        )

    def det(q, lam, h=1e-6):  # dR/dq by central differences, independent of the follower's
        return np.linalg.det(
            np.column_stack([(R(q + h * e, lam) - R(q - h * e, lam)) / (2 * h) for e in np.eye(q.size)])
        )

    before, after = det(branch.q[k], branch.load[k]), det(branch.q[k + 1], branch.load[k + 1])
    assert np.sign(before) != np.sign(after)
    # the load turns back there: the fold's load is the branch's largest, between the two points' and
    # above them by at most the step's square times the branch's curvature
    assert branch.load[k + 2] < branch.load[k + 1] or branch.load[k - 1] < branch.load[k]
    assert max(branch.load[k], branch.load[k + 1]) <= load < max(branch.load[k], branch.load[k + 1]) + 0.1**2
    assert 6.0 < load < 7.0


def test_the_closed_loop_runs_sit_on_the_statics_where_the_paper_law_settled(statics):
    rows = statics["closed_loop"]
    if rows is None:
        pytest.skip("benchmarks/results/bench_load.json is not in this checkout")
    # A settled run has at most twice its 10 um drift left to go, 0.4 % of C* dF (5 mm); the statics are
    # read at the secant's middle, F + dF/2, which leaves the secant's error at O(dF^2): within 1 %.
    checked = 0
    for r in rows:
        err = abs(r["tangent_compliance_y_m_per_N"] / r["statics_compliance_y"] - 1)
        if r["corrected"] or (r["settled"] and r["load_N"] <= 10):  # 20 N: another equilibrium (the page says so)
            assert err < 0.01, r
            checked += 1
    assert checked >= 7
