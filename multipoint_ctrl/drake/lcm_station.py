"""A simulated Panda on the other end of the LCM bus, behaving like drake-franka-driver in torque mode.

:func:`simulated_panda_station` builds a Diagram of the Panda (a MultibodyPlant discrete at 1 ms,
fingers locked) that receives ``lcmt_panda_command`` and applies the commanded torque plus its own
gravity compensation (as the Franka does in torque mode), and publishes ``lcmt_panda_status``
through pydrake's ``PandaStatusSender`` every tick: position, velocity, the commanded torque
(``joint_torque_desired``, without gravity, as libfranka's ``tau_J_d``), the measured torque
(``joint_torque``: everything the joints apply, gravity included, as ``tau_J``) and the external
torque (``joint_torque_external``: ``J^T F`` of the forces applied to the arm). Its clock is the
simulation's, in microseconds (``utime``).

Like drake-franka-driver, it applies a command only if it is in torque mode with 7 torques and
neither positions nor velocities, and only while its ``utime`` is at most ``expire_sec`` from the
station's clock; otherwise, and before any command, it applies gravity compensation and the
driver's joint damping alone. (The driver throws on a command of the wrong mode or size and the
robot stops; the station counts such commands and holds the arm the same way.)

:func:`run_with_station` runs a :class:`~multipoint_ctrl.drake.lcm.PandaLcmNode` and a station in
lockstep on one in-process bus: each 1 ms the station publishes a status, the node answers it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from drake import lcmt_panda_command, lcmt_panda_status  # type: ignore[import-untyped]
from numpy.typing import ArrayLike
from pydrake.common.value import AbstractValue, Value
from pydrake.lcm import DrakeLcmInterface
from pydrake.manipulation import PandaStatusSender
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, ExternallyAppliedSpatialForce, MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable, ModelInstanceIndex
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import BasicVector, Context, Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.lcm import LcmInterfaceSystem, LcmPublisherSystem, LcmSubscriberSystem
from pydrake.systems.primitives import Demultiplexer, MatrixGain

from ..core import validate as V
from ..errors import InputError
from ..kinematics import robots
from ..kinematics.robot_model import RobotModel
from .disturbance import Disturbance, DisturbanceSource
from .lcm import (
    PANDA_COMMAND_CHANNEL,
    PANDA_NUM_JOINTS,
    PANDA_STATUS_CHANNEL,
    PandaLcmNode,
    add_named,
    command_problems,
)
from .plant import JointMap, add_arm_plant

__all__ = [
    "simulated_panda_station",
    "PandaStation",
    "FrankaTorqueDriver",
    "ExternalTorque",
    "run_with_station",
    "LcmRun",
    "DRIVER_DAMPING",
]

#: drake-franka-driver's joint damping [N m s/rad] when it has no valid command (torque mode).
DRIVER_DAMPING = (37.5, 50.0, 37.5, 25.0, 5.0, 3.75, 2.5)


class FrankaTorqueDriver(LeafSystem):
    """The torque a Franka on drake-franka-driver applies: the valid command plus gravity compensation.

    Input ports: ``lcmt_panda_command`` (the decoded message, a Python ``lcmt_panda_command``) and
    ``state`` (the plant's). Output ports (joint order, 7): ``actuation`` (the plant's actuator
    order), ``torque_commanded`` (the command applied, zero when none is) and ``torque_measured``
    (what the joints apply, gravity compensation included).

    Args:
        plant: the finalized plant (its gravity is the compensation).
        joint_map: the Panda's joints in the plant.
        expire_sec: a command whose ``utime`` is more than this from the station's clock is dropped [s].
        damping: the joint damping applied without a valid command [N m s/rad] (7,).
    """

    def __init__(self, plant: MultibodyPlant, joint_map: JointMap, expire_sec: float, damping: ArrayLike) -> None:
        super().__init__()
        n = PANDA_NUM_JOINTS
        self._plant, self._map = plant, joint_map
        self._scratch = plant.CreateDefaultContext()  # gravity at the input state (this system's own)
        self.expire_sec = V.positive_scalar(expire_sec, "expire_sec")
        self._kd = V.vector(damping, "damping", n).copy()
        self._msg_port = self.DeclareAbstractInputPort("lcmt_panda_command", AbstractValue.Make(lcmt_panda_command()))
        self._state_port = self.DeclareVectorInputPort("state", joint_map.n_state)
        self.DeclareVectorOutputPort("actuation", joint_map.n_actuation, self._calc_actuation)
        self.DeclareVectorOutputPort("torque_commanded", n, self._calc_commanded)
        self.DeclareVectorOutputPort("torque_measured", n, self._calc_measured)

    def applied(self, context: Context) -> tuple[np.ndarray, bool]:
        """``(command, valid)``: the torque command applied now (joint order) and whether it is one."""
        msg: Any = self._msg_port.Eval(context)
        now_utime = int(round(context.get_time() * 1e6))
        if msg.utime == 0 and msg.num_joint_torque == 0:  # nothing received yet
            return np.zeros(PANDA_NUM_JOINTS), False
        if command_problems(msg, now_utime, self.expire_sec):
            return np.zeros(PANDA_NUM_JOINTS), False
        return np.array(msg.joint_torque, dtype=float), True

    def _joint_torque(self, context: Context) -> np.ndarray:
        x: Any = self._state_port.Eval(context)
        jm = self._map
        self._plant.SetPositionsAndVelocities(self._scratch, x)
        g: Any = self._plant.CalcGravityGeneralizedForces(self._scratch)
        nq = self._plant.num_positions()
        compensation = -np.asarray(g)[jm.v_index - nq]
        tau, valid = self.applied(context)
        if not valid:
            tau = -self._kd * np.asarray(x)[jm.v_index]
        out: np.ndarray = tau + compensation
        return out

    def _calc_actuation(self, context: Context, output: BasicVector) -> None:
        u: Any = self._joint_torque(context)[self._map.u_index]
        output.SetFromVector(u)

    def _calc_commanded(self, context: Context, output: BasicVector) -> None:
        tau: Any = self.applied(context)[0]
        output.SetFromVector(tau)

    def _calc_measured(self, context: Context, output: BasicVector) -> None:
        tau: Any = self._joint_torque(context)
        output.SetFromVector(tau)


class ExternalTorque(LeafSystem):
    """Passes the forces applied to the arm on to the plant and reports their joint torque ``J^T F``.

    Input port ``applied_spatial_force`` (a list of ``ExternallyAppliedSpatialForce``, none when
    unconnected); output ports ``spatial_forces`` (the same list) and ``torque_external`` (7, joint
    order) [N m].
    """

    def __init__(self, plant: MultibodyPlant, joint_map: JointMap) -> None:
        super().__init__()
        self._plant, self._map = plant, joint_map
        self._scratch = plant.CreateDefaultContext()
        model = Value[list[ExternallyAppliedSpatialForce]]()
        self._forces_port = self.DeclareAbstractInputPort("applied_spatial_force", model)
        self._state_port = self.DeclareVectorInputPort("state", joint_map.n_state)
        calc: Any = self._calc_forces  # Any: pydrake's stubs type a calc as (object, object)
        self.DeclareAbstractOutputPort("spatial_forces", model.Clone, calc)
        self.DeclareVectorOutputPort("torque_external", PANDA_NUM_JOINTS, self._calc_torque)

    def _forces(self, context: Context) -> list[Any]:
        if not self._forces_port.HasValue(context):
            return []
        forces: Any = self._forces_port.Eval(context)
        return list(forces)

    def _calc_forces(self, context: Context, output: AbstractValue) -> None:
        output.set_value(self._forces(context))

    def _calc_torque(self, context: Context, output: BasicVector) -> None:
        plant, ctx = self._plant, self._scratch
        x: Any = self._state_port.Eval(context)
        plant.SetPositionsAndVelocities(ctx, x)
        tau = np.zeros(plant.num_velocities())
        world = plant.world_frame()
        for f in self._forces(context):
            frame = plant.get_body(f.body_index).body_frame()
            J: Any = plant.CalcJacobianSpatialVelocity(ctx, JacobianWrtVariable.kV, frame, f.p_BoBq_B, world, world)
            tau += np.asarray(J).T @ np.asarray(f.F_Bq_W.get_coeffs())
        nq = plant.num_positions()
        value: Any = tau[self._map.v_index - nq]
        output.SetFromVector(value)


@dataclass(eq=False)
class PandaStation:
    """Handles into a simulated station.

    Attributes:
        diagram: the Diagram (exports ``applied_spatial_force`` when built without a disturbance).
        plant: the Panda's MultibodyPlant (discrete).
        instance: its model instance.
        joint_map: the Panda's joints in the plant.
        driver: the :class:`FrankaTorqueDriver`.
        q0: the initial configuration [rad].
    """

    diagram: Diagram
    plant: MultibodyPlant
    instance: ModelInstanceIndex
    joint_map: JointMap
    driver: FrankaTorqueDriver
    q0: np.ndarray

    def set_state(self, root_context: Context, q: ArrayLike, v: ArrayLike | None = None) -> None:
        """Set the arm's joint positions [rad] and velocities [rad/s] (joint order) in a diagram context."""
        jm = self.joint_map
        ctx = self.plant.GetMyMutableContextFromRoot(root_context)
        x: Any = np.array(self.plant.GetPositionsAndVelocities(ctx))
        x[jm.q_index] = V.vector(q, "q", PANDA_NUM_JOINTS)
        x[jm.v_index] = 0.0 if v is None else V.vector(v, "v", PANDA_NUM_JOINTS)
        self.plant.SetPositionsAndVelocities(ctx, x)

    def q(self, root_context: Context) -> np.ndarray:
        """The arm's joint positions [rad] (joint order)."""
        x = np.asarray(self.plant.GetPositionsAndVelocities(self.plant.GetMyContextFromRoot(root_context)))
        out: np.ndarray = x[self.joint_map.q_index].copy()
        return out


