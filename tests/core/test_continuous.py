"""The continuous treatment of small singular values (continuous.py).

Checked: it *is* the paper's solution wherever every singular value of ``W J`` is above the band
(every case, every form of ``W`` and of the null-space term); a direction whose singular value is
below the band gets exactly the null-space compliance; the solution is SPD and bounded; along a
trajectory through a singular configuration its largest per-step change of ``K_j`` shrinks with
the step, while the exact solution's does not (it jumps at the singular sample).
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

import multipoint_ctrl as mpc
from multipoint_ctrl import CompliancePoint, MultiPointCompliance, solve_joint_compliance
from multipoint_ctrl.apps.paper.experiment import PAPER_Q_C, paper_points
from multipoint_ctrl.core.continuous import DEFAULT_BAND, ContinuousSolver, retention, smoothstep, solve_continuous


def random_J(rng, rows, m, s_values=None):
    """A rows x m Jacobian with given singular values (default well above the band)."""
    k = min(rows, m)
    s = rng.uniform(0.3, 2.0, k) if s_values is None else np.asarray(s_values, dtype=float)
    U = np.linalg.qr(rng.normal(size=(rows, rows)))[0][:, :k]
    V = np.linalg.qr(rng.normal(size=(m, m)))[0][:, :k]
    return (U * s) @ V.T


def random_spd(rng, n, scale=0.05):
    A = rng.normal(size=(n, n))
    return scale * (A @ A.T / n + 0.2 * np.eye(n))


def rel(a, b) -> float:
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


# ---------------------------------------------------------------------- equal to the paper's solution


@pytest.mark.parametrize("rows, m", [(3, 6), (6, 6), (9, 6), (6, 7), (18, 7)])
@pytest.mark.parametrize("W_form", ["none", "vector", "matrix"])
@pytest.mark.parametrize("null_form", ["scalar", "matrix", "none", "Z"])
def test_equals_exact_above_the_band(rows, m, W_form, null_form, rng):
    J = random_J(rng, rows, m)
    C = random_spd(rng, rows)
    W = {
        "none": None,
        "vector": rng.uniform(0.5, 3.0, rows),
        "matrix": np.eye(rows) + 0.1 * rng.normal(size=(rows, rows)),
    }[W_form]
    if W_form != "none":  # W J must stay above the band too
        assert np.linalg.svd((np.diag(W) if W.ndim == 1 else W) @ J, compute_uv=False)[-1] > DEFAULT_BAND[1]
    kw = {
        "scalar": {"null_compliance": 0.3},
        "matrix": {"null_compliance": random_spd(rng, m, 1.0)},
        "none": {},
        "Z": {"Z": random_spd(rng, m, 1.0)},
    }[null_form]
    exact = solve_joint_compliance(J, C, W, **kw)
    cont = solve_continuous(J, C, W, **kw)
    assert rel(cont.C_joint, exact.C_joint) < 1e-10
    assert (exact.K_joint is None) == (cont.K_joint is None)
    if exact.K_joint is not None:
        assert rel(cont.K_joint, exact.K_joint) < 1e-9
    assert cont.rank == exact.rank and cont.case == exact.case
    assert cont.cost == pytest.approx(exact.cost, rel=1e-8, abs=1e-12)


def test_fields_are_truthful(rng):
    J = random_J(rng, 6, 7, [2.0, 1.0, 0.5, 0.1, 0.012, 0.0])  # one in the band, one zero
    C = random_spd(rng, 6)
    sol = solve_continuous(J, C, null_compliance=0.2)
    np.testing.assert_allclose(sol.C_achieved, J @ sol.C_joint @ J.T, atol=1e-12)
    np.testing.assert_allclose(sol.K_joint @ sol.C_joint, np.eye(7), atol=1e-9)
    np.testing.assert_allclose(sol.J_a @ sol.J_b, J, atol=1e-12)
    np.testing.assert_allclose(sol.C_jb, sol.J_b @ sol.C_joint @ sol.J_b.T, atol=1e-12)
    np.testing.assert_allclose(sol.singular_values, np.linalg.svd(J, compute_uv=False), atol=1e-12)
    assert sol.rank == 5 and sol.case == mpc.ConstraintCase.SINGULAR
    assert sol.cost == pytest.approx(np.linalg.norm(C - sol.C_achieved))


# ---------------------------------------------------------------------- below and inside the band


def test_direction_below_the_band_gets_the_null_compliance(rng):
    """A singular value below s_lo: that direction's compliance is exactly n, whatever C*."""
    n = 0.25
    for s_small in (0.0, 1e-9, 0.5 * DEFAULT_BAND[0]):
        J = random_J(rng, 3, 6, [1.5, 0.8, s_small])
        C = random_spd(rng, 3)
        sol = solve_continuous(J, C, null_compliance=n)
        v = np.linalg.svd(J)[2][2]
        assert v @ sol.C_joint @ v == pytest.approx(n, rel=1e-12)
        assert v @ sol.K_joint @ v == pytest.approx(1.0 / n, rel=1e-9)
        np.testing.assert_allclose(sol.C_joint @ v, n * v, atol=1e-12)  # v is an eigenvector


