"""A link pressed into a plate in Drake: a compliance controller's closed loop against real contact.

The scene of :mod:`~multipoint_ctrl.apps.demos.contact_scene`: Drake's discrete plant of the arm's
collision geometry (point contact, friction 0.5, the arm's self-collisions filtered out) and a
4 x 5 x 5 cm plate on the world, the
:class:`~multipoint_ctrl.drake.controller.MultiPointComplianceController` at its period with a
moving desired state, and a measured joint torque (what the controller applied plus Drake's
``RandomSource`` white noise) on its ``measured_torque`` port where it has contact points. Scored
against Drake's ``ContactResults``.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
from pydrake.common import RandomDistribution, RandomGenerator
from pydrake.geometry import Box, CollisionFilterDeclaration, GeometrySet
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, CoulombFriction
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Adder, Gain, RandomSource, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from ..control.config import ControllerConfig
from ..errors import InputError
from ..kinematics.contact_estimate import ContactStatus
from ..kinematics.multipoint import MultiPointCompliance
from ..kinematics.robot_model import RobotModel
from .controller import MultiPointComplianceController
from .plant import add_arm_plant

__all__ = ["press_into_plate", "arm_and_plate"]


#: [ticks] a contact that ends within this many ticks of its first and is followed by as many without
#: 1 N of true force is a graze, not the press: the delays' clocks start again at the next contact
SEPARATE = 20
#: [m] a standing point's move in one tick from which it counts as a jump (``point_jumps``): a move to
#: another sample (1 cm apart), not ContactPoints' drift of ``1 / follow_ticks`` of the way
JUMP = 0.002
#: the estimates that say no contact is there
_QUIET = (ContactStatus.NO_CONTACT, ContactStatus.FAULT)


def _plate_pose(p_W: np.ndarray, n_W: np.ndarray, gap: float, half: float = 0.02) -> RigidTransform:
    """The plate's pose: its x axis along ``n_W``, its near face ``gap`` beyond ``p_W``."""
    x = n_W
    a = np.eye(3)[int(np.argmin(np.abs(x)))]
    y = np.cross(x, a)
    y /= np.linalg.norm(y)
    R = RotationMatrix(np.column_stack([x, y, np.cross(x, y)]))
    p_WO: Any = p_W + (gap + half) * x  # Any: pydrake's stubs match no numpy array
    return RigidTransform(R, p_WO)


def arm_and_plate(
    builder: DiagramBuilder,
    robot: RobotModel,
    p_W: np.ndarray,
    n_W: np.ndarray,
    *,
    time_step: float,
    gap: float = 0.005,
) -> tuple[Any, Any, Any]:
    """The scene in ``builder``: the arm's collision geometry and the plate, ``(plant, scene_graph, instance)``.

    Drake's discrete plant at ``time_step`` [s] with the arm (``add_arm_plant(..., collisions=True)``),
    a 4 x 5 x 5 cm plate on the world whose near face lies ``gap`` [m] beyond the surface point
    ``p_W`` [m], normal to the outward normal ``n_W`` there (friction 0.5), the plant finalized and
    the arm's collisions with itself filtered out.
    """
    plant, scene = AddMultibodyPlantSceneGraph(builder, time_step=time_step)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        instance = add_arm_plant(plant, robot, collisions=True, visuals=False)
    plant.RegisterCollisionGeometry(
        plant.world_body(), _plate_pose(p_W, n_W, gap), Box(0.04, 0.05, 0.05), "plate", CoulombFriction(0.5, 0.5)
    )
    plant.Finalize()
    own = GeometrySet()
    for b in plant.GetBodyIndices(instance):
        own.Add(plant.GetCollisionGeometriesForBody(plant.get_body(b)))
    scene.collision_filter_manager().Apply(CollisionFilterDeclaration().ExcludeWithin(own))
    return plant, scene, instance


