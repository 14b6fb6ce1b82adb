"""The multipoint-ctrl command (cli.py): its subcommands, and argument errors as one-line messages."""

from __future__ import annotations

import json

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
    for name in sweep_report.FILES.values():
        assert (out / name).stat().st_size > 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["runs"] == 3 and summary["errors"] == 0
    assert summary["answer"] in (out / "report.html").read_text().replace("&#39;", "'")


def test_sweep_command_takes_a_time_limit_per_run(tmp_path):
    out = tmp_path / "t"
    argv = ["sweep", "--n", "2", "--space", "paper", "--out", str(out), "--workers", "1", "--no-progress"]
    assert cli.main([*argv, "--duration", str(SWEEP_DURATION), "--time-limit", "0.001"]) == 0
    assert {r["status"] for r in read_records(out / "sweep.parquet")} == {"timeout"}
    assert json.loads((out / "summary.json").read_text())["answer"].startswith("No valid run among 2")
    with pytest.raises(SystemExit, match="--time-limit expects a positive time"):
        cli.main([*argv, "--time-limit", "-1"])