def simulated_panda_station(
    lcm: DrakeLcmInterface,
    robot: RobotModel | None = None,
    *,
    q0: ArrayLike | None = None,
    status_channel: str = PANDA_STATUS_CHANNEL,
    command_channel: str = PANDA_COMMAND_CHANNEL,
    time_step: float = 1e-3,
    expire_sec: float = 0.1,
    disturbance: Disturbance | None = None,
    damping: ArrayLike = DRIVER_DAMPING,
) -> PandaStation:
    """A simulated Panda that speaks drake-franka-driver's LCM in torque mode (module docstring).

    Args:
        lcm: the bus (``DrakeLcm("memq://")`` in-process).
        robot: the Panda (default ``robots.load("panda")``).
        q0: the initial configuration [rad] (default the ready pose).
        status_channel: where ``lcmt_panda_status`` goes.
        command_channel: where ``lcmt_panda_command`` comes from.
        time_step: the plant's step and the status period [s] (libfranka: 1 ms).
        expire_sec: the age [s] beyond which a command is dropped (drake-franka-driver's default 0.1).
        disturbance: a force on the arm (a :class:`Disturbance`); None exports the input
            ``applied_spatial_force`` instead.
        damping: the joint damping [N m s/rad] applied without a valid command.

    Returns:
        The diagram and handles into it (:class:`PandaStation`).
    """
    robot = robots.load("panda") if robot is None else robot
    if robot.nv != PANDA_NUM_JOINTS:
        raise InputError(f"robot: expected the Panda's {PANDA_NUM_JOINTS} joints, got {robot.nv}")
    time_step = V.positive_scalar(time_step, "time_step")
    q0_arr = robots.PANDA_Q_READY.copy() if q0 is None else robot.check_q(q0, "q0").copy()
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, time_step)
    instance = add_arm_plant(plant, robot, visuals=False)  # undamped, as in simulate() (one notice for both)
    plant.Finalize()
    jm = JointMap.from_plant(plant, robot)
    n = PANDA_NUM_JOINTS

    add_named(builder, "lcm_interface", LcmInterfaceSystem(lcm))
    sub = add_named(
        builder, "panda_command_subscriber", LcmSubscriberSystem.Make(command_channel, lcmt_panda_command, lcm)
    )
    driver = add_named(builder, "franka_torque_driver", FrankaTorqueDriver(plant, jm, expire_sec, damping))
    external = add_named(builder, "external_torque", ExternalTorque(plant, jm))
    builder.Connect(sub.get_output_port(), driver.GetInputPort("lcmt_panda_command"))
    builder.Connect(plant.get_state_output_port(), driver.GetInputPort("state"))
    builder.Connect(plant.get_state_output_port(), external.GetInputPort("state"))
    builder.Connect(driver.GetOutputPort("actuation"), plant.get_actuation_input_port())
    builder.Connect(external.GetOutputPort("spatial_forces"), plant.get_applied_spatial_force_input_port())
    if disturbance is not None:
        source = add_named(builder, "disturbance", DisturbanceSource(plant, disturbance, instance))
        builder.Connect(source.get_output_port_spatial_forces(), external.GetInputPort("applied_spatial_force"))
    else:
        builder.ExportInput(external.GetInputPort("applied_spatial_force"), "applied_spatial_force")

    # [q; v] of the plant in joint order, for PandaStatusSender
    select: Any = np.zeros((2 * n, jm.n_state))  # Any: pydrake's stubs match no numpy array
    select[np.arange(2 * n), np.concatenate([jm.q_index, jm.v_index])] = 1.0
    gain = add_named(builder, "joint_state", MatrixGain(select))
    split = add_named(builder, "joint_state_split", Demultiplexer([n, n]))
    sender = add_named(builder, "panda_status_sender", PandaStatusSender(n))
    publisher = add_named(
        builder,
        "panda_status_publisher",
        LcmPublisherSystem.Make(status_channel, lcmt_panda_status, lcm, time_step, use_cpp_serializer=True),
    )
    builder.Connect(plant.get_state_output_port(), gain.get_input_port())
    builder.Connect(gain.get_output_port(), split.get_input_port())
    builder.Connect(split.get_output_port(0), sender.get_position_measured_input_port())
    builder.Connect(split.get_output_port(1), sender.get_velocity_measured_input_port())
    builder.Connect(driver.GetOutputPort("torque_commanded"), sender.get_torque_commanded_input_port())
    builder.Connect(driver.GetOutputPort("torque_measured"), sender.get_torque_measured_input_port())
    builder.Connect(external.GetOutputPort("torque_external"), sender.get_torque_external_input_port())
    builder.Connect(sender.get_output_port(), publisher.get_input_port())
    diagram = builder.Build()
    diagram.set_name("simulated_panda_station")
    return PandaStation(diagram, plant, instance, jm, driver, q0_arr)