def press_into_plate(
    mp: MultiPointCompliance,
    config: ControllerConfig,
    end_frame: str,
    q0: np.ndarray,
    dq: np.ndarray,
    p_W: np.ndarray,
    n_W: np.ndarray,
    *,
    noise: float,
    seed: int,
    normal_compliance: float,
    ramp: float = 0.1,
    hold: float = 0.3,
    tail: int = 100,
    gap: float = 0.005,
    press_force: float = 5.0,
    link: str | None = None,
    settle_speed: float | None = None,
    settle_max: float = 1.0,
) -> dict[str, Any]:
    """One closed-loop run of the controller pressing a link into a plate; what it measured.

    Args:
        mp: the arm (loaded from its collision URDF) and its points.
        config: the controller's options (sampled; with ContactPoints: measured gains and a tank).
        end_frame: the end-point's frame, whose displacement from its desired position is measured.
        q0: the start [rad].
        dq: the desired state's move [rad], made over ``ramp``.
        p_W: the surface point at ``q0`` [m]: the plate's face lies ``gap`` beyond it.
        n_W: the surface's outward normal there: the plate's face is normal to it.
        noise: [N m] the measured joint torque's white noise per tick (Drake's RandomSource).
        seed: the diagram's random seed.
        normal_compliance: [m/N] the contact point's, for the force it asks.
        ramp: [s] the desired state's move.
        hold: [s] then held.
        gap: [m] the plate's face beyond ``p_W``.
        press_force: [N] the true force whose first tick is ``press_force_tick``.
        link: the body pressed: where given, ``first_force_tick`` and ``press_force_tick`` count
            the true force on it alone (a graze of another link before the press does not start
            the delays' clocks); None: on the whole arm. Either way a graze (:data:`SEPARATE`)
            does not: the clocks start at the first contact that is not one.
        tail: the last ticks over which the normal forces are averaged.
        settle_speed: [rad/s] where given, the hold goes on, ``tail`` ticks at a time, while the
            joint speed (the norm of ``v``) exceeded it over the last ``tail`` ticks and (with a
            contact sensor) a compliance point stands, up to ``settle_max`` [s] more: the forces
            are then measured with the arm at rest, or as near it as ``settle_max`` allows
            (``settle_s``: how much longer it was held).
        settle_max: [s] the most the hold goes on for ``settle_speed``.

    Returns:
        ``overlap`` (the plate touched the arm at the start: nothing else), ``bodies`` touching at
        the end, ``contact_pairs`` (Drake's point pairs then: more than one is a force and a moment,
        not one point force), ``force_W`` and ``p_contact_W`` (Drake's ContactResults: the total
        force on the arm and the force-weighted contact point), ``end_displacement_m``,
        ``first_force_tick`` (the first tick with 1 N of true force, grazes left out),
        ``press_force_tick`` (``press_force``),
        ``tail_speed_max`` [rad/s], ``q_end`` [rad] and ``v_tail_mean`` [rad/s] (the joint velocity
        averaged over the tail), ``tank_J``; with a contact sensor also ``status``,
        ``located_link``, ``detected_at`` (the first tick from ``first_force_tick`` on whose
        estimate says a contact: not "no_contact", not "fault"), ``located_at`` and
        ``appeared_at`` (ticks), ``statuses``, ``point_state``, ``alpha``, ``point`` (where the
        compliance point stood at the end: ``(frame, p_LP, normal_L)``, or None),
        ``point_releases`` (how often the point was released while the link was pressed with
        ``press_force`` or more), ``point_jumps`` (how often the standing point moved by
        :data:`JUMP` or more in one tick, or to another link), ``tail_slip_max`` [m/s] (Drake's
        slip speed at the contact, force-weighted, the most over the tail: a contact that slides
        has friction at its limit),
        ``p_located_W``, and where the point stood over the whole tail ``normal_force_N`` and
        ``asked_normal_force_N`` (averages).
    """
    robot = mp.base_robot
    T = config.period
    if T is None:
        raise InputError("config.period: expected a sampled controller's period [s], got None")
    builder = DiagramBuilder()
    plant, _, instance = arm_and_plate(builder, robot, p_W, n_W, time_step=T, gap=gap)
    ctrl = MultiPointComplianceController(mp, q0, config, plant=plant, desired_state_port=True)
    builder.AddSystem(ctrl)
    m = robot.nv
    breaks = [0.0, ramp, ramp + hold]
    traj = PiecewisePolynomial.FirstOrderHold(breaks, np.column_stack([q0, q0 + dq, q0 + dq]))
    desired = builder.AddSystem(TrajectorySource(traj, output_derivative_order=1))
    builder.Connect(plant.get_state_output_port(), ctrl.get_input_port_estimated_state())
    builder.Connect(desired.get_output_port(), ctrl.get_input_port_desired_state())
    builder.Connect(ctrl.get_output_port_actuation(), plant.get_actuation_input_port())
    if ctrl.contact_sensors:  # the measured joint torque: what was applied, plus the sensor's noise
        rand = builder.AddSystem(RandomSource(RandomDistribution.kGaussian, m, T))
        scale = builder.AddSystem(Gain(noise, m))
        add = builder.AddSystem(Adder(2, m))
        builder.Connect(rand.get_output_port(0), scale.get_input_port())
        builder.Connect(scale.get_output_port(), add.get_input_port(0))
        builder.Connect(ctrl.get_output_port_actuation(), add.get_input_port(1))
        builder.Connect(add.get_output_port(), ctrl.get_input_port_measured_torque())
    diagram = builder.Build()
    root = diagram.CreateDefaultContext()
    diagram.SetRandomContext(root, RandomGenerator(seed))
    pctx = plant.GetMyMutableContextFromRoot(root)
    plant.SetPositions(pctx, q0)
    plant.SetVelocities(pctx, np.zeros(m))
    results_port = plant.get_contact_results_output_port()
    if results_port.Eval(pctx).num_point_pair_contacts():
        return {"overlap": True}
    sim = Simulator(diagram, root)
    sim.Initialize()
    sensor = ctrl.contact_sensors[0] if ctrl.contact_sensors else None
    first = pressing = detected_at = located_at = appeared_at = None
    free = touched = 0  # ticks since the true force was last 1 N or more; the last tick it was
    releases, was = 0, "free"  # how often the compliance point was released while the link was pressed
    jumps, where = 0, None  # how often the standing point jumped (JUMP or more in a tick, or to another link)
    ticks = int(round((ramp + hold) / T))
    q_d = q0 + dq
    speeds: list[float] = []
    slips: list[float] = []
    velocities: list[np.ndarray] = []
    tails: list[tuple[float, float] | None] = []
    end, most = ticks, ticks + (0 if settle_speed is None else int(round(settle_max / T)))
    k = 0
    while k < end:
        k += 1
        sim.AdvanceTo(k * T)
        now = results_port.Eval(pctx)
        force = sum(
            np.linalg.norm(now.point_pair_contact_info(c).contact_force())
            for c in range(now.num_point_pair_contacts())
            if link is None or _arm_body(plant, instance, now.point_pair_contact_info(c)).name() == link
        )
        if force >= 1.0:
            if first is None:  # the delays' clocks start
                first = k
            touched, free = k, 0
        else:
            free += 1
            if first is not None and free >= SEPARATE and touched - first < SEPARATE:
                # a graze that left the link: not the contact whose delays are measured
                first = pressing = detected_at = located_at = appeared_at = None
        if first is not None and pressing is None and force >= press_force:
            pressing = k
        if sensor is not None and first is not None:
            if detected_at is None and sensor.estimate.status not in _QUIET:
                detected_at = k
            if located_at is None and sensor.estimate.located:
                located_at = k
            if appeared_at is None and sensor.source.alpha > 0.0:
                appeared_at = k
            state = sensor.source.state
            if was == "contact" and state == "releasing" and force >= press_force:
                releases += 1
            was = state
            if state == "contact" and sensor.source.p_LP is not None:
                now_at = (sensor.source.frame, sensor.source.p_LP)
                if where is not None and (now_at[0] != where[0] or np.linalg.norm(now_at[1] - where[1]) >= JUMP):
                    jumps += 1
                where = (now_at[0], now_at[1].copy())
        if k > end - tail:
            velocities.append(plant.GetVelocities(pctx).copy())
            speeds.append(float(np.linalg.norm(velocities[-1])))
            slips.append(_slip_speed(now))
            if sensor is not None:
                tails.append(
                    _normal_forces(
                        robot, plant, instance, now, sensor.source, plant.GetPositions(pctx), q_d, normal_compliance
                    )
                )
        standing = sensor is None or sensor.source.state == "contact"
        if k == end and settle_speed is not None and standing and max(speeds) > settle_speed and end < most:
            end = min(end + tail, most)  # not at rest: hold on, the tail measured anew
            speeds.clear()
            slips.clear()
            velocities.clear()
            tails.clear()
    q = plant.GetPositions(pctx)
    results = results_port.Eval(pctx)
    bodies: set[str] = set()
    forces, points = [], []
    for c in range(results.num_point_pair_contacts()):
        info = results.point_pair_contact_info(c)
        arm_is_b = plant.get_body(info.bodyB_index()).model_instance() == instance
        bodies.add(_arm_body(plant, instance, info).name())
        forces.append(info.contact_force() if arm_is_b else -info.contact_force())
        points.append(info.contact_point())
    robot.update(q_d)
    e_d = robot.frame_pose(robot.frame_id(end_frame))[1]
    robot.update(q)
    e = robot.frame_pose(robot.frame_id(end_frame))[1]
    out: dict[str, Any] = {
        "overlap": False,
        "bodies": sorted(bodies),
        "contact_pairs": results.num_point_pair_contacts(),
        "end_displacement_m": float(np.linalg.norm(e - e_d)),
        "first_force_tick": first,
        "press_force_tick": pressing,
        "tail_speed_max": max(speeds),
        "settle_s": (end - ticks) * T,
        "tail_slip_max": max(slips),
        "q_end": q.copy(),
        "v_tail_mean": np.mean(velocities, axis=0),
        "tank_J": float(ctrl.memory(ctrl.GetMyContextFromRoot(root)).tank_level),
    }
    if forces:
        f_arm = np.sum(forces, axis=0)
        w = np.linalg.norm(forces, axis=1)
        out["force_W"] = f_arm
        out["p_contact_W"] = np.average(points, axis=0, weights=w) if w.sum() > 0 else points[0]
    if sensor is not None:
        est = sensor.estimate
        src = sensor.source
        out.update(
            status=est.status.value,
            located_link=est.frame,
            detected_at=detected_at,
            located_at=located_at,
            appeared_at=appeared_at,
            statuses=dict(sensor.statuses),
            point_releases=releases,
            point_jumps=jumps,
            point_state=src.state,
            alpha=src.alpha,
            point=(
                None
                if src.frame is None or src.p_LP is None or src.normal_L is None
                else (src.frame, src.p_LP.copy(), src.normal_L.copy())
            ),
        )
        if est.located:
            out["p_located_W"] = est.p_W
            out["force_located_W"] = est.force_W
        pairs = [x for x in tails if x is not None]
        if len(pairs) == len(tails):  # the point stood over the whole tail
            out["normal_force_N"] = float(np.mean([x[0] for x in pairs]))
            out["asked_normal_force_N"] = float(np.mean([x[1] for x in pairs]))
    return out


