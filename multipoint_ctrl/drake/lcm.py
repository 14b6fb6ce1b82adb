"""The controller as an LCM node for a Franka Panda on drake-franka-driver: status in, torque command out.

:func:`lcm_controller_diagram` wires, in one Drake Diagram::

    LcmSubscriberSystem(lcmt_panda_status) -> PandaStatusReceiver -> [q; v] -> PandaCommandGate
        -> MultiPointComplianceController (sampled) -> PandaCommandSender(kTorque) -> PandaCommandGate -> LCM

and :class:`PandaLcmNode` runs it the way a robot needs: one controller tick per status received,
the command published at once and stamped with the ``utime`` of the status it answers.

The real robot's conventions, which this node follows:

* **Gravity.** In torque mode the Franka adds gravity compensation itself (drake-franka-driver
  sends the commanded torque to libfranka unchanged unless ``--remove_gravity_compensation``): the
  command excludes gravity, so the controller's gravity term is off here and cannot be turned on.
* **Torque rate.** libfranka's ``kMaxTorqueRate`` is 1000 N m/s, 1 N m per 1 ms tick; the
  controller clips each joint's change to that itself (:data:`FRANKA_TORQUE_RATE_LIMIT`), so that
  its memory holds what was sent.
* **Robot mode.** The node commands only while the status's ``robot_mode`` is kMove (the driver's
  control loop runs); kIdle is a driver in ``status_only`` (or a robot not yet moving), kReflex a
  reflex. The driver never fills ``control_mode``.
* **Is the command applied?** libfranka filters each torque against the last applied one
  (``tau_J_d``) at the driver's ``--low_pass_freq`` and limits its rate
  (:func:`franka_applied_torque`); the status's ``joint_torque_desired`` is that ``tau_J_d``. The
  gate checks each status's against the filter of one of its last commands, and counts the statuses
  where none fits (``unapplied_count``): commands that all expire, or a driver whose filter is not
  the node's.
* **No status.** No command goes out before the first status. The driver applies its last command
  again each tick until its ``utime`` is more than ``expire_sec`` from the driver's clock, then holds
  with gravity and damping: a command answering a status older than that is dropped, so the node
  stops publishing for good once the last status is ``expire_sec`` old (``link_status``:
  ``status_stopped``). Status stops when the driver's loop ends (it exits on an exception: a reflex,
  an invalid command, a communication error).
* **Time stamps.** drake-franka-driver drops a command whose ``utime`` is more than ``expire_sec``
  from its own clock (the wall clock, in microseconds, about 1.7e15). Each command carries the
  ``utime`` of the status it answers, exactly; ``PandaCommandSender`` builds the message (mode,
  sizes, torques) and the gate writes that ``utime`` into it.
* **Delay and filter in the loop check.** The driver applies the answer to the previous status
  (one tick of transport delay) through its filter: :func:`node_controller` puts both on the
  config, and the sampled-loop check warns where they make the loop diverge.

In a Drake Simulator (with an ``LcmInterfaceSystem`` on the same bus) the diagram also runs on its
own: the controller ticks and the gate publishes every ``period``, the command then answering the
status seen one tick earlier.
"""

from __future__ import annotations

import math
import struct
import time
from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np
from drake import lcmt_panda_command, lcmt_panda_status  # type: ignore[import-untyped]
from pydrake.lcm import DrakeLcm, DrakeLcmInterface
from pydrake.manipulation import PandaCommandSender, PandaControlMode, PandaStatusReceiver
from pydrake.systems.framework import (
    BasicVector,
    Context,
    Diagram,
    DiagramBuilder,
    DiscreteValues,
    LeafSystem,
    System,
)
from pydrake.systems.lcm import LcmSubscriberSystem

# pydrake's C++ serializers (LcmPublisherSystem.Make(use_cpp_serializer=True) uses them) have no public name
from pydrake.systems.lcm import _Serializer_ as Serializer  # type: ignore[attr-defined]  # noqa: PLC2701
from pydrake.systems.primitives import Multiplexer

from ..control.config import ControllerConfig, checked_keywords
from ..control.sampling import low_pass_gain
from ..control.tick import status_dict
from ..core import validate as V
from ..errors import InputError
from ..kinematics.multipoint import MultiPointCompliance
from .controller import MultiPointComplianceController

__all__ = [
    "lcm_controller_diagram",
    "PandaCommandGate",
    "PandaExternalTorque",
    "PandaLcmNode",
    "LINK_STATUS_FIELDS",
    "FRANKA_TORQUE_RATE_LIMIT",
    "DEFAULT_ENERGY_TANK",
    "node_controller",
    "PANDA_STATUS_CHANNEL",
    "PANDA_COMMAND_CHANNEL",
    "PANDA_NUM_JOINTS",
    "DRIVER_EXPIRE_SEC",
    "DRIVER_LOW_PASS_FREQ",
    "FRANKA_MAX_CUTOFF_FREQUENCY",
    "TRANSPORT_DELAY_TICKS",
    "franka_applied_torque",
    "external_torque",
    "status_utime",
    "wait_for_status",
    "command_problems",
    "add_named",
    "make_lcm",
]

