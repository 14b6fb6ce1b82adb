"""kinematics/contact_evidence.py: the searches' pooled fit, its scale against the noise's correlation."""

from __future__ import annotations

import numpy as np
import pytest

from multipoint_ctrl.errors import InputError, ShapeError
from multipoint_ctrl.kinematics.contact_evidence import SearchEvidence, evidence_for, pooled_scale


def test_the_scale_is_n_over_the_variance_of_a_sum_of_correlated_terms():
    """``n / V_n``, ``V_n = 1^T R 1`` with ``R_ij = rho^|i - j|`` (an AR(1) sequence's correlations)."""
    for rho in (0.0, 0.3, 0.64, 0.8):
        for n in (1, 2, 5, 16):
            i = np.arange(n)
            R = rho ** np.abs(i[:, None] - i[None, :])
            assert pooled_scale(n, rho) == pytest.approx(n / R.sum(), rel=1e-12)
    assert pooled_scale(1, 0.8) == 1.0  # one search: its own chi2


def test_the_pool_is_the_scaled_sum_of_the_last_window_searches(rng):
    ev = SearchEvidence(0.5, 4)
    chis = rng.uniform(0.0, 50.0, (11, 30))
    for k, chi in enumerate(chis):
        pooled, n = ev.add(chi)
        last = chis[max(0, k - 3) : k + 1]
        assert n == len(last)
        np.testing.assert_allclose(pooled, pooled_scale(n, 0.5) * last.sum(axis=0), rtol=1e-12)
    ev.reset()
    pooled, n = ev.add(chis[0])
    assert n == 1
    np.testing.assert_allclose(pooled, chis[0], rtol=1e-15)  # one search: its own chi2


def test_pooling_with_the_scale_keeps_the_one_search_band_and_the_raw_sum_does_not(rng):
    """Monte Carlo on the linear model the localizer fits: two candidate points (3-column designs
    ``A``, the true one, and ``B``), a force per tick, the residual's noise AR(1) with the observer's
    pole between searches. The true point is excluded when its pooled chi2 exceeds ``B``'s by more
    than the band ``m``; at the worst separation (``n_eff Delta = m``) that happens with the one
    search's probability, ``Phi(-sqrt(m))``, with the scale, and an order of magnitude more often
    with the raw sum."""
    from scipy.stats import norm

    m, n, rho, trials = 9.21, 10, 0.64, 40000
    nv = 7
    A = rng.normal(size=(nv, 3))
    B = A + 0.05 * rng.normal(size=(nv, 3))
    PA = np.eye(nv) - A @ np.linalg.pinv(A)
    PB = np.eye(nv) - B @ np.linalg.pinv(B)
    f = rng.normal(size=3)
    s = A @ f  # the true torque (one force over the ticks; its size sets Delta)
    delta_unit = float(s @ PB @ s)  # B's excess over A per tick, noise-free, for this force
    n_eff = n * pooled_scale(n, rho)
    signal = np.sqrt(m / n_eff / delta_unit)  # scale the force to the worst separation
    # AR(1) noise of unit variance per tick
    e = np.empty((trials, n, nv))
    e[:, 0] = rng.normal(size=(trials, nv))
    for k in range(1, n):
        e[:, k] = rho * e[:, k - 1] + np.sqrt(1 - rho**2) * rng.normal(size=(trials, nv))
    y = signal * s + e
    chiA = np.einsum("tki,ij,tkj->tk", y, PA, y)
    chiB = np.einsum("tki,ij,tkj->tk", y, PB, y)
    d_scaled = pooled_scale(n, rho) * (chiA - chiB).sum(axis=1)
    d_raw = (chiA - chiB).sum(axis=1)
    expected = norm.sf(np.sqrt(m))  # 1.2e-3
    scaled_rate, raw_rate = float(np.mean(d_scaled > m)), float(np.mean(d_raw > m))
    # 40 000 trials: some 48 exclusions expected, so within a factor 2 at many standard deviations
    assert 0.5 * expected < scaled_rate < 2.0 * expected, (scaled_rate, expected)
    assert raw_rate > 10 * expected, raw_rate


def test_evidence_for_takes_the_observers_pole_and_the_search_lag():
    ev = evidence_for(250.0, 1e-3, 2, 16)
    assert ev is not None and ev.rho == pytest.approx((1 / 1.25) ** 2) and ev.window == 16
    assert evidence_for([250.0, 100.0], 1e-3, 1, 4).rho == pytest.approx(1 / 1.1)  # the slowest joint's
    assert evidence_for(250.0, 1e-3, 2, 1) is None


def test_bad_arguments_are_named():
    with pytest.raises(InputError, match="rho"):
        SearchEvidence(1.0, 4)
    with pytest.raises(InputError, match="window"):
        SearchEvidence(0.5, 1)
    ev = SearchEvidence(0.5, 3)
    ev.add(np.zeros(5))
    with pytest.raises(ShapeError, match="chi"):
        ev.add(np.zeros(6))
