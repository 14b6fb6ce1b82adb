"""A simulated drake-iiwa-driver for tests and demos: manipulation's station behind Drake's own iiwa LCM systems.

:func:`simulated_iiwa_driver` is the robot's side built from Drake's own systems: manipulation's
station (``hardware=False``, examples/iiwa_station.scenario.yaml: the iiwa, a WSG, a table, a
brick) behind ``IiwaCommandReceiver`` and ``IiwaStatusSender``, with drake-iiwa-driver's command
expiry (torque-only mode: a command older than 0.05 s is dropped and the arm held by the driver's
PD gains). :func:`run_with_driver` steps it and a node in turn. Needs the ``[station]`` extra.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError

__all__ = [
    "simulated_iiwa_driver",
    "IiwaDriverSim",
    "run_with_driver",
    "push_on",
    "SCENARIO",
    "TORQUE_ONLY_KP",
    "TORQUE_ONLY_KD",
    "WSG_WIDTH",
    "WSG_FORCE",
]

#: The scenario of the simulated station.
SCENARIO = Path(__file__).resolve().parents[2] / "examples" / "iiwa_station.scenario.yaml"
#: drake-iiwa-driver's holding gains after a command expires (kTorqueOnlyKp [N m/rad], kTorqueOnlyKd [N m s/rad]).
TORQUE_ONLY_KP = np.array([1000.0, 1000, 1000, 500, 500, 500, 500])
TORQUE_ONLY_KD = np.array([50.0, 50, 50, 50, 35, 35, 35])
#: The WSG's opening [m] and force limit [N] where nothing else commands it.
WSG_WIDTH, WSG_FORCE = 0.05, 40.0


@dataclass
class IiwaDriverSim:
    """The simulated driver: its Diagram, Simulator, plant, and what it saw."""

    diagram: Any
    simulator: Any
    plant: Any
    period: float
    expired_at: list[float] = field(default_factory=list)

    def q(self) -> np.ndarray:
        """The iiwa's joint angles [rad]."""
        ctx = self.plant.GetMyContextFromRoot(self.simulator.get_context())
        return np.array(self.plant.GetPositions(ctx, self.plant.GetModelInstanceByName("iiwa")))

    def positions(self, instance: str) -> np.ndarray:
        """The positions of a model instance of the station's plant."""
        ctx = self.plant.GetMyContextFromRoot(self.simulator.get_context())
        return np.array(self.plant.GetPositions(ctx, self.plant.GetModelInstanceByName(instance)))


def _expiry_system(mode: str, period: float, n: int = 7) -> Any:
    """drake-iiwa-driver's command expiry (torque-only): the commanded torque, or a PD hold once it is stale."""
    from pydrake.systems.framework import BasicVector, LeafSystem

    from .lcm_iiwa import COMMAND_EXPIRE

    class CommandExpiry(LeafSystem):
        def __init__(self) -> None:
            super().__init__()
            self._torque = self.DeclareVectorInputPort("commanded_torque", n)
            self._time = self.DeclareVectorInputPort("command_time", 1)
            self._state = self.DeclareVectorInputPort("state", 2 * n)
            # [last command time, its receipt time, expired (0/1), seen (0/1), q_hold (n)]
            self._index = self.DeclareDiscreteState(4 + n)
            self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
            self.DeclareVectorOutputPort("torque", n, self._calc, {self.xd_ticket(), self.all_input_ports_ticket()})
            self.expired_at: list[float] = []

        def _update(self, context: Any, discrete: Any) -> None:
            s: Any = discrete.get_mutable_vector(self._index).get_mutable_value()
            t_cmd: Any = self._time.Eval(context)
            t_cmd = t_cmd[0]
            now = context.get_time()
            if s[3] == 0.0 or t_cmd != s[0]:
                if t_cmd != 0.0 or s[3]:
                    s[0], s[1], s[3] = t_cmd, now, 1.0
                    s[2] = 0.0
            if mode == "torque_only" and s[3] and not s[2] and now - s[1] > COMMAND_EXPIRE:
                s[2] = 1.0
                x: Any = self._state.Eval(context)
                s[4:] = x[:n]
                self.expired_at.append(now)

        def _calc(self, context: Any, output: BasicVector) -> None:
            s: Any = context.get_discrete_state(self._index).value()
            u: Any = np.zeros(n)
            if s[2]:
                x: Any = self._state.Eval(context)
                u = -TORQUE_ONLY_KP * (x[:n] - s[4:]) - TORQUE_ONLY_KD * x[n:]
            elif s[3]:
                u = self._torque.Eval(context)
            output.SetFromVector(u)

    return CommandExpiry()


