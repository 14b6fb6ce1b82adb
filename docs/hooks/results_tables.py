"""An mkdocs hook: the tables of measured figures, rendered from benchmarks/results/*.json when the site is built.

A page asks for a table with a line ``<!-- results-table: NAME -->``; the hook puts in its place the
table that ``TABLES[NAME]`` makes from the JSON its benchmark wrote, followed by the command and the
date of that run. A name without a renderer, or a JSON file that is missing, fails the build.
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "benchmarks" / "results"
MARKER = re.compile(r"^<!-- results-table: ([\w-]+) -->$", re.M)


@dataclass(frozen=True)
class Table:
    """A rendered table: its header, its rows (cells as text) and the benchmark result it came from."""

    header: list[str]
    rows: list[list[str]]
    source: str  # file name in benchmarks/results/
    command: str  # the command that wrote it

    def markdown(self, date: str) -> str:
        """The table in Markdown, with a line naming its source."""
        lines = ["| " + " | ".join(self.header) + " |", "|" + "---|" * len(self.header)]
        lines += ["| " + " | ".join(row) + " |" for row in self.rows]
        when = f", {date}" if date else ""
        lines += ["", f"*Rendered from `benchmarks/results/{self.source}`, written by `{self.command}`{when}.*"]
        return "\n".join(lines)


def load(name: str) -> dict[str, Any]:
    """The JSON a benchmark wrote into benchmarks/results/."""
    return json.loads((RESULTS / name).read_text())


def times(x: float) -> str:
    """A ratio, as the pages print it."""
    return f"{x:.2f} ×"


def percent(x: float, digits: int = 1) -> str:
    """A fraction as a percentage."""
    return f"{100 * x:.{digits}f} %"


def solver() -> Table:
    """bench_solver: the solver's time against one numpy SVD of the same J."""
    d = load("bench_solver.json")
    rows = [
        ("`solve_joint_compliance`, validation included", "solve_joint_compliance"),
        ("the same on a prepared `Problem`", "solve (prepared problem)"),
        ("`MultiPointCompliance.solve(q)`, kinematics included", "MultiPointCompliance.solve(q)"),
        ("eq. (14)-(16) transcribed literally with `np.linalg.pinv`", "literal eq. 14-16 (pinv)"),
        ("`scipy.optimize` (BFGS) of eq. (11)", "scipy.optimize eq. 11"),
    ]
    cases = d["cases"]
    header = ["time against one `numpy.linalg.svd`"] + [c["label"] for c in cases]
    body = [[label] + [times(c["timing"]["ratio_to_numpy svd"][key]) for c in cases] for label, key in rows]
    return Table(header, body, "bench_solver.json", d["command"])


def controller() -> Table:
    """bench_controller: the Drake controller against Drake's C++ JointStiffnessController (JSC)."""
    d = load("bench_controller.json")
    arms = d["output"]
    loops = {c["label"]: c for c in d["closed_loop"]}
    header = ["against JSC"] + [a["label"] for a in arms]

    def output(key: str) -> list[str]:
        return [
            times(a["net_ratio_to_JointStiffnessController"][key])
            if key in a["net_ratio_to_JointStiffnessController"]
            else ""
            for a in arms
        ]

    def tank(key: str) -> list[str]:
        return [times(a["tank_and_limits_over_plain_tick"][key]) for a in arms]

    def loop(key: str) -> list[str]:
        return [times(loops[a["label"]]["speed_ratio"][key]) if a["label"] in loops else "" for a in arms]

    body = [
        ['`actuation` output, `gains="desired"` at a fixed set-point (the default)', *output("multi-point (desired)")],
        [
            'the same, `gains="measured"` (Jacobian, certified solve, `K_j(q)` every state)',
            *output("multi-point (measured)"),
        ],
        [
            'the same, `gains="measured"`, `damping_ratio=1` (`eigh` every state)',
            *output("multi-point (measured, damping_ratio 1)"),
        ],
        ['`gains="fixed"`', *output("multi-point (fixed gains)")],
        ['sampled 1 kHz tick with the tank and limits, against the plain tick, `"desired"`', *tank("desired")],
        ['the same, `"measured"`', *tank("measured")],
        [
            '2 s closed loop with 5 ms logging and a pulse, `"desired"`: speed against JSC',
            *loop("multi-point (desired)"),
        ],
        ['the same, `"measured"`', *loop("multi-point (measured)")],
    ]
    bare = d["bare_closed_loop"]
    body.append(
        ["**bare** 2 s closed loop (0.05 rad off `q_c`, no logging): speed against JSC, paired runs"]
        + [times(bare["speed_ratio_of_pairs"]) if a["label"] == bare["label"] else "" for a in arms]
    )
    return Table(header, body, "bench_controller.json", d["command"])


