"""kinematics/point_force_fit.py: the per-point weighted least squares against a direct solve."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from multipoint_ctrl.kinematics import point_force_fit as pff
from multipoint_ctrl.kinematics.point_force_fit import PointForceFit

EPS = np.finfo(float).eps


@pytest.fixture(params=["compiled", "numpy"])
def path(request, monkeypatch):
    """A test on both paths of ``fit``: numba's loop and numpy's calls."""
    if request.param == "numpy":
        monkeypatch.setattr(pff, "_KERNEL", None)
        monkeypatch.setattr(pff, "_RESOLVED", True)
    else:
        assert pff.jit()
    return request.param


def test_the_compiled_path_is_the_one_installed():
    """The test environment has the ``fast`` extra: ``fit`` runs compiled there (and so in CI)."""
    assert pff.jit() and pff._compiled() is not None


def test_the_environment_can_keep_numpy(monkeypatch):
    monkeypatch.setenv("MULTIPOINT_CTRL_JIT", "0")
    assert pff._compiled() is None


def test_compiled_and_numpy_agree_on_an_arms_samples(rng, collision_panda):
    """On the Panda's link samples, as the localizer passes them (a joint's strided range, a
    neighbourhood's copy), the two paths agree within their rounding. They sum ``G = sum_k c_k m_k``
    and ``b`` in different orders: each entry is off by up to ``10 eps sum_k |c_k m_k|`` (the terms
    may cancel), which the 3 x 3 solve amplifies by ``|G^-1|``; then the solve's own ``cond(G) eps``,
    and the terms of ``chi2 = tau_w - b^T f + (p - f)^T G (p - f)`` (``p``: the force projected on the
    cone, no farther from another force than the two forces are)."""
    from multipoint_ctrl.kinematics.contact_localizer import ContactLocalizer
    from multipoint_ctrl.kinematics.robots import urdf_path

    loc = ContactLocalizer(collision_panda, collision_urdf=urdf_path("panda").with_name("panda_collision.urdf"))
    fit = loc._pf
    q = collision_panda.neutral() + rng.uniform(-0.5, 0.5, 7)
    pin.computeJointJacobians(loc._model, loc._data, collision_panda.configuration(q))
    for j, (a, b) in loc._ranges.items():
        J = pin.getJointJacobian(loc._model, loc._data, j, pin.LOCAL)
        tau = rng.normal(0.0, 3.0, 7)
        coef, h = fit.coefficients(J, tau)
        tau_w = float(tau @ (fit._w * tau))
        for cols in (slice(a, b), np.arange(a, b)[::7]):
            monoT, mT = fit.monoT[:, cols], fit.mT[:, cols]
            chi_c, p_c = fit.fit(monoT, mT, fit.nT[:, cols], coef, h, tau_w)
            chi_n, p_n = fit.fit_numpy(monoT, mT, fit.nT[:, cols], coef, h, tau_w)
            G = np.moveaxis((coef.T @ monoT)[pff._FULL], 2, 0)  # (N, 3, 3)
            b_ = (h.T @ mT).T  # (N, 3)
            f = np.linalg.solve(G, b_[..., None])[..., 0]
            dG = 20 * EPS * np.linalg.norm(np.moveaxis((np.abs(coef).T @ np.abs(monoT))[pff._FULL], 2, 0), axis=(1, 2))
            db = 16 * EPS * np.linalg.norm(np.abs(h).T @ np.abs(mT), axis=0)
            cond, norm_G = np.linalg.cond(G), np.linalg.norm(G, 2, axis=(1, 2))
            f_size, b_size = np.linalg.norm(f, axis=1), np.linalg.norm(b_, axis=1)
            df = cond / norm_G * (dG * f_size + db) + 64 * EPS * cond * f_size
            np.testing.assert_array_less(np.abs(p_c - p_n).max(axis=0), df + 1e-300)
            d = f_size + np.linalg.norm(p_n, axis=0)  # |p - f|, at most
            terms = tau_w + b_size * f_size + norm_G * d**2
            dchi = db * f_size + b_size * df + dG * d**2 + 4 * norm_G * d * df + 64 * EPS * terms
            np.testing.assert_array_less(np.abs(chi_c - chi_n), dchi)


def direct(J, w, p, tau):
    """min_f (tau - A f)^T W (tau - A f), A = J_v^T + J_w^T [p]x, by numpy's least squares."""
    A = J[:3].T + J[3:].T @ pin.skew(p)
    s = np.sqrt(w)
    f, *_ = np.linalg.lstsq(s[:, None] * A, s * tau, rcond=None)
    r = tau - A @ f
    return f, float(r @ (w * r)), A


