"""The energy tank (control/tank.py): it pays gain changes exactly, never below empty, never above full."""

from __future__ import annotations

import numpy as np
import pytest

from multipoint_ctrl.control.tank import EnergyTank, tank_step
from multipoint_ctrl.errors import InputError


def spd(rng, m, scale=100.0):
    A = rng.standard_normal((m, m))
    return scale * (A @ A.T / m + np.eye(m))


def cost(K_old, K_new, e):
    return 0.5 * float(e @ (K_new - K_old) @ e)


def test_an_affordable_change_is_paid_exactly(rng):
    K0, e = spd(rng, 6), rng.uniform(-0.1, 0.1, 6)
    K1 = K0 + spd(rng, 6, 10.0)  # stiffer: costs energy
    c = cost(K0, K1, e)
    assert c > 0
    K, level, limited = tank_step(2.0 * c, 10.0, K0, K1, e, 0.0)
    assert K is K1 and not limited
    assert level == pytest.approx(c, rel=1e-12)


def test_an_unaffordable_change_is_cut_to_what_the_tank_holds(rng):
    K0, e = spd(rng, 6), rng.uniform(-0.1, 0.1, 6)
    K1 = K0 + spd(rng, 6, 10.0)
    c = cost(K0, K1, e)
    K, level, limited = tank_step(0.25 * c, 10.0, K0, K1, e, 0.0)
    assert limited and level == 0.0
    np.testing.assert_allclose(K, K0 + 0.25 * (K1 - K0), rtol=1e-12)
    assert cost(K0, K, e) == pytest.approx(0.25 * c, rel=1e-12)  # exactly the level, no more


def test_a_change_that_releases_energy_refills_up_to_capacity(rng):
    K0, e = spd(rng, 6), rng.uniform(-0.1, 0.1, 6)
    K1 = 0.5 * K0  # softer: gives spring energy back
    c = cost(K0, K1, e)
    assert c < 0
    K, level, limited = tank_step(0.1, 10.0, K0, K1, e, 0.0)
    assert K is K1 and not limited and level == pytest.approx(0.1 - c, rel=1e-12)
    _, level, _ = tank_step(0.1, 0.1 - 0.5 * c, K0, K1, e, 0.0)
    assert level == pytest.approx(0.1 - 0.5 * c, rel=1e-12)  # capped


def test_damping_fills_the_tank_up_to_capacity(rng):
    K0, e = spd(rng, 6), rng.uniform(-0.1, 0.1, 6)
    _, level, _ = tank_step(0.2, 1.0, K0, K0, e, 0.3)
    assert level == pytest.approx(0.5, rel=1e-15)
    _, level, _ = tank_step(0.9, 1.0, K0, K0, e, 0.3)
    assert level == 1.0
    _, level, _ = tank_step(0.2, 1.0, K0, K0, e, -5.0)  # a negative "dissipation" is no fill
    assert level == pytest.approx(0.2)


def test_a_sequence_of_changes_never_supplies_more_than_the_tank_held(rng):
    """Random gain changes and fills: the energy the changes put in is at most level0 + fills."""
    m, level, cap = 6, 0.05, 0.2
    K = spd(rng, m)
    supplied = filled = 0.0
    for _ in range(2000):
        K_new = spd(rng, m)
        e = rng.uniform(-0.2, 0.2, m)
        fill = float(rng.uniform(0.0, 1e-3))
        K_used, level_new, _ = tank_step(level, cap, K, K_new, e, fill)
        supplied += cost(K, K_used, e)
        filled += fill
        assert -1e-15 <= level_new <= cap
        level, K = level_new, K_used
    assert supplied <= 0.05 + filled + 1e-9


def test_non_finite_gains_keep_the_gains_in_use(rng):
    K0, e = spd(rng, 6), rng.uniform(-0.1, 0.1, 6)
    K, level, limited = tank_step(0.5, 1.0, K0, np.full((6, 6), np.nan), e, 0.0)
    assert K is K0 and level == 0.5 and limited


@pytest.mark.parametrize(
    "args, match",
    [
        ((0.0,), "energy_tank.capacity: expected a positive energy"),
        ((-1.0,), "energy_tank.capacity: expected a non-negative finite energy"),
        ((np.nan,), "energy_tank.capacity: expected a non-negative finite energy"),
        (("1",), "energy_tank.capacity: expected a non-negative energy"),
        ((1.0, 2.0), r"energy_tank.initial: expected an energy \[J\] in \[0, capacity"),
        ((1.0, -0.1), "energy_tank.initial: expected a non-negative finite energy"),
    ],
)
def test_tank_validation(args, match):
    with pytest.raises(InputError, match=match):
        EnergyTank(*args)


def test_coerce():
    assert EnergyTank.coerce(None) is None
    t = EnergyTank(2.0, 0.5)
    assert EnergyTank.coerce(t) is t and t.level0 == 0.5
    assert EnergyTank.coerce(1.5) == EnergyTank(1.5) and EnergyTank(1.5).level0 == 1.5
    with pytest.raises(InputError, match="energy_tank: expected None, an energy"):
        EnergyTank.coerce(True)
    with pytest.raises(InputError, match="energy_tank: expected None, an energy"):
        EnergyTank.coerce("a lot")
