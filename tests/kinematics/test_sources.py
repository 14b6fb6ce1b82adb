"""Point sources (kinematics/sources.py): StaticPoints bound to an arm, its operational frames, its
stacked ``J = T J6``, ``C*``, ``W``, task rotations, always-present rows and point displacements.

References: each point's rows by hand from Pinocchio's frame Jacobian (``S_i blockdiag(R^T, R^T) J6``)
and the six-link arm's planar kinematics in closed form (links 0.2 m, every joint about z).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import multipoint_ctrl as mpc
from multipoint_ctrl.errors import DuplicateNameError, InputError
from multipoint_ctrl.kinematics.sources import FRAME_PREFIX, BoundStaticPoints, PointRows, StaticPoints

EPS = np.finfo(float).eps
LINK = 0.2  # [m]


def rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def planar_point(q: np.ndarray, link: int, offset_x: float) -> tuple[np.ndarray, float]:
    """Position and heading of a point ``offset_x`` along link ``link`` (1-based), by hand."""
    th = np.cumsum(q)
    p = LINK * np.array([np.cos(th[: link - 1]).sum(), np.sin(th[: link - 1]).sum(), 0.0])
    p += offset_x * np.array([np.cos(th[link - 1]), np.sin(th[link - 1]), 0.0])
    return p, float(th[link - 1])


def points(R_fixed: np.ndarray) -> list[mpc.CompliancePoint]:
    return [
        mpc.CompliancePoint("end", "tip", axes="planar", compliance=[0.05, 0.01, 0.01]),
        mpc.CompliancePoint(
            "v1", "link3", offset=(0.1, 0, 0), axes="planar", compliance=[0.03, 0.02, 0.01], task_frame=R_fixed
        ),
        mpc.CompliancePoint(
            "s", "link5", offset=(0.05, 0.01, 0), axes="spatial", compliance=np.ones(6), weight=2.0, task_frame="local"
        ),
        mpc.CompliancePoint("c", "joint2", axes=(0, 1), compliance=[1.0, 2.0], task_frame=lambda q: rot_z(q[0])),
    ]


@pytest.fixture
def bound(planar6) -> BoundStaticPoints:
    return StaticPoints(points(rot_z(0.4))).bind(planar6.copy())


# ---------------------------------------------------------------------- the specification


def test_static_points_validation(paper_end_point):
    with pytest.raises(InputError, match="points: expected at least one CompliancePoint, got none"):
        StaticPoints([])
    with pytest.raises(InputError, match=r"points\[1\]: expected a CompliancePoint, got str"):
        StaticPoints([paper_end_point, "v1"])
    with pytest.raises(DuplicateNameError, match=r"points: expected distinct point names, got duplicates \['end'\]"):
        StaticPoints([paper_end_point, paper_end_point])
    src = StaticPoints((paper_end_point,), name="mine")
    assert src.points == (paper_end_point,) and src.name == "mine"


def test_bind_adds_one_operational_frame_per_point(bound, planar6, rng):
    robot = bound.robot
    assert [robot.model.frames[f].name for f in bound.frame_ids] == [FRAME_PREFIX + n for n in ("end", "v1", "s", "c")]
    assert not planar6.model.existFrame(FRAME_PREFIX + "end")  # the copy given, not the shared robot
    q = rng.uniform(-1, 1, 6)
    robot.update(q)
    for p, fid in zip(bound.points, bound.frame_ids, strict=True):
        R_P, p_P = robot.frame_pose(fid)
        R_F, p_F = robot.frame_pose(robot.frame_id(p.frame))
        # the point frame is the parent frame translated by the offset (a 3 x 3 product and a sum)
        np.testing.assert_allclose(R_P, R_F, rtol=0, atol=4 * EPS)
        np.testing.assert_allclose(p_P, p_F + R_F @ p.offset, rtol=0, atol=8 * EPS)
    with pytest.raises(InputError, match="name: expected a new frame name"):
        StaticPoints(points(np.eye(3))).bind(robot)  # the frames exist already


def test_bind_checks_the_frame_names(planar6):
    bad = mpc.CompliancePoint("x", "link9", axes="planar", compliance=[1, 1, 1])
    with pytest.raises(mpc.FrameNotFound, match=r"points\['x'\].frame: expected one of the model's frames"):
        StaticPoints([bad]).bind(planar6.copy())


def test_rows_C_des_and_weights(bound):
    assert bound.slices == {"end": slice(0, 3), "v1": slice(3, 6), "s": slice(6, 12), "c": slice(12, 14)}
    assert bound.n_rows == 14
    C = bound.C_des
    assert not C.flags.writeable
    np.testing.assert_array_equal(np.diag(C)[:6], [0.05, 0.01, 0.01, 0.03, 0.02, 0.01])
    off = C.copy()
    for sl in bound.slices.values():
        off[sl, sl] = 0.0
    assert not off.any()  # the zero off-diagonal blocks of eq. (6)
    np.testing.assert_array_equal(bound.weights, [1.0] * 6 + [2.0] * 6 + [1.0] * 2)
    assert bound.moving == (2, 3)  # "local" and the callable


# ---------------------------------------------------------------------- per configuration


def test_task_rotation_of_every_kind(bound, rng):
    q = rng.uniform(-1, 1, 6)
    bound.robot.update(q)
    assert bound.task_rotation(0, q) is None  # world
    assert bound.task_rotation(1, q) is bound.points[1].task_frame  # the fixed rotation itself
    R_local = bound.robot.frame_pose(bound.frame_ids[2])[0]
    np.testing.assert_array_equal(bound.task_rotation(2, q), R_local)  # the point frame's stored rotation
    np.testing.assert_array_equal(bound.task_rotation(3, q), rot_z(q[0]))  # the callable's value, checked


def test_jacobian_rows_by_hand(bound, rng):
    """Each point's rows are ``S_i blockdiag(R^T, R^T) J6_i``, J6 its LOCAL_WORLD_ALIGNED frame Jacobian."""
    robot = bound.robot
    for _ in range(3):
        q = rng.uniform(-np.pi, np.pi, 6)
        J = bound.jacobian(q)
        assert J.shape == (14, 6)
        robot.update(q)
        for k, p in enumerate(bound.points):
            J6 = pin.getFrameJacobian(robot.model, robot.data, bound.frame_ids[k], pin.LOCAL_WORLD_ALIGNED)
            R = bound.task_rotation(k, q)
            R = np.eye(3) if R is None else R
            ref = np.vstack((R.T @ J6[:3], R.T @ J6[3:]))[list(p.rows)]
            # T J6 (a product over 6 n columns, zeros included) and R^T J6 sum the same three products of
            # a rotation entry (<= 1) and a Jacobian entry in other orders: a few rounding steps of |J6|
            tol = 4 * EPS * max(1.0, np.abs(J6).max())
            np.testing.assert_allclose(J[bound.slices[p.name]], ref, rtol=0, atol=tol)


