"""Your own arm: a URDF file, its frames, a hand point and a virtual point on a link, in a closed loop.

Run: ``python docs/tutorials/own_arm.py`` (about 10 s). The arm is the UR5 of example-robot-data, loaded
from its file as you would load yours. The hand gets a translational compliance, and a virtual point in
the middle of the forearm is held stiff in the horizontal plane. A 1 N force held on the hand must then
move the hand by ``C* F`` and leave the forearm's point where it was; the same arm under the hand point
alone lets the forearm move.
"""

import numpy as np

import multipoint_ctrl as mpc
from multipoint_ctrl.drake import Disturbance, Step, simulate
from multipoint_ctrl.kinematics import robots

# 1. Your URDF. Meshes under package:// are found in the folders above the file, or in package_dirs=[...].
urdf = robots.example_robot_data_root() / "example-robot-data/robots/ur_description/urdf/ur5_robot.urdf"
robot = mpc.RobotModel.from_urdf(urdf)  # meshes and packages are checked now, not when Drake loads it
print(f"{robot.name}: {robot.nq} joints {robot.joint_names}")
print("frames:", ", ".join(robot.frame_names))  # the names a point's frame= can take

# 2. A configuration to hold, inside the joint limits (an error names the joint otherwise).
q_c = np.array([0.3, -1.2, 1.4, -1.6, -1.4, 0.4])  # [rad]
robot.check_within_limits(q_c)

# 3. The points: the hand's translation (world axes), and the middle of the forearm (its frame's z runs
#    along the link, 0.39 m to the wrist) held in world x and y.
hand = mpc.CompliancePoint("hand", frame="tool0", axes="translation", compliance=[0.002, 0.002, 0.002])  # [m/N]
forearm = mpc.CompliancePoint("forearm", frame="forearm_link", offset=(0, 0, 0.2), axes=["x", "y"],
                              compliance=[0.001, 0.001])  # fmt: skip
mp = mpc.MultiPointCompliance(robot, [hand, forearm], null_compliance=0.05)
sol = mp.solve(q_c)
J = mp.jacobian(q_c)
error = np.abs(J @ sol.C_joint @ J.T - mp.C_des).max()  # [m/N]
print(f"case {sol.case.value}, rank {sol.rank}, max |J C_j J^T - C*| = {error:.1e}")

# 4. The closed loop in Drake: gravity compensated, a 1 N push along world x held on the hand from 0.1 s. The
#    compliance is a linear property: a force that moves the arm by much more than millimetres meets it less
#    closely (5 N here: 11 % short), as the arm's geometry and the load's lever arms change with the motion.
F = np.array([1.0, 0.0, 0.0])  # [N], world axes
push = Disturbance("tool0", force=F, profile=Step(0.1, None))  # [N], world axes
cfg = mpc.ControllerConfig(damping_ratio=1.0, gravity_compensation=True)
multi = simulate(mp, q_c, 4.0, disturbance=push, controller=cfg, observe=mp, sample_dt=0.01)
alone = simulate(mpc.active_stiffness(mp), q_c, 4.0, disturbance=push, controller=cfg, observe=mp, sample_dt=0.01)
expected = mp.C_des[:3, :3] @ F * 1e3  # [mm]: the hand's C* F
for label, res in (("multi-point", multi), ("hand alone", alone)):
    hand_x, forearm_xy = res.final["hand"][0] * 1e3, np.linalg.norm(res.final["forearm"]) * 1e3
    print(f"{label:12s} hand x moved {hand_x:.3f} mm (C* F = {expected[0]:.3f} mm), forearm moved {forearm_xy:.3f} mm")
