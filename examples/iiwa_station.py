"""The multi-point controller in manipulation's HardwareStation: Drake's iiwa, a WSG, a table, a brick.

Builds the station from examples/iiwa_station.scenario.yaml offline (the bundled drake_models), adds
the controller with compliance points on the hand and the elbow, holds for 0.5 s, then pushes the hand
with 5 N and prints where the points went. Needs `pip install "multipoint_ctrl[station]"`.
"""

from pathlib import Path

import numpy as np
from manipulation.station import LoadScenario, MakeHardwareStation
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

import multipoint_ctrl as mpc
from multipoint_ctrl.drake.models import use_bundled_drake_models
from multipoint_ctrl.drake.station import add_compliance_controller
from multipoint_ctrl.kinematics import robots

scenario = LoadScenario(filename=str(Path(__file__).with_name("iiwa_station.scenario.yaml")))
q_c = np.array(robots.ARMS["iiwa14"].q_home)  # the scenario's default joint positions
hand_offset = np.array([0.0, 0.0, 0.2])  # [m] in iiwa_link_7: between the fingertips
mp = mpc.MultiPointCompliance(
    robots.load("iiwa14"),
    [
        mpc.CompliancePoint(
            "hand", "iiwa_link_7", offset=hand_offset, axes="spatial", compliance=[1e-3] * 3 + [1e-2] * 3
        ),
        mpc.CompliancePoint("elbow", "iiwa_link_4", axes=[1], compliance=[5e-4]),
    ],
    null_compliance=0.1,
)

builder = DiagramBuilder()
station = builder.AddSystem(MakeHardwareStation(scenario, parser_preload_callback=use_bundled_drake_models))
config = mpc.ControllerConfig(damping_ratio=1.0)
add_compliance_controller(builder, station, mp, q_c, arm="iiwa", controller=config)
builder.Connect(builder.AddSystem(ConstantVectorSource([0.05])).get_output_port(), station.GetInputPort("wsg.position"))
builder.Connect(
    builder.AddSystem(ConstantVectorSource([40.0])).get_output_port(), station.GetInputPort("wsg.force_limit")
)
builder.ExportInput(station.GetInputPort("applied_spatial_force"), "push")
diagram = builder.Build()

context = diagram.CreateDefaultContext()
plant = station.GetSubsystemByName("plant")
diagram.GetInputPort("push").FixValue(context, [])
simulator = Simulator(diagram, context)
simulator.AdvanceTo(0.5)
iiwa = plant.GetModelInstanceByName("iiwa")
q_held = plant.GetPositions(plant.GetMyContextFromRoot(context), iiwa)
print(f"held under gravity: max |q - q_c| = {np.abs(q_held - q_c).max():.2e} rad")

push = ExternallyAppliedSpatialForce()
push.body_index = plant.GetBodyByName("iiwa_link_7").index()
push.p_BoBq_B = hand_offset
force = np.array([0.0, 4.0, -3.0])  # [N], world axes
push.F_Bq_W = SpatialForce(np.zeros(3), force)
diagram.GetInputPort("push").FixValue(context, [push])
simulator.AdvanceTo(5.5)
q = plant.GetPositions(plant.GetMyContextFromRoot(context), iiwa)
before, after = mp.point_poses(q_c), mp.point_poses(q)
hand = (after["hand"][1] - before["hand"][1]) * 1e3
predicted = 1e-3 * force * 1e3  # C*_hand F [mm]
print(f"push {force.tolist()} N on the hand: it moved {np.round(hand, 2).tolist()} mm (C* F = {predicted.tolist()} mm)")
print(f"the elbow's held row (world y) moved {(after['elbow'][1][1] - before['elbow'][1][1]) * 1e3:.3f} mm")
