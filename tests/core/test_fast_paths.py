"""The solver's fast paths (core/fast_paths.py) equal its general SVD path.

``solve_joint_compliance`` and ``MultiPointCompliance.solve`` take a full-rank fast path where one
applies (``fast_paths.solve_fast``) and the SVD path (``solver.solve_svd``) otherwise;
``MultiPointCompliance.stiffness`` takes the certified ``StiffnessKernel``. These
tests compare the two across the four cases of Fig. 2, with W, with scalar and matrix null
compliance, raw Z, semidefinite C*, and near singular configurations, to tolerances from the
conditioning: ``eps cond(J)`` for the square path (one LU inverse), ``eps cond(J)^2`` for the normal
equations of the under- and over-constrained paths. Rank and case must agree exactly. No timing.
"""

from __future__ import annotations

import numpy as np
import pytest

import multipoint_ctrl as mpc
from multipoint_ctrl.apps.paper.cases import FIG2_Q, fig2_points
from multipoint_ctrl.core import solver as cm
from multipoint_ctrl.core.fast_paths import solve_fast
from multipoint_ctrl.core.problem import FAST_COND_NORMAL, FAST_COND_SQUARE

EPS = np.finfo(float).eps
CASES = mpc.ConstraintCase


def general(J, C, W=None, null=None, Z=None, rank_tol=None):
    return cm.solve_svd(*cm.prepare(J, C, W, null_compliance=null, Z=Z, rank_tol=rank_tol))


def took_fast_path(J, C, W=None, null=None, Z=None, rank_tol=None) -> bool:
    return solve_fast(*cm.prepare(J, C, W, null_compliance=null, Z=Z, rank_tol=rank_tol)) is not None


def tolerance(J, C) -> float:
    """Relative tolerance of a fast path against the SVD path for this J and C*: ``eps cond(J)`` (the
    square path's LU inverse) or ``eps cond(J)^2`` (normal equations), times ``cond(C*)``, which the
    general path's inverse of ``U_p^T C* U_p`` carries (C* nearly semidefinite)."""
    rows, m = J.shape
    k = np.linalg.cond(J)
    lam = np.linalg.eigvalsh(0.5 * (C + C.T))
    kc = lam[-1] / lam[0] if lam[0] > 0 else 1.0
    return 1e3 * max(rows, m) * EPS * (k if rows == m else k * k) * kc


def rel(a, b) -> float:
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


def assert_same(sol, ref, J, C, W=None):
    """Every public field of ``sol`` equals ``ref``'s to the tolerance of J's conditioning."""
    tol = tolerance(J, C)
    assert sol.rank == ref.rank
    assert sol.case == ref.case
    assert (sol.K_joint is None) == (ref.K_joint is None), (sol.K_joint_reason, ref.K_joint_reason)
    assert sol.K_joint_reason == ref.K_joint_reason
    if ref.K_joint is not None:
        assert rel(sol.K_joint, ref.K_joint) <= tol
        # exact by construction: Y^T Y (one syrk, one triangle mirrored) or K += K^T; K *= 0.5
        np.testing.assert_array_equal(sol.K_joint, sol.K_joint.T)
    assert rel(sol.C_joint, ref.C_joint) <= tol
    assert rel(sol.C_achieved, ref.C_achieved) <= tol
    Wm = np.eye(C.shape[0]) if W is None else (np.diag(W) if np.ndim(W) == 1 else np.asarray(W))
    scale = np.linalg.norm(Wm @ C @ Wm.T)
    assert abs(sol.cost - ref.cost) <= tol * scale
    np.testing.assert_allclose(
        sol.singular_values, ref.singular_values, rtol=0, atol=10 * max(J.shape) * EPS * ref.singular_values[0]
    )
    assert rel(sol.null_projector, ref.null_projector) <= tol
    assert rel(sol.C_jb, ref.C_jb) <= tol
    s = ref.singular_values
    dropped = s[ref.rank] if ref.rank < s.size else 0.0  # J_a J_b = J up to the singular values left out
    np.testing.assert_allclose(sol.J_a @ sol.J_b, J, rtol=0, atol=10 * max(J.shape) * EPS * s[0] + 1.01 * dropped)