def setup(rng, n=12, m=7):
    J = rng.normal(size=(6, m))
    w = rng.uniform(1.0, 25.0, m)  # 1 / sigma^2 for sigma of 0.2 to 1 N m
    points = rng.uniform(-0.1, 0.1, (n, 3))
    normals = rng.normal(size=(n, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    return J, w, points, normals


def run(fit, J, tau, w):
    coef, h = fit.coefficients(J, tau)
    return fit.fit(fit.monoT, fit.mT, fit.nT, coef, h, float(tau @ (w * tau)))


def test_a_force_inside_the_cone_is_the_weighted_least_squares_force(rng, path):
    J, w, points, normals = setup(rng)
    fit = PointForceFit(points, normals, w, friction=1.0)
    for k in range(len(points)):
        f_true = -20.0 * normals[k] + 2.0 * np.cross(normals[k], [1.0, 0.0, 0.0])  # well inside |f_t| <= f_n
        tau = (J[:3].T + J[3:].T @ pin.skew(points[k])) @ f_true + rng.normal(scale=0.05, size=J.shape[1])
        chi, forces = run(fit, J, tau, w)
        f, chi_direct, A = direct(J, w, points[k], tau)
        # the 3 x 3 normal equations against the SVD of W^1/2 A: a few rounding steps of cond(A)^2 |f|
        # (+ the ridge's pull, ridge |G^-1| |f|)
        G = A.T @ (w[:, None] * A)
        ridge_pull = 1e-12 * float(np.sum(w)) * np.linalg.norm(np.linalg.inv(G), 2) * np.linalg.norm(f)
        tol = 1e3 * EPS * np.linalg.cond(A) ** 2 * np.linalg.norm(f) + 2 * ridge_pull
        np.testing.assert_allclose(forces[:, k], f, rtol=0, atol=tol)
        # chi2 from expanded terms (tau^T W tau - 2 b^T f + f^T G f) cancels: rounding of tau^T W tau;
        # and the fit's ridge (1e-12 sum(w) on G's diagonal) adds at most ridge |f|^2 to it
        ridge = 1e-12 * float(np.sum(w))
        assert abs(chi[k] - chi_direct) < 1e3 * EPS * float(tau @ (w * tau)) + 2 * ridge * float(f @ f)


def test_a_force_out_of_the_cone_is_projected_onto_it(rng, path):
    J, w, points, normals = setup(rng, n=6)
    mu = 0.5
    fit = PointForceFit(points, normals, w, friction=mu)
    for k in range(len(points)):
        n = normals[k]
        t = np.cross(n, [0.0, 0.0, 1.0])
        t /= np.linalg.norm(t)
        f_true = -5.0 * n + 20.0 * t  # |f_t| = 4 f_n: outside the cone of mu = 0.5
        tau = (J[:3].T + J[3:].T @ pin.skew(points[k])) @ f_true
        chi, forces = run(fit, J, tau, w)
        f = forces[:, k]
        fn = -float(f @ n)
        ft = np.linalg.norm(f + fn * n)
        assert fn > 0.0 and abs(ft - mu * fn) < 1e-9 * np.linalg.norm(f_true)  # on the cone's boundary
        _, chi_free, _ = direct(J, w, points[k], tau)
        assert chi[k] > chi_free + 1.0  # the constraint costs: the free fit was exact