def simulated_iiwa_driver(
    lcm: Any,
    *,
    control_mode: str = "torque_only",
    push: Callable[[Any], list[Any]] | None = None,
    status_channel: str = "IIWA_STATUS",
    command_channel: str = "IIWA_COMMAND",
    wsg_over_lcm: bool = False,
) -> IiwaDriverSim:
    """The iiwa's driver simulated on ``lcm``: the station behind Drake's IiwaCommandReceiver and IiwaStatusSender.

    Args:
        lcm: the bus (the node's).
        control_mode: ``"torque_only"`` (status every 1 ms) or ``"position_and_torque"`` (5 ms).
        push: ``plant -> [ExternallyAppliedSpatialForce]``, the forces on the arm (fixed for the run), or None.
        status_channel: the channel it publishes ``lcmt_iiwa_status`` on.
        command_channel: the channel it reads ``lcmt_iiwa_command`` from.
        wsg_over_lcm: also drive the WSG over ``lcm`` (Drake's ``SchunkWsgCommandReceiver`` on
            ``SCHUNK_WSG_COMMAND``, ``SchunkWsgStatusSender`` on ``SCHUNK_WSG_STATUS`` every 50 ms), as
            manipulation's LCM interface (``hardware=True``) expects: it waits for both statuses when it
            starts. Before a command arrives the WSG is held at the opening the other case holds it at.
            False: the WSG is held open at that opening and nothing of it is on the bus.
    """
    from drake import (  # type: ignore[import-untyped]
        lcmt_iiwa_command,
        lcmt_iiwa_status,
        lcmt_schunk_wsg_command,
        lcmt_schunk_wsg_status,
    )
    from manipulation.station import LoadScenario, MakeHardwareStation
    from pydrake.manipulation import (
        IiwaCommandReceiver,
        IiwaStatusSender,
        SchunkWsgCommandReceiver,
        SchunkWsgStatusSender,
    )
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.lcm import LcmPublisherSystem, LcmSubscriberSystem
    from pydrake.systems.primitives import ConstantVectorSource

    from .lcm_iiwa import CONTROL_MODES
    from .models import use_bundled_drake_models

    if control_mode not in CONTROL_MODES:
        raise InputError(f"control_mode: expected one of {', '.join(CONTROL_MODES)}, got {control_mode!r}")
    mode, period = CONTROL_MODES[control_mode]
    text = SCENARIO.read_text().replace("control_mode: torque_only", f"control_mode: {control_mode}")
    builder: Any = DiagramBuilder()  # Any: pydrake's stubs type AddNamedSystem's result as System
    station = builder.AddNamedSystem(
        "station", MakeHardwareStation(LoadScenario(data=text), parser_preload_callback=use_bundled_drake_models)
    )
    plant = station.GetSubsystemByName("plant")
    sub = builder.AddNamedSystem(
        "command_subscriber", LcmSubscriberSystem.Make(command_channel, lcmt_iiwa_command, lcm, use_cpp_serializer=True)
    )
    receiver = builder.AddNamedSystem("command_receiver", IiwaCommandReceiver(7, mode))
    expiry = builder.AddNamedSystem("command_expiry", _expiry_system(control_mode, period))
    sender = builder.AddNamedSystem("status_sender", IiwaStatusSender(7))
    pub = builder.AddNamedSystem(
        "status_publisher",
        LcmPublisherSystem.Make(status_channel, lcmt_iiwa_status, lcm, publish_period=period, use_cpp_serializer=True),
    )
    builder.Connect(sub.get_output_port(), receiver.get_message_input_port())
    builder.Connect(station.GetOutputPort("iiwa.position_measured"), receiver.get_position_measured_input_port())
    builder.Connect(receiver.get_commanded_torque_output_port(), expiry.get_input_port(0))
    builder.Connect(receiver.get_time_output_port(), expiry.get_input_port(1))
    builder.Connect(station.GetOutputPort("iiwa.state_estimated"), expiry.get_input_port(2))
    builder.Connect(expiry.get_output_port(), station.GetInputPort("iiwa.torque"))
    if control_mode == "position_and_torque":
        builder.Connect(receiver.get_commanded_position_output_port(), station.GetInputPort("iiwa.position"))
    for port, name in (
        (sender.get_position_commanded_input_port(), "iiwa.position_commanded"),
        (sender.get_position_measured_input_port(), "iiwa.position_measured"),
        (sender.get_velocity_estimated_input_port(), "iiwa.velocity_estimated"),
        (sender.get_torque_commanded_input_port(), "iiwa.torque_commanded"),
        (sender.get_torque_measured_input_port(), "iiwa.torque_measured"),
        (sender.get_torque_external_input_port(), "iiwa.torque_external"),
    ):
        builder.Connect(station.GetOutputPort(name), port)
    builder.Connect(sender.get_output_port(), pub.get_input_port())
    if wsg_over_lcm:
        wsg_sub = builder.AddNamedSystem(
            "wsg_command_subscriber",
            LcmSubscriberSystem.Make("SCHUNK_WSG_COMMAND", lcmt_schunk_wsg_command, lcm, use_cpp_serializer=True),
        )
        wsg_receiver = builder.AddNamedSystem("wsg_command_receiver", SchunkWsgCommandReceiver(WSG_WIDTH, WSG_FORCE))
        wsg_sender = builder.AddNamedSystem("wsg_status_sender", SchunkWsgStatusSender())
        wsg_pub = builder.AddNamedSystem(
            "wsg_status_publisher",
            LcmPublisherSystem.Make(
                "SCHUNK_WSG_STATUS", lcmt_schunk_wsg_status, lcm, publish_period=0.05, use_cpp_serializer=True
            ),
        )
        builder.Connect(wsg_sub.get_output_port(), wsg_receiver.GetInputPort("command_message"))
        builder.Connect(wsg_receiver.GetOutputPort("position"), station.GetInputPort("wsg.position"))
        builder.Connect(wsg_receiver.GetOutputPort("force_limit"), station.GetInputPort("wsg.force_limit"))
        builder.Connect(station.GetOutputPort("wsg.state_measured"), wsg_sender.get_input_port(0))
        builder.Connect(station.GetOutputPort("wsg.force_measured"), wsg_sender.get_input_port(1))
        builder.Connect(wsg_sender.get_output_port(), wsg_pub.get_input_port())
    else:
        width_m: Any = np.array([WSG_WIDTH])
        limit_n: Any = np.array([WSG_FORCE])
        width = builder.AddSystem(ConstantVectorSource(width_m))
        limit = builder.AddSystem(ConstantVectorSource(limit_n))
        builder.Connect(width.get_output_port(), station.GetInputPort("wsg.position"))
        builder.Connect(limit.get_output_port(), station.GetInputPort("wsg.force_limit"))
    builder.ExportInput(station.GetInputPort("applied_spatial_force"), "push")
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    diagram.GetInputPort("push").FixValue(context, [] if push is None else push(plant))
    driver = IiwaDriverSim(diagram, simulator, plant, period)
    driver.expired_at = expiry.expired_at
    return driver


