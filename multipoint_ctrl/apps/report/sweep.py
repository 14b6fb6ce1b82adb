"""What a sweep says: its statistics by case, condition, force and gap, the answer, figures and report page.

:func:`analyse` turns a sweep's records (:func:`multipoint_ctrl.apps.sweep.run.read_records`)
into plain numbers and one paragraph, the answer: where multi-point control moves the virtual
point less than the active-stiffness baseline, and where it does not. :func:`write_outputs` writes
the figures, ``summary.json``, ``worse_than_baseline.csv`` (every scenario where multi-point
control is worse) and ``report.html``.

The report scales down to small sweeps: a group is judged only with at least
:data:`MIN_GROUP_RUNS` valid runs (the fewest for which the 95 % Wilson interval of a share is at
most :data:`CI_HALF_WIDTH` either side, whatever the share), a figure with nothing to draw is left
out (and said so), a table without rows is left out, and count axes carry whole numbers only.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..sweep.run import DATASET
from .page import Figure, Report, Table, render_report

__all__ = [
    "BINS",
    "analyse",
    "worse_than_baseline",
    "write_outputs",
    "FILES",
    "share_interval",
    "MIN_GROUP_RUNS",
    "CI_HALF_WIDTH",
    "CONFIDENCE",
]

#: the files :func:`write_outputs` writes into the sweep's folder
FILES = {
    "report": "report.html",
    "summary": "summary.json",
    "worse": "worse_than_baseline.csv",
    "fig_ratio": "ratio_distribution.png",
    "fig_against": "ratio_against.png",
    "fig_failures": "failure_cases.png",
}

Rec = Mapping[str, Any]

#: ``{name: (column, [(label, test)])}``: the groups the statistics are broken down by
BINS: dict[str, tuple[str, list[tuple[str, Callable[[float], bool]]]]] = {
    "cond(J)": (
        "cond_J",
        [
            ("< 30", lambda x: x < 30),
            ("30-100", lambda x: 30 <= x < 100),
            ("100-1000", lambda x: 100 <= x < 1000),
            (">= 1000 (near singular)", lambda x: 1000 <= x < math.inf),
            ("singular", lambda x: x == math.inf),
        ],
    ),
    "force [N]": (
        "force_magnitude",
        [("< 5", lambda x: x < 5), ("5-15", lambda x: 5 <= x < 15), (">= 15", lambda x: x >= 15)],
    ),
    "gap [mm]": (
        "gap",
        [("< 50", lambda x: x < 0.05), ("50-90", lambda x: 0.05 <= x < 0.09), (">= 90", lambda x: x >= 0.09)],
    ),
}
CASES = ("square", "under-constrained", "over-constrained", "singular")

#: the confidence level of the intervals of a share
CONFIDENCE = 0.95
#: the widest half-width of a share's interval a group may have to be judged
CI_HALF_WIDTH = 0.15


def share_interval(k: int, n: int) -> tuple[float, float]:
    """The 95 % Wilson score interval of a share of ``k`` runs in ``n`` (scipy's ``binomtest``).

    Args:
        k: the runs that count (e.g. with the ratio below 1).
        n: the runs, at least 1.

    Returns:
        ``(low, high)``, shares in [0, 1].
    """
    from scipy.stats import binomtest

    ci = binomtest(int(k), int(n)).proportion_ci(confidence_level=CONFIDENCE, method="wilson")
    return float(ci.low), float(ci.high)


def _min_group_runs(half_width: float) -> int:
    """The fewest runs for which every share's interval (the widest, near 1/2) is at most ``half_width`` each side."""
    n = 1
    while max(hi - lo for lo, hi in (share_interval(k, n) for k in range(n + 1))) > 2 * half_width:
        n += 1
    return n


#: the fewest valid runs a group needs to be judged (39: then any share's 95 % interval is within +-15 points)
MIN_GROUP_RUNS = _min_group_runs(CI_HALF_WIDTH)


def _valid(r: Rec) -> bool:
    return bool(r["status"] == "ok" and r["mp_finite"] and r["as_finite"] and r["ratio_v1"] is not None)


def _stats(rows: Sequence[Rec]) -> dict[str, Any]:
    ratio = np.array([r["ratio_v1"] for r in rows], dtype=float)
    ratio = ratio[np.isfinite(ratio)]
    n = len(rows)
    return {
        "n": n,
        "median_ratio_v1": float(np.median(ratio)) if ratio.size else None,
        "share_ratio_below_1": float(np.mean(ratio < 1)) if ratio.size else None,
        "ci_ratio_below_1": list(share_interval(int(np.sum(ratio < 1)), ratio.size)) if ratio.size else None,
        "share_ratio_below_0.5": float(np.mean(ratio < 0.5)) if ratio.size else None,
        "median_ratio_end": float(np.nanmedian([r["ratio_end"] for r in rows])) if n else None,
        "mp_collided": int(sum(bool(r["mp_collided"]) for r in rows)),
        "as_collided": int(sum(bool(r["as_collided"]) for r in rows)),
        "mp_only_collided": int(sum(bool(r["mp_collided"]) and not r["as_collided"] for r in rows)),
        "mp_fallbacks": int(sum((r["mp_fallback_count"] or 0) > 0 for r in rows)),
        "mp_saturations": int(sum((r["mp_saturation_count"] or 0) > 0 for r in rows)),
    }


def worse_than_baseline(records: Sequence[Rec]) -> list[tuple[Rec, str]]:
    """The runs where multi-point control is worse than the baseline, and why.

    Worse: the virtual point moved more (peak ratio above 1), or the arm hit an obstacle under
    multi-point control and not under the baseline, or the multi-point run diverged.

    Returns:
        ``(record, reason)`` pairs, the largest ratio first.
    """
    out = []
    for r in records:
        if r["status"] != "ok":
            continue
        why = []
        if not r["mp_finite"] and r["as_finite"]:
            why.append("multi-point run diverged")
        if r["ratio_v1"] is not None and r["ratio_v1"] > 1:
            why.append(f"virtual point moved {r['ratio_v1']:.2f}x the baseline's")
        if r["mp_collided"] and not r["as_collided"]:
            why.append("collided, the baseline did not")
        if why:
            out.append((r, "; ".join(why)))
    return sorted(out, key=lambda x: -(x[0]["ratio_v1"] or 0.0))


def analyse(records: Sequence[Rec]) -> dict[str, Any]:
    """Statistics of a sweep and its answer in one paragraph.

    Args:
        records: the sweep's records.

    Returns:
        A JSON-serialisable dict: counts, overall statistics, the breakdowns by constraint case,
        disturbance point, gains, profile and the :data:`BINS`, and "answer".
    """
    ok = [r for r in records if _valid(r)]
    errors = [r for r in records if r["status"] != "ok"]
    diverged = [r for r in records if r["status"] == "ok" and not (r["mp_finite"] and r["as_finite"])]
    groups: dict[str, dict[str, Any]] = {"case": {c: _stats([r for r in ok if r["mp_case"] == c]) for c in CASES}}
    for col in ("disturbance_point", "gains", "profile", "arm"):
        values = sorted({str(r[col]) for r in ok})
        groups[col] = {v: _stats([r for r in ok if str(r[col]) == v]) for v in values}
    for name, (col, bins) in BINS.items():
        groups[name] = {label: _stats([r for r in ok if test(float(r[col]))]) for label, test in bins}
    overall = _stats(ok)
    worse = worse_than_baseline(records)
    out = {
        "runs": len(records),
        "valid": len(ok),
        "errors": len(errors),
        "diverged": len(diverged),
        "overall": overall,
        "groups": groups,
        "worse_than_baseline": len(worse),
    }
    out["answer"] = _answer(out)
    return out


#: the breakdowns the answer judges, in its order
JUDGED = ("case", "cond(J)", "force [N]", "gap [mm]", "disturbance_point", "gains")


def _pct(x: float | None) -> str:
    return "n/a" if x is None else f"{100 * x:.0f} %"


def _interval(ci: Sequence[float] | None) -> str:
    return "n/a" if ci is None else f"{CONFIDENCE * 100:.0f} % interval {100 * ci[0]:.0f}-{100 * ci[1]:.0f} %"


def _answer(a: Mapping[str, Any]) -> str:
    o = a["overall"]
    if not a["valid"]:
        return f"No valid run among {a['runs']} ({a['errors']} errors): the sweep gives no answer."
    holds: list[str] = []
    fails: list[str] = []
    small: list[int] = []
    for gname in JUDGED:
        for label, s in a["groups"][gname].items():
            if s["share_ratio_below_1"] is None:
                continue
            if s["n"] < MIN_GROUP_RUNS:
                small.append(s["n"])
                continue
            item = f"{gname} {label} ({_pct(s['share_ratio_below_1'])} of {s['n']})"
            (holds if s["share_ratio_below_1"] >= 0.9 else fails if s["share_ratio_below_1"] < 0.75 else []).append(
                item
            )
    text = (
        f"Over {a['valid']} valid runs (of {a['runs']}; {a['errors']} errors, {a['diverged']} diverged), "
        f"multi-point control moved the virtual point less than the active-stiffness baseline in "
        f"{_pct(o['share_ratio_below_1'])} of the runs ({_interval(o['ci_ratio_below_1'])}), with a median peak "
        f"ratio of {o['median_ratio_v1']:.2f} (below 0.5 in {_pct(o['share_ratio_below_0.5'])}); the end-point "
        f"moved {o['median_ratio_end']:.2f}x the baseline's (median). "
    )
    rule = (
        f"a group is judged with at least {MIN_GROUP_RUNS} valid runs, the fewest for which the "
        f"{CONFIDENCE * 100:.0f} % Wilson interval of its share is at most {CI_HALF_WIDTH * 100:.0f} points either side"
    )
    if not holds and not fails and small:
        text += (
            f"The sample is too small to conclude per group: {rule}, and the largest group here has "
            f"{max(small)} (run more scenarios with --n). "
        )
    else:
        text += (
            "The paper's claim holds (ratio below 1 in at least 90 % of the runs) for "
            + ("; ".join(holds) if holds else "no group")
            + ". It does not hold reliably (below 1 in fewer than 75 %) for "
            + ("; ".join(fails) if fails else "no group")
            + ". "
        )
        if small:
            text += f"{len(small)} groups with fewer runs are not judged ({rule}). "
    text += (
        f"Multi-point control hit an obstacle in {o['mp_collided']} runs, the baseline in {o['as_collided']}; "
        f"in {o['mp_only_collided']} only multi-point control did. "
        + (
            f"{a['worse_than_baseline']} scenarios where multi-point control is worse are listed in {FILES['worse']}."
            if a["worse_than_baseline"]
            else "In no scenario is multi-point control worse."
        )
    )
    return text


# ---------------------------------------------------------------------------------- outputs
def _failure_kinds() -> list[tuple[str, Callable[[Rec], bool]]]:
    return [
        ("ratio > 1", lambda r: _valid(r) and r["ratio_v1"] > 1),
        ("only multi-point collided", lambda r: bool(r["mp_collided"]) and not r["as_collided"]),
        ("fallbacks", lambda r: (r["mp_fallback_count"] or 0) > 0),
        ("saturations", lambda r: (r["mp_saturation_count"] or 0) > 0),
        ("diverged", lambda r: r["status"] == "ok" and not r["mp_finite"]),
    ]


def _figures(out: Path, records: Sequence[Rec]) -> tuple[dict[str, Path], list[str]]:
    """The figures that have something to draw, and a sentence for each one left out."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    ok = [r for r in records if _valid(r)]
    positive = [r for r in ok if r["ratio_v1"] > 0]
    colours = dict(zip(CASES, ("tab:blue", "tab:green", "tab:orange", "tab:red"), strict=True))
    paths: dict[str, Path] = {}
    left_out: list[str] = []

    if positive:
        fig, ax = plt.subplots(figsize=(8, 4.5))
        cases = [c for c in CASES if any(r["mp_case"] == c for r in positive)]
        data = [[np.log10(r["ratio_v1"]) for r in positive if r["mp_case"] == c] for c in cases]
        bins = int(np.clip(len(positive) // 3, 5, 40))  # about three runs a bin in a small sweep
        ax.hist(data, bins=bins, stacked=True, color=[colours[c] for c in cases], label=cases)
        ax.axvline(0.0, color="k", lw=1)
        ax.yaxis.set_major_locator(MaxNLocator(integer=True))  # counts of runs
        ax.set_xlabel("log10(peak virtual-point motion, multi-point / baseline)")
        ax.set_ylabel("runs")
        ax.set_title(
            f"Virtual-point ratio of {len(positive)} runs: left of the line, multi-point control moves it less"
        )
        ax.legend(title="multi-point case")
        fig.tight_layout()
        paths["fig_ratio"] = out / FILES["fig_ratio"]
        fig.savefig(paths["fig_ratio"], dpi=110)
        plt.close(fig)

        fig, axes = plt.subplots(1, 3, figsize=(14, 4.5), sharey=True)
        against = (
            ("cond_J", "cond(J) at q_c (singular drawn at 1e6)", 1.0, True),
            ("force_magnitude", "force [N]", 1.0, False),
            ("gap", "gap [mm]", 1e3, False),
        )
        for ax, (col, label, scale, xlog) in zip(axes, against, strict=True):
            for c in cases:
                rows = [r for r in positive if r["mp_case"] == c]
                x = np.array([min(float(r[col]), 1e6) for r in rows]) * scale
                y = np.array([r["ratio_v1"] for r in rows])
                hit = np.array([bool(r["mp_collided"]) for r in rows], dtype=bool)
                ax.scatter(x[~hit], y[~hit], s=10, color=colours[c], alpha=0.6, label=c)
                ax.scatter(x[hit], y[hit], s=30, color=colours[c], marker="x")
            ax.axhline(1.0, color="k", lw=1)
            ax.set_yscale("log")
            if xlog:
                ax.set_xscale("log")
            ax.set_xlabel(label)
        axes[0].set_ylabel("peak virtual-point ratio, multi-point / baseline")
        axes[0].legend(title="case (x: multi-point collided)", fontsize=8)
        fig.suptitle("The virtual-point ratio against cond(J), force and gap")
        fig.tight_layout()
        paths["fig_against"] = out / FILES["fig_against"]
        fig.savefig(paths["fig_against"], dpi=110)
        plt.close(fig)
    else:
        left_out.append("No figure of the ratio: no valid run has one.")

    kinds = _failure_kinds()
    counts = {
        c: [sum(map(k, [r for r in records if r["status"] == "ok" and r["mp_case"] == c])) for _, k in kinds]
        for c in CASES
    }
    errors = sum(r["status"] != "ok" for r in records)
    drawn = {c: n for c, n in counts.items() if any(n)}
    if drawn:
        fig, ax = plt.subplots(figsize=(9, 4.5))
        width = 0.8 / len(drawn)
        for i, (c, n) in enumerate(drawn.items()):
            ax.bar(np.arange(len(kinds)) + i * width, n, width, color=colours[c], label=c)
        ax.set_xticks(np.arange(len(kinds)) + 0.4 - width / 2, [k for k, _ in kinds])
        ax.yaxis.set_major_locator(MaxNLocator(integer=True))  # counts of runs
        ax.set_ylabel("runs")
        ax.set_title(f"Failure cases by multi-point case ({errors} runs raised)")
        ax.legend()
        fig.tight_layout()
        paths["fig_failures"] = out / FILES["fig_failures"]
        fig.savefig(paths["fig_failures"], dpi=110)
        plt.close(fig)
    else:
        ran = sum(r["status"] == "ok" for r in records)
        left_out.append(
            f"No figure of failure cases: none among the {ran} runs that finished (no ratio above 1, no collision "
            f"of multi-point control alone, no fallback, saturation or divergence); {errors} runs raised."
        )
    return paths, left_out


def _group_table(tid: str, caption: str, groups: Mapping[str, Mapping[str, Any]]) -> Table | None:
    """The table of a breakdown: one row per group with runs; None where no group has any."""
    rows = []
    for label, s in groups.items():
        if not s["n"]:
            continue
        ci = _interval(s["ci_ratio_below_1"]).removeprefix(f"{CONFIDENCE * 100:.0f} % interval ")
        judged = "yes" if s["n"] >= MIN_GROUP_RUNS else f"no: fewer than {MIN_GROUP_RUNS} runs"
        rows.append(
            [label, str(s["n"]), f"{s['median_ratio_v1']:.3f}", _pct(s["share_ratio_below_1"]),
             _pct(s["share_ratio_below_0.5"]), f"{s['median_ratio_end']:.3f}", str(s["mp_collided"]),
             str(s["as_collided"]), str(s["mp_fallbacks"]), ci, judged]
        )  # fmt: skip
    if not rows:
        return None
    headers = [caption.split(" by ")[-1], "runs", "median ratio v1", "ratio < 1", "ratio < 0.5"]
    headers += ["median ratio end", "multi-point collided", "baseline collided", "runs with fallbacks"]
    headers += [f"ratio < 1: {CONFIDENCE * 100:.0f} % interval", "judged"]
    note = (
        f"ratio: peak translational motion, multi-point / baseline; interval: Wilson's; a group is judged with at "
        f"least {MIN_GROUP_RUNS} runs (its interval then at most {CI_HALF_WIDTH * 100:.0f} points either side)"
    )
    return Table(tid, caption, headers, rows, note=note)


def write_outputs(
    out: str | Path, records: Sequence[Rec], *, command: str, elapsed: float | None = None, space: str = ""
) -> dict[str, Path]:
    """Write the figures, ``summary.json``, ``worse_than_baseline.csv`` and ``report.html`` of a sweep.

    Args:
        out: the sweep's folder.
        records: its records.
        command: the command that made it.
        elapsed: how long the sweep's runs took [s], if known.
        space: the scenario space's name.

    Returns:
        ``{what: path}`` (keys of :data:`FILES`): every file written. A figure with nothing to draw
        is not written (the page says why), and one left from an earlier run in ``out`` is removed.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    a = analyse(records)
    a["elapsed_s"] = elapsed
    a["space"] = space
    paths, left_out = _figures(out, records)
    for key in ("fig_ratio", "fig_against", "fig_failures"):
        if key not in paths:
            (out / FILES[key]).unlink(missing_ok=True)
    worse = worse_than_baseline(records)
    cols = ["id", "arm", "mp_case", "cond_J", "force_magnitude", "gap", "disturbance_point", "profile", "gains"]
    cols += ["ratio_v1", "ratio_end", "mp_collided", "as_collided"]
    paths["worse"] = out / FILES["worse"]
    with paths["worse"].open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow([*cols, "why"])
        for r, why in worse:
            w.writerow([*(r[c] for c in cols), why])
    paths["summary"] = out / FILES["summary"]
    paths["summary"].write_text(json.dumps(a, indent=2, allow_nan=True))
    g = a["groups"]
    tables = [
        _group_table("by-case", "Virtual-point ratio by case", g["case"]),
        _group_table("by-arm", "Virtual-point ratio by arm", g["arm"]) if len(g["arm"]) > 1 else None,
        _group_table("by-cond", "Virtual-point ratio by cond(J)", g["cond(J)"]),
        _group_table("by-force", "Virtual-point ratio by force [N]", g["force [N]"]),
        _group_table("by-gap", "Virtual-point ratio by gap [mm]", g["gap [mm]"]),
        _group_table("by-point", "Virtual-point ratio by disturbance_point", g["disturbance_point"]),
        _group_table("by-gains", "Virtual-point ratio by gains", g["gains"]),
    ]
    if worse:
        tables.append(
            Table(
                "worse",
                f"Scenarios where multi-point control is worse ({len(worse)}; the 20 largest ratios)",
                ["id", "arm", "case", "cond(J)", "force [N]", "gap [mm]", "ratio v1", "why"],
                [
                    [
                        r["id"],
                        r["arm"],
                        r["mp_case"],
                        f"{r['cond_J']:.3g}",
                        f"{r['force_magnitude']:.1f}",
                        f"{r['gap'] * 1e3:.0f}",
                        f"{r['ratio_v1']:.2f}" if r["ratio_v1"] is not None else "",
                        why,
                    ]
                    for r, why in worse[:20]
                ],  # fmt: skip
            )
        )
    captions = {
        "fig_ratio": ("ratio", "Distribution of the peak virtual-point ratio, stacked by case."),
        "fig_against": ("against", "The ratio against cond(J), force and gap; x: multi-point collided."),
        "fig_failures": ("failures", "Failure cases by the multi-point controller's constraint case."),
    }
    figs = [Figure(fid, paths[key], caption) for key, (fid, caption) in captions.items() if key in paths]
    if not a["valid"]:
        left_out.append("No table by group: no valid run.")
    notes = [
        "The obstacles take no part in the dynamics (no contact), as in the paper: a collision is "
        "where the arm would have hit.",
        f"Every scenario where multi-point control is worse is in {FILES['worse']}"
        + ("." if worse else f": none among these {a['runs']} runs."),
        *left_out,
    ]
    took = f"; the runs took {elapsed:.0f} s" if elapsed else ""
    report = Report(
        title=f"Sweep of multi-point compliance control against active stiffness ({space or 'scenarios'})",
        summary=a["answer"],
        command=command,
        setup=[
            ("scenario space", space),
            ("runs", f"{a['runs']} ({a['valid']} valid, {a['errors']} errors, {a['diverged']} diverged){took}"),
            (
                "each run",
                "simulate of multi-point control (every point) and of the active-stiffness baseline (the "
                "end-point alone, the same null-space compliance and damping) on the same scenario, no contact",
            ),
            (
                "drawn per scenario",
                "q_c in the joint limits (cond(J) recorded), virtual points (link, offset, rows, compliance, "
                "weight), obstacles at a gap around v1, the disturbance (point, direction, magnitude, pulse "
                "or step), damping, gains and period",
            ),
            ("ratio", "peak translational motion of the point, multi-point / baseline (below 1: multi-point better)"),
            ("collided", "Coal clearance of a moving link below 0 during the run, with a positive clearance at rest"),
        ],
        tables=[t for t in tables if t is not None],
        figures=figs,
        notes=notes,
        files=[*sorted(p.name for p in paths.values()), FILES["report"], f"{DATASET}/"],
    )
    paths["report"] = render_report(report, out / FILES["report"])
    return paths
