"""``multipoint-ctrl reproduce``: the paper's experiment end to end, written to a folder.

Every run of :func:`~multipoint_ctrl.apps.paper.experiment.run_paper_experiment`, the statics check,
the Fig. 2 table, the figures (Fig. 4/5 analogues, the damping sweep and the compliance under a held
load, :mod:`~multipoint_ctrl.apps.paper.held_load`), the paper's claims next to
the measurements, the summary (JSON and text), an offline Meshcat animation and ``report.html``,
the page that shows it all. The folder receives the run only once it is complete (see
:mod:`~multipoint_ctrl.apps.output`).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ...kinematics import robots
from ...kinematics.obstacles import Box, ObstacleScene
from ..report.planar import chain_positions, obstacle_polygons
from ..runs import write_outputs
from ..scenarios import PAPER_LINK_THICKNESS, PAPER_OBSTACLE_SIZE, PAPER_Q_C, paper_obstacles
from .cases import fig2_cases, format_fig2_table
from .claims import paper_claims
from .experiment import ExperimentConfig, ExperimentResult, ratio_table, run_paper_experiment, statics_check
from .held_load import held_load_statics
from .summaries import claims_text, ratio_text, statics_text, summary_table

__all__ = ["reproduce", "clearance_floor"]

#: every how many logged samples the clearance is computed (5 ms samples: every 10 ms)
_CLEARANCE_STRIDE = 2


def gains_text(gains: str) -> str:
    """Which gains the runs use, in words."""
    where = {
        "measured": "the measured configuration, at every evaluation (the paper's online reading)",
        "desired": "the desired configuration q_c",
        "fixed": "q_c, once",
    }[gains]
    return f"gains = {gains!r}: K_j solved at {where}"


def clearance_floor() -> float:
    """The lowest minimum clearance the paper's scene can report [m].

    A link box fully inside an obstacle has the signed distance ``-(w/2 + t/2)``, ``w`` the box's
    width across the link and ``t`` the link's thickness; runs that pass through the boxes all read
    this value and cannot be ranked by it.

    Returns:
        The floor [m] (negative).
    """
    return -(float(PAPER_OBSTACLE_SIZE[1]) / 2 + PAPER_LINK_THICKNESS / 2)


def _clearance(scene: ObstacleScene, res: Any) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(res.t)[::_CLEARANCE_STRIDE]
    return t, np.array([scene.min_distance(q) for q in np.asarray(res.q)[::_CLEARANCE_STRIDE]])


def _figure_titles(result: ExperimentResult) -> dict[str, str]:
    cfg = result.config
    out = {}
    for profile in ("pulse", "step"):
        r = [
            x
            for x in ratio_table(result.rows)
            if x["profile"] == profile
            and x["damping"] == cfg.reference_damping
            and x["null_compliance_as"] == cfg.reference_as_null
        ]
        ratio = abs(r[0]["ratio"]) if r else float("nan")
        what = f"a {cfg.pulse_duration:g} s pulse" if profile == "pulse" else "a held step"
        out[profile] = (
            f"Multi-point control moves the virtual end-point {1 / ratio:.1f} times less towards the obstacles "
            f"than active stiffness control: f = {[float(x) for x in cfg.force]} N at the end-point as {what}, "
            f"B_j = {cfg.reference_damping:g} I N m s/rad"
        )
    return out


def _write_runs(out: Path, result: ExperimentResult, robot: Any, obstacles: Any) -> dict[str, Path]:
    from ..report.figures import plot_response

    scene = ObstacleScene(robot, obstacles)
    paths: dict[str, Path] = {}
    polys = obstacle_polygons(obstacles)
    titles = _figure_titles(result)
    for profile, runs in result.reference_runs.items():
        fig_runs = {}
        for ctrl, res in runs.items():
            res.save(out / "runs" / f"{profile}_{ctrl.replace(' ', '_')}.npz")
            fig_runs[ctrl] = {
                "t": res.t,
                "chain_xy": chain_positions(robot, res.q),
                "displacements": res.displacements,
                "row_names": res.row_names,
                "virtual_xy": res.point_positions["v1"][:, :2],
                "clearance": _clearance(scene, res),  # the first contact is a snapshot
            }
        paths[f"fig_{profile}"] = plot_response(
            out / f"fig4_fig5_{profile}.png", fig_runs, obstacles=polys, title=titles[profile]
        )
    return paths


def _write_animation(out: Path, result: ExperimentResult, obstacles: Any) -> Path:
    from ...drake import register_obstacles, write_animation_html

    copies = []

    def add_scene(plant: Any, X_WB: Any) -> None:  # the obstacles next to each copy of the arm
        X = X_WB.GetAsMatrix4()
        copies.append(X)
        shifted = [
            Box(f"{o.name}_{len(copies)}", size=o.size, X_WO=(X[:3, :3] @ o.R_WO, X[:3, :3] @ o.p_WO + X[:3, 3]))
            for o in obstacles
        ]
        register_obstacles(plant, None, shifted, collision=False)

    cfg = result.config
    ref = result.reference_runs["pulse"]
    return write_animation_html(
        out / "animation.html",
        robots.urdf_path("planar_6link"),
        {ctrl: (res.t, res.q) for ctrl, res in ref.items()},
        add_scene=add_scene,
        spacing=(1.4, 0.0, 0.0),
        camera=((0.9, -0.6, 1.6), (0.9, 0.35, 0.0)),
        run_name=f"pulse {cfg.pulse_duration:g} s, f = {[float(x) for x in cfg.force]} N, "
        f"B_j = {cfg.reference_damping:g} I",
        label_offset=(0.3, 0.75, 0.0),
    )


def reproduce(
    out_dir: str | Path,
    *,
    cfg: ExperimentConfig | None = None,
    progress: Callable[[str], None] | None = None,
    animation: bool = True,
    command: str | None = None,
) -> dict[str, Path]:
    """The paper's experiment end to end: every run, figures, claims, summary, statics, Fig. 2, animation, report.

    Writes into ``out_dir``: ``report.html`` (the page that shows everything, self-contained),
    ``fig4_fig5_pulse.png``, ``fig4_fig5_step.png`` (multi-point and active stiffness side by side),
    ``damping_sweep.png``, ``held_load.png`` (compliance under a held load, from the statics),
    ``summary.json``, ``summary.txt``, ``fig2_cases.json``, ``runs/*.npz``
    (the reference runs), ``animation.html`` (Meshcat) and, last, ``run_complete.json``. Nothing
    reaches ``out_dir`` before the run is complete.

    Args:
        out_dir: the output folder (created; not the empty name).
        cfg: the settings (default :class:`ExperimentConfig`).
        progress: called with each line of progress and the tables.
        animation: write the Meshcat animation.
        command: the command recorded in the report and the marker (default: this process's).

    Returns:
        ``{what: path}`` of every file written but the runs.

    Raises:
        InputError: an empty ``out_dir``.
    """
    from ..report.figures import plot_held_load, plot_sweep
    from ..report.page import command_line
    from ..report.pages import paper_report

    say = progress or (lambda msg: None)
    cfg = cfg or ExperimentConfig()
    command = command or command_line()

    def make(out: Path) -> dict[str, Path]:
        (out / "runs").mkdir(parents=True, exist_ok=True)
        paths: dict[str, Path] = {}
        say("Fig. 2: the three cases on the seven-link arm")
        cases = fig2_cases()
        say(format_fig2_table(cases))
        paths["fig2"] = out / "fig2_cases.json"
        paths["fig2"].write_text(json.dumps([c.as_dict() for c in cases], indent=2))

        n_runs = 2 * len(cfg.dampings) * (1 + len(cfg.as_null_compliances))
        say(f"Obstacle experiment: {n_runs} closed-loop runs in Drake, {gains_text(cfg.gains)}")
        result = run_paper_experiment(cfg, progress=say)
        obstacles = paper_obstacles()
        robot = robots.load("planar_6link")
        scene = ObstacleScene(robot, obstacles)
        say("statics check (small held force, settled)")
        result.statics = statics_check()
        paths.update(_write_runs(out, result, robot, obstacles))

        say("clearance to the obstacles of every run")
        for row, res in zip(result.rows, result.all_runs, strict=True):
            t, d = _clearance(scene, res)
            row["min_clearance"] = float(np.min(d))
            row["time_in_collision"] = float(np.count_nonzero(d < 0.0) * (t[1] - t[0])) if len(t) > 1 else 0.0
        at_rest = float(scene.min_distance(PAPER_Q_C))
        paths["sweep"] = plot_sweep(
            out / "damping_sweep.png",
            result.rows,
            title="Over the whole damping sweep multi-point control keeps the virtual end-point several times "
            "closer to its place, and under the pulse only active stiffness control collides",
            clearance_at_rest=at_rest,
            floor=clearance_floor(),
        )
        say("compliance under a held load (statics)")
        held = held_load_statics()
        paths["held_load"] = plot_held_load(
            out / "held_load.png",
            held,
            title="Under a held end-point load the paper's law softens far beyond C*; the load-aware law keeps C*",
        )
        summary = result.summary()
        summary["held_load"] = held
        summary["fig2"] = [c.as_dict() for c in cases]
        summary["obstacles"] = [repr(o) for o in obstacles]
        summary["clearance_at_rest"] = at_rest
        summary["clearance_floor"] = clearance_floor()
        summary["claims"] = paper_claims(summary)
        summary["command"] = command
        paths["summary"] = out / "summary.json"
        paths["summary"].write_text(json.dumps(summary, indent=2))
        parts = [format_fig2_table(cases), f"Obstacle experiment: {gains_text(cfg.gains)}"]
        parts += [summary_table(result.rows), ratio_text(summary["ratios"])]
        parts += [statics_text(result.statics), claims_text(summary["claims"])]
        paths["summary_txt"] = out / "summary.txt"
        paths["summary_txt"].write_text("\n\n".join(parts) + "\n")
        for part in parts[1:]:
            say(part)

        if animation:
            say("Meshcat animation (offline HTML)")
            paths["animation"] = _write_animation(out, result, obstacles)
        paths["report"] = paper_report(out, summary, paths, command)
        say(f"report: {paths['report'].name}")
        return paths

    return write_outputs(out_dir, command, make)