PANDA_STATUS_CHANNEL = "PANDA_STATUS"  #: drake-franka-driver's default ``--lcm_status_channel``
PANDA_COMMAND_CHANNEL = "PANDA_COMMAND"  #: drake-franka-driver's default ``--lcm_command_channel``
PANDA_NUM_JOINTS = 7
#: libfranka's ``kMaxTorqueRate`` [N m/s]: 1 N m per 1 ms tick.
FRANKA_TORQUE_RATE_LIMIT = 1000.0
#: The node's energy tank [J] where no config is given: a rate-limited loop with stiff gains can wind
#: up, and the tank pays for the limit's deviation (dropping the gains where it cannot).
DEFAULT_ENERGY_TANK = 1.0

#: drake-franka-driver's ``--expire_sec`` default [s] (0.05 in its README's example).
DRIVER_EXPIRE_SEC = 0.1
#: drake-franka-driver's ``--low_pass_freq`` default [Hz], handed to libfranka in torque mode.
DRIVER_LOW_PASS_FREQ = 30.0
#: libfranka's ``kMaxCutoffFrequency`` [Hz]: a cutoff at or above it turns the filter off.
FRANKA_MAX_CUTOFF_FREQUENCY = 1000.0
#: Ticks between the status a command answers and the tick the driver applies it at: it reads its
#: commands right after publishing the status (``DoTorqueControl``), before the answer can arrive.
TRANSPORT_DELAY_TICKS = 1
#: How many of its last commands the gate tries against a status's ``joint_torque_desired``.
_HISTORY = 3
#: The largest difference [N m] between ``joint_torque_desired`` and the filter of a command for it
#: to be that command: libfranka computes in doubles and sends them as they are (rounding ~1e-15).
_APPLIED_TOL = 1e-6

#: The gate's ``link_status`` output: a status has arrived (1/0), commands are going out (1/0),
#: status stopped arriving for ``expire_sec`` (1/0, latched), the age of the last new status [s]
#: (node clock), statuses seen, commands published, the ``utime`` of the last status [us] (exact
#: below 2^53), its ``robot_mode``, the statuses whose ``joint_torque_desired`` is one of the node's
#: commands as the driver applies it, and those where none is (while commanding).
LINK_STATUS_FIELDS = (
    "status_seen",
    "commanding",
    "status_stopped",
    "status_age",
    "status_count",
    "command_count",
    "status_utime",
    "robot_mode",
    "applied_count",
    "unapplied_count",
)
(_SEEN, _COMMANDING, _STOPPED, _AGE, _N_STATUS, _N_COMMAND, _UTIME, _MODE, _N_APPLIED, _N_UNAPPLIED) = range(10)
_T_LAST, _UTIME_HI, _UTIME_LO, _HAS_PREV, _N_HISTORY, _SENT = range(10, 16)
_PREV = slice(16, 16 + PANDA_NUM_JOINTS)  # the last status's joint_torque_desired
_HIST0 = 16 + PANDA_NUM_JOINTS  # then the last commands, newest first
_GATE_SIZE = _HIST0 + _HISTORY * PANDA_NUM_JOINTS
_KMOVE = 2  # lcmt_panda_status.kMove

_HEADER = struct.Struct(">qi")  # after the 8-byte fingerprint: utime (int64), num_joints (int32)
_UTIME_FIELD = struct.Struct(">q")  # the command's utime, at the same place
_MODE_FIELD = struct.Struct(">b")


def _status_offsets(n: int) -> tuple[int, int]:
    """Byte offsets of ``joint_torque_desired`` and ``robot_mode`` in an encoded ``lcmt_panda_status`` of n joints.

    After the fingerprint (8), ``utime`` (8) and ``num_joints`` (4) come eight arrays of n doubles
    (position, its desired, velocity, its desired, acceleration desired, torque, torque desired,
    torque external), ``control_command_success_rate`` (8) and ``robot_mode`` (int8).
    """
    return 20 + 6 * 8 * n, 20 + 8 * 8 * n + 8


