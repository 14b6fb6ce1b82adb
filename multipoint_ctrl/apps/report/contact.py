"""The report page of ``demo contact``: located contacts against Drake's, force against compliance.

:func:`contact_figures` draws the figures from the scene's result
(:func:`~multipoint_ctrl.apps.demos.contact_scene.run_contact_scene`); :func:`contact_report`
writes ``report.html`` with them, the figures per arm and the statuses per link.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from .page import Figure, Report, Table, render_report  # noqa: E402

__all__ = ["contact_figures", "contact_report", "TARGETS"]

#: The targets: localization error median and p90 [m], detection delay [ms], force within [1].
TARGETS = {"error_median_m": 0.02, "error_p90_m": 0.05, "delay_ms": 20.0, "force_tolerance": 0.15}

_COLORS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e")


def _save(fig: Any, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def contact_figures(out: Path, result: Mapping[str, Any]) -> dict[str, Path]:
    """PNG figures: the error per located contact by link, force against compliance, end-point motion."""
    arms = result["arms"]
    paths: dict[str, Path] = {}
    fig, axes = plt.subplots(1, len(arms), figsize=(5.5 * len(arms), 4.2), layout="constrained", squeeze=False)
    for ax, (name, data) in zip(axes[0], arms.items(), strict=True):
        links = sorted({r["link"] for r in data["rows"]})
        labels = []
        for k, link in enumerate(links):
            errs = [r["error_m"] * 1e3 for r in data["rows"] if r["kept"] and r["link"] == link and "error_m" in r]
            ax.scatter([k] * len(errs), errs, color=_COLORS[k % len(_COLORS)], alpha=0.7)
            n_kept = sum(r["kept"] and r["link"] == link for r in data["rows"])
            labels.append(f"{link.replace('panda_', '').replace('iiwa_', '')}\n{len(errs)}/{n_kept}")
        ax.axhline(TARGETS["error_median_m"] * 1e3, color="k", ls="--", lw=1, label="2 cm (median target)")
        ax.set_xticks(range(len(links)), labels)
        ax.set_ylim(0.0, max(25.0, ax.get_ylim()[1]))
        ax.set_ylabel("localization error [mm]")
        ax.set_title(f"{name}: located / kept per link")
        ax.legend(loc="upper right")
        ax.grid(alpha=0.3)
    paths["errors"] = _save(fig, out / "contact_errors.png")

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5), layout="constrained")
    top = 1.0
    for k, (name, data) in enumerate(arms.items()):
        rows = [r for r in data["rows"] if r.get("force_ratio") is not None]
        asked = [r["asked_normal_force_N"] for r in rows]
        measured = [r["normal_force_N"] for r in rows]
        top = max([top, *asked, *measured])
        axes[0].scatter(asked, measured, color=_COLORS[k], label=name, alpha=0.7)
        with_base = [
            r
            for r in data["rows"]
            if r["kept"] and "baseline_end_displacement_m" in r and r["point_state"] == "contact"
        ]
        axes[1].scatter(
            [r["baseline_end_displacement_m"] * 1e3 for r in with_base],
            [r["end_displacement_m"] * 1e3 for r in with_base],
            color=_COLORS[k],
            label=name,
            alpha=0.7,
        )
    xs = [0.0, top * 1.05]
    axes[0].plot(xs, xs, "k-", lw=1, label="measured = asked")
    tol = TARGETS["force_tolerance"]
    axes[0].fill_between(xs, [x * (1 - tol) for x in xs], [x * (1 + tol) for x in xs], color="k", alpha=0.1)
    axes[0].set_xlabel("normal force the compliance asked at the located point [N]")
    axes[0].set_ylabel("Drake's normal contact force [N]")
    axes[0].set_title("Force against compliance (band: 15 %)")
    axes[1].set_xlabel("end-point displacement, end-point-only controller [mm]")
    axes[1].set_ylabel("end-point displacement, multi-point [mm]")
    lim = max([1.0, *axes[1].get_xlim(), *axes[1].get_ylim()])
    axes[1].plot([0, lim], [0, lim], "k-", lw=1, label="equal")
    axes[1].set_title("End-point motion while the link is pressed")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend()
    paths["forces"] = _save(fig, out / "contact_forces.png")
    return paths


def _m(x: float | None, scale: float = 1e3, fmt: str = ".1f") -> str:
    return "-" if x is None else f"{x * scale:{fmt}}"


def contact_report(out: Path, result: Mapping[str, Any], paths: Mapping[str, Path], command: str) -> Path:
    """``report.html`` of ``demo contact``; its path."""
    s = result["settings"]
    setup = [
        ("arms", ", ".join(result["arms"]) + " (collision geometry: spheres and cylinders)"),
        ("contact model", s["contact_model"]),
        ("trials per arm", f"{s['trials']} (seed {s['seed']}), a random point on links 3-7, a 4 x 5 x 5 cm plate"),
        (
            "press",
            f"the desired state takes the point {s['push_m'] * 1e3:.0f} mm along its normal (the plate "
            f"{s['gap_m'] * 1e3:.0f} mm away), end-point kept",
        ),
        (
            "sensing",
            f"measured joint torque = applied + white noise {s['sensor_noise']:g} N m per tick; momentum observer "
            f"{s['observer_gain_per_s']:g} /s (residual noise {s['residual_noise_Nm']:g} N m)",
        ),
        (
            "compliance",
            f"end-point {s['end_compliance_m_per_N']:g} m/N, {s['end_rotation_compliance_rad_per_Nm']:g} rad/(N m); "
            "contact point "
            f"{s['normal_compliance_m_per_N']:g} m/N normal, {s['tangent_compliance_m_per_N']:g} m/N tangent, "
            f"weight {s['contact_weight']:g}",
        ),
        (
            "controller",
            f"1 kHz, gains at the measured q, energy tank {s['tank_J']:g} J, gravity compensated; "
            + (
                "the exact solver (eq. 7-16)"
                if s.get("singular_band") is None
                else "the continuous solver over singular values {:g}-{:g} of W J".format(*s["singular_band"])
            ),
        ),
    ]
    headers = [
        "arm",
        "kept [1]",
        "located [1]",
        "error median [mm]",
        "error p90 [mm]",
        "point standing at the end: trials, error median / p90 / max [mm]",
        "detected, delay max [ms]",
        "located, delay median [ms]",
        "located, delay p90 [ms]",
        "located, delay max [ms]",
        "located, delay from 5 N, p90 [ms]",
        "force within 15 % [1]",
        "force within 15 %, one point pair, not sliding [1]",
        "force ratio median [1]",
        "realised / asked normal compliance, min - max [1]",
        "with the damping's share: within 15 % [1]",
        "end moved, multi-point [mm]",
        "end moved, end-point only [mm]",
    ]
    rows = []
    link_rows = []
    for name, data in result["arms"].items():
        sm = data["summary"]
        rows.append(
            [
                name,
                f"{sm['kept']} of {sm['trials']}",
                f"{sm['located']} ({sm['located_share']:.0%})",
                _m(sm["error_median_m"]),
                _m(sm["error_p90_m"]),
                f"{sm.get('point_stood', '-')}: {_m(sm.get('point_error_median_m'))} / "
                f"{_m(sm.get('point_error_p90_m'))} / {_m(sm.get('point_error_max_m'))}",
                f"{sm.get('detected', '-')}, {_m(sm.get('detect_delay_max_ms'), 1.0, '.0f')}",
                _m(sm["delay_median_ms"], 1.0, ".0f"),
                _m(sm["delay_p90_ms"], 1.0, ".0f"),
                _m(sm.get("delay_max_ms"), 1.0, ".0f"),
                _m(sm["delay_5N_p90_ms"], 1.0, ".0f"),
                f"{sm['force_within_15pct']} of {sm['force_scored']}",
                f"{sm.get('force_single_within_15pct', '-')} of {sm.get('force_single_scored', '-')}",
                _m(sm["force_ratio_median"], 1.0, ".3f"),
                f"{_m(sm.get('realised_normal_compliance_min'), 1.0, '.3f')} - "
                f"{_m(sm.get('realised_normal_compliance_max'), 1.0, '.3f')}",
                f"{sm.get('force_with_damping_within_15pct', '-')} of {sm['force_scored']}",
                _m(sm["end_displacement_median_m"]),
                _m(sm["baseline_end_displacement_median_m"]),
            ]
        )
        for link, counts in sm["statuses_by_link"].items():
            link_rows.append([name, link, ", ".join(f"{k} {v}" for k, v in counts.items()) or "-"])
    tables = [
        Table(
            "summary",
            "Per arm (medians over the trials kept; located: the last estimate's status)",
            headers,
            rows,
            note="Targets: error median <= 20 mm, p90 <= 50 mm; delay <= 20 ms; force within 15 %. Detected: the "
            "trials whose sensor said a contact (any status but no_contact), and the slowest, from the first tick "
            "with 1 N of true contact force on the link pressed (a graze before the press left out). Located, "
            "delay: from that tick (or the first with 5 N) to the first located estimate, over the trials located "
            "at the end. Force ratio: Drake's "
            "normal force over n . J_P(q) (q_d - q) / c_n at the located point, both averaged over the last 100 ms; "
            "with the damping's share: over that plus the force the law's damping takes at the point while the arm "
            "still moves, -n . J_P C_j B_j v / c_n (v: the last 100 ms' mean joint velocity). One point pair, not "
            "sliding: the trials whose plate touched the link at one point at the end (Drake's point pairs) and "
            "did not slip (Drake's slip speed under 1 mm/s over the last 100 ms). Point standing: where the "
            "compliance point stood at the end (located then or not), against Drake's contact point.",
        ),
        Table(
            "links",
            "Status of the last estimate, per link pressed",
            ["arm", "link", "statuses [trials]"],
            link_rows,
            note="unobservable: the link has fewer than 5 independent joints before it (or points on such a link fit "
            "as well): a force at a surface point has 5 unknowns, so a family of points explains the torques and "
            "none is placed. ambiguous: points farther apart than 5 cm fit within the noise. inconsistent: no "
            "single pushing force at a surface point fits.",
        ),
    ]
    left = {name: data["summary"]["left_out"] for name, data in result["arms"].items()}
    notes = [
        "Trials left out (the plate touched another link, or none, at the end): "
        + "; ".join(f"{a}: " + (", ".join(f"{k} ({v})" for k, v in d.items()) or "none") for a, d in left.items()),
        "Not tried: several simultaneous contacts, friction-dominated contacts, a real arm (docs/contact.md).",
    ]
    report = Report(
        title="Demo: compliance at a measured contact",
        summary="An arm presses a link into a plate in Drake; the controller locates the contact from its joint "
        "torques and puts a compliance point there. Located points against Drake's contact results, force against "
        "the compliance asked, the end-point's motion against an end-point-only controller.",
        command=command,
        setup=setup,
        tables=tables,
        figures=[
            Figure("errors", paths["errors"], "Localization error of each located contact, by link pressed."),
            Figure(
                "forces",
                paths["forces"],
                "Left: normal contact force against the compliance's. Right: the "
                "end-point's displacement from its desired position, multi-point against end-point only.",
            ),
        ],
        notes=notes,
        files=sorted({str(Path(p).relative_to(out)) for p in paths.values()} | {"report.html", "contact.json"}),
    )
    return render_report(report, out / "report.html")
