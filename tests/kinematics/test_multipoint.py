"""MultiPointCompliance, impedance_torque and modal_damping (controller.py).

Point Jacobians are checked, for every kind of task frame, against central finite differences of
the point poses (computed here from the parent frame's pose and the offset, not through the point
frames the controller adds) and against Drake's ``CalcJacobianSpatialVelocity`` on the same URDF.
The paper's six-link experiment (Fig. 3) is checked for what multi-point control promises: zero
cross-compliance between the end-point and the virtual point, which end-point-only (Salisbury's
active stiffness) control does not give.
"""

from __future__ import annotations

import dataclasses
import logging
import sys
import threading

import numpy as np
import pinocchio as pin
import pytest
import scipy.linalg

import multipoint_ctrl as mpc
from multipoint_ctrl import CompliancePoint, MultiPointCompliance, impedance_torque, modal_damping, notices
from multipoint_ctrl.apps.scenarios import rot_z
from multipoint_ctrl.errors import TaskFrameError
from multipoint_ctrl.kinematics import robots

EPS = np.finfo(float).eps
H = 1e-5  # central-difference step [rad]


def fd_tolerance(scale: float) -> float:
    """Bound on a central difference of a pose of size ``scale`` [m]: truncation H^2/6 times the third
    derivative (<= scale for revolute joints) plus round-off eps/H, with a 10x margin."""
    return 10.0 * (H**2 / 6.0 + EPS / H) * scale


# ---------------------------------------------------------------------- point sets, every task frame

R_FIXED_PANDA = pin.utils.rpyToMatrix(0.3, -0.5, 1.1)


def planar_points(n_links: int) -> list[CompliancePoint]:
    return [
        CompliancePoint("end", "tip", axes="planar", compliance=[0.05, 0.01, 0.01]),
        CompliancePoint(
            "fixed",
            "link3",
            offset=(0.1, 0.0, 0.0),
            axes="planar",
            compliance=[0.05, 0.01, 0.01],
            task_frame=rot_z(0.4),
        ),
        CompliancePoint(
            "local",
            f"link{n_links - 1}",
            offset=(0.05, 0.02, 0.0),
            axes="planar",
            compliance=[0.02, 0.02, 0.01],
            task_frame="local",
        ),
        CompliancePoint(
            "callable",
            "link2",
            offset=(0.15, -0.01, 0.0),
            axes=(5, 0),
            compliance=[0.01, 0.03],
            task_frame=lambda q: rot_z(q[0] + 0.3),
        ),
    ]


def panda_points() -> list[CompliancePoint]:
    return [
        CompliancePoint(
            "end",
            "panda_hand",
            offset=(0.02, 0.0, 0.1),
            axes="spatial",
            compliance=[0.01, 0.01, 0.02, 0.1, 0.1, 0.1],
            task_frame="local",
        ),
        CompliancePoint(
            "fixed",
            "panda_link4",
            offset=(0.05, 0.0, 0.02),
            axes="translation",
            compliance=[0.02, 0.01, 0.01],
            task_frame=R_FIXED_PANDA,
        ),
        CompliancePoint(
            "callable",
            "panda_link6",
            offset=(0.0, 0.03, 0.0),
            axes=(4, 0, 2),
            compliance=[0.1, 0.02, 0.02],
            task_frame=lambda q: pin.utils.rpyToMatrix(q[0], 0.2, q[2]),
        ),
        CompliancePoint("world", "panda_link2", axes="rotation", compliance=[0.1, 0.1, 0.1]),
    ]


POINT_SETS = {
    "planar_6link": lambda: planar_points(6),
    "planar_7link": lambda: planar_points(7),
    "panda": panda_points,
}


def reference_pose(robot: mpc.RobotModel, point: CompliancePoint, q):
    """``(R_WP, p_WP)`` of a point from its parent frame's pose: ``p = p_WF + R_WF p_FP``."""
    robot.update(q)
    R_WF, p_WF = robot.frame_pose(robot.frame_id(point.frame))
    return R_WF, p_WF + R_WF @ point.offset


