"""The paper experiment's results as text: the table of runs, the ratio lines, the statics lines and the claims."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from ..runs import text_table

__all__ = ["summary_table", "ratio_text", "statics_text", "claims_text", "RUN_COLUMNS", "run_cells"]

#: the columns of the table of runs, units in brackets
RUN_COLUMNS = (
    "profile",
    "B_j [N m s/rad]",
    "controller (null [rad/(N m)])",
    "peak x_e [mm]",
    "peak y_e [mm]",
    "peak x_v1 [mm]",
    "peak y_v1 [mm]",
    "final y_v1 [mm]",
    "min clearance [mm]",
    "in collision [s]",
)


def run_cells(r: Mapping[str, Any]) -> list[str]:
    """One run's row of :data:`RUN_COLUMNS`, as text.

    Args:
        r: a row of :func:`~multipoint_ctrl.apps.paper.experiment.run_paper_experiment` (with
            "min_clearance" and "time_in_collision" where computed).

    Returns:
        The cells, lengths in mm.
    """
    ctrl = r["controller"] + ("" if r["null_compliance"] is None else f" ({r['null_compliance']:g})")
    clear, hit = r.get("min_clearance"), r.get("time_in_collision")
    return [
        r["profile"],
        f"{r['damping']:g}",
        ctrl,
        f"{r['peak_end'][0] * 1e3:.1f}",
        f"{r['peak_end'][1] * 1e3:.1f}",
        f"{r['peak_virtual'][0] * 1e3:.1f}",
        f"{r['peak_virtual'][1] * 1e3:.1f}",
        f"{r['final_virtual'][1] * 1e3:.1f}",
        "" if clear is None else f"{clear * 1e3:.1f}",
        "" if hit is None else f"{hit:.2f}",
    ]


def summary_table(rows: Sequence[Mapping[str, Any]]) -> str:
    """One line per run: profile, damping, controller, peak and final displacements, clearance.

    Args:
        rows: the runs' rows of :func:`~multipoint_ctrl.apps.paper.experiment.run_paper_experiment`.

    Returns:
        The table under a header and above a key to its columns (no trailing newline).
    """
    return text_table(
        RUN_COLUMNS,
        (run_cells(r) for r in rows),
        left=3,
        key="peak: the largest |displacement| during the run; e: the end-point (world axes), v1: the virtual "
        "end-point (x_v1 along link 3, y_v1 towards the obstacles); min clearance: the smallest link-obstacle "
        "distance (< 0: collision); in collision: the time with clearance < 0.",
    )


def ratio_text(ratios: Sequence[Mapping[str, Any]]) -> str:
    """The peak virtual-point displacement, multi-point over active stiffness, one line per setting.

    Args:
        ratios: the rows of :func:`~multipoint_ctrl.apps.paper.experiment.ratio_table`.

    Returns:
        The lines under a title (no trailing newline).
    """
    lines = ["peak |y_v1| multi-point / active stiffness (towards the obstacles):"]
    for r in ratios:
        lines.append(
            f"  {r['profile']:<5} B_j = {r['damping']:g} I N m s/rad, baseline null compliance "
            f"{r['null_compliance_as']:g} rad/(N m): {abs(r['peak_y_v1_mp']) * 1e3:7.1f} mm / "
            f"{abs(r['peak_y_v1_as']) * 1e3:7.1f} mm = {abs(r['ratio']):.3f}"
        )
    return "\n".join(lines)


def statics_text(statics: Mapping[str, Mapping[str, Any]]) -> str:
    """The statics check: measured against desired compliance and the virtual point's motion.

    Args:
        statics: the result of :func:`~multipoint_ctrl.apps.paper.experiment.statics_check`.

    Returns:
        The lines under a title (no trailing newline).
    """
    lines = ["statics (held small force at the end-point, settled):"]
    for k, s in statics.items():
        unit = "m/N"
        lines.append(
            f"  {k:<30} compliance {s['measured_compliance']:.5f} {unit} (desired {s['desired_compliance']:.5f} "
            f"{unit}, error {100 * s['compliance_error_rel']:.2f} %), |d_v1| / |d_end| = {s['virtual_over_end']:.2e}, "
            f"|d_v1 - (J C_j J^T)_10 F| / |d_end| = {s['virtual_prediction_error']:.1e}"
        )
    return "\n".join(lines)


def claims_text(claims: Sequence[Mapping[str, Any]]) -> str:
    """The paper's claims next to the measurements, one paragraph each.

    Args:
        claims: the records of :func:`~multipoint_ctrl.apps.paper.claims.paper_claims`.

    Returns:
        The paragraphs under a title (no trailing newline).
    """
    lines = ["the paper's claims next to what was measured:"]
    for c in claims:
        lines.append(f"  [{c['verdict']}] {c['claim']} ({c['source']})")
        lines.append(f"      measured: {c['measured']}")
        if c["note"]:
            lines.append(f"      {c['note']}")
    return "\n".join(lines)
