"""The LCM node and the simulated station on one in-process bus (drake/lcm.py, drake/lcm_station.py).

Hold under gravity, a 10 N push against the same controller in the direct simulation, 1 kHz
commands that answer their statuses, the rate limit in the messages, the loss of status, and the
message fields against Drake's lcmt_panda_* definitions.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from drake import lcmt_panda_command, lcmt_panda_status
from pydrake.common.value import AbstractValue
from pydrake.lcm import DrakeLcm
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

import multipoint_ctrl as mpc
from multipoint_ctrl import ControllerConfig
from multipoint_ctrl.drake import Disturbance, Step, simulate
from multipoint_ctrl.drake.lcm import (
    FRANKA_TORQUE_RATE_LIMIT,
    PandaLcmNode,
    command_problems,
    external_torque,
    franka_applied_torque,
    lcm_controller_diagram,
    node_controller,
    status_utime,
)
from multipoint_ctrl.drake.lcm_station import DRIVER_DAMPING, EPOCH_UTIME, run_with_station, simulated_panda_station
from multipoint_ctrl.errors import InputError
from multipoint_ctrl.kinematics.robots import PANDA_Q_READY

DAMPING = 2.0
HAND_OFFSET = (0.0, 0.0, 0.1)
PUSH = (10.0, 0.0, 0.0)  # [N], world x, on the hand point
T_PUSH, T_STOP, DURATION = 2.0, 2.6, 2.7  # [s]: hold for 2 s, push, the station stops publishing


@pytest.fixture(scope="module")
def panda_mp(panda):
    hand = mpc.CompliancePoint("hand", "panda_hand", HAND_OFFSET, "spatial", [0.002] * 3 + [0.05] * 3)
    return mpc.MultiPointCompliance(panda, [hand], null_compliance=0.1)


def hand_position(mp, q):
    robot = mp.robot
    with mp.lock:
        robot.update(q)
        R, p = robot.frame_pose(robot.frame_id("panda_hand"))
        return np.asarray(p) + np.asarray(R) @ np.array(HAND_OFFSET)


def push():
    return Disturbance("panda_hand", offset=HAND_OFFSET, force=PUSH, profile=Step(T_PUSH))


class Bus:
    """Every message on the bus, decoded, with the station's time it was seen at."""

    def __init__(self, lcm):
        self.status, self.raw_status, self.command = [], [], []
        lcm.Subscribe(
            "PANDA_STATUS", lambda b: (self.raw_status.append(b), self.status.append(lcmt_panda_status.decode(b)))
        )
        lcm.Subscribe("PANDA_COMMAND", lambda b: self.command.append(lcmt_panda_command.decode(b)))


@pytest.fixture(scope="module")
def held_and_pushed(panda_mp):
    """One lockstep run: 2 s of hold, a 10 N push on the hand, the station stops at 2.6 s."""
    lcm = DrakeLcm("memq://")
    bus = Bus(lcm)
    node = PandaLcmNode(
        lcm_controller_diagram(panda_mp, PANDA_Q_READY, lcm, controller=node_controller().replace(damping=DAMPING)), lcm
    )
    station = simulated_panda_station(lcm, panda_mp.robot, q0=PANDA_Q_READY, disturbance=push())
    run = run_with_station(node, station, DURATION, status_stops_at=T_STOP)
    return run, bus, node


def test_the_panda_holds_its_pose_under_gravity_for_2_s(held_and_pushed, panda_mp):
    run, _, _ = held_and_pushed
    hold = run.t < T_PUSH
    assert run.t[hold][-1] == pytest.approx(T_PUSH - 1e-3)
    # the station compensates its own gravity (Drake's), the node commands only the spring: nothing moves
    assert np.abs(run.q[hold] - PANDA_Q_READY).max() < 1e-6  # [rad]
    drift = max(
        np.linalg.norm(hand_position(panda_mp, q) - hand_position(panda_mp, PANDA_Q_READY)) for q in run.q[hold]
    )
    assert drift < 1e-6  # [m]


