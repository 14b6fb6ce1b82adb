"""A spatial arm beside a pipe: the Franka Panda's elbow under multi-point compliance control.

The Panda (example-robot-data, fingers locked, 7 joints) at its ready pose, gravity compensated,
with a vertical pipe (a cylinder, radius 0.04 m) beside its elbow: 0.025 m from the elbow's
collision geometry (example-robot-data's ``panda_collision.urdf``: spheres and cylinders) at rest,
on the side the elbow swings to when the hand is twisted. A held disturbance at the hand (a point
0.1 m beyond the ``panda_hand`` frame, between the fingers): force (0, 10, 0) N and torque
(0, 0, 10) N m, world axes, from t = 0.1 s.

Three controllers, the same hand spec (6-D, translation 0.002 m/N, rotation 0.05 rad/(N m), hand
axes), the same ``B_j = 2 I`` N m s/rad, the same null-space compliance (0.1 rad/(N m)):

* ``active stiffness``: the hand alone (Salisbury's baseline): at the ready pose the elbow moves
  3 mm per N m of hand torque about z, towards the pipe;
* ``multi-point (fixed elbow)``: the hand plus a virtual end-point on ``panda_link4`` at the point
  closest to the pipe at rest, with one translational row along the separating normal, stiff
  (0.001 m/N): 7 rows for 7 joints, the square case, so that the elbow's normal compliance is met
  exactly and a hand wrench (statically) does not move it;
* ``multi-point (obstacle-driven)``: the hand plus
  :class:`~multipoint_ctrl.obstacle_points.ObstaclePoints` on every moving link (normal rows,
  activation 0.08 m, full effect 0.03 m, 0.01 -> 0.001 m/N): the points follow whichever link
  comes close.

Simulated in Drake (discrete plant, ``time_step = 1e-3`` s, no contact: the clearance is measured,
not enforced). Outputs: the minimum clearance to the pipe over time (Coal, over every link), a
summary with each controller's minimum clearance, hand displacements, and an offline Meshcat
animation of the three arms side by side, drawn with their collision shapes (the geometry the
clearance is measured on; the visual meshes would make the page much larger).
"""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ...control.config import ControllerConfig
from ...core.points import CompliancePoint
from ...errors import InputError
from ...kinematics import robots
from ...kinematics.multipoint import MultiPointCompliance
from ...kinematics.obstacle_points import ObstaclePoints
from ...kinematics.obstacles import ClosestPoint, Cylinder, Obstacle, ObstacleScene, normal_task_frame
from ...kinematics.robot_model import RobotModel
from ..runs import PROFILES, Run, disturbance, run_all, write_outputs
from ..scenarios import (
    PANDA_CLEARANCE,
    PANDA_ELBOW_COMPLIANCE,
    PANDA_ELBOW_LINK,
    PANDA_FORCE,
    PANDA_HAND_COMPLIANCE,
    PANDA_HAND_FRAME,
    PANDA_HAND_OFFSET,
    PANDA_PIPE_LENGTH,
    PANDA_PIPE_PROBE_Y,
    PANDA_PIPE_RADIUS,
    PANDA_PIPE_Z,
    PANDA_Q_C,
    PANDA_TORQUE,
)

if TYPE_CHECKING:
    from ...drake import Disturbance

__all__ = [
    "PandaDemoConfig",
    "panda_setup",
    "run_panda_demo",
    "panda_demo",
    "PANDA_CONTROLLERS",
    "collision_urdf",
    "primitive_visual_urdf",
]

PANDA_CONTROLLERS = ("active stiffness", "multi-point (fixed elbow)", "multi-point (obstacle-driven)")


