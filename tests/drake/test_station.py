"""drake/station.py: the controller in manipulation's HardwareStation, Drake's own iiwa with a WSG, a table and a brick.

The station is built offline from examples/iiwa_station.scenario.yaml (the bundled drake_models).
The arm holds under gravity (the station's SimIiwaDriver compensates it), a push on the hand answers
as the points ask (the statics of eq. 19 with ``K_j(q_c)``, solved here with Pinocchio), and neither
the gripper nor the brick is driven by the controller. The same diagram with ``hardware=True``
(manipulation's LCM interface) runs against the simulated iiwa driver over UDP multicast on
loopback, with the same statics, one command per status, each carrying the controller's torque.
"""

from __future__ import annotations

import socket
import time
from pathlib import Path

import numpy as np
import pytest
from drake import lcmt_iiwa_command
from manipulation.station import LoadScenario, MakeHardwareStation
from pydrake.lcm import DrakeLcm
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource
from scipy.optimize import fsolve

import multipoint_ctrl as mpc
from multipoint_ctrl.drake.lcm_iiwa_station import push_on, simulated_iiwa_driver
from multipoint_ctrl.drake.models import use_bundled_drake_models
from multipoint_ctrl.drake.station import add_compliance_controller, station_arms
from multipoint_ctrl.kinematics import robots

SCENARIO = Path(__file__).resolve().parents[2] / "examples" / "iiwa_station.scenario.yaml"
Q_C = np.array(robots.ARMS["iiwa14"].q_home)
HAND_OFFSET = np.array([0.0, 0.0, 0.2])  # [m] in iiwa_link_7: between the WSG's fingertips
PUSH = np.array([0.0, 4.0, -3.0])  # [N], world axes, on the hand point
T_PUSH, T_END = 0.5, 5.5  # [s]: the slowest mode's time constant is ~0.45 s
WSG_WIDTH, WSG_FORCE = 0.05, 40.0  # [m], [N]


def iiwa_points() -> mpc.MultiPointCompliance:
    """The hand (six rows, world axes) and the elbow's sideways motion: 7 rows, the square case."""
    points = [
        mpc.CompliancePoint(
            "hand", "iiwa_link_7", offset=HAND_OFFSET, axes="spatial", compliance=[1e-3] * 3 + [1e-2] * 3
        ),
        mpc.CompliancePoint("elbow", "iiwa_link_4", axes=[1], compliance=[5e-4]),
    ]
    return mpc.MultiPointCompliance(robots.load("iiwa14"), points, null_compliance=0.1)


def scenario(mode: str, *, lcm_url: str | None = None):
    """The example's scenario in ``mode``; with ``lcm_url``, its drivers' bus (``default``) on that URL."""
    text = SCENARIO.read_text().replace("control_mode: torque_only", f"control_mode: {mode}")
    assert f"control_mode: {mode}" in text
    if lcm_url is not None:
        assert "lcm_buses" not in text
        text += f"lcm_buses:\n  default:\n    lcm_url: {lcm_url}\n"
    return LoadScenario(data=text)


def build(mode: str, mp: mpc.MultiPointCompliance, controller=None, *, lcm_url: str | None = None):
    """The user's diagram: the station, the controller, the WSG held open; over LCM on ``lcm_url`` if given.

    With ``lcm_url`` the station is manipulation's LCM interface (``hardware=True``) on a scenario bus
    of that URL; the controller and the WSG are wired by the same calls. Only the simulated station
    takes a push (``push``, its ``applied_spatial_force``).
    """
    builder = DiagramBuilder()
    if lcm_url is None:
        station = MakeHardwareStation(scenario(mode), parser_preload_callback=use_bundled_drake_models)
    else:
        station = MakeHardwareStation(scenario(mode, lcm_url=lcm_url), hardware=True)
    builder.AddSystem(station)
    ctrl = add_compliance_controller(builder, station, mp, Q_C, controller=controller)
    width = builder.AddSystem(ConstantVectorSource([WSG_WIDTH]))
    limit = builder.AddSystem(ConstantVectorSource([WSG_FORCE]))
    builder.Connect(width.get_output_port(), station.GetInputPort("wsg.position"))
    builder.Connect(limit.get_output_port(), station.GetInputPort("wsg.force_limit"))
    if lcm_url is None:
        builder.ExportInput(station.GetInputPort("applied_spatial_force"), "push")
    diagram = builder.Build()
    return diagram, station, ctrl