def test_spd_and_bounded_near_singularity(rng):
    """``||C_j||_2 <= (1.125 / s_hi)^2 ||C*||_2 + n`` for any J; K_j SPD."""
    n = 0.1
    s_hi = DEFAULT_BAND[1]
    for _ in range(20):
        s = np.sort(rng.uniform(0.0, 2.0 * s_hi, 6))[::-1]
        J = random_J(rng, 6, 7, s)
        C = random_spd(rng, 6)
        sol = solve_continuous(J, C, null_compliance=n)
        assert np.linalg.norm(sol.C_joint, 2) <= (1.125 / s_hi) ** 2 * np.linalg.norm(C, 2) + n + 1e-12
        assert np.linalg.eigvalsh(sol.K_joint).min() > 0
        np.testing.assert_allclose(sol.K_joint, sol.K_joint.T, atol=0)


def test_retention_function():
    lo, hi = DEFAULT_BAND
    assert retention(0.0) == 0.0 and retention(lo) == 0.0 and retention(hi) == 1.0 and retention(10 * hi) == 1.0
    s = np.linspace(0.0, 2 * hi, 1001)
    psi = retention(s)
    assert np.all(np.diff(psi) >= 0)
    assert smoothstep(0.5) == 0.5
    # C1: the slope vanishes at both ends of the band
    h = 1e-7
    assert abs(retention(hi - h) - 1.0) < 1e-9 and retention(lo + h) < 1e-9


def test_solution_continuous_in_J_across_the_rank_change(rng):
    """J(e) = J0 + e J1 with J0 rank-deficient: the continuous K changes by O(e), the exact one jumps."""
    J0 = random_J(rng, 6, 6, [2.0, 1.0, 0.5, 0.3, 0.2, 0.0])
    J1 = rng.normal(size=(6, 6))
    C = random_spd(rng, 6)
    K = {}
    for e in (0.0, 1e-8, 2e-8):
        K[e] = (
            solve_continuous(J0 + e * J1, C, null_compliance=0.1).K_joint,
            solve_joint_compliance(J0 + e * J1, C, null_compliance=0.1).K_joint,
        )
    d1 = np.linalg.norm(K[1e-8][0] - K[0.0][0])
    d2 = np.linalg.norm(K[2e-8][0] - K[0.0][0])
    assert d1 < 1e-5 and d2 < 1e-5
    jump = np.linalg.norm(K[1e-8][1] - K[0.0][1])
    assert jump > 1.0  # the exact solution's jump at the rank change (~ 1/n and the Schur term)


# ---------------------------------------------------------------------- along a trajectory


def _max_step(mp, path, N) -> float:
    Ks = np.array([mp.solve(path(t)).K_joint for t in np.linspace(0.0, 1.0, N)])
    return float(np.max(np.linalg.norm(np.diff(Ks, axis=0), axis=(1, 2))))


def test_per_step_change_shrinks_with_the_step_through_a_singular_configuration(planar6):
    """The paper's 6 x 6 problem with q5 = q6 = 0.6 (2t - 1): links 4-6 line up at t = 1/2."""
    end, v1 = paper_points()

    def path(t):
        q = PAPER_Q_C.copy()
        q[4] = q[5] = 0.6 * (2.0 * t - 1.0)
        return q

    cont = MultiPointCompliance(planar6, [end, v1], solver=ContinuousSolver())
    exact = MultiPointCompliance(planar6, [end, v1])
    c_coarse, c_fine = _max_step(cont, path, 201), _max_step(cont, path, 801)
    e_coarse, e_fine = _max_step(exact, path, 201), _max_step(exact, path, 801)
    assert c_fine < 0.35 * c_coarse  # ~ proportional to the step (4x smaller)
    assert e_fine > 0.9 * e_coarse > 1.0 / exact.null_compliance  # a jump: it does not shrink