def check(J, C, W=None, null=None, Z=None, rank_tol=None, *, fast: bool | None = None):
    """solve_joint_compliance against the SVD path; ``fast``: whether the fast path must be taken."""
    ref = general(J, C, W, null, Z, rank_tol)
    sol = mpc.solve_joint_compliance(J, C, W, null_compliance=null, Z=Z, rank_tol=rank_tol)
    assert_same(sol, ref, J, C, W)
    taken = took_fast_path(J, C, W, null, Z, rank_tol)
    if fast is not None:
        assert taken == fast
    if taken:  # a full-rank path: the SVD counts full rank too
        assert ref.rank == min(J.shape)
    return sol, ref


def fig2_mp(planar7, label, null=0.1, **kw):
    return mpc.MultiPointCompliance(planar7, fig2_points(label), null_compliance=null, **kw)


# ---------------------------------------------------------------------- the four cases


def test_paper_case_square(paper_mp, paper_q):
    J, C = paper_mp.jacobian(paper_q), np.array(paper_mp.C_des)
    for null in (0.1, None, 2.0 * np.eye(6)):
        sol, ref = check(J, C, null=null, fast=True)
        assert sol.case == CASES.SQUARE
        np.testing.assert_allclose(sol.K_joint @ sol.C_joint, np.eye(6), atol=1e-10)


@pytest.mark.parametrize(
    "label, case", [("a", CASES.UNDER_CONSTRAINED), ("b", CASES.OVER_CONSTRAINED), ("c", CASES.SINGULAR)]
)
def test_fig2_cases(planar7, label, case):
    mp = fig2_mp(planar7, label)
    J, C = mp.jacobian(FIG2_Q), np.array(mp.C_des)
    sol, ref = check(J, C, null=0.1, fast=case != CASES.SINGULAR)
    assert sol.case == ref.case == case
    sol, ref = check(J, C, null=None, fast=case != CASES.SINGULAR)
    if case == CASES.UNDER_CONSTRAINED:
        assert sol.K_joint is None and "pass null_compliance" in sol.K_joint_reason


def test_controller_solve_equals_general_path(planar7, paper_mp, paper_q):
    for mp, q in [(paper_mp, paper_q)] + [(fig2_mp(planar7, lab), FIG2_Q) for lab in "abc"]:
        J = mp.jacobian(q)
        sol = mp.solve(q)
        assert_same(
            sol,
            general(J, np.array(mp.C_des), mp.problem.Wv, mp.null_compliance, mp.Z, mp.rank_tol),
            J,
            np.array(mp.C_des),
            mp.problem.Wv,
        )


# ---------------------------------------------------------------------- W, N, Z, semidefinite C*


def test_weights(planar7, rng):
    for label in "ab":
        mp = fig2_mp(planar7, label)
        J, C = mp.jacobian(FIG2_Q), np.array(mp.C_des)
        w = rng.uniform(0.5, 10.0, J.shape[0])
        check(J, C, W=w, null=0.1, fast=True)  # diagonal W: both full-rank paths
        A = rng.standard_normal((J.shape[0], J.shape[0]))
        Wfull = A @ A.T + J.shape[0] * np.eye(J.shape[0])
        # a full matrix W: the under-constrained path (W cancels) takes it, the over-constrained does not
        check(J, C, W=Wfull, null=0.1, fast=label == "a")
    mp = fig2_mp(planar7, "b", W=np.r_[[10.0] * 3, [1.0] * 15])
    J = mp.jacobian(FIG2_Q)
    assert_same(
        mp.solve(FIG2_Q), general(J, np.array(mp.C_des), mp.problem.Wv, 0.1), J, np.array(mp.C_des), mp.problem.Wv
    )


def test_matrix_null_compliance_and_raw_Z(planar7, paper_mp, paper_q, rng):
    A = rng.standard_normal((7, 7))
    N = A @ A.T + np.eye(7)
    Z = A + A.T
    for label, fast_N in (("a", False), ("b", True)):  # N acts only in the self-motion of the under case
        mp = fig2_mp(planar7, label)
        J, C = mp.jacobian(FIG2_Q), np.array(mp.C_des)
        check(J, C, null=N, fast=fast_N)
        check(J, C, Z=Z, fast=False)  # a raw Z: always the general path
        check(J, C, Z=np.zeros((7, 7)), fast=False)
    J, C = paper_mp.jacobian(paper_q), np.array(paper_mp.C_des)
    check(J, C, Z=np.eye(6), fast=False)


