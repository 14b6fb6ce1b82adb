"""The control tick: a measured and a desired state in, eq. (19)'s torque and what happened out (no framework).

:class:`ComplianceLaw` turns a measured state ``(q, v)`` and a desired one ``(q_d, v_d)`` into the
joint torque of eq. (19), ``tau = -K_j (q - q_d) - B_j (v - v_d) (+ g(q))``, and says what happened
(status flags). It works on any :class:`ArmModel` (``stiffness(q)``, ``mass_matrix(q)``,
``gravity(q)``: what :class:`~multipoint_ctrl.kinematics.multipoint.MultiPointCompliance` provides)
with the options of a :class:`~multipoint_ctrl.control.config.ControllerConfig`, all checked when it
is built. What it carries from one tick to the next is a :class:`TickMemory` that the caller keeps:
the Drake controller in its Context (so one law serves any number of Contexts), a robot node in its
own loop.

Two ways to call it:

* :meth:`ComplianceLaw.evaluate`: the continuous law at a state, a pure function of it;
  :meth:`~ComplianceLaw.hold` gives the torque where the state cannot be used and
  :meth:`~ComplianceLaw.record` counts the evaluation once per step;
* :meth:`ComplianceLaw.tick`: one tick of a sampled loop, which also applies the rate limit and the
  energy tank against the memory and writes it.

**Gains** (``config.gains``):

* ``"desired"`` (default): ``K_j`` solved at the desired configuration (``q_c``, or the desired
  state's ``q``), again only when it moves. With a fixed set-point the law is a spring: conservative,
  passive with any ``B_j >= 0``.
* ``"measured"``: ``K_j`` solved at the measured ``q``. The field ``-K_j(q) (q - q_c)`` is not
  conservative (its work around closed loops is not zero), and near a singular configuration
  ``K_j(q)`` loses stiffness in the direction of ``q - q_c``, so the arm can stall away from ``q_c``.
  Use it with an energy tank.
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

**Energy tank** (sampled mode, :mod:`~multipoint_ctrl.control.tank`): every gain change is paid from a
tank that damping fills; what the tank cannot pay is not applied. The limits are paid for too: where
one held the torque away from the law's, the next tick pays the deviation's work over the motion
since, ``(tau - tau_law) . dq``; where the tank cannot, the gains in use drop by :data:`GAIN_DROP`
(a held torque that lags a stiff law feeds a fast mode energy: lower gains ask less of the limits).

**Load** (``config.load``, :mod:`~multipoint_ctrl.kinematics.load`): the law is the field
``tau = -K (q - q*) - b - B_j (v - v_d) (+ g(q))`` of the wrenches held at the points (an input, or
the external joint torque mapped to the points), solved at the desired configuration: ``q*`` the
loaded equilibrium, ``K`` Chen and Kao's corrected stiffness there, ``b`` the load's joint torque
there. Under that load the arm's static equilibrium is ``q*`` and its tangent compliance at the
points is ``C*``. With a tank every change of the field is paid from it. A non-finite wrench or
external torque keeps the last field (flagged as a fault).

Every torque it returns is finite.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from contextlib import AbstractContextManager
from typing import Any, NamedTuple, Protocol, runtime_checkable

import numpy as np

from ..core import validate as V
from ..errors import InputError, SampledLoopWarning
from .config import DEFAULT_DAMPING, ControllerConfig
from .law import ModalDamping, damping_matrix, impedance_torque
from .limits import TorqueLimiter
from .sampling import sampled_loop_check
from .tank import EnergyTank, tank_step, tank_step_field

__all__ = [
    "ArmModel",
    "ComplianceLaw",
    "Evaluation",
    "Gains",
    "TickMemory",
    "STATUS_FIELDS",
    "COUNT_FIELDS",
    "FAULT_POSITION",
    "FAULT_VELOCITY",
    "FAULT_DESIRED",
    "FALLBACK",
    "FAULT_LOAD",
    "LOAD_CACHE",
    "LOAD_DEADBAND",
    "LoadModel",
    "SATURATED",
    "RATE_SATURATED",
    "TANK_LIMITED",
    "GAIN_DROP",
    "status_dict",
]

#: With an energy tank, the factor on the gains in use at a tick whose limits' deviation the tank
#: could not pay (the limits make the law non-passive; lower gains ask less of them).
GAIN_DROP = 0.9

# status flags of one evaluation (bits)
FAULT_POSITION = 1  #: a non-finite measured position
FAULT_VELOCITY = 2  #: a non-finite measured velocity
FAULT_DESIRED = 4  #: a non-finite desired state
FALLBACK = 8  #: no usable K_j where the gains mode asks for it: K_j(q_c) stood in
SATURATED = 16  #: the torque limit clipped the torque
RATE_SATURATED = 32  #: the torque-rate limit clipped the change
TANK_LIMITED = 64  #: the tank could not pay the whole gain change, or a limit's deviation (the gains dropped)
FAULT_LOAD = 128  #: a non-finite load input (wrenches or external torque), or no loaded law for it: the last field kept
_FAULT = FAULT_POSITION | FAULT_VELOCITY | FAULT_DESIRED | FAULT_LOAD
_LIMITED = SATURATED | RATE_SATURATED

#: The entries of the controller's ``status`` output, in order: the flags of the last evaluation
#: (1.0 or 0.0), the tank's level [J] (0 without a tank), and event counts (per tick in sampled
#: mode, per simulator step in continuous mode).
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

#: The counted entries of :data:`STATUS_FIELDS` (each event's count, then the ticks), in order:
#: the tail of ``TickMemory.events``.
COUNT_FIELDS = STATUS_FIELDS[6:]


@runtime_checkable
class ArmModel(Protocol):
    """What the tick needs of an arm (``MultiPointCompliance`` provides it).

    ``stiffness(q)`` is ``(K_j(q), reason)``: a finite ``K_j`` [N m/rad], or None and why; it may
    raise (the tick then falls back to ``K_j(q_c)``). ``mass_matrix(q)`` [kg m^2] and ``gravity(q)``
    [N m] are the joint-space inertia and gravity torque; ``lock`` is held across ``stiffness`` and
    ``mass_matrix`` at one configuration; ``effort_limits`` are the joints' torque limits [N m].
    """

    @property
    def nq(self) -> int:
        """The number of joint positions (equal to ``nv`` for the tick)."""
        ...

    @property
    def nv(self) -> int:
        """The number of joints."""
        ...

    @property
    def lock(self) -> AbstractContextManager[Any]:
        """A re-entrant lock of the model's shared buffers."""
        ...

    @property
    def effort_limits(self) -> np.ndarray:
        """The joints' torque limits [N m] (the URDF's)."""
        ...

    def stiffness(self, q: np.ndarray) -> tuple[np.ndarray | None, str | None]:
        """``(K_j(q), None)`` or ``(None, reason)``."""
        ...

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """``M(q)`` (nv x nv) [kg m^2]."""
        ...

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """``g(q)`` (nv,) [N m]."""
        ...


