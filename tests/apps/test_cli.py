"""The multipoint-ctrl command (cli.py): its subcommands, their help, errors with the subcommand's usage,
progress printed as it goes and Ctrl-C (a real SIGINT to a real process)."""

from __future__ import annotations

import argparse
import ast
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from multipoint_ctrl.apps import cli
from multipoint_ctrl.apps.report import sweep as sweep_report
from multipoint_ctrl.apps.sweep.run import read_records


@pytest.mark.parametrize("command", [["reproduce"], ["demo", "panda"]])
def test_unwritable_out_is_a_clear_error(command, tmp_path, capsys):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    with pytest.raises(SystemExit) as exc:
        cli.main([*command, "--out", str(blocker / "sub")])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "--out" in err and "a_file" in err and "Traceback" not in err


def test_unknown_subcommand_and_demo(capsys):
    with pytest.raises(SystemExit):
        cli.main(["nonsense"])
    with pytest.raises(SystemExit):
        cli.main(["demo", "ur5"])
    assert "invalid choice" in capsys.readouterr().err


def test_cli_needs_a_command(capsys):
    with pytest.raises(SystemExit) as info:
        cli.main([])
    assert info.value.code != 0


# ---------------------------------------------------------------------- cases: the Fig. 2 table


def test_cli_cases_table(capsys, fig2_results, fig2_paper):
    assert cli.main(["cases"]) == 0
    out = capsys.readouterr().out
    assert "Fig. 2" in out
    rows = [line for line in out.splitlines() if line.startswith("(")]
    assert [r[:3] for r in rows] == ["(a)", "(b)", "(c)"]
    for row, (label, (_, n_rows, rank, case)) in zip(rows, fig2_paper.items(), strict=True):
        fields = row.split()
        assert f"{n_rows}x7" in fields and str(rank) in fields and case in fields
        assert float(fields[-1]) == pytest.approx(fig2_results[label].error_max, rel=1e-3, abs=1e-300)


