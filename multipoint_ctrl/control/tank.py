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

A load-aware law (``ControllerConfig(load=...)``) changes more than ``K``: its field is
``tau = -K (q - q*) - b`` (``q*`` the loaded equilibrium, ``b`` the load's joint torque there), the
gradient of ``V = 1/2 e^T K e + b^T e`` with ``e = q - q*`` (``K``'s symmetric part). A change of
``(K, q*, b)`` at the measured ``q`` costs ``V_new(q) - V_old(q)`` (:func:`tank_step_field`): a load
that comes while the arm is at rest costs about ``-1/2 F^T C* F`` (it refills the tank), one that
goes ``+1/2 F^T C* F`` (the spring about ``q_c`` is stretched by what the load had deflected).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import InputError

__all__ = ["EnergyTank", "tank_step", "field_energy", "tank_step_field", "FIELD_BISECTIONS"]

#: The bisections :func:`tank_step_field` makes for the part of a change the tank can pay (2^-30 of it).
FIELD_BISECTIONS = 30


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


def field_energy(K: np.ndarray, q_star: np.ndarray, bias: np.ndarray, q: np.ndarray) -> float:
    """``V(q) = 1/2 e^T K e + b^T e``, ``e = q - q*`` [J]: the potential of ``tau = -K e - b`` (``K`` symmetric)."""
    e = q - q_star
    return float(0.5 * e.dot(K.dot(e)) + bias.dot(e))


def tank_step_field(
    level: float,
    capacity: float,
    old: tuple[np.ndarray, np.ndarray, np.ndarray],
    new: tuple[np.ndarray, np.ndarray, np.ndarray],
    q: np.ndarray,
    dissipated: float,
) -> tuple[tuple[np.ndarray, np.ndarray, np.ndarray], float, bool]:
    """One tick of the tank for a field ``tau = -K (q - q*) - b`` that changes: ``((K, q*, b), level, limited)``.

    Args:
        level: the tank's level before the tick [J].
        capacity: its capacity [J].
        old: ``(K, q*, b)`` applied over the last tick [N m/rad, rad, N m].
        new: ``(K, q*, b)`` the law asks for now.
        q: the measured position (m,) [rad].
        dissipated: the energy the damping dissipated over the last tick [J], ``>= 0``.

    The cost is ``V_new(q) - V_old(q)`` (:func:`field_energy`, with the symmetric part of each ``K``).
    Where the tank holds less, the field moves the fraction ``s`` of the way, ``(1 - s) old + s new``
    (every part linearly). The cost is a cubic in ``s``, 0 at ``s = 0`` and above the level at 1:
    bisection keeps an ``s`` the level pays and one it does not, and returns the first after
    :data:`FIELD_BISECTIONS` halvings (the largest paid ``s`` where the cost rises with ``s``); the tank
    then holds what is left.
    """
    if dissipated > 0.0:
        level += dissipated
        if level > capacity:
            level = capacity

    def energy(field: tuple[np.ndarray, np.ndarray, np.ndarray]) -> float:
        K, q_star, bias = field
        return field_energy(0.5 * (K + K.T), q_star, bias, q)

    v_old = energy(old)
    cost = energy(new) - v_old
    if not math.isfinite(cost):
        return old, level, True
    if cost <= level:
        level -= cost
        return new, (level if level < capacity else capacity), False

    def part(s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return tuple(a + s * (b - a) for a, b in zip(old, new, strict=True))

    lo, hi = 0.0, 1.0  # cost(lo) <= level < cost(hi)
    for _ in range(FIELD_BISECTIONS):
        mid = 0.5 * (lo + hi)
        if energy(part(mid)) - v_old <= level:
            lo = mid
        else:
            hi = mid
    if lo == 0.0:
        return old, level, True
    paid = energy(part(lo)) - v_old
    return part(lo), max(0.0, min(capacity, level - paid)), True
