"""multipoint_ctrl.kinematics.load: the load's geometric stiffness and the load-corrected joint stiffness."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.optimize as so

import multipoint_ctrl as mpc
from multipoint_ctrl import notices
from multipoint_ctrl.errors import LoadBucklingNotice
from multipoint_ctrl.kinematics.load import (
    DEFAULT_FLOOR,
    corrected_setpoint_branch,
    geometric_stiffness,
    load_torque,
    loaded_equilibrium,
    loaded_gains,
    point_wrenches_from_torque,
    solve_loaded,
    stacked_wrenches,
)

PAPER_C = (0.05, 0.01, 0.01)

#: Central-difference step [rad]. The truncation error of (g(q + h e) - g(q - h e)) / 2h is
#: h^2/6 |g'''|. Along one revolute joint k, each column [v_j; w_j] of a point's Jacobian rotates
#: about axis k (k <= j) or moves with a point that turns about axis k (k > j), so every derivative
#: of g_j = f . v_j + t . w_j is bounded by |f| R + |t|, R the largest |v_j| (distance of the point
#: from a joint axis): |error| <= h^2/6 (|f| R + |t|). Round-off adds ~ 1e3 eps (|f| R + |t|) / h.
H = 1e-4


def point_jacobian(mp, q, name):
    with mp.lock:
        mp.robot.update(q)
        return np.array(mp.robot.frame_jacobian(mp.static.frame_ids[mp.point_names.index(name)]))


def fd_bound(mp, q, wrenches):
    """The bound on the central difference's error (see :data:`H`), summed over the points."""
    total = 0.0
    for n, F in wrenches.items():
        R = float(np.linalg.norm(point_jacobian(mp, q, n)[:3], axis=0).max())
        total += np.linalg.norm(F[:3]) * R + np.linalg.norm(F[3:])
    return total * (H**2 / 6 + 1e3 * np.finfo(float).eps / H)


def check_against_fd(mp, q, wrenches):
    K = geometric_stiffness(mp, q, wrenches)
    E = np.eye(mp.nv)
    fd = np.column_stack(
        [-(load_torque(mp, q + H * e, wrenches) - load_torque(mp, q - H * e, wrenches)) / (2 * H) for e in E]
    )
    bound = fd_bound(mp, q, wrenches)
    assert np.abs(K - fd).max() <= bound, (np.abs(K - fd).max(), bound)
    assert np.abs(K).max() > 1e3 * bound  # the check sees the term
    return K


@pytest.fixture
def panda_mp(panda):
    pts = [
        mpc.CompliancePoint("hand", frame="panda_hand_tcp", axes="spatial", compliance=(0.01,) * 3 + (0.1,) * 3),
        mpc.CompliancePoint(
            "elbow", frame="panda_link4", offset=(0.0, 0.0, 0.05), axes="translation", compliance=(0.01, 0.01, 0.01)
        ),
    ]
    return mpc.MultiPointCompliance(panda, pts)


def test_geometric_stiffness_matches_finite_differences_on_the_paper_arm(paper_mp, paper_q, rng):
    for q in [paper_q] + [paper_q + rng.uniform(-0.5, 0.5, 6) for _ in range(3)]:
        wrenches = {"end": rng.normal(size=6) * 10, "v1": rng.normal(size=6) * 10}
        check_against_fd(paper_mp, q, wrenches)


def test_geometric_stiffness_matches_finite_differences_on_the_panda(panda_mp, rng):
    lo, hi = panda_mp.robot.q_lower, panda_mp.robot.q_upper
    for _ in range(4):
        q = rng.uniform(lo, hi)
        wrenches = {"hand": rng.normal(size=6) * 20, "elbow": np.r_[rng.normal(size=3) * 20, rng.normal(size=3)]}
        check_against_fd(panda_mp, q, wrenches)


def test_symmetric_for_forces_and_the_torques_part_lies_below_the_diagonal(panda_mp, rng):
    q = rng.uniform(panda_mp.robot.q_lower, panda_mp.robot.q_upper)
    f = np.r_[rng.normal(size=3) * 20, 0.0, 0.0, 0.0]
    t = np.r_[0.0, 0.0, 0.0, rng.normal(size=3) * 5]
    Kf = geometric_stiffness(panda_mp, q, {"hand": f})
    np.testing.assert_allclose(Kf, Kf.T, rtol=0, atol=1e-12 * np.abs(Kf).max())
    # a torque held in world: (dg/dq)[j, k] = t . (w_k x w_j) for k < j, zero on and above the diagonal
    Kt = geometric_stiffness(panda_mp, q, {"hand": t})
    assert np.abs(np.triu(Kt)).max() <= 1e-12 * np.abs(Kt).max()
    assert np.abs(Kt - Kt.T).max() > 0.1 * np.abs(Kt).max()  # not symmetric: not conservative
    J6 = point_jacobian(panda_mp, q, "hand")
    w = J6[3:].T
    np.testing.assert_allclose(Kt[3, 1], -t[3:] @ np.cross(w[1], w[3]), rtol=1e-12)
    # linear in the wrench
    np.testing.assert_allclose(geometric_stiffness(panda_mp, q, {"hand": f + t}), Kf + Kt, atol=1e-12)