@dataclass
class PandaDemoConfig:
    """Settings of the Panda demo (the defaults are what ``multipoint-ctrl demo panda`` runs)."""

    profile: str = "step"  # "step" (held from t_on) or "pulse" (pulse_duration)
    force: Sequence[float] = PANDA_FORCE  # [N], world axes, at the hand point
    torque: Sequence[float] = PANDA_TORQUE  # [N m]
    t_on: float = 0.1  # [s]
    pulse_duration: float = 0.2  # [s]
    duration: float = 2.0  # [s]
    damping: float = 2.0  # B_j = b I [N m s/rad]
    null_compliance: float = 0.1  # [rad/(N m)]
    hand_compliance: Sequence[float] = PANDA_HAND_COMPLIANCE
    elbow_compliance: float = PANDA_ELBOW_COMPLIANCE  # [m/N] along the normal
    clearance: float = PANDA_CLEARANCE  # [m], elbow to pipe at rest
    pipe_radius: float = PANDA_PIPE_RADIUS  # [m]
    activation_distance: float = 0.08  # [m]
    full_distance: float = 0.03  # [m]
    time_step: float = 1e-3  # [s]
    sample_dt: float = 0.01  # [s]
    controllers: Sequence[str] = PANDA_CONTROLLERS

    def as_dict(self) -> dict[str, Any]:
        """The settings as a plain dict (tuples as lists, for JSON)."""
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()}


def collision_urdf(robot: RobotModel | None = None) -> Path:
    """example-robot-data's ``panda_collision.urdf`` (spheres and cylinders; Coal and Drake read it).

    Args:
        robot: the Panda (default: loaded); its ``urdf_path`` locates the file.

    Returns:
        The path of ``panda_collision.urdf`` next to the Panda's URDF.

    Raises:
        InputError: a robot not loaded from a URDF.
    """
    robot = robot or robots.load("panda")
    if robot.urdf_path is None:
        raise InputError("robot: expected a RobotModel loaded from a URDF (robot.urdf_path set), got None")
    return robot.urdf_path.with_name("panda_collision.urdf")


def clearance_scene(robot: RobotModel, obstacles: Sequence[Obstacle]) -> ObstacleScene:
    """The scene the clearance is measured in: every link of ``panda_collision.urdf`` and the obstacles.

    Args:
        robot: the Panda.
        obstacles: the obstacles (the pipe).

    Returns:
        The :class:`ObstacleScene` of every link with collision geometry against the obstacles.
    """
    return ObstacleScene(robot, obstacles, collision_urdf=collision_urdf(robot))


