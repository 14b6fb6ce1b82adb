"""The scenario constants (experiments/scenarios.py): the paper's set-up and scene, Fig. 2, the Panda."""

from __future__ import annotations

import numpy as np
import pytest

import multipoint_ctrl.apps.paper as experiments
from multipoint_ctrl.apps import scenarios
from multipoint_ctrl.apps.demos import obstacle_scene
from multipoint_ctrl.apps.paper import cases
from multipoint_ctrl.apps.paper import experiment as paper
from multipoint_ctrl.apps.scenarios import PAPER_Q_C, paper_obstacles, paper_points, rot_z
from multipoint_ctrl.errors import InputError, ShapeError
from multipoint_ctrl.kinematics import robots
from multipoint_ctrl.kinematics.obstacles import ObstacleScene

ANALYTIC_TOL = 1e-10  # Coal's GJK against closed-form distances [m]


def link_pose(robot, q, link):
    robot.update(q)
    R, p = robot.frame_pose(robot.frame_id(link))
    X = np.eye(4)
    X[:3, :3], X[:3, 3] = R, p
    return X


def test_rot_z():
    R = rot_z(0.3)
    np.testing.assert_allclose(R @ [1.0, 0, 0], [np.cos(0.3), np.sin(0.3), 0], atol=1e-15)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-15)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-15)
    np.testing.assert_array_equal(R[2], [0, 0, 1.0])
    np.testing.assert_array_equal(scenarios.link3_rotation(PAPER_Q_C), rot_z(float(np.sum(PAPER_Q_C[:3]))))


def test_the_paper_set_up():
    """DESIGN.md section 2."""
    np.testing.assert_array_equal(PAPER_Q_C, [1.2, -0.8, 1.4, -0.6, -1.2, -1.0])
    np.testing.assert_array_equal(scenarios.PAPER_FORCE, [-20.0, -20.0, 0.0])
    assert scenarios.PAPER_COMPLIANCE_END == scenarios.PAPER_COMPLIANCE_V1 == (0.05, 0.01, 0.01)
    end, v1 = paper_points()
    assert (end.frame, v1.frame) == ("tip", "link3")
    np.testing.assert_array_equal(v1.offset, [0.1, 0, 0])
    assert end.task_frame == "world"


def test_constants_are_read_only():
    for a in (PAPER_Q_C, scenarios.PAPER_FORCE, scenarios.FIG2_Q, scenarios.PANDA_Q_C):
        with pytest.raises(ValueError, match="read-only"):
            a[0] = 0.0
    np.testing.assert_array_equal(scenarios.PANDA_Q_C, robots.PANDA_Q_READY)


def test_old_names_import_the_same_objects():
    assert paper.PAPER_Q_C is PAPER_Q_C and obstacle_scene.PAPER_Q_C is PAPER_Q_C
    assert paper.PAPER_FORCE is scenarios.PAPER_FORCE
    assert paper.paper_points is paper_points and paper.link3_rotation is scenarios.link3_rotation
    assert paper.paper_obstacles is paper_obstacles
    assert experiments.FIG2_Q is scenarios.FIG2_Q and cases.FIG2_Q is scenarios.FIG2_Q
    assert cases.FIG2_COMPLIANCE is scenarios.FIG2_COMPLIANCE


def test_virtual_point_task_frame_is_along_link3():
    robot = robots.load("planar_6link")
    robot.update(PAPER_Q_C)
    p3 = robot.frame_pose(robot.frame_id("link3"))[1]
    p4 = robot.frame_pose(robot.frame_id("link4"))[1]
    _, v1 = paper.paper_points()
    x_axis = v1.task_frame[:, 0]
    np.testing.assert_allclose(x_axis, (p4 - p3) / np.linalg.norm(p4 - p3), atol=1e-12)
    np.testing.assert_allclose(v1.task_frame[:, 2], [0, 0, 1], atol=1e-15)


class TestPaperObstacles:
    def test_geometry_at_q_c(self, planar6):
        left, right = paper_obstacles()
        assert (left.name, right.name) == ("obstacle_left", "obstacle_right")
        X_WL = link_pose(planar6.copy(), PAPER_Q_C, "link3")
        angle = PAPER_Q_C[:3].sum()
        np.testing.assert_allclose(X_WL[:2, 0], [np.cos(angle), np.sin(angle)], atol=1e-15)
        p_WM = X_WL[:3, 3] + X_WL[:3, :3] @ [0.1, 0, 0]
        for box, side in ((left, 1.0), (right, -1.0)):
            np.testing.assert_array_equal(box.size, [0.1, 0.1, 0.1])
            np.testing.assert_allclose(box.R_WO, X_WL[:3, :3], atol=1e-15)
            # centre: 0.05 clearance + half the 0.1 thickness from the midpoint, across link 3, z = 0
            np.testing.assert_allclose(box.p_WO, p_WM + side * 0.1 * X_WL[:3, 1], atol=1e-15)
            assert box.p_WO[2] == 0.0  # exact: a planar chain's z entries are sums of products with exact zeros

    def test_clearance_and_size(self, planar6):
        boxes = paper_obstacles(clearance=0.08, size=(0.05, 0.02, 0.3))
        scene = ObstacleScene(planar6, boxes, links=["link3"])
        for c in scene.closest_points(PAPER_Q_C):
            assert c.distance == pytest.approx(0.08 - 0.015, abs=ANALYTIC_TOL)

    @pytest.mark.parametrize(
        "kwargs, error, match",
        [
            (dict(clearance=0.0), InputError, "clearance: expected a positive finite number"),
            (dict(clearance=-0.1), InputError, "clearance: expected a positive"),
            (dict(size=(0.1, 0.0, 0.1)), InputError, "size: expected three positive side lengths"),
            (dict(size=(0.1, 0.1)), ShapeError, "size: expected shape"),
            (dict(q=np.zeros(5)), ShapeError, r"q: expected shape \(6,\)"),
        ],
    )
    def test_validation(self, kwargs, error, match):
        with pytest.raises(error, match=match):
            paper_obstacles(**kwargs)


def test_the_tests_use_the_papers_scenario(paper_q, paper_end_point, paper_virtual_point):
    """tests/conftest.py writes the paper's q_c and points out again (so that the core tests need no
    application): both copies are the same."""
    np.testing.assert_array_equal(paper_q, scenarios.PAPER_Q_C)
    for ours, theirs in zip((paper_end_point, paper_virtual_point), paper_points(), strict=True):
        assert (ours.name, ours.frame, ours.axes) == (theirs.name, theirs.frame, theirs.axes)
        np.testing.assert_array_equal(ours.offset, theirs.offset)
        np.testing.assert_array_equal(ours.compliance, theirs.compliance)
        if isinstance(theirs.task_frame, str):
            assert ours.task_frame == theirs.task_frame
        else:  # link 3's rotation at q_c, computed two ways: equal to round-off
            np.testing.assert_allclose(ours.task_frame, theirs.task_frame, rtol=0, atol=4 * np.finfo(float).eps)