def test_a_planar_arm_under_a_z_torque_has_no_geometric_term(paper_mp, paper_q):
    # all axes parallel: w_k x w_j = 0
    K = geometric_stiffness(paper_mp, paper_q, {"end": [0, 0, 0, 0, 0, 3.0]})
    assert np.abs(K).max() == 0.0


def test_wrenches_are_validated(paper_mp, paper_q):
    with pytest.raises(mpc.InputError, match="static points"):
        geometric_stiffness(paper_mp, paper_q, {"nope": np.zeros(6)})
    with pytest.raises(mpc.ShapeError):
        geometric_stiffness(paper_mp, paper_q, {"end": np.zeros(3)})
    with pytest.raises(mpc.InputError, match="dict"):
        geometric_stiffness(paper_mp, paper_q, [np.zeros(6)])
    assert np.abs(geometric_stiffness(paper_mp, paper_q, {})).max() == 0.0


# ------------------------------------------------------------------ loaded statics on the paper arm
def stiffness(mp, q, F, corrected):
    return solve_loaded(mp, q, {"end": F}) if corrected else mp.stiffness(q)[0]


def qc_setpoint_equilibrium(mp, q_c, F, corrected, steps=40):
    """q* of K_j(q*) (q* - q_c) = J(q*)^T F, K_j evaluated at q*, followed from q_c as the load grows."""
    q = q_c.copy()
    for s in np.linspace(0, 1, steps + 1)[1:]:
        res = lambda x, s=s: stiffness(mp, x, s * F, corrected) @ (x - q_c) - load_torque(mp, x, {"end": s * F})  # noqa: E731
        q = so.root(res, q, tol=1e-12).x
        assert np.abs(res(q)).max() < 1e-9
    return q


def held_equilibrium(mp, q_c, K, F, q0):
    """q of K (q - q_c) = J(q)^T F for a K held constant, from q0 (Newton: the Jacobian is K + K_g)."""
    res = lambda x: K @ (x - q_c) - load_torque(mp, x, {"end": F})  # noqa: E731
    sol = so.root(res, q0, jac=lambda x: K + geometric_stiffness(mp, x, {"end": F}), tol=1e-13)
    assert np.abs(res(sol.x)).max() < 1e-10
    return sol.x


def tangent_error(mp, q_c, F, corrected, dF=0.05):
    """||C_measured - C*|| / ||C*|| over the columns of fx, fy, tz at the end-point, and C_measured.

    Central differences of the points' displacement under F +- dF with K_j held at its q* value:
    the one-sided difference errs by O(dF) (about 0.25 dF/N relative here), the central one by O(dF^2).
    """
    q = qc_setpoint_equilibrium(mp, q_c, F, corrected)
    K = stiffness(mp, q, F, corrected)
    cols = []
    for row in (0, 1, 5):
        d = np.zeros(6)
        d[row] = dF
        qp, qm = held_equilibrium(mp, q_c, K, F + d, q), held_equilibrium(mp, q_c, K, F - d, q)
        xp, xm = mp.point_displacements(qp, q), mp.point_displacements(qm, q)
        cols.append(np.concatenate([xp["end"] - xm["end"], xp["v1"] - xm["v1"]]) / (2 * dF))
    C = np.array(cols).T
    C_star = mp.C_des[:, :3]
    Kt_min = np.linalg.eigvalsh(0.5 * (K + K.T) + geometric_stiffness(mp, q, {"end": F})).min()
    return float(np.linalg.norm(C - C_star) / np.linalg.norm(C_star)), C, Kt_min


def test_corrected_tangent_compliance_is_c_star_under_5_n(paper_mp, paper_q):
    F = np.array([0.0, -5.0, 0.0, 0.0, 0.0, 0.0])
    err_c, C_c, kt_c = tangent_error(paper_mp, paper_q, F, corrected=True)
    err_u, C_u, kt_u = tangent_error(paper_mp, paper_q, F, corrected=False)
    print(f"5 N: corrected {err_c:.2e} (Kt min {kt_c:.3g}), uncorrected {err_u:.3g} (Kt min {kt_u:.3g})")
    print("corrected C:\n", np.round(C_c, 5), "\nuncorrected C:\n", np.round(C_u, 5))
    assert err_c < 1e-3
    assert err_u > 10 * err_c
    assert kt_c > 0