def reference_task_rotation(robot, point, q) -> np.ndarray:
    tf = point.task_frame
    if isinstance(tf, str):
        return np.eye(3) if tf == "world" else reference_pose(robot, point, q)[0]
    return tf(q) if callable(tf) else tf


def to_task_rows(point, R_WT, J6) -> np.ndarray:
    """``S blockdiag(R_WT^T, R_WT^T) J6``: a world [v; w] Jacobian into the point's task rows."""
    return np.vstack((R_WT.T @ J6[:3], R_WT.T @ J6[3:]))[list(point.rows)]


def fd_point_jacobian(robot, point, q) -> np.ndarray:
    J6 = np.empty((6, robot.nv))
    for k in range(robot.nv):
        dq = np.zeros(robot.nv)
        dq[k] = H
        Rp, pp = reference_pose(robot, point, q + dq)
        Rm, pm = reference_pose(robot, point, q - dq)
        J6[:3, k] = (pp - pm) / (2 * H)
        J6[3:, k] = pin.log3(Rp @ Rm.T) / (2 * H)
    return to_task_rows(point, reference_task_rotation(robot, point, q), J6)


@pytest.mark.parametrize("name", list(POINT_SETS))
def test_point_jacobians_vs_finite_differences(name, random_q):
    robot = robots.load(name)
    points = POINT_SETS[name]()
    mp = MultiPointCompliance(robot, points)
    assert mp.n_rows == sum(p.n_rows for p in points)
    for q in random_q(robot, 3):
        J = mp.jacobian(q)
        assert J.shape == (mp.n_rows, robot.nv)
        for p in points:
            scale = max(1.0, 2 * np.linalg.norm(reference_pose(robot, p, q)[1]))
            np.testing.assert_allclose(
                J[mp.slices[p.name]],
                fd_point_jacobian(robot, p, q),
                rtol=0,
                atol=fd_tolerance(scale),
                err_msg=f"{name}:{p.name}",
            )


@pytest.mark.parametrize("name", list(POINT_SETS))
def test_point_jacobians_vs_drake(name, random_q, drake_arm):
    robot = robots.load(name)
    arm = drake_arm(name)
    points = POINT_SETS[name]()
    mp = MultiPointCompliance(robot, points)
    for q in random_q(robot, 3):
        J = mp.jacobian(q)
        for p in points:
            J6 = arm.jacobian(q, p.frame, p.offset)
            R_d, _ = arm.pose(q, p.frame)
            tf = p.task_frame
            R_WT = R_d if isinstance(tf, str) and tf == "local" else reference_task_rotation(robot, p, q)
            scale = max(1.0, np.abs(J6).max())
            np.testing.assert_allclose(
                J[mp.slices[p.name]],
                to_task_rows(p, R_WT, J6),
                rtol=0,
                atol=100 * robot.nv * EPS * scale,
                err_msg=f"{name}:{p.name}",
            )


@pytest.mark.parametrize("name", list(POINT_SETS))
def test_point_poses_vs_drake(name, random_q, drake_arm):
    robot = robots.load(name)
    arm = drake_arm(name)
    points = POINT_SETS[name]()
    mp = MultiPointCompliance(robot, points)
    for q in random_q(robot, 2):
        poses = mp.point_poses(q)
        rotations = mp.task_rotations(q)
        for p in points:
            R_d, p_d = arm.pose(q, p.frame)
            tol = 100 * EPS * max(1.0, np.linalg.norm(p_d))
            np.testing.assert_allclose(poses[p.name][0], R_d, rtol=0, atol=tol)
            np.testing.assert_allclose(poses[p.name][1], p_d + R_d @ p.offset, rtol=0, atol=tol)
            R_WT = (
                R_d
                if isinstance(p.task_frame, str) and p.task_frame == "local"
                else reference_task_rotation(robot, p, q)
            )
            np.testing.assert_allclose(rotations[p.name], R_WT, rtol=0, atol=tol)


