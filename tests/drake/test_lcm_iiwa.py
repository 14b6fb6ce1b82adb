"""drake/lcm_iiwa.py: the iiwa node against a driver made of Drake's own IiwaCommandReceiver / IiwaStatusSender.

The simulated driver (apps/nodes/lcm_iiwa.py) is manipulation's station behind those systems on a
``memq://`` bus, with drake-iiwa-driver's command expiry; the node's clock is the simulated time.
"""

from __future__ import annotations

import numpy as np
import pytest
from drake import lcmt_iiwa_command, lcmt_iiwa_status

import multipoint_ctrl as mpc
from multipoint_ctrl.drake.lcm import make_lcm
from multipoint_ctrl.drake.lcm_iiwa import (
    COMMAND_EXPIRE,
    EXTERNAL_TORQUE_LIMIT,
    START_COMMAND_GUARD,
    IiwaLcmNode,
    iiwa_controller_diagram,
)
from multipoint_ctrl.drake.lcm_iiwa_station import run_with_driver, simulated_iiwa_driver
from multipoint_ctrl.kinematics import robots

Q_C = np.array(robots.ARMS["iiwa14"].q_home)


def iiwa_points() -> mpc.MultiPointCompliance:
    points = [
        mpc.CompliancePoint(
            "hand", "iiwa_link_7", offset=(0, 0, 0.2), axes="spatial", compliance=[1e-3] * 3 + [1e-2] * 3
        ),
        mpc.CompliancePoint("elbow", "iiwa_link_4", axes=[1], compliance=[5e-4]),
    ]
    return mpc.MultiPointCompliance(robots.load("iiwa14"), points, null_compliance=0.1)


class Tap:
    """Every status and command on the bus, decoded."""

    def __init__(self, lcm):
        self.status, self.command = [], []
        lcm.Subscribe("IIWA_STATUS", lambda d: self.status.append(lcmt_iiwa_status.decode(d)))
        lcm.Subscribe("IIWA_COMMAND", lambda d: self.command.append(lcmt_iiwa_command.decode(d)))


def setup(mode: str, **node_kw):
    lcm = make_lcm("memq://")
    tap = Tap(lcm)
    driver = simulated_iiwa_driver(lcm, control_mode=mode)
    node = IiwaLcmNode(
        iiwa_controller_diagram(iiwa_points(), Q_C, lcm, control_mode=mode), lcm, period=driver.period, **node_kw
    )
    return lcm, tap, driver, node


@pytest.fixture(scope="module")
def torque_only():
    lcm, tap, driver, node = setup("torque_only")
    run = run_with_driver(node, driver, 0.8, node_stops_at=0.6)
    return tap, driver, node, run


def test_torque_only_one_command_per_status_after_the_start_guard(torque_only):
    tap, driver, node, run = torque_only
    assert driver.period == 1e-3
    status_t = np.array([s.utime for s in tap.status]) * 1e-6
    assert np.allclose(np.diff(status_t), 1e-3)
    cmd_t = [c.utime for c in tap.command]
    # each command carries the utime of the status it answers, none twice, none before the guard
    assert len(set(cmd_t)) == len(cmd_t) == node.commands > 0
    assert set(cmd_t) <= {s.utime for s in tap.status}
    assert min(cmd_t) * 1e-6 - status_t[0] >= START_COMMAND_GUARD
    answered = [
        s.utime
        for s in tap.status
        if START_COMMAND_GUARD + 0.051 <= s.utime * 1e-6 - status_t[0] and s.utime * 1e-6 < 0.6
    ]
    assert set(answered) <= set(cmd_t)
    for c in tap.command:
        assert c.num_joints == 0 and c.num_torques == 7 and np.isfinite(c.joint_torque).all()


