"""Your first compliance points: the end-point and a virtual point on a link, solved and run in Drake.

Run: ``python docs/tutorials/first_points.py`` (about 5 s). The paper's six-link arm: a point at the
tip and a virtual end-point in the middle of link 3, stiff across the link. The script solves the joint
stiffness, checks that both points get the compliance asked, then pushes the tip with a 20 N pulse,
once under multi-point control and once under the end-point alone, and prints how far the virtual
point moved across link 3 under each.
"""

import numpy as np

import multipoint_ctrl as mpc
from multipoint_ctrl.drake import Disturbance, Pulse, simulate

# 1. The arm, and a configuration to hold: the paper's six-link planar arm (Table 1).
robot = mpc.robots.load("planar_6link")
print("frames:", ", ".join(robot.frame_names[1:]))  # where points can go (the first frame is the universe)
q_c = np.array([1.2, -0.8, 1.4, -0.6, -1.2, -1.0])  # [rad]

# 2. The points. A task frame is a rotation R_WT whose columns are the task axes in world coordinates:
#    for the virtual point, x along link 3 and y across it, towards the obstacles of the paper's scene.
th3 = q_c[:3].sum()
R_WT = np.array([[np.cos(th3), -np.sin(th3), 0], [np.sin(th3), np.cos(th3), 0], [0, 0, 1]])
end = mpc.CompliancePoint("end", frame="tip", axes="planar", compliance=[0.05, 0.01, 0.01])
v1 = mpc.CompliancePoint(
    "v1", frame="link3", offset=(0.1, 0, 0), axes="planar", compliance=[0.05, 0.01, 0.01], task_frame=R_WT
)
mp = mpc.MultiPointCompliance(robot, [end, v1], null_compliance=0.1)

# 3. The joint compliance that gives both points what they ask (eq. 7-16 of the paper).
sol = mp.solve(q_c)
J = mp.jacobian(q_c)  # 6 x 6: each point's rows in its task frame
print(f"case {sol.case.value}, rank {sol.rank}, {J.shape[0]} rows x {J.shape[1]} joints")
print(f"max |J C_j J^T - C*| = {np.abs(J @ sol.C_joint @ J.T - mp.C_des).max():.1e}")
print("K_j diagonal [N m/rad]:", np.round(np.diag(sol.K_joint), 1))

# 4. The closed loop, against the end-point alone (Salisbury's active stiffness control). observe=mp logs
#    the virtual point under both controllers: the baseline has no point v1 of its own.
push = Disturbance("tip", (0, 0, 0), force=[-20, -20, 0], profile=Pulse(0.1, 0.1))  # 20 N, 0.1 s at t = 0.1 s
cfg = mpc.ControllerConfig(damping=1.0)  # B_j = 1 I [N m s/rad]
multi = simulate(mp, q_c, 2.0, disturbance=push, controller=cfg, observe=mp)
alone = simulate(mpc.active_stiffness(mp), q_c, 2.0, disturbance=push, controller=cfg, observe=mp)
y_multi, y_alone = (abs(r.peak["v1"][1]) * 1e3 for r in (multi, alone))
print(f"peak |y_v1|: multi-point {y_multi:.1f} mm, end-point alone {y_alone:.1f} mm, ratio {y_multi / y_alone:.2f}")
