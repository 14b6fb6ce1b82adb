"""The paper's planar obstacle scene with real geometry: fixed against obstacle-driven virtual points.

The six-link arm at the paper's ``q_c`` with the two boxes of
:func:`~multipoint_ctrl.apps.scenarios.paper_obstacles` around link 3 (0.035 m from the link's faces at
rest). Four controllers, the same end-point spec (``C*_e = diag(0.05, 0.01, 0.01)``, world axes),
the same ``B_j = b I`` and the same null-space compliance:

* ``active stiffness``: the end-point alone (Salisbury's baseline);
* ``fixed v1``: the paper's virtual point fixed at the middle of link 3 (x/y/rotation, 0.05 / 0.01
  / 0.01);
* ``obstacle (planar rows)``: :class:`~multipoint_ctrl.obstacle_points.ObstaclePoints` on every
  moving link, the points found by Coal at every step, the paper's rows in the normal frame
  (tangent 0.05 m/N, normal 0.1 -> 0.01 m/N as the link closes in, rotation 0.01 rad/(N m));
* ``obstacle (normal rows)``: the same with the normal row only (the default of ObstaclePoints).

Disturbances at the end-point, in world axes: the paper's ``f = [-20, -20, 0]`` N as a 0.1 s pulse,
and a held step of ``[-5, -5, 0]`` N (20 N held drives every controller through the boxes: the
end-point compliance alone asks for ~1 m). Clearance: the signed distance of the arm's collision
boxes to the obstacles (Coal), the minimum over all (link, obstacle) pairs, at every logged sample.

The plant is discrete (``time_step = 1e-3`` s, the controller evaluated once per step, as a real
one at 1 kHz): the gains of obstacle-driven points are continuous where the closest points are
unique, but where links pass *through* the boxes (no contact is simulated) the penetration normals
and the closest points of parallel faces switch, and an error-controlled integrator would cut its
step at every switch. Also recorded per run: ``max_dK``, the largest
change of ``K_j`` between logged samples [N m/rad], and ``max_dK_over_dq`` (over
``||q_{k+1} - q_k||``), the static controllers' values being the reference for how fast
``K_j(q)`` varies on a moving arm anyway; and ``max_dK_refined_share``: the worst interval cut into
50 sub-steps, the largest sub-step's share of its change (~0.02 for a smooth change, ~1 for a jump).

``obstacle_scene(out_dir)`` runs everything and writes figures and a summary (see its docstring);
``run_obstacle_scene()`` returns the plain results only.
"""

from __future__ import annotations

import json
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
from ...kinematics.obstacles import ObstacleScene
from ...kinematics.robot_model import RobotModel
from ...kinematics.shapes import Obstacle
from ..report.planar import chain_positions, obstacle_polygons
from ..runs import PROFILES, Run, disturbance, run_all, text_table, write_outputs
from ..scenarios import OBSTACLE_SCENE_PULSE_FORCE, OBSTACLE_SCENE_STEP_FORCE, PAPER_Q_C, paper_obstacles, paper_points

if TYPE_CHECKING:
    from ...drake import Disturbance

__all__ = ["ObstacleSceneConfig", "obstacle_controllers", "run_obstacle_scene", "obstacle_scene", "CONTROLLERS"]

CONTROLLERS = ("active stiffness", "fixed v1", "obstacle (planar rows)", "obstacle (normal rows)")


@dataclass
class ObstacleSceneConfig:
    """Settings of the obstacle-scene comparison (the defaults are what ``obstacle_scene`` runs)."""

    profiles: Sequence[str] = ("pulse", "step")
    pulse_force: Sequence[float] = OBSTACLE_SCENE_PULSE_FORCE  # [N], world axes, at the end-point
    pulse_start: float = 0.1  # [s]
    pulse_duration: float = 0.1  # [s]
    step_force: Sequence[float] = OBSTACLE_SCENE_STEP_FORCE  # [N]
    step_start: float = 0.1  # [s]
    duration: float = 2.0  # [s] per run
    damping: float = 1.0  # B_j = b I [N m s/rad]
    null_compliance: float = 0.1  # [rad/(N m)], every controller
    time_step: float = 1e-3  # [s], discrete plant
    sample_dt: float = 5e-3  # [s]
    activation_distance: float = 0.1  # [m]
    full_distance: float = 0.05  # [m]
    controllers: Sequence[str] = CONTROLLERS
    gains_jumps: bool = True  # compute max_dK along each run (one extra solve per logged sample)

    def as_dict(self) -> dict[str, Any]:
        """The settings as a plain dict (tuples as lists, for JSON)."""
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()}


