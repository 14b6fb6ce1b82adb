"""PointObserver and observed_points (drake/observer.py): poses from Drake's kinematics against
Drake's own point API and Pinocchio, displacements against their definition, trajectories.

``CalcRelativeTransform`` (the observer) is checked against ``CalcPointsPositions`` (another Drake
query) and Pinocchio's frames; displacements against ``R_WT^T (p - p0)`` and ``R_WT^T log(R R0^T)``
written out here with Pinocchio's log3, for every kind of task frame.
"""

from __future__ import annotations

import warnings

import numpy as np
import pinocchio as pin
import pytest
from pydrake.multibody.plant import MultibodyPlant

import multipoint_ctrl as mpc
from multipoint_ctrl.drake import JointMap, PointObserver, add_arm_plant
from multipoint_ctrl.drake.observer import observed_points
from multipoint_ctrl.drake.plant import JointDampingNotice
from multipoint_ctrl.errors import FrameNotFound, InputError, ShapeError
from multipoint_ctrl.kinematics.robots import PANDA_Q_READY

EPS = np.finfo(float).eps


def rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def observer_on(robot, points, q_ref):
    plant = MultibodyPlant(0.0)
    with warnings.catch_warnings():  # the Panda's URDF damping left out: said elsewhere, nothing here
        warnings.simplefilter("ignore", JointDampingNotice)
        inst = add_arm_plant(plant, robot, visuals=False)
    plant.Finalize()
    return PointObserver(plant, points, q_ref, JointMap.from_plant(plant, robot), inst), plant


def panda_points():
    return [
        mpc.CompliancePoint("hand", "panda_hand", (0, 0, 0.1), "spatial", np.ones(6)),
        mpc.CompliancePoint("elbow", "panda_link4", (0.05, 0, 0), "translation", np.ones(3), task_frame="local"),
        mpc.CompliancePoint(
            "wrist", "panda_joint6", axes=(2, 3, 5), compliance=np.ones(3), task_frame=pin.exp3(np.array([0.3, 0, 0.2]))
        ),
        mpc.CompliancePoint(
            "turn", "panda_link7", axes="rotation", compliance=np.ones(3), task_frame=lambda q: rot_z(q[1])
        ),
    ]


@pytest.fixture(scope="module")
def panda_observer(panda):
    return observer_on(panda, panda_points(), PANDA_Q_READY)


def test_poses_match_drakes_point_query_and_pinocchio(panda_observer, panda, rng):
    obs, plant = panda_observer
    robot = panda.copy()
    ctx = plant.CreateDefaultContext()
    for _ in range(3):
        q = PANDA_Q_READY + rng.uniform(-0.5, 0.5, 7)
        poses = obs.poses(q)
        full = np.array(plant.GetPositions(ctx))
        full[obs.joint_map.q_index] = q
        plant.SetPositions(ctx, full)
        robot.update(q)
        for p, (R_WP, p_WP) in zip(obs.points, poses, strict=True):
            F = obs._frames[obs.points.index(p)]
            by_drake = plant.CalcPointsPositions(ctx, F, np.asarray(p.offset, float).reshape(3, 1), plant.world_frame())
            # two Drake queries, two orders of the same products (a chain of 7-9 transforms, ~1 m): a few
            # rounding steps per link
            np.testing.assert_allclose(p_WP, by_drake[:, 0], rtol=0, atol=64 * EPS)
            R_pin, p_pin = robot.frame_pose(robot.frame_id(p.frame))
            np.testing.assert_allclose(R_WP, R_pin, rtol=0, atol=64 * EPS)
            np.testing.assert_allclose(p_WP, p_pin + R_pin @ p.offset, rtol=0, atol=64 * EPS)


def displacement_by_definition(point, R1, p1, R0, p0, R_WT):
    d6 = np.concatenate((R_WT.T @ (p1 - p0), R_WT.T @ pin.log3(R1 @ R0.T)))
    return d6[list(point.rows)]


def test_displacements_by_their_definition_for_every_task_frame(panda_observer, rng):
    obs, _ = panda_observer
    ref_poses = obs.poses(PANDA_Q_READY)
    R_WT = [
        np.eye(3),  # world
        ref_poses[1][0],  # local: the point frame at q_ref
        obs.points[2].task_frame,  # fixed
        rot_z(PANDA_Q_READY[1]),  # the callable at q_ref
    ]
    for _ in range(3):
        q = PANDA_Q_READY + rng.uniform(-0.4, 0.4, 7)
        got = obs.displacements(q)
        poses = obs.poses(q)
        for k, p in enumerate(obs.points):
            ref = displacement_by_definition(p, *poses[k], *ref_poses[k], R_WT[k])
            assert got[p.name].shape == (p.n_rows,)
            # Drake's AngleAxis and Pinocchio's log3 of the same rotation: a few rounding steps of the angle
            np.testing.assert_allclose(got[p.name], ref, rtol=0, atol=64 * EPS)
    zero = obs.displacements(PANDA_Q_READY)
    for p in obs.points:
        np.testing.assert_allclose(zero[p.name], 0.0, rtol=0, atol=16 * EPS)  # log of R R^T ~ I