@dataclass
class LcmRun:
    """What a lockstep run of node and station recorded (every array per station tick, joint order).

    Attributes:
        t: the station's times [s] (a status published at each).
        q: the arm's joint positions [rad].
        commands: per command seen on the bus: ``(t received, utime, torques (7,))``.
        status_utimes: the ``utime`` of every status the station published [us].
        problems: per command, the reasons drake-franka-driver would not apply it (empty: none).
        link_status: the node's :data:`~multipoint_ctrl.drake.lcm.LINK_STATUS_FIELDS` at the end.
        status: the controller's status at the end.
        stopped_at: the first time the node had stopped commanding after status stopped, or None.
    """

    t: np.ndarray
    q: np.ndarray
    commands: list[tuple[float, int, np.ndarray]] = field(default_factory=list)
    status_utimes: list[int] = field(default_factory=list)
    problems: list[list[str]] = field(default_factory=list)
    link_status: dict[str, float] = field(default_factory=dict)
    status: dict[str, float] = field(default_factory=dict)
    stopped_at: float | None = None


def run_with_station(
    node: PandaLcmNode,
    station: PandaStation,
    duration: float,
    *,
    status_stops_at: float | None = None,
    status_channel: str = PANDA_STATUS_CHANNEL,
    command_channel: str = PANDA_COMMAND_CHANNEL,
) -> LcmRun:
    """Run the node and the station in lockstep for ``duration`` [s] on the node's bus (in-process).

    Each station tick publishes a status; the node answers it before the next tick, which applies
    the answer. From ``status_stops_at`` [s] the station is no longer stepped (a driver that stopped),
    and the node keeps stepping on its clock.

    Returns:
        The record (:class:`LcmRun`).
    """
    duration = V.positive_scalar(duration, "duration")
    dt = float(station.plant.time_step())
    lcm = node.lcm
    commands: list[tuple[float, int, np.ndarray]] = []
    problems: list[list[str]] = []
    utimes: list[int] = []
    clock = [0.0]
    active = [True]  # pydrake cannot remove a subscription: these handlers go quiet after the run

    def on_command(data: bytes) -> None:
        if not active[0]:
            return
        msg = lcmt_panda_command.decode(data)
        commands.append((clock[0], int(msg.utime), np.array(msg.joint_torque, dtype=float)))
        problems.append(command_problems(msg, int(round(clock[0] * 1e6)), station.driver.expire_sec))

    def on_status(data: bytes) -> None:
        if active[0]:
            utimes.append(int(lcmt_panda_status.decode(data).utime))

    lcm.Subscribe(command_channel, on_command)
    lcm.Subscribe(status_channel, on_status)
    sim = Simulator(station.diagram)
    ctx = sim.get_mutable_context()
    station.set_state(ctx, station.q0)
    sim.Initialize()  # publishes the status at t = 0
    steps = int(math.floor(duration / dt + 1e-9))
    t_log, q_log = [], []
    stopped_at = None
    for k in range(steps + 1):
        t = k * dt
        running = status_stops_at is None or t < status_stops_at
        if running and k > 0:
            sim.AdvanceTo(t)
        clock[0] = t
        if running:
            t_log.append(t)
            q_log.append(station.q(ctx))
        node.step(now=t)
        lcm.HandleSubscriptions(0)  # the answer is seen (and recorded) at the time it was sent
        if not running and stopped_at is None and not node.link_status()["commanding"]:
            stopped_at = t
    lcm.HandleSubscriptions(0)
    active[0] = False
    return LcmRun(
        np.array(t_log),
        np.array(q_log),
        commands,
        utimes,
        problems,
        node.link_status(),
        node.status(),
        stopped_at,
    )
