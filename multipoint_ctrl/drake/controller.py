"""MultiPointComplianceController: the multi-point compliance law (eq. 19) as a Drake LeafSystem.

Thin by design: it turns the ``estimated_state`` (and optional ``desired_state``) port into arrays,
hands them to the framework-free tick, a :class:`~multipoint_ctrl.control.tick.ComplianceLaw` (gains
mode, bad readings, limits, energy tank, all set by a
:class:`~multipoint_ctrl.control.config.ControllerConfig`), and writes the torque to ``actuation``
and what happened to ``status``. What the tick carries from one tick to the next
(:class:`~multipoint_ctrl.control.tick.TickMemory`: the last torque, the gains in use, the tank's
level, the last finite position, the limits' deviation, the event counts) is the system's discrete
state, one group per piece, in the Context: one controller may be evaluated on several Contexts, in
turn or from several threads.

Two modes:

* continuous (``period=None``): one cache entry, ``evaluation``, holds the law's torque and flags at
  the current inputs; ``actuation``, ``status`` and the per-step update (which counts the events
  once per simulator step) all read it, so the law runs once per evaluation of a new state. Where
  the law is affine in the state (constant gains, no load, no ``desired_state``:
  :meth:`~multipoint_ctrl.control.tick.ComplianceLaw.linear_part`, the default configuration among
  them) its only events are non-finite readings and the torque limit: ``actuation`` computes
  ``G x + c`` (+ ``g(q)``, clipped) in the ports' layout itself, the full law standing in where that
  is not finite, and the per-step update checks the readings (and the limit), with no entry between
  them: one Python call per evaluation, as Drake's own controllers make one C++ call;
* sampled (``period=T``): a periodic discrete update samples the state every ``T`` seconds and holds
  the torque (zero-order hold), as a robot's 1 kHz loop does; the rate limit and the tank act there.
  The same tick runs on demand (:meth:`MultiPointComplianceController.force_tick`) for a driver-paced loop.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex
from pydrake.systems.framework import (
    BasicVector,
    CacheEntry,
    Context,
    DiscreteValues,
    InputPort,
    LeafSystem,
    OutputPort,
    ValueProducer,
)

from ..control.config import DEFAULT_DAMPING, GAINS, ControllerConfig, checked_keywords
from ..control.limits import TorqueLimiter
from ..control.tick import (
    FALLBACK,
    FAULT_DESIRED,
    FAULT_LOAD,
    FAULT_POSITION,
    FAULT_VELOCITY,
    SATURATED,
    STATUS_FIELDS,
    ComplianceLaw,
    Evaluation,
    Gains,
    TickMemory,
    status_dict,
)
from ..errors import InputError
from ..kinematics.contact_sensing import ContactSensor, contact_sensors, require_tank
from ..kinematics.multipoint import MultiPointCompliance
from .diagnostics import WarnOnce
from .plant import JointMap

__all__ = ["MultiPointComplianceController", "DEFAULT_DAMPING", "GAINS", "STATUS_FIELDS"]


# where the flags, the gains' at-equilibrium mark and the counts sit in ``TickMemory.events``
_EV_FLAGS, _EV_AT_EQ, _EV_COUNT0 = TickMemory._FLAGS, TickMemory._AT_EQUILIBRIUM, TickMemory._COUNTS.start
_NONE = np.empty(0)  # a piece a tick of this configuration does not use
_NONE.setflags(write=False)


class _Evaluated:
    """The value of the ``evaluation`` cache entry: the law's torque and flags, and the inputs they came from.

    One object per Context, written in place by each calculation (the cache entry owns it).
    """

    __slots__ = ("torque", "flags", "key")

    def __init__(self) -> None:
        self.torque: np.ndarray | None = None  # None: the state cannot be used (the actuation holds)
        self.flags = 0
        self.key: bytes | None = None  # the input vectors' bytes (None: not computed yet)

    def __deepcopy__(self, memo: dict[int, Any]) -> _Evaluated:  # (a Context's clone copies its cache)
        out = _Evaluated()
        out.torque = None if self.torque is None else self.torque.copy()
        out.flags, out.key = self.flags, self.key
        return out


class MultiPointComplianceController(LeafSystem):
    """Joint torque of multi-point compliance control, eq. (19) written as a restoring law.

    ``tau = -K_j (q - q_d) - B_j (v - v_d) + [g(q)]`` [N m], ``K_j = C_j^{-1}`` from
    :meth:`MultiPointCompliance.stiffness` (eq. 14-16), ``q_d`` the equilibrium ``q_c`` (``v_d = 0``)
    or the ``desired_state`` input. See :mod:`~multipoint_ctrl.control.tick` for the gains modes, the
    handling of bad readings, the limits and the tank.

    Args:
        mp: the arm and its compliance points.
        q_equilibrium: the equilibrium ``q_c`` (m,) [rad]; ``K_j(q_c)`` must exist.
        config: the controller's options (:class:`~multipoint_ctrl.control.config.ControllerConfig`:
            gains mode, damping or damping ratio, gravity compensation, period, torque and rate
            limits, energy tank); None is ``ControllerConfig()``.
        plant: the finalized MultibodyPlant the controller drives: its state is then the
            ``estimated_state`` (and ``desired_state``) layout and its actuators the ``actuation``
            order, joints matched by name; a plant with joints the controller does not drive (a
            floating base) is refused. Without it the ports are ``[q; v]`` (2m) and ``actuation`` (m)
            in the order of ``mp.robot``'s ``q``.
        desired_state_port: declare a ``desired_state`` input ``[q_d; v_d]`` (a moving equilibrium).
        model_instance: with ``plant``, the arm's model instance (an index or its name): the ports
            are then that instance's own state and actuation (``plant.get_state_output_port(instance)``,
            a station's ``<arm>.state_estimated`` and ``<arm>.torque``), and the plant's other instances
            (grippers, tables, objects, other arms) may hold anything. None: the plant's full state and
            actuation, the arm being the one instance with ``mp.robot``'s joints.

    Input ports: ``estimated_state``, ``desired_state`` (with ``desired_state_port``), and with
    ``config.load``: ``point_wrenches`` (``"port"``: each static point's world wrench, stacked 6 per
    point in the order of ``mp.point_names``, :meth:`point_wrench_names`) or ``external_torque``
    (``"estimated"``: the external joint torque in the actuation order, Drake's sign). The law is
    then the load-aware field of :mod:`~multipoint_ctrl.control.tick` (``docs/load.md``).

    Contact points: where ``mp`` holds a :class:`~multipoint_ctrl.kinematics.contact_points.ContactPoints`
    source, the controller must be sampled with ``gains="measured"`` and an energy tank; each tick
    then runs a :class:`~multipoint_ctrl.kinematics.contact_sensing.ContactSensor` (momentum
    observer and localizer) before the law, and an input port ``measured_torque`` (nu, actuator
    order) takes the joint torque a real arm measures (its torque sensors, noise and all); left
    unconnected, the sensor reads the torque the controller held over the tick. The sensors'
    state lives in the controller object (:attr:`contact_sensors`), not in the Context: one
    Context per controller.

    Output ports: ``actuation`` (the plant's actuator order, never NaN or infinite) and ``status``
    (:data:`STATUS_FIELDS`: fault, fallback, torque_saturated, rate_saturated, tank_limited (1 or 0),
    tank_energy [J], and the counts of each event in the Context).

    Raises:
        InputError: an argument that is not what is expected; a keyword it does not take is an
            :class:`~multipoint_ctrl.errors.UnknownOptionError` (a ControllerConfig field among them:
            it goes into ``config``).
    """

    @checked_keywords(config="config")
    def __init__(
        self,
        mp: MultiPointCompliance,
        q_equilibrium: Any,
        config: ControllerConfig | None = None,
        *,
        plant: MultibodyPlant | None = None,
        desired_state_port: bool = False,
        model_instance: ModelInstanceIndex | str | None = None,
    ) -> None:
        super().__init__()
        if not isinstance(mp, MultiPointCompliance):
            raise InputError(f"mp: expected a MultiPointCompliance, got {type(mp).__name__}")
        if config is not None and not isinstance(config, ControllerConfig):
            raise InputError(
                f"config: expected a ControllerConfig or None, got {config!r} ({type(config).__name__}); the "
                "options go in one object: MultiPointComplianceController(mp, q_c, ControllerConfig(damping=...))"
            )
        if not isinstance(desired_state_port, bool | np.bool_):
            raise InputError(f"desired_state_port: expected True or False, got {desired_state_port!r}")
        if plant is not None and not isinstance(plant, MultibodyPlant):
            raise InputError(f"plant: expected a pydrake MultibodyPlant, got {type(plant).__name__}")
        law = ComplianceLaw(mp, q_equilibrium, config)
        mp.robot.check_within_limits(law.q_c, "q_equilibrium")  # an equilibrium the arm cannot reach
        # the motors must give g(q_c) to hold it, by the gravity term or by the spring's sag
        mp.robot.notice_gravity_beyond_effort(law.q_c, "q_equilibrium")
        self._law, self._mp = law, mp
        self._m = m = law.m
        if model_instance is not None and plant is None:
            raise InputError(f"model_instance: expected None without a plant, got {model_instance!r}")
        self._map = JointMap.trivial(m) if plant is None else JointMap.from_plant(plant, mp.robot, model_instance)
        self._identity = self._map.identity
        self._warn = WarnOnce("MultiPointComplianceController")

        n_x, n_u = self._map.n_state, self._map.n_actuation
        self._state_port = self.DeclareVectorInputPort("estimated_state", n_x)
        self._desired_port = self.DeclareVectorInputPort("desired_state", n_x) if desired_state_port else None
        self._load_port: InputPort | None = None
        if law.load == "port":
            self._load_port = self.DeclareVectorInputPort("point_wrenches", law.load_size)
        elif law.load == "estimated":
            self._load_port = self.DeclareVectorInputPort("external_torque", n_u)
        self._contact = contact_sensors(mp, law.period)
        self._torque_port: InputPort | None = None
        if self._contact:
            require_tank(law.config)
            self._torque_port = self.DeclareVectorInputPort("measured_torque", n_u)
        # The tick's memory (TickMemory.PIECES) in one discrete state group, read through a view
        # that names its pieces (self._layout: one call for the group, a slice per piece). Sampled:
        # every piece, written by the tick, a discrete update: as Drake's discrete systems do, it
        # updates with a discrete plant of the same period from the same state (an abstract state
        # would make it an unrestricted update, which Drake runs first: the loop would lose its
        # one-tick delay). The group holds doubles: the events there (the last tick's flags, the
        # counts) are whole numbers, exact to 2^53 ticks. Continuous: the last finite position and
        # the counts alone, written once per step; the flags are the current evaluation's, never stored.
        initial = law.initial_memory()
        self._initial = initial
        if law.period is None:  # (last_q first, the steps last: the per-step update writes them by index)
            pieces = {"last_q": initial.last_q, "counts": initial.events[_EV_COUNT0:]}
        else:
            pieces = dict(zip(TickMemory.PIECES, initial.flat(), strict=True))
        self._layout: dict[str, slice] = {}
        start = 0
        for name, piece in pieces.items():
            self._layout[name] = slice(start, start + piece.size)
            start += piece.size
        flat: Any = np.concatenate([piece.astype(float) for piece in pieces.values()])  # Any: pydrake's stubs
        self._group = int(self.DeclareDiscreteState(flat))
        used = {"torque", "last_q", "events"}
        if law.tank is not None:
            used |= {"gains", "tank", "deviation"}
        if law.torque_limit is not None or law.max_step is not None:
            used.add("deviation")
        if law.load is not None:
            used |= {"gains", "reference", "bias"}
        self._tick_slices = tuple(
            self._layout[p] if p in used and p in self._layout else None for p in TickMemory.PIECES
        )
        inputs = {self.input_port_ticket(self._state_port.get_index())}
        if self._load_port is not None:
            inputs.add(self.input_port_ticket(self._load_port.get_index()))
        # With a desired_state port, the gains live in a cache entry of their own, so that they are
        # solved again only when their configuration moves: the desired one ("desired"), or the
        # measured one ("measured": a new desired state alone does not solve again). Without one,
        # "measured" gains are solved within the evaluation (prerequisite: the state).
        self._gains_entry: CacheEntry | None = None
        if self._desired_port is not None:
            inputs.add(self.input_port_ticket(self._desired_port.get_index()))
            if law.gains != "fixed":
                source = self._desired_port if law.gains == "desired" else self._state_port
                calc: Any = self._calc_gains  # Any: pydrake's stubs type a calc as (object, object)
                self._gains_source = source
                self._gains_entry = self.DeclareCacheEntry(
                    f"{law.gains}_gains",
                    ValueProducer(allocate=AbstractValue.Make(law.constant_gains()).Clone, calc=calc),
                    {self.input_port_ticket(source.get_index())},
                )
                inputs.add(self._gains_entry.ticket())
        n_s = len(STATUS_FIELDS)
        self._evaluation: CacheEntry | None = None
        linear = law.linear_part() if law.period is None and self._desired_port is None else None
        self._affine: tuple[np.ndarray, np.ndarray] | None = None
        self._affine_limiter: TorqueLimiter | None = None  # the torque limit in the ports' layout
        if linear is not None:
            # the law is affine in the state (ComplianceLaw.linear_part): the actuation computes it
            # itself, in the ports' layout, and the per-step update checks the readings
            G, c = linear
            jm = self._map
            G_port = np.zeros((n_u, n_x))  # u = tau[u_index]; joint i's q is x[q_index[i]]
            G_port[:, jm.q_index] = G[jm.u_index, :m]
            G_port[:, jm.v_index] = G[jm.u_index, m:]
            self._affine = (G_port, c[jm.u_index])
            if law.torque_limit is not None:
                self._affine_limiter = TorqueLimiter(law.torque_limit[jm.u_index], None)
            prerequisites = {self.input_port_ticket(self._state_port.get_index())}
            if law.gravity_compensation:  # the hold's gravity at the last finite position
                prerequisites.add(self.xd_ticket())
            self._actuation_port = self.DeclareVectorOutputPort(
                "actuation", n_u, self._calc_actuation_affine, prerequisites
            )
            self._status_port = self.DeclareVectorOutputPort(
                "status", n_s, self._calc_status, prerequisites | {self.xd_ticket()}
            )
            self.DeclarePerStepDiscreteUpdateEvent(self._count_step_affine)
        elif law.period is None:
            calc = self._calc_evaluation
            self._evaluation = self.DeclareCacheEntry(
                "evaluation",
                ValueProducer(allocate=AbstractValue.Make(_Evaluated()).Clone, calc=calc),
                inputs,
            )
            evaluated = {self._evaluation.ticket()}
            # the torque reads the memory only to hold gravity at the last finite position
            held = evaluated | {self.xd_ticket()} if law.gravity_compensation else evaluated
            self._actuation_port = self.DeclareVectorOutputPort("actuation", n_u, self._calc_actuation, held)
            self._status_port = self.DeclareVectorOutputPort(
                "status", n_s, self._calc_status, evaluated | {self.xd_ticket()}
            )
            self.DeclarePerStepDiscreteUpdateEvent(self._count_step)
        else:
            self.DeclarePeriodicDiscreteUpdateEvent(law.period, 0.0, self._tick)
            # the same tick on demand (force_tick): a driver-paced loop
            self.DeclareForcedDiscreteUpdateEvent(self._tick)
            held = {self.xd_ticket()}
            self._actuation_port = self.DeclareVectorOutputPort("actuation", n_u, self._calc_held, held)
            self._status_port = self.DeclareVectorOutputPort("status", n_s, self._calc_held_status, held)

    # ------------------------------------------------------------------ ports
    def get_input_port_estimated_state(self) -> InputPort:
        """``[q; v]`` of the arm (or the plant's full state when built with ``plant``)."""
        return self._state_port

    def get_input_port_desired_state(self) -> InputPort:
        """``[q_d; v_d]``, the moving equilibrium; only with ``desired_state_port=True``.

        Raises:
            InputError: the controller was built without a ``desired_state`` port.
        """
        if self._desired_port is None:
            raise InputError(
                "desired_state_port: expected True for a desired_state input, got False "
                "(the controller was built without one)"
            )
        return self._desired_port

    def get_input_port_point_wrenches(self) -> InputPort:
        """``load="port"``: each static point's world wrench ``[fx, fy, fz, tx, ty, tz]`` [N, N m], stacked 6 per point.

        In the order of ``mp.point_names`` (:meth:`point_wrench_names` names every entry): the
        wrench the load applies to the arm at the point (its frame plus offset), held in world
        coordinates, as a force/torque sensor or a known payload gives it.

        Raises:
            InputError: the controller was built without ``load="port"``.
        """
        if self._law.load != "port" or self._load_port is None:
            raise InputError(f"config.load: expected 'port' for a point_wrenches input, got {self._law.load!r}")
        return self._load_port

    def get_input_port_external_torque(self) -> InputPort:
        """``load="estimated"``: the external joint torque [N m], in the actuation order.

        Drake's sign: the torque the environment applies to the arm (a momentum observer's estimate).

        Raises:
            InputError: the controller was built without ``load="estimated"``.
        """
        if self._law.load != "estimated" or self._load_port is None:
            raise InputError(f"config.load: expected 'estimated' for an external_torque input, got {self._law.load!r}")
        return self._load_port

    def point_wrench_names(self) -> list[str]:
        """The names of the ``point_wrenches`` entries: ``"<point>.fx"``, ..., ``"<point>.tz"``."""
        return [f"{p}.{c}" for p in self._mp.point_names for c in ("fx", "fy", "fz", "tx", "ty", "tz")]

    def get_input_port_measured_torque(self) -> InputPort:
        """The measured joint torque [N m] (actuator order); only with ContactPoints among the points.

        Raises:
            InputError: the controller has no contact points.
        """
        if self._torque_port is None:
            raise InputError("mp: expected ContactPoints among the points for a measured_torque input, got none")
        return self._torque_port

    @property
    def contact_sensors(self) -> list[ContactSensor]:
        """One sensor per contact source of ``mp`` (empty without), in the order of ``mp.point_sources``."""
        return self._contact

    def get_output_port_actuation(self) -> OutputPort:
        """Joint torques [N m], in the plant's actuator order."""
        return self._actuation_port

    def get_output_port_status(self) -> OutputPort:
        """The status vector (:data:`STATUS_FIELDS`)."""
        return self._status_port

    def get_cache_entry_evaluation(self) -> CacheEntry | None:
        """The continuous mode's ``evaluation`` cache entry (the law's torque and flags).

        None when sampled, and where the law is affine in the state (constant gains, no load, no
        ``desired_state``: :meth:`ComplianceLaw.linear_part`): the actuation then
        computes the torque itself, once per evaluation, and needs no entry.
        """
        return self._evaluation

    def evaluation(self, context: Context) -> Evaluation:
        """The law's ``Evaluation(torque, flags)`` at the inputs in this system's ``context`` (continuous mode).

        Raises:
            InputError: the controller is sampled (its torque is the held one: see :meth:`memory`).
        """
        if self._law.period is not None:
            raise InputError("period: expected None (continuous mode) for an evaluation at the inputs, got a period")
        out = self._evaluated(context)
        return Evaluation(None if out.torque is None else out.torque.copy(), out.flags)

    def status(self, context: Context) -> dict[str, float]:
        """The ``status`` output in ``context`` (this system's or the diagram's) as ``{field: value}``."""
        try:
            ctx = self.GetMyContextFromRoot(context)
        except RuntimeError:  # already this system's own context
            ctx = context
        value: Any = self._status_port.Eval(ctx)
        return status_dict(value)

    def memory(self, context: Context) -> TickMemory:
        """The tick's memory in this system's ``context`` (a copy).

        Continuous mode keeps the last finite position and the counts alone: the flags are then the
        evaluation's at the current inputs, and the other pieces the initial memory's.
        """
        if self._law.period is None:
            return self._memory(context, self._evaluated(context).flags).copy()
        return self._memory(context).copy()

    def force_tick(self, context: Context) -> None:
        """One tick now, in this system's ``context``, written in place: a loop paced by a driver.

        The sampled mode's tick (its discrete update, forced: ``CalcForcedDiscreteVariableUpdate``
        into the context's own discrete state), at the inputs and time the context holds.

        Raises:
            InputError: the controller is continuous (``period=None``): it has no tick.
        """
        if self._law.period is None:
            raise InputError("period: expected a period for a tick on demand, got None (continuous mode)")
        self.CalcForcedDiscreteVariableUpdate(context, context.get_mutable_discrete_state())

    # ------------------------------------------------------------------ properties
    @property
    def law(self) -> ComplianceLaw:
        """The framework-free tick this system evaluates."""
        return self._law

    @property
    def config(self) -> ControllerConfig:
        """The controller's options."""
        return self._law.config

    @property
    def mp(self) -> MultiPointCompliance:
        """The arm and its compliance points."""
        return self._mp

    @property
    def q_equilibrium(self) -> np.ndarray:
        """The equilibrium ``q_c`` (m,) [rad] (read-only)."""
        return self._law.q_c

    @property
    def gains(self) -> str:
        """``"desired"``, ``"measured"`` or ``"fixed"``."""
        return self._law.gains

    @property
    def period(self) -> float | None:
        """The control period [s] of sampled mode, or None."""
        return self._law.period

    @property
    def K_equilibrium(self) -> np.ndarray:
        """``K_j(q_c)`` [N m/rad]: the gains of ``"fixed"`` and everyone's fallback."""
        return self._law.K_c

    @property
    def damping_matrix(self) -> np.ndarray:
        """``B_j`` [N m s/rad] (at ``q_c`` where it is designed with ``damping_ratio``)."""
        return self._law.B_c

    @property
    def joint_map(self) -> JointMap:
        """Where Pinocchio's joints sit in the ports (the identity without ``plant``)."""
        return self._map

    # ------------------------------------------------------------------ inputs
    def _states(self, context: Context) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]:
        """``(q, v, q_d, v_d)`` in joint order (``q_d`` None: ``q_c``)."""
        return self._split(*self._inputs(context))

    def _inputs(self, context: Context) -> tuple[np.ndarray, np.ndarray | None]:
        """The ``estimated_state`` and ``desired_state`` vectors (None without that port)."""
        x: Any = self._state_port.Eval(context)  # Any: pydrake's stubs type the value as object
        xd: Any = None if self._desired_port is None else self._desired_port.Eval(context)
        return x, xd

    def _split(
        self, x: np.ndarray, xd: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]:
        jm, m = self._map, self._m
        q, v = (x[:m], x[m:]) if jm.identity else (x[jm.q_index], x[jm.v_index])
        if xd is None:
            return q, v, None, None
        q_d, v_d = (xd[:m], xd[m:]) if jm.identity else (xd[jm.q_index], xd[jm.v_index])
        return q, v, q_d, v_d

    def _load(self, context: Context) -> np.ndarray | None:
        """The load input in the law's layout (stacked wrenches, or the external torque in joint order), or None."""
        if self._load_port is None:
            return None
        value: Any = self._load_port.Eval(context)
        if self._law.load == "estimated" and not self._identity:
            tau = np.empty(self._m)
            tau[self._map.u_index] = value
            return tau
        return np.array(value)

    def _gains(self, context: Context) -> Gains | None:
        if self._gains_entry is None:
            return None
        gains: Any = self._gains_entry.Eval(context)
        return gains

    def _calc_gains(self, context: Context, value: AbstractValue) -> None:
        """The gains at the configuration of ``_gains_source`` (the desired or the measured state)."""
        x: Any = self._gains_source.Eval(context)
        jm = self._map
        q = x[: self._m] if jm.identity else x[jm.q_index]
        value.set_value(self._law.gains_at(q) if np.isfinite(q).all() else self._law.constant_gains())

    def _memory(self, context: Context, flags: int = 0) -> TickMemory:
        """The memory in ``context`` (views of its state; continuous: ``flags`` as the last ones)."""
        x: Any = context.get_discrete_state().get_value(self._group)
        layout = self._layout
        if self._law.period is None:
            init = self._initial
            events = np.empty(TickMemory.N_EVENTS, dtype=np.int64)
            events[_EV_FLAGS], events[_EV_AT_EQ] = flags, 1
            events[_EV_COUNT0:] = x[layout["counts"]]
            return TickMemory(
                init.torque,
                init.gains,
                init.tank,
                x[layout["last_q"]],
                init.deviation,
                events,
                init.reference,
                init.bias,
            )
        return TickMemory.of_flat([x[layout[p]] for p in TickMemory.PIECES], self._m)

    def _tick_memory(self, discrete_state: DiscreteValues) -> TickMemory:
        """The memory a tick writes: views of the pieces this configuration's tick uses.

        A tick without a tank never reads the gains in use or the tank's level, and one without
        limits the deviation; those pieces stay empty arrays (a write into one would fail).
        """
        x: Any = discrete_state.get_mutable_value(self._group)
        pieces: Any = [_NONE if sl is None else x[sl] for sl in self._tick_slices]
        torque, gains, tank, last_q, deviation, events, reference, bias = pieces
        m = self._m
        return TickMemory(
            torque, gains.reshape(m, m) if gains.size else gains, tank, last_q, deviation, events, reference, bias
        )

    def _output(self, tau: np.ndarray, output: BasicVector) -> None:
        u: Any = tau if self._map.identity else tau[self._map.u_index]  # Any: pydrake's stubs match no array
        output.SetFromVector(u)

    def _note(self, flags: int) -> None:
        if flags & FAULT_LOAD:
            self._warn.warn(
                "load", "a non-finite load input, or none the load-aware law solves for: the last field kept"
            )
        if flags & (FAULT_POSITION | FAULT_DESIRED):
            self._warn.warn("position", "a non-finite position or desired state: holding the torque")
        if flags & FAULT_VELOCITY:
            self._warn.warn("velocity", "a non-finite velocity: that joint's damping is dropped")
        if flags & FALLBACK:
            self._warn.warn("fallback", "no usable K_joint where the gains mode asks for it: K_joint(q_c) stands in")
        if flags & SATURATED:
            self._warn.warn("saturation", "the torque limit clipped the torque")

    # ------------------------------------------------------------------ continuous mode
    def _calc_evaluation(self, context: Context, value: AbstractValue) -> None:
        """The law at the current inputs, kept with the inputs it was computed from.

        Drake marks the entry out of date when anything upstream may have changed, also where the
        inputs come back the same (between the per-step update, which reads the evaluation at the
        step's state, and the integrator's first stage at that state): inputs equal to the last
        evaluation's, bit for bit, keep its result, so that the law runs once per state.
        """
        x: Any = self._state_port.Eval(context)  # Any: pydrake's stubs type the value as object
        xd: Any = None if self._desired_port is None else self._desired_port.Eval(context)
        key = x.tobytes() if xd is None else x.tobytes() + xd.tobytes()
        load = self._load(context)
        if load is not None:
            key += load.tobytes()
        box: Any = value  # Any: pydrake's stubs type get_value as returning None
        held: _Evaluated = box.get_value()
        if held.key == key:
            return
        if xd is None and self._identity and load is None:  # (the common case, without the calls of _split)
            m = self._m
            held.torque, held.flags = self._law.evaluate(x[:m], x[m:])
        else:
            q, v, q_d, v_d = self._split(x, xd)
            held.torque, held.flags = self._law.evaluate(q, v, q_d, v_d, self._gains(context), load)
        held.key = key
        if held.flags:
            self._note(held.flags)

    def _evaluated(self, context: Context) -> Evaluation:
        """The evaluation at the current inputs, the hold resolved against the memory where needed."""
        if self._evaluation is None:  # the affine law: evaluated here (the status, evaluation(): rare)
            q, v, _, _ = self._states(context)
            out = self._law.evaluate(q, v)
        else:
            out = self._evaluation.Eval(context)  # type: ignore[assignment]  # (an _Evaluated: the same fields)
        if out.torque is None:
            return self._law.hold(self._memory(context), out.flags)
        return Evaluation(out.torque, out.flags)

    def _affine_torque(self, x: np.ndarray) -> tuple[np.ndarray, list[float]]:
        """``G x + c`` (+ ``g(q)``) in the ports' layout, and its entries as Python floats."""
        G, c = self._affine  # type: ignore[misc]  # (declared with it)
        u: Any = G.dot(x)
        u += c
        law = self._law
        if law.gravity_compensation:
            jm = self._map
            g = law.model.gravity(x[: self._m] if self._identity else x[jm.q_index])
            u += g if self._identity else g[jm.u_index]
        return u, u.tolist()

    def _calc_actuation_affine(self, context: Context, output: BasicVector) -> None:
        """The affine law, clipped to the torque limit; the full law where it is not finite."""
        x: Any = self._state_port.Eval(context)
        u: Any
        u, t = self._affine_torque(x)
        if not math.isfinite(sum(t)):  # a non-finite reading (or a gravity that is not finite)
            out = self._evaluated(context)
            if out.flags:
                self._note(out.flags)
            torque: Any = out.torque  # (the hold's: finite)
            u = torque if self._identity else torque[self._map.u_index]
        elif self._affine_limiter is not None and self._affine_limiter.check(t, u, None):
            u = self._affine_limiter.clip(u, None)[0]
            self._note(SATURATED)
        output.SetFromVector(u)

    def _count_step_affine(self, context: Context, discrete_state: DiscreteValues) -> None:
        """The per-step count of the affine law: its events are non-finite readings and the torque limit's."""
        x: Any = self._state_port.Eval(context)
        memory: Any = discrete_state.get_mutable_value(self._group)
        q = x[: self._m] if self._identity else x[self._map.q_index]
        flags = 0
        if not math.isfinite(sum(x.tolist())):
            flags = self._evaluated(context).flags
        elif self._affine_limiter is not None:
            u, t = self._affine_torque(x)
            if self._affine_limiter.check(t, u, None) and self._affine_limiter.clip(u, None)[1]:
                flags = SATURATED
        if flags:
            self._law.count_into(memory[self._layout["counts"]], memory[self._layout["last_q"]], flags, q)
            return
        memory[-1] += 1  # the common case, two writes: the steps (the layout's last entry) and last_q (its first)
        memory[: self._m] = q

    def _calc_actuation(self, context: Context, output: BasicVector) -> None:
        held: Any = self._evaluation.Eval(context)  # type: ignore[union-attr]  # (continuous mode: declared)
        torque = held.torque
        if torque is None:
            torque = self._law.hold(self._memory(context), held.flags).torque
        u: Any = torque if self._identity else torque[self._map.u_index]  # Any: pydrake's stubs match no array
        output.SetFromVector(u)

    def _calc_status(self, context: Context, output: BasicVector) -> None:
        flags = self._evaluated(context).flags
        value: Any = self._law.status(self._memory(context), flags)
        output.SetFromVector(value)

    def _count_step(self, context: Context, discrete_state: DiscreteValues) -> None:
        held: Any = self._evaluation.Eval(context)  # type: ignore[union-attr]  # (continuous mode: declared)
        flags = held.flags
        if held.torque is None and self._law.gravity_compensation:  # (the hold can add the limit's flag)
            flags = self._law.hold(self._memory(context), flags).flags
        x: Any = self._state_port.Eval(context)
        jm = self._map
        q = x[: self._m] if self._identity else x[jm.q_index]
        memory: Any = discrete_state.get_mutable_value(self._group)
        counts, last_q = memory[self._layout["counts"]], memory[self._layout["last_q"]]
        self._law.count_into(counts, last_q, flags, q)

    # ------------------------------------------------------------------ sampled mode
    def _tick(self, context: Context, discrete_state: DiscreteValues) -> None:
        q, v, q_d, v_d = self._states(context)
        memory = self._tick_memory(discrete_state)
        gains = None
        if self._contact:  # the points the sensors place are not in a cache entry's prerequisites: solve here
            self._sense(context, q, v)
        else:
            gains = self._gains(context)
        flags = self._law.tick(q, v, q_d, v_d, memory, gains, self._load(context)).flags
        if flags:
            self._note(flags)

    def _sense(self, context: Context, q: np.ndarray, v: np.ndarray) -> None:
        """Each contact sensor's tick: the torque measured (or held) over the tick that ends now."""
        port = self._torque_port
        assert port is not None
        if port.HasValue(context):
            u: Any = port.Eval(context)
            tau = np.array(u) if self._identity else np.empty(self._m)
            if not self._identity:
                tau[self._map.u_index] = u
        else:
            held: Any = context.get_discrete_state().get_value(self._group)
            tau = np.array(held[self._layout["torque"]])
        for sensor in self._contact:
            sensor.tick(q, v, tau)

    def _calc_held(self, context: Context, output: BasicVector) -> None:
        memory: Any = context.get_discrete_state().get_value(self._group)
        self._output(memory[self._layout["torque"]], output)

    def _calc_held_status(self, context: Context, output: BasicVector) -> None:
        value: Any = self._law.status(self._memory(context))
        output.SetFromVector(value)

    def __repr__(self) -> str:
        return (
            f"MultiPointComplianceController(points={self._mp.point_names}, {self._law.config!r}, "
            f"desired_state_port={self._desired_port is not None})"
        )
