"""Whether a sampled loop holds (control/sampling.py): the radius against scipy's exact hold, the period search."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg


def _spd(rng, m, scale):
    A = rng.standard_normal((m, m))
    return scale * (A @ A.T / m + 0.2 * np.eye(m))


def test_sampled_loop_radius_is_the_exact_zero_order_hold(rng):
    """Against scipy's matrix exponential of the arm with its torque held over a period."""
    from multipoint_ctrl.control.sampling import sampled_loop_radius

    m = 4
    for _ in range(5):
        K, B, M = _spd(rng, m, 100.0), _spd(rng, m, 1.0), _spd(rng, m, 0.5)
        for T in (1e-3, 1e-2, 4e-2):
            n = 2 * m
            aug = np.zeros((3 * m, 3 * m))
            aug[:m, m:n] = np.eye(m)  # dx = v
            aug[m:n, n:] = np.linalg.inv(M)  # dv = M^-1 tau, tau held
            E = scipy.linalg.expm(aug * T)
            step = E[:n, :n] - E[:n, n:] @ np.hstack([K, B])
            expected = np.max(np.abs(np.linalg.eigvals(step)))
            assert sampled_loop_radius(K, B, M, T) == pytest.approx(expected, rel=1e-9)


def test_largest_stable_period_is_where_the_radius_crosses_one(rng):
    from multipoint_ctrl.control.sampling import largest_stable_period, sampled_loop_check, sampled_loop_radius

    K, B, M = _spd(rng, 5, 100.0), _spd(rng, 5, 1.0), _spd(rng, 5, 0.5)
    T = largest_stable_period(K, B, M, 1.0)
    assert 0.0 < T < 1.0
    assert sampled_loop_radius(K, B, M, T) <= 1.0 < sampled_loop_radius(K, B, M, 1.02 * T)
    assert largest_stable_period(K, B, M, 0.5 * T) == 0.5 * T  # stable: the period itself
    radius, problem = sampled_loop_check(K, B, M, 2.0 * T)
    assert radius > 1.0 and f"stable below about {T * 1e3:.3g} ms" in problem
    assert sampled_loop_check(K, B, M, 0.5 * T)[1] is None
    _, problem = sampled_loop_check(K, np.zeros((5, 5)), M, 1e-4)  # undamped: a held spring gains energy
    assert problem.endswith("at any period: some mode has no damping")