def _lcm_run(panda_mp, low_pass_freq):
    lcm = DrakeLcm("memq://")
    diagram = lcm_controller_diagram(
        panda_mp, PANDA_Q_READY, lcm, low_pass_freq=low_pass_freq, controller=node_controller().replace(damping=DAMPING)
    )
    station = simulated_panda_station(
        lcm, panda_mp.robot, q0=PANDA_Q_READY, disturbance=push(), low_pass_freq=low_pass_freq
    )
    return run_with_station(PandaLcmNode(diagram, lcm), station, DURATION, status_stops_at=T_STOP)


def test_a_push_moves_the_hand_as_the_direct_simulation_does(held_and_pushed, panda_mp):
    """The LCM run against the same controller in the direct simulation, which has neither the
    driver's filter nor its tick of delay: a lag ``tau`` of the torque moves the response by about
    ``tau`` times its speed (first order in ``tau``). The filter's ``tau`` is ``1 / (2 pi 30 Hz)`` =
    5.3 ms, the delay's one tick: 6.3 ms x the hand's 0.14 m/s at most = 0.86 mm (0.85 measured);
    with the filter off (``low_pass_freq=1000``), the tick alone: 0.14 mm (0.12 measured). A 25 %
    margin for the terms of second order; the filter-off run is within 0.6 % of the motion, so a
    wrong compliance or sign shows there."""
    run30, _, _ = held_and_pushed
    ref = simulate(
        panda_mp,
        PANDA_Q_READY,
        T_STOP,
        push(),
        time_step=1e-3,
        sample_dt=1e-3,
        controller=ControllerConfig(
            period=1e-3, damping=DAMPING, gravity_compensation=True, torque_rate_limit=FRANKA_TORQUE_RATE_LIMIT
        ),
    )
    p0 = hand_position(panda_mp, PANDA_Q_READY)
    for run, lag in ((run30, 1.0 / (2.0 * np.pi * 30.0) + 1e-3), (_lcm_run(panda_mp, 1000.0), 1e-3)):
        n = run.t.size
        np.testing.assert_allclose(ref.t[:n], run.t, atol=1e-12)
        d_lcm = np.array([hand_position(panda_mp, q) - p0 for q in run.q])
        d_ref = np.array([hand_position(panda_mp, q) - p0 for q in ref.q[:n]])
        assert np.abs(d_ref).max() > 0.015  # the hand does move (C* 0.002 m/N x 10 N = 20 mm when settled)
        hand_speed = np.abs(np.diff(d_ref, axis=0)).max() / 1e-3  # [m/s]
        assert np.abs(d_lcm - d_ref).max() < 1.25 * lag * hand_speed, (lag, np.abs(d_lcm - d_ref).max())
        joint_speed = np.abs(np.diff(ref.q[:n], axis=0)).max() / 1e-3  # [rad/s]
        assert np.abs(run.q - ref.q[:n]).max() < 1.25 * lag * joint_speed, (lag, np.abs(run.q - ref.q[:n]).max())


def test_commands_come_at_1_khz_and_answer_each_status(held_and_pushed):
    run, bus, _ = held_and_pushed
    n_status = int(round(T_STOP / 1e-3))
    assert len(run.status_utimes) == n_status
    assert len(run.commands) == n_status  # one answer per status, none without one
    t_received = np.array([c[0] for c in run.commands])
    np.testing.assert_allclose(np.diff(t_received), 1e-3, atol=1e-12)
    utimes = np.array([c[1] for c in run.commands])
    assert list(utimes) == run.status_utimes
    assert np.all(np.abs(np.diff(utimes) - 1000) <= 1)  # [us]; PandaStatusSender truncates t * 1e6
    assert not any(run.problems)  # drake-franka-driver's checks (mode, sizes, expire_sec) pass for each