def obstacle_controllers(
    cfg: ObstacleSceneConfig | None = None,
    robot: RobotModel | None = None,
    obstacles: Sequence[Obstacle] | None = None,
) -> dict[str, MultiPointCompliance]:
    """The controllers of the comparison (those of :data:`CONTROLLERS` in ``cfg.controllers``).

    Args:
        cfg: the settings (default :class:`ObstacleSceneConfig`).
        robot: the six-link arm (default: loaded).
        obstacles: the obstacles of the obstacle-driven points (default: the paper's boxes).

    Returns:
        ``{label: MultiPointCompliance}`` in the order of ``cfg.controllers``.

    Raises:
        InputError: an unknown controller name.
    """
    cfg = cfg or ObstacleSceneConfig()
    robot = robot or robots.load("planar_6link")
    obstacles = paper_obstacles() if obstacles is None else obstacles
    end, v1 = paper_points()
    scene_obstacles = obstacles
    # normal compliance 0.1 -> 0.01 m/N as a link closes in
    a, f = cfg.activation_distance, cfg.full_distance

    def planar_rows() -> ObstaclePoints:
        return ObstaclePoints(
            scene_obstacles,
            axes="planar",
            tangent_compliance=0.05,
            rotation_compliance=0.01,
            activation_distance=a,
            full_distance=f,
            normal_compliance=0.01,
            far_compliance=0.1,
        )

    def normal_rows() -> ObstaclePoints:
        return ObstaclePoints(
            scene_obstacles,
            axes="normal",
            activation_distance=a,
            full_distance=f,
            normal_compliance=0.01,
            far_compliance=0.1,
        )

    make: dict[str, Callable[[], list[CompliancePoint | ObstaclePoints]]] = {
        "active stiffness": lambda: [end],
        "fixed v1": lambda: [end, v1],
        "obstacle (planar rows)": lambda: [end, planar_rows()],
        "obstacle (normal rows)": lambda: [end, normal_rows()],
    }
    unknown = [c for c in cfg.controllers if c not in make]
    if unknown:
        raise InputError(f"controllers: expected names among {list(make)}, got {unknown}")
    return {
        label: MultiPointCompliance(robot, make[label](), null_compliance=cfg.null_compliance)
        for label in cfg.controllers
    }


def _disturbance(cfg: ObstacleSceneConfig, profile: str) -> Disturbance:
    if profile not in PROFILES:
        raise InputError(f"profiles: expected 'pulse' or 'step', got {profile!r}")
    pulse = profile == "pulse"
    return disturbance(
        "tip",
        profile,
        start=cfg.pulse_start if pulse else cfg.step_start,
        pulse_duration=cfg.pulse_duration,
        force=cfg.pulse_force if pulse else cfg.step_force,
    )


def _gain_jumps(mp: MultiPointCompliance, qs: np.ndarray, refine: int = 50) -> dict[str, float]:
    """Largest change of ``K_j`` between samples, and whether it is a jump.

    The worst interval is cut into ``refine`` straight sub-steps in ``q``; ``max_dK_refined_share``
    is the largest sub-step's share of the interval's total (~ 1/refine for a smooth change, ~ 1 for
    a jump).
    """
    Ks = np.array([mp.solve(q).K_joint for q in qs])
    dK = np.linalg.norm(np.diff(Ks, axis=0), axis=(1, 2))
    dq = np.linalg.norm(np.diff(qs, axis=0), axis=1)
    ratio = np.divide(dK, dq, out=np.zeros_like(dK), where=dq > 1e-12)
    i = int(np.argmax(dK))
    sub = np.array([mp.solve(qs[i] + (qs[i + 1] - qs[i]) * x).K_joint for x in np.linspace(0.0, 1.0, refine + 1)])
    steps = np.linalg.norm(np.diff(sub, axis=0), axis=(1, 2))
    return {
        "max_dK": float(dK[i]),
        "max_dK_over_dq": float(ratio.max()),
        "max_dK_refined_share": float(steps.max() / steps.sum()) if steps.sum() > 0 else 0.0,
        "K_norm_max": float(np.linalg.norm(Ks, axis=(1, 2)).max()),
    }


