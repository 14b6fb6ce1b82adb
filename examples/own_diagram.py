"""Put the multi-point controller into a Drake diagram of your own: plant, weld, controller, disturbance, logging.

Run: ``python examples/own_diagram.py``. It builds the paper's six-link arm between two boxes,
pushes its end-point with the paper's 20 N for 0.1 s and prints how far the virtual end-point on
link 3 moved towards the boxes, and the torque the controller commanded.
"""

import numpy as np
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

import multipoint_ctrl as mpc
from multipoint_ctrl import ControllerConfig
from multipoint_ctrl.drake import Disturbance, DisturbanceSource, MultiPointComplianceController, Pulse, add_arm_plant

# The arm and its points: the end-point and a virtual end-point at the middle of link 3.
robot = mpc.robots.load("planar_6link")  # its URDF is mpc.robots.urdf_path("planar_6link")
q_c = np.array([1.2, -0.8, 1.4, -0.6, -1.2, -1.0])  # the equilibrium [rad]
th3 = q_c[:3].sum()  # link 3's direction: x_v1 along it, y_v1 towards the obstacles
R_WT = np.array([[np.cos(th3), -np.sin(th3), 0], [np.sin(th3), np.cos(th3), 0], [0, 0, 1]])
end = mpc.CompliancePoint("end", frame="tip", axes="planar", compliance=[0.05, 0.01, 0.01])
v1 = mpc.CompliancePoint(
    "v1", frame="link3", offset=(0.1, 0, 0), axes="planar", compliance=[0.05, 0.01, 0.01], task_frame=R_WT
)
mp = mpc.MultiPointCompliance(robot, [end, v1], null_compliance=0.1)

builder = DiagramBuilder()
plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
# add_arm_plant parses the same URDF Pinocchio read and welds the base link to the world. A plant of
# your own must weld the base too (plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base_link")));
# without it the controller refuses the plant's free base.
arm = add_arm_plant(plant, robot)
plant.Finalize()

ctrl = builder.AddSystem(MultiPointComplianceController(mp, q_c, ControllerConfig(damping=1.0), plant=plant))
builder.Connect(plant.get_state_output_port(), ctrl.get_input_port_estimated_state())
builder.Connect(ctrl.get_output_port_actuation(), plant.get_actuation_input_port())

# The disturbance: a force at a frame of the arm, as ExternallyAppliedSpatialForce for the plant.
push = Disturbance("tip", force=[-20.0, -20.0, 0.0], profile=Pulse(0.1, 0.1))  # [N], world axes
source = builder.AddSystem(DisturbanceSource(plant, push, arm))
builder.Connect(source.get_output_port_spatial_forces(), plant.get_applied_spatial_force_input_port())

# Logging: the state and the commanded torque every 5 ms.
state_log = LogVectorOutput(plant.get_state_output_port(), builder, 0.005)
torque_log = LogVectorOutput(ctrl.get_output_port_actuation(), builder, 0.005)
diagram = builder.Build()

simulator = Simulator(diagram)
context = simulator.get_mutable_context()
plant.SetPositions(plant.GetMyMutableContextFromRoot(context), q_c)
simulator.AdvanceTo(2.0)

states = state_log.FindLog(context).data().T  # (N, 12): q, then v
taus = torque_log.FindLog(context).data().T  # (N, 6) [N m]
link3 = robot.frame_id("link3")


def virtual_point(q):
    """The middle of link 3 in the world [m]."""
    robot.update(q)
    R, p = robot.frame_pose(link3)
    return p + R @ np.array([0.1, 0.0, 0.0])


# the virtual end-point's displacement along y_v1, towards the obstacles
y_v1 = np.array([R_WT[:, 1] @ (virtual_point(q) - virtual_point(q_c)) for q in states[:, :6]])
print(f"peak |y_v1| = {np.abs(y_v1).max() * 1e3:.1f} mm")
print(f"largest commanded torque = {np.abs(taus).max():.1f} N m")