def test_when_the_station_stops_publishing_the_node_stops_commanding_and_says_so(held_and_pushed):
    run, bus, node = held_and_pushed
    last_status = T_STOP - 1e-3
    assert run.stopped_at is not None
    # the driver's expire_sec (0.1 s): a later answer to the last status would be dropped
    assert run.stopped_at - last_status == pytest.approx(0.1, abs=1.5e-3)
    assert run.link_status["status_stopped"] == 1.0 and run.link_status["commanding"] == 0.0
    assert run.link_status["command_count"] == len(bus.command) == len(run.commands)
    assert max(c[0] for c in run.commands) < T_STOP  # no command once status stopped
    node.step(now=DURATION + 1.0)  # and none later
    assert node.link_status()["command_count"] == len(run.commands)


def test_the_rate_limit_holds_in_the_messages_and_acts(panda_mp):
    """From 0.05 rad off the equilibrium the spring asks for tens of N m at once: 1 N m per tick is sent."""
    lcm = DrakeLcm("memq://")
    node = PandaLcmNode(
        lcm_controller_diagram(panda_mp, PANDA_Q_READY, lcm, controller=node_controller().replace(damping=DAMPING)), lcm
    )
    station = simulated_panda_station(lcm, panda_mp.robot, q0=PANDA_Q_READY + 0.05)
    run = run_with_station(node, station, 0.6)
    tau = np.array([c[2] for c in run.commands])
    steps = np.abs(np.diff(np.vstack([np.zeros(7), tau]), axis=0))  # the first against the zero held before
    assert steps.max() <= 1.0 + 1e-12  # [N m] per 1 ms tick
    assert steps.max() == pytest.approx(1.0, abs=1e-12)  # the limit did act
    assert run.status["rate_saturation_count"] > 5
    p_c = hand_position(panda_mp, PANDA_Q_READY)
    start, end = (np.linalg.norm(hand_position(panda_mp, q) - p_c) for q in (run.q[0], run.q[-1]))
    assert end < 0.2 * start  # and the (stiff) hand goes back; the soft null space takes longer


def test_message_fields_follow_drakes_definitions(held_and_pushed, panda_mp):
    run, bus, _ = held_and_pushed
    torque_mode = lcmt_panda_status.CONTROL_MODE_TORQUE
    assert torque_mode == 4  # lcmt_panda_status.lcm; PandaControlMode.kTorque
    for msg in bus.command:
        assert msg.control_mode_expected == torque_mode
        assert (msg.num_joint_position, msg.num_joint_velocity, msg.num_joint_torque) == (0, 0, 7)
        assert (len(msg.joint_position), len(msg.joint_velocity), len(msg.joint_torque)) == (0, 0, 7)
    assert len(bus.status) == len(run.status_utimes)
    for k, (msg, raw) in enumerate(zip(bus.status, bus.raw_status, strict=True)):
        assert msg.num_joints == 7
        for name in (
            "joint_position",
            "joint_velocity",
            "joint_torque",
            "joint_torque_desired",
            "joint_torque_external",
        ):
            assert len(getattr(msg, name)) == 7, name
        assert msg.utime == EPOCH_UTIME + 1000 * k  # the driver's wall clock [us], epoch-sized, exact
        assert msg.robot_mode == lcmt_panda_status.kMove and msg.control_mode == 0  # the driver never fills it
        assert status_utime(raw) == (msg.utime, 7)  # read in place as the gate does
    # a status during the push: desired = libfranka's filter of the answer to the status two before
    # (applied over the last tick, a tick late), measured = the torque now + gravity, external = -J^T F
    by_utime = {c.utime: np.array(c.joint_torque) for c in bus.command}
    k = int(round(2.3 / 1e-3))
    st, prev = bus.status[k], bus.status[k - 1]
    q = np.array(st.joint_position)
    expected = franka_applied_torque(by_utime[bus.status[k - 2].utime], np.array(prev.joint_torque_desired))
    np.testing.assert_allclose(st.joint_torque_desired, expected, rtol=0, atol=1e-12)
    g = panda_mp.robot.gravity(q)
    now = franka_applied_torque(by_utime[prev.utime], np.array(st.joint_torque_desired))  # over the next tick
    np.testing.assert_allclose(st.joint_torque, now + g, atol=1e-6 * np.abs(g).max())
    J = panda_mp.jacobian(q)[:3]  # the hand point's translation rows, world axes (Pinocchio)
    # tau_ext_hat_filtered is negated w.r.t. Drake's convention (lcmt_panda_status.lcm); the node's
    # external_torque undoes it: the push's J^T F
    np.testing.assert_allclose(st.joint_torque_external, -J.T @ np.array(PUSH), atol=1e-9)
    np.testing.assert_allclose(external_torque(st), J.T @ np.array(PUSH), atol=1e-9)


