"""robots.load("fr3") against franka-sim's MJCF: every link frame and the hand at seeded configurations.

The two models are written apart (franka_description's URDF, MuJoCo Menagerie's MJCF) and agree on
the frames: ``fr3_link0..7`` and ``fr3_hand`` of the URDF are the MJCF's bodies of the same names
(``hand`` for the hand) with no offset. franka-sim reports ``O_T_EE`` at ``fr3_link7`` (its
``F_T_EE`` is the identity); the flange ``fr3_link8`` is 0.107 m along its z, ``fr3_hand`` turned
-45 degrees about it, ``fr3_hand_tcp`` 0.1034 m further. (The Jacobians against Drake's:
tests/drake/test_arms.py.)
"""

from __future__ import annotations

import json
import subprocess

import numpy as np
import pytest
from franka_sim_harness import HERE, MJCF

from multipoint_ctrl.kinematics import robots

#: The MJCF's numbers have 7 significant digits (the hand's quaternion 0.9238795, 0.3826834: its
#: rotation is off by up to ~1e-7 rad); over the arm's ~1.2 m that is ~1e-7 m.
TOL = 1e-6


@pytest.fixture(scope="module")
def fr3():
    return robots.load("fr3")


def test_the_fr3_is_bundled_with_its_frames(fr3):
    assert robots.ARMS["fr3"].bundled and robots.urdf_path("fr3").is_file()
    assert fr3.joint_names == [f"fr3_joint{i}" for i in range(1, 8)]
    assert fr3.locked_joints == ("fr3_finger_joint1", "fr3_finger_joint2")
    for frame in [f"fr3_link{i}" for i in range(9)] + ["fr3_hand", "fr3_hand_tcp"]:
        fr3.frame_id(frame)
    np.testing.assert_array_equal(fr3.model.effortLimit, [87, 87, 87, 87, 12, 12, 12])
    assert (robots.urdf_dir() / "fr3" / "LICENSE").is_file() and (robots.urdf_dir() / "fr3" / "NOTICE").is_file()
    assert fr3.package_dirs == [str(robots.urdf_dir())]  # package://fr3/meshes/ is the folder next to the URDF


def test_its_collision_meshes_load_for_obstacles(fr3):
    from multipoint_ctrl.kinematics.obstacles import ObstacleScene, Sphere

    scene = ObstacleScene(fr3, [Sphere("ball", 0.05, (0.8, 0.0, 0.3))])  # out of reach of the ready pose
    assert scene.min_distance(robots.FR3_Q_READY) > 0.0


def test_link_and_hand_poses_match_franka_sims_mjcf(fr3, sim_python, rng):
    lo = np.maximum(fr3.q_lower, [-2.7437, -1.7837, -2.9007, -3.0421, -2.8065, 0.5445, -3.0159])  # the MJCF's ranges
    hi = np.minimum(fr3.q_upper, [2.7437, 1.7837, 2.9007, -0.1518, 2.8065, 4.5169, 3.0159])
    qs = [robots.FR3_Q_READY] + [rng.uniform(lo, hi) for _ in range(5)]
    out = subprocess.run(
        [str(sim_python), str(HERE / "mjcf_poses.py")],
        input=json.dumps({"mjcf": str(MJCF), "q": [q.tolist() for q in qs]}),
        capture_output=True,
        text=True,
        check=True,
        timeout=60,
    )
    answer = json.loads(out.stdout)
    ours = [f"fr3_link{i}" for i in range(8)] + ["fr3_hand"]
    assert answer["bodies"] == ours[:-1] + ["hand"]
    worst = 0.0
    for q, poses in zip(qs, answer["poses"], strict=True):
        fr3.update(q)
        for frame, pose in zip(ours, poses, strict=True):
            R, p = fr3.frame_pose(fr3.frame_id(frame))
            worst = max(worst, np.abs(R - pose["R"]).max(), np.abs(p - pose["p"]).max())
            np.testing.assert_allclose(R, pose["R"], rtol=0, atol=TOL, err_msg=frame)
            np.testing.assert_allclose(p, pose["p"], rtol=0, atol=TOL, err_msg=frame)
    assert 0.0 < worst < TOL, worst  # two models, not one compared with itself


def test_the_hand_tcp_and_flange_offsets(fr3):
    fr3.update(robots.FR3_Q_READY)
    R7, p7 = fr3.frame_pose(fr3.frame_id("fr3_link7"))
    R8, p8 = fr3.frame_pose(fr3.frame_id("fr3_link8"))
    Rh, ph = fr3.frame_pose(fr3.frame_id("fr3_hand"))
    Rt, pt = fr3.frame_pose(fr3.frame_id("fr3_hand_tcp"))
    eps = 1e-15
    np.testing.assert_allclose(R7.T @ (p8 - p7), [0, 0, 0.107], atol=eps)
    np.testing.assert_allclose(R7.T @ (pt - p7), [0, 0, 0.2104], atol=eps)
    c = np.cos(-np.pi / 4)
    np.testing.assert_allclose(R7.T @ Rh, [[c, c, 0], [-c, c, 0], [0, 0, 1]], atol=eps)
    np.testing.assert_allclose(Rt, Rh, atol=eps)
