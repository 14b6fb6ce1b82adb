"""Matplotlib figures of the experiments' results (plain arrays in, PNG files out).

``plot_response``: the analogue of the paper's Fig. 4 / Fig. 5, one column per controller on shared
axes: stick-figure snapshots with the obstacles (at the moments that matter,
:func:`snapshot_indices`: rest, the virtual point's peak, the first contact, the end, and the motion
between), then the end-point's and the virtual end-point's translations [mm] and their rotations
[deg] against time. ``plot_sweep``: peak displacement towards the obstacles and minimum clearance
over the damping sweep. ``plot_clearance``: distance to the obstacles against time. ``plot_held_load``:
compliance against a held load, with and without the correction. Every length is
drawn in mm, every angle in degrees; each figure's title is given by the caller and should state the
figure's point.
"""

from __future__ import annotations

import textwrap
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg", force=False)
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = [
    "plot_response",
    "plot_sweep",
    "plot_clearance",
    "plot_held_load",
    "snapshot_indices",
    "MM",
    "DEG",
    "MOTION_FRACTION",
]

MM = 1e3  #: metres to millimetres
DEG = 180.0 / np.pi  #: radians to degrees
_TRANSLATION = ("x", "y", "z")
_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")
_STYLES = ("-", "--", ":")


def _letter(k: int) -> str:
    return f"({chr(ord('a') + k)})"


def _wrap(text: str, width: int) -> str:
    return "\n".join(textwrap.wrap(text, width)) if text else ""