def panda_setup(
    cfg: PandaDemoConfig | None = None, robot: RobotModel | None = None
) -> tuple[RobotModel, np.ndarray, Cylinder, CompliancePoint, CompliancePoint, dict[str, MultiPointCompliance]]:
    """The demo's arm, pipe, points and controllers.

    The pipe is placed beside the elbow at ``cfg.clearance`` from ``panda_link4``'s collision
    geometry, on the -y side (where a hand torque about +z swings the elbow).

    Args:
        cfg: the settings (default :class:`PandaDemoConfig`).
        robot: the Panda (default: loaded).

    Returns:
        ``(robot, q_c, pipe, hand point, fixed elbow point, {label: MultiPointCompliance})``.

    Raises:
        InputError: an unknown controller name in ``cfg.controllers``.
    """
    cfg = cfg or PandaDemoConfig()
    robot = robot or robots.load("panda")
    q_c = PANDA_Q_C.copy()
    urdf = collision_urdf(robot)
    # where the elbow is: the pipe at x of link4's origin, beside it in -y, then moved to the clearance
    robot.update(q_c)
    p4 = robot.frame_pose(robot.frame_id(PANDA_ELBOW_LINK))[1]
    probe = Cylinder(
        "pipe", radius=cfg.pipe_radius, length=PANDA_PIPE_LENGTH, X_WO=(p4[0], PANDA_PIPE_PROBE_Y, PANDA_PIPE_Z)
    )
    d0 = ObstacleScene(robot, [probe], links=[PANDA_ELBOW_LINK], collision_urdf=urdf).min_distance(q_c)
    y = PANDA_PIPE_PROBE_Y + d0 - cfg.clearance
    pipe = Cylinder("pipe", radius=cfg.pipe_radius, length=PANDA_PIPE_LENGTH, X_WO=(p4[0], y, PANDA_PIPE_Z))
    (c4,) = ObstacleScene(robot, [pipe], links=[PANDA_ELBOW_LINK], collision_urdf=urdf).closest_points(q_c)
    hand = CompliancePoint(
        "hand",
        PANDA_HAND_FRAME,
        offset=np.array(PANDA_HAND_OFFSET),
        axes="spatial",
        compliance=np.array(cfg.hand_compliance, dtype=float),
        task_frame="local",
    )
    elbow = CompliancePoint(
        "elbow",
        PANDA_ELBOW_LINK,
        offset=c4.p_LP,
        axes=(1,),
        compliance=np.array([cfg.elbow_compliance]),
        task_frame=normal_task_frame(c4.normal_W),
    )
    source = ObstaclePoints(
        [pipe],
        activation_distance=cfg.activation_distance,
        full_distance=cfg.full_distance,
        normal_compliance=cfg.elbow_compliance,
        far_compliance=10 * cfg.elbow_compliance,
        collision_urdf=urdf,
    )
    make: dict[str, list[CompliancePoint | ObstaclePoints]] = {
        "active stiffness": [hand],
        "multi-point (fixed elbow)": [hand, elbow],
        "multi-point (obstacle-driven)": [hand, source],
    }
    unknown = [c for c in cfg.controllers if c not in make]
    if unknown:
        raise InputError(f"controllers: expected names among {list(make)}, got {unknown}")
    ctrls = {
        label: MultiPointCompliance(robot, make[label], null_compliance=cfg.null_compliance)
        for label in cfg.controllers
    }
    return robot, q_c, pipe, hand, elbow, ctrls


def _disturbance(cfg: PandaDemoConfig) -> Disturbance:
    if cfg.profile not in PROFILES:
        raise InputError(f"profile: expected 'step' or 'pulse', got {cfg.profile!r}")
    return disturbance(
        PANDA_HAND_FRAME,
        cfg.profile,
        start=cfg.t_on,
        pulse_duration=cfg.pulse_duration,
        force=cfg.force,
        torque=cfg.torque,
        offset=PANDA_HAND_OFFSET,
    )


def run_panda_demo(
    cfg: PandaDemoConfig | None = None, *, progress: Callable[[str], None] | None = None
) -> dict[str, Any]:
    """Every controller's run in Drake; plain results.

    Args:
        cfg: the settings (default :class:`PandaDemoConfig`).
        progress: called with one line of text per run.

    Returns:
        ``{"config", "clearance_at_rest", "pipe", "q_c", "runs": [row], "series": {label: {"t", "q",
        "clearance", "closest_link"}}}``; each row has "controller", "min_clearance" [m],
        "t_min_clearance" [s], "closest_link", "final_clearance", "peak_hand", "final_hand" (the
        hand point's displacement in its rows), "peak_elbow" (along the normal), "wall_time" [s],
        "fallback_count".

    Raises:
        InputError: an unknown profile or controller name.
    """
    cfg = cfg or PandaDemoConfig()
    say = progress or (lambda msg: None)
    robot, q_c, pipe, hand, elbow, ctrls = panda_setup(cfg)
    scene = clearance_scene(robot, [pipe])
    rows: list[dict[str, Any]] = []
    series: dict[str, dict[str, Any]] = {}
    plan = [
        Run(
            label,
            mp,
            q_c,
            cfg.duration,
            _disturbance(cfg),
            # obstacle-driven points follow the measured configuration
            ControllerConfig(gains="measured", damping=cfg.damping, gravity_compensation=True),
            observe=[hand, elbow],
            time_step=cfg.time_step,
            sample_dt=cfg.sample_dt,
        )
        for label, mp in ctrls.items()
    ]
    for counter, run, res, wall in run_all(plan):
        label = run.label
        closest = [_closest(scene, q) for q in res.q]
        d = np.array([c.distance for c in closest])
        i = int(np.argmin(d))
        rows.append(
            {
                "controller": label,
                "min_clearance": float(d[i]),
                "t_min_clearance": float(res.t[i]),
                "closest_link": closest[i].link,
                "final_clearance": float(d[-1]),
                "peak_hand": res.peak["hand"].tolist(),
                "final_hand": res.final["hand"].tolist(),
                "peak_elbow": float(res.peak["elbow"][0]),
                "wall_time": wall,
                "fallback_count": int(res.meta["fallback_count"]),
            }
        )
        series[label] = {"t": res.t, "q": res.q, "clearance": d, "closest_link": [c.link for c in closest]}
        say(
            f"{counter} {label:<30} min clearance {d[i] * 1e3:6.1f} mm ({closest[i].link}, "
            f"t = {res.t[i]:.2f} s), {wall:.1f} s"
        )
    return {
        "config": cfg.as_dict(),
        "clearance_at_rest": float(scene.min_distance(q_c)),
        "pipe": repr(pipe),
        "q_c": q_c.tolist(),
        "runs": rows,
        "series": series,
    }


