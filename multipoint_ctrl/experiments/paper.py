"""The paper's obstacle experiment (Fig. 3-5) on the six-link planar arm, and its statics check.

Setup (DESIGN.md section 2): equilibrium ``q_c = [1.2, -0.8, 1.4, -0.6, -1.2, -1.0]`` rad; end-point
("tip", world axes) ``C*_e = diag(0.05, 0.01, 0.01)``; virtual end-point "v1" at the middle of
link 3, task frame x_v1 along link 3 and y_v1 perpendicular to it (link 3's orientation at
``q_c``), ``C*_v1 = diag(0.05, 0.01, 0.01)``; disturbance ``f = [-20, -20, 0]`` N at the end-point,
in the end-point's task coordinates.

Two controllers that differ only in the virtual point: multi-point compliance control (end-point +
v1, J is 6 x 6) and Salisbury's active stiffness control (end-point alone, J is 3 x 6, the
self-motion held by a null-space compliance). Both get the same ``B_j = b I``. The paper gives no
time profile and no ``B_j``, so the experiment runs a short pulse and a held step, each over a
sweep of ``b`` (and of the baseline's null-space compliance), and reports every run.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from ..kinematics import robots
from ..kinematics.multipoint import MultiPointCompliance
from ..kinematics.obstacles import Box, ObstacleScene
from .scenarios import (
    PAPER_COMPLIANCE_END,
    PAPER_COMPLIANCE_V1,
    PAPER_FORCE,
    PAPER_Q_C,
    link3_rotation,
    paper_obstacles,
    paper_points,
)

__all__ = [
    "PAPER_Q_C",
    "PAPER_FORCE",
    "PAPER_COMPLIANCE_END",
    "PAPER_COMPLIANCE_V1",
    "paper_obstacles",
    "ExperimentConfig",
    "paper_points",
    "link3_rotation",
    "paper_controllers",
    "linear_predictions",
    "run_paper_experiment",
    "statics_check",
    "ratio_table",
    "save_summary",
    "ExperimentResult",
    "reproduce",
    "chain_positions",
    "obstacle_polygons",
]


def paper_controllers(robot=None, *, q_c=PAPER_Q_C, null_compliance_mp=0.1, null_compliance_as=0.1):
    """``(multi_point, active_stiffness)``: the two MultiPointCompliance of the comparison.

    The multi-point problem is square, so its null-space compliance has no effect; the active
    stiffness baseline (end-point only) is redundant by 3 and its self-motion compliance is
    ``null_compliance_as`` [rad/(N m)].
    """
    robot = robot or robots.load("planar_6link")
    end, v1 = paper_points(q_c)
    return (
        MultiPointCompliance(robot, [end, v1], null_compliance=null_compliance_mp),
        MultiPointCompliance(robot, [end], null_compliance=null_compliance_as),
    )


def linear_predictions(force=PAPER_FORCE, q_c=PAPER_Q_C, null_compliance_as=0.1) -> dict:
    """Static displacements of both points under an end-point force, to first order at ``q_c``.

    Point ``i`` moves ``(J C_j J^T)_{i0} F``: block (i, 0) of the achieved compliance.
    """
    mp, as_ = paper_controllers(q_c=q_c, null_compliance_as=null_compliance_as)
    J = mp.jacobian(q_c)
    F = np.asarray(force, dtype=float)
    out = {}
    for label, ctrl in (("multi-point", mp), ("active stiffness", as_)):
        C = J @ ctrl.solve(q_c).C_joint @ J.T
        out[label] = {"end": (C[:3, :3] @ F).tolist(), "v1": (C[3:, :3] @ F).tolist()}
    return out


@dataclass
class ExperimentConfig:
    """Settings of the obstacle experiment; the defaults are what ``multipoint-ctrl reproduce`` runs."""

    force: Sequence[float] = tuple(PAPER_FORCE)
    dampings: Sequence[float] = (0.5, 1.0, 2.0)  # B_j = b I [N m s/rad]
    reference_damping: float = 1.0  # the run drawn in the figures
    as_null_compliances: Sequence[float] = (0.02, 0.1, 0.5)  # baseline self-motion [rad/(N m)]
    reference_as_null: float = 0.1
    pulse_start: float = 0.1  # [s]
    pulse_duration: float = 0.1  # [s]
    pulse_sim_time: float = 2.0  # [s]
    step_start: float = 0.1  # [s]
    step_sim_time: float = 3.0  # [s]
    sample_dt: float = 0.005  # [s]
    gains: str = "every_step"

    def as_dict(self) -> dict:
        d = asdict(self)
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in d.items()}


@dataclass
class ExperimentResult:
    """Everything the experiment produced: the summary rows and the runs drawn in the figures."""

    config: ExperimentConfig
    rows: list[dict]
    reference_runs: dict = field(default_factory=dict)  # {profile: {controller: SimulationResult}}
    all_runs: list = field(default_factory=list, repr=False)  # SimulationResult of every row
    statics: dict | None = None
    predictions: dict | None = None

    def summary(self) -> dict:
        return {
            "config": self.config.as_dict(),
            "runs": self.rows,
            "statics": self.statics,
            "linear_predictions": self.predictions,
            "ratios": ratio_table(self.rows),
        }


def _disturbance(cfg: ExperimentConfig, profile: str, force):
    from ..drake import Disturbance, Pulse, Step

    prof = Pulse(cfg.pulse_start, cfg.pulse_duration) if profile == "pulse" else Step(cfg.step_start, None)
    return Disturbance("tip", (0.0, 0.0, 0.0), force=np.asarray(force, dtype=float), profile=prof)


def _row(profile: str, controller: str, damping: float, null_as, res) -> dict:
    pk, fi = res.peak, res.final
    return {
        "profile": profile,
        "controller": controller,
        "damping": float(damping),
        "null_compliance": None if null_as is None else float(null_as),
        "peak_end": np.asarray(pk["end"]).tolist(),
        "final_end": np.asarray(fi["end"]).tolist(),
        "peak_virtual": np.asarray(pk["v1"]).tolist(),
        "final_virtual": np.asarray(fi["v1"]).tolist(),
        "peak_virtual_y": float(np.asarray(pk["v1"])[1]),
        "max_abs_tau": float(np.max(np.abs(res.tau))),
    }


def ratio_table(rows: list[dict]) -> list[dict]:
    """Peak |y_v1| multi-point / active stiffness for every (profile, damping, baseline null)."""
    out = []
    for r in rows:
        if r["controller"] != "active stiffness":
            continue
        mp = next(
            x
            for x in rows
            if x["controller"] == "multi-point" and x["profile"] == r["profile"] and x["damping"] == r["damping"]
        )
        out.append(
            {
                "profile": r["profile"],
                "damping": r["damping"],
                "null_compliance_as": r["null_compliance"],
                "peak_y_v1_mp": mp["peak_virtual_y"],
                "peak_y_v1_as": r["peak_virtual_y"],
                "ratio": mp["peak_virtual_y"] / r["peak_virtual_y"] if r["peak_virtual_y"] else float("nan"),
            }
        )
    return out


def run_paper_experiment(
    cfg: ExperimentConfig | None = None, *, progress: Callable[[str], None] | None = None
) -> ExperimentResult:
    """Run every (profile, damping, controller) of the obstacle experiment in Drake."""
    from ..drake import simulate

    cfg = cfg or ExperimentConfig()
    say = progress or (lambda msg: None)
    robot = robots.load("planar_6link")
    mp, _ = paper_controllers(robot)
    rows, ref, runs = [], {}, []
    jobs = []
    for profile in ("pulse", "step"):
        for b in cfg.dampings:
            jobs.append((profile, b, "multi-point", None))
            for n in cfg.as_null_compliances:
                jobs.append((profile, b, "active stiffness", n))
    for k, (profile, b, ctrl, n) in enumerate(jobs, start=1):
        controller = mp if ctrl == "multi-point" else MultiPointCompliance(robot, [mp.points[0]], null_compliance=n)
        duration = cfg.pulse_sim_time if profile == "pulse" else cfg.step_sim_time
        res = simulate(
            controller,
            PAPER_Q_C,
            duration,
            disturbance=_disturbance(cfg, profile, cfg.force),
            damping=b,
            gains=cfg.gains,
            observe=mp,
            sample_dt=cfg.sample_dt,
        )
        rows.append(_row(profile, ctrl, b, n, res))
        runs.append(res)
        say(
            f"[{k}/{len(jobs)}] {profile:<5} b={b:<4} {ctrl}{'' if n is None else f' (null {n})'}: "
            f"peak |y_v1| = {abs(rows[-1]['peak_virtual_y']) * 1e3:.1f} mm"
        )
        if b == cfg.reference_damping and (n is None or n == cfg.reference_as_null):
            ref.setdefault(profile, {})[ctrl] = res
    return ExperimentResult(cfg, rows, ref, all_runs=runs, predictions=linear_predictions(cfg.force))


def statics_check(force_magnitude: float = 0.1, settle_time: float = 12.0, damping_ratio: float = 1.0) -> dict:
    """A small held end-point force, settled: measured compliance vs ``C*`` and the linear prediction.

    Returns per controller the measured end-point displacement per newton along the force, the
    virtual point's displacement relative to the end-point's, and the prediction of
    ``(J C_j J^T)[3:, :3] F`` for the virtual point.
    """
    from ..drake import simulate

    robot = robots.load("planar_6link")
    mp, as_ = paper_controllers(robot)
    J = mp.jacobian(PAPER_Q_C)
    out = {}
    for direction, F in (("x", np.array([force_magnitude, 0.0, 0.0])), ("y", np.array([0.0, force_magnitude, 0.0]))):
        for label, ctrl in (("multi-point", mp), ("active stiffness", as_)):
            from ..drake import Disturbance, Step

            dist = Disturbance("tip", (0.0, 0.0, 0.0), force=F, profile=Step(0.0, None))
            res = simulate(
                ctrl,
                PAPER_Q_C,
                settle_time,
                disturbance=dist,
                damping_ratio=damping_ratio,
                gains="every_step",
                observe=mp,
                sample_dt=0.01,
            )
            C = J @ ctrl.solve(PAPER_Q_C).C_joint @ J.T
            d_end, d_v1 = np.asarray(res.final["end"]), np.asarray(res.final["v1"])
            pred_end, pred_v1 = C[:3, :3] @ F, C[3:, :3] @ F
            k = 0 if direction == "x" else 1
            out[f"{label}, F along {direction}"] = {
                "force": F.tolist(),
                "end_displacement": d_end.tolist(),
                "measured_compliance": float(d_end[k] / force_magnitude),
                "desired_compliance": float(mp.C_des[k, k]),
                "compliance_error_rel": float(abs(d_end[k] / force_magnitude - mp.C_des[k, k]) / mp.C_des[k, k]),
                "virtual_displacement": d_v1.tolist(),
                "virtual_predicted": pred_v1.tolist(),
                "end_predicted": pred_end.tolist(),
                "virtual_over_end": float(np.linalg.norm(d_v1[:2]) / np.linalg.norm(d_end[:2])),
                # |d_v1 - (J C_j J^T)[3:, :3] F| relative to |d_end|: the linear prediction's miss
                "virtual_prediction_error": float(np.linalg.norm(d_v1 - pred_v1) / np.linalg.norm(d_end)),
            }
    return out


def save_summary(result: ExperimentResult, path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(result.summary(), indent=2))
    return path


# ------------------------------------------------------------------------------ the main job


def chain_positions(robot, qs) -> np.ndarray:
    """``(N, k, 2)`` plane positions of the joints and the tip of a planar arm along ``qs``."""
    names = [n for n in robot.frame_names if n.startswith("link")] + ["tip"]
    ids = [robot.frame_id(n) for n in names]
    out = np.empty((len(qs), len(ids), 2))
    for i, q in enumerate(np.asarray(qs)):
        robot.update(q)
        for j, fid in enumerate(ids):
            out[i, j] = robot.frame_pose(fid)[1][:2]
    return out


def obstacle_polygons(obstacles) -> list[np.ndarray]:
    """The boxes' outlines in the plane z = 0, ``(4, 2)`` each [m]."""
    polys = []
    for ob in obstacles:
        sx, sy = ob.size[0] / 2, ob.size[1] / 2
        corners = np.array([[-sx, -sy, 0], [sx, -sy, 0], [sx, sy, 0], [-sx, sy, 0]])
        polys.append((corners @ ob.R_WO.T + ob.p_WO)[:, :2])
    return polys