def franka_applied_torque(
    command: np.ndarray, tau_J_d: np.ndarray, low_pass_freq: float = DRIVER_LOW_PASS_FREQ
) -> np.ndarray:
    """The torque libfranka applies for ``command`` after ``tau_J_d`` (joint order) [N m].

    ``ControlLoop<T>::spinControl`` (src/control_loop.cpp): ``lowpassFilter(kDeltaT, command,
    tau_J_d, fc)`` where ``fc < kMaxCutoffFrequency``, then ``limitRate(kMaxTorqueRate, ., tau_J_d)``
    (1000 - 1e-3 N m/s over ``kDeltaT`` = 1 ms).
    """
    tau = np.asarray(command, dtype=float)
    last = np.asarray(tau_J_d, dtype=float)
    if low_pass_freq < FRANKA_MAX_CUTOFF_FREQUENCY:
        a = low_pass_gain(1e-3, low_pass_freq)
        tau = a * tau + (1.0 - a) * last
    step = (1000.0 - 1e-3) * 1e-3
    out: np.ndarray = last + np.clip(tau - last, -step, step)
    return out


def external_torque(msg: Any) -> np.ndarray:
    """The torque the environment applies on the arm [N m] in Drake's convention, from a decoded status.

    ``joint_torque_external`` is libfranka's ``tau_ext_hat_filtered``, which Drake's
    ``lcmt_panda_status`` documents as negated w.r.t. Drake's convention: this is its negation.
    """
    out: np.ndarray = -np.asarray(msg.joint_torque_external, dtype=float)
    return out


_S = TypeVar("_S", bound=System)


class PandaExternalTorque(LeafSystem):
    """The status's external joint torque in Drake's convention [N m] (:func:`external_torque`), for "estimated".

    Input port ``lcmt_panda_status`` (the subscriber's message); output port ``external_torque`` (n).
    """

    def __init__(self, n: int = 7) -> None:
        super().__init__()
        self._n = n
        self._serializer = Serializer[lcmt_panda_status]()
        self._status = self.DeclareAbstractInputPort("lcmt_panda_status", self._serializer.CreateDefaultValue())
        self.DeclareVectorOutputPort("external_torque", n, self._calc)

    def _calc(self, context: Context, output: BasicVector) -> None:
        msg = lcmt_panda_status.decode(self._serializer.Serialize(self._status.EvalAbstract(context)))
        tau = external_torque(msg)
        value: Any = tau if tau.size == self._n else np.zeros(self._n)  # (the default message is empty)
        output.SetFromVector(value)


def add_named(builder: DiagramBuilder, name: str, system: _S) -> _S:
    """``builder.AddNamedSystem(name, system)``, typed as the system given."""
    builder.AddSystem(system)
    system.set_name(name)
    return system


def status_utime(data: bytes) -> tuple[int, int]:
    """``(utime, num_joints)`` of an encoded ``lcmt_panda_status`` (read in place, no decoding)."""
    utime, n = _HEADER.unpack_from(data, 8)
    return int(utime), int(n)