def run_obstacle_scene(
    cfg: ObstacleSceneConfig | None = None, *, progress: Callable[[str], None] | None = None
) -> dict[str, Any]:
    """Every (profile, controller) run in Drake; plain results.

    Args:
        cfg: the settings (default :class:`ObstacleSceneConfig`).
        progress: called with one line of text per run.

    Returns:
        ``{"config": dict, "clearance_at_rest": float, "runs": [row, ...], "series": {profile:
        {controller: {"t", "q", "clearance", "displacements", "row_names", "virtual_xy"}}}}``: each
        row has "profile", "controller", "min_clearance" [m], "t_min_clearance" [s],
        "final_clearance", "peak_end", "peak_virtual" (the paper's v1, observed for every
        controller), "wall_time" [s], "fallback_count", and where computed "max_dK",
        "max_dK_over_dq" (see the module docstring).

    Raises:
        InputError: an unknown profile or controller name.
    """
    cfg = cfg or ObstacleSceneConfig()
    say = progress or (lambda msg: None)
    robot = robots.load("planar_6link")
    obstacles = paper_obstacles()
    scene = ObstacleScene(robot, obstacles)
    controllers = obstacle_controllers(cfg, robot, obstacles)
    end, v1 = paper_points()
    rows: list[dict[str, Any]] = []
    series: dict[str, dict[str, dict[str, Any]]] = {}
    plan = [
        Run(
            label,
            controllers[label],
            PAPER_Q_C,
            cfg.duration,
            _disturbance(cfg, profile),
            # obstacle-driven points follow the measured configuration
            ControllerConfig(gains="measured", damping=cfg.damping),
            observe=[end, v1],
            time_step=cfg.time_step,
            sample_dt=cfg.sample_dt,
            tags={"profile": profile},
        )
        for profile in cfg.profiles
        for label in controllers
    ]
    for counter, run, res, wall in run_all(plan):
        profile, label, mp = run.tags["profile"], run.label, run.mp
        clearance = np.array([scene.min_distance(q) for q in res.q])
        i = int(np.argmin(clearance))
        row: dict[str, Any] = {
            "profile": profile,
            "controller": label,
            "min_clearance": float(clearance[i]),
            "t_min_clearance": float(res.t[i]),
            "final_clearance": float(clearance[-1]),
            "peak_end": res.peak["end"].tolist(),
            "peak_virtual": res.peak["v1"].tolist(),
            "wall_time": wall,
            "fallback_count": int(res.meta["fallback_count"]),
        }
        if cfg.gains_jumps:
            row.update(_gain_jumps(mp, res.q))
        rows.append(row)
        series.setdefault(profile, {})[label] = {
            "t": res.t,
            "q": res.q,
            "clearance": clearance,
            "displacements": res.displacements,
            "row_names": res.row_names,
            "virtual_xy": res.point_positions["v1"][:, :2],
        }
        say(
            f"{counter} {profile:<5} {label:<24} min clearance {clearance[i] * 1e3:7.1f} mm "
            f"(t = {res.t[i]:.2f} s), {wall:.1f} s"
        )
    return {
        "config": cfg.as_dict(),
        "clearance_at_rest": float(scene.min_distance(PAPER_Q_C)),
        "obstacles": [repr(o) for o in obstacles],
        "runs": rows,
        "series": series,
    }


def summary_table(rows: Sequence[dict[str, Any]]) -> str:
    """One line per run: clearance, displacements and the largest gain change.

    Args:
        rows: the rows of :func:`run_obstacle_scene`.

    Returns:
        The table under a header (no trailing newline).
    """
    header = (
        "profile",
        "controller",
        "min clear [mm]",
        "at t [s]",
        "final [mm]",
        "peak x_e [mm]",
        "peak y_e [mm]",
        "peak y_v1 [mm]",
        "peak rz_v1 [rad]",
        "max dK [N m/rad]",
        "share [1]",
    )
    cells = []
    for r in rows:
        dk, share = r.get("max_dK"), r.get("max_dK_refined_share")
        cells.append(
            [
                r["profile"],
                r["controller"],
                f"{r['min_clearance'] * 1e3:.1f}",
                f"{r['t_min_clearance']:.2f}",
                f"{r['final_clearance'] * 1e3:.1f}",
                f"{r['peak_end'][0] * 1e3:.1f}",
                f"{r['peak_end'][1] * 1e3:.1f}",
                f"{r['peak_virtual'][1] * 1e3:.1f}",
                f"{r['peak_virtual'][2]:.4f}",
                "" if dk is None else f"{dk:.2f}",
                "" if share is None else f"{share:.3f}",
            ]
        )
    return text_table(
        header,
        cells,
        left=2,
        key="min clear: the smallest link-obstacle distance (< 0: collision), at time 'at t'; max dK: the largest "
        "change of K_j between two logged samples (Frobenius norm); share: that interval cut into 50 sub-steps, the "
        "largest sub-step's share of the change (about 0.02 for a smooth change, about 1 for a jump).",
    )


