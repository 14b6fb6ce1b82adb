"""A real contact in Drake for the contact tests: the Panda's collision geometry striking a box.

Drake's discrete plant (1 ms, point contact, the arm's self-collisions filtered out) of
example-robot-data's ``panda_collision.urdf``, held by PD + gravity at 1 kHz (zero-order hold);
the set-point turns joint 1 by -0.15 rad over 0.2-0.8 s, so that link 6 strikes a box beside the
wrist, bounces and comes to rest on it. Each tick feeds the momentum observer and records its
residual and Drake's generalized contact force on the arm.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from pydrake.geometry import Box, CollisionFilterDeclaration, GeometrySet
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, CoulombFriction
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from multipoint_ctrl import RobotModel
from multipoint_ctrl.drake.plant import add_arm_plant
from multipoint_ctrl.kinematics import robots
from multipoint_ctrl.kinematics.momentum_observer import MomentumObserver

T = 1e-3
KP = np.full(7, 100.0)
KD = np.array([10.0, 10.0, 10.0, 10.0, 3.0, 3.0, 1.0])
PANDA_COLLISION = robots.urdf_path("panda").with_name("panda_collision.urdf")


@dataclass
class BoxContactRun:
    """Per tick: ``q``, the observer's ``r`` and Drake's generalized contact force ``tau_c`` [N m];
    at the end, Drake's contact point(s) as ``(body, p_W, force on the arm's body [N])``."""

    robot: RobotModel
    q: np.ndarray
    r: np.ndarray
    tau_c: np.ndarray
    contacts: list[tuple[str, np.ndarray, np.ndarray]]


def collision_panda() -> RobotModel:
    """The Panda loaded from its collision URDF (the geometry Drake's contact and the localizer see)."""
    return RobotModel.from_urdf(
        PANDA_COLLISION, [robots.example_robot_data_root()], name="panda", joints=robots.ARMS["panda"].joints
    )


def run_box_contact(gain: float, ticks: int = 1200) -> BoxContactRun:
    robot = collision_panda()
    builder = DiagramBuilder()
    plant, scene = AddMultibodyPlantSceneGraph(builder, time_step=T)
    with warnings.catch_warnings():  # the URDF's joint damping is left out (Pinocchio has none): a notice
        warnings.simplefilter("ignore")
        arm = add_arm_plant(plant, robot, collisions=True, visuals=False)
    q0 = robots.PANDA_Q_READY.copy()
    robot.update(q0)
    _, p5 = robot.frame_pose(robot.frame_id("panda_link5"))
    # a box 1 cm beside the links' 9 cm collision radius, level with the wrist
    X_WB = RigidTransform(p5 + np.array([0.0, -0.09 - 0.01 - 0.1, 0.05]))
    plant.RegisterCollisionGeometry(plant.world_body(), X_WB, Box(0.12, 0.2, 0.16), "box", CoulombFriction(0.5, 0.5))
    plant.Finalize()
    own = GeometrySet()
    for b in plant.GetBodyIndices(arm):
        own.Add(plant.GetCollisionGeometriesForBody(plant.get_body(b)))
    scene.collision_filter_manager().Apply(CollisionFilterDeclaration().ExcludeWithin(own))
    diagram = builder.Build()
    root = diagram.CreateDefaultContext()
    ctx = plant.GetMyMutableContextFromRoot(root)
    plant.SetPositions(ctx, q0)
    sim = Simulator(diagram, root)
    contact = plant.get_generalized_contact_forces_output_port(arm)
    obs = MomentumObserver(robot, gain, period=T)
    u = np.zeros(7)
    qs, rs, taus = [], [], []
    for k in range(ticks):
        q, v = plant.GetPositions(ctx), plant.GetVelocities(ctx)
        qs.append(q)
        rs.append(obs.update(q, v, u))  # u: the torque held over the step that ends now
        taus.append(contact.Eval(ctx).copy())  # the contact's generalized force over that step
        q_set = q0.copy()
        q_set[0] -= 0.15 * np.clip((k * T - 0.2) / 0.6, 0.0, 1.0)
        u = -plant.CalcGravityGeneralizedForces(ctx) + KP * (q_set - q) - KD * v
        plant.get_actuation_input_port().FixValue(ctx, u)
        sim.AdvanceTo((k + 1) * T)
    results = plant.get_contact_results_output_port().Eval(ctx)
    contacts = []
    for i in range(results.num_point_pair_contacts()):
        info = results.point_pair_contact_info(i)
        a, b = plant.get_body(info.bodyA_index()), plant.get_body(info.bodyB_index())
        # contact_force() acts on body B; the arm's body is A here (the box is the world's)
        on_arm = -info.contact_force() if b.model_instance() != arm else info.contact_force()
        body = a if a.model_instance() == arm else b
        contacts.append((body.name(), info.contact_point().copy(), on_arm))
    return BoxContactRun(robot, np.array(qs), np.array(rs), np.array(taus), contacts)