def test_semidefinite_desired_compliance(planar7, paper_mp, paper_q):
    """A zero compliance row: K_joint is None on the general path (judged on U_p^T C* U_p) and the
    fast paths leave such C* to it."""
    J = paper_mp.jacobian(paper_q)
    C = np.diag([0.05, 0.01, 0.01, 0.05, 0.0, 0.01])
    sol, ref = check(J, C, null=0.1, fast=False)
    assert sol.K_joint is None and "semidefinite" in sol.K_joint_reason
    mp = fig2_mp(planar7, "a")
    Ja = mp.jacobian(FIG2_Q)
    Ca = np.diag([0.05, 0.01, 0.01, 0.0, 0.01, 0.01])
    sol, _ = check(Ja, Ca, null=0.1, fast=False)
    assert sol.K_joint is None
    mp = fig2_mp(planar7, "b")
    Jb = mp.jacobian(FIG2_Q)
    Cb = np.diag([0.05, 0.01, 0.01] + [0.0] * 15)  # over-constrained: only the end-point has compliance
    check(Jb, Cb, null=0.1, fast=False)
    # nearly semidefinite, on the general path's side of its tolerance: same decision
    for tiny in (1e-20, 1e-14, 1e-10, 1e-6):
        check(J, np.diag([0.05, 0.01, 0.01, 0.05, tiny, 0.01]), null=0.1)


def test_non_diagonal_desired_compliance(paper_mp, paper_q, planar7, rng):
    for J in (
        paper_mp.jacobian(paper_q),
        fig2_mp(planar7, "a").jacobian(FIG2_Q),
        fig2_mp(planar7, "b").jacobian(FIG2_Q),
    ):
        A = rng.standard_normal((J.shape[0], J.shape[0]))
        C = 0.01 * (A @ A.T / J.shape[0] + 0.1 * np.eye(J.shape[0]))
        check(J, C, null=0.1, fast=True)


# ---------------------------------------------------------------------- near singular configurations


@pytest.mark.parametrize("t", [1.0, 0.3, 0.1, 3e-2, 1e-2, 3e-3, 1e-3, 1e-4, 1e-5, 1e-6, 1e-8, 0.0])
def test_paper_arm_approaching_straight(paper_mp, paper_q, t):
    """q = t q_c: at t = 0 the arm is straight and J loses rank; on the way the fast path hands over
    to the SVD before the rank changes."""
    J, C = paper_mp.jacobian(t * paper_q), np.array(paper_mp.C_des)
    sol, ref = check(J, C, null=0.1)
    if t == 0.0:
        assert ref.case == CASES.SINGULAR and not took_fast_path(J, C, null=0.1)
    if np.linalg.cond(J) > FAST_COND_SQUARE:
        assert not took_fast_path(J, C, null=0.1)
    assert_same(paper_mp.solve(t * paper_q), ref, J, C)


@pytest.mark.parametrize("label", ["a", "b"])
@pytest.mark.parametrize("t", [1.0, 1e-1, 1e-2, 1e-3, 1e-4, 1e-6, 0.0])
def test_fig2_arm_approaching_straight(planar7, label, t):
    mp = fig2_mp(planar7, label)
    J, C = mp.jacobian(t * FIG2_Q), np.array(mp.C_des)
    sol, ref = check(J, C, null=0.1)
    if np.linalg.cond(J) > FAST_COND_NORMAL:
        assert not took_fast_path(J, C, null=0.1)


def test_fig2c_virtual_point_on_link_6_is_singular(planar7):
    mp = fig2_mp(planar7, "c")
    for q in (FIG2_Q, 0.5 * FIG2_Q, -FIG2_Q):
        J, C = mp.jacobian(q), np.array(mp.C_des)
        sol, ref = check(J, C, null=0.1, fast=False)
        assert sol.case == CASES.SINGULAR and sol.rank == 4


def jacobian_with_condition(rows, m, cond, rng):
    k = min(rows, m)
    U, _ = np.linalg.qr(rng.standard_normal((rows, k)))
    V, _ = np.linalg.qr(rng.standard_normal((m, k)))
    return (U * np.logspace(0, -np.log10(cond), k)) @ V.T


@pytest.mark.parametrize("rows, m", [(6, 6), (3, 6), (6, 9), (18, 7), (30, 60), (45, 45), (60, 30)])
def test_random_jacobians_across_conditioning(rows, m, rng):
    """Conditions from benign to numerically singular, through both gates (1e4, 1e8)."""
    for cond in (1e1, 1e3, 3e3, 1e4, 3e4, 1e6, 1e8, 1e9, 1e12, 1e16):
        J = jacobian_with_condition(rows, m, cond, rng)
        A = rng.standard_normal((rows, rows))
        C = A @ A.T / rows + 0.01 * np.eye(rows)
        sol, ref = check(J, C, null=0.1)
        if cond >= 1e9:
            assert not took_fast_path(J, C, null=0.1)


