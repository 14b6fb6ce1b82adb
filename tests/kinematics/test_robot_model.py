"""RobotModel (kinematics.py): frames, poses, Jacobians and dynamics on Pinocchio.

Poses, Jacobians, mass matrices and gravity are compared with Drake's MultibodyPlant loaded from the
same URDF (an independent implementation), and Jacobians also with central finite differences.
"""

from __future__ import annotations

import logging
import re

import numpy as np
import pinocchio as pin
import pytest

import multipoint_ctrl as mpc
from multipoint_ctrl import RobotModel, notices, robots

EPS = np.finfo(float).eps
H = 1e-5  # central-difference step [rad]: truncation ~ H^2/6 * reach, round-off ~ eps/H * reach

ROBOT_BODIES = {
    "planar_6link": ["link2", "link4", "link6", "tip"],
    "planar_7link": ["link1", "link5", "tip"],
    "panda": ["panda_link3", "panda_link5", "panda_link7", "panda_hand", "panda_hand_tcp"],
}


def fd_tolerance(scale: float) -> float:
    """Error bound of a central difference of a pose of size ``scale`` [m] (10x margin)."""
    return 10.0 * (H**2 / 6.0 + EPS / H) * scale


def central_difference_jacobian(robot: RobotModel, fid: int, q: np.ndarray) -> np.ndarray:
    """6 x nv [v; w] of frame ``fid`` from poses: ``dp/dq`` and ``log3(R(q+h) R(q-h)^T) / 2h``."""
    J = np.empty((6, robot.nv))
    for k in range(robot.nv):
        dq = np.zeros(robot.nv)
        dq[k] = H
        robot.update(q + dq)
        Rp, pp = robot.frame_pose(fid)
        robot.update(q - dq)
        Rm, pm = robot.frame_pose(fid)
        J[:3, k] = (pp - pm) / (2 * H)
        J[3:, k] = pin.log3(Rp @ Rm.T) / (2 * H)
    return J


# ---------------------------------------------------------------------- construction


def test_from_urdf(planar6):
    robot = RobotModel.from_urdf(robots.urdf_path("planar_6link"))
    assert robot.nq == robot.nv == 6
    assert robot.joint_names == [f"joint{i}" for i in range(1, 7)]
    assert {"base_link", "tip", *[f"link{i}" for i in range(1, 7)]} <= set(robot.frame_names)
    assert robot.urdf_path == robots.urdf_path("planar_6link")
    assert "planar_6link" in repr(robot)


def test_from_urdf_missing_file(tmp_path):
    with pytest.raises(mpc.InputError, match="^path") as info:
        RobotModel.from_urdf(tmp_path / "nope.urdf")
    assert isinstance(info.value, ValueError)


@pytest.mark.parametrize(
    "text, match",
    [
        ("not xml at all", r"^path: expected a URDF file \(XML with a <robot> root element\)"),
        ("<sdf version='1.7'><model name='m'/></sdf>", r"^path: expected a URDF file .*got <sdf>"),
        ("<robot name='r'><link name='a'/><joint name='j' type='revolute'><parent link='a'/></joint></robot>", "^path"),
    ],
)
def test_from_urdf_not_a_urdf(tmp_path, text, match):
    path = tmp_path / "arm.urdf"
    path.write_text(text)
    with pytest.raises(mpc.InputError, match=match):
        RobotModel.from_urdf(path)


def test_from_urdf_joints_lock_the_others(planar6):
    """Joints left out are locked at lock_positions (0 by default), as pin.buildReducedModel does."""
    path = robots.urdf_path("planar_6link")
    robot = RobotModel.from_urdf(path, joints=["joint4", "joint2"], lock_positions={"joint1": 0.5})
    assert robot.joint_names == ["joint2", "joint4"]  # the URDF's order, whatever the order given
    assert robot.locked_joints == ("joint1", "joint3", "joint5", "joint6")
    assert robot.lock_positions == {"joint1": 0.5, "joint3": 0.0, "joint5": 0.0, "joint6": 0.0}
    q = np.array([0.3, -0.7])
    robot.update(q)
    full = planar6.copy()
    full.update(np.array([0.5, 0.3, 0.0, -0.7, 0.0, 0.0]))
    for frame in ("link3", "tip"):
        np.testing.assert_allclose(robot.frame_pose(robot.frame_id(frame))[1], full.frame_pose(full.frame_id(frame))[1])
    copy = robot.copy()
    assert copy.locked_joints == robot.locked_joints and copy.lock_positions == robot.lock_positions


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(joints=["joint1", "joint9"]), r"^joints: expected names of the URDF's moving joints .*\['joint9'\]"),
        (dict(joints="joint1"), "^joints: expected a sequence of joint names"),
        (dict(joints=[]), "^joints: expected at least one joint"),
        (dict(joints=["joint1", "joint1"]), "^joints: expected distinct joint names"),
        (dict(joints=["joint1"], lock_positions={"joint1": 0.1}), "^lock_positions: expected names of locked joints"),
        (dict(joints=["joint1"], lock_positions={"joint2": "0.1"}), r"^lock_positions\['joint2'\]: expected a real"),
    ],
)
def test_from_urdf_bad_joints(kwargs, match):
    with pytest.raises(mpc.InputError, match=match):
        RobotModel.from_urdf(robots.urdf_path("planar_6link"), **kwargs)