def test_mp_with_continuous_solver_is_exact_at_the_paper_configuration(planar6):
    end, v1 = paper_points()
    exact = MultiPointCompliance(planar6, [end, v1]).solve(PAPER_Q_C)
    cont = MultiPointCompliance(planar6, [end, v1], solver=ContinuousSolver()).solve(PAPER_Q_C)
    assert exact.singular_values[-1] > DEFAULT_BAND[1]
    assert rel(cont.K_joint, exact.K_joint) < 1e-10
    # solve_jacobian uses the solver too
    mp = MultiPointCompliance(planar6, [end, v1], solver=ContinuousSolver((0.1, 0.2)))
    J = mp.jacobian(PAPER_Q_C)
    # exact: solve(q) is the same solver on the same J (static.jacobian(q)), not another computation
    np.testing.assert_allclose(mp.solve_jacobian(J).K_joint, mp.solve(PAPER_Q_C).K_joint, rtol=0, atol=0)
    assert rel(mp.solve(PAPER_Q_C).K_joint, exact.K_joint) > 1e-3  # a band above s_min changes it


# ---------------------------------------------------------------------- validation and layers


@pytest.mark.parametrize(
    "band, match",
    [
        ((0.02, 0.01), r"band: expected .*0 <= s_lo < s_hi, got \(0.02, 0.01\)"),
        ((-0.1, 0.1), "band: expected"),
        ((0.0, float("nan")), "band: expected"),
        ((0.1,), "band: expected two numbers"),
        ("ab", "band: expected two numbers"),
        (None, "band: expected two numbers"),
    ],
)
def test_band_validation(band, match):
    with pytest.raises(mpc.InputError, match=match):
        ContinuousSolver(band)
    with pytest.raises(mpc.InputError, match=match):
        solve_continuous(np.eye(2), np.eye(2), band=band)


def test_inputs_validated_like_the_exact_solver(rng):
    with pytest.raises(mpc.ShapeError, match="C_des"):
        solve_continuous(np.eye(3), np.eye(2))
    with pytest.raises(mpc.NotPositiveDefiniteError, match="null_compliance"):
        solve_continuous(np.eye(3), np.eye(3), null_compliance=-np.eye(3))
    with pytest.raises(mpc.InputError, match="null_compliance, Z"):
        solve_continuous(np.eye(3), np.eye(3), null_compliance=1.0, Z=np.eye(3))


def test_mp_solver_validation(planar6):
    end, _ = paper_points()
    with pytest.raises(mpc.InputError, match=r"solver: expected None .* got int"):
        MultiPointCompliance(planar6, [end], solver=5)


def test_semidefinite_C_gives_no_K_with_a_reason(rng):
    J = random_J(rng, 3, 6)
    C = np.diag([0.1, 0.1, 0.0])
    sol = solve_continuous(J, C, null_compliance=0.1)
    assert sol.K_joint is None and "semidefinite" in sol.K_joint_reason
    sol = solve_continuous(J, np.eye(3))  # Z = 0: no stiffness in the self-motion
    assert sol.K_joint is None and "null_compliance" in sol.K_joint_reason


def test_continuous_module_is_numpy_only():
    code = (
        "import json, sys; import multipoint_ctrl.core.continuous; "
        "print(json.dumps([m for m in ('pinocchio', 'pydrake', 'scipy', 'matplotlib', 'coal') if m in sys.modules]))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120)
    assert json.loads(out.stdout.strip().splitlines()[-1]) == []


def test_compliance_point_unaffected(planar6):
    """The static path without a solver is untouched: no solver, no point sources."""
    p = CompliancePoint("end", "tip", axes="planar", compliance=[0.05, 0.01, 0.01])
    mp = MultiPointCompliance(planar6, [p])
    assert mp.solver is None and mp.point_sources == ()