@pytest.mark.parametrize("name", ["planar_7link", "panda"])
def test_point_displacements_linearise_to_J(name, random_q, rng):
    """``point_displacements(q, q_ref)`` is 0 at ``q_ref`` and ``J(q_ref) dq`` to first order."""
    robot = robots.load(name)
    mp = MultiPointCompliance(robot, POINT_SETS[name]())
    for q in random_q(robot, 2):
        J = mp.jacobian(q)
        zero = mp.point_displacements(q, q)
        for d in zero.values():
            np.testing.assert_allclose(d, 0.0, atol=10 * EPS)
        dq = rng.standard_normal(robot.nv)
        dq /= np.linalg.norm(dq)
        plus = mp.point_displacements(q + H * dq, q)
        minus = mp.point_displacements(q - H * dq, q)
        scale = 10.0 * robot.nv  # a unit dq in all joints at once: third derivative <= nv^2 reach
        for p in mp.points:
            central = (plus[p.name] - minus[p.name]) / (2 * H)
            np.testing.assert_allclose(central, J[mp.slices[p.name]] @ dq, rtol=0, atol=fd_tolerance(scale))


def test_jacobian_order_and_slices(planar6, rng):
    """Rows are stacked in the order of the points; reordering the points permutes the rows."""
    points = planar_points(6)
    mp = MultiPointCompliance(planar6, points)
    mp_rev = MultiPointCompliance(planar6, points[::-1])
    q = rng.uniform(-np.pi, np.pi, 6)
    J, J_rev = mp.jacobian(q), mp_rev.jacobian(q)
    # The two orders compute each point's rows in another stacking, and the two need not round alike
    # (on an AVX-512 machine they differ by one rounding step): an entry, a sum of three products of a
    # rotation entry and a Jacobian entry, agrees to a few rounding steps of the largest entry. A wrong
    # row order is off by whole entries (O(0.1) m).
    tol = 4 * np.finfo(float).eps * max(1.0, float(np.abs(J).max()))
    start = 0
    for p in points:
        assert mp.slices[p.name] == slice(start, start + p.n_rows)
        start += p.n_rows
        np.testing.assert_allclose(J[mp.slices[p.name]], J_rev[mp_rev.slices[p.name]], rtol=0, atol=tol)
    assert not np.allclose(J[mp.slices[points[0].name]], J[mp.slices[points[1].name]], atol=1e-3)


def test_callable_task_frame_gets_q_and_is_checked(planar6, rng):
    seen = []

    def frame(q):
        seen.append(np.array(q))
        return rot_z(q[1])

    mp = MultiPointCompliance(
        planar6, [CompliancePoint("e", "tip", axes="planar", compliance=[1, 1, 1], task_frame=frame)]
    )
    q = rng.uniform(-1, 1, 6)
    mp.jacobian(q)
    np.testing.assert_array_equal(seen[-1], q)
    bad = MultiPointCompliance(
        planar6, [CompliancePoint("e", "tip", axes="planar", compliance=[1, 1, 1], task_frame=lambda q: 2 * np.eye(3))]
    )
    with pytest.raises(mpc.InputError, match=r"points\['e'\].task_frame"):
        bad.jacobian(q)


