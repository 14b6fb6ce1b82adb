"""The report pages of the runs: ``reproduce`` (the paper's experiment) and the demos, from their summaries.

Each function turns a run's summary and files into a :class:`~multipoint_ctrl.apps.report.page.Report` and
writes ``report.html`` next to them. The setup is stated as the paper states it, with what we chose
where the paper says nothing; tables carry their units in their headers.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from ..paper.summaries import RUN_COLUMNS, run_cells
from ..scenarios import PAPER_Q_C
from .page import Figure, Report, Section, Table, render_report

__all__ = ["paper_report", "obstacle_scene_report", "panda_report", "held_load_section", "REPORT"]

#: the page's file name in every run folder
REPORT = "report.html"


def _files(out: Path, paths: Mapping[str, Path]) -> list[str]:
    names = sorted({str(Path(p).relative_to(out)) for p in paths.values()} | {REPORT, "run_complete.json"})
    if (out / "runs").is_dir():
        names.append("runs/*.npz")
    return names


def _fmt(values: Any, fmt: str = "g") -> str:
    return "[" + ", ".join(f"{float(v):{fmt}}" for v in values) + "]"


def held_load_section(statics: Mapping[str, Any], figure: Path) -> Section:
    """The section "Compliance under a held load" from ``summary["held_load"]`` and its figure."""
    paper, aware = statics["paper_law"], statics["load_aware"]
    c_star = statics["c_star_y"]
    k = max(range(len(paper["compliance_y"])), key=lambda i: paper["compliance_y"][i])
    fold = statics["corrected_at_q_c"]["fold_N"]
    clipped = [x for x, c in zip(aware["load_N"], aware["clipped"], strict=True) if c]
    err = max(abs(c / c_star - 1.0) for c, cl in zip(aware["compliance_y"], aware["clipped"], strict=True) if not cl)
    text = (
        f"The paper's arm at q_c holds an end-point load along -y, from {aware['load_N'][0]:g} to "
        f"{aware['load_N'][-1]:g} N; the end-point's compliance along y is asked to be C* = {c_star:g} m/N. "
        "From the statics, without simulation: the paper's law (K_j = K_paper(q_c), set-point q_c) has its "
        "equilibrium K_j (q - q_c) = J(q)^T F followed from q_c by pseudo-arclength continuation, and its "
        "tangent compliance J (K_j + K_g(q))^-1 J^T there; "
        + (
            "it does not fold along -y, but softens to "
            if paper["fold_N"] is None
            else f"its branch folds at {paper['fold_N']:.2f} N, and it softens to "
        )
        + f"{paper['compliance_y'][k]:.3f} m/N ({paper['compliance_y'][k] / c_star:.0f} times C*) at "
        f'{paper["load_N"][k]:.1f} N. The load-aware law (load="port": q* and K of loaded_gains) has the '
        f"tangent compliance C* to {err:.1e} (relative) wherever K is not clipped"
        + (
            f"; from {min(clipped):g} N the load stiffens the arm beyond C* along one motion, K is clipped "
            "to positive definite, and the arm is slightly stiffer than C* there, with some cross motion"
            if clipped
            else ""
        )
        + "."
        + (
            f" Chen and Kao's correction with the set-point kept at q_c has its branch fold at {fold:.2f} N "
            "(det of the equilibrium's Jacobian changes sign): beyond it no equilibrium near q_c exists."
            if fold is not None
            else ""
        )
    )
    caption = (
        "Compliance under a held load: lines are the statics, markers the closed-loop Drake runs of "
        "benchmarks/bench_load.py (150 s from q_c, the motion between F and F + 0.5 N)"
        if statics.get("closed_loop")
        else "Compliance under a held load, from the statics"
    )
    rows = statics.get("closed_loop") or []
    agree = [r for r in rows if r["settled"]]
    if agree:
        worst = [abs(r["tangent_compliance_y_m_per_N"] / r["statics_compliance_y"] - 1.0) for r in agree]
        near = [w for w in worst if w < 0.1]
        far = [(r, w) for r, w in zip(agree, worst, strict=True) if w >= 0.1]
        if near:
            caption += (
                f". Where the runs settled, the statics and the closed loop agree to within {100 * max(near):.1f} % "
                f"({len(near)} of {len(agree)} settled runs)"
            )
        for r, w in far:
            law = 'load="port"' if r["corrected"] else "the paper's law"
            caption += (
                f"; {law} at {r['load_N']:g} N differs by {100 * w:.0f} %: its run came to rest on another "
                "equilibrium than the branch from q_c"
            )
        loose = [r for r in rows if not r["settled"]]
        if loose:
            caption += "; crossed: still creeping at 150 s (" + ", ".join(f"{r['load_N']:g} N" for r in loose) + ")"
    caption += (
        ". (a) the end-point's tangent compliance along y; the dotted line is where the correction with the "
        "set-point at q_c folds. (b) the virtual point's motion over the end-point's under a small extra "
        "force along y (asked 0); the closed loop's is a secant over 0.5 N, the statics' a tangent."
    )
    return Section("held-load", "Compliance under a held load", text, Figure("held-load", figure, caption))


def paper_report(out: Path, summary: Mapping[str, Any], paths: Mapping[str, Path], command: str) -> Path:
    """``report.html`` of ``reproduce``: the paper's setup, its claims next to the measurements, tables, figures.

    Args:
        out: the run folder (the files of ``paths`` are in it).
        summary: the run's ``summary.json`` content (with "claims").
        paths: ``{what: path}`` of the run's files ("fig_pulse", "fig_step", "sweep", optional
            "held_load" (with ``summary["held_load"]``) and "animation").
        command: the command that made the run.

    Returns:
        The page's path.
    """
    cfg = summary["config"]
    dampings = ", ".join(f"{b:g}" for b in cfg["dampings"])
    nulls = ", ".join(f"{n:g}" for n in cfg["as_null_compliances"])
    setup = [
        (
            "manipulator",
            "six-link planar arm (Fig. 3, Table 1): links 0.2 m, 1.57 kg, centre of mass 0.1 m from the "
            'joint; Table 1\'s moment of inertia "10.0 kg m^2" is read as 10.0e-3 kg m^2 (no 0.2 m, 1.57 kg link can '
            "have more than 0.0157 kg m^2)",
        ),
        ("configuration q_c [rad]", _fmt(PAPER_Q_C)),
        (
            "end-point compliance C*_e",
            "soft along x (0.05 m/N), stiff along y (0.01 m/N) and in rotation (0.01 rad/(N m)), world axes",
        ),
        (
            "virtual end-point",
            "the middle of link 3, which lies between two obstacles; x_v1 along link 3, y_v1 "
            "towards the obstacles; 0.05 m/N along x_v1, stiff along y_v1 (0.01 m/N) and in rotation (0.01 rad/(N m))",
        ),
        ("C*", "diag[0.05, 0.01, 0.01, 0.05, 0.01, 0.01]; J is 6 x 6 and nonsingular at q_c (cond 61)"),
        (
            "disturbance",
            f"f = {_fmt(cfg['force'])} N at the end-point; the paper gives no time profile: here a "
            f"{cfg['pulse_duration']:g} s pulse from t = {cfg['pulse_start']:g} s and a step held from "
            f"t = {cfg['step_start']:g} s",
        ),
        (
            "joint damping B_j",
            f"not given in the paper: b I with b in {{{dampings}}} N m s/rad, the same for both controllers",
        ),
        (
            "baseline",
            "active stiffness control (Salisbury, 1980): the same solver with the end-point alone, "
            f"self-motion held by a null-space compliance in {{{nulls}}} rad/(N m)",
        ),
        (
            "obstacles",
            f"two 0.1 m boxes beside link 3, {summary['clearance_at_rest'] * 1e3:.0f} mm from its faces at "
            "rest (the paper draws them without sizes)",
        ),
        (
            "simulation",
            f"Drake, continuous plant, K_j solved at the measured q (gains = {cfg['gains']!r}), no contact: "
            f"runs of {cfg['pulse_sim_time']:g} s (pulse) and {cfg['step_sim_time']:g} s (step)",
        ),
    ]
    fig2 = Table(
        "fig2",
        "Fig. 2: the three cases on the seven-link arm",
        [
            "case",
            "virtual points on links",
            "J [rows x joints]",
            "rank",
            "solution",
            "cost G [m/N]",
            "max |J C_j J^T - C*| [m/N]",
        ],
        [
            [
                f"({c['label']})",
                ", ".join(map(str, c["virtual_links"])),
                f"{c['rows']} x {c['joints']}",
                str(c["rank"]),
                c["case"],
                f"{c['cost']:.3e}",
                f"{c['error_max']:.3e}",
            ]
            for c in summary["fig2"]
        ],
        note="Every point has planar rows in world axes and C*_i = diag(0.05, 0.01, 0.01) [m/N, m/N, rad/(N m)]; "
        "G is eq. (11), the weighted Frobenius distance of J C_j J^T from C*.",
    )
    runs = Table(
        "runs",
        "Every closed-loop run",
        list(RUN_COLUMNS),
        [run_cells(r) for r in summary["runs"]],
        note="peak: the largest |displacement| during the run; e: the end-point (world axes); v1: the "
        "virtual end-point (x_v1 along link 3, y_v1 towards the obstacles); min clearance: the smallest "
        f"link-obstacle distance, < 0 is a collision; it cannot go below {summary['clearance_floor'] * 1e3:.0f} mm, "
        "a link fully inside a box, so runs that pass through the boxes all read that floor and are ranked by "
        "peak y_v1 and the time in collision instead.",
    )
    statics = Table(
        "statics",
        "Statics: a small held force, settled",
        [
            "controller, force",
            "end-point compliance, measured [m/N]",
            "desired [m/N]",
            "error [%]",
            "|d_v1| / |d_end| [1]",
            "|d_v1 - (J C_j J^T)_10 F| / |d_end| [1]",
        ],
        [
            [
                k,
                f"{s['measured_compliance']:.5f}",
                f"{s['desired_compliance']:.5f}",
                f"{100 * s['compliance_error_rel']:.2f}",
                f"{s['virtual_over_end']:.1e}",
                f"{s['virtual_prediction_error']:.1e}",
            ]
            for k, s in (summary["statics"] or {}).items()
        ],
        note="0.1 N along x, then along y, held at the end-point until the arm settles (modal damping, ratio 1).",
    )
    figures = [
        Figure(
            "pulse",
            paths["fig_pulse"],
            "Fig. 4 / Fig. 5 analogue, the pulse: stick figures at rest, at the virtual end-point's peak, at the "
            "first contact with an obstacle (where there is one) and at the end, in colour, and grey ones through "
            "the motion, with the obstacles and the virtual end-point's path; then the displacements against time, "
            "the peak and the first contact marked (dotted).",
        ),
        Figure(
            "step",
            paths["fig_step"],
            "The same for the held step: 20 N held is far outside the linear range "
            "(C*_e f is 1 m along x); the arms pass through the boxes and keep moving.",
        ),
        Figure(
            "sweep", paths["sweep"], "Peak |y_v1| and minimum clearance over the damping sweep, every baseline setting."
        ),
    ]
    mp = [r for r in summary["runs"] if r["controller"] == "multi-point"]
    n_runs = len(summary["runs"])
    report = Report(
        title="Multi-point compliance control: the paper's obstacle experiment (Fig. 2-5)",
        summary=f"{n_runs} closed-loop runs of the six-link arm between two obstacles in Drake ({len(mp)} "
        "multi-point, the rest active stiffness), a statics check and the Fig. 2 cases. Each claim of the paper "
        "is set next to what was measured.",
        command=command,
        setup=setup,
        claims=list(summary["claims"]),
        tables=[fig2, runs, statics],
        sections=(
            [held_load_section(summary["held_load"], paths["held_load"])]
            if "held_load" in summary and "held_load" in paths
            else []
        ),
        figures=figures,
        animation=paths.get("animation"),
        animation_caption="The pulse run at the reference damping: multi-point control (left) and active stiffness "
        "control (right), each arm with its two obstacles.",
        notes=[
            "Table 1's moment of inertia is read as 10.0e-3 kg m^2 about the centre of mass (urdf/planar_6link.urdf).",
            "The simulation has no contact: a negative clearance is a collision the real arm would have had.",
        ],
        files=_files(out, paths),
    )
    return render_report(report, out / REPORT)


def obstacle_scene_report(out: Path, summary: Mapping[str, Any], paths: Mapping[str, Path], command: str) -> Path:
    """``report.html`` of ``demo obstacle-scene``: fixed against obstacle-driven virtual points.

    Args:
        out: the run folder.
        summary: the demo's ``summary.json`` content.
        paths: ``{what: path}`` of the demo's files ("clearance_<profile>", "response_<profile>", optional
            "animation").
        command: the command that made the run.

    Returns:
        The page's path.
    """
    cfg = summary["config"]
    setup = [
        ("arm and configuration", f"the paper's six-link arm at q_c = {_fmt(PAPER_Q_C)} rad"),
        (
            "obstacles",
            f"the two boxes of the paper's scene, {summary['clearance_at_rest'] * 1e3:.0f} mm from the "
            "links at rest, as real geometry (Coal through Pinocchio)",
        ),
        ("end-point", "C*_e = diag(0.05 m/N, 0.01 m/N, 0.01 rad/(N m)), world axes, for every controller"),
        (
            "disturbances",
            f"{_fmt(cfg['pulse_force'])} N for {cfg['pulse_duration']:g} s from "
            f"t = {cfg['pulse_start']:g} s; {_fmt(cfg['step_force'])} N held from t = {cfg['step_start']:g} s",
        ),
        (
            "controllers",
            "active stiffness (end-point alone); fixed v1 at the middle of link 3 (the paper); "
            "obstacle-driven points with planar rows; obstacle-driven points with the normal row only",
        ),
        (
            "obstacle-driven points",
            f"active below {cfg['activation_distance'] * 1e3:.0f} mm, full effect at "
            f"{cfg['full_distance'] * 1e3:.0f} mm; normal compliance 0.1 -> 0.01 m/N as a link closes in",
        ),
        (
            "damping, null-space compliance",
            f"B_j = {cfg['damping']:g} I N m s/rad, {cfg['null_compliance']:g} rad/(N m), every controller",
        ),
        ("simulation", f"Drake, discrete plant at {cfg['time_step'] * 1e3:g} ms, no contact, {cfg['duration']:g} s"),
    ]
    rows = [
        [
            r["profile"],
            r["controller"],
            f"{r['min_clearance'] * 1e3:.1f}",
            f"{r['t_min_clearance']:.2f}",
            f"{r['final_clearance'] * 1e3:.1f}",
            f"{r['peak_end'][0] * 1e3:.1f}",
            f"{r['peak_virtual'][1] * 1e3:.1f}",
            "" if r.get("max_dK") is None else f"{r['max_dK']:.2f}",
            "" if r.get("max_dK_refined_share") is None else f"{r['max_dK_refined_share']:.3f}",
        ]
        for r in summary["runs"]
    ]
    table = Table(
        "runs",
        "Every run",
        [
            "profile",
            "controller",
            "min clearance [mm]",
            "at t [s]",
            "final clearance [mm]",
            "peak x_e [mm]",
            "peak y_v1 [mm]",
            "max dK [N m/rad]",
            "share [1]",
        ],
        rows,
        note="max dK: the largest change of the joint stiffness K_j between two logged samples (Frobenius norm); "
        "share: that interval cut into 50 sub-steps, the largest sub-step's share of the change (about 0.02 for a "
        "smooth change, about 1 for a jump). Clearance < 0 is a collision (no contact is simulated).",
    )
    figures = [
        Figure(k, p, _DEMO_CAPTIONS[k.split("_")[0]].format(profile=k.split("_", 1)[1]))
        for k, p in paths.items()
        if k.startswith(("clearance_", "response_"))
    ]
    report = Report(
        title="Demo: the paper's scene with obstacle-driven virtual end-points",
        summary="Four controllers on the paper's arm between two boxes: which keeps the links clear?",
        command=command,
        setup=setup,
        tables=[table],
        figures=figures,
        animation=paths.get("animation"),
        animation_caption="The pulse run: the four controllers side by side, each arm with its boxes.",
        files=_files(out, paths),
    )
    return render_report(report, out / REPORT)


_DEMO_CAPTIONS = {
    "clearance": "Minimum link-obstacle clearance against time, every controller ({profile}).",
    "response": "Stick figures with the boxes, end-point and v1 displacements, one column per controller ({profile}).",
}


def panda_report(out: Path, summary: Mapping[str, Any], paths: Mapping[str, Path], command: str) -> Path:
    """``report.html`` of ``demo panda``: the Panda's elbow beside a pipe.

    Args:
        out: the run folder.
        summary: the demo's ``panda_summary.json`` content.
        paths: ``{what: path}`` of the demo's files ("clearance", optional "animation").
        command: the command that made the run.

    Returns:
        The page's path.
    """
    cfg = summary["config"]
    what = "held from" if cfg["profile"] == "step" else f"a {cfg['pulse_duration']:g} s pulse from"
    setup = [
        ("arm", "Franka Panda of example-robot-data, fingers locked (7 joints), gravity compensated"),
        ("configuration q_c [rad]", _fmt(summary["q_c"], ".3g")),
        (
            "pipe",
            f"a vertical cylinder, radius {cfg['pipe_radius'] * 1e3:.0f} mm, "
            f"{summary['clearance_at_rest'] * 1e3:.0f} mm from the elbow at rest",
        ),
        (
            "hand disturbance",
            f"force {_fmt(cfg['force'])} N and torque {_fmt(cfg['torque'])} N m, world axes, "
            f"{what} t = {cfg['t_on']:g} s",
        ),
        ("hand compliance", f"{_fmt(cfg['hand_compliance'])} [m/N, rad/(N m)], hand axes, every controller"),
        (
            "controllers",
            "active stiffness (the hand alone); multi-point with a fixed elbow point (one normal row, "
            f"{cfg['elbow_compliance']:g} m/N: 7 x 7, square); multi-point with obstacle-driven points on every link",
        ),
        (
            "damping, null-space compliance",
            f"B_j = {cfg['damping']:g} I N m s/rad, {cfg['null_compliance']:g} rad/(N m)",
        ),
        ("simulation", f"Drake, discrete plant at {cfg['time_step'] * 1e3:g} ms, no contact, {cfg['duration']:g} s"),
    ]
    rows = [
        [
            r["controller"],
            f"{r['min_clearance'] * 1e3:.1f}",
            f"{r['t_min_clearance']:.2f}",
            r["closest_link"],
            f"{sum(x * x for x in r['final_hand'][:3]) ** 0.5 * 1e3:.1f}",
            f"{sum(x * x for x in r['final_hand'][3:]) ** 0.5:.3f}",
            str(r["fallback_count"]),
        ]
        for r in summary["runs"]
    ]
    table = Table(
        "runs",
        "Every controller",
        [
            "controller",
            "min clearance [mm]",
            "at t [s]",
            "closest link",
            "hand moved [mm]",
            "hand turned [rad]",
            "solver fallbacks [1]",
        ],
        rows,
        note="Clearance from panda_collision.urdf's spheres and cylinders to the pipe; < 0 is a collision (no contact "
        "is simulated). The hand's motion is at the end of the run.",
    )
    report = Report(
        title="Demo: the Panda's elbow beside a pipe",
        summary="Three controllers with the same hand compliance: does the elbow stay off the pipe?",
        command=command,
        setup=setup,
        tables=[table],
        figures=[Figure("clearance", paths["clearance"], "Minimum clearance to the pipe against time.")],
        animation=paths.get("animation"),
        animation_caption="The three controllers side by side, 1 m apart, each arm with its pipe (collision shapes "
        "drawn).",
        files=_files(out, paths),
    )
    return render_report(report, out / REPORT)