def test_no_command_goes_out_before_the_first_status(panda_mp):
    lcm = DrakeLcm("memq://")
    bus = Bus(lcm)
    node = PandaLcmNode(lcm_controller_diagram(panda_mp, PANDA_Q_READY, lcm), lcm)
    for k in range(50):
        assert not node.step(now=k * 1e-3)
    lcm.HandleSubscriptions(0)
    assert bus.command == [] and node.link_status()["status_seen"] == 0.0
    assert node.status()["ticks"] == 0.0  # the controller never ticked


def test_the_diagram_also_runs_in_a_simulator_with_the_station(panda_mp):
    """Node and station in one Simulator (the station's LcmInterfaceSystem pumps the bus): it controls."""
    lcm = DrakeLcm("memq://")
    bus = Bus(lcm)
    node = lcm_controller_diagram(panda_mp, PANDA_Q_READY, lcm, controller=node_controller().replace(damping=DAMPING))
    station = simulated_panda_station(lcm, panda_mp.robot)
    builder = DiagramBuilder()
    builder.AddSystem(node)
    builder.AddSystem(station.diagram)
    sim = Simulator(builder.Build())
    ctx = sim.get_mutable_context()
    station.set_state(ctx, PANDA_Q_READY + 0.02)
    sim.AdvanceTo(0.5)
    lcm.HandleSubscriptions(0)
    link = node.GetOutputPort("link_status").Eval(node.GetMyContextFromRoot(ctx))
    assert link[1] == 1.0  # commanding
    # one per period from the first status on (the gate sees it a tick or two after t = 0)
    assert 497 <= len(bus.command) <= 501
    status_utimes = {m.utime for m in bus.status}
    assert all(m.utime in status_utimes for m in bus.command)  # each answers a status
    p_c = hand_position(panda_mp, PANDA_Q_READY)
    start = np.linalg.norm(hand_position(panda_mp, PANDA_Q_READY + 0.02) - p_c)
    assert np.linalg.norm(hand_position(panda_mp, station.q(ctx)) - p_c) < 0.2 * start  # the hand went back
    assert all(not command_problems(m, m.utime + 1000, 0.05) for m in bus.command)


