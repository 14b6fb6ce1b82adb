"""JointMap on plants users build with several model instances: an iiwa, a WSG gripper, free objects, two arms.

The plants are parsed from Drake's own files (``package://drake_models/...``, the bundled copy) as a
station's scenario adds them; each map is checked against the plant's own per-instance ports.
"""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant

import multipoint_ctrl as mpc
from multipoint_ctrl.drake.models import IIWA14_URL, WSG_URL, use_bundled_drake_models
from multipoint_ctrl.drake.plant import JointMap
from multipoint_ctrl.kinematics import robots

BOX = """<robot name="brick"><link name="brick"><inertial><mass value="0.2"/>
<inertia ixx="1e-4" iyy="1e-4" izz="1e-4" ixy="0" ixz="0" iyz="0"/></inertial></link></robot>"""


@pytest.fixture(scope="module")
def iiwa() -> mpc.RobotModel:
    return robots.load("iiwa14")


def station_like(*, arms=("iiwa",), wsg=True, brick=True, brick_first=False) -> MultibodyPlant:
    """An iiwa (or two), a WSG welded to the first one's flange and a free brick, as a scenario lays them out."""
    plant = MultibodyPlant(1e-3)
    parser = Parser(plant)
    use_bundled_drake_models(parser)
    if brick and brick_first:
        parser.AddModelsFromString(BOX, "urdf")
    for k, name in enumerate(arms):
        parser.SetAutoRenaming(True)
        (inst,) = parser.AddModels(url=IIWA14_URL)
        plant.RenameModelInstance(inst, name)
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base", inst), RigidTransform([0, 0.8 * k, 0]))
    if wsg:
        (w,) = parser.AddModels(url=WSG_URL)
        plant.RenameModelInstance(w, "wsg")
        plant.WeldFrames(
            plant.GetFrameByName("iiwa_link_7", plant.GetModelInstanceByName(arms[0])), plant.GetFrameByName("body", w)
        )
    if brick and not brick_first:
        parser.AddModelsFromString(BOX, "urdf")
    plant.Finalize()
    return plant


def check_against_ports(plant: MultibodyPlant, jm: JointMap, robot: mpc.RobotModel, instance, rng) -> None:
    """A random state and a torque through the map land where the plant's ports put them."""
    context = plant.CreateDefaultContext()
    x = rng.normal(size=plant.num_multibody_states())
    plant.SetPositionsAndVelocities(context, x)
    state = plant.get_state_output_port(instance).Eval(context) if jm.n_state < x.size else x
    joints = [plant.GetJointByName(n, instance) for n in robot.joint_names]
    q = np.array([j.GetOnePosition(context) for j in joints])
    v = np.array([j.GetOneVelocity(context) for j in joints])
    np.testing.assert_array_equal(state[jm.q_index], q)
    np.testing.assert_array_equal(state[jm.v_index], v)
    tau = np.arange(1.0, robot.nv + 1)  # joint order
    u = tau[jm.u_index]  # the actuation vector of the map's layout
    for a in plant.GetJointActuatorIndices(instance):
        actuator = plant.get_joint_actuator(a)
        k = robot.joint_names.index(actuator.joint().name())
        if jm.n_actuation == plant.num_actuated_dofs(instance):
            full = np.zeros(plant.num_actuated_dofs())
            plant.SetActuationInArray(instance, u, full)
        else:
            full = u
        assert actuator.get_actuation_vector(full)[0] == tau[k]


def test_the_arm_by_model_instance_is_its_own_ports(iiwa, rng):
    """The layout of a station's ``iiwa.state_estimated`` (14) and ``iiwa.torque`` (7), by index or by name."""
    plant = station_like(brick_first=True)
    instance = plant.GetModelInstanceByName("iiwa")
    for given in (instance, "iiwa"):
        jm = JointMap.from_plant(plant, iiwa, given)
        assert (jm.n_state, jm.n_actuation, jm.identity) == (14, 7, True)
    check_against_ports(plant, jm, iiwa, instance, rng)


def test_the_full_layout_refuses_another_instances_actuators(iiwa):
    """The WSG's actuators are in the plant's full actuation vector: the controller cannot fill them."""
    plant = station_like()
    with pytest.raises(mpc.InputError, match=r"actuators only on the joints of mp.robot.*'wsg'.*model_instance='iiwa'"):
        JointMap.from_plant(plant, iiwa)