def _closest(scene: ObstacleScene, q: np.ndarray) -> ClosestPoint:
    c = scene.closest(q)
    if c is None:  # pragma: no cover - the scene has the pipe, so pairs
        raise InputError("obstacles: expected at least one (link, obstacle) pair, got none")
    return c


def primitive_visual_urdf(robot: RobotModel | None = None) -> str:
    """``panda_collision.urdf`` for drawing: each link's collision shapes as its visuals (grey).

    The locked finger joints become fixed and the collision elements go (Drake's ``urdf_for_drake``
    edits).

    Args:
        robot: the Panda (default: loaded).

    Returns:
        The URDF text.
    """
    from ...drake.plant import urdf_for_drake

    robot = robot or robots.load("panda")
    proxy = RobotModel(
        robot.model,
        robot.name,
        urdf_path=collision_urdf(robot),
        package_dirs=robot.package_dirs,
        locked_joints=robot.locked_joints,
    )
    root = ET.fromstring(urdf_for_drake(proxy, collisions=True))
    for link in root.findall("link"):
        for v in link.findall("visual"):
            link.remove(v)
        for c in link.findall("collision"):
            c.tag = "visual"
            mat = ET.SubElement(c, "material", {"name": "panda_grey"})
            ET.SubElement(mat, "color", {"rgba": "0.85 0.85 0.88 1"})
    return ET.tostring(root, encoding="unicode")


def write_panda_animation(
    path: str | Path,
    results: dict[str, Any],
    pipe: Cylinder,
    spacing: Sequence[float] = (0.0, 1.0, 0.0),
    run_name: str = "Panda beside a pipe",
) -> Path:
    """The runs side by side, each with its pipe, as an offline Meshcat page.

    Args:
        path: the HTML file to write.
        results: the results of :func:`run_panda_demo` (its "series").
        pipe: the pipe, drawn next to each copy of the arm.
        spacing: the offset between two copies of the arm [m].
        run_name: the animation's banner.

    Returns:
        The path of the page.
    """
    from ...drake import register_obstacles, write_animation_html

    robot = robots.load("panda")
    copies = []

    def add_scene(plant: Any, X_WB: Any) -> None:
        X = X_WB.GetAsMatrix4()
        copies.append(X)
        shifted = Cylinder(
            f"pipe_{len(copies)}",
            radius=pipe.radius,
            length=pipe.length,
            X_WO=(X[:3, :3] @ pipe.R_WO, X[:3, :3] @ pipe.p_WO + X[:3, 3]),
        )
        register_obstacles(plant, None, [shifted], collision=False, color=(0.8, 0.4, 0.1, 0.8))

    trajectories = {label: (s["t"], s["q"]) for label, s in results["series"].items()}
    return write_animation_html(
        path,
        collision_urdf(robot),
        trajectories,
        base_link="panda_link0",
        package_map={"example-robot-data": str(robots.example_robot_data_root() / "example-robot-data")},
        spacing=spacing,
        add_scene=add_scene,
        urdf_text=primitive_visual_urdf(robot),
        camera=(np.array([2.6, -0.4, 1.4]) + np.asarray(spacing), np.array([0.3, 0.0, 0.45]) + np.asarray(spacing)),
        run_name=run_name,
        label_offset=(0.0, 0.0, 1.25),
    )