def sampling() -> Table:
    """bench_sampling: the sampled controller's deviation from the continuous one, by period."""
    d = load("bench_sampling.json")
    periods = [r["period_s"] for r in d["arms"][0]["rows"]]
    header = ["period"] + [f"{p * 1e3:g} ms" for p in periods]
    body = []
    for arm in d["arms"]:
        by_period = {r["period_s"]: r for r in arm["rows"]}
        cells = [percent(by_period[p]["relative_deviation"]) if by_period[p]["stable"] else "unstable" for p in periods]
        body.append([arm["label"], *cells])
    return Table(header, body, "bench_sampling.json", d["command"])


def realtime() -> Table:
    """bench_realtime: the Panda node's tick, as fractions of its 1 ms period."""
    d = load("bench_realtime.json")
    header = ["gains", "garbage collector", "median", "p99", "p99.9", "max", "ticks over 1 ms"]
    body = []
    for run in d["runs"]:
        f = run["fraction_of_period"]
        body.append(
            [
                f'`"{run["gains"]}"`',
                run["gc"],
                *(percent(f[k]) for k in ("median", "p99", "p99.9")),
                percent(f["max"], 0),
                str(run["over_budget"]),
            ]
        )
    return Table(header, body, "bench_realtime.json", d["command"])


def franka() -> Table:
    """bench_franka: the FR3 node's tick, offline and against franka-sim."""
    d = load("bench_franka.json")
    header = ["where", "what is timed", "p50", "p99", "p99.9", "max", "ticks over 1 ms"]
    body = []
    for run in d["runs"]:
        parts = (
            [("tick", run)]
            if "us" in run
            else [("tick", run["compute"]), ("tick + `writeOnce`", run["compute_and_write"])]
        )
        for what, r in parts:
            us = r["us"]
            body.append(
                [
                    f"{run['where']} (gc {run['gc']})",
                    what,
                    *(f"{us[k]:.0f} µs" for k in ("p50", "p99", "p99.9", "max")),
                    str(r["over_budget"]),
                ]
            )
    return Table(header, body, "bench_franka.json", d["command"])


def sweep() -> Table:
    """bench_sweep: the sweep runner on Dask against bare runs in one process."""
    d = load("bench_sweep.json")
    slices = ", ".join(f"{c['overhead'] * 100:+.1f} %" for c in d["chunks"])
    body = [
        ["`run_scenario` one after the other, in one process", f"{d['bare_runs_per_min']:.1f} runs/min"],
        ["Dask, 1 worker process", f"{d['dask_1']['runs_per_min']:.1f} runs/min"],
        ["Dask, 2 worker processes", f"{d['dask_2']['runs_per_min']:.1f} runs/min"],
        ["speedup, 2 workers over 1", f"**{times(d['speedup_2_over_1'])}**"],
        ["Dask's overhead per run, 1 worker against one process", f"**{d['dask_overhead_per_run'] * 100:+.1f} %**"],
        ["the same, slice by slice", slices],
        [
            "resident memory of the bare process, before and after its runs",
            " → ".join(f"{m:.0f} MiB" for m in d["bare_rss_MiB"]),
        ],
        [
            "resident memory per worker after its sweep, 1 worker",
            ", ".join(f"{m:.0f} MiB" for m in d["dask_1"]["worker_rss_MiB"]),
        ],
        ["the same, 2 workers", ", ".join(f"{m:.0f} MiB" for m in d["dask_2"]["worker_rss_MiB"])],
        ["pydrake's `MonteCarloSimulation`, one loop at a time", f"{d['montecarlo_runs_per_min']:.0f} loops/min"],
        ["the same loops on 2 Dask workers", f"{d['montecarlo_dask_2_runs_per_min']:.0f} loops/min"],
    ]
    header = ["", f"{d['n']} {d['space']} runs of {d['duration_s']:g} s"]
    return Table(
        header, body, "bench_sweep.json", d.get("command", "python benchmarks/bench_sweep.py --update-results")
    )


def continuity() -> Table:
    """bench_continuity: the largest per-step change of K_j through a singular configuration."""
    d = load("bench_continuity.json")
    body = []
    for t in d["trajectories"].values():
        steps = t["max_step"]
        body.append([t["label"], *(f"{steps[k][0]:.1f} → {steps[k][-1]:.1f}" for k in ("exact", "continuous"))])
    header = ["trajectory: largest ‖ΔK‖_F [N m/rad] per step, coarsest → finest step", "exact", "continuous"]
    return Table(header, body, "bench_continuity.json", d.get("command", "python benchmarks/bench_continuity.py"))