def push_on_hand(plant, force: np.ndarray) -> list[ExternallyAppliedSpatialForce]:
    f = ExternallyAppliedSpatialForce()
    f.body_index = plant.GetBodyByName("iiwa_link_7").index()
    f.p_BoBq_B = HAND_OFFSET
    f.F_Bq_W = SpatialForce(np.zeros(3), force)
    return [f]


def run(mode: str, controller=None):
    """Hold to T_PUSH, then push the hand to T_END; the arm's, gripper's and brick's states at both times."""
    mp = iiwa_points()
    diagram, station, ctrl = build(mode, mp, controller)
    plant = station.GetSubsystemByName("plant")
    context = diagram.CreateDefaultContext()
    push_port = diagram.GetInputPort("push")
    push_port.FixValue(context, [])
    sim = Simulator(diagram, context)
    pc = plant.GetMyContextFromRoot(context)
    brick, wsg, iiwa = (plant.GetModelInstanceByName(n) for n in ("brick", "wsg", "iiwa"))
    start = {n: plant.GetPositions(pc, i).copy() for n, i in (("brick", brick), ("wsg", wsg), ("iiwa", iiwa))}
    sim.AdvanceTo(T_PUSH)
    held = {n: plant.GetPositions(pc, i).copy() for n, i in (("brick", brick), ("wsg", wsg), ("iiwa", iiwa))}
    push_port.FixValue(context, push_on_hand(plant, PUSH))
    sim.AdvanceTo(T_END)
    end = {n: plant.GetPositions(pc, i).copy() for n, i in (("brick", brick), ("wsg", wsg), ("iiwa", iiwa))}
    v_end = plant.GetVelocities(pc, iiwa)
    tau = ctrl.get_output_port_actuation().Eval(ctrl.GetMyContextFromRoot(context))
    return mp, start, held, end, v_end, np.asarray(tau)


def static_equilibrium(mp: mpc.MultiPointCompliance, force: np.ndarray) -> np.ndarray:
    """``q*`` with ``K_j(q_c) (q* - q_c) = J_hand(q*)^T F``: eq. (19)'s spring against the push, gravity cancelled."""
    K = mp.solve(Q_C).K_joint
    robot = mp.robot.copy()
    hand = robot.add_point_frame("hand_point", "iiwa_link_7", HAND_OFFSET)

    def residual(q: np.ndarray) -> np.ndarray:
        robot.update(q)
        J = robot.frame_jacobian(hand)  # [v; w] of the point, world axes
        return K @ (q - Q_C) - J[:3].T @ force

    q_star, info, ok, msg = fsolve(residual, Q_C, xtol=1e-13, full_output=True)
    assert ok == 1, msg
    return q_star


@pytest.fixture(scope="module")
def torque_only():
    return run("torque_only", mpc_config(damping_ratio=1.0))


def mpc_config(**kw):
    return mpc.ControllerConfig(**kw)


def test_the_station_drives_the_iiwa_and_the_wsg():
    station = MakeHardwareStation(scenario("torque_only"), parser_preload_callback=use_bundled_drake_models)
    assert station_arms(station) == ["iiwa"]
    names = {station.get_input_port(i).get_name() for i in range(station.num_input_ports())}
    assert {"iiwa.torque", "wsg.position"} <= names and "iiwa.position" not in names


def test_it_holds_under_gravity_as_the_driver_compensates_it(torque_only):
    """No push: the arm stays at q_c (the driver's gravity torque, the controller's zero)."""
    _, start, held, _, _, _ = torque_only
    np.testing.assert_allclose(start["iiwa"], Q_C, rtol=0, atol=1e-12)
    # the discrete plant (1 ms, SAP) against the driver's own inverse dynamics: round-off, not sag
    assert np.abs(held["iiwa"] - Q_C).max() < 1e-6


