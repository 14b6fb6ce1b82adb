"""Closed-loop simulation: the diagram of plant, controller, disturbance and loggers, and its run.

``build_diagram`` makes the diagram (plant from the same URDF as ``mp.robot``, base welded,
SceneGraph, :class:`MultiPointComplianceController`, optional :class:`DisturbanceSource`, optional
loggers and Meshcat); ``simulate`` runs Drake's Simulator on it and returns a
:class:`SimulationResult` of plain arrays, with point displacements from a :class:`PointObserver`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from pydrake.geometry import Meshcat, MeshcatVisualizer, SceneGraph
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex
from pydrake.systems.analysis import GetIntegrationSchemes, ResetIntegratorFromFlags, Simulator
from pydrake.systems.framework import Context, Diagram, DiagramBuilder, EventStatus, OutputPort
from pydrake.systems.primitives import ConstantVectorSource, FirstOrderLowPassFilter, VectorLogSink

from ..control.config import DEFAULT_DAMPING, ControllerConfig, checked_keywords
from ..core import validate as V
from ..core.points import AXIS_NAMES, CompliancePoint
from ..errors import GravityOffNotice, InputError
from ..kinematics.load import stacked_wrenches
from ..kinematics.multipoint import MultiPointCompliance
from ..notices import notify
from .controller import MultiPointComplianceController
from .disturbance import Disturbance, DisturbanceSource, ExternalTorque
from .observer import PointObserver, observed_points
from .plant import JointMap, add_arm_plant
from .results import SimulationResult

__all__ = [
    "ArmDiagram",
    "build_diagram",
    "simulate",
    "INTEGRATORS",
    "FIXED_STEP_INTEGRATORS",
    "WallTimeExceeded",
    "LOAD_OBSERVER_GAIN",
]

#: ``K_O`` [1/s] of the external-torque estimate that ``load="estimated"`` is given in simulation: the
#: momentum observer's response ``r' = K_O (tau_ext - r)`` (:mod:`~multipoint_ctrl.kinematics.momentum_observer`)
#: to the joint torque of the disturbance, as Drake computes it; 5 % after 30 ms.
LOAD_OBSERVER_GAIN = 100.0

#: the integrator schemes ``simulate`` takes (Drake's ``GetIntegrationSchemes()``); the default is "runge_kutta3"
INTEGRATORS: tuple[str, ...] = tuple(GetIntegrationSchemes())
#: the schemes without error control: ``max_step`` is their step
FIXED_STEP_INTEGRATORS = ("explicit_euler", "runge_kutta2", "semi_explicit_euler")


class WallTimeExceeded(RuntimeError):
    """A simulation ran longer in wall-clock time than its ``wall_time_limit``.

    Args:
        message: what ran over, and by how much.
        simulated: the simulated time it had reached [s].
        duration: the simulated time asked for [s].
    """

    def __init__(self, message: str, simulated: float, duration: float) -> None:
        super().__init__(message)
        self.simulated, self.duration = simulated, duration


@dataclass(eq=False)
class ArmDiagram:
    """Handles into a built diagram of the arm.

    Attributes:
        diagram: the Diagram (exports ``desired_state`` when the controller has that port).
        plant, scene_graph: the MultibodyPlant and its SceneGraph.
        instance: the arm's model instance.
        controller: the :class:`MultiPointComplianceController`.
        disturbance: the :class:`DisturbanceSource`, or None.
        loggers: ``{"state", "actuation", "wrench"}`` VectorLogSinks (when ``sample_dt`` was given).
        visualizer: the MeshcatVisualizer (when ``meshcat`` was given), else None.
        joint_map: Pinocchio's joint order in the plant.
    """

    diagram: Diagram
    plant: MultibodyPlant
    scene_graph: SceneGraph
    instance: ModelInstanceIndex
    controller: MultiPointComplianceController
    disturbance: DisturbanceSource | None
    loggers: dict[str, VectorLogSink]
    visualizer: MeshcatVisualizer | None
    joint_map: JointMap

    def set_state(self, root_context: Context, q: ArrayLike, v: ArrayLike | None = None) -> None:
        """Set the arm's state in a diagram context.

        Args:
            root_context: the diagram's context.
            q: joint positions (m,) [rad], in Pinocchio's joint order.
            v: joint velocities (m,) [rad/s]; default zero.
        """
        jm = self.joint_map
        m = jm.q_index.size
        q = V.vector(q, "q", m)
        v = np.zeros(m) if v is None else V.vector(v, "v", m)
        ctx = self.plant.GetMyMutableContextFromRoot(root_context)
        x: Any = np.array(self.plant.GetPositionsAndVelocities(ctx))  # Any: pydrake's stubs match no numpy array
        x[jm.q_index] = q
        x[jm.v_index] = v
        self.plant.SetPositionsAndVelocities(ctx, x)

    def release(self) -> None:
        """Drop what the diagram's Python systems hold; the diagram is unusable afterwards.

        pydrake (1.51) keeps a LeafSystem written in Python alive for good once it has declared a
        port or an event on one of its own methods: the callback, held in C++, refers back to the
        system, a cycle Python's garbage collector cannot see (Drake issue #22515). Through the
        system's attributes (the plant, the arm's model, the logs) every diagram built in a loop of
        runs then stays in memory, 2.3 MiB a paper-arm run. Emptying those systems' attributes
        leaves only their small shells behind.
        """
        for system in self.diagram.GetSystems():
            if not type(system).__module__.startswith("pydrake."):
                vars(system).clear()


@checked_keywords(config="controller")
def build_diagram(
    mp: MultiPointCompliance,
    q_equilibrium: ArrayLike,
    *,
    controller: ControllerConfig | None = None,
    desired_state_port: bool = False,
    time_step: float = 0.0,
    disturbance: Disturbance | None = None,
    collisions: bool = False,
    visuals: bool = True,
    joint_damping: str = "zero",
    sample_dt: float | None = None,
    meshcat: Meshcat | None = None,
    point_wrenches: Mapping[str, ArrayLike] | ArrayLike | None = None,
) -> ArmDiagram:
    """The diagram of ``mp``'s arm under multi-point compliance control.

    Args:
        mp: the arm (its ``robot.urdf_path`` is parsed into the plant) and compliance points.
        q_equilibrium: the controller's equilibrium ``q_c`` [rad].
        controller: the controller's options (:class:`~multipoint_ctrl.control.config.ControllerConfig`);
            None is the defaults.
        desired_state_port: give the controller a ``desired_state`` input, exported by the diagram.
        time_step: the plant's time step [s]; 0 (default) is a continuous plant.
        disturbance: a :class:`Disturbance` on the arm, or None.
        collisions: keep the URDF's collision geometry (default off: no contact, as in the paper).
        visuals: keep the URDF's visual geometry (off: for URDFs whose materials or meshes Drake rejects).
        joint_damping: ``"zero"`` (default: Pinocchio's dynamics have none; a notice says what was
            dropped) or ``"urdf"`` (Drake applies the URDF's joint damping); see ``add_arm_plant``.
        sample_dt: add VectorLogSinks (state, actuation, wrench) publishing every ``sample_dt`` [s].
        meshcat: a ``pydrake.geometry.Meshcat`` to draw the arm in (adds a MeshcatVisualizer).
        point_wrenches: with ``controller.load="port"``, the wrenches the controller's
            ``point_wrenches`` input is held at: ``{point name: [fx, fy, fz, tx, ty, tz]}`` [N, N m] in
            world (points left out: zero) or the vector stacked 6 per point; None exports the input as
            the diagram's ``point_wrenches``. It tells the controller the load: the load on the arm is
            the ``disturbance``. With ``load="estimated"`` the controller's ``external_torque`` is the
            disturbance's joint torque through the momentum observer's low-pass (:data:`LOAD_OBSERVER_GAIN`).

    Returns:
        The diagram and handles into it.

    Raises:
        InputError: an argument is not what is expected (the controller checks its own); an unknown
            keyword is an :class:`~multipoint_ctrl.errors.UnknownOptionError` naming the closest option.
    """
    if not isinstance(mp, MultiPointCompliance):
        raise InputError(f"mp: expected a MultiPointCompliance, got {type(mp).__name__}")
    time_step = float(time_step)
    if not math.isfinite(time_step) or time_step < 0.0:
        raise InputError(f"time_step: expected a non-negative time step [s] (0 for continuous), got {time_step!r}")
    if disturbance is not None and not isinstance(disturbance, Disturbance):
        raise InputError(f"disturbance: expected a Disturbance or None, got {type(disturbance).__name__}")
    if sample_dt is not None:
        sample_dt = V.positive_scalar(sample_dt, "sample_dt")
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step)
    instance = add_arm_plant(plant, mp.robot, collisions=collisions, visuals=visuals, joint_damping=joint_damping)
    plant.Finalize()
    system = MultiPointComplianceController(
        mp, q_equilibrium, controller, plant=plant, desired_state_port=desired_state_port
    )
    builder.AddSystem(system)
    system.set_name("multipoint_compliance_controller")
    builder.Connect(plant.get_state_output_port(), system.get_input_port_estimated_state())
    builder.Connect(system.get_output_port_actuation(), plant.get_actuation_input_port())
    if desired_state_port:
        builder.ExportInput(system.get_input_port_desired_state(), "desired_state")
    load = system.config.load
    if point_wrenches is not None and load != "port":
        raise InputError(
            f"point_wrenches: expected None unless controller=ControllerConfig(load='port'), got wrenches with "
            f"load={load!r}"
        )
    if load == "port":
        if point_wrenches is None:
            builder.ExportInput(system.get_input_port_point_wrenches(), "point_wrenches")
        else:
            given = stacked_wrenches(mp, point_wrenches, "point_wrenches")
            full = {p: given.get(p, np.zeros(6)) for p in mp.point_names}
            stacked: Any = np.concatenate([full[p] for p in mp.point_names])  # Any: pydrake's stubs
            held = builder.AddSystem(ConstantVectorSource(stacked))
            held.set_name("point_wrenches")
            builder.Connect(held.get_output_port(), system.get_input_port_point_wrenches())
    source = None
    if disturbance is not None:
        source = DisturbanceSource(plant, disturbance, instance)
        builder.AddSystem(source)
        source.set_name("disturbance")
        builder.Connect(source.get_output_port_spatial_forces(), plant.get_applied_spatial_force_input_port())
    if load == "estimated":
        n_u = system.get_output_port_actuation().size()
        if source is None:
            zeros: Any = np.zeros(n_u)  # Any: pydrake's stubs match no numpy array
            zero = builder.AddSystem(ConstantVectorSource(zeros))
            builder.Connect(zero.get_output_port(), system.get_input_port_external_torque())
        else:
            truth = ExternalTorque(plant, system.joint_map)
            builder.AddSystem(truth)
            truth.set_name("external_torque")
            builder.Connect(plant.get_state_output_port(), truth.get_input_port_state())
            builder.Connect(source.get_output_port_spatial_forces(), truth.get_input_port_spatial_forces())
            observer = builder.AddSystem(FirstOrderLowPassFilter(1.0 / LOAD_OBSERVER_GAIN, n_u))
            observer.set_name("momentum_observer_response")
            builder.Connect(truth.get_output_port(), observer.get_input_port())
            builder.Connect(observer.get_output_port(), system.get_input_port_external_torque())
    loggers: dict[str, VectorLogSink] = {}
    if sample_dt is not None:
        period = sample_dt

        def log(port: OutputPort, name: str) -> None:
            sink = VectorLogSink(port.size(), period)
            builder.AddSystem(sink)
            sink.set_name(f"log_{name}")
            builder.Connect(port, sink.get_input_port())
            loggers[name] = sink

        log(plant.get_state_output_port(), "state")
        log(system.get_output_port_actuation(), "actuation")
        if source is not None:
            log(source.get_output_port_wrench(), "wrench")
    visualizer = None
    if meshcat is not None:
        visualizer = MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat)
    diagram = builder.Build()
    return ArmDiagram(diagram, plant, scene_graph, instance, system, source, loggers, visualizer, system.joint_map)


def _profile_meta(d: Disturbance) -> dict[str, Any]:
    p = d.profile
    name = type(p).__name__
    out: dict[str, Any] = {"disturbance_profile": name if name in ("Step", "Pulse") else "callable"}
    for attr in ("t_on", "t_off", "duration"):
        if hasattr(p, attr):
            val = float(getattr(p, attr))
            out[f"disturbance_{attr}"] = val if math.isfinite(val) else None
    return out


@checked_keywords(config="controller")
def simulate(
    mp: MultiPointCompliance,
    q_equilibrium: ArrayLike,
    duration: float,
    disturbance: Disturbance | None = None,
    *,
    controller: ControllerConfig | None = None,
    observe: MultiPointCompliance | CompliancePoint | Iterable[CompliancePoint] | None = None,
    q0: ArrayLike | None = None,
    v0: ArrayLike | None = None,
    sample_dt: float = 5e-3,
    time_step: float = 0.0,
    accuracy: float | None = None,
    integrator: str = "runge_kutta3",
    max_step: float | None = None,
    wall_time_limit: float | None = None,
    clock: Callable[[], float] | None = None,
    collisions: bool = False,
    visuals: bool = True,
    joint_damping: str = "zero",
    meshcat: Meshcat | None = None,
    point_wrenches: Mapping[str, ArrayLike] | ArrayLike | None = None,
) -> SimulationResult:
    """Run the closed loop of ``mp``'s controller for ``duration`` [s] and return its samples.

    Args:
        mp: the controller's arm and compliance points.
        q_equilibrium: ``q_c`` [rad]; displacements are measured from the points' poses there.
        duration: simulated time [s].
        disturbance: a :class:`Disturbance`, or None.
        controller: the controller's options (:class:`~multipoint_ctrl.control.config.ControllerConfig`);
            None is the defaults.
        observe: the points whose displacements are logged: a MultiPointCompliance (its points), a
            sequence of CompliancePoints, or None (``mp``'s points). The baseline passes the full
            multi-point ``mp`` here, so that its virtual points are logged too.
        q0: initial joint positions [rad]; default ``q_equilibrium``.
        v0: initial joint velocities [rad/s]; default zero.
        sample_dt: logging period [s] (samples at 0, dt, 2 dt, ..., and at ``duration``). Each
            sample ends an integrator step: 1 ms makes the paper's 2 s run ~4x slower than 5 ms.
        time_step: plant time step [s]; 0 (default) is continuous (error-controlled RK3).
        accuracy: the integrator's target accuracy (continuous plant); default Drake's (RK3, 1e-4).
        integrator: the integrator scheme, one of :data:`INTEGRATORS`: "runge_kutta3" (default,
            error-controlled), "implicit_euler", "radau3" (implicit: for stiff loops, such as arms
            with light wrist links), ... or a fixed-step one of :data:`FIXED_STEP_INTEGRATORS`.
        max_step: the integrator's largest step [s] (the step of a fixed-step scheme, which needs
            one); default Drake's (0.1 s; each logged sample ends a step).
        wall_time_limit: stop with :class:`WallTimeExceeded` when the run has taken this long in
            wall-clock time [s] (checked after every integrator step); default no limit.
        clock: the wall clock [s] that ``wall_time_limit`` is measured on; default
            ``time.perf_counter`` (a test passes one of its own, to time out the same way on any machine).
        collisions: keep collision geometry (default off).
        visuals: keep visual geometry (default on).
        joint_damping: ``"zero"`` or ``"urdf"`` (see :func:`build_diagram`).
        meshcat: a Meshcat to record the run in (published as an animation after the run).
        point_wrenches: with ``controller.load="port"`` (needed there): the wrenches the controller's
            ``point_wrenches`` input is held at over the run, ``{point name: [fx, fy, fz, tx, ty, tz]}``
            [N, N m] in world, or stacked 6 per point. This is what the controller is told; the load
            the arm carries is the ``disturbance`` (held with a :class:`Step`), so the two may differ:
            the port at ``F`` and the arm under ``F + dF`` measure the tangent compliance.

    Returns:
        The samples: state, torque, disturbance, and every observed point's displacement.

    Raises:
        InputError: an argument is not what is expected; an unknown keyword is an
            :class:`~multipoint_ctrl.errors.UnknownOptionError` naming the closest option (a
            ControllerConfig field among them: it goes into ``controller``).
    """
    duration = float(duration)
    if not math.isfinite(duration) or duration <= 0.0:
        raise InputError(f"duration: expected a positive time [s], got {duration!r}")
    sample_dt = V.positive_scalar(sample_dt, "sample_dt")
    if integrator not in INTEGRATORS:
        raise InputError(f"integrator: expected one of {', '.join(INTEGRATORS)}, got {integrator!r}")
    if max_step is not None:
        max_step = V.positive_scalar(max_step, "max_step")
    elif integrator in FIXED_STEP_INTEGRATORS:
        raise InputError(f"max_step: expected a step [s] for the fixed-step integrator {integrator!r}, got None")
    if wall_time_limit is not None:
        wall_time_limit = V.positive_scalar(wall_time_limit, "wall_time_limit")
    now = time.perf_counter if clock is None else clock
    t_start = now()
    if controller is not None and controller.load == "port" and point_wrenches is None:
        raise InputError(
            "point_wrenches: expected the held wrenches {point name: [fx, fy, fz, tx, ty, tz]} with "
            "controller=ControllerConfig(load='port'), got None"
        )
    points = observed_points(observe, mp)
    arm = build_diagram(
        mp,
        q_equilibrium,
        time_step=time_step,
        disturbance=disturbance,
        collisions=collisions,
        visuals=visuals,
        joint_damping=joint_damping,
        sample_dt=sample_dt,
        meshcat=meshcat,
        controller=controller,
        point_wrenches=point_wrenches,
    )
    q_c = arm.controller.q_equilibrium
    m = q_c.size
    q0 = q_c.copy() if q0 is None else V.vector(q0, "q0", m)
    mp.robot.notice_outside_limits(q0, "q0")  # a start the joint limits push back from
    if not arm.controller.config.gravity_compensation and not mp.robot.gravity_free:
        notify(
            __name__,
            GravityOffNotice,
            mp.robot.name,
            f"{mp.robot.name}: simulated under gravity without gravity compensation, so the arm sags from q_c "
            "until its springs hold its weight; pass controller=ControllerConfig(gravity_compensation=True) "
            "to hold q_c as a robot's own compensation does",
        )
    v0 = np.zeros(m) if v0 is None else V.vector(v0, "v0", m)
    observer = PointObserver(arm.plant, points, q_c, arm.joint_map, arm.instance)

    simulator = Simulator(arm.diagram)
    if integrator != "runge_kutta3" or max_step is not None:
        step = simulator.get_integrator().get_maximum_step_size() if max_step is None else max_step
        ResetIntegratorFromFlags(simulator, integrator, step)
    if accuracy is not None:
        simulator.get_mutable_integrator().set_target_accuracy(V.positive_scalar(accuracy, "accuracy"))
    if wall_time_limit is not None:
        deadline = t_start + wall_time_limit

        def monitor(root: Context) -> EventStatus:
            if now() < deadline:
                return EventStatus.Succeeded()
            return EventStatus.ReachedTermination(None, "wall-clock time limit reached")

        simulator.set_monitor(monitor)
    context = simulator.get_mutable_context()
    arm.set_state(context, q0, v0)
    if arm.visualizer is not None:
        arm.visualizer.StartRecording()
    simulator.Initialize()
    simulator.AdvanceTo(duration)
    if wall_time_limit is not None and context.get_time() < duration:
        raise WallTimeExceeded(
            f"wall_time_limit: expected the run to end within {wall_time_limit:g} s of wall-clock time, "
            f"got {now() - t_start:.3g} s for {context.get_time():.4g} of {duration:g} s simulated",
            context.get_time(),
            duration,
        )
    for sink in arm.loggers.values():  # a last sample at ``duration`` when k * sample_dt fell short of it
        times = sink.FindLog(context).sample_times()
        if times.size == 0 or times[-1] < duration - 1e-9 * max(1.0, duration):
            sink.ForcedPublish(sink.GetMyContextFromRoot(context))
    if arm.visualizer is not None:
        arm.visualizer.StopRecording()
        arm.visualizer.PublishRecording()

    jm = arm.joint_map
    state_log = arm.loggers["state"].FindLog(context)
    t = np.array(state_log.sample_times())
    x = np.array(state_log.data()).T
    q, v = x[:, jm.q_index], x[:, jm.v_index]
    u = np.array(arm.loggers["actuation"].FindLog(context).data()).T
    tau = np.empty((t.size, m))
    tau[:, jm.u_index] = u
    if "wrench" in arm.loggers:
        w = np.array(arm.loggers["wrench"].FindLog(context).data()).T
        torque, force = w[:, :3], w[:, 3:]
    else:
        torque = force = np.zeros((t.size, 3))
    disp, pos = observer.trajectory(q)

    ctrl = arm.controller
    cfg = ctrl.config
    null = mp.null_compliance
    meta: dict[str, Any] = {
        "robot": mp.robot.name,
        "controller_points": mp.point_names,
        "gains": ctrl.gains,
        "damping": DEFAULT_DAMPING if cfg.damping is None and cfg.damping_ratio is None else cfg.damping,
        "damping_ratio": cfg.damping_ratio,
        "gravity_compensation": cfg.gravity_compensation,
        "null_compliance": "matrix" if isinstance(null, np.ndarray) and null.ndim > 0 else null,
        "time_step": float(time_step),
        "duration": duration,
        "sample_dt": sample_dt,
        "accuracy": accuracy,
        "integrator": integrator,
        "max_step": max_step,
        "period": ctrl.period,
        "load": cfg.load,
        **{k: v for k, v in ctrl.status(context).items() if k.endswith("_count") or k == "ticks"},
    }
    if meta["damping"] is not None and np.ndim(meta["damping"]) > 0:
        meta["damping"] = np.asarray(meta["damping"], dtype=float).tolist()
    elif meta["damping"] is not None:
        meta["damping"] = float(meta["damping"])
    if disturbance is not None:
        meta.update(
            {
                "disturbance_frame": disturbance.frame,
                "disturbance_offset": disturbance.offset.tolist(),
                "disturbance_force_T": disturbance.force.tolist(),
                "disturbance_torque_T": disturbance.torque.tolist(),
                "disturbance_R_WT": disturbance.R_WT.tolist(),
                **_profile_meta(disturbance),
            }
        )
    result = SimulationResult(
        t=t,
        q=q,
        v=v,
        tau=tau,
        force=np.array(force),
        torque=np.array(torque),
        displacements=disp,
        point_positions=pos,
        row_names={p.name: tuple(AXIS_NAMES[r] for r in p.rows) for p in points},
        q_equilibrium=q_c.copy(),
        joint_names=tuple(mp.robot.joint_names),
        meta=meta,
    )
    arm.release()
    return result
