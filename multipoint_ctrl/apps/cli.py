"""multipoint-ctrl: the paper's experiment, the Fig. 2 table and demos beyond the paper.

Subcommands:
  reproduce   the paper's obstacle experiment (Fig. 3-5) in Drake, with the Fig. 2 table: report.html,
              figures, summary (JSON and text), statics check and an offline Meshcat animation
  cases       print the Fig. 2 table (seven-link arm: under-constrained, over-constrained, singular)
  demo        the Panda beside a pipe, or the paper's scene with obstacle-driven virtual points
  sweep       many scenarios on Dask: multi-point control against active stiffness, Parquet, figures, report
  lcm         the controller as an LCM node for a Franka Panda on drake-franka-driver (torque mode)
  iiwa        the controller as an LCM node for a KUKA iiwa on drake-iiwa-driver (lcmt_iiwa_*)
  franka      the controller on a Franka Research 3 through libfranka's torque loop (pylibfranka)

Every subcommand's ``--help`` says what it does and shows each option's default; an error prints
the subcommand's own usage. Progress lines are printed (and flushed) as a run goes. A run's folder
receives its files only once the run is complete, with ``run_complete.json`` last; Ctrl-C leaves
the folder as it was, prints what was done and exits with status 130.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import textwrap
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .. import __version__
from ..errors import MultipointCtrlError


class Progress:
    """The progress lines of a run: printed and flushed as they come (stdout may be a pipe), and kept.

    Each line carries the time since the run started; :meth:`done` says, on Ctrl-C, how far the
    run got.

    Args:
        clock: the clock [s] (default ``time.perf_counter``).
    """

    def __init__(self, clock: Any = time.perf_counter) -> None:
        self.clock = clock
        self.t0 = clock()
        self.lines: list[str] = []

    def elapsed(self) -> float:
        """Seconds since the run started."""
        return float(self.clock() - self.t0)

    def say(self, msg: str) -> None:
        """Keep one progress line and print it (a multi-line text as it is)."""
        self.lines.append(msg)  # first: a Ctrl-C just after the print still counts the line
        print(f"[{self.elapsed():6.1f} s] {msg}" if "\n" not in msg else msg, flush=True)

    def plain(self, msg: str) -> None:
        """Keep one line and print it without the time stamp (a node's lines carry their own time)."""
        self.lines.append(msg)
        print(msg, flush=True)

    def done(self) -> str:
        """What the run did so far, in a few words: its time and its last step (a one-line message; tables are not)."""
        last = next((line.strip() for line in reversed(self.lines) if line.strip() and "\n" not in line), None)
        if last is None:
            return f"after {self.elapsed():.1f} s, before its first step"
        last = " ".join(last.split())
        return f"after {self.elapsed():.1f} s; the last it reported: {last!r}"


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """The subcommands' help: the description as written, and each option's default.

    An option that takes a value and whose help does not already say its default in words gets
    ``(default: VALUE)``; flags (``store_true``) and options without a default are left as they are.
    """

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        if "default" in text or action.nargs == 0 or action.default in (None, argparse.SUPPRESS):
            return text
        return text + " (default: %(default)s)"


def _add_subcommand(sub: Any, name: str, help: str, description: str) -> argparse.ArgumentParser:
    """A subcommand's parser: its description wrapped line by line (an indented line hangs under itself)."""

    def hang(line: str) -> str:
        indent = len(line) - len(line.lstrip())
        return " " * (indent + 2 if indent else 0)

    lines = [textwrap.fill(line, 100, subsequent_indent=hang(line)) for line in description.splitlines()]
    parser: argparse.ArgumentParser = sub.add_parser(
        name, help=help, description="\n".join(lines), formatter_class=HelpFormatter
    )
    return parser


def _cmd_cases(args: argparse.Namespace) -> int:
    from .paper import fig2_cases, format_fig2_table

    cases = fig2_cases()
    if args.json:
        print(json.dumps([c.as_dict() for c in cases], indent=2))
    else:
        print("Fig. 2: seven-link planar arm, every point C* = diag(0.05, 0.01, 0.01), world axes")
        print(format_fig2_table(cases))
    return 0


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from .paper.experiment import ExperimentConfig
    from .paper.reproduce import reproduce

    progress: Progress = args.progress
    cfg = ExperimentConfig()
    if args.quick:
        cfg = ExperimentConfig(dampings=(1.0,), as_null_compliances=(0.1,))
    paths = reproduce(
        args.out, cfg=cfg, progress=progress.say, animation=not args.no_animation, command=args.command_line
    )
    print(f"\ndone in {progress.elapsed():.1f} s; wrote:")
    for key, path in paths.items():
        print(f"  {key:<12} {path}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The command's argument parser: the subcommands reproduce, cases and demo.

    Returns:
        The parser; each subcommand sets ``args.func``, the function that runs it.
    """
    parser = argparse.ArgumentParser(
        prog="multipoint-ctrl",
        description=__doc__.splitlines()[0],
        epilog="Each command's --help says what it does and shows its options' defaults.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    p = _add_subcommand(
        sub,
        "reproduce",
        help="run the paper's obstacle experiment and write figures and a summary",
        description="Run the paper's obstacle experiment (Fig. 3-5) in Drake: the six-link planar arm under "
        "multi-point compliance control and under active stiffness control (the end-point alone), pushed at "
        "the end-point by f = [-20, -20, 0] N as a 0.1 s pulse and as a held step, over a sweep of damping "
        "B_j and of the baseline's null-space compliance. Writes into OUT, once the run is complete: "
        "report.html (the page that shows it all), the figures, summary.json and summary.txt, the statics "
        "check, the Fig. 2 table and an offline Meshcat animation. About 30 s; --quick about 12 s.",
    )
    p.add_argument("--out", default="out", help="output folder (default: ./out)")
    p.add_argument(
        "--quick", action="store_true", help="one damping (B_j = 1 I) and one baseline setting instead of the sweep"
    )
    p.add_argument("--no-animation", action="store_true", help="skip the Meshcat HTML animation")
    p.set_defaults(func=_cmd_reproduce)
    p = _add_subcommand(
        sub,
        "cases",
        help="print the Fig. 2 table of the three constraint cases",
        description="Print the paper's Fig. 2 table: the seven-link planar arm with (a) a virtual point on "
        "link 4 (6 x 7, under-constrained), (b) five virtual points (18 x 7, over-constrained) and (c) a "
        "virtual point on link 6 (singular); each row gives J's shape and rank, the constraint case, the "
        "cost G of eq. (11) and the largest error of J C_j J^T against C*.",
    )
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.set_defaults(func=_cmd_cases)
    _add_demo_parser(sub)
    _add_sweep_parser(sub)
    _add_lcm_parser(sub)
    _add_iiwa_parser(sub)
    _add_franka_parser(sub)
    for name, subparser in sub.choices.items():
        subparser.set_defaults(parser=subparser, command=name)
    return parser


# ---------------------------------------------------------------------- demos beyond the paper

DEMOS = {
    "panda": "the Panda beside a pipe: hand disturbance, multi-point (fixed and obstacle-driven elbow) vs "
    "active stiffness; clearance figure, summary JSON, Meshcat HTML",
    "contact": "an arm presses a link into a plate in Drake: the contact located from the joint torques, a "
    "compliance point put there; errors against Drake's contact results, force against compliance, JSON and report",
    "obstacle-scene": "the paper's planar scene with real boxes: fixed vs obstacle-driven virtual points vs "
    "active stiffness; clearance and response figures, summary",
}


def _add_demo_parser(sub: Any) -> None:
    p = _add_subcommand(
        sub,
        "demo",
        help="run a demo beyond the paper (obstacle-driven virtual end-points)",
        description="Run a demo beyond the paper and write its report.html, figures, summary and animation "
        "into OUT:\n" + "\n".join(f"  {k}: {v}" for k, v in DEMOS.items()),
    )
    p.add_argument("name", choices=list(DEMOS), help="which demo")
    p.add_argument("--out", default="out", help="output folder (default: ./out)")
    p.add_argument(
        "--profile",
        choices=("step", "pulse"),
        default=None,
        help="panda: the hand disturbance held from 0.1 s (the default) or a 0.2 s pulse; "
        "obstacle-scene: run this profile only (default: both)",
    )
    p.add_argument("--no-animation", action="store_true", help="skip the Meshcat HTML animation")
    p.add_argument("--trials", type=int, default=None, help="contact: random contacts per arm (default 75)")
    p.add_argument("--seed", type=int, default=1, help="contact: the random seed (default 1)")
    p.add_argument("--arms", default=None, help="contact: comma-separated arms among panda, iiwa14 (default: both)")
    p.set_defaults(func=_cmd_demo)


def _cmd_demo(args: argparse.Namespace) -> int:
    progress: Progress = args.progress
    say = progress.say

    if args.name == "panda":
        from .demos.panda_demo import PandaDemoConfig, panda_demo

        paths = panda_demo(
            args.out,
            PandaDemoConfig(profile=args.profile or "step"),
            progress=say,
            animation=not args.no_animation,
            command=args.command_line,
        )
    elif args.name == "contact":
        from .demos.contact_scene import ContactSceneConfig, contact_scene

        options: dict[str, Any] = {"seed": args.seed}
        if args.trials is not None:
            options["trials"] = args.trials
        if args.arms is not None:
            options["arms"] = tuple(a.strip() for a in args.arms.split(",") if a.strip())
        say("contact: pressing links into a plate in Drake ...")
        paths = contact_scene(args.out, ContactSceneConfig(**options), command=args.command_line)
    else:
        from .demos.obstacle_scene import ObstacleSceneConfig, obstacle_scene

        cfg = ObstacleSceneConfig() if args.profile is None else ObstacleSceneConfig(profiles=(args.profile,))
        paths = obstacle_scene(args.out, cfg, progress=say, animation=not args.no_animation, command=args.command_line)
    results = paths.pop("results")
    print(f"\ndone in {progress.elapsed():.1f} s; wrote:")
    for key, path in paths.items():
        print(f"  {key:<18} {path}")
    if args.name == "contact":
        for arm, data in results["arms"].items():
            sm = data["summary"]
            print(
                f"{arm}: located {sm['located']} of {sm['kept']} kept; error median {sm['error_median_m']} m, "
                f"p90 {sm['error_p90_m']} m; delay p90 {sm['delay_p90_ms']} ms; force within 15 % "
                f"{sm['force_within_15pct']} of {sm['force_scored']}"
            )
    if args.name == "panda":
        print(
            "minimum clearance to the pipe [mm]: "
            + ", ".join(f"{k} {v * 1e3:.1f}" for k, v in results["min_clearance"].items())
        )
    return 0


# ---------------------------------------------------------------------- the LCM node


def _add_lcm_parser(sub: Any) -> None:
    p = _add_subcommand(
        sub,
        "lcm",
        help="run the controller as an LCM node for a Franka Panda on drake-franka-driver (torque mode)",
        description="Answer each lcmt_panda_status with an lcmt_panda_command (torque mode, gravity excluded: "
        "the Franka adds it; 1 N m per tick at most; no command before the first status, none once status "
        "stops). Ctrl-C stops it.",
    )
    p.add_argument("robot", choices=["panda"], help="the arm (drake-franka-driver's Panda)")
    p.add_argument("--points", required=True, help="the compliance points: a TOML or YAML file (examples/)")
    p.add_argument(
        "--simulated",
        action="store_true",
        help="run the node against a simulated Panda in-process (memq://) and report what happened",
    )
    p.add_argument("--lcm-url", default=None, help="the LCM URL (default: LCM's default, the driver's)")
    p.add_argument("--status-channel", default="PANDA_STATUS", help="lcmt_panda_status channel")
    p.add_argument("--command-channel", default="PANDA_COMMAND", help="lcmt_panda_command channel")
    p.add_argument(
        "--duration", type=float, default=None, help="stop after this many seconds (default: until Ctrl-C; 3 simulated)"
    )
    p.add_argument(
        "--low_pass_freq",
        "--low-pass-freq",
        dest="low_pass_freq",
        type=float,
        default=30.0,
        metavar="HZ",
        help="the driver's --low_pass_freq, given to it too (default 30, the driver's; 1000: no filter): the "
        "sampled-loop check includes it, and with --simulated the station filters with it",
    )
    p.set_defaults(func=_cmd_lcm)


def _cmd_lcm(args: argparse.Namespace) -> int:
    from .nodes.lcm_panda import run_panda_node, run_simulated
    from .nodes.points_file import load_points_file

    pf = load_points_file(args.points)
    say = args.progress.plain
    if args.simulated:
        run_simulated(
            pf, duration=3.0 if args.duration is None else args.duration, low_pass_freq=args.low_pass_freq, say=say
        )
        return 0
    return run_panda_node(
        pf,
        lcm_url=args.lcm_url,
        status_channel=args.status_channel,
        command_channel=args.command_channel,
        duration=args.duration,
        low_pass_freq=args.low_pass_freq,
        say=say,
    )


def _add_iiwa_parser(sub: Any) -> None:
    p = _add_subcommand(
        sub,
        "iiwa",
        help="run the controller as an LCM node for a KUKA iiwa on drake-iiwa-driver",
        description="Answer each lcmt_iiwa_status with an lcmt_iiwa_command (torque_only: 1 ms, the torque alone; "
        "position_and_torque: 5 ms, the measured position commanded; gravity excluded: KUKA adds it; no command "
        "within the driver's 0.25 s start guard, none once status stops). Ctrl-C stops it.",
    )
    p.add_argument("--points", required=True, help='the compliance points: a TOML or YAML file (robot = "iiwa")')
    p.add_argument(
        "--mode", choices=("torque_only", "position_and_torque"), default="torque_only", help="the driver's mode"
    )
    p.add_argument(
        "--simulated",
        action="store_true",
        help="run the node against a simulated driver in-process (memq://; needs multipoint_ctrl[station])",
    )
    p.add_argument("--lcm-url", default=None, help="the LCM URL (default: LCM's default, the driver's)")
    p.add_argument(
        "--duration", type=float, default=None, help="stop after this many seconds (default: until Ctrl-C; 2 simulated)"
    )
    p.set_defaults(func=_cmd_iiwa)


def _cmd_iiwa(args: argparse.Namespace) -> int:
    from .nodes.lcm_iiwa import run_iiwa_node, run_simulated
    from .nodes.points_file import load_points_file

    pf = load_points_file(args.points)
    say = args.progress.plain
    if args.simulated:
        run_simulated(pf, control_mode=args.mode, duration=2.0 if args.duration is None else args.duration, say=say)
        return 0
    return run_iiwa_node(pf, control_mode=args.mode, lcm_url=args.lcm_url, duration=args.duration, say=say)


# ---------------------------------------------------------------------- the FR3 node


def _add_franka_parser(sub: Any) -> None:
    p = _add_subcommand(
        sub,
        "franka",
        help="run the controller on a Franka Research 3 through libfranka's torque loop (pylibfranka)",
        description="Run the compliance controller in libfranka's 1 kHz torque loop (gravity excluded: the robot "
        "adds it; at most 0.999 N m per tick against the applied torque tau_J_d). Ctrl-C finishes the motion. "
        "Exit status 3 on a reflex or a communication error.",
    )
    p.add_argument("--robot-ip", required=True, help="the robot's address (franka-sim: 127.0.0.1)")
    p.add_argument("--points", required=True, help='the compliance points: a TOML or YAML file with robot = "fr3"')
    p.add_argument("--duration", type=float, default=None, help="stop after this many seconds (default: Ctrl-C)")
    p.add_argument(
        "--recover", action="store_true", help="clear a reflex (automatic_error_recovery) at start and after one"
    )
    p.set_defaults(func=_cmd_franka)


def _cmd_franka(args: argparse.Namespace) -> int:
    from .nodes.franka_fr3 import run_franka_node
    from .nodes.points_file import load_points_file

    pf = load_points_file(args.points)
    return run_franka_node(pf, args.robot_ip, duration=args.duration, recover=args.recover, say=args.progress.plain)


# ---------------------------------------------------------------------- sweeps on Dask


def _add_sweep_parser(sub: Any) -> None:
    p = _add_subcommand(
        sub,
        "sweep",
        help="run many scenarios on Dask: multi-point control against active stiffness",
        description="Draw --n scenarios of a space, run each (multi-point control and its active-stiffness "
        "baseline) on a Dask cluster, stream the records to OUT/sweep.parquet/ and write figures, "
        "summary.json, worse_than_baseline.csv and report.html. Run the same command again to resume.",
    )
    p.add_argument("--n", type=int, default=1000, help="how many scenarios")
    p.add_argument(
        "--space",
        choices=("paper", "panda", "arms"),
        default="paper",
        help="the scenario space: the paper's six-link arm, the Panda, or arms of example-robot-data",
    )
    p.add_argument("--out", default="out/sweep", help="output folder (default: ./out/sweep)")
    p.add_argument(
        "--scheduler",
        default=None,
        help="a Dask scheduler's address, e.g. tcp://host:8786 (default: a local cluster of --workers processes)",
    )
    p.add_argument("--workers", type=int, default=None, help="local worker processes (default: one per core)")
    p.add_argument("--seed", type=int, default=0, help="the sweep's seed")
    p.add_argument("--duration", type=float, default=None, help="simulated time of each run [s] (default 3)")
    p.add_argument(
        "--time-limit",
        type=float,
        default=None,
        help="wall-clock limit of each run [s]: a run still going is recorded as a timeout (default: none)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_sweep)


def _cmd_sweep(args: argparse.Namespace) -> int:
    from .report.sweep import write_outputs
    from .sweep.run import DATASET, finished_ids, read_records, run_sweep
    from .sweep.space import sample_scenarios

    progress: Progress = args.progress
    if args.n < 1:
        args.parser.error(f"--n: expected a positive number of scenarios, got {args.n}")
    if args.workers is not None and args.workers < 1:
        args.parser.error(f"--workers: expected a positive number of worker processes, got {args.workers}")
    if args.time_limit is not None and not args.time_limit > 0:
        args.parser.error(f"--time-limit: expected a positive time [s], got {args.time_limit}")
    out = Path(args.out)
    scenarios = sample_scenarios(args.space, args.n, args.seed, duration=args.duration)
    progress.say(f"drew {len(scenarios)} {args.space} scenarios")
    try:
        res = run_sweep(
            scenarios,
            args.scheduler,
            out=out / DATASET,
            workers=args.workers,
            progress=not args.no_progress,
            time_limit=args.time_limit,
        )
    except KeyboardInterrupt:
        kept = len(finished_ids(out / DATASET) & {s.id for s in scenarios})
        print(
            f"multipoint-ctrl sweep: interrupted after {progress.elapsed():.1f} s; {kept} of {len(scenarios)} "
            f"runs are kept in {out / DATASET}, run the same command again to resume",
            file=sys.stderr,
        )
        return 130
    wanted = {s.id for s in scenarios}
    records = [r for r in read_records(out) if r["id"] in wanted]
    progress.say(
        f"{len(res.records)} runs in {res.elapsed:.1f} s on {res.workers} workers ({res.failed} failed), "
        f"{len(res.skipped)} already recorded"
    )
    paths = write_outputs(out, records, command=args.command_line, elapsed=res.elapsed, space=args.space)
    summary = json.loads(paths["summary"].read_text())
    print(f"\n{summary['answer']}\n\ndone in {progress.elapsed():.1f} s; wrote:")
    print(f"  {'table':<12} {out / DATASET}")
    for key, path in paths.items():
        print(f"  {key:<12} {path}")
    return 0


def _check_out(parser: argparse.ArgumentParser, out: str) -> None:
    """Fail early, with a one-line message, where the output folder is empty, or cannot be made or written."""
    if not out.strip():
        parser.error(f"--out: expected a folder name (e.g. out), got {out!r}")
    path = Path(out)
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / ".multipoint-ctrl-write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        parser.error(f"--out: expected a folder that can be created and written, got {str(out)!r} ({exc.strerror})")


#: The optional dependencies of the applications, and the extra that installs each.
EXTRA_OF_MODULE = {
    "matplotlib": "report",
    "jinja2": "report",
    "dask": "sweep",
    "distributed": "sweep",
    "pyarrow": "sweep",
    "tqdm": "sweep",
    "manipulation": "station",
    "pylibfranka": "franka",
}


def _fail(parser: argparse.ArgumentParser, message: str) -> int:
    """Print the subcommand's usage and ``PROG: error: message`` on stderr, as argparse does; return 2."""
    parser.print_usage(sys.stderr)
    print(f"{parser.prog}: error: {message}", file=sys.stderr, flush=True)
    return 2


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command.

    Args:
        argv: the arguments after the program's name (default: ``sys.argv[1:]``).

    Returns:
        The exit status: 0 on success, 2 for an error of the arguments or of the library (the
        subcommand's usage and a one-line message on stderr), 130 when interrupted (Ctrl-C: one line
        on stderr saying how far the run got).
    """
    parser = build_parser()
    args, unknown = parser.parse_known_args(argv)
    if unknown:  # argparse would print the top-level usage for these
        args.parser.error(f"unrecognized arguments: {' '.join(unknown)}")
    args.command_line = shlex.join(["multipoint-ctrl", *(sys.argv[1:] if argv is None else argv)])
    args.progress = Progress()
    sub: argparse.ArgumentParser = args.parser
    if getattr(args, "out", None) is not None:
        _check_out(sub, args.out)
    try:
        status: int = args.func(args)
        return status
    except MultipointCtrlError as exc:
        return _fail(sub, str(exc))
    except ModuleNotFoundError as exc:
        extra = EXTRA_OF_MODULE.get((exc.name or "").split(".")[0])
        if extra is None:
            raise
        return _fail(
            sub, f'{args.command} needs {exc.name}, which is not installed: pip install "multipoint_ctrl[{extra}]"'
        )
    except KeyboardInterrupt:
        where = f"; {args.out} holds what it held before" if getattr(args, "out", None) else ""
        print(f"{sub.prog}: interrupted {args.progress.done()}{where}", file=sys.stderr, flush=True)
        return 130


if __name__ == "__main__":
    sys.exit(main())
