"""drake/plant.py: the arm's URDF edited for Drake, the plant it makes and the joint map's refusals."""

from __future__ import annotations

import logging
import re
import warnings
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.systems.framework import DiagramBuilder

import multipoint_ctrl as mpc
from multipoint_ctrl import notices
from multipoint_ctrl.drake.plant import (
    JointDampingNotice,
    JointMap,
    add_arm_plant,
    root_link,
    urdf_for_drake,
)
from multipoint_ctrl.kinematics import robots

PLANT_LOGGER = "multipoint_ctrl.drake.plant"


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


def panda_with_welded_fingers(panda: mpc.RobotModel) -> MultibodyPlant:
    """The Panda's URDF as Drake parses it, its fingers locked the Drake way: RemoveJoint + WeldFrames.

    The removed joints leave gaps in the plant's joint indices (JointIndex 10 and 11 are gone)."""
    from pydrake.math import RigidTransform

    plant = MultibodyPlant(0.0)
    root = ET.parse(robots.urdf_path("panda")).getroot()
    for link in root.findall("link"):
        for tag in ("visual", "collision"):
            for c in link.findall(tag):
                link.remove(c)
    for joint in root.findall("joint"):  # Drake makes a mimic a constraint, which RemoveJoint refuses
        for c in joint.findall("mimic"):
            joint.remove(c)
    (inst,) = Parser(plant).AddModelsFromString(ET.tostring(root, encoding="unicode"), "urdf")
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("panda_link0", inst))
    for name in robots.PANDA_FINGER_JOINTS:
        joint = plant.GetJointByName(name)
        parent, child = joint.frame_on_parent(), joint.frame_on_child()
        plant.RemoveJoint(joint)
        plant.WeldFrames(parent, child, RigidTransform())
    actuate(plant, panda)
    plant.Finalize()
    return plant


def test_joints_removed_and_welded_leave_gaps_the_map_skips(panda):
    """A plant with removed joints: its indices have gaps, and the map and the controller take it."""
    from multipoint_ctrl.drake import MultiPointComplianceController

    plant = panda_with_welded_fingers(panda)
    indices = [int(i) for i in plant.GetJointIndices()]
    assert len(indices) < plant.num_joints() or max(indices) >= len(indices)  # gaps
    jm = JointMap.from_plant(plant, panda)
    assert jm.identity  # the seven arm joints, in order, and nothing else moves
    hand = mpc.CompliancePoint("hand", "panda_hand_tcp", axes="spatial", compliance=[2e-3] * 3 + [2e-2] * 3)
    mp = mpc.MultiPointCompliance(panda, [hand], null_compliance=0.05)
    ctrl = MultiPointComplianceController(mp, robots.PANDA_Q_READY, plant=plant)
    assert ctrl.get_output_port_actuation().size() == 7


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


def test_joint_damping_zeroed_with_a_notice_or_kept(caplog):
    """Zeroed with one notice in one line on the module's logger, once per arm; kept without one."""
    xarm = robots.load("xarm7")
    np.testing.assert_array_equal(xarm.joint_damping, [10, 10, 5, 5, 5, 2, 2])
    notices.forget()
    with caplog.at_level(logging.WARNING, logger=PLANT_LOGGER), warnings.catch_warnings():
        warnings.simplefilter("error")  # a notice is no Python warning
        plant = scene_plant(xarm)
        scene_plant(xarm)  # the same arm again: the cause was told
    records = [r for r in caplog.records if r.name == PLANT_LOGGER]
    assert len(records) == 1 and records[0].notice == "JointDampingNotice"
    text = records[0].getMessage()
    assert "\n" not in text and "{" not in text, text  # one line, no dict of joints
    assert re.search(r"^xarm7: .*damping of 7 of its 7 joints \(2-10 N m s/rad\).*joint_damping='urdf'", text), text
    zero = [plant.GetJointByName(n).default_damping_vector()[0] for n in xarm.joint_names]
    assert zero == [0.0] * 7
    with notices.raising():
        with pytest.raises(JointDampingNotice, match="^xarm7: "):
            scene_plant(xarm)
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


def test_a_relative_mesh_path_becomes_a_file_uri_drake_loads(tmp_path):
    """A mesh named by a path relative to the URDF (no package://): Drake takes no bare path in a string."""
    import shutil

    (tmp_path / "meshes").mkdir()
    shutil.copy(robots.urdf_dir() / "fr3" / "meshes" / "link1_coll.stl", tmp_path / "meshes" / "link.stl")
    text = robots.urdf_path("planar_6link").read_text()
    text = text.replace(
        '<link name="link1">',
        '<link name="link1"><visual><geometry><mesh filename="meshes/link.stl"/></geometry></visual>',
        1,
    )
    (tmp_path / "arm.urdf").write_text(text)
    arm = mpc.RobotModel.from_urdf(tmp_path / "arm.urdf")
    edited = urdf_for_drake(arm)
    assert (tmp_path / "meshes" / "link.stl").resolve().as_uri() in edited
    plant = scene_plant(arm)
    assert plant.num_bodies() > arm.nv


def test_the_iiwas_reflected_rotor_inertia_reaches_drake_as_pinocchios_armature():
    # the URDF's <drake:rotor_inertia> and <drake:gear_ratio> must survive the edit (their namespace
    # prefix too): Drake's M(q) and Pinocchio's (armature included) are then the same matrix
    robot = mpc.robots.load("iiwa14")
    plant = MultibodyPlant(0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        add_arm_plant(plant, robot, visuals=False)
    plant.Finalize()
    ctx = plant.CreateDefaultContext()
    q = np.array(robots.ARMS["iiwa14"].q_home) + 0.2
    plant.SetPositions(ctx, q)
    assert np.max(robot.model.armature) > 1.0  # 0.0001321 kg m^2 x 160^2 on joints 1-4
    np.testing.assert_allclose(plant.CalcMassMatrix(ctx), robot.mass_matrix(q), atol=1e-9)
