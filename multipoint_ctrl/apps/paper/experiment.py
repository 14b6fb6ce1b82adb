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
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from ...control.config import ControllerConfig
from ...kinematics import robots
from ...kinematics.multipoint import MultiPointCompliance
from ...kinematics.robot_model import RobotModel
from ..report.planar import chain_positions, obstacle_polygons
from ..runs import Run, disturbance, run_all
from ..scenarios import (
    PAPER_COMPLIANCE_END,
    PAPER_COMPLIANCE_V1,
    PAPER_FORCE,
    PAPER_Q_C,
    link3_rotation,
    paper_obstacles,
    paper_points,
)

if TYPE_CHECKING:
    from ...drake import Disturbance, SimulationResult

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
    "chain_positions",
    "obstacle_polygons",
]


def paper_controllers(
    robot: RobotModel | None = None,
    *,
    q_c: ArrayLike = PAPER_Q_C,
    null_compliance_mp: float = 0.1,
    null_compliance_as: float = 0.1,
) -> tuple[MultiPointCompliance, MultiPointCompliance]:
    """The two controllers of the comparison, multi-point and active stiffness.

    The multi-point problem is square, so its null-space compliance has no effect; the active
    stiffness baseline (end-point only) is redundant by 3.

    Args:
        robot: the six-link arm (default: loaded).
        q_c: the configuration that sets the virtual point's task frame [rad].
        null_compliance_mp: the multi-point controller's null-space compliance [rad/(N m)].
        null_compliance_as: the baseline's self-motion compliance [rad/(N m)].

    Returns:
        ``(multi_point, active_stiffness)``.
    """
    robot = robot or robots.load("planar_6link")
    end, v1 = paper_points(q_c)
    return (
        MultiPointCompliance(robot, [end, v1], null_compliance=null_compliance_mp),
        MultiPointCompliance(robot, [end], null_compliance=null_compliance_as),
    )


def linear_predictions(
    force: ArrayLike = PAPER_FORCE, q_c: ArrayLike = PAPER_Q_C, null_compliance_as: float = 0.1
) -> dict[str, dict[str, list[float]]]:
    """Static displacements of both points under an end-point force, to first order at ``q_c``.

    Point ``i`` moves ``(J C_j J^T)_{i0} F``: block (i, 0) of the achieved compliance.

    Args:
        force: the end-point force in its task coordinates [N, N, N m].
        q_c: the equilibrium [rad].
        null_compliance_as: the baseline's self-motion compliance [rad/(N m)].

    Returns:
        ``{controller: {"end": d_end, "v1": d_v1}}``, displacements in the points' task coordinates.
    """
    mp, as_ = paper_controllers(q_c=q_c, null_compliance_as=null_compliance_as)
    J = mp.jacobian(q_c)
    F = np.asarray(force, dtype=float)
    out: dict[str, dict[str, list[float]]] = {}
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
    pulse_sim_time: float = 12.0  # [s]: long enough for every run to settle within 1 mm
    step_start: float = 0.1  # [s]
    step_sim_time: float = 10.0  # [s]: 20 N held does not settle (outside the linear range)
    sample_dt: float = 0.005  # [s]
    gains: str = "measured"

    def as_dict(self) -> dict[str, Any]:
        """The settings as a plain dict (tuples as lists, for JSON)."""
        d = asdict(self)
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in d.items()}


@dataclass
class ExperimentResult:
    """Everything the experiment produced: the summary rows and the runs drawn in the figures."""

    config: ExperimentConfig
    rows: list[dict[str, Any]]
    reference_runs: dict[str, dict[str, SimulationResult]] = field(default_factory=dict)  # {profile: {controller: run}}
    all_runs: list[SimulationResult] = field(default_factory=list, repr=False)  # the run of every row
    statics: dict[str, dict[str, Any]] | None = None
    predictions: dict[str, dict[str, list[float]]] | None = None

    def summary(self) -> dict[str, Any]:
        """Settings, rows, statics, linear predictions and ratios, as plain data (for JSON)."""
        return {
            "config": self.config.as_dict(),
            "runs": self.rows,
            "statics": self.statics,
            "linear_predictions": self.predictions,
            "ratios": ratio_table(self.rows),
        }


def _disturbance(cfg: ExperimentConfig, profile: str, force: ArrayLike) -> Disturbance:
    start = cfg.pulse_start if profile == "pulse" else cfg.step_start
    return disturbance("tip", profile, start=start, pulse_duration=cfg.pulse_duration, force=force)