@runtime_checkable
class LoadModel(Protocol):
    """What a load-aware tick needs of an arm besides :class:`ArmModel` (``MultiPointCompliance`` provides it).

    ``wrench_size`` is 6 per point (the stacked world wrenches); ``loaded_gains(q_d, wrenches, start)``
    is ``(K, q*, bias, clipped)`` (:func:`~multipoint_ctrl.kinematics.load.loaded_gains`), continuing
    from ``start = (q*, wrenches)`` where given; ``point_wrenches_from_torque(q, tau_ext)`` the stacked
    wrenches that explain an external joint torque.
    """

    @property
    def wrench_size(self) -> int:
        """6 per point: the length of the stacked world wrenches."""
        ...

    def loaded_gains(
        self, q: np.ndarray, wrenches: np.ndarray, start: tuple[np.ndarray, np.ndarray] | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
        """``(K, q*, bias, clipped)`` of the load-aware law."""
        ...

    def point_wrenches_from_torque(self, q: np.ndarray, tau_ext: np.ndarray) -> np.ndarray:
        """The stacked world wrenches (6 per point) that explain ``tau_ext``."""
        ...


#: The load-aware law's field ``(K, q*, b)``: ``tau = -K (q - q*) - b`` [N m/rad, rad, N m].
Field = tuple[np.ndarray, np.ndarray, np.ndarray]

#: How many loaded laws (one per desired configuration and load) a law keeps solved.
LOAD_CACHE = 16

#: ``load="estimated"``: the change of the estimated wrenches [N, N m] (any entry) below which the
#: field solved last is kept. Solving costs about a millisecond in Python; an estimate that settles
#: stops costing it, at the price of a field up to this much behind (0.1 mm at 0.01 m/N).
LOAD_DEADBAND = 0.01


class Gains(NamedTuple):
    """The gains of one evaluation."""

    K: np.ndarray  #: the joint stiffness K_j (m x m) [N m/rad]
    B: np.ndarray | float  #: the joint damping B_j (m x m) [N m s/rad], or b for b I
    fallback: bool  #: K_j(q_c) stood in for gains that could not be had


class Evaluation(NamedTuple):
    """The result of one evaluation of the law."""

    torque: np.ndarray | None  #: (m,) [N m], finite; None where the state cannot be used (hold)
    flags: int  #: the status bits of this evaluation


class TickMemory:
    """What the law carries from one tick to the next, in named pieces (arrays the caller keeps).

    Args:
        torque: the torque of the last tick (m,) [N m].
        gains: the gains the last tick applied (m x m) [N m/rad] (the tank's books).
        tank: ``[level]`` [J] (0 without a tank).
        last_q: the last finite measured position (m,) [rad].
        deviation: ``tau - tau_law`` at the last tick a limit acted on (m,) [N m].
        events: integers: the flags of the last evaluation, whether the gains in use are
            ``K_j(q_c)`` itself (1 or 0), the counts of :data:`STATUS_FIELDS` (5) and the ticks;
            read them through :attr:`flags`, :attr:`counts` and :attr:`ticks`.
        reference: the load-aware field's ``q*`` in use (m,) [rad] (``q_c`` without a load).
        bias: the field's ``b`` in use (m,) [N m].

    The arrays may be views of a framework's own storage, which the law writes in place: the Drake
    controller's sampled mode keeps each piece in a discrete state group, whose values are doubles
    (``events`` there holds whole numbers, exact to 2^53); :meth:`ComplianceLaw.initial_memory`
    gives ``events`` as int64.
    """

    __slots__ = ("torque", "gains", "tank", "last_q", "deviation", "events", "reference", "bias")

    #: the names of the pieces, in the order of the arguments
    PIECES = ("torque", "gains", "tank", "last_q", "deviation", "events", "reference", "bias")
    _FLAGS, _AT_EQUILIBRIUM, _COUNTS, _TICKS = 0, 1, slice(2, 2 + len(_FLAG_OF_FIELD)), 2 + len(_FLAG_OF_FIELD)
    N_EVENTS = 3 + len(_FLAG_OF_FIELD)

    def __init__(
        self,
        torque: np.ndarray,
        gains: np.ndarray,
        tank: np.ndarray,
        last_q: np.ndarray,
        deviation: np.ndarray,
        events: np.ndarray,
        reference: np.ndarray | None = None,
        bias: np.ndarray | None = None,
    ) -> None:
        self.torque, self.gains, self.tank = torque, gains, tank
        self.last_q, self.deviation, self.events = last_q, deviation, events
        self.reference = np.array(last_q) if reference is None else reference
        self.bias = np.zeros(torque.size) if bias is None else bias

    @classmethod
    def sizes(cls, m: int) -> dict[str, int]:
        """``{piece: size}`` of the flat pieces for ``m`` joints (``gains`` flattened)."""
        return {
            "torque": m,
            "gains": m * m,
            "tank": 1,
            "last_q": m,
            "deviation": m,
            "events": cls.N_EVENTS,
            "reference": m,
            "bias": m,
        }

    @classmethod
    def of_flat(cls, pieces: Sequence[np.ndarray], m: int) -> TickMemory:
        """A memory over flat arrays in the order of :attr:`PIECES` (``gains`` reshaped, not copied)."""
        torque, gains, tank, last_q, deviation, events, reference, bias = pieces
        return cls(torque, gains.reshape(m, m), tank, last_q, deviation, events, reference, bias)

    def flat(self) -> list[np.ndarray]:
        """The pieces as flat arrays, in the order of :attr:`PIECES`."""
        return [
            self.torque,
            self.gains.ravel(),
            self.tank,
            self.last_q,
            self.deviation,
            self.events,
            self.reference,
            self.bias,
        ]

    def copy(self) -> TickMemory:
        """A memory of its own with the same contents."""
        return TickMemory(*(np.array(getattr(self, p)) for p in self.PIECES))

    @property
    def flags(self) -> int:
        """The status bits of the last evaluation."""
        return int(self.events[self._FLAGS])

    @property
    def counts(self) -> dict[str, int]:
        """``{count field of STATUS_FIELDS: events}``."""
        names = STATUS_FIELDS[6:11]
        return dict(zip(names, (int(c) for c in self.events[self._COUNTS]), strict=True))

    @property
    def ticks(self) -> int:
        """Evaluations counted (ticks, or simulator steps)."""
        return int(self.events[self._TICKS])

    @property
    def tank_level(self) -> float:
        """The tank's level [J]."""
        return float(self.tank[0])

    @property
    def gains_at_equilibrium(self) -> bool:
        """Whether the gains in use are ``K_j(q_c)`` itself."""
        return bool(self.events[self._AT_EQUILIBRIUM])

    def __repr__(self) -> str:
        return (
            f"TickMemory(ticks={self.ticks}, flags={self.flags}, counts={self.counts}, "
            f"tank_level={self.tank_level:g}, torque={self.torque.tolist()})"
        )


_EV_FLAGS, _EV_AT_EQ, _EV_COUNT0, _EV_TICKS = 0, 1, 2, TickMemory._TICKS


class ComplianceLaw:
    """Eq. (19) with the gains mode, bad-reading handling, limits and tank (module docstring).

    Args:
        model: the arm (an :class:`ArmModel`, such as a ``MultiPointCompliance``).
        q_equilibrium: ``q_c`` (m,) [rad]; ``K_j(q_c)`` must exist (the gains of ``"fixed"``, the
            default set-point's of ``"desired"``, everyone's fallback).
        config: the options (:class:`~multipoint_ctrl.control.config.ControllerConfig`); None is the
            defaults. What depends on the arm (a vector's length, the URDF's effort limits) is
            checked here.

    Raises:
        InputError: a model without what the tick needs, a ``q_equilibrium`` of the wrong size or
            without ``K_j``, an option that does not fit the arm.

    Warns:
        SampledLoopWarning: a sampled loop whose linearisation at ``q_c`` diverges at its period
            (with the robot's filter and delay the config gives), saying what would make it stable.
    """

    def __init__(self, model: ArmModel, q_equilibrium: Any, config: ControllerConfig | None = None) -> None:
        if not isinstance(model, ArmModel):
            raise InputError(
                "model: expected an arm model with stiffness(q), mass_matrix(q), gravity(q), nq, nv, lock and "
                f"effort_limits (a MultiPointCompliance), got {type(model).__name__}"
            )
        config = ControllerConfig() if config is None else config
        if not isinstance(config, ControllerConfig):
            raise InputError(f"config: expected a ControllerConfig or None, got {type(config).__name__}")
        if model.nq != model.nv:
            raise InputError(f"model: expected as many positions as velocities, got nq = {model.nq}, nv = {model.nv}")
        m = int(model.nv)
        self.model, self.config, self.m = model, config, m
        self.gains, self.period = config.gains, config.period
        self.gravity_compensation = config.gravity_compensation
        self.zeta = config.damping_ratio
        q_c = V.vector(q_equilibrium, "q_equilibrium", m).copy()
        q_c.setflags(write=False)
        self.q_c = q_c
        K_c, reason = model.stiffness(q_c)
        if K_c is None or not np.isfinite(K_c).all():
            raise InputError(
                "mp, q_equilibrium: expected a joint stiffness K_joint at q_equilibrium (the gains of "
                f"'fixed', and every mode's fallback), got none: {reason or 'K_joint is not finite'}"
            )
        K_c = np.array(K_c)
        K_c.setflags(write=False)
        self.K_c = K_c
        self._design = None if self.zeta is None else ModalDamping(self.zeta)
        self.B_c: np.ndarray
        self.b: float | None
        if self._design is not None:
            self.B_c, self.b = self._design(K_c, model.mass_matrix(q_c)), None
        else:
            self.B_c, self.b = damping_matrix(DEFAULT_DAMPING if config.damping is None else config.damping, m)
        self.B_c.setflags(write=False)
        self._B: np.ndarray | float = self.B_c if self.b is None else self.b
        self._constant = Gains(self.K_c, self._B, False)
        self._constant_at_q_c = self.gains != "measured"  # "desired" at the default set-point, and "fixed"
        self._fallback = Gains(self.K_c, self._B, True)
        self.sampled_radius: float | None = None  # the linearised sampled loop's spectral radius at q_c
        if self.period is not None:
            self.sampled_radius, problem = sampled_loop_check(
                K_c,
                self.B_c,
                model.mass_matrix(q_c),
                self.period,
                low_pass_freq=config.actuation_low_pass,
                delay=config.actuation_delay,
            )
            if problem is not None:
                warnings.warn(SampledLoopWarning(f"period: {problem}"), stacklevel=3)
        self.torque_limit = self._limits(config.torque_limit, "torque_limit")
        rate = self._limits(config.torque_rate_limit, "torque_rate_limit")
        self.torque_rate_limit = rate
        self.max_step = None if rate is None else rate * float(self.period or 0.0)
        self._limiter = TorqueLimiter(self.torque_limit, self.max_step)  # the sampled tick's
        self._limiter_continuous = TorqueLimiter(self.torque_limit, None)
        self.tank: EnergyTank | None = EnergyTank.coerce(config.energy_tank)  # (already one: the config's)
        self._T = float(self.period or 0.0)
        self.load = config.load
        self.load_size = 0  # the length of the load input: 6 per point ("port") or m ("estimated")
        zero = np.zeros(m)
        zero.setflags(write=False)
        self._unloaded: Field = (self.K_c, self.q_c, zero)
        self._loaded: dict[bytes, Field] = {}
        # (q_d, wrenches, q*, field) of the last solve: the estimate's warm start and deadband
        self._last_solved: tuple[bytes, np.ndarray, np.ndarray, Field] | None = None
        if self.load is not None:
            if not isinstance(model, LoadModel):
                raise InputError(
                    f"model: expected an arm model with wrench_size, loaded_gains and point_wrenches_from_torque for "
                    f"load={self.load!r} (a MultiPointCompliance), got {type(model).__name__}"
                )
            self.wrench_size = int(model.wrench_size)
            self.load_size = self.wrench_size if self.load == "port" else m

    def _limits(self, value: Any, name: str) -> np.ndarray | None:
        if value is None:
            return None
        if isinstance(value, str):  # "urdf" (the config allows no other string)
            lim = np.array(self.model.effort_limits, dtype=float)
            if lim.shape != (self.m,) or not np.all(np.isfinite(lim)) or np.any(lim <= 0):
                raise InputError(f"{name}: expected positive effort limits in the URDF, got {lim.tolist()}")
            return lim
        if isinstance(value, float):
            return np.full(self.m, value)
        lim = V.vector(value, name, self.m).copy()
        return lim

    # ---------------------------------------------------------------- memory
    def initial_memory(self) -> TickMemory:
        """The memory at the start.

        The torque that holds ``q_c`` (gravity, or zero), ``K_j(q_c)``, the tank's initial level,
        ``q_c`` as the last finite position, no events.
        """
        m = self.m
        torque = np.zeros(m)
        if self.gravity_compensation:
            g = self.model.gravity(self.q_c)
            torque[:] = g if self.torque_limit is None else np.clip(g, -self.torque_limit, self.torque_limit)
        events = np.zeros(TickMemory.N_EVENTS, dtype=np.int64)
        events[_EV_AT_EQ] = 1
        tank = np.array([0.0 if self.tank is None else self.tank.level0])
        return TickMemory(
            torque, np.array(self.K_c), tank, np.array(self.q_c), np.zeros(m), events, np.array(self.q_c), np.zeros(m)
        )

    def status(self, memory: TickMemory, flags: int | None = None) -> np.ndarray:
        """The ``status`` vector (:data:`STATUS_FIELDS`) of a memory (``flags``: of this evaluation)."""
        ev = memory.events
        f = int(ev[_EV_FLAGS]) if flags is None else flags
        out = np.empty(len(STATUS_FIELDS))
        out[:5] = [1.0 if f & bit else 0.0 for bit in _FLAG_OF_FIELD]
        out[5] = memory.tank[0]
        out[6:] = ev[_EV_COUNT0:]
        return out

    def record(self, memory: TickMemory, flags: int, q: np.ndarray | None) -> None:
        """Count one evaluation's events into ``memory`` (and keep ``q`` as the last finite position)."""
        self.count(memory.events, memory.last_q, flags, q)

    @staticmethod
    def count(events: np.ndarray, last_q: np.ndarray, flags: int, q: np.ndarray | None) -> None:
        """:meth:`record` on the two pieces it writes (``TickMemory.events`` and ``TickMemory.last_q``)."""
        events[_EV_FLAGS] = flags
        ComplianceLaw.count_into(events[_EV_COUNT0:], last_q, flags, q)

    @staticmethod
    def count_into(counts: np.ndarray, last_q: np.ndarray, flags: int, q: np.ndarray | None) -> None:
        """:meth:`count` where the flags are not kept: ``counts`` is :data:`COUNT_FIELDS`' values.

        For a caller whose flags are those of the current evaluation (the continuous mode): it keeps
        the counts and the last finite position alone.
        """
        if flags:
            for k, bit in enumerate(_FLAG_OF_FIELD):
                if flags & bit:
                    counts[k] += 1
        counts[-1] += 1
        if q is not None and not flags & (FAULT_POSITION | FAULT_DESIRED):
            last_q[:] = q

    def linear_part(self) -> tuple[np.ndarray, np.ndarray] | None:
        """``(G, c)``, ``tau = G [q; v] + c`` before gravity and the limit, where the law is affine; else None.

        The continuous law is affine in the state where its gains cannot move: constant gains at
        ``q_c`` (``"fixed"``, or ``"desired"`` at the default set-point) and no load. Then
        ``G = [-K_j(q_c), -B_j]`` (m x 2m) and ``c = K_j(q_c) q_c``, and the only flags an
        evaluation can raise are a non-finite reading's and the torque limit's: a caller may compute
        ``G x + c`` (+ ``g(q)``, then the limit's clip, :attr:`torque_limit`) itself and fall back on
        :meth:`evaluate` where the result is not finite (a non-finite entry of ``x`` makes every
        entry non-finite: ``0 * nan`` is nan). Other configurations return None (the caller
        evaluates the law: :meth:`evaluate`, :meth:`tick`).
        """
        if self.gains == "measured" or self.load is not None:
            return None
        B = self._B * np.eye(self.m) if isinstance(self._B, float) else np.asarray(self._B)
        G = np.hstack((-self.K_c, -B))
        c = self.K_c @ self.q_c
        return G, c

    # ---------------------------------------------------------------- gains
    def gains_at(self, q: np.ndarray) -> Gains:
        """The gains solved at ``q`` (the measured or the desired configuration, finite).

        ``K_j(q_c)`` (and its ``B_j``) stand in, flagged as a fallback, where there is no usable ``K_j(q)``.
        """
        model = self.model
        design = self._design
        if design is None:
            try:
                K, _ = model.stiffness(q)  # a finite K_j or None
            except Exception:  # a control loop must not crash: K_j(q_c) stands in
                K = None
            return self._fallback if K is None else Gains(K, self._B, False)
        with model.lock:  # K_j(q) and M(q) at the same configuration
            try:
                K, _ = model.stiffness(q)
                M = None if K is None else model.mass_matrix(q)
            except Exception:
                K = M = None
        if K is None or M is None or not np.isfinite(K).all():
            return self._fallback
        try:
            B_q = design(K, M)
        except Exception:  # (a K_j that is not positive definite, say)
            return self._fallback
        if not np.isfinite(B_q).all():
            return self._fallback
        return Gains(K, B_q, False)

    def constant_gains(self) -> Gains:
        """The gains at ``q_c``: those of ``"fixed"``, and of ``"desired"`` at the default set-point."""
        return self._constant

    def _gains(self, q: np.ndarray, q_d: np.ndarray) -> Gains:
        if self.gains == "measured":
            return self.gains_at(q)
        if self.gains == "desired" and q_d is not self.q_c:
            return self.gains_at(q_d)
        return self._constant

    # ---------------------------------------------------------------- load
    def field_for(
        self, q: np.ndarray, q_d: np.ndarray, load: np.ndarray | None, memory: TickMemory | None = None
    ) -> tuple[Field, int]:
        """The load-aware field ``(K, q*, b)`` for a load input at the desired configuration, and its flags.

        Args:
            q: the measured position (finite) (m,) [rad].
            q_d: the desired configuration (m,) [rad].
            load: ``"port"``: the stacked world wrenches (6 per point) [N, N m]; ``"estimated"``: the
                external joint torque (m,) [N m], mapped to the points at ``q``; None: no load.
            memory: the tick's memory (its field in use stands in for a bad input), or None.

        A non-finite input, or one the load-aware law cannot be solved for, keeps the field in use
        (the memory's, or the unloaded law's) and flags :data:`FAULT_LOAD`. Solved laws are kept
        (:data:`LOAD_CACHE` of them) so that a held load is solved once.
        """
        if load is None:
            W = np.zeros(self.wrench_size)
        else:
            if not math.isfinite(sum(load.tolist())):
                return self._field_in_use(memory), FAULT_LOAD
            model: Any = self.model
            W = np.asarray(model.point_wrenches_from_torque(q, load)) if self.load == "estimated" else load
        key = q_d.tobytes() + W.tobytes()
        hit = self._loaded.get(key)
        if hit is not None:
            return hit, 0
        last = self._last_solved
        start = None
        if self.load == "estimated" and last is not None and last[0] == q_d.tobytes():
            if float(np.abs(W - last[1]).max()) <= LOAD_DEADBAND:
                return last[3], 0
            start = (last[2], last[1])  # the estimate moves a little per tick: continue from the last solve
        try:
            K, q_star, bias, _ = self.model.loaded_gains(q_d, W, start)  # type: ignore[attr-defined]
        except Exception:  # a control loop must not crash: the field in use stands in
            return self._field_in_use(memory), FAULT_LOAD
        if not (np.isfinite(K).all() and np.isfinite(q_star).all() and np.isfinite(bias).all()):
            return self._field_in_use(memory), FAULT_LOAD
        field: Field = (np.asarray(K), np.asarray(q_star), np.asarray(bias))
        if len(self._loaded) >= LOAD_CACHE:
            del self._loaded[next(iter(self._loaded))]
        self._loaded[key] = field
        self._last_solved = (q_d.tobytes(), np.array(W), np.array(q_star), field)
        return field, 0

    def _field_in_use(self, memory: TickMemory | None) -> Field:
        if memory is None:
            return self._unloaded
        return (np.array(memory.gains), np.array(memory.reference), np.array(memory.bias))

    # ---------------------------------------------------------------- one evaluation
    def _faults(self, q: np.ndarray, q_d: np.ndarray, v_d: np.ndarray | None) -> int:
        flags = 0
        if not math.isfinite(sum(q.tolist())):
            flags |= FAULT_POSITION
        if q_d is not self.q_c and (  # q_c is finite
            not math.isfinite(sum(q_d.tolist())) or (v_d is not None and not math.isfinite(sum(v_d.tolist())))
        ):
            flags |= FAULT_DESIRED
        return flags

    def _law(
        self,
        q: np.ndarray,
        v: np.ndarray,
        q_d: np.ndarray,
        v_d: np.ndarray | None,
        gains: Gains | None,
        memory: TickMemory | None,
        field: Field | None = None,
    ) -> tuple[np.ndarray | None, int]:
        """Eq. (19) at a usable position: ``(tau, flags)`` before the limits (None: no finite torque).

        With a tick's ``memory`` and a tank, the tank pays for the gains (and for the last tick's limits).
        With a load-aware ``field`` ``(K, q*, b)``, the spring is ``-K (q - q*) - b``.
        """
        flags = 0
        vl = v.tolist()
        if not math.isfinite(sum(vl)):
            flags |= FAULT_VELOCITY
            bad = ~np.isfinite(v)
            v = v.copy()
            v[bad] = 0.0 if v_d is None else v_d[bad]  # that joint's damping drops out
            vl = v.tolist()
        if field is not None:
            return self._law_field(q, v, v_d, field, memory, vl, flags)
        if gains is None:
            gains = self._constant if self._constant_at_q_c and q_d is self.q_c else self._gains(q, q_d)
        K, B, fallback = gains
        if fallback:
            flags |= FALLBACK
        # eq. (19)'s parts, as law.impedance_terms computes them: d = q_d - q, K d, dv = v - v_d, B dv
        d = q_d - q
        spring: np.ndarray = K.dot(d)
        dv = v if v_d is None else v - v_d
        damping: np.ndarray = B * dv if isinstance(B, float) else B.dot(dv)
        tank = self.tank
        if memory is not None and tank is not None:
            K, spring, flags = self._pay(memory, tank, q, K, B, d, spring, dv, damping, vl, v_d, flags)
        tau = spring
        tau -= damping
        g = self.model.gravity(q) if self.gravity_compensation else None
        if g is not None:
            tau += g
        if not math.isfinite(sum(tau.tolist())):  # K or B not finite (a stiffness that broke its promise)
            flags |= FALLBACK
            tau = impedance_torque(self.K_c, self._B, q, v, q_d, g, v_d)
            if not math.isfinite(sum(tau.tolist())):
                return None, flags
        return tau, flags

    def _law_field(
        self,
        q: np.ndarray,
        v: np.ndarray,
        v_d: np.ndarray | None,
        field: Field,
        memory: TickMemory | None,
        vl: list[float],
        flags: int,
    ) -> tuple[np.ndarray | None, int]:
        """The load-aware law ``-K (q - q*) - b - B (v - v_d) (+ g)``; with a tank, the field's change is paid."""
        B = self._B
        dv = v if v_d is None else v - v_d
        damping: np.ndarray = B * dv if isinstance(B, float) else B.dot(dv)
        tank = self.tank
        if memory is not None:
            if tank is not None:
                field, flags = self._pay_field(memory, tank, q, field, B, dv, damping, vl, v_d, flags)
            memory.gains[:] = field[0]
            memory.reference[:] = field[1]
            memory.bias[:] = field[2]
            memory.events[_EV_AT_EQ] = 0
        K, q_star, bias = field
        tau: np.ndarray = K.dot(q_star - q)
        tau -= bias
        tau -= damping
        if self.gravity_compensation:
            tau += self.model.gravity(q)
        if not math.isfinite(sum(tau.tolist())):
            flags |= FALLBACK
            g = self.model.gravity(q) if self.gravity_compensation else None
            tau = impedance_torque(self.K_c, self._B, q, v, self.q_c, g, v_d)
            if not math.isfinite(sum(tau.tolist())):
                return None, flags
        return tau, flags

    def _pay_field(
        self,
        memory: TickMemory,
        tank: EnergyTank,
        q: np.ndarray,
        field: Field,
        B: np.ndarray | float,
        dv: np.ndarray,
        damping: np.ndarray,
        vl: list[float],
        v_d: np.ndarray | None,
        flags: int,
    ) -> tuple[Field, int]:
        """The tank's books of one load-aware tick: the field as the tank can pay it (:func:`tank_step_field`)."""
        cap = tank.capacity
        level = float(memory.tank[0])
        old: Field = (memory.gains, memory.reference, memory.bias)
        if int(memory.events[_EV_FLAGS]) & _LIMITED:  # the limits' deviation since the last tick, as in _pay
            level = min(level - float(memory.deviation.dot(q - memory.last_q)), cap)
            if level <= 0.0:
                level = 0.0
                old = (GAIN_DROP * memory.gains, memory.reference, memory.bias)
                flags |= TANK_LIMITED
        if v_d is None and isinstance(B, float):
            dissipated = self._T * B * math.hypot(*vl) ** 2
        else:
            dissipated = self._T * float(dv.dot(damping))
        paid, memory.tank[0], limited = tank_step_field(level, cap, old, field, q, dissipated)
        if limited:
            flags |= TANK_LIMITED
        return (np.array(paid[0]), np.array(paid[1]), np.array(paid[2])), flags

    def _pay(
        self,
        memory: TickMemory,
        tank: EnergyTank,
        q: np.ndarray,
        K: np.ndarray,
        B: np.ndarray | float,
        d: np.ndarray,
        spring: np.ndarray,
        dv: np.ndarray,
        damping: np.ndarray,
        vl: list[float],
        v_d: np.ndarray | None,
        flags: int,
    ) -> tuple[np.ndarray, np.ndarray, int]:
        """The tank's books of one tick: ``(K, spring, flags)`` as the tank can pay them; ``memory`` updated."""
        cap = tank.capacity
        level = float(memory.tank[0])
        ev = memory.events
        last = int(ev[_EV_FLAGS])
        if last & _LIMITED:
            # a limit held the last tick's torque away from the law's: the tank pays what that
            # deviation did on the arm since (refilled by what it took); beyond the tank, the gains drop
            level -= float(memory.deviation.dot(q - memory.last_q))
            if level > cap:
                level = cap
            if level < 0.0:
                level = 0.0
                K = GAIN_DROP * memory.gains
                spring = K.dot(d)
                flags |= TANK_LIMITED
        same = K is self.K_c and ev[_EV_AT_EQ] == 1  # the gains in use are K_c: nothing to pay
        if not same or level < cap:  # (a full tank, nothing to pay: the steady state at a set-point)
            # T dv^T B dv >= 0 (b |v|^2 for B = b I and v_d = 0: one call on Python floats)
            if v_d is None and isinstance(B, float):
                dissipated = self._T * B * math.hypot(*vl) ** 2
            else:
                dissipated = self._T * float(dv.dot(damping))
            if same:
                memory.tank[0] = dissipated + level if dissipated + level < cap else cap
            else:
                K, memory.tank[0], limited = tank_step(level, cap, memory.gains, K, d, dissipated, spring)
                if limited:  # the part of the change the tank could pay (or the gains in use)
                    flags |= TANK_LIMITED
                    spring = K.dot(d)
                memory.gains[:] = K
                ev[_EV_AT_EQ] = 1 if K is self.K_c else 0
        else:
            memory.tank[0] = level
        return K, spring, flags

    def evaluate(
        self,
        q: np.ndarray,
        v: np.ndarray,
        q_d: np.ndarray | None = None,
        v_d: np.ndarray | None = None,
        gains: Gains | None = None,
        load: np.ndarray | None = None,
    ) -> Evaluation:
        """The continuous law at a state: ``Evaluation(torque, flags)`` (joint order; a new array, finite).

        Args:
            q: the measured position (m,) [rad], a float64 vector.
            v: the measured velocity (m,) [rad/s].
            q_d: the desired position (m,) [rad]; None is ``q_c``.
            v_d: the desired velocity (m,) [rad/s], or None (zero).
            gains: the gains where the caller has them (cached at the desired configuration, say);
                default: from the gains mode.
            load: with ``config.load``, the load input (:meth:`field_for`); None is no load.

        The torque is None where the position or the desired state is not finite: the caller then
        applies :meth:`hold`. The torque limit applies; the rate limit and the tank act in :meth:`tick`.
        """
        q_d = self.q_c if q_d is None else q_d
        flags = self._faults(q, q_d, v_d)
        if flags:
            return Evaluation(None, flags)
        field = None
        if self.load is not None:
            field, flags = self.field_for(q, q_d, load)
        tau, law_flags = self._law(q, v, q_d, v_d, gains, None, field)
        flags |= law_flags
        if tau is None:
            return Evaluation(None, flags)
        if self.torque_limit is not None and self._limiter_continuous.check(tau.tolist(), tau, None):
            tau, sat, _ = self._limiter_continuous.clip(tau, None)
            flags |= SATURATED if sat else 0
        return Evaluation(tau, flags)

    def hold(self, memory: TickMemory, flags: int) -> Evaluation:
        """The torque where the state cannot be used: ``Evaluation(torque, flags)``, finite.

        The last torque (sampled mode), or gravity at the last finite position (zero without
        gravity compensation), within the torque limit.
        """
        if self.period is not None:
            return Evaluation(np.array(memory.torque), flags)
        if self.gravity_compensation:
            tau, sat, _ = self._limiter_continuous.apply(self.model.gravity(memory.last_q), None)
            return Evaluation(tau, flags | (SATURATED if sat else 0))
        return Evaluation(np.zeros(self.m), flags)

    def tick(
        self,
        q: np.ndarray,
        v: np.ndarray,
        q_d: np.ndarray | None,
        v_d: np.ndarray | None,
        memory: TickMemory,
        gains: Gains | None = None,
        load: np.ndarray | None = None,
    ) -> Evaluation:
        """One tick of a sampled loop: the torque to hold until the next, and ``memory`` written.

        Arguments as :meth:`evaluate`; ``memory`` is the last tick's (the torque, the gains in use,
        the tank, the last finite position, the field in use, the counts), updated in place. The
        torque is never None: an unusable state holds the last one.
        """
        q_d = self.q_c if q_d is None else q_d
        flags = self._faults(q, q_d, v_d)
        tau: np.ndarray | None = None
        if not flags:
            field = None
            if self.load is not None:
                field, flags = self.field_for(q, q_d, load, memory)
            tau, law_flags = self._law(q, v, q_d, v_d, gains, memory, field)
            flags |= law_flags
        if tau is None:
            self.record(memory, flags, None)
            return Evaluation(np.array(memory.torque), flags)
        limiter = self._limiter if self.max_step is not None else self._limiter_continuous
        if limiter.limit is not None or limiter.max_step is not None:
            previous = memory.torque if limiter.max_step is not None else None
            if limiter.check(tau.tolist(), tau, previous):
                law_tau = tau.copy()
                tau, sat, rate_sat = limiter.clip(tau, previous)
                memory.deviation[:] = tau - law_tau  # for the tank at the next tick
                flags |= (SATURATED if sat else 0) | (RATE_SATURATED if rate_sat else 0)
        memory.torque[:] = tau
        self.record(memory, flags, q)
        return Evaluation(tau, flags)

    def __repr__(self) -> str:
        return f"ComplianceLaw(m={self.m}, {self.config!r})"


def status_dict(status: Sequence[float]) -> dict[str, float]:
    """The ``status`` vector as ``{field: value}`` (:data:`STATUS_FIELDS`)."""
    return dict(zip(STATUS_FIELDS, (float(x) for x in status), strict=True))
