"""The torque law's pieces (core/law.py): eq. (19) by hand, modal damping, the torque limits."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from multipoint_ctrl.core.law import TorqueLimiter, clip_torque, impedance_torque, modal_damping


def test_impedance_torque_by_hand(rng):
    m = 5
    K, B = np.diag(rng.uniform(1, 5, m)), np.diag(rng.uniform(0.1, 1, m))
    q, v, q_d, v_d, g = (rng.standard_normal(m) for _ in range(5))
    np.testing.assert_allclose(impedance_torque(K, B, q, v, q_d), -K @ (q - q_d) - B @ v, rtol=1e-14)
    np.testing.assert_allclose(
        impedance_torque(K, B, q, v, q_d, g, v_d), -K @ (q - q_d) - B @ (v - v_d) + g, rtol=1e-14
    )
    np.testing.assert_allclose(impedance_torque(K, 0.7, q, v, q_d), -K @ (q - q_d) - 0.7 * v, rtol=1e-14)


def test_modal_damping_gives_every_mode_the_ratio(rng):
    m = 6
    A = rng.standard_normal((m, m))
    K, M = A @ A.T + m * np.eye(m), np.diag(rng.uniform(0.1, 2.0, m))
    B = modal_damping(K, M, 0.7)
    lam, Phi = scipy.linalg.eigh(K, M)
    np.testing.assert_allclose(Phi.T @ B @ Phi, np.diag(2 * 0.7 * np.sqrt(lam)), atol=1e-10)


def limits_reference(tau, limit, previous, step):
    out = np.clip(tau, -limit, limit) if limit is not None else tau.copy()
    if step is not None:
        out = np.clip(out, previous - step, previous + step)
    return out


@pytest.mark.parametrize("kind", ["limit", "step", "both"])
def test_clip_torque_respects_both_limits_and_flags_them(rng, kind):
    m = 7
    for _ in range(300):
        limit = rng.uniform(1.0, 20.0, m) if kind != "step" else None
        step = rng.uniform(0.1, 2.0, m) if kind != "limit" else None
        previous = rng.uniform(-1, 1, m) * (limit if limit is not None else 10.0)
        tau = rng.uniform(-40, 40, m)
        expected = limits_reference(tau, limit, previous, step)
        got, sat, rate = clip_torque(tau.copy(), limit, previous, step)
        np.testing.assert_array_equal(got, expected)
        assert sat == (limit is not None and bool(np.any(np.abs(tau) > limit)))
        if limit is not None:
            assert np.all(np.abs(got) <= limit)
        if step is not None:
            # (previous + step) - previous rounds to step within one ulp of |previous|
            assert np.all(np.abs(got - previous) <= step + 2 * np.spacing(np.abs(previous) + step))
        got2, sat2, rate2 = TorqueLimiter(limit, step).apply(tau.copy(), previous if step is not None else None)
        np.testing.assert_array_equal(got2, got)
        assert (sat2, rate2) == (sat, rate)


def test_limits_that_do_not_act_change_nothing(rng):
    tau = rng.uniform(-1, 1, 6)
    got, sat, rate = TorqueLimiter(np.full(6, 5.0), np.full(6, 5.0)).apply(tau.copy(), tau + 0.1)
    np.testing.assert_array_equal(got, tau)
    assert not sat and not rate


def test_impedance_torque_names_a_wrong_size(rng):
    from multipoint_ctrl.errors import ShapeError

    K = np.eye(6)
    with pytest.raises(ShapeError, match=r"q: expected shape \(6,\), got \(5,\)"):
        impedance_torque(K, 1.0, np.zeros(5), np.zeros(6), np.zeros(6))
    with pytest.raises(ShapeError, match=r"gravity: expected shape \(6,\), got \(7,\)"):
        impedance_torque(K, 1.0, np.zeros(6), np.zeros(6), np.zeros(6), np.zeros(7))


def test_modal_damping_refuses_bad_matrices():
    from multipoint_ctrl.errors import NotFiniteError, NotPositiveDefiniteError

    K, M = np.eye(3), np.eye(3)
    with pytest.raises(NotFiniteError, match="K: expected finite"):
        modal_damping(np.full((3, 3), np.nan), M, 0.5)
    with pytest.raises(NotPositiveDefiniteError, match="M: expected a symmetric positive definite"):
        modal_damping(K, -np.eye(3), 0.5)
    with pytest.raises(ValueError, match="zeta"):
        modal_damping(K, M, 0.0)


def test_the_torque_limit_wins_over_a_previous_torque_outside_it():
    """A previous torque beyond the limit (the gravity that held the arm, say): the rate limit alone
    would keep the torque outside the limit; the limit is a hard rule."""
    limit, step = np.full(3, 10.0), np.full(3, 1.0)
    previous = np.array([22.0, -15.0, 0.0])
    got, sat, rate = clip_torque(np.array([21.0, -14.5, 0.2]), limit, previous, step)
    np.testing.assert_array_equal(got, [10.0, -10.0, 0.2])
    assert sat and rate
    got2, _, _ = TorqueLimiter(limit, step).apply(np.array([21.0, -14.5, 0.2]), previous)
    np.testing.assert_array_equal(got2, got)


def test_a_tick_never_leaves_the_torque_limit_under_gravity(panda):
    import multipoint_ctrl as mpc
    from multipoint_ctrl.kinematics.control_law import ComplianceLaw
    from multipoint_ctrl.kinematics.robots import PANDA_Q_READY

    hand = mpc.CompliancePoint("hand", "panda_hand", axes="translation", compliance=[0.002] * 3)
    mp = mpc.MultiPointCompliance(panda, [hand], null_compliance=0.1)
    law = ComplianceLaw(
        mp, PANDA_Q_READY, gravity_compensation=True, period=1e-3, torque_limit=5.0, torque_rate_limit=1000.0
    )
    assert np.abs(panda.gravity(PANDA_Q_READY)).max() > 5.0  # gravity alone is beyond the limit
    memory = law.initial_memory()
    for _ in range(3):
        tau, _ = law.evaluate(PANDA_Q_READY, np.zeros(7), law.q_c, None, memory, tick=True)
        assert np.abs(tau).max() <= 5.0


@pytest.mark.parametrize("uniform", [True, False])
def test_the_limiters_quick_test_is_exact_at_the_limits(rng, uniform):
    """The norm test settles most ticks; at and one ulp around every limit, with the other joints
    quiet or not, ``check`` says exactly whether some joint is over its limit or its step."""
    m = 7
    limit = np.full(m, 12.0) if uniform else np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])
    step = np.full(m, 1.0) if uniform else np.linspace(0.5, 2.0, m)
    lim = TorqueLimiter(limit, step)
    cases = 0
    for _ in range(400):
        previous = rng.uniform(-0.9, 0.9, m) * limit * rng.choice([0.0, 1.0], m)
        tau = previous + rng.uniform(-0.5, 0.5, m) * step * rng.choice([0.0, 1.0], m)
        j = rng.integers(m)
        where = rng.choice(["limit", "step"])
        edge = limit[j] if where == "limit" else previous[j] + step[j]
        for x in (np.nextafter(edge, -np.inf), edge, np.nextafter(edge, np.inf)):
            t = tau.copy()
            t[j] = x
            over = bool(np.any(np.abs(t) > limit) or np.any(np.abs(t - previous) > step))
            assert lim.check(t.tolist(), t, previous) == over, (t, previous)
            got, sat, rate = lim.apply(t.copy(), previous)
            exact, sat_exact, rate_exact = clip_torque(t.copy(), limit, previous, step)
            assert (sat, rate) == (sat_exact, rate_exact) and (sat or rate) == over
            np.testing.assert_array_equal(got, exact)
            cases += 1
    quiet = np.zeros(m)
    assert not lim.check(quiet.tolist(), quiet, quiet)  # the norm test alone settles a quiet tick
    assert cases == 1200


def _spd(rng, m, scale):
    A = rng.standard_normal((m, m))
    return scale * (A @ A.T / m + 0.2 * np.eye(m))


def test_sampled_loop_radius_is_the_exact_zero_order_hold(rng):
    """Against scipy's matrix exponential of the arm with its torque held over a period."""
    from multipoint_ctrl.core.law import sampled_loop_radius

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
    from multipoint_ctrl.core.law import largest_stable_period, sampled_loop_check, sampled_loop_radius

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