def test_from_urdf_refuses_a_mimic_joint_among_the_arms():
    """The Panda's finger_joint2 mimics finger_joint1: loaded with every joint, the error says what to do."""
    with pytest.raises(
        mpc.InputError, match=r"^joints: .*'panda_finger_joint2', which mimics 'panda_finger_joint1'.*joints="
    ):
        RobotModel.from_urdf(robots.urdf_path("panda"))


def test_from_urdf_finds_packages_above_the_urdf_and_names_missing_meshes(tmp_path):
    """example-robot-data's URDFs resolve without package_dirs; a copy elsewhere says what it lacks."""
    path = robots.urdf_path("ur5")
    robot = RobotModel.from_urdf(path)
    assert str(robots.example_robot_data_root()) in robot.package_dirs
    moved = tmp_path / "ur5.urdf"
    moved.write_text(path.read_text())
    with pytest.raises(
        mpc.InputError, match=r"^package_dirs: expected folders that hold the URDF's meshes.*package://"
    ):
        RobotModel.from_urdf(moved)
    assert RobotModel.from_urdf(moved, package_dirs=[robots.example_robot_data_root()]).nq == 6
    assert RobotModel.from_urdf(moved, check_meshes=False).nq == 6


def test_model_with_a_free_joint_is_refused():
    model = pin.Model()
    model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "base")
    with pytest.raises(
        mpc.InputError, match=r"^model: expected a fixed-base arm .*'base' \(7 positions, 6 velocities\)"
    ):
        RobotModel(model)