def _length(x: list[float]) -> str:
    """A displacement's length, in mm or m."""
    n = sum(c * c for c in x) ** 0.5
    return f"{n:.2f} m" if n >= 1.0 else f"{1000 * n:.0f} mm"


def load_paper() -> Table:
    """bench_load: the paper arm's tangent compliance under a held end-point load, with and without the correction."""
    d = load("bench_load.json")
    paper = {r["load_N"]: r for r in d["paper_arm"] if not r["corrected"]}
    port = {r["load_N"]: r for r in d["paper_arm"] if r["corrected"]}
    estimated = {r["load_N"]: r for r in d["estimated"]}
    header = [
        "load",
        "paper's law: compliance [m/N]",
        "cross",
        "settled",
        "end-point under `F`",
        '`"port"`: compliance [m/N]',
        "cross",
        '`"estimated"`: secant [m/N]',
        "virtual point",
    ]
    body = []
    for f in sorted(paper):
        a, b = paper[f], port[f]
        row = [
            f"{f:g} N",
            f"{a['tangent_compliance_y_m_per_N']:.4f} ({percent(a['error_vs_c_star'])})",
            percent(a["cross_motion_ratio"]),
            "yes" if a["settled"] else "no",
            _length(a["end_displacement_under_F_m"]),
            f"{b['tangent_compliance_y_m_per_N']:.5f} ({percent(b['error_vs_c_star'])})",
            percent(b["cross_motion_ratio"]),
        ]
        e = estimated.get(f)
        row += [f"{e['secant_compliance_y_m_per_N']:.5f}", f"{1000 * e['v1_motion_m']:.2f} mm"] if e else ["", ""]
        body.append(row)
    return Table(header, body, "bench_load.json", d["command"])


PORT, PAPER = '`load="port"`', "paper's law"


def load_panda() -> Table:
    """bench_load: the Panda's hand compliance under a held hand load, with and without the correction."""
    d = load("bench_load.json")
    header = ["Panda", "hand compliance along z [m/N]", "against C*", "cross motion (x, y over z)"]
    body = [
        [
            f"{PORT if r['corrected'] else PAPER}, {r['load_N']:g} N",
            f"{r['tangent_compliance_z_m_per_N']:.6f}",
            percent(r["error_vs_c_star"], 2),
            percent(r["cross_motion_ratio"], 2),
        ]
        for r in d["panda"]
    ]
    return Table(header, body, "bench_load.json", d["command"])


def mm(x: float) -> str:
    """A length in metres, printed in millimetres."""
    return f"{1000 * x:.1f}"


def contact() -> Table:
    """contact_scene: contacts pressed into the links in Drake, located from the joint torques, scored against Drake."""
    d = load("contact_scene.json")
    arms = [d["arms"][a]["summary"] for a in d["settings"]["arms"]]

    def row(label: str, cell: Callable[[dict[str, Any]], str], target: str = "") -> list[str]:
        return [label, *(cell(s) for s in arms), target]

    body = [
        row("trials / kept (the plate on the chosen link alone)", lambda s: f"{s['trials']} / {s['kept']}"),
        row("located (the last estimate)", lambda s: f"{s['located']} ({percent(s['located_share'], 0)})"),
        row("localization error, median [mm]", lambda s: f"{1000 * s['error_median_m']:.1f}", "≤ 20"),
        row("localization error, p90 [mm]", lambda s: f"{1000 * s['error_p90_m']:.1f}", "≤ 50"),
        row(
            "the compliance point standing at the end: trials, error median / p90 / max [mm]",
            lambda s: (
                f"{s['point_stood']}: {mm(s['point_error_median_m'])} / {mm(s['point_error_p90_m'])} / "
                f"{mm(s['point_error_max_m'])}"
            ),
        ),
        row(
            "detection delay (a contact said) from 1 N, trials / median / p90 / max [ms]",
            lambda s: (
                f"{s['detected']} / {s['detect_delay_median_ms']:.0f} / {s['detect_delay_p90_ms']:.0f} / "
                f"{s['detect_delay_max_ms']:.0f}"
            ),
            "≤ 20",
        ),
        row(
            "localization delay (located) from 1 N, median / p90 / max [ms]",
            lambda s: f"{s['delay_median_ms']:.0f} / {s['delay_p90_ms']:.0f} / {s['delay_max_ms']:.0f}",
            "≤ 20",
        ),
        row(
            "localization delay from 5 N, median / p90 [ms]",
            lambda s: f"{s['delay_5N_median_ms']:.0f} / {s['delay_5N_p90_ms']:.0f}",
        ),
        row(
            "normal force within 15 % of the compliance's (trials where the point stood)",
            lambda s: f"{s['force_within_15pct']} of {s['force_scored']} (median ratio {s['force_ratio_median']:.3f})",
            "within 15 %",
        ),
        row(
            "the same, over the contacts at one point that do not slide",
            lambda s: f"{s['force_single_within_15pct']} of {s['force_single_scored']}",
            "within 15 %",
        ),
        row(
            "normal compliance the gains realise at the point / the asked, min - max",
            lambda s: f"{s['realised_normal_compliance_min']:.3f} - {s['realised_normal_compliance_max']:.3f}",
            "1",
        ),
        row(
            "normal force within 15 %, with the force the law's damping takes while the arm still moves",
            lambda s: (
                f"{s['force_with_damping_within_15pct']} of {s['force_scored']} "
                f"(median ratio {s['force_ratio_with_damping_median']:.3f})"
            ),
            "within 15 %",
        ),
        row(
            "end-point moved, multi-point / end-point only, median [mm]",
            lambda s: f"{mm(s['end_displacement_median_m'])} / {mm(s['baseline_end_displacement_median_m'])}",
        ),
    ]
    names = {"panda": "Panda", "iiwa14": "iiwa 14", "fr3": "FR3"}
    header = ["", *(names.get(a, a) for a in d["settings"]["arms"]), "target"]
    return Table(header, body, "contact_scene.json", d["command"])


