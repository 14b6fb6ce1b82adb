"""The paper experiment's results as text: the table of runs, the ratio lines and the statics lines."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

__all__ = ["summary_table", "ratio_text", "statics_text"]


def summary_table(rows: Sequence[Mapping[str, Any]]) -> str:
    """One line per run: profile, damping, controller, peak and final displacements, clearance.

    Args:
        rows: the runs' rows of :func:`~multipoint_ctrl.experiments.paper.run_paper_experiment`.

    Returns:
        The table under a header (no trailing newline).
    """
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


def ratio_text(ratios: Sequence[Mapping[str, Any]]) -> str:
    """The peak virtual-point displacement, multi-point over active stiffness, one line per setting.

    Args:
        ratios: the rows of :func:`~multipoint_ctrl.experiments.paper.ratio_table`.

    Returns:
        The lines under a title (no trailing newline).
    """
    lines = ["peak |y_v1| multi-point / active stiffness (towards the obstacles):"]
    for r in ratios:
        lines.append(
            f"  {r['profile']:<5} B_j = {r['damping']:g} I, baseline null compliance {r['null_compliance_as']:g}: "
            f"{abs(r['peak_y_v1_mp']) * 1e3:7.1f} mm / {abs(r['peak_y_v1_as']) * 1e3:7.1f} mm = {abs(r['ratio']):.3f}"
        )
    return "\n".join(lines)


def statics_text(statics: Mapping[str, Mapping[str, Any]]) -> str:
    """The statics check: measured against desired compliance and the virtual point's motion.

    Args:
        statics: the result of :func:`~multipoint_ctrl.experiments.paper.statics_check`.

    Returns:
        The lines under a title (no trailing newline).
    """
    lines = ["statics (held small force at the end-point, settled):"]
    for k, s in statics.items():
        lines.append(
            f"  {k:<30} compliance {s['measured_compliance']:.5f} (desired {s['desired_compliance']:.5f}, "
            f"error {100 * s['compliance_error_rel']:.2f} %), |d_v1| / |d_end| = {s['virtual_over_end']:.2e}, "
            f"|d_v1 - (J C_j J^T)_10 F| / |d_end| = {s['virtual_prediction_error']:.1e}"
        )
    return "\n".join(lines)