def test_gravity_and_mass_matrix_from_two_threads(panda):
    import threading

    robot = panda.copy()
    rng = np.random.default_rng(3)
    qs = [robots.PANDA_Q_READY + rng.uniform(-0.3, 0.3, 7) for _ in range(2)]
    expected = [(robot.gravity(q), robot.mass_matrix(q)) for q in qs]
    bad = [0, 0]

    def run(k):
        for _ in range(1000):
            g, M = robot.gravity(qs[k]), robot.mass_matrix(qs[k])
            bad[k] += int(not (np.array_equal(g, expected[k][0]) and np.array_equal(M, expected[k][1])))

    threads = [threading.Thread(target=run, args=(k,)) for k in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert bad == [0, 0]


def test_frame_not_found_lists_frames(planar6):
    with pytest.raises(mpc.FrameNotFound) as info:
        planar6.frame_id("link9")
    err = info.value
    assert isinstance(err, KeyError) and isinstance(err, mpc.MultipointCtrlError)
    assert err.name == "link9"
    assert err.frames == planar6.frame_names
    text = str(err)
    assert text.startswith("frame") and "'link9'" in text
    for name in ("link3", "tip", "base_link"):
        assert name in text


def test_copy_is_independent(planar6):
    copy = planar6.copy()
    copy.add_point_frame("extra", "link2", (0.05, 0.0, 0.0))
    assert "extra" in copy.frame_names
    assert "extra" not in planar6.frame_names


@pytest.mark.parametrize("name, parent", [("planar_6link", "link4"), ("panda", "panda_hand")])
def test_add_point_frame(name, parent, rng, random_q):
    """The point frame sits at ``p_WF + R_WF p_FP`` with the parent's orientation (panda_hand: a
    parent frame whose placement on its joint is rotated)."""
    robot = robots.load(name)
    offset = np.array([0.07, -0.02, 0.01])
    fid = robot.add_point_frame("p", parent, offset)
    frame = robot.model.frames[fid]
    assert frame.type == pin.FrameType.OP_FRAME
    pid = robot.frame_id(parent)
    for q in random_q(robot, 3):
        robot.update(q)
        R_WF, p_WF = robot.frame_pose(pid)
        R_WP, p_WP = robot.frame_pose(fid)
        np.testing.assert_allclose(R_WP, R_WF, rtol=0, atol=10 * EPS)
        np.testing.assert_allclose(p_WP, p_WF + R_WF @ offset, rtol=0, atol=10 * EPS)
    with pytest.raises(mpc.InputError, match="^name"):
        robot.add_point_frame("p", parent)
    with pytest.raises(mpc.FrameNotFound):
        robot.add_point_frame("q", "link99")


def test_check_q(planar6):
    with pytest.raises(mpc.ShapeError, match="^q"):
        planar6.check_q(np.zeros(5))
    with pytest.raises(mpc.NotFiniteError, match="^q"):
        planar6.check_q(np.array([0, 0, np.nan, 0, 0, 0]))


# ---------------------------------------------------------------------- kinematics


def test_planar_forward_kinematics_by_hand(planar6, rng):
    """Link i's frame sits at sum_{j<i} 0.2 (cos, sin)(q_1 + .. + q_j), rotated by q_1 + .. + q_i."""
    q = rng.uniform(-np.pi, np.pi, 6)
    robot = planar6.copy()
    robot.update(q)
    angles = np.cumsum(q)
    joints = np.concatenate(([[0.0, 0.0]], np.cumsum(0.2 * np.c_[np.cos(angles), np.sin(angles)], axis=0)))
    for i in range(1, 7):
        R, p = robot.frame_pose(robot.frame_id(f"link{i}"))
        np.testing.assert_allclose(p[:2], joints[i - 1], rtol=0, atol=10 * EPS)
        assert p[2] == pytest.approx(0.0, abs=10 * EPS)
        np.testing.assert_allclose(R, pin.utils.rotate("z", angles[i - 1]), rtol=0, atol=10 * EPS)
    _, p_tip = robot.frame_pose(robot.frame_id("tip"))
    np.testing.assert_allclose(p_tip[:2], joints[6], rtol=0, atol=10 * EPS)


@pytest.mark.parametrize("name", list(ROBOT_BODIES))
def test_frame_jacobian_vs_finite_differences(name, random_q):
    robot = robots.load(name)
    for q in random_q(robot, 3):
        for body in ROBOT_BODIES[name]:
            fid = robot.frame_id(body)
            robot.update(q)
            J = robot.frame_jacobian(fid)
            scale = max(1.0, 2 * np.linalg.norm(robot.frame_pose(fid)[1]))
            J_fd = central_difference_jacobian(robot, fid, q)
            np.testing.assert_allclose(J, J_fd, rtol=0, atol=fd_tolerance(scale), err_msg=f"{name}:{body}")


@pytest.mark.parametrize("name", list(ROBOT_BODIES))
def test_frame_pose_and_jacobian_vs_drake(name, random_q, drake_arm):
    robot = robots.load(name)
    arm = drake_arm(name)
    for q in random_q(robot, 3):
        robot.update(q)
        for body in ROBOT_BODIES[name]:
            fid = robot.frame_id(body)
            R, p = robot.frame_pose(fid)
            R_d, p_d = arm.pose(q, body)
            scale = max(1.0, np.linalg.norm(p))
            tol = 100 * robot.nv * EPS * scale
            np.testing.assert_allclose(R, R_d, rtol=0, atol=tol, err_msg=f"{name}:{body}")
            np.testing.assert_allclose(p, p_d, rtol=0, atol=tol, err_msg=f"{name}:{body}")
            np.testing.assert_allclose(
                robot.frame_jacobian(fid),
                arm.jacobian(q, body, np.zeros(3)),
                rtol=0,
                atol=tol,
                err_msg=f"{name}:{body}",
            )


def test_update_cache_follows_q(planar7, rng):
    """Forward kinematics are cached per q; a new q (also one changed in place) recomputes."""
    robot = planar7.copy()
    fid = robot.frame_id("tip")
    fresh = pin.Model(robot.model)
    data = fresh.createData()

    def reference(q):
        pin.computeJointJacobians(fresh, data, q)
        pin.updateFramePlacements(fresh, data)
        return pin.getFrameJacobian(fresh, data, fid, pin.LOCAL_WORLD_ALIGNED)

    q1, q2 = rng.uniform(-np.pi, np.pi, (2, robot.nq))
    q = q1.copy()
    for target in (q1, q2, q1):
        q[:] = target  # the same array, changed in place
        robot.update(q)
        np.testing.assert_allclose(robot.frame_jacobian(fid), reference(target), rtol=0, atol=10 * EPS)


# ---------------------------------------------------------------------- dynamics


def test_planar_mass_matrix_table1_by_hand(planar6):
    """At q = 0 (arm straight along x), from Table 1 (l 0.2, m 1.57, c 0.1, I_zz 10e-3):
    ``M_ij = sum_{k >= max(i,j)} I + m (x_k - x_i)(x_k - x_j)`` with ``x_k`` the centre of mass of
    link k and ``x_i`` the position of joint i."""
    l, mass, c, izz = 0.2, 1.57, 0.1, 10.0e-3
    joints = l * np.arange(6)
    coms = joints + c
    M_hand = np.zeros((6, 6))
    for i in range(6):
        for j in range(6):
            ks = range(max(i, j), 6)
            M_hand[i, j] = sum(izz + mass * (coms[k] - joints[i]) * (coms[k] - joints[j]) for k in ks)
    M = planar6.mass_matrix(np.zeros(6))
    np.testing.assert_allclose(M, M_hand, rtol=100 * EPS, atol=0)
    assert M[5, 5] == pytest.approx(izz + mass * c**2, rel=100 * EPS)


@pytest.mark.parametrize("name", list(ROBOT_BODIES))
def test_mass_matrix_and_gravity_vs_drake(name, random_q, drake_arm):
    robot = robots.load(name)
    arm = drake_arm(name)
    for q in random_q(robot, 3):
        M = robot.mass_matrix(q)
        np.testing.assert_array_equal(M, M.T)  # exact: the upper triangle mirrored (np.where)
        M_d = arm.mass_matrix(q)
        np.testing.assert_allclose(M, M_d, rtol=0, atol=100 * robot.nv * EPS * np.abs(M_d).max())
        g = robot.gravity(q)
        g_d = -arm.gravity_forces(q)  # Drake: the force gravity applies; ours: the torque that holds it
        np.testing.assert_allclose(g, g_d, rtol=0, atol=100 * robot.nv * EPS * max(1.0, np.abs(g_d).max()))
        if name.startswith("planar"):
            np.testing.assert_allclose(g, 0.0, atol=100 * EPS)  # gravity (-z) along the joint axes
        else:
            assert np.abs(g).max() > 1.0  # the Panda works against gravity


def test_dynamics_do_not_disturb_kinematics(planar6, rng):
    robot = planar6.copy()
    fid = robot.frame_id("tip")
    q1, q2 = rng.uniform(-np.pi, np.pi, (2, 6))
    robot.update(q1)
    before = robot.frame_jacobian(fid).copy()
    robot.mass_matrix(q2)
    robot.gravity(q2)
    np.testing.assert_array_equal(robot.frame_jacobian(fid), before)  # not recomputed: exact


# ---------------------------------------------------------------------- arms users bring (tiny URDFs)


def tiny_arm(
    tmp_path,
    *,
    tool: str = "<joint name='tool0' type='fixed'><parent link='link2'/><child link='tool0'/>"
    "<origin xyz='0.5 0 0'/></joint><link name='tool0'/>",
    effort: float = 30.0,
    extra: str = "",
) -> str:
    """A two-joint spatial arm: joint1 about z, joint2 (the shoulder) about y at 0.3 m, a 10 kg link2
    whose centre of mass is 0.47 m out along x (46.1 N m of gravity at joint2 with q = 0), effort limits
    ``effort`` [N m], joint limits +-2 rad; ``tool`` adds a frame, ``extra`` more joints and links."""
    text = f"""<robot name='tiny'>
      <link name='base_link'/>
      <link name='link1'><inertial><mass value='1'/>
        <inertia ixx='0.01' iyy='0.01' izz='0.01' ixy='0' ixz='0' iyz='0'/></inertial></link>
      <link name='link2'><inertial><origin xyz='0.47 0 0'/><mass value='10'/>
        <inertia ixx='0.01' iyy='0.01' izz='0.01' ixy='0' ixz='0' iyz='0'/></inertial></link>
      <joint name='joint1' type='revolute'><parent link='base_link'/><child link='link1'/><axis xyz='0 0 1'/>
        <limit lower='-2' upper='2' effort='{effort}' velocity='1'/></joint>
      <joint name='joint2' type='revolute'><parent link='link1'/><child link='link2'/><origin xyz='0 0 0.3'/>
        <axis xyz='0 1 0'/><limit lower='-2' upper='2' effort='{effort}' velocity='1'/></joint>
      {tool}
      {extra}
    </robot>"""
    path = tmp_path / "tiny.urdf"
    path.write_text(text)
    return str(path)


def test_ambiguous_frame_name_resolves_to_the_body(tmp_path):
    """'tool0' is both a link (a BODY frame) and a fixed joint (a FIXED_JOINT frame): the body wins."""
    robot = RobotModel.from_urdf(tiny_arm(tmp_path))
    matches = [f for f in robot.model.frames if f.name == "tool0"]
    assert {f.type for f in matches} == {pin.FrameType.BODY, pin.FrameType.FIXED_JOINT}
    fid = robot.frame_id("tool0")
    assert robot.model.frames[fid].type == pin.FrameType.BODY
    assert robot.model.frames[robot.frame_id("tool0", frame_type="fixed_joint")].type == pin.FrameType.FIXED_JOINT
    assert robot.frame_names.count("tool0") == 1
    assert len(robot.frame_names) == len(set(robot.frame_names))
    with pytest.raises(mpc.FrameNotFound, match=r"^frame: expected a frame of type 'op_frame' named 'tool0'"):
        robot.frame_id("tool0", frame_type="op_frame")
    with pytest.raises(mpc.InputError, match=r"^frame_type: expected one of 'body', 'joint', .*got 'link'"):
        robot.frame_id("tool0", frame_type="link")
    # a point on it, and the Drake layer's name for it
    p = mpc.CompliancePoint("hand", "tool0", axes="translation", compliance=[1e-3] * 3)
    mp = mpc.MultiPointCompliance(robot, [p], null_compliance=0.1)
    assert mp.jacobian(np.array([0.2, 0.3])).shape == (3, 2)


def test_ambiguous_frame_name_without_a_body_is_a_clear_error(tmp_path):
    """A revolute joint and a fixed joint cannot share a name, but a joint and an added frame can."""
    robot = RobotModel.from_urdf(tiny_arm(tmp_path))
    robot.model.addFrame(pin.Frame("joint2", 2, 0, pin.SE3.Identity(), pin.FrameType.OP_FRAME), False)
    robot.data = robot.model.createData()
    with pytest.raises(
        mpc.InputError, match=r"^frame: expected a frame name that names one frame, got 'joint2', which names 2 "
    ) as info:
        robot.frame_id("joint2")
    assert "frame_type=" in str(info.value) and "Several frames" not in str(info.value)
    assert robot.model.frames[robot.frame_id("joint2", frame_type="joint")].type == pin.FrameType.JOINT


def test_frame_pose_and_jacobian_take_names(planar6, rng):
    robot = planar6.copy()
    q = rng.uniform(-1, 1, 6)
    robot.update(q)
    fid = robot.frame_id("tip")
    R, p = robot.frame_pose("tip")
    R_id, p_id = robot.frame_pose(fid)
    np.testing.assert_array_equal(R, R_id)
    np.testing.assert_array_equal(p, p_id)
    np.testing.assert_array_equal(robot.frame_jacobian("tip"), robot.frame_jacobian(fid))
    with pytest.raises(mpc.FrameNotFound, match="^frame: expected one of the model's frames, got 'tool9'"):
        robot.frame_pose("tool9")
    with pytest.raises(mpc.InputError, match=r"^frame: expected a frame name or index \(0\.\.15\), got 2\.5"):
        robot.frame_jacobian(2.5)


ROBOT_LOGGER = "multipoint_ctrl.kinematics.robot_model"


@pytest.fixture
def told(caplog):
    """The notices logged by robot_model during the test (each cause afresh)."""
    notices.forget()
    caplog.set_level(logging.WARNING, logger=ROBOT_LOGGER)
    yield lambda: [r for r in caplog.records if r.name == ROBOT_LOGGER]
    notices.forget()


def test_joint_limits_refuse_q_c_and_tell_of_q0(tmp_path, told):
    robot = RobotModel.from_urdf(tiny_arm(tmp_path))
    np.testing.assert_array_equal(robot.check_within_limits(np.array([2.0, -2.0]), "q_c"), [2.0, -2.0])
    with pytest.raises(mpc.JointLimitError) as info:
        robot.check_within_limits(np.array([0.1, 2.5]), "q_c")
    err = info.value
    assert isinstance(err, mpc.InputError)
    assert str(err) == (
        "q_c: expected joint positions within the URDF's limits [rad or m], got 'joint2' = 2.5 beyond its upper limit 2"
    )
    assert err.violations == [("joint2", "upper", 2.0, 2.5)]
    assert robot.limit_violations(np.array([-2.1, 0.0])) == [("joint1", "lower", -2.0, -2.1)]
    assert robot.notice_outside_limits(np.array([-2.1, 0.0]), "q0")
    assert not robot.notice_outside_limits(np.array([-2.1, 0.0]), "q0")  # once per cause
    assert not robot.notice_outside_limits(np.zeros(2), "q0")
    (record,) = told()
    assert record.notice == "JointLimitNotice"
    assert record.getMessage().startswith("tiny: q0 lies outside the URDF's joint limits: 'joint1' = -2.1 beyond its")
    kinova = robots.load("kinova")  # continuous joints have no limits
    assert kinova.limit_violations(np.array([10.0, 2.9, 1.3, -20.0, 1.4, 0.2])) == []


def test_gravity_beyond_the_effort_limits_is_told(tmp_path, told):
    """The shoulder (joint2) holds 10 kg at 0.47 m: 46.1 N m against a 30 N m limit at q = 0."""
    robot = RobotModel.from_urdf(tiny_arm(tmp_path))
    np.testing.assert_array_equal(robot.effort_limits, [30.0, 30.0])
    over = robot.gravity_beyond_effort(np.zeros(2))
    assert list(over) == ["joint2"]
    g, limit = over["joint2"]
    assert g == pytest.approx(-10 * 9.81 * 0.47, rel=1e-12) and limit == 30.0  # holds it up: about -y
    assert robot.gravity_beyond_effort(np.array([0.0, np.pi / 2])) == {}  # the link hangs straight
    assert robot.notice_gravity_beyond_effort(np.zeros(2), "q_c")
    (record,) = told()
    assert record.notice == "GravityEffortNotice"
    assert re.match(
        r"^tiny: holding q_c against gravity needs 'joint2' 46\.1 N m > its effort limit 30 N m", record.getMessage()
    )
    strong = RobotModel.from_urdf(tiny_arm(tmp_path, effort=50.0))
    assert strong.gravity_beyond_effort(np.zeros(2)) == {}
    for name in ("panda", "ur5", "xarm7", "kinova", "tiago_arm"):  # the known arms hold their home pose
        arm = robots.load(name)
        assert arm.gravity_beyond_effort(np.array(robots.ARMS[name].q_home)) == {}, name


def test_from_urdf_tells_which_joints_it_took_with_a_gripper(tmp_path, told):
    gripper = """<link name='finger'/>
      <joint name='gripper_finger_joint' type='prismatic'><parent link='tool0'/><child link='finger'/>
        <axis xyz='0 1 0'/><limit lower='0' upper='0.04' effort='20' velocity='0.1'/></joint>"""
    path = tiny_arm(tmp_path, extra=gripper)
    robot = RobotModel.from_urdf(path)
    assert robot.joint_names == ["joint1", "joint2", "gripper_finger_joint"]
    (record,) = told()
    assert record.notice == "ArmJointsNotice"
    text = record.getMessage()
    assert text.startswith("tiny: took every moving joint as the arm (q): ['joint1', 'joint2', 'gripper_finger_joint']")
    assert "'gripper_finger_joint' (a gripper, finger or wheel joint by its name)" in text
    assert "joints=['joint1', 'joint2']" in text
    RobotModel.from_urdf(path, joints=["joint1", "joint2"])
    RobotModel.from_urdf(tiny_arm(tmp_path))
    assert len(told()) == 1  # chosen joints, or no such joint: nothing to tell


def test_gravity_free_arms(tmp_path, planar6):
    """The paper's arms turn about the vertical: gravity never loads them; the spatial ones it does."""
    assert planar6.gravity_free and robots.load("planar_7link").gravity_free
    assert not RobotModel.from_urdf(tiny_arm(tmp_path)).gravity_free
    assert not robots.load("ur5").gravity_free