def test_world_frames_select_rows_without_a_product(planar6, rng):
    """All task frames "world": J is rows of the stacked frame Jacobians, copied (exact)."""
    pts = [
        mpc.CompliancePoint("end", "tip", axes="planar", compliance=[1, 1, 1]),
        mpc.CompliancePoint("v", "link2", offset=(0.1, 0, 0), axes="translation", compliance=[1, 1, 1]),
    ]
    b = StaticPoints(pts).bind(planar6.copy())
    q = rng.uniform(-1, 1, 6)
    J = b.jacobian(q)
    b.robot.update(q)
    np.testing.assert_array_equal(J[:3], b.robot.frame_jacobian(b.frame_ids[0])[[0, 1, 5]])
    np.testing.assert_array_equal(J[3:], b.robot.frame_jacobian(b.frame_ids[1])[:3])
    assert not b.moving and np.count_nonzero(b.T) == 6  # the fixed map: a selection of ones
    J[0, 0] = 99.0  # a new array: the next call does not see it
    assert b.jacobian(q)[0, 0] != 99.0


def test_active_points_are_always_present(bound, rng):
    q = rng.uniform(-1, 1, 6)
    rows = bound.active_points(q)
    J = bound.jacobian(q)
    assert [r.name for r in rows] == ["end", "v1", "s", "c"]
    for r, p in zip(rows, bound.points, strict=True):
        assert isinstance(r, PointRows) and r.alpha == 1.0
        np.testing.assert_array_equal(r.jacobian, J[bound.slices[p.name]])  # the same computation at the same q
        np.testing.assert_array_equal(r.compliance, p.compliance)  # copied
        np.testing.assert_array_equal(r.weight, p.weight)
        assert r.compliance is not p.compliance
        r.compliance[0, 0] = -1.0  # a copy: the point keeps its C*
    assert bound.points[0].compliance[0, 0] == 0.05


def test_point_poses_and_displacements_by_hand(planar6, rng):
    """On the planar arm: positions in closed form; a world frame's rows are p(q) - p(q_ref) and the
    heading change; a fixed frame R's rows are R^T of those."""
    R = rot_z(0.7)
    pts = [
        mpc.CompliancePoint("end", "tip", axes="planar", compliance=[1, 1, 1]),
        mpc.CompliancePoint("v1", "link3", offset=(0.1, 0, 0), axes="spatial", compliance=np.ones(6), task_frame=R),
    ]
    b = StaticPoints(pts).bind(planar6.copy())
    q_ref = rng.uniform(-1, 1, 6)
    for _ in range(3):
        q = q_ref + rng.uniform(-0.3, 0.3, 6)  # heading changes below pi: no wrap
        poses = b.point_poses(q)
        p_end, th_end = planar_point(q, 6, LINK)
        p_v1, th_v1 = planar_point(q, 3, 0.1)
        # sums of six products of a cosine and 0.2 m: a few rounding steps of the arm's reach (1.2 m)
        tol = 16 * EPS * 1.2
        np.testing.assert_allclose(poses["end"][1], p_end, rtol=0, atol=tol)
        np.testing.assert_allclose(poses["v1"][1], p_v1, rtol=0, atol=tol)
        np.testing.assert_allclose(poses["v1"][0], rot_z(th_v1), rtol=0, atol=16 * EPS)
        d = b.point_displacements(q, q_ref)
        p0_end, th0_end = planar_point(q_ref, 6, LINK)
        p0_v1, th0_v1 = planar_point(q_ref, 3, 0.1)
        np.testing.assert_allclose(d["end"], [*(p_end - p0_end)[:2], th_end - th0_end], rtol=0, atol=2 * tol)
        ref_v1 = np.concatenate((R.T @ (p_v1 - p0_v1), R.T @ [0.0, 0.0, th_v1 - th0_v1]))
        # log3 of R(q) R(q_ref)^T: the angle to a few rounding steps (an arctangent of rounded entries)
        np.testing.assert_allclose(d["v1"], ref_v1, rtol=0, atol=2 * tol)
    zero = b.point_displacements(q_ref, q_ref)
    for name in ("end", "v1"):
        # p - p is exactly zero; log3(R R^T) is the angle of a rotation within a few eps of I
        np.testing.assert_allclose(zero[name], 0.0, rtol=0, atol=8 * EPS)
