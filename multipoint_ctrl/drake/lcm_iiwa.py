"""The controller as an LCM node for a KUKA iiwa on drake-iiwa-driver: status in, command out (``lcmt_iiwa_*``).

:func:`iiwa_controller_diagram` wires Drake's own systems in one Diagram::

    LcmSubscriberSystem(lcmt_iiwa_status) -> IiwaStatusReceiver -> [q; v] -> MultiPointComplianceController
        -> IiwaCommandSender(torque; position = position_measured; time = time_measured) -> LcmPublisherSystem

and :class:`IiwaLcmNode` runs it paced by the driver: one command per status, published at once,
its ``utime`` the status's (``time_measured``).

What drake-iiwa-driver (``kuka-driver/kuka_driver.cc``) does, which the node follows:

* **Modes.** ``--torque_only`` runs KUKA's FRI at 1 ms with zero joint impedance: the torque is all
  there is (and gravity, which KUKA compensates: the command excludes it). Without it, FRI runs at
  5 ms in KUKA's joint impedance (stiffness 1000, 1000, 1000, 500, 500, 500, 500 N m/rad, damping
  1.0) and the torque is an overlay: the node commands the measured position, so that the spring
  adds no force where the arm rests (see :mod:`multipoint_ctrl.drake.station`).
* **Start guard.** A command that arrives within ``--start_command_guard`` (0.25 s) of the driver's
  first status makes it throw and exit: the node waits :data:`START_COMMAND_GUARD` plus a margin of
  status time before its first command.
* **Expiry.** In torque-only mode the driver drops a command :data:`COMMAND_EXPIRE` (its
  ``--command_expire``, 0.05 s) after its receipt and holds the arm with its own PD gains; in
  position_and_torque mode the last command stays applied. The node stops commanding for good when
  status stops for ``status_timeout`` (default 20 ticks).
* **External torque.** ``joint_torque_external`` (KUKA's estimate) is read (:meth:`IiwaLcmNode.external_torque`);
  the driver stops when it exceeds ``--ext_trq_limit`` (60 N m scaled by 1, 1, 1, 0.5, 0.2, 0.2, 0.1:
  :data:`EXTERNAL_TORQUE_LIMIT`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from drake import lcmt_iiwa_command, lcmt_iiwa_status  # type: ignore[import-untyped]
from pydrake.lcm import DrakeLcmInterface
from pydrake.manipulation import IiwaCommandSender, IiwaControlMode, IiwaStatusReceiver
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.lcm import LcmPublisherSystem, LcmSubscriberSystem
from pydrake.systems.primitives import Multiplexer

from ..control.config import ControllerConfig
from ..core import validate as V
from ..errors import InputError
from ..kinematics.multipoint import MultiPointCompliance
from .controller import MultiPointComplianceController
from .lcm import add_named
from .station import driver_controller

__all__ = [
    "iiwa_controller_diagram",
    "IiwaLcmNode",
    "IIWA_STATUS_CHANNEL",
    "IIWA_COMMAND_CHANNEL",
    "IIWA_NUM_JOINTS",
    "CONTROL_MODES",
    "COMMAND_EXPIRE",
    "START_COMMAND_GUARD",
    "EXTERNAL_TORQUE_LIMIT",
    "STATUS_TIMEOUT_TICKS",
]

IIWA_STATUS_CHANNEL = "IIWA_STATUS"  #: drake-iiwa-driver's ``--lcm_status_channel``
IIWA_COMMAND_CHANNEL = "IIWA_COMMAND"  #: drake-iiwa-driver's ``--lcm_command_channel``
IIWA_NUM_JOINTS = 7
#: The driver's modes: their Drake control mode and the FRI period [s].
CONTROL_MODES: dict[str, tuple[IiwaControlMode, float]] = {
    "torque_only": (IiwaControlMode.kTorqueOnly, 1e-3),
    "position_and_torque": (IiwaControlMode.kPositionAndTorque, 5e-3),
}
COMMAND_EXPIRE = 0.05  #: drake-iiwa-driver's ``--command_expire`` [s] (torque-only mode)
START_COMMAND_GUARD = 0.25  #: drake-iiwa-driver's ``--start_command_guard`` [s]
#: drake-iiwa-driver's ``--ext_trq_limit`` (60 N m) times its per-joint scale [N m].
EXTERNAL_TORQUE_LIMIT = 60.0 * np.array([1.0, 1.0, 1.0, 0.5, 0.2, 0.2, 0.1])
#: Missed status ticks after which the node stops commanding.
STATUS_TIMEOUT_TICKS = 20

_NAMES = ("iiwa_status_subscriber", "iiwa_status_receiver", "iiwa_command_sender", "iiwa_command_publisher")


def iiwa_controller_diagram(
    mp: MultiPointCompliance,
    q_equilibrium: Any,
    lcm: DrakeLcmInterface,
    *,
    control_mode: str = "torque_only",
    controller: ControllerConfig | None = None,
    status_channel: str = IIWA_STATUS_CHANNEL,
    command_channel: str = IIWA_COMMAND_CHANNEL,
) -> Diagram:
    """The multi-point controller as an LCM node for drake-iiwa-driver.

    Args:
        mp: the iiwa (``robots.load("iiwa14")``, 7 joints in the driver's order) and its points.
        q_equilibrium: ``q_c`` (7,) [rad].
        lcm: the bus (``DrakeLcm()`` for the robot's network, ``DrakeLcm("memq://")`` in-process).
        control_mode: ``"torque_only"`` (1 ms) or ``"position_and_torque"`` (5 ms): the driver's.
        controller: the controller's options (a ``ControllerConfig``); its period defaults to the
            mode's; gravity compensation is refused (KUKA compensates gravity).
        status_channel: the channel of ``lcmt_iiwa_status``.
        command_channel: the channel of ``lcmt_iiwa_command``.

    Returns:
        The Diagram; subsystems by name: ``iiwa_status_subscriber``, ``iiwa_status_receiver``,
        ``multipoint_compliance_controller``, ``iiwa_command_sender``, ``iiwa_command_publisher``;
        exported output ports ``actuation`` (the torque [N m]), ``status`` (the controller's) and
        ``torque_external`` (the status's ``joint_torque_external`` [N m]). With
        ``controller.load="port"`` an exported input ``point_wrenches`` (6 per point); with
        ``"estimated"`` the controller reads ``joint_torque_external`` as the external joint torque.

    Raises:
        InputError: an arm that is not 7 joints, an unknown mode, gravity compensation, bad channels.
    """
    if not isinstance(mp, MultiPointCompliance):
        raise InputError(f"mp: expected a MultiPointCompliance, got {type(mp).__name__}")
    n = IIWA_NUM_JOINTS
    if mp.robot.nv != n:
        raise InputError(f"mp.robot: expected the iiwa's {n} joints, got {mp.robot.nv} ({mp.robot.name!r})")
    if control_mode not in CONTROL_MODES:
        raise InputError(f"control_mode: expected one of {', '.join(CONTROL_MODES)}, got {control_mode!r}")
    for name, channel in (("status_channel", status_channel), ("command_channel", command_channel)):
        if not isinstance(channel, str) or not channel:
            raise InputError(f"{name}: expected a channel name, got {channel!r}")
    if status_channel == command_channel:
        raise InputError(f"command_channel: expected a channel other than the status's, got {command_channel!r}")
    mode, period = CONTROL_MODES[control_mode]
    ctrl = MultiPointComplianceController(mp, q_equilibrium, driver_controller(controller, period=period))

    builder = DiagramBuilder()
    sub = add_named(
        builder, _NAMES[0], LcmSubscriberSystem.Make(status_channel, lcmt_iiwa_status, lcm, use_cpp_serializer=True)
    )
    receiver = add_named(builder, _NAMES[1], IiwaStatusReceiver(n))
    mux = add_named(builder, "measured_state", Multiplexer([n, n]))
    add_named(builder, "multipoint_compliance_controller", ctrl)
    sender = add_named(builder, _NAMES[2], IiwaCommandSender(n, mode))
    pub = add_named(
        builder,
        _NAMES[3],
        LcmPublisherSystem.Make(command_channel, lcmt_iiwa_command, lcm, publish_period=0.0, use_cpp_serializer=True),
    )
    builder.Connect(sub.get_output_port(), receiver.get_input_port())
    builder.Connect(receiver.get_position_measured_output_port(), mux.get_input_port(0))
    builder.Connect(receiver.get_velocity_estimated_output_port(), mux.get_input_port(1))
    builder.Connect(mux.get_output_port(0), ctrl.get_input_port_estimated_state())
    builder.Connect(ctrl.get_output_port_actuation(), sender.get_torque_input_port())
    if control_mode == "position_and_torque":
        builder.Connect(receiver.get_position_measured_output_port(), sender.get_position_input_port())
    builder.Connect(receiver.get_time_measured_output_port(), sender.get_time_input_port())
    builder.Connect(sender.get_output_port(), pub.get_input_port())
    if ctrl.config.load == "port":  # a wrench source of the user's (a force/torque sensor, a known payload)
        builder.ExportInput(ctrl.get_input_port_point_wrenches(), "point_wrenches")
    elif ctrl.config.load == "estimated":  # KUKA's estimate, as Drake's IiwaStatusSender writes it (Drake's sign)
        builder.Connect(receiver.get_torque_external_output_port(), ctrl.get_input_port_external_torque())
    builder.ExportOutput(ctrl.get_output_port_actuation(), "actuation")
    builder.ExportOutput(ctrl.get_output_port_status(), "status")
    builder.ExportOutput(receiver.get_torque_external_output_port(), "torque_external")
    builder.ExportOutput(receiver.get_time_measured_output_port(), "time_measured")
    diagram = builder.Build()
    diagram.set_name("iiwa_lcm_node")
    return diagram


class IiwaLcmNode:
    """Runs :func:`iiwa_controller_diagram`'s diagram paced by the driver: one command per new status.

    A status is new when its ``utime`` differs from the last. The first command goes out once the
    statuses span ``start_guard`` [s] (status time); after that each new status is answered at once
    (the controller's forced tick, then the publisher's forced publish). When no new status comes
    for ``status_timeout`` [s] (the node's clock) the node stops for good (:attr:`status_lost`).

    Args:
        diagram: a diagram from :func:`iiwa_controller_diagram`.
        lcm: the bus it was built on.
        status_channel: the channel of ``lcmt_iiwa_status`` (as given to the diagram).
        period: the driver's period [s] (sets the default ``status_timeout``).
        start_guard: status time before the first command [s]; default
            ``START_COMMAND_GUARD + 0.05``.
        status_timeout: the longest wait for a new status [s]; default ``STATUS_TIMEOUT_TICKS * period``.
        clock: the node's clock [s] (default ``time.monotonic``).
    """

    def __init__(
        self,
        diagram: Diagram,
        lcm: DrakeLcmInterface,
        status_channel: str = IIWA_STATUS_CHANNEL,
        *,
        period: float = 1e-3,
        start_guard: float | None = None,
        status_timeout: float | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.diagram, self.lcm, self.clock = diagram, lcm, clock
        period = V.positive_scalar(period, "period")
        self.start_guard = START_COMMAND_GUARD + 0.05 if start_guard is None else float(start_guard)
        if not math.isfinite(self.start_guard) or self.start_guard < 0:
            raise InputError(f"start_guard: expected a non-negative time [s], got {start_guard!r}")
        self.status_timeout = (
            STATUS_TIMEOUT_TICKS * period
            if status_timeout is None
            else V.positive_scalar(status_timeout, "status_timeout")
        )
        self.context = diagram.CreateDefaultContext()
        sub: Any = diagram.GetSubsystemByName(_NAMES[0])
        pub: Any = diagram.GetSubsystemByName(_NAMES[3])
        ctrl: Any = diagram.GetSubsystemByName("multipoint_compliance_controller")
        self._sub, self._pub, self.controller = sub, pub, ctrl
        self._sub_ctx = sub.GetMyMutableContextFromRoot(self.context)
        self._pub_ctx = pub.GetMyContextFromRoot(self.context)
        self._ctrl_ctx = ctrl.GetMyMutableContextFromRoot(self.context)
        self._time_port = diagram.GetOutputPort("time_measured")
        self.statuses = 0  # new statuses handled
        self.commands = 0  # commands published
        self.status_lost = False
        self._first: float | None = None  # status time of the first status [s]
        self._last_utime: float | None = None
        self._last_new = 0.0  # node clock at the last new status
        self._received = 0
        self._handled = 0
        lcm.Subscribe(status_channel, self._on_status)

    def _on_status(self, data: bytes) -> None:
        self._received += 1

    @property
    def commanding(self) -> bool:
        """Whether commands are going out (past the start guard, status not lost)."""
        return self._first is not None and not self.status_lost and self._started

    @property
    def _started(self) -> bool:
        return (
            self._first is not None
            and self._last_utime is not None
            and self._last_utime - self._first >= self.start_guard
        )

    def step(self, now: float | None = None) -> bool:
        """Handle what arrived (no waiting): on a new status, tick and publish. Returns True when it published."""
        self.lcm.HandleSubscriptions(0)
        now = self.clock() if now is None else now
        if self.status_lost:
            return False
        if self._received == self._handled:
            if self._first is not None and now - self._last_new > self.status_timeout:
                self.status_lost = True
            return False
        self._handled = self._received
        self._sub.CalcForcedUnrestrictedUpdate(self._sub_ctx, self._sub_ctx.get_mutable_state())
        t_status = float(np.asarray(self._time_port.Eval(self.context))[0])
        if self._last_utime is not None and t_status == self._last_utime:
            return False  # the same status again
        self._last_utime, self._last_new = t_status, now
        self.statuses += 1
        if self._first is None:
            self._first = t_status
        if not self._started:
            return False
        if self.controller.period is not None:
            self.controller.force_tick(self._ctrl_ctx)
        self._pub.ForcedPublish(self._pub_ctx)
        self.commands += 1
        return True

    def torque(self) -> np.ndarray:
        """The torque of the last command (7,) [N m]."""
        return np.array(self.diagram.GetOutputPort("actuation").Eval(self.context))

    def external_torque(self) -> np.ndarray:
        """The last status's ``joint_torque_external`` (7,) [N m] (KUKA's estimate)."""
        return np.array(self.diagram.GetOutputPort("torque_external").Eval(self.context))

    def external_torque_margin(self) -> float:
        """The smallest share of the driver's external-torque limit left, over the joints (1: none used; < 0: over)."""
        return float(np.min(1.0 - np.abs(self.external_torque()) / EXTERNAL_TORQUE_LIMIT))