def test_a_push_on_the_hand_answers_as_the_points_ask(torque_only):
    """The hand moves C*_hand F, the elbow's held row does not move (block (1, 0) of J C_j J^T is zero)."""
    mp, _, held, end, v_end, tau = torque_only
    assert np.abs(v_end).max() < 1e-4  # settled (modal damping ratio 1)
    q_star = static_equilibrium(mp, PUSH)
    # the simulation reaches the statics of the law (settling and the plant's step: well inside 1e-4 rad)
    np.testing.assert_allclose(end["iiwa"], q_star, rtol=0, atol=1e-4)
    poses_c, poses = mp.point_poses(Q_C), mp.point_poses(end["iiwa"])
    hand = poses["hand"][1] - poses_c["hand"][1]
    elbow_y = poses["elbow"][1][1] - poses_c["elbow"][1][1]
    predicted = 1e-3 * PUSH  # C*_hand F: 5 mm
    # the linear statics leave out the second-order motion; its size at q* is the tolerance
    exact = mp.point_poses(q_star)
    remainder = np.linalg.norm(exact["hand"][1] - poses_c["hand"][1] - predicted)
    assert np.linalg.norm(predicted) == pytest.approx(0.005)
    assert remainder < 0.1 * np.linalg.norm(predicted)
    np.testing.assert_allclose(hand, predicted, rtol=0, atol=remainder + 1e-4)
    assert abs(elbow_y) < abs(exact["elbow"][1][1] - poses_c["elbow"][1][1]) + 1e-4
    assert abs(elbow_y) < 0.1 * np.linalg.norm(hand)
    assert np.isfinite(tau).all()


def test_the_gripper_and_the_brick_are_untouched(torque_only):
    _, start, held, end, _, _ = torque_only
    np.testing.assert_allclose(end["brick"], start["brick"], rtol=0, atol=1e-5)
    np.testing.assert_allclose(end["wsg"], held["wsg"], rtol=0, atol=1e-5)
    assert end["wsg"][1] - end["wsg"][0] == pytest.approx(WSG_WIDTH, abs=2e-3)


def test_position_and_torque_has_the_same_statics(torque_only):
    """The commanded position is the measured one: the driver's stiffness adds nothing at rest."""
    _, _, _, end_t, _, _ = torque_only
    _, _, held, end, v_end, _ = run("position_and_torque", mpc_config(damping_ratio=1.0))
    assert np.abs(held["iiwa"] - Q_C).max() < 1e-6
    assert np.abs(v_end).max() < 1e-4
    np.testing.assert_allclose(end["iiwa"], end_t["iiwa"], rtol=0, atol=1e-4)


def test_what_the_controller_cannot_drive_is_refused():
    mp = iiwa_points()
    builder = DiagramBuilder()
    station = builder.AddSystem(
        MakeHardwareStation(scenario("torque_only"), parser_preload_callback=use_bundled_drake_models)
    )
    with pytest.raises(
        mpc.InputError, match=r"arm: expected an arm whose driver takes a torque.*got none for 'wsg'.*\['iiwa'\]"
    ):
        add_compliance_controller(builder, station, mp, Q_C, arm="wsg")
    with pytest.raises(mpc.InputError, match="gravity_compensation: expected False"):
        add_compliance_controller(builder, station, mp, Q_C, controller=mpc_config(gravity_compensation=True))
    panda = mpc.MultiPointCompliance(
        robots.load("planar_7link"), [mpc.CompliancePoint("end", "tip", axes="planar", compliance=[0.01] * 3)]
    )
    with pytest.raises(mpc.InputError, match=r"model_instance: expected the instance that holds the joints"):
        add_compliance_controller(builder, station, panda, np.zeros(7))
    add_compliance_controller(builder, station, mp, Q_C)
    with pytest.raises(mpc.InputError, match=r"arm: expected 'iiwa.torque' free"):
        add_compliance_controller(builder, station, mp, Q_C)
    other = DiagramBuilder()
    with pytest.raises(mpc.InputError, match="station: expected a system added to builder"):
        add_compliance_controller(other, station, mp, Q_C)
    position_only = builder.AddSystem(
        MakeHardwareStation(scenario("position_only"), parser_preload_callback=use_bundled_drake_models)
    )
    with pytest.raises(mpc.InputError, match="takes positions only"):
        add_compliance_controller(builder, position_only, mp, Q_C)


