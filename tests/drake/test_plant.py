"""drake/plant.py: the arm's URDF edited for Drake, the plant it makes and the joint map's refusals."""

from __future__ import annotations

import warnings
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.systems.framework import DiagramBuilder

import multipoint_ctrl as mpc
from multipoint_ctrl.drake.plant import (
    JointDampingNotice,
    JointMap,
    add_arm_plant,
    root_link,
    urdf_for_drake,
)
from multipoint_ctrl.kinematics import robots


def parsed_plant(robot: mpc.RobotModel, *, weld: bool, extra: str | None = None) -> MultibodyPlant:
    """The robot's URDF parsed as a user might: base welded or not, with an optional free body."""
    plant = MultibodyPlant(0.0)
    parser = Parser(plant)
    text = urdf_for_drake(robot)
    (inst,) = parser.AddModelsFromString(text, "urdf")
    if weld:
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(root_link(text), inst))
    if extra is not None:
        parser.AddModelsFromString(extra, "urdf")
    actuate(plant, robot)
    plant.Finalize()
    return plant


def actuate(plant: MultibodyPlant, robot: mpc.RobotModel) -> None:
    """An actuator on each of the robot's joints that has none from a URDF transmission."""
    have = {plant.get_joint_actuator(a).joint().name() for a in plant.GetJointActuatorIndices()}
    for name in robot.joint_names:
        if name not in have:
            plant.AddJointActuator(f"{name}_motor", plant.GetJointByName(name))


BOX = """<robot name="box"><link name="box"><inertial><mass value="1"/>
<inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link></robot>"""


def test_floating_base_is_refused_with_the_fix(planar6):
    plant = parsed_plant(planar6, weld=False)
    assert plant.num_positions() == 13  # 6 joints + the base's quaternion floating joint
    with pytest.raises(mpc.InputError, match=r"plant: expected .*welded.*base_link.*WeldFrames.*add_arm_plant"):
        JointMap.from_plant(plant, planar6)


def test_free_body_of_another_instance_is_not_the_arms(planar6):
    """A free object in a model instance of its own moves on its own; the map covers the arm's joints."""
    plant = parsed_plant(planar6, weld=True, extra=BOX)
    assert plant.num_positions() == 13
    jm = JointMap.from_plant(plant, planar6)
    assert jm.n_state == 13 + 12 and not jm.identity
    names = [plant.GetJointByName(n).position_start() for n in planar6.joint_names]
    np.testing.assert_array_equal(jm.q_index, names)


def test_free_body_in_the_arms_instance_is_refused(planar6):
    from pydrake.multibody.tree import SpatialInertia

    plant = MultibodyPlant(0.0)
    text = urdf_for_drake(planar6)
    (inst,) = Parser(plant).AddModelsFromString(text, "urdf")
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(root_link(text), inst))
    plant.AddRigidBody("loose_box", inst, SpatialInertia.SolidBoxWithMass(1.0, 0.1, 0.1, 0.1))
    actuate(plant, planar6)
    plant.Finalize()
    with pytest.raises(mpc.InputError, match=r"plant: expected .*arm's model instance.*'loose_box'"):
        JointMap.from_plant(plant, planar6)


def test_undriven_joint_is_refused(panda):
    """The Panda with its finger joints left moving: positions the controller does not drive."""
    plant = MultibodyPlant(0.0)
    text = ET.tostring(ET.parse(robots.urdf_path("panda")).getroot(), encoding="unicode")
    root = ET.fromstring(text)
    for link in root.findall("link"):
        for tag in ("visual", "collision"):
            for c in link.findall(tag):
                link.remove(c)
    (inst,) = Parser(plant).AddModelsFromString(ET.tostring(root, encoding="unicode"), "urdf")
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("panda_link0", inst))
    actuate(plant, panda)
    plant.Finalize()
    with pytest.raises(mpc.InputError, match=r"panda_finger_joint1.*lock"):
        JointMap.from_plant(plant, panda)


def test_welded_plant_is_accepted(planar6):
    jm = JointMap.from_plant(parsed_plant(planar6, weld=True), planar6)
    assert jm.identity and jm.n_state == 12


def scene_plant(robot: mpc.RobotModel, **kwargs: object) -> MultibodyPlant:
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, 0.0)
    add_arm_plant(plant, robot, **kwargs)  # type: ignore[arg-type]
    plant.Finalize()
    return plant


def test_visuals_off_and_on():
    kinova = robots.load("kinova")
    with_visuals = scene_plant(kinova)
    without = scene_plant(kinova, visuals=False)
    sg_count = [p.num_bodies() for p in (with_visuals, without)]
    assert sg_count[0] == sg_count[1]
    text = urdf_for_drake(kinova, visuals=False)
    assert "<visual" not in text and "<visual" in urdf_for_drake(kinova)


def test_clashing_materials_are_renamed():
    """Kinova's URDF defines 'carbon_fiber' twice with two colours; Drake refuses that."""
    root = ET.fromstring(urdf_for_drake(robots.load("kinova")))
    colours: dict[str, set[str]] = {}
    for mat in root.iter("material"):
        c = mat.find("color")
        if c is not None:
            colours.setdefault(mat.get("name", ""), set()).add(c.get("rgba", ""))
    assert all(len(v) == 1 for v in colours.values())


def test_joint_damping_zeroed_with_a_notice_or_kept():
    xarm = robots.load("xarm7")
    np.testing.assert_array_equal(xarm.joint_damping, [10, 10, 5, 5, 5, 2, 2])
    with pytest.warns(JointDampingNotice, match=r"joint1.*10.*joint_damping='urdf'"):
        plant = scene_plant(xarm)
    zero = [plant.GetJointByName(n).default_damping_vector()[0] for n in xarm.joint_names]
    assert zero == [0.0] * 7
    with warnings.catch_warnings():
        warnings.simplefilter("error", JointDampingNotice)
        kept = scene_plant(xarm, joint_damping="urdf")
    np.testing.assert_array_equal(
        [kept.GetJointByName(n).default_damping_vector()[0] for n in xarm.joint_names], [10, 10, 5, 5, 5, 2, 2]
    )
    with pytest.raises(mpc.InputError, match="joint_damping: expected one of"):
        urdf_for_drake(xarm, joint_damping="some")


def test_lock_positions_are_kept_in_drake():
    """A joint locked away from zero: Drake's fixed joint puts the child link where Pinocchio does."""
    path = robots.urdf_path("planar_6link")
    robot = mpc.RobotModel.from_urdf(path, joints=[f"joint{k}" for k in range(2, 7)], lock_positions={"joint1": 0.7})
    plant = scene_plant(robot)
    ctx = plant.CreateDefaultContext()
    q = np.array([0.3, -0.2, 0.5, 0.1, -0.4])
    plant.SetPositions(ctx, q)
    robot.update(q)
    R, p = robot.frame_pose(robot.frame_id("tip"))
    X = plant.GetFrameByName("tip").CalcPoseInWorld(ctx)
    np.testing.assert_allclose(X.translation(), p, atol=1e-12)
    np.testing.assert_allclose(X.rotation().matrix(), R, atol=1e-12)