def panda_demo(
    out_dir: str | Path,
    cfg: PandaDemoConfig | None = None,
    *,
    progress: Callable[[str], None] | None = None,
    animation: bool = True,
    command: str | None = None,
) -> dict[str, Any]:
    """Run the demo and write its figure, summary, animation and report.

    Writes into ``out_dir``, once the run is complete: ``report.html`` (the page that shows it all),
    ``panda_clearance.png`` (minimum clearance to the pipe against time, every controller),
    ``panda_summary.json``, ``panda_animation.html`` (Meshcat, offline; left to right in the order
    of the controllers, 1 m apart along y) and ``run_complete.json``.

    Args:
        out_dir: the output folder (created; not the empty name).
        cfg: the settings (default :class:`PandaDemoConfig`).
        progress: called with one line of text per run and per controller's summary.
        animation: write the Meshcat animation.
        command: the command recorded in the report (default: this process's).

    Returns:
        ``{what: path}`` plus ``"results"`` (the summary).
    """
    from ..report.figures import plot_clearance
    from ..report.page import command_line
    from ..report.pages import panda_report

    cfg = cfg or PandaDemoConfig()
    say = progress or (lambda msg: None)
    command = command or command_line()
    made: dict[str, Any] = {}

    def make(out: Path) -> dict[str, Path]:
        results = run_panda_demo(cfg, progress=say)
        paths: dict[str, Path] = {}
        what = "held" if cfg.profile == "step" else f"as a {cfg.pulse_duration:g} s pulse"
        closest = min(results["runs"], key=lambda r: r["min_clearance"])
        paths["clearance"] = plot_clearance(
            out / "panda_clearance.png",
            {label: (s["t"], s["clearance"]) for label, s in results["series"].items()},
            title=f"The elbow comes closest to the pipe under {closest['controller']} "
            f"({closest['min_clearance'] * 1e3:.1f} mm): hand force {list(cfg.force)} N and torque "
            f"{list(cfg.torque)} N m, {what}",
        )
        summary = {k: v for k, v in results.items() if k != "series"}
        summary["min_clearance"] = {r["controller"]: r["min_clearance"] for r in results["runs"]}
        summary["command"] = command
        paths["summary"] = out / "panda_summary.json"
        paths["summary"].write_text(json.dumps(summary, indent=2))
        if animation:
            say("Meshcat animation (offline HTML)")
            _, _, pipe, _, _, _ = panda_setup(PandaDemoConfig(controllers=()))
            paths["animation"] = write_panda_animation(
                out / "panda_animation.html", results, pipe, run_name=f"Panda beside a pipe, hand wrench {what}"
            )
        paths["report"] = panda_report(out, summary, paths, command)
        made["results"], made["summary"] = results, summary
        return paths

    out_paths: dict[str, Any] = dict(write_outputs(out_dir, command, make))
    results, summary = made["results"], made["summary"]
    for r in results["runs"]:
        say(
            f"  {r['controller']:<30} min clearance {r['min_clearance'] * 1e3:6.1f} mm "
            f"(at rest {results['clearance_at_rest'] * 1e3:.1f} mm), "
            f"hand moved {np.linalg.norm(r['final_hand'][:3]) * 1e3:.1f} mm "
            f"and {np.linalg.norm(r['final_hand'][3:]):.3f} rad"
        )
    out_paths["results"] = summary
    return out_paths
