"""robots.py: the paper's planar arms (Table 1) and the serial arms of example-robot-data."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import multipoint_ctrl as mpc
from multipoint_ctrl.kinematics import robots

# Table 1 of the paper; the moment of inertia read as 10.0e-3 kg m^2 (DESIGN.md section 2).
LINK_LENGTH, LINK_MASS, LINK_COM, LINK_IZZ = 0.2, 1.57, 0.1, 10.0e-3


@pytest.mark.parametrize("name, n", [("planar_6link", 6), ("planar_7link", 7)])
def test_planar_arms(name, n):
    robot = robots.load(name)
    assert isinstance(robot, mpc.RobotModel)
    assert robot.name == name
    assert robot.nq == robot.nv == n
    assert robot.joint_names == [f"joint{i}" for i in range(1, n + 1)]
    assert {"base_link", "tip", *[f"link{i}" for i in range(1, n + 1)]} <= set(robot.frame_names)
    assert robot.urdf_path == robots.urdf_path(name) and robot.urdf_path.is_file()


@pytest.mark.parametrize("name, n", [("planar_6link", 6), ("planar_7link", 7)])
def test_planar_links_follow_table1(name, n):
    model = robots.load(name).model
    for i in range(1, n + 1):
        joint = model.joints[i]
        assert joint.shortname() == "JointModelRZ"  # revolute about z
        inertia = model.inertias[i]
        assert inertia.mass == pytest.approx(LINK_MASS)
        np.testing.assert_allclose(inertia.lever, [LINK_COM, 0, 0])
        assert inertia.inertia[2, 2] == pytest.approx(LINK_IZZ)  # about the centre of mass
        expected = [0.0, 0, 0] if i == 1 else [LINK_LENGTH, 0, 0]
        np.testing.assert_allclose(model.jointPlacements[i].translation, expected)
        np.testing.assert_allclose(model.jointPlacements[i].rotation, np.eye(3))
    tip = model.frames[model.getFrameId("tip")]
    assert tip.parentJoint == n
    np.testing.assert_allclose(tip.placement.translation, [LINK_LENGTH, 0, 0])


def test_planar_reach(planar6):
    """Straight along x, the tip is at 6 x 0.2 m."""
    robot = planar6.copy()
    robot.update(np.zeros(6))
    _, p = robot.frame_pose(robot.frame_id("tip"))
    np.testing.assert_allclose(p, [6 * LINK_LENGTH, 0, 0], atol=1e-15)


def test_panda_has_seven_joints(panda):
    assert panda.nq == panda.nv == 7
    assert panda.joint_names == [f"panda_joint{i}" for i in range(1, 8)]
    assert set(panda.locked_joints) == {"panda_finger_joint1", "panda_finger_joint2"}
    assert not set(panda.locked_joints) & set(panda.joint_names)
    for frame in ("panda_link0", "panda_link4", "panda_hand", "panda_hand_tcp"):
        panda.frame_id(frame)
    assert panda.urdf_path.is_file()
    assert any((Path(p) / "example-robot-data").is_dir() for p in panda.package_dirs)


def test_panda_ready_pose(panda):
    q = robots.PANDA_Q_READY
    assert q.shape == (7,)
    assert np.all(q > panda.q_lower) and np.all(q < panda.q_upper)
    robot = panda.copy()
    robot.update(q)
    J = robot.frame_jacobian(robot.frame_id("panda_hand"))
    assert np.linalg.matrix_rank(J) == 6  # away from singularities


def test_panda_fingers_locked_at_zero(panda):
    """The reduced model is the full one with the fingers at 0: same hand pose."""
    full = pin.buildModelFromUrdf(str(robots.urdf_path("panda")))
    data = full.createData()
    q = robots.PANDA_Q_READY
    q_full = pin.neutral(full)
    for i, name in enumerate(panda.joint_names):
        q_full[full.joints[full.getJointId(name)].idx_q] = q[i]
    assert np.all(q_full[[full.joints[full.getJointId(j)].idx_q for j in panda.locked_joints]] == 0)
    pin.framesForwardKinematics(full, data, q_full)
    robot = panda.copy()
    robot.update(q)
    _, p = robot.frame_pose(robot.frame_id("panda_hand"))
    np.testing.assert_allclose(p, data.oMf[full.getFrameId("panda_hand")].translation, atol=1e-14)


@pytest.mark.parametrize("name", ["planar_6link", "planar_7link"])
def test_drake_makes_one_actuator_per_joint(name, drake_arm):
    """The bundled URDFs carry ``<transmission>``s, so Drake makes actuators (JointStiffnessController
    needs them). (example-robot-data's panda.urdf has none: the Drake layer adds the Panda's.)"""
    arm = drake_arm(name)
    n = robots.load(name).nv
    assert arm.plant.num_actuators() == n
    actuated = {arm.plant.get_joint_actuator(i).joint().name() for i in arm.plant.GetJointActuatorIndices()}
    assert set(robots.load(name).joint_names) <= actuated


def test_load_gives_independent_models():
    a, b = robots.load("planar_6link"), robots.load("planar_6link")
    a.add_point_frame("extra", "link2")
    assert "extra" not in b.frame_names
    assert "extra" not in robots.load("planar_6link").frame_names


@pytest.mark.parametrize("name", ["planar_8link", "Panda", "", "ur7"])
def test_unknown_robot(name):
    for fn in (robots.load, robots.urdf_path):
        with pytest.raises(mpc.UnknownRobotError) as info:
            fn(name)
        err = info.value
        assert isinstance(err, KeyError) and isinstance(err, mpc.MultipointCtrlError)
        text = str(err)
        assert text.startswith("name") and repr(name) in text
        for known in robots.NAMES:
            assert known in text
        assert err.known == list(robots.NAMES)


def test_bundled_urdf_dir():
    d = robots.urdf_dir()
    assert (d / "planar_6link.urdf").is_file() and (d / "planar_7link.urdf").is_file()
    assert (robots.example_robot_data_root() / "example-robot-data").is_dir()


@pytest.mark.parametrize("name", robots.NAMES)
def test_known_arms_load_and_take_points_without_a_notice(name):
    """Every known arm at its home pose: inside its limits, gravity within its efforts, its end frame
    and a point on it with six rows (full rank at every configuration); a notice would raise here."""
    from multipoint_ctrl import notices

    arm = robots.ARMS[name]
    with notices.raising():
        robot = robots.load(name)
        q = robot.check_within_limits(np.array(arm.q_home), "q_home")
        robot.notice_gravity_beyond_effort(q, "q_home")
        axes = "planar" if name.startswith("planar") else "spatial"
        hand = mpc.CompliancePoint("hand", arm.end_frame, axes=axes, compliance=[1e-3] * (3 if axes == "planar" else 6))
        sol = mpc.MultiPointCompliance(robot, [hand], null_compliance=0.1).solve(q)
    assert sol.K_joint is not None and np.linalg.eigvalsh(sol.K_joint).min() > 0