def test_the_full_layout_with_a_free_object_parsed_first(iiwa, rng):
    """The arm found by its joint names; the brick's seven positions come first, so the map is no identity."""
    plant = station_like(wsg=False, brick_first=True)
    jm = JointMap.from_plant(plant, iiwa)
    assert jm.n_state == plant.num_multibody_states() == 14 + 13 and not jm.identity
    check_against_ports(plant, jm, iiwa, plant.GetModelInstanceByName("iiwa"), rng)


def test_two_arms_need_the_instance(iiwa, rng):
    plant = station_like(arms=("iiwa_left", "iiwa_right"), wsg=False)
    with pytest.raises(
        mpc.InputError, match=r"model_instance: expected one model instance.*got 2.*'iiwa_left', 'iiwa_right'"
    ):
        JointMap.from_plant(plant, iiwa)
    right = plant.GetModelInstanceByName("iiwa_right")
    jm = JointMap.from_plant(plant, iiwa, "iiwa_right")
    check_against_ports(plant, jm, iiwa, right, rng)


def test_an_instance_that_is_not_the_arm(iiwa):
    plant = station_like()
    with pytest.raises(
        mpc.InputError, match=r"model_instance: expected one of the plant's model instances \[.*'wsg'.*\], got 'iwa'"
    ):
        JointMap.from_plant(plant, iiwa, "iwa")
    with pytest.raises(
        mpc.InputError,
        match=r"model_instance: expected the instance that holds.*got 'wsg', which lacks \['iiwa_joint_1'",
    ):
        JointMap.from_plant(plant, iiwa, "wsg")
    with pytest.raises(
        mpc.InputError, match=r"model_instance: expected a ModelInstanceIndex or a model instance name, got int"
    ):
        JointMap.from_plant(plant, iiwa, 2)
    with pytest.raises(mpc.InputError, match=r"plant: expected a pydrake MultibodyPlant, got str"):
        JointMap.from_plant("plant", iiwa, "iiwa")


def test_the_controller_drives_the_arm_it_is_given(iiwa, rng):
    """Two arms in one plant: the controller takes the one named, on that instance's own ports."""
    from multipoint_ctrl.drake import MultiPointComplianceController

    plant = station_like(arms=("iiwa_left", "iiwa_right"), wsg=False)
    hand = mpc.CompliancePoint("hand", "iiwa_link_7", axes="translation", compliance=[1e-3] * 3)
    mp = mpc.MultiPointCompliance(iiwa, [hand], null_compliance=0.1)
    q_c = np.array(robots.ARMS["iiwa14"].q_home)
    with pytest.raises(mpc.InputError, match=r"model_instance: expected one model instance.*got 2"):
        MultiPointComplianceController(mp, q_c, plant=plant)
    ctrl = MultiPointComplianceController(mp, q_c, plant=plant, model_instance="iiwa_right")
    right = plant.GetModelInstanceByName("iiwa_right")
    assert ctrl.get_input_port_estimated_state().size() == plant.get_state_output_port(right).size()
    assert ctrl.get_output_port_actuation().size() == plant.get_actuation_input_port(right).size()
    check_against_ports(plant, ctrl.joint_map, iiwa, right, rng)
    # at q_c at rest, the torque is zero; off it, the spring pulls back (the map puts q where the law reads it)
    context = ctrl.CreateDefaultContext()
    x = np.concatenate([q_c, np.zeros(7)])
    ctrl.get_input_port_estimated_state().FixValue(context, x)
    np.testing.assert_allclose(ctrl.get_output_port_actuation().Eval(context), 0.0, atol=1e-9)
    x[:7] += 0.01
    ctrl.get_input_port_estimated_state().FixValue(context, x)
    tau = ctrl.get_output_port_actuation().Eval(context)
    np.testing.assert_allclose(tau, -ctrl.K_equilibrium @ np.full(7, 0.01), rtol=1e-9, atol=1e-12)
    with pytest.raises(mpc.InputError, match=r"^model_instance: expected None without a plant"):
        MultiPointComplianceController(mp, q_c, model_instance="iiwa_right")
