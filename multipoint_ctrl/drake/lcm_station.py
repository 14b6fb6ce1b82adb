"""A simulated Panda on the other end of the LCM bus, behaving like drake-franka-driver in torque mode.

:func:`simulated_panda_station` builds a Diagram of the Panda (a MultibodyPlant discrete at 1 ms,
fingers locked) driven by :class:`FrankaTorqueDriver`, which does each tick what
drake-franka-driver's ``PandaDriver::DoTorqueControl`` (franka-driver/franka_driver.cc) and
libfranka's ``ControlLoop<T>::spinControl`` (src/control_loop.cpp, 0.9-0.10) do:

1. The driver publishes ``lcmt_panda_status`` (``PublishRobotState``): position, velocity,
   ``joint_torque_desired`` (libfranka's ``tau_J_d``: the torque applied over the last tick, without
   gravity), ``joint_torque`` (``tau_J``: what the joints apply, gravity included),
   ``joint_torque_external`` (``tau_ext_hat_filtered``: ``-J^T F`` of the forces on the arm, negated
   w.r.t. Drake's convention as Drake's lcmt_panda_status says), ``robot_mode`` (kMove in the torque
   loop, kIdle in ``status_only``) and ``utime``, the driver's wall clock in microseconds
   (``utime_start`` + the simulation's time; ``control_mode`` is never filled: 0).
2. It takes the last command received (``HandleCommandMessage`` keeps it; the same command applies
   again each tick until another arrives). The answer to this tick's status has not arrived yet:
   what it applies answers the previous status (one tick of transport delay).
3. If that command's ``utime`` is more than ``expire_sec`` from the driver's clock it is dropped
   (for good: ``command_.reset()``) and the driver holds: ``-kd v`` (``DRIVER_DAMPING``), gravity
   being the robot's.
4. A command of the wrong mode or size throws (``DRAKE_THROW_UNLESS``), and so does a torque that
   is not finite (libfranka's ``lowpassFilter``, ``limitRate``, ``checkFinite``): the control loop
   ends, the driver exits and its status stops for good (``on_invalid="exit"``). The station then
   holds the arm with gravity and damping (the robot's own stop, simplified). ``on_invalid="hold"``
   drops such a command and holds instead, counting it.
5. libfranka filters the torque against ``tau_J_d`` (gain ``T / (T + 1/(2 pi fc))``, ``T`` its
   ``kDeltaT`` = 1 ms, ``fc`` the driver's ``--low_pass_freq``, 30 Hz; off at 1000 Hz,
   ``kMaxCutoffFrequency``), then limits its rate against ``tau_J_d`` to ``kMaxTorqueRate`` (1000 -
   1e-3 N m/s), and the robot applies it plus its gravity compensation over the next tick.

:func:`run_with_station` runs a :class:`~multipoint_ctrl.drake.lcm.PandaLcmNode` and a station in
lockstep on one in-process bus: each 1 ms the station publishes a status, the node answers it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from drake import lcmt_panda_command, lcmt_panda_status  # type: ignore[import-untyped]
from numpy.typing import ArrayLike
from pydrake.common.value import AbstractValue, Value
from pydrake.lcm import DrakeLcmInterface
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, ExternallyAppliedSpatialForce, MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable, ModelInstanceIndex
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import BasicVector, Context, Diagram, DiagramBuilder, DiscreteValues, LeafSystem
from pydrake.systems.lcm import LcmInterfaceSystem, LcmSubscriberSystem

from ..control.sampling import low_pass_gain
from ..core import validate as V
from ..errors import InputError
from ..kinematics import robots
from ..kinematics.robot_model import RobotModel
from .disturbance import Disturbance, DisturbanceSource
from .lcm import (
    DRIVER_LOW_PASS_FREQ,
    FRANKA_MAX_CUTOFF_FREQUENCY,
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
    "FRANKA_MAX_TORQUE_RATE",
    "EPOCH_UTIME",
]

#: drake-franka-driver's joint damping [N m s/rad] when it has no valid command
#: (``SetGainsForJointStiffnessErrorToTorque``'s ``kd``).
DRIVER_DAMPING = (37.5, 50.0, 37.5, 25.0, 5.0, 3.75, 2.5)
#: libfranka's ``kMaxTorqueRate`` (include/franka/rate_limiting.h) [N m/s]: 1000 - ``kLimitEps``.
FRANKA_MAX_TORQUE_RATE = 1000.0 - 1e-3
#: libfranka's ``kDeltaT`` [s]: the filter's and the rate limiter's sample time, whatever the tick.
_FRANKA_DELTA_T = 1e-3
#: A wall clock of 2024 in microseconds: the station's clock at t = 0 by default (the real one is epoch time).
EPOCH_UTIME = 1_717_171_717_000_000

# the driver's discrete state: tau_J_d (what was applied over the last tick), then flags and counters
_N = PANDA_NUM_JOINTS
_REPORTED = slice(0, _N)
_ALIVE, _DROPPED_UTIME, _HAS_DROPPED, _N_INVALID, _N_EXPIRED, _N_APPLIED = range(_N, _N + 6)
_STATE_SIZE = _N + 6


class FrankaTorqueDriver(LeafSystem):
    """drake-franka-driver's torque loop and libfranka's filter and rate limit, one tick per ``time_step``.

    Input ports: ``lcmt_panda_command`` (the subscriber's message, a Python ``lcmt_panda_command``) and
    ``state`` (the plant's). Output ports (joint order, 7): ``actuation`` (the plant's actuator order:
    the torque applied over the tick starting now plus gravity compensation), ``torque_commanded``
    (``tau_J_d``: the torque applied over the last tick, without gravity; the state, which each tick
    updates), ``torque_measured`` (``tau_J``: the torque applied now plus gravity compensation) and
    ``alive`` (1 while the driver's loop runs, 0 once it ended). The steps are the module docstring's.

    Args:
        plant: the finalized plant (its gravity is the compensation).
        joint_map: the Panda's joints in the plant.
        time_step: the tick [s] (the robot's 1 ms).
        expire_sec: a command whose ``utime`` is more than this from the driver's clock is dropped [s].
        damping: the joint damping applied without a valid command [N m s/rad] (7,).
        low_pass_freq: libfranka's filter cutoff [Hz] (the driver's ``--low_pass_freq``); 1000 or more: off.
        on_invalid: ``"exit"`` (the driver's: the loop ends, the status stops) or ``"hold"`` (dropped, counted).
        control_mode: ``"torque"`` or ``"status_only"`` (the driver reads the robot and applies nothing).
        utime_start: the driver's clock at simulation time 0 [us].
    """

    def __init__(
        self,
        plant: MultibodyPlant,
        joint_map: JointMap,
        *,
        time_step: float,
        expire_sec: float,
        damping: ArrayLike,
        low_pass_freq: float = DRIVER_LOW_PASS_FREQ,
        on_invalid: str = "exit",
        control_mode: str = "torque",
        utime_start: int = EPOCH_UTIME,
    ) -> None:
        super().__init__()
        n = PANDA_NUM_JOINTS
        self._plant, self._map = plant, joint_map
        self._scratch = plant.CreateDefaultContext()  # gravity at the input state (this system's own)
        self.time_step = V.positive_scalar(time_step, "time_step")
        self.expire_sec = V.positive_scalar(expire_sec, "expire_sec")
        # franka_driver.cc DoMain: static_cast<uint32_t>(FLAGS_expire_sec * 1e6)
        self.expire_usec = int(self.expire_sec * 1e6)
        self._kd = V.vector(damping, "damping", n).copy()
        self.low_pass_freq = V.positive_scalar(low_pass_freq, "low_pass_freq")
        self.filtered = self.low_pass_freq < FRANKA_MAX_CUTOFF_FREQUENCY
        self._alpha = low_pass_gain(_FRANKA_DELTA_T, self.low_pass_freq) if self.filtered else 1.0
        self._max_step = FRANKA_MAX_TORQUE_RATE * _FRANKA_DELTA_T
        if on_invalid not in ("exit", "hold"):
            raise InputError(f"on_invalid: expected 'exit' or 'hold', got {on_invalid!r}")
        if control_mode not in ("torque", "status_only"):
            raise InputError(f"control_mode: expected 'torque' or 'status_only', got {control_mode!r}")
        self.on_invalid, self.control_mode = on_invalid, control_mode
        if isinstance(utime_start, bool) or not isinstance(utime_start, int | np.integer) or utime_start < 0:
            raise InputError(f"utime_start: expected a whole number of microseconds >= 0, got {utime_start!r}")
        self.utime_start = int(utime_start)
        self._msg_port = self.DeclareAbstractInputPort("lcmt_panda_command", AbstractValue.Make(lcmt_panda_command()))
        self._state_port = self.DeclareVectorInputPort("state", joint_map.n_state)
        initial: Any = np.zeros(_STATE_SIZE)
        initial[_ALIVE] = 1.0
        self._index = int(self.DeclareDiscreteState(initial))
        self.DeclarePeriodicDiscreteUpdateEvent(self.time_step, 0.0, self._tick)
        xd = {self.xd_ticket()}
        self.DeclareVectorOutputPort("actuation", joint_map.n_actuation, self._calc_actuation)
        self.DeclareVectorOutputPort("torque_commanded", n, self._calc_commanded, xd)
        self.DeclareVectorOutputPort("torque_measured", n, self._calc_measured)
        self.DeclareVectorOutputPort("alive", 1, self._calc_alive, xd)

    # ------------------------------------------------------------------ the clock
    def utime(self, t: float) -> int:
        """The driver's clock [us] at simulation time ``t`` [s] (epoch-sized: an int, exact)."""
        return self.utime_start + int(round(t * 1e6))

    # ------------------------------------------------------------------ one tick
    def _decide(self, context: Context) -> tuple[np.ndarray, str]:
        """``(torque, what)``: the torque applied over the tick starting now, and what the driver did.

        The torque is in joint order, without gravity; ``what`` is ``"applied"``, ``"held"``,
        ``"expired"``, ``"invalid"``, ``"stopped"`` (its loop ended) or ``"idle"`` (``status_only``).

        The command is the subscriber's message now: the last that arrived before this tick, the
        answer to the previous status (one tick of transport delay).
        """
        old = context.get_discrete_state(self._index).value()
        tau_J_d = np.array(old[_REPORTED])
        x: Any = self._state_port.Eval(context)
        v = np.asarray(x)[self._map.v_index]
        if not old[_ALIVE]:
            return -self._kd * v, "stopped"
        if self.control_mode == "status_only":
            return np.zeros(PANDA_NUM_JOINTS), "idle"
        msg: Any = self._msg_port.Eval(context)
        now = self.utime(context.get_time())
        received = not (msg.utime == 0 and msg.num_joint_torque == 0)  # the subscriber's default: nothing yet
        dropped = bool(old[_HAS_DROPPED]) and int(old[_DROPPED_UTIME]) == int(msg.utime)
        what, tau = "held", None
        if received and not dropped:
            if abs(now - int(msg.utime)) > self.expire_usec:  # franka_driver.cc DoTorqueControl
                what = "expired"
            elif command_problems(msg):  # DRAKE_THROW_UNLESS, or libfranka's checks of finite values
                if self.on_invalid == "exit":
                    return -self._kd * v, "invalid"
                what = "invalid"
            else:
                tau, what = np.array(msg.joint_torque, dtype=float), "applied"
        if tau is None:
            tau = -self._kd * v  # gravity compensation (the robot's) and damping
        if self.filtered:  # control_loop.cpp spinControl: lowpassFilter against tau_J_d, then limitRate
            tau = self._alpha * tau + (1.0 - self._alpha) * tau_J_d
        out: np.ndarray = tau_J_d + np.clip(tau - tau_J_d, -self._max_step, self._max_step)
        return out, what

    def _tick(self, context: Context, discrete_state: DiscreteValues) -> None:
        s: Any = discrete_state.get_mutable_vector(self._index).get_mutable_value()
        tau, what = self._decide(context)
        s[_REPORTED] = tau if what not in ("stopped", "idle") else 0.0
        if what == "expired":  # command_.reset(): dropped for good
            msg: Any = self._msg_port.Eval(context)
            s[_HAS_DROPPED], s[_DROPPED_UTIME] = 1.0, float(msg.utime)
            s[_N_EXPIRED] += 1.0
        elif what == "invalid":
            s[_N_INVALID] += 1.0
            if self.on_invalid == "exit":
                s[_ALIVE], s[_REPORTED] = 0.0, 0.0
        elif what == "applied":
            s[_N_APPLIED] += 1.0

    # ------------------------------------------------------------------ outputs
    def _joint_torque(self, context: Context) -> np.ndarray:
        x: Any = self._state_port.Eval(context)
        self._plant.SetPositionsAndVelocities(self._scratch, x)
        g: Any = self._plant.CalcGravityGeneralizedForces(self._scratch)
        nq = self._plant.num_positions()
        compensation = -np.asarray(g)[self._map.v_index - nq]
        tau, what = self._decide(context)
        if what in ("stopped", "idle"):  # the robot stopped, or idle: it holds the arm
            tau = -self._kd * np.asarray(x)[self._map.v_index]
        out: np.ndarray = tau + compensation
        return out

    def counts(self, context: Context) -> dict[str, int]:
        """What the driver did with the commands so far: ``applied``, ``expired``, ``invalid`` ticks, and ``alive``."""
        s = context.get_discrete_state(self._index).value()
        return {
            "applied": int(s[_N_APPLIED]),
            "expired": int(s[_N_EXPIRED]),
            "invalid": int(s[_N_INVALID]),
            "alive": int(s[_ALIVE]),
        }

    def _calc_actuation(self, context: Context, output: BasicVector) -> None:
        u: Any = self._joint_torque(context)[self._map.u_index]
        output.SetFromVector(u)

    def _calc_commanded(self, context: Context, output: BasicVector) -> None:
        reported: Any = np.asarray(context.get_discrete_state(self._index).value()[_REPORTED])
        output.SetFromVector(reported)

    def _calc_measured(self, context: Context, output: BasicVector) -> None:
        tau: Any = self._joint_torque(context)
        output.SetFromVector(tau)

    def _calc_alive(self, context: Context, output: BasicVector) -> None:
        output.SetAtIndex(0, context.get_discrete_state(self._index).value()[_ALIVE])


class PandaStatusPublisher(LeafSystem):
    """Publishes ``lcmt_panda_status`` every tick while the driver's loop runs (``PublishRobotState``).

    Input ports: ``state`` (the plant's), ``torque_commanded``, ``torque_measured``, ``torque_external``
    (joint order, 7; the external torque in Drake's convention, ``J^T F``) and ``alive``.

    Args:
        lcm: the bus.
        channel: the status channel.
        joint_map: the Panda's joints in the plant.
        driver: the driver (its clock and its mode).
    """

    def __init__(self, lcm: DrakeLcmInterface, channel: str, joint_map: JointMap, driver: FrankaTorqueDriver) -> None:
        super().__init__()
        n = PANDA_NUM_JOINTS
        self._lcm, self._channel, self._map, self._driver = lcm, channel, joint_map, driver
        self._robot_mode = lcmt_panda_status.kMove if driver.control_mode == "torque" else lcmt_panda_status.kIdle
        self._state_port = self.DeclareVectorInputPort("state", joint_map.n_state)
        self._ports = [self.DeclareVectorInputPort(name, n) for name in ("torque_commanded", "torque_measured")]
        self._external_port = self.DeclareVectorInputPort("torque_external", n)
        self._alive_port = self.DeclareVectorInputPort("alive", 1)
        self.DeclarePeriodicPublishEvent(driver.time_step, 0.0, self._publish)
        self.DeclareForcedPublishEvent(self._publish)

    def _publish(self, context: Context) -> None:
        alive: Any = self._alive_port.Eval(context)
        if not alive[0]:
            return
        x: Any = np.asarray(self._state_port.Eval(context))
        n = PANDA_NUM_JOINTS
        msg = lcmt_panda_status()
        msg.utime = self._driver.utime(context.get_time())
        msg.num_joints = n
        zeros = [0.0] * n
        msg.joint_position = x[self._map.q_index].tolist()
        msg.joint_velocity = x[self._map.v_index].tolist()
        msg.joint_position_desired = msg.joint_position  # libfranka's q_d in torque control: the measured
        msg.joint_velocity_desired = zeros
        msg.joint_acceleration_desired = zeros
        commanded: Any = self._ports[0].Eval(context)
        measured: Any = self._ports[1].Eval(context)
        external: Any = self._external_port.Eval(context)
        msg.joint_torque_desired = np.asarray(commanded).tolist()
        msg.joint_torque = np.asarray(measured).tolist()
        # tau_ext_hat_filtered: negated w.r.t. Drake's convention (lcmt_panda_status.lcm)
        msg.joint_torque_external = (-np.asarray(external)).tolist()
        msg.control_command_success_rate = 1.0
        msg.robot_mode = self._robot_mode
        msg.robot_utime = int(round(context.get_time() * 1e3)) * 1000  # state.time.toMSec() * 1000
        self._lcm.Publish(self._channel, msg.encode())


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
    low_pass_freq: float = DRIVER_LOW_PASS_FREQ,
    on_invalid: str = "exit",
    control_mode: str = "torque",
    utime_start: int = EPOCH_UTIME,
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
        low_pass_freq: the driver's ``--low_pass_freq`` [Hz] (default 30, the driver's); 1000: no filter.
        on_invalid: ``"exit"`` (an invalid command ends the driver's loop and its status, as the
            driver's throw does) or ``"hold"`` (dropped, counted: the arm held).
        control_mode: ``"torque"`` or ``"status_only"`` (the driver's ``--control_mode``).
        utime_start: the driver's clock at t = 0 [us] (default an epoch time, as the wall clock).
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

    add_named(builder, "lcm_interface", LcmInterfaceSystem(lcm))
    sub = add_named(
        builder, "panda_command_subscriber", LcmSubscriberSystem.Make(command_channel, lcmt_panda_command, lcm)
    )
    driver = add_named(
        builder,
        "franka_torque_driver",
        FrankaTorqueDriver(
            plant,
            jm,
            time_step=time_step,
            expire_sec=expire_sec,
            damping=damping,
            low_pass_freq=low_pass_freq,
            on_invalid=on_invalid,
            control_mode=control_mode,
            utime_start=utime_start,
        ),
    )
    external = add_named(builder, "external_torque", ExternalTorque(plant, jm))
    publisher = add_named(builder, "panda_status_publisher", PandaStatusPublisher(lcm, status_channel, jm, driver))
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
    builder.Connect(plant.get_state_output_port(), publisher.GetInputPort("state"))
    for name in ("torque_commanded", "torque_measured", "alive"):
        builder.Connect(driver.GetOutputPort(name), publisher.GetInputPort(name))
    builder.Connect(external.GetOutputPort("torque_external"), publisher.GetInputPort("torque_external"))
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
        driver: the driver's :meth:`FrankaTorqueDriver.counts` at the end.
    """

    t: np.ndarray
    q: np.ndarray
    commands: list[tuple[float, int, np.ndarray]] = field(default_factory=list)
    status_utimes: list[int] = field(default_factory=list)
    problems: list[list[str]] = field(default_factory=list)
    link_status: dict[str, float] = field(default_factory=dict)
    status: dict[str, float] = field(default_factory=dict)
    stopped_at: float | None = None
    driver: dict[str, int] = field(default_factory=dict)


def run_with_station(
    node: PandaLcmNode,
    station: PandaStation,
    duration: float,
    *,
    status_stops_at: float | None = None,
    status_channel: str = PANDA_STATUS_CHANNEL,
    command_channel: str = PANDA_COMMAND_CHANNEL,
    on_tick: Callable[[float, np.ndarray, int], None] | None = None,
) -> LcmRun:
    """Run the node and the station in lockstep for ``duration`` [s] on the node's bus (in-process).

    Each station tick publishes a status; the node answers it before the next tick, which applies
    the answer. From ``status_stops_at`` [s] the station is no longer stepped (a driver that stopped),
    and the node keeps stepping on its clock.

    ``on_tick(t, q, commands)``, where given, is called at each station tick while the station runs,
    before the node's answer: the time [s], the arm's joint positions [rad] and how many commands
    arrived before ``t`` (a caller prints its progress from it as the run goes).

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
        problems.append(command_problems(msg, station.driver.utime(clock[0]), station.driver.expire_sec))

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
            if on_tick is not None:
                on_tick(t, q_log[-1], len(commands))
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
        station.driver.counts(station.driver.GetMyContextFromRoot(ctx)),
    )
