"""drake/station.py: the controller in manipulation's HardwareStation, Drake's own iiwa with a WSG, a table and a brick.

The station is built offline from examples/iiwa_station.scenario.yaml (the bundled drake_models).
The arm holds under gravity (the station's SimIiwaDriver compensates it), a push on the hand answers
as the points ask (the statics of eq. 19 with ``K_j(q_c)``, solved here with Pinocchio), and neither
the gripper nor the brick is driven by the controller.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from manipulation.station import LoadScenario, MakeHardwareStation
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource
from scipy.optimize import fsolve

import multipoint_ctrl as mpc
from multipoint_ctrl.drake.models import use_bundled_drake_models
from multipoint_ctrl.drake.station import add_compliance_controller, station_arms
from multipoint_ctrl.kinematics import robots

SCENARIO = Path(__file__).resolve().parents[2] / "examples" / "iiwa_station.scenario.yaml"
Q_C = np.array(robots.ARMS["iiwa14"].q_home)
HAND_OFFSET = np.array([0.0, 0.0, 0.2])  # [m] in iiwa_link_7: between the WSG's fingertips
PUSH = np.array([0.0, 4.0, -3.0])  # [N], world axes, on the hand point
T_PUSH, T_END = 0.5, 5.5  # [s]: the slowest mode's time constant is ~0.45 s
WSG_WIDTH = 0.05  # [m]


def iiwa_points() -> mpc.MultiPointCompliance:
    """The hand (six rows, world axes) and the elbow's sideways motion: 7 rows, the square case."""
    points = [
        mpc.CompliancePoint(
            "hand", "iiwa_link_7", offset=HAND_OFFSET, axes="spatial", compliance=[1e-3] * 3 + [1e-2] * 3
        ),
        mpc.CompliancePoint("elbow", "iiwa_link_4", axes=[1], compliance=[5e-4]),
    ]
    return mpc.MultiPointCompliance(robots.load("iiwa14"), points, null_compliance=0.1)


def scenario(mode: str):
    text = SCENARIO.read_text().replace("control_mode: torque_only", f"control_mode: {mode}")
    assert f"control_mode: {mode}" in text
    return LoadScenario(data=text)


def build(mode: str, mp: mpc.MultiPointCompliance, controller=None):
    builder = DiagramBuilder()
    station = builder.AddSystem(MakeHardwareStation(scenario(mode), parser_preload_callback=use_bundled_drake_models))
    ctrl = add_compliance_controller(builder, station, mp, Q_C, controller=controller)
    width = builder.AddSystem(ConstantVectorSource([WSG_WIDTH]))
    limit = builder.AddSystem(ConstantVectorSource([40.0]))
    builder.Connect(width.get_output_port(), station.GetInputPort("wsg.position"))
    builder.Connect(limit.get_output_port(), station.GetInputPort("wsg.force_limit"))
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
