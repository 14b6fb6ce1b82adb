"""kinematics/point_force_fit.py: the per-point weighted least squares against a direct solve."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from multipoint_ctrl.kinematics.point_force_fit import PointForceFit

EPS = np.finfo(float).eps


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


def test_a_force_inside_the_cone_is_the_weighted_least_squares_force(rng):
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


def test_a_force_out_of_the_cone_is_projected_onto_it(rng):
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