# --- The same diagram with hardware=True: manipulation's LCM interface against a simulated driver ---
#
# The interface makes its own LCM bus from the scenario (``lcm_buses``), so the simulated driver
# (tests/drake/test_lcm_iiwa.py's: the station behind Drake's IiwaCommandReceiver / IiwaStatusSender,
# here with the WSG on the bus too) joins it on a UDP multicast URL of loopback (``ttl=0``), on a
# port of this test's own. Both sides run in this process, in turn, one driver period at a time:
# the driver steps to ``k T`` and publishes its status; the user's diagram is pumped until that
# status is in, steps to ``k T`` and publishes its command; the driver's bus is pumped until that
# command is in. Each side sees each message of the other at the same simulated time in every run.

LOOP_PERIOD = 1e-3  # [s]: torque_only, drake-iiwa-driver's and the interface's period
T_PUSH_LCM, T_END_LCM = 0.2, 4.7  # [s]
LOST = 5.0  # [s] of wall clock without the message just published: the bus lost it (a failure, not a figure)


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def message_count(subscriber) -> int:
    """An LcmSubscriberSystem's count of messages received (its WaitForMessage, without waiting)."""
    return subscriber.WaitForMessage(2**31 - 1, None, 1e-9)


def run_over_loopback():
    url = f"udpm://239.241.129.92:{free_udp_port()}?ttl=0"
    mp = iiwa_points()
    diagram, station, ctrl = build("torque_only", mp, mpc_config(damping_ratio=1.0), lcm_url=url)
    status_in = station.GetSubsystemByName("iiwa.status_subscriber")
    # the interface subscribed when it was made: what the driver publishes from now on waits for it
    lcm = DrakeLcm(url)
    commands = []
    lcm.Subscribe("IIWA_COMMAND", lambda data: commands.append(lcmt_iiwa_command.decode(data)))
    driver = simulated_iiwa_driver(lcm, wsg_over_lcm=True)
    command_in = driver.diagram.GetSubsystemByName("command_subscriber")
    driver.simulator.Initialize()  # the first statuses (iiwa, WSG), at t = 0
    user = Simulator(diagram)
    user.Initialize()  # the interface's wait for a first status ends at once: it is in its socket
    user_ctx = user.get_context()
    ctrl_ctx = ctrl.GetMyContextFromRoot(user_ctx)

    def pump(more_than: int, subscriber, handle) -> None:
        start = time.monotonic()
        while message_count(subscriber) <= more_than:
            if time.monotonic() - start > LOST:
                pytest.fail(f"{subscriber.get_name()}: no message {more_than + 1} within {LOST} s on {url}")
            handle()

    def user_pump() -> None:
        user.AdvanceTo(user_ctx.get_time())  # a step of no time: the interface polls its bus

    pump(message_count(command_in), command_in, lambda: lcm.HandleSubscriptions(10))  # the command at t = 0
    torques = [np.asarray(ctrl.get_output_port_actuation().Eval(ctrl_ctx)).copy()]
    ts, qs = [0.0], [driver.q()]
    start = {n: driver.positions(n) for n in ("brick", "wsg")}
    steps = int(round(T_END_LCM / LOOP_PERIOD))
    for k in range(1, steps + 1):
        t = k * LOOP_PERIOD
        if abs(t - T_PUSH_LCM) < LOOP_PERIOD / 2:  # from here the driver's plant is pushed on the hand
            driver.diagram.GetInputPort("push").FixValue(
                driver.simulator.get_mutable_context(), push_on("iiwa_link_7", HAND_OFFSET, PUSH)(driver.plant)
            )
        n_status, n_command = message_count(status_in), message_count(command_in)
        driver.simulator.AdvanceTo(t)
        pump(n_status, status_in, user_pump)
        user.AdvanceTo(t)
        torques.append(np.asarray(ctrl.get_output_port_actuation().Eval(ctrl_ctx)).copy())
        pump(n_command, command_in, lambda: lcm.HandleSubscriptions(10))
        ts.append(t)
        qs.append(driver.q())
    end = {n: driver.positions(n) for n in ("brick", "wsg")}
    return {
        "mp": mp,
        "t": np.array(ts),
        "q": np.array(qs),
        "torques": np.array(torques),
        "commands": commands,
        "statuses": message_count(status_in),
        "start": start,
        "end": end,
        "expired": list(driver.expired_at),
    }


