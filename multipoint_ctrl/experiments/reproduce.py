"""``multipoint-ctrl reproduce``: the paper's experiment end to end, written to a folder.

Every run of :func:`~multipoint_ctrl.experiments.paper.run_paper_experiment`, the statics check,
the Fig. 2 table, the figures (Fig. 4/5 analogues and the damping sweep), the summary (JSON and
text) and an offline Meshcat animation.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ..kinematics import robots
from ..kinematics.obstacles import Box, ObstacleScene
from .cases import fig2_cases, format_fig2_table
from .paper import ExperimentConfig, run_paper_experiment, statics_check
from .planar import chain_positions, obstacle_polygons
from .scenarios import PAPER_Q_C, paper_obstacles
from .summaries import ratio_text, statics_text, summary_table

__all__ = ["reproduce"]


def _clearance(scene: ObstacleScene, qs: np.ndarray) -> np.ndarray:
    return np.array([scene.min_distance(q) for q in qs])


def reproduce(
    out_dir: str | Path,
    *,
    cfg: ExperimentConfig | None = None,
    progress: Callable[[str], None] | None = None,
    animation: bool = True,
) -> dict[str, Path]:
    """The paper's experiment end to end: every run, figures, summary, statics, Fig. 2, animation.

    Writes into ``out_dir``: ``fig4_fig5_pulse.png``, ``fig4_fig5_step.png`` (multi-point and active
    stiffness side by side), ``damping_sweep.png``, ``summary.json``, ``summary.txt``,
    ``fig2_cases.json``, ``runs/*.npz`` (the reference runs) and ``animation.html`` (Meshcat).

    Args:
        out_dir: the output folder (created).
        cfg: the settings (default :class:`ExperimentConfig`).
        progress: called with each line of progress and the tables.
        animation: write the Meshcat animation.

    Returns:
        ``{what: path}`` of every file written but the runs.
    """
    from ..plotting import plot_response, plot_sweep

    say = progress or (lambda msg: None)
    cfg = cfg or ExperimentConfig()
    out = Path(out_dir)
    (out / "runs").mkdir(parents=True, exist_ok=True)
    paths: dict[str, Path] = {}

    say("Fig. 2: the three cases on the seven-link arm")
    cases = fig2_cases()
    say(format_fig2_table(cases))
    paths["fig2"] = out / "fig2_cases.json"
    paths["fig2"].write_text(json.dumps([c.as_dict() for c in cases], indent=2))

    say(f"Obstacle experiment: {2 * len(cfg.dampings) * (1 + len(cfg.as_null_compliances))} closed-loop runs in Drake")
    result = run_paper_experiment(cfg, progress=say)
    obstacles = paper_obstacles()
    robot = robots.load("planar_6link")
    scene = ObstacleScene(robot, obstacles)
    say("statics check (small held force, settled)")
    result.statics = statics_check()

    # clearance of the reference runs and of every run (Coal, through Pinocchio)
    polys = obstacle_polygons(obstacles)
    for profile, runs in result.reference_runs.items():
        fig_runs = {}
        for ctrl, res in runs.items():
            name = f"{profile}_{ctrl.replace(' ', '_')}"
            res.save(out / "runs" / f"{name}.npz")
            fig_runs[ctrl] = {
                "t": res.t,
                "chain_xy": chain_positions(robot, res.q),
                "displacements": res.displacements,
                "row_names": res.row_names,
                "virtual_xy": res.point_positions["v1"][:, :2],
            }
        key = f"fig_{profile}"
        paths[key] = plot_response(
            out / f"fig4_fig5_{profile}.png",
            fig_runs,
            obstacles=polys,
            title=(
                f"f = {[float(x) for x in cfg.force]} N at the end-point, {profile}"
                f"{f' {cfg.pulse_duration:g} s' if profile == 'pulse' else ' held'}, B_j = {cfg.reference_damping:g} I"
            ),
        )
    say("clearance to the obstacles of every run")
    for row, res in zip(result.rows, result.all_runs, strict=True):
        row["min_clearance"] = float(np.min(_clearance(scene, res.q[:: max(1, len(res.q) // 200)])))
    paths["sweep"] = plot_sweep(
        out / "damping_sweep.png",
        result.rows,
        title="peak virtual end-point displacement towards the obstacles",
        threshold=float(scene.min_distance(PAPER_Q_C)),
        threshold_label="link-obstacle clearance at rest",
    )
    summary = result.summary()
    summary["fig2"] = [c.as_dict() for c in cases]
    summary["obstacles"] = [repr(o) for o in obstacles]
    summary["clearance_at_rest"] = float(scene.min_distance(PAPER_Q_C))
    paths["summary"] = out / "summary.json"
    paths["summary"].write_text(json.dumps(summary, indent=2))
    text = [
        format_fig2_table(cases),
        "",
        summary_table(result.rows),
        "",
        ratio_text(summary["ratios"]),
        "",
        statics_text(result.statics),
    ]
    paths["summary_txt"] = out / "summary.txt"
    paths["summary_txt"].write_text("\n".join(text) + "\n")
    say(summary_table(result.rows))
    say(ratio_text(summary["ratios"]))
    say(statics_text(result.statics))

    if animation:
        say("Meshcat animation (offline HTML)")
        from ..drake import register_obstacles, write_animation_html

        copies = []

        def add_scene(plant: Any, X_WB: Any) -> None:  # the obstacles next to each copy of the arm
            X = X_WB.GetAsMatrix4()
            copies.append(X)
            shifted = [
                Box(f"{o.name}_{len(copies)}", size=o.size, X_WO=(X[:3, :3] @ o.R_WO, X[:3, :3] @ o.p_WO + X[:3, 3]))
                for o in obstacles
            ]
            register_obstacles(plant, None, shifted, collision=False)

        ref = result.reference_runs["pulse"]
        paths["animation"] = write_animation_html(
            out / "animation.html",
            robots.urdf_path("planar_6link"),
            {ctrl: (res.t, res.q) for ctrl, res in ref.items()},
            add_scene=add_scene,
            spacing=(1.4, 0.0, 0.0),
            camera=((0.9, -0.6, 1.6), (0.9, 0.35, 0.0)),
        )
    return paths