def test_planar_arm_by_hand(planar6, rng):
    """The six-link arm: the midpoint of link 3 in closed form (links 0.2 m, every joint about z)."""
    q_ref = np.array([1.2, -0.8, 1.4, -0.6, -1.2, -1.0])
    v1 = mpc.CompliancePoint("v1", "link3", (0.1, 0, 0), "planar", [1, 1, 1], task_frame=rot_z(q_ref[:3].sum()))
    obs, _ = observer_on(planar6, [v1], q_ref)

    def p_by_hand(q):
        th = np.cumsum(q)
        return 0.2 * np.array([np.cos(th[:2]).sum(), np.sin(th[:2]).sum(), 0]) + 0.1 * np.array(
            [np.cos(th[2]), np.sin(th[2]), 0]
        )

    for _ in range(3):
        q = q_ref + rng.uniform(-0.3, 0.3, 6)
        ((R, p),) = obs.poses(q)
        np.testing.assert_allclose(p, p_by_hand(q), rtol=0, atol=16 * EPS)
        np.testing.assert_allclose(R, rot_z(q[:3].sum()), rtol=0, atol=16 * EPS)
        d = obs.displacements(q)["v1"]
        R_WT = rot_z(q_ref[:3].sum())
        ref = [*(R_WT.T @ (p_by_hand(q) - p_by_hand(q_ref)))[:2], q[:3].sum() - q_ref[:3].sum()]
        np.testing.assert_allclose(d, ref, rtol=0, atol=32 * EPS)


def test_trajectory_is_displacements_and_positions_per_sample(panda_observer, rng):
    obs, _ = panda_observer
    qs = PANDA_Q_READY + rng.uniform(-0.3, 0.3, (4, 7))
    disp, pos = obs.trajectory(qs)
    assert list(disp) == list(pos) == [p.name for p in obs.points]
    for k in range(4):
        d = obs.displacements(qs[k])
        poses = obs.poses(qs[k])
        for i, p in enumerate(obs.points):
            assert disp[p.name].shape == (4, p.n_rows) and pos[p.name].shape == (4, 3)
            # the same Drake queries on the same q, sample by sample: exact
            np.testing.assert_array_equal(disp[p.name][k], d[p.name])
            np.testing.assert_array_equal(pos[p.name][k], poses[i][1])


def test_observer_errors(planar6):
    plant = MultibodyPlant(0.0)
    inst = add_arm_plant(plant, planar6, visuals=False)
    plant.Finalize()
    jm = JointMap.from_plant(plant, planar6)
    bad = mpc.CompliancePoint("x", "link9", axes="planar", compliance=[1, 1, 1])
    with pytest.raises(FrameNotFound, match=r"observe\['x'\].frame: expected one of the model's frames, got 'link9'"):
        PointObserver(plant, [bad], np.zeros(6), jm, inst)
    ok = mpc.CompliancePoint("e", "tip", axes="planar", compliance=[1, 1, 1])
    with pytest.raises(ShapeError, match=r"q_ref: expected shape \(6,\), got \(5,\)"):
        PointObserver(plant, [ok], np.zeros(5), jm, inst)
    wrong = mpc.CompliancePoint("w", "tip", axes="planar", compliance=[1, 1, 1], task_frame=lambda q: 2 * np.eye(3))
    with pytest.raises(InputError, match=r"observe\['w'\].task_frame\(q\): expected a rotation matrix"):
        PointObserver(plant, [wrong], np.zeros(6), jm, inst)


# ---------------------------------------------------------------------- observed_points


def test_observed_points(planar6, paper_mp, paper_end_point, paper_virtual_point):
    assert observed_points(None, paper_mp) == list(paper_mp.points)
    other = mpc.MultiPointCompliance(planar6, [paper_virtual_point])
    assert observed_points(other, paper_mp) == [paper_virtual_point]
    assert observed_points(paper_end_point, paper_mp) == [paper_end_point]
    assert observed_points((paper_virtual_point, paper_end_point), paper_mp) == [paper_virtual_point, paper_end_point]
    assert observed_points(iter([paper_end_point]), paper_mp) == [paper_end_point]


@pytest.mark.parametrize(
    "observe, match",
    [
        (3, "observe: expected a MultiPointCompliance, CompliancePoints or None, got int"),
        (["end"], r"observe\[0\]: expected a CompliancePoint, got str"),
    ],
)
def test_observed_points_errors(paper_mp, observe, match):
    with pytest.raises(InputError, match=match):
        observed_points(observe, paper_mp)


def test_observed_points_names_must_differ(paper_mp, paper_end_point):
    with pytest.raises(InputError, match=r"observe: expected distinct point names, got \['end', 'end'\]"):
        observed_points([paper_end_point, paper_end_point], paper_mp)
