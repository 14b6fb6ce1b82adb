"""The controller's law, one evaluation at a time: gains, bad readings, limits, the tank (no framework).

:class:`ComplianceLaw` turns a measured state ``(q, v)`` and a desired one ``(q_d, v_d)`` into the
joint torque of eq. (19), ``tau = -K_j (q - q_d) - B_j (v - v_d) (+ g(q))``, and says what happened
(status flags). What it carries from one tick to the next (the last torque, the gains in use, the
tank's level, the last finite position, event counts) is a flat *memory* vector that the caller
keeps: the Drake controller keeps it in its Context, so one law serves any number of Contexts.

**Gains** (``gains``):

* ``"desired"`` (default): ``K_j`` solved at the desired configuration (``q_c``, or the desired
  state's ``q``), again only when it moves. With a fixed set-point the law is a spring: conservative,
  passive with any ``B_j >= 0``.
* ``"measured"``: ``K_j`` solved at the measured ``q``. The field ``-K_j(q) (q - q_c)`` is not
  conservative (its work around closed loops is not zero), and near a singular configuration
  ``K_j(q)`` loses stiffness in the direction of ``q - q_c``, so the arm can stall away from ``q_c``.
  Use it with an energy tank. (``"every_step"`` is its deprecated name.)
* ``"fixed"``: ``K_j(q_c)``, solved once.

**Bad readings** (a robot's sensor fault): the gravity term, which keeps the arm from falling, is
never dropped.

* A non-finite joint velocity: that joint's damping is dropped (its ``v - v_d`` counts as zero);
  the spring and gravity terms stay. Flagged as a fault.
* A non-finite position (or desired state): in sampled mode the last torque computed from a finite
  state is held; continuously, the torque is gravity at the last finite position (zero without
  gravity compensation). Flagged as a fault.

**Limits**: ``torque_limit`` clips each joint's torque; ``torque_rate_limit`` [N m/s] (sampled mode)
clips each joint's change per tick to ``rate * period``. Both are flagged when they act.

**Energy tank** (sampled mode, :mod:`~multipoint_ctrl.core.tank`): every gain change is paid from a
tank that damping fills; what the tank cannot pay is not applied. The limits are paid for too: where
one held the torque away from the law's, the next tick pays the deviation's work over the motion
since, ``(tau - tau_law) . dq``; where the tank cannot, the gains in use drop by :data:`GAIN_DROP`
(a held torque that lags a stiff law feeds a fast mode energy: lower gains ask less of the limits).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from ..core import validate as V
from ..core.law import (
    TorqueLimiter,
    damping_matrix,
    impedance_terms,
    impedance_torque_unchecked,
    modal_damping,
    modal_damping_unchecked,
    sampled_loop_check,
)
from ..core.tank import EnergyTank, tank_step
from ..errors import InputError, SampledLoopWarning
from .multipoint import MultiPointCompliance

__all__ = [
    "ComplianceLaw",
    "GAINS",
    "DEFAULT_DAMPING",
    "STATUS_FIELDS",
    "FAULT_POSITION",
    "FAULT_VELOCITY",
    "FAULT_DESIRED",
    "FALLBACK",
    "SATURATED",
    "RATE_SATURATED",
    "TANK_LIMITED",
    "GAIN_DROP",
]

#: With an energy tank, the factor on the gains in use at a tick whose limits' deviation the tank
#: could not pay (the limits make the law non-passive; lower gains ask less of them).
GAIN_DROP = 0.9

#: The accepted values of ``gains`` (``"every_step"`` is a deprecated alias of ``"measured"``).
GAINS = ("desired", "measured", "fixed")

#: Default joint damping ``B_j = 1.0 I`` [N m s/rad]: the same whatever the stiffness, so that two
#: controllers that differ in ``K_j`` only (multi-point control and its active-stiffness baseline)
#: are compared with the same damping, as the paper does.
DEFAULT_DAMPING = 1.0

# status flags of one evaluation (bits)
FAULT_POSITION = 1  #: a non-finite measured position
FAULT_VELOCITY = 2  #: a non-finite measured velocity
FAULT_DESIRED = 4  #: a non-finite desired state
FALLBACK = 8  #: no usable K_j where the gains mode asks for it: K_j(q_c) stood in
SATURATED = 16  #: the torque limit clipped the torque
RATE_SATURATED = 32  #: the torque-rate limit clipped the change
TANK_LIMITED = 64  #: the tank could not pay the whole gain change, or a limit's deviation (the gains dropped)
_FAULT = FAULT_POSITION | FAULT_VELOCITY | FAULT_DESIRED

#: The entries of the controller's ``status`` output, in order: the flags of the last evaluation
#: (1.0 or 0.0), the tank's level [J] (0 without a tank), and event counts in the Context (per tick in
#: sampled mode, per simulator step in continuous mode).
STATUS_FIELDS = (
    "fault",
    "fallback",
    "torque_saturated",
    "rate_saturated",
    "tank_limited",
    "tank_energy",
    "fault_count",
    "fallback_count",
    "saturation_count",
    "rate_saturation_count",
    "tank_limited_count",
    "ticks",
)
_FLAG_OF_FIELD = (_FAULT, FALLBACK, SATURATED, RATE_SATURATED, TANK_LIMITED)

#: The memory, or a function that returns it where it is needed (the continuous path reads it rarely).
MemoryLike = np.ndarray | Callable[[], np.ndarray]


class ComplianceLaw:
    """Eq. (19) with the gains mode, bad-reading handling, limits and tank (module docstring).

    Args:
        mp: the arm and its compliance points.
        q_equilibrium: ``q_c`` (m,) [rad]; ``K_j(q_c)`` must exist (the gains of ``"fixed"``, the
            default set-point's of ``"desired"``, everyone's fallback).
        damping: ``B_j`` [N m s/rad]: a non-negative scalar (``b I``), a vector (its diagonal) or a
            symmetric positive semidefinite matrix; default :data:`DEFAULT_DAMPING`.
        gains: ``"desired"``, ``"measured"`` or ``"fixed"``.
        gravity_compensation: add Pinocchio's ``g(q)``.
        damping_ratio: instead of ``damping``: ``B_j = modal_damping(K_j, M, zeta)``, designed where
            ``K_j`` is (at the desired configuration, the measured one, or ``q_c``).
        torque_limit: None, ``"urdf"`` (the model's effort limits) or per-joint limits [N m] (a
            scalar for every joint).
        torque_rate_limit: per-joint limits of the torque's rate [N m/s] (a scalar for every joint);
            needs ``period``.
        energy_tank: None, an energy [J] (initial and maximum level) or an
            :class:`~multipoint_ctrl.core.tank.EnergyTank`; needs ``period``.
        period: the control period [s] for sampled mode, or None (continuous).
    """

    def __init__(
        self,
        mp: MultiPointCompliance,
        q_equilibrium: Any,
        damping: Any = None,
        gains: str = "desired",
        gravity_compensation: bool = False,
        *,
        damping_ratio: Any = None,
        torque_limit: Any = None,
        torque_rate_limit: Any = None,
        energy_tank: Any = None,
        period: Any = None,
    ) -> None:
        if not isinstance(mp, MultiPointCompliance):
            raise InputError(f"mp: expected a MultiPointCompliance, got {type(mp).__name__}")
        robot = mp.robot
        if robot.nq != robot.nv:
            raise InputError(
                f"mp.robot: expected as many positions as velocities, got nq = {robot.nq}, nv = {robot.nv}"
            )
        m = robot.nv
        if gains == "every_step":
            warnings.warn('gains="every_step" is deprecated: use "measured"', DeprecationWarning, stacklevel=3)
            gains = "measured"
        if not isinstance(gains, str) or gains not in GAINS:
            raise InputError(f"gains: expected one of {', '.join(map(repr, GAINS))}, got {gains!r}")
        if not isinstance(gravity_compensation, bool | np.bool_):
            raise InputError(f"gravity_compensation: expected True or False, got {gravity_compensation!r}")
        if damping_ratio is not None and damping is not None:
            raise InputError("damping, damping_ratio: expected at most one of them, got both")
        self.period = None if period is None else V.positive_scalar(period, "period")
        self.mp, self.m, self.gains = mp, m, gains
        self.gravity_compensation = bool(gravity_compensation)
        self.zeta = None if damping_ratio is None else V.positive_scalar(damping_ratio, "damping_ratio")
        q_c = robot.check_q(q_equilibrium, "q_equilibrium").copy()
        q_c.setflags(write=False)
        self.q_c = q_c
        sol = mp.solve(q_c)
        if sol.K_joint is None or not np.isfinite(sol.K_joint).all():
            raise InputError(
                "mp, q_equilibrium: expected a joint stiffness K_joint at q_equilibrium (the gains of "
                f"'fixed', and every mode's fallback), got none: {sol.K_joint_reason or 'K_joint is not finite'}"
            )
        K_c = np.array(sol.K_joint)
        K_c.setflags(write=False)
        self.K_c = K_c
        self.B_c: np.ndarray
        self.b: float | None
        if self.zeta is not None:
            self.B_c, self.b = modal_damping(K_c, robot.mass_matrix(q_c), self.zeta), None
        else:
            self.B_c, self.b = damping_matrix(DEFAULT_DAMPING if damping is None else damping, m)
        self.B_c.setflags(write=False)
        self.sampled_radius: float | None = None  # the linearised sampled loop's spectral radius at q_c
        if self.period is not None:
            self.sampled_radius, problem = sampled_loop_check(K_c, self.B_c, robot.mass_matrix(q_c), self.period)
            if problem is not None:
                warnings.warn(SampledLoopWarning(f"period: {problem}"), stacklevel=3)
        self.torque_limit = self._limits(torque_limit, "torque_limit", urdf=True)
        rate = self._limits(torque_rate_limit, "torque_rate_limit", urdf=False)
        tank = EnergyTank.coerce(energy_tank)
        if self.period is None and (rate is not None or tank is not None):
            raise InputError(
                "period: expected a control period [s] with torque_rate_limit or energy_tank (both act once per "
                "tick), got None"
            )
        self.torque_rate_limit = rate
        self.max_step = None if rate is None else rate * float(self.period or 0.0)
        self._limiter = TorqueLimiter(self.torque_limit, self.max_step)  # the sampled tick's
        self._limiter_continuous = TorqueLimiter(self.torque_limit, None)
        self.tank = tank
        self._T = float(self.period or 0.0)
        # the memory: [tau (m) | K in use (m*m) | tank level | K is K_c | q_last (m) | flags | counts (5) | ticks
        # | tau - tau_law at the last limited tick (m)]
        self._i_K = m
        self._i_tank = m + m * m
        self._i_Kc = self._i_tank + 1  # 1.0 while the gains in use are K_j(q_c) itself
        self._i_q = self._i_Kc + 1
        self._i_flags = self._i_q + m
        self._i_counts = self._i_flags + 1
        self._i_ticks = self._i_counts + len(_FLAG_OF_FIELD)
        self._i_dev = self._i_ticks + 1  # the limits' deviation from the law's torque at the last tick (m)
        self.memory_size = self._i_dev + m

    def _limits(self, value: Any, name: str, *, urdf: bool) -> np.ndarray | None:
        if value is None:
            return None
        if isinstance(value, str):
            if not urdf or value != "urdf":
                options = 'None, "urdf"' if urdf else "None"
                raise InputError(f"{name}: expected {options} or per-joint limits, got {value!r}")
            lim = np.array(self.mp.robot.model.effortLimit, dtype=float)
            if lim.shape != (self.m,) or not np.all(np.isfinite(lim)) or np.any(lim <= 0):
                raise InputError(f"{name}: expected positive effort limits in the URDF, got {lim.tolist()}")
            return lim
        arr = V.as_float_array(value, name)
        lim = np.full(self.m, float(arr)) if arr.ndim == 0 else V.vector(arr, name, self.m).copy()
        if not np.all(np.isfinite(lim)) or np.any(lim <= 0):
            raise InputError(f"{name}: expected positive finite limits, got {lim.tolist()}")
        return lim

    # ---------------------------------------------------------------- memory
    def initial_memory(self) -> np.ndarray:
        """The memory at the start.

        The torque that holds ``q_c`` (gravity, or zero), ``K_j(q_c)``, the tank's initial level,
        ``q_c`` as the last finite position, no events.
        """
        mem = np.zeros(self.memory_size)
        if self.gravity_compensation:
            g = self.mp.robot.gravity(self.q_c)
            mem[: self.m] = g if self.torque_limit is None else np.clip(g, -self.torque_limit, self.torque_limit)
        mem[self._i_K : self._i_tank] = self.K_c.ravel()
        mem[self._i_tank] = 0.0 if self.tank is None else self.tank.level0
        mem[self._i_Kc] = 1.0
        mem[self._i_q : self._i_flags] = self.q_c
        return mem

    def status(self, memory: np.ndarray, flags: int | None = None) -> np.ndarray:
        """The ``status`` vector (:data:`STATUS_FIELDS`) of a memory (``flags``: of this evaluation)."""
        f = int(memory[self._i_flags]) if flags is None else flags
        out = np.empty(len(STATUS_FIELDS))
        out[:5] = [1.0 if f & bit else 0.0 for bit in _FLAG_OF_FIELD]
        out[5] = memory[self._i_tank]
        out[6:] = memory[self._i_counts : self._i_ticks + 1]
        return out

    def record(self, memory: np.ndarray, flags: int, q: np.ndarray | None) -> None:
        """Count this evaluation's events into ``memory`` (and keep ``q`` as the last finite position)."""
        memory[self._i_flags] = flags
        if flags:
            counts = memory[self._i_counts : self._i_ticks]
            for k, bit in enumerate(_FLAG_OF_FIELD):
                if flags & bit:
                    counts[k] += 1.0
        memory[self._i_ticks] += 1.0
        if q is not None and not flags & (FAULT_POSITION | FAULT_DESIRED):
            memory[self._i_q : self._i_flags] = q

    def gains_in_use(self, memory: np.ndarray) -> np.ndarray:
        """The gains the last tick applied (m x m), as the tank keeps them (with a tank only)."""
        out: np.ndarray = memory[self._i_K : self._i_tank].reshape(self.m, self.m)
        return out

    def last_finite_q(self, memory: np.ndarray) -> np.ndarray:
        """The last finite measured position kept in ``memory``."""
        out: np.ndarray = memory[self._i_q : self._i_flags]
        return out

    # ---------------------------------------------------------------- gains
    def gains_at(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray | float, bool]:
        """``(K_j(q), B_j(q), fallback)``: the gains solved at ``q``.

        ``q`` is the measured or the desired configuration; ``K_j(q_c)`` (and its ``B_j``) stand in
        where there is no usable ``K_j(q)``.
        """
        B: np.ndarray | float = self.B_c if self.b is None else self.b
        mp = self.mp
        if self.zeta is None:
            try:
                K, _ = mp.stiffness_of_valid(q)  # a finite K_j or None (q is finite here)
            except Exception:  # a control loop must not crash: K_j(q_c) stands in
                K = None
            return (self.K_c, B, True) if K is None else (K, B, False)
        with mp.lock:  # one Pinocchio Data per arm: K_j(q) and M(q) at the same configuration
            try:
                K, _ = mp.stiffness(q)
                M = None if K is None else mp.robot.mass_matrix(q)
            except Exception:
                K = M = None
        if K is None or M is None or not np.isfinite(K).all():
            return self.K_c, B, True
        try:
            B_q = modal_damping_unchecked(K, M, self.zeta)
        except Exception:  # (a K_j that is not positive definite, say)
            return self.K_c, B, True
        if not np.isfinite(B_q).all():
            return self.K_c, B, True
        return K, B_q, False

    def constant_gains(self) -> tuple[np.ndarray, np.ndarray | float, bool]:
        """The gains at ``q_c``: those of ``"fixed"``, and of ``"desired"`` at the default set-point."""
        return self.K_c, (self.B_c if self.b is None else self.b), False

    # ---------------------------------------------------------------- one evaluation
    def evaluate(
        self,
        q: np.ndarray,
        v: np.ndarray,
        q_d: np.ndarray,
        v_d: np.ndarray | None,
        memory: MemoryLike,
        gains: tuple[np.ndarray, np.ndarray | float, bool] | None = None,
        *,
        tick: bool = False,
    ) -> tuple[np.ndarray, int]:
        """``(tau, flags)`` at a state (joint order; ``tau`` a new array, finite).

        Args:
            q: the measured position (m,) [rad].
            v: the measured velocity (m,) [rad/s].
            q_d: the desired position (m,) [rad].
            v_d: the desired velocity (m,) [rad/s], or None (zero).
            memory: the law's memory (read; written when ``tick``), or a function that returns it
                (read only where needed: a fault, a limit).
            gains: ``(K, B, fallback)`` where the caller has them (e.g. cached at the desired
                configuration); default: from the gains mode.
            tick: a sampled-mode tick: apply the rate limit and the tank against ``memory`` and write
                the new memory (torque, gains in use, level, last finite position, counts).
        """
        flags = 0
        if not math.isfinite(sum(q.tolist())):
            flags |= FAULT_POSITION
        if q_d is not self.q_c and (  # q_c is finite
            not math.isfinite(sum(q_d.tolist())) or (v_d is not None and not math.isfinite(sum(v_d.tolist())))
        ):
            flags |= FAULT_DESIRED
        if flags:
            return self._hold(memory, flags, tick)
        vl = v.tolist()
        if not math.isfinite(sum(vl)):
            flags |= FAULT_VELOCITY
            bad = ~np.isfinite(v)
            v = v.copy()
            v[bad] = 0.0 if v_d is None else v_d[bad]  # that joint's damping drops out
            vl = v.tolist()
        if gains is None:
            if self.gains == "measured":
                gains = self.gains_at(q)
            elif self.gains == "desired" and q_d is not self.q_c:
                gains = self.gains_at(q_d)
            else:
                gains = self.constant_gains()
        K, B, fallback = gains
        if fallback:
            flags |= FALLBACK
        d, spring, dv, damping = impedance_terms(K, B, q, v, q_d, v_d)
        tank = self.tank
        if tick and tank is not None:
            assert not callable(memory)  # a tick writes the memory
            i, cap = self._i_tank, tank.capacity
            level = float(memory[i])
            last = memory[self._i_flags]
            if last and int(last) & (SATURATED | RATE_SATURATED):
                # a limit held the last tick's torque away from the law's: the tank pays what that
                # deviation did on the arm since (refilled by what it took); beyond the tank, the gains drop
                dq = q - memory[self._i_q : self._i_flags]
                level -= float(memory[self._i_dev : self.memory_size].dot(dq))
                if level > cap:
                    level = cap
                if level < 0.0:
                    level = 0.0
                    K = GAIN_DROP * memory[self._i_K : i].reshape(self.m, self.m)
                    spring = K.dot(d)
                    flags |= TANK_LIMITED
            same = K is self.K_c and memory[i + 1] == 1.0  # the gains in use are K_c: nothing to pay
            if not same or level < cap:  # (a full tank, nothing to pay: the steady state at a set-point)
                # T dv^T B dv >= 0 (b |v|^2 for B = b I and v_d = 0: one call on Python floats)
                if v_d is None and isinstance(B, float):
                    dissipated = self._T * B * math.hypot(*vl) ** 2
                else:
                    dissipated = self._T * float(dv.dot(damping))
                if same:
                    memory[i] = dissipated + level if dissipated + level < cap else cap
                else:
                    K_old = memory[self._i_K : i].reshape(self.m, self.m)
                    K, memory[i], limited = tank_step(level, cap, K_old, K, d, dissipated, spring)
                    if limited:  # the part of the change the tank could pay (or the gains in use)
                        flags |= TANK_LIMITED
                        spring = K.dot(d)
                    memory[self._i_K : i] = K.ravel()
                    memory[i + 1] = 1.0 if K is self.K_c else 0.0
        tau = spring
        tau -= damping
        g = self.mp.robot.gravity(q) if self.gravity_compensation else None
        if g is not None:
            tau += g
        t = tau.tolist()
        if not math.isfinite(sum(t)):  # K or B not finite (a stiffness that broke its promise)
            flags |= FALLBACK
            K, B, _ = self.constant_gains()
            tau = impedance_torque_unchecked(K, B, q, v, q_d, g, v_d)
            t = tau.tolist()
            if not math.isfinite(sum(t)):
                return self._hold(memory, flags, tick)
        if tick and self.max_step is not None:
            assert not callable(memory)  # a tick writes the memory
            if self._limiter.check(t, tau, memory[: self.m]):
                tau, hit = self._clip(self._limiter, tau, memory)
                flags |= hit
        elif self.torque_limit is not None and self._limiter_continuous.check(t, tau, None):
            tau, hit = self._clip(self._limiter_continuous, tau, None if callable(memory) or not tick else memory)
            flags |= hit
        if tick:
            assert not callable(memory)
            memory[: self.m] = tau
            self.record(memory, flags, q)
        return tau, flags

    def _clip(self, limiter: TorqueLimiter, tau: np.ndarray, memory: np.ndarray | None) -> tuple[np.ndarray, int]:
        """``(tau, flags)``: ``tau`` within the limits, and which acted.

        With a tick's ``memory``: against the last torque, and the deviation from the law's torque kept
        for the tank.
        """
        law_tau = tau.copy()
        previous = None if memory is None or limiter.max_step is None else memory[: self.m]
        tau, sat, rate_sat = limiter.clip(tau, previous)
        if memory is not None:
            memory[self._i_dev : self.memory_size] = tau - law_tau
        return tau, (SATURATED if sat else 0) | (RATE_SATURATED if rate_sat else 0)

    def _hold(self, memory: MemoryLike, flags: int, tick: bool) -> tuple[np.ndarray, int]:
        """The torque where the state cannot be used.

        The last torque (sampled mode), or gravity at the last finite position (zero without
        gravity compensation).
        """
        if callable(memory):
            memory = memory()
        if tick or self.period is not None:
            tau = np.array(memory[: self.m])
        elif self.gravity_compensation:
            tau = self.mp.robot.gravity(self.last_finite_q(memory))
            tau, sat, _ = self._limiter_continuous.apply(tau, None)
            flags |= SATURATED if sat else 0
        else:
            tau = np.zeros(self.m)
        if tick:
            self.record(memory, flags, None)
        return tau, flags

    def __repr__(self) -> str:
        damping = (
            f"damping_ratio={self.zeta}"
            if self.zeta is not None
            else (f"damping={self.b}" if self.b is not None else "damping=matrix")
        )
        return (
            f"ComplianceLaw(points={self.mp.point_names}, gains={self.gains!r}, {damping}, "
            f"gravity_compensation={self.gravity_compensation}, period={self.period}, "
            f"torque_limit={'set' if self.torque_limit is not None else None}, "
            f"torque_rate_limit={'set' if self.torque_rate_limit is not None else None}, tank={self.tank})"
        )


def status_dict(status: Sequence[float]) -> dict[str, float]:
    """The ``status`` vector as ``{field: value}`` (:data:`STATUS_FIELDS`)."""
    return dict(zip(STATUS_FIELDS, (float(x) for x in status), strict=True))