def test_the_arm_holds_and_the_command_expires_when_the_node_stops(torque_only):
    tap, driver, node, run = torque_only
    np.testing.assert_allclose(run["q"][-1], Q_C, rtol=0, atol=1e-5)
    last_command = max(c.utime for c in tap.command) * 1e-6
    assert last_command < 0.6
    (expired,) = driver.expired_at
    # the driver saw the last command one tick later and drops it COMMAND_EXPIRE after that
    assert last_command + COMMAND_EXPIRE < expired <= last_command + COMMAND_EXPIRE + 3e-3
    assert node.status_lost is False  # the node was not stepped: it never saw the status go


def test_position_and_torque_commands_the_measured_position():
    # these stiff points with B_j = 1 I, held 5 ms a tick, are just beyond the sampled loop's edge without
    # KUKA's own joint impedance (which damps the real arm): the controller says so when it is built
    with pytest.warns(mpc.SampledLoopWarning, match=r"diverges .* at 5 ms"):
        lcm, tap, driver, node = setup("position_and_torque")
    run_with_driver(node, driver, 0.45)
    assert driver.period == 5e-3
    status_of = {s.utime: s for s in tap.status}
    assert tap.command
    for c in tap.command:
        assert c.num_joints == 7 and c.num_torques == 7
        np.testing.assert_array_equal(c.joint_position, status_of[c.utime].joint_position_measured)


def test_the_node_stops_when_status_stops():
    lcm, tap, driver, node = setup("torque_only", start_guard=0.0)
    run_with_driver(node, driver, 0.05)
    assert node.commanding
    for k in range(1, 30):
        node.step(now=0.05 + k * 1e-3)
    assert node.status_lost and not node.commanding


def test_joint_torque_external_is_read():
    lcm = make_lcm("memq://")
    node = IiwaLcmNode(iiwa_controller_diagram(iiwa_points(), Q_C, lcm), lcm, start_guard=0.0)
    msg = lcmt_iiwa_status()
    msg.utime, msg.num_joints = 1000, 7
    for name in (
        "joint_position_measured",
        "joint_velocity_estimated",
        "joint_position_commanded",
        "joint_position_ipo",
        "joint_torque_measured",
        "joint_torque_commanded",
    ):
        setattr(msg, name, [0.0] * 7)
    msg.joint_position_measured = list(Q_C)
    tau_ext = [1.0, -2.0, 3.0, 0.5, 0.25, -0.1, 0.3]
    msg.joint_torque_external = tau_ext
    lcm.Publish("IIWA_STATUS", msg.encode())
    assert node.step(now=0.0)
    np.testing.assert_array_equal(node.external_torque(), tau_ext)
    assert node.external_torque_margin() == pytest.approx(1 - 0.3 / EXTERNAL_TORQUE_LIMIT[6])
    np.testing.assert_allclose(node.torque(), 0.0, atol=1e-9)  # at q_c, at rest


def test_bad_arguments_are_named():
    lcm = make_lcm("memq://")
    with pytest.raises(mpc.InputError, match="control_mode: expected one of torque_only, position_and_torque"):
        iiwa_controller_diagram(iiwa_points(), Q_C, lcm, control_mode="position_only")
    with pytest.raises(mpc.InputError, match="gravity_compensation: expected False"):
        iiwa_controller_diagram(iiwa_points(), Q_C, lcm, controller=mpc.ControllerConfig(gravity_compensation=True))


def test_the_node_takes_the_load_option():
    mp = iiwa_points()
    q_c = np.zeros(7)
    q_c[[1, 3, 5]] = [0.5, -1.2, 0.8]
    port = iiwa_controller_diagram(mp, q_c, make_lcm("memq://"), controller=mpc.ControllerConfig(load="port"))
    assert port.HasInputPort("point_wrenches") and port.GetInputPort("point_wrenches").size() == 12
    cfg = mpc.ControllerConfig(load="estimated", period=1e-3, energy_tank=1.0)
    est = iiwa_controller_diagram(mp, q_c, make_lcm("memq://"), controller=cfg)
    ctrl = est.GetSubsystemByName("multipoint_compliance_controller")
    assert ctrl.law.load == "estimated" and ctrl.get_input_port_external_torque().size() == 7
