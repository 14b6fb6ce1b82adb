"""Serial arms (example-robot-data's and the bundled FR3) end to end: Pinocchio's Jacobians against
Drake's, the solver's exact fit, and a short closed loop built as the docs site's "Your own arm" tutorial
tells a user.

One model per arm, loaded once for the module; the closed loop is 0.2 s per arm.
"""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable

import multipoint_ctrl as mpc
from multipoint_ctrl import ControllerConfig
from multipoint_ctrl.drake import simulate
from multipoint_ctrl.drake.plant import JointMap, add_arm_plant, drake_frame
from multipoint_ctrl.kinematics import robots

EPS = np.finfo(float).eps
ARMS = ["ur3", "ur5", "ur10", "xarm7", "kinova", "panda", "fr3", "talos_left_arm", "tiago_arm"]
#: A link in the middle of each arm, for a virtual point.
MID_LINK = {
    "ur3": "forearm_link",
    "ur5": "forearm_link",
    "ur10": "forearm_link",
    "xarm7": "link4",
    "kinova": "j2s6s200_link_3",
    "panda": "panda_link4",
    "fr3": "fr3_link4",
    "talos_left_arm": "arm_left_4_link",
    "tiago_arm": "arm_4_link",
}


@pytest.fixture(scope="module", params=ARMS)
def arm(request):
    """``(name, robot, plant, joint map)`` of one arm; the plant continuous, without geometry."""
    name = request.param
    robot = robots.load(name)
    plant = MultibodyPlant(0.0)
    add_arm_plant(plant, robot, visuals=False, joint_damping="urdf")
    plant.Finalize()
    return name, robot, plant, JointMap.from_plant(plant, robot)


def random_q(robot: mpc.RobotModel, rng: np.random.Generator) -> np.ndarray:
    lo = np.where(np.isfinite(robot.q_lower), robot.q_lower, -np.pi)
    hi = np.where(np.isfinite(robot.q_upper), robot.q_upper, np.pi)
    return rng.uniform(lo, hi)


def test_continuous_joints_are_one_angle_each():
    kinova = robots.load("kinova")
    assert kinova.model.nq == 9 and kinova.nq == kinova.nv == 6
    assert kinova.continuous_joints == ["j2s6s200_joint_1", "j2s6s200_joint_4", "j2s6s200_joint_6"]
    q = np.array([3.0, 2.9, 1.3, -3.0, 1.4, 0.2])
    c = kinova.configuration(q)
    np.testing.assert_allclose(c[:2], [np.cos(3.0), np.sin(3.0)], rtol=0, atol=EPS)
    np.testing.assert_allclose(kinova.angles(c), q, rtol=0, atol=4 * EPS)
    assert np.isinf(kinova.q_lower[0]) and np.isinf(kinova.q_upper[3])


def test_jacobians_match_drake(arm, rng):
    """Frame Jacobians (end-effector and a mid link, a point off its origin) at seeded configurations."""
    name, robot, plant, jm = arm
    robot = robot.copy()
    ctx = plant.CreateDefaultContext()
    cols = jm.v_index - plant.num_positions()
    offset = np.array([0.03, -0.02, 0.05])
    fid = robot.add_point_frame("probe", MID_LINK[name], offset)
    for _ in range(3):
        q = random_q(robot, rng)
        x = np.zeros(jm.n_state)
        x[jm.q_index] = q
        plant.SetPositionsAndVelocities(ctx, x)
        robot.update(q)
        for frame, pin_id, p in (
            (robots.ARMS[name].end_frame, robot.frame_id(robots.ARMS[name].end_frame), np.zeros(3)),
            (MID_LINK[name], fid, offset),
        ):
            F = drake_frame(plant, frame)
            Jd = plant.CalcJacobianSpatialVelocity(
                ctx, JacobianWrtVariable.kV, F, p, plant.world_frame(), plant.world_frame()
            )[:, cols]
            J = robot.frame_jacobian(pin_id)
            scale = max(1.0, np.abs(Jd).max())
            np.testing.assert_allclose(J[:3], Jd[3:], rtol=0, atol=100 * EPS * scale)
            np.testing.assert_allclose(J[3:], Jd[:3], rtol=0, atol=100 * EPS * scale)


def arm_mp(name: str, robot: mpc.RobotModel) -> mpc.MultiPointCompliance:
    """The hand, 6-D in world axes: square on a 6-joint arm, under-constrained on a 7-joint one."""
    points = [
        mpc.CompliancePoint(
            "hand", robots.ARMS[name].end_frame, axes="spatial", compliance=[2e-3, 2e-3, 2e-3, 2e-2, 2e-2, 2e-2]
        )
    ]
    return mpc.MultiPointCompliance(robot, points, null_compliance=0.05)


def test_exact_fit_at_home(arm):
    """Square (6 joints) or under-constrained (7): ``J C_j J^T = C*`` to round-off."""
    name, robot, _, _ = arm
    mp = arm_mp(name, robot)
    q = np.array(robots.ARMS[name].q_home)
    sol = mp.solve(q)
    J = mp.jacobian(q)
    assert sol.case == ("square" if robot.nv == 6 else "under-constrained")
    s = np.linalg.svd(J, compute_uv=False)
    cond = s[0] / s[-1]
    C_des = mp.C_des
    # C_j carries J^-1 twice: the fit's round-off is ~ cond(J)^2 eps relative to C*
    np.testing.assert_allclose(J @ sol.C_joint @ J.T, C_des, rtol=0, atol=10 * cond**2 * EPS * C_des.max())
    np.testing.assert_allclose(sol.K_joint @ sol.C_joint, np.eye(robot.nv), rtol=0, atol=10 * cond**2 * EPS)


def test_short_closed_loop_is_passive(arm):
    """``simulate`` on each arm: fixed gains, gravity compensated, released 0.05 rad off.

    With ``g(q)`` cancelled exactly and a constant ``K_j``, ``E = 1/2 v^T M v + 1/2 e^T K_j e`` can only
    fall (``dE/dt = -v^T B_j v``); a wrong joint order, a gravity or inertia mismatch between
    Pinocchio and Drake, or an undriven joint would show as energy gained.
    """
    name, robot, _, _ = arm
    mp = arm_mp(name, robot)
    q_c = np.array(robots.ARMS[name].q_home)
    q0 = q_c + 0.05 * np.where(np.arange(robot.nv) % 2 == 0, 1.0, -1.0)
    res = simulate(
        mp,
        q_c,
        0.2,
        q0=q0,
        accuracy=1e-7,
        sample_dt=0.01,
        controller=ControllerConfig(gains="fixed", damping=0.5, gravity_compensation=True),
    )
    K = mp.solve(q_c).K_joint
    e = res.q - q_c
    E = np.array([0.5 * v @ robot.mass_matrix(q) @ v for q, v in zip(res.q, res.v, strict=True)])
    E += 0.5 * np.einsum("ti,ij,tj->t", e, K, e)
    assert np.isfinite(res.tau).all()
    assert E[-1] < E[0]
    # the integrator's error control (accuracy 1e-7) bounds any rise between samples
    assert np.diff(E).max() <= 1e-5 * E[0]
    assert np.abs(res.q - q_c).max() < 0.2