class PandaCommandGate(LeafSystem):
    """Holds the controller back until a status arrives, and publishes its command while the driver runs.

    Input ports: ``lcmt_panda_status`` (the subscriber's message), ``measured_state`` ``[q; v]``
    (2 x 7, from :class:`PandaStatusReceiver`), ``lcmt_panda_command`` (from
    :class:`PandaCommandSender`) and ``torque_sent`` (the controller's torque, 7). Output ports:
    ``estimated_state`` (the measured state once a status has arrived, ``[q_c; 0]`` before, so that
    a controller ticking in a Simulator keeps no torque of a state never measured) and
    ``link_status`` (:data:`LINK_STATUS_FIELDS`).

    Each tick (periodic at ``period``, or forced) first updates the watch: a new status is one whose
    ``utime`` differs from the last; its ``robot_mode`` is kept, and its ``joint_torque_desired`` is
    checked against :func:`franka_applied_torque` of the node's last commands after the previous
    status's. Then the publish sends the command stamped with the last status's ``utime`` if a
    status has arrived, its ``robot_mode`` is kMove and it is at most ``expire_sec`` old (node clock).
    Once it is older the gate stops for good (``status_stopped``): the driver would drop a command
    answering it.

    Args:
        lcm: the bus to publish on.
        command_channel: the channel of ``lcmt_panda_command``.
        period: the tick [s].
        expire_sec: the driver's ``--expire_sec`` [s]: how long the node answers the last status.
        q_equilibrium: the controller's ``q_c`` [rad], given as its state before the first status.
        low_pass_freq: the driver's ``--low_pass_freq`` [Hz], to recognise its ``tau_J_d``.
    """

    def __init__(
        self,
        lcm: DrakeLcmInterface,
        command_channel: str,
        period: float,
        expire_sec: float,
        q_equilibrium: np.ndarray,
        low_pass_freq: float = DRIVER_LOW_PASS_FREQ,
    ) -> None:
        super().__init__()
        n = PANDA_NUM_JOINTS
        self._lcm, self._channel = lcm, command_channel
        self._expire = float(expire_sec)
        self._low_pass_freq = float(low_pass_freq)
        self._tau_offset, self._mode_offset = _status_offsets(n)
        self._status_serializer = Serializer[lcmt_panda_status]()
        self._command_serializer = Serializer[lcmt_panda_command]()
        self._status_port = self.DeclareAbstractInputPort(
            "lcmt_panda_status", self._status_serializer.CreateDefaultValue()
        )
        self._state_port = self.DeclareVectorInputPort("measured_state", 2 * n)
        self._command_port = self.DeclareAbstractInputPort(
            "lcmt_panda_command", self._command_serializer.CreateDefaultValue()
        )
        self._torque_port = self.DeclareVectorInputPort("torque_sent", n)
        initial: Any = np.zeros(_GATE_SIZE)
        self._index = int(self.DeclareDiscreteState(initial))
        self._rest: Any = np.concatenate([q_equilibrium, np.zeros(n)])
        self.DeclareVectorOutputPort(
            "estimated_state",
            2 * n,
            self._calc_state,
            {self.xd_ticket(), self.input_port_ticket(self._state_port.get_index())},
        )
        self.DeclareVectorOutputPort("link_status", len(LINK_STATUS_FIELDS), self._calc_link, {self.xd_ticket()})
        # periodic: a command goes out every tick while commanding; forced (PandaLcmNode): one per new status
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._watch_periodic)
        self.DeclareForcedDiscreteUpdateEvent(self._watch_forced)
        self.DeclarePeriodicPublishEvent(period, 0.0, self._publish)
        self.DeclareForcedPublishEvent(self._publish)

    def _watch_periodic(self, context: Context, discrete_state: DiscreteValues) -> None:
        self._watch(context, discrete_state, every_tick=True)

    def _watch_forced(self, context: Context, discrete_state: DiscreteValues) -> None:
        self._watch(context, discrete_state, every_tick=False)

    def _watch(self, context: Context, discrete_state: DiscreteValues, *, every_tick: bool) -> None:
        s: Any = discrete_state.get_mutable_vector(self._index).get_mutable_value()
        n = PANDA_NUM_JOINTS
        now = context.get_time()
        if s[_SENT]:  # a command went out after the last watch: the controller's torque since then
            s[_HIST0 + n :] = s[_HIST0 : _GATE_SIZE - n].copy()
            s[_HIST0 : _HIST0 + n] = self._torque_port.Eval(context)
            s[_N_HISTORY] = min(s[_N_HISTORY] + 1.0, float(_HISTORY))
        data = self._status_serializer.Serialize(self._status_port.EvalAbstract(context))
        utime, count = _HEADER.unpack_from(data, 8)
        # the utime in two exact halves: a float64 holds integers exactly only below 2^53
        hi, lo = float(utime >> 32), float(utime & 0xFFFFFFFF)
        new = count == n and (s[_SEEN] == 0.0 or hi != s[_UTIME_HI] or lo != s[_UTIME_LO])
        if new:
            s[_SEEN], s[_UTIME_HI], s[_UTIME_LO], s[_UTIME], s[_T_LAST] = 1.0, hi, lo, float(utime), now
            s[_N_STATUS] += 1.0
            s[_MODE] = float(_MODE_FIELD.unpack_from(data, self._mode_offset)[0])
            tau_J_d = np.frombuffer(data, dtype=">f8", count=n, offset=self._tau_offset)
            if s[_HAS_PREV] and s[_N_HISTORY] > 0 and s[_MODE] == _KMOVE:
                prev = s[_PREV]
                history = s[_HIST0 : _HIST0 + int(s[_N_HISTORY]) * n].reshape(-1, n)
                fits = any(
                    np.max(np.abs(franka_applied_torque(c, prev, self._low_pass_freq) - tau_J_d)) <= _APPLIED_TOL
                    for c in history
                )
                s[_N_APPLIED if fits else _N_UNAPPLIED] += 1.0
            s[_PREV] = tau_J_d
            s[_HAS_PREV] = 1.0
        s[_AGE] = now - s[_T_LAST] if s[_SEEN] else 0.0
        if s[_SEEN] and s[_AGE] > self._expire:
            s[_STOPPED] = 1.0
        s[_COMMANDING] = 1.0 if s[_SEEN] and not s[_STOPPED] and s[_MODE] == _KMOVE else 0.0
        if not s[_COMMANDING]:
            s[_N_HISTORY] = 0.0
        s[_SENT] = 1.0 if s[_COMMANDING] and (every_tick or new) else 0.0
        s[_N_COMMAND] += s[_SENT]

    def _publish(self, context: Context) -> None:
        s: Any = context.get_discrete_state(self._index).value()
        if not s[_COMMANDING]:
            return
        data = bytearray(self._command_serializer.Serialize(self._command_port.EvalAbstract(context)))
        utime = (int(s[_UTIME_HI]) << 32) | int(s[_UTIME_LO])
        _UTIME_FIELD.pack_into(data, 8, utime)
        self._lcm.Publish(self._channel, bytes(data))

    def _calc_state(self, context: Context, output: BasicVector) -> None:
        s: Any = context.get_discrete_state(self._index).value()
        x: Any = self._state_port.Eval(context) if s[_SEEN] else self._rest
        output.SetFromVector(x)

    def _calc_link(self, context: Context, output: BasicVector) -> None:
        s: Any = context.get_discrete_state(self._index).value()
        output.SetFromVector(s[: len(LINK_STATUS_FIELDS)])


