"""The torque and torque-rate limits (control/limits.py): exact clipping, and the quick test at the limits."""

from __future__ import annotations

import numpy as np
import pytest

from multipoint_ctrl.control.limits import TorqueLimiter, clip_torque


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