def paper_K(mp, q):
    return mp.stiffness(q)[0]


def test_with_the_set_point_held_at_q_c_the_exact_correction_folds_before_10_n(paper_mp, paper_q):
    # The square case fixes the tangent stiffness: J(q*)^T C*^-1 J(q*) = K_j + K_g(q*), so a constant K_j
    # with the set-point at q_c must be K_paper(q*) - K_g(q*), and q* must solve R(q*, F) = 0. Along -y
    # that branch turns back (a limit point: det(dR/dq) changes sign, the load falls) below 10 N.
    branch = corrected_setpoint_branch(paper_mp, paper_q, {"end": np.array([0.0, -1.0, 0.0, 0.0, 0.0, 0.0])})
    lams, signs = branch.load, branch.det_sign
    k = int(np.argmax(lams))
    print(f"the branch from q_c turns back at {lams[k]:.3f} N")
    assert 5.0 < lams[k] < 10.0  # the 5 N case lies on it; the 10 N one does not
    assert lams[-1] < lams[k] - 1.0  # it turns back
    assert signs[0] != signs[-1]  # through a singular dR/dq


def field_equilibrium(mp, L, wrenches):
    """q of -K (q - q*) - b + g(q) = 0 for the law L held constant, from L.q_star (Newton)."""
    res = lambda x: -L.K @ (x - L.q_star) - L.bias + load_torque(mp, x, wrenches)  # noqa: E731
    jac = lambda x: -L.K - geometric_stiffness(mp, x, wrenches)  # noqa: E731
    sol = so.root(res, L.q_star, jac=jac, tol=1e-13)
    assert np.abs(res(sol.x)).max() < 1e-10
    return sol.x


def field_tangent(mp, L, name, F, rows, dF=0.05):
    """The points' central-difference compliance under F +- dF at `name` (columns: rows), the law L held."""
    cols = []
    for r in rows:
        d = np.zeros(6)
        d[r] = dF
        xp = mp.point_displacements(field_equilibrium(mp, L, {name: F + d}), L.q_star)
        xm = mp.point_displacements(field_equilibrium(mp, L, {name: F - d}), L.q_star)
        cols.append(np.concatenate([xp[p] - xm[p] for p in mp.point_names]) / (2 * dF))
    return np.array(cols).T


@pytest.mark.parametrize("newtons", [5.0, 10.0])
def test_the_loaded_law_has_tangent_compliance_c_star_at_its_equilibrium(paper_mp, paper_q, newtons):
    F = np.array([0.0, -newtons, 0.0, 0.0, 0.0, 0.0])
    L = loaded_gains(paper_mp, paper_q, {"end": F})
    assert not L.clipped
    # q* is the held law's equilibrium under F: its torque there is the load's opposite
    np.testing.assert_allclose(field_equilibrium(paper_mp, L, {"end": F}), L.q_star, atol=1e-10)
    np.testing.assert_allclose(L.bias, load_torque(paper_mp, L.q_star, {"end": F}), atol=1e-12)
    # tangent stiffness K + K_g(q*) = K_paper(q*): exact, and the points' compliance is C*
    np.testing.assert_allclose(
        L.K + geometric_stiffness(paper_mp, L.q_star, {"end": F}), paper_K(paper_mp, L.q_star), atol=1e-9
    )
    C = field_tangent(paper_mp, L, "end", F, (0, 1, 5))
    err = np.linalg.norm(C - paper_mp.C_des[:, :3]) / np.linalg.norm(paper_mp.C_des[:, :3])
    print(f"{newtons} N: tangent compliance off C* by {err:.2e}")
    # central differences err by O(dF^2): (0.05 N)^2 times the curvature, about 1e-4 relative here
    assert err < 1e-3


def test_the_loaded_equilibrium_moves_the_points_by_c_star_times_the_load(paper_mp, paper_q):
    # square problem, task frames fixed in world: dx = C* dF at every step of the path
    for newtons in (2.0, 10.0, 20.0):
        F = np.array([0.0, -newtons, 0.0, 0.0, 0.0, 1.0])
        q_star = loaded_equilibrium(paper_mp, paper_q, {"end": F})
        d = paper_mp.point_displacements(q_star, paper_q)
        expected = np.array(PAPER_C) * F[[0, 1, 5]]
        # RK4 with steps of at most PATH_STEP: error ~ PATH_STEP^4 per unit of path, far below 1e-6 m
        np.testing.assert_allclose(d["end"], expected, atol=1e-6)
        np.testing.assert_allclose(d["v1"], 0.0, atol=1e-6)