def test_a_task_frame_that_raises_names_the_point_and_q(planar6):
    """As disturbance profiles are: the error names the point and q, the callable's error is its cause."""
    mp = MultiPointCompliance(
        planar6,
        [CompliancePoint("e", "tip", axes="planar", compliance=[1, 1, 1], task_frame=lambda q: 1 / 0)],
        null_compliance=0.1,
    )
    q = np.array([0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
    for call in (mp.solve, mp.jacobian, mp.stiffness, mp.task_rotations):
        with pytest.raises(TaskFrameError) as info:
            call(q)
        text = str(info.value)
        assert text.startswith("points['e'].task_frame: expected a callable q -> R_WT"), text
        assert "raised ZeroDivisionError: division by zero at q = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6]" in text
        assert isinstance(info.value, mpc.InputError) and isinstance(info.value.__cause__, ZeroDivisionError)


MP_LOGGER = "multipoint_ctrl.kinematics.multipoint"


@pytest.fixture
def told(caplog):
    """The notices logged by multipoint during the test (each cause afresh)."""
    notices.forget()
    caplog.set_level(logging.WARNING, logger=MP_LOGGER)
    yield lambda: [r for r in caplog.records if r.name == MP_LOGGER]
    notices.forget()


def test_a_point_at_a_joints_origin_is_told(told):
    """UR5: a point at forearm_link's origin lies on the elbow's axis; only the shoulder's two joints move
    it, so its three translation rows have rank 2, and with the hand's three the problem is singular, rank 5."""
    ur5 = robots.load("ur5")
    hand = CompliancePoint("hand", "tool0", axes="translation", compliance=[1e-3] * 3)
    elbow = CompliancePoint("elbow", "forearm_link", axes="translation", compliance=[1e-3] * 3)
    mp = MultiPointCompliance(ur5, [hand, elbow], null_compliance=0.1)
    sol = mp.solve(np.array(robots.ARMS["ur5"].q_home))
    assert (sol.case, sol.rank) == ("singular", 5)
    (record,) = told()
    assert record.notice == "PointRowsNotice"
    text = record.getMessage()
    assert text.startswith("ur5: point 'elbow' (frame 'forearm_link', offset [0.0, 0.0, 0.0]): its rows x, y, z have")
    assert "rank 2 < 3 at every configuration" in text
    assert "lies on the axis of 'elbow_joint'" in text and "'shoulder_pan_joint', 'shoulder_lift_joint'" in text
    assert "offset" in text and "axes" in text
    off = CompliancePoint("elbow", "forearm_link", offset=(0.2, 0.0, 0.05), axes="translation", compliance=[1e-3] * 3)
    MultiPointCompliance(ur5, [hand, off], null_compliance=0.1)
    assert len(told()) == 1  # off the axis: three joints move it, nothing to tell


def test_rows_no_joint_moves_are_named(planar6, told):
    """A planar point at joint1's origin: x and y never move, only rz does."""
    MultiPointCompliance(planar6, [CompliancePoint("root", "link1", axes="planar", compliance=[1, 1, 1])])
    (record,) = told()
    text = record.getMessage()
    assert "its rows x, y, rz have rank 1 < 3 at every configuration" in text
    assert "rows x, y never move" in text and "'joint1'" in text
    MultiPointCompliance(
        planar6, [CompliancePoint("v1", "link3", offset=(0.1, 0, 0), axes="planar", compliance=[1, 1, 1])]
    )
    assert len(told()) == 1


# ---------------------------------------------------------------------- C*, W, solve


def test_C_des_and_W_from_points(planar6):
    C1 = np.array([[0.05, 0.01, 0.0], [0.01, 0.02, 0.0], [0.0, 0.0, 0.01]])
    points = [
        CompliancePoint("end", "tip", axes="planar", compliance=C1, weight=2.0),
        CompliancePoint("v1", "link3", offset=(0.1, 0, 0), axes=(0, 1), compliance=[0.03, 0.04], weight=[1.0, 5.0]),
    ]
    mp = MultiPointCompliance(planar6, points)
    expected = np.zeros((5, 5))
    expected[:3, :3] = C1
    expected[3:, 3:] = np.diag([0.03, 0.04])
    np.testing.assert_array_equal(mp.C_des, expected)  # zero off-diagonal blocks
    np.testing.assert_array_equal(mp.W, np.diag([2.0, 2.0, 2.0, 1.0, 5.0]))
    override = MultiPointCompliance(planar6, points, W=np.arange(1.0, 6.0))
    np.testing.assert_array_equal(override.W, np.diag(np.arange(1.0, 6.0)))
    unit = MultiPointCompliance(planar6, [CompliancePoint("end", "tip", axes="planar", compliance=C1)])
    np.testing.assert_array_equal(unit.W, np.eye(3))


@pytest.mark.parametrize("name", list(POINT_SETS))
def test_solve_is_the_solver_on_jacobian(name, random_q):
    """``solve(q)`` = ``solve_joint_compliance(jacobian(q), C_des, W, null_compliance)``."""
    robot = robots.load(name)
    points = POINT_SETS[name]()
    points[1] = CompliancePoint(
        points[1].name,
        points[1].frame,
        points[1].offset,
        points[1].rows,
        points[1].compliance,
        weight=3.0,
        task_frame=points[1].task_frame,
    )
    mp = MultiPointCompliance(robot, points, null_compliance=0.2)
    q = random_q(robot, 1)[0]
    sol = mp.solve(q)
    ref = mpc.solve_joint_compliance(mp.jacobian(q), mp.C_des, mp.W, null_compliance=0.2)
    assert sol.case == ref.case and sol.rank == ref.rank
    np.testing.assert_allclose(sol.C_joint, ref.C_joint, rtol=0, atol=1e3 * EPS * np.abs(ref.C_joint).max())
    assert sol.cost == pytest.approx(ref.cost, rel=1e-9, abs=1e3 * EPS)


def test_robot_is_copied(planar6, paper_end_point):
    before = list(planar6.frame_names)
    mp = MultiPointCompliance(planar6, [paper_end_point])
    assert planar6.frame_names == before
    assert mp.frame_name("end") in mp.robot.frame_names


def test_repr(paper_mp):
    text = repr(paper_mp)
    assert "planar_6link" in text and "rows=6" in text and "end@tip" in text and "v1@link3" in text


# ---------------------------------------------------------------------- the paper's experiment (Fig. 3)


def test_paper_jacobian_square_nonsingular(paper_mp, paper_q):
    J = paper_mp.jacobian(paper_q)
    assert J.shape == (6, 6)
    assert np.linalg.matrix_rank(J) == 6
    assert np.linalg.cond(J) == pytest.approx(61, abs=1)  # DESIGN.md section 2: cond ~ 61
    sol = paper_mp.solve(paper_q)
    assert sol.case is mpc.ConstraintCase.SQUARE and sol.rank == 6


def test_paper_virtual_task_frame_is_link3(paper_mp, paper_q):
    """x_v1 along link 3 and y_v1 perpendicular to it at q_c."""
    R_link3 = paper_mp.point_poses(paper_q)["v1"][0]
    np.testing.assert_allclose(paper_mp.task_rotations(paper_q)["v1"], R_link3, rtol=0, atol=10 * EPS)


def test_paper_multi_point_zero_cross_compliance(paper_mp, paper_q):
    J = paper_mp.jacobian(paper_q)
    sol = paper_mp.solve(paper_q)
    C = J @ sol.C_joint @ J.T
    C_star = np.diag([0.05, 0.01, 0.01, 0.05, 0.01, 0.01])
    tol = 10 * 6 * EPS * np.linalg.cond(J) ** 2 * 0.05
    np.testing.assert_allclose(C, C_star, rtol=0, atol=tol)
    np.testing.assert_allclose(C[3:, :3], 0.0, atol=tol)
    # statics: an end-point force moves the virtual point by (J C_j J^T)[3:, :3] f = 0
    f = np.array([-20.0, -20.0, 0.0])
    dq = sol.C_joint @ J[:3].T @ f
    np.testing.assert_allclose(J[:3] @ dq, C_star[:3, :3] @ f, rtol=0, atol=tol * 20)
    np.testing.assert_allclose(J[3:] @ dq, 0.0, atol=tol * 20)


def test_paper_end_point_only_leaves_cross_compliance(planar6, paper_end_point, paper_mp, paper_q):
    """Salisbury's active stiffness: the same solver with the end-point alone. The end-point gets
    its compliance, the virtual point on link 3 moves under an end-point force."""
    J = paper_mp.jacobian(paper_q)
    end_only = MultiPointCompliance(planar6, [paper_end_point])
    sol = end_only.solve(paper_q)
    assert sol.case is mpc.ConstraintCase.UNDER_CONSTRAINED and sol.rank == 3
    C = J @ sol.C_joint @ J.T
    tol = 10 * 6 * EPS * np.linalg.cond(J) ** 2 * 0.05
    np.testing.assert_allclose(C[:3, :3], np.diag([0.05, 0.01, 0.01]), rtol=0, atol=tol)
    cross = C[3:, :3]
    assert np.abs(cross).max() > 0.1 * 0.05  # at least 10 % of the largest desired compliance
    f = np.array([-20.0, -20.0, 0.0])
    dq = sol.C_joint @ J[:3].T @ f
    assert np.linalg.norm(J[3:5] @ dq) > 0.1 * np.linalg.norm(J[:2] @ dq)


# ---------------------------------------------------------------------- validation


def test_unknown_frame_lists_frames(planar6):
    with pytest.raises(mpc.FrameNotFound) as info:
        MultiPointCompliance(planar6, [CompliancePoint("v1", "link9", axes="planar", compliance=[1, 1, 1])])
    err = info.value
    assert isinstance(err, KeyError) and isinstance(err, mpc.MultipointCtrlError)
    text = str(err)
    assert "points['v1'].frame" in text and "'link9'" in text
    for name in ("link1", "link6", "tip"):
        assert name in err.frames and name in text


def test_duplicate_point_names(planar6, paper_end_point):
    other = CompliancePoint("end", "link3", axes="planar", compliance=[1, 1, 1])
    with pytest.raises(mpc.DuplicateNameError, match="^points") as info:
        MultiPointCompliance(planar6, [paper_end_point, other])
    assert isinstance(info.value, ValueError) and "end" in str(info.value)


@pytest.mark.parametrize("points, argument", [([], "points"), (["end"], r"points\[0\]")])
def test_bad_points(planar6, points, argument):
    with pytest.raises(mpc.InputError, match=f"^{argument}"):
        MultiPointCompliance(planar6, points)


def test_bad_robot(paper_end_point):
    with pytest.raises(mpc.InputError, match="^robot"):
        MultiPointCompliance("planar_6link", [paper_end_point])


def test_bad_settings(planar6, paper_end_point):
    with pytest.raises(mpc.InputError, match="^null_compliance"):
        MultiPointCompliance(planar6, [paper_end_point], null_compliance=-1.0)
    with pytest.raises(mpc.ShapeError, match="^null_compliance"):
        MultiPointCompliance(planar6, [paper_end_point], null_compliance=np.eye(3))
    with pytest.raises(mpc.ShapeError, match="^W"):
        MultiPointCompliance(planar6, [paper_end_point], W=np.ones(4))
    with pytest.raises(mpc.SingularWeightError, match="^W"):
        MultiPointCompliance(planar6, [paper_end_point], W=[1.0, 0.0, 1.0])
    with pytest.raises(mpc.InputError, match="^null_compliance, Z"):
        MultiPointCompliance(planar6, [paper_end_point], null_compliance=0.1, Z=np.eye(6))


@pytest.mark.parametrize("points", [None, 3, "end"])
def test_points_not_a_sequence(planar6, points):
    with pytest.raises(
        mpc.InputError, match=f"^points: expected a CompliancePoint or a sequence .*got {type(points).__name__}"
    ):
        MultiPointCompliance(planar6, points)


@pytest.mark.parametrize(
    "value, what",
    [("0.1", "'0.1'"), (True, "True"), (np.bool_(True), r"(np\.)?True"), (0.1 + 0j, r"\(0.1\+0j\)")],
)
def test_null_compliance_must_be_a_real_number(planar6, paper_end_point, value, what):
    with pytest.raises(mpc.InputError, match=f"^null_compliance: expected a positive number, got {what}"):
        MultiPointCompliance(planar6, [paper_end_point], null_compliance=value)


@pytest.mark.parametrize(
    "garbage, match",
    [
        (None, "returns a ComplianceSolution, got NoneType"),
        ((np.eye(6), None), "returns a ComplianceSolution, got tuple"),
    ],
)
def test_custom_solver_garbage_is_named(planar6, paper_end_point, paper_q, garbage, match):
    mp = MultiPointCompliance(planar6, [paper_end_point], solver=lambda J, problem: garbage)
    for call in (mp.stiffness, mp.solve):
        with pytest.raises(mpc.InputError, match=f"^solver: expected a callable that {match}"):
            call(paper_q)


def test_custom_solver_wrong_size_K(planar6, paper_end_point, paper_q):
    def solver(J, problem):
        sol = mpc.solve_joint_compliance(J, problem.C, null_compliance=0.1)
        return dataclasses.replace(sol, K_joint=np.eye(3))

    mp = MultiPointCompliance(planar6, [paper_end_point], solver=solver)
    with pytest.raises(mpc.InputError, match=r"^solver: expected a K_joint of shape \(6, 6\)"):
        mp.stiffness(paper_q)


@pytest.mark.parametrize("call", ["stiffness", "solve", "jacobian"])
def test_one_mp_shared_by_two_threads(paper_mp, paper_q, call):
    """Two threads on one MultiPointCompliance get what one thread gets, call for call."""
    mp = paper_mp.subset(paper_mp.point_names)  # a fresh copy: the shared fixture keeps its caches
    rng = np.random.default_rng(7)
    qs = [paper_q + rng.uniform(-0.3, 0.3, 6) for _ in range(2)]

    def value(q):
        out = getattr(mp, call)(q)
        return out[0] if call == "stiffness" else (out.K_joint if call == "solve" else out)

    expected = [value(q) for q in qs]
    bad = [0, 0]
    switch = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)  # switch threads as often as the interpreter allows
    try:

        def run(k):
            for _ in range(1500):
                if not np.array_equal(value(qs[k]), expected[k]):
                    bad[k] += 1

        threads = [threading.Thread(target=run, args=(k,)) for k in range(2)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    finally:
        sys.setswitchinterval(switch)
    assert bad == [0, 0]


@pytest.mark.parametrize("method", ["jacobian", "solve", "point_poses", "task_rotations"])
def test_bad_q(paper_mp, paper_q, method):
    call = getattr(paper_mp, method)
    for q, error in (
        (paper_q[:5], mpc.ShapeError),
        (np.append(paper_q, 0.0), mpc.ShapeError),
        (paper_q.reshape(2, 3), mpc.ShapeError),
    ):
        with pytest.raises(error, match="^q"):
            call(q)
    for bad in (np.nan, np.inf):
        q = paper_q.copy()
        q[2] = bad
        with pytest.raises(mpc.NotFiniteError, match="^q") as info:
            call(q)
        assert isinstance(info.value, ValueError) and isinstance(info.value, mpc.MultipointCtrlError)


# ---------------------------------------------------------------------- torque law and damping


def test_impedance_torque_by_hand(rng):
    m = 4
    K, B = rng.standard_normal((2, m, m))
    q, v, q_c, g = rng.standard_normal((4, m))
    tau = impedance_torque(K, B, q, v, q_c)
    tau_g = impedance_torque(K, B, q, v, q_c, gravity=g)
    for i in range(m):
        hand = -sum(K[i, j] * (q[j] - q_c[j]) for j in range(m)) - sum(B[i, j] * v[j] for j in range(m))
        scale = np.abs(K).max() * np.abs(q - q_c).max() + np.abs(B).max() * np.abs(v).max()
        assert tau[i] == pytest.approx(hand, abs=10 * m * EPS * scale)
        assert tau_g[i] == pytest.approx(hand + g[i], abs=10 * m * EPS * (scale + abs(g[i])))


def test_impedance_torque_restores(paper_mp, paper_q, rng):
    """With ``K`` SPD the spring torque opposes the displacement and the damper the velocity."""
    K = paper_mp.solve(paper_q).K_joint
    dq = rng.standard_normal(6)
    tau = impedance_torque(K, np.eye(6), paper_q + dq, np.zeros(6), paper_q)
    assert tau @ dq < 0
    tau_v = impedance_torque(K, np.eye(6), paper_q, dq, paper_q)
    np.testing.assert_array_equal(tau_v, -dq)


def state_matrix(M, K, B) -> np.ndarray:
    m = M.shape[0]
    Minv = np.linalg.inv(M)
    return np.block([[np.zeros((m, m)), np.eye(m)], [-Minv @ K, -Minv @ B]])


@pytest.mark.parametrize("zeta", [0.05, 0.3, 0.7])
@pytest.mark.parametrize("arm", ["paper", "panda"])
def test_modal_damping_ratio(arm, zeta, paper_mp, paper_q, panda):
    if arm == "paper":
        mp, q = paper_mp, paper_q
    else:
        mp = MultiPointCompliance(panda, panda_points()[:2], null_compliance=0.05)
        q = robots.PANDA_Q_READY
    K = mp.solve(q).K_joint
    M = mp.robot.mass_matrix(q)
    B = modal_damping(K, M, zeta)
    np.testing.assert_array_equal(B, B.T)
    assert np.linalg.eigvalsh(B).min() > 0
    A = state_matrix(M, K, B)
    lam, Y, X = scipy.linalg.eig(A, left=True, right=True)
    # eigenvalue condition numbers: |d lambda| <~ eps ||A|| ||x|| ||y|| / |y^H x|
    kappa = np.linalg.norm(X, axis=0) * np.linalg.norm(Y, axis=0) / np.abs(np.sum(Y.conj() * X, axis=0))
    tol = 100 * EPS * np.linalg.norm(A, 2) * kappa / np.abs(lam)
    ratio = -lam.real / np.abs(lam)
    assert np.all(np.abs(ratio - zeta) <= tol), (ratio, tol)
    # |lambda| of every mode is its undamped frequency, sqrt of an eigenvalue of M^-1 K
    omega = np.sort(np.sqrt(np.linalg.eigvals(np.linalg.solve(M, K)).real))
    np.testing.assert_allclose(np.sort(np.abs(lam))[::2], omega, rtol=1e3 * EPS * kappa.max())


def test_modal_damping_bad_ratio(paper_mp, paper_q):
    K = paper_mp.solve(paper_q).K_joint
    M = paper_mp.robot.mass_matrix(paper_q)
    for bad in (0.0, -0.5, np.nan):
        with pytest.raises(mpc.InputError):
            modal_damping(K, M, bad)


def test_it_is_the_arm_model_a_control_tick_needs(paper_mp, paper_q, panda):
    from multipoint_ctrl.control.tick import ArmModel

    assert isinstance(paper_mp, ArmModel)
    assert (paper_mp.nq, paper_mp.nv) == (6, 6)
    # exact: the model's methods hand the arm's own calls through
    np.testing.assert_array_equal(paper_mp.mass_matrix(paper_q), paper_mp.robot.mass_matrix(paper_q))
    np.testing.assert_array_equal(paper_mp.gravity(paper_q), paper_mp.robot.gravity(paper_q))
    mp = mpc.MultiPointCompliance(
        panda, [mpc.CompliancePoint("h", "panda_hand", axes="translation", compliance=[1, 1, 1])]
    )
    np.testing.assert_array_equal(mp.effort_limits, panda.effort_limits)
    assert mp.effort_limits[0] == 87.0
