"""The energy tank: a passivity budget for joint gains that change, paid once per control tick (numpy).

A spring ``tau = -K e`` (``e = q - q_d``) with a constant ``K`` stores ``H = 1/2 e^T K e`` and gives
back no more than it stored. Changing ``K`` while ``e != 0`` changes ``H`` by ``1/2 e^T (K_new - K_old)
e`` without any motion: energy the controller puts in (or takes out) out of nothing. Gains solved
at the measured configuration, a moving desired configuration, obstacle points that switch on and
rank blends all change ``K``.

The tank (Ferraguti, Secchi, Fantuzzi, ICRA 2013, in its discrete-time form; Kronander and
Billard, T-RO 2016, give the conditions on ``K'``) keeps the books, once per control tick:

* the damping fills it: ``T dv^T B dv`` (``T`` the period, ``dv = v - v_d``), the energy the damper
  dissipated over the tick, up to ``capacity``;
* each gain change pays ``dE = 1/2 e^T (K_new - K_old) e`` from it (a negative ``dE``, a change that
  releases spring energy, refills it, up to ``capacity``);
* when the tank holds less than ``dE``, the change is cut to the fraction ``s = level / dE`` of
  itself: ``K = K_old + s (K_new - K_old)``, which costs exactly the level (``dE`` is linear in the
  change); the tank is then empty.

So over any run the energy the gain changes put into the arm is at most the initial level plus what
the damping dissipated: the controller supplies no net energy beyond what the tank held. (The law,
:mod:`~multipoint_ctrl.control.tick`, also pays from it what its torque and rate limits'
deviation from the spring did on the arm.) What the
tank does not cover is the sampling itself (a spring held over a tick does ``~ 1/2 dq^T K dq`` more
work than the continuous one), which damping above ``~ K T / 2`` absorbs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import InputError

__all__ = ["EnergyTank", "tank_step"]


@dataclass(frozen=True)
class EnergyTank:
    """Settings of the energy tank.

    Args:
        capacity: the most the tank holds [J], positive.
        initial: the level at the start [J], in [0, capacity]; default ``capacity``.
    """

    capacity: float
    initial: float | None = None

    def __post_init__(self) -> None:
        cap = _energy(self.capacity, "energy_tank.capacity")
        if not cap > 0.0:
            raise InputError(f"energy_tank.capacity: expected a positive energy [J], got {cap!r}")
        init = cap if self.initial is None else _energy(self.initial, "energy_tank.initial")
        if init > cap:
            raise InputError(f"energy_tank.initial: expected an energy [J] in [0, capacity = {cap:g}], got {init!r}")
        object.__setattr__(self, "capacity", cap)
        object.__setattr__(self, "initial", init)

    @property
    def level0(self) -> float:
        """The initial level [J]."""
        return float(self.initial if self.initial is not None else self.capacity)

    @classmethod
    def coerce(cls, value: Any) -> EnergyTank | None:
        """``None`` (no tank), a float (initial and maximum energy [J]) or an :class:`EnergyTank`."""
        if value is None or isinstance(value, EnergyTank):
            return value
        if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
            raise InputError(
                f"energy_tank: expected None, an energy [J] (a float) or an EnergyTank, got {type(value).__name__}"
            )
        return cls(float(value))


def _energy(value: Any, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise InputError(f"{name}: expected a non-negative energy [J] (a number), got {value!r}")
    x = float(value)
    if not math.isfinite(x) or x < 0.0:
        raise InputError(f"{name}: expected a non-negative finite energy [J], got {x!r}")
    return x


def tank_step(
    level: float,
    capacity: float,
    K_old: np.ndarray,
    K_new: np.ndarray,
    e: np.ndarray,
    dissipated: float,
    Ke_new: np.ndarray | None = None,
) -> tuple[np.ndarray, float, bool]:
    """One tick of the tank: ``(K, level, limited)``.

    Args:
        level: the tank's level before the tick [J].
        capacity: its capacity [J].
        K_old: the gains applied over the last tick (m x m) [N m/rad].
        K_new: the gains the law asks for now (m x m).
        e: the spring's deflection ``q - q_d`` now (m,) [rad] (or ``q_d - q``: the cost is quadratic).
        dissipated: the energy the damping dissipated over the last tick [J], ``>= 0``.
        Ke_new: ``K_new e`` where the caller has it (the spring torque), or None.

    Returns:
        The gains to apply (``K_new`` itself, or the part of the change the tank can pay), the new
        level, and whether the change was limited.

    The cost is ``1/2 e^T (K_new e - K_old e)``: two products with ``e``, no m x m difference.
    """
    if dissipated > 0.0:  # (plain comparisons: this runs once per tick)
        level += dissipated
        if level > capacity:
            level = capacity
    if Ke_new is None:
        Ke_new = K_new.dot(e)
    cost = 0.5 * float(e.dot(Ke_new - K_old.dot(e)))
    if not math.isfinite(cost):  # keep the gains in use: nothing to pay, nothing changed
        return K_old, level, True
    if cost <= level:
        level -= cost
        return K_new, (level if level < capacity else capacity), False
    s = level / cost  # 0 <= s < 1: the fraction of the change the tank pays
    return K_old + s * (K_new - K_old), 0.0, True