def run_with_driver(
    node: Any,
    driver: IiwaDriverSim,
    duration: float,
    *,
    node_stops_at: float | None = None,
    on_tick: Callable[[float, np.ndarray, int], None] | None = None,
) -> dict[str, Any]:
    """Step the simulated driver and the node in turn, a driver period at a time, for ``duration`` [s] (simulated).

    The node's clock is the simulated time. From ``node_stops_at`` the node is no longer stepped (a crashed node).
    ``on_tick(t, q, commands)``, where given, is called after each step: the time [s], the driver's joint
    angles [rad] and the node's commands so far (a caller prints its progress from it as the run goes).
    Returns the driver's joint angles per step and the node's counts.
    """
    t, qs, ts = 0.0, [], []
    steps = int(round(duration / driver.period))
    for k in range(1, steps + 1):
        t = k * driver.period
        driver.simulator.AdvanceTo(t)
        if node_stops_at is None or t < node_stops_at:
            node.step(now=t)
        node.lcm.HandleSubscriptions(0)  # deliver the command to the driver's subscriber
        ts.append(t)
        qs.append(driver.q())
        if on_tick is not None:
            on_tick(t, qs[-1], node.commands)
    return {"t": np.array(ts), "q": np.array(qs), "statuses": node.statuses, "commands": node.commands}


def push_on(frame: str, offset: Any, force: Any) -> Callable[[Any], list[Any]]:
    """A push for :func:`simulated_iiwa_driver`: ``force`` [N] (world) at ``offset`` [m] in the body ``frame``."""
    from pydrake.multibody.math import SpatialForce
    from pydrake.multibody.plant import ExternallyAppliedSpatialForce

    def forces(plant: Any) -> list[Any]:
        f = ExternallyAppliedSpatialForce()
        f.body_index = plant.GetBodyByName(frame).index()
        p: Any = np.asarray(offset, dtype=float)  # Any: pydrake's stubs match no numpy array
        zero: Any = np.zeros(3)
        push: Any = np.asarray(force, dtype=float)
        f.p_BoBq_B = p
        f.F_Bq_W = SpatialForce(zero, push)
        return [f]

    return forces