def _clearance(scene, qs) -> np.ndarray:
    return np.array([scene.min_distance(q) for q in qs])


def _summary_table(rows: list[dict]) -> str:
    head = (
        f"{'profile':<6} {'B_j':>4} {'controller':<24} {'peak x_e':>9} {'peak y_e':>9} {'peak x_v1':>9} "
        f"{'peak y_v1':>9} {'final y_v1':>10} {'min clear':>9}"
    )
    lines = [head, "-" * len(head)]
    for r in rows:
        ctrl = r["controller"] + ("" if r["null_compliance"] is None else f" (n={r['null_compliance']:g})")
        clear = r.get("min_clearance")
        lines.append(
            f"{r['profile']:<6} {r['damping']:>4g} {ctrl:<24} {r['peak_end'][0]:>9.4f} {r['peak_end'][1]:>9.4f} "
            f"{r['peak_virtual'][0]:>9.4f} {r['peak_virtual'][1]:>9.4f} {r['final_virtual'][1]:>10.4f} "
            f"{'' if clear is None else f'{clear:>9.4f}'}"
        )
    return "\n".join(lines)


def reproduce(
    out_dir,
    *,
    cfg: ExperimentConfig | None = None,
    progress: Callable[[str], None] | None = None,
    animation: bool = True,
) -> dict:
    """The paper's experiment end to end: every run, figures, summary, statics, Fig. 2, animation.

    Writes into ``out_dir``: ``fig4_fig5_pulse.png``, ``fig4_fig5_step.png`` (multi-point and active
    stiffness side by side), ``damping_sweep.png``, ``summary.json``, ``summary.txt``,
    ``fig2_cases.json``, ``runs/*.npz`` (the reference runs) and ``animation.html`` (Meshcat).
    Returns ``{what: path}``.
    """
    from ..plotting import plot_response, plot_sweep
    from .cases import fig2_cases, format_fig2_table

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
    for row, res in zip(result.rows, result.all_runs):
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
        _summary_table(result.rows),
        "",
        _ratio_text(summary["ratios"]),
        "",
        _statics_text(result.statics),
    ]
    paths["summary_txt"] = out / "summary.txt"
    paths["summary_txt"].write_text("\n".join(text) + "\n")
    say(_summary_table(result.rows))
    say(_ratio_text(summary["ratios"]))
    say(_statics_text(result.statics))

    if animation:
        say("Meshcat animation (offline HTML)")
        from ..drake import register_obstacles, write_animation_html

        copies = []

        def add_scene(plant, X_WB):  # the obstacles next to each copy of the arm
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


def _ratio_text(ratios: list[dict]) -> str:
    lines = ["peak |y_v1| multi-point / active stiffness (towards the obstacles):"]
    for r in ratios:
        lines.append(
            f"  {r['profile']:<5} B_j = {r['damping']:g} I, baseline null compliance {r['null_compliance_as']:g}: "
            f"{abs(r['peak_y_v1_mp']) * 1e3:7.1f} mm / {abs(r['peak_y_v1_as']) * 1e3:7.1f} mm = {abs(r['ratio']):.3f}"
        )
    return "\n".join(lines)


def _statics_text(statics: dict) -> str:
    lines = ["statics (held small force at the end-point, settled):"]
    for k, s in statics.items():
        lines.append(
            f"  {k:<30} compliance {s['measured_compliance']:.5f} (desired {s['desired_compliance']:.5f}, "
            f"error {100 * s['compliance_error_rel']:.2f} %), |d_v1| / |d_end| = {s['virtual_over_end']:.2e}, "
            f"|d_v1 - (J C_j J^T)_10 F| / |d_end| = {s['virtual_prediction_error']:.1e}"
        )
    return "\n".join(lines)