def _row(profile: str, controller: str, damping: float, null_as: float | None, res: SimulationResult) -> dict[str, Any]:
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


def ratio_table(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Peak |y_v1| multi-point / active stiffness for every (profile, damping, baseline null).

    Args:
        rows: the runs' rows (:attr:`ExperimentResult.rows`).

    Returns:
        One dict per baseline row: "profile", "damping", "null_compliance_as", "peak_y_v1_mp",
        "peak_y_v1_as" [m] and "ratio".
    """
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
    """Run every (profile, damping, controller) of the obstacle experiment in Drake.

    Args:
        cfg: the settings (default :class:`ExperimentConfig`).
        progress: called with one line of text per run.

    Returns:
        The rows of every run, the reference runs and the linear predictions.
    """
    cfg = cfg or ExperimentConfig()
    say = progress or (lambda msg: None)
    robot = robots.load("planar_6link")
    mp, _ = paper_controllers(robot)
    rows: list[dict[str, Any]] = []
    ref: dict[str, dict[str, SimulationResult]] = {}
    runs: list[SimulationResult] = []
    jobs: list[tuple[str, float, str, float | None]] = []
    for profile in ("pulse", "step"):
        for b in cfg.dampings:
            jobs.append((profile, b, "multi-point", None))
            for null in cfg.as_null_compliances:
                jobs.append((profile, b, "active stiffness", null))
    plan = [
        Run(
            ctrl,
            mp if n is None else MultiPointCompliance(robot, [mp.points[0]], null_compliance=n),
            PAPER_Q_C,
            cfg.pulse_sim_time if profile == "pulse" else cfg.step_sim_time,
            _disturbance(cfg, profile, cfg.force),
            ControllerConfig(gains=cfg.gains, damping=b),
            observe=mp,
            sample_dt=cfg.sample_dt,
            tags={"profile": profile, "damping": b, "null": n},
        )
        for profile, b, ctrl, n in jobs
    ]

    for counter, run, res, _ in run_all(plan):
        profile, b, n = run.tags["profile"], run.tags["damping"], run.tags["null"]
        rows.append(_row(profile, run.label, b, n, res))
        runs.append(res)
        say(
            f"{counter} {profile:<5} b={b:<4} {run.label}{'' if n is None else f' (null {n})'}: "
            f"peak |y_v1| = {abs(rows[-1]['peak_virtual_y']) * 1e3:.1f} mm"
        )
        if b == cfg.reference_damping and (n is None or n == cfg.reference_as_null):
            ref.setdefault(profile, {})[run.label] = res
    return ExperimentResult(cfg, rows, ref, all_runs=runs, predictions=linear_predictions(cfg.force))


def statics_check(
    force_magnitude: float = 0.1, settle_time: float = 12.0, damping_ratio: float = 1.0
) -> dict[str, dict[str, Any]]:
    """A small held end-point force, settled: measured compliance vs ``C*`` and the linear prediction.

    Args:
        force_magnitude: the held force, along x and then along y [N].
        settle_time: how long each run lasts [s].
        damping_ratio: the damping ratio of the modal damping design.

    Returns:
        Per controller and force direction: the measured end-point displacement per newton along the
        force, the virtual point's displacement relative to the end-point's, and the prediction of
        ``(J C_j J^T)[3:, :3] F`` for the virtual point.
    """
    from ...drake import Disturbance, Step, simulate

    robot = robots.load("planar_6link")
    mp, as_ = paper_controllers(robot)
    J = mp.jacobian(PAPER_Q_C)
    out: dict[str, dict[str, Any]] = {}
    for direction, F in (("x", np.array([force_magnitude, 0.0, 0.0])), ("y", np.array([0.0, force_magnitude, 0.0]))):
        for label, ctrl in (("multi-point", mp), ("active stiffness", as_)):
            dist = Disturbance("tip", np.zeros(3), force=F, profile=Step(0.0, None))
            res = simulate(
                ctrl,
                PAPER_Q_C,
                settle_time,
                disturbance=dist,
                controller=ControllerConfig(gains="measured", damping_ratio=damping_ratio),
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


def save_summary(result: ExperimentResult, path: str | Path) -> Path:
    """Write the result's :meth:`~ExperimentResult.summary` as JSON.

    Args:
        result: the experiment's result.
        path: the file to write (its folder is created).

    Returns:
        ``path`` as a :class:`~pathlib.Path`.
    """
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result.summary(), indent=2))
    return out