@pytest.mark.parametrize("low_pass_freq", [1000.0, 30.0])
def test_the_station_applies_what_drake_franka_driver_and_libfranka_apply(panda, low_pass_freq):
    """Torque mode, 7 torques, no positions or velocities, and fresh: else damping alone (gravity is
    the robot's); then libfranka's filter against tau_J_d and its rate limit (1000 - 1e-3 N m/s)."""
    station = simulated_panda_station(
        DrakeLcm("memq://"), panda, expire_sec=0.05, low_pass_freq=low_pass_freq, on_invalid="hold"
    )
    driver = station.driver
    ctx = driver.CreateDefaultContext()
    ctx.SetTime(1.0)
    v = 0.1 * np.ones(7)
    driver.GetInputPort("state").FixValue(ctx, np.concatenate([PANDA_Q_READY, v]))
    tau_J_d = np.linspace(-3.0, 3.0, 7)
    ctx.SetDiscreteState(0, np.concatenate([tau_J_d, [1.0, 0.0, 0.0, 0.0, 0.0, 0.0]]))
    now = driver.utime(1.0)
    wanted = tau_J_d + np.array([0.3, -0.5, 2.0, -4.0, 0.0, 0.9, -0.2])  # two beyond 1 N m from tau_J_d

    def command(**kw):
        msg = lcmt_panda_command()
        msg.utime, msg.control_mode_expected = now, lcmt_panda_status.CONTROL_MODE_TORQUE
        msg.num_joint_torque, msg.joint_torque = 7, list(wanted)
        for k, val in kw.items():
            setattr(msg, k, val)
        driver.GetInputPort("lcmt_panda_command").FixValue(ctx, AbstractValue.Make(msg))
        return np.array(driver.GetOutputPort("torque_measured").Eval(ctx))

    def libfranka(tau):  # written out from lowpass_filter.cpp and rate_limiting.cpp
        if low_pass_freq < 1000.0:
            a = 1e-3 / (1e-3 + 1.0 / (2.0 * np.pi * low_pass_freq))
            tau = a * tau + (1.0 - a) * tau_J_d
        return tau_J_d + np.clip((tau - tau_J_d) / 1e-3, -(1000 - 1e-3), 1000 - 1e-3) * 1e-3

    g = panda.gravity(PANDA_Q_READY)
    tol = 1e-9 * (1.0 + np.abs(g).max())
    np.testing.assert_allclose(command(), libfranka(wanted) + g, rtol=0, atol=tol)
    np.testing.assert_allclose(command(utime=now + 40_000), libfranka(wanted) + g, rtol=0, atol=tol)  # 40 ms: fresh
    hold = libfranka(-np.array(DRIVER_DAMPING) * v) + g
    np.testing.assert_allclose(command(utime=now - 50_001), hold, rtol=0, atol=tol)  # 50.001 ms old: expired
    np.testing.assert_allclose(command(control_mode_expected=1), hold, rtol=0, atol=tol)  # position mode
    np.testing.assert_allclose(command(num_joint_torque=6, joint_torque=[0.0] * 6), hold, rtol=0, atol=tol)
    np.testing.assert_allclose(command(joint_torque=[np.nan] + list(wanted[1:])), hold, rtol=0, atol=tol)
    if low_pass_freq == 1000.0:
        assert np.abs(command() - g - tau_J_d).max() == pytest.approx(1.0 - 1e-6, abs=1e-12)  # the rate limit acts


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(controller=ControllerConfig(gravity_compensation=True)), "gravity_compensation"),
        (dict(controller=ControllerConfig(period=1e-3, torque_rate_limit=2000.0)), "torque_rate_limit"),
        (dict(controller=ControllerConfig(period=2e-3)), "controller.period: expected None or the node's period"),
        (dict(plant=None), "plant"),
        (dict(damping=2.0), r"controller=ControllerConfig\(damping=\.\.\.\)"),
        (dict(command_channel="PANDA_STATUS"), "command_channel"),
    ],
)
def test_the_node_refuses_what_the_robot_cannot_take(panda_mp, kwargs, match):
    with pytest.raises(InputError, match=match):
        lcm_controller_diagram(panda_mp, PANDA_Q_READY, DrakeLcm("memq://"), **kwargs)


def test_the_node_refuses_an_arm_that_is_not_the_panda(paper_mp, paper_q):
    with pytest.raises(InputError, match="7 joints"):
        lcm_controller_diagram(paper_mp, paper_q, DrakeLcm("memq://"))