def test_cli_cases_json(capsys, fig2_results):
    assert cli.main(["cases", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert [d["label"] for d in data] == ["a", "b", "c"]
    for d in data:
        c = fig2_results[d["label"]]
        assert (d["rows"], d["joints"], d["rank"], d["case"]) == (c.rows, c.joints, c.rank, c.case)
        assert tuple(d["virtual_links"]) == c.virtual_links
        assert d["cost"] == pytest.approx(c.cost, rel=1e-12, abs=1e-300)


# ---------------------------------------------------------------------- demo


def test_cli_demo_parser():
    args = cli.build_parser().parse_args(["demo", "panda", "--out", "x", "--profile", "pulse", "--no-animation"])
    assert args.name == "panda" and args.out == "x" and args.profile == "pulse" and args.no_animation
    assert args.func is cli._cmd_demo
    with pytest.raises(SystemExit):
        cli.build_parser().parse_args(["demo", "kuka"])


def test_cli_demo_panda_runs(tmp_path, capsys, monkeypatch):
    import multipoint_ctrl.apps.demos.panda_demo as demo

    config = demo.PandaDemoConfig
    monkeypatch.setattr(demo, "PandaDemoConfig", lambda **kw: config(duration=0.1, **kw))
    assert cli.main(["demo", "panda", "--out", str(tmp_path), "--no-animation"]) == 0
    out = capsys.readouterr().out
    assert "minimum clearance to the pipe [mm]" in out and "active stiffness" in out
    assert (tmp_path / "panda_summary.json").is_file() and not (tmp_path / "panda_animation.html").exists()


# ---------------------------------------------------------------------- version, arguments, interruption


def test_version(capsys):
    import multipoint_ctrl

    with pytest.raises(SystemExit) as exc:
        cli.main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"multipoint-ctrl {multipoint_ctrl.__version__}"


@pytest.mark.parametrize("command", [["reproduce"], ["demo", "panda"], ["demo", "obstacle-scene"]])
def test_empty_out_is_refused(command, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as exc:
        cli.main([*command, "--out", ""])
    assert exc.value.code == 2
    assert "--out: expected a folder name" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []  # nothing written into the current folder


def test_obstacle_scene_profile_applies(tmp_path, monkeypatch, capsys):
    import multipoint_ctrl.apps.demos.obstacle_scene as scene

    config = scene.ObstacleSceneConfig
    short = {"duration": 0.1, "controllers": ("active stiffness",), "gains_jumps": False}
    monkeypatch.setattr(scene, "ObstacleSceneConfig", lambda **kw: config(**short | kw))
    assert cli.main(["demo", "obstacle-scene", "--profile", "step", "--out", str(tmp_path), "--no-animation"]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert {r["profile"] for r in summary["runs"]} == {"step"}
    assert (tmp_path / "clearance_step.png").is_file() and not (tmp_path / "clearance_pulse.png").exists()
    assert not (tmp_path / "animation.html").exists()


def test_ctrl_c_keeps_the_previous_run_and_says_so_in_one_line(tmp_path, monkeypatch, capsys):
    import multipoint_ctrl.apps.paper.reproduce as rep
    from multipoint_ctrl.apps.output import MARKER

    old = {"summary.json": '{"old": true}', "fig2_cases.json": "old", MARKER: ""}
    old[MARKER] = json.dumps({"complete": True, "files": ["summary.json", "fig2_cases.json"]})
    for name, text in old.items():
        (tmp_path / name).write_text(text)

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(rep, "run_paper_experiment", interrupted)  # after fig2_cases.json is staged
    assert cli.main(["reproduce", "--quick", "--out", str(tmp_path)]) == 130
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "interrupted" in err and "Traceback" not in err
    assert {p.name: p.read_text() for p in tmp_path.iterdir()} == old  # the old run, whole; no staging left


def test_offline_export_prints_no_meshcat_server_line():
    import subprocess
    import sys

    setup = "import logging; logging.basicConfig(level=logging.INFO)\n"
    ours = subprocess.run(
        [sys.executable, "-c", setup + "from multipoint_ctrl.drake.animation import get_meshcat; get_meshcat()"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    plain = subprocess.run(
        [sys.executable, "-c", setup + "from pydrake.geometry import Meshcat; Meshcat()"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert "listening for connections" in plain.stderr + plain.stdout  # the line the check looks for
    assert "listening for connections" not in ours.stderr + ours.stdout


# ---------------------------------------------------------------------- sweep: scenarios on Dask
SWEEP_DURATION = 0.4  # [s]: short runs; the pulse is over at 0.2 s


def test_sweep_command_writes_table_figures_note_and_report(tmp_path):
    out = tmp_path / "s"
    argv = ["sweep", "--n", "3", "--space", "paper", "--out", str(out), "--workers", "1"]
    assert cli.main([*argv, "--duration", str(SWEEP_DURATION), "--no-progress"]) == 0
    assert len(read_records(out / "sweep.parquet")) == 3
    for key in ("report", "summary", "worse", "fig_ratio", "fig_against"):  # failures: only where there are any
        assert (out / sweep_report.FILES[key]).stat().st_size > 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["runs"] == 3 and summary["errors"] == 0
    assert summary["answer"] in (out / "report.html").read_text().replace("&#39;", "'")


def test_sweep_command_takes_a_time_limit_per_run(tmp_path):
    out = tmp_path / "t"
    argv = ["sweep", "--n", "2", "--space", "paper", "--out", str(out), "--workers", "1", "--no-progress"]
    assert cli.main([*argv, "--duration", str(SWEEP_DURATION), "--time-limit", "0.001"]) == 0
    assert {r["status"] for r in read_records(out / "sweep.parquet")} == {"timeout"}
    assert json.loads((out / "summary.json").read_text())["answer"].startswith("No valid run among 2")
    with pytest.raises(SystemExit) as exc:
        cli.main([*argv, "--time-limit", "-1"])
    assert exc.value.code == 2


# ---------------------------------------------------------------------- help, usage on errors
def _subcommands() -> dict[str, argparse.ArgumentParser]:
    (action,) = [a for a in cli.build_parser()._actions if isinstance(a, argparse._SubParsersAction)]
    return dict(action.choices)


def _help_entries(parser: argparse.ArgumentParser) -> dict[str, str]:
    """``{first option string: its help text as printed}``, from the parser's --help."""
    entries: dict[str, str] = {}
    key = None
    for line in parser.format_help().split("options:", 1)[1].splitlines():
        if line.startswith("  -"):
            key = line.split()[0].rstrip(",")
            entries[key] = line
        elif key is not None:
            entries[key] += " " + line.strip()
    return {k: " ".join(v.split()) for k, v in entries.items()}


def test_every_subcommand_has_a_description_and_shows_its_defaults():
    subs = _subcommands()
    assert set(subs) == {"reproduce", "cases", "demo", "sweep", "lcm", "iiwa", "franka"}
    for name, parser in subs.items():
        assert parser.description and len(parser.description) > 80, name
        assert " ".join(parser.description.split()) in " ".join(parser.format_help().split())  # shown whole
        entries = _help_entries(parser)
        for action in parser._actions:
            if not action.option_strings or action.nargs == 0 or action.required:
                continue  # flags, --help, required options: no default to show
            text = entries[action.option_strings[0]]
            assert "default" in text, (name, text)
            if action.default is not None:  # the value itself (a float as written, a path with or without ./)
                value = f"{action.default:g}" if isinstance(action.default, float) else str(action.default)
                assert value.removeprefix("./") in text.replace("./", ""), (name, text)
    sweep = _help_entries(subs["sweep"])
    assert "(default: paper)" in sweep["--space"] and "(default: 1000)" in sweep["--n"]


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["sweep", "--n", "0"], "--n: expected a positive number of scenarios, got 0"),
        (["sweep", "--workers", "0"], "--workers: expected a positive number of worker processes, got 0"),
        (["reproduce", "--out", ""], "--out: expected a folder name"),
        (["cases", "--no-such-option"], "unrecognized arguments: --no-such-option"),
    ],
)
def test_argument_errors_print_the_subcommands_usage(argv, message, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as exc:
        cli.main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith(f"usage: multipoint-ctrl {argv[0]} ") and f"multipoint-ctrl {argv[0]}: error: " in err
    assert message in err and "COMMAND" not in err  # not the top-level usage


def test_library_errors_print_the_subcommands_usage(capsys):
    points = Path(__file__).resolve().parents[2] / "examples" / "panda_points.toml"
    assert cli.main(["lcm", "panda", "--points", str(points), "--lcm-url", "memq://", "--low_pass_freq", "-1"]) == 2
    err = capsys.readouterr().err
    assert (
        err.startswith("usage: multipoint-ctrl lcm ") and "multipoint-ctrl lcm: error: low_pass_freq: expected" in err
    )


def test_progress_says_how_far_a_run_got():
    clock = iter([0.0, 1.5, 2.5, 4.25]).__next__
    progress = cli.Progress(clock=clock)
    assert progress.done() == "after 1.5 s, before its first step"
    progress.plain("t   1.0 s | commands 1000/s")
    assert progress.done() == "after 2.5 s; the last it reported: 't 1.0 s | commands 1000/s'"
    progress.lines += ["   ", "a | table\n1 | 2"]  # blank lines and tables are not steps
    assert progress.done().endswith("the last it reported: 't 1.0 s | commands 1000/s'")


# ---------------------------------------------------------------------- a real process: output as it goes, SIGINT
def _start(*argv: str) -> subprocess.Popen:
    """``python -m multipoint_ctrl.apps.cli ARGV`` with stdout a pipe (as under ``| tee``) and Ctrl-C live.

    SIGINT is reset to its default in the child: a process started from a non-interactive shell
    inherits SIGINT ignored, and Python then installs no KeyboardInterrupt handler.
    """
    env = {**os.environ, "PYTHONPATH": str(Path(cli.__file__).resolve().parents[2])}
    env.pop("PYTHONUNBUFFERED", None)  # the command itself must flush
    return subprocess.Popen(
        [sys.executable, "-m", "multipoint_ctrl.apps.cli", *argv],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )


def _read_until(proc: subprocess.Popen, wanted, timeout: float = 240.0) -> list[str]:
    lines: list[str] = []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line)
        if wanted(line):
            return lines
    proc.kill()
    raise AssertionError(f"never printed the line looked for; stdout: {lines}, stderr: {proc.stderr.read()}")


def test_lcm_simulated_prints_each_second_as_it_goes_and_ctrl_c_says_how_far_it_got():
    points = Path(__file__).resolve().parents[2] / "examples" / "panda_points.toml"
    proc = _start("lcm", "panda", "--points", str(points), "--simulated", "--duration", "600")
    try:
        before = _read_until(proc, lambda line: line.startswith("t   1.0 s | commands"))
        assert proc.poll() is None  # the first second's line came while the 600 s run goes on
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 130, (out, err)
    lines = "".join(before) + out
    assert "t   1.0 s | commands 1000/s" in lines and "commands for" not in lines  # stopped, not finished
    stop = next(line for line in lines.splitlines() if line.startswith("Ctrl-C at t = "))
    t = float(stop.split()[4])
    assert 1.0 <= t < 600.0 and "commands answered" in stop
    (last,) = err.strip().splitlines()[-1:]
    assert last.startswith("multipoint-ctrl lcm: interrupted after ") and "Ctrl-C at t = " in last


def test_reproduce_interrupted_says_what_was_done_and_leaves_out_as_it_was(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "mine.txt").write_text("kept")
    proc = _start("reproduce", "--quick", "--no-animation", "--out", str(out))
    try:
        before = _read_until(proc, lambda line: line.startswith("[") and "s]" in line)
        proc.send_signal(signal.SIGINT)
        rest, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 130, (before, rest, err)
    assert "done in" not in rest  # not finished
    (line,) = err.strip().splitlines()
    assert line.startswith("multipoint-ctrl reproduce: interrupted after ") and "; the last it reported: " in line
    last = ast.literal_eval(line.split("the last it reported: ", 1)[1].rsplit("; ", 1)[0])
    printed = [" ".join(x.split("]", 1)[-1].split()) for x in "".join(before + [rest]).splitlines()]
    assert last in printed  # a line the run printed, the one it had got to
    assert line.endswith(f"{out} holds what it held before")
    assert {p.name: p.read_text() for p in out.iterdir()} == {"mine.txt": "kept"}


def test_sweep_interrupted_keeps_the_finished_runs_and_says_how_many(tmp_path):
    """A real SIGINT to a sweep on a real LocalCluster: the runs that finished are kept, and the line says so."""
    import re

    out = tmp_path / "sw"
    proc = _start("sweep", "--n", "40", "--workers", "1", "--duration", str(SWEEP_DURATION), "--out", str(out))
    try:
        _read_until(proc, lambda line: "drew 40 paper scenarios" in line)
        first_part = time.monotonic() + 120.0
        while not list((out / "sweep.parquet").glob("part-*.parquet")) and time.monotonic() < first_part:
            time.sleep(0.2)  # (a part file per 25 records or 10 s)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    line = err.strip().splitlines()[-1]
    found = re.fullmatch(
        r"multipoint-ctrl sweep: interrupted after [\d.]+ s; (\d+) of 40 runs are kept in (.+), run the same command "
        r"again to resume",
        line,
    )
    assert found and found[2] == str(out / "sweep.parquet"), line
    assert int(found[1]) == len(read_records(out)) >= 1
    assert not (out / "report.html").exists()  # not finished: no report