@pytest.fixture(scope="module")
def over_loopback():
    return run_over_loopback()


def test_over_lcm_one_command_per_status_carrying_the_controllers_torque(over_loopback):
    run = over_loopback
    steps = len(run["t"])
    assert run["statuses"] == steps  # t = 0, 1 ms, ..., T_END_LCM
    utimes = [c.utime for c in run["commands"]]
    assert utimes == [int(t * 1e6) for t in run["t"]]  # the interface's simulated time, truncated (IiwaCommandSender)
    assert not run["expired"]  # the driver never dropped to its holding gains
    for c, tau in zip(run["commands"], run["torques"], strict=True):
        assert c.num_joints == 0 and c.num_torques == 7  # torque_only: no position
        np.testing.assert_array_equal(c.joint_torque, tau)  # doubles on the wire: bit for bit


def test_over_lcm_it_holds_under_gravity(over_loopback):
    """The same bound as the simulated station: the driver's gravity torque against the plant's step."""
    run = over_loopback
    held = run["q"][run["t"] < T_PUSH_LCM - LOOP_PERIOD / 2]
    assert np.abs(held - Q_C).max() < 1e-6
    assert np.abs(run["torques"][: len(held)]).max() < 1e-3  # [N m]: the controller's torque at rest


def test_over_lcm_a_push_on_the_hand_answers_as_the_points_ask(over_loopback):
    """The statics of the simulated station's test: the hand moves C*_hand F, the elbow's row holds."""
    run = over_loopback
    mp, q, t = run["mp"], run["q"], run["t"]
    q_star = static_equilibrium(mp, PUSH)
    # settled: the slowest mode (~0.6 s here, the sampled loop's delay included) leaves ~2e-5 rad after 4.5 s
    np.testing.assert_allclose(q[-1], q_star, rtol=0, atol=1e-4)
    assert np.abs(q[-1] - q[-101]).max() / 0.1 < 1e-3  # [rad/s] over the last 0.1 s
    poses_c, poses, exact = mp.point_poses(Q_C), mp.point_poses(q[-1]), mp.point_poses(q_star)
    predicted = 1e-3 * PUSH  # C*_hand F: 5 mm
    remainder = np.linalg.norm(exact["hand"][1] - poses_c["hand"][1] - predicted)  # the statics' second order
    hand = poses["hand"][1] - poses_c["hand"][1]
    np.testing.assert_allclose(hand, predicted, rtol=0, atol=remainder + 1e-4)
    elbow_y = poses["elbow"][1][1] - poses_c["elbow"][1][1]
    assert abs(elbow_y) < abs(exact["elbow"][1][1] - poses_c["elbow"][1][1]) + 1e-4
    assert abs(elbow_y) < 0.1 * np.linalg.norm(hand)
    # the command holds the push: tau = -J_hand(q)^T F at rest (the driver cancels gravity)
    robot = mp.robot.copy()
    frame = robot.add_point_frame("hand_point", "iiwa_link_7", HAND_OFFSET)
    robot.update(q[-1])
    balance = -robot.frame_jacobian(frame)[:3].T @ PUSH
    assert np.abs(balance).max() > 1.0  # [N m]: a torque the test can see
    # what K_j(q_c) makes of the pose tolerance above (measured: ~1e-4 N m)
    k_norm = np.linalg.norm(mp.solve(Q_C).K_joint, 2)
    np.testing.assert_allclose(run["torques"][-1], balance, rtol=0, atol=k_norm * 1e-4)
    assert t[-1] == pytest.approx(T_END_LCM)


def test_over_lcm_the_gripper_and_the_brick_are_untouched(over_loopback):
    run = over_loopback
    np.testing.assert_allclose(run["end"]["brick"], run["start"]["brick"], rtol=0, atol=1e-5)
    wsg = run["end"]["wsg"]
    assert wsg[1] - wsg[0] == pytest.approx(WSG_WIDTH, abs=2e-3)