def _write_animation(path: Path, results: dict[str, Any], profile: str) -> Path:
    from ...drake import register_obstacles, write_animation_html
    from ...kinematics.obstacles import Box

    obstacles = paper_obstacles()
    copies: list[Any] = []

    def add_scene(plant: Any, X_WB: Any) -> None:  # the boxes next to each copy of the arm
        X = X_WB.GetAsMatrix4()
        copies.append(X)
        shifted = [
            Box(f"{o.name}_{len(copies)}", size=o.size, X_WO=(X[:3, :3] @ o.R_WO, X[:3, :3] @ o.p_WO + X[:3, 3]))
            for o in obstacles
            if isinstance(o, Box)
        ]
        register_obstacles(plant, None, shifted, collision=False)

    cfg = results["config"]
    runs = results["series"][profile]
    what = f"pulse {cfg['pulse_duration']:g} s" if profile == "pulse" else "held step"
    return write_animation_html(
        path,
        robots.urdf_path("planar_6link"),
        {label: (r["t"], r["q"]) for label, r in runs.items()},
        add_scene=add_scene,
        spacing=(1.4, 0.0, 0.0),
        camera=((2.0, -1.2, 2.6), (2.0, 0.35, 0.0)),
        run_name=f"paper's scene, {what}, B_j = {cfg['damping']:g} I",
        label_offset=(0.3, 0.75, 0.0),
    )


def obstacle_scene(
    out_dir: str | Path,
    cfg: ObstacleSceneConfig | None = None,
    *,
    progress: Callable[[str], None] | None = None,
    animation: bool = True,
    command: str | None = None,
) -> dict[str, Any]:
    """Run the comparison and write its figures, summary, animation and report.

    Writes into ``out_dir``, once the run is complete: ``report.html`` (the page that shows it all),
    ``clearance_<profile>.png`` (minimum clearance against time, every controller),
    ``response_<profile>.png`` (stick figures with the boxes, end-point and v1 displacements, one
    column per controller), ``summary.json``, ``summary.txt``, ``animation.html`` (the pulse run, or
    the first profile's) and ``run_complete.json``.

    Args:
        out_dir: the output folder (created; not the empty name).
        cfg: the settings (default :class:`ObstacleSceneConfig`).
        progress: called with one line of text per run, then the table.
        animation: write the Meshcat animation.
        command: the command recorded in the report (default: this process's).

    Returns:
        ``{what: path}`` plus ``"results"``: the plain results of :func:`run_obstacle_scene`
        (without the time series).
    """
    from ..report.figures import plot_clearance, plot_response
    from ..report.page import command_line
    from ..report.pages import obstacle_scene_report

    cfg = cfg or ObstacleSceneConfig()
    command = command or command_line()
    made: dict[str, Any] = {}

    def make(out: Path) -> dict[str, Path]:
        results = run_obstacle_scene(cfg, progress=progress)
        robot = robots.load("planar_6link")
        polys = obstacle_polygons(paper_obstacles())
        paths: dict[str, Path] = {}
        for profile, runs in results["series"].items():
            force = cfg.pulse_force if profile == "pulse" else cfg.step_force
            what = f"{cfg.pulse_duration:g} s pulse" if profile == "pulse" else "held step"
            setting = f"f = {[float(x) for x in force]} N at the end-point, {what}, B_j = {cfg.damping:g} I"
            worst = min(runs, key=lambda k: float(np.min(runs[k]["clearance"])))
            best = max(runs, key=lambda k: float(np.min(runs[k]["clearance"])))
            paths[f"clearance_{profile}"] = plot_clearance(
                out / f"clearance_{profile}.png",
                {label: (r["t"], r["clearance"]) for label, r in runs.items()},
                title=f"{best} keeps the links clearest, {worst} comes closest: {setting}",
            )
            fig_runs = {
                label: {
                    "t": r["t"],
                    "chain_xy": chain_positions(robot, r["q"]),
                    "displacements": r["displacements"],
                    "row_names": r["row_names"],
                    "virtual_xy": r["virtual_xy"],
                }
                for label, r in runs.items()
            }
            paths[f"response_{profile}"] = plot_response(
                out / f"response_{profile}.png",
                fig_runs,
                obstacles=polys,
                title=f"How each controller moves the arm between the boxes: {setting}",
            )
        summary = {k: v for k, v in results.items() if k != "series"}
        summary["command"] = command
        paths["summary"] = out / "summary.json"
        paths["summary"].write_text(json.dumps(summary, indent=2))
        text = summary_table(results["runs"])
        paths["summary_txt"] = out / "summary.txt"
        paths["summary_txt"].write_text(f"clearance at rest {results['clearance_at_rest'] * 1e3:.1f} mm\n{text}\n")
        if progress:
            progress(text)
        if animation and results["series"]:
            profile = "pulse" if "pulse" in results["series"] else next(iter(results["series"]))
            paths["animation"] = _write_animation(out / "animation.html", results, profile)
        paths["report"] = obstacle_scene_report(out, summary, paths, command)
        made["summary"] = summary
        return paths

    out_paths: dict[str, Any] = dict(write_outputs(out_dir, command, make))
    out_paths["results"] = made["summary"]
    return out_paths