def node_controller(
    controller: ControllerConfig | None = None,
    *,
    period: float = 1e-3,
    low_pass_freq: float = DRIVER_LOW_PASS_FREQ,
    transport_delay: int = TRANSPORT_DELAY_TICKS,
) -> ControllerConfig:
    """The controller an LCM node for the Franka runs: ``controller`` at the node's period, within the robot's rules.

    Args:
        controller: the options asked for; None is the node's defaults: an energy tank of
            :data:`DEFAULT_ENERGY_TANK` (a config given is taken as it says: ``energy_tank=None``
            there is no tank).
        period: the node's control period [s].
        low_pass_freq: the driver's ``--low_pass_freq`` [Hz] (its default 30); 1000 or more: no filter.
        transport_delay: the ticks between a status and the tick its answer is applied at (the
            driver's 1; 2 where answers often come a tick late).

    Returns:
        ``controller`` with ``period`` set to the node's (where it had none), ``torque_rate_limit``
        set to :data:`FRANKA_TORQUE_RATE_LIMIT` (where it had none), and the robot's filter and
        delay for the sampled-loop check (``actuation_low_pass``, ``actuation_delay``); gravity
        compensation stays off (the Franka adds gravity itself in torque mode).

    Raises:
        InputError: gravity compensation asked for, another period than the node's, a rate limit
            above the Franka's.
    """
    period = V.positive_scalar(period, "period")
    if controller is None:
        controller = ControllerConfig(period=period, energy_tank=DEFAULT_ENERGY_TANK)
    if not isinstance(controller, ControllerConfig):
        raise InputError(f"controller: expected a ControllerConfig or None, got {type(controller).__name__}")
    if controller.gravity_compensation:
        raise InputError(
            "controller.gravity_compensation: expected False (in torque mode the Franka compensates gravity "
            "itself; the command excludes it), got True"
        )
    if controller.period is not None and controller.period != period:
        raise InputError(
            f"controller.period: expected None or the node's period {period:g} s (set the node's with "
            f"period=...), got {controller.period:g} s"
        )
    rate = FRANKA_TORQUE_RATE_LIMIT if controller.torque_rate_limit is None else controller.torque_rate_limit
    rate_arr = np.broadcast_to(np.asarray(rate, dtype=float), (PANDA_NUM_JOINTS,))
    if np.any(rate_arr > FRANKA_TORQUE_RATE_LIMIT):
        raise InputError(
            f"controller.torque_rate_limit: expected positive limits of at most {FRANKA_TORQUE_RATE_LIMIT} N m/s "
            f"(the Franka's), got {np.asarray(rate).tolist()}"
        )
    low_pass_freq = V.positive_scalar(low_pass_freq, "low_pass_freq")
    low_pass = None if low_pass_freq >= FRANKA_MAX_CUTOFF_FREQUENCY else low_pass_freq
    if isinstance(transport_delay, bool) or not isinstance(transport_delay, int) or transport_delay < 0:
        raise InputError(f"transport_delay: expected a whole number of ticks >= 0, got {transport_delay!r}")
    return controller.replace(
        period=period, torque_rate_limit=rate, actuation_low_pass=low_pass, actuation_delay=transport_delay
    )


def config_low_pass(config: ControllerConfig) -> float:
    """The driver's ``--low_pass_freq`` a node config stands for [Hz] (1000: none)."""
    lp = config.actuation_low_pass
    return FRANKA_MAX_CUTOFF_FREQUENCY if lp is None else float(lp)