def contact_statuses() -> Table:
    """contact_scene: the status of the last estimate, per link pressed, over the kept trials."""
    d = load("contact_scene.json")
    arms = d["settings"]["arms"]
    by_arm = [list(d["arms"][a]["summary"]["statuses_by_link"].items()) for a in arms]
    body = []
    for k in range(max(len(links) for links in by_arm)):
        cells = []
        for links in by_arm:
            counts = links[k][1] if k < len(links) else {}
            cells.append(", ".join(f"{s} {n}" for s, n in sorted(counts.items())) or "- (no trial kept)")
        number = "".join(c for c in by_arm[0][k][0] if c.isdigit())
        body.append([number, *cells])
    names = {"panda": "Panda", "iiwa14": "iiwa 14", "fr3": "FR3"}
    return Table(["link", *(names.get(a, a) for a in arms)], body, "contact_scene.json", d["command"])


def contact_cost() -> Table:
    """bench_contact: the contact sensing's per-tick cost (observer + warm-started localizer), per arm."""
    d = load("bench_contact.json")
    header = ["arm", "garbage collector", "tick p50", "tick p99", "p99.9", "observer p50 / p99", "localizer p50 / p99"]
    body = []
    for arm, r in d["arms"].items():
        for gc, g in r["gc"].items():
            tick, obs, loc = g["tick_wall"], g["observer_wall"], g["localizer_wall"]
            body.append(
                [
                    f"{arm} ({r['samples']} surface samples)",
                    gc,
                    *(f"{tick[k]:.0f} µs" for k in ("p50_us", "p99_us", "p999_us")),
                    f"{obs['p50_us']:.0f} / {obs['p99_us']:.0f} µs",
                    f"{loc['p50_us']:.0f} / {loc['p99_us']:.0f} µs",
                ]
            )
    return Table(header, body, "bench_contact.json", d["command"])


def contact_unlocated() -> Table:
    """bench_contact: the sensor's tick while a contact it cannot locate lasts, per ``search_interval``."""
    d = load("bench_contact.json")
    u = d["unlocated"]
    header = [
        "search_interval",
        "tick p50",
        "tick p99",
        "tick mean",
        f"full searches in {u['ticks']} ticks",
        "tick max",
    ]
    body = [
        [
            interval,
            *(f"{r['tick_wall'][k]:.0f} µs" for k in ("p50_us", "p99_us", "mean_us")),
            str(r["full_searches"]),
            f"{r['tick_wall']['max_us']:.0f} µs",
        ]
        for interval, r in u["by_search_interval"].items()
    ]
    return Table(header, body, "bench_contact.json", d["command"])


TABLES: dict[str, Callable[[], Table]] = {
    "contact": contact,
    "contact-cost": contact_cost,
    "contact-unlocated": contact_unlocated,
    "contact-statuses": contact_statuses,
    "load": load_paper,
    "load-panda": load_panda,
    "solver": solver,
    "controller": controller,
    "sampling": sampling,
    "realtime": realtime,
    "franka": franka,
    "sweep": sweep,
    "continuity": continuity,
}


def render(name: str) -> str:
    """The Markdown of table ``name``."""
    if name not in TABLES:
        raise KeyError(f"results-table: no table named {name!r}; the tables are {sorted(TABLES)}")
    table = TABLES[name]()
    return table.markdown(str(load(table.source).get("date", "")))


def on_page_markdown(markdown: str, **kwargs: Any) -> str:
    """Put each requested table in place of its marker."""
    return MARKER.sub(lambda m: render(m.group(1)), markdown)
