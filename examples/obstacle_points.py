"""Virtual end-points found from the obstacles: ObstaclePoints beside the end-point, in a closed loop.

Run: ``python examples/obstacle_points.py``. At each configuration ObstaclePoints asks Coal for the
closest point of every link to every obstacle and controls the links that come within
``activation_distance``. The script prints the points found at rest and the smallest link-obstacle
clearance under a 20 N pulse, with and without them.
"""

import numpy as np

import multipoint_ctrl as mpc
from multipoint_ctrl import ControllerConfig
from multipoint_ctrl.apps.scenarios import paper_obstacles
from multipoint_ctrl.drake import Disturbance, Pulse, simulate
from multipoint_ctrl.kinematics.obstacles import ObstacleScene

robot = mpc.robots.load("planar_6link")
q_c = np.array([1.2, -0.8, 1.4, -0.6, -1.2, -1.0])  # [rad]
boxes = paper_obstacles()  # two 0.1 m boxes beside link 3; any Box, Sphere or Cylinder works
end = mpc.CompliancePoint("end", frame="tip", axes="planar", compliance=[0.05, 0.01, 0.01])
near = mpc.ObstaclePoints(
    boxes,
    axes="planar",  # x along the link, y along the separating normal, rotation
    tangent_compliance=0.05,  # [m/N]
    rotation_compliance=0.01,  # [rad/(N m)]
    normal_compliance=0.01,  # [m/N] at full_distance and closer
    far_compliance=0.1,  # [m/N] at activation_distance
    activation_distance=0.1,  # [m]
    full_distance=0.05,  # [m]
)
controllers = {
    "active stiffness (end-point alone)": mpc.MultiPointCompliance(robot, [end], null_compliance=0.1),
    "end-point + obstacle points": mpc.MultiPointCompliance(robot, [end, near], null_compliance=0.1),
}
mp = controllers["end-point + obstacle points"]
sol = mp.solve(q_c)
found = [p.name for p in mp.point_sources[0].last_points]  # the points placed at the last solve
print(f"at rest: {found}, {sol.case.value}, rank {sol.rank}")

scene = ObstacleScene(robot, boxes)
push = Disturbance("tip", force=[-20.0, -20.0, 0.0], profile=Pulse(0.1, 0.1))  # [N], world axes
for label, mp in controllers.items():
    res = simulate(
        mp, q_c, 2.0, disturbance=push, time_step=1e-3, sample_dt=0.01, controller=ControllerConfig(damping=1.0)
    )
    clearance = min(scene.min_distance(q) for q in res.q)
    print(f"{label:<36} minimum clearance {clearance * 1e3:6.1f} mm (35 mm at rest, < 0: collision)")
