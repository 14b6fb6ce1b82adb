"""Closed-loop simulation: the arm's MultibodyPlant, the controller, a disturbance, logs and results.

``build_diagram`` makes the diagram (plant from the same URDF as ``mp.robot``, base welded,
SceneGraph, :class:`MultiPointComplianceController`, optional :class:`DisturbanceSource`, optional
loggers and Meshcat); ``simulate`` runs Drake's Simulator on it and returns a
:class:`SimulationResult` of plain arrays, where every observed point's displacement comes from
Drake's kinematics (``CalcRelativeTransform``), not Pinocchio's, so that the two libraries check each
other against ``MultiPointCompliance.point_displacements``.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.geometry import SceneGraph
from pydrake.math import RotationMatrix
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import VectorLogSink

from ..core import validate as V
from ..core.points import AXIS_NAMES, CompliancePoint, check_rotation
from ..errors import InputError
from ..kinematics.multipoint import MultiPointCompliance
from .controller import DEFAULT_DAMPING, MultiPointComplianceController
from .disturbance import Disturbance, DisturbanceSource
from .plant import JointMap, add_arm_plant, drake_frame

__all__ = ["ArmDiagram", "build_diagram", "simulate", "SimulationResult", "PointObserver"]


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
    instance: object
    controller: MultiPointComplianceController
    disturbance: DisturbanceSource | None
    loggers: dict[str, VectorLogSink]
    visualizer: object | None
    joint_map: JointMap

    def set_state(self, root_context, q, v=None) -> None:
        """Set the arm's ``q`` (and ``v``, default zero) in Pinocchio's joint order in a diagram context."""
        jm = self.joint_map
        m = jm.q_index.size
        q = V.vector(q, "q", m)
        v = np.zeros(m) if v is None else V.vector(v, "v", m)
        ctx = self.plant.GetMyMutableContextFromRoot(root_context)
        x = np.array(self.plant.GetPositionsAndVelocities(ctx))
        x[jm.q_index] = q
        x[jm.v_index] = v
        self.plant.SetPositionsAndVelocities(ctx, x)


def build_diagram(
    mp: MultiPointCompliance,
    q_equilibrium,
    *,
    time_step: float = 0.0,
    disturbance: Disturbance | None = None,
    collisions: bool = False,
    sample_dt: float | None = None,
    meshcat=None,
    **controller_kwargs,
) -> ArmDiagram:
    """The diagram of ``mp``'s arm under multi-point compliance control.

    Args:
        mp: the arm (its ``robot.urdf_path`` is parsed into the plant) and compliance points.
        q_equilibrium: the controller's equilibrium ``q_c`` [rad].
        time_step: the plant's time step [s]; 0 (default) is a continuous plant.
        disturbance: a :class:`Disturbance` on the arm, or None.
        collisions: keep the URDF's collision geometry (default off: no contact, as in the paper).
        sample_dt: add VectorLogSinks (state, actuation, wrench) publishing every ``sample_dt`` [s].
        meshcat: a ``pydrake.geometry.Meshcat`` to draw the arm in (adds a MeshcatVisualizer).
        **controller_kwargs: passed to :class:`MultiPointComplianceController` (``damping``,
            ``gains``, ``gravity_compensation``, ``damping_ratio``, ``desired_state_port``).
    """
    if not isinstance(mp, MultiPointCompliance):
        raise InputError(f"mp: expected a MultiPointCompliance, got {type(mp).__name__}")
    if "plant" in controller_kwargs:
        raise InputError("plant: expected no plant argument (build_diagram makes the plant), got one")
    time_step = float(time_step)
    if not math.isfinite(time_step) or time_step < 0.0:
        raise InputError(f"time_step: expected a non-negative time step [s] (0 for continuous), got {time_step!r}")
    if disturbance is not None and not isinstance(disturbance, Disturbance):
        raise InputError(f"disturbance: expected a Disturbance or None, got {type(disturbance).__name__}")
    if sample_dt is not None:
        sample_dt = V.positive_scalar(sample_dt, "sample_dt")
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step)
    instance = add_arm_plant(plant, mp.robot, collisions=collisions)
    plant.Finalize()
    controller = builder.AddSystem(MultiPointComplianceController(mp, q_equilibrium, plant=plant, **controller_kwargs))
    controller.set_name("multipoint_compliance_controller")
    builder.Connect(plant.get_state_output_port(), controller.get_input_port_estimated_state())
    builder.Connect(controller.get_output_port_actuation(), plant.get_actuation_input_port())
    if controller_kwargs.get("desired_state_port", False):
        builder.ExportInput(controller.get_input_port_desired_state(), "desired_state")
    source = None
    if disturbance is not None:
        source = builder.AddSystem(DisturbanceSource(plant, disturbance, instance))
        source.set_name("disturbance")
        builder.Connect(source.get_output_port_spatial_forces(), plant.get_applied_spatial_force_input_port())
    loggers: dict[str, VectorLogSink] = {}
    if sample_dt is not None:

        def log(port, name):
            sink = builder.AddSystem(VectorLogSink(port.size(), sample_dt))
            sink.set_name(f"log_{name}")
            builder.Connect(port, sink.get_input_port())
            loggers[name] = sink

        log(plant.get_state_output_port(), "state")
        log(controller.get_output_port_actuation(), "actuation")
        if source is not None:
            log(source.get_output_port_wrench(), "wrench")
    visualizer = None
    if meshcat is not None:
        from pydrake.geometry import MeshcatVisualizer

        visualizer = MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat)
    diagram = builder.Build()
    return ArmDiagram(
        diagram, plant, scene_graph, instance, controller, source, loggers, visualizer, controller.joint_map
    )


# ------------------------------------------------------------------------------------------ observation


def _observed_points(observe, mp: MultiPointCompliance) -> list[CompliancePoint]:
    if observe is None:
        return list(mp.points)
    if isinstance(observe, MultiPointCompliance):
        return list(observe.points)
    if isinstance(observe, CompliancePoint):
        return [observe]
    try:
        pts = list(observe)
    except TypeError:
        raise InputError(
            f"observe: expected a MultiPointCompliance, CompliancePoints or None, got {type(observe).__name__}"
        ) from None
    for i, p in enumerate(pts):
        if not isinstance(p, CompliancePoint):
            raise InputError(f"observe[{i}]: expected a CompliancePoint, got {type(p).__name__}")
    names = [p.name for p in pts]
    if len(set(names)) != len(names):
        raise InputError(f"observe: expected distinct point names, got {names}")
    return pts


def _log_so3(R: np.ndarray) -> np.ndarray:
    """The rotation vector (axis * angle) of ``R`` [rad] (Drake's AngleAxis)."""
    aa = RotationMatrix(R).ToAngleAxis()
    return np.asarray(aa.axis()) * aa.angle()


class PointObserver:
    """Poses and displacements of compliance points from Drake's kinematics.

    For each point (frame + offset) on the plant: its world position, and its displacement from its
    pose at ``q_ref`` in its task frame at ``q_ref``, the definition of
    ``MultiPointCompliance.point_displacements``: translation rows ``R_WT^T (p_WP(q) - p_WP(q_ref))``
    [m], rotation rows ``R_WT^T log(R_WP(q) R_WP(q_ref)^T)`` [rad]; only the point's rows.
    """

    def __init__(
        self, plant: MultibodyPlant, points: Sequence[CompliancePoint], q_ref, joint_map: JointMap, instance=None
    ):
        self.plant = plant
        self.points = list(points)
        self.joint_map = joint_map
        self._context = plant.CreateDefaultContext()
        self._q_full = np.array(plant.GetPositions(self._context))
        self._frames = [
            drake_frame(plant, p.frame, instance, argument=f"observe[{p.name!r}].frame") for p in self.points
        ]
        self.q_ref = np.array(V.vector(q_ref, "q_ref", joint_map.q_index.size))
        ref = self.poses(self.q_ref)
        self._ref = []
        for p, (R0, p0) in zip(self.points, ref):
            tf = p.task_frame
            if isinstance(tf, np.ndarray):
                R_WT = np.array(tf)
            elif isinstance(tf, str):
                R_WT = np.eye(3) if tf == "world" else R0
            else:
                R_WT = check_rotation(tf(self.q_ref.copy()), f"observe[{p.name!r}].task_frame(q)")
            self._ref.append((R_WT, R0, p0))

    def poses(self, q) -> list[tuple[np.ndarray, np.ndarray]]:
        """``[(R_WP, p_WP)]`` of every point at ``q`` (Pinocchio's joint order) [-, m]."""
        self._q_full[self.joint_map.q_index] = q
        self.plant.SetPositions(self._context, self._q_full)
        world = self.plant.world_frame()
        out = []
        for p, F in zip(self.points, self._frames):
            X_WF = self.plant.CalcRelativeTransform(self._context, world, F)
            out.append((X_WF.rotation().matrix(), np.asarray(X_WF.multiply(p.offset)).reshape(3)))
        return out

    @staticmethod
    def _displacement(point: CompliancePoint, pose, ref) -> np.ndarray:
        """One point's rows of ``[R_WT^T (p - p0); R_WT^T log(R R0^T)]`` (the log only where needed)."""
        (R1, p1), (R_WT, R0, p0) = pose, ref
        d6 = np.zeros(6)
        d6[:3] = R_WT.T @ (p1 - p0)
        if any(r >= 3 for r in point.rows):
            d6[3:] = R_WT.T @ _log_so3(R1 @ R0.T)
        return d6[list(point.rows)]

    def displacements(self, q) -> dict[str, np.ndarray]:
        """Every point's displacement at ``q`` from its pose at ``q_ref``, in its task frame at ``q_ref``."""
        return {p.name: self._displacement(p, pose, ref) for p, pose, ref in zip(self.points, self.poses(q), self._ref)}

    def trajectory(self, qs: np.ndarray) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
        """``(displacements, positions)`` over samples ``qs`` (N, m): ``{name: (N, l_i)}``, ``{name: (N, 3)}``."""
        N = qs.shape[0]
        disp = {p.name: np.empty((N, p.n_rows)) for p in self.points}
        pos = {p.name: np.empty((N, 3)) for p in self.points}
        for k in range(N):
            for p, pose, ref in zip(self.points, self.poses(qs[k]), self._ref):
                pos[p.name][k] = pose[1]
                disp[p.name][k] = self._displacement(p, pose, ref)
        return disp, pos


# ------------------------------------------------------------------------------------------ results


@dataclass(eq=False)
class SimulationResult:
    """A simulation's samples, as plain arrays.

    Attributes:
        t: sample times (N,) [s].
        q, v: joint positions and velocities (N, m) [rad, rad/s], in ``mp.robot``'s joint order.
        tau: the controller's torque (N, m) [N m], in joint order.
        force, torque: the applied disturbance (N, 3) [N, N m], world coordinates (zero without one).
        displacements: ``{point: (N, l_i)}``: each observed point's displacement from its pose at
            ``q_equilibrium``, in its task frame at ``q_equilibrium``, rows as the point's
            (``row_names``), from Drake's kinematics [m, rad].
        point_positions: ``{point: (N, 3)}`` world positions of the observed points [m].
        row_names: ``{point: ("x", "y", "rz", ...)}``.
        q_equilibrium: the controller's ``q_c`` (m,).
        joint_names: the joints of ``q``.
        meta: a flat dict of settings (controller, disturbance, simulator), JSON-serialisable.
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    tau: np.ndarray
    force: np.ndarray
    torque: np.ndarray
    displacements: dict[str, np.ndarray]
    point_positions: dict[str, np.ndarray]
    row_names: dict[str, tuple[str, ...]]
    q_equilibrium: np.ndarray
    joint_names: tuple[str, ...]
    meta: dict = field(default_factory=dict)

    @property
    def point_names(self) -> list[str]:
        return list(self.displacements)

    @property
    def peak(self) -> dict[str, np.ndarray]:
        """``{point: (l_i,)}``: the largest ``|displacement|`` of each row over the run."""
        return {k: np.max(np.abs(d), axis=0) for k, d in self.displacements.items()}

    @property
    def final(self) -> dict[str, np.ndarray]:
        """``{point: (l_i,)}``: the displacement at the last sample."""
        return {k: d[-1].copy() for k, d in self.displacements.items()}

    def __len__(self) -> int:
        return self.t.shape[0]

    # ------------------------------------------------------------------ saving
    def save(self, path) -> list[Path]:
        """Write ``.npz`` (everything) or ``.csv`` (one wide table) by suffix; without either, both.

        Returns the files written.
        """
        path = Path(path)
        if path.suffix == ".npz":
            return [self._save_npz(path)]
        if path.suffix == ".csv":
            return [self._save_csv(path)]
        return [self._save_npz(path.with_name(path.name + ".npz")), self._save_csv(path.with_name(path.name + ".csv"))]

    def _save_npz(self, path: Path) -> Path:
        arrays = {
            "t": self.t,
            "q": self.q,
            "v": self.v,
            "tau": self.tau,
            "force": self.force,
            "torque": self.torque,
            "q_equilibrium": self.q_equilibrium,
            "joint_names": np.array(self.joint_names),
            "point_names": np.array(self.point_names),
            "meta": np.array(json.dumps(self.meta)),
        }
        for k, name in enumerate(self.point_names):
            arrays[f"disp_{k}"] = self.displacements[name]
            arrays[f"pos_{k}"] = self.point_positions[name]
            arrays[f"rows_{k}"] = np.array(self.row_names[name])
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez(path, **arrays)
        return path

    def csv_columns(self) -> tuple[list[str], np.ndarray]:
        """The CSV's header and table (N, columns)."""
        header = ["t"]
        cols = [self.t[:, None]]
        for prefix, arr in (("q", self.q), ("v", self.v), ("tau", self.tau)):
            header += [f"{prefix}_{j}" for j in self.joint_names]
            cols.append(arr)
        header += ["force_x", "force_y", "force_z", "torque_x", "torque_y", "torque_z"]
        cols += [self.force, self.torque]
        for name in self.point_names:
            header += [f"{name}_d{r}" for r in self.row_names[name]]
            cols.append(self.displacements[name])
            header += [f"{name}_px", f"{name}_py", f"{name}_pz"]
            cols.append(self.point_positions[name])
        return header, np.hstack(cols)

    def _save_csv(self, path: Path) -> Path:
        header, table = self.csv_columns()
        path.parent.mkdir(parents=True, exist_ok=True)
        with path.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(header)
            for row in table:
                w.writerow([repr(float(x)) for x in row])
        return path

    @classmethod
    def load(cls, path) -> SimulationResult:
        """Read a result written by ``save`` to ``.npz``."""
        with np.load(Path(path), allow_pickle=False) as z:
            names = [str(n) for n in z["point_names"]]
            return cls(
                t=z["t"],
                q=z["q"],
                v=z["v"],
                tau=z["tau"],
                force=z["force"],
                torque=z["torque"],
                displacements={n: z[f"disp_{k}"] for k, n in enumerate(names)},
                point_positions={n: z[f"pos_{k}"] for k, n in enumerate(names)},
                row_names={n: tuple(str(r) for r in z[f"rows_{k}"]) for k, n in enumerate(names)},
                q_equilibrium=z["q_equilibrium"],
                joint_names=tuple(str(j) for j in z["joint_names"]),
                meta=json.loads(str(z["meta"])),
            )

    def __repr__(self) -> str:
        pk = ", ".join(f"{k}: {np.round(v, 4).tolist()}" for k, v in self.peak.items())
        span = f"{self.t[0]:.3g}-{self.t[-1]:.3g} s" if len(self) else "empty"
        return f"SimulationResult(N={len(self)}, t={span}, m={self.q.shape[1]}, peak={{{pk}}})"


# ------------------------------------------------------------------------------------------ simulate


def _profile_meta(d: Disturbance) -> dict:
    p = d.profile
    name = type(p).__name__
    out = {"disturbance_profile": name if name in ("Step", "Pulse") else "callable"}
    for attr in ("t_on", "t_off", "duration"):
        if hasattr(p, attr):
            val = float(getattr(p, attr))
            out[f"disturbance_{attr}"] = val if math.isfinite(val) else None
    return out


def simulate(
    mp: MultiPointCompliance,
    q_equilibrium,
    duration: float,
    disturbance: Disturbance | None = None,
    *,
    observe=None,
    q0=None,
    v0=None,
    sample_dt: float = 5e-3,
    time_step: float = 0.0,
    accuracy: float | None = None,
    collisions: bool = False,
    meshcat=None,
    **controller_kwargs,
) -> SimulationResult:
    """Run the closed loop of ``mp``'s controller for ``duration`` [s] and return its samples.

    Args:
        mp: the controller's arm and compliance points.
        q_equilibrium: ``q_c`` [rad]; displacements are measured from the points' poses there.
        duration: simulated time [s].
        disturbance: a :class:`Disturbance`, or None.
        observe: the points whose displacements are logged: a MultiPointCompliance (its points), a
            sequence of CompliancePoints, or None (``mp``'s points). The baseline passes the full
            multi-point ``mp`` here, so that its virtual points are logged too.
        q0, v0: initial state (default ``q_equilibrium`` and zero).
        sample_dt: logging period [s] (samples at 0, dt, 2 dt, ..., and at ``duration``). Each
            sample ends an integrator step: 1 ms makes the paper's 2 s run ~4x slower than 5 ms.
        time_step: plant time step [s]; 0 (default) is continuous (error-controlled RK3).
        accuracy: the integrator's target accuracy (continuous plant); default Drake's (RK3, 1e-4).
        collisions: keep collision geometry (default off).
        meshcat: a Meshcat to record the run in (published as an animation after the run).
        **controller_kwargs: :class:`MultiPointComplianceController` options (``damping``,
            ``gains``, ``gravity_compensation``, ``damping_ratio``).
    """
    duration = float(duration)
    if not math.isfinite(duration) or duration <= 0.0:
        raise InputError(f"duration: expected a positive time [s], got {duration!r}")
    if controller_kwargs.get("desired_state_port", False):
        raise InputError(
            "desired_state_port: expected False in simulate (use build_diagram and connect a "
            "desired_state source), got True"
        )
    sample_dt = V.positive_scalar(sample_dt, "sample_dt")
    points = _observed_points(observe, mp)
    arm = build_diagram(
        mp,
        q_equilibrium,
        time_step=time_step,
        disturbance=disturbance,
        collisions=collisions,
        sample_dt=sample_dt,
        meshcat=meshcat,
        **controller_kwargs,
    )
    q_c = arm.controller.q_equilibrium
    m = q_c.size
    q0 = q_c.copy() if q0 is None else V.vector(q0, "q0", m)
    v0 = np.zeros(m) if v0 is None else V.vector(v0, "v0", m)
    observer = PointObserver(arm.plant, points, q_c, arm.joint_map, arm.instance)

    simulator = Simulator(arm.diagram)
    if accuracy is not None:
        simulator.get_mutable_integrator().set_target_accuracy(V.positive_scalar(accuracy, "accuracy"))
    context = simulator.get_mutable_context()
    arm.set_state(context, q0, v0)
    if arm.visualizer is not None:
        arm.visualizer.StartRecording()
    simulator.Initialize()
    simulator.AdvanceTo(duration)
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
    meta = {
        "robot": mp.robot.name,
        "controller_points": mp.point_names,
        "gains": ctrl.gains,
        "damping": (
            DEFAULT_DAMPING
            if controller_kwargs.get("damping") is None and controller_kwargs.get("damping_ratio") is None
            else controller_kwargs.get("damping")
        ),
        "damping_ratio": controller_kwargs.get("damping_ratio"),
        "gravity_compensation": bool(controller_kwargs.get("gravity_compensation", False)),
        "null_compliance": mp.null_compliance if np.ndim(mp.null_compliance) == 0 else "matrix",
        "time_step": float(time_step),
        "duration": duration,
        "sample_dt": sample_dt,
        "accuracy": accuracy,
        "fallback_count": ctrl.fallback_count,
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
    return SimulationResult(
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