def test_rank_tolerance_is_respected(paper_mp, paper_q, rng):
    """A user rank tolerance above 1 / cond(J): the SVD counts a lower rank, the fast path declines."""
    for rows, m, cond in ((6, 6, 1e3), (3, 6, 1e2), (18, 7, 1e2)):
        J = jacobian_with_condition(rows, m, cond, rng)
        C = np.diag(rng.uniform(0.01, 0.05, rows))
        for rank_tol in (1e-12, 1e-6, 0.3 / cond, 0.9 / cond, 3.0 / cond, 1e-1):
            sol, ref = check(J, C, null=0.1, rank_tol=rank_tol)


# ---------------------------------------------------------------------- the controller's kinematics


def reference_jacobian(mp, q):
    """eq. (6) stacked directly, as a reference: each point's 6-row Jacobian rotated into its task frame."""
    mp.robot.update(q)
    rows = []
    for k, p in enumerate(mp.points):
        J6 = mp.robot.frame_jacobian(mp.static.frame_ids[k])
        tf = p.task_frame
        R = (
            np.eye(3)
            if isinstance(tf, str) and tf == "world"
            else mp.robot.data.oMf[mp.static.frame_ids[k]].rotation
            if isinstance(tf, str)
            else tf
            if isinstance(tf, np.ndarray)
            else tf(q)
        )
        rows.append(np.vstack((R.T @ J6[:3], R.T @ J6[3:]))[list(p.rows)])
    return np.vstack(rows)


def test_jacobian_with_moving_and_fixed_task_frames(planar7, rng):
    pts = [
        mpc.CompliancePoint("end", "tip", axes="planar", compliance=[0.05, 0.01, 0.01]),
        mpc.CompliancePoint(
            "v1", "link3", offset=(0.1, 0, 0), axes="planar", compliance=[0.05, 0.01, 0.01], task_frame="local"
        ),
        mpc.CompliancePoint(
            "v2",
            "link5",
            offset=(0.1, 0, 0),
            axes=(0, 1),
            compliance=[0.05, 0.01],
            task_frame=lambda q: np.array(
                [[np.cos(q[0]), -np.sin(q[0]), 0], [np.sin(q[0]), np.cos(q[0]), 0], [0, 0, 1.0]]
            ),
        ),
        mpc.CompliancePoint(
            "v3",
            "link2",
            axes="translation",
            compliance=[0.05, 0.01, 0.02],
            task_frame=np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]]),
        ),
    ]
    for points in (pts, pts[:1], [pts[0], pts[3]], [pts[1]]):
        mp = mpc.MultiPointCompliance(planar7, points, null_compliance=0.1)
        for _ in range(3):
            q = rng.uniform(-1.5, 1.5, 7)
            np.testing.assert_allclose(mp.jacobian(q), reference_jacobian(mp, q), rtol=0, atol=1e-14)
            J = mp.jacobian(q)
            assert_same(mp.solve(q), general(J, np.array(mp.C_des), mp.problem.Wv, 0.1), J, np.array(mp.C_des))


def test_update_jacobians_keeps_the_kinematics_cache_consistent(planar6, rng):
    robot = planar6.copy()
    fid = robot.frame_id("tip")
    q1, q2 = rng.uniform(-1, 1, 6), rng.uniform(-1, 1, 6)
    fresh = planar6.copy()
    fresh.update(q2)
    robot.update(q1)
    robot.update_jacobians(q2)  # Jacobians at q2, frame placements still at q1
    # exact below: both robots run the same Pinocchio calls (computeJointJacobians, updateFramePlacements) on q
    np.testing.assert_array_equal(robot.frame_jacobian(fid), fresh.frame_jacobian(fid))
    assert robot._q_cached is None
    robot.update(q2)  # completes the placements
    np.testing.assert_array_equal(robot.frame_pose(fid)[1], fresh.frame_pose(fid)[1])
    robot.update_jacobians(q2)  # nothing to do
    np.testing.assert_array_equal(robot.frame_pose(fid)[1], fresh.frame_pose(fid)[1])
    robot.update(q1)
    fresh.update(q1)
    np.testing.assert_array_equal(robot.frame_pose(fid)[1], fresh.frame_pose(fid)[1])
    np.testing.assert_array_equal(robot.frame_jacobian(fid), fresh.frame_jacobian(fid))