def test_the_node_has_an_energy_tank_unless_told_otherwise(panda_mp):
    """A rate-limited loop can wind up with stiff gains (tests/drake/test_real_loop.py): the node
    runs with a tank that pays for the limit's deviation; ``energy_tank=None`` turns it off."""
    from multipoint_ctrl import EnergyTank
    from multipoint_ctrl.drake.lcm import DEFAULT_ENERGY_TANK, FRANKA_TORQUE_RATE_LIMIT

    def law_of(controller=None):
        diagram = lcm_controller_diagram(panda_mp, PANDA_Q_READY, DrakeLcm("memq://"), controller=controller)
        return diagram.GetSubsystemByName("multipoint_compliance_controller").law

    assert law_of().tank == EnergyTank(DEFAULT_ENERGY_TANK)
    assert law_of(ControllerConfig(damping=2.0)).tank is None  # a config is taken as it says
    assert law_of(ControllerConfig(period=1e-3, energy_tank=0.2)).tank == EnergyTank(0.2)
    law = law_of(ControllerConfig(damping=2.0))  # the node sets its period and Franka's rate limit
    assert law.period == 1e-3 and np.all(law.torque_rate_limit == FRANKA_TORQUE_RATE_LIMIT)
    assert not law.gravity_compensation


def test_the_node_takes_the_load_option(panda_mp):
    from pydrake.systems.lcm import _Serializer_ as Serializer  # noqa: PLC2701

    from multipoint_ctrl.drake.lcm import PandaExternalTorque

    port = lcm_controller_diagram(
        panda_mp, PANDA_Q_READY, DrakeLcm("memq://"), controller=ControllerConfig(load="port")
    )
    assert port.HasInputPort("point_wrenches") and port.GetInputPort("point_wrenches").size() == 6
    cfg = ControllerConfig(load="estimated", period=1e-3, energy_tank=1.0)
    est = lcm_controller_diagram(panda_mp, PANDA_Q_READY, DrakeLcm("memq://"), controller=cfg)
    assert est.GetSubsystemByName("multipoint_compliance_controller").law.load == "estimated"
    # the status's joint_torque_external (libfranka's sign) reaches the controller negated: Drake's sign
    system = PandaExternalTorque(7)
    ctx = system.CreateDefaultContext()
    serializer = Serializer[lcmt_panda_status]()
    system.get_input_port().FixValue(ctx, serializer.CreateDefaultValue())
    np.testing.assert_array_equal(system.get_output_port().Eval(ctx), np.zeros(7))  # no status yet
    msg = lcmt_panda_status()
    msg.num_joints = 7
    for field in ("joint_position", "joint_position_desired", "joint_velocity", "joint_velocity_desired"):
        setattr(msg, field, [0.0] * 7)
    for field in ("joint_acceleration_desired", "joint_torque", "joint_torque_desired"):
        setattr(msg, field, [0.0] * 7)
    msg.joint_torque_external = [1.0, -2.0, 3.0, 0.0, 0.5, 0.0, -1.0]
    value = serializer.CreateDefaultValue()
    serializer.Deserialize(msg.encode(), value)
    system.get_input_port().FixValue(ctx, value)
    np.testing.assert_array_equal(system.get_output_port().Eval(ctx), -np.array(msg.joint_torque_external))


def test_contact_points_read_the_status_measured_torque(collision_panda):
    from multipoint_ctrl.kinematics.contact_points import ContactPoints

    end = mpc.CompliancePoint("end", frame="panda_hand_tcp", axes="translation", compliance=[0.002] * 3)
    mp = mpc.MultiPointCompliance(collision_panda, [end, ContactPoints(links=("panda_link6",))], null_compliance=0.01)
    lcm = DrakeLcm("memq://")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        diagram = lcm_controller_diagram(
            mp, PANDA_Q_READY, lcm, controller=ControllerConfig(gains="measured", energy_tank=1.0, period=1e-3)
        )
    ctrl = diagram.GetSubsystemByName("multipoint_compliance_controller")
    receiver = diagram.GetSubsystemByName("panda_status_receiver")
    port = ctrl.get_input_port_measured_torque()
    sources = {k: v for k, v in diagram.connection_map().items() if k == (ctrl, port.get_index())}
    assert sources == {(ctrl, port.get_index()): (receiver, receiver.get_torque_measured_output_port().get_index())}