@checked_keywords(config="controller")
def lcm_controller_diagram(
    mp: MultiPointCompliance,
    q_equilibrium: Any,
    lcm: DrakeLcmInterface,
    *,
    status_channel: str = PANDA_STATUS_CHANNEL,
    command_channel: str = PANDA_COMMAND_CHANNEL,
    period: float = 1e-3,
    expire_sec: float = DRIVER_EXPIRE_SEC,
    low_pass_freq: float = DRIVER_LOW_PASS_FREQ,
    transport_delay: int = TRANSPORT_DELAY_TICKS,
    controller: ControllerConfig | None = None,
) -> Diagram:
    """The multi-point controller as an LCM node for a Franka Panda on drake-franka-driver (torque mode).

    It subscribes to ``lcmt_panda_status`` on ``status_channel`` and decodes it with pydrake's
    :class:`PandaStatusReceiver` (``position_measured``, ``velocity_measured``), runs
    :class:`MultiPointComplianceController` in sampled mode at ``period`` without gravity
    compensation (the Franka adds gravity itself) and with the torque-rate limit of 1 N m per 1 ms
    tick (:data:`FRANKA_TORQUE_RATE_LIMIT`): :func:`node_controller` sets these on the config. It
    publishes ``lcmt_panda_command`` in torque mode
    (``PandaControlMode.kTorque``) through :class:`PandaCommandSender` on ``command_channel``, at
    ``period``, only after the first status, only while its ``robot_mode`` is kMove and only until the
    last status is ``expire_sec`` old (:class:`PandaCommandGate`). The sampled-loop check includes
    the driver's filter and transport delay (a :class:`~multipoint_ctrl.errors.SampledLoopWarning`
    where they make the loop diverge). Run it with :class:`PandaLcmNode` (one tick per status, as on the
    robot) or in a Simulator with an ``LcmInterfaceSystem`` on ``lcm``. Where ``mp`` holds
    :class:`~multipoint_ctrl.kinematics.contact_points.ContactPoints`, the status's measured joint
    torque (``joint_torque``, libfranka's ``tau_J``) feeds the controller's contact observer
    (``controller`` must then ask for ``gains="measured"`` and an energy tank).

    Args:
        mp: the Panda (7 joints, fingers locked: ``robots.load("panda")``) and its compliance points.
        q_equilibrium: ``q_c`` (7,) [rad].
        lcm: the LCM bus (``DrakeLcm()`` for the robot's network, ``DrakeLcm("memq://")`` in-process).
        status_channel: the channel of ``lcmt_panda_status``.
        command_channel: the channel of ``lcmt_panda_command``.
        period: the control period [s] (drake-franka-driver runs libfranka's 1 kHz loop).
        expire_sec: the driver's ``--expire_sec`` [s] (its default 0.1): once the last status is older,
            the driver would drop the answer, and the node stops publishing for good.
        low_pass_freq: the driver's ``--low_pass_freq`` [Hz] (its default 30; 1000: no filter).
        transport_delay: the ticks between a status and the tick its answer is applied at (:func:`node_controller`).
        controller: the controller's options (:class:`~multipoint_ctrl.control.config.ControllerConfig`);
            None is an energy tank of :data:`DEFAULT_ENERGY_TANK`. Its ``period`` is the node's (None,
            or the same), its ``torque_rate_limit`` at most 1000 N m/s (None: that), and
            ``gravity_compensation`` is refused (:func:`node_controller`).

    Returns:
        The Diagram. Exported output ports: ``status`` (the controller's :data:`STATUS_FIELDS`),
        ``link_status`` (:data:`LINK_STATUS_FIELDS`), ``actuation`` (the torque last computed [N m]).
        With ``controller.load="port"`` an exported input ``point_wrenches`` (the controller's: each
        point's world wrench, 6 per point); with ``"estimated"`` the controller reads the status's
        ``joint_torque_external`` (:class:`PandaExternalTorque`).
        Subsystems by name: ``panda_status_subscriber``, ``panda_status_receiver``,
        ``panda_command_gate``, ``multipoint_compliance_controller``, ``panda_command_sender``.

    Raises:
        InputError: an arm that is not 7 joints, gravity compensation asked for, a rate limit above
            the Franka's, a bad channel or period.
    """
    if not isinstance(mp, MultiPointCompliance):
        raise InputError(f"mp: expected a MultiPointCompliance, got {type(mp).__name__}")
    n = PANDA_NUM_JOINTS
    if mp.robot.nv != n:
        raise InputError(f"mp.robot: expected the Panda's {n} joints (fingers locked), got {mp.robot.nv}")
    for name, channel in (("status_channel", status_channel), ("command_channel", command_channel)):
        if not isinstance(channel, str) or not channel:
            raise InputError(f"{name}: expected a channel name, got {channel!r}")
    if status_channel == command_channel:
        raise InputError(f"command_channel: expected a channel other than the status's, got {command_channel!r}")
    period = V.positive_scalar(period, "period")
    expire_sec = V.positive_scalar(expire_sec, "expire_sec")
    config = node_controller(controller, period=period, low_pass_freq=low_pass_freq, transport_delay=transport_delay)
    ctrl = MultiPointComplianceController(mp, q_equilibrium, config)
    builder = DiagramBuilder()
    sub = add_named(
        builder,
        "panda_status_subscriber",
        LcmSubscriberSystem.Make(status_channel, lcmt_panda_status, lcm, use_cpp_serializer=True),
    )
    receiver = add_named(builder, "panda_status_receiver", PandaStatusReceiver(n))
    mux = add_named(builder, "measured_state", Multiplexer([n, n]))
    gate = add_named(
        builder,
        "panda_command_gate",
        PandaCommandGate(lcm, command_channel, period, expire_sec, ctrl.q_equilibrium, config_low_pass(config)),
    )
    add_named(builder, "multipoint_compliance_controller", ctrl)
    sender = add_named(builder, "panda_command_sender", PandaCommandSender(n, PandaControlMode.kTorque))
    builder.Connect(sub.get_output_port(), receiver.get_input_port())
    builder.Connect(sub.get_output_port(), gate.GetInputPort("lcmt_panda_status"))
    builder.Connect(receiver.get_position_measured_output_port(), mux.get_input_port(0))
    builder.Connect(receiver.get_velocity_measured_output_port(), mux.get_input_port(1))
    builder.Connect(mux.get_output_port(0), gate.GetInputPort("measured_state"))
    builder.Connect(gate.GetOutputPort("estimated_state"), ctrl.get_input_port_estimated_state())
    if config.load == "port":  # a wrench source of the user's (a force/torque sensor, a known payload)
        builder.ExportInput(ctrl.get_input_port_point_wrenches(), "point_wrenches")
    elif config.load == "estimated":  # libfranka's tau_ext_hat_filtered, in Drake's sign
        ext = add_named(builder, "panda_external_torque", PandaExternalTorque(n))
        builder.Connect(sub.get_output_port(), ext.get_input_port())
        builder.Connect(ext.get_output_port(), ctrl.get_input_port_external_torque())
    if ctrl.contact_sensors:  # the contact observer reads the robot's measured joint torque (tau_J)
        builder.Connect(receiver.get_torque_measured_output_port(), ctrl.get_input_port_measured_torque())
    builder.Connect(ctrl.get_output_port_actuation(), sender.get_torque_input_port())
    builder.Connect(sender.get_output_port(), gate.GetInputPort("lcmt_panda_command"))
    builder.Connect(ctrl.get_output_port_actuation(), gate.GetInputPort("torque_sent"))
    builder.ExportOutput(ctrl.get_output_port_status(), "status")
    builder.ExportOutput(gate.GetOutputPort("link_status"), "link_status")
    builder.ExportOutput(ctrl.get_output_port_actuation(), "actuation")
    diagram = builder.Build()
    diagram.set_name("panda_lcm_node")
    return diagram


