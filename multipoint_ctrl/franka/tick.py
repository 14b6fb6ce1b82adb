"""The FR3's control tick: q, dq and the robot's applied torque in, the next torque command out (no robot I/O).

:class:`FrankaTick` runs the project's tick (:class:`~multipoint_ctrl.control.tick.ComplianceLaw`)
with the defaults that fit a Franka Research 3 on libfranka's torque loop
(:func:`fr3_config`): the gains solved at the desired configuration, an energy tank, the URDF's
effort limits and at most :data:`TORQUE_STEP` N m of change per 1 ms tick **against the torque the
robot applied** (``tau_J_d`` of the robot state). On pylibfranka's ``writeOnce`` path libfranka
applies neither a low-pass filter nor a rate limiter, and the robot stops with
``controller_torque_discontinuity`` above 1000 N m/s, so the tick's rate limit is taken against
``tau_J_d``: the law's memory of "the last torque" is set to it before every tick.

No gravity term: in torque mode the robot adds its own (a second ``g(q)`` would double it), so a
config that asks for gravity compensation is refused.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..control.config import ControllerConfig
from ..control.tank import EnergyTank
from ..control.tick import ComplianceLaw, Evaluation, TickMemory
from ..errors import InputError
from ..kinematics.contact_sensing import ContactSensor, contact_sensors, require_tank
from ..kinematics.multipoint import MultiPointCompliance

__all__ = [
    "FrankaTick",
    "fr3_config",
    "external_torque_of",
    "PERIOD",
    "TORQUE_STEP",
    "MAX_TORQUE_RATE",
    "TANK_CAPACITY",
]

#: libfranka's control period [s] (1 kHz).
PERIOD = 1e-3
#: libfranka's ``kMaxTorqueRate`` [N m/s]: above it the robot stops (``controller_torque_discontinuity``).
MAX_TORQUE_RATE = 1000.0
#: The most a joint's torque changes in one tick [N m]: a thousandth inside the robot's limit.
TORQUE_STEP = 0.999
#: The energy tank's default capacity (and initial level) [J]: what limits may cost the loop.
TANK_CAPACITY = 1.0


def fr3_config(options: Any = None) -> ControllerConfig:
    """The controller options for the FR3: its defaults, then ``options`` over them.

    The defaults: ``gains="desired"``, ``period`` 1 ms, ``torque_limit="urdf"`` (87 N m on joints
    1-4, 12 N m on 5-7), ``torque_rate_limit`` :data:`TORQUE_STEP` per tick, an energy tank of
    :data:`TANK_CAPACITY` J, no gravity compensation.

    Args:
        options: a :class:`ControllerConfig`'s fields to change (a mapping, a points file's
            controller options), or None.

    Raises:
        InputError: ``gravity_compensation`` asked for, a ``period`` other than libfranka's, or an
            option that is not valid.
    """
    base = ControllerConfig(
        gains="desired",
        period=PERIOD,
        torque_limit="urdf",
        torque_rate_limit=TORQUE_STEP / PERIOD,
        energy_tank=EnergyTank(TANK_CAPACITY),
    )
    cfg = base if options is None else ControllerConfig.from_mapping(options, base=base, source="controller")
    if cfg.gravity_compensation:
        raise InputError(
            "gravity_compensation: expected False on the FR3 (in torque mode the robot adds its own gravity "
            "torque: a second g(q) would double it), got True"
        )
    if cfg.period != PERIOD:
        raise InputError(f"period: expected libfranka's {PERIOD} s (1 kHz), got {cfg.period!r}")
    if cfg.torque_rate_limit is None:
        raise InputError(
            f"torque_rate_limit: expected a limit [N m/s] (the robot stops above {MAX_TORQUE_RATE:g} N m/s and "
            "libfranka's torque path has no rate limiter of its own), got None"
        )
    return cfg


def external_torque_of(tau_ext_hat_filtered: Any) -> np.ndarray:
    """The external joint torque in Drake's sign from libfranka's ``tau_ext_hat_filtered`` [N m].

    libfranka's estimate is the torque the robot exerts on the environment (Drake's
    ``lcmt_panda_status`` documents the same field as negated against Drake's convention): its
    negation is the torque the environment applies to the arm, what ``load="estimated"`` takes.
    """
    out: np.ndarray = -np.asarray(tau_ext_hat_filtered, dtype=float)
    return out


class FrankaTick:
    """One tick of the compliance law on the FR3, the law's memory kept here.

    Args:
        mp: the arm and its compliance points (seven joints: the FR3's).
        q_equilibrium: ``q_c`` [rad] (7,).
        config: the options (:func:`fr3_config`); None is the FR3's defaults.

    Where ``mp`` holds :class:`~multipoint_ctrl.kinematics.contact_points.ContactPoints`, each tick
    first runs a :class:`~multipoint_ctrl.kinematics.contact_sensing.ContactSensor` on the robot's
    measured joint torque (``tau_J``; the config must ask for ``gains="measured"`` and a tank).

    Raises:
        InputError: not a seven-joint arm, a config that asks for gravity compensation, or what
            :class:`ComplianceLaw` refuses.

    Warns:
        SampledLoopWarning: the loop linearised at ``q_c`` diverges at 1 kHz.
    """

    def __init__(self, mp: MultiPointCompliance, q_equilibrium: Any, config: ControllerConfig | None = None) -> None:
        if mp.nv != 7:
            raise InputError(f"mp: expected the FR3's seven joints, got an arm of {mp.nv} ({mp.robot.name})")
        config = fr3_config() if config is None else config
        if config.gravity_compensation:
            fr3_config({"gravity_compensation": True})  # raises, with the reason
        self.config = config
        self.law = ComplianceLaw(mp, q_equilibrium, config)
        #: One sensor per contact source of ``mp`` (empty without).
        self.contact_sensors: list[ContactSensor] = contact_sensors(mp, config.period)
        if self.contact_sensors:
            require_tank(config)
        self.q_c = self.law.q_c
        self.memory: TickMemory = self.law.initial_memory()
        self.max_step = self.law.max_step
        self.last: Evaluation | None = None

    def __call__(self, q: Any, dq: Any, tau_J_d: Any, load: Any = None, tau_J: Any = None) -> np.ndarray:
        """The torque to command [N m] (7,), finite, within the limits of the applied ``tau_J_d``.

        Args:
            q: the measured joint positions [rad].
            dq: the measured joint velocities [rad/s].
            tau_J_d: the torque the robot applied last (the robot state's ``tau_J_d``) [N m].
            load: with ``config.load``: ``"estimated"``, the external joint torque in Drake's sign (the
                torque the environment applies: the negated ``tau_ext_hat_filtered`` of the robot
                state, :func:`external_torque_of`); ``"port"``, each point's world wrench stacked 6
                per point (a force/torque sensor's, a known payload's). None: no load.
            tau_J: the measured joint torque (the robot state's ``tau_J``, gravity included) [N m]:
                what the contact sensors read; None there is ``tau_J_d + g(q)`` (the command and the
                robot's own gravity torque).
        """
        if self.contact_sensors:
            qa, va = np.asarray(q, dtype=float), np.asarray(dq, dtype=float)
            if tau_J is None:
                tau = np.asarray(tau_J_d, dtype=float) + self.law.model.gravity(qa)
            else:
                tau = np.asarray(tau_J, dtype=float)
            for sensor in self.contact_sensors:
                sensor.tick(qa, va, tau)
        memory = self.memory
        applied = np.asarray(tau_J_d, dtype=float)
        if math.isfinite(sum(applied.tolist())):
            memory.torque[:] = applied  # the rate limit acts against what the robot applied
        w = None if load is None or self.law.load is None else np.asarray(load, dtype=float)
        ev = self.law.tick(np.asarray(q, dtype=float), np.asarray(dq, dtype=float), None, None, memory, load=w)
        self.last = ev
        return ev.torque if ev.torque is not None else np.array(memory.torque)  # (the tick never gives None)

    @property
    def flags(self) -> int:
        """The status bits of the last tick (:mod:`multipoint_ctrl.control.tick`)."""
        return self.memory.flags

    @property
    def counts(self) -> dict[str, int]:
        """The events counted so far (faults, limits, tank)."""
        return self.memory.counts

    @property
    def tank_level(self) -> float:
        """The energy tank's level [J]."""
        return self.memory.tank_level