def _save(fig: Any, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


#: the motion window of the snapshots: where the point is moved more than this share of its peak
MOTION_FRACTION = 0.05


def snapshot_indices(
    t: np.ndarray, moved: np.ndarray, clearance: tuple[np.ndarray, np.ndarray] | None = None, n: int = 8
) -> list[tuple[int, str]]:
    """The samples a stick-figure row draws: the moments that matter, then the motion between them.

    The moments: ``"rest"`` (the first sample), ``"peak"`` (where ``moved`` is largest), ``"first
    contact"`` (the first sample whose clearance is below 0, where ``clearance`` is given) and
    ``"end"`` (the last sample). The other snapshots are spread evenly over the motion: from the
    start to the last sample where ``moved`` exceeds :data:`MOTION_FRACTION` of its peak (a run that
    settles in its first second of twelve is drawn in that second, not every twelfth of the run).

    Args:
        t: the samples' times (N,) [s], increasing.
        moved: how far the point of interest is from its rest position at each sample (N,) [m].
        clearance: ``(t_c, d_c)``, times [s] and the smallest link-obstacle distance [m] (negative:
            in contact), or None.
        n: how many snapshots at most (at least the moments found).

    Returns:
        ``(index, moment)`` pairs in time order; ``moment`` is "" for the snapshots between.
    """
    t, moved = np.asarray(t, dtype=float), np.abs(np.asarray(moved, dtype=float))
    last = len(t) - 1
    moments: dict[int, str] = {0: "rest", last: "end"}
    peak = int(np.argmax(moved))
    if clearance is not None:
        t_c, d_c = (np.asarray(x, dtype=float) for x in clearance)
        hit = np.flatnonzero(d_c < 0.0)
        if hit.size:
            moments[min(int(np.searchsorted(t, t_c[hit[0]])), last)] = "first contact"
    moments.setdefault(peak, "peak")  # (a peak at the first contact keeps the contact's name)
    moving = np.flatnonzero(moved > MOTION_FRACTION * moved[peak]) if moved[peak] > 0 else np.array([last])
    window_end = int(moving[-1]) if moving.size else last
    between = max(0, n - len(moments))
    picked = dict(moments)
    for i in np.linspace(0, window_end, between + 2)[1:-1]:
        k = int(round(float(i)))
        if k not in picked:
            picked[k] = ""
    return sorted(picked.items())


def _row_label(name: str, row: str) -> str:
    if row in _TRANSLATION:
        return f"{name} {row}"
    return f"{name} φ" if row == "rz" else f"{name} {row}"


#: the colour and line width of the snapshot at each moment (the others: thin, grey)
_MOMENT_STYLE = {
    "rest": ("tab:blue", 1.6),
    "peak": ("tab:red", 2.0),
    "first contact": ("tab:purple", 2.0),
    "end": ("tab:green", 1.6),
}


def _moved(run: Mapping[str, Any], name: str) -> np.ndarray:
    """How far the named point has moved at each sample [m]: the norm of its translation rows."""
    names = list(run["row_names"][name])
    rows = [names.index(r) for r in _TRANSLATION if r in names]
    d = np.asarray(run["displacements"][name], dtype=float)
    return np.linalg.norm(d[:, rows], axis=1) if rows else np.zeros(len(d))


def plot_response(
    path: str | Path,
    runs: Mapping[str, Mapping[str, Any]],
    *,
    obstacles: Sequence[np.ndarray] = (),
    end_name: str = "end",
    virtual_name: str = "v1",
    title: str = "",
    n_snapshots: int = 8,
) -> Path:
    """Fig. 4/5 analogue; one column per controller, the same axes in every column.

    Rows: stick figures with the obstacles and the virtual point's path; the end-point's
    translations [mm]; the virtual end-point's translations [mm]; both points' rotations [deg].

    Args:
        path: the PNG file to write (its folder is created).
        runs: ``{label: run}`` with ``run["t"]`` (N,) [s], ``run["chain_xy"]`` (N, k, 2) positions of
            the joints and the tip [m], ``run["displacements"][name]`` (N, l) [m, rad] and
            ``run["row_names"][name]``; optional ``run["virtual_xy"]`` (N, 2) [m] and
            ``run["clearance"]`` ``(t_c, d_c)`` [s, m], the smallest link-obstacle distance (the
            first contact is then a snapshot and is marked on the time axes).
        obstacles: polygons (K, 2) in the plane [m].
        end_name: the name of the end-point in ``run["displacements"]``.
        virtual_name: the name of the virtual end-point in ``run["displacements"]``.
        title: the figure's title, which should state its point (none if empty).
        n_snapshots: how many stick figures the first row draws per controller (see
            :func:`snapshot_indices`: rest, the virtual point's peak, the first contact, the end and
            the motion between them).

    Returns:
        ``path`` as a :class:`~pathlib.Path`.
    """
    labels = list(runs)
    n = len(labels)
    font = 10 if n <= 2 else 12
    with plt.rc_context({"font.size": font, "legend.fontsize": font - 1}):
        fig, axes = plt.subplots(
            4,
            n,
            figsize=(4.6 * n + 2.4, 13.5),
            squeeze=False,
            gridspec_kw={"height_ratios": [1.6, 1, 1, 1]},
            layout="constrained",
        )
        marks: dict[str, dict[str, float]] = {}
        for c, label in enumerate(labels):
            run = runs[label]
            t, chain = np.asarray(run["t"]), np.asarray(run["chain_xy"]) * MM
            ax = axes[0, c]
            for poly in obstacles:
                ax.fill(poly[:, 0] * MM, poly[:, 1] * MM, color="0.55", alpha=0.8, zorder=1)
            moments = snapshot_indices(t, _moved(run, virtual_name), run.get("clearance"), n_snapshots)
            marks[label] = {moment: float(t[i]) for i, moment in moments if moment in ("peak", "first contact")}
            for j, (i, moment) in enumerate(moments):
                key = moment in _MOMENT_STYLE
                color, width = _MOMENT_STYLE[moment] if key else (plt.cm.Greys(0.35 + 0.4 * j / len(moments)), 0.9)
                ax.plot(
                    chain[i, :, 0],
                    chain[i, :, 1],
                    "-o",
                    color=color,
                    ms=3 if key else 2,
                    lw=width,
                    alpha=0.95 if key else 0.6,
                    zorder=4 if key else 2,
                    label=f"t = {t[i]:.2f} s: {moment}" if key else None,
                )
            if "virtual_xy" in run:
                vxy = np.asarray(run["virtual_xy"]) * MM
                ax.plot(vxy[:, 0], vxy[:, 1], "r-", lw=1.2, zorder=3, label="virtual end-point path")
            ax.plot(0, 0, "ks", ms=6)
            ax.set_aspect("equal", adjustable="box")
            ax.set_title(f"{_letter(c)} {label}", fontweight="bold")
            ax.set_xlabel("x [mm]")
            ax.set_ylabel("y [mm]")
            rows: list[tuple[str, list[tuple[str, str, int]]]] = [
                ("end-point translation [mm]", [(end_name, r, 0) for r in _TRANSLATION]),
                ("virtual end-point translation [mm]", [(virtual_name, r, 0) for r in _TRANSLATION]),
                ("rotation [deg]", [(end_name, "rz", 0), (virtual_name, "rz", 1)]),
            ]
            for r, (ylabel, series) in enumerate(rows, start=1):
                ax = axes[r, c]
                k_color = 0
                for name, row, style in series:
                    names = list(run["row_names"][name])
                    if row not in names:
                        continue
                    d = np.asarray(run["displacements"][name])[:, names.index(row)]
                    scale = MM if row in _TRANSLATION else DEG
                    ax.plot(
                        t,
                        d * scale,
                        _STYLES[style],
                        color=_COLORS[k_color % len(_COLORS)],
                        label=_row_label("end-point" if name == end_name else "virtual", row),
                    )
                    k_color += 1
                ax.axhline(0.0, color="k", lw=0.5)
                for moment, when in marks[label].items():  # the snapshots' moments, on the time axes too
                    ax.axvline(when, color=_MOMENT_STYLE[moment][0], ls=":", lw=1.2)
                ax.set_title(f"{_letter(r * n + c)} {ylabel.split(' [')[0]}, {label}")
                ax.set_xlabel("t [s]")
                ax.set_ylabel(ylabel)
                ax.grid(alpha=0.3)
        for r in range(4):  # the same axes in every column of a row
            xs, ys = [a.get_xlim() for a in axes[r]], [a.get_ylim() for a in axes[r]]
            for a in axes[r]:
                a.set_xlim(min(x[0] for x in xs), max(x[1] for x in xs))
                a.set_ylim(min(y[0] for y in ys), max(y[1] for y in ys))
        for c in range(n):  # the snapshots' moments differ between the columns: a legend under each
            axes[0, c].legend(loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2, frameon=False)
        for r in range(1, 4):  # one legend per row, outside the axes, right of the last column
            handles, names = axes[r, -1].get_legend_handles_labels()
            axes[r, -1].legend(handles, names, loc="center left", bbox_to_anchor=(1.02, 0.5), frameon=False)
        if title:
            fig.suptitle(_wrap(title, int(28 * n + 30)), fontsize=font + 2)
        return _save(fig, path)


def plot_sweep(
    path: str | Path,
    rows: Sequence[Mapping[str, Any]],
    *,
    key: str = "peak_virtual_y",
    title: str = "",
    clearance_key: str = "min_clearance",
    clearance_at_rest: float | None = None,
    floor: float | None = None,
) -> Path:
    """Peak virtual-point displacement and minimum clearance against damping, per controller.

    Top row: ``|row[key]|`` [mm]; bottom row (where the rows have ``clearance_key``): the smallest
    link-obstacle distance during the run [mm], with the contact line at 0. One column per profile,
    one line per (controller, null compliance).

    Args:
        path: the PNG file to write (its folder is created).
        rows: dicts with "profile", "controller", "damping", "null_compliance" and ``key`` [m].
        key: the row's entry drawn in the top row (its absolute value) [m].
        title: the figure's title, which should state its point (none if empty).
        clearance_key: the row's entry drawn in the bottom row [m].
        clearance_at_rest: drawn as a dotted reference in the bottom row [m], or ``None``.
        floor: the lowest clearance the measure can report (a link fully inside an obstacle) [m];
            drawn and labelled, or ``None``.

    Returns:
        ``path`` as a :class:`~pathlib.Path`.
    """
    profiles = sorted({r["profile"] for r in rows})
    with_clearance = all(clearance_key in r for r in rows)
    n_rows = 2 if with_clearance else 1
    with plt.rc_context({"font.size": 11, "legend.fontsize": 10}):
        fig, axes = plt.subplots(
            n_rows,
            len(profiles),
            figsize=(5.2 * len(profiles), 4.2 * n_rows + 1.2),
            squeeze=False,
            sharex=True,
            layout="constrained",
        )
        handles: dict[str, Any] = {}
        for c, prof in enumerate(profiles):
            sel = [r for r in rows if r["profile"] == prof]
            series = sorted({(r["controller"], r.get("null_compliance")) for r in sel}, key=str)
            for k, (ctrl, null) in enumerate(series):
                pts = sorted(
                    (float(r["damping"]), abs(float(r[key])), float(r.get(clearance_key, np.nan)))
                    for r in sel
                    if r["controller"] == ctrl and r.get("null_compliance") == null
                )
                label = ctrl if null is None else f"{ctrl} (null {null:g} rad/(N m))"
                style = dict(color=_COLORS[k % len(_COLORS)], marker="o", ls="-" if null is None else "--")
                (h,) = axes[0, c].plot([p[0] for p in pts], [p[1] * MM for p in pts], **style)
                handles[label] = h
                if with_clearance:
                    axes[1, c].plot([p[0] for p in pts], [p[2] * MM for p in pts], **style)
            ax = axes[0, c]
            ax.set_title(f"{_letter(c)} peak |y_v1|, {prof}")
            ax.set_ylabel("peak |y_v1| towards the obstacles [mm]")
            ax.set_ylim(bottom=0)
            ax.grid(alpha=0.3)
            if with_clearance:
                ax = axes[1, c]
                ax.axhline(0.0, color="k", lw=1.2)
                handles["contact (clearance 0)"] = ax.lines[-1]
                if clearance_at_rest is not None:
                    ax.axhline(clearance_at_rest * MM, color="0.4", ls=":", lw=1.0)
                    handles[f"clearance at rest ({clearance_at_rest * MM:.0f} mm)"] = ax.lines[-1]
                if floor is not None:
                    ax.axhline(floor * MM, color="tab:red", ls=":", lw=1.0)
                    handles[f"floor {floor * MM:.0f} mm: a link fully inside an obstacle"] = ax.lines[-1]
                ax.set_title(f"{_letter(len(profiles) + c)} minimum link-obstacle clearance, {prof}")
                ax.set_ylabel("minimum clearance [mm] (< 0: collision)")
                ax.grid(alpha=0.3)
            axes[-1, c].set_xlabel("damping B_j = b I, b [N m s/rad]")
        fig.legend(list(handles.values()), list(handles), loc="outside lower center", ncol=2, frameon=False)
        if title:
            fig.suptitle(_wrap(title, 45 * len(profiles)), fontsize=13)
        return _save(fig, path)


def plot_clearance(path: str | Path, series: Mapping[str, tuple[np.ndarray, np.ndarray]], *, title: str = "") -> Path:
    """Minimum distance to the obstacles against time [mm], one line per controller.

    Args:
        path: the PNG file to write (its folder is created).
        series: ``{label: (t, d)}``, times [s] and minimum clearances [m].
        title: the figure's title, which should state its point (none if empty); wrapped to fit.

    Returns:
        ``path`` as a :class:`~pathlib.Path`.
    """
    with plt.rc_context({"font.size": 11, "legend.fontsize": 10}):
        fig, ax = plt.subplots(figsize=(8, 5.2), layout="constrained")
        for k, (label, (t, d)) in enumerate(series.items()):
            d = np.asarray(d) * MM
            ax.plot(t, d, color=_COLORS[k % len(_COLORS)], label=f"{label} (min {np.min(d):.1f} mm)")
        ax.axhline(0.0, color="k", lw=1.0, label="contact (clearance 0)")
        ax.set_xlabel("t [s]")
        ax.set_ylabel("minimum clearance [mm] (< 0: collision)")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2, frameon=False)
        if title:
            ax.set_title(_wrap(title, 70))
        return _save(fig, path)


