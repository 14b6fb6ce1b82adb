"""Whether a sampled loop holds (control/sampling.py): the radius against scipy's exact hold, the period search."""

from __future__ import annotations

from pathlib import Path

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


def _filtered_delayed_step(K, B, M, T, alpha, delay):
    """One tick of the loop as a function (exact hold by scipy's matrix exponential), from which its matrix is read."""
    m = K.shape[0]
    aug = np.zeros((3 * m, 3 * m))
    aug[:m, m : 2 * m] = np.eye(m)
    aug[m : 2 * m, 2 * m :] = np.linalg.inv(M)
    E = scipy.linalg.expm(aug * T)

    def step(z):
        x, v, a_prev = z[:m], z[m : 2 * m], z[2 * m : 3 * m]
        queue = [z[3 * m + j * m : 4 * m + j * m] for j in range(delay)]  # c_{k-1}, ..., c_{k-delay}
        c = -K @ x - B @ v
        used = queue[-1] if delay else c
        a = alpha * used + (1.0 - alpha) * a_prev
        xv = E[: 2 * m, : 2 * m] @ np.concatenate([x, v]) + E[: 2 * m, 2 * m :] @ a
        return np.concatenate([xv, a, *([c, *queue[:-1]] if delay else [])])

    n = 3 * m + delay * m
    return np.column_stack([step(e) for e in np.eye(n)])


def test_the_radius_with_a_filter_and_a_delay_is_that_of_the_loop_tick_by_tick(rng):
    """libfranka's filter against the last applied torque and ticks of delay, against a tick written out."""
    from multipoint_ctrl.control.sampling import low_pass_gain, sampled_loop_radius

    m = 3
    alpha = low_pass_gain(1e-3, 30.0)
    assert alpha == pytest.approx(1e-3 / (1e-3 + 1.0 / (2.0 * np.pi * 30.0)), rel=1e-15)
    assert round(alpha, 3) == 0.159  # DESIGN section 7
    assert low_pass_gain(1e-3, None) == 1.0
    for _ in range(4):
        K, B, M = _spd(rng, m, 100.0), _spd(rng, m, 1.0), _spd(rng, m, 0.5)
        for T, fc, delay in ((1e-3, 30.0, 1), (1e-2, 10.0, 2), (4e-3, None, 3), (1e-3, 30.0, 0)):
            a = low_pass_gain(T, fc)
            expected = np.max(np.abs(np.linalg.eigvals(_filtered_delayed_step(K, B, M, T, a, delay))))
            got = sampled_loop_radius(K, B, M, T, low_pass_freq=fc, delay=delay)
            assert got == pytest.approx(expected, rel=1e-9)
        # without filter or delay, the plain hold (whose own test is above)
        assert sampled_loop_radius(K, B, M, 1e-2, low_pass_freq=None, delay=0) == pytest.approx(
            np.max(np.abs(np.linalg.eigvals(_filtered_delayed_step(K, B, M, 1e-2, 1.0, 0)))), rel=1e-9
        )


def test_the_drivers_filter_and_delay_make_a_stiff_panda_hand_unstable(panda):
    """DESIGN section 7's figures at the Panda's ready pose, B_j = 5 I, 1 kHz: a stiff hand (2000 N/m,
    200 N m/rad) is stable held (0.9979) and not with the 30 Hz filter and one tick of delay (1.0004);
    the example's gains with the filter and two ticks of delay, 1.034."""
    import multipoint_ctrl as mpc
    from multipoint_ctrl.apps.nodes.points_file import load_points_file
    from multipoint_ctrl.control.sampling import sampled_loop_check, sampled_loop_radius
    from multipoint_ctrl.kinematics.robots import PANDA_Q_READY

    M = panda.mass_matrix(PANDA_Q_READY)
    B = 5.0 * np.eye(7)
    hand = mpc.CompliancePoint("hand", "panda_hand", axes="spatial", compliance=[1 / 2000] * 3 + [1 / 200] * 3)
    K, _ = mpc.MultiPointCompliance(panda, [hand], null_compliance=0.1).stiffness(PANDA_Q_READY)
    # the figures are quoted to 4 decimals: within half a unit of the last
    assert sampled_loop_radius(K, B, M, 1e-3) == pytest.approx(0.9979, abs=5e-5)
    assert sampled_loop_radius(K, B, M, 1e-3, delay=1) == pytest.approx(0.9979, abs=5e-5)
    assert sampled_loop_radius(K, B, M, 1e-3, low_pass_freq=30.0, delay=1) == pytest.approx(1.0004, abs=5e-5)
    example = load_points_file(Path(__file__).resolve().parents[2] / "examples" / "panda_points.toml")
    K_ex, _ = example.compliance().stiffness(PANDA_Q_READY)
    assert sampled_loop_radius(K_ex, B, M, 1e-3, low_pass_freq=30.0, delay=2) == pytest.approx(1.034, abs=5e-4)
    # what the check says: the filter off is stable here, and so is a little less damping
    radius, problem = sampled_loop_check(K, B, M, 1e-3, low_pass_freq=30.0, delay=1)
    assert radius > 1.0
    assert "30 Hz low-pass filter and 1 tick of delay" in problem
    assert "stable without the filter" in problem and "--low_pass_freq=1000" in problem
    b = float(problem.split("a damping of at most ")[1].split(" ")[0])
    assert 0.0 < b < 5.0
    assert sampled_loop_radius(K, b * np.eye(7), M, 1e-3, low_pass_freq=30.0, delay=1) <= 1.0
    assert sampled_loop_radius(K, 1.02 * b * np.eye(7), M, 1e-3, low_pass_freq=30.0, delay=1) > 1.0
    _, problem = sampled_loop_check(K_ex, B, M, 1e-3, low_pass_freq=30.0, delay=2)
    assert "stable without the filter" not in problem  # 1.067 without it: the filter is not the cause there
    assert sampled_loop_radius(K_ex, B, M, 1e-3, delay=2) > 1.0


def test_largest_stable_damping_is_the_top_of_the_stable_window(rng):
    from multipoint_ctrl.control.sampling import largest_stable_damping, sampled_loop_radius

    K, M = _spd(rng, 4, 100.0), _spd(rng, 4, 0.05)
    B = _spd(rng, 4, 20.0)
    kw = dict(low_pass_freq=30.0, delay=1)
    assert sampled_loop_radius(K, B, M, 1e-3, **kw) > 1.0
    s = largest_stable_damping(K, B, M, 1e-3, **kw)
    assert s is not None and 0.0 < s < 1.0
    assert sampled_loop_radius(K, s * B, M, 1e-3, **kw) <= 1.0 < sampled_loop_radius(K, 1.02 * s * B, M, 1e-3, **kw)
    assert largest_stable_damping(K, 0.5 * s * B, M, 1e-3, **kw) == 1.0  # stable: the damping itself
    assert largest_stable_damping(K, np.zeros((4, 4)), M, 1e-3, **kw) is None  # no damping to scale