def test_point_poses_after_a_solve(paper_mp, paper_q, rng):
    """solve(q) skips the frame placements; the pose accessors still see q."""
    q = paper_q + 0.1 * rng.standard_normal(6)
    other = paper_mp.point_poses(paper_q)
    paper_mp.solve(q)
    fresh = mpc.MultiPointCompliance(
        paper_mp.robot.copy().__class__.from_urdf(paper_mp.robot.urdf_path), list(paper_mp.points)
    )
    for name, (_R, p) in paper_mp.point_poses(q).items():
        R0, p0 = fresh.point_poses(q)[name]
        np.testing.assert_allclose(p, p0, atol=1e-15)
        assert not np.allclose(p, other[name][1])


# ---------------------------------------------------------------------- MultiPointCompliance.stiffness


def stiffness_cases(planar6, planar7, paper_mp, paper_q, rng):
    """``(label, mp, q)``: square, under- and over-constrained (with W), singular, Z, moving frame."""
    from multipoint_ctrl.apps.paper.experiment import paper_points

    end, _ = paper_points(paper_q)
    out = [
        ("paper square", paper_mp, paper_q),
        ("active stiffness, under", mpc.MultiPointCompliance(planar6, [end], null_compliance=0.1), paper_q),
        ("fig2 a, under", fig2_mp(planar7, "a"), FIG2_Q),
        ("fig2 b, over", fig2_mp(planar7, "b"), FIG2_Q),
        ("fig2 b, over, W", fig2_mp(planar7, "b", W=rng.uniform(0.5, 2.0, 18)), FIG2_Q),
        ("fig2 c, singular", fig2_mp(planar7, "c"), FIG2_Q),
        ("fig2 a, matrix N", fig2_mp(planar7, "a", null=np.diag(rng.uniform(0.1, 1.0, 7))), FIG2_Q),
        ("paper, Z = 0", mpc.MultiPointCompliance(planar6, list(paper_mp.points), null_compliance=None), paper_q),
        (
            "paper, raw Z",
            mpc.MultiPointCompliance(planar6, list(paper_mp.points), null_compliance=None, Z=0.1 * np.eye(6)),
            paper_q,
        ),
    ]
    local = mpc.CompliancePoint(
        "end", "link6", offset=(0.2, 0, 0), axes="planar", compliance=[0.05, 0.01, 0.01], task_frame="local"
    )
    out.append(("local task frame", mpc.MultiPointCompliance(planar6, [local, paper_mp.points[1]]), paper_q))
    return out


def test_stiffness_equals_solve(planar6, planar7, paper_mp, paper_q, rng):
    """``stiffness(q)`` is ``(solve(q).K_joint, solve(q).K_joint_reason)`` to the fast paths' tolerance,
    on and off its lean path, around each configuration."""
    lean_kinds = set()
    for label, mp, q0 in stiffness_cases(planar6, planar7, paper_mp, paper_q, rng):
        for k in range(4):
            q = q0 + (0.1 * rng.standard_normal(q0.size) if k else 0.0)
            K, reason = mp.stiffness(q)
            sol = mp.solve(q)
            J = mp.jacobian(q)
            assert reason == sol.K_joint_reason, label
            if sol.K_joint is None:
                assert K is None, label
                continue
            np.testing.assert_array_equal(K, K.T)  # exact: syrk products (Y^T Y, Z^T Z) and + I / n
            assert rel(K, sol.K_joint) <= tolerance(J, np.array(mp.C_des)), label
            kernel = mp.kernel
            if kernel is not None and kernel.evaluate(mp.static.update(q)) is not None:
                lean_kinds.add(kernel.kind)
                # stiffness(q) returned this very evaluation: the same code on the same q, exact
                np.testing.assert_array_equal(kernel.evaluate(mp.static.update(q)), K)
    assert lean_kinds == {"square", "under", "over"}


def test_stiffness_lean_path_applies_where_expected(planar6, planar7, paper_mp, paper_q, rng):
    cases = dict((label, mp) for label, mp, _ in stiffness_cases(planar6, planar7, paper_mp, paper_q, rng))
    kinds = {label: (None if mp.kernel is None else mp.kernel.kind) for label, mp in cases.items()}
    assert kinds == {
        "paper square": "square",
        "active stiffness, under": "under",
        "fig2 a, under": "under",
        "fig2 b, over": "over",
        "fig2 b, over, W": "over",
        "fig2 c, singular": "under",
        "fig2 a, matrix N": None,
        "paper, Z = 0": "square",
        "paper, raw Z": None,
        "local task frame": None,
    }
    # the singular configuration: the certificate declines, the general path decides
    mp = cases["fig2 c, singular"]
    assert mp.kernel.evaluate(mp.static.update(FIG2_Q)) is None
    assert mp.stiffness(FIG2_Q)[0] is not None and mp.solve(FIG2_Q).rank < 6