def _slip_speed(results: Any) -> float:
    """Drake's slip speed [m/s] of the point pairs, weighted by their force's magnitude (0 without contact)."""
    w = s = 0.0
    for c in range(results.num_point_pair_contacts()):
        info = results.point_pair_contact_info(c)
        f = float(np.linalg.norm(info.contact_force()))
        w, s = w + f, s + f * float(info.slip_speed())
    return s / w if w > 0.0 else 0.0


def _arm_body(plant: Any, instance: Any, info: Any) -> Any:
    """The arm's body of a point pair contact (the other is the plate)."""
    b = plant.get_body(info.bodyB_index())
    return b if b.model_instance() == instance else plant.get_body(info.bodyA_index())


def _normal_forces(
    robot: RobotModel,
    plant: Any,
    instance: Any,
    results: Any,
    src: Any,
    q: np.ndarray,
    q_d: np.ndarray,
    normal_compliance: float,
) -> tuple[float, float] | None:
    """``(measured, asked)`` normal force [N] at the contact point standing now (None: no point).

    Measured: Drake's contact force on the arm against the point's outward normal. Asked: the
    point's displacement the law's spring answers, ``n . J_P(q) (q_d - q)``, over its normal compliance.
    """
    if src.alpha <= 0.0 or src.p_LP is None or src.normal_L is None or src.frame is None:
        return None
    robot.update(q)
    fid = robot.frame_id(src.frame)
    R, p = robot.frame_pose(fid)
    p_now, n_now = p + R @ src.p_LP, R @ src.normal_L
    J_P = robot.point_jacobian(fid, p_now)[:3]
    f = np.zeros(3)
    for c in range(results.num_point_pair_contacts()):
        info = results.point_pair_contact_info(c)
        arm_is_b = plant.get_body(info.bodyB_index()).model_instance() == instance
        f += info.contact_force() if arm_is_b else -info.contact_force()
    return float(-f @ n_now), float(n_now @ (J_P @ (q_d - q))) / normal_compliance