def test_a_loaded_equilibrium_continued_from_another_load_is_the_same(paper_mp, paper_q):
    F5, F10 = (np.array([0.0, -f, 0.0, 0.0, 0.0, 0.0]) for f in (5.0, 10.0))
    q5 = loaded_equilibrium(paper_mp, paper_q, {"end": F5})
    direct = loaded_equilibrium(paper_mp, paper_q, {"end": F10})
    continued = loaded_equilibrium(paper_mp, paper_q, {"end": F10}, start=(q5, {"end": F5}))
    np.testing.assert_allclose(continued, direct, atol=1e-7)
    np.testing.assert_array_equal(loaded_equilibrium(paper_mp, paper_q, {}), paper_q)


def test_the_loaded_law_on_the_panda_hand(panda):
    hand = mpc.CompliancePoint("hand", frame="panda_hand_tcp", axes="spatial", compliance=(0.01,) * 3 + (0.1,) * 3)
    mp = mpc.MultiPointCompliance(panda, [hand])  # 6 x 7: under-constrained, null compliance
    q_c = np.array([0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8])
    F = np.array([0.0, 0.0, -20.0, 0.0, 0.0, 0.0])
    L = loaded_gains(mp, q_c, {"hand": F})
    assert not L.clipped
    d = mp.point_displacements(L.q_star, q_c)["hand"]
    np.testing.assert_allclose(d, np.r_[0.01 * F[:3], 0.0, 0.0, 0.0], atol=1e-6)
    C = field_tangent(mp, L, "hand", F, range(6))
    err = np.linalg.norm(C - mp.C_des) / np.linalg.norm(mp.C_des)
    print(f"Panda, 20 N: tangent compliance off C* by {err:.2e}")
    assert err < 1e-3


def test_point_wrenches_from_the_external_torque(paper_mp, paper_q, rng):
    # the paper arm's J is square: the end-point's and the virtual point's planar rows are recovered
    W = np.zeros(12)
    W[[0, 1, 5]] = rng.normal(size=3) * 10
    W[[6, 7, 11]] = rng.normal(size=3) * 10
    tau = load_torque(paper_mp, paper_q, stacked_wrenches(paper_mp, W))
    np.testing.assert_allclose(point_wrenches_from_torque(paper_mp, paper_q, tau), W, atol=1e-9)


def test_stacked_wrenches_are_checked(paper_mp):
    with pytest.raises(mpc.InputError, match="static points"):
        stacked_wrenches(paper_mp, {"hand": np.zeros(6)})
    with pytest.raises(mpc.ShapeError, match="wrenches"):
        stacked_wrenches(paper_mp, np.zeros(6))
    with pytest.raises(mpc.InputError, match="finite"):
        stacked_wrenches(paper_mp, {"end": [0, np.nan, 0, 0, 0, 0]})
    s = stacked_wrenches(paper_mp, np.arange(12.0))
    np.testing.assert_array_equal(s["v1"], np.arange(6.0, 12.0))


# ------------------------------------------------------------------ not positive definite
def test_a_load_stiffer_than_c_star_gives_the_closest_positive_definite_stiffness(paper_mp, paper_q):
    F = {"end": [0.0, 100.0, 0.0, 0.0, 0.0, 0.0]}  # +y: the load stiffens the arm at q_c
    K_paper = paper_mp.stiffness(paper_q)[0]
    Kg = geometric_stiffness(paper_mp, paper_q, F)
    raw = K_paper - Kg
    assert np.linalg.eigvalsh(raw).min() < 0  # the case under test
    notices.forget()
    with notices.raising(), pytest.raises(LoadBucklingNotice, match="not positive definite"):
        solve_loaded(paper_mp, paper_q, F)
    K = solve_loaded(paper_mp, paper_q, F)
    floor = DEFAULT_FLOOR * np.linalg.eigvalsh(K_paper).max()
    lam = np.linalg.eigvalsh(K)
    assert lam.min() >= floor * (1 - 1e-9)
    # clipping only adds stiffness: the tangent stiffness K + K_g is at least K_paper
    assert np.linalg.eigvalsh(K + Kg - K_paper).min() >= -1e-9 * np.abs(K_paper).max()
    # closest: the raw matrix where its eigenvalues are above the floor
    lr, vr = np.linalg.eigh(raw)
    keep = lr > floor
    np.testing.assert_allclose(K @ vr[:, keep], vr[:, keep] * lr[keep], atol=1e-9 * np.abs(raw).max())
    notices.forget()


def test_an_unloaded_correction_is_the_paper_stiffness(paper_mp, paper_q):
    np.testing.assert_array_equal(solve_loaded(paper_mp, paper_q, {}), paper_mp.stiffness(paper_q)[0])
    with pytest.raises(mpc.InputError, match="floor"):
        solve_loaded(paper_mp, paper_q, {}, floor=0.0)