@pytest.mark.parametrize("t", [0.9, 0.99, 0.999, 0.9999, 0.99999, 1.0])
def test_stiffness_approaching_straight_arm(paper_mp, paper_q, t):
    """Near the straight arm cond(J) grows without bound: the certificate must decline before the
    SVD's rank changes, and the answer stays that of solve."""
    q = (1.0 - t) * paper_q
    K, reason = paper_mp.stiffness(q)
    sol = paper_mp.solve(q)
    J = paper_mp.jacobian(q)
    lean_K = paper_mp.kernel.evaluate(paper_mp.static.update(q))
    if lean_K is not None:
        assert sol.rank == 6
        assert np.linalg.cond(J) < FAST_COND_SQUARE
    assert reason == sol.K_joint_reason
    if sol.K_joint is None:
        assert K is None
    else:
        assert rel(K, sol.K_joint) <= tolerance(J, np.array(paper_mp.C_des))
    if t == 1.0:
        assert lean_K is None


def test_stiffness_certificate_bounds_the_condition_number(rng):
    """The lean square path's bound ``1.2 sqrt(cond C*) ||Y||_F ||R^-1||_F`` (``R`` the Cholesky
    factor of ``Y^T Y``, ``Y = F J``) is an upper bound of cond_2(J) on random Jacobians across
    conditioning, wherever the path may take it (``delta kappa^2 <= 1/4``)."""
    for k in (1e0, 1e3, 1e5, 1e6, 3e6):
        U, _ = np.linalg.qr(rng.standard_normal((6, 6)))
        V, _ = np.linalg.qr(rng.standard_normal((6, 6)))
        J = U @ np.diag(np.logspace(0, -np.log10(k), 6)) @ V.T
        C = np.diag(rng.uniform(0.01, 0.05, 6))
        sol = mpc.solve_joint_compliance(J, C, null_compliance=0.1)
        ref = general(J, C, null=0.1)
        # the certificate, by hand, with the closure's constants (kappa of Y = F J)
        F = 1.0 / np.sqrt(np.diag(C))[:, None]
        Y = F * J
        R = np.linalg.cholesky(Y.T @ Y).T
        kappa = np.linalg.norm(Y) * np.linalg.norm(np.linalg.inv(R))
        cond_c = np.diag(C).max() / np.diag(C).min()
        assert 2 * 13 * EPS * kappa**2 <= 0.25  # the lean path's range for 6 x 6
        assert np.sqrt(cond_c) * 1.2 * kappa >= np.linalg.cond(J)
        if sol.K_joint is not None and ref.K_joint is not None:
            assert rel(sol.K_joint, ref.K_joint) <= tolerance(J, C)


def test_stiffness_non_finite_q_raises_as_solve_does(paper_mp, paper_q):
    q = paper_q.copy()
    q[3] = np.nan
    with pytest.raises(mpc.errors.NotFiniteError):
        paper_mp.solve(q)
    with pytest.raises(mpc.errors.NotFiniteError):
        paper_mp.stiffness(q)
    with pytest.raises(mpc.errors.ShapeError):
        paper_mp.stiffness(paper_q[:5])
    K, reason = paper_mp.stiffness(list(paper_q))  # a list is validated, then solved
    np.testing.assert_array_equal(K, paper_mp.stiffness(paper_q)[0])  # the list validates to the same array: same path
    assert reason is None


def test_stiffness_keeps_the_kinematics_cache_consistent(planar6, paper_mp, paper_q, rng):
    """``stiffness`` updates the joint Jacobians only; the poses after it are those of its q."""
    q = paper_q + 0.1 * rng.standard_normal(6)
    paper_mp.stiffness(q)
    poses = paper_mp.point_poses(q)
    fresh = mpc.MultiPointCompliance(planar6, list(paper_mp.points)).point_poses(q)
    for name in poses:
        np.testing.assert_allclose(poses[name][1], fresh[name][1], rtol=0, atol=1e-14)
    paper_mp.point_poses(paper_q)
    np.testing.assert_array_equal(paper_mp.stiffness(q)[0], paper_mp.stiffness(q)[0])  # same call twice: exact