#: where the cross-motion panel draws a ratio below it (the load-aware statics' is round-off, 1e-14)
_CROSS_FLOOR = 1e-4


def plot_held_load(path: str | Path, statics: Mapping[str, Any], *, title: str = "") -> Path:
    """Compliance against a held load: the paper's law and the load-aware law, statics and closed loop.

    Args:
        path: the PNG file.
        statics: :func:`~multipoint_ctrl.apps.paper.held_load.held_load_statics`'s record.
        title: the figure's point.

    Left: the end-point's tangent compliance along y [m/N] against the load [N], log scale, ``C*``
    drawn; the fold of the correction with its set-point at ``q_c`` as a vertical line. Right: the
    virtual point's motion over the end-point's under a small extra force. Lines are the statics,
    markers the closed-loop runs (a cross on those that had not settled).
    """
    paper, aware = statics["paper_law"], statics["load_aware"]
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.4))
    a.plot(paper["load_N"], paper["compliance_y"], "-", color=_COLORS[0], label="paper's law, statics")
    a.plot(aware["load_N"], aware["compliance_y"], "-", color=_COLORS[1], label='load="port", statics')
    b.plot(
        paper["load_N"],
        np.maximum(paper["cross_motion"], _CROSS_FLOOR),
        "-",
        color=_COLORS[0],
        label="paper's law, statics",
    )
    b.plot(
        aware["load_N"],
        np.maximum(aware["cross_motion"], _CROSS_FLOOR),
        "-",
        color=_COLORS[1],
        label='load="port", statics',
    )
    clipped = [x for x, c in zip(aware["load_N"], aware["clipped"], strict=True) if c]
    if clipped:
        a.axvspan(min(clipped), max(clipped), color="0.93", label="K clipped to positive definite")
    for corrected, marker, color, label in (
        (False, "o", _COLORS[0], "paper's law"),
        (True, "s", _COLORS[1], 'load="port"'),
    ):
        rows = [r for r in statics.get("closed_loop") or [] if r["corrected"] == corrected]
        if not rows:
            continue
        x = [r["load_N"] for r in rows]
        a.plot(
            x,
            [r["tangent_compliance_y_m_per_N"] for r in rows],
            marker,
            color=color,
            mfc="none",
            label=f"{label}, Drake",
        )
        b.plot(
            x,
            [max(r["cross_motion_ratio"], _CROSS_FLOOR) for r in rows],
            marker,
            color=color,
            mfc="none",
            label=f"{label}, Drake",
        )
        loose = [r for r in rows if not r["settled"]]
        if loose:
            a.plot(
                [r["load_N"] for r in loose],
                [r["tangent_compliance_y_m_per_N"] for r in loose],
                "kx",
                ms=9,
                label="not settled in 150 s",
            )
    fold = statics["corrected_at_q_c"]["fold_N"]
    if fold is not None:
        a.axvline(fold, color="k", ls=":", lw=1.0, label=f"correction at q_c: fold, {fold:.2f} N")
    a.axhline(statics["c_star_y"], color="k", lw=0.8)
    a.set_yscale("log")
    a.set_xlabel("held end-point load along -y [N]")
    a.set_ylabel("end-point compliance along y [m/N]")
    a.set_title(f"(a) tangent compliance (C* = {statics['c_star_y']:g} m/N)")
    a.legend(fontsize=7)
    b.set_yscale("log")
    b.set_xlabel("held end-point load along -y [N]")
    b.set_ylabel("virtual point's motion / end-point's [1]")
    floor = f"{_CROSS_FLOOR:g}"
    b.set_title(f"(b) cross motion under a small extra force\n(asked 0; below {floor} drawn at {floor})")
    b.legend(fontsize=7)
    if title:
        fig.suptitle(_wrap(title, 140), fontsize=10)
    fig.tight_layout()
    return _save(fig, path)
