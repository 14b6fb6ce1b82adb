"""Matplotlib figures of the experiments' results (plain arrays in, PNG files out).

``plot_response``: the analogue of the paper's Fig. 4 / Fig. 5, controllers side by side on the same
axes: (a) stick-figure snapshots with the obstacles, (b) end-point displacement, (c) virtual
end-point displacement, against time. ``plot_sweep``: peak displacement towards the obstacles over
the damping sweep. ``plot_clearance``: distance to the obstacles against time.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg", force=False)
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = ["plot_response", "plot_sweep", "plot_clearance"]

_ROW_LABELS = {"x": "x [m]", "y": "y [m]", "z": "z [m]", "rx": "rot x [rad]", "ry": "rot y [rad]", "rz": "rot [rad]"}
_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")


def _save(fig: Any, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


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
    """Fig. 4/5 analogue; one column per controller.

    Args:
        path: the PNG file to write (its folder is created).
        runs: ``{label: run}`` with ``run["t"]`` (N,), ``run["chain_xy"]`` (N, k, 2) positions of the
            joints and the tip, ``run["displacements"][name]`` (N, l) and ``run["row_names"][name]``;
            optional ``run["force"]`` (N, 3) applied end-point force [N].
        obstacles: polygons (K, 2) in the plane [m].
        end_name: the name of the end-point in ``run["displacements"]``.
        virtual_name: the name of the virtual end-point in ``run["displacements"]``.
        title: the figure's title (none if empty).
        n_snapshots: how many stick figures row (a) draws per controller.

    Returns:
        ``path`` as a :class:`~pathlib.Path`.
    """
    labels = list(runs)
    fig, axes = plt.subplots(
        3, len(labels), figsize=(5.2 * len(labels), 11), squeeze=False, gridspec_kw={"height_ratios": [1.5, 1, 1]}
    )
    for c, label in enumerate(labels):
        run = runs[label]
        t, chain = np.asarray(run["t"]), np.asarray(run["chain_xy"])
        ax = axes[0, c]
        for poly in obstacles:
            ax.fill(poly[:, 0], poly[:, 1], color="0.55", alpha=0.8, zorder=1)
        idx = np.unique(np.linspace(0, len(t) - 1, n_snapshots).astype(int))
        for j, i in enumerate(idx):
            shade = plt.cm.viridis(j / max(1, len(idx) - 1))
            ax.plot(
                chain[i, :, 0],
                chain[i, :, 1],
                "-o",
                color=shade,
                ms=2.5,
                lw=1.2,
                alpha=0.85,
                zorder=2,
                label=f"t = {t[i]:.2f} s" if j in (0, len(idx) - 1) else None,
            )
        if "virtual_xy" in run:
            vxy = np.asarray(run["virtual_xy"])
            ax.plot(vxy[:, 0], vxy[:, 1], "r-", lw=1.0, zorder=3, label="virtual end-point path")
        ax.plot(0, 0, "ks", ms=6)
        ax.set_aspect("equal")
        ax.set_title(f"(a) {label}")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.legend(fontsize=7, loc="best")
        for r, (name, tag) in enumerate(
            ((end_name, "(b) end-point"), (virtual_name, "(c) virtual end-point")), start=1
        ):
            ax = axes[r, c]
            d = np.asarray(run["displacements"][name])
            for k, row in enumerate(run["row_names"][name]):
                ax.plot(t, d[:, k], color=_COLORS[k % len(_COLORS)], label=_ROW_LABELS.get(row, row))
            ax.axhline(0.0, color="k", lw=0.5)
            ax.set_title(f"{tag} displacement, {label}")
            ax.set_xlabel("t [s]")
            ax.set_ylabel("displacement [m, rad]")
            ax.legend(fontsize=7)
            ax.grid(alpha=0.3)
    for r in range(3):  # same axes for the controllers
        if r == 0:
            xs = [a.get_xlim() for a in axes[0]]
            ys = [a.get_ylim() for a in axes[0]]
            for a in axes[0]:
                a.set_xlim(min(x[0] for x in xs), max(x[1] for x in xs))
                a.set_ylim(min(y[0] for y in ys), max(y[1] for y in ys))
        else:
            ys = [a.get_ylim() for a in axes[r]]
            for a in axes[r]:
                a.set_ylim(min(y[0] for y in ys), max(y[1] for y in ys))
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)


def plot_sweep(
    path: str | Path,
    rows: Sequence[Mapping[str, Any]],
    *,
    key: str = "peak_virtual_y",
    title: str = "",
    threshold: float | None = None,
    threshold_label: str = "clearance at rest",
) -> Path:
    """Peak virtual-point displacement towards the obstacles against damping, per controller.

    One panel per profile, one line per (controller, null compliance).

    Args:
        path: the PNG file to write (its folder is created).
        rows: dicts with "profile", "controller", "damping", "null_compliance" and ``key``.
        key: the row's entry drawn (its absolute value) [m].
        title: the figure's title (none if empty).
        threshold: where to draw a horizontal line [m] (e.g. the clearance), or ``None``.
        threshold_label: the legend entry of that line.

    Returns:
        ``path`` as a :class:`~pathlib.Path`.
    """
    profiles = sorted({r["profile"] for r in rows})
    fig, axes = plt.subplots(1, len(profiles), figsize=(5.5 * len(profiles), 4), squeeze=False)
    for ax, prof in zip(axes[0], profiles, strict=True):
        sel = [r for r in rows if r["profile"] == prof]
        series = sorted({(r["controller"], r.get("null_compliance")) for r in sel}, key=str)
        for k, (ctrl, null) in enumerate(series):
            pts = sorted(
                (r["damping"], abs(r[key])) for r in sel if r["controller"] == ctrl and r.get("null_compliance") == null
            )
            label = ctrl if null is None else f"{ctrl} (null {null:g})"
            ax.plot([p[0] for p in pts], [p[1] for p in pts], "-o", color=_COLORS[k % len(_COLORS)], label=label)
        if threshold is not None:
            ax.axhline(threshold, color="k", ls="--", lw=0.8, label=threshold_label)
        ax.set_xlabel("damping B_j [N m s/rad]")
        ax.set_ylabel("peak |y_v1| [m]")
        ax.set_yscale("log")
        ax.set_title(f"{prof}")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)


def plot_clearance(path: str | Path, series: Mapping[str, tuple[np.ndarray, np.ndarray]], *, title: str = "") -> Path:
    """Minimum distance to the obstacles against time, one line per controller.

    Args:
        path: the PNG file to write (its folder is created).
        series: ``{label: (t, d)}``, times [s] and minimum clearances [m].
        title: the axes' title (none if empty).

    Returns:
        ``path`` as a :class:`~pathlib.Path`.
    """
    fig, ax = plt.subplots(figsize=(7, 4))
    for k, (label, (t, d)) in enumerate(series.items()):
        ax.plot(t, d, color=_COLORS[k % len(_COLORS)], label=f"{label} (min {np.min(d) * 1e3:.1f} mm)")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("minimum clearance [m]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    if title:
        ax.set_title(title)
    fig.tight_layout()
    return _save(fig, path)