class PandaLcmNode:
    """Runs :func:`lcm_controller_diagram`'s diagram paced by the driver: a tick per status received.

    On each new status it updates the subscriber, the gate's watch and the controller (forced
    events: the same code the Simulator runs periodically) and publishes the answer at once. When no
    status comes, :meth:`step` still runs the watch, which stops the commands once the last status is
    ``expire_sec`` old.

    Args:
        diagram: a diagram from :func:`lcm_controller_diagram`.
        lcm: the bus it was built on.
        status_channel: the channel of ``lcmt_panda_status`` (as given to the diagram).
        clock: the node's clock [s] (default ``time.monotonic``); :meth:`step` may be given the time.
    """

    def __init__(
        self,
        diagram: Diagram,
        lcm: DrakeLcmInterface,
        status_channel: str = PANDA_STATUS_CHANNEL,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.diagram, self.lcm, self.clock = diagram, lcm, clock
        self.context = diagram.CreateDefaultContext()
        self._sub: Any = diagram.GetSubsystemByName("panda_status_subscriber")
        gate: Any = diagram.GetSubsystemByName("panda_command_gate")
        ctrl: Any = diagram.GetSubsystemByName("multipoint_compliance_controller")
        self.gate: PandaCommandGate = gate
        self.controller: MultiPointComplianceController = ctrl
        self._sub_ctx = self._sub.GetMyMutableContextFromRoot(self.context)
        self._gate_ctx = gate.GetMyMutableContextFromRoot(self.context)
        self._ctrl_ctx = ctrl.GetMyMutableContextFromRoot(self.context)
        self._gate_next = self._gate_ctx.get_discrete_state().Clone()  # pre-allocated update buffer
        self._link_port = diagram.GetOutputPort("link_status")
        self._status_port = diagram.GetOutputPort("status")
        self.received = 0  # statuses delivered by the bus
        self.handled = 0  # of which answered (the latest of those waiting)
        lcm.Subscribe(status_channel, self._on_status)

    def _on_status(self, data: bytes) -> None:
        self.received += 1

    def step(self, now: float | None = None) -> bool:
        """Handle what arrived (no waiting): on a new status, tick and publish. Returns True on a tick.

        Args:
            now: the node's time [s]; default ``clock()``.
        """
        self.lcm.HandleSubscriptions(0)
        return self._step(self.clock() if now is None else now)

    def wait(self, timeout: float) -> bool:
        """Wait up to ``timeout`` [s] for a status, then :meth:`step`. Returns True on a tick."""
        if self.received == self.handled:
            self.lcm.HandleSubscriptions(max(0, int(math.ceil(timeout * 1e3))))
        return self.step()

    def _step(self, now: float) -> bool:
        ctx = self.context
        ctx.SetTime(now)
        new = self.received != self.handled
        if new:
            self.handled = self.received
            self._sub.CalcForcedUnrestrictedUpdate(self._sub_ctx, self._sub_ctx.get_mutable_state())
        self.gate.CalcForcedDiscreteVariableUpdate(self._gate_ctx, self._gate_next)
        self._gate_ctx.SetDiscreteState(self._gate_next)
        commanding = bool(self._gate_next.get_vector(0).GetAtIndex(_COMMANDING))
        if new and commanding:
            self.controller.force_tick(self._ctrl_ctx)
            self.gate.ForcedPublish(self._gate_ctx)
            return True
        return False

    def link_status(self) -> dict[str, float]:
        """The gate's ``link_status`` as ``{field: value}`` (:data:`LINK_STATUS_FIELDS`)."""
        value: Any = self._link_port.Eval(self.context)
        return dict(zip(LINK_STATUS_FIELDS, (float(x) for x in value), strict=True))

    def status(self) -> dict[str, float]:
        """The controller's ``status`` as ``{field: value}``."""
        value: Any = self._status_port.Eval(self.context)
        return status_dict(value)

    def torque(self) -> np.ndarray:
        """The torque last computed (7,) [N m] (the one the last command carried)."""
        value: Any = self.diagram.GetOutputPort("actuation").Eval(self.context)
        return np.array(value)


def make_lcm(url: str | None = None) -> DrakeLcm:
    """A ``DrakeLcm`` on ``url``: None is LCM's default (``$LCM_DEFAULT_URL`` or UDP multicast).

    ``"memq://"`` is an in-process bus.
    """
    return DrakeLcm() if url is None else DrakeLcm(url)


def wait_for_status(lcm: DrakeLcmInterface, channel: str, timeout: float) -> Any:
    """The first ``lcmt_panda_status`` that arrives on ``channel`` within ``timeout`` [s], decoded, or None.

    pydrake cannot remove a subscription: the handler left behind keeps one message at most and
    nothing once this returns.
    """
    got: list[bytes] = []
    active = [True]

    def keep(data: bytes) -> None:
        if active[0]:
            got[:] = [data]

    lcm.Subscribe(channel, keep)
    deadline = time.monotonic() + timeout
    try:
        while not got:
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            lcm.HandleSubscriptions(max(1, int(left * 1e3)))
    finally:
        active[0] = False
    return lcmt_panda_status.decode(got[-1])


def command_problems(msg: Any, now_utime: int | None = None, expire_sec: float | None = None) -> list[str]:
    """Why drake-franka-driver in torque mode would not apply a decoded ``lcmt_panda_command`` (empty: it would).

    It requires ``control_mode_expected == CONTROL_MODE_TORQUE``, no positions, no velocities and 7
    torques, and drops a command whose ``utime`` is more than ``expire_sec`` from its clock.

    Args:
        msg: the decoded message.
        now_utime: the receiver's clock [us], to check the age; None: not checked.
        expire_sec: the driver's ``--expire_sec`` [s] (default 0.1 there; 0.05 in its README).
    """
    out = []
    if msg.control_mode_expected != lcmt_panda_status.CONTROL_MODE_TORQUE:
        out.append(
            f"control_mode_expected {msg.control_mode_expected}, not torque ({lcmt_panda_status.CONTROL_MODE_TORQUE})"
        )
    if msg.num_joint_position != 0 or msg.num_joint_velocity != 0:
        out.append(f"{msg.num_joint_position} positions and {msg.num_joint_velocity} velocities, not none")
    if msg.num_joint_torque != PANDA_NUM_JOINTS or len(msg.joint_torque) != PANDA_NUM_JOINTS:
        out.append(f"{msg.num_joint_torque} torques, not {PANDA_NUM_JOINTS}")
    elif not all(math.isfinite(t) for t in msg.joint_torque):
        out.append("a torque that is not finite")
    if now_utime is not None and expire_sec is not None and abs(now_utime - msg.utime) > expire_sec * 1e6:
        out.append(f"utime {msg.utime} more than {expire_sec} s from {now_utime}")
    return out
